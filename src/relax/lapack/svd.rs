//! Singular value decomposition: `dgesdd_` and `dgesvd_`.
//!
//! Clarabel's PSD-cone scaling takes an economy SVD (`jobz = 'S'`) of
//! `L2^T L1` every iteration through `dgesdd` (`dgesvd` with `'S','S'` is its
//! alternative engine).  Both drivers share one core, a shim over two
//! libraries:
//!
//! * thin factors and values only (`'S'`, `'O'`, `'N'`, Clarabel's calls):
//!   nalgebra's Golub–Kahan SVD (Householder bidiagonalisation +
//!   implicit-shift QR), sorted descending.  faer's `svd` gives the same
//!   factors but is slower at the orders Clarabel runs by default (medians,
//!   `examples/relax_scaling.rs kernels`, copy-in included): 36 µs against
//!   16 µs at order 10, 98 against 61 at order 20, 160 against 95 at order
//!   24; it wins only at order 66 (1.22 ms against 1.37), which Clarabel
//!   meets only when forced onto n = 33;
//! * full orthogonal factors (`'A'`): faer's `svd` with
//!   `ComputeSvdVectors::Full`, since nalgebra computes only `min(m, n)`
//!   singular vectors.
//!
//! Workspace minima are LAPACK's own (`MINWRK` of the current reference
//! drivers, path by path), so a size LAPACK accepts is accepted here and the
//! size reported by a query is also valid for real LAPACK under the
//! `openblas` feature; the workspace itself is not used.  Status codes:
//! `dgesdd` returns -4 for a NaN in A (as reference LAPACK does) and 1 for
//! ±Inf or non-convergence; `dgesvd` returns `max(1, min(m,n) - 1)` for
//! either (an upper bound on LAPACK's "number of unconverged superdiagonals";
//! the unconverged values themselves are not written to `work`).

use std::ffi::{c_char, c_int};

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::svd::{svd_scratch, ComputeSvdVectors};
use faer::{Mat, MatRef, Par};
use nalgebra::{DMatrix, SVD};

use super::ffi::{lapack_guard, read_char, read_int, slice_mut, span, store_work_size, to_usize};

/// How many singular vectors of one side a job asks for.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Want {
    No,
    /// `min(m, n)` vectors.
    Thin,
    /// A full orthogonal factor (`m × m` for U, `n × n` for V^T).
    Full,
}

impl Want {
    fn faer(self) -> ComputeSvdVectors {
        match self {
            Want::No => ComputeSvdVectors::No,
            Want::Thin => ComputeSvdVectors::Thin,
            Want::Full => ComputeSvdVectors::Full,
        }
    }

    /// Columns of the factor of a side with `rows` rows.
    fn cols(self, rows: usize, mn: usize) -> usize {
        match self {
            Want::No => 0,
            Want::Thin => mn,
            Want::Full => rows,
        }
    }
}

struct Factors {
    s: Vec<f64>,
    u: Option<DMatrix<f64>>,
    vt: Option<DMatrix<f64>>,
}

#[derive(Debug)]
enum Failure {
    NotFinite,
    NoConvergence,
}

fn factorize(a: DMatrix<f64>, want_u: Want, want_vt: Want) -> Result<Factors, Failure> {
    if a.iter().any(|x| !x.is_finite()) {
        return Err(Failure::NotFinite);
    }
    if want_u == Want::Full || want_vt == Want::Full {
        return factorize_full(&a, want_u, want_vt);
    }
    let mn = a.nrows().min(a.ncols());
    // nalgebra treats 0 as "iterate forever"; typical runs need ~2·mn steps.
    let max_iter = 1000 + 100 * mn;
    let svd = SVD::try_new(
        a,
        want_u != Want::No,
        want_vt != Want::No,
        5.0 * f64::EPSILON,
        max_iter,
    )
    .ok_or(Failure::NoConvergence)?;
    Ok(Factors {
        s: svd.singular_values.iter().copied().collect(),
        u: svd.u,
        vt: svd.v_t,
    })
}

