//! Cholesky factorisation and solve: `dpotrf_` (kept by hand) and
//! `dpotrs_` (a shim over faer).
//!
//! Clarabel factors the PSD-cone iterates with `dpotrf` (lower triangle,
//! `A = L L^T`) and uses the factor's `info` as its positive-definiteness
//! test, so `info` must be exactly LAPACK's: the order of the first leading
//! minor that is not positive (NaN counts as not positive).
//!
//! `dpotrf` stays a hand-written column loop (LAPACK's unblocked `dpotf2`)
//! for two measured reasons.  faer's `cholesky_in_place` writes the strictly
//! upper triangle of the matrix it factors (it scales whole columns), where
//! LAPACK leaves the other triangle untouched — and Clarabel's PSD cone
//! relies on that: it keeps its factor `L` in a matrix whose upper triangle
//! it never clears and then multiplies `L` as a full matrix (with faer there
//! Clarabel stops with `NumericalError` at its first iteration).  Working
//! around it takes a copy in and out; and faer is slower at every order
//! Clarabel calls anyway: 3.0 µs against 0.43 µs here at order 10, 7.1
//! against 2.1 at order 20, 36 against 30 at order 66 (medians,
//! `examples/relax_scaling.rs kernels`, the copy-in included in both).
//! nalgebra's `Cholesky` neither reports the failing order nor works in
//! place on a strided caller array.
//!
//! `dpotrs` is faer's two triangular solves on strided views of the factor
//! (they read only the factor's triangle), sequential (`Par::Seq`): 0.17–
//! 0.26× the time of the hand-written column loops it replaces, for `d`
//! right-hand sides at orders 10 to 66.

use std::ffi::{c_char, c_int};

use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::reborrow::ReborrowMut;
use faer::{MatMut, MatRef, Par};

use super::ffi::{lapack_guard, read_char, read_int, slice, slice_mut, span, to_usize};

fn parse_upper(u: u8) -> Option<bool> {
    match u {
        b'U' => Some(true),
        b'L' => Some(false),
        _ => None,
    }
}

fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.iter().zip(y).map(|(a, b)| a * b).sum()
}

/// In-place Cholesky of the `n × n` column-major `a`; `Err(j)` (1-based)
/// when the leading minor of order `j` is not positive definite.  As in
/// LAPACK, on failure `a[j,j]` holds the offending pivot value and columns
/// past it are left unfactored.
fn factor(a: &mut [f64], n: usize, lda: usize, upper: bool) -> Result<(), usize> {
    for j in 0..n {
        let cj = j * lda;
        let ajj = if upper {
            let u = &a[cj..cj + j];
            a[cj + j] - dot(u, u)
        } else {
            a[cj + j] - (0..j).map(|k| a[k * lda + j].powi(2)).sum::<f64>()
        };
        if ajj.is_nan() || ajj <= 0.0 {
            a[cj + j] = ajj;
            return Err(j + 1);
        }
        let ajj = ajj.sqrt();
        a[cj + j] = ajj;
        if upper {
            // Row j of U right of the diagonal: one contiguous dot per column.
            for i in j + 1..n {
                let ci = i * lda;
                let s = dot(&a[cj..cj + j], &a[ci..ci + j]);
                a[ci + j] = (a[ci + j] - s) / ajj;
            }
        } else {
            // Column j of L below the diagonal, as axpys of earlier columns.
            for k in 0..j {
                let ljk = a[k * lda + j];
                if ljk != 0.0 {
                    let (head, tail) = a.split_at_mut(cj);
                    let src = &head[k * lda + j + 1..k * lda + n];
                    for (dst, s) in tail[j + 1..n].iter_mut().zip(src) {
                        *dst -= ljk * s;
                    }
                }
            }
            for x in &mut a[cj + j + 1..cj + n] {
                *x /= ajj;
            }
        }
    }
    Ok(())
}

/// Cholesky factorisation `A = U^T U` (`uplo = 'U'`) or `A = L L^T`
/// (`'L'`), overwriting that triangle of A; the other triangle is not
/// referenced.  `info = i > 0`: the leading minor of order `i` is not
/// positive definite.
///
/// # Safety
/// Standard LAPACK contract: `a` valid for an `lda × n` column-major array.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dpotrf_(
    uplo: *const c_char,
    n: *const c_int,
    a: *mut f64,
    lda: *const c_int,
    info: *mut c_int,
) {
    // SAFETY (whole body): pointers are only dereferenced through the `ffi`
    // helpers, with extents derived from validated dimensions.
    unsafe {
        lapack_guard(info, || {
            let upper = read_char(uplo).and_then(parse_upper).ok_or(-1)?;
            let n = read_int(n).filter(|&v| v >= 0).ok_or(-2)?;
            let lda = read_int(lda).filter(|&v| v >= n.max(1)).ok_or(-4)?;
            let [n, lda] = [n, lda].map(to_usize);
            if n == 0 {
                return Ok(());
            }
            let a = slice_mut(a, span(n, n, lda).ok_or(-4)?).ok_or(-3)?;
            factor(a, n, lda, upper).map_err(|j| i32::try_from(j).unwrap_or(i32::MAX))
        });
    }
}

