//! The planning problem a scheduler solves: the model, the objective, the
//! channel (how many sensors share a slot, which are available when) and the
//! covariance step every strategy uses.
//!
//! A schedule `I = {i_1, …, i_K}` fixes the whole covariance sequence `P_k`
//! (Eq. evolve) before any measurement arrives, so every scheduler works on
//! covariances alone; [`Problem::step`] is the single place where one slot's
//! predict + update is defined for all of them.
//!
//! A receding-horizon strategy re-plans on [`Problem::tail`] at every slot of
//! every Monte Carlo run (`loss_planning = "realised"`), and a search on
//! [`Problem::tail_from_state`] per node, so a tail must be cheap: it shares
//! the model, the sensor rows, the per-slot tables and the objective's
//! per-slot weights with its parent ([`Shared`], `Arc`) and owns only its
//! start state. `benches/replan.rs` measures it.

use crate::model::events::{LoadStep, LossPlanning, Timeline};
use crate::model::kalman::{CovWorkspace, SensorRows};
use crate::model::{congruence, Model, Objective, SlotWeights};
use nalgebra::DMatrix;
use std::ops::{Deref, DerefMut};
use std::sync::Arc;

/// A selection for one slot: the sorted, distinct sensors (0-based) that report.
pub type Selection = Vec<usize>;

/// A value behind an `Arc` that reads and writes like an owned `T`: clones
/// share it, and a write through `DerefMut` first copies it if it is shared
/// (`Arc::make_mut`), so no other holder ever sees the write. What lets a
/// [`Problem::tail`] take its parent's model for a reference-count bump.
pub struct Shared<T>(Arc<T>);

impl<T> Shared<T> {
    /// Holds `value`.
    pub fn new(value: T) -> Shared<T> {
        Shared(Arc::new(value))
    }

    /// Whether `a` and `b` hold the same value (one allocation, not a copy).
    pub fn ptr_eq(a: &Shared<T>, b: &Shared<T>) -> bool {
        Arc::ptr_eq(&a.0, &b.0)
    }
}

impl<T> Clone for Shared<T> {
    fn clone(&self) -> Shared<T> {
        Shared(Arc::clone(&self.0))
    }
}

impl<T> Deref for Shared<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.0
    }
}

impl<T: Clone> DerefMut for Shared<T> {
    fn deref_mut(&mut self) -> &mut T {
        Arc::make_mut(&mut self.0)
    }
}

impl<T> From<T> for Shared<T> {
    fn from(value: T) -> Shared<T> {
        Shared::new(value)
    }
}

impl<T: std::fmt::Debug> std::fmt::Debug for Shared<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

/// What every scheduler sees.
///
/// A problem is a window `offset .. offset + horizon` on tables shared with
/// every problem derived from the same root ([`Problem::tail`],
/// [`Problem::bounding_problem`], clones): the model, the sensor rows, the
/// per-slot tables and the objective's per-slot weights are held once, and a
/// tail owns only its start state. So the model's own `horizon` and `p0` are
/// the root's; this problem's are [`Problem::horizon`] and [`Problem::p0`].
#[derive(Clone, Debug)]
pub struct Problem {
    /// The linear model (shared with the problem's tails).
    pub model: Shared<Model>,
    /// Whitened sensor rows of the model's own noise (slot 1 unless a
    /// `noise_change` replaces it); per-slot rows are [`Problem::rows_at`].
    pub rows: Shared<SensorRows>,
    /// What a schedule is judged by. Per-slot weights are held as
    /// [`Objective::Shared`] (read them with [`Objective::slot_weights`]).
    pub objective: Objective,
    /// Sensors reporting per slot (`s`, the paper's footnote; 1 in the paper).
    pub slots_per_step: usize,
    /// Round-robin polling order (0-based sensor indices), e.g. the paper's 2 3 1.
    pub round_robin_order: Vec<usize>,
    /// The per-slot tables of the root problem.
    tables: Arc<Tables>,
    /// Root slot index of this problem's slot 0.
    offset: usize,
    /// Horizon `K` of this problem.
    horizon: usize,
    /// `P_0` of this problem when it is not the model's (a tail's start).
    p0: Option<DMatrix<f64>>,
    /// The planning state before the first slot when it carries more than
    /// `P_0` (a tail started from an lqg node of a search), see
    /// [`Problem::initial_state`].
    start: Option<Vec<f64>>,
    /// A tail: the truth's load steps are not its (they are not planned for).
    is_tail: bool,
}

