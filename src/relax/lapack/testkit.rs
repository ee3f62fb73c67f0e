//! Test-only helpers shared by the routine files: a deterministic generator,
//! padded column-major matrices, an independent reference product, and thin
//! wrappers that call the entry points the way Fortran callers do (every
//! argument by pointer) so each test reads like the call it exercises.
//!
//! The wrappers are safe functions over slices for brevity; tests must pass
//! slices at least as long as the extents their integer arguments imply.

use std::ffi::c_char;

use nalgebra::DMatrix;

/// SplitMix64: deterministic and dependency-free, ample for test matrices.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[-1, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// Column-major matrix whose leading dimension exceeds its row count by
/// `pad`; padding holds NaN, so a routine that reads it poisons its result
/// and one that writes it is caught by [`Mat::pad_intact`].
#[derive(Clone, Debug)]
pub struct Mat {
    pub rows: usize,
    pub cols: usize,
    pub ld: usize,
    pub data: Vec<f64>,
}

impl Mat {
    pub fn from_fn(rows: usize, cols: usize, pad: usize, f: impl Fn(usize, usize) -> f64) -> Self {
        let ld = rows + pad;
        let mut data = vec![f64::NAN; ld * cols.max(1)];
        for j in 0..cols {
            for i in 0..rows {
                data[j * ld + i] = f(i, j);
            }
        }
        Mat {
            rows,
            cols,
            ld,
            data,
        }
    }

    pub fn random(rng: &mut Rng, rows: usize, cols: usize, pad: usize) -> Self {
        let vals: Vec<f64> = (0..rows * cols).map(|_| rng.uniform()).collect();
        Mat::from_fn(rows, cols, pad, |i, j| vals[j * rows + i])
    }

    /// Row-major literal, for hand-worked examples.
    pub fn from_rows(rows: &[&[f64]], pad: usize) -> Self {
        let cols = rows.first().map_or(0, |r| r.len());
        Mat::from_fn(rows.len(), cols, pad, |i, j| rows[i][j])
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[j * self.ld + i]
    }

    pub fn ld_i32(&self) -> i32 {
        i32::try_from(self.ld).expect("test matrix too large")
    }

    pub fn to_dmatrix(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.rows, self.cols, |i, j| self.get(i, j))
    }

    pub fn pad_intact(&self) -> bool {
        (0..self.cols).all(|j| (self.rows..self.ld).all(|i| self.get(i, j).is_nan()))
    }
}

/// Reference product by the textbook triple loop, independent of the
/// kernels under test.
pub fn naive_mul(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    assert_eq!(a.ncols(), b.nrows());
    DMatrix::from_fn(a.nrows(), b.ncols(), |i, j| {
        (0..a.ncols()).map(|l| a[(i, l)] * b[(l, j)]).sum()
    })
}

/// Largest absolute entry of `a - b`; a NaN anywhere counts as infinitely
/// far (`f64::max` alone would silently skip it).
pub fn max_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(
            0.0,
            |m, d| if d.is_nan() { f64::INFINITY } else { m.max(d) },
        )
}

/// `max |Q^T Q - I|` for the columns of `q`.
pub fn orthogonality_error(q: &DMatrix<f64>) -> f64 {
    let gram = naive_mul(&q.transpose(), q);
    max_diff(&gram, &DMatrix::identity(q.ncols(), q.ncols()))
}

pub fn ch(c: u8) -> c_char {
    c as c_char
}

// ---- BLAS bodies (status-returning) -------------------------------------

#[allow(clippy::too_many_arguments)]
pub fn gemm(
    ta: u8,
    tb: u8,
    m: i32,
    n: i32,
    k: i32,
    alpha: f64,
    a: &[f64],
    lda: i32,
    b: &[f64],
    ldb: i32,
    beta: f64,
    c: &mut [f64],
    ldc: i32,
) -> Result<(), i32> {
    // SAFETY: test contract (see module docs).
    unsafe {
        super::blas3::gemm(
            &ch(ta),
            &ch(tb),
            &m,
            &n,
            &k,
            &alpha,
            a.as_ptr(),
            &lda,
            b.as_ptr(),
            &ldb,
            &beta,
            c.as_mut_ptr(),
            &ldc,
        )
    }
}

#[allow(clippy::too_many_arguments)]
pub fn syrk(
    uplo: u8,
    trans: u8,
    n: i32,
    k: i32,
    alpha: f64,
    a: &[f64],
    lda: i32,
    beta: f64,
    c: &mut [f64],
    ldc: i32,
) -> Result<(), i32> {
    // SAFETY: test contract (see module docs).
    unsafe {
        super::blas3::syrk(
            &ch(uplo),
            &ch(trans),
            &n,
            &k,
            &alpha,
            a.as_ptr(),
            &lda,
            &beta,
            c.as_mut_ptr(),
            &ldc,
        )
    }
}

#[allow(clippy::too_many_arguments)]
pub fn syr2k(
    uplo: u8,
    trans: u8,
    n: i32,
    k: i32,
    alpha: f64,
    a: &[f64],
    lda: i32,
    b: &[f64],
    ldb: i32,
    beta: f64,
    c: &mut [f64],
    ldc: i32,
) -> Result<(), i32> {
    // SAFETY: test contract (see module docs).
    unsafe {
        super::blas3::syr2k(
            &ch(uplo),
            &ch(trans),
            &n,
            &k,
            &alpha,
            a.as_ptr(),
            &lda,
            b.as_ptr(),
            &ldb,
            &beta,
            c.as_mut_ptr(),
            &ldc,
        )
    }
}