/// faer's SVD, for jobs with a full orthogonal factor on either side
/// (faer returns `V`, stored here as `V^T`).
fn factorize_full(a: &DMatrix<f64>, want_u: Want, want_vt: Want) -> Result<Factors, Failure> {
    let (m, n) = a.shape();
    let mn = m.min(n);
    let view = MatRef::from_column_major_slice(a.as_slice(), m, n);
    let params = Default::default();
    let mut mem = MemBuffer::new(svd_scratch::<f64>(
        m,
        n,
        want_u.faer(),
        want_vt.faer(),
        Par::Seq,
        params,
    ));
    let mut s = faer::diag::Diag::<f64>::zeros(mn);
    let mut u = (want_u != Want::No).then(|| Mat::<f64>::zeros(m, want_u.cols(m, mn)));
    let mut v = (want_vt != Want::No).then(|| Mat::<f64>::zeros(n, want_vt.cols(n, mn)));
    faer::linalg::svd::svd(
        view,
        s.as_mut(),
        u.as_mut().map(|u| u.as_mut()),
        v.as_mut().map(|v| v.as_mut()),
        Par::Seq,
        MemStack::new(&mut mem),
        params,
    )
    .map_err(|_| Failure::NoConvergence)?;
    Ok(Factors {
        s: (0..mn).map(|i| s[i]).collect(),
        u: u.map(|u| DMatrix::from_fn(u.nrows(), u.ncols(), |i, j| u[(i, j)])),
        vt: v.map(|v| DMatrix::from_fn(v.ncols(), v.nrows(), |i, j| v[(j, i)])),
    })
}

/// Copies `src` into the column-major `dst` with leading dimension `ld`.
fn store(dst: &mut [f64], ld: usize, src: &DMatrix<f64>) {
    let rows = src.nrows();
    for (j, col) in src.column_iter().enumerate() {
        dst[j * ld..j * ld + rows].copy_from_slice(col.as_slice());
    }
}

/// Reference `DGESDD`'s `MINWRK`, path by path (the documented formulas are
/// looser upper bounds).
fn gesdd_min_work(m: i64, n: i64, job: u8) -> i64 {
    let (mx, mn) = (m.max(n), m.min(n));
    if mn == 0 {
        return 1;
    }
    let bdspac = if job == b'N' {
        7 * mn
    } else {
        3 * mn * mn + 4 * mn
    };
    let mnthr = mn * 11 / 6;
    if mx >= mnthr {
        match job {
            b'N' => bdspac + mn,
            b'O' => bdspac + 2 * mn * mn + 3 * mn,
            b'S' => bdspac + mn * mn + 3 * mn,
            _ => mn * mn + (3 * mn + bdspac).max(mn + mx),
        }
    } else {
        match job {
            b'O' => 3 * mn + mx.max(mn * mn + bdspac),
            _ => 3 * mn + mx.max(bdspac),
        }
    }
}

/// Reference `DGESVD`'s `MINWRK`.
fn gesvd_min_work(m: i64, n: i64, jobu: u8, jobvt: u8) -> i64 {
    let (mx, mn) = (m.max(n), m.min(n));
    if mn == 0 {
        return 1;
    }
    let bdspac = 5 * mn;
    // ILAENV(6, 'DGESVD', ...) = INT(REAL(MIN(M,N)) * 1.6E0), in single precision.
    let mnthr = (mn as f32 * 1.6_f32) as i64;
    let no_vectors_on_long_side = if m >= n { jobu == b'N' } else { jobvt == b'N' };
    if mx >= mnthr && no_vectors_on_long_side {
        (4 * mn).max(bdspac)
    } else {
        (3 * mn + mx).max(bdspac)
    }
}

/// Reads the `m × n` input into an owned matrix (A is never modified
/// except where a job asks for vectors to overwrite it).
fn load(a: &[f64], m: usize, n: usize, lda: usize) -> DMatrix<f64> {
    DMatrix::from_fn(m, n, |i, j| a[j * lda + i])
}