/// The per-slot data of a root problem, indexed by root slot.
#[derive(Clone, Debug)]
struct Tables {
    /// Per slot `k = 1..K` (index `k−1`), which sensors may be scheduled.
    available: Vec<Vec<bool>>,
    /// Distinct availability patterns and, for each, the admissible
    /// selections in lexicographic order (so "first" means lowest sensor numbers).
    choice_sets: Vec<Vec<Selection>>,
    slot_pattern: Vec<usize>,
    /// Noise regimes after the model's own: `(Q, rows)`.
    regimes: Vec<(DMatrix<f64>, SensorRows)>,
    /// Per slot index, 0 for the model's noise or `1 + ` a regime index.
    regime_of: Vec<usize>,
    /// `K × N` probability that a report is lost, `None` for a perfect channel.
    loss: Option<Vec<Vec<f64>>>,
    /// How the schedulers account for packet loss.
    loss_planning: LossPlanning,
    /// Load steps (truth only: no scheduler reads them).
    load_steps: Vec<LoadStep>,
}

/// Why a problem could not be formed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProblemError {
    /// At some slot fewer sensors are available than must report.
    #[error("slot {slot}: only {available} sensor(s) available but slots_per_step = {needed}")]
    TooFewSensors {
        /// 1-based slot.
        slot: usize,
        /// Sensors available there.
        available: usize,
        /// Sensors per slot required.
        needed: usize,
    },
    /// The LQG weights need the finite-horizon LQR, and its recursion failed.
    #[error("objective lqg: the LQR recursion failed ({0})")]
    Lqr(crate::model::lqr::RiccatiError),
}

/// `objective` with its per-slot weights in the shared form.
fn shared_objective(objective: Objective) -> Objective {
    match objective {
        Objective::PerSlot(ws) => Objective::Shared(SlotWeights::new(ws, false)),
        Objective::Lqg(ws) => Objective::Shared(SlotWeights::new(ws, true)),
        other => other,
    }
}

/// How a planner counts the work of one covariance step ([`Problem::step`])
/// for its budgets and refusals:
///
/// ```text
///   flops = pair · (predict + per_row · n² · rows · s) + overhead
/// ```
///
/// where the prediction costs `dense_predict · n³`, or `diagonal_predict · n²`
/// when `A` is diagonal and the planner's kernel exploits it; `rows` is the
/// average sensor's measured rows, `s` the sensors per slot, and `pair` is 2
/// when the objective carries the true error's covariance beside the
/// filter's (lqg), 1 otherwise. The shape is one model; each planner
/// calibrates the constants against its own kernel.
#[derive(Clone, Copy, Debug)]
pub struct StepCost {
    /// Flops of the prediction per `n³` with a dense `A`.
    pub dense_predict: f64,
    /// Flops of the prediction per `n²` with a diagonal `A`, when the
    /// planner's kernel takes that path.
    pub diagonal_predict: Option<f64>,
    /// Flops of a measured row's update per `n²`.
    pub per_row: f64,
    /// Flops per step outside the covariance arithmetic.
    pub overhead: f64,
}

