//! A lower bound from an approximate dual solution that floating-point error
//! and solver tolerances cannot push above the true optimum.
//!
//! Clarabel solves `min cᵀx  s.t.  s = b − Ax ∈ K` (here `P = 0`); its dual
//! is `max −bᵀz  s.t.  Aᵀz + c = 0,  z ∈ K*`. The reported dual objective is
//! a lower bound only if `z` is exactly dual feasible, and an interior-point
//! `z` is not: `r = Aᵀz + c` is small (≈ tolerance) but nonzero. For *any*
//! `z̃ ∈ K*` and any primal-feasible `x` (`s = b − Ax ∈ K`) one has, exactly,
//!
//! ```text
//!     cᵀx = rᵀx − z̃ᵀAx = rᵀx − bᵀz̃ + z̃ᵀs  ≥  −bᵀz̃ + rᵀx,     r = Aᵀz̃ + c,
//! ```
//!
//! because `z̃ᵀs ≥ 0`. So if the point `x*` we want to bound (the true
//! optimal schedule, see `sdp.rs`) is known to lie in a region `R`,
//! `cᵀx* ≥ −bᵀz̃ + min_{x∈R} rᵀx`. This module
//!
//! 1. moves `z` into `K*` with a margin (nonnegative parts clipped at 0, each
//!    PSD block shifted by `t·I` with `t` = its most negative eigenvalue plus
//!    a margin for the eigensolver's own error), recomputes `r` from that `z̃`
//!    itself (not from the solver's residuals);
//! 2. bounds `min_{x∈R} rᵀx` in closed form for three kinds of region that
//!    describe the relaxation's variables ([`Region`]);
//! 3. subtracts a floating-point slack for the sums it evaluates
//!    (`γ = (m + n + 16)·ε` times the sums of absolute values involved).
//!
//! The result is a bound that is at most the dual objective, usually below it
//! by about `tolerance × (size of the region)`.

use super::svec;
use super::RelaxError;
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use nalgebra::DMatrix;

/// Problem data in Clarabel's form, kept for certification.
#[derive(Clone, Debug)]
pub struct ConicData {
    /// Constraint matrix `A` of `s = b − Ax ∈ K`.
    pub a: CscMatrix<f64>,
    /// Right-hand side `b`.
    pub b: Vec<f64>,
    /// Linear objective `c`.
    pub c: Vec<f64>,
    /// The cones, in row order.
    pub cones: Vec<SupportedConeT<f64>>,
}

