//! Symmetric eigendecomposition: `dsyevr_`.
//!
//! Clarabel calls `dsyevr` with `range = 'A'`, `uplo = 'U'`, `jobz` `'N'`
//! (step lengths) or `'V'` (projections), after a workspace query.  LAPACK's
//! MRRR algorithm is replaced by nalgebra's `SymmetricEigen` (Householder
//! tridiagonalisation + implicit symmetric QR), which is backward stable and
//! returns orthonormal eigenvectors; the driver then sorts ascending and
//! applies the `range` selection itself.  `range = 'V'` (half-open interval
//! `(vl, vu]`) and `'I'` (indices `il..=iu`) are supported too; `abstol` is
//! accepted and ignored because QR always converges to full precision.
//!
//! Not faer's `self_adjoint_evd`, which gives the same decomposition but is
//! two to four times slower at the orders Clarabel calls (medians,
//! `examples/relax_scaling.rs kernels`, copy-in included): eigenvalues only
//! 27 µs against 9.2 µs at order 10, 94 against 38 at order 20, 0.85 ms
//! against 0.59 at order 66; with vectors 177 µs against 40 at order 20 —
//! and `dsyevr` runs for every PSD cone at every step-length search.
//!
//! `info > 0` ("internal error" in LAPACK) is 1 when A holds a NaN/Inf and
//! 2 when the QR iteration hit its iteration cap.  A is left unmodified,
//! which LAPACK permits (it documents A as destroyed).

use std::ffi::{c_char, c_int};

use nalgebra::{DMatrix, SymmetricEigen};

use super::ffi::{
    lapack_guard, read_char, read_f64, read_int, slice, slice_mut, span, store_work_size, to_usize,
};

/// `info` for a matrix containing NaN or ±Inf.
pub const INFO_NOT_FINITE: i32 = 1;
/// `info` when the QR iteration did not converge within its cap.
pub const INFO_NO_CONVERGENCE: i32 = 2;

/// Builds the full symmetric matrix from the referenced triangle.
fn symmetric_from_triangle(a: &[f64], n: usize, lda: usize, upper: bool) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |i, j| {
        let (r, c) = if (i <= j) == upper { (i, j) } else { (j, i) };
        a[c * lda + r]
    })
}

/// All eigenpairs, eigenvalues ascending (eigenvectors as matching columns).
fn sorted_eigen(sym: DMatrix<f64>) -> Result<(Vec<f64>, DMatrix<f64>), i32> {
    if sym.iter().any(|x| !x.is_finite()) {
        return Err(INFO_NOT_FINITE);
    }
    let n = sym.nrows();
    // nalgebra treats 0 as "iterate forever"; a QR sweep deflates about one
    // eigenvalue per couple of steps, so this cap is never hit in practice.
    let max_iter = 1000 + 100 * n;
    let eig = SymmetricEigen::try_new(sym, f64::EPSILON, max_iter).ok_or(INFO_NO_CONVERGENCE)?;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let values = order.iter().map(|&i| eig.eigenvalues[i]).collect();
    let vectors = DMatrix::from_fn(n, n, |r, c| eig.eigenvectors[(r, order[c])]);
    Ok((values, vectors))
}

#[derive(Clone, Copy)]
enum Range {
    All,
    Values(f64, f64),
    Indices(usize, usize),
}

