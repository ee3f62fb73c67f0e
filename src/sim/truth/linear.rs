//! The linear truth: the plant is the model, `Δx_{k+1} = A Δx_k + B u_k +
//! Q_k^{1/2} z_k` (Eq. sysDelta) plus the scripted load steps the centre is
//! not told about. `Q^{1/2}` is the symmetric eigen square root (a singular
//! `Q` is fine), one per noise regime; `z` is `n` standard normals a slot.

use super::Truth;
use crate::feeder::PfReport;
use crate::model::problem::Problem;
use crate::util::linalg::{dot, row_major};
use nalgebra::DMatrix;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The model as the plant, flattened for the episode kernel.
#[derive(Clone, Debug)]
pub struct LinearTruth {
    n: usize,
    /// `A` row-major, and its diagonal when `A` is diagonal (the load-walk
    /// model's `ρI`): the product then costs `n`, not `n²`, with the same
    /// result (the skipped terms are exact zeros).
    a: Vec<f64>,
    a_diag: Option<Vec<f64>>,
    /// `B` row-major.
    b: Vec<f64>,
    /// `Q^{1/2}` row-major per regime; slot `k`'s at `q_offset[k]`.
    q_half: Vec<f64>,
    q_offset: Vec<usize>,
    /// Load steps: slot indices (sorted) and their `δ`, `n` each.
    load_slot: Vec<usize>,
    load_delta: Vec<f64>,
    x0: Vec<f64>,
    /// A day's known drift `c_k` (`K × n`), empty without a day.
    drift: Vec<f64>,
}

/// Per-run scratch of [`LinearTruth`]: the slot's draws and `A x + B u`.
#[derive(Clone, Debug, Default)]
pub struct LinearPlant {
    z: Vec<f64>,
    tmp: Vec<f64>,
}

/// The diagonal of a square matrix that has nothing off it.
pub(crate) fn diagonal_of(m: &DMatrix<f64>) -> Option<Vec<f64>> {
    let n = m.nrows();
    let off = (0..n).any(|i| (0..n).any(|j| i != j && m[(i, j)] != 0.0));
    (!off).then(|| (0..n).map(|i| m[(i, i)]).collect())
}

/// `Q^{1/2}` of every noise regime (eigen square root).
pub(crate) fn q_halves(problem: &Problem) -> Vec<DMatrix<f64>> {
    (0..problem.regime_count())
        .map(|r| {
            let eig = problem.regime_q(r).clone().symmetric_eigen();
            let sqrt_vals = eig.eigenvalues.map(|v| v.max(0.0).sqrt());
            &eig.eigenvectors * DMatrix::from_diagonal(&sqrt_vals)
        })
        .collect()
}

/// `out = A x + B u`, `A`, `B` row-major (Eq. processUpdate), or with a
/// diagonal `A`; the same summation order as [`crate::model::kalman::predict_mean`].
#[inline(always)]
pub(crate) fn affine(
    a: &[f64],
    a_diag: Option<&[f64]>,
    b: &[f64],
    x: &[f64],
    u: &[f64],
    out: &mut [f64],
) {
    let (n, m) = (x.len(), u.len());
    match a_diag {
        Some(d) => {
            for (i, o) in out.iter_mut().enumerate() {
                let mut v = d[i] * x[i];
                for j in 0..m {
                    v += b[i * m + j] * u[j];
                }
                *o = v;
            }
        }
        None => {
            for (i, o) in out.iter_mut().enumerate() {
                let mut v = 0.0;
                for j in 0..n {
                    v += a[i * n + j] * x[j];
                }
                for j in 0..m {
                    v += b[i * m + j] * u[j];
                }
                *o = v;
            }
        }
    }
}

impl LinearTruth {
    /// The plant of `problem`'s model and timeline.
    pub fn new(problem: &Problem) -> LinearTruth {
        let model = &problem.model;
        let n = model.n();
        let horizon = problem.horizon();
        LinearTruth {
            n,
            a: row_major(&model.a),
            a_diag: diagonal_of(&model.a),
            b: row_major(&model.b),
            q_half: q_halves(problem).iter().flat_map(row_major).collect(),
            q_offset: (0..horizon).map(|k| problem.regime_at(k) * n * n).collect(),
            load_slot: problem.load_steps().iter().map(|l| l.slot).collect(),
            load_delta: problem
                .load_steps()
                .iter()
                .flat_map(|l| l.delta.iter().copied())
                .collect(),
            x0: model.x0.as_slice().to_vec(),
            drift: Vec::new(),
        }
    }

    /// The same plant over a day: the start moves by the offset `o_0` and
    /// every slot by the drift `c_k` ([`crate::sim::day::DayTerms`]).
    pub fn with_day(mut self, day: &crate::sim::day::DayTerms) -> LinearTruth {
        for (x, o) in self.x0.iter_mut().zip(&day.o0) {
            *x += o;
        }
        self.drift = day.drift.clone();
        self
    }

    /// The true initial state.
    pub fn x0(&self) -> &[f64] {
        &self.x0
    }
}

impl Truth for LinearTruth {
    type Plant = LinearPlant;

    fn plant(&self) -> LinearPlant {
        LinearPlant {
            z: vec![0.0; self.n],
            tmp: vec![0.0; self.n],
        }
    }

    #[inline(always)]
    fn start(&self, _plant: &mut LinearPlant, x: &mut [f64]) -> Result<(), PfReport> {
        x.copy_from_slice(&self.x0);
        Ok(())
    }

    #[inline(always)]
    fn advance(
        &self,
        plant: &mut LinearPlant,
        rng: &mut ChaCha8Rng,
        k: usize,
        u: &[f64],
        _c: &[f64],
        x: &mut [f64],
    ) -> Result<(), PfReport> {
        let n = x.len();
        let (z, tmp) = (&mut plant.z[..n], &mut plant.tmp[..n]);
        for zi in z.iter_mut() {
            *zi = rng.sample(StandardNormal);
        }
        affine(
            &self.a[..n * n],
            self.a_diag.as_deref(),
            &self.b[..n * u.len()],
            x,
            u,
            tmp,
        );
        let q_half = &self.q_half[self.q_offset[k]..self.q_offset[k] + n * n];
        for i in 0..n {
            x[i] = tmp[i] + dot(&q_half[i * n..(i + 1) * n], z);
        }
        if !self.drift.is_empty() {
            for (xi, ci) in x.iter_mut().zip(&self.drift[k * n..(k + 1) * n]) {
                *xi += ci;
            }
        }
        // A load step the centre is not told about: a jump of the state.
        if let Ok(first) = self.load_slot.binary_search(&k) {
            // binary_search finds any equal slot; walk back to the first.
            let mut s = first;
            while s > 0 && self.load_slot[s - 1] == k {
                s -= 1;
            }
            while s < self.load_slot.len() && self.load_slot[s] == k {
                for (xi, di) in x.iter_mut().zip(&self.load_delta[s * n..(s + 1) * n]) {
                    *xi += di;
                }
                s += 1;
            }
        }
        Ok(())
    }
}
