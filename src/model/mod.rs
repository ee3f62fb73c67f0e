//! The model stage: the mathematics of the loop. This file holds the linear
//! model the paper linearises to (Eqs. sysDelta, measDelta, cost); beside it
//! [`problem`] adds the channel and the objective and owns the one covariance
//! step every planner uses, [`kalman`] the filter's recursions, [`lqr`] the
//! Riccati recursions (`dare`, `dlqr`, `kalman_dare`), and [`events`] the
//! timeline of outages, noise changes, losses and load steps.
//!
//! [`Model`] is the validated, dimension-checked form of a scenario: the system
//! `Δx_k = A Δx_{k-1} + B u_{k-1} + w`, `w ~ N(0, Q)`, the sensors
//! `y_i = H_i Δx + v_i`, `v_i ~ N(0, R_i)`, the LQR weights `D`, `E`, the horizon
//! `K` and the initial condition. Everything downstream (Kalman filter, LQR,
//! schedulers, simulator) reads this type and never the raw scenario file.
//!
//! Sensors are stored twice: as given (`H`, `R`) and *whitened*
//! (`H̃ = L⁻¹ H` with `R = L Lᵀ`), so a measurement of any dimension becomes
//! `m_i` independent unit-variance scalar rows. The filter then processes rows one
//! at a time, which is exactly the batch update in exact arithmetic, needs no
//! matrix inverse, and lets one kernel serve every sensor shape.

pub mod events;
pub mod kalman;
pub mod lqr;
pub mod problem;

use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

/// One sensor `S_i`: `y_i = H_i Δx + v_i`, `v_i ~ N(0, R_i)`.
#[derive(Clone, Debug)]
pub struct Sensor {
    /// Label shown to users ("S1", "V18", ...).
    pub name: String,
    /// `H_i`, `m_i × n`.
    pub h: DMatrix<f64>,
    /// `R_i`, `m_i × m_i`, positive definite.
    pub r: DMatrix<f64>,
    /// Whitened rows `L⁻¹ H_i` (`R_i = L Lᵀ`), `m_i × n`.
    pub h_white: DMatrix<f64>,
    /// Cholesky factor `L` of `R_i`, used to colour simulated noise.
    pub r_chol: DMatrix<f64>,
}

impl Sensor {
    /// Builds a sensor, whitening `H` with the Cholesky factor of `R`.
    /// Returns `None` when `R` is not positive definite.
    pub fn new(name: impl Into<String>, h: DMatrix<f64>, r: DMatrix<f64>) -> Option<Sensor> {
        let chol = r.clone().cholesky()?;
        let l = chol.l();
        let h_white = l.solve_lower_triangular(&h)?;
        Some(Sensor {
            name: name.into(),
            h,
            r,
            h_white,
            r_chol: l,
        })
    }

    /// Measurement dimension `m_i`.
    pub fn dim(&self) -> usize {
        self.h.nrows()
    }
}

/// The objective a schedule is judged by, slot by slot.
#[derive(Clone, Debug)]
pub enum Objective {
    /// `Σ_k trace(P_k)` (Eq. trace).
    Trace,
    /// `Σ_k trace(W P_k)` with a constant positive semidefinite `W`.
    Weighted(DMatrix<f64>),
    /// `Σ_k trace(W_k P_k)` with one weight per slot `k = 1..K` (index `k-1`),
    /// on the filter's own covariance; with `W_k = Γ_k` this is the
    /// schedule-dependent part of `E[J]` when the prior is consistent.
    PerSlot(Vec<DMatrix<f64>>),
    /// `Σ_k trace(Γ_k P̃_k)` on the *true* error second moment
    /// `P̃_k = E[(Δx_k − Δx̂_k)(Δx_k − Δx̂_k)ᵀ]`, which differs from `P_k` when
    /// `x̂_0`, `P_0` do not describe `Δx_0` (the paper's case). This is exactly
    /// `E[J]` minus a schedule-independent constant for any prior (see
    /// `lqr::lqg_weights`); the planning state carries both `P` and `P̃`.
    Lqg(Vec<DMatrix<f64>>),
    /// The per-slot weights of [`Objective::PerSlot`] or [`Objective::Lqg`]
    /// held once and shared: what a [`crate::model::problem::Problem`] keeps (it
    /// turns those two into this on construction), so that its tails read
    /// the parent's weights through a slot offset instead of copying them.
    /// Same costs, slot for slot, as the variant it came from.
    Shared(SlotWeights),
}