/// SVD by divide and conquer in LAPACK; here the shared QR-based core.
///
/// `jobz`: `'A'` full U and V^T, `'S'` thin, `'O'` thin with the long side
/// overwritten on A (U if `m >= n`, else V^T), `'N'` values only.
///
/// # Safety
/// Standard LAPACK contract on all array extents.
#[allow(clippy::too_many_arguments)]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dgesdd_(
    jobz: *const c_char,
    m: *const c_int,
    n: *const c_int,
    a: *mut f64,
    lda: *const c_int,
    s: *mut f64,
    u: *mut f64,
    ldu: *const c_int,
    vt: *mut f64,
    ldvt: *const c_int,
    work: *mut f64,
    lwork: *const c_int,
    iwork: *mut c_int,
    info: *mut c_int,
) {
    let _ = iwork;
    // SAFETY (whole body): pointers are only dereferenced through the `ffi`
    // helpers, with extents derived from validated dimensions.
    unsafe {
        lapack_guard(info, || {
            let job = read_char(jobz).filter(|c| b"ASON".contains(c)).ok_or(-1)?;
            let m = read_int(m).filter(|&v| v >= 0).ok_or(-2)?;
            let n = read_int(n).filter(|&v| v >= 0).ok_or(-3)?;
            let mn = m.min(n);
            let lda = read_int(lda).filter(|&v| v >= m.max(1)).ok_or(-5)?;
            let needs_u_rows = job == b'A' || job == b'S' || (job == b'O' && m < n);
            let ldu = read_int(ldu)
                .filter(|&v| v >= 1 && (!needs_u_rows || v >= m))
                .ok_or(-8)?;
            let vt_rows = match job {
                b'A' => n,
                b'S' => mn,
                b'O' if m >= n => n,
                _ => 1,
            };
            let ldvt = read_int(ldvt).filter(|&v| v >= vt_rows.max(1)).ok_or(-10)?;
            let lwork = read_int(lwork).ok_or(-12)?;
            let min_work = gesdd_min_work(i64::from(m), i64::from(n), job);
            store_work_size(work, min_work);
            if lwork == -1 {
                return Ok(());
            }
            if i64::from(lwork) < min_work {
                return Err(-12);
            }
            let [m, n, mn, lda, ldu, ldvt] = [m, n, mn, lda, ldu, ldvt].map(to_usize);
            if mn == 0 {
                return Ok(());
            }

            let a = slice_mut(a, span(m, n, lda).ok_or(-5)?).ok_or(-4)?;
            let mat = load(a, m, n, lda);
            if mat.iter().any(|x| x.is_nan()) {
                return Err(-4);
            }
            // 'O' keeps the thin factor of the long side in A; the other
            // factor is square and therefore "thin" as well.
            let (want_u, want_vt) = match job {
                b'A' => (Want::Full, Want::Full),
                b'N' => (Want::No, Want::No),
                _ => (Want::Thin, Want::Thin),
            };
            let f = factorize(mat, want_u, want_vt).map_err(|_| 1)?;
            slice_mut(s, mn).ok_or(-6)?.copy_from_slice(&f.s);
            let (u_in_a, vt_in_a) = (job == b'O' && m >= n, job == b'O' && m < n);
            if let Some(uf) = &f.u {
                let dst = if u_in_a {
                    &mut *a
                } else {
                    slice_mut(u, span(m, uf.ncols(), ldu).ok_or(-8)?).ok_or(-7)?
                };
                store(dst, if u_in_a { lda } else { ldu }, uf);
            }
            if let Some(vf) = &f.vt {
                let dst = if vt_in_a {
                    &mut *a
                } else {
                    slice_mut(vt, span(vf.nrows(), n, ldvt).ok_or(-10)?).ok_or(-9)?
                };
                store(dst, if vt_in_a { lda } else { ldvt }, vf);
            }
            store_work_size(work, min_work);
            Ok(())
        });
    }
}