/// Eigenvalues (and optionally eigenvectors) of a real symmetric matrix.
///
/// `m` receives the number found; `w[..m]` the eigenvalues ascending; with
/// `jobz = 'V'`, `z[:, ..m]` orthonormal eigenvectors and `isuppz[..2m]`
/// their supports (1-based first/last non-zero row).  Workspace minima are
/// LAPACK's (`lwork >= max(1, 26n)`, `liwork >= max(1, 10n)`), and a query
/// (`lwork == -1` or `liwork == -1`) reports them.
///
/// # Safety
/// Standard LAPACK contract on all array extents.
#[allow(clippy::too_many_arguments)]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dsyevr_(
    jobz: *const c_char,
    range: *const c_char,
    uplo: *const c_char,
    n: *const c_int,
    a: *mut f64,
    lda: *const c_int,
    vl: *const f64,
    vu: *const f64,
    il: *const c_int,
    iu: *const c_int,
    abstol: *const f64,
    m: *mut c_int,
    w: *mut f64,
    z: *mut f64,
    ldz: *const c_int,
    isuppz: *mut c_int,
    work: *mut f64,
    lwork: *const c_int,
    iwork: *mut c_int,
    liwork: *const c_int,
    info: *mut c_int,
) {
    // SAFETY (whole body): pointers are only dereferenced through the `ffi`
    // helpers, with extents derived from validated dimensions.
    unsafe {
        lapack_guard(info, || {
            // `abstol` is ignored: QR always converges to full precision.
            let _ = abstol;
            let wantz = match read_char(jobz) {
                Some(b'V') => true,
                Some(b'N') => false,
                _ => return Err(-1),
            };
            let range_c = read_char(range).filter(|c| b"AVI".contains(c)).ok_or(-2)?;
            let upper = match read_char(uplo) {
                Some(b'U') => true,
                Some(b'L') => false,
                _ => return Err(-3),
            };
            let n_i = read_int(n).filter(|&v| v >= 0).ok_or(-4)?;
            read_int(lda).filter(|&v| v >= n_i.max(1)).ok_or(-6)?;
            let sel = match range_c {
                b'V' => {
                    let lo = read_f64(vl).ok_or(-7)?;
                    let hi = read_f64(vu).ok_or(-8)?;
                    // LAPACK tests only `vu <= vl`; a NaN bound, which would
                    // silently select nothing there, is rejected here too.
                    if n_i > 0 && (hi <= lo || hi.is_nan() || lo.is_nan()) {
                        return Err(-8);
                    }
                    Range::Values(lo, hi)
                }
                b'I' => {
                    let lo = read_int(il)
                        .filter(|&v| v >= 1 && v <= n_i.max(1))
                        .ok_or(-9)?;
                    let hi = read_int(iu)
                        .filter(|&v| v >= n_i.min(lo) && v <= n_i)
                        .ok_or(-10)?;
                    Range::Indices(to_usize(lo), to_usize(hi))
                }
                _ => Range::All,
            };
            read_int(ldz)
                .filter(|&v| v >= 1 && (!wantz || v >= n_i))
                .ok_or(-15)?;
            let lwork_v = read_int(lwork).ok_or(-18)?;
            let liwork_v = read_int(liwork).ok_or(-20)?;
            // The documented minima, which reference LAPACK 3.11 enforces
            // even for n = 1 (checked against it by binary search).
            let lwmin = (26 * i64::from(n_i)).max(1);
            let liwmin = (10 * i64::from(n_i)).max(1);
            let query = lwork_v == -1 || liwork_v == -1;
            if !query && i64::from(lwork_v) < lwmin {
                return Err(-18);
            }
            if !query && i64::from(liwork_v) < liwmin {
                return Err(-20);
            }
            store_work_size(work, lwmin);
            if let Some(iw) = slice_mut(iwork, 1) {
                iw[0] = i32::try_from(liwmin).unwrap_or(i32::MAX);
            }
            if query {
                return Ok(());
            }

            let m_out = slice_mut(m, 1).ok_or(-12)?;
            m_out[0] = 0;
            let nn = to_usize(n_i);
            if nn == 0 {
                return Ok(());
            }
            let lda = to_usize(read_int(lda).unwrap_or(0));
            let ldz = to_usize(read_int(ldz).unwrap_or(0));
            let a = slice(a.cast_const(), span(nn, nn, lda).ok_or(-6)?).ok_or(-5)?;
            let (values, vectors) = sorted_eigen(symmetric_from_triangle(a, nn, lda, upper))?;

            let chosen: Vec<usize> = match sel {
                Range::All => (0..nn).collect(),
                Range::Values(lo, hi) => (0..nn)
                    .filter(|&i| values[i] > lo && values[i] <= hi)
                    .collect(),
                Range::Indices(lo, hi) => (lo - 1..hi).collect(),
            };
            let found = chosen.len();
            let w = slice_mut(w, found).ok_or(-13)?;
            for (dst, &i) in w.iter_mut().zip(&chosen) {
                *dst = values[i];
            }
            if wantz && found > 0 {
                let z = slice_mut(z, span(nn, found, ldz).ok_or(-15)?).ok_or(-14)?;
                let supp = slice_mut(isuppz, 2 * found).ok_or(-16)?;
                for (col, &i) in chosen.iter().enumerate() {
                    let v = vectors.column(i);
                    z[col * ldz..col * ldz + nn].copy_from_slice(v.as_slice());
                    let first = v.iter().position(|&x| x != 0.0).unwrap_or(0);
                    let last = v.iter().rposition(|&x| x != 0.0).unwrap_or(0);
                    supp[2 * col] = i32::try_from(first + 1).unwrap_or(i32::MAX);
                    supp[2 * col + 1] = i32::try_from(last + 1).unwrap_or(i32::MAX);
                }
            }
            m_out[0] = i32::try_from(found).unwrap_or(i32::MAX);
            Ok(())
        });
    }
}

