//! The same relaxation as [`super::sdp`], solved on the weights alone by an
//! accelerated projected-gradient method, with a Frank–Wolfe lower bound
//! that is valid at every iterate — for large `n`, where the interior-point
//! SDP takes minutes (`n = N = 33, K = 40`).
//!
//! # The reformulation
//!
//! Let `Π` be the set of admissible weights of a [`RelaxSpec`]: per slot
//! `lo ≤ π_{i,k} ≤ hi` for the free weights, fixed values for the others,
//! `Σ_i π_{i,k} = s`. For `π ≥ 0` put `S_k = Σ_i π_{i,k} G_i` and run the
//! *fractional* Riccati recursion
//!
//! ```text
//!   M_1 = A P_start Aᵀ + Q,        M_k = A P_{k−1} Aᵀ + Q   (k ≥ 2),
//!   J_k = M_k⁻¹ + S_k,             P_k = J_k⁻¹,
//!   F(π) = Σ_k trace(W_k P_k).
//! ```
//!
//! **Claim 1: the SDP optimum is `min_{π∈Π} F(π)`.** Fix `π`. The SDP's
//! constraints on `(X, T)` say `X_1 ⪯ J_1`, `X_k ⪯ f_k(X_{k−1})` with
//! `f_k(X) = (A X⁻¹ Aᵀ + Q)⁻¹ + S_k`, and `T_k ⪰ V_kᵀ X_k⁻¹ V_k`
//! (`sdp.rs`, module doc). `f_k` is monotone for every `S_k`, so by
//! induction every feasible `X_k ⪯ J_k`, hence `X_k⁻¹ ⪰ P_k` and
//! `Σ trace(T_k) ≥ F(π)`; and `X_k = J_k`, `T_k = V_kᵀ P_k V_k` is feasible
//! with objective `F(π)`. So the inner minimum over `(X, T)` is `F(π)`, and
//! minimising over `π` as well gives the SDP optimum.
//!
//! **Claim 2: `F` is convex on `π ≥ 0`.** The SDP's constraints are jointly
//! linear-matrix-inequality constraints in `(π, X, T)`, so the feasible set
//! is convex; a partial minimum of a linear objective over a convex set is a
//! convex function of the remaining variables, and by Claim 1 (which used
//! only `S_k ⪰ 0`) that function is `F` on the whole orthant `π ≥ 0`.
//!
//! **Claim 3: `F` at a schedule is its cost.** With 0/1 weights the
//! recursion is the Kalman filter's information form, so `F(σ) = Σ_k
//! trace(W_k P_k(σ))`, the objective `Problem::cost_of` evaluates
//! (checked in `tests/relax_fo.rs` against that covariance-form code).
//!
//! **The bound.** For any `π ∈ Π` with gradient `g = ∇F(π)`, convexity
//! gives for every `σ ∈ Π`
//!
//! ```text
//!   F(σ) ≥ F(π) + gᵀ(σ − π) ≥ F(π) + min_{v∈Π} gᵀ(v − π) =: LB(π),
//! ```
//!
//! and every admissible schedule lies in `Π`, so by Claim 3 `LB(π)` is below
//! the cost of every schedule, the optimum included — at *every* iterate,
//! converged or not; the reported bound is the largest over the iterates.
//! The minimum over `Π` is separable by slot: start every free weight at
//! `lo`, then hand the remaining `s − Σ fixed − Σ lo` to the free weights in
//! increasing order of `g`, each up to `hi` (a fractional knapsack, whose
//! greedy solution is exact). `F(π) − LB(π)` is the Frank–Wolfe gap, which
//! vanishes at the minimiser, so the bound tends to the SDP optimum.
//!
//! # The gradient (adjoint pass)
//!
//! `dP_k = B_k dP_{k−1} B_kᵀ − P_k dS_k P_k` with `B_k = P_k M_k⁻¹ A`
//! (differentiate `P_k = (M_k⁻¹ + S_k)⁻¹`). With the adjoints
//! `Λ_K = W_K`, `Λ_{k−1} = W_{k−1} + B_kᵀ Λ_k B_k`,
//!
//! ```text
//!   ∂F/∂π_{i,k} = −⟨Λ_k, P_k G_i P_k⟩ = −⟨P_k Λ_k P_k, G_i⟩  (≤ 0).
//! ```
//!
//! (`P_{k−1} B_kᵀ = C_{k−1} P_k` with `C = P Aᵀ M⁻¹` the smoother gain, so
//! this is the smoother's `−P Λ P` recursion written on the other side.) One
//! evaluation costs about ten `n × n` products per slot, `O(K n³)`; checked
//! against finite differences in the tests.
//!
//! # The method
//!
//! FISTA with backtracking (`L` doubles until the quadratic upper model
//! holds, and shrinks by 0.8 each iteration so steps may grow), function-value
//! restart, and the extrapolated point `y` pulled back into the box, so
//! every point whose gradient is taken lies in `Π` and gives a bound. The
//! projection onto a slot's `{lo ≤ π ≤ hi, Σ π = r}` is `clamp(y − τ)` with
//! `τ` found by bisection. It stops when `F_best − LB_best ≤ fo_rel_gap ·
//! F_best`, or at the iteration or time limit (status `IterationLimit` /
//! `TimeLimit`: the bound is then valid but looser, and the reported gap
//! says by how much).
//!
//! # Floating point
//!
//! `LB(π)` is evaluated in floating point. The recursion is a few Cholesky
//! inverses per slot, backward stable with relative error `≈ n κ ε` per slot;
//! the reported bound subtracts `FO_REL_MARGIN·(|F(π)| + Σ |g_i| |v_i − π_i|)`,
//! with `FO_REL_MARGIN = 1e-8` (so gap tolerances below about `2e-8` cannot
//! be met: the solve then runs to its iteration or time limit), orders of
//! magnitude above the rounding seen
//! when `F` at schedules is compared with the covariance-form
//! `Problem::cost_of` (tests: agreement to ~1e-13 relative), and two orders
//! below the default gap tolerance. As in `sdp.rs`, the model data enter as
//! computed and the weights are the same factored `W_k` (tiny positive
//! directions dropped, which only lowers `F`; rounding-level negative ones
//! clipped). Any non-finite value or failed Cholesky factorisation is an
//! error ([`RelaxError::FirstOrder`]): no bound is reported then.

