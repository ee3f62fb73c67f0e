//! Kalman filter: covariance and mean recursions (Eqs. processUpdate,
//! measUpdate, kalmanGain, evolve), plus the steady state via [`crate::model::lqr::dare`].
//!
//! Covariances are plain column-major `n × n` slices so that tree searches can
//! keep thousands of them in flat arrays and step them without allocating: the
//! [`CovWorkspace`] owns every temporary. The measurement update is the Joseph
//! form `P⁺ = (I − k hᵀ) P (I − k hᵀ)ᵀ + k kᵀ`, applied row by row to the
//! whitened sensor rows (unit noise, see [`crate::model::Sensor`]); it keeps `P`
//! positive semidefinite for any rounding of `k`, and the result is symmetrised
//! so `P` stays exactly symmetric over long horizons.
//!
//! For `n ≤ 5` the kernels run with `n` a compile-time constant (chosen at run
//! time from the workspace's `n`), so the loops unroll and lose their bounds
//! checks. They perform the same operations in the same order as the
//! run-time dimension ones — including nalgebra's own order for `A P`, which
//! for `n ≤ 5` is a column-by-column `axpy` — so every covariance, and every
//! schedule, is bit for bit the same (tested against
//! [`CovWorkspace::with_generic_kernels`]).

use nalgebra::{DMatrix, DMatrixView};

/// Preallocated temporaries for covariance steps of one state dimension.
#[derive(Clone, Debug)]
pub struct CovWorkspace {
    n: usize,
    ap: DMatrix<f64>,
    ph: Vec<f64>,
    g: Vec<f64>,
    /// The gain of the last [`CovWorkspace::update_row_pair`], kept here so
    /// the true-error update needs no buffer of its own per call.
    gain: Vec<f64>,
    /// Use the compile-time dimension kernels when `n` has one.
    fixed: bool,
    /// Use the `O(n²)` prediction when `A` is diagonal.
    structured: bool,
}

/// Largest `n` with compile-time dimension kernels. Up to 5 nalgebra's
/// `gemm` multiplies column by column, which the fixed-size `A P` mirrors.
pub(crate) const FIXED_MAX: usize = 5;

/// Calls `$f::<N>($args)` with `N = $n` when `$n ≤ FIXED_MAX`, else `$f::<0>`.
macro_rules! by_dim {
    ($n:expr, $f:ident ( $($arg:expr),* )) => {
        match $n {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*),
            5 => $f::<5>($($arg),*),
            _ => $f::<0>($($arg),*),
        }
    };
}

impl CovWorkspace {
    /// A workspace for `n × n` covariances.
    pub fn new(n: usize) -> Self {
        CovWorkspace {
            n,
            ap: DMatrix::zeros(n, n),
            ph: vec![0.0; n],
            g: vec![0.0; n],
            gain: vec![0.0; n],
            fixed: true,
            structured: true,
        }
    }

    /// A workspace whose prediction always multiplies `A P Aᵀ` out, even
    /// for a diagonal `A`: the reference the diagonal path is tested against.
    pub fn with_dense_predict(n: usize) -> Self {
        CovWorkspace {
            structured: false,
            ..CovWorkspace::new(n)
        }
    }

    /// A workspace that always uses the run-time dimension kernels: the
    /// reference the fixed-size ones are tested against.
    pub fn with_generic_kernels(n: usize) -> Self {
        CovWorkspace {
            fixed: false,
            ..CovWorkspace::new(n)
        }
    }

    /// The `n` the kernels are compiled for (0: read at run time).
    fn dim(&self) -> usize {
        if self.fixed && self.n <= FIXED_MAX {
            self.n
        } else {
            0
        }
    }