/// SVD by the QR method.
///
/// `jobu`: `'A'` all m columns of U in `u`, `'S'` the first `min(m,n)` in
/// `u`, `'O'` those overwritten on A, `'N'` none; `jobvt` likewise for the
/// rows of V^T.  `jobu` and `jobvt` cannot both be `'O'`.
///
/// # Safety
/// Standard LAPACK contract on all array extents.
#[allow(clippy::too_many_arguments)]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dgesvd_(
    jobu: *const c_char,
    jobvt: *const c_char,
    m: *const c_int,
    n: *const c_int,
    a: *mut f64,
    lda: *const c_int,
    s: *mut f64,
    u: *mut f64,
    ldu: *const c_int,
    vt: *mut f64,
    ldvt: *const c_int,
    work: *mut f64,
    lwork: *const c_int,
    info: *mut c_int,
) {
    // SAFETY (whole body): as in `dgesdd_`.
    unsafe {
        lapack_guard(info, || {
            let ju = read_char(jobu).filter(|c| b"ASON".contains(c)).ok_or(-1)?;
            let jv = read_char(jobvt)
                .filter(|c| b"ASON".contains(c) && !(*c == b'O' && ju == b'O'))
                .ok_or(-2)?;
            let m = read_int(m).filter(|&v| v >= 0).ok_or(-3)?;
            let n = read_int(n).filter(|&v| v >= 0).ok_or(-4)?;
            let mn = m.min(n);
            let lda = read_int(lda).filter(|&v| v >= m.max(1)).ok_or(-6)?;
            let u_rows = if ju == b'A' || ju == b'S' { m } else { 1 };
            let ldu = read_int(ldu).filter(|&v| v >= u_rows.max(1)).ok_or(-9)?;
            let vt_rows = match jv {
                b'A' => n,
                b'S' => mn,
                _ => 1,
            };
            let ldvt = read_int(ldvt).filter(|&v| v >= vt_rows.max(1)).ok_or(-11)?;
            let lwork = read_int(lwork).ok_or(-13)?;
            let min_work = gesvd_min_work(i64::from(m), i64::from(n), ju, jv);
            store_work_size(work, min_work);
            if lwork == -1 {
                return Ok(());
            }
            if i64::from(lwork) < min_work {
                return Err(-13);
            }
            let [m, n, mn, lda, ldu, ldvt] = [m, n, mn, lda, ldu, ldvt].map(to_usize);
            if mn == 0 {
                return Ok(());
            }

            let a = slice_mut(a, span(m, n, lda).ok_or(-6)?).ok_or(-5)?;
            let want = |j: u8| match j {
                b'A' => Want::Full,
                b'N' => Want::No,
                _ => Want::Thin,
            };
            let not_converged = i32::try_from(mn.saturating_sub(1).max(1)).unwrap_or(i32::MAX);
            let f = factorize(load(a, m, n, lda), want(ju), want(jv)).map_err(|_| not_converged)?;
            slice_mut(s, mn).ok_or(-7)?.copy_from_slice(&f.s);
            if let Some(uf) = &f.u {
                let dst = if ju == b'O' {
                    &mut *a
                } else {
                    slice_mut(u, span(m, uf.ncols(), ldu).ok_or(-9)?).ok_or(-8)?
                };
                store(dst, if ju == b'O' { lda } else { ldu }, uf);
            }
            if let Some(vf) = &f.vt {
                let dst = if jv == b'O' {
                    &mut *a
                } else {
                    slice_mut(vt, span(vf.nrows(), n, ldvt).ok_or(-11)?).ok_or(-10)?
                };
                store(dst, if jv == b'O' { lda } else { ldvt }, vf);
            }
            store_work_size(work, min_work);
            Ok(())
        });
    }
}

#[cfg(test)]
mod tests {
    use super::super::testkit::{
        gesdd, gesvd, max_diff, naive_mul, orthogonality_error, Mat, Rng, SvdDims,
    };
    use super::{gesdd_min_work, gesvd_min_work};
    use nalgebra::DMatrix;

    /// Which driver and job(s) to run.
    #[derive(Clone, Copy, Debug)]
    enum Job {
        Sdd(u8),
        Svd(u8, u8),
    }

    struct Out {
        info: i32,
        s: Vec<f64>,
        a: Mat,
        u: Mat,
        vt: Mat,
    }