use super::low_rank::{self, LowRank, LrSlot, LrWork, Owner};
use super::slot::Slot;
use crate::model::problem::Problem;
use crate::relax::spec::{self, RelaxSpec, Relaxation, Sizes, SolveSettings, Update, Weight};
use crate::relax::svec;
use crate::relax::svec::dot;
use crate::relax::{certify::Certificate, RelaxError};
use nalgebra::DMatrix;
use std::time::Instant;

/// Relative safety margin subtracted from every Frank–Wolfe bound.
pub const FO_REL_MARGIN: f64 = 1e-8;

/// The relaxation on the weights.
#[derive(Clone, Debug)]
pub struct WeightProblem {
    n: usize,
    a: DMatrix<f64>,
    at: DMatrix<f64>,
    /// `Q_k` and `G_{i,k}` per relaxed slot (noise changes, packet loss).
    q: Vec<DMatrix<f64>>,
    /// `J = (A P_start Aᵀ + Q)⁻¹`, the information before the first slot's
    /// reports.
    prior_info: DMatrix<f64>,
    /// `G_{i,k}` (dense path; empty on the low-rank one).
    gram: Vec<Vec<DMatrix<f64>>>,
    pub(in crate::relax) slots: Vec<Slot>,
    vars: usize,
    /// The stacked rows when the low-rank update runs
    /// ([`super::low_rank`]).
    low_rank: Option<LowRank>,
}

impl WeightProblem {
    /// Number of free weights (variables).
    pub(in crate::relax) fn vars(&self) -> usize {
        self.vars
    }

    /// Whether the low-rank (Woodbury) update runs.
    pub fn is_low_rank(&self) -> bool {
        self.low_rank.is_some()
    }
}

/// Buffers of one evaluation.
#[derive(Clone, Debug)]
struct Work {
    /// `P_k`.
    p: Vec<DMatrix<f64>>,
    /// `M_k⁻¹ A`.
    minv_a: Vec<DMatrix<f64>>,
    /// `J_k = P_k⁻¹`.
    info: Vec<DMatrix<f64>>,
    m: DMatrix<f64>,
    t1: DMatrix<f64>,
    t2: DMatrix<f64>,
    lam: DMatrix<f64>,
    /// The prior information of the first slot (the problem's own, or a
    /// node's for [`TailRelaxation::solve`]).
    prior_info: DMatrix<f64>,
    /// `Z_1 = P_1 Λ_1 P_1` of the last gradient: `−∂F/∂J` for the prior
    /// information `J` of the first slot (see [`TailCut`]).
    z_first: DMatrix<f64>,
    /// Whether `z_first` is wanted (the low-rank path forms it only then).
    want_cut: bool,
    /// The low-rank path's buffers (the dense ones above are empty then).
    lr: Option<LrWork>,
}

/// `m⁻¹` for symmetric positive definite `m`, symmetrised.
pub(in crate::relax) fn spd_inverse(
    m: &DMatrix<f64>,
    what: &str,
    slot: usize,
) -> Result<DMatrix<f64>, String> {
    if m.as_slice().iter().any(|v| !v.is_finite()) {
        return Err(format!("{what} of slot {} is not finite", slot + 1));
    }
    let inv = m
        .clone()
        .cholesky()
        .ok_or_else(|| format!("{what} of slot {} is not positive definite", slot + 1))?
        .inverse();
    Ok(svec::symmetrised(&inv))
}

