//! Level-3 BLAS: `dgemm_`, `dsyrk_` and `dsyr2k_`, as shims over faer.
//!
//! Clarabel's PSD cone uses these for its Nesterov–Todd scaling products
//! (`gemm` in general, `syrk`/`syr2k` for the symmetric updates it keeps in
//! the upper triangle).  This file only decodes and checks the Fortran
//! arguments; the products are faer's `matmul` (dense) and
//! `matmul::triangular::matmul` (one triangle of C computed and written,
//! the other never touched).  Leading dimensions become column strides and
//! transposes become transposed views, so no operand is copied.  Everything
//! runs sequentially (`Par::Seq`): Clarabel calls these from one thread on
//! matrices of order 2n (≤ 66 here), far below where threads pay off.
//! Against the nalgebra/matrixmultiply code this replaces (medians,
//! `examples/relax_scaling.rs kernels`): `dgemm` 0.4–0.65× the time at
//! order 10, 0.75–0.9× at 20 and 66 (`NN` at 24 and 66 within ±10 %),
//! `dsyrk`/`dsyr2k` 0.46–0.71× at every order.
//!
//! Semantics follow reference BLAS, including the parts callers rely on:
//! `beta == 0` never reads C (so NaN garbage in C is overwritten; faer's
//! `Accum::Replace` does not read its destination), `alpha == 0` never
//! reads A or B, only the `uplo` triangle of C is touched by
//! `dsyrk`/`dsyr2k`, and illegal arguments leave C untouched and are
//! reported like `XERBLA` with reference BLAS's argument numbers.

use std::ffi::{c_char, c_int};

use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::reborrow::ReborrowMut;
use faer::{Accum, MatMut, MatRef, Par};

use super::ffi::{blas_guard, read_char, read_f64, read_int, slice, slice_mut, span, to_usize};

/// `op(X)` of a caller's column-major `rows × cols` array with leading
/// dimension `ld`: a strided view, transposed when asked.
fn op_view(data: &[f64], rows: usize, cols: usize, ld: usize, trans: bool) -> MatRef<'_, f64> {
    let v = MatRef::from_column_major_slice_with_stride(data, rows, cols, ld);
    if trans {
        v.transpose()
    } else {
        v
    }
}

fn c_view(data: &mut [f64], rows: usize, cols: usize, ld: usize) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_with_stride_mut(data, rows, cols, ld)
}

/// BLAS's `C := beta*C` on the selected part of C, with `beta == 0` writing
/// zeros rather than multiplying (so NaN/Inf in C does not survive).
fn scale(c: &mut [f64], ldc: usize, rows: usize, cols: usize, beta: f64, part: Part) {
    for j in 0..cols {
        let (lo, hi) = part.rows_of_column(j, rows);
        for x in &mut c[j * ldc + lo..j * ldc + hi] {
            *x = if beta == 0.0 { 0.0 } else { beta * *x };
        }
    }
}

/// How `C := beta*C + (product)` is carried out: `beta == 0` replaces
/// without reading C, `beta == 1` accumulates, anything else scales the
/// selected part of C first and then accumulates.
fn prepare(c: &mut [f64], ldc: usize, rows: usize, cols: usize, beta: f64, part: Part) -> Accum {
    if beta == 0.0 {
        Accum::Replace
    } else {
        if beta != 1.0 {
            scale(c, ldc, rows, cols, beta, part);
        }
        Accum::Add
    }
}

/// Which entries of C a routine owns.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Part {
    Full,
    Upper,
    Lower,
}

impl Part {
    /// Half-open row range of column `j` that belongs to this part.
    fn rows_of_column(self, j: usize, rows: usize) -> (usize, usize) {
        match self {
            Part::Full => (0, rows),
            Part::Upper => (0, (j + 1).min(rows)),
            Part::Lower => (j.min(rows), rows),
        }
    }

    fn structure(self) -> BlockStructure {
        match self {
            Part::Full => BlockStructure::Rectangular,
            Part::Upper => BlockStructure::TriangularUpper,
            Part::Lower => BlockStructure::TriangularLower,
        }
    }
}

fn parse_trans(t: u8) -> Option<bool> {
    match t {
        b'N' => Some(false),
        b'T' | b'C' => Some(true),
        _ => None,
    }
}