    /// State dimension this workspace serves.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Time update `P⁻ = A P Aᵀ + Q` (Eq. evolve), written into `out`.
    ///
    /// A diagonal `A` (the load-walk feeders' `ρI`) takes an `O(n²)` path,
    /// `out_rc = q_rc + (a_r p_rc) a_c`: every other term of the dense
    /// product is an exact zero, so this is the dense kernels' result bit
    /// for bit (tested), without their `n³` work.
    pub fn predict(&mut self, a: &DMatrix<f64>, q: &DMatrix<f64>, p: &[f64], out: &mut [f64]) {
        let n = self.n;
        if self.structured && n > FIXED_MAX && crate::util::linalg::is_diagonal(a) {
            return predict_diagonal(n, a.as_slice(), q.as_slice(), p, out);
        }
        if self.dim() != 0 {
            let (a, q) = (a.as_slice(), q.as_slice());
            return by_dim!(self.dim(), predict_fixed(a, q, p, out));
        }
        let pv = DMatrixView::from_slice(p, n, n);
        self.ap.gemm(1.0, a, &pv, 0.0);
        aat_plus_q::<0>(n, self.ap.as_slice(), a.as_slice(), q.as_slice(), out);
    }

    /// Measurement update with one whitened row `h` (unit noise variance),
    /// in Joseph form, in place. Returns the gain `k = P h / (hᵀ P h + 1)` in
    /// `gain` when given (the filter's mean update needs it).
    pub fn update_row(&mut self, h: &[f64], p: &mut [f64], gain: Option<&mut [f64]>) {
        let dim = self.dim();
        let (n, ph, g) = (self.n, &mut self.ph[..], &mut self.g[..]);
        by_dim!(dim, update_row_impl(n, ph, g, h, p, gain))
    }

    /// Joseph update with a *given* gain `k` (not necessarily optimal for `p`):
    /// `P ← (I − k hᵀ) P (I − k hᵀ)ᵀ + k kᵀ`. This propagates the true error
    /// moment when the filter's gain comes from another covariance.
    pub fn update_row_with_gain(&mut self, h: &[f64], k: &[f64], p: &mut [f64]) {
        let dim = self.dim();
        let (n, ph, g) = (self.n, &mut self.ph[..], &mut self.g[..]);
        by_dim!(dim, update_row_with_gain_impl(n, ph, g, h, k, p))
    }

    /// One whitened row applied to the filter's covariance `p` (optimal gain,
    /// [`CovWorkspace::update_row`]) and, with that same gain, to the true
    /// error moment `pt` ([`CovWorkspace::update_row_with_gain`]); the gain
    /// lives in the workspace, so this allocates nothing.
    pub fn update_row_pair(&mut self, h: &[f64], p: &mut [f64], pt: &mut [f64]) {
        // Taking the buffer out (an empty Vec does not allocate) lets the two
        // updates borrow the rest of the workspace mutably.
        let mut gain = std::mem::take(&mut self.gain);
        self.update_row(h, p, Some(&mut gain));
        self.update_row_with_gain(h, &gain, pt);
        self.gain = gain;
    }

    /// The expected update of a row that arrives with probability `q`:
    /// `P ← (1 − q) P + q (P − P h hᵀ P / (hᵀ P h + 1)) = P − q P h hᵀ P / s`.
    /// A convex combination of `P` and its update, so it stays positive
    /// semidefinite and monotone in `P`, and the bounds of the tree searches
    /// hold for it unchanged. Callers use [`CovWorkspace::update_row`] for
    /// `q = 1` so a perfect channel keeps the Joseph form bit for bit.
    pub fn update_row_expected(&mut self, h: &[f64], q: f64, p: &mut [f64]) {
        let n = self.n;
        let p = &mut p[..n * n];
        mat_vec(n, p, h, &mut self.ph);
        let s: f64 = h.iter().zip(&self.ph).map(|(a, b)| a * b).sum::<f64>() + 1.0;
        let scale = q / s;
        for (col, &phc) in p.chunks_exact_mut(n).zip(self.ph.iter()) {
            let phc = phc * scale;
            for (x, &phr) in col.iter_mut().zip(self.ph.iter()) {
                *x -= phr * phc;
            }
        }
        symmetrise(p, n);
    }

