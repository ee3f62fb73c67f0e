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
//! error names the section's field or the case file's line.

use crate::events::{LoadStep, LossPlanning, NoiseRegime, Timeline};
use crate::lqr;
use crate::model::{Model, Objective, Sensor};
use crate::problem::{Problem, ProblemError};
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::path::Path;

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

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    description: String,
    horizon: i64,
    model: Option<RawModel>,
    cost: Option<RawCost>,
    #[serde(default)]
    sensors: Option<Vec<RawSensor>>,
    feeder: Option<RawFeeder>,
    #[serde(default)]
    schedule: RawSchedule,
    #[serde(default)]
    simulation: RawSimulation,
    #[serde(default)]
    events: Vec<RawEvent>,
}

/// The `[feeder]` section: a MATPOWER case and the options of its model
/// (`crate::feeder::ImportOptions`; every key optional but `matpower`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFeeder {
    matpower: String,
    dynamics: Option<String>,
    rho: Option<f64>,
    walk_step: Option<f64>,
    a_self: Option<f64>,
    a_coupling: Option<f64>,
    load_fluctuation: Option<f64>,
    der_buses: Option<Vec<i64>>,
    der_step_mvar: Option<f64>,
    meters: Option<Vec<RawMeterClass>>,
    voltage_unit_pu: Option<f64>,
    noise_floor_std_pu: Option<f64>,
    load_step: Option<f64>,
    deviation_weight: Option<f64>,
    der_cost: Option<f64>,
    /// DER reactive capability, MVAr each way: one number or one per DER.
    q_max_mvar: Option<RawNumbers>,
}

/// One number, or a list of them.
#[derive(Deserialize)]
#[serde(untagged)]
enum RawNumbers {
    One(f64),
    Many(Vec<f64>),
}

/// One `[[feeder.meters]]` class: meters sharing a noise level.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMeterClass {
    name: Option<String>,
    std: f64,
    buses: RawBuses,
}

/// A list of bus numbers, or `"all"` / `"leaves"`.
#[derive(Deserialize)]
#[serde(untagged)]
enum RawBuses {
    List(Vec<i64>),
    Word(String),
}