impl WeightProblem {
    /// The relaxation of `spec` on its free weights; also returns the
    /// checked weights (fixed ones folded) and the relaxed slot count.
    pub(in crate::relax) fn new(
        problem: &Problem,
        spec: &RelaxSpec,
    ) -> Result<(Self, Vec<Vec<Weight>>), RelaxError> {
        spec::check_spec(problem, spec)?;
        let weights = spec::presolve_weights(problem, spec)?;
        // Q ≻ 0 makes every P_k ≻ 0 (the proof uses J_k = P_k⁻¹); the same
        // check and message as the SDP.
        spec::q_inverse(problem)?;
        let factors = spec::weight_factors(problem, spec.first_slot, spec.horizon())?;
        let relaxed = factors
            .iter()
            .rposition(|v| v.ncols() > 0)
            .map_or(0, |j| j + 1);
        let n = problem.n();
        let a = problem.model.a.clone();
        if a.iter().any(|v| !v.is_finite()) {
            return Err(RelaxError::BadData("A contains non-finite entries".into()));
        }
        let q: Vec<DMatrix<f64>> = (0..relaxed)
            .map(|j| svec::symmetrised(problem.q_at(spec.first_slot + j)))
            .collect();
        let prior = prior_of(&a, problem.q_at(spec.first_slot), &spec.p_start);
        let prior_info = spd_inverse(&prior, "the prediction A P Aᵀ + Q", 0).map_err(|what| {
            RelaxError::FirstOrder {
                what,
                iterations: 0,
            }
        })?;
        let low = match spec.update {
            Update::Auto => low_rank::use_low_rank(problem),
            Update::Dense => false,
            Update::LowRank if crate::util::linalg::is_diagonal(&a) => true,
            Update::LowRank => {
                return Err(RelaxError::Spec(
                    "the low-rank update needs a diagonal A".into(),
                ))
            }
        };
        let gram = if low {
            Vec::new()
        } else {
            spec::slot_grams(problem, spec.first_slot, relaxed)?
        };
        let s = problem.slots_per_step as f64;
        let d: Vec<f64> = (0..n).map(|r| a[(r, r)]).collect();
        let mut lr_slots = Vec::new();
        let mut slots = Vec::with_capacity(relaxed);
        let mut vars = 0;
        for (j, (row, v)) in weights.iter().zip(&factors).take(relaxed).enumerate() {
            let mut free = Vec::new();
            let mut fixed = 0.0;
            let mut s_fixed = DMatrix::zeros(if low { 0 } else { n }, if low { 0 } else { n });
            for (i, w) in row.iter().enumerate() {
                match *w {
                    Weight::Free { lo, hi } => free.push((i, lo, hi)),
                    Weight::Fixed(val) => {
                        fixed += val;
                        if val != 0.0 && !low {
                            s_fixed += &gram[j][i] * val;
                        }
                    }
                }
            }
            if low {
                lr_slots.push(stacked_rows(problem, spec.first_slot + j, row)?);
            }
            let off = vars;
            vars += free.len();
            slots.push(Slot {
                free,
                rem: s - fixed,
                s_fixed,
                w: svec::symmetrised(&(v * v.transpose())),
                off,
            });
        }
        Ok((
            WeightProblem {
                n,
                at: a.transpose(),
                a,
                q,
                prior_info,
                gram,
                slots,
                vars,
                low_rank: low.then_some(LowRank {
                    d,
                    prior,
                    slots: lr_slots,
                }),
            },
            weights,
        ))
    }

    fn work(&self) -> Work {
        let z = DMatrix::zeros(self.n, self.n);
        let k = if self.low_rank.is_some() {
            0
        } else {
            self.slots.len()
        };
        Work {
            p: vec![z.clone(); k],
            minv_a: vec![z.clone(); k],
            info: vec![z.clone(); k],
            m: z.clone(),
            t1: z.clone(),
            t2: z.clone(),
            lam: z.clone(),
            prior_info: self.prior_info.clone(),
            z_first: z,
            want_cut: false,
            lr: self.low_rank.as_ref().map(LowRank::work),
        }
    }

    /// `F(x)`, leaving `P_k`, `M_k⁻¹A`, `J_k` in `w`.
    fn forward(&self, x: &[f64], w: &mut Work) -> Result<f64, String> {
        if let (Some(lr), Some(lw)) = (&self.low_rank, w.lr.as_mut()) {
            return lr.forward(&self.q, &self.slots, x, lw);
        }
        let mut total = 0.0;
        for (j, slot) in self.slots.iter().enumerate() {
            let minv = if j == 0 {
                // Inverted once in `new` (the same function on the same
                // matrix as the other slots, so the same bits).
                w.prior_info.clone()
            } else {
                w.t1.gemm(1.0, &self.a, &w.p[j - 1], 0.0);
                w.m.copy_from(&self.q[j]);
                w.m.gemm(1.0, &w.t1, &self.at, 1.0);
                spd_inverse(&svec::symmetrised(&w.m), "the prediction A P Aᵀ + Q", j)?
            };
            w.minv_a[j].gemm(1.0, &minv, &self.a, 0.0);
            let info = &mut w.info[j];
            info.copy_from(&minv);
            *info += &slot.s_fixed;
            for (t, &(i, _, _)) in slot.free.iter().enumerate() {
                let v = x[slot.off + t];
                if v != 0.0 {
                    for (d, g) in info
                        .as_mut_slice()
                        .iter_mut()
                        .zip(self.gram[j][i].as_slice())
                    {
                        *d += v * g;
                    }
                }
            }
            w.p[j] = spd_inverse(info, "the information matrix", j)?;
            total += dot(&slot.w, &w.p[j]);
        }
        if !total.is_finite() {
            return Err("the relaxed objective is not finite".into());
        }
        Ok(total)
    }

