//! The relaxation's shared vocabulary, used by both backends in
//! [`super::solvers`]: what is relaxed ([`RelaxSpec`], [`Weight`]), how it is
//! solved ([`SolveSettings`], [`Solver`], [`KktSolver`]), the result
//! ([`Relaxation`] with its certified bound), and the data both backends
//! compute the same way (`Q⁻¹`, the slot Gram matrices `HᵀR⁻¹H`, the weight
//! factors `W_k = V_k V_kᵀ`, the presolved weights).
//!
//! The formulation and the proof that its optimum is a lower bound are in
//! [`super::solvers::sdp`]; the first-order method's proof that it reaches the
//! same optimum is in [`super::solvers::first_order`].

use super::certify::{self, Certificate, ConicData, Region};
use super::svec;
use super::RelaxError;
use crate::model::kalman::CovWorkspace;
use crate::model::problem::{Problem, Selection};
use crate::model::Objective;
use nalgebra::DMatrix;

/// Largest accepted condition number of `Q`: beyond it `Q⁻¹` spans more
/// orders of magnitude than Clarabel's default relative tolerances (1e-8)
/// resolve, so the solve would be "Solved" about a different problem.
pub const MAX_Q_CONDITION: f64 = 1e8;

/// Relative eigenvalue threshold below which a weight direction is dropped.
pub const WEIGHT_RANK_TOL: f64 = 1e-12;

/// Negative weight eigenvalues beyond `−WEIGHT_NEG_TOL·λ_max` are an error.
pub const WEIGHT_NEG_TOL: f64 = 1e-10;

/// What one weight `π_{i,k}` may do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Weight {
    /// A variable in `[lo, hi] ⊆ [0, 1]`.
    Free {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A constant.
    Fixed(f64),
}

/// Which slots to relax, from which covariance, with which weights free.
#[derive(Clone, Debug)]
pub struct RelaxSpec {
    /// 0-based slot of the first relaxed slot; the spec runs to the horizon.
    pub first_slot: usize,
    /// Covariance before `first_slot` (`P_0` for the whole horizon).
    pub p_start: DMatrix<f64>,
    /// `weights[j][i]`: sensor `i` at slot `first_slot + j`.
    pub weights: Vec<Vec<Weight>>,
    /// Keep fixed weights of available sensors as variables pinned by
    /// equality rows, instead of folding them into the constants (the
    /// default, smaller problem). Same optimum; lets tests reach the
    /// variable path with a known answer.
    pub keep_fixed_as_variables: bool,
    /// How the first-order method evaluates the recursion (the same `F`
    /// and `∇F` either way, up to rounding).
    pub update: Update,
}

/// How the first-order method updates the covariances
/// ([`super::solvers::low_rank`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Update {
    /// The low-rank update when `A` is diagonal and there are at most
    /// `n / 2` rows, the dense one otherwise.
    #[default]
    Auto,
    /// Dense `n × n` information matrices, any `A`.
    Dense,
    /// Woodbury, `O(n² R)` per slot; needs a diagonal `A` (an error
    /// otherwise).
    LowRank,
}

impl RelaxSpec {
    /// The whole horizon from `P_0`, every available weight free in `[0, 1]`.
    pub fn whole(problem: &Problem) -> RelaxSpec {
        RelaxSpec::tail(problem, 0, problem.p0().clone())
    }

    /// Slots `first_slot..K` from the covariance `p_start` before them.
    pub fn tail(problem: &Problem, first_slot: usize, p_start: DMatrix<f64>) -> RelaxSpec {
        let weights = (first_slot..problem.horizon())
            .map(|k| {
                (0..problem.n_sensors())
                    .map(|i| {
                        if problem.is_available(k, i) {
                            Weight::Free { lo: 0.0, hi: 1.0 }
                        } else {
                            Weight::Fixed(0.0)
                        }
                    })
                    .collect()
            })
            .collect();
        RelaxSpec {
            first_slot,
            p_start,
            weights,
            keep_fixed_as_variables: false,
            update: Update::Auto,
        }
    }