impl Problem {
    /// Builds the problem; `available` is `K × N` (all true when `None`).
    /// `model` is a [`Model`] or a problem's [`Shared`] one.
    pub fn new(
        model: impl Into<Shared<Model>>,
        objective: Objective,
        slots_per_step: usize,
        round_robin_order: Vec<usize>,
        available: Option<Vec<Vec<bool>>>,
    ) -> Result<Problem, ProblemError> {
        let model: Shared<Model> = model.into();
        let n_sensors = model.n_sensors();
        let horizon = model.horizon;
        let available = available.unwrap_or_else(|| vec![vec![true; n_sensors]; horizon]);
        for (k, avail) in available.iter().enumerate() {
            let count = avail.iter().filter(|&&a| a).count();
            if count < slots_per_step {
                return Err(ProblemError::TooFewSensors {
                    slot: k + 1,
                    available: count,
                    needed: slots_per_step,
                });
            }
        }
        let (choice_sets, slot_pattern) = choice_tables(&available, n_sensors, slots_per_step);
        let rows = SensorRows::new(&model.sensors, model.n());
        Ok(Problem {
            model,
            rows: rows.into(),
            objective: shared_objective(objective),
            slots_per_step,
            round_robin_order,
            tables: Arc::new(Tables {
                available,
                choice_sets,
                slot_pattern,
                regimes: Vec::new(),
                regime_of: vec![0; horizon],
                loss: None,
                loss_planning: LossPlanning::Expected,
                load_steps: Vec::new(),
            }),
            offset: 0,
            horizon,
            p0: None,
            start: None,
            is_tail: false,
        })
    }

    /// The problem with a scenario's scripted events: outages restrict the
    /// choices, noise changes and packet loss enter every covariance step.
    pub fn with_timeline(
        model: impl Into<Shared<Model>>,
        objective: Objective,
        slots_per_step: usize,
        round_robin_order: Vec<usize>,
        timeline: &Timeline,
    ) -> Result<Problem, ProblemError> {
        let mut p = Problem::new(
            model,
            objective,
            slots_per_step,
            round_robin_order,
            timeline.availability.clone(),
        )?;
        let n = p.n();
        let tables = Arc::get_mut(&mut p.tables).expect("a new problem's tables are its own");
        for (j, reg) in timeline.regimes.iter().enumerate() {
            tables
                .regimes
                .push((reg.q.clone(), SensorRows::new(&reg.sensors, n)));
            for r in tables.regime_of.iter_mut().skip(reg.from) {
                *r = j + 1;
            }
        }
        tables.loss = timeline.loss.clone();
        tables.loss_planning = timeline.loss_planning;
        tables.load_steps = timeline.load_steps.clone();
        Ok(p)
    }

    /// Slot `slot` of this problem in the shared tables.
    #[inline]
    fn root_slot(&self, slot: usize) -> usize {
        debug_assert!(slot < self.horizon, "slot {slot} past the horizon");
        self.offset + slot
    }