    /// `F(x)` and `∇F(x)` into `grad`.
    fn value_grad(&self, x: &[f64], w: &mut Work, grad: &mut [f64]) -> Result<f64, String> {
        let f = self.forward(x, w)?;
        if let (Some(lr), Some(lw)) = (&self.low_rank, w.lr.as_mut()) {
            lr.backward(&self.slots, grad, lw);
            if grad.iter().any(|g| !g.is_finite()) {
                return Err("the gradient is not finite".into());
            }
            return Ok(f);
        }
        let k = self.slots.len();
        if k == 0 {
            w.z_first.fill(0.0);
            return Ok(f);
        }
        w.lam.copy_from(&self.slots[k - 1].w);
        for j in (0..k).rev() {
            // Z = P_j Λ_j P_j (into t2), ∂F/∂π_{i,j} = −⟨Z, G_i⟩.
            w.t1.gemm(1.0, &w.p[j], &w.lam, 0.0);
            w.t2.gemm(1.0, &w.t1, &w.p[j], 0.0);
            let slot = &self.slots[j];
            for (t, &(i, _, _)) in slot.free.iter().enumerate() {
                grad[slot.off + t] = -dot(&w.t2, &self.gram[j][i]);
            }
            if j == 0 {
                w.z_first.copy_from(&w.t2);
            }
            if j > 0 {
                // Λ_{j−1} = W_{j−1} + B_jᵀ Λ_j B_j, B_j = P_j M_j⁻¹ A.
                w.t1.gemm(1.0, &w.p[j], &w.minv_a[j], 0.0); // B
                w.t2.gemm(1.0, &w.lam, &w.t1, 0.0); // Λ B
                w.lam.copy_from(&self.slots[j - 1].w);
                w.lam.gemm_tr(1.0, &w.t1, &w.t2, 1.0); // + Bᵀ Λ B
                w.lam = svec::symmetrised(&w.lam);
            }
        }
        if grad.iter().any(|g| !g.is_finite()) {
            return Err("the gradient is not finite".into());
        }
        Ok(f)
    }

    /// Projects `y` onto `Π` slot by slot, in place.
    fn project(&self, y: &mut [f64]) {
        for slot in &self.slots {
            let v = &mut y[slot.off..slot.off + slot.free.len()];
            project_slot(v, &slot.free, slot.rem);
        }
    }

    /// `min_{v∈Π} gᵀ(v − x)` and the `Σ |g_i||v_i − x_i|` of the minimiser.
    fn linear_min(&self, g: &[f64], x: &[f64]) -> (f64, f64) {
        let (mut val, mut abs) = (0.0, 0.0);
        let mut order: Vec<usize> = Vec::new();
        for slot in &self.slots {
            let m = slot.free.len();
            order.clear();
            order.extend(0..m);
            order.sort_by(|&a, &b| g[slot.off + a].total_cmp(&g[slot.off + b]));
            let mut left = slot.rem - slot.free.iter().map(|f| f.1).sum::<f64>();
            let mut v: Vec<f64> = slot.free.iter().map(|f| f.1).collect();
            for &t in &order {
                let add = (slot.free[t].2 - slot.free[t].1).min(left.max(0.0));
                v[t] += add;
                left -= add;
            }
            let xs = &x[slot.off..slot.off + m];
            let gs = &g[slot.off..slot.off + m];
            for ((vt, xt), gt) in v.iter().zip(xs).zip(gs) {
                val += gt * (vt - xt);
                abs += (gt * (vt - xt)).abs();
            }
        }
        (val, abs)
    }

    /// The uniform feasible point of every slot.
    pub(in crate::relax) fn start(&self) -> Vec<f64> {
        let mut x = vec![0.0; self.vars];
        for slot in &self.slots {
            for (t, &(_, lo, hi)) in slot.free.iter().enumerate() {
                x[slot.off + t] = 0.5 * (lo + hi);
            }
        }
        self.project(&mut x);
        x
    }
}