    /// Fixes slot `slot` (0-based, global) to the selection `sel`.
    pub fn fix(&mut self, slot: usize, sel: &[usize]) -> Result<(), RelaxError> {
        let row = slot
            .checked_sub(self.first_slot)
            .and_then(|j| self.weights.get_mut(j))
            .ok_or_else(|| {
                RelaxError::Spec(format!("slot {} is outside the relaxed slots", slot + 1))
            })?;
        for (i, w) in row.iter_mut().enumerate() {
            *w = Weight::Fixed(if sel.contains(&i) { 1.0 } else { 0.0 });
        }
        Ok(())
    }

    /// Number of slots.
    pub fn horizon(&self) -> usize {
        self.weights.len()
    }
}

/// Which method solves the relaxation (the same convex problem, the same
/// optimum; see [`super::first_order`] for why).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Solver {
    /// Clarabel for `n ≤ AUTO_FIRST_ORDER_ABOVE`, the first-order method
    /// above; with the measured threshold 0, the first-order method always.
    Auto,
    /// Clarabel's interior-point method on the SDP built here.
    Clarabel,
    /// Accelerated projected gradient on the weights alone
    /// ([`super::first_order`]), with a Frank–Wolfe certificate.
    FirstOrder,
}

/// Largest state dimension `n` that [`Solver::Auto`] hands to Clarabel:
/// none. Both methods solve the same relaxation, each to its own tolerance,
/// and the first-order method is the faster at every size measured, by a
/// factor that grows with `n`, for a bound at most `fo_rel_gap = 1e-6`
/// looser (`examples/relax_scaling.rs both N 40 reps=3`, random `n = N`
/// systems, `K = 40`, Clarabel with this file's defaults; wall seconds,
/// medians of 3, load average 6–7 on 2 cores):
///
/// | n = N      | Clarabel | first-order | first-order bound lower by |
/// |------------|----------|-------------|----------------------------|
/// | 2          | 0.010    | 0.001       | 7.2e-7 (relative)          |
/// | 3 (paper)  | 0.080    | 0.020       | 8.0e-7                     |
/// | 6          | 0.49     | 0.015       | 5.8e-7                     |
/// | 10         | 3.6      | 0.057       | 5.4e-7                     |
/// | 12         | 6.8      | 0.056       | 5.4e-7                     |
///
/// (and over 47 random problems, `n` 2–10, `K` 5–40: 34 s against 0.32 s,
/// the first-order method converging on every one). Clarabel stays what
/// [`Solver::Clarabel`] (`relaxed-sdp…`) runs: the interior-point reference
/// with the tighter certificate, and the second formulation the tests
/// check the first-order method against.
pub const AUTO_FIRST_ORDER_ABOVE: usize = 0;

/// The share of an incumbent's certified gap below which the first-order
/// method stops ([`SolveSettings::fo_incumbent`]).
pub const FO_INCUMBENT_SHARE: f64 = 0.005;

/// Solver settings for the relaxation.
#[derive(Clone, Debug)]
pub struct SolveSettings {
    /// Which method solves it.
    pub solver: Solver,
    /// Interior-point iteration limit (Clarabel).
    pub max_iter: u32,
    /// Wall-clock limit, seconds (both methods).
    pub time_limit: Option<f64>,
    /// Print Clarabel's iteration log, or the first-order progress.
    pub verbose: bool,
    /// First-order method: stop when `(F_best − LB) ≤ fo_rel_gap · F_best`.
    pub fo_rel_gap: f64,
    /// First-order method: iteration limit (the bound stays valid when it
    /// is hit, only looser).
    pub fo_max_iter: u32,
    /// First-order method: the cost of a known schedule (greedy's, for the
    /// relaxed scheduler). The run also stops, with status `IncumbentGap`,
    /// once `F_best − LB ≤ FO_INCUMBENT_SHARE · (incumbent − LB)`: the
    /// bound can then rise by at most that share of the certified gap of
    /// the incumbent, so more iterations cannot change the certificate
    /// materially. When the incumbent is about optimal and the relaxation
    /// tight, this never holds before `fo_rel_gap` does.
    pub fo_incumbent: Option<f64>,
    /// Clarabel's chordal decomposition of the PSD cones: `None` disables
    /// it, `Some(method)` merges cliques by `"clique_graph"` (Clarabel's
    /// default), `"parent_child"` or `"none"`.
    pub chordal: Option<&'static str>,
    /// Clarabel's sparse LDL factorisation of the KKT system.
    pub kkt: KktSolver,
    /// When Clarabel refines its KKT solves iteratively.
    pub refinement: Refinement,
}