    /// Runs a driver with NaN-poisoned, padded outputs and exactly the
    /// minimum workspace the query reports.
    fn run(job: Job, a0: &DMatrix<f64>, pad: usize) -> Out {
        let (m, n) = a0.shape();
        let mn = m.min(n);
        let sizing = match job {
            Job::Sdd(c) => Job::Sdd(c.to_ascii_uppercase()),
            other => other,
        };
        let (ucols, vtrows) = match sizing {
            Job::Sdd(b'A') => (m, n),
            Job::Sdd(b'S') => (mn, mn),
            Job::Sdd(b'O') if m < n => (m, 0),
            Job::Sdd(b'O') => (0, n),
            Job::Sdd(_) => (0, 0),
            Job::Svd(ju, jv) => {
                let side = |j: u8, full| match j {
                    b'A' => full,
                    b'S' => mn,
                    _ => 0,
                };
                (side(ju, m), side(jv, n))
            }
        };
        let mut a = Mat::from_fn(m, n, pad, |i, j| a0[(i, j)]);
        let mut u = Mat::from_fn(m.max(1), ucols.max(1), pad, |_, _| f64::NAN);
        let mut vt = Mat::from_fn(vtrows.max(1), n.max(1), pad, |_, _| f64::NAN);
        let mut s = vec![f64::NAN; mn.max(1)];
        let mut d = SvdDims {
            m: m as i32,
            n: n as i32,
            lda: a.ld_i32(),
            ldu: u.ld_i32(),
            ldvt: vt.ld_i32(),
            lwork: -1,
        };
        let (mut qa, mut qs, mut qu, mut qv) = (a.clone(), s.clone(), u.clone(), vt.clone());
        let (qinfo, lwork) = match job {
            Job::Sdd(jz) => gesdd(jz, d, &mut qa.data, &mut qs, &mut qu.data, &mut qv.data),
            Job::Svd(ju, jv) => gesvd(ju, jv, d, &mut qa.data, &mut qs, &mut qu.data, &mut qv.data),
        };
        assert_eq!(qinfo, 0);
        assert_eq!(qa.data.len(), a.data.len());
        d.lwork = lwork as i32;
        let (info, _) = match job {
            Job::Sdd(jz) => gesdd(jz, d, &mut a.data, &mut s, &mut u.data, &mut vt.data),
            Job::Svd(ju, jv) => gesvd(ju, jv, d, &mut a.data, &mut s, &mut u.data, &mut vt.data),
        };
        assert!(
            a.pad_intact() && u.pad_intact() && vt.pad_intact(),
            "{job:?}"
        );
        u.cols = ucols;
        vt.rows = vtrows;
        s.truncate(mn);
        Out { info, s, a, u, vt }
    }

    fn random(rng: &mut Rng, m: usize, n: usize) -> DMatrix<f64> {
        Mat::random(rng, m, n, 0).to_dmatrix()
    }

    /// Checks `U[:, :mn] diag(s) VT[:mn, :] == A` and the orthogonality of
    /// whatever factors were produced.
    fn check_factors(
        a0: &DMatrix<f64>,
        s: &[f64],
        u: Option<DMatrix<f64>>,
        vt: Option<DMatrix<f64>>,
    ) {
        let (m, n) = a0.shape();
        let mn = m.min(n);
        let tol = 1e-13 * (1.0 + s.first().copied().unwrap_or(0.0));
        assert!(
            s.windows(2).all(|p| p[0] >= p[1]) && s.iter().all(|&x| x >= 0.0),
            "{s:?}"
        );
        if let Some(u) = &u {
            assert!(orthogonality_error(u) < 1e-13, "U^T U = I");
        }
        if let Some(vt) = &vt {
            assert!(orthogonality_error(&vt.transpose()) < 1e-13, "VT VT^T = I");
        }
        if let (Some(u), Some(vt)) = (u, vt) {
            let us = DMatrix::from_fn(m, mn, |i, j| u[(i, j)] * s[j]);
            let rec = naive_mul(&us, &vt.rows(0, mn).into_owned());
            assert!(max_diff(&rec, a0) < tol, "U S VT = A");
        }
    }

    #[test]
    fn hand_worked_2x2_and_wide_2x3() {
        // A = [[3, 0], [4, 5]]: A^T A = [[25, 20], [20, 25]], eigenvalues 45, 5,
        // so sigma = 3 sqrt 5, sqrt 5; v1 = (1, 1)/sqrt 2, u1 = A v1 / sigma1 = (1, 3)/sqrt 10.
        let a = DMatrix::from_row_slice(2, 2, &[3., 0., 4., 5.]);
        for job in [Job::Sdd(b'S'), Job::Sdd(b'A'), Job::Svd(b'S', b'A')] {
            let r = run(job, &a, 1);
            assert_eq!(r.info, 0);
            assert!((r.s[0] - 45f64.sqrt()).abs() < 1e-14 && (r.s[1] - 5f64.sqrt()).abs() < 1e-14);
            let (u1, v1) = (
                [r.u.get(0, 0), r.u.get(1, 0)],
                [r.vt.get(0, 0), r.vt.get(0, 1)],
            );
            assert!((u1[1] / u1[0] - 3.0).abs() < 1e-13, "u1 ∝ (1, 3): {u1:?}");
            assert!((v1[1] / v1[0] - 1.0).abs() < 1e-13, "v1 ∝ (1, 1): {v1:?}");
            check_factors(&a, &r.s, Some(r.u.to_dmatrix()), Some(r.vt.to_dmatrix()));
        }
        // A = [[1, 0, 1], [0, 1, 0]]: A A^T = diag(2, 1), so sigma = sqrt 2, 1.
        let a = DMatrix::from_row_slice(2, 3, &[1., 0., 1., 0., 1., 0.]);
        let r = run(Job::Sdd(b'N'), &a, 0);
        assert_eq!(r.info, 0);
        assert!((r.s[0] - 2f64.sqrt()).abs() < 1e-15 && (r.s[1] - 1.0).abs() < 1e-15);
    }