    /// This problem's rows of a shared per-slot table.
    fn window<'a, T>(&self, table: &'a [T]) -> &'a [T] {
        &table[self.offset..self.offset + self.horizon]
    }

    /// Process noise covariance in force at slot index `slot`.
    #[inline]
    pub fn q_at(&self, slot: usize) -> &DMatrix<f64> {
        self.regime_q(self.regime_at(slot))
    }

    /// Index of the noise regime in force at slot index `slot` (0: the
    /// model's own), for callers that precompute per regime.
    #[inline]
    pub fn regime_at(&self, slot: usize) -> usize {
        self.tables.regime_of[self.root_slot(slot)]
    }

    /// Number of noise regimes, the model's own included.
    pub fn regime_count(&self) -> usize {
        1 + self.tables.regimes.len()
    }

    /// `Q` of regime `r` (0: the model's own).
    pub fn regime_q(&self, r: usize) -> &DMatrix<f64> {
        match r {
            0 => &self.model.q,
            r => &self.tables.regimes[r - 1].0,
        }
    }

    /// Whitened sensor rows in force at slot index `slot`.
    #[inline]
    pub fn rows_at(&self, slot: usize) -> &SensorRows {
        match self.regime_at(slot) {
            0 => &self.rows,
            r => &self.tables.regimes[r - 1].1,
        }
    }

    /// Whether `Q` or some `R_i` changes during the horizon.
    pub fn noise_varies(&self) -> bool {
        self.window(&self.tables.regime_of).iter().any(|&r| r != 0)
    }

    /// Probability that sensor `i`'s report at slot index `slot` arrives.
    #[inline]
    pub fn delivery(&self, slot: usize, i: usize) -> f64 {
        let k = self.root_slot(slot);
        self.tables.loss.as_ref().map_or(1.0, |l| 1.0 - l[k][i])
    }

    /// Whether some report may be lost (a loss probability above zero).
    pub fn has_loss(&self) -> bool {
        self.tables
            .loss
            .as_ref()
            .is_some_and(|l| self.window(l).iter().flatten().any(|&p| p > 0.0))
    }

    /// How schedulers account for packet loss.
    pub fn loss_planning(&self) -> LossPlanning {
        self.tables.loss_planning
    }

    /// Load steps of the true state (the planner never reads them; a tail
    /// has none).
    pub fn load_steps(&self) -> &[LoadStep] {
        if self.is_tail {
            &[]
        } else {
            &self.tables.load_steps
        }
    }

    /// The sub-problem of slots `slot .. slot + len` started from covariance
    /// `p` (the state before slot index `slot`): what a receding-horizon
    /// strategy solves when it re-plans from a realised covariance. Only the
    /// filter's own covariance is carried (`state_len() = n²` objectives).
    ///
    /// The tail shares the model, the sensor rows, the per-slot tables and
    /// the objective's per-slot weights with `self` (reference-count bumps);
    /// it owns `P` (`n²` numbers) and the round-robin order.
    pub fn tail(&self, slot: usize, p: &[f64], len: usize) -> Problem {
        let end = (slot + len).min(self.horizon);
        let n = self.n();
        let objective = match &self.objective {
            Objective::Shared(w) => Objective::Shared(w.window(slot, end - slot, w.true_error())),
            // Set after construction: copied into the shared form once.
            Objective::PerSlot(ws) => {
                Objective::Shared(SlotWeights::new(ws[slot..end].to_vec(), false))
            }
            Objective::Lqg(ws) => Objective::Shared(SlotWeights::new(ws[slot..end].to_vec(), true)),
            other => other.clone(),
        };
        Problem {
            model: self.model.clone(),
            rows: self.rows.clone(),
            objective,
            slots_per_step: self.slots_per_step,
            round_robin_order: self.round_robin_order.clone(),
            tables: Arc::clone(&self.tables),
            offset: self.offset + slot,
            horizon: end - slot,
            p0: Some(DMatrix::from_column_slice(n, n, &p[..n * n])),
            start: None,
            is_tail: true,
        }
    }

    /// The same problem with some slots' selections fixed: at slot index `k`
    /// with `fixed[k] = Some(sel)` only `sel`'s sensors are available, so
    /// `sel` is that slot's one admissible choice (`sel` must have
    /// `slots_per_step` sensors). What a large-neighbourhood search
    /// re-optimises the free slots of; a schedule costs the same bits here as
    /// in `self` (the same steps with the same selections).
    pub fn with_fixed_slots(&self, fixed: &[Option<Selection>]) -> Problem {
        let t = &self.tables;
        let mut available = t.available.clone();
        for (k, sel) in fixed.iter().enumerate().take(self.horizon) {
            if let Some(sel) = sel {
                debug_assert_eq!(sel.len(), self.slots_per_step, "a whole selection");
                for (i, a) in available[self.root_slot(k)].iter_mut().enumerate() {
                    *a = sel.contains(&i);
                }
            }
        }
        let (choice_sets, slot_pattern) =
            choice_tables(&available, self.n_sensors(), self.slots_per_step);
        let tables = Tables {
            available,
            choice_sets,
            slot_pattern,
            regimes: t.regimes.clone(),
            regime_of: t.regime_of.clone(),
            loss: t.loss.clone(),
            loss_planning: t.loss_planning,
            load_steps: t.load_steps.clone(),
        };
        let mut p = self.clone();
        p.tables = Arc::new(tables);
        p
    }

    /// [`Problem::tail`] from a whole planning state (`P`, or `[P, P̃]` for
    /// the lqg objective), so the tail's [`Problem::initial_state`] is that
    /// state: what a search solves from one of its nodes.
    pub fn tail_from_state(&self, slot: usize, state: &[f64], len: usize) -> Problem {
        let mut t = self.tail(slot, state, len);
        // `P` alone is the tail's `P_0` already.
        if self.state_len() > self.n() * self.n() {
            t.start = Some(state[..self.state_len()].to_vec());
        }
        t
    }

    /// The covariance problem whose costs bound this one's from below, and
    /// whose bounds (envelopes, relaxations) the searches use. It is the
    /// problem itself, except for the lqg objective (the true error moment
    /// `P̃`), where it is `Σ_k trace(Γ_k R_k)` for the Kalman covariances
    /// `R_k` of the same schedule started from `R_0 = P̃_0` (see
    /// [`Problem::bounding_state`] for the state a node hands it).
    ///
    /// Why it bounds: `P̃` follows the filter's gains `K_k` (computed from
    /// `P`), `P̃_k = (I − K H) M̃ (I − K H)ᵀ + K R Kᵀ`, `M̃ = A P̃_{k−1} Aᵀ + Q`,
    /// one row at a time. For a fixed `M̃` that Joseph form is smallest (in the
    /// PSD order) at the optimal gain for `M̃`, where it is the Kalman update
    /// of `M̃`; the update is monotone in `M̃`. So, by induction over rows and
    /// slots, `P̃_k ⪰ R_k` for the Kalman recursion `R` of the same schedule
    /// from `R_t = P̃_t`, and with `Γ_k ⪰ 0`, `trace(Γ_k P̃_k) ≥ trace(Γ_k R_k)`:
    /// every completion of a node costs at least its bounding cost from the
    /// node's `P̃_t`. When the prior is consistent (`P̃_0 = P_0`) the two
    /// recursions coincide and the bound is exact. (Packet loss never meets
    /// this objective: the scenario validation refuses the pair.)
    pub fn bounding_problem(&self) -> Problem {
        let per_slot = match &self.objective {
            Objective::Shared(w) if w.true_error() => {
                Objective::Shared(w.window(0, self.horizon, false))
            }
            Objective::Lqg(ws) => Objective::Shared(SlotWeights::new(ws.clone(), false)),
            _ => return self.clone(),
        };
        let nn = self.n() * self.n();
        let state = self.initial_state();
        let mut b = self.clone();
        b.objective = per_slot;
        b.p0 = Some(DMatrix::from_column_slice(
            self.n(),
            self.n(),
            &state[nn..2 * nn],
        ));
        b.start = None;
        b
    }

    /// The part of a planning state that [`Problem::bounding_problem`] reads:
    /// `P̃` for the lqg objective, the whole state otherwise.
    pub fn bounding_state<'a>(&self, state: &'a [f64]) -> &'a [f64] {
        let nn = self.n() * self.n();
        if self.objective.needs_true_error() {
            &state[nn..2 * nn]
        } else {
            &state[..nn]
        }
    }

    /// Whether the lqg objective's true error moment equals the filter's own
    /// covariance before the first slot (`P̃_0 = P_0` entry for entry): then
    /// `P̃_k = P_k` for every schedule (the same recursion), up to rounding.
    pub fn consistent_prior(&self) -> bool {
        if !self.objective.needs_true_error() {
            return true;
        }
        let nn = self.n() * self.n();
        let s = self.initial_state();
        s[..nn] == s[nn..2 * nn]
    }

    /// Horizon `K`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Covariance `P_0` before this problem's first slot: the model's for a
    /// root problem, the start of a tail, `P̃_0` for a bounding problem.
    pub fn p0(&self) -> &DMatrix<f64> {
        self.p0.as_ref().unwrap_or(&self.model.p0)
    }

    /// Replaces [`Problem::p0`] (the model, shared, is left alone); a start
    /// state from [`Problem::tail_from_state`] is dropped with the old `P_0`.
    pub fn set_p0(&mut self, p0: DMatrix<f64>) {
        self.p0 = Some(p0);
        self.start = None;
    }

    /// Slot index, in the problem this one was derived from by
    /// [`Problem::tail`] (transitively), of this problem's slot 0.
    pub fn first_slot(&self) -> usize {
        self.offset
    }

    /// The same problem in the coordinates `z = Vᵀx` of the eigenvectors `V`
    /// of a symmetric `A`, where `A` is diagonal — its eigenvalues, the
    /// rounding of `VᵀAV` off the diagonal dropped — so a covariance step
    /// predicts in `O(n²)` instead of the dense `O(n³)`
    /// ([`CovWorkspace::predict`]). The rotated covariances are `VᵀP_kV`, so
    /// every schedule's cost is the same (`trace(W P) = trace(VᵀWV · VᵀPV)`)
    /// up to rounding, about `1e-15` relative; a search may judge its moves
    /// here, and should report costs in the problem's own coordinates.
    ///
    /// `None` where it would not pay or does not apply: `A` already diagonal,
    /// not exactly symmetric, or `n` small enough for the fixed-size kernels.
    pub fn in_eigenbasis(&self) -> Option<Problem> {
        let a = &self.model.a;
        let n = self.n();
        if n <= crate::model::kalman::FIXED_MAX
            || crate::util::linalg::is_diagonal(a)
            || *a != a.transpose()
        {
            return None;
        }
        let eig = a.clone().symmetric_eigen();
        let v = &eig.eigenvectors;
        let mut model = self.model.rotated(v);
        model.a = DMatrix::from_diagonal(&eig.eigenvalues);
        let tables = if self.tables.regimes.is_empty() {
            Arc::clone(&self.tables)
        } else {
            let mut t = (*self.tables).clone();
            for (q, rows) in &mut t.regimes {
                *q = congruence(v, q);
                *rows = rows.rotated(v);
            }
            Arc::new(t)
        };
        // A planning state is `P` or `[P, P̃]`: each block rotates alike.
        let state = |s: &Vec<f64>| -> Vec<f64> {
            s.chunks_exact(n * n)
                .flat_map(|m| {
                    let m = DMatrix::from_column_slice(n, n, m);
                    congruence(v, &m).as_slice().to_vec()
                })
                .collect()
        };
        Some(Problem {
            model: model.into(),
            rows: self.rows.rotated(v).into(),
            objective: self.objective.rotated(v),
            slots_per_step: self.slots_per_step,
            round_robin_order: self.round_robin_order.clone(),
            tables,
            offset: self.offset,
            horizon: self.horizon,
            p0: self.p0.as_ref().map(|p| congruence(v, p)),
            start: self.start.as_ref().map(state),
            is_tail: self.is_tail,
        })
    }

    /// Whether `self` and `other` hold the same model, sensor rows, per-slot
    /// tables and per-slot weights (no copy between them, as for a tail and
    /// its parent).
    pub fn shares_data_with(&self, other: &Problem) -> bool {
        let weights = match (&self.objective, &other.objective) {
            (Objective::Shared(a), Objective::Shared(b)) => a.shares_table_with(b),
            (a, b) => a.slot_weights().is_none() && b.slot_weights().is_none(),
        };
        Shared::ptr_eq(&self.model, &other.model)
            && Shared::ptr_eq(&self.rows, &other.rows)
            && Arc::ptr_eq(&self.tables, &other.tables)
            && weights
    }

    /// State dimension `n`.
    pub fn n(&self) -> usize {
        self.model.n()
    }

    /// Flops of one covariance step under the planner's calibration `c`
    /// ([`StepCost`]).
    pub fn step_flops(&self, c: &StepCost) -> f64 {
        let n = self.n() as f64;
        let predict = match c.diagonal_predict {
            Some(k) if crate::util::linalg::is_diagonal(&self.model.a) => k * n * n,
            _ => c.dense_predict * n * n * n,
        };
        let rows = (0..self.n_sensors())
            .map(|i| self.rows.dim(i))
            .sum::<usize>() as f64
            / self.n_sensors().max(1) as f64;
        let pair = if self.objective.needs_true_error() {
            2.0
        } else {
            1.0
        };
        pair * (predict + c.per_row * n * n * rows * self.slots_per_step as f64) + c.overhead
    }

    /// Measurement rows of all sensors together (at the first slot; a
    /// sensor's row count does not change over the horizon).
    pub fn measurement_rows(&self) -> usize {
        (0..self.n_sensors()).map(|i| self.rows_at(0).dim(i)).sum()
    }

    /// Number of sensors `N`.
    pub fn n_sensors(&self) -> usize {
        self.model.n_sensors()
    }

    /// Whether sensor `i` may report at slot index `slot` (0-based).
    pub fn is_available(&self, slot: usize, i: usize) -> bool {
        self.tables.available[self.root_slot(slot)][i]
    }

    /// Availability matrix, `K × N`.
    pub fn availability(&self) -> &[Vec<bool>] {
        self.window(&self.tables.available)
    }

    /// Admissible selections at slot index `slot`, lexicographic.
    pub fn choices(&self, slot: usize) -> &[Selection] {
        &self.tables.choice_sets[self.tables.slot_pattern[self.root_slot(slot)]]
    }

    /// Length of a planning state: `P` (`n²`), or `[P, P̃]` (`2n²`) when the
    /// objective reads the true error moment.
    pub fn state_len(&self) -> usize {
        let nn = self.n() * self.n();
        if self.objective.needs_true_error() {
            2 * nn
        } else {
            nn
        }
    }

    /// The planning state before slot 1: `P_0`, and for the true error moment
    /// `P̃_0 = (Δx_0 − Δx̂_0)(Δx_0 − Δx̂_0)ᵀ` (the true `Δx_0` is fixed).
    pub fn initial_state(&self) -> Vec<f64> {
        if let Some(s) = &self.start {
            return s.clone();
        }
        let mut s = self.p0().as_slice().to_vec();
        if self.objective.needs_true_error() {
            let e = &self.model.x0 - &self.model.x0_hat;
            s.extend_from_slice((&e * e.transpose()).as_slice());
        }
        s
    }

    /// One slot: `P_k = update(A P_{k−1} Aᵀ + Q)` with every sensor of `sel`,
    /// written into `out` (and `P̃_k` with the same gains when the state
    /// carries it); returns the objective's slot cost `trace(W_k P_k)`.
    ///
    /// The same numbers as [`Problem::predict_state`] followed by
    /// [`Problem::update_state`], which a search uses to predict a parent once
    /// for all its children.
    pub fn step(
        &self,
        ws: &mut CovWorkspace,
        slot: usize,
        p_prev: &[f64],
        sel: &[usize],
        out: &mut [f64],
    ) -> f64 {
        self.predict_state(ws, slot, p_prev, out);
        self.update_in_place(ws, slot, sel, out)
    }

    /// The prediction half of [`Problem::step`]: `A P Aᵀ + Q` of the state's
    /// covariance (and of `P̃` when the state carries it) into `out`. It does
    /// not depend on the selection, so the children of one node share it.
    pub fn predict_state(
        &self,
        ws: &mut CovWorkspace,
        slot: usize,
        p_prev: &[f64],
        out: &mut [f64],
    ) {
        let nn = self.n() * self.n();
        let q = self.q_at(slot);
        if self.objective.needs_true_error() {
            let (p, pt) = out.split_at_mut(nn);
            ws.predict(&self.model.a, q, &p_prev[..nn], p);
            ws.predict(&self.model.a, q, &p_prev[nn..2 * nn], pt);
        } else {
            ws.predict(&self.model.a, q, p_prev, out);
        }
    }

    /// The update half of [`Problem::step`]: the state after slot `slot`
    /// with selection `sel`, from the predicted state `prior` of
    /// [`Problem::predict_state`], into `out`; returns the slot cost. Bit
    /// for bit what `step` gives from the state `prior` was predicted from.
    pub fn update_state(
        &self,
        ws: &mut CovWorkspace,
        slot: usize,
        prior: &[f64],
        sel: &[usize],
        out: &mut [f64],
    ) -> f64 {
        let len = self.state_len();
        out[..len].copy_from_slice(&prior[..len]);
        self.update_in_place(ws, slot, sel, out)
    }

    /// The measurement updates of `sel` at slot `slot` on a predicted state
    /// in `out`, and the slot cost.
    fn update_in_place(
        &self,
        ws: &mut CovWorkspace,
        slot: usize,
        sel: &[usize],
        out: &mut [f64],
    ) -> f64 {
        let nn = self.n() * self.n();
        let rows = self.rows_at(slot);
        if self.objective.needs_true_error() {
            // Validation keeps packet loss away from this objective: P̃ under
            // random arrivals is not a function of the schedule alone.
            let (p, pt) = out.split_at_mut(nn);
            for &i in sel {
                for row in rows.of(i) {
                    ws.update_row_pair(row, p, pt);
                }
            }
        } else {
            for &i in sel {
                let arrive = self.delivery(slot, i);
                for row in rows.of(i) {
                    if arrive == 1.0 {
                        ws.update_row(row, out, None);
                    } else {
                        ws.update_row_expected(row, arrive, out);
                    }
                }
            }
        }
        self.objective.slot_cost(slot, out, self.n())
    }

    /// The covariances `P_1..P_K` of a schedule and its objective
    /// `Σ_k trace(W_k P_k)`.
    pub fn evaluate(&self, slots: &[Selection]) -> (Vec<Vec<f64>>, f64) {
        let n = self.n();
        let mut ws = CovWorkspace::new(n);
        let mut p = self.initial_state();
        let mut out = vec![0.0; p.len()];
        let mut total = 0.0;
        let mut all = Vec::with_capacity(slots.len());
        for (k, sel) in slots.iter().enumerate() {
            total += self.step(&mut ws, k, &p, sel, &mut out);
            std::mem::swap(&mut p, &mut out);
            all.push(p[..n * n].to_vec());
        }
        (all, total)
    }

    /// The objective of a schedule alone.
    pub fn cost_of(&self, slots: &[Selection]) -> f64 {
        self.evaluate(slots).1
    }
}

