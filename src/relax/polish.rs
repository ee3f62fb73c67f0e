//! Exact-cost local search: improve a schedule by single-slot replacements
//! and two-slot swaps, judged by the true `Σ_k trace(W_k P_k)` (Eq. trace).
//!
//! Moves, scanned in a fixed order (slot by slot, choices in
//! [`Problem::choices`] order, swap partners left to right):
//!
//! * **replace** — slot `k` takes another admissible selection;
//! * **swap** — slots `k < l` exchange their selections, when each is
//!   admissible in the other slot.
//!
//! First improvement: a move is taken as soon as it lowers the cost by more
//! than a relative `1e-12` (so round-off cannot make it cycle), and the scan
//! continues from there; passes repeat until one finds nothing or
//! `max_passes` is reached. Deterministic. A move at slot `k` is evaluated
//! from the cached `P_{k−1}` and abandoned as soon as its partial sum
//! exceeds the incumbent (slot costs are nonnegative for `W_k ⪰ 0`). It
//! works on the planning state of any objective (`[P, P̃]` for lqg).
//!
//! With a symmetric, non-diagonal `A` (ieee33's stylised feeder) the moves
//! are judged in `A`'s eigenbasis ([`Problem::in_eigenbasis`]), where a step
//! predicts in `O(n²)` rather than `O(n³)`: at n = 32 the dense prediction
//! was about three quarters of a step. The costs there agree with the
//! problem's own to about `1e-15` relative, far below the `1e-12` a move
//! must gain, so the same moves are taken unless a move's gain falls within
//! that rounding of the threshold; the costs reported are recomputed in the
//! problem's coordinates.
//!
//! It needs no relaxation and polishes any schedule; it lives here because
//! the relaxed schedulers are its users.

use crate::model::kalman::CovWorkspace;
use crate::model::problem::{Problem, Selection};

/// The polished schedule and the work done.
#[derive(Clone, Debug)]
pub struct Polished {
    /// The schedule.
    pub slots: Vec<Selection>,
    /// Its exact cost.
    pub cost: f64,
    /// Cost of the starting schedule.
    pub start_cost: f64,
    /// Passes over all moves.
    pub passes: usize,
    /// Replacements taken.
    pub replaces: usize,
    /// Swaps taken.
    pub swaps: usize,
    /// The deadline of [`polish_until`] ended it before a pass found nothing.
    pub stopped: bool,
    /// The step budget of [`polish_until`] ended it before a pass found
    /// nothing.
    pub out_of_steps: bool,
    /// Covariance steps the search evaluated (in the eigenbasis, when it
    /// ran there: the two costs recomputed for the report are not counted).
    pub steps: u64,
}

/// Cached planning states `P_0..P_K` (`[P, P̃]` for the lqg objective) and
/// cumulative costs of the incumbent.
struct Trail {
    /// Length of one planning state.
    nn: usize,
    covs: Vec<f64>,
    cum: Vec<f64>,
    ws: CovWorkspace,
    scratch: [Vec<f64>; 2],
    steps: u64,
}

impl Trail {
    fn new(problem: &Problem) -> Trail {
        let n = problem.n();
        let nn = problem.state_len();
        let horizon = problem.horizon();
        let mut covs = vec![0.0; (horizon + 1) * nn];
        covs[..nn].copy_from_slice(&problem.initial_state());
        Trail {
            nn,
            covs,
            cum: vec![0.0; horizon + 1],
            ws: CovWorkspace::new(n),
            scratch: [vec![0.0; nn], vec![0.0; nn]],
            steps: 0,
        }
    }

    /// Recomputes the caches from slot `from` on.
    fn refresh(&mut self, problem: &Problem, slots: &[Selection], from: usize) {
        let nn = self.nn;
        for (k, sel) in slots.iter().enumerate().skip(from) {
            let (head, tail) = self.covs.split_at_mut((k + 1) * nn);
            let c = problem.step(&mut self.ws, k, &head[k * nn..], sel, &mut tail[..nn]);
            self.cum[k + 1] = self.cum[k] + c;
            self.steps += 1;
        }
    }

    fn total(&self) -> f64 {
        *self.cum.last().expect("K + 1 entries")
    }