    /// Updates `p` in place with every whitened row of `h_white` (`m × n`).
    pub fn update_rows(&mut self, h_white: &DMatrix<f64>, p: &mut [f64]) {
        let mut row = vec![0.0; self.n];
        for r in 0..h_white.nrows() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = h_white[(r, j)];
            }
            self.update_row(&row, p, None);
        }
    }
}

/// `out = (A P) Aᵀ + Q` from `ap = A P`, only the upper triangle, mirrored:
/// the result is symmetric by construction and this halves the work.
///
/// Each entry is `q_rc + Σ_k (AP)_rk A_ck` summed in increasing `k`. For a
/// run-time `n` the sum runs for a whole column at once, `k` outermost, as
/// `axpy`s over the contiguous columns of `A P`: the same additions in the
/// same order, so the same bits, but independent across `r` — a dot
/// product per entry is one chain of dependent additions, which made this
/// kernel more than half of a dense-`A` polish at n = 32.
#[inline(always)]
fn aat_plus_q<const N: usize>(n: usize, ap: &[f64], av: &[f64], qv: &[f64], out: &mut [f64]) {
    let n = if N == 0 { n } else { N };
    let (ap, av, qv, out) = (&ap[..n * n], &av[..n * n], &qv[..n * n], &mut out[..n * n]);
    if N == 0 {
        for c in 0..n {
            let col = &mut out[c * n..c * n + c + 1];
            col.copy_from_slice(&qv[c * n..c * n + c + 1]);
            // Columns by `chunks_exact` rather than `k * n + r`: gridpoll is
            // built with overflow checks, and a checked index product in
            // this innermost loop made the kernel 1.8× slower at n = 32.
            for (apk, avk) in ap.chunks_exact(n).zip(av.chunks_exact(n)) {
                let a_ck = avk[c];
                for (v, &x) in col.iter_mut().zip(&apk[..=c]) {
                    *v += x * a_ck;
                }
            }
            // The lower triangle of the columns before `c` is written only
            // here, so mirroring column `c` now overwrites nothing computed.
            let (done, rest) = out.split_at_mut(c * n);
            mirror(n, done, &rest[..=c]);
        }
        return;
    }
    for c in 0..n {
        for r in 0..=c {
            let mut v = qv[c * n + r];
            // Fully unrolled for a compile-time n: constant indices.
            for k in 0..N {
                v += ap[k * N + r] * av[k * N + c];
            }
            out[c * n + r] = v;
            out[r * n + c] = v;
        }
    }
}

/// [`CovWorkspace::predict`] for a diagonal `A`: the upper triangle of
/// `q + (a_r p_rc) a_c`, mirrored, as [`aat_plus_q`] leaves it. Columns and
/// the diagonal of `A` are walked by iterators (no checked index products,
/// see [`aat_plus_q`]).
fn predict_diagonal(n: usize, a: &[f64], q: &[f64], p: &[f64], out: &mut [f64]) {
    let (a, q, p, out) = (&a[..n * n], &q[..n * n], &p[..n * n], &mut out[..n * n]);
    let cols = q.chunks_exact(n).zip(p.chunks_exact(n));
    for (c, ((qc, pc), ac)) in cols.zip(a.iter().step_by(n + 1)).enumerate() {
        let (done, rest) = out.split_at_mut(c * n);
        let oc = &mut rest[..=c];
        let diagonal = a.iter().step_by(n + 1);
        for (((o, &qv), &pv), &ar) in oc.iter_mut().zip(qc).zip(pc).zip(diagonal) {
            *o = qv + (ar * pv) * ac;
        }
        mirror(n, done, oc);
    }
}