// ---- LAPACK entry points (return `info`) --------------------------------

pub fn potrf(uplo: u8, n: i32, a: &mut [f64], lda: i32) -> i32 {
    let mut info = 12345;
    // SAFETY: test contract (see module docs).
    unsafe { super::chol::dpotrf_(&ch(uplo), &n, a.as_mut_ptr(), &lda, &mut info) };
    info
}

#[allow(clippy::too_many_arguments)]
pub fn potrs(uplo: u8, n: i32, nrhs: i32, a: &[f64], lda: i32, b: &mut [f64], ldb: i32) -> i32 {
    let mut info = 12345;
    // SAFETY: test contract (see module docs).
    unsafe {
        super::chol::dpotrs_(
            &ch(uplo),
            &n,
            &nrhs,
            a.as_ptr(),
            &lda,
            b.as_mut_ptr(),
            &ldb,
            &mut info,
        )
    };
    info
}

/// Everything `dsyevr` writes, plus its `info`.
#[derive(Debug)]
pub struct SyevrOut {
    pub info: i32,
    pub m: i32,
    pub lwork_opt: f64,
    pub liwork_opt: i32,
}

/// Scalar options of a `dsyevr` call, so tests can vary one at a time.
#[derive(Clone, Copy)]
pub struct SyevrArgs {
    pub jobz: u8,
    pub range: u8,
    pub uplo: u8,
    pub n: i32,
    pub lda: i32,
    pub vl: f64,
    pub vu: f64,
    pub il: i32,
    pub iu: i32,
    pub ldz: i32,
    pub lwork: i32,
    pub liwork: i32,
}

impl SyevrArgs {
    /// All eigenpairs with exactly the minimum workspace.
    pub fn all(n: i32, lda: i32, ldz: i32) -> Self {
        SyevrArgs {
            jobz: b'V',
            range: b'A',
            uplo: b'U',
            n,
            lda,
            vl: 0.0,
            vu: 0.0,
            il: 0,
            iu: 0,
            ldz,
            lwork: (26 * n).max(1),
            liwork: (10 * n).max(1),
        }
    }
}

pub fn syevr(
    p: SyevrArgs,
    a: &mut [f64],
    w: &mut [f64],
    z: &mut [f64],
    isuppz: &mut [i32],
) -> SyevrOut {
    let mut work = vec![0.0; usize::try_from(p.lwork.max(1)).unwrap_or(1)];
    let mut iwork = vec![0; usize::try_from(p.liwork.max(1)).unwrap_or(1)];
    let (mut m, mut info) = (-7, 12345);
    let abstol = -1.0;
    // SAFETY: test contract (see module docs).
    unsafe {
        super::eig::dsyevr_(
            &ch(p.jobz),
            &ch(p.range),
            &ch(p.uplo),
            &p.n,
            a.as_mut_ptr(),
            &p.lda,
            &p.vl,
            &p.vu,
            &p.il,
            &p.iu,
            &abstol,
            &mut m,
            w.as_mut_ptr(),
            z.as_mut_ptr(),
            &p.ldz,
            isuppz.as_mut_ptr(),
            work.as_mut_ptr(),
            &p.lwork,
            iwork.as_mut_ptr(),
            &p.liwork,
            &mut info,
        )
    };
    SyevrOut {
        info,
        m,
        lwork_opt: work[0],
        liwork_opt: iwork[0],
    }
}

/// Integer arguments of an SVD call besides the job characters.
#[derive(Clone, Copy)]
pub struct SvdDims {
    pub m: i32,
    pub n: i32,
    pub lda: i32,
    pub ldu: i32,
    pub ldvt: i32,
    pub lwork: i32,
}

/// Returns `(info, work[0])`.
pub fn gesdd(
    jobz: u8,
    d: SvdDims,
    a: &mut [f64],
    s: &mut [f64],
    u: &mut [f64],
    vt: &mut [f64],
) -> (i32, f64) {
    let mut work = vec![0.0; usize::try_from(d.lwork.max(1)).unwrap_or(1)];
    let mut iwork = vec![0; 8 * usize::try_from(d.m.min(d.n).max(1)).unwrap_or(1)];
    let mut info = 12345;
    // SAFETY: test contract (see module docs).
    unsafe {
        super::svd::dgesdd_(
            &ch(jobz),
            &d.m,
            &d.n,
            a.as_mut_ptr(),
            &d.lda,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &d.ldu,
            vt.as_mut_ptr(),
            &d.ldvt,
            work.as_mut_ptr(),
            &d.lwork,
            iwork.as_mut_ptr(),
            &mut info,
        )
    };
    (info, work[0])
}

/// Returns `(info, work[0])`.
#[allow(clippy::too_many_arguments)]
pub fn gesvd(
    jobu: u8,
    jobvt: u8,
    d: SvdDims,
    a: &mut [f64],
    s: &mut [f64],
    u: &mut [f64],
    vt: &mut [f64],
) -> (i32, f64) {
    let mut work = vec![0.0; usize::try_from(d.lwork.max(1)).unwrap_or(1)];
    let mut info = 12345;
    // SAFETY: test contract (see module docs).
    unsafe {
        super::svd::dgesvd_(
            &ch(jobu),
            &ch(jobvt),
            &d.m,
            &d.n,
            a.as_mut_ptr(),
            &d.lda,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &d.ldu,
            vt.as_mut_ptr(),
            &d.ldvt,
            work.as_mut_ptr(),
            &d.lwork,
            &mut info,
        )
    };
    (info, work[0])
}