fn parse_uplo(u: u8) -> Option<Part> {
    match u {
        b'U' => Some(Part::Upper),
        b'L' => Some(Part::Lower),
        _ => None,
    }
}

/// `C := alpha * op(A) * op(B) + beta * C`, C is `m × n`.
///
/// # Safety
/// Standard BLAS contract: every pointer valid for the extents implied by the
/// other arguments, C not aliasing A or B.
#[allow(clippy::too_many_arguments)]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dgemm_(
    transa: *const c_char,
    transb: *const c_char,
    m: *const c_int,
    n: *const c_int,
    k: *const c_int,
    alpha: *const f64,
    a: *const f64,
    lda: *const c_int,
    b: *const f64,
    ldb: *const c_int,
    beta: *const f64,
    c: *mut f64,
    ldc: *const c_int,
) {
    // SAFETY: the caller's BLAS contract is forwarded unchanged.
    let run = || unsafe { gemm(transa, transb, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc) };
    blas_guard("DGEMM", run);
}

/// Body of [`dgemm_`]; `Err` carries reference BLAS's XERBLA argument number.
///
/// # Safety
/// As for [`dgemm_`].  Pointers are only dereferenced through the `ffi`
/// helpers, with extents derived from validated dimensions.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn gemm(
    transa: *const c_char,
    transb: *const c_char,
    m: *const c_int,
    n: *const c_int,
    k: *const c_int,
    alpha: *const f64,
    a: *const f64,
    lda: *const c_int,
    b: *const f64,
    ldb: *const c_int,
    beta: *const f64,
    c: *mut f64,
    ldc: *const c_int,
) -> Result<(), i32> {
    // SAFETY: every dereference goes through the `ffi` helpers, with extents
    // computed from dimensions validated just before.
    unsafe {
        let ta = read_char(transa).and_then(parse_trans).ok_or(1)?;
        let tb = read_char(transb).and_then(parse_trans).ok_or(2)?;
        let m = read_int(m).filter(|&v| v >= 0).ok_or(3)?;
        let n = read_int(n).filter(|&v| v >= 0).ok_or(4)?;
        let k = read_int(k).filter(|&v| v >= 0).ok_or(5)?;
        let (nrowa, ncola) = if ta { (k, m) } else { (m, k) };
        let (nrowb, ncolb) = if tb { (n, k) } else { (k, n) };
        let lda = read_int(lda).filter(|&v| v >= nrowa.max(1)).ok_or(8)?;
        let ldb = read_int(ldb).filter(|&v| v >= nrowb.max(1)).ok_or(10)?;
        let ldc = read_int(ldc).filter(|&v| v >= m.max(1)).ok_or(13)?;
        let alpha = read_f64(alpha).ok_or(6)?;
        let beta = read_f64(beta).ok_or(11)?;
        let [m, n, k, nrowa, ncola, nrowb, ncolb, lda, ldb, ldc] =
            [m, n, k, nrowa, ncola, nrowb, ncolb, lda, ldb, ldc].map(to_usize);

        if m == 0 || n == 0 || ((alpha == 0.0 || k == 0) && beta == 1.0) {
            return Ok(());
        }
        let c = slice_mut(c, span(m, n, ldc).ok_or(13)?).ok_or(12)?;
        if alpha == 0.0 || k == 0 {
            scale(c, ldc, m, n, beta, Part::Full);
            return Ok(());
        }
        let a = slice(a, span(nrowa, ncola, lda).ok_or(8)?).ok_or(7)?;
        let b = slice(b, span(nrowb, ncolb, ldb).ok_or(10)?).ok_or(9)?;
        let accum = prepare(c, ldc, m, n, beta, Part::Full);
        faer::linalg::matmul::matmul(
            c_view(c, m, n, ldc),
            accum,
            op_view(a, nrowa, ncola, lda, ta),
            op_view(b, nrowb, ncolb, ldb, tb),
            alpha,
            Par::Seq,
        );
        Ok(())
    }
}

