//! The packed-triangle vectorisation Clarabel's `PSDTriangleConeT(d)` uses,
//! and the small dense symmetric helpers the relaxation needs around it.
//!
//! Clarabel (0.11, `algebra/dense/matrix_math.rs`, `mat_to_svec`) stores a
//! symmetric `d × d` matrix as its upper triangle, column by column, with
//! off-diagonal entries multiplied by `√2`, so that `svec(X)·svec(Y) = ⟨X, Y⟩`
//! (Frobenius). Every index computation of the formulation goes through
//! [`index`] so that convention lives in one place.

use nalgebra::{DMatrix, SymmetricEigen};
use std::f64::consts::SQRT_2;

/// Length of `svec` of a `d × d` matrix.
#[inline]
pub fn len(d: usize) -> usize {
    d * (d + 1) / 2
}

/// Position of entry `(r, c)` (either order) in `svec`.
#[inline]
pub fn index(r: usize, c: usize) -> usize {
    let (r, c) = if r <= c { (r, c) } else { (c, r) };
    c * (c + 1) / 2 + r
}

/// Factor between a matrix entry and its `svec` coordinate.
#[inline]
pub fn scale(r: usize, c: usize) -> f64 {
    if r == c {
        1.0
    } else {
        SQRT_2
    }
}

/// `svec(m)` of a symmetric matrix (the upper triangle is read).
pub fn svec(m: &DMatrix<f64>) -> Vec<f64> {
    let d = m.nrows();
    let mut v = Vec::with_capacity(len(d));
    for c in 0..d {
        for r in 0..=c {
            v.push(m[(r, c)] * scale(r, c));
        }
    }
    v
}

/// The symmetric matrix whose `svec` is `v`.
pub fn smat(v: &[f64], d: usize) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(d, d);
    for c in 0..d {
        for r in 0..=c {
            let x = v[index(r, c)] / scale(r, c);
            m[(r, c)] = x;
            m[(c, r)] = x;
        }
    }
    m
}

/// `(m + mᵀ)/2`.
pub fn symmetrised(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// Eigen-decomposition of a symmetric matrix, or `None` if the QR sweeps do
/// not converge (non-finite input); never panics, unlike `SymmetricEigen::new`.
pub fn eigen(m: &DMatrix<f64>) -> Option<SymmetricEigen<f64, nalgebra::Dyn>> {
    if m.iter().any(|x| !x.is_finite()) {
        return None;
    }
    // A QR sweep deflates about one eigenvalue; 100 sweeps per eigenvalue is
    // far more than LAPACK's 30 and still terminates on pathological input.
    SymmetricEigen::try_new(symmetrised(m), f64::EPSILON, 100 * m.nrows().max(1))
}

/// Smallest and largest eigenvalue of a symmetric matrix.
pub fn eig_range(m: &DMatrix<f64>) -> Option<(f64, f64)> {
    if m.nrows() == 0 {
        return Some((0.0, 0.0));
    }
    let e = eigen(m)?;
    let lo = e.eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = e
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    Some((lo, hi))
}

/// `⟨a, b⟩ = trace(aᵀ b)`, the Frobenius inner product.
pub(crate) fn dot(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    // Over the storage, which is the matrices' column-major order: nalgebra's
    // stride-aware iterators made this the costliest loop of a low-rank
    // slot at n = 140.
    a.as_slice()
        .iter()
        .zip(b.as_slice())
        .map(|(x, y)| x * y)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svec_is_an_isometry_for_the_frobenius_product() {
        let x = DMatrix::from_row_slice(3, 3, &[2.0, -1.0, 0.5, -1.0, 3.0, 0.25, 0.5, 0.25, 1.0]);
        let y = DMatrix::from_row_slice(3, 3, &[1.0, 0.3, -2.0, 0.3, -1.0, 4.0, -2.0, 4.0, 0.5]);
        let dot: f64 = svec(&x).iter().zip(svec(&y)).map(|(a, b)| a * b).sum();
        let frob: f64 = x.component_mul(&y).sum();
        assert!((dot - frob).abs() < 1e-12, "{dot} vs {frob}");
        assert_eq!(smat(&svec(&x), 3), x);
    }

    #[test]
    fn index_walks_the_upper_triangle_column_by_column() {
        // (0,0) (0,1) (1,1) (0,2) (1,2) (2,2), as Clarabel's triangular_index.
        let order = [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)];
        for (k, &(r, c)) in order.iter().enumerate() {
            assert_eq!(index(r, c), k);
            assert_eq!(index(c, r), k);
        }
        assert_eq!(len(3), 6);
    }

    #[test]
    fn eig_range_refuses_non_finite_input() {
        let mut m = DMatrix::identity(2, 2);
        m[(0, 1)] = f64::NAN;
        assert!(eig_range(&m).is_none());
        assert_eq!(eig_range(&DMatrix::identity(2, 2)), Some((1.0, 1.0)));
    }
}