/// A set known to contain the point whose objective is to be bounded; the
/// pieces must cover every variable exactly once.
#[derive(Clone, Debug)]
pub enum Region {
    /// `lo ≤ x_var ≤ hi`.
    Interval {
        /// Variable index.
        var: usize,
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// `0 ⪯ smat(x[start ..]) ⪯ upper` (`upper` positive definite).
    PsdBelow {
        /// First variable of the `svec` block.
        start: usize,
        /// The upper bound matrix.
        upper: DMatrix<f64>,
    },
    /// `smat(x[start_j ..]) ⪰ 0` (order `d_j`) for every block and
    /// `Σ_j trace ≤ budget`.
    TraceBudget {
        /// `(start, d)` of each block.
        blocks: Vec<(usize, usize)>,
        /// Upper bound on the sum of the traces.
        budget: f64,
    },
}

/// A certified lower bound and how it was obtained.
#[derive(Clone, Debug)]
pub struct Certificate {
    /// The bound: `−bᵀz̃ + min_R rᵀx − slack`.
    pub bound: f64,
    /// `−bᵀz̃` alone (≈ the solver's dual objective).
    pub dual_objective: f64,
    /// `min_R rᵀx` (≤ 0): what the dual residual may cost.
    pub residual_term: f64,
    /// Floating-point slack subtracted.
    pub fp_slack: f64,
    /// `‖Aᵀz̃ + c‖∞`.
    pub residual_inf: f64,
    /// Largest shift applied to a PSD block of `z` to make it PSD.
    pub max_shift: f64,
}

/// Certifies `−bᵀz̃ + min_R (Aᵀz̃ + c)ᵀx` for the solver's dual `z`.
pub fn certify(data: &ConicData, z: &[f64], region: &[Region]) -> Result<Certificate, RelaxError> {
    let m = data.b.len();
    let n = data.c.len();
    if z.len() != m || data.a.m != m || data.a.n != n {
        return Err(RelaxError::BadData(format!(
            "certificate: dimensions disagree (z {}, b {m}, A {}×{}, c {n})",
            z.len(),
            data.a.m,
            data.a.n
        )));
    }
    if z.iter().any(|v| !v.is_finite()) {
        return Err(RelaxError::BadData(
            "certificate: the solver's dual solution is not finite".into(),
        ));
    }
    let (zt, max_shift) = into_dual_cone(&data.cones, z)?;

    // r = Aᵀz̃ + c and, for the slack, |c| + |A|ᵀ|z̃|.
    let a = &data.a;
    let mut r = data.c.clone();
    let mut r_abs: Vec<f64> = data.c.iter().map(|v| v.abs()).collect();
    for j in 0..n {
        for p in a.colptr[j]..a.colptr[j + 1] {
            let t = a.nzval[p] * zt[a.rowval[p]];
            r[j] += t;
            r_abs[j] += t.abs();
        }
    }
    let dual_objective = -data.b.iter().zip(&zt).map(|(b, z)| b * z).sum::<f64>();
    let dual_abs: f64 = data.b.iter().zip(&zt).map(|(b, z)| (b * z).abs()).sum();

    let mut covered = vec![false; n];
    let mut cover = |j: usize| -> Result<(), RelaxError> {
        match covered.get_mut(j) {
            Some(seen @ false) => {
                *seen = true;
                Ok(())
            }
            _ => Err(RelaxError::BadData(format!(
                "certificate: variable {j} is outside the problem or covered twice"
            ))),
        }
    };
    let mut residual_term = 0.0;
    // Σ_j (|c| + |A|ᵀ|z̃|)_j · max_R |x_j|: how far rounding in r can move rᵀx.
    let mut r_err = 0.0;
    for piece in region {
        match piece {
            Region::Interval { var, lo, hi } => {
                cover(*var)?;
                let rv = r[*var];
                residual_term += (rv * lo).min(rv * hi);
                r_err += r_abs[*var] * lo.abs().max(hi.abs());
            }
            Region::PsdBelow { start, upper } => {
                let d = upper.nrows();
                for j in *start..*start + svec::len(d) {
                    cover(j)?;
                }
                let rm = svec::smat(&r[*start..*start + svec::len(d)], d);
                residual_term += min_over_psd_interval(&rm, upper)?;
                for c in 0..d {
                    for rr in 0..=c {
                        let xmax = svec::scale(rr, c) * (upper[(rr, rr)] * upper[(c, c)]).sqrt();
                        r_err += r_abs[start + svec::index(rr, c)] * xmax;
                    }
                }
            }
            Region::TraceBudget { blocks, budget } => {
                // ⟨R_j, T_j⟩ ≥ λ_min(R_j)·trace(T_j), and the traces are
                // nonnegative with sum ≤ budget.
                let mut worst: f64 = 0.0;
                for &(start, d) in blocks {
                    for j in start..start + svec::len(d) {
                        cover(j)?;
                    }
                    let rm = svec::smat(&r[start..start + svec::len(d)], d);
                    let (lo, _) = svec::eig_range(&rm).ok_or_else(|| {
                        RelaxError::BadData("certificate: residual block not finite".into())
                    })?;
                    // The eigensolver's error is below d·ε·‖R‖_F.
                    let lo = lo - (d as f64) * f64::EPSILON * rm.norm();
                    worst = worst.min(lo);
                    for c in 0..d {
                        for rr in 0..=c {
                            let xmax = if rr == c {
                                *budget
                            } else {
                                std::f64::consts::SQRT_2 * 0.5 * budget
                            };
                            r_err += r_abs[start + svec::index(rr, c)] * xmax;
                        }
                    }
                }
                residual_term += worst * budget;
            }
        }
    }
    if let Some(j) = covered.iter().position(|&c| !c) {
        return Err(RelaxError::BadData(format!(
            "certificate: variable {j} has no known region"
        )));
    }
    let gamma = (m + n + 16) as f64 * f64::EPSILON;
    let fp_slack = gamma * (dual_abs + r_err + residual_term.abs());
    let residual_inf = r.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
    let bound = dual_objective + residual_term - fp_slack;
    if !bound.is_finite() {
        return Err(RelaxError::BadData(
            "certificate: the bound is not finite".into(),
        ));
    }
    Ok(Certificate {
        bound,
        dual_objective,
        residual_term,
        fp_slack,
        residual_inf,
        max_shift,
    })
}

/// `z̃ ∈ K*` near `z`: zero-cone parts unchanged (the dual of `{0}` is
/// everything), nonnegative parts clipped, PSD blocks shifted by `t·I`.
fn into_dual_cone(cones: &[SupportedConeT<f64>], z: &[f64]) -> Result<(Vec<f64>, f64), RelaxError> {
    let mut zt = z.to_vec();
    let mut at = 0;
    let mut max_shift: f64 = 0.0;
    for cone in cones {
        match *cone {
            SupportedConeT::ZeroConeT(d) => at += d,
            SupportedConeT::NonnegativeConeT(d) => {
                for v in &mut zt[at..at + d] {
                    *v = v.max(0.0);
                }
                at += d;
            }
            SupportedConeT::PSDTriangleConeT(d) => {
                let len = svec::len(d);
                let block = svec::smat(&zt[at..at + len], d);
                let eig = svec::eigen(&block).ok_or_else(|| {
                    RelaxError::BadData("certificate: dual PSD block not finite".into())
                })?;
                let lo = eig
                    .eigenvalues
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min);
                let big = eig.eigenvalues.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                // Backward error of the symmetric QR algorithm is a small
                // multiple of d·ε·‖Z‖; shift past it so z̃ is PSD for sure.
                let margin = 8.0 * (d as f64) * f64::EPSILON * big;
                let shift = (margin - lo).max(0.0);
                if shift > 0.0 {
                    for i in 0..d {
                        zt[at + svec::index(i, i)] += shift;
                    }
                }
                max_shift = max_shift.max(shift);
                at += len;
            }
            _ => {
                return Err(RelaxError::BadData(
                    "certificate: only zero, nonnegative and PSD cones are supported".into(),
                ))
            }
        }
    }
    if at != z.len() {
        return Err(RelaxError::BadData(format!(
            "certificate: cones cover {at} rows, the dual has {}",
            z.len()
        )));
    }
    Ok((zt, max_shift))
}

