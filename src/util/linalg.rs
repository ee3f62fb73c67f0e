//! The small dense helpers several stages share: a row-major copy of a
//! matrix and a dot product of slices (the closed loop's hot path and the AC
//! truth), and the test for a diagonal matrix (the kernels and planners that
//! take a cheaper path for the load walk's `A = ρI`).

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

/// Whether `a` is exactly zero off its diagonal.
pub fn is_diagonal(a: &DMatrix<f64>) -> bool {
    a.as_slice()
        .chunks_exact(a.nrows().max(1))
        .enumerate()
        .all(|(c, col)| col.iter().enumerate().all(|(r, v)| r == c || *v == 0.0))
}
