//! The options of a feeder model — one struct, [`FeederOptions`], for every
//! way in: the IEEE 33-bus CSV data ([`FeederOptions::ieee33`], the stylised
//! dynamics of `scenarios/ieee33.toml`), a MATPOWER case
//! ([`FeederOptions::imported`], the load walk) and a scenario's `[feeder]`
//! section — and their resolution against a network into a [`ModelSpec`].
//!
//! The schedule and simulation counts (horizon, window, runs, seed) are not
//! feeder options: they belong to the scenario, which checks them
//! (`crate::scenario::check_counts`); the scenario writer takes them as
//! [`ScenarioCounts`].

use super::dynamics::{
    build_feeder_model, default_der_buses, resolve_meters, Dynamics, LinearModel, MeterClass,
    MeterSet, ModelSpec,
};
use super::network::Feeder;
use super::Result;

/// Default number of DERs of an imported feeder (sites by
/// [`super::default_der_buses`]).
pub const DEFAULT_DER_COUNT: usize = 6;
/// Default relative per-slot step of every bus load in the load walk.
pub const DEFAULT_WALK_STEP: f64 = 0.02;
/// Default noise of a meter named without its own (an AMI-grade meter,
/// 0.5 % of nominal).
pub const DEFAULT_METER_STD_PU: f64 = 0.005;

/// Builds the gridpoll model from the feeder under `opts` (see
/// [`FeederOptions`] and `super::dynamics` for each choice).
pub fn build_model(feeder: &Feeder, opts: &FeederOptions) -> Result<LinearModel> {
    build_feeder_model(feeder, &opts.resolve(feeder)?)
}

/// Every modelling choice of a feeder model. The two constructors hold the
/// defaults of the two data sources; a scenario's `[feeder]` section starts
/// from [`FeederOptions::imported`].
#[derive(Debug, Clone, PartialEq)]
pub struct FeederOptions {
    /// How the state evolves (`papers/feeder-model.md` derives both).
    pub dynamics: Dynamics,
    /// DER buses (one input each); `None`: the [`DEFAULT_DER_COUNT`] largest
    /// loads ([`default_der_buses`]).
    pub der_buses: Option<Vec<usize>>,
    /// MVAr of one input unit (default 0.1 MVAr).
    pub der_step_mvar: f64,
    /// Meter classes, resolved in order by [`resolve_meters`].
    pub meters: Vec<MeterClass>,
    /// Per-unit voltage of one state unit (default 0.01: state in % of
    /// nominal), for numerical scaling.
    pub voltage_unit_pu: f64,
    /// Standard deviation (p.u.) of an independent per-bus noise added to
    /// `Q` (unmodelled dynamics) so that `Q` is positive definite
    /// (default 1e-4 p.u. = 0.01 %).
    pub noise_floor_std_pu: f64,
    /// Uniform load step (fraction of every bus load) that creates `x0`
    /// (default 0.2). `P0 = x0 x0ᵀ + (per-bus independent steps of the same
    /// relative size) + floor`: a common-mode step of unknown size (one
    /// standard deviation = `x0`) plus per-bus scatter.
    pub load_step: f64,
    /// `D = deviation_weight · I` (default 1 per (state unit)²).
    pub deviation_weight: f64,
    /// `E = der_cost · I` (default 5 per (DER step)², the seed paper's E).
    pub der_cost: f64,
}

impl FeederOptions {
    /// The IEEE 33-bus CSV data's defaults, which reproduce
    /// `scenarios/ieee33.toml`: the stylised dynamics
    /// ([`Dynamics::default_stylised`]); DERs at 12, 18, 22, 25, 30, 33 — the
    /// ends of all four branches of the feeder (18, 22, 25, 33), where the
    /// voltage is lowest and `X_jj` largest, plus the middle of the long
    /// trunk (12) and bus 30 with the feeder's largest reactive load
    /// (600 kvar, the classic capacitor location); eight meters: feeder
    /// monitors (0.1 % noise) at the trunk buses 6 (junction of the 26–33
    /// lateral), 9 and 14, inverter/AMI-grade meters (0.5 %) at the lateral
    /// ends 18, 22, 25, 33 and mid-lateral 29. The noisy meters sit where the
    /// unstable mode lives, so the scheduler has a real trade-off (the seed
    /// paper's noisy sensor 3 plays this role).
    pub fn ieee33() -> Self {
        let class = |name: &str, std_pu, buses: &[usize]| MeterClass {
            name: name.into(),
            std_pu,
            buses: MeterSet::Buses(buses.to_vec()),
        };
        FeederOptions {
            dynamics: Dynamics::default_stylised(),
            der_buses: Some(vec![12, 18, 22, 25, 30, 33]),
            meters: vec![
                class("feeder monitor", 0.001, &[6, 9, 14]),
                class("AMI", 0.005, &[18, 22, 25, 29, 33]),
            ],
            ..FeederOptions::imported()
        }
    }

    /// The defaults of an imported MATPOWER case (`gridpoll feeder
    /// --matpower`, a scenario's `[feeder]` section): the load walk with
    /// `ρ = 1` and a step of [`DEFAULT_WALK_STEP`], the default DER sites,
    /// one AMI class (0.5 %) at every lateral end.
    pub fn imported() -> Self {
        FeederOptions {
            dynamics: Dynamics::LoadWalk {
                rho: 1.0,
                step: DEFAULT_WALK_STEP,
            },
            der_buses: None,
            der_step_mvar: 0.1,
            meters: vec![MeterClass {
                name: "AMI".into(),
                std_pu: DEFAULT_METER_STD_PU,
                buses: MeterSet::Leaves,
            }],
            voltage_unit_pu: 0.01,
            noise_floor_std_pu: 1e-4,
            load_step: 0.2,
            deviation_weight: 1.0,
            der_cost: 5.0,
        }
    }

    /// The options resolved against `feeder`: DER buses and meters named
    /// (the buses themselves are checked when the model is built).
    pub fn resolve(&self, feeder: &Feeder) -> Result<ModelSpec> {
        Ok(ModelSpec {
            dynamics: self.dynamics.clone(),
            der_buses: match &self.der_buses {
                Some(b) => b.clone(),
                None => default_der_buses(feeder, DEFAULT_DER_COUNT),
            },
            der_step_mvar: self.der_step_mvar,
            sensors: resolve_meters(feeder, &self.meters)?,
            voltage_unit_pu: self.voltage_unit_pu,
            noise_floor_std_pu: self.noise_floor_std_pu,
            load_step: self.load_step,
            deviation_weight: self.deviation_weight,
            der_cost: self.der_cost,
        })
    }
}

/// What a written scenario says besides the model: `horizon`,
/// `[schedule] window` and `slots_per_step`, `[simulation] runs` and `seed`.
/// Carried to the writer only; the scenario loader checks them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScenarioCounts {
    pub horizon: usize,
    pub window: usize,
    pub slots_per_step: usize,
    pub runs: usize,
    pub seed: u64,
}

impl ScenarioCounts {
    /// `scenarios/ieee33.toml`'s: 40 slots, window 3, one sensor per slot,
    /// 200 runs, seed 1.
    pub fn ieee33() -> Self {
        ScenarioCounts {
            horizon: 40,
            window: 3,
            slots_per_step: 1,
            runs: 200,
            seed: 1,
        }
    }

    /// An imported case's: a day of 15-minute slots (96), window 2, one
    /// sensor per slot, 200 runs, seed 1.
    pub fn imported() -> Self {
        ScenarioCounts {
            horizon: 96,
            window: 2,
            ..ScenarioCounts::ieee33()
        }
    }
}