/// Writes `col` (rows `0..=c` of column `c`) into row `c` of the columns
/// `0..c` held in `done`: the lower triangle of a symmetric result.
#[inline(always)]
fn mirror(n: usize, done: &mut [f64], col: &[f64]) {
    let c = col.len() - 1;
    for (dst, &v) in done.chunks_exact_mut(n).zip(col) {
        dst[c] = v;
    }
}

/// `out[i] = Σ_j p[j·n + i] h[j]` (`P h` for column-major `P`), summed over
/// `j` in increasing order, as `axpy`s over the columns of `P` (independent
/// across `i`, see [`aat_plus_q`]). The first term is assigned, not added
/// to zero: `f64`'s `Sum` starts from `−0.0`, and `−0.0 + t = t` for every
/// `t`, so this is `(0..n).map(…).sum()` bit for bit, signed zeros included.
#[inline(always)]
fn mat_vec(n: usize, p: &[f64], h: &[f64], out: &mut [f64]) {
    let out = &mut out[..n];
    let mut cols = p.chunks_exact(n).zip(h);
    if let Some((col, &h0)) = cols.next() {
        for (o, &x) in out.iter_mut().zip(col) {
            *o = x * h0;
        }
    } else {
        out.fill(-0.0);
    }
    for (col, &hj) in cols {
        for (o, &x) in out.iter_mut().zip(col) {
            *o += x * hj;
        }
    }
}

/// [`CovWorkspace::predict`] for `n = N ≤ FIXED_MAX` (`N = 0` is never
/// called). `A P` is summed as nalgebra's small-matrix `gemm` does: per
/// column `j`, `y = A[:,0] P[0,j]`, then `y = A[:,k] P[k,j] + y`.
#[inline(always)]
fn predict_fixed<const N: usize>(a: &[f64], q: &[f64], p: &[f64], out: &mut [f64]) {
    if N == 0 {
        unreachable!("the run-time dimension predict uses nalgebra's gemm");
    }
    let (a, p) = (&a[..N * N], &p[..N * N]);
    let mut ap = [[0.0f64; N]; N];
    for (j, col) in ap.iter_mut().enumerate() {
        for (r, y) in col.iter_mut().enumerate() {
            *y = a[r] * p[j * N];
        }
        for k in 1..N {
            let pk = p[j * N + k];
            for (r, y) in col.iter_mut().enumerate() {
                *y += a[k * N + r] * pk;
            }
        }
    }
    aat_plus_q::<N>(N, ap.as_flattened(), a, q, out);
}

/// [`CovWorkspace::update_row`] with `n = N` when `N > 0`.
#[inline(always)]
fn update_row_impl<const N: usize>(
    n: usize,
    ph: &mut [f64],
    g: &mut [f64],
    h: &[f64],
    p: &mut [f64],
    gain: Option<&mut [f64]>,
) {
    if N == 0 {
        return update_row_dyn(n, ph, g, h, p, gain);
    }
    let n = N;
    let (ph, g, h, p) = (&mut ph[..n], &mut g[..n], &h[..n], &mut p[..n * n]);
    // ph = P h (P symmetric, so also hᵀ P as a row).
    for i in 0..n {
        ph[i] = (0..n).map(|j| p[j * n + i] * h[j]).sum();
    }
    let s: f64 = h.iter().zip(ph.iter()).map(|(a, b)| a * b).sum::<f64>() + 1.0;
    let inv_s = 1.0 / s;
    // T = (I − k hᵀ) P = P − k (P h)ᵀ, with k = ph / s.
    for c in 0..n {
        let phc = ph[c];
        for r in 0..n {
            p[c * n + r] -= ph[r] * inv_s * phc;
        }
    }
    // g = T h, then P⁺ = T − g kᵀ + k kᵀ  (= T (I − k hᵀ)ᵀ + k r kᵀ, r = 1).
    for i in 0..n {
        g[i] = (0..n).map(|j| p[j * n + i] * h[j]).sum();
    }
    for c in 0..n {
        let kc = ph[c] * inv_s;
        for r in 0..n {
            let kr = ph[r] * inv_s;
            p[c * n + r] += -g[r] * kc + kr * kc;
        }
    }
    symmetrise(p, n);
    if let Some(k) = gain {
        for (ki, phi) in k.iter_mut().zip(ph.iter()) {
            *ki = phi * inv_s;
        }
    }
}