/// One `[[events]]` entry; which fields apply depends on `kind`
/// (see [`crate::events`]), and a field that does not apply is an error.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct RawEvent {
    kind: String,
    at: Option<i64>,
    until: Option<i64>,
    sensor: Option<i64>,
    delta: Option<Vec<f64>>,
    R: Option<Vec<Vec<f64>>>,
    Q: Option<Vec<Vec<f64>>>,
    p: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct RawModel {
    A: Vec<Vec<f64>>,
    B: Vec<Vec<f64>>,
    Q: Vec<Vec<f64>>,
    x0: Vec<f64>,
    x0_hat: Vec<f64>,
    P0: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct RawCost {
    D: Vec<Vec<f64>>,
    E: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct RawSensor {
    name: Option<String>,
    H: Vec<Vec<f64>>,
    R: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct RawSchedule {
    #[serde(default = "default_objective")]
    objective: String,
    W: Option<Vec<Vec<f64>>>,
    round_robin_order: Option<Vec<i64>>,
    #[serde(default = "default_window")]
    window: i64,
    #[serde(default = "default_one")]
    slots_per_step: i64,
    compare: Option<Vec<String>>,
    #[serde(default = "default_baseline")]
    baseline: String,
    #[serde(default = "default_loss_planning")]
    loss_planning: String,
}

impl Default for RawSchedule {
    fn default() -> Self {
        RawSchedule {
            objective: default_objective(),
            W: None,
            round_robin_order: None,
            window: default_window(),
            slots_per_step: 1,
            compare: None,
            baseline: default_baseline(),
            loss_planning: default_loss_planning(),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSimulation {
    #[serde(default = "default_runs")]
    runs: i64,
    #[serde(default = "default_one")]
    seed: i64,
    /// What the closed loop's plant is: `"linear"` (the model) or `"ac"`.
    truth: Option<String>,
}

impl Default for RawSimulation {
    fn default() -> Self {
        RawSimulation {
            runs: default_runs(),
            seed: 1,
            truth: None,
        }
    }
}

fn default_objective() -> String {
    "trace".into()
}
fn default_window() -> i64 {
    5
}
fn default_one() -> i64 {
    1
}
fn default_baseline() -> String {
    "round-robin".into()
}
fn default_loss_planning() -> String {
    "expected".into()
}
fn default_runs() -> i64 {
    1000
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
    /// `[simulation] truth`: what the closed loop's plant is
    /// (`crate::truth::Plant::of` builds it).
    pub truth: crate::truth::TruthKind,
}

impl Scenario {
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
        let err = |field: &str, message: String| ScenarioError {
            file: file.to_string(),
            field: one_line(field),
            message: one_line(&message),
        };
        let de = toml::Deserializer::new(text);
        let raw: RawScenario = serde_path_to_error::deserialize(de).map_err(|e| {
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
        })?;
        validate(file, text, raw, dir)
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
}

fn validate(
    file: &str,
    text: &str,
    raw: RawScenario,
    dir: &Path,
) -> Result<Scenario, ScenarioError> {
    let err = |field: &str, message: String| ScenarioError {
        file: file.to_string(),
        field: one_line(field),
        message: one_line(&message),
    };
    if raw.horizon < 1 {
        return Err(err(
            "horizon",
            format!("must be at least 1 ({})", raw.horizon),
        ));
    }
    if raw.horizon as u64 > MAX_HORIZON {
        return Err(err(
            "horizon",
            format!("{} exceeds the limit of {MAX_HORIZON} slots", raw.horizon),
        ));
    }
    let horizon = raw.horizon as usize;
    let (a, b, q, x0, x0_hat, p0, d, e, sensors, feeder) = match &raw.feeder {
        Some(f) => {
            for (given, key) in [
                (raw.model.is_some(), "model"),
                (raw.cost.is_some(), "cost"),
                (raw.sensors.is_some(), "sensors"),
            ] {
                if given {
                    return Err(err(
                        key,
                        format!(
                            "a scenario with a [feeder] section derives [model], [cost] and \
                             [[sensors]] from the case; remove the [{key}] given here"
                        ),
                    ));
                }
            }
            let ((a, b, q, x0, x0_hat, p0, d, e, sensors), info) =
                feeder_model(&err, f, dir, horizon)?;
            (a, b, q, x0, x0_hat, p0, d, e, sensors, info)
        }
        None => {
            let missing = |key: &str| {
                err(
                    key,
                    format!(
                        "missing: give [{key}] (or a [feeder] section that derives the model \
                         from a MATPOWER case)"
                    ),
                )
            };
            let m = raw.model.as_ref().ok_or_else(|| missing("model"))?;
            let c = raw.cost.as_ref().ok_or_else(|| missing("cost"))?;
            let (a, b, q, x0, x0_hat, p0, d, e, sensors) =
                explicit_model(&err, m, c, raw.sensors.as_deref().unwrap_or(&[]), horizon)?;
            (a, b, q, x0, x0_hat, p0, d, e, sensors, None)
        }
    };
    let n = a.nrows();
    let n_sensors = sensors.len();
    let rows = (horizon as u64 + 1).saturating_mul(n_sensors as u64);
    if rows > MAX_HORIZON_ENTRIES {
        return Err(err(
            "sensors",
            format!(
                "(K + 1) · N = {} · {n_sensors} availability entries exceed the limit of {}",
                horizon + 1,
                crate::schedule::fmt_count(MAX_HORIZON_ENTRIES)
            ),
        ));
    }

    let sch = &raw.schedule;
    let objective = match sch.objective.as_str() {
        "trace" => {
            if sch.W.is_some() {
                return Err(err(
                    "schedule.W",
                    "only used with objective = \"weighted\"".into(),
                ));
            }
            ObjectiveSpec::Trace
        }
        "weighted" => {
            let w = sch.W.as_ref().ok_or_else(|| {
                err(
                    "schedule.W",
                    "objective = \"weighted\" needs W (n×n)".into(),
                )
            })?;
            let w = matrix(&err, "schedule.W", w, Some(n), Some(n))?;
            symmetric_psd(&err, "schedule.W", &w, false)?;
            ObjectiveSpec::Weighted(w)
        }
        "lqg" => ObjectiveSpec::Lqg,
        other => {
            return Err(err(
                "schedule.objective",
                format!("must be \"trace\", \"weighted\" or \"lqg\" (\"{other}\")"),
            ))
        }
    };
    if sch.slots_per_step < 1 || sch.slots_per_step as usize > n_sensors {
        return Err(err(
            "schedule.slots_per_step",
            format!(
                "must be between 1 and the {n_sensors} sensors ({})",
                sch.slots_per_step
            ),
        ));
    }
    let choices = binomial(n_sensors as u64, sch.slots_per_step as u64);
    if choices > MAX_CHOICES {
        return Err(err(
            "schedule.slots_per_step",
            format!(
                "C({n_sensors}, {}) = {} selections per slot exceed the limit of {}",
                sch.slots_per_step,
                crate::schedule::fmt_count(choices),
                crate::schedule::fmt_count(MAX_CHOICES)
            ),
        ));
    }
    if sch.window < 1 {
        return Err(err(
            "schedule.window",
            format!("must be at least 1 ({})", sch.window),
        ));
    }
    let order = match &sch.round_robin_order {
        None => (0..n_sensors).collect(),
        Some(o) => {
            if o.is_empty() {
                return Err(err(
                    "schedule.round_robin_order",
                    "must not be empty".into(),
                ));
            }
            let mut out = Vec::with_capacity(o.len());
            for &v in o {
                if v < 1 || v as usize > n_sensors {
                    return Err(err(
                        "schedule.round_robin_order",
                        format!("sensor {v} does not exist (sensors are 1..{n_sensors})"),
                    ));
                }
                out.push(v as usize - 1);
            }
            let mut covered = vec![false; n_sensors];
            out.iter().for_each(|&i| covered[i] = true);
            if let Some(i) = covered.iter().position(|c| !c) {
                return Err(err(
                    "schedule.round_robin_order",
                    format!("never polls sensor {} (every sensor must appear)", i + 1),
                ));
            }
            out
        }
    };
    let compare = sch
        .compare
        .clone()
        .unwrap_or_else(|| vec!["round-robin".into(), "greedy".into(), "sliding".into()]);
    let opts = crate::schedule::SchedulerOptions {
        window: sch.window as usize,
        ..Default::default()
    };
    for (i, name) in compare.iter().enumerate() {
        crate::schedule::from_name(name, &opts)
            .map_err(|e| err(&format!("schedule.compare[{i}]"), e.to_string()))?;
    }
    crate::schedule::from_name(&sch.baseline, &opts)
        .map_err(|e| err("schedule.baseline", e.to_string()))?;
    let sim = &raw.simulation;
    if sim.runs < 1 || sim.runs > 100_000_000 {
        return Err(err(
            "simulation.runs",
            format!("must be between 1 and 1e8 ({})", sim.runs),
        ));
    }
    if sim.seed < 0 {
        return Err(err(
            "simulation.seed",
            format!("must be non-negative ({})", sim.seed),
        ));
    }
    if raw.name.trim().is_empty() {
        return Err(err("name", "must not be empty".into()));
    }
    let truth = match sim.truth.as_deref() {
        None => crate::truth::TruthKind::Linear,
        Some(word) => crate::truth::TruthKind::parse(word).ok_or_else(|| {
            err(
                "simulation.truth",
                format!("must be \"linear\" or \"ac\" (\"{word}\")"),
            )
        })?,
    };
    if truth == crate::truth::TruthKind::Ac {
        match &feeder {
            None => {
                return Err(err(
                    "simulation.truth",
                    "\"ac\" needs a [feeder] section (the AC power flow runs on its network)"
                        .into(),
                ))
            }
            Some(info) if !matches!(info.spec.dynamics, crate::feeder::Dynamics::LoadWalk { .. }) => {
                return Err(err(
                    "simulation.truth",
                    "\"ac\" needs dynamics = \"load-walk\" (the stylised A has no physical load model to put through the AC power flow)"
                        .into(),
                ))
            }
            Some(_) => {}
        }
    }

    let loss_planning = match sch.loss_planning.as_str() {
        "expected" => LossPlanning::Expected,
        "realised" | "realized" => LossPlanning::Realised,
        other => {
            return Err(err(
                "schedule.loss_planning",
                format!("must be \"expected\" or \"realised\" (\"{other}\")"),
            ))
        }
    };
    let timeline = events(
        &err,
        &raw.events,
        horizon,
        &q,
        &sensors,
        sch.slots_per_step as usize,
        loss_planning,
    )?;
    if truth == crate::truth::TruthKind::Ac {
        if timeline.loss.is_some() {
            return Err(err(
                "simulation.truth",
                "\"ac\" cannot be combined with packet_loss events yet (the lossy filter runs on the linear truth only)".into(),
            ));
        }
        if timeline.regimes.iter().any(|r| r.q != q) {
            return Err(err(
                "simulation.truth",
                "\"ac\" cannot follow an event that changes Q (the AC truth draws its process noise as the load walk of [feeder]); change R only, or use truth = \"linear\"".into(),
            ));
        }
    }
    if timeline.loss.is_some() && objective == ObjectiveSpec::Lqg {
        return Err(err(
            "schedule.objective",
            "\"lqg\" cannot be planned with packet_loss events (the true error moment \
             depends on which reports arrived); use \"trace\" or \"weighted\""
                .into(),
        ));
    }
    let model = Model {
        a,
        b,
        q,
        d,
        e,
        sensors,
        x0,
        x0_hat,
        p0,
        horizon,
    };
    Ok(Scenario {
        file: file.to_string(),
        source: text.to_string(),
        name: raw.name,
        description: raw.description,
        model,
        objective,
        slots_per_step: sch.slots_per_step as usize,
        round_robin_order: order,
        window: sch.window as usize,
        compare,
        baseline: sch.baseline.clone(),
        runs: sim.runs as usize,
        seed: sim.seed as u64,
        timeline,
        feeder,
        truth,
    })
}

type ModelParts = (
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    DVector<f64>,
    DVector<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    Vec<Sensor>,
);

/// `[model]`, `[cost]` and `[[sensors]]` as written.
fn explicit_model(
    err: &ErrFn,
    raw_model: &RawModel,
    raw_cost: &RawCost,
    raw_sensors: &[RawSensor],
    horizon: usize,
) -> Result<ModelParts, ScenarioError> {
    let m = raw_model;
    let a = matrix(&err, "model.A", &m.A, None, None)?;
    let n = a.nrows();
    if n != a.ncols() {
        return Err(err(
            "model.A",
            format!("must be square, is {}×{}", n, a.ncols()),
        ));
    }
    let b = matrix(&err, "model.B", &m.B, Some(n), None)?;
    let entries = (horizon as u64 + 1).saturating_mul((n * n) as u64);
    if entries > MAX_HORIZON_ENTRIES {
        return Err(err(
            "horizon",
            format!(
                "(K + 1) · n² = {} · {n}² = {} stored numbers exceed the limit of {} \
                 (shorten the horizon or the state)",
                horizon + 1,
                crate::schedule::fmt_count(entries),
                crate::schedule::fmt_count(MAX_HORIZON_ENTRIES)
            ),
        ));
    }
    let q = matrix(&err, "model.Q", &m.Q, Some(n), Some(n))?;
    symmetric_psd(&err, "model.Q", &q, false)?;
    let x0 = vector(&err, "model.x0", &m.x0, n)?;
    let x0_hat = vector(&err, "model.x0_hat", &m.x0_hat, n)?;
    let p0 = matrix(&err, "model.P0", &m.P0, Some(n), Some(n))?;
    symmetric_psd(&err, "model.P0", &p0, false)?;
    let d = matrix(&err, "cost.D", &raw_cost.D, Some(n), Some(n))?;
    symmetric_psd(&err, "cost.D", &d, false)?;
    let e = matrix(
        &err,
        "cost.E",
        &raw_cost.E,
        Some(b.ncols()),
        Some(b.ncols()),
    )?;
    symmetric_psd(&err, "cost.E", &e, true)?;

    if raw_sensors.is_empty() {
        return Err(err(
            "sensors",
            "at least one [[sensors]] entry is required".into(),
        ));
    }
    if raw_sensors.len() > MAX_SENSORS {
        return Err(err(
            "sensors",
            format!(
                "{} sensors exceed the limit of {MAX_SENSORS}",
                raw_sensors.len()
            ),
        ));
    }
    let mut sensors = Vec::with_capacity(raw_sensors.len());
    for (i, s) in raw_sensors.iter().enumerate() {
        let field = |f: &str| format!("sensors[{i}].{f}");
        let h = matrix(&err, &field("H"), &s.H, None, Some(n))?;
        let r = matrix(&err, &field("R"), &s.R, Some(h.nrows()), Some(h.nrows()))?;
        symmetric_psd(&err, &field("R"), &r, true)?;
        let name = s.name.clone().unwrap_or_else(|| format!("S{}", i + 1));
        let sensor = Sensor::new(name, h, r)
            .ok_or_else(|| err(&field("R"), "must be positive definite".into()))?;
        sensors.push(sensor);
    }
    Ok((a, b, q, x0, x0_hat, p0, d, e, sensors))
}

/// A `[feeder]` section: the case read (relative to `dir`), imported and
/// modelled with the section's options; every error names the section's
/// field or the case file's line.
fn feeder_model(
    err: &ErrFn,
    f: &RawFeeder,
    dir: &Path,
    horizon: usize,
) -> Result<(ModelParts, Option<crate::feeder::FeederInfo>), ScenarioError> {
    use crate::feeder::{self as fd, Dynamics, FeederError, MeterClass, MeterSet};
    let mut o = fd::ImportOptions::default();
    let positive = |key: &str, v: Option<f64>, default: f64| -> Result<f64, ScenarioError> {
        match v {
            None => Ok(default),
            Some(x) if x > 0.0 && x.is_finite() => Ok(x),
            Some(x) => Err(err(
                &format!("feeder.{key}"),
                format!("must be positive and finite ({x})"),
            )),
        }
    };
    let non_negative = |key: &str, v: Option<f64>, default: f64| -> Result<f64, ScenarioError> {
        match v {
            None => Ok(default),
            Some(x) if x >= 0.0 && x.is_finite() => Ok(x),
            Some(x) => Err(err(
                &format!("feeder.{key}"),
                format!("must be non-negative and finite ({x})"),
            )),
        }
    };
    let dynamics = f.dynamics.as_deref().unwrap_or("load-walk");
    let (walk_keys, stylised_keys) = (
        [
            (f.rho.is_some(), "rho"),
            (f.walk_step.is_some(), "walk_step"),
        ],
        [
            (f.a_self.is_some(), "a_self"),
            (f.a_coupling.is_some(), "a_coupling"),
            (f.load_fluctuation.is_some(), "load_fluctuation"),
        ],
    );
    o.dynamics = match dynamics {
        "load-walk" => {
            if let Some((_, key)) = stylised_keys.iter().find(|(g, _)| *g) {
                return Err(err(
                    &format!("feeder.{key}"),
                    "applies to dynamics = \"stylised\" only".into(),
                ));
            }
            let rho = f.rho.unwrap_or(1.0);
            if !(rho > 0.0 && rho <= 1.0) {
                return Err(err(
                    "feeder.rho",
                    format!("must be in (0, 1] (1: a random walk) ({rho})"),
                ));
            }
            Dynamics::LoadWalk {
                rho,
                step: non_negative("walk_step", f.walk_step, fd::DEFAULT_WALK_STEP)?,
            }
        }
        "stylised" => {
            if let Some((_, key)) = walk_keys.iter().find(|(g, _)| *g) {
                return Err(err(
                    &format!("feeder.{key}"),
                    "applies to dynamics = \"load-walk\" only".into(),
                ));
            }
            let d = fd::FeederOptions::default();
            let finite = |key: &str, v: Option<f64>, default: f64| match v {
                Some(x) if !x.is_finite() => Err(err(
                    &format!("feeder.{key}"),
                    format!("must be finite ({x})"),
                )),
                _ => Ok(v.unwrap_or(default)),
            };
            Dynamics::Stylised {
                a_self: finite("a_self", f.a_self, d.a_self)?,
                a_coupling: finite("a_coupling", f.a_coupling, d.a_coupling)?,
                load_fluctuation: non_negative(
                    "load_fluctuation",
                    f.load_fluctuation,
                    d.load_fluctuation,
                )?,
            }
        }
        other => {
            return Err(err(
                "feeder.dynamics",
                format!("must be \"load-walk\" or \"stylised\" (\"{other}\")"),
            ))
        }
    };
    o.der_step_mvar = positive("der_step_mvar", f.der_step_mvar, o.der_step_mvar)?;
    o.voltage_unit_pu = positive("voltage_unit_pu", f.voltage_unit_pu, o.voltage_unit_pu)?;
    o.noise_floor_std_pu = positive(
        "noise_floor_std_pu",
        f.noise_floor_std_pu,
        o.noise_floor_std_pu,
    )?;
    o.load_step = non_negative("load_step", f.load_step, o.load_step)?;
    o.deviation_weight = positive("deviation_weight", f.deviation_weight, o.deviation_weight)?;
    o.der_cost = positive("der_cost", f.der_cost, o.der_cost)?;

    // The case, then the tree: errors carry the case file's line.
    let path = dir.join(&f.matpower);
    let case = fd::read_case(&path).map_err(|e| err("feeder.matpower", e.to_string()))?;
    let (tree, _) =
        fd::feeder_from_case(&case).map_err(|e| err("feeder.matpower", e.to_string()))?;
    let case_name = path.display().to_string();
    let bus_of = |key: &str, v: i64| -> Result<usize, ScenarioError> {
        let ok = usize::try_from(v)
            .ok()
            .and_then(|b| tree.index_of(b).map(|k| (b, k)));
        match ok {
            Some((b, k)) if k > 0 => Ok(b),
            Some(_) => Err(err(
                key,
                format!("bus {v} is the slack bus of {case_name}, whose voltage is fixed"),
            )),
            None => Err(err(key, format!("bus {v} is not a bus of {case_name}"))),
        }
    };
    if let Some(list) = &f.der_buses {
        if list.is_empty() {
            return Err(err("feeder.der_buses", "must not be empty".into()));
        }
        let mut buses = Vec::with_capacity(list.len());
        for (i, &v) in list.iter().enumerate() {
            let b = bus_of(&format!("feeder.der_buses[{i}]"), v)?;
            if buses.contains(&b) {
                return Err(err(
                    &format!("feeder.der_buses[{i}]"),
                    format!("bus {b} listed twice"),
                ));
            }
            buses.push(b);
        }
        o.der_buses = Some(buses);
    }
    if let Some(classes) = &f.meters {
        if classes.is_empty() {
            return Err(err("feeder.meters", "must not be empty".into()));
        }
        let mut out = Vec::with_capacity(classes.len());
        let mut named: Vec<(usize, String)> = Vec::new();
        for (c, class) in classes.iter().enumerate() {
            let key = |k: &str| format!("feeder.meters[{c}].{k}");
            if !(class.std > 0.0 && class.std.is_finite()) {
                return Err(err(
                    &key("std"),
                    format!("must be positive and finite ({})", class.std),
                ));
            }
            let buses = match &class.buses {
                RawBuses::Word(w) if w == "all" => MeterSet::All,
                RawBuses::Word(w) if w == "leaves" => MeterSet::Leaves,
                RawBuses::Word(w) => {
                    return Err(err(
                        &key("buses"),
                        format!("must be a list of bus numbers, \"all\" or \"leaves\" (\"{w}\")"),
                    ))
                }
                RawBuses::List(list) => {
                    let mut buses = Vec::with_capacity(list.len());
                    for (i, &v) in list.iter().enumerate() {
                        let k = format!("feeder.meters[{c}].buses[{i}]");
                        let b = bus_of(&k, v)?;
                        if let Some((_, other)) = named.iter().find(|(x, _)| *x == b) {
                            return Err(err(&k, format!("bus {b} already has a meter ({other})")));
                        }
                        named.push((b, k));
                        buses.push(b);
                    }
                    MeterSet::Buses(buses)
                }
            };
            out.push(MeterClass {
                name: class
                    .name
                    .clone()
                    .unwrap_or_else(|| format!("class {}", c + 1)),
                std_pu: class.std,
                buses,
            });
        }
        o.meters = out;
    }
    o.horizon = horizon;
    let imp = fd::import_case(case, &o).map_err(|e| match e {
        FeederError::Options(m) => err("feeder", m),
        other => err("feeder.matpower", other.to_string()),
    })?;
    let unit = 1.0 / o.voltage_unit_pu;
    let mut sensors = Vec::with_capacity(imp.model.sensors.len());
    for s in &imp.model.sensors {
        let sensor = Sensor::new(s.name.clone(), s.h.clone(), s.r.clone()).ok_or_else(|| {
            err(
                "feeder.meters",
                format!("the noise of the meter at bus {} gives R = 0", s.bus),
            )
        })?;
        debug_assert!((s.r[(0, 0)] - (s.noise_std_pu * unit).powi(2)).abs() <= 1e-12);
        sensors.push(sensor);
    }
    let (mut info, m) = fd::FeederInfo::from_imported(imp, path);
    if let Some(q) = &f.q_max_mvar {
        let per_der = match q {
            RawNumbers::One(v) => vec![*v; info.spec.der_buses.len()],
            RawNumbers::Many(v) => v.clone(),
        };
        info.set_q_max(&per_der)
            .map_err(|m| err("feeder.q_max_mvar", m))?;
    }
    Ok((
        (m.a, m.b, m.q, m.x0, m.x0_hat, m.p0, m.d, m.e, sensors),
        Some(info),
    ))
}

/// Validates `[[events]]` into a [`Timeline`].
fn events(
    err: &ErrFn,
    raw: &[RawEvent],
    horizon: usize,
    q: &DMatrix<f64>,
    sensors: &[Sensor],
    slots_per_step: usize,
    loss_planning: LossPlanning,
) -> Result<Timeline, ScenarioError> {
    let n = q.nrows();
    let n_sensors = sensors.len();
    let k_max = horizon as i64;
    let mut timeline = Timeline {
        loss_planning,
        ..Timeline::default()
    };
    let mut available = vec![vec![true; n_sensors]; horizon];
    // Which event took each sensor away at each slot (for the message).
    let mut outage_of = vec![vec![None::<usize>; n_sensors]; horizon];
    let mut loss = vec![vec![0.0; n_sensors]; horizon];
    let mut loss_of = vec![vec![None::<usize>; n_sensors]; horizon];
    // (slot index, event index, target: None = Q, Some(i) = R_i, value)
    let mut changes: Vec<(usize, usize, Option<usize>, DMatrix<f64>)> = Vec::new();
    for (e, ev) in raw.iter().enumerate() {
        let field = |f: &str| format!("events[{e}].{f}");
        let allowed: &[&str] = match ev.kind.as_str() {
            "load_step" => &["at", "delta"],
            "sensor_outage" => &["at", "until", "sensor"],
            "noise_change" => &["at", "sensor", "R", "Q"],
            "packet_loss" => &["at", "until", "sensor", "p"],
            other => {
                return Err(err(
                    &field("kind"),
                    format!(
                        "must be \"load_step\", \"sensor_outage\", \"noise_change\" or \
                         \"packet_loss\" (\"{other}\")"
                    ),
                ))
            }
        };
        let present = [
            ("at", ev.at.is_some()),
            ("until", ev.until.is_some()),
            ("sensor", ev.sensor.is_some()),
            ("delta", ev.delta.is_some()),
            ("R", ev.R.is_some()),
            ("Q", ev.Q.is_some()),
            ("p", ev.p.is_some()),
        ];
        if let Some((name, _)) = present.iter().find(|(f, on)| *on && !allowed.contains(f)) {
            return Err(err(
                &field(name),
                format!("does not apply to kind = \"{}\"", ev.kind),
            ));
        }
        let slot_of = |name: &str, v: Option<i64>, default: Option<i64>, hi: i64| {
            let v = v.or(default).ok_or_else(|| {
                err(
                    &field(name),
                    format!("is required for kind = \"{}\"", ev.kind),
                )
            })?;
            if v < 1 || v > hi {
                return Err(err(
                    &field(name),
                    format!("slot {v} is outside 1..={hi} (horizon = {horizon})"),
                ));
            }
            Ok(v as usize)
        };
        let sensor_of = |v: i64| {
            if v < 1 || v as usize > n_sensors {
                return Err(err(
                    &field("sensor"),
                    format!("sensor {v} does not exist (sensors are 1..{n_sensors})"),
                ));
            }
            Ok(v as usize - 1)
        };
        let needs_sensor = || {
            ev.sensor.ok_or_else(|| {
                err(
                    &field("sensor"),
                    format!("is required for kind = \"{}\"", ev.kind),
                )
            })
        };
        match ev.kind.as_str() {
            "load_step" => {
                let at = slot_of("at", ev.at, None, k_max)?;
                let d = ev.delta.as_ref().ok_or_else(|| {
                    err(
                        &field("delta"),
                        "is required for kind = \"load_step\"".into(),
                    )
                })?;
                let delta = vector(err, &field("delta"), d, n)?;
                timeline
                    .descriptions
                    .push(format!("load step at slot {at}: Δx += {:?}", d));
                timeline.load_steps.push(LoadStep {
                    slot: at - 1,
                    delta,
                });
            }
            "sensor_outage" | "packet_loss" => {
                let at = slot_of("at", ev.at, Some(1), k_max)?;
                let until = slot_of("until", ev.until, Some(k_max + 1), k_max + 1)?;
                if until <= at {
                    return Err(err(
                        &field("until"),
                        format!("must be after at = {at} (until = {until} is exclusive)"),
                    ));
                }
                let targets: Vec<usize> = if ev.kind == "sensor_outage" {
                    vec![sensor_of(needs_sensor()?)?]
                } else {
                    match ev.sensor {
                        Some(v) => vec![sensor_of(v)?],
                        None => (0..n_sensors).collect(),
                    }
                };
                let who = match ev.sensor {
                    Some(_) => sensors[targets[0]].name.clone(),
                    None => "every sensor".into(),
                };
                if ev.kind == "sensor_outage" {
                    timeline
                        .descriptions
                        .push(format!("{who} out in slots {at}..{}", until - 1));
                    for k in at - 1..until - 1 {
                        for &i in &targets {
                            available[k][i] = false;
                            outage_of[k][i].get_or_insert(e);
                        }
                    }
                } else {
                    let p = ev.p.ok_or_else(|| {
                        err(&field("p"), "is required for kind = \"packet_loss\"".into())
                    })?;
                    if !(0.0..=1.0).contains(&p) {
                        return Err(err(
                            &field("p"),
                            format!("must be a probability in [0, 1] ({p})"),
                        ));
                    }
                    timeline.descriptions.push(format!(
                        "{who}: reports lost with p = {p} in slots {at}..{} (planning: {})",
                        until - 1,
                        loss_planning.label()
                    ));
                    for k in at - 1..until - 1 {
                        for &i in &targets {
                            if let Some(other) = loss_of[k][i] {
                                return Err(err(
                                    &field("at"),
                                    format!(
                                        "overlaps events[{other}]: both set the loss of sensor \
                                         {} at slot {}",
                                        i + 1,
                                        k + 1
                                    ),
                                ));
                            }
                            loss_of[k][i] = Some(e);
                            loss[k][i] = p;
                        }
                    }
                }
            }
            _ => {
                // noise_change
                let at = slot_of("at", ev.at, None, k_max)?;
                let (target, value) = match (&ev.Q, &ev.R) {
                    (Some(_), Some(_)) => {
                        return Err(err(
                            &field("R"),
                            "give either Q or sensor + R, not both".into(),
                        ))
                    }
                    (Some(qm), None) => {
                        if ev.sensor.is_some() {
                            return Err(err(
                                &field("sensor"),
                                "does not apply to a change of Q".into(),
                            ));
                        }
                        let qm = matrix(err, &field("Q"), qm, Some(n), Some(n))?;
                        symmetric_psd(err, &field("Q"), &qm, false)?;
                        (None, qm)
                    }
                    (None, Some(rm)) => {
                        let i = sensor_of(needs_sensor()?)?;
                        let m = sensors[i].dim();
                        let rm = matrix(err, &field("R"), rm, Some(m), Some(m))?;
                        symmetric_psd(err, &field("R"), &rm, true)?;
                        (Some(i), rm)
                    }
                    (None, None) => {
                        return Err(err(
                            &field("R"),
                            "noise_change needs R (with sensor) or Q".into(),
                        ))
                    }
                };
                if let Some(c) = changes.iter().find(|c| c.0 == at - 1 && c.2 == target) {
                    return Err(err(
                        &field("at"),
                        format!("changes the same noise at slot {at} as events[{}]", c.1),
                    ));
                }
                timeline.descriptions.push(match target {
                    None => format!("Q changes from slot {at} on"),
                    Some(i) => format!("R of {} changes from slot {at} on", sensors[i].name),
                });
                changes.push((at - 1, e, target, value));
            }
        }
    }
    for k in 0..horizon {
        let count = available[k].iter().filter(|&&a| a).count();
        if count < slots_per_step {
            let culprits: Vec<String> = outage_of[k]
                .iter()
                .filter_map(|o| o.map(|e| format!("events[{e}]")))
                .collect();
            let last = outage_of[k].iter().flatten().max().copied().unwrap_or(0);
            return Err(err(
                &format!("events[{last}]"),
                format!(
                    "with the outages of {} only {count} of {n_sensors} sensor(s) remain at \
                     slot {} but slots_per_step = {slots_per_step}",
                    culprits.join(", "),
                    k + 1
                ),
            ));
        }
    }
    if available.iter().flatten().any(|a| !a) {
        timeline.availability = Some(available);
    }
    if loss.iter().flatten().any(|&p| p > 0.0) {
        timeline.loss = Some(loss);
    }
    timeline.load_steps.sort_by_key(|l| l.slot);
    // Noise regimes: the state after all changes up to each change slot.
    changes.sort_by_key(|c| (c.0, c.1));
    let mut cur_q = q.clone();
    let mut cur_sensors = sensors.to_vec();
    let mut idx = 0;
    while idx < changes.len() {
        let from = changes[idx].0;
        while idx < changes.len() && changes[idx].0 == from {
            let (_, e, target, value) = &changes[idx];
            match target {
                None => cur_q = value.clone(),
                Some(i) => {
                    let old = &cur_sensors[*i];
                    cur_sensors[*i] = Sensor::new(old.name.clone(), old.h.clone(), value.clone())
                        .ok_or_else(|| {
                        err(
                            &format!("events[{e}].R"),
                            "must be positive definite".into(),
                        )
                    })?;
                }
            }
            idx += 1;
        }
        timeline.regimes.push(NoiseRegime {
            from,
            q: cur_q.clone(),
            sensors: cur_sensors.clone(),
        });
    }
    Ok(timeline)
}

type ErrFn<'a> = dyn Fn(&str, String) -> ScenarioError + 'a;

/// Messages echo what the user wrote (an unknown objective, a scheduler
/// name, a TOML key, a `--set` path, a CSV field); escape control characters
/// and line separators so that every error stays one line. The one place
/// this rule is written: scenario, sweep and feeder messages all use it.
pub fn one_line(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() || matches!(c, '\u{2028}' | '\u{2029}') {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// `C(n, k)`, saturating at `u64::MAX`.
fn binomial(n: u64, k: u64) -> u64 {
    let k = k.min(n.saturating_sub(k));
    let mut acc: u128 = 1;
    for i in 0..k {
        // acc · (n − i) / (i + 1) is C(n, i + 1), an integer at every step.
        acc = acc * u128::from(n - i) / u128::from(i + 1);
        if acc > u128::from(u64::MAX) {
            return u64::MAX;
        }
    }
    acc as u64
}

/// A row-major list of rows → matrix, checking shape and finiteness.
fn matrix(
    err: &ErrFn,
    field: &str,
    rows: &[Vec<f64>],
    want_rows: Option<usize>,
    want_cols: Option<usize>,
) -> Result<DMatrix<f64>, ScenarioError> {
    if rows.is_empty() || rows[0].is_empty() {
        return Err(err(field, "must not be empty".into()));
    }
    let (r, c) = (rows.len(), rows[0].len());
    if r > MAX_STATE_DIM || c > MAX_STATE_DIM {
        return Err(err(
            field,
            format!("{r}×{c} exceeds the size limit of {MAX_STATE_DIM} (state dimension)"),
        ));
    }
    for (i, row) in rows.iter().enumerate() {
        if row.len() != c {
            return Err(err(
                field,
                format!(
                    "row {} has {} entries, row 1 has {c} (rows must have equal length)",
                    i + 1,
                    row.len()
                ),
            ));
        }
        if let Some((j, v)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(err(
                field,
                format!("entry ({}, {}) is not finite ({v})", i + 1, j + 1),
            ));
        }
    }
    if want_rows.is_some_and(|w| w != r) || want_cols.is_some_and(|w| w != c) {
        let want = format!(
            "{}×{}",
            want_rows.map_or("?".to_string(), |v| v.to_string()),
            want_cols.map_or("?".to_string(), |v| v.to_string())
        );
        return Err(err(field, format!("must be {want}, is {r}×{c}")));
    }
    Ok(DMatrix::from_fn(r, c, |i, j| rows[i][j]))
}

fn vector(err: &ErrFn, field: &str, v: &[f64], n: usize) -> Result<DVector<f64>, ScenarioError> {
    if v.len() != n {
        return Err(err(
            field,
            format!("must have {n} entries, has {}", v.len()),
        ));
    }
    if let Some((j, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(err(field, format!("entry {} is not finite ({x})", j + 1)));
    }
    Ok(DVector::from_column_slice(v))
}

/// Symmetric and positive semidefinite (or definite when `strict`), with a
/// relative tolerance so that rounding in a file is not an error.
fn symmetric_psd(
    err: &ErrFn,
    field: &str,
    m: &DMatrix<f64>,
    strict: bool,
) -> Result<(), ScenarioError> {
    let scale = m.amax().max(f64::MIN_POSITIVE);
    let asym = (m - m.transpose()).amax();
    if asym > 1e-9 * scale {
        return Err(err(
            field,
            format!("must be symmetric (max |M − Mᵀ| = {asym:.3e})"),
        ));
    }
    let eig = m.clone().symmetric_eigen();
    let min = eig.eigenvalues.min();
    if strict {
        if min <= 1e-12 * scale {
            return Err(err(
                field,
                format!("must be positive definite (smallest eigenvalue {min:.3e})"),
            ));
        }
    } else if min < -1e-10 * scale {
        return Err(err(
            field,
            format!("must be positive semidefinite (smallest eigenvalue {min:.3e})"),
        ));
    }
    Ok(())
}
