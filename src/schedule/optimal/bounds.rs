//! Lower bounds on the remaining cost of a node of the schedule tree, for the
//! branch and bound in [`super`].
//!
//! Every bound here rests on three facts about the covariance step
//! `f_S(P) = update_S(A P Aᵀ + Q)` of [`Problem::step`] (exact arithmetic):
//!
//! 1. **Monotone in P.** `P ⪯ P'` ⇒ `f_S(P) ⪯ f_S(P')` for the same
//!    selection `S`: the prediction is a congruence plus a constant, and the
//!    update `P − P Hᵀ(H P Hᵀ + R)⁻¹ H P = (P⁻¹ + Hᵀ R⁻¹ H)⁻¹` (for `P ≻ 0`,
//!    by continuity otherwise) is monotone.
//! 2. **Monotone in information.** Updating with more rows never increases
//!    `P`: `S ⊆ T` ⇒ `f_T(P) ⪯ f_S(P)`, since each extra row subtracts a
//!    positive semidefinite term. So `f_All(P) ⪯ f_S(P)` where `All` is the
//!    union of the sensors *available* at that slot (not `s` of them: every
//!    admissible `s`-subset is contained in it; a sensor in outage is in no
//!    admissible selection and is left out).
//! 3. **Monotone cost.** `trace(W P)` is monotone in `P` when `W ⪰ 0`; the
//!    search checks every `W_k` before it uses any of these bounds.
//!
//! From 1–3, the *envelope* `X_{j+1} = f_All(X_j)` started at a covariance
//! `X_t ⪯ P_t` stays below the covariance of every schedule from there:
//! `X_j ⪯ P_j` for all `j ≥ t` (induction: `P_{j+1} = f_S(P_j) ⪰ f_S(X_j) ⪰
//! f_All(X_j)`). The envelope from the root `P_0` is thus a lower bound valid for
//! every node at its depth.
//!
//! Floating point: the arguments are exact-arithmetic ones applied to the
//! stored floating-point covariances; the search only prunes when a bound
//! exceeds the incumbent by a relative margin (`1e-9`) many orders above the
//! rounding error of a `K`-slot sum, so rounding cannot make a prune wrong.

use crate::model::kalman::CovWorkspace;
use crate::model::problem::Problem;

/// A pluggable lower bound on the remaining cost of a node, e.g. an SDP
/// relaxation solved from the node's covariance. The search takes the
/// maximum of this and its own bounds, so an implementation only has to be
/// *valid*: for every schedule completing the node, the sum of the slot
/// costs of slots `depth..K` (0-based slot indices) is at least the value.
pub trait NodeBound: Send + Sync {
    /// Short name for the `nodes_pruned_bound_<name>` counter.
    fn name(&self) -> &str;
    /// A lower bound on the remaining cost after `depth` slots with
    /// covariance `p` (column-major `n × n`); `None` when it cannot tell.
    fn remaining(&self, problem: &Problem, depth: usize, p: &[f64]) -> Option<f64>;
}

/// Whether every slot weight `W_k` (and `Γ_k` of the lqg objective) is
/// positive semidefinite, up to a relative `1e-12` of its largest entry. Then
/// every slot cost `trace(W_k P)` of a covariance is `≥ 0` — a partial path
/// never costs more than its completions — and, except for the lqg objective
/// (whose `P̃` is not monotone in `P`), the envelope bounds here are valid.
pub fn weights_are_psd(problem: &Problem) -> bool {
    use crate::model::Objective;
    let psd = |w: &nalgebra::DMatrix<f64>| {
        let sym = (w + w.transpose()) * 0.5;
        let scale = sym.amax().max(f64::MIN_POSITIVE);
        sym.symmetric_eigenvalues().min() >= -1e-12 * scale
    };
    match (&problem.objective, problem.objective.slot_weights()) {
        (Objective::Weighted(w), _) => psd(w),
        (_, Some(ws)) => ws.iter().all(psd),
        (_, None) => true,
    }
}

/// Sensors available at each slot, as the selection "every available sensor".
pub fn all_available(problem: &Problem) -> Vec<Vec<usize>> {
    (0..problem.horizon())
        .map(|k| {
            (0..problem.n_sensors())
                .filter(|&i| problem.is_available(k, i))
                .collect()
        })
        .collect()
}