    const SHAPES: [(usize, usize); 8] = [
        (1, 1),
        (1, 4),
        (5, 3),
        (3, 5),
        (8, 8),
        (20, 4),
        (4, 20),
        (30, 29),
    ];

    #[test]
    fn dgesdd_every_job_on_random_shapes() {
        let mut rng = Rng::new(31);
        for (m, n) in SHAPES {
            let a0 = random(&mut rng, m, n);
            let values = run(Job::Sdd(b'N'), &a0, 2);
            assert_eq!(values.info, 0);
            check_factors(&a0, &values.s, None, None);
            for jz in [b'A', b'S', b'O', b'a', b's'] {
                let r = run(Job::Sdd(jz), &a0, 2);
                assert_eq!(r.info, 0, "{m}x{n} {jz}");
                assert!(
                    max_diff(
                        &DMatrix::from_vec(r.s.len(), 1, r.s.clone()),
                        &DMatrix::from_vec(values.s.len(), 1, values.s.clone())
                    ) < 1e-13
                );
                let (u, vt) = match jz {
                    b'O' if m >= n => (
                        r.a.to_dmatrix().columns(0, n).into_owned(),
                        r.vt.to_dmatrix(),
                    ),
                    b'O' => (r.u.to_dmatrix(), r.a.to_dmatrix().rows(0, m).into_owned()),
                    _ => (r.u.to_dmatrix(), r.vt.to_dmatrix()),
                };
                if jz == b'A' || jz == b'a' {
                    assert_eq!((u.shape(), vt.shape()), ((m, m), (n, n)));
                }
                check_factors(&a0, &r.s, Some(u), Some(vt));
                // Outputs LAPACK does not reference stay untouched.
                if jz == b'O' {
                    let untouched = if m >= n { &r.u } else { &r.vt };
                    assert!(untouched.data.iter().all(|x| x.is_nan()));
                }
            }
        }
    }

    #[test]
    fn dgesvd_every_job_pair_on_random_shapes() {
        let mut rng = Rng::new(32);
        for (m, n) in SHAPES {
            let a0 = random(&mut rng, m, n);
            let mn = m.min(n);
            let reference = run(Job::Sdd(b'N'), &a0, 0).s;
            for ju in [b'A', b'S', b'O', b'N'] {
                for jv in [b'A', b'S', b'O', b'N'] {
                    if ju == b'O' && jv == b'O' {
                        continue;
                    }
                    let r = run(Job::Svd(ju, jv), &a0, 1);
                    assert_eq!(r.info, 0);
                    assert!(r
                        .s
                        .iter()
                        .zip(&reference)
                        .all(|(x, y)| (x - y).abs() < 1e-13));
                    let u = match ju {
                        b'N' => None,
                        b'O' => Some(r.a.to_dmatrix().columns(0, mn).into_owned()),
                        _ => Some(r.u.to_dmatrix()),
                    };
                    let vt = match jv {
                        b'N' => None,
                        b'O' => Some(r.a.to_dmatrix().rows(0, mn).into_owned()),
                        _ => Some(r.vt.to_dmatrix()),
                    };
                    if ju == b'A' {
                        assert_eq!(u.as_ref().map(|u| u.shape()), Some((m, m)));
                    }
                    if jv == b'A' {
                        assert_eq!(vt.as_ref().map(|v| v.shape()), Some((n, n)));
                    }
                    check_factors(&a0, &r.s, u, vt);
                }
            }
        }
    }