/// Clarabel's iterative refinement of each KKT solve (a residual `K x − b`
/// and a correction per step, against the error its static regularisation
/// `ε = 1e-8` leaves in the factorisation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refinement {
    /// Clarabel's default: refine every solve.
    Always,
    /// No refinement; if the solve then ends in numerical trouble
    /// (`NumericalError`, `InsufficientProgress`, `AlmostSolved`), solve
    /// again with refinement, reusing the setup, within what is left of the
    /// time limit. A status is only ever `Solved` on Clarabel's own
    /// residual tests of the final iterate, so skipping refinement can cost
    /// iterations or that second attempt, never a wrong `Solved`; and the
    /// bound is certified from the dual independently anyway.
    Fallback,
    /// No refinement and no second attempt (for measurements and tests of
    /// what [`Refinement::Fallback`] catches).
    Never,
}

/// Clarabel's sparse LDL solver for its KKT systems
/// (`DefaultSettings::direct_solve_method`). Both are pure Rust and both
/// are always compiled in, so this is a run-time choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KktSolver {
    /// QDLDL: simplicial (column by column) LDLᵀ.
    Qdldl,
    /// faer's supernodal LDLᵀ (dense kernels on the supernodes).
    Faer,
    /// Clarabel's own rule: faer when the AMD ordering predicts at least 40
    /// flops per factor nonzero, QDLDL otherwise.
    Auto,
}

impl KktSolver {
    /// The name `DefaultSettings::direct_solve_method` takes.
    pub fn clarabel_name(self) -> &'static str {
        match self {
            KktSolver::Qdldl => "qdldl",
            KktSolver::Faer => "faer",
            KktSolver::Auto => "auto",
        }
    }
}

impl Default for SolveSettings {
    /// Clarabel's settings are its defaults except three, measured side by
    /// side with `examples/relax_scaling.rs sdp {paper | 10 40}
    /// kkt=qdldl,faer chordal=clique_graph,off refine=always,fallback reps=3`
    /// (one run each; at n = 20 two runs, `kkt=qdldl,faer
    /// chordal=clique_graph,off refine=always`, then `kkt=faer
    /// refine=always,fallback`). Wall seconds, medians of 3, CPU seconds in
    /// brackets; load average 5–8 on 2 cores:
    ///
    /// | setting          | paper         | n = N = 10  | n = N = 20  |
    /// |------------------|---------------|-------------|-------------|
    /// | qdldl, always    | 0.051 (0.03)  | 5.00 (3.33) | 205 (121)   |
    /// | faer, always     | 0.051 (0.03)  | 4.46 (2.93) | 80 (45)     |
    /// | faer, fallback   | 0.042 (0.03)  | 2.94 (2.00) | 48 (31)     |
    /// | same, chordal off| 0.027 (0.02)  | 4.02 (2.68) | 81 (49)¹    |
    ///
    /// (¹ with refinement always.) Hence `kkt: Faer` (1.1× faster than QDLDL
    /// at n = 10, 2.6× at n = 20, a tie on the paper; Clarabel's `auto`
    /// picks faer at n = 10 and 20 and QDLDL on the paper, after an AMD
    /// ordering of its own to decide), `refinement: Fallback` (1.5× at n = 10, 1.7× at n = 20, the
    /// same iterations and bounds; one problem in 967 scanned needed the
    /// second attempt, `tests/relax_trouble.rs`), and the chordal
    /// decomposition kept on (15 iterations instead of 18 at n = 10; off
    /// wins only on problems as small as the paper's, by milliseconds).
    fn default() -> Self {
        SolveSettings {
            solver: Solver::Auto,
            max_iter: 200,
            time_limit: None,
            verbose: false,
            fo_rel_gap: 1e-6,
            fo_max_iter: 20_000,
            fo_incumbent: None,
            chordal: Some("clique_graph"),
            kkt: KktSolver::Faer,
            refinement: Refinement::Fallback,
        }
    }
}

