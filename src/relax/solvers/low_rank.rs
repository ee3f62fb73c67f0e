//! The first-order relaxation's recursion and adjoint by the Woodbury
//! identity, for a diagonal `A` (the load-walk feeders' `ρI`) and few
//! measurement rows: `O(n² R)` per slot instead of the dense path's `O(n³)`,
//! and no `n × n` matrix per sensor.
//!
//! # The update
//!
//! Stack the rows of slot `k` whose weight is positive as the columns of
//! `H̃` (`n × r`), each scaled by `√(π_{i,k} q_{i,k})` (weight and delivery
//! probability), so `S_k = H̃ H̃ᵀ`. With `M_k = A P_{k−1} Aᵀ + Q_k` the
//! fractional update of [`super::first_order`] is, by Woodbury,
//!
//! ```text
//!   P_k = (M_k⁻¹ + H̃ H̃ᵀ)⁻¹ = M_k − G Uᵀ,   U = M_k H̃,  C = I + H̃ᵀ U,  G = U C⁻¹,
//! ```
//!
//! one `n × r` product, an `r × r` Cholesky factorisation and one `n × n`
//! rank-`r` update; `M_k = D P_{k−1} D + Q_k` costs `n²` for `A = D`
//! diagonal. No `M_k⁻¹` or `J_k` is ever formed.
//!
//! # The adjoint
//!
//! `B_k = P_k M_k⁻¹ A = (I − G H̃ᵀ) D` (since `Uᵀ M_k⁻¹ = H̃ᵀ`), so with
//! `Y = Λ_k G`, `S = Gᵀ Y` and `Z = Y − ½ H̃ S`,
//!
//! ```text
//!   B_kᵀ Λ_k B_k = D (Λ_k − H̃ Zᵀ − Z H̃ᵀ) D,
//! ```
//!
//! a rank-`2r` update; and `∂F/∂π_{i,k} = −⟨P_k Λ_k P_k, G_i⟩ =
//! −Σ_{rows h of i} q (P_k h)ᵀ Λ_k (P_k h)`, from `X = P_k H` for all rows
//! `H` of the slot's free sensors. One evaluation with its gradient costs
//! about `14 n² R` flops per slot with `R` rows in all (`2 n³` more for
//! `Z_1 = P_1 Λ_1 P_1` when a branch-and-bound cut is wanted), against about
//! `20 n³ + 4 N n²` on the dense path.
//!
//! # When it is used
//!
//! [`use_low_rank`]: `A` diagonal (exactly zero off the diagonal) and
//! `2 R ≤ n`. Both paths evaluate the same `F` and `∇F`; they differ by
//! rounding (`tests/relax_low_rank.rs` checks values, gradients, bounds and
//! solved weights against each other to 1e-9). The subtraction `M − G Uᵀ`
//! cancels where a row is very informative; the result is symmetrised and a
//! non-finite value is an error, as on the dense path, and the bound's
//! relative margin (`FO_REL_MARGIN = 1e-8`) is orders of magnitude above the
//! differences measured between the two paths.

use super::slot::Slot;
use crate::model::kalman::symmetrise;
use crate::model::problem::Problem;
use crate::util::linalg::is_diagonal;
use nalgebra::DMatrix;

/// Whether the low-rank path runs for `problem`'s relaxation: `A` diagonal
/// and at most `n / 2` measurement rows in all (beyond that the dense path
/// takes fewer flops).
pub(in crate::relax) fn use_low_rank(problem: &Problem) -> bool {
    is_diagonal(&problem.model.a) && 2 * problem.measurement_rows() <= problem.n()
}

/// Where one stacked row's weight comes from.
#[derive(Clone, Copy, Debug)]
pub(in crate::relax) enum Owner {
    /// The free weight `t` of the slot (index into `Slot::free`).
    Free(usize),
    /// A fixed positive weight.
    Fixed(f64),
}

/// One relaxed slot's rows.
#[derive(Clone, Debug)]
pub(in crate::relax) struct LrSlot {
    /// Every row of a sensor that is free or fixed positive, scaled by
    /// `√q` (delivery), as columns (`n × R_k`).
    pub(in crate::relax) h: DMatrix<f64>,
    /// The weight of each column.
    pub(in crate::relax) owner: Vec<Owner>,
}