/// Solves `A X = B` with the factor from [`dpotrf_`]; B (`n × nrhs`) is
/// overwritten by X.  Like LAPACK, a zero pivot is not detected here (the
/// factorisation already reported it) and yields Inf/NaN in X.
///
/// # Safety
/// Standard LAPACK contract: `a` valid for `lda × n`, `b` for `ldb × nrhs`.
#[allow(clippy::too_many_arguments)]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dpotrs_(
    uplo: *const c_char,
    n: *const c_int,
    nrhs: *const c_int,
    a: *const f64,
    lda: *const c_int,
    b: *mut f64,
    ldb: *const c_int,
    info: *mut c_int,
) {
    // SAFETY (whole body): as in `dpotrf_`.
    unsafe {
        lapack_guard(info, || {
            let upper = read_char(uplo).and_then(parse_upper).ok_or(-1)?;
            let n = read_int(n).filter(|&v| v >= 0).ok_or(-2)?;
            let nrhs = read_int(nrhs).filter(|&v| v >= 0).ok_or(-3)?;
            let lda = read_int(lda).filter(|&v| v >= n.max(1)).ok_or(-5)?;
            let ldb = read_int(ldb).filter(|&v| v >= n.max(1)).ok_or(-7)?;
            let [n, nrhs, lda, ldb] = [n, nrhs, lda, ldb].map(to_usize);
            if n == 0 || nrhs == 0 {
                return Ok(());
            }
            let f = slice(a, span(n, n, lda).ok_or(-5)?).ok_or(-4)?;
            let b = slice_mut(b, span(n, nrhs, ldb).ok_or(-7)?).ok_or(-6)?;
            let f = MatRef::from_column_major_slice_with_stride(f, n, n, lda);
            let l = if upper { f.transpose() } else { f };
            let mut x = MatMut::from_column_major_slice_with_stride_mut(b, n, nrhs, ldb);
            // A = L Lᵀ: L y = b, then Lᵀ x = y.
            solve_lower_triangular_in_place(l, x.rb_mut(), Par::Seq);
            solve_upper_triangular_in_place(l.transpose(), x, Par::Seq);
            Ok(())
        });
    }
}

#[cfg(test)]
mod tests {
    use super::super::testkit::{max_diff, naive_mul, potrf, potrs, Mat, Rng};
    use nalgebra::DMatrix;

    /// The factor as a dense triangular matrix (other triangle zeroed).
    fn factor_of(a: &Mat, upper: bool) -> DMatrix<f64> {
        DMatrix::from_fn(a.rows, a.rows, |i, j| {
            if (upper && i <= j) || (!upper && i >= j) {
                a.get(i, j)
            } else {
                0.0
            }
        })
    }

    fn reconstruct(f: &DMatrix<f64>, upper: bool) -> DMatrix<f64> {
        if upper {
            naive_mul(&f.transpose(), f)
        } else {
            naive_mul(f, &f.transpose())
        }
    }

    fn random_spd(rng: &mut Rng, n: usize) -> DMatrix<f64> {
        let m = Mat::random(rng, n, n, 0).to_dmatrix();
        naive_mul(&m, &m.transpose()) + DMatrix::identity(n, n) * (n as f64)
    }

    #[test]
    fn dpotrf_hand_worked_3x3_both_triangles() {
        // [[4, 12, -16], [12, 37, -43], [-16, -43, 98]] = L L^T with
        // L = [[2, 0, 0], [6, 1, 0], [-8, 5, 3]].
        let rows: [&[f64]; 3] = [&[4., 12., -16.], &[12., 37., -43.], &[-16., -43., 98.]];
        let l = DMatrix::from_row_slice(3, 3, &[2., 0., 0., 6., 1., 0., -8., 5., 3.]);
        for upper in [false, true] {
            // Poison the unreferenced triangle: it must not be read or written.
            let mut a = Mat::from_fn(3, 3, 2, |i, j| {
                if (upper && i > j) || (!upper && i < j) {
                    f64::NAN
                } else {
                    rows[i][j]
                }
            });
            let lda = a.ld_i32();
            let uplo = if upper { b'U' } else { b'l' };
            assert_eq!(potrf(uplo, 3, &mut a.data, lda), 0);
            let want = if upper { l.transpose() } else { l.clone() };
            assert!(max_diff(&factor_of(&a, upper), &want) < 1e-15);
            assert!((0..3).all(|j| (0..3).all(|i| {
                let other = if upper { i > j } else { i < j };
                !other || a.get(i, j).is_nan()
            })));
            assert!(a.pad_intact());
        }
    }