/// The depth table `G_t`: a lower bound on the optimal remaining cost of
/// slots `t..K` valid for **every** node at depth `t` (`G_K = 0`).
///
/// Argument: every node at depth `t` has `P ⪰ X_t`, the root envelope. For
/// `m ≤ d` slots, let `W_m(X_t)` be the minimum over all `m`-slot selection
/// sequences of their cost started from `X_t` — by monotonicity (1, 3) the
/// same sequence started from `P` costs at least as much, and it leads to a
/// covariance `⪰ X_{t+m}`, whose remaining cost is at least `G_{t+m}` by
/// induction. So `W_m(X_t) + G_{t+m}` bounds the remaining cost from any
/// node at depth `t`, for each `m`, and so does their maximum. Unlike the
/// per-slot envelope bound, the window enforces the channel constraint
/// (only `s` sensors per slot) over `d` consecutive slots.
pub fn depth_table(problem: &Problem, all: &[Vec<usize>], window: usize) -> Vec<f64> {
    let horizon = problem.horizon();
    let n = problem.n();
    let nn = n * n;
    let mut ws = CovWorkspace::new(n);
    // Root envelope X_0 … X_K.
    let mut env = vec![0.0; (horizon + 1) * nn];
    env[..nn].copy_from_slice(problem.p0().as_slice());
    for j in 0..horizon {
        let (head, tail) = env.split_at_mut((j + 1) * nn);
        problem.step(&mut ws, j, &head[j * nn..], &all[j], &mut tail[..nn]);
    }
    let mut g = vec![0.0; horizon + 1];
    let mut mins = vec![f64::INFINITY; window.max(1)];
    let mut covs = vec![0.0; (window + 1) * nn];
    let mut priors = vec![0.0; window.max(1) * nn];
    let mut cum = vec![0.0; window + 1];
    let mut path = vec![0usize; window];
    for t in (0..horizon).rev() {
        let d = window.min(horizon - t);
        window_minima(
            problem,
            &mut ws,
            t,
            &env[t * nn..(t + 1) * nn],
            d,
            &mut covs,
            &mut priors,
            &mut cum,
            &mut path,
            &mut mins,
        );
        let mut best = f64::NEG_INFINITY;
        for m in 1..=d {
            best = best.max(mins[m - 1] + g[t + m]);
        }
        g[t] = best.max(0.0);
    }
    g
}

/// `mins[m−1]` = minimum over every `m`-slot sequence starting at slot `t`
/// from covariance `p` of its cost, for `m = 1..=d` (one depth-first pass;
/// `priors` holds each depth's prediction, shared by its choices).
#[allow(clippy::too_many_arguments)]
fn window_minima(
    problem: &Problem,
    ws: &mut CovWorkspace,
    t: usize,
    p: &[f64],
    d: usize,
    covs: &mut [f64],
    priors: &mut [f64],
    cum: &mut [f64],
    path: &mut [usize],
    mins: &mut [f64],
) {
    let nn = problem.n() * problem.n();
    covs[..nn].copy_from_slice(p);
    cum[0] = 0.0;
    for m in mins.iter_mut() {
        *m = f64::INFINITY;
    }
    if d == 0 {
        return;
    }
    for x in path.iter_mut() {
        *x = 0;
    }
    let mut depth = 0usize;
    loop {
        if path[depth] >= problem.choices(t + depth).len() {
            if depth == 0 {
                break;
            }
            path[depth] = 0;
            depth -= 1;
            path[depth] += 1;
            continue;
        }
        let sel = &problem.choices(t + depth)[path[depth]];
        let (head, tail) = covs.split_at_mut((depth + 1) * nn);
        let prior = &mut priors[depth * nn..(depth + 1) * nn];
        if path[depth] == 0 {
            // The first choice at this depth since its covariance was written.
            problem.predict_state(ws, t + depth, &head[depth * nn..], prior);
        }
        let c = problem.update_state(ws, t + depth, prior, sel, &mut tail[..nn]);
        cum[depth + 1] = cum[depth] + c;
        if cum[depth + 1] < mins[depth] {
            mins[depth] = cum[depth + 1];
        }
        if depth + 1 < d {
            depth += 1;
        } else {
            path[depth] += 1;
        }
    }
}

/// The envelope-based bounds of one node, computed in one pass.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnvelopeBounds {
    /// Rule (a): `Σ_{j>t} trace(W_j X_j)` with `X_t = P` and every available
    /// sensor reporting in every remaining slot.
    pub all_sensors: f64,
    /// Per-slot rule: `Σ_{j≥t} min_S trace(W_j f_S(X_j))` — each remaining
    /// slot's cost is at least the best single selection applied to the
    /// envelope (`P_j ⪰ X_j` ⇒ `f_S(P_j) ⪰ f_S(X_j)` for the `S` actually
    /// used, and that is at least the minimum over `S`). Always `≥ all_sensors`
    /// since `f_All(X_j) ⪯ f_S(X_j)`. When a depth table is given, the
    /// maximum over `h` of (first `h` per-slot terms + `G_{t+h}`), also valid
    /// because `X_{t+h} ⪰` the root envelope at depth `t+h`.
    pub per_slot: f64,
}

/// Scratch for [`envelope_bounds`].
pub struct EnvelopeScratch {
    x: Vec<f64>,
    next: Vec<f64>,
    tmp: Vec<f64>,
    prior: Vec<f64>,
}

impl EnvelopeScratch {
    /// Scratch for `n × n` covariances.
    pub fn new(n: usize) -> Self {
        EnvelopeScratch {
            x: vec![0.0; n * n],
            next: vec![0.0; n * n],
            tmp: vec![0.0; n * n],
            prior: vec![0.0; n * n],
        }
    }
}