/// `clamp(y − τ, lo, hi)` with `Σ = rem`, `τ` by bisection.
fn project_slot(y: &mut [f64], free: &[(usize, f64, f64)], rem: f64) {
    if y.is_empty() {
        return;
    }
    let sum_at = |tau: f64, y: &[f64]| -> f64 {
        y.iter()
            .zip(free)
            .map(|(v, &(_, lo, hi))| (v - tau).clamp(lo, hi))
            .sum()
    };
    let mut lo_t = f64::INFINITY;
    let mut hi_t = f64::NEG_INFINITY;
    for (v, &(_, lo, hi)) in y.iter().zip(free) {
        lo_t = lo_t.min(v - hi);
        hi_t = hi_t.max(v - lo);
    }
    // sum_at(lo_t) = Σ hi ≥ rem ≥ Σ lo = sum_at(hi_t): bisect the crossing.
    for _ in 0..200 {
        let mid = 0.5 * (lo_t + hi_t);
        if mid <= lo_t || mid >= hi_t {
            break;
        }
        if sum_at(mid, y) > rem {
            lo_t = mid;
        } else {
            hi_t = mid;
        }
    }
    let tau = 0.5 * (lo_t + hi_t);
    for (v, &(_, lo, hi)) in y.iter_mut().zip(free) {
        *v = (*v - tau).clamp(lo, hi);
    }
}

/// Progress of one first-order solve.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// `(iteration, F_best, LB_best)` after each iteration.
    pub history: Vec<(u32, f64, f64)>,
}

/// Solves the relaxation of `spec` by the first-order method.
pub fn solve(
    problem: &Problem,
    spec: &RelaxSpec,
    settings: &SolveSettings,
) -> Result<Relaxation, RelaxError> {
    solve_traced(problem, spec, settings, None)
}

/// [`solve`], recording `(iteration, F_best, LB_best)` into `trace`.
pub fn solve_traced(
    problem: &Problem,
    spec: &RelaxSpec,
    settings: &SolveSettings,
    trace: Option<&mut Trace>,
) -> Result<Relaxation, RelaxError> {
    solve_from(problem, spec, settings, None, trace)
}

/// [`solve_traced`] from the feasible point nearest `warm[i][j]` (sensor
/// `i`, slot `first_slot + j`; see [`WeightProblem::start_near`]) instead of
/// uniform weights. The bound is valid from any start.
pub fn solve_from(
    problem: &Problem,
    spec: &RelaxSpec,
    settings: &SolveSettings,
    warm: Option<&[Vec<f64>]>,
    trace: Option<&mut Trace>,
) -> Result<Relaxation, RelaxError> {
    let start = Instant::now();
    let (wp, weights) = WeightProblem::new(problem, spec)?;
    let x = match warm {
        Some(w) => wp.start_near(w),
        None => wp.start(),
    };
    let run = wp.run(x, settings, Stop::never(), trace, start, None)?;
    let out_w = wp.expanded_weights(problem, &weights, &run.best_x);
    let relaxed = wp.slots.len();
    let cert = Certificate {
        bound: run.bound,
        dual_objective: run.lb_raw,
        residual_term: 0.0,
        fp_slack: run.lb_margin,
        residual_inf: 0.0,
        max_shift: 0.0,
    };
    Ok(Relaxation {
        first_slot: spec.first_slot,
        weights: out_w,
        information: run.best_info,
        status: run.status.into(),
        iterations: run.iterations,
        seconds: start.elapsed().as_secs_f64(),
        primal_objective: run.best_f,
        dual_objective: run.bound,
        sizes: Sizes {
            variables: wp.vars,
            rows: relaxed,
            nonzeros: 0,
            psd_orders: Vec::new(),
            relaxed_slots: relaxed,
        },
        solver: "first-order",
        p_start: spec.p_start.clone(),
        spec_weights: weights,
        vars: Vec::new(),
        data: None,
        z: Vec::new(),
        info_upper: Vec::new(),
        first_order: Some(cert),
    })
}

/// When a run may stop before its gap tolerance, besides the iteration and
/// time limits: both leave the bound valid (it is valid at every iterate).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stop {
    /// Stop once the bound exceeds this value (the caller only needs to
    /// know that it does, e.g. to prune a node).
    pub bound_above: f64,
    /// Stop once the best relaxed value `F_best` is at most this value: the
    /// relaxation's optimum, hence every later bound, is then at most
    /// `F_best`, so it can never exceed a threshold above it.
    pub value_below: f64,
}

impl Stop {
    /// Only the tolerance and the limits stop the run.
    pub fn never() -> Stop {
        Stop {
            bound_above: f64::INFINITY,
            value_below: f64::NEG_INFINITY,
        }
    }
}

/// The outcome of one run of the method.
pub(in crate::relax) struct Run {
    pub(in crate::relax) best_x: Vec<f64>,
    pub(in crate::relax) best_f: f64,
    pub(in crate::relax) best_info: Vec<DMatrix<f64>>,
    /// Best Frank–Wolfe bound, margin subtracted, never above `best_f`.
    pub(in crate::relax) bound: f64,
    pub(in crate::relax) lb_raw: f64,
    pub(in crate::relax) lb_margin: f64,
    /// The cut taken where the bound was taken.
    pub(in crate::relax) cut: CutData,
    /// The point and gradient where the bound was taken.
    pub(in crate::relax) lin: LinData,
    pub(in crate::relax) status: &'static str,
    pub(in crate::relax) iterations: u32,
}

/// `c`, `Σ|·|` and `Z` of a cut (`super::tail::TailCut`).
#[derive(Clone, Debug)]
pub(in crate::relax) struct CutData {
    pub(in crate::relax) constant: f64,
    pub(in crate::relax) abs: f64,
    pub(in crate::relax) z: DMatrix<f64>,
}