/// Weights `W_k` of slots `offset .. offset + len` of a shared table, read
/// as the tail's slots `0 .. len`; see [`Objective::Shared`].
#[derive(Clone, Debug)]
pub struct SlotWeights {
    table: Arc<[DMatrix<f64>]>,
    offset: usize,
    len: usize,
    true_error: bool,
}

impl SlotWeights {
    /// All of `weights`, on the filter's covariance `P`, or on the true
    /// error moment `P̃` when `true_error` (the lqg objective).
    pub fn new(weights: Vec<DMatrix<f64>>, true_error: bool) -> SlotWeights {
        let len = weights.len();
        SlotWeights {
            table: weights.into(),
            offset: 0,
            len,
            true_error,
        }
    }

    /// The weights of the window's slots, index 0 = its first slot.
    pub fn weights(&self) -> &[DMatrix<f64>] {
        &self.table[self.offset..self.offset + self.len]
    }

    /// Whether they weigh the true error moment `P̃` (lqg) rather than `P`.
    pub fn true_error(&self) -> bool {
        self.true_error
    }

    /// Slots `slot .. slot + len` of this window (clamped to its end), the
    /// table shared, not copied; `true_error` chooses what they weigh.
    pub fn window(&self, slot: usize, len: usize, true_error: bool) -> SlotWeights {
        let start = slot.min(self.len);
        SlotWeights {
            table: Arc::clone(&self.table),
            offset: self.offset + start,
            len: len.min(self.len - start),
            true_error,
        }
    }

    /// The weights `f(W_k)` of this window's slots, in a table of their own
    /// (shared with no other window).
    pub fn mapped(&self, f: impl Fn(&DMatrix<f64>) -> DMatrix<f64>) -> SlotWeights {
        SlotWeights::new(self.weights().iter().map(f).collect(), self.true_error)
    }

    /// Whether `other` reads the same table (no copy was made between them).
    pub fn shares_table_with(&self, other: &SlotWeights) -> bool {
        Arc::ptr_eq(&self.table, &other.table)
    }
}

impl Objective {
    /// The objective in the coordinates `z = Vᵀx` (`V` orthogonal): every
    /// weight `W` becomes `Vᵀ W V`, so that `trace(W P) = trace(VᵀWV · VᵀPV)`.
    /// `Trace` is its own rotation.
    pub fn rotated(&self, v: &DMatrix<f64>) -> Objective {
        let r = |w: &DMatrix<f64>| congruence(v, w);
        match self {
            Objective::Trace => Objective::Trace,
            Objective::Weighted(w) => Objective::Weighted(r(w)),
            Objective::PerSlot(ws) => Objective::PerSlot(ws.iter().map(r).collect()),
            Objective::Lqg(ws) => Objective::Lqg(ws.iter().map(r).collect()),
            Objective::Shared(w) => Objective::Shared(w.mapped(r)),
        }
    }

    /// Short name used in reports.
    pub fn label(&self) -> &'static str {
        match self {
            Objective::Trace => "trace",
            Objective::Weighted(_) => "weighted",
            Objective::PerSlot(_) => "per-slot",
            Objective::Lqg(_) => "lqg",
            Objective::Shared(w) if w.true_error => "lqg",
            Objective::Shared(_) => "per-slot",
        }
    }

    /// Whether the objective reads the true error moment `P̃` (the planning
    /// state is then `[P, P̃]`, `2n²` numbers).
    pub fn needs_true_error(&self) -> bool {
        match self {
            Objective::Lqg(_) => true,
            Objective::Shared(w) => w.true_error,
            _ => false,
        }
    }

    /// The weights `W_k` (or `Γ_k`) of slots `0..K` when they vary per slot
    /// (`PerSlot`, `Lqg` or their shared form), `None` for `Trace` and
    /// `Weighted`.
    pub fn slot_weights(&self) -> Option<&[DMatrix<f64>]> {
        match self {
            Objective::PerSlot(ws) | Objective::Lqg(ws) => Some(ws),
            Objective::Shared(w) => Some(w.weights()),
            Objective::Trace | Objective::Weighted(_) => None,
        }
    }

    /// Cost of one slot: `trace(W_k P)` for the slot with 0-based index `slot`,
    /// `p` the planning state: `P` column-major `n × n`, followed by `P̃` for
    /// [`Objective::Lqg`].
    #[inline]
    pub fn slot_cost(&self, slot: usize, p: &[f64], n: usize) -> f64 {
        match self {
            Objective::Trace => (0..n).map(|i| p[i * n + i]).sum(),
            Objective::Weighted(w) => frobenius_dot(w.as_slice(), p),
            Objective::PerSlot(ws) => frobenius_dot(ws[slot].as_slice(), p),
            Objective::Lqg(ws) => frobenius_dot(ws[slot].as_slice(), &p[n * n..2 * n * n]),
            Objective::Shared(w) => {
                let wk = w.weights()[slot].as_slice();
                if w.true_error {
                    frobenius_dot(wk, &p[n * n..2 * n * n])
                } else {
                    frobenius_dot(wk, p)
                }
            }
        }
    }
}