/// `C := alpha * sum_p X_p * Y_p^T + beta * C` on the `part` triangle of
/// the `n × n` matrix C (each `X_p`, `Y_p` an `n × k` view), by faer's
/// triangular-destination product, which neither reads nor writes the
/// other triangle.
fn triangular_update(
    part: Part,
    n: usize,
    alpha: f64,
    beta: f64,
    c: &mut [f64],
    ldc: usize,
    pairs: &[(MatRef<'_, f64>, MatRef<'_, f64>)],
) {
    let mut accum = prepare(c, ldc, n, n, beta, part);
    let mut cv = c_view(c, n, n, ldc);
    for (x, y) in pairs {
        triangular::matmul(
            cv.rb_mut(),
            part.structure(),
            accum,
            *x,
            BlockStructure::Rectangular,
            y.transpose(),
            BlockStructure::Rectangular,
            alpha,
            Par::Seq,
        );
        accum = Accum::Add;
    }
}

/// `C := alpha*A*A^T + beta*C` (`trans = 'N'`, A is `n × k`) or
/// `C := alpha*A^T*A + beta*C` (`'T'`/`'C'`, A is `k × n`); only the `uplo`
/// triangle of C is referenced.
///
/// # Safety
/// Standard BLAS contract, as for [`dgemm_`].
#[allow(clippy::too_many_arguments)]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dsyrk_(
    uplo: *const c_char,
    trans: *const c_char,
    n: *const c_int,
    k: *const c_int,
    alpha: *const f64,
    a: *const f64,
    lda: *const c_int,
    beta: *const f64,
    c: *mut f64,
    ldc: *const c_int,
) {
    // SAFETY: the caller's BLAS contract is forwarded unchanged.
    let run = || unsafe { syrk(uplo, trans, n, k, alpha, a, lda, beta, c, ldc) };
    blas_guard("DSYRK", run);
}

/// Body of [`dsyrk_`]; `Err` carries reference BLAS's XERBLA argument number.
///
/// # Safety
/// As for [`dsyrk_`]; pointer handling as in [`gemm`].
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn syrk(
    uplo: *const c_char,
    trans: *const c_char,
    n: *const c_int,
    k: *const c_int,
    alpha: *const f64,
    a: *const f64,
    lda: *const c_int,
    beta: *const f64,
    c: *mut f64,
    ldc: *const c_int,
) -> Result<(), i32> {
    // SAFETY: every dereference goes through the `ffi` helpers, with extents
    // computed from dimensions validated just before.
    unsafe {
        let part = read_char(uplo).and_then(parse_uplo).ok_or(1)?;
        let tr = read_char(trans).and_then(parse_trans).ok_or(2)?;
        let n = read_int(n).filter(|&v| v >= 0).ok_or(3)?;
        let k = read_int(k).filter(|&v| v >= 0).ok_or(4)?;
        let (nrowa, ncola) = if tr { (k, n) } else { (n, k) };
        let lda = read_int(lda).filter(|&v| v >= nrowa.max(1)).ok_or(7)?;
        let ldc = read_int(ldc).filter(|&v| v >= n.max(1)).ok_or(10)?;
        let alpha = read_f64(alpha).ok_or(5)?;
        let beta = read_f64(beta).ok_or(8)?;
        let [n, k, nrowa, ncola, lda, ldc] = [n, k, nrowa, ncola, lda, ldc].map(to_usize);

        if n == 0 || ((alpha == 0.0 || k == 0) && beta == 1.0) {
            return Ok(());
        }
        let c = slice_mut(c, span(n, n, ldc).ok_or(10)?).ok_or(9)?;
        if alpha == 0.0 || k == 0 {
            scale(c, ldc, n, n, beta, part);
            return Ok(());
        }
        let a = slice(a, span(nrowa, ncola, lda).ok_or(7)?).ok_or(6)?;
        // op(A) is n × k whichever way A is stored.
        let x = op_view(a, nrowa, ncola, lda, tr);
        triangular_update(part, n, alpha, beta, c, ldc, &[(x, x)]);
        Ok(())
    }
}