/// The linearisation behind the best bound: `F(π)`, `π` and `∇F(π)`.
#[derive(Clone, Debug, Default)]
pub(in crate::relax) struct LinData {
    pub(in crate::relax) f: f64,
    pub(in crate::relax) x: Vec<f64>,
    pub(in crate::relax) g: Vec<f64>,
}

impl WeightProblem {
    /// The method from the feasible point `x` (see the module doc).
    pub(in crate::relax) fn run(
        &self,
        x: Vec<f64>,
        settings: &SolveSettings,
        stop: Stop,
        mut trace: Option<&mut Trace>,
        start: Instant,
        prior_info: Option<&DMatrix<f64>>,
    ) -> Result<Run, RelaxError> {
        let wp = self;
        let m = wp.vars;
        let mut w = wp.work();
        let fail0 = |what: String| RelaxError::FirstOrder {
            what,
            iterations: 0,
        };
        if let Some(j) = prior_info {
            w.prior_info.copy_from(j);
            w.want_cut = true;
            if let Some(lw) = w.lr.as_mut() {
                lw.m1 = spd_inverse(j, "the prior information", 0).map_err(fail0)?;
            }
        }
        let fail = |what: String, it: u32| RelaxError::FirstOrder {
            what,
            iterations: it,
        };
        let mut x = x;
        let mut g = vec![0.0; m];
        let mut fx = wp.value_grad(&x, &mut w, &mut g).map_err(|e| fail(e, 0))?;
        let mut best_x = x.clone();
        let mut best_f = fx;
        let mut best_info = w.info.clone();
        let mut lb_best = f64::NEG_INFINITY;
        let mut lb_raw = f64::NEG_INFINITY;
        let mut lb_margin = 0.0;
        let mut cut = CutData {
            constant: f64::NEG_INFINITY,
            abs: 0.0,
            z: DMatrix::zeros(wp.n, wp.n),
        };
        let mut lin_at = LinData::default();
        // The bound at a point and, from the same gradient, the cut in the
        // prior information (module doc, "Bounds for every node").
        let mut take_bound = |f: f64,
                              g: &[f64],
                              x: &[f64],
                              w: &Work,
                              lb_best: &mut f64,
                              cut: &mut CutData,
                              lin_at: &mut LinData| {
            let (lin, abs) = wp.linear_min(g, x);
            let margin = FO_REL_MARGIN * (f.abs() + abs);
            let lb = f + lin - margin;
            if lb > *lb_best {
                *lb_best = lb;
                lb_raw = f + lin;
                lb_margin = margin;
                // The low-rank path forms Z_1 (2 n³) only here, where a cut
                // is kept, not at every gradient.
                match (&wp.low_rank, &w.lr) {
                    (Some(lr), Some(lw)) if w.want_cut => lr.z_first(lw, &mut cut.z),
                    _ => cut.z.copy_from(&w.z_first),
                }
                let zj = dot(&cut.z, &w.prior_info);
                cut.constant = f + lin + zj;
                cut.abs = f.abs() + abs + zj.abs();
                lin_at.f = f;
                lin_at.x.clear();
                lin_at.x.extend_from_slice(x);
                lin_at.g.clear();
                lin_at.g.extend_from_slice(g);
            }
        };
        take_bound(fx, &g, &x, &w, &mut lb_best, &mut cut, &mut lin_at);

        // Lipschitz estimate from a second gradient along the projected step.
        let mut lip = {
            let mut x1: Vec<f64> = x.iter().zip(&g).map(|(a, b)| a - b * 1e-3).collect();
            wp.project(&mut x1);
            let mut g1 = vec![0.0; m];
            wp.value_grad(&x1, &mut w, &mut g1)
                .map_err(|e| fail(e, 0))?;
            let dx: f64 = x1.iter().zip(&x).map(|(a, b)| (a - b).powi(2)).sum();
            let dg: f64 = g1.iter().zip(&g).map(|(a, b)| (a - b).powi(2)).sum();
            if dx > 0.0 && dg > 0.0 {
                (dg / dx).sqrt()
            } else {
                1.0
            }
        };

        let mut x_prev = x.clone();
        let mut t = 1.0f64;
        let mut y = vec![0.0; m];
        let mut xn = vec![0.0; m];
        let mut status = "IterationLimit";
        let mut it = 0u32;
        let gap_ok =
            |best_f: f64, lb: f64| best_f - lb <= settings.fo_rel_gap * best_f.abs().max(1e-300);
        let incumbent_ok = |best_f: f64, lb: f64| {
            settings
                .fo_incumbent
                .is_some_and(|c| best_f - lb <= spec::FO_INCUMBENT_SHARE * (c - lb))
        };
        loop {
            if m == 0 || gap_ok(best_f, lb_best) {
                status = "Converged";
                break;
            }
            if incumbent_ok(best_f, lb_best) {
                status = "IncumbentGap";
                break;
            }
            if lb_best > stop.bound_above {
                status = "BoundAbove";
                break;
            }
            if best_f <= stop.value_below {
                status = "ValueBelow";
                break;
            }
            if it >= settings.fo_max_iter {
                break;
            }
            if settings
                .time_limit
                .is_some_and(|tl| start.elapsed().as_secs_f64() > tl)
            {
                status = "TimeLimit";
                break;
            }
            it += 1;
            // y = x + β (x − x_prev), β shrunk so y stays in the box (the sum
            // is kept: both points have the slot sums of Π).
            let t_next = 0.5 * (1.0 + (1.0 + 4.0 * t * t).sqrt());
            let mut beta = (t - 1.0) / t_next;
            for slot in &wp.slots {
                for (k, &(_, lo, hi)) in slot.free.iter().enumerate() {
                    let i = slot.off + k;
                    let d = x[i] - x_prev[i];
                    if d > 0.0 {
                        beta = beta.min((hi - x[i]) / d);
                    } else if d < 0.0 {
                        beta = beta.min((lo - x[i]) / d);
                    }
                }
            }
            let beta = beta.max(0.0);
            for ((yi, xi), pi) in y.iter_mut().zip(&x).zip(&x_prev) {
                *yi = xi + beta * (xi - pi);
            }
            for slot in &wp.slots {
                for (k, &(_, lo, hi)) in slot.free.iter().enumerate() {
                    let i = slot.off + k;
                    y[i] = y[i].clamp(lo, hi);
                }
            }
            let fy = wp.value_grad(&y, &mut w, &mut g).map_err(|e| fail(e, it))?;
            take_bound(fy, &g, &y, &w, &mut lb_best, &mut cut, &mut lin_at);
            if fy < best_f {
                best_f = fy;
                best_x.copy_from_slice(&y);
                best_info.clone_from(&w.info);
            }
            // Backtracking on the quadratic upper model.
            let mut fnew;
            let mut tries = 0;
            loop {
                for ((xi, yi), gi) in xn.iter_mut().zip(&y).zip(&g) {
                    *xi = yi - gi / lip;
                }
                wp.project(&mut xn);
                fnew = wp.forward(&xn, &mut w).map_err(|e| fail(e, it))?;
                let mut lin = 0.0;
                let mut sq = 0.0;
                for ((xi, yi), gi) in xn.iter().zip(&y).zip(&g) {
                    let d = xi - yi;
                    lin += gi * d;
                    sq += d * d;
                }
                // The small absolute term keeps rounding in F from doubling L
                // forever once the steps are at rounding level.
                if fnew <= fy + lin + 0.5 * lip * sq + 1e-13 * fy.abs() || tries >= 60 {
                    break;
                }
                lip *= 2.0;
                tries += 1;
            }
            if fnew < best_f {
                best_f = fnew;
                best_x.copy_from_slice(&xn);
                best_info.clone_from(&w.info);
            }
            if fnew > fx {
                // Function-value restart: drop the momentum.
                t = 1.0;
                x_prev.copy_from_slice(&xn);
            } else {
                t = t_next;
                x_prev.copy_from_slice(&x);
            }
            x.copy_from_slice(&xn);
            fx = fnew;
            lip *= 0.8;
            if let Some(tr) = trace.as_deref_mut() {
                tr.history.push((it, best_f, lb_best));
            }
            if settings.verbose && it.is_multiple_of(100) {
                eprintln!(
                    "first-order it {it}: F_best {best_f:.10e} LB {lb_best:.10e} gap {:.2e}",
                    (best_f - lb_best) / best_f.abs().max(1e-300)
                );
            }
        }
        if !lb_best.is_finite() || !best_f.is_finite() {
            return Err(fail("the bound is not finite".into(), it));
        }
        // Never report a bound above a point's value (a rounding artefact at
        // convergence would be the only way): the bound is the smaller.
        let bound = lb_best.min(best_f);
        Ok(Run {
            best_x,
            best_f,
            best_info,
            bound,
            lb_raw,
            lb_margin,
            cut,
            lin: lin_at,
            status,
            iterations: it,
        })
    }