/// [`CovWorkspace::update_row`] for a run-time `n`: the same operations in the
/// same order as [`update_row_impl`], with the columns walked by
/// `chunks_exact` (no checked index products in the inner loops, see
/// [`aat_plus_q`]).
///
/// Two things save passes over `P` (at n = 68 a covariance is larger than
/// the first-level cache, and each pass is paid in full) without changing a
/// bit of what is computed:
///
/// * the last rank-one term and the symmetrisation are one pass
///   ([`rank_one_symmetrised`]), each entry finished where it is averaged;
/// * a row with one nonzero entry `h_j` (a feeder's meter of one bus) needs
///   only column `j` of `P` and of `T` for `P h` and `T h`: the other terms of
///   those sums are zeros (of a finite `P`), and adding a zero leaves a
///   nonzero sum as it is. The `T` pass then folds into the last one as
///   well. (A sum of zeros could only differ in its sign, which no later
///   product, sum or cost sees.)
#[inline(always)]
fn update_row_dyn(
    n: usize,
    ph: &mut [f64],
    g: &mut [f64],
    h: &[f64],
    p: &mut [f64],
    gain: Option<&mut [f64]>,
) {
    let (ph, g, h, p) = (&mut ph[..n], &mut g[..n], &h[..n], &mut p[..n * n]);
    let single = if n > FIXED_MAX {
        single_nonzero(h)
    } else {
        None
    };
    // ph = P h (P symmetric, so also hᵀ P as a row).
    match single {
        Some(j) => scaled_column(n, p, j, h[j], ph),
        None => mat_vec(n, p, h, ph),
    }
    let s: f64 = h.iter().zip(ph.iter()).map(|(a, b)| a * b).sum::<f64>() + 1.0;
    let inv_s = 1.0 / s;
    // T = (I − k hᵀ) P = P − k (P h)ᵀ, with k = ph / s; g = T h; then
    // P⁺ = T − g kᵀ + k kᵀ  (= T (I − k hᵀ)ᵀ + k r kᵀ, r = 1).
    match single {
        Some(j) => {
            let (pj, phj) = (&p[j * n..(j + 1) * n], ph[j]);
            for ((gr, &x), &phr) in g.iter_mut().zip(pj).zip(ph.iter()) {
                *gr = (x - phr * inv_s * phj) * h[j];
            }
            rank_one_symmetrised(n, p, ph, g, inv_s, true);
        }
        None => {
            for (col, &phc) in p.chunks_exact_mut(n).zip(ph.iter()) {
                for (x, &phr) in col.iter_mut().zip(ph.iter()) {
                    *x -= phr * inv_s * phc;
                }
            }
            mat_vec(n, p, h, g);
            rank_one_symmetrised(n, p, ph, g, inv_s, false);
        }
    }
    if let Some(k) = gain {
        for (ki, phi) in k.iter_mut().zip(ph.iter()) {
            *ki = phi * inv_s;
        }
    }
}

/// The index of the only entry of `h` that is not `±0.0`, if there is
/// exactly one.
#[inline(always)]
fn single_nonzero(h: &[f64]) -> Option<usize> {
    let mut found = None;
    for (j, v) in h.iter().enumerate() {
        if v.to_bits() << 1 != 0 {
            if found.is_some() {
                return None;
            }
            found = Some(j);
        }
    }
    found
}

/// `out = P[:, j] · hj`: [`mat_vec`] for a row whose only nonzero is `hj`.
#[inline(always)]
fn scaled_column(n: usize, p: &[f64], j: usize, hj: f64, out: &mut [f64]) {
    for (o, &x) in out[..n].iter_mut().zip(&p[j * n..(j + 1) * n]) {
        *o = x * hj;
    }
}

