//! The continuous relaxations of the mixed-integer program over the linear
//! estimator's coefficients, built as Clarabel's `s = b − Ax ∈ K` and solved
//! at one node of the search (some selections fixed to 0 or 1).
//!
//! # The data
//!
//! Measurement `m` is one whitened row `h_m` of sensor `i` at slot `t`:
//! `y_m = h_mᵀx_t + v_m`, `v_m ~ N(0, 1)` independent of everything else.
//! With the unconditional moments `S_t = Cov(x_t)` (`S_t = A S_{t−1}Aᵀ + Q_t`
//! from `S_0 = P_0`), the estimator of `u_jᵀx_k` (a direction of `W_k`) from
//! the measurements of slots `≤ k` with coefficients `ℓ` has error variance
//!
//! ```text
//!   u_jᵀS_k u_j − 2 cᵀℓ + ℓᵀ G ℓ + ℓᵀℓ,   c_m = Cov(h_mᵀx_t, u_jᵀx_k),
//!                                         G_mm' = Cov(h_mᵀx_t, h_m'ᵀx_t').
//! ```
//!
//! The cross moments follow from `Cov(x_t, x_k) = S_t (A^{k−t})ᵀ` for `t ≤ k`:
//! `g_{m,k} = Cov(h_mᵀx_t, x_k)` starts at `h_mᵀS_t` and is multiplied by `Aᵀ`
//! once per slot. `W_k = Σ_j λ_j u_j u_jᵀ` (eigenvectors; `u_j = e_j`,
//! `λ_j = 1` for the trace) splits `trace(W_k E_k)` into one such row per
//! direction, each with coefficients of its own.
//!
//! # The two relaxations
//!
//! A selection `z_{t,i} ∈ {0, 1}` (`Σ_i z_{t,i} = s`) switches off every
//! coefficient on sensor `i`'s rows at slot `t` when it is 0. Relaxing
//! `z ∈ [0, 1]`:
//!
//! * **big-M** (Dutta, Wilde & Smith's): `|ℓ_m| ≤ M z_{t,i}`, the noise term
//!   `ℓᵀℓ` unchanged. `M_{k,j} = (Σ_t max_{sel at t} Σ_{m ∈ sel} c_m²)^{1/2}`
//!   is valid for every schedule: the optimal coefficients on a set `S` of
//!   measurements are `ℓ_S = (G_S + I)⁻¹ c_S`, and `(G_S + I)⁻¹ ⪯ I`, so
//!   `|ℓ_m| ≤ ‖ℓ_S‖ ≤ ‖c_S‖ ≤ M`.
//! * **perspective**: the noise term of the rows of `(t, i)` becomes
//!   `Σ λ_j ℓ_m² / z_{t,i}`, written `‖v‖² ≤ τ z` (a rotated second-order
//!   cone, one per free `(t, i)` over all its coefficients) with `τ` in the
//!   objective. At a fractional `z` the minimum over `ℓ` is the MMSE error
//!   with noise variance `1/z` on those rows, that is the Kalman filter with
//!   information `z hhᵀ`: exactly the weight relaxation of `relax::solvers::sdp`,
//!   so the root bound of this form equals `relaxed`'s (tested).
//!
//! A selection fixed to 0 removes its coefficients; one fixed to 1 keeps
//! them with the plain noise term and no `z`. Both relaxations are exact
//! when every `z` is 0 or 1, so a leaf's value is its schedule's cost.
//!
//! # How safe the bound is
//!
//! The node's value is Clarabel's, at its tolerances, less a margin
//! ([`NodeSolve::bound`]); it is not rounded-safe the way `relaxed`'s dual
//! certificate is. The tests compare it with brute force.

use crate::model::problem::Problem;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    SupportedConeT::{NonnegativeConeT, SecondOrderConeT, ZeroConeT},
};
use nalgebra::DMatrix;

/// Which continuous relaxation of the selection constraints a node solves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// `|ℓ| ≤ M z`: the formulation of Dutta, Wilde & Smith.
    BigM,
    /// `ℓ²/z` on the noise term: the convex hull of each sensor's on/off term.
    Perspective,
}

impl Form {
    /// The name used in labels and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Form::BigM => "big-m",
            Form::Perspective => "perspective",
        }
    }
}

