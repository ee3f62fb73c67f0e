//! Kalman filter: covariance and mean recursions (Eqs. processUpdate,
//! measUpdate, kalmanGain, evolve), plus the steady state via [`crate::lqr::dare`].
//!
//! Covariances are plain column-major `n × n` slices so that tree searches can
//! keep thousands of them in flat arrays and step them without allocating: the
//! [`CovWorkspace`] owns every temporary. The measurement update is the Joseph
//! form `P⁺ = (I − k hᵀ) P (I − k hᵀ)ᵀ + k kᵀ`, applied row by row to the
//! whitened sensor rows (unit noise, see [`crate::model::Sensor`]); it keeps `P`
//! positive semidefinite for any rounding of `k`, and the result is symmetrised
//! so `P` stays exactly symmetric over long horizons.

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
        }
    }

    /// State dimension this workspace serves.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Time update `P⁻ = A P Aᵀ + Q` (Eq. evolve), written into `out`.
    pub fn predict(&mut self, a: &DMatrix<f64>, q: &DMatrix<f64>, p: &[f64], out: &mut [f64]) {
        let n = self.n;
        let pv = DMatrixView::from_slice(p, n, n);
        self.ap.gemm(1.0, a, &pv, 0.0);
        // out = (A P) Aᵀ + Q, only the upper triangle, mirrored: the result is
        // symmetric by construction and this halves the work.
        let (ap, av, qv) = (self.ap.as_slice(), a.as_slice(), q.as_slice());
        for c in 0..n {
            for r in 0..=c {
                let mut v = qv[c * n + r];
                for k in 0..n {
                    v += ap[k * n + r] * av[k * n + c];
                }
                out[c * n + r] = v;
                out[r * n + c] = v;
            }
        }
    }

    /// Measurement update with one whitened row `h` (unit noise variance),
    /// in Joseph form, in place. Returns the gain `k = P h / (hᵀ P h + 1)` in
    /// `gain` when given (the filter's mean update needs it).
    pub fn update_row(&mut self, h: &[f64], p: &mut [f64], gain: Option<&mut [f64]>) {
        let n = self.n;
        // ph = P h (P symmetric, so also hᵀ P as a row).
        for i in 0..n {
            self.ph[i] = (0..n).map(|j| p[j * n + i] * h[j]).sum();
        }
        let s: f64 = h.iter().zip(&self.ph).map(|(a, b)| a * b).sum::<f64>() + 1.0;
        let inv_s = 1.0 / s;
        // T = (I − k hᵀ) P = P − k (P h)ᵀ, with k = ph / s.
        for c in 0..n {
            let phc = self.ph[c];
            for r in 0..n {
                p[c * n + r] -= self.ph[r] * inv_s * phc;
            }
        }
        // g = T h, then P⁺ = T − g kᵀ + k kᵀ  (= T (I − k hᵀ)ᵀ + k r kᵀ, r = 1).
        for i in 0..n {
            self.g[i] = (0..n).map(|j| p[j * n + i] * h[j]).sum();
        }
        for c in 0..n {
            let kc = self.ph[c] * inv_s;
            for r in 0..n {
                let kr = self.ph[r] * inv_s;
                p[c * n + r] += -self.g[r] * kc + kr * kc;
            }
        }
        symmetrise(p, n);
        if let Some(k) = gain {
            for (ki, phi) in k.iter_mut().zip(&self.ph) {
                *ki = phi * inv_s;
            }
        }
    }

    /// Joseph update with a *given* gain `k` (not necessarily optimal for `p`):
    /// `P ← (I − k hᵀ) P (I − k hᵀ)ᵀ + k kᵀ`. This propagates the true error
    /// moment when the filter's gain comes from another covariance.
    pub fn update_row_with_gain(&mut self, h: &[f64], k: &[f64], p: &mut [f64]) {
        let n = self.n;
        for i in 0..n {
            self.ph[i] = (0..n).map(|j| p[j * n + i] * h[j]).sum();
        }
        // T = P − k (P h)ᵀ, then g = T h, P⁺ = T − g kᵀ + k kᵀ.
        for c in 0..n {
            for r in 0..n {
                p[c * n + r] -= k[r] * self.ph[c];
            }
        }
        for i in 0..n {
            self.g[i] = (0..n).map(|j| p[j * n + i] * h[j]).sum();
        }
        for c in 0..n {
            for r in 0..n {
                p[c * n + r] += -self.g[r] * k[c] + k[r] * k[c];
            }
        }
        symmetrise(p, n);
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

/// Replaces `P` by `(P + Pᵀ)/2` so rounding never breaks symmetry.
#[inline]
pub fn symmetrise(p: &mut [f64], n: usize) {
    for c in 0..n {
        for r in (c + 1)..n {
            let v = 0.5 * (p[c * n + r] + p[r * n + c]);
            p[c * n + r] = v;
            p[r * n + c] = v;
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