/// `P ← sym(T − g kᵀ + k kᵀ)`, `k = ph · inv_s`, `sym(X) = (X + Xᵀ)/2`, in one
/// pass: each pair `(r, c)`, `(c, r)` is finished and averaged together, with
/// the same operations as the loop `X_rc += −g_r k_c + k_r k_c` followed by
/// [`symmetrise`]. `T` is `P` as it is, or, when `pending`, `P − k phᵀ`
/// formed here entry by entry as the `T` pass of [`update_row_dyn`] forms it.
#[inline(always)]
fn rank_one_symmetrised(n: usize, p: &mut [f64], ph: &[f64], g: &[f64], inv_s: f64, pending: bool) {
    // Entry (r, c) from its `x`, `ph_r`, `ph_c` and `g_r`.
    let entry = |x: f64, phr: f64, phc: f64, gr: f64| {
        let t = if pending { x - phr * inv_s * phc } else { x };
        let (kc, kr) = (phc * inv_s, phr * inv_s);
        t + (-gr * kc + kr * kc)
    };
    for (c, (&phc, &gc)) in ph.iter().zip(g).enumerate() {
        let (head, later) = p[..n * n].split_at_mut((c + 1) * n);
        let (upper, below) = head[c * n..].split_at_mut(c + 1);
        upper[c] = entry(upper[c], phc, phc, gc);
        let rows = ph[c + 1..].iter().zip(&g[c + 1..]);
        for ((x, other), (&phr, &gr)) in below.iter_mut().zip(later.chunks_exact_mut(n)).zip(rows) {
            let v = 0.5 * (entry(*x, phr, phc, gr) + entry(other[c], phc, phr, gc));
            *x = v;
            other[c] = v;
        }
    }
}

/// [`CovWorkspace::update_row_with_gain`] with `n = N` when `N > 0`.
#[inline(always)]
fn update_row_with_gain_impl<const N: usize>(
    n: usize,
    ph: &mut [f64],
    g: &mut [f64],
    h: &[f64],
    k: &[f64],
    p: &mut [f64],
) {
    if N == 0 {
        return update_row_with_gain_dyn(n, ph, g, h, k, p);
    }
    let n = N;
    let (ph, g, h, k, p) = (&mut ph[..n], &mut g[..n], &h[..n], &k[..n], &mut p[..n * n]);
    for i in 0..n {
        ph[i] = (0..n).map(|j| p[j * n + i] * h[j]).sum();
    }
    // T = P − k (P h)ᵀ, then g = T h, P⁺ = T − g kᵀ + k kᵀ.
    for c in 0..n {
        for r in 0..n {
            p[c * n + r] -= k[r] * ph[c];
        }
    }
    for i in 0..n {
        g[i] = (0..n).map(|j| p[j * n + i] * h[j]).sum();
    }
    for c in 0..n {
        for r in 0..n {
            p[c * n + r] += -g[r] * k[c] + k[r] * k[c];
        }
    }
    symmetrise(p, n);
}

/// [`CovWorkspace::update_row_with_gain`] for a run-time `n` (as [`update_row_dyn`]).
#[inline(always)]
fn update_row_with_gain_dyn(
    n: usize,
    ph: &mut [f64],
    g: &mut [f64],
    h: &[f64],
    k: &[f64],
    p: &mut [f64],
) {
    let (ph, g, h, k, p) = (&mut ph[..n], &mut g[..n], &h[..n], &k[..n], &mut p[..n * n]);
    mat_vec(n, p, h, ph);
    // T = P − k (P h)ᵀ, then g = T h, P⁺ = T − g kᵀ + k kᵀ.
    for (col, &phc) in p.chunks_exact_mut(n).zip(ph.iter()) {
        for (x, &kr) in col.iter_mut().zip(k.iter()) {
            *x -= kr * phc;
        }
    }
    mat_vec(n, p, h, g);
    for (col, &kc) in p.chunks_exact_mut(n).zip(k.iter()) {
        for ((x, &gr), &kr) in col.iter_mut().zip(g.iter()).zip(k.iter()) {
            *x += -gr * kc + kr * kc;
        }
    }
    symmetrise(p, n);
}