/// `C := alpha*A*B^T + alpha*B*A^T + beta*C` (`trans = 'N'`, A and B are
/// `n × k`) or `C := alpha*A^T*B + alpha*B^T*A + beta*C` (`'T'`/`'C'`, A and
/// B are `k × n`); only the `uplo` triangle of C is referenced.
///
/// # Safety
/// Standard BLAS contract, as for [`dgemm_`].
#[allow(clippy::too_many_arguments)]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dsyr2k_(
    uplo: *const c_char,
    trans: *const c_char,
    n: *const c_int,
    k: *const c_int,
    alpha: *const f64,
    a: *const f64,
    lda: *const c_int,
    b: *const f64,
    ldb: *const c_int,
    beta: *const f64,
    c: *mut f64,
    ldc: *const c_int,
) {
    // SAFETY: the caller's BLAS contract is forwarded unchanged.
    let run = || unsafe { syr2k(uplo, trans, n, k, alpha, a, lda, b, ldb, beta, c, ldc) };
    blas_guard("DSYR2K", run);
}

/// Body of [`dsyr2k_`]; `Err` carries reference BLAS's XERBLA argument number.
///
/// # Safety
/// As for [`dsyr2k_`]; pointer handling as in [`gemm`].
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn syr2k(
    uplo: *const c_char,
    trans: *const c_char,
    n: *const c_int,
    k: *const c_int,
    alpha: *const f64,
    a: *const f64,
    lda: *const c_int,
    b: *const f64,
    ldb: *const c_int,
    beta: *const f64,
    c: *mut f64,
    ldc: *const c_int,
) -> Result<(), i32> {
    // SAFETY: every dereference goes through the `ffi` helpers, with extents
    // computed from dimensions validated just before.
    unsafe {
        let part = read_char(uplo).and_then(parse_uplo).ok_or(1)?;
        let tr = read_char(trans).and_then(parse_trans).ok_or(2)?;
        let n = read_int(n).filter(|&v| v >= 0).ok_or(3)?;
        let k = read_int(k).filter(|&v| v >= 0).ok_or(4)?;
        let (nrowa, ncola) = if tr { (k, n) } else { (n, k) };
        let lda = read_int(lda).filter(|&v| v >= nrowa.max(1)).ok_or(7)?;
        let ldb = read_int(ldb).filter(|&v| v >= nrowa.max(1)).ok_or(9)?;
        let ldc = read_int(ldc).filter(|&v| v >= n.max(1)).ok_or(12)?;
        let alpha = read_f64(alpha).ok_or(5)?;
        let beta = read_f64(beta).ok_or(10)?;
        let [n, k, nrowa, ncola, lda, ldb, ldc] = [n, k, nrowa, ncola, lda, ldb, ldc].map(to_usize);

        if n == 0 || ((alpha == 0.0 || k == 0) && beta == 1.0) {
            return Ok(());
        }
        let c = slice_mut(c, span(n, n, ldc).ok_or(12)?).ok_or(11)?;
        if alpha == 0.0 || k == 0 {
            scale(c, ldc, n, n, beta, part);
            return Ok(());
        }
        let a = slice(a, span(nrowa, ncola, lda).ok_or(7)?).ok_or(6)?;
        let b = slice(b, span(nrowa, ncola, ldb).ok_or(9)?).ok_or(8)?;
        let x = op_view(a, nrowa, ncola, lda, tr);
        let y = op_view(b, nrowa, ncola, ldb, tr);
        triangular_update(part, n, alpha, beta, c, ldc, &[(x, y), (y, x)]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::testkit::{gemm, naive_mul, syr2k, syrk, Mat, Rng};
    use nalgebra::DMatrix;

    fn op(m: &Mat, trans: u8) -> DMatrix<f64> {
        let d = m.to_dmatrix();
        if trans == b'N' || trans == b'n' {
            d
        } else {
            d.transpose()
        }
    }

    fn close(a: &DMatrix<f64>, b: &DMatrix<f64>, tol: f64) -> bool {
        let scale = b.iter().fold(1.0_f64, |s, x| s.max(x.abs()));
        a.iter()
            .zip(b.iter())
            .all(|(x, y)| (x - y).abs() <= tol * scale)
    }

    #[test]
    fn dgemm_hand_worked_2x3_times_3x2() {
        // A B = [[58, 64], [139, 154]];  2 A B - C0 = [[115, 126], [275, 304]].
        let a = Mat::from_rows(&[&[1., 2., 3.], &[4., 5., 6.]], 0);
        let b = Mat::from_rows(&[&[7., 8.], &[9., 10.], &[11., 12.]], 0);
        let mut c = Mat::from_rows(&[&[1., 2.], &[3., 4.]], 0);
        gemm(
            b'N',
            b'N',
            2,
            2,
            3,
            2.0,
            &a.data,
            2,
            &b.data,
            3,
            -1.0,
            &mut c.data,
            2,
        )
        .unwrap();
        assert_eq!(c.data, vec![115., 275., 126., 304.]);
    }

    #[test]
    fn dgemm_matches_naive_for_every_transpose_and_padding() {
        let mut rng = Rng::new(1);
        // Sizes on both sides of nalgebra's matrixmultiply threshold (5).
        for &(m, n, k) in &[
            (1, 1, 1),
            (3, 4, 2),
            (5, 5, 5),
            (7, 9, 6),
            (33, 17, 40),
            (64, 3, 70),
        ] {
            for ta in [b'N', b'T', b'C', b'n', b't'] {
                for tb in [b'N', b'T', b'c'] {
                    let (ar, ac) = if ta == b'N' || ta == b'n' {
                        (m, k)
                    } else {
                        (k, m)
                    };
                    let (br, bc) = if tb == b'N' { (k, n) } else { (n, k) };
                    let a = Mat::random(&mut rng, ar, ac, 3);
                    let b = Mat::random(&mut rng, br, bc, 2);
                    let c0 = Mat::random(&mut rng, m, n, 1);
                    let (alpha, beta) = (rng.uniform() * 3.0, rng.uniform());
                    let mut c = c0.clone();
                    let ldc = c.ld_i32();
                    let (m_, n_, k_) = (m as i32, n as i32, k as i32);
                    gemm(
                        ta,
                        tb,
                        m_,
                        n_,
                        k_,
                        alpha,
                        &a.data,
                        a.ld_i32(),
                        &b.data,
                        b.ld_i32(),
                        beta,
                        &mut c.data,
                        ldc,
                    )
                    .unwrap();
                    let want = naive_mul(&op(&a, ta), &op(&b, tb)) * alpha + c0.to_dmatrix() * beta;
                    assert!(
                        close(&c.to_dmatrix(), &want, 1e-13),
                        "{m}x{n}x{k} {ta} {tb}"
                    );
                    assert!(c.pad_intact(), "padding of C written");
                }
            }
        }
    }

    #[test]
    fn dgemm_beta_zero_overwrites_nan_and_alpha_zero_ignores_a() {
        let mut rng = Rng::new(2);
        let a = Mat::random(&mut rng, 8, 8, 0);
        let b = Mat::random(&mut rng, 8, 8, 0);
        let mut c = Mat::from_fn(8, 8, 0, |_, _| f64::NAN);
        gemm(
            b'N',
            b'N',
            8,
            8,
            8,
            1.0,
            &a.data,
            8,
            &b.data,
            8,
            0.0,
            &mut c.data,
            8,
        )
        .unwrap();
        assert!(close(
            &c.to_dmatrix(),
            &naive_mul(&a.to_dmatrix(), &b.to_dmatrix()),
            1e-14
        ));

        let nan = vec![f64::NAN; 64];
        let mut c = Mat::from_fn(8, 8, 0, |i, j| (i + j) as f64);
        gemm(
            b'N',
            b'N',
            8,
            8,
            8,
            0.0,
            &nan,
            8,
            &nan,
            8,
            2.0,
            &mut c.data,
            8,
        )
        .unwrap();
        assert_eq!(
            c.data,
            Mat::from_fn(8, 8, 0, |i, j| 2.0 * (i + j) as f64).data
        );
        gemm(
            b'N',
            b'N',
            8,
            8,
            8,
            0.0,
            &nan,
            8,
            &nan,
            8,
            0.0,
            &mut c.data,
            8,
        )
        .unwrap();
        assert!(c.data.iter().all(|&x| x == 0.0));
    }

    #[test]
    fn dgemm_k_zero_only_scales_c() {
        let mut c = Mat::from_rows(&[&[1., 2.], &[3., 4.]], 1);
        gemm(
            b'N',
            b'N',
            2,
            2,
            0,
            5.0,
            &[],
            2,
            &[],
            1,
            -2.0,
            &mut c.data,
            3,
        )
        .unwrap();
        assert_eq!(
            c.to_dmatrix(),
            DMatrix::from_row_slice(2, 2, &[-2., -4., -6., -8.])
        );
        assert!(c.pad_intact());
    }

    #[test]
    fn dgemm_reports_reference_argument_numbers_and_leaves_c_alone() {
        let a = vec![1.0; 16];
        let mut c = vec![7.0; 16];
        // (transa, transb, [m, n, k, lda, ldb, ldc], XERBLA argument number)
        let cases: [(u8, u8, [i32; 6], i32); 8] = [
            (b'X', b'N', [2, 2, 2, 2, 2, 2], 1),
            (b'N', b'Q', [2, 2, 2, 2, 2, 2], 2),
            (b'N', b'N', [-1, 2, 2, 2, 2, 2], 3),
            (b'N', b'N', [2, -1, 2, 2, 2, 2], 4),
            (b'N', b'N', [2, 2, -1, 2, 2, 2], 5),
            (b'N', b'N', [3, 2, 2, 2, 3, 3], 8),  // lda < m
            (b'T', b'T', [2, 3, 4, 4, 2, 2], 10), // ldb < n for B^T
            (b'N', b'N', [3, 2, 2, 3, 2, 2], 13), // ldc < m
        ];
        for (ta, tb, [m, n, k, lda, ldb, ldc], arg) in cases {
            let r = gemm(ta, tb, m, n, k, 1.0, &a, lda, &a, ldb, 0.0, &mut c, ldc);
            assert_eq!(r, Err(arg));
        }
        assert!(c.iter().all(|&x| x == 7.0));
        // The FFI entry point itself returns quietly (after the XERBLA line).
        let (m, n, k, lda, one) = (2, 2, 2, 1, 1.0);
        // SAFETY: the call is rejected (lda < m) before any array is touched.
        unsafe {
            super::dgemm_(
                &(b'N' as _),
                &(b'N' as _),
                &m,
                &n,
                &k,
                &one,
                a.as_ptr(),
                &lda,
                a.as_ptr(),
                &m,
                &one,
                c.as_mut_ptr(),
                &m,
            )
        };
        assert!(c.iter().all(|&x| x == 7.0));
    }

    #[test]
    fn dgemm_ffi_entry_point_computes() {
        let a = [1.0, 3.0, 2.0, 4.0]; // [[1, 2], [3, 4]]
        let mut c = [0.0; 4];
        let (two, one, zero) = (2, 1.0, 0.0);
        // SAFETY: all arrays are 2x2 with leading dimension 2.
        unsafe {
            super::dgemm_(
                &(b'T' as _),
                &(b'N' as _),
                &two,
                &two,
                &two,
                &one,
                a.as_ptr(),
                &two,
                a.as_ptr(),
                &two,
                &zero,
                c.as_mut_ptr(),
                &two,
            )
        };
        // A^T A = [[10, 14], [14, 20]].
        assert_eq!(c, [10.0, 14.0, 14.0, 20.0]);
    }

    /// `C0` with the `uplo` triangle replaced by `want`, the other kept.
    fn merged(c0: &Mat, want: &DMatrix<f64>, upper: bool) -> DMatrix<f64> {
        DMatrix::from_fn(c0.rows, c0.cols, |i, j| {
            if (i <= j && upper) || (i >= j && !upper) {
                want[(i, j)]
            } else {
                c0.get(i, j)
            }
        })
    }

    fn bit_equal(a: &DMatrix<f64>, b: &DMatrix<f64>, tol: f64) -> bool {
        // NaN in the untouched triangle must stay NaN; elsewhere compare.
        a.iter()
            .zip(b.iter())
            .all(|(x, y)| (x.is_nan() && y.is_nan()) || (x - y).abs() <= tol * (1.0 + y.abs()))
    }

    #[test]
    fn dsyrk_hand_worked_both_triangles() {
        let a = Mat::from_rows(&[&[1., 2., 3.], &[4., 5., 6.]], 0);
        // A A^T = [[14, 32], [32, 77]]; the unreferenced triangle keeps its NaN.
        let mut c = Mat::from_fn(2, 2, 0, |_, _| f64::NAN);
        syrk(b'U', b'N', 2, 3, 1.0, &a.data, 2, 0.0, &mut c.data, 2).unwrap();
        assert_eq!([c.get(0, 0), c.get(0, 1), c.get(1, 1)], [14., 32., 77.]);
        assert!(c.get(1, 0).is_nan());
        // 2 A^T A + 1 = [[35, 45, 55], [45, 59, 73], [55, 73, 91]], lower part.
        let mut c = Mat::from_fn(3, 3, 0, |i, j| if i >= j { 1.0 } else { -9.0 });
        syrk(b'L', b'T', 3, 2, 2.0, &a.data, 2, 1.0, &mut c.data, 3).unwrap();
        let want = Mat::from_rows(&[&[35., -9., -9.], &[45., 59., -9.], &[55., 73., 91.]], 0);
        assert_eq!(c.data, want.data);
    }

    #[test]
    fn dsyrk_matches_naive_across_blocks() {
        let mut rng = Rng::new(3);
        // n = 150 spans three 64-wide column blocks.
        for &(n, k) in &[(1, 1), (4, 3), (9, 12), (150, 7), (70, 1)] {
            for uplo in [b'U', b'L', b'u'] {
                for trans in [b'N', b'T', b'C'] {
                    let tr = trans != b'N';
                    let a = if tr {
                        Mat::random(&mut rng, k, n, 2)
                    } else {
                        Mat::random(&mut rng, n, k, 2)
                    };
                    let upper = uplo != b'L';
                    let c0 = Mat::from_fn(n, n, 1, |i, j| {
                        if (upper && i <= j) || (!upper && i >= j) {
                            rng_val(i, j)
                        } else {
                            f64::NAN
                        }
                    });
                    let (alpha, beta) = (1.7, -0.3);
                    let mut c = c0.clone();
                    let ldc = c.ld_i32();
                    syrk(
                        uplo,
                        trans,
                        n as i32,
                        k as i32,
                        alpha,
                        &a.data,
                        a.ld_i32(),
                        beta,
                        &mut c.data,
                        ldc,
                    )
                    .unwrap();
                    let opa = op(&a, trans);
                    let full = naive_mul(&opa, &opa.transpose()) * alpha
                        + c0.to_dmatrix().map(|x| if x.is_nan() { 0.0 } else { x }) * beta;
                    let want = merged(&c0, &full, uplo != b'L');
                    assert!(
                        bit_equal(&c.to_dmatrix(), &want, 1e-13),
                        "n={n} k={k} {uplo} {trans}"
                    );
                    assert!(c.pad_intact());
                }
            }
        }
    }

    fn rng_val(i: usize, j: usize) -> f64 {
        ((i * 31 + j * 17) % 13) as f64 / 13.0 - 0.5
    }

    #[test]
    fn dsyrk_special_scalars() {
        let a = vec![f64::NAN; 12];
        // alpha = 0: A is not read; beta = 0 zeroes the triangle even over NaN.
        let mut c = Mat::from_fn(3, 3, 0, |_, _| f64::NAN);
        syrk(b'U', b'N', 3, 4, 0.0, &a, 3, 0.0, &mut c.data, 3).unwrap();
        assert!((0..3).all(|j| (0..=j).all(|i| c.get(i, j) == 0.0)));
        assert!(c.get(2, 0).is_nan());
        let err = syrk(b'U', b'X', 3, 4, 1.0, &a, 3, 0.0, &mut c.data, 3);
        assert_eq!(err, Err(2));
        assert_eq!(
            syrk(b'Z', b'N', 3, 4, 1.0, &a, 3, 0.0, &mut c.data, 3),
            Err(1)
        );
        assert_eq!(
            syrk(b'U', b'N', -3, 4, 1.0, &a, 3, 0.0, &mut c.data, 3),
            Err(3)
        );
        assert_eq!(
            syrk(b'U', b'N', 3, -4, 1.0, &a, 3, 0.0, &mut c.data, 3),
            Err(4)
        );
        assert_eq!(
            syrk(b'U', b'N', 3, 4, 1.0, &a, 2, 0.0, &mut c.data, 3),
            Err(7)
        );
        assert_eq!(
            syrk(b'U', b'T', 3, 4, 1.0, &a, 3, 0.0, &mut c.data, 3),
            Err(7)
        );
        assert_eq!(
            syrk(b'U', b'N', 3, 4, 1.0, &a, 3, 0.0, &mut c.data, 2),
            Err(10)
        );
    }

    #[test]
    fn dsyr2k_hand_worked() {
        // A B^T = [[2, 1], [4, 3]], so A B^T + B A^T = [[4, 5], [5, 6]].
        let a = Mat::from_rows(&[&[1., 2.], &[3., 4.]], 0);
        let b = Mat::from_rows(&[&[0., 1.], &[1., 0.]], 0);
        let mut c = Mat::from_fn(2, 2, 0, |_, _| f64::NAN);
        syr2k(
            b'U',
            b'N',
            2,
            2,
            1.0,
            &a.data,
            2,
            &b.data,
            2,
            0.0,
            &mut c.data,
            2,
        )
        .unwrap();
        assert_eq!([c.get(0, 0), c.get(0, 1), c.get(1, 1)], [4., 5., 6.]);
        assert!(c.get(1, 0).is_nan());
        // A^T B + B^T A = [[6, 5], [5, 4]]; times 0.5, plus 2 * C0 (lower part).
        let mut c = Mat::from_rows(&[&[1., -1.], &[0., 1.]], 0);
        syr2k(
            b'L',
            b'T',
            2,
            2,
            0.5,
            &a.data,
            2,
            &b.data,
            2,
            2.0,
            &mut c.data,
            2,
        )
        .unwrap();
        assert_eq!(c.data, vec![5., 2.5, -1., 4.]);
    }

    #[test]
    fn dsyr2k_matches_naive_across_blocks() {
        let mut rng = Rng::new(4);
        for &(n, k) in &[(1, 1), (5, 3), (130, 9), (66, 2)] {
            for uplo in [b'U', b'L'] {
                for trans in [b'N', b'T', b'C'] {
                    let tr = trans != b'N';
                    let (r, c_) = if tr { (k, n) } else { (n, k) };
                    let a = Mat::random(&mut rng, r, c_, 1);
                    let b = Mat::random(&mut rng, r, c_, 3);
                    let c0 = Mat::random(&mut rng, n, n, 2);
                    let (alpha, beta) = (-0.8, 1.25);
                    let mut c = c0.clone();
                    let ldc = c.ld_i32();
                    syr2k(
                        uplo,
                        trans,
                        n as i32,
                        k as i32,
                        alpha,
                        &a.data,
                        a.ld_i32(),
                        &b.data,
                        b.ld_i32(),
                        beta,
                        &mut c.data,
                        ldc,
                    )
                    .unwrap();
                    let (oa, ob) = (op(&a, trans), op(&b, trans));
                    let full = (naive_mul(&oa, &ob.transpose()) + naive_mul(&ob, &oa.transpose()))
                        * alpha
                        + c0.to_dmatrix() * beta;
                    let want = merged(&c0, &full, uplo == b'U');
                    assert!(
                        bit_equal(&c.to_dmatrix(), &want, 1e-13),
                        "n={n} k={k} {uplo} {trans}"
                    );
                    assert!(c.pad_intact());
                }
            }
        }
    }

    #[test]
    fn dsyr2k_argument_numbers() {
        let a = vec![1.0; 16];
        let mut c = vec![3.0; 16];
        assert_eq!(
            syr2k(b'A', b'N', 2, 2, 1.0, &a, 2, &a, 2, 0.0, &mut c, 2),
            Err(1)
        );
        assert_eq!(
            syr2k(b'U', b'A', 2, 2, 1.0, &a, 2, &a, 2, 0.0, &mut c, 2),
            Err(2)
        );
        assert_eq!(
            syr2k(b'U', b'N', -2, 2, 1.0, &a, 2, &a, 2, 0.0, &mut c, 2),
            Err(3)
        );
        assert_eq!(
            syr2k(b'U', b'N', 2, -2, 1.0, &a, 2, &a, 2, 0.0, &mut c, 2),
            Err(4)
        );
        assert_eq!(
            syr2k(b'U', b'N', 2, 2, 1.0, &a, 1, &a, 2, 0.0, &mut c, 2),
            Err(7)
        );
        assert_eq!(
            syr2k(b'U', b'N', 2, 2, 1.0, &a, 2, &a, 1, 0.0, &mut c, 2),
            Err(9)
        );
        assert_eq!(
            syr2k(b'U', b'N', 2, 2, 1.0, &a, 2, &a, 2, 0.0, &mut c, 1),
            Err(12)
        );
        assert!(c.iter().all(|&x| x == 3.0));
    }
}