    /// The `N × K'` weights of the variables `x` (fixed weights as given).
    pub(in crate::relax) fn expanded_weights(
        &self,
        problem: &Problem,
        weights: &[Vec<Weight>],
        x: &[f64],
    ) -> Vec<Vec<f64>> {
        spec::expand_weights(problem, weights, |j, i| {
            self.slots.get(j).map(|slot| {
                let t = slot
                    .free
                    .iter()
                    .position(|f| f.0 == i)
                    .expect("every free weight of a relaxed slot is a variable");
                x[slot.off + t]
            })
        })
    }

    /// A feasible point near `warm[i][j]` (sensor `i`, relaxed slot `j`;
    /// missing columns start uniform), by projection onto `Π`.
    pub(in crate::relax) fn start_near(&self, warm: &[Vec<f64>]) -> Vec<f64> {
        let mut x = self.start();
        for (j, slot) in self.slots.iter().enumerate() {
            for (t, &(i, lo, hi)) in slot.free.iter().enumerate() {
                if let Some(&v) = warm.get(i).and_then(|row| row.get(j)) {
                    if v.is_finite() {
                        x[slot.off + t] = v.clamp(lo, hi);
                    }
                }
            }
        }
        self.project(&mut x);
        x
    }
}

/// Whether [`Update::Auto`] takes the low-rank path for `problem`
/// ([`super::low_rank`]).
pub fn low_rank_applies(problem: &Problem) -> bool {
    low_rank::use_low_rank(problem)
}