/// Replaces `P` by `(P + Pᵀ)/2` so rounding never breaks symmetry. Each
/// pair `(r, c)`, `r > c`, is averaged once, column `c` against row `c` of
/// the columns after it, walked by iterators (see [`aat_plus_q`]).
#[inline]
pub fn symmetrise(p: &mut [f64], n: usize) {
    for c in 0..n {
        let (head, later) = p[..n * n].split_at_mut((c + 1) * n);
        let below = &mut head[c * n + c + 1..];
        for (x, col) in below.iter_mut().zip(later.chunks_exact_mut(n)) {
            let v = 0.5 * (*x + col[c]);
            *x = v;
            col[c] = v;
        }
    }
}

/// Sensor rows in a flat, cache-friendly form: for each sensor, its whitened
/// rows `L⁻¹ H_i` one after another (row-major, `n` entries each).
#[derive(Clone, Debug)]
pub struct SensorRows {
    n: usize,
    rows: Vec<f64>,
    start: Vec<usize>,
}

impl SensorRows {
    /// Flattens the whitened rows of `sensors`.
    pub fn new(sensors: &[crate::model::Sensor], n: usize) -> Self {
        let mut rows = Vec::new();
        let mut start = vec![0];
        for s in sensors {
            for r in 0..s.h_white.nrows() {
                rows.extend((0..n).map(|j| s.h_white[(r, j)]));
            }
            start.push(rows.len() / n.max(1));
        }
        SensorRows { n, rows, start }
    }

    /// The same rows in the coordinates `z = Vᵀx` (`V` orthogonal, `n × n`):
    /// each row `h` becomes `hᵀ V`, so that `hᵀ x = (hᵀ V) z`.
    pub fn rotated(&self, v: &DMatrix<f64>) -> SensorRows {
        let n = self.n;
        if n == 0 {
            return self.clone();
        }
        let mut rows = vec![0.0; self.rows.len()];
        for (out, h) in rows.chunks_exact_mut(n).zip(self.rows.chunks_exact(n)) {
            for (o, vc) in out.iter_mut().zip(v.as_slice().chunks_exact(n)) {
                *o = h.iter().zip(vc).map(|(a, b)| a * b).sum();
            }
        }
        SensorRows {
            n,
            rows,
            start: self.start.clone(),
        }
    }

    /// The whitened rows of sensor `i`, each of length `n`.
    pub fn of(&self, i: usize) -> impl Iterator<Item = &[f64]> {
        let n = self.n;
        (self.start[i]..self.start[i + 1]).map(move |r| &self.rows[r * n..(r + 1) * n])
    }

    /// Measurement dimension of sensor `i`.
    pub fn dim(&self, i: usize) -> usize {
        self.start[i + 1] - self.start[i]
    }

    /// Number of sensors.
    pub fn len(&self) -> usize {
        self.start.len() - 1
    }

    /// True when there are no sensors.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Mean time update `x̂⁻ = A x̂ + B u` (Eq. processUpdate).
pub fn predict_mean(a: &DMatrix<f64>, b: &DMatrix<f64>, x: &[f64], u: &[f64], out: &mut [f64]) {
    let n = a.nrows();
    for (i, o) in out.iter_mut().enumerate().take(n) {
        let mut v = 0.0;
        for j in 0..n {
            v += a[(i, j)] * x[j];
        }
        for (j, uj) in u.iter().enumerate() {
            v += b[(i, j)] * uj;
        }
        *o = v;
    }
}
