//! The planning problem a scheduler solves: the model, the objective, the
//! channel (how many sensors share a slot, which are available when) and the
//! covariance step every strategy uses.
//!
//! A schedule `I = {i_1, …, i_K}` fixes the whole covariance sequence `P_k`
//! (Eq. evolve) before any measurement arrives, so every scheduler works on
//! covariances alone; [`Problem::step`] is the single place where one slot's
//! predict + update is defined for all of them.

use crate::events::{LoadStep, LossPlanning, Timeline};
use crate::kalman::{CovWorkspace, SensorRows};
use crate::model::{Model, Objective};
use nalgebra::DMatrix;

/// A selection for one slot: the sorted, distinct sensors (0-based) that report.
pub type Selection = Vec<usize>;

/// What every scheduler sees.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The linear model.
    pub model: Model,
    /// Whitened sensor rows of the model's own noise (slot 1 unless a
    /// `noise_change` replaces it); per-slot rows are [`Problem::rows_at`].
    pub rows: SensorRows,
    /// What a schedule is judged by.
    pub objective: Objective,
    /// Sensors reporting per slot (`s`, the paper's footnote; 1 in the paper).
    pub slots_per_step: usize,
    /// Round-robin polling order (0-based sensor indices), e.g. the paper's 2 3 1.
    pub round_robin_order: Vec<usize>,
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
    /// The planning state before the first slot when it is not the model's
    /// (a tail started from a node of a search), see [`Problem::initial_state`].
    start: Option<Vec<f64>>,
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
    Lqr(crate::lqr::RiccatiError),
}

impl Problem {
    /// Builds the problem; `available` is `K × N` (all true when `None`).
    pub fn new(
        model: Model,
        objective: Objective,
        slots_per_step: usize,
        round_robin_order: Vec<usize>,
        available: Option<Vec<Vec<bool>>>,
    ) -> Result<Problem, ProblemError> {
        let n_sensors = model.n_sensors();
        let horizon = model.horizon;
        let available = available.unwrap_or_else(|| vec![vec![true; n_sensors]; horizon]);
        let mut patterns: Vec<Vec<bool>> = Vec::new();
        let mut choice_sets = Vec::new();
        let mut slot_pattern = Vec::with_capacity(horizon);
        for (k, avail) in available.iter().enumerate() {
            let count = avail.iter().filter(|&&a| a).count();
            if count < slots_per_step {
                return Err(ProblemError::TooFewSensors {
                    slot: k + 1,
                    available: count,
                    needed: slots_per_step,
                });
            }
            let idx = match patterns.iter().position(|p| p == avail) {
                Some(i) => i,
                None => {
                    patterns.push(avail.clone());
                    let ids: Vec<usize> = (0..n_sensors).filter(|&i| avail[i]).collect();
                    choice_sets.push(combinations(&ids, slots_per_step));
                    patterns.len() - 1
                }
            };
            slot_pattern.push(idx);
        }
        let rows = SensorRows::new(&model.sensors, model.n());
        Ok(Problem {
            model,
            rows,
            objective,
            slots_per_step,
            round_robin_order,
            available,
            choice_sets,
            slot_pattern,
            regimes: Vec::new(),
            regime_of: vec![0; horizon],
            loss: None,
            loss_planning: LossPlanning::Expected,
            load_steps: Vec::new(),
            start: None,
        })
    }

    /// The problem with a scenario's scripted events: outages restrict the
    /// choices, noise changes and packet loss enter every covariance step.
    pub fn with_timeline(
        model: Model,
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
        for (j, reg) in timeline.regimes.iter().enumerate() {
            p.regimes
                .push((reg.q.clone(), SensorRows::new(&reg.sensors, n)));
            for r in p.regime_of.iter_mut().skip(reg.from) {
                *r = j + 1;
            }
        }
        p.loss = timeline.loss.clone();
        p.loss_planning = timeline.loss_planning;
        p.load_steps = timeline.load_steps.clone();
        Ok(p)
    }

    /// Process noise covariance in force at slot index `slot`.
    #[inline]
    pub fn q_at(&self, slot: usize) -> &DMatrix<f64> {
        self.regime_q(self.regime_of[slot])
    }

    /// Index of the noise regime in force at slot index `slot` (0: the
    /// model's own), for callers that precompute per regime.
    #[inline]
    pub fn regime_at(&self, slot: usize) -> usize {
        self.regime_of[slot]
    }

    /// Number of noise regimes, the model's own included.
    pub fn regime_count(&self) -> usize {
        1 + self.regimes.len()
    }

    /// `Q` of regime `r` (0: the model's own).
    pub fn regime_q(&self, r: usize) -> &DMatrix<f64> {
        match r {
            0 => &self.model.q,
            r => &self.regimes[r - 1].0,
        }
    }

    /// Whitened sensor rows in force at slot index `slot`.
    #[inline]
    pub fn rows_at(&self, slot: usize) -> &SensorRows {
        match self.regime_of[slot] {
            0 => &self.rows,
            r => &self.regimes[r - 1].1,
        }
    }

    /// Whether `Q` or some `R_i` changes during the horizon.
    pub fn noise_varies(&self) -> bool {
        self.regime_of.iter().any(|&r| r != 0)
    }