impl SolveSettings {
    /// The method that will run for `problem` (resolves [`Solver::Auto`]).
    pub fn solver_for(&self, problem: &Problem) -> Solver {
        match self.solver {
            Solver::Auto if problem.n() > AUTO_FIRST_ORDER_ABOVE => Solver::FirstOrder,
            Solver::Auto => Solver::Clarabel,
            other => other,
        }
    }
}

/// Dimensions of the conic problem, for reports and benchmarks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sizes {
    /// Variables (columns of `A`).
    pub variables: usize,
    /// Constraint rows.
    pub rows: usize,
    /// Nonzeros of `A`.
    pub nonzeros: usize,
    /// Orders of the PSD cones.
    pub psd_orders: Vec<usize>,
    /// Slots in the SDP (trailing zero-weight slots are left out).
    pub relaxed_slots: usize,
}

/// One relaxed slot's place in the variable vector.
#[derive(Clone, Debug)]
pub(super) struct SlotVars {
    /// `(sensor, variable)` of each free weight.
    pub(super) free: Vec<(usize, usize)>,
    /// `(sensor, variable, value)` of each fixed weight kept as a variable.
    pub(super) pinned: Vec<(usize, usize, f64)>,
    /// First variable of `svec(X_k)`.
    pub(super) x: usize,
    /// First variable of `svec(T_k)`.
    pub(super) t: usize,
    /// `V_k` (`n × r_k`), `W_k = V_k V_kᵀ`.
    pub(super) v: DMatrix<f64>,
}

/// A solved relaxation.
#[derive(Clone, Debug)]
pub struct Relaxation {
    /// First slot (0-based) of the spec that was solved.
    pub first_slot: usize,
    /// `weights[i][j]`: relaxed weight of sensor `i` at slot `first_slot + j`
    /// (fixed values as given, free ones clamped into their bounds, which
    /// interior-point iterates can miss by ~1e-9).
    pub weights: Vec<Vec<f64>>,
    /// `X_k` of the relaxed slots.
    pub information: Vec<DMatrix<f64>>,
    /// Clarabel's status name ("Solved", or "Trivial" when no slot has a
    /// nonzero weight and nothing was solved).
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Build + solve wall time, seconds.
    pub seconds: f64,
    /// Clarabel's primal objective.
    pub primal_objective: f64,
    /// Clarabel's dual objective.
    pub dual_objective: f64,
    /// Problem dimensions.
    pub sizes: Sizes,
    /// "clarabel" or "first-order".
    pub solver: &'static str,
    pub(super) p_start: DMatrix<f64>,
    pub(super) spec_weights: Vec<Vec<Weight>>,
    pub(super) vars: Vec<SlotVars>,
    pub(super) data: Option<ConicData>,
    pub(super) z: Vec<f64>,
    pub(super) info_upper: Vec<DMatrix<f64>>,
    /// The first-order method's certificate, when it solved this.
    pub(super) first_order: Option<Certificate>,
}

/// Every noise regime's `Q` checked and inverted, indexed like
/// [`Problem::regime_at`].
pub(super) fn q_inverse(problem: &Problem) -> Result<Vec<DMatrix<f64>>, RelaxError> {
    (0..problem.regime_count())
        .map(|r| q_inverse_of(problem.regime_q(r)))
        .collect()
}

/// The information the reports of slot `k` can carry, per sensor:
/// `G_{i,k} = q_{i,k} H̃_iᵀH̃_i` with the rows in force at `k` (noise changes)
/// and the delivery probability `q_{i,k} = 1 − p` (packet loss; see the
/// module doc for why scaling by `q` keeps the bound valid).
pub(super) fn slot_grams(
    problem: &Problem,
    first_slot: usize,
    len: usize,
) -> Result<Vec<Vec<DMatrix<f64>>>, RelaxError> {
    let n = problem.n();
    (first_slot..first_slot + len)
        .map(|k| {
            (0..problem.n_sensors())
                .map(|i| {
                    let mut g = DMatrix::<f64>::zeros(n, n);
                    for h in problem.rows_at(k).of(i) {
                        let h = nalgebra::DVectorView::from_slice(h, n);
                        g.ger(problem.delivery(k, i), &h, &h, 1.0);
                    }
                    let g = svec::symmetrised(&g);
                    if g.iter().any(|v| !v.is_finite()) {
                        return Err(RelaxError::BadData(
                            "a sensor's whitened rows H R^(-1/2) are not finite".into(),
                        ));
                    }
                    Ok(g)
                })
                .collect()
        })
        .collect()
}

