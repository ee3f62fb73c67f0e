//! The scenario file as written: the TOML schema (serde), before any check. Every
//! table denies unknown keys, so a misspelt key is an error, not a silent default.

use super::*;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    pub(super) name: String,
    #[serde(default)]
    pub(super) description: String,
    pub(super) horizon: i64,
    pub(super) model: Option<RawModel>,
    pub(super) cost: Option<RawCost>,
    #[serde(default)]
    pub(super) sensors: Option<Vec<RawSensor>>,
    pub(super) feeder: Option<RawFeeder>,
    #[serde(default)]
    pub(super) schedule: RawSchedule,
    #[serde(default)]
    pub(super) simulation: RawSimulation,
    #[serde(default)]
    pub(super) events: Vec<RawEvent>,
}

/// The `[feeder]` section: a MATPOWER case and the options of its model
/// (`crate::feeder::FeederOptions`; every key optional but `matpower`), or
/// a three-phase OpenDSS script (`opendss`, alone).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFeeder {
    pub(super) matpower: Option<String>,
    pub(super) opendss: Option<String>,
    pub(super) dynamics: Option<String>,
    pub(super) rho: Option<f64>,
    pub(super) walk_step: Option<f64>,
    pub(super) a_self: Option<f64>,
    pub(super) a_coupling: Option<f64>,
    pub(super) load_fluctuation: Option<f64>,
    pub(super) der_buses: Option<Vec<i64>>,
    /// DERs of a three-phase feeder: nodes `"bus.phase"`, or buses (all
    /// their phases).
    pub(super) der_nodes: Option<Vec<RawName>>,
    pub(super) der_step_mvar: Option<f64>,
    pub(super) meters: Option<Vec<RawMeterClass>>,
    pub(super) voltage_unit_pu: Option<f64>,
    pub(super) noise_floor_std_pu: Option<f64>,
    pub(super) load_step: Option<f64>,
    pub(super) deviation_weight: Option<f64>,
    pub(super) der_cost: Option<f64>,
    /// DER reactive capability, MVAr each way: one number or one per DER.
    pub(super) q_max_mvar: Option<RawNumbers>,
    /// A day: the profile file (relative to the scenario's directory).
    pub(super) profile: Option<String>,
    /// The profile row of the scenario's first slot (default 0).
    pub(super) profile_start: Option<i64>,
    /// Minutes per slot of the profile (default 15).
    pub(super) slot_minutes: Option<f64>,
    /// PV sites: buses, and rating in MW (one number or one per site).
    pub(super) pv_buses: Option<Vec<i64>>,
    /// PV sites of a three-phase feeder: nodes or buses (all their phases).
    pub(super) pv_nodes: Option<Vec<RawName>>,
    pub(super) pv_mw: Option<RawNumbers>,
    /// DER inverter rating in MVA (one number or one per DER): the
    /// headroom `√(S² − P(t)²)` replaces `q_max_mvar`.
    pub(super) s_rating_mva: Option<RawNumbers>,
    /// The voltage to regulate toward, p.u.: one number, one per non-slack
    /// bus, or `"operating-point"`.
    pub(super) v_ref: Option<RawVRef>,
}

/// `v_ref`: a number, a list of numbers, or a word.
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum RawVRef {
    One(f64),
    Many(Vec<f64>),
    Word(String),
}

/// One number, or a list of them.
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum RawNumbers {
    One(f64),
    Many(Vec<f64>),
}

/// One `[[feeder.meters]]` class: meters sharing a noise level.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMeterClass {
    pub(super) name: Option<String>,
    pub(super) std: f64,
    pub(super) buses: RawBuses,
}

/// A list of bus numbers, of names (a three-phase feeder's `"bus.phase"`
/// nodes or buses), or `"all"` / `"leaves"`.
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum RawBuses {
    List(Vec<i64>),
    Names(Vec<RawName>),
    Word(String),
}

/// A bus or node of a three-phase feeder: its name, or a bus number
/// written as a number.
#[derive(Deserialize, Clone)]
#[serde(untagged)]
pub(super) enum RawName {
    Number(i64),
    Text(String),
}

impl RawName {
    pub(super) fn text(&self) -> String {
        match self {
            RawName::Number(n) => n.to_string(),
            RawName::Text(t) => t.clone(),
        }
    }
}

/// One `[[events]]` entry; which fields apply depends on `kind`
/// (see [`crate::model::events`]), and a field that does not apply is an error.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub(super) struct RawEvent {
    pub(super) kind: String,
    pub(super) at: Option<i64>,
    pub(super) until: Option<i64>,
    pub(super) sensor: Option<i64>,
    pub(super) delta: Option<Vec<f64>>,
    pub(super) R: Option<Vec<Vec<f64>>>,
    pub(super) Q: Option<Vec<Vec<f64>>>,
    pub(super) p: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub(super) struct RawModel {
    pub(super) A: Vec<Vec<f64>>,
    pub(super) B: Vec<Vec<f64>>,
    pub(super) Q: Vec<Vec<f64>>,
    pub(super) x0: Vec<f64>,
    pub(super) x0_hat: Vec<f64>,
    pub(super) P0: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub(super) struct RawCost {
    pub(super) D: Vec<Vec<f64>>,
    pub(super) E: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub(super) struct RawSensor {
    pub(super) name: Option<String>,
    pub(super) H: Vec<Vec<f64>>,
    pub(super) R: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub(super) struct RawSchedule {
    #[serde(default = "default_objective")]
    pub(super) objective: String,
    pub(super) W: Option<Vec<Vec<f64>>>,
    pub(super) round_robin_order: Option<Vec<i64>>,
    #[serde(default = "default_window")]
    pub(super) window: i64,
    #[serde(default = "default_one")]
    pub(super) slots_per_step: i64,
    pub(super) compare: Option<Vec<String>>,
    #[serde(default = "default_baseline")]
    pub(super) baseline: String,
    #[serde(default = "default_loss_planning")]
    pub(super) loss_planning: String,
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
pub(super) struct RawSimulation {
    #[serde(default = "default_runs")]
    pub(super) runs: i64,
    #[serde(default = "default_one")]
    pub(super) seed: i64,
    /// What the closed loop's plant is: `"linear"` (the model) or `"ac"`.
    pub(super) truth: Option<String>,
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

pub(super) fn default_objective() -> String {
    "trace".into()
}
pub(super) fn default_window() -> i64 {
    5
}
pub(super) fn default_one() -> i64 {
    1
}
pub(super) fn default_baseline() -> String {
    "round-robin".into()
}
pub(super) fn default_loss_planning() -> String {
    "expected".into()
}
pub(super) fn default_runs() -> i64 {
    1000
}
