//! `gridpoll feeder`: write a scenario from feeder data — the IEEE 33-bus
//! CSV data (stylised dynamics, `scenarios/ieee33.toml`) or any radial
//! MATPOWER case (`--matpower`, load-walk dynamics by default).

use super::common::{emit, json_text, record_err, Failure};
use crate::feeder::{
    Dynamics, FeederError, FeederOptions, MeterClass, MeterSet, ScenarioCounts,
    DEFAULT_METER_STD_PU,
};
use crate::output::record::{FeederSeries, Recorder, RecordingLayout, SchedulerTrace};
use crate::scenario::Scenario;
use crate::scenario::TruthKind;
use crate::sim::experiment::TruthCompare;
use crate::sim::truth::Plant;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub(super) struct FeederArgs {
    /// Directory with buses.csv and lines.csv (the CSV path, without --matpower).
    #[arg(long, default_value = "scenarios/data/ieee33-baran-wu")]
    pub(super) data: PathBuf,
    /// A MATPOWER case file (format version 2) of a radial feeder.
    #[arg(long, value_name = "FILE.m", conflicts_with = "data")]
    pub(super) matpower: Option<PathBuf>,
    /// An OpenDSS script of a three-phase feeder: read, solve and print its
    /// summary and node voltages (--out writes a scenario naming it).
    #[arg(long, value_name = "FILE.dss", conflicts_with_all = ["data", "matpower"])]
    pub(super) opendss: Option<PathBuf>,
    /// With --opendss: write the feeder's balanced single-phase
    /// (positive-sequence) equivalent here, as a MATPOWER case.
    #[arg(long, value_name = "OUT.m", requires = "opendss")]
    pub(super) positive_sequence: Option<PathBuf>,
    /// Write the scenario here (default: standard output).
    #[arg(long, value_name = "FILE.toml")]
    pub(super) out: Option<PathBuf>,
    /// Overwrite an existing --out file.
    #[arg(long)]
    pub(super) force: bool,
    /// Print a JSON summary of the feeder and the model instead of the
    /// scenario (the scenario still goes to --out).
    #[arg(long)]
    pub(super) json: bool,
    /// Scenario name (default: the case's function name, or ieee33).
    #[arg(long)]
    pub(super) name: Option<String>,
    /// With --matpower: write every matrix out instead of the compact
    /// `[feeder]` section that names the case file (no AC truth, no DER
    /// limits then).
    #[arg(long)]
    pub(super) expanded: bool,
    /// With --matpower: the plant the closed loop runs on, `linear` (the
    /// model, default) or `ac` (the AC power flow of the case).
    #[arg(long, value_name = "linear|ac")]
    pub(super) truth: Option<String>,
    /// With --matpower: reactive capability of every DER, MVAr each way
    /// (`feeder.q_max_mvar`; default: the generator's limits, else 1).
    #[arg(long, value_name = "MVAR", allow_hyphen_values = true)]
    pub(super) q_max_mvar: Option<String>,
    /// With --matpower: the voltage the controller regulates toward,
    /// `feeder.v_ref`: a per-unit value (1.0: nominal) or `operating-point`
    /// (the case's own operating point; the default without a profile).
    #[arg(long, value_name = "PU|operating-point")]
    pub(super) v_ref: Option<String>,
    /// load-walk (default with --matpower) or stylised (the CSV path's).
    #[arg(long, value_name = "load-walk|stylised")]
    pub(super) dynamics: Option<String>,
    /// Load walk: AR(1) coefficient ρ of the bus loads, A = ρI (default 1: a random walk).
    #[arg(long)]
    pub(super) rho: Option<f64>,
    /// Load walk: per-slot standard deviation of each bus load, fraction of
    /// the load (default 0.02).
    #[arg(long)]
    pub(super) walk_step: Option<f64>,
    /// Buses with a reactive-power DER, comma-separated (default 12,18,22,25,30,33;
    /// with --matpower the 6 largest loads).
    #[arg(long, value_delimiter = ',')]
    pub(super) der_buses: Option<Vec<usize>>,
    /// Voltage meters as BUS:NOISE_STD_PU, `all` (every bus) or `leaves`
    /// (every lateral end), comma-separated; `all` and `leaves` take the buses
    /// not already listed, with --meter-std
    /// (default 6:0.001,9:0.001,14:0.001,18:0.005,22:0.005,25:0.005,29:0.005,33:0.005;
    /// with --matpower `leaves`).
    #[arg(long, value_delimiter = ',', value_name = "BUS:STD|all|leaves")]
    pub(super) sensors: Option<Vec<String>>,
    /// Noise standard deviation (p.u.) of the meters named by `all` or `leaves` (default 0.005).
    #[arg(long)]
    pub(super) meter_std: Option<f64>,
    /// MVAr of one DER input unit (default 0.1).
    #[arg(long)]
    pub(super) der_step_mvar: Option<f64>,
    /// Per-unit voltage of one state unit (default 0.01).
    #[arg(long)]
    pub(super) voltage_unit_pu: Option<f64>,
    /// Stylised: a in A = a·I + c·X/λmax(X) (default 0.99).
    #[arg(long)]
    pub(super) a_self: Option<f64>,
    /// Stylised: c in A = a·I + c·X/λmax(X) (default 0.04).
    #[arg(long)]
    pub(super) a_coupling: Option<f64>,
    /// Stylised: per-step load fluctuation, fraction of each bus load (default 0.05).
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
    /// Horizon K (default 40; with --matpower 96).
    #[arg(long)]
    pub(super) horizon: Option<usize>,
    /// schedule.window (default 3; with --matpower 2).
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

/// `--sensors` items as meter classes (`BUS:STD` one meter each; `all`,
/// `leaves` with `std`, `--meter-std`'s value or the default). A
/// `--meter-std` with neither `all` nor `leaves` among them would set
/// nothing: refused, with the reason.
pub(crate) fn meter_classes(list: &[String], std: Option<f64>) -> Result<Vec<MeterClass>, String> {
    if let Some(v) = std {
        if !list.iter().any(|s| matches!(s.trim(), "all" | "leaves")) {
            return Err(format!(
                "gridpoll: feeder: --meter-std {v}: sets the noise of the meters `all` and \
                 `leaves` add, and --sensors names neither ({}: each BUS:STD has its own); drop \
                 it or add all or leaves",
                crate::util::text::one_line(&list.join(","))
            ));
        }
    }
    let std = std.unwrap_or(DEFAULT_METER_STD_PU);
    list.iter()
        .map(|s| {
            let item = s.trim();
            match item {
                "all" => Ok(MeterClass {
                    name: "all".into(),
                    std_pu: std,
                    buses: MeterSet::All,
                }),
                "leaves" => Ok(MeterClass {
                    name: "leaves".into(),
                    std_pu: std,
                    buses: MeterSet::Leaves,
                }),
                _ => {
                    let bad = || {
                        format!(
                            "gridpoll: --sensors {s}: expected BUS:NOISE_STD_PU (e.g. 18:0.005), \
                             all or leaves"
                        )
                    };
                    let (b, n) = item.split_once(':').ok_or_else(bad)?;
                    let bus: usize = b.trim().parse().map_err(|_| bad())?;
                    let std: f64 = n.trim().parse().map_err(|_| bad())?;
                    Ok(MeterClass {
                        name: format!("bus {bus}"),
                        std_pu: std,
                        buses: MeterSet::Buses(vec![bus]),
                    })
                }
            }
        })
        .collect()
}

/// `gridpoll feeder`: a scenario from the CSV data or a MATPOWER case
/// (`cli::run` sends `--opendss` to `feeder_opendss`).
pub(super) fn feeder_command(a: FeederArgs) -> Result<(), Failure> {
    if let Some(p) = &a.out {
        crate::output::atomic::check(p, a.force, &[], "--out").map_err(Failure::input)?;
    }
    // The meter classes it sets are checked (and named) by the library as
    // classes, which a `BUS:STD` of --sensors could equally have set.
    if let Some(std) = a.meter_std {
        if !(std.is_finite() && std > 0.0) {
            return Err(Failure::input(format!(
                "gridpoll: feeder: --meter-std must be positive and finite (got {std})"
            )));
        }
    }
    let (text, summary) = match &a.matpower {
        Some(case) => matpower_scenario(&a, case)?,
        None => csv_scenario(&a)?,
    };
    // What is written must be a scenario gridpoll accepts.
    let label = a
        .out
        .as_ref()
        .map_or("(feeder output)".to_string(), |p| p.display().to_string());
    crate::scenario::Scenario::parse(&label, &text).map_err(|e| Failure::input(e.to_string()))?;
    if let Some(p) = &a.out {
        crate::output::atomic::write(p, text.as_bytes())
            .map_err(|m| Failure::input(m.replacen("gridpoll: ", "gridpoll: --out: ", 1)))?;
    }
    if a.json {
        let mut summary = summary;
        summary["out"] = a
            .out
            .as_ref()
            .map_or(serde_json::Value::Null, |p| p.display().to_string().into());
        return emit(&json_text(&summary));
    }
    match &a.out {
        Some(_) => Ok(()),
        None => emit(&text),
    }
}

/// The CSV path: the IEEE 33-bus data with the stylised dynamics, whose
/// defaults reproduce `scenarios/ieee33.toml` byte for byte.
fn csv_scenario(a: &FeederArgs) -> Result<(String, serde_json::Value), Failure> {
    for (given, flag) in [
        (a.rho.is_some(), "--rho"),
        (a.walk_step.is_some(), "--walk-step"),
        (a.name.is_some(), "--name"),
        (a.expanded, "--expanded"),
        (a.truth.is_some(), "--truth"),
        (a.q_max_mvar.is_some(), "--q-max-mvar"),
        (a.v_ref.is_some(), "--v-ref"),
    ] {
        if given {
            return Err(Failure::input(format!(
                "gridpoll: feeder: {flag} needs --matpower (the CSV path writes the stylised \
                 scenarios/ieee33.toml)"
            )));
        }
    }
    match a.dynamics.as_deref() {
        None | Some("stylised") => {}
        Some(other) => {
            return Err(Failure::input(format!(
                "gridpoll: feeder: --dynamics {other}: the CSV path has the stylised dynamics \
                 only; use --matpower scenarios/data/matpower/case33bw.m (the same feeder) for \
                 load-walk"
            )))
        }
    }
    let mut o = FeederOptions::ieee33();
    if let Some(v) = &a.der_buses {
        o.der_buses = Some(v.clone());
    }
    o.dynamics = Dynamics::Stylised {
        a_self: a.a_self.unwrap_or(crate::feeder::DEFAULT_A_SELF),
        a_coupling: a.a_coupling.unwrap_or(crate::feeder::DEFAULT_A_COUPLING),
        load_fluctuation: a
            .load_fluctuation
            .unwrap_or(crate::feeder::DEFAULT_LOAD_FLUCTUATION),
    };
    let feeder = crate::feeder::Feeder::load(
        &a.data,
        crate::feeder::csv::IEEE33_BASE_KV,
        crate::feeder::csv::IEEE33_BASE_MVA,
    )
    .map_err(|e| Failure::input(format!("gridpoll: feeder: {}", cli_error(&e))))?;
    if let Some(list) = &a.sensors {
        o.meters = meter_classes(list, a.meter_std).map_err(Failure::input)?;
    } else if let Some(v) = a.meter_std {
        return Err(Failure::input(format!(
            "gridpoll: feeder: --meter-std {v}: sets the noise of the meters `all` and `leaves` \
             add, and the IEEE 33-bus default meters are BUS:STD each with its own; give \
             --sensors with all or leaves, or drop it"
        )));
    }
    set_options(&mut o, a);
    let counts = counts_of(a, ScenarioCounts::ieee33());
    let model = crate::feeder::build_model(&feeder, &o)
        .map_err(|e| Failure::input(format!("gridpoll: feeder: {}", cli_error(&e))))?;
    check_counts(&counts, model.sensors.len()).map_err(Failure::input)?;
    let text = crate::feeder::scenario_toml(&feeder, &model, &o, &counts)
        .map_err(|e| Failure::input(format!("gridpoll: feeder: {}", cli_error(&e))))?;
    let summary =
        crate::feeder::summary_json(&feeder, &model, &a.data.display().to_string(), "csv", None)
            .map_err(|e| Failure::other(format!("gridpoll: feeder: {e}")))?;
    Ok((text, summary))
}

/// Model options the feeder flags set one for one (`--walk-step` sets
/// `walk_step`, …): the library's errors name the option, which is also the
/// scenario section's key, so the command line gets the flag instead.
const OPTION_FLAGS: [&str; 11] = [
    "rho",
    "walk_step",
    "der_step_mvar",
    "voltage_unit_pu",
    "a_self",
    "a_coupling",
    "load_fluctuation",
    "noise_floor_std_pu",
    "load_step",
    "deviation_weight",
    "der_cost",
];

/// The model options both paths set one for one from their flags.
fn set_options(o: &mut FeederOptions, a: &FeederArgs) {
    macro_rules! set {
        ($($f:ident),*) => { $( if let Some(v) = a.$f { o.$f = v; } )* };
    }
    set!(
        der_step_mvar,
        voltage_unit_pu,
        noise_floor_std_pu,
        load_step,
        deviation_weight,
        der_cost
    );
}

/// The counts the flags give, over a path's defaults.
fn counts_of(a: &FeederArgs, mut c: ScenarioCounts) -> ScenarioCounts {
    macro_rules! set {
        ($($f:ident),*) => { $( if let Some(v) = a.$f { c.$f = v; } )* };
    }
    set!(horizon, window, slots_per_step, runs, seed);
    c
}

/// The scenario loader's check of the counts ([`crate::scenario::check_counts`]),
/// its field named by the flag that sets it.
fn check_counts(c: &ScenarioCounts, n_sensors: usize) -> Result<(), String> {
    crate::scenario::check_counts(&c.into(), n_sensors).map_err(|(field, message)| {
        let key = field.rsplit('.').next().unwrap_or(field);
        format!("gridpoll: feeder: --{}: {message}", key.replace('_', "-"))
    })
}

/// A feeder error as the command line shows it: in an options error every
/// whole word (letters, digits, `_`) that is the name of an option a flag
/// sets becomes that flag (`walk_step` → `--walk-step`). The library's
/// option messages use those names only as names, never as prose.
fn cli_error(e: &FeederError) -> String {
    let FeederError::Options(msg) = e else {
        return e.to_string();
    };
    let mut out = String::with_capacity(msg.len() + 8);
    let mut word = String::new();
    let flush = |word: &mut String, out: &mut String| {
        if OPTION_FLAGS.contains(&word.as_str()) {
            out.push_str("--");
            out.push_str(&word.replace('_', "-"));
        } else {
            out.push_str(word);
        }
        word.clear();
    };
    for ch in msg.chars() {
        if ch.is_ascii_alphanumeric() || ch == '_' {
            word.push(ch);
        } else {
            flush(&mut word, &mut out);
            out.push(ch);
        }
    }
    flush(&mut word, &mut out);
    format!("options: {out}")
}

/// The MATPOWER path.
fn matpower_scenario(
    a: &FeederArgs,
    case: &std::path::Path,
) -> Result<(String, serde_json::Value), Failure> {
    let file = case.display().to_string();
    let fail = |e: FeederError| {
        Failure::input(match e {
            FeederError::Case(_) | FeederError::Row { .. } | FeederError::Io { .. } => {
                format!("gridpoll: feeder: {e}")
            }
            other => format!("gridpoll: feeder: {file}: {}", cli_error(&other)),
        })
    };
    let mut o = FeederOptions::imported();
    let walk = !matches!(a.dynamics.as_deref(), Some("stylised"));
    o.dynamics = match a.dynamics.as_deref() {
        None | Some("load-walk") => Dynamics::LoadWalk {
            rho: a.rho.unwrap_or(1.0),
            step: a.walk_step.unwrap_or(crate::feeder::DEFAULT_WALK_STEP),
        },
        Some("stylised") => Dynamics::Stylised {
            a_self: a.a_self.unwrap_or(crate::feeder::DEFAULT_A_SELF),
            a_coupling: a.a_coupling.unwrap_or(crate::feeder::DEFAULT_A_COUPLING),
            load_fluctuation: a
                .load_fluctuation
                .unwrap_or(crate::feeder::DEFAULT_LOAD_FLUCTUATION),
        },
        Some(other) => {
            return Err(Failure::input(format!(
                "gridpoll: feeder: --dynamics {other}: expected load-walk or stylised"
            )))
        }
    };
    let misplaced = if walk {
        [
            (a.a_self.is_some(), "--a-self"),
            (a.a_coupling.is_some(), "--a-coupling"),
            (a.load_fluctuation.is_some(), "--load-fluctuation"),
        ]
    } else {
        [
            (a.rho.is_some(), "--rho"),
            (a.walk_step.is_some(), "--walk-step"),
            (false, ""),
        ]
    };
    if let Some((_, flag)) = misplaced.iter().find(|(given, _)| *given) {
        return Err(Failure::input(format!(
            "gridpoll: feeder: {flag} does not apply to --dynamics {}",
            if walk { "load-walk" } else { "stylised" }
        )));
    }
    o.der_buses = a.der_buses.clone();
    if let Some(list) = &a.sensors {
        o.meters = meter_classes(list, a.meter_std).map_err(Failure::input)?;
    } else if let Some(std) = a.meter_std {
        o.meters[0].std_pu = std;
    }
    set_options(&mut o, a);
    let counts = counts_of(a, ScenarioCounts::imported());
    let imp = crate::feeder::import_file(case, &o).map_err(fail)?;
    check_counts(&counts, imp.spec.sensors.len()).map_err(Failure::input)?;
    if let Some(n) = &a.name {
        if n.trim().is_empty() || n.contains(['\n', '\r']) {
            return Err(Failure::input(format!(
                "gridpoll: feeder: --name {:?}: must be a non-empty name on one line",
                crate::util::text::one_line(n)
            )));
        }
    }
    let truth = match a.truth.as_deref().map(str::trim) {
        None => None,
        Some(t @ ("linear" | "ac")) => Some(t),
        Some(other) => {
            return Err(Failure::input(format!(
                "gridpoll: feeder: --truth {}: expected linear or ac",
                crate::util::text::one_line(other)
            )))
        }
    };
    let q_max_mvar = match a.q_max_mvar.as_deref() {
        None => None,
        Some(q) => match q.trim().parse::<f64>() {
            Ok(v) if v > 0.0 && v.is_finite() => Some(v),
            _ => {
                return Err(Failure::input(format!(
                    "gridpoll: feeder: --q-max-mvar {}: must be a positive number of MVAr",
                    crate::util::text::one_line(q)
                )))
            }
        },
    };
    let v_ref = match a.v_ref.as_deref().map(str::trim) {
        None => None,
        Some("operating-point") => Some("\"operating-point\"".to_string()),
        Some(v) => {
            let (lo, hi) = crate::scenario::V_REF_RANGE;
            match v.parse::<f64>() {
                Ok(x) if (lo..=hi).contains(&x) => Some(crate::feeder::toml_float(x)),
                _ => {
                    return Err(Failure::input(format!(
                        "gridpoll: feeder: --v-ref {}: must be a per-unit voltage in [{lo}, \
                         {hi}] or operating-point",
                        crate::util::text::one_line(v)
                    )))
                }
            }
        }
    };
    if a.expanded {
        // The expanded form has no network left to run the AC power flow on
        // or to hold the DER limits, nor a reference to measure from.
        for (given, flag) in [
            (truth == Some("ac"), "--truth ac"),
            (q_max_mvar.is_some(), "--q-max-mvar"),
            (v_ref.is_some(), "--v-ref"),
        ] {
            if given {
                return Err(Failure::input(format!(
                    "gridpoll: feeder: {flag} needs the compact [feeder] form, which names the \
                     case file; drop --expanded"
                )));
            }
        }
    }
    let name = a.name.clone().unwrap_or_else(|| {
        imp.case.name.clone().unwrap_or_else(|| {
            case.file_stem()
                .map_or("feeder".into(), |s| s.to_string_lossy().into_owned())
        })
    });
    let text = if a.expanded {
        crate::feeder::imported_scenario_toml(&imp, &o, &counts, &name).map_err(fail)?
    } else {
        let matpower = case_path_from(case, a.out.as_deref());
        let plant = crate::feeder::CompactPlant {
            matpower: &matpower,
            truth,
            q_max_mvar,
            v_ref: v_ref.as_deref(),
        };
        crate::feeder::compact_scenario_toml(&imp, &o, &counts, &name, &plant).map_err(fail)?
    };
    let summary =
        crate::feeder::summary_json(&imp.feeder, &imp.model, &file, "matpower", Some(&imp))
            .map_err(fail)?;
    Ok((text, summary))
}

/// The case file as a scenario written to `out` names it: relative to the
/// scenario's directory (where `[feeder] matpower` is resolved), so the pair
/// can move together; as given when the scenario goes to standard output.
pub(super) fn case_path_from(case: &std::path::Path, out: Option<&std::path::Path>) -> String {
    let given = || case.display().to_string();
    let Some(out) = out else {
        return given();
    };
    let dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let (Ok(c), Ok(d)) = (std::fs::canonicalize(case), std::fs::canonicalize(&dir)) else {
        return given();
    };
    let (c, d): (Vec<_>, Vec<_>) = (c.components().collect(), d.components().collect());
    let common = c.iter().zip(&d).take_while(|(x, y)| x == y).count();
    let mut rel = PathBuf::new();
    for _ in common..d.len() {
        rel.push("..");
    }
    for part in &c[common..] {
        rel.push(part);
    }
    rel.display().to_string()
}

/// The recording's Feeder tab, for a scenario that names its feeder
/// (`[feeder] matpower = …`): the network, and each scheduler's example
/// episode coloured onto it — on the AC truth when the scenario runs on it
/// (`truth` holds that comparison), else the linear one. Scenarios given as
/// matrices have no network to draw, and a plan without a simulation no
/// episode: both log nothing.
pub(super) fn record_feeder(
    r: &mut Recorder,
    s: &Scenario,
    plant: &Plant,
    traces: &[SchedulerTrace],
    truth: Option<&TruthCompare>,
) -> Result<(), Failure> {
    let Some(mut layout) = crate::output::views::feeder_layout(s) else {
        return Ok(());
    };
    let ac = truth.filter(|tc| tc.kind == TruthKind::Ac);
    let series: Vec<FeederSeries<'_>> = traces
        .iter()
        .enumerate()
        .filter_map(|(i, t)| {
            let (state, estimate, setpoint) = match ac {
                Some(tc) => {
                    let e = tc.rows.get(i)?.example.as_ref()?;
                    (&e.state, &e.estimate, &e.setpoint)
                }
                None => {
                    let e = t.example.as_ref()?;
                    (&e.state, &e.estimate, &e.setpoint)
                }
            };
            Some(FeederSeries {
                name: &t.name,
                sequence: &t.sequence,
                state,
                estimate,
                setpoint,
            })
        })
        .collect();
    if series.is_empty() {
        return Ok(());
    }
    layout.band = plant.voltage_band();
    r.log_feeder(&layout, &series).map_err(record_err)
}

/// Adds the plant's bus voltages to a declared layout's feeder, as
/// [`record_feeder`] will log them, so the tab is laid out before the runs.
pub(super) fn band_onto(layout: &mut RecordingLayout, plant: &Plant) {
    if let Some(f) = layout.feeder.as_mut() {
        f.band = plant.voltage_band();
    }
}