/// The `N × K` weights of a solved relaxation: fixed weights as given, a
/// free weight from `value(j, i)` (the solver's variable, `None` when slot
/// `j` was not relaxed), clipped to its bounds; an unrelaxed slot (zero
/// objective weight from there on) spreads the remaining `s` evenly. Shared
/// by the SDP and the first-order solver.
pub(super) fn expand_weights(
    problem: &Problem,
    weights: &[Vec<Weight>],
    value: impl Fn(usize, usize) -> Option<f64>,
) -> Vec<Vec<f64>> {
    let s = problem.slots_per_step as f64;
    let mut out = vec![vec![0.0; weights.len()]; problem.n_sensors()];
    for (j, row) in weights.iter().enumerate() {
        let free_count = row
            .iter()
            .filter(|w| matches!(w, Weight::Free { .. }))
            .count();
        let fixed: f64 = row
            .iter()
            .map(|w| match w {
                Weight::Fixed(v) => *v,
                Weight::Free { .. } => 0.0,
            })
            .sum();
        for (i, w) in row.iter().enumerate() {
            out[i][j] = match *w {
                Weight::Fixed(v) => v,
                Weight::Free { lo, hi } => value(j, i)
                    .unwrap_or((s - fixed) / free_count as f64)
                    .clamp(lo, hi),
            };
        }
    }
    out
}

/// One `Q` checked and inverted.
fn q_inverse_of(q: &DMatrix<f64>) -> Result<DMatrix<f64>, RelaxError> {
    let q = svec::symmetrised(q);
    let (min, max) = svec::eig_range(&q)
        .ok_or_else(|| RelaxError::BadData("Q contains non-finite entries".into()))?;
    let why = if max <= 0.0 || min <= 0.0 {
        Some("singular or indefinite".to_string())
    } else if max / min > MAX_Q_CONDITION {
        Some(format!(
            "condition number {:.1e} > {MAX_Q_CONDITION:.0e}",
            max / min
        ))
    } else {
        None
    };
    if let Some(why) = why {
        return Err(RelaxError::BadQ {
            min,
            max,
            why,
            max_cond: MAX_Q_CONDITION,
        });
    }
    let inv = q
        .cholesky()
        .ok_or_else(|| RelaxError::BadQ {
            min,
            max,
            why: "Cholesky failed".into(),
            max_cond: MAX_Q_CONDITION,
        })?
        .inverse();
    Ok(svec::symmetrised(&inv))
}

/// `V` with `V Vᵀ = W` (dropping directions below the rank tolerance).
fn weight_factor(w: &DMatrix<f64>, slot: usize) -> Result<DMatrix<f64>, RelaxError> {
    let n = w.nrows();
    let eig = svec::eigen(w).ok_or_else(|| {
        RelaxError::BadData(format!(
            "objective weight W_{} contains non-finite entries",
            slot + 1
        ))
    })?;
    let max = eig.eigenvalues.iter().copied().fold(0.0f64, f64::max);
    let min = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if min < -WEIGHT_NEG_TOL * max.max(f64::MIN_POSITIVE) {
        return Err(RelaxError::IndefiniteWeight {
            slot: slot + 1,
            min,
            max,
        });
    }
    let keep: Vec<usize> = (0..n)
        .filter(|&j| eig.eigenvalues[j] > WEIGHT_RANK_TOL * max)
        .collect();
    Ok(DMatrix::from_fn(n, keep.len(), |r, c| {
        eig.eigenvectors[(r, keep[c])] * eig.eigenvalues[keep[c]].sqrt()
    }))
}