/// `min ⟨R, X⟩` over `0 ⪯ X ⪯ U`: with `U = L Lᵀ`, `X = L Y Lᵀ`, `0 ⪯ Y ⪯ I`,
/// it is the sum of the negative eigenvalues of `Lᵀ R L`.
fn min_over_psd_interval(r: &DMatrix<f64>, upper: &DMatrix<f64>) -> Result<f64, RelaxError> {
    let d = r.nrows();
    let l = svec::symmetrised(upper)
        .cholesky()
        .ok_or_else(|| {
            RelaxError::BadData("certificate: an information bound is not positive definite".into())
        })?
        .l();
    let m = l.transpose() * r * &l;
    let eig = svec::eigen(&m)
        .ok_or_else(|| RelaxError::BadData("certificate: residual block not finite".into()))?;
    let err = 8.0 * (d as f64) * f64::EPSILON * m.norm();
    Ok(eig.eigenvalues.iter().map(|&v| (v - err).min(0.0)).sum())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::solver::SupportedConeT::{NonnegativeConeT, PSDTriangleConeT, ZeroConeT};

    fn csc(rows: usize, cols: usize, entries: &[(usize, usize, f64)]) -> CscMatrix<f64> {
        let (i, (j, v)): (Vec<_>, (Vec<_>, Vec<_>)) =
            entries.iter().map(|&(i, j, v)| (i, (j, v))).unzip();
        CscMatrix::new_from_triplets(rows, cols, i, j, v)
    }

    /// min x  s.t. x ≥ 1 (s = −1 + x ≥ 0, i.e. A = −1, b = −1).
    /// Optimum 1, dual z = 1. A dual slightly off (z = 1.01) leaves
    /// residual r = c + Aᵀz = −0.01, and with x ∈ [0, 10] the bound must drop
    /// by 0.1 below the naive −bᵀz = 1.01, i.e. to 0.91 ≤ 1.
    #[test]
    fn a_dual_residual_is_charged_over_the_region() {
        let data = ConicData {
            a: csc(1, 1, &[(0, 0, -1.0)]),
            b: vec![-1.0],
            c: vec![1.0],
            cones: vec![NonnegativeConeT(1)],
        };
        let region = [Region::Interval {
            var: 0,
            lo: 0.0,
            hi: 10.0,
        }];
        let cert = certify(&data, &[1.01], &region).unwrap();
        assert!((cert.dual_objective - 1.01).abs() < 1e-15);
        assert!((cert.bound - 0.91).abs() < 1e-12, "{}", cert.bound);
        assert!(cert.bound <= 1.0);
        // The exact dual gives the exact optimum.
        let exact = certify(&data, &[1.0], &region).unwrap();
        assert!((exact.bound - 1.0).abs() < 1e-12);
    }

    /// A negative nonnegative-cone multiplier is clipped before use.
    #[test]
    fn infeasible_multipliers_are_moved_into_the_dual_cone() {
        // min x s.t. x = 2 (zero cone) and x ≥ 0; true optimum 2.
        let data = ConicData {
            a: csc(2, 1, &[(0, 0, 1.0), (1, 0, -1.0)]),
            b: vec![2.0, 0.0],
            c: vec![1.0],
            cones: vec![ZeroConeT(1), NonnegativeConeT(1)],
        };
        let region = [Region::Interval {
            var: 0,
            lo: 0.0,
            hi: 3.0,
        }];
        // z₁ = −1 is the exact multiplier of x = 2; z₂ = −0.5 is not in K*.
        let cert = certify(&data, &[-1.0, -0.5], &region).unwrap();
        assert!(cert.bound <= 2.0 + 1e-12);
        assert!((cert.bound - 2.0).abs() < 1e-12);
    }

    /// min t s.t. [[t, 1], [1, 1]] ⪰ 0 has optimum 1 (t ≥ 1). With an
    /// indefinite dual block the shift must make it PSD, and the bound
    /// must stay below 1 for any dual guess.
    #[test]
    fn psd_blocks_are_shifted_and_the_bound_stays_valid() {
        // s = svec([[t,1],[1,1]]) = (t, √2, 1) = b − A t.
        let data = ConicData {
            a: csc(3, 1, &[(0, 0, -1.0)]),
            b: vec![0.0, std::f64::consts::SQRT_2, 1.0],
            c: vec![1.0],
            cones: vec![PSDTriangleConeT(2)],
        };
        let region = [Region::Interval {
            var: 0,
            lo: 0.0,
            hi: 5.0,
        }];
        for z in [
            [1.0, -std::f64::consts::SQRT_2, 1.0],
            [1.0, -2.0, 0.5],
            [0.7, 0.3, -0.2],
        ] {
            let cert = certify(&data, &z, &region).unwrap();
            assert!(cert.bound <= 1.0 + 1e-12, "z = {z:?}: bound {}", cert.bound);
        }
        let exact = certify(&data, &[1.0, -std::f64::consts::SQRT_2, 1.0], &region).unwrap();
        assert!((exact.bound - 1.0).abs() < 1e-9, "{}", exact.bound);
    }

    #[test]
    fn uncovered_variables_are_refused() {
        let data = ConicData {
            a: csc(1, 2, &[(0, 0, -1.0)]),
            b: vec![-1.0],
            c: vec![1.0, 0.0],
            cones: vec![NonnegativeConeT(1)],
        };
        let region = [Region::Interval {
            var: 0,
            lo: 0.0,
            hi: 1.0,
        }];
        assert!(certify(&data, &[1.0], &region).is_err());
    }

    #[test]
    fn psd_interval_minimum_matches_a_diagonal_case() {
        // R = diag(−1, 2), U = diag(4, 9): min ⟨R, X⟩ = −4 (X = diag(4, 0)).
        let r = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![-1.0, 2.0]));
        let u = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![4.0, 9.0]));
        let v = min_over_psd_interval(&r, &u).unwrap();
        assert!((v + 4.0).abs() < 1e-12, "{v}");
    }
}
