//! The whole-horizon SDP relaxation of the schedule, in information form
//! (after Mo, Ambrosino & Sinopoli 2011), built directly as Clarabel's
//! `s = b − Ax ∈ K` in CSC form, solved, and certified as a lower bound.
//!
//! [`solve`] runs Clarabel, or — per [`SolveSettings::solver`], by default
//! for every `n >` [`AUTO_FIRST_ORDER_ABOVE`] (`= 0`, measured there) —
//! hands the same relaxation to
//! [`super::first_order`], which minimises it over the weights alone (same
//! optimum, proof there) at `O(K n³)` per iteration: Clarabel's KKT systems
//! grow with the `2n`-order cones and take minutes per iteration at
//! `n = 33`.
//!
//! # Formulation
//!
//! Slots `k = 1..K` of a [`RelaxSpec`] (the whole horizon, or a tail of it
//! starting from a known covariance `P_start`, for receding re-solves).
//! With `G_i = H̃_iᵀH̃_i = H_iᵀR_i⁻¹H_i` (whitened rows) and
//! `S_k = Σ_i π_{i,k} G_i`, the variables of slot `k` are
//!
//! * `π_{i,k} ∈ [0, 1]` for the sensors not fixed by the spec, with
//!   `Σ_i π_{i,k} = s` (`slots_per_step`); unavailable sensors are fixed to 0
//!   and are not variables at all;
//! * `X_k` (symmetric `n × n`, `svec`), the information matrix ≈ `P_k⁻¹`;
//! * `T_k` (symmetric `r_k × r_k`, `svec`), the epigraph of the slot cost,
//!   where `W_k = V_k V_kᵀ` with `V_k` `n × r_k` (`V_k = I`, `r_k = n` for
//!   the trace objective).
//!
//! and the cones are
//!
//! ```text
//!   k = 1:    (A P_start Aᵀ + Q)⁻¹ + S_1 − X_1  ⪰ 0                         order n
//!   k ≥ 2:    [ X_{k−1} + AᵀQ⁻¹A    AᵀQ⁻¹           ]
//!             [ Q⁻¹A                Q⁻¹ + S_k − X_k ]  ⪰ 0                  order 2n
//!   all k:    [ T_k    V_kᵀ ]
//!             [ V_k    X_k  ]  ⪰ 0      (⟺ T_k ⪰ V_kᵀ X_k⁻¹ V_k)            order r_k + n
//!   minimise  Σ_k trace(T_k)            (= Σ_k trace(W_k X_k⁻¹) at the optimum)
//! ```
//!
//! The `k ≥ 2` block is the Riccati step `X_k ⪯ (A X_{k−1}⁻¹ Aᵀ + Q)⁻¹ + S_k`
//! after Woodbury, `(A X⁻¹Aᵀ + Q)⁻¹ = Q⁻¹ − Q⁻¹A(X + AᵀQ⁻¹A)⁻¹AᵀQ⁻¹`, and a
//! Schur complement. The first slot uses the constant prior information
//! `(A P_start Aᵀ + Q)⁻¹` instead of `X_0 = P_0⁻¹`, so `P_0` may be singular.
//! With `V = I` the epigraph is the brief's `[[T, I], [I, X]]`; factoring `W`
//! keeps `T_k` bounded when `W_k` is singular (the LQG weights are) and is
//! the same optimum, `trace(W X⁻¹)`, when `W ≻ 0`. Slots after the last one
//! with `W_k ≠ 0` cannot change the objective and are left out.
//!
//! Sizes per relaxed slot: `N_free + n(n+1)` variables
//! (`n(n+1)/2` for `X`, `r(r+1)/2 ≤ n(n+1)/2` for `T`), one equality, two
//! bounds per free weight, and PSD cones of orders `2n` (`n` at `k = 1`) and
//! `r_k + n`.
//!
//! # Why the optimum is a lower bound
//!
//! Let `σ` be any admissible schedule (0/1 weights, `s` per slot, available
//! sensors only) and `P_k` its covariances (Eq. evolve). `Q ≻ 0` makes every
//! `P_k ≻ 0`; put `J_k = P_k⁻¹`. Then `J_1 = (A P_start Aᵀ + Q)⁻¹ + S_1` and
//! `J_k = f_k(J_{k−1})` with `f_k(X) = (A X⁻¹Aᵀ + Q)⁻¹ + S_k`, so
//! `(π = σ, X_k = J_k, T_k = V_kᵀP_kV_k)` satisfies every cone with equality
//! in the Schur complements and has objective `Σ_k trace(W_k P_k)` — the
//! cost of `σ`. The relaxed optimum is a minimum over a set containing these
//! points, hence `≤` the cost of every schedule, in particular the optimum.
//!
//! It is also tight for 0/1 weights: `f_k` is monotone (`X ⪯ Y ⇒ f_k(X) ⪯
//! f_k(Y)`) and concave, so by induction every feasible `X_k ⪯ J_k`, hence
//! `T_k ⪰ V_kᵀX_k⁻¹V_k ⪰ V_kᵀP_kV_k` and `trace(T_k) ≥ trace(W_k P_k)`: with
//! `π` fixed to a schedule the SDP returns exactly its cost (tested).
//!
//! # Scripted events
//!
//! Outages fix `π_{i,k} = 0`. A noise change makes `Q` and `G_i` slot
//! dependent (`Q_k`, `G_{i,k}`, the values in force at slot `k`); the proof
//! above holds slot by slot. Packet loss with delivery probability `q` is
//! planned on the expected row update `(1 − q)P + q(P⁻¹ + hhᵀ)⁻¹`; the
//! relaxation uses `q hhᵀ` instead of `hhᵀ`. Matrix inversion is operator
//! convex, so `(P⁻¹ + q hhᵀ)⁻¹ = ((1 − q)P⁻¹ + q(P⁻¹ + hhᵀ))⁻¹ ⪯ (1 − q)P +
//! q(P⁻¹ + hhᵀ)⁻¹`; with monotonicity, by induction over rows and slots, the
//! information-form covariance of a 0/1 schedule lies below its planned
//! covariance, so the relaxed optimum is still a lower bound on every
//! schedule's planned cost (no longer tight: equality needs `q ∈ {0, 1}`).
//!
//! # How the reported bound is made safe
//!
//! A bound is reported only when Clarabel's status is `Solved`. Even then
//! the primal objective may exceed the optimum by the gap tolerance, and the
//! dual objective is a bound only for an exactly dual-feasible `z`. So the
//! bound is recomputed by [`super::certify`]: `z` is moved into the dual
//! cone, the residual `r = Aᵀz̃ + c` is recomputed, and its worst effect
//! `min rᵀx` is charged over a region known to contain the optimal
//! schedule's point: `π` in its bounds, `0 ⪯ X_k ⪯ (P_k^all)⁻¹` (`P^all`:
//! every sensor at every slot, the smallest covariance any schedule
//! reaches), `T_k ⪰ 0` with `Σ trace(T_k) ≤` the cost of a known schedule
//! (the optimum costs no more). [`Relaxation::certified_bound`] takes that
//! schedule.
//!
//! Weights: eigen-directions of `W_k` below `WEIGHT_RANK_TOL·λ_max` are
//! dropped. Dropping small positive ones only lowers the bound; negative ones
//! down to `−WEIGHT_NEG_TOL·λ_max` (`1e-10`: rounding in the LQG weights
//! `Γ_k = Lᵀ S L`, which are PSD in exact arithmetic) are clipped to zero —
//! the one approximation in the bound, of that relative size; anything more
//! negative is an error ([`RelaxError::IndefiniteWeight`]).
//!
//! Floating point: the bound is safe against the solver's tolerances and
//! against rounding in its own evaluation; the model data (`Q⁻¹`,
//! `(A P Aᵀ + Q)⁻¹`, `HᵀR⁻¹H`) enter as computed, with relative errors of
//! order `κ·ε`, the same order as in the cost evaluation `Problem::cost_of`
//! it is compared with.