/// One measurement row.
#[derive(Clone, Debug)]
struct Meas {
    /// Index into [`Estimation::pairs`] of its `(slot, sensor)`.
    pair: usize,
    slot: usize,
}

/// One direction `λ u uᵀ` of a slot's weight, with its data.
#[derive(Clone, Debug)]
struct Direction {
    slot: usize,
    lambda: f64,
    /// `u_jᵀ S_k u_j`.
    prior: f64,
    /// `c_m` for the measurements of slots `≤ slot`, in measurement order.
    c: Vec<f64>,
    /// The big-M constant.
    big_m: f64,
}

/// The schedule-independent data of the mixed-integer program of a problem.
#[derive(Clone, Debug)]
pub struct Estimation {
    /// The `(slot, sensor)` of every available sensor, by slot then sensor.
    pub pairs: Vec<(usize, usize)>,
    /// `pair_of[t][i]`: index into `pairs` of `(t, i)`, `None` when `i` is
    /// unavailable at `t`.
    pair_of: Vec<Vec<Option<usize>>>,
    meas: Vec<Meas>,
    /// `meas_upto[k]`: measurements of slots `< k` (`k = 0..=K`).
    meas_upto: Vec<usize>,
    /// Measurement Gram matrix `G`, row-major `M × M`.
    gram: Vec<f64>,
    dirs: Vec<Direction>,
    /// Sensors per slot.
    s: usize,
    horizon: usize,
}

/// What one node's relaxation gave.
#[derive(Clone, Debug)]
pub struct NodeSolve {
    /// A lower bound on every schedule that agrees with the node's fixings.
    pub bound: f64,
    /// `z` per pair (fixed pairs at their value).
    pub z: Vec<f64>,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Largest number of nonzeros a node's quadratic may have before the
/// formulation refuses the problem (about 0.5 GB of CSC).
pub const MAX_HESSIAN_NNZ: usize = 30_000_000;

impl Estimation {
    /// The data of `problem` (filter-covariance objectives, no packet loss:
    /// the caller checks).
    pub fn new(problem: &Problem) -> Result<Estimation, String> {
        let n = problem.n();
        let horizon = problem.horizon();
        let a = &problem.model.a;
        let mut pairs = Vec::new();
        let mut meas = Vec::new();
        let mut h_rows: Vec<Vec<f64>> = Vec::new();
        let mut meas_upto = vec![0];
        for t in 0..horizon {
            for i in 0..problem.n_sensors() {
                if !problem.is_available(t, i) {
                    continue;
                }
                pairs.push((t, i));
                for row in problem.rows_at(t).of(i) {
                    meas.push(Meas {
                        pair: pairs.len() - 1,
                        slot: t,
                    });
                    h_rows.push(row.to_vec());
                }
            }
            meas_upto.push(meas.len());
        }
        let mut pair_of = vec![vec![None; problem.n_sensors()]; horizon];
        for (p, &(t, i)) in pairs.iter().enumerate() {
            pair_of[t][i] = Some(p);
        }
        let mm = meas.len();
        // Per slot: the unconditional moment S_k and the directions of W_k.
        let mut s_prev = problem.p0().clone();
        let mut moments = Vec::with_capacity(horizon);
        for k in 0..horizon {
            let s_k = a * &s_prev * a.transpose() + problem.q_at(k);
            moments.push(s_k.clone());
            s_prev = s_k;
        }
        let weights = problem.objective.slot_weights();
        let mut dirs = Vec::new();
        let mut hessian_nnz = 0usize;
        // g[m] = Cov(h_mᵀx_{t(m)}, x_k) for the current k, row vectors.
        let mut g: Vec<Vec<f64>> = Vec::with_capacity(mm);
        let mut gram = vec![0.0; mm * mm];
        for k in 0..horizon {
            // Advance the earlier measurements one slot (·Aᵀ), then add slot k's.
            for gm in g.iter_mut() {
                let v = DMatrix::from_row_slice(1, n, gm) * a.transpose();
                gm.copy_from_slice(v.as_slice());
            }
            for (m, h) in h_rows
                .iter()
                .enumerate()
                .take(meas_upto[k + 1])
                .skip(meas_upto[k])
            {
                let v = DMatrix::from_row_slice(1, n, h) * &moments[k];
                g.push(v.as_slice().to_vec());
                // Gram row/column of m against every measurement up to slot k.
                for (m2, gm2) in g.iter().enumerate() {
                    let val: f64 = gm2.iter().zip(h).map(|(x, y)| x * y).sum();
                    gram[m2 * mm + m] = val;
                    gram[m * mm + m2] = val;
                }
            }
            let (lams, us) = match (&problem.objective, weights) {
                (crate::model::Objective::Trace, _) => {
                    let us: Vec<Vec<f64>> = (0..n)
                        .map(|j| (0..n).map(|r| f64::from(r == j)).collect())
                        .collect();
                    (vec![1.0; n], us)
                }
                (crate::model::Objective::Weighted(w), _) => directions(w),
                (_, Some(ws)) => directions(&ws[k]),
                _ => return Err("an objective the mixed-integer program cannot read".into()),
            };
            let upto = meas_upto[k + 1];
            for (lambda, u) in lams.into_iter().zip(us) {
                let su = &moments[k] * nalgebra::DVector::from_column_slice(&u);
                let prior: f64 = su.iter().zip(&u).map(|(x, y)| x * y).sum();
                let c: Vec<f64> = g
                    .iter()
                    .map(|gm| gm.iter().zip(&u).map(|(x, y)| x * y).sum())
                    .collect();
                // Σ_t max over the slot's selections of the selected rows' c².
                let mut per_pair = vec![0.0; pairs.len()];
                for (m, cm) in c.iter().enumerate() {
                    per_pair[meas[m].pair] += cm * cm;
                }
                let mut m2 = 0.0;
                for (t, slot_pairs) in pair_of.iter().enumerate().take(k + 1) {
                    let best = problem
                        .choices(t)
                        .iter()
                        .map(|sel| {
                            sel.iter()
                                .map(|&i| slot_pairs[i].map_or(0.0, |p| per_pair[p]))
                                .sum::<f64>()
                        })
                        .fold(0.0, f64::max);
                    m2 += best;
                }
                hessian_nnz += upto * (upto + 1) / 2;
                dirs.push(Direction {
                    slot: k,
                    lambda,
                    prior,
                    c,
                    big_m: m2.sqrt() * (1.0 + 1e-9) + 1e-12,
                });
            }
            if hessian_nnz > MAX_HESSIAN_NNZ {
                return Err(format!(
                    "the mixed-integer program's quadratic would have more than {MAX_HESSIAN_NNZ} \
                     nonzeros (n = {n}, {mm} measurement rows over K = {horizon}); use a shorter horizon"
                ));
            }
        }
        Ok(Estimation {
            pairs,
            pair_of,
            meas,
            meas_upto,
            gram,
            dirs,
            s: problem.slots_per_step,
            horizon,
        })
    }