#[cfg(test)]
mod tests {
    use super::super::testkit::{
        max_diff, naive_mul, orthogonality_error, syevr, Mat, Rng, SyevrArgs,
    };
    use nalgebra::DMatrix;

    /// Stores `rows` with the unreferenced triangle poisoned by NaN.
    fn stored(rows: &DMatrix<f64>, upper: bool, pad: usize) -> Mat {
        let n = rows.nrows();
        Mat::from_fn(n, n, pad, |i, j| {
            if (upper && i <= j) || (!upper && i >= j) {
                rows[(i, j)]
            } else {
                f64::NAN
            }
        })
    }

    struct Run {
        info: i32,
        w: Vec<f64>,
        z: Mat,
        isuppz: Vec<i32>,
    }

    fn run(sym: &DMatrix<f64>, p: SyevrArgs, pad: usize) -> Run {
        let n = sym.nrows();
        let mut a = stored(sym, p.uplo == b'U', pad);
        let before = a.data.clone();
        let mut w = vec![f64::NAN; n.max(1)];
        let mut z = Mat::from_fn(n, n, pad, |_, _| f64::NAN);
        let mut isuppz = vec![-1; 2 * n.max(1)];
        let p = SyevrArgs {
            lda: a.ld_i32(),
            ldz: z.ld_i32(),
            ..p
        };
        let out = syevr(p, &mut a.data, &mut w, &mut z.data, &mut isuppz);
        let m = usize::try_from(out.m).unwrap_or(0);
        // A is documented as destroyed; ours is left untouched (NaN-aware compare).
        assert!(a
            .data
            .iter()
            .zip(&before)
            .all(|(x, y)| x == y || (x.is_nan() && y.is_nan())));
        assert!(z.pad_intact());
        z.cols = m;
        Run {
            info: out.info,
            w: w[..m].to_vec(),
            z,
            isuppz: isuppz[..2 * m].to_vec(),
        }
    }

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn hand_worked_2x2_and_3x3() {
        // [[2, 1], [1, 2]]: eigenpairs 1 -> (1, -1)/sqrt 2, 3 -> (1, 1)/sqrt 2.
        let a = DMatrix::from_row_slice(2, 2, &[2., 1., 1., 2.]);
        for uplo in [b'U', b'L'] {
            let r = run(
                &a,
                SyevrArgs {
                    uplo,
                    ..SyevrArgs::all(2, 2, 2)
                },
                1,
            );
            assert_eq!(r.info, 0);
            assert!(close(&r.w, &[1.0, 3.0], 1e-15));
            let h = std::f64::consts::FRAC_1_SQRT_2;
            let (v0, v1) = (
                [r.z.get(0, 0), r.z.get(1, 0)],
                [r.z.get(0, 1), r.z.get(1, 1)],
            );
            assert!(
                (v0[0] * v0[1] + h * h).abs() < 1e-15,
                "v0 = ±(1, -1)/√2: {v0:?}"
            );
            assert!(
                (v1[0] * v1[1] - h * h).abs() < 1e-15,
                "v1 = ±(1, 1)/√2: {v1:?}"
            );
            assert_eq!(r.isuppz, vec![1, 2, 1, 2]);
        }
        // Block diag(2, [[3, 4], [4, 9]]): trace 12, det 11 → 6 ± 5.
        let a = DMatrix::from_row_slice(3, 3, &[2., 0., 0., 0., 3., 4., 0., 4., 9.]);
        let r = run(&a, SyevrArgs::all(3, 3, 3), 0);
        assert_eq!(r.info, 0);
        assert!(close(&r.w, &[1.0, 2.0, 11.0], 1e-14));
        // The eigenvalue-2 vector is ±e1, so its support is row 1 only.
        assert!((r.z.get(0, 1).abs() - 1.0).abs() < 1e-15);
        assert_eq!(&r.isuppz[2..4], &[1, 1]);
    }

