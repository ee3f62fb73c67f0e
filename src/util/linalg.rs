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

/// Whether `a` is exactly zero off its diagonal (`−0.0` counts as zero, a
/// NaN does not).
///
/// [`crate::model::kalman::CovWorkspace::predict`] asks before every
/// prediction, so a diagonal `A` is read whole each time: a column's entries
/// above and below its diagonal are ORed together as bits without their sign
/// (zero exactly when each is `±0.0`), a loop without a branch per entry,
/// where a comparison per entry cost half of the `O(n²)` prediction at
/// n = 68. A dense `A` fails at its first column.
pub fn is_diagonal(a: &DMatrix<f64>) -> bool {
    let nonzero = |part: &[f64]| part.iter().fold(0u64, |acc, v| acc | (v.to_bits() << 1)) != 0;
    a.as_slice()
        .chunks_exact(a.nrows().max(1))
        .enumerate()
        .all(|(c, col)| {
            let (above, rest) = col.split_at(c.min(col.len()));
            !nonzero(above) && !nonzero(rest.get(1..).unwrap_or(&[]))
        })
}