    #[test]
    fn dpotrf_reports_order_of_failing_minor() {
        // Leading minors: 1x1 = -1 fails first.
        let mut a = Mat::from_rows(&[&[-1., 0.], &[0., 1.]], 0);
        assert_eq!(potrf(b'L', 2, &mut a.data, 2), 1);
        // [[1, 2], [2, 1]]: det = -3 < 0, so order 2; LAPACK leaves the
        // offending pivot 1 - 2^2 = -3 on the diagonal.
        let mut a = Mat::from_rows(&[&[1., 2.], &[2., 1.]], 0);
        assert_eq!(potrf(b'U', 2, &mut a.data, 2), 2);
        assert_eq!(a.get(1, 1), -3.0);
        // The 3x3 above with a33 = 89 has pivot 89 - 64 - 25 = 0: order 3.
        for uplo in [b'U', b'L'] {
            let mut a = Mat::from_rows(
                &[&[4., 12., -16.], &[12., 37., -43.], &[-16., -43., 89.]],
                0,
            );
            assert_eq!(potrf(uplo, 3, &mut a.data, 3), 3);
        }
        // NaN is "not positive" too.
        let mut a = Mat::from_rows(&[&[1., 0.], &[0., f64::NAN]], 0);
        assert_eq!(potrf(b'L', 2, &mut a.data, 2), 2);
    }

    #[test]
    fn dpotrf_reconstructs_random_spd() {
        let mut rng = Rng::new(11);
        for n in [1, 2, 5, 17, 60] {
            let spd = random_spd(&mut rng, n);
            for upper in [true, false] {
                // A finite sentinel in the other triangle: NaN poison (as in
                // the hand-worked test) shows it is not read into the factor,
                // this shows it is not written either (scaling a NaN leaves
                // a NaN, so NaN poison alone cannot).
                let other = |i: usize, j: usize| if upper { i > j } else { i < j };
                let sentinel = |i: usize, j: usize| 1000.0 + (i * n + j) as f64;
                let mut a = Mat::from_fn(n, n, 3, |i, j| {
                    if other(i, j) {
                        sentinel(i, j)
                    } else {
                        spd[(i, j)]
                    }
                });
                let lda = a.ld_i32();
                let uplo = if upper { b'U' } else { b'L' };
                assert_eq!(potrf(uplo, n as i32, &mut a.data, lda), 0);
                let err = max_diff(&reconstruct(&factor_of(&a, upper), upper), &spd);
                assert!(err < 1e-12 * spd.amax(), "n={n} upper={upper} err={err}");
                assert!(a.pad_intact());
                for j in 0..n {
                    for i in 0..n {
                        if other(i, j) {
                            assert_eq!(a.get(i, j), sentinel(i, j), "n={n}: ({i},{j}) written");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn dpotrs_hand_worked_and_random() {
        // A = [[4, 2], [2, 5]] = L L^T, L = [[2, 0], [1, 2]]; A [1, 2]^T = [8, 12]^T.
        for (uplo, f) in [(b'L', [2., 1., 0., 2.]), (b'U', [2., 0., 1., 2.])] {
            let mut b = [8., 12.];
            assert_eq!(potrs(uplo, 2, 1, &f, 2, &mut b, 2), 0);
            assert!((b[0] - 1.0).abs() < 1e-15 && (b[1] - 2.0).abs() < 1e-15);
        }
        let mut rng = Rng::new(12);
        for &(n, nrhs) in &[(1, 1), (6, 3), (40, 5)] {
            let spd = random_spd(&mut rng, n);
            let x = Mat::random(&mut rng, n, nrhs, 0).to_dmatrix();
            let rhs = naive_mul(&spd, &x);
            for uplo in [b'U', b'L'] {
                let mut a = Mat::from_fn(n, n, 1, |i, j| spd[(i, j)]);
                let lda = a.ld_i32();
                assert_eq!(potrf(uplo, n as i32, &mut a.data, lda), 0);
                let mut b = Mat::from_fn(n, nrhs, 2, |i, j| rhs[(i, j)]);
                let ldb = b.ld_i32();
                assert_eq!(
                    potrs(uplo, n as i32, nrhs as i32, &a.data, lda, &mut b.data, ldb),
                    0
                );
                assert!(max_diff(&b.to_dmatrix(), &x) < 1e-12, "n={n} {uplo}");
                assert!(b.pad_intact());
            }
        }
    }

    #[test]
    fn argument_errors_follow_lapack_numbering() {
        let mut a = vec![1.0; 9];
        let mut b = vec![1.0; 9];
        assert_eq!(potrf(b'X', 3, &mut a, 3), -1);
        assert_eq!(potrf(b'U', -1, &mut a, 3), -2);
        assert_eq!(potrf(b'U', 3, &mut a, 2), -4);
        assert_eq!(potrf(b'U', 0, &mut [], 1), 0);
        assert_eq!(potrs(b'X', 3, 1, &a, 3, &mut b, 3), -1);
        assert_eq!(potrs(b'L', -3, 1, &a, 3, &mut b, 3), -2);
        assert_eq!(potrs(b'L', 3, -1, &a, 3, &mut b, 3), -3);
        assert_eq!(potrs(b'L', 3, 1, &a, 2, &mut b, 3), -5);
        assert_eq!(potrs(b'L', 3, 1, &a, 3, &mut b, 2), -7);
        assert_eq!(potrs(b'L', 3, 0, &a, 3, &mut [], 3), 0);
        assert!(
            a.iter().chain(&b).all(|&x| x == 1.0),
            "rejected calls must not write"
        );
    }
}