    #[test]
    fn rank_deficient_input_keeps_orthonormal_factors() {
        // Rank 2, 7x5: three zero singular values whose vectors must still
        // complete orthonormal bases (Clarabel relies on that).
        let mut rng = Rng::new(33);
        let a0 = naive_mul(&random(&mut rng, 7, 2), &random(&mut rng, 2, 5));
        for job in [Job::Sdd(b'A'), Job::Sdd(b'S'), Job::Svd(b'A', b'A')] {
            let r = run(job, &a0, 0);
            assert_eq!(r.info, 0);
            assert!(r.s[2..].iter().all(|&x| x < 1e-14 * r.s[0]), "{:?}", r.s);
            check_factors(&a0, &r.s, Some(r.u.to_dmatrix()), Some(r.vt.to_dmatrix()));
        }
        // The zero matrix: all singular values 0, factors still orthogonal.
        let r = run(Job::Sdd(b'A'), &DMatrix::zeros(4, 3), 0);
        assert_eq!((r.info, r.s.clone()), (0, vec![0.0; 3]));
        check_factors(
            &DMatrix::zeros(4, 3),
            &r.s,
            Some(r.u.to_dmatrix()),
            Some(r.vt.to_dmatrix()),
        );
    }

    #[test]
    fn workspace_minima_are_lapacks() {
        // Worked from reference DGESDD's MINWRK: mnthr = mn*11/6, bdspac =
        // 3mn^2 + 4mn (vectors) or 7mn (values only).
        assert_eq!(gesdd_min_work(4, 4, b'S'), 12 + 64); // path 5: 3n + max(m, bdspac)
        assert_eq!(gesdd_min_work(4, 4, b'O'), 12 + 16 + 64); // 3n + max(m, n^2 + bdspac)
        assert_eq!(gesdd_min_work(20, 4, b'N'), 28 + 4); // path 1: bdspac + n
        assert_eq!(gesdd_min_work(20, 4, b'S'), 64 + 16 + 12); // path 3
        assert_eq!(gesdd_min_work(4, 20, b'A'), 16 + 76); // path 4t: m^2 + max(3m + bdspac, m + n)
        assert_eq!(gesdd_min_work(0, 5, b'A'), 1);
        // DGESVD: mnthr = int(1.6 mn), bdspac = 5 mn.
        assert_eq!(gesvd_min_work(4, 4, b'S', b'S'), 20); // max(3*4 + 4, 20)
        assert_eq!(gesvd_min_work(20, 4, b'N', b'A'), 20); // path 1: max(4n, bdspac)
        assert_eq!(gesvd_min_work(20, 4, b'S', b'N'), 32); // max(3n + m, bdspac)
        assert_eq!(gesvd_min_work(4, 20, b'A', b'N'), 20); // path 1t
        assert_eq!(gesvd_min_work(4, 0, b'A', b'A'), 1);

        // The query writes them, and exactly that much is accepted.
        let d = SvdDims {
            m: 4,
            n: 4,
            lda: 4,
            ldu: 4,
            ldvt: 4,
            lwork: -1,
        };
        let (mut a, mut s, mut u, mut vt) =
            (vec![1.0; 16], vec![0.0; 4], vec![0.0; 16], vec![0.0; 16]);
        assert_eq!(gesdd(b'S', d, &mut a, &mut s, &mut u, &mut vt), (0, 76.0));
        assert_eq!(
            gesvd(b'S', b'S', d, &mut a, &mut s, &mut u, &mut vt),
            (0, 20.0)
        );
        assert!(a.iter().all(|&x| x == 1.0), "a query computes nothing");
        assert_eq!(
            gesdd(
                b'S',
                SvdDims { lwork: 75, ..d },
                &mut a,
                &mut s,
                &mut u,
                &mut vt
            ),
            (-12, 76.0)
        );
        assert_eq!(
            gesdd(
                b'S',
                SvdDims { lwork: 76, ..d },
                &mut a,
                &mut s,
                &mut u,
                &mut vt
            )
            .0,
            0
        );
        assert_eq!(
            gesvd(
                b'S',
                b'S',
                SvdDims { lwork: 19, ..d },
                &mut a,
                &mut s,
                &mut u,
                &mut vt
            ),
            (-13, 20.0)
        );
    }