/// `V_k` of every slot of the spec.
pub(super) fn weight_factors(
    problem: &Problem,
    first: usize,
    count: usize,
) -> Result<Vec<DMatrix<f64>>, RelaxError> {
    let n = problem.n();
    match &problem.objective {
        Objective::Trace => Ok(vec![DMatrix::identity(n, n); count]),
        Objective::Weighted(w) => {
            let v = weight_factor(w, first)?;
            Ok(vec![v; count])
        }
        // The lqg objective reads the true error moment P̃, which follows the
        // filter's gains and is not bounded by the information recursion on P.
        o if o.needs_true_error() => Err(RelaxError::BadData(
            "the lqg objective (true error moment) has no SDP bound here; use --objective trace, \
             or a sliding/brute-force scheduler for lqg"
                .into(),
        )),
        o => {
            let ws = o
                .slot_weights()
                .expect("trace and weighted are matched above");
            (first..first + count)
                .map(|k| {
                    ws.get(k)
                        .ok_or_else(|| {
                            RelaxError::BadData(format!("no objective weight for slot {}", k + 1))
                        })
                        .and_then(|w| weight_factor(w, k))
                })
                .collect()
        }
    }
}

/// The weights of a spec after validation: free weights that the sum
/// constraint pins are fixed, so the solver never sees a cone without an
/// interior.
pub(super) fn presolve_weights(
    problem: &Problem,
    spec: &RelaxSpec,
) -> Result<Vec<Vec<Weight>>, RelaxError> {
    let s = problem.slots_per_step as f64;
    let tol = 1e-12;
    let mut out = spec.weights.clone();
    for (j, row) in out.iter_mut().enumerate() {
        let slot = spec.first_slot + j;
        if row.len() != problem.n_sensors() {
            return Err(RelaxError::Spec(format!(
                "slot {}: {} weights for {} sensors",
                slot + 1,
                row.len(),
                problem.n_sensors()
            )));
        }
        let (mut fixed, mut lo_sum, mut hi_sum) = (0.0, 0.0, 0.0);
        for (i, w) in row.iter().enumerate() {
            match *w {
                Weight::Fixed(v) => {
                    if !(0.0..=1.0).contains(&v) {
                        return Err(RelaxError::Spec(format!(
                            "slot {}: weight of S{} fixed to {v}, outside [0, 1]",
                            slot + 1,
                            i + 1
                        )));
                    }
                    if v != 0.0 && !problem.is_available(slot, i) {
                        return Err(RelaxError::Spec(format!(
                            "slot {}: S{} is unavailable but its weight is fixed to {v}",
                            slot + 1,
                            i + 1
                        )));
                    }
                    fixed += v;
                }
                Weight::Free { lo, hi } => {
                    if !(0.0 <= lo && lo < hi && hi <= 1.0) {
                        return Err(RelaxError::Spec(format!(
                            "slot {}: bounds [{lo}, {hi}] of S{} are not inside [0, 1]",
                            slot + 1,
                            i + 1
                        )));
                    }
                    if !problem.is_available(slot, i) {
                        return Err(RelaxError::Spec(format!(
                            "slot {}: S{} is unavailable but its weight is free",
                            slot + 1,
                            i + 1
                        )));
                    }
                    lo_sum += lo;
                    hi_sum += hi;
                }
            }
        }
        let rem = s - fixed;
        if rem < lo_sum - tol || rem > hi_sum + tol {
            return Err(RelaxError::Spec(format!(
                "slot {}: weights cannot sum to s = {s} (fixed {fixed}, free range [{lo_sum}, {hi_sum}])",
                slot + 1
            )));
        }
        let pin = if (rem - lo_sum).abs() <= tol {
            Some(true)
        } else if (rem - hi_sum).abs() <= tol {
            Some(false)
        } else {
            None
        };
        if let Some(at_lo) = pin {
            for w in row.iter_mut() {
                if let Weight::Free { lo, hi } = *w {
                    *w = Weight::Fixed(if at_lo { lo } else { hi });
                }
            }
        }
    }
    Ok(out)
}

/// The spec covers the horizon's tail and starts from a finite `n × n`.
pub(super) fn check_spec(problem: &Problem, spec: &RelaxSpec) -> Result<(), RelaxError> {
    let n = problem.n();
    if spec.first_slot + spec.horizon() != problem.horizon() || spec.horizon() == 0 {
        return Err(RelaxError::Spec(format!(
            "the spec covers slots {}..{} but the horizon is {}",
            spec.first_slot + 1,
            spec.first_slot + spec.horizon(),
            problem.horizon()
        )));
    }
    if spec.p_start.shape() != (n, n) || spec.p_start.iter().any(|v| !v.is_finite()) {
        return Err(RelaxError::BadData(
            "the starting covariance is not a finite n × n matrix".into(),
        ));
    }
    Ok(())
}