/// The low-rank data of a relaxation.
#[derive(Clone, Debug)]
pub(in crate::relax) struct LowRank {
    /// Diagonal of `A`.
    pub(in crate::relax) d: Vec<f64>,
    /// `M_1 = A P_start Aᵀ + Q_1`.
    pub(in crate::relax) prior: DMatrix<f64>,
    pub(in crate::relax) slots: Vec<LrSlot>,
}

/// Buffers of one evaluation.
#[derive(Clone, Debug)]
pub(in crate::relax) struct LrWork {
    /// `M_1` of this run (the problem's, or a node's).
    pub(in crate::relax) m1: DMatrix<f64>,
    /// `P_k`.
    pub(in crate::relax) p: Vec<DMatrix<f64>>,
    /// `H̃` of each slot at the last evaluation.
    hw: Vec<DMatrix<f64>>,
    /// `G = U C⁻¹` of each slot.
    g: Vec<DMatrix<f64>>,
    m: DMatrix<f64>,
    lam: DMatrix<f64>,
}

impl LowRank {
    /// Buffers for `self`.
    pub(in crate::relax) fn work(&self) -> LrWork {
        let n = self.d.len();
        let z = DMatrix::zeros(n, n);
        LrWork {
            m1: self.prior.clone(),
            p: vec![z.clone(); self.slots.len()],
            hw: vec![DMatrix::zeros(n, 0); self.slots.len()],
            g: vec![DMatrix::zeros(n, 0); self.slots.len()],
            m: z.clone(),
            lam: z,
        }
    }