use super::certify::{self, Certificate, ConicData, Region};
use super::svec;
use super::RelaxError;
use crate::kalman::CovWorkspace;
use crate::model::Objective;
use crate::problem::{Problem, Selection};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    SupportedConeT::{NonnegativeConeT, PSDTriangleConeT, ZeroConeT},
};
use nalgebra::DMatrix;
use std::time::Instant;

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
    free: Vec<(usize, usize)>,
    /// `(sensor, variable, value)` of each fixed weight kept as a variable.
    pinned: Vec<(usize, usize, f64)>,
    /// First variable of `svec(X_k)`.
    x: usize,
    /// First variable of `svec(T_k)`.
    t: usize,
    /// `V_k` (`n × r_k`), `W_k = V_k V_kᵀ`.
    v: DMatrix<f64>,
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

/// Column lists, right-hand side and cones, appended row block by row block.
struct Builder {
    cols: Vec<Vec<(usize, f64)>>,
    b: Vec<f64>,
    c: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Builder {
    fn vars(&mut self, count: usize) -> usize {
        let first = self.cols.len();
        self.cols.resize(first + count, Vec::new());
        self.c.resize(first + count, 0.0);
        first
    }

    fn row(&mut self, b: f64) -> usize {
        self.b.push(b);
        self.b.len() - 1
    }

    fn a(&mut self, row: usize, var: usize, v: f64) {
        if v != 0.0 {
            self.cols[var].push((row, v));
        }
    }

    /// Opens a PSD cone of order `d`; returns its first row.
    fn psd(&mut self, d: usize) -> usize {
        let row0 = self.b.len();
        self.b.resize(row0 + svec::len(d), 0.0);
        // An order-1 "PSD cone" is a nonnegative scalar.
        self.cones.push(if d == 1 {
            NonnegativeConeT(1)
        } else {
            PSDTriangleConeT(d)
        });
        row0
    }

    /// `M[off + ·, off + ·] += sign·smat(x[var0 ..])`: `svec` coordinates
    /// map to `svec` coordinates one to one, so the coefficient is `±1`.
    fn var_block(&mut self, row0: usize, off: usize, var0: usize, d: usize, sign: f64) {
        for c in 0..d {
            for r in 0..=c {
                self.a(
                    row0 + svec::index(off + r, off + c),
                    var0 + svec::index(r, c),
                    -sign,
                );
            }
        }
    }

    /// `M[off + ·, off + ·] += coef·m` (symmetric `m`).
    fn const_block(&mut self, row0: usize, off: usize, m: &DMatrix<f64>, coef: f64) {
        for c in 0..m.ncols() {
            for r in 0..=c {
                self.b[row0 + svec::index(off + r, off + c)] +=
                    coef * m[(r, c)] * svec::scale(r, c);
            }
        }
    }

    /// The upper off-diagonal block `M[ro + a, co + c] = m[a, c]`
    /// (`ro + m.nrows() ≤ co`, so every entry is strictly upper).
    fn const_offdiag(&mut self, row0: usize, ro: usize, co: usize, m: &DMatrix<f64>) {
        for a in 0..m.nrows() {
            for c in 0..m.ncols() {
                self.b[row0 + svec::index(ro + a, co + c)] += m[(a, c)] * std::f64::consts::SQRT_2;
            }
        }
    }

    /// `M[off + ·, off + ·] += x_var·g`.
    fn var_times(&mut self, row0: usize, off: usize, var: usize, g: &DMatrix<f64>) {
        for c in 0..g.ncols() {
            for r in 0..=c {
                self.a(
                    row0 + svec::index(off + r, off + c),
                    var,
                    -g[(r, c)] * svec::scale(r, c),
                );
            }
        }
    }

    fn csc(mut self) -> (CscMatrix<f64>, Vec<f64>, Vec<f64>, Vec<SupportedConeT<f64>>) {
        let m = self.b.len();
        let n = self.cols.len();
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for col in &mut self.cols {
            col.sort_by_key(|&(r, _)| r);
            let mut last: Option<usize> = None;
            for &(r, v) in col.iter() {
                if last == Some(r) {
                    *nzval.last_mut().expect("a previous entry exists") += v;
                } else {
                    rowval.push(r);
                    nzval.push(v);
                    last = Some(r);
                }
            }
            colptr.push(rowval.len());
        }
        (
            CscMatrix::new(m, n, colptr, rowval, nzval),
            self.b,
            self.c,
            self.cones,
        )
    }
}

/// `P^all_k`: every sensor at every slot of the spec, the smallest
/// covariance any schedule can reach (Eq. evolve is monotone).
fn all_sensor_covariances(problem: &Problem, spec: &RelaxSpec, count: usize) -> Vec<DMatrix<f64>> {
    let n = problem.n();
    let all: Selection = (0..problem.n_sensors()).collect();
    let mut ws = CovWorkspace::new(n);
    let mut p = svec::symmetrised(&spec.p_start).as_slice().to_vec();
    let mut out = vec![0.0; n * n];
    (0..count)
        .map(|j| {
            problem.step(&mut ws, spec.first_slot + j, &p, &all, &mut out);
            std::mem::swap(&mut p, &mut out);
            DMatrix::from_column_slice(n, n, &p)
        })
        .collect()
}

/// What to try after a status other than `Solved`.
fn advice(status: SolverStatus) -> &'static str {
    match status {
        SolverStatus::MaxIterations => {
            "Try a shorter horizon, or rescale the states so Q, P0 and R span fewer orders of magnitude."
        }
        SolverStatus::MaxTime => "Raise --time-limit, or shorten the horizon.",
        SolverStatus::AlmostSolved
        | SolverStatus::NumericalError
        | SolverStatus::InsufficientProgress => {
            "The SDP is badly scaled: rescale the states (units) so Q, P0 and the sensor \
             information HᵀR⁻¹H span fewer orders of magnitude, or shorten the horizon."
        }
        SolverStatus::PrimalInfeasible
        | SolverStatus::DualInfeasible
        | SolverStatus::AlmostPrimalInfeasible
        | SolverStatus::AlmostDualInfeasible => {
            "The relaxation is feasible and bounded by construction, so this is numerical \
             trouble or a bug: please report it with the scenario."
        }
        _ => "Please report it with the scenario.",
    }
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

/// Builds the SDP of `spec` and solves it with Clarabel (or, when
/// `settings.solver` says so, hands it to [`super::first_order::solve`]).
pub fn solve(
    problem: &Problem,
    spec: &RelaxSpec,
    settings: &SolveSettings,
) -> Result<Relaxation, RelaxError> {
    if settings.solver_for(problem) == Solver::FirstOrder {
        return super::first_order::solve(problem, spec, settings);
    }
    let start = Instant::now();
    let n = problem.n();
    let n_sensors = problem.n_sensors();
    check_spec(problem, spec)?;
    let weights = presolve_weights(problem, spec)?;
    let q_invs = q_inverse(problem)?;
    let factors = weight_factors(problem, spec.first_slot, spec.horizon())?;
    // Slots after the last nonzero weight cannot change the objective.
    let relaxed = factors
        .iter()
        .rposition(|v| v.ncols() > 0)
        .map_or(0, |j| j + 1);

    let a = &problem.model.a;
    let prior = svec::symmetrised(&(a * svec::symmetrised(&spec.p_start) * a.transpose()))
        + svec::symmetrised(problem.q_at(spec.first_slot));
    let prior_info = prior
        .cholesky()
        .ok_or_else(|| RelaxError::BadData("A P_start Aᵀ + Q is not positive definite".into()))?
        .inverse();
    let prior_info = svec::symmetrised(&prior_info);
    let grams = slot_grams(problem, spec.first_slot, relaxed)?;

    let mut bld = Builder {
        cols: Vec::new(),
        b: Vec::new(),
        c: Vec::new(),
        cones: Vec::new(),
    };
    let nv = svec::len(n);
    let mut vars = Vec::with_capacity(relaxed);
    for (j, v) in factors.iter().take(relaxed).enumerate() {
        let free: Vec<(usize, usize)> = (0..n_sensors)
            .filter(|&i| matches!(weights[j][i], Weight::Free { .. }))
            .map(|i| (i, bld.vars(1)))
            .collect();
        let pinned: Vec<(usize, usize, f64)> = (0..n_sensors)
            .filter_map(|i| match weights[j][i] {
                Weight::Fixed(v)
                    if spec.keep_fixed_as_variables
                        && problem.is_available(spec.first_slot + j, i) =>
                {
                    Some((i, bld.vars(1), v))
                }
                _ => None,
            })
            .collect();
        let x = bld.vars(nv);
        let r = v.ncols();
        let t = bld.vars(svec::len(r));
        for d in 0..r {
            bld.c[t + svec::index(d, d)] = 1.0;
        }
        vars.push(SlotVars {
            free,
            pinned,
            x,
            t,
            v: v.clone(),
        });
    }

    // Σ_i π_{i,k} = s: s_row = b − Σ π = 0, constants folded into b;
    // then π = v for the pinned weights.
    let s = problem.slots_per_step as f64;
    let mut zero_rows = 0;
    for (j, sv) in vars.iter().enumerate() {
        // Without free weights the pinned rows already imply the sum, and a
        // dependent equality would only trouble the KKT factorisation.
        if sv.free.is_empty() {
            continue;
        }
        let folded: f64 = weights[j]
            .iter()
            .map(|w| match w {
                Weight::Fixed(v) => *v,
                Weight::Free { .. } => 0.0,
            })
            .sum::<f64>()
            - sv.pinned.iter().map(|&(_, _, v)| v).sum::<f64>();
        let row = bld.row(s - folded);
        for &(_, var) in &sv.free {
            bld.a(row, var, 1.0);
        }
        for &(_, var, _) in &sv.pinned {
            bld.a(row, var, 1.0);
        }
        zero_rows += 1;
    }
    for sv in &vars {
        for &(_, var, v) in &sv.pinned {
            let row = bld.row(v);
            bld.a(row, var, 1.0);
            zero_rows += 1;
        }
    }
    if zero_rows > 0 {
        bld.cones.push(ZeroConeT(zero_rows));
    }
    // lo ≤ π ≤ hi; the upper bound only where the sum does not imply it.
    let mut nonneg_rows = 0;
    for (j, sv) in vars.iter().enumerate() {
        let fixed: f64 = weights[j]
            .iter()
            .map(|w| match w {
                Weight::Fixed(v) => *v,
                Weight::Free { .. } => 0.0,
            })
            .sum();
        let lo_sum: f64 = sv
            .free
            .iter()
            .map(|&(i, _)| match weights[j][i] {
                Weight::Free { lo, .. } => lo,
                Weight::Fixed(_) => 0.0,
            })
            .sum();
        for &(i, var) in &sv.free {
            let Weight::Free { lo, hi } = weights[j][i] else {
                continue;
            };
            let row = bld.row(-lo);
            bld.a(row, var, -1.0);
            nonneg_rows += 1;
            let implied = s - fixed - (lo_sum - lo);
            if hi < implied {
                let row = bld.row(hi);
                bld.a(row, var, 1.0);
                nonneg_rows += 1;
            }
        }
    }
    if nonneg_rows > 0 {
        bld.cones.push(NonnegativeConeT(nonneg_rows));
    }
    // The dynamics and epigraph cones, slot by slot.
    for (j, sv) in vars.iter().enumerate() {
        let gram = &grams[j];
        let fixed_s = weights[j]
            .iter()
            .enumerate()
            .filter_map(|(i, w)| match *w {
                Weight::Fixed(v) if v != 0.0 && !sv.pinned.iter().any(|p| p.0 == i) => {
                    Some(&gram[i] * v)
                }
                _ => None,
            })
            .fold(DMatrix::zeros(n, n), |acc, g| acc + g);
        let weighted: Vec<(usize, usize)> = sv
            .free
            .iter()
            .copied()
            .chain(sv.pinned.iter().map(|&(i, var, _)| (i, var)))
            .collect();
        if j == 0 {
            // (A P_start Aᵀ + Q)⁻¹ + S_1 − X_1 ⪰ 0.
            let row0 = bld.psd(n);
            bld.const_block(row0, 0, &(&prior_info + &fixed_s), 1.0);
            for &(i, var) in &weighted {
                bld.var_times(row0, 0, var, &gram[i]);
            }
            bld.var_block(row0, 0, sv.x, n, -1.0);
        } else {
            let q_inv = &q_invs[problem.regime_at(spec.first_slot + j)];
            let at_qinv = a.transpose() * q_inv;
            let at_qinv_a = svec::symmetrised(&(&at_qinv * a));
            let row0 = bld.psd(2 * n);
            bld.var_block(row0, 0, vars[j - 1].x, n, 1.0);
            bld.const_block(row0, 0, &at_qinv_a, 1.0);
            bld.const_offdiag(row0, 0, n, &at_qinv);
            bld.const_block(row0, n, &(q_inv + &fixed_s), 1.0);
            for &(i, var) in &weighted {
                bld.var_times(row0, n, var, &gram[i]);
            }
            bld.var_block(row0, n, sv.x, n, -1.0);
        }
        let r = sv.v.ncols();
        let row0 = bld.psd(r + n);
        bld.var_block(row0, 0, sv.t, r, 1.0);
        bld.const_offdiag(row0, 0, r, &sv.v.transpose());
        bld.var_block(row0, r, sv.x, n, 1.0);
    }

    let psd_orders: Vec<usize> = bld
        .cones
        .iter()
        .filter_map(|c| match c {
            PSDTriangleConeT(d) => Some(*d),
            NonnegativeConeT(_) | ZeroConeT(_) => None,
            _ => None,
        })
        .collect();
    let (a_csc, b, c, cones) = bld.csc();
    let sizes = Sizes {
        variables: a_csc.n,
        rows: a_csc.m,
        nonzeros: a_csc.nzval.len(),
        psd_orders,
        relaxed_slots: relaxed,
    };
    let info_upper = all_sensor_covariances(problem, spec, relaxed)
        .iter()
        .map(|p| {
            svec::symmetrised(p)
                .cholesky()
                .map(|ch| svec::symmetrised(&ch.inverse()) * (1.0 + 1e-6))
                .ok_or_else(|| {
                    RelaxError::BadData("the all-sensor covariance is not positive definite".into())
                })
        })
        .collect::<Result<Vec<_>, _>>()?;

    let mut out = Relaxation {
        first_slot: spec.first_slot,
        weights: vec![vec![0.0; spec.horizon()]; n_sensors],
        information: Vec::with_capacity(relaxed),
        status: "Trivial".into(),
        iterations: 0,
        seconds: 0.0,
        primal_objective: 0.0,
        dual_objective: 0.0,
        sizes,
        solver: "clarabel",
        p_start: spec.p_start.clone(),
        spec_weights: weights.clone(),
        vars,
        data: None,
        z: Vec::new(),
        info_upper,
        first_order: None,
    };

    let mut x = vec![0.0; a_csc.n];
    if relaxed > 0 {
        crate::relax::lapack::ensure_linked();
        let refine_first = settings.refinement == Refinement::Always;
        let cl_settings = DefaultSettings {
            verbose: settings.verbose,
            max_iter: settings.max_iter,
            time_limit: settings.time_limit.unwrap_or(f64::INFINITY),
            chordal_decomposition_enable: settings.chordal.is_some(),
            chordal_decomposition_merge_method: settings
                .chordal
                .unwrap_or("clique_graph")
                .to_string(),
            direct_solve_method: settings.kkt.clarabel_name().to_string(),
            iterative_refinement_enable: refine_first,
            ..DefaultSettings::default()
        };
        let p = CscMatrix::zeros((a_csc.n, a_csc.n));
        let mut solver = DefaultSolver::new(&p, &c, &a_csc, &b, &cones, cl_settings.clone())
            .map_err(|e| RelaxError::Setup(format!("{e:?}")))?;
        solver.solve();
        let mut iterations = solver.solution.iterations;
        let first_status = solver.solution.status;
        let trouble = matches!(
            first_status,
            SolverStatus::NumericalError
                | SolverStatus::InsufficientProgress
                | SolverStatus::AlmostSolved
        );
        let remaining = settings
            .time_limit
            .map_or(f64::INFINITY, |t| t - start.elapsed().as_secs_f64());
        let retry = settings.refinement == Refinement::Fallback;
        if retry && trouble && remaining > 0.0 {
            // The second attempt reuses the setup (ordering, symbolic
            // factorisation); only settings Clarabel allows to change do.
            let again = DefaultSettings {
                iterative_refinement_enable: true,
                time_limit: remaining,
                ..cl_settings
            };
            solver
                .update_settings(again)
                .map_err(|e| RelaxError::Setup(format!("{e:?}")))?;
            solver.solve();
            iterations += solver.solution.iterations;
            if settings.verbose {
                println!("retried with iterative refinement after {:?}", first_status);
            }
        }
        if settings.verbose {
            // Clarabel's own breakdown: setup (chordal decomposition,
            // equilibration, KKT symbolic factorisation) and per-phase solve
            // time (of the last attempt).
            if let Some(timers) = &solver.timers {
                timers.print();
            }
            let ls = &solver.info.linsolver;
            println!(
                "KKT: {} ({} threads), nnz(KKT) = {}, nnz(L) = {}",
                ls.name, ls.threads, ls.nnzA, ls.nnzL
            );
        }
        let sol = &solver.solution;
        if sol.status != SolverStatus::Solved {
            return Err(RelaxError::Solver {
                status: format!("{:?}", sol.status),
                iterations,
                seconds: start.elapsed().as_secs_f64(),
                advice: advice(sol.status),
            });
        }
        x.copy_from_slice(&sol.x);
        out.status = format!("{:?}", sol.status);
        out.iterations = iterations;
        out.primal_objective = sol.obj_val;
        out.dual_objective = sol.obj_val_dual;
        out.z = sol.z.clone();
        out.data = Some(ConicData {
            a: a_csc,
            b,
            c,
            cones,
        });
    }

    out.weights = expand_weights(problem, &weights, |j, i| {
        out.vars.get(j).map(|sv| {
            let var = sv
                .free
                .iter()
                .find(|&&(ii, _)| ii == i)
                .map(|&(_, var)| var)
                .expect("every free weight of a relaxed slot has a variable");
            x[var]
        })
    });
    for sv in &out.vars {
        out.information.push(svec::smat(&x[sv.x..sv.x + nv], n));
    }
    out.seconds = start.elapsed().as_secs_f64();
    Ok(out)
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
