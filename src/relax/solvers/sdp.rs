//! The whole-horizon SDP relaxation of the schedule, in information form
//! (after Mo, Ambrosino & Sinopoli 2011), built directly as Clarabel's
//! `s = b − Ax ∈ K` in CSC form, solved, and certified as a lower bound.
//!
//! [`solve`] runs Clarabel's interior-point method. The same relaxation is
//! minimised over the weights alone by [`super::first_order`] (same optimum,
//! proof there), which [`super::solve`] chooses by default for every
//! `n >` [`AUTO_FIRST_ORDER_ABOVE`] (`= 0`, measured there).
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
//! With `V = I` the epigraph is the Schur complement form `[[T, I], [I, X]]`; factoring `W`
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

use crate::model::kalman::CovWorkspace;
use crate::model::problem::{Problem, Selection};
use crate::relax::certify::ConicData;
use crate::relax::spec::*;
use crate::relax::svec;
use crate::relax::RelaxError;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    SupportedConeT::{NonnegativeConeT, PSDTriangleConeT, ZeroConeT},
};
use nalgebra::DMatrix;
use std::time::Instant;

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

/// Builds the SDP of `spec` and solves it with Clarabel.
pub fn solve(
    problem: &Problem,
    spec: &RelaxSpec,
    settings: &SolveSettings,
) -> Result<Relaxation, RelaxError> {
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
