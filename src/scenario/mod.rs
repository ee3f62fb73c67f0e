//! Scenario files: TOML → validated [`Scenario`]. Every input error is born
//! here, as one line `FILE: field.path: what is wrong (value)`.
//!
//! Matrices are row-major lists of rows (`A = [[1.03, 0, 0], …]`); sensors are
//! numbered from 1 wherever a user writes or reads them. Unknown keys are
//! errors (a misspelt key silently ignored would change a study).
//!
//! A scenario can name its feeder instead of writing the matrices: a
//! `[feeder]` section (`matpower = "data/matpower/case141.m"`, relative to
//! the scenario's directory, plus the model's options) replaces `[model]`,
//! `[cost]` and `[[sensors]]`, which are then derived from the case file
//! when the scenario is loaded (`crate::feeder`), deterministically; an
//! error names the section's field or the case file's line. A `[feeder]`
//! that names a three-phase OpenDSS script instead (`opendss = "…"`)
//! derives them from the unbalanced power flow's linearisation at its
//! operating point (`three_phase`), with per-phase DERs and meters.
//!
//! The files follow the way in: `raw` is the schema as written (serde),
//! `validate` turns it into a [`Scenario`] with one check per field,
//! `feeder_section` derives the model of a `[feeder]` section and `events`
//! checks `[[events]]` into the model's timeline.

use crate::model::events::{LoadStep, LossPlanning, NoiseRegime, Timeline};
use crate::model::lqr;
use crate::model::problem::{Problem, ProblemError};
use crate::model::{Model, Objective, Sensor};
use crate::util::text::one_line;
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::path::Path;

mod events;
mod feeder_section;
mod raw;
mod three_phase;
mod validate;

use events::*;
pub use feeder_section::V_REF_RANGE;
use feeder_section::*;
use raw::*;
pub use three_phase::{DEFAULT_PHASE_DER_STEP_MVAR, DEFAULT_PHASE_Q_MAX_MVAR};
use validate::*;
pub use validate::{check_counts, check_horizon, Counts, MAX_RUNS};

/// Largest state dimension accepted (a covariance of n = 2000 is 32 MB).
pub const MAX_STATE_DIM: usize = 2000;
/// Longest horizon accepted.
pub const MAX_HORIZON: u64 = 1_000_000;
/// Most sensors accepted.
pub const MAX_SENSORS: usize = 4096;
/// Most numbers a horizon-long sequence of `n × n` matrices (the LQR's `M_k`,
/// the LQG weights) or of availability rows may hold: `(K + 1) · max(n², N)`.
/// 2.5e8 doubles are 2 GB.
pub const MAX_HORIZON_ENTRIES: u64 = 250_000_000;
/// Most sensor selections a slot may offer, `C(N, s)`: the problem lists them
/// all for every availability pattern.
pub const MAX_CHOICES: u64 = 1_000_000;

/// A scenario input error: `FILE: field: message`.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[error("{file}: {field}: {message}")]
pub struct ScenarioError {
    /// The scenario file as the user named it.
    pub file: String,
    /// Dotted path of the offending field (`model.Q`, `sensors[2].R`).
    pub field: String,
    /// What is wrong, with the value where it helps.
    pub message: String,
}

/// Which objective the scenario asks schedules to minimise.
#[derive(Clone, Debug, PartialEq)]
pub enum ObjectiveSpec {
    /// `Σ trace(P_k)`.
    Trace,
    /// `Σ trace(W P_k)`.
    Weighted(DMatrix<f64>),
    /// `Σ trace(Γ_k P_k)`, the LQG-aware weights.
    Lqg,
}

/// `[simulation] truth`: which plant the closed loop runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TruthKind {
    /// The linear model (the default).
    #[default]
    Linear,
    /// The AC power flow of the scenario's feeder.
    Ac,
}

impl TruthKind {
    /// `"linear"` or `"ac"`.
    pub fn parse(word: &str) -> Option<TruthKind> {
        match word {
            "linear" => Some(TruthKind::Linear),
            "ac" => Some(TruthKind::Ac),
            _ => None,
        }
    }

    /// The scenario's spelling.
    pub fn name(self) -> &'static str {
        match self {
            TruthKind::Linear => "linear",
            TruthKind::Ac => "ac",
        }
    }
}