    /// Index into [`Estimation::pairs`] of sensor `i` at slot `t`, `None`
    /// when it is unavailable there.
    pub fn pair(&self, t: usize, i: usize) -> Option<usize> {
        self.pair_of[t][i]
    }

    /// Per slot, the free pairs and the number of pairs fixed on.
    fn slot_fixings(&self, fixed: &[Option<bool>]) -> (Vec<Vec<usize>>, Vec<usize>) {
        let mut slot_free: Vec<Vec<usize>> = vec![Vec::new(); self.horizon];
        let mut slot_on = vec![0usize; self.horizon];
        for (p, &(t, _)) in self.pairs.iter().enumerate() {
            match fixed[p] {
                None => slot_free[t].push(p),
                Some(true) => slot_on[t] += 1,
                Some(false) => {}
            }
        }
        (slot_free, slot_on)
    }

    /// Whether every slot can still get an admissible selection under
    /// `fixed`: at most `s` pairs on and at least `s` not off.
    pub fn fixings_feasible(&self, fixed: &[Option<bool>]) -> bool {
        let (slot_free, slot_on) = self.slot_fixings(fixed);
        self.admissible(&slot_free, &slot_on)
    }

    fn admissible(&self, slot_free: &[Vec<usize>], slot_on: &[usize]) -> bool {
        (0..self.horizon).all(|t| slot_on[t] <= self.s && slot_on[t] + slot_free[t].len() >= self.s)
    }