    #[test]
    fn repeated_and_negative_eigenvalues() {
        // diag([[1, 1], [1, 1]], 2, -3) has eigenvalues -3, 0, 2, 2.
        let mut a = DMatrix::zeros(4, 4);
        a[(0, 0)] = 1.;
        a[(0, 1)] = 1.;
        a[(1, 0)] = 1.;
        a[(1, 1)] = 1.;
        a[(2, 2)] = 2.;
        a[(3, 3)] = -3.;
        let r = run(
            &a,
            SyevrArgs {
                uplo: b'L',
                ..SyevrArgs::all(4, 4, 4)
            },
            2,
        );
        assert_eq!(r.info, 0);
        assert!(close(&r.w, &[-3.0, 0.0, 2.0, 2.0], 1e-15));
        assert!(orthogonality_error(&r.z.to_dmatrix()) < 1e-15);
    }

    fn random_symmetric(rng: &mut Rng, n: usize) -> DMatrix<f64> {
        let m = Mat::random(rng, n, n, 0).to_dmatrix();
        (&m + m.transpose()) * 0.5
    }

    #[test]
    fn random_matrices_are_diagonalised() {
        let mut rng = Rng::new(21);
        for n in [1, 4, 9, 31, 64] {
            let a = random_symmetric(&mut rng, n);
            for uplo in [b'U', b'L'] {
                let r = run(
                    &a,
                    SyevrArgs {
                        uplo,
                        ..SyevrArgs::all(n as i32, 0, 0)
                    },
                    3,
                );
                assert_eq!(r.info, 0);
                assert!(r.w.windows(2).all(|p| p[0] <= p[1]), "ascending");
                let v = r.z.to_dmatrix();
                assert!(orthogonality_error(&v) < 1e-13, "n={n}");
                let av = naive_mul(&a, &v);
                let vl = DMatrix::from_fn(n, n, |i, j| v[(i, j)] * r.w[j]);
                assert!(max_diff(&av, &vl) < 1e-13, "A V = V Λ, n={n}");
                // The trace is invariant: sum of eigenvalues.
                let tr: f64 = a.diagonal().iter().sum();
                assert!((r.w.iter().sum::<f64>() - tr).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn values_only_match_and_leave_z_alone() {
        let mut rng = Rng::new(22);
        let a = random_symmetric(&mut rng, 12);
        let full = run(&a, SyevrArgs::all(12, 0, 0), 0);
        // Clarabel's jobz = 'N' call: a one-element placeholder for Z, ldz = n.
        let mut st = stored(&a, true, 0);
        let (mut w, mut z, mut supp) = (vec![0.0; 12], vec![42.0], vec![7; 24]);
        let p = SyevrArgs {
            jobz: b'N',
            ..SyevrArgs::all(12, 12, 12)
        };
        let out = syevr(p, &mut st.data, &mut w, &mut z, &mut supp);
        assert_eq!((out.info, out.m), (0, 12));
        assert!(close(&w, &full.w, 1e-13));
        assert_eq!((z, supp), (vec![42.0], vec![7; 24]));
    }

    #[test]
    fn range_by_value_is_half_open_and_by_index_is_inclusive() {
        // Diagonal, so the eigenvalues -1, 2, 3, 5 are exact and the interval
        // ends can sit exactly on them.
        let a = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![3., -1., 2., 5.]));
        let by_value = |vl, vu| {
            let r = run(
                &a,
                SyevrArgs {
                    range: b'V',
                    vl,
                    vu,
                    ..SyevrArgs::all(4, 4, 4)
                },
                1,
            );
            assert_eq!(r.info, 0);
            r
        };
        let r = by_value(2.0, 5.0);
        assert!(
            close(&r.w, &[3.0, 5.0], 0.0),
            "(2, 5]: 2 excluded, 5 included: {:?}",
            r.w
        );
        // Eigenvector of 3 is ±e1, of 5 is ±e4.
        assert_eq!((r.z.get(0, 0).abs(), r.z.get(3, 1).abs()), (1.0, 1.0));
        assert!(close(&by_value(-1.0, 2.0).w, &[2.0], 0.0));
        assert!(by_value(5.0, 9.0).w.is_empty());
        assert!(close(&by_value(-5.0, 100.0).w, &[-1.0, 2.0, 3.0, 5.0], 0.0));

        let r = run(
            &a,
            SyevrArgs {
                range: b'I',
                il: 2,
                iu: 3,
                ..SyevrArgs::all(4, 4, 4)
            },
            1,
        );
        assert_eq!(r.info, 0);
        assert!(close(&r.w, &[2.0, 3.0], 0.0));
        let v = r.z.to_dmatrix();
        let lv = DMatrix::from_fn(4, 2, |i, j| v[(i, j)] * r.w[j]);
        assert!(max_diff(&naive_mul(&a, &v), &lv) < 1e-15);
        let r = run(
            &a,
            SyevrArgs {
                range: b'I',
                il: 4,
                iu: 4,
                ..SyevrArgs::all(4, 4, 4)
            },
            0,
        );
        assert!(close(&r.w, &[5.0], 0.0));
    }

    #[test]
    fn workspace_query_reports_lapack_minimum() {
        for (n, lw, liw) in [(0, 1.0, 1), (1, 26.0, 10), (5, 130.0, 50)] {
            for (lwork, liwork) in [(-1, 1), (1, -1), (-1, -1)] {
                let p = SyevrArgs {
                    lwork,
                    liwork,
                    ..SyevrArgs::all(n, 5, 5)
                };
                let (mut a, mut w, mut z, mut s) =
                    (vec![1.0; 25], vec![0.0; 5], vec![0.0; 25], vec![0; 10]);
                let out = syevr(p, &mut a, &mut w, &mut z, &mut s);
                assert_eq!((out.info, out.lwork_opt, out.liwork_opt), (0, lw, liw));
                assert_eq!(out.m, -7, "a query computes nothing");
            }
        }
    }

    #[test]
    fn argument_and_data_errors() {
        let base = SyevrArgs::all(3, 3, 3);
        let sym = DMatrix::from_row_slice(3, 3, &[1., 0., 0., 0., 2., 0., 0., 0., 3.]);
        let info = |p: SyevrArgs| {
            let mut a = stored(&sym, p.uplo == b'U', 0);
            let (mut w, mut z, mut s) = (vec![0.0; 3], vec![0.0; 9], vec![0; 6]);
            syevr(p, &mut a.data, &mut w, &mut z, &mut s).info
        };
        assert_eq!(info(SyevrArgs { jobz: b'X', ..base }), -1);
        assert_eq!(
            info(SyevrArgs {
                range: b'X',
                ..base
            }),
            -2
        );
        assert_eq!(info(SyevrArgs { uplo: b'X', ..base }), -3);
        assert_eq!(info(SyevrArgs { n: -1, ..base }), -4);
        assert_eq!(info(SyevrArgs { lda: 2, ..base }), -6);
        assert_eq!(
            info(SyevrArgs {
                range: b'V',
                vl: 1.0,
                vu: 1.0,
                ..base
            }),
            -8
        );
        assert_eq!(
            info(SyevrArgs {
                range: b'I',
                il: 0,
                iu: 2,
                ..base
            }),
            -9
        );
        assert_eq!(
            info(SyevrArgs {
                range: b'I',
                il: 2,
                iu: 4,
                ..base
            }),
            -10
        );
        assert_eq!(
            info(SyevrArgs {
                range: b'I',
                il: 2,
                iu: 1,
                ..base
            }),
            -10
        );
        assert_eq!(info(SyevrArgs { ldz: 2, ..base }), -15);
        assert_eq!(
            info(SyevrArgs {
                jobz: b'N',
                ldz: 1,
                ..base
            }),
            0
        );
        assert_eq!(info(SyevrArgs { lwork: 77, ..base }), -18);
        assert_eq!(info(SyevrArgs { liwork: 29, ..base }), -20);

        // A NaN in the referenced triangle is reported; every other test
        // already keeps NaN in the unreferenced one.
        let mut bad = sym.clone();
        bad[(1, 2)] = f64::NAN;
        assert_eq!(run(&bad, base, 0).info, super::INFO_NOT_FINITE);
        let r = run(&bad, SyevrArgs { uplo: b'L', ..base }, 0);
        assert_eq!(r.info, 0);
        assert!(close(&r.w, &[1.0, 2.0, 3.0], 1e-15));
    }
}