/// A validated scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The file name as the user gave it (for messages).
    pub file: String,
    /// The TOML source.
    pub source: String,
    /// Short name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// The model.
    pub model: Model,
    /// The objective.
    pub objective: ObjectiveSpec,
    /// Sensors per slot `s`.
    pub slots_per_step: usize,
    /// Round-robin order, 0-based.
    pub round_robin_order: Vec<usize>,
    /// Default window `d`.
    pub window: usize,
    /// Default scheduler set for `compare`.
    pub compare: Vec<String>,
    /// Baseline for paired gains.
    pub baseline: String,
    /// Default Monte Carlo runs.
    pub runs: usize,
    /// Default seed.
    pub seed: u64,
    /// Scripted events: outages, noise changes, packet loss, load steps.
    pub timeline: Timeline,
    /// The feeder a `[feeder]` section named: its tree, loads and
    /// impedances (for an AC power flow), bus numbers, DER and meter buses.
    pub feeder: Option<crate::feeder::FeederInfo>,
    /// The three-phase feeder the model was derived from (`[feeder]
    /// opendss`), if any.
    pub phased: Option<Box<crate::feeder::opendss::PhasedInfo>>,
    /// `[simulation] truth`: what the closed loop's plant is
    /// (the simulation stage builds the plant from it).
    pub truth: TruthKind,
}

impl Scenario {
    /// The rows a comparison shows when none are named: `schedule.compare`,
    /// and on a feeder the two reference rows around it (`uncontrolled`
    /// first, `all-meters` last) unless the list names them itself — what
    /// control and what information are worth are part of every feeder
    /// comparison.
    pub fn compared_by_default(&self) -> Vec<String> {
        let mut names = self.compare.clone();
        if self.feeder.is_some() || self.phased.is_some() {
            let named =
                |names: &[String], n: &str| names.iter().any(|x| x.trim().eq_ignore_ascii_case(n));
            if !named(&names, "uncontrolled") {
                names.insert(0, "uncontrolled".into());
            }
            if !named(&names, "all-meters") {
                names.push("all-meters".into());
            }
        }
        names
    }

    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: file.clone(),
            field: "(file)".into(),
            message: format!("cannot read: {e}"),
        })?;
        Scenario::parse(&file, &text)
    }

    /// Parses and validates scenario text; `file` names it in errors, and a
    /// `[feeder]` section's case file is found relative to `file`'s directory.
    pub fn parse(file: &str, text: &str) -> Result<Scenario, ScenarioError> {
        let dir = Path::new(file)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        Scenario::parse_in(file, text, &dir)
    }

    /// [`Scenario::parse`] with the directory that relative paths in the
    /// scenario (`feeder.matpower`) start from.
    pub fn parse_in(file: &str, text: &str, dir: &Path) -> Result<Scenario, ScenarioError> {
        validate(file, text, raw_scenario(file, text)?, dir)
    }

    /// The planning problem (objective weights resolved).
    pub fn problem(&self) -> Result<Problem, ProblemError> {
        let objective = match &self.objective {
            ObjectiveSpec::Trace => Objective::Trace,
            ObjectiveSpec::Weighted(w) => Objective::Weighted(w.clone()),
            ObjectiveSpec::Lqg => {
                // E is positive definite, but the recursion can still overflow
                // (a large A over a long horizon) and then E + BᵀMB is no
                // longer positive definite.
                let lqr = self.lqr().map_err(ProblemError::Lqr)?;
                Objective::Lqg(lqr::lqg_weights(&self.model, &lqr))
            }
        };
        Problem::with_timeline(
            self.model.clone(),
            objective,
            self.slots_per_step,
            self.round_robin_order.clone(),
            &self.timeline,
        )
    }

    /// Finite-horizon LQR gains of the model.
    pub fn lqr(&self) -> Result<lqr::FiniteLqr, lqr::RiccatiError> {
        let m = &self.model;
        lqr::finite_horizon(&m.a, &m.b, &m.d, &m.e, m.horizon)
    }

    /// [`Scenario::lqr`] with a failure as bad input naming what it runs on:
    /// every closed loop needs the gains, so a recursion that breaks down is
    /// the scenario's fault, found by `check` before anything runs.
    pub fn lqr_checked(&self) -> Result<lqr::FiniteLqr, ScenarioError> {
        self.lqr().map_err(|e| {
            let largest = self.model.a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            ScenarioError {
                file: self.file.clone(),
                field: "model".into(),
                message: format!(
                    "the LQR recursion (Eq. lqrUpdate) over the {} slots fails: {e}; check \
                     model.A (largest |entry| {largest:e}), model.B, cost.D and cost.E",
                    self.model.horizon
                ),
            }
        })
    }
}

/// The scenario file as written (TOML with its schema), before any check;
/// a schema error names the key's path and the line.
fn raw_scenario(file: &str, text: &str) -> Result<RawScenario, ScenarioError> {
    let err = |field: &str, message: String| ScenarioError {
        file: file.to_string(),
        field: one_line(field),
        message: one_line(&message),
    };
    let de = toml::Deserializer::new(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let mut msg = inner.message().replace('\n', " ");
        if let Some(span) = inner.span() {
            let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
            msg = format!("{msg} (line {line})");
        }
        // An unknown key is its own path segment, and a quoted key can
        // be blank (`' ' = 1`): name the table instead of nothing.
        let field = if path == "." || path.trim().is_empty() {
            "(top level)".to_string()
        } else {
            path
        };
        err(&field, msg)
    })
}
