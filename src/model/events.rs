//! Scripted events of a scenario (`[[events]]`), validated into a
//! [`Timeline`]: what changes during the horizon and who knows about it.
//!
//! | kind            | effect                                                         | known to the centre |
//! |-----------------|----------------------------------------------------------------|---------------------|
//! | `load_step`     | `Δx_k += δ` right after the process step of slot `at`          | no (truth only)     |
//! | `sensor_outage` | sensor `i` cannot be scheduled in slots `[at, until)`          | yes                 |
//! | `noise_change`  | `R_i` (or `Q`) takes a new value from slot `at` on             | yes                 |
//! | `packet_loss`   | a report of sensor `i` in `[at, until)` is lost with prob. `p` | the probability     |
//!
//! Slots are numbered `k = 1..K` as in the paper (slot `k` moves `Δx_{k−1}`
//! to `Δx_k` and carries the reports taken at `k`); inside the code they are
//! 0-based indices `k − 1`, as everywhere else.
//!
//! A lost report still spends its slot: the filter skips that measurement
//! update (the centre knows the report did not arrive). Planning sees the loss
//! in one of two ways ([`LossPlanning`]): on the *expected* covariance
//! (open-loop, every scheduler) or on the *realised* one (the schedule is
//! re-planned at every slot of every Monte Carlo run from the covariance that
//! actually resulted, for the receding-horizon strategies).

use crate::model::Sensor;
use nalgebra::{DMatrix, DVector};

/// How schedulers account for packet loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LossPlanning {
    /// Plan once, offline, on the expected one-step update: a row delivered
    /// with probability `q = 1 − p` moves `P` to `(1 − q) P + q·update(P)`.
    /// This is `E[P_k | P_{k−1}]` slot by slot (not `E[P_k]` over the whole
    /// horizon, which has no closed form); with `p = 0` it is the loss-free
    /// recursion exactly, with `p = 1` the sensor is worthless.
    #[default]
    Expected,
    /// Re-plan at every slot of every run from the filter's realised
    /// covariance (acknowledged reports), committing the first selection of
    /// the strategy's look-ahead (greedy: 1 slot, sliding: `d` slots, each
    /// planned on the expected update). Round-robin does not depend on the
    /// covariance and is planned once.
    Realised,
}

impl LossPlanning {
    /// The scenario-file spelling.
    pub fn label(&self) -> &'static str {
        match self {
            LossPlanning::Expected => "expected",
            LossPlanning::Realised => "realised",
        }
    }
}

/// A deterministic jump of the true state, unknown to the controller.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadStep {
    /// 0-based slot index: added after the process step of slot `slot + 1`.
    pub slot: usize,
    /// `δ`, length `n`.
    pub delta: DVector<f64>,
}

/// The noise in force from one slot on.
#[derive(Clone, Debug)]
pub struct NoiseRegime {
    /// First 0-based slot index the regime applies to.
    pub from: usize,
    /// Process noise covariance `Q`.
    pub q: DMatrix<f64>,
    /// The sensors with their `R` in force (same `H` and dimensions).
    pub sensors: Vec<Sensor>,
}

/// Everything that varies over the horizon.
#[derive(Clone, Debug, Default)]
pub struct Timeline {
    /// Noise regimes after the model's own, sorted by distinct `from` (a
    /// regime from slot index 0 replaces the model's noise everywhere);
    /// empty when the noise never changes.
    pub regimes: Vec<NoiseRegime>,
    /// `K × N` availability, `None` when every sensor is always available.
    pub availability: Option<Vec<Vec<bool>>>,
    /// `K × N` loss probabilities, `None` when no report is ever lost.
    pub loss: Option<Vec<Vec<f64>>>,
    /// How schedulers account for the loss.
    pub loss_planning: LossPlanning,
    /// Load steps, sorted by slot.
    pub load_steps: Vec<LoadStep>,
    /// One line per scripted event, in file order, for `check`.
    pub descriptions: Vec<String>,
}

impl Timeline {
    /// True when nothing varies: the paper's setting.
    pub fn is_empty(&self) -> bool {
        self.regimes.is_empty()
            && self.availability.is_none()
            && self.loss.is_none()
            && self.load_steps.is_empty()
    }
}