    /// `F(x)` with the slots' objective weights and free-weight offsets,
    /// leaving `P_k`, `H̃`, `G` in `work`. Eq. (riccati) in the
    /// information form, updated by Woodbury.
    pub(in crate::relax) fn forward(
        &self,
        q: &[DMatrix<f64>],
        slots: &[Slot],
        x: &[f64],
        work: &mut LrWork,
    ) -> Result<f64, String> {
        let n = self.d.len();
        let mut total = 0.0;
        for (j, slot) in self.slots.iter().enumerate() {
            if j == 0 {
                work.m.copy_from(&work.m1);
            } else {
                // M = D P D + Q by columns (no checked index products: at
                // n = 140 this and the other O(n²) loops of a slot cost
                // more than its O(n² R) products when indexed by (r, c)).
                let p = work.p[j - 1].as_slice().chunks_exact(n);
                let qj = q[j].as_slice().chunks_exact(n);
                let m = work.m.as_mut_slice().chunks_exact_mut(n);
                for ((mc, (pc, qc)), &dc) in m.zip(p.zip(qj)).zip(&self.d) {
                    for (((x, &pv), &qv), &dr) in mc.iter_mut().zip(pc).zip(qc).zip(&self.d) {
                        *x = dr * pv * dc + qv;
                    }
                }
            }
            if work.m.as_slice().iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "the prediction A P Aᵀ + Q of slot {} is not finite",
                    j + 1
                ));
            }
            let weights: Vec<(usize, f64)> = slot
                .owner
                .iter()
                .enumerate()
                .map(|(c, o)| {
                    (
                        c,
                        match *o {
                            Owner::Free(t) => x[slots[j].off + t],
                            Owner::Fixed(v) => v,
                        },
                    )
                })
                .filter(|&(_, v)| v > 0.0)
                .collect();
            let r = weights.len();
            let hw = &mut work.hw[j];
            if hw.ncols() != r {
                *hw = DMatrix::zeros(n, r);
            }
            for (a, &(c, v)) in weights.iter().enumerate() {
                let s = v.sqrt();
                for (dst, src) in hw.column_mut(a).iter_mut().zip(slot.h.column(c).iter()) {
                    *dst = s * src;
                }
            }
            let p = &mut work.p[j];
            p.copy_from(&work.m);
            if r > 0 {
                let u = &work.m * &*hw;
                let mut cm = hw.tr_mul(&u);
                for i in 0..r {
                    cm[(i, i)] += 1.0;
                }
                let cm = crate::relax::svec::symmetrised(&cm);
                let chol = cm.cholesky().ok_or_else(|| {
                    format!(
                        "the update matrix I + H M Hᵀ of slot {} is not positive definite",
                        j + 1
                    )
                })?;
                // G = U C⁻¹ = (C⁻¹ Uᵀ)ᵀ.
                let g = chol.solve(&u.transpose()).transpose();
                p.gemm(-1.0, &g, &u.transpose(), 1.0);
                work.g[j] = g;
            } else {
                work.g[j] = DMatrix::zeros(n, 0);
            }
            symmetrise_in_place(p);
            total += crate::relax::svec::dot(&slots[j].w, p);
        }
        if !total.is_finite() {
            return Err("the relaxed objective is not finite".into());
        }
        Ok(total)
    }

    /// The adjoint pass after [`LowRank::forward`]: `∂F/∂π` into `grad`
    /// (free weight `t` of slot `k` at `slots[k].off + t`), leaving `Λ_1` in
    /// `work` for [`LowRank::z_first`].
    pub(in crate::relax) fn backward(&self, slots: &[Slot], grad: &mut [f64], work: &mut LrWork) {
        let k = self.slots.len();
        if k == 0 {
            return;
        }
        grad.fill(0.0);
        work.lam.copy_from(&slots[k - 1].w);
        for j in (0..k).rev() {
            let slot = &self.slots[j];
            let p = &work.p[j];
            // X = P H, Y = Λ X: ∂F/∂π for column c is −x_cᵀ y_c, summed
            // over the rows of its sensor.
            let xm = p * &slot.h;
            let ym = &work.lam * &xm;
            for (c, o) in slot.owner.iter().enumerate() {
                if let Owner::Free(t) = *o {
                    let (xc, yc) = (xm.column(c), ym.column(c));
                    let d: f64 = xc
                        .as_slice()
                        .iter()
                        .zip(yc.as_slice())
                        .map(|(a, b)| a * b)
                        .sum();
                    grad[slots[j].off + t] -= d;
                }
            }
            if j == 0 {
                break;
            }
            // Λ_{j−1} = W_{j−1} + D (Λ − H̃ Zᵀ − Z H̃ᵀ) D.
            let hw = &work.hw[j];
            if hw.ncols() > 0 {
                let g = &work.g[j];
                let y = &work.lam * g;
                let s = g.tr_mul(&y);
                let mut z = y;
                z.gemm(-0.5, hw, &s, 1.0);
                let zt = z.transpose();
                let hwt = hw.transpose();
                work.lam.gemm(-1.0, hw, &zt, 1.0);
                work.lam.gemm(-1.0, &z, &hwt, 1.0);
            }
            // Λ ← sym(Λ) scaled by d_r d_c, plus sym(W_{j−1}): each pair
            // (r, c), (c, r) once, column c against row c of the columns
            // after it.
            let n = self.d.len();
            let wprev = slots[j - 1].w.as_slice();
            let lam = work.lam.as_mut_slice();
            for (c, &dc) in self.d.iter().enumerate() {
                let (head, later) = lam.split_at_mut((c + 1) * n);
                let (upper, below) = head[c * n..].split_at_mut(c + 1);
                let (w_col, w_later) = (&wprev[c * n..(c + 1) * n], &wprev[(c + 1) * n..]);
                let x = upper[c];
                upper[c] = 0.5 * (x + x) * dc * dc + 0.5 * (w_col[c] + w_col[c]);
                let rows = self.d[c + 1..].iter().zip(&w_col[c + 1..]);
                let cols = later.chunks_exact_mut(n).zip(w_later.chunks_exact(n));
                for ((x, (&dr, &w_rc)), (other, w_other)) in below.iter_mut().zip(rows).zip(cols) {
                    let v = 0.5 * (*x + other[c]) * dr * dc + 0.5 * (w_rc + w_other[c]);
                    *x = v;
                    other[c] = v;
                }
            }
        }
    }
}

impl LowRank {
    /// `Z_1 = P_1 Λ_1 P_1` after [`LowRank::backward`] (the cut's
    /// `−∂F/∂J`, `super::super::tail`), into `z`.
    pub(in crate::relax) fn z_first(&self, work: &LrWork, z: &mut DMatrix<f64>) {
        let Some(p) = work.p.first() else {
            z.fill(0.0);
            return;
        };
        let pl = p * &work.lam;
        z.gemm(1.0, &pl, p, 0.0);
    }
}

/// `m ← (m + mᵀ)/2` (the covariance kernels' [`symmetrise`], the same
/// operation on the same entries).
fn symmetrise_in_place(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    symmetrise(m.as_mut_slice(), n);
}