    /// Probability that sensor `i`'s report at slot index `slot` arrives.
    #[inline]
    pub fn delivery(&self, slot: usize, i: usize) -> f64 {
        self.loss.as_ref().map_or(1.0, |l| 1.0 - l[slot][i])
    }

    /// Whether some report may be lost (a loss probability above zero).
    pub fn has_loss(&self) -> bool {
        self.loss
            .as_ref()
            .is_some_and(|l| l.iter().flatten().any(|&p| p > 0.0))
    }

    /// How schedulers account for packet loss.
    pub fn loss_planning(&self) -> LossPlanning {
        self.loss_planning
    }

    /// Load steps of the true state (the planner never reads them).
    pub fn load_steps(&self) -> &[LoadStep] {
        &self.load_steps
    }

    /// The sub-problem of slots `slot .. slot + len` started from covariance
    /// `p` (the state before slot index `slot`): what a receding-horizon
    /// strategy solves when it re-plans from a realised covariance. Only the
    /// filter's own covariance is carried (`state_len() = n²` objectives).
    pub fn tail(&self, slot: usize, p: &[f64], len: usize) -> Problem {
        let end = (slot + len).min(self.horizon());
        let n = self.n();
        let mut model = self.model.clone();
        model.horizon = end - slot;
        model.p0 = DMatrix::from_column_slice(n, n, &p[..n * n]);
        let objective = match &self.objective {
            Objective::PerSlot(ws) => Objective::PerSlot(ws[slot..end].to_vec()),
            Objective::Lqg(ws) => Objective::Lqg(ws[slot..end].to_vec()),
            other => other.clone(),
        };
        Problem {
            model,
            rows: self.rows.clone(),
            objective,
            slots_per_step: self.slots_per_step,
            round_robin_order: self.round_robin_order.clone(),
            available: self.available[slot..end].to_vec(),
            choice_sets: self.choice_sets.clone(),
            slot_pattern: self.slot_pattern[slot..end].to_vec(),
            regimes: self.regimes.clone(),
            regime_of: self.regime_of[slot..end].to_vec(),
            loss: self.loss.as_ref().map(|l| l[slot..end].to_vec()),
            loss_planning: self.loss_planning,
            load_steps: Vec::new(),
            start: None,
        }
    }

    /// [`Problem::tail`] from a whole planning state (`P`, or `[P, P̃]` for
    /// the lqg objective), so the tail's [`Problem::initial_state`] is that
    /// state: what a search solves from one of its nodes.
    pub fn tail_from_state(&self, slot: usize, state: &[f64], len: usize) -> Problem {
        let mut t = self.tail(slot, state, len);
        t.start = Some(state[..self.state_len()].to_vec());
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
        let Objective::Lqg(ws) = &self.objective else {
            return self.clone();
        };
        let nn = self.n() * self.n();
        let state = self.initial_state();
        let mut b = self.clone();
        b.objective = Objective::PerSlot(ws.clone());
        b.model.p0 = DMatrix::from_column_slice(self.n(), self.n(), &state[nn..2 * nn]);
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
        self.model.horizon
    }

    /// State dimension `n`.
    pub fn n(&self) -> usize {
        self.model.n()
    }

    /// Number of sensors `N`.
    pub fn n_sensors(&self) -> usize {
        self.model.n_sensors()
    }

    /// Whether sensor `i` may report at slot index `slot` (0-based).
    pub fn is_available(&self, slot: usize, i: usize) -> bool {
        self.available[slot][i]
    }

    /// Availability matrix, `K × N`.
    pub fn availability(&self) -> &[Vec<bool>] {
        &self.available
    }

    /// Admissible selections at slot index `slot`, lexicographic.
    pub fn choices(&self, slot: usize) -> &[Selection] {
        &self.choice_sets[self.slot_pattern[slot]]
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
        let mut s = self.model.p0.as_slice().to_vec();
        if self.objective.needs_true_error() {
            let e = &self.model.x0 - &self.model.x0_hat;
            s.extend_from_slice((&e * e.transpose()).as_slice());
        }
        s
    }

    /// One slot: `P_k = update(A P_{k−1} Aᵀ + Q)` with every sensor of `sel`,
    /// written into `out` (and `P̃_k` with the same gains when the state
    /// carries it); returns the objective's slot cost `trace(W_k P_k)`.
    pub fn step(
        &self,
        ws: &mut CovWorkspace,
        slot: usize,
        p_prev: &[f64],
        sel: &[usize],
        out: &mut [f64],
    ) -> f64 {
        let nn = self.n() * self.n();
        let (q, rows) = (self.q_at(slot), self.rows_at(slot));
        if self.objective.needs_true_error() {
            // Validation keeps packet loss away from this objective: P̃ under
            // random arrivals is not a function of the schedule alone.
            let (p, pt) = out.split_at_mut(nn);
            ws.predict(&self.model.a, q, &p_prev[..nn], p);
            ws.predict(&self.model.a, q, &p_prev[nn..2 * nn], pt);
            for &i in sel {
                for row in rows.of(i) {
                    ws.update_row_pair(row, p, pt);
                }
            }
        } else {
            ws.predict(&self.model.a, q, p_prev, out);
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