/// The admissible choices of every slot, shared between slots with the same
/// availability: the distinct patterns' `s`-subsets of available sensors,
/// and each slot's index into them.
fn choice_tables(
    available: &[Vec<bool>],
    n_sensors: usize,
    s: usize,
) -> (Vec<Vec<Selection>>, Vec<usize>) {
    let mut patterns: Vec<&Vec<bool>> = Vec::new();
    let mut choice_sets = Vec::new();
    let mut slot_pattern = Vec::with_capacity(available.len());
    for avail in available {
        let idx = match patterns.iter().position(|p| *p == avail) {
            Some(i) => i,
            None => {
                patterns.push(avail);
                let ids: Vec<usize> = (0..n_sensors).filter(|&i| avail[i]).collect();
                choice_sets.push(combinations(&ids, s));
                patterns.len() - 1
            }
        };
        slot_pattern.push(idx);
    }
    (choice_sets, slot_pattern)
}

/// All `s`-subsets of `ids` in lexicographic order.
pub fn combinations(ids: &[usize], s: usize) -> Vec<Selection> {
    let mut out = Vec::new();
    let mut cur = Vec::with_capacity(s);
    fn rec(ids: &[usize], s: usize, start: usize, cur: &mut Vec<usize>, out: &mut Vec<Selection>) {
        if cur.len() == s {
            out.push(cur.clone());
            return;
        }
        for j in start..ids.len() {
            if ids.len() - j < s - cur.len() {
                break;
            }
            cur.push(ids[j]);
            rec(ids, s, j + 1, cur, out);
            cur.pop();
        }
    }
    rec(ids, s, 0, &mut cur, &mut out);
    out
}