    /// Cost of `slots` with `alt(k)` overriding some selections, evaluated
    /// from slot `from`; `None` once the partial sum reaches `limit`.
    fn evaluate<'a>(
        &mut self,
        problem: &Problem,
        slots: &'a [Selection],
        from: usize,
        alt: impl Fn(usize) -> Option<&'a Selection>,
        limit: f64,
    ) -> Option<f64> {
        let nn = self.nn;
        let [a, b] = &mut self.scratch;
        a.copy_from_slice(&self.covs[from * nn..(from + 1) * nn]);
        let mut cost = self.cum[from];
        for (k, own) in slots.iter().enumerate().skip(from) {
            let sel = alt(k).unwrap_or(own);
            cost += problem.step(&mut self.ws, k, a, sel, b);
            self.steps += 1;
            std::mem::swap(a, b);
            if cost >= limit {
                return None;
            }
        }
        Some(cost)
    }
}

/// Whether every sensor of `sel` may report at `slot`.
fn admissible(problem: &Problem, slot: usize, sel: &[usize]) -> bool {
    sel.iter().all(|&i| problem.is_available(slot, i))
}

/// Local search from `slots` (which must be admissible).
pub fn polish(problem: &Problem, slots: Vec<Selection>, max_passes: usize) -> Polished {
    polish_until(problem, slots, max_passes, None, None)
}

/// [`polish`], stopped at `deadline` (checked before each move; the schedule
/// is then the best found so far, `Polished::stopped` says so). On a feeder
/// of a hundred states a pass of swaps costs `K²` partial re-evaluations, so
/// a scheduler with a time limit passes one. Only a deadline makes the
/// result depend on the clock; `max_steps` (covariance steps, checked
/// before each move like the deadline) bounds the work deterministically.
pub fn polish_until(
    problem: &Problem,
    slots: Vec<Selection>,
    max_passes: usize,
    deadline: Option<std::time::Instant>,
    max_steps: Option<u64>,
) -> Polished {
    let past = || deadline.is_some_and(|d| std::time::Instant::now() >= d);
    let mut stopped = false;
    let mut out_of_steps = false;
    let horizon = problem.horizon();
    let mut slots = slots;
    let rotated = problem.in_eigenbasis();
    let judge = rotated.as_ref().unwrap_or(problem);
    let mut trail = Trail::new(judge);
    trail.refresh(judge, &slots, 0);
    let start_cost = match rotated {
        Some(_) => problem.cost_of(&slots),
        None => trail.total(),
    };
    let (mut passes, mut replaces, mut swaps) = (0, 0, 0);
    let threshold = |cost: f64| cost - 1e-12 * cost.abs();
    while passes < max_passes {
        passes += 1;
        let mut improved = false;
        'scan: for k in 0..horizon {
            for cand in problem.choices(k) {
                if past() {
                    stopped = true;
                    break 'scan;
                }
                if max_steps.is_some_and(|m| trail.steps >= m) {
                    out_of_steps = true;
                    break 'scan;
                }
                if *cand == slots[k] {
                    continue;
                }
                let limit = threshold(trail.total());
                let found = trail.evaluate(judge, &slots, k, |j| (j == k).then_some(cand), limit);
                if found.is_some() {
                    slots[k] = cand.clone();
                    trail.refresh(judge, &slots, k);
                    replaces += 1;
                    improved = true;
                }
            }
            for l in k + 1..horizon {
                if past() {
                    stopped = true;
                    break 'scan;
                }
                if max_steps.is_some_and(|m| trail.steps >= m) {
                    out_of_steps = true;
                    break 'scan;
                }
                if slots[k] == slots[l]
                    || !admissible(problem, k, &slots[l])
                    || !admissible(problem, l, &slots[k])
                {
                    continue;
                }
                let limit = threshold(trail.total());
                let (sk, sl) = (slots[k].clone(), slots[l].clone());
                let found = trail.evaluate(
                    judge,
                    &slots,
                    k,
                    |j| {
                        if j == k {
                            Some(&sl)
                        } else if j == l {
                            Some(&sk)
                        } else {
                            None
                        }
                    },
                    limit,
                );
                if found.is_some() {
                    slots.swap(k, l);
                    trail.refresh(judge, &slots, k);
                    swaps += 1;
                    improved = true;
                }
            }
        }
        if !improved || stopped || out_of_steps {
            break;
        }
    }
    let cost = match rotated {
        Some(_) => problem.cost_of(&slots),
        None => trail.total(),
    };
    Polished {
        stopped,
        out_of_steps,
        cost,
        slots,
        start_cost,
        passes,
        replaces,
        swaps,
        steps: trail.steps,
    }
}