    /// Nonzeros of the node quadratic's upper triangle at the root.
    pub fn hessian_nnz(&self) -> usize {
        self.dirs
            .iter()
            .map(|d| {
                let r = self.meas_upto[d.slot + 1];
                r * (r + 1) / 2
            })
            .sum()
    }

    /// Number of coefficient variables at the root.
    pub fn coefficients(&self) -> usize {
        self.dirs.iter().map(|d| self.meas_upto[d.slot + 1]).sum()
    }

    /// Solves the relaxation `form` at the node that fixes `fixed[p]` (per
    /// pair: `None` free, `Some(on)`). `None` when the fixings leave some
    /// slot without an admissible selection, when every selection is fixed
    /// (the value is the schedule's cost, which the caller evaluates
    /// exactly), or when the solver fails.
    pub fn solve(&self, form: Form, fixed: &[Option<bool>]) -> Option<NodeSolve> {
        let npairs = self.pairs.len();
        let (slot_free, slot_on) = self.slot_fixings(fixed);
        if !self.admissible(&slot_free, &slot_on) || fixed.iter().all(Option::is_some) {
            return None;
        }
        // Retained measurements (their pair not fixed off), in order.
        let kept: Vec<usize> = (0..self.meas.len())
            .filter(|&m| fixed[self.meas[m].pair] != Some(false))
            .collect();
        let mut kept_upto = vec![0usize; self.horizon + 1];
        for &m in &kept {
            kept_upto[self.meas[m].slot + 1] += 1;
        }
        for k in 0..self.horizon {
            kept_upto[k + 1] += kept_upto[k];
        }
        // Variables: coefficients per direction, then z and τ per free pair.
        let mut dir_base = Vec::with_capacity(self.dirs.len());
        let mut nv = 0usize;
        for d in &self.dirs {
            dir_base.push(nv);
            nv += kept_upto[d.slot + 1];
        }
        let n_coef = nv;
        let mut z_of = vec![usize::MAX; npairs];
        let free: Vec<usize> = (0..npairs).filter(|&p| fixed[p].is_none()).collect();
        for &p in &free {
            z_of[p] = nv;
            nv += 1;
        }
        let mut tau_of = vec![usize::MAX; npairs];
        if form == Form::Perspective {
            for &p in &free {
                tau_of[p] = nv;
                nv += 1;
            }
        }
        // The quadratic (upper triangle, by columns) and the linear term.
        let mut q = vec![0.0; nv];
        let mut constant = 0.0;
        let mut colptr = Vec::with_capacity(nv + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for (d, &base) in self.dirs.iter().zip(&dir_base) {
            constant += d.lambda * d.prior;
            let r = kept_upto[d.slot + 1];
            let two_l = 2.0 * d.lambda;
            for b in 0..r {
                let mb = kept[b];
                let row = &self.gram[mb * self.meas.len()..];
                for (a, &ma) in kept.iter().enumerate().take(b + 1) {
                    let mut v = row[ma];
                    if a == b {
                        let plain = form == Form::BigM || fixed[self.meas[mb].pair].is_some();
                        if plain {
                            v += 1.0;
                        }
                    }
                    rowval.push(base + a);
                    nzval.push(two_l * v);
                }
                colptr.push(rowval.len());
                q[base + b] = -two_l * d.c[mb];
            }
        }
        for _ in n_coef..nv {
            colptr.push(rowval.len());
        }
        for &p in &free {
            if tau_of[p] != usize::MAX {
                q[tau_of[p]] = 1.0;
            }
        }
        let p_mat = CscMatrix::new(nv, nv, colptr, rowval, nzval);

        // Constraints as triplets (row, column, value) and b, cone by cone.
        let mut trip: Vec<(usize, usize, f64)> = Vec::new();
        let mut b = Vec::new();
        let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
        let mut rows = 0usize;
        let mut zero_rows = 0;
        for t in 0..self.horizon {
            if slot_free[t].is_empty() {
                continue;
            }
            for &p in &slot_free[t] {
                trip.push((rows, z_of[p], 1.0));
            }
            b.push((self.s - slot_on[t]) as f64);
            rows += 1;
            zero_rows += 1;
        }
        if zero_rows > 0 {
            cones.push(ZeroConeT(zero_rows));
        }
        let mut nonneg = 0;
        for &p in &free {
            trip.push((rows, z_of[p], -1.0));
            b.push(0.0);
            trip.push((rows + 1, z_of[p], 1.0));
            b.push(1.0);
            rows += 2;
            nonneg += 2;
        }
        if form == Form::BigM {
            for (d, &base) in self.dirs.iter().zip(&dir_base) {
                for (a, &m) in kept.iter().enumerate().take(kept_upto[d.slot + 1]) {
                    let zc = z_of[self.meas[m].pair];
                    if zc == usize::MAX {
                        continue;
                    }
                    trip.push((rows, base + a, 1.0));
                    trip.push((rows, zc, -d.big_m));
                    trip.push((rows + 1, base + a, -1.0));
                    trip.push((rows + 1, zc, -d.big_m));
                    b.push(0.0);
                    b.push(0.0);
                    rows += 2;
                    nonneg += 2;
                }
            }
        }
        if nonneg > 0 {
            cones.push(NonnegativeConeT(nonneg));
        }
        if form == Form::Perspective {
            // Per free pair: (τ + z, τ − z, 2√λ ℓ over every direction).
            let mut members: Vec<Vec<(usize, f64)>> = vec![Vec::new(); npairs];
            for (d, &base) in self.dirs.iter().zip(&dir_base) {
                let w = 2.0 * d.lambda.sqrt();
                for (a, &m) in kept.iter().enumerate().take(kept_upto[d.slot + 1]) {
                    let p = self.meas[m].pair;
                    if fixed[p].is_none() {
                        members[p].push((base + a, w));
                    }
                }
            }
            for &p in &free {
                trip.push((rows, tau_of[p], -1.0));
                trip.push((rows, z_of[p], -1.0));
                trip.push((rows + 1, tau_of[p], -1.0));
                trip.push((rows + 1, z_of[p], 1.0));
                b.push(0.0);
                b.push(0.0);
                for (e, &(col, w)) in members[p].iter().enumerate() {
                    trip.push((rows + 2 + e, col, -w));
                    b.push(0.0);
                }
                let dim = 2 + members[p].len();
                rows += dim;
                cones.push(SecondOrderConeT(dim));
            }
        }
        let a_mat = CscMatrix::new_from_triplets(
            rows,
            nv,
            trip.iter().map(|e| e.0).collect(),
            trip.iter().map(|e| e.1).collect(),
            trip.iter().map(|e| e.2).collect(),
        );
        let settings = DefaultSettings {
            verbose: false,
            max_iter: 200,
            // A single-threaded direct solver: the same answer on every run.
            direct_solve_method: "qdldl".to_string(),
            ..DefaultSettings::default()
        };
        crate::relax::lapack::ensure_linked();
        let mut solver = DefaultSolver::new(&p_mat, &q, &a_mat, &b, &cones, settings).ok()?;
        solver.solve();
        let sol = &solver.solution;
        let margin_rel = match sol.status {
            SolverStatus::Solved => 1e-7,
            SolverStatus::AlmostSolved => 1e-4,
            _ => return None,
        };
        let lo = sol.obj_val.min(sol.obj_val_dual) + constant;
        if !lo.is_finite() {
            return None;
        }
        let bound = lo - margin_rel * (1.0 + lo.abs()) - (sol.obj_val - sol.obj_val_dual).abs();
        let z = (0..npairs)
            .map(|p| match fixed[p] {
                Some(on) => f64::from(u8::from(on)),
                None => sol.x[z_of[p]].clamp(0.0, 1.0),
            })
            .collect();
        Some(NodeSolve {
            bound,
            z,
            iterations: sol.iterations,
        })
    }
}

/// The eigen-directions `λ_j u_j` of a symmetric PSD weight with
/// `λ_j > 10⁻¹² · max λ` (the rest cannot change the objective).
fn directions(w: &DMatrix<f64>) -> (Vec<f64>, Vec<Vec<f64>>) {
    let eig = nalgebra::SymmetricEigen::new(w.clone());
    let top = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let mut lams = Vec::new();
    let mut us = Vec::new();
    for (j, &l) in eig.eigenvalues.iter().enumerate() {
        if l > 1e-12 * top && l > 0.0 {
            lams.push(l);
            us.push(eig.eigenvectors.column(j).iter().cloned().collect());
        }
    }
    (lams, us)
}