    #[test]
    fn dgesdd_argument_and_data_errors() {
        let ok = SvdDims {
            m: 3,
            n: 2,
            lda: 3,
            ldu: 3,
            ldvt: 2,
            lwork: 1000,
        };
        let call = |jz: u8, d: SvdDims, fill: f64| {
            let (mut a, mut s, mut u, mut vt) =
                (vec![fill; 9], vec![0.0; 3], vec![0.0; 9], vec![0.0; 9]);
            gesdd(jz, d, &mut a, &mut s, &mut u, &mut vt).0
        };
        assert_eq!(call(b'X', ok, 1.0), -1);
        assert_eq!(call(b'S', SvdDims { m: -1, ..ok }, 1.0), -2);
        assert_eq!(call(b'S', SvdDims { n: -1, ..ok }, 1.0), -3);
        assert_eq!(call(b'S', SvdDims { lda: 2, ..ok }, 1.0), -5);
        assert_eq!(call(b'S', SvdDims { ldu: 2, ..ok }, 1.0), -8);
        assert_eq!(
            call(b'O', SvdDims { ldu: 1, ..ok }, 1.0),
            0,
            "U unreferenced for 'O', m >= n"
        );
        assert_eq!(
            call(
                b'O',
                SvdDims {
                    m: 2,
                    n: 3,
                    lda: 2,
                    ldu: 1,
                    ldvt: 1,
                    lwork: 1000
                },
                1.0
            ),
            -8
        );
        assert_eq!(call(b'A', SvdDims { ldvt: 1, ..ok }, 1.0), -10);
        assert_eq!(
            call(
                b'S',
                SvdDims {
                    m: 2,
                    n: 3,
                    lda: 2,
                    ldu: 2,
                    ldvt: 1,
                    lwork: 1000
                },
                1.0
            ),
            -10
        );
        assert_eq!(call(b'O', SvdDims { ldvt: 1, ..ok }, 1.0), -10);
        assert_eq!(
            call(
                b'N',
                SvdDims {
                    ldu: 1,
                    ldvt: 1,
                    ..ok
                },
                1.0
            ),
            0
        );
        assert_eq!(call(b'N', SvdDims { lwork: 0, ..ok }, 1.0), -12);
        assert_eq!(call(b'S', ok, f64::NAN), -4, "reference LAPACK's NaN check");
        assert_eq!(call(b'S', ok, f64::INFINITY), 1);
    }

    #[test]
    fn dgesvd_argument_and_data_errors() {
        let ok = SvdDims {
            m: 3,
            n: 2,
            lda: 3,
            ldu: 3,
            ldvt: 2,
            lwork: 1000,
        };
        let call = |ju: u8, jv: u8, d: SvdDims, fill: f64| {
            let (mut a, mut s, mut u, mut vt) =
                (vec![fill; 9], vec![0.0; 3], vec![0.0; 9], vec![0.0; 9]);
            gesvd(ju, jv, d, &mut a, &mut s, &mut u, &mut vt).0
        };
        assert_eq!(call(b'X', b'S', ok, 1.0), -1);
        assert_eq!(call(b'S', b'X', ok, 1.0), -2);
        assert_eq!(call(b'O', b'O', ok, 1.0), -2);
        assert_eq!(call(b'S', b'S', SvdDims { m: -1, ..ok }, 1.0), -3);
        assert_eq!(call(b'S', b'S', SvdDims { n: -1, ..ok }, 1.0), -4);
        assert_eq!(call(b'S', b'S', SvdDims { lda: 1, ..ok }, 1.0), -6);
        assert_eq!(call(b'A', b'N', SvdDims { ldu: 2, ..ok }, 1.0), -9);
        assert_eq!(call(b'O', b'N', SvdDims { ldu: 1, ..ok }, 1.0), 0);
        assert_eq!(call(b'N', b'A', SvdDims { ldvt: 1, ..ok }, 1.0), -11);
        assert_eq!(call(b'N', b'N', SvdDims { lwork: 5, ..ok }, 1.0), -13);
        // Non-finite input: max(1, min(m, n) - 1) "unconverged superdiagonals".
        assert_eq!(call(b'S', b'S', ok, f64::NAN), 1);
        let big = SvdDims {
            m: 3,
            n: 3,
            lda: 3,
            ldu: 3,
            ldvt: 3,
            lwork: 1000,
        };
        assert_eq!(call(b'N', b'N', big, f64::INFINITY), 2);
    }
}