/// `Σ_ij W_ij P_ij` = `trace(Wᵀ P)`; equals `trace(W P)` for symmetric `W`.
#[inline]
fn frobenius_dot(w: &[f64], p: &[f64]) -> f64 {
    w.iter().zip(p).map(|(a, b)| a * b).sum()
}

/// The validated linear model of one scenario.
#[derive(Clone, Debug)]
pub struct Model {
    /// `A`, `n × n`.
    pub a: DMatrix<f64>,
    /// `B`, `n × m`.
    pub b: DMatrix<f64>,
    /// Process noise covariance `Q`, `n × n`, positive semidefinite.
    pub q: DMatrix<f64>,
    /// State weight `D` of Eq. (cost).
    pub d: DMatrix<f64>,
    /// Input weight `E` of Eq. (cost), positive definite.
    pub e: DMatrix<f64>,
    /// The sensors `S_1 … S_N` (index 0 is `S1`).
    pub sensors: Vec<Sensor>,
    /// True initial deviation `Δx_0`.
    pub x0: DVector<f64>,
    /// Initial estimate `Δx̂_0`.
    pub x0_hat: DVector<f64>,
    /// Initial error covariance `P_0`. A problem's own is
    /// [`crate::model::problem::Problem::p0`]: a tail shares this model and starts
    /// from a covariance of its own.
    pub p0: DMatrix<f64>,
    /// Horizon `K` (slots `k = 1..K`). A problem's own is
    /// [`crate::model::problem::Problem::horizon`] (a tail's is shorter).
    pub horizon: usize,
}

impl Model {
    /// State dimension `n`.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }
    /// Input dimension `m`.
    pub fn m(&self) -> usize {
        self.b.ncols()
    }
    /// Number of sensors `N`.
    pub fn n_sensors(&self) -> usize {
        self.sensors.len()
    }
}

impl Model {
    /// The same system in the coordinates `z = Vᵀx` (`V` orthogonal,
    /// `n × n`): `A → VᵀAV`, `B → VᵀB`, `Q, D, P_0 → Vᵀ(·)V`, `H_i → H_i V`
    /// (so `R_i` and the whitening are unchanged), `Δx_0, Δx̂_0 → Vᵀ(·)`.
    /// Every covariance of the filter is then `VᵀPV`, and every cost
    /// `trace(W P)` is the rotated objective's ([`Objective::rotated`]).
    pub fn rotated(&self, v: &DMatrix<f64>) -> Model {
        let vt = v.transpose();
        let sensors = self
            .sensors
            .iter()
            .map(|s| Sensor {
                h: &s.h * v,
                h_white: &s.h_white * v,
                ..s.clone()
            })
            .collect();
        Model {
            a: &vt * &self.a * v,
            b: &vt * &self.b,
            q: congruence(v, &self.q),
            d: congruence(v, &self.d),
            e: self.e.clone(),
            sensors,
            x0: &vt * &self.x0,
            x0_hat: &vt * &self.x0_hat,
            p0: congruence(v, &self.p0),
            horizon: self.horizon,
        }
    }
}

/// `Vᵀ M V` for a symmetric `M`, made exactly symmetric (`(X + Xᵀ)/2`), as
/// the covariances and weights it rotates are.
pub(crate) fn congruence(v: &DMatrix<f64>, m: &DMatrix<f64>) -> DMatrix<f64> {
    let x = v.transpose() * m * v;
    (&x + x.transpose()) * 0.5
}

/// Sensor number as users see it (`S1` is sensor 0 inside the code). The one
/// place where 0-based indices become 1-based labels.
#[inline]
pub fn sensor_number(index: usize) -> usize {
    index + 1
}
