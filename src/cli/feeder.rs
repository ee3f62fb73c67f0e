//! `gridpoll feeder`: write a scenario from feeder data.

use super::common::{emit, Failure};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub(super) struct FeederArgs {
    /// Directory with buses.csv and lines.csv.
    #[arg(long, default_value = "scenarios/data/ieee33-baran-wu")]
    pub(super) data: PathBuf,
    /// Write the scenario here (default: standard output).
    #[arg(long, value_name = "FILE.toml")]
    pub(super) out: Option<PathBuf>,
    /// Overwrite an existing --out file.
    #[arg(long)]
    pub(super) force: bool,
    /// Buses with a reactive-power DER, comma-separated (default 12,18,22,25,30,33).
    #[arg(long, value_delimiter = ',')]
    pub(super) der_buses: Option<Vec<usize>>,
    /// Voltage meters as BUS:NOISE_STD_PU, comma-separated
    /// (default 6:0.001,9:0.001,14:0.001,18:0.005,22:0.005,25:0.005,29:0.005,33:0.005).
    #[arg(long, value_delimiter = ',', value_name = "BUS:STD")]
    pub(super) sensors: Option<Vec<String>>,
    /// MVAr of one DER input unit (default 0.1).
    #[arg(long)]
    pub(super) der_step_mvar: Option<f64>,
    /// Per-unit voltage of one state unit (default 0.01).
    #[arg(long)]
    pub(super) voltage_unit_pu: Option<f64>,
    /// a in A = a·I + c·X/λmax(X) (default 0.99).
    #[arg(long)]
    pub(super) a_self: Option<f64>,
    /// c in A = a·I + c·X/λmax(X) (default 0.04).
    #[arg(long)]
    pub(super) a_coupling: Option<f64>,
    /// Per-step load fluctuation, fraction of each bus load (default 0.05).
    #[arg(long)]
    pub(super) load_fluctuation: Option<f64>,
    /// Per-bus process-noise floor, p.u. standard deviation (default 1e-4).
    #[arg(long)]
    pub(super) noise_floor_std_pu: Option<f64>,
    /// Uniform load step creating x0, fraction of load (default 0.2).
    #[arg(long)]
    pub(super) load_step: Option<f64>,
    /// D = w·I (default 1).
    #[arg(long)]
    pub(super) deviation_weight: Option<f64>,
    /// E = c·I (default 5).
    #[arg(long)]
    pub(super) der_cost: Option<f64>,
    /// Horizon K (default 40).
    #[arg(long)]
    pub(super) horizon: Option<usize>,
    /// schedule.window (default 3).
    #[arg(long)]
    pub(super) window: Option<usize>,
    /// schedule.slots_per_step (default 1).
    #[arg(long)]
    pub(super) slots_per_step: Option<usize>,
    /// simulation.runs (default 200).
    #[arg(long)]
    pub(super) runs: Option<usize>,
    /// simulation.seed (default 1).
    #[arg(long)]
    pub(super) seed: Option<u64>,
}

/// `gridpoll feeder`: the IEEE 33-bus scenario from the CSV data.
pub(super) fn feeder_command(a: FeederArgs) -> Result<(), Failure> {
    use crate::feeder::{FeederOptions, SensorSpec};
    let mut o = FeederOptions::default();
    if let Some(v) = a.der_buses {
        o.der_buses = v;
    }
    if let Some(list) = &a.sensors {
        o.sensors = list
            .iter()
            .map(|s| {
                let bad = || {
                    Failure::input(format!(
                        "gridpoll: --sensors {s}: expected BUS:NOISE_STD_PU (e.g. 18:0.005)"
                    ))
                };
                let (b, n) = s.split_once(':').ok_or_else(bad)?;
                Ok(SensorSpec {
                    bus: b.trim().parse().map_err(|_| bad())?,
                    noise_std_pu: n.trim().parse().map_err(|_| bad())?,
                })
            })
            .collect::<Result<_, Failure>>()?;
    }
    macro_rules! set {
        ($($f:ident),*) => { $( if let Some(v) = a.$f { o.$f = v; } )* };
    }
    set!(
        der_step_mvar,
        voltage_unit_pu,
        a_self,
        a_coupling,
        load_fluctuation,
        noise_floor_std_pu,
        load_step,
        deviation_weight,
        der_cost,
        horizon,
        window,
        slots_per_step,
        runs,
        seed
    );
    if let Some(p) = &a.out {
        crate::output::check(p, a.force, &[], "--out").map_err(Failure::input)?;
    }
    let text = crate::feeder::ieee33_scenario(&a.data, &o)
        .map_err(|e| Failure::input(format!("gridpoll: feeder: {e}")))?;
    // What is written must be a scenario gridpoll accepts.
    let label = a
        .out
        .as_ref()
        .map_or("(feeder output)".to_string(), |p| p.display().to_string());
    crate::scenario::Scenario::parse(&label, &text).map_err(|e| Failure::input(e.to_string()))?;
    match &a.out {
        Some(p) => crate::output::write(p, text.as_bytes()).map_err(Failure::other),
        None => emit(&text),
    }
}