/// `A P Aᵀ + Q`, symmetrised exactly as every relaxed slot forms it.
pub(in crate::relax) fn prior_of(
    a: &DMatrix<f64>,
    q: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> DMatrix<f64> {
    svec::symmetrised(&(a * svec::symmetrised(p) * a.transpose())) + svec::symmetrised(q)
}

/// `F(π)` and `∇F(π)` for the whole horizon, `pi[i][k]` (sensor rows, every
/// available sensor free, unavailable ones ignored): for tests and for
/// checking the adjoint against finite differences. Returns `(F, grad)`
/// with `grad[i][k]` (0 for unavailable sensors and slots past the last
/// nonzero weight).
pub fn objective_and_gradient(
    problem: &Problem,
    pi: &[Vec<f64>],
) -> Result<(f64, Vec<Vec<f64>>), RelaxError> {
    objective_and_gradient_with(problem, pi, Update::Auto)
}

/// [`objective_and_gradient`] on the chosen path (to test one against the
/// other).
pub fn objective_and_gradient_with(
    problem: &Problem,
    pi: &[Vec<f64>],
    update: Update,
) -> Result<(f64, Vec<Vec<f64>>), RelaxError> {
    let mut spec = RelaxSpec::whole(problem);
    spec.update = update;
    let (wp, _) = WeightProblem::new(problem, &spec)?;
    let (_, f, g) = wp.value_grad_at(pi)?;
    let mut grad = vec![vec![0.0; problem.horizon()]; problem.n_sensors()];
    for (k, slot) in wp.slots.iter().enumerate() {
        for (t, &(i, _, _)) in slot.free.iter().enumerate() {
            grad[i][k] = g[slot.off + t];
        }
    }
    Ok((f, grad))
}

/// The Frank–Wolfe bound `LB(π)` at the given whole-horizon weights (which
/// must lie in `Π`, up to rounding), margin included: a bound below every
/// schedule's cost for any such `π`, used by the tests at arbitrary points.
pub fn bound_at(problem: &Problem, pi: &[Vec<f64>]) -> Result<f64, RelaxError> {
    let (wp, _) = WeightProblem::new(problem, &RelaxSpec::whole(problem))?;
    let (x, f, g) = wp.value_grad_at(pi)?;
    let (lin, abs) = wp.linear_min(&g, &x);
    Ok(f + lin - FO_REL_MARGIN * (f.abs() + abs))
}

impl WeightProblem {
    /// The free weights of whole-horizon weights `pi[i][k]`, with `F` and
    /// `∇F` there (for the tests' evaluations at arbitrary points).
    fn value_grad_at(&self, pi: &[Vec<f64>]) -> Result<(Vec<f64>, f64, Vec<f64>), RelaxError> {
        let mut x = vec![0.0; self.vars];
        for (k, slot) in self.slots.iter().enumerate() {
            for (t, &(i, _, _)) in slot.free.iter().enumerate() {
                x[slot.off + t] = pi[i][k];
            }
        }
        let mut w = self.work();
        let mut g = vec![0.0; self.vars];
        let f = self
            .value_grad(&x, &mut w, &mut g)
            .map_err(|what| RelaxError::FirstOrder {
                what,
                iterations: 0,
            })?;
        Ok((x, f, g))
    }
}

/// The rows of slot `k` for the low-rank path: every row of a free or
/// fixed-positive sensor, scaled by `√q` (delivery), as columns.
fn stacked_rows(problem: &Problem, k: usize, row: &[Weight]) -> Result<LrSlot, RelaxError> {
    let n = problem.n();
    let mut cols: Vec<f64> = Vec::new();
    let mut owner = Vec::new();
    let mut t = 0;
    for (i, w) in row.iter().enumerate() {
        let o = match *w {
            Weight::Free { .. } => {
                t += 1;
                Owner::Free(t - 1)
            }
            Weight::Fixed(v) if v > 0.0 => Owner::Fixed(v),
            Weight::Fixed(_) => continue,
        };
        let sq = problem.delivery(k, i).sqrt();
        for h in problem.rows_at(k).of(i) {
            if h.iter().any(|v| !v.is_finite()) {
                return Err(RelaxError::BadData(
                    "a sensor's whitened rows H R^(-1/2) are not finite".into(),
                ));
            }
            cols.extend(h.iter().map(|v| sq * v));
            owner.push(o);
        }
    }
    Ok(LrSlot {
        h: DMatrix::from_column_slice(n, owner.len(), &cols),
        owner,
    })
}