impl Relaxation {
    /// Covariance before the first relaxed slot.
    pub fn start_covariance(&self) -> &DMatrix<f64> {
        &self.p_start
    }

    /// Weights of slot `slot` (0-based, global), one per sensor.
    ///
    /// # Panics
    /// If `slot` is not one of the relaxed slots `first_slot..K`.
    pub fn slot_weights(&self, slot: usize) -> Vec<f64> {
        let j = slot
            .checked_sub(self.first_slot)
            .expect("slot_weights: slot before the relaxation's first slot");
        self.weights.iter().map(|row| row[j]).collect()
    }

    /// A lower bound on the objective of every schedule the spec admits,
    /// safe against the solver's tolerances (see the module doc).
    /// `incumbent` is any such schedule for slots `first_slot..K`; its cost
    /// bounds the optimum's and so the region the residual is charged over.
    pub fn certified_bound(
        &self,
        problem: &Problem,
        incumbent: &[Selection],
    ) -> Result<Certificate, RelaxError> {
        if incumbent.len() != self.spec_weights.len() {
            return Err(RelaxError::Spec(format!(
                "the incumbent has {} slots, the relaxation {}",
                incumbent.len(),
                self.spec_weights.len()
            )));
        }
        for (j, (sel, row)) in incumbent.iter().zip(&self.spec_weights).enumerate() {
            for (i, w) in row.iter().enumerate() {
                let v = if sel.contains(&i) { 1.0 } else { 0.0 };
                let ok = match *w {
                    Weight::Fixed(f) => f == v,
                    Weight::Free { lo, hi } => lo <= v && v <= hi,
                };
                if !ok {
                    return Err(RelaxError::Spec(format!(
                        "the incumbent disagrees with the relaxation's weights at slot {}",
                        self.first_slot + j + 1
                    )));
                }
            }
        }
        if let Some(cert) = &self.first_order {
            return Ok(cert.clone());
        }
        let Some(data) = &self.data else {
            // Nothing was solved: every weight of every relaxed slot is zero.
            return Ok(Certificate {
                bound: 0.0,
                dual_objective: 0.0,
                residual_term: 0.0,
                fp_slack: 0.0,
                residual_inf: 0.0,
                max_shift: 0.0,
            });
        };
        // Cost of the incumbent in the factored weights, Σ trace(Vᵀ P V).
        let n = problem.n();
        let mut ws = CovWorkspace::new(n);
        let mut p = svec::symmetrised(&self.p_start).as_slice().to_vec();
        let mut next = vec![0.0; n * n];
        let mut budget = 0.0;
        for (j, sel) in incumbent.iter().enumerate().take(self.vars.len()) {
            problem.step(&mut ws, self.first_slot + j, &p, sel, &mut next);
            std::mem::swap(&mut p, &mut next);
            let pm = DMatrix::from_column_slice(n, n, &p);
            let v = &self.vars[j].v;
            budget += (v.transpose() * pm * v).trace();
        }
        let budget = budget * (1.0 + 1e-9) + f64::MIN_POSITIVE;
        let mut region = Vec::new();
        for (j, sv) in self.vars.iter().enumerate() {
            for &(i, var) in &sv.free {
                let Weight::Free { lo, hi } = self.spec_weights[j][i] else {
                    continue;
                };
                region.push(Region::Interval { var, lo, hi });
            }
            for &(_, var, v) in &sv.pinned {
                region.push(Region::Interval { var, lo: v, hi: v });
            }
            region.push(Region::PsdBelow {
                start: sv.x,
                upper: self.info_upper[j].clone(),
            });
        }
        region.push(Region::TraceBudget {
            blocks: self.vars.iter().map(|sv| (sv.t, sv.v.ncols())).collect(),
            budget,
        });
        certify::certify(data, &self.z, &region)
    }
}
