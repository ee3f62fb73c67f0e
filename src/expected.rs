//! Exact expected closed-loop cost `E[J]` of a fixed schedule, without
//! sampling: the first and second moments of the joint state
//! `z_k = (Δx_k, Δx̂_k)` are propagated through the loop.
//!
//! With the schedule fixed, the filter's gains are known in advance
//! ([`FilterPlan`]), so one slot is an affine map of `z` plus Gaussian noise:
//!
//! ```text
//! u_k      = −L_k x̂_k
//! x_{k+1}  = A x_k − B L_k x̂_k + w_k                       w_k ~ N(0, Q)
//! x̂⁻       = (A − B L_k) x̂_k
//! x̂ ← x̂ + g (hᵀx − hᵀx̂ + v)  for each whitened row h with gain g,  v ~ N(0, 1)
//! ```
//!
//! so the mean `μ` and covariance `Σ` of `z` follow `μ' = F μ`,
//! `Σ' = F Σ Fᵀ + G Gᵀ`, and each cost term is
//! `E[yᵀ W y] = trace(W Σ_yy) + μ_yᵀ W μ_y`. The initial moments are those the
//! Monte Carlo uses: `x_0` as given (or drawn from `N(x̂_0, P_0)` when the
//! prior is declared consistent), `x̂_0` as given. This holds for any `x̂_0`
//! and `P_0`, consistent with the truth or not, as in the paper.

use crate::lqr::FiniteLqr;
use crate::problem::{Problem, Selection};
use crate::simulate::FilterPlan;
use nalgebra::{DMatrix, DVector};

/// How the true initial state is distributed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Prior {
    /// `Δx_0` is the scenario's `x0`, exactly (the paper's setting).
    Fixed,
    /// `Δx_0 ~ N(x̂_0, P_0)`: the filter's prior is the truth.
    Consistent,
}

/// `E[J]` for `J = Σ_{k=1..K} Δx_kᵀ D Δx_k + Σ_{k=0..K−1} u_kᵀ E u_k`,
/// with the scenario's noise changes and load steps. Not defined under packet
/// loss (the gains then depend on which reports arrived): callers check
/// [`Problem::has_loss`] and report the Monte Carlo alone.
pub fn expected_cost(problem: &Problem, lqr: &FiniteLqr, slots: &[Selection], prior: Prior) -> f64 {
    let plan = FilterPlan::new(problem, slots);
    let model = &problem.model;
    let n = model.n();
    let n2 = 2 * n;
    let mut mu = DVector::<f64>::zeros(n2);
    let mut sig = DMatrix::<f64>::zeros(n2, n2);
    mu.rows_mut(n, n).copy_from(&model.x0_hat);
    match prior {
        Prior::Fixed => mu.rows_mut(0, n).copy_from(&model.x0),
        Prior::Consistent => {
            mu.rows_mut(0, n).copy_from(&model.x0_hat);
            sig.view_mut((0, 0), (n, n)).copy_from(&model.p0);
        }
    }
    let mut total = 0.0;
    for k in 0..problem.horizon() {
        let l = &lqr.l[k];
        // E[uᵀEu] with u = −L x̂.
        let lel = l.transpose() * &model.e * l;
        total += quad_moment(
            &lel,
            &mu.rows(n, n).into_owned(),
            &sig.view((n, n), (n, n)).into_owned(),
        );
        // Control and dynamics: F = [[A, −BL], [0, A − BL]], noise Q on x.
        let bl = &model.b * l;
        let mut f = DMatrix::<f64>::zeros(n2, n2);
        f.view_mut((0, 0), (n, n)).copy_from(&model.a);
        f.view_mut((0, n), (n, n)).copy_from(&(-&bl));
        f.view_mut((n, n), (n, n)).copy_from(&(&model.a - &bl));
        mu = &f * &mu;
        sig = &f * &sig * f.transpose();
        let mut q = sig.view_mut((0, 0), (n, n));
        q += problem.q_at(k);
        // A load step moves the true state only (Δx_k += δ): the mean of x.
        for step in problem.load_steps().iter().filter(|l| l.slot == k) {
            let mut x = mu.rows_mut(0, n);
            x += &step.delta;
        }
        // Measurement rows: x̂ ← (I − g hᵀ) x̂ + g hᵀ x + g v.
        for (sensor, row, gain) in &plan.updates[k] {
            let h = problem
                .rows_at(k)
                .of(*sensor)
                .nth(*row)
                .expect("plan rows come from the same sensor rows");
            let h = DVector::from_column_slice(h);
            let g = DVector::from_column_slice(gain);
            let ght = &g * h.transpose();
            let mut m = DMatrix::<f64>::identity(n2, n2);
            m.view_mut((n, 0), (n, n)).copy_from(&ght);
            let mut lower = m.view_mut((n, n), (n, n));
            lower -= &ght;
            mu = &m * &mu;
            sig = &m * &sig * m.transpose();
            let mut v = sig.view_mut((n, n), (n, n));
            v += &g * g.transpose();
        }
        sig = (&sig + sig.transpose()) * 0.5;
        total += quad_moment(
            &model.d,
            &mu.rows(0, n).into_owned(),
            &sig.view((0, 0), (n, n)).into_owned(),
        );
    }
    total
}

/// The cost of the noise-free loop (`w = v = 0`): the mean part of
/// [`expected_cost`] with `Prior::Fixed`, i.e. `J` of the deterministic
/// trajectory from `x0`, `x̂0` with the schedule's gains.
pub fn noise_free_cost(problem: &Problem, lqr: &FiniteLqr, slots: &[Selection]) -> f64 {
    let plan = FilterPlan::new(problem, slots);
    let model = &problem.model;
    let mut x = model.x0.clone();
    let mut xh = model.x0_hat.clone();
    let mut total = 0.0;
    for k in 0..problem.horizon() {
        let u = -(&lqr.l[k] * &xh);
        total += (u.transpose() * &model.e * &u)[(0, 0)];
        x = &model.a * &x + &model.b * &u;
        for step in problem.load_steps().iter().filter(|l| l.slot == k) {
            x += &step.delta;
        }
        xh = &model.a * &xh + &model.b * &u;
        for (sensor, row, gain) in &plan.updates[k] {
            let h = problem
                .rows_at(k)
                .of(*sensor)
                .nth(*row)
                .expect("plan rows come from the same sensor rows");
            let innov: f64 = h
                .iter()
                .zip(x.iter().zip(xh.iter()))
                .map(|(hi, (a, b))| hi * (a - b))
                .sum();
            for (i, g) in gain.iter().enumerate() {
                xh[i] += g * innov;
            }
        }
        total += (x.transpose() * &model.d * &x)[(0, 0)];
    }
    total
}

/// `E[yᵀ W y] = trace(W Σ) + μᵀ W μ`.
fn quad_moment(w: &DMatrix<f64>, mu: &DVector<f64>, sig: &DMatrix<f64>) -> f64 {
    (w.component_mul(sig)).sum() + (mu.transpose() * w * mu)[(0, 0)]
}
