//! The two flat-array kernels the closed loop's hot path and the AC truth
//! share: a row-major copy of a matrix and a dot product of slices.

use nalgebra::DMatrix;

/// The entries of `m` row by row (nalgebra stores columns).
pub fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

/// `Σ aᵢ bᵢ` over the shorter of the two slices.
#[inline(always)]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