/// Computes the envelope bounds of a node after `depth` slots with
/// covariance `p`. `per_slot` is only computed when asked (it costs `C`
/// steps per slot); `stop_above` lets the pass end early once a bound already
/// exceeds it (the returned values are then still valid lower bounds).
#[allow(clippy::too_many_arguments)]
pub fn envelope_bounds(
    problem: &Problem,
    ws: &mut CovWorkspace,
    scratch: &mut EnvelopeScratch,
    all: &[Vec<usize>],
    table: Option<&[f64]>,
    depth: usize,
    p: &[f64],
    per_slot: bool,
    stop_above: f64,
) -> EnvelopeBounds {
    let horizon = problem.horizon();
    scratch.x.copy_from_slice(p);
    let mut env_sum = 0.0;
    let mut slot_sum = 0.0;
    let mut best = table.map_or(0.0, |g| g[depth]);
    for j in depth..horizon {
        if per_slot {
            let mut m = f64::INFINITY;
            problem.predict_state(ws, j, &scratch.x, &mut scratch.prior);
            for sel in problem.choices(j) {
                let c = problem.update_state(ws, j, &scratch.prior, sel, &mut scratch.tmp);
                m = m.min(c);
            }
            slot_sum += m;
            if let Some(g) = table {
                best = best.max(slot_sum + g[j + 1]);
            }
        }
        env_sum += problem.step(ws, j, &scratch.x, &all[j], &mut scratch.next);
        std::mem::swap(&mut scratch.x, &mut scratch.next);
        if env_sum.max(best).max(slot_sum) > stop_above {
            break;
        }
    }
    EnvelopeBounds {
        all_sensors: env_sum,
        per_slot: if per_slot { best.max(slot_sum) } else { 0.0 },
    }
}

/// Scratch for [`lookahead_bound`].
pub struct LookaheadScratch {
    covs: Vec<f64>,
    priors: Vec<f64>,
    cum: Vec<f64>,
    path: Vec<usize>,
    run_max: Vec<f64>,
}

impl LookaheadScratch {
    /// Scratch for look-aheads of up to `d` slots on `n × n` covariances.
    pub fn new(n: usize, d: usize) -> Self {
        LookaheadScratch {
            covs: vec![0.0; (d + 1) * n * n],
            priors: vec![0.0; d.max(1) * n * n],
            cum: vec![0.0; d + 1],
            path: vec![0; d.max(1)],
            run_max: vec![0.0; d + 1],
        }
    }
}

/// Look-ahead rule: `min over h-slot sequences from P of (their cost +
/// G_{t+h})` with `h = min(d, K − t)`. Valid because every completion starts
/// with one of those sequences (exact cost from the node's own `P`) and then
/// has remaining cost at least `G_{t+h}` (its covariance is above the root
/// envelope); the same holds at every intermediate depth, so each branch
/// counts with the largest of its prefix-plus-table values. The result is the
/// minimum over a partition of all completions of valid bounds on each part,
/// hence valid. Branches whose value already exceeds `stop_above` (or the
/// best found) are not explored further: their value still enters the minimum.
#[allow(clippy::too_many_arguments)]
pub fn lookahead_bound(
    problem: &Problem,
    ws: &mut CovWorkspace,
    scratch: &mut LookaheadScratch,
    table: Option<&[f64]>,
    depth: usize,
    p: &[f64],
    d: usize,
    stop_above: f64,
) -> f64 {
    let horizon = problem.horizon();
    let h = d.min(horizon - depth);
    if h == 0 {
        return 0.0;
    }
    let nn = problem.n() * problem.n();
    let g = |j: usize| table.map_or(0.0, |g| g[j]);
    let LookaheadScratch {
        covs,
        priors,
        cum,
        path,
        run_max,
    } = scratch;
    covs[..nn].copy_from_slice(p);
    cum[0] = 0.0;
    run_max[0] = g(depth);
    for x in path.iter_mut().take(h) {
        *x = 0;
    }
    let mut best = f64::INFINITY;
    let mut level = 0usize;
    loop {
        let slot = depth + level;
        if path[level] >= problem.choices(slot).len() {
            if level == 0 {
                break;
            }
            path[level] = 0;
            level -= 1;
            path[level] += 1;
            continue;
        }
        let sel = &problem.choices(slot)[path[level]];
        let (head, tail) = covs.split_at_mut((level + 1) * nn);
        let prior = &mut priors[level * nn..(level + 1) * nn];
        if path[level] == 0 {
            // The first choice at this level since its covariance was written.
            problem.predict_state(ws, slot, &head[level * nn..], prior);
        }
        let c = problem.update_state(ws, slot, prior, sel, &mut tail[..nn]);
        cum[level + 1] = cum[level] + c;
        // Every completion through this prefix costs at least the prefix
        // plus the table at its depth, so the branch's bound is the largest
        // such value along its path.
        let partial = run_max[level].max(cum[level + 1] + g(slot + 1));
        run_max[level + 1] = partial;
        if level + 1 == h || partial > stop_above.min(best) {
            best = best.min(partial);
            path[level] += 1;
        } else {
            level += 1;
        }
    }
    best
}
