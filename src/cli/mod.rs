//! The `gridpoll` command line (clap). A thin layer: parse arguments, load the
//! scenario, call the library, print. Exit codes: 0 success, 2 bad input
//! (scenario file, arguments, a search too large to run), 1 anything else.

use crate::experiment;
use crate::report::{self, Timing};
use crate::scenario::{ObjectiveSpec, Scenario};
use crate::schedule::{ScheduleError, SchedulerOptions};
use crate::simulate::SimConfig;
use clap::{Args, Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::Write;
use std::path::PathBuf;

/// Sensor scheduling for voltage regulation: Kalman filter + LQR over a shared
/// channel, with round-robin, greedy, sliding-window and exhaustive schedules.
#[derive(Parser, Debug)]
#[command(name = "gridpoll", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Validate a scenario and summarise it.
    Check {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Plan a schedule and print its sequence and Σ trace(P_k).
    Schedule {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Strategy: round-robin, greedy, sliding, sliding-dN, brute-force.
        #[arg(long)]
        scheduler: String,
        #[command(flatten)]
        plan: PlanArgs,
        #[command(flatten)]
        rec: RecordArgs,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Plan a schedule and simulate the closed loop (Monte Carlo).
    Run {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Strategy: round-robin, greedy, sliding, sliding-dN, brute-force.
        #[arg(long)]
        scheduler: String,
        #[command(flatten)]
        plan: PlanArgs,
        #[command(flatten)]
        sim: SimArgs,
        #[command(flatten)]
        rec: RecordArgs,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// The reproduction study of the seed paper on its scenario: which unstated
    /// settings reproduce the published sequence, Table I and the 40 % claim.
    Reproduce {
        /// The paper scenario (scenarios/paper.toml).
        scenario: PathBuf,
        /// Print JSON instead of a Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// Scaling study: round-robin, greedy, sliding d = 1…8, relaxed and optimal
    /// against the proven optimum (or the best bound): cost, gap, time.
    Study {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Comma-separated strategies (default: the full study set).
        #[arg(long, value_delimiter = ',')]
        schedulers: Option<Vec<String>>,
        #[command(flatten)]
        plan: PlanArgs,
        /// Print JSON instead of a Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// Write the paper-style figures (PNG) of a comparison into a directory.
    Report {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Overwrite figures that already exist in the directory.
        #[arg(long)]
        force: bool,
        /// Comma-separated strategies (default: the scenario's `schedule.compare`).
        #[arg(long, value_delimiter = ',')]
        schedulers: Option<Vec<String>>,
        #[command(flatten)]
        plan: PlanArgs,
        #[command(flatten)]
        sim: SimArgs,
    },
    /// Repeat the comparison over a grid of scenario values (`--set PATH=v1,v2,…`);
    /// results as JSON/CSV, optional plot and recording; `--shard I/N` runs one
    /// deterministic slice for a batch system, `gridpoll merge` joins them.
    Sweep(SweepArgs),
    /// Join the JSON outputs of `gridpoll sweep --shard I/N` (all N of them) into
    /// the output of the unsharded sweep, byte for byte.
    Merge {
        /// The shard JSON files, in any order.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        #[command(flatten)]
        out: SweepOutputs,
    },
    /// Generate the IEEE 33-bus scenario (scenarios/ieee33.toml) from the
    /// public line and load data; the defaults give the committed file.
    Feeder(FeederArgs),
    /// Plan and simulate several strategies side by side (paired comparison).
    Compare {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Comma-separated strategies (default: the scenario's `schedule.compare`).
        #[arg(long, value_delimiter = ',')]
        schedulers: Option<Vec<String>>,
        #[command(flatten)]
        plan: PlanArgs,
        #[command(flatten)]
        sim: SimArgs,
        #[command(flatten)]
        rec: RecordArgs,
        /// Output format.
        #[arg(long, value_enum, default_value_t = Format::Table)]
        format: Format,
    },
}

#[derive(Args, Debug)]
struct SweepArgs {
    /// Scenario file (TOML); never modified.
    scenario: PathBuf,
    /// PATH=v1,v2,… (values or lo:hi:step ranges); PATH addresses the TOML
    /// with 0-based indices, e.g. 'sensors[2].R[0][0]=0.5,1,2' or
    /// schedule.window=1:8:1. Several --set form a grid.
    #[arg(long = "set", value_name = "PATH=V1,V2,…", required = true)]
    set: Vec<String>,
    /// Comma-separated strategies (default: the scenario's `schedule.compare`).
    #[arg(long, value_delimiter = ',')]
    schedulers: Option<Vec<String>>,
    /// Monte Carlo runs per point (default: the scenario's `simulation.runs`).
    #[arg(long)]
    runs: Option<usize>,
    /// Worker threads (default: all cores); results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Limit on tree nodes for exhaustive searches.
    #[arg(long, default_value_t = 20_000_000)]
    max_nodes: u64,
    /// Wall-clock limit for searches that can stop early (seconds; makes
    /// results machine-dependent).
    #[arg(long)]
    time_limit: Option<f64>,
    /// Run only the I-th of N interleaved slices of the grid (1 ≤ I ≤ N).
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// Save a Rerun recording (.rrd) of cost against the parameter.
    #[arg(long, value_name = "FILE.rrd")]
    record: Option<PathBuf>,
    #[command(flatten)]
    out: SweepOutputs,
}

#[derive(Args, Debug)]
struct SweepOutputs {
    /// Write the results as JSON (the format `merge` reads).
    #[arg(long, value_name = "FILE.json")]
    json: Option<PathBuf>,
    /// Write the results as CSV (one row per point and scheduler).
    #[arg(long, value_name = "FILE.csv")]
    csv: Option<PathBuf>,
    /// Write a PNG of mean cost against the (first) swept parameter.
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    /// Overwrite output files that already exist.
    #[arg(long)]
    force: bool,
    /// No progress bar or progress lines.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct FeederArgs {
    /// Directory with buses.csv and lines.csv.
    #[arg(long, default_value = "scenarios/data/ieee33-baran-wu")]
    data: PathBuf,
    /// Write the scenario here (default: standard output).
    #[arg(long, value_name = "FILE.toml")]
    out: Option<PathBuf>,
    /// Overwrite an existing --out file.
    #[arg(long)]
    force: bool,
    /// Buses with a reactive-power DER, comma-separated (default 12,18,22,25,30,33).
    #[arg(long, value_delimiter = ',')]
    der_buses: Option<Vec<usize>>,
    /// Voltage meters as BUS:NOISE_STD_PU, comma-separated
    /// (default 6:0.001,9:0.001,14:0.001,18:0.005,22:0.005,25:0.005,29:0.005,33:0.005).
    #[arg(long, value_delimiter = ',', value_name = "BUS:STD")]
    sensors: Option<Vec<String>>,
    /// MVAr of one DER input unit (default 0.1).
    #[arg(long)]
    der_step_mvar: Option<f64>,
    /// Per-unit voltage of one state unit (default 0.01).
    #[arg(long)]
    voltage_unit_pu: Option<f64>,
    /// a in A = a·I + c·X/λmax(X) (default 0.99).
    #[arg(long)]
    a_self: Option<f64>,
    /// c in A = a·I + c·X/λmax(X) (default 0.04).
    #[arg(long)]
    a_coupling: Option<f64>,
    /// Per-step load fluctuation, fraction of each bus load (default 0.05).
    #[arg(long)]
    load_fluctuation: Option<f64>,
    /// Per-bus process-noise floor, p.u. standard deviation (default 1e-4).
    #[arg(long)]
    noise_floor_std_pu: Option<f64>,
    /// Uniform load step creating x0, fraction of load (default 0.2).
    #[arg(long)]
    load_step: Option<f64>,
    /// D = w·I (default 1).
    #[arg(long)]
    deviation_weight: Option<f64>,
    /// E = c·I (default 5).
    #[arg(long)]
    der_cost: Option<f64>,
    /// Horizon K (default 40).
    #[arg(long)]
    horizon: Option<usize>,
    /// schedule.window (default 3).
    #[arg(long)]
    window: Option<usize>,
    /// schedule.slots_per_step (default 1).
    #[arg(long)]
    slots_per_step: Option<usize>,
    /// simulation.runs (default 200).
    #[arg(long)]
    runs: Option<usize>,
    /// simulation.seed (default 1).
    #[arg(long)]
    seed: Option<u64>,
}

#[derive(Args, Debug)]
struct PlanArgs {
    /// Window d for `sliding` (default: the scenario's `schedule.window`).
    #[arg(long)]
    window: Option<usize>,
    /// Limit on tree nodes for exhaustive searches.
    #[arg(long, default_value_t = 20_000_000)]
    max_nodes: u64,
    /// Objective the schedulers minimise: trace, weighted (needs the
    /// scenario's W) or lqg (Γ_k weights); default: the scenario's.
    #[arg(long)]
    objective: Option<String>,
    /// Wall-clock limit for searches that can stop early (seconds).
    #[arg(long)]
    time_limit: Option<f64>,
    /// Report `seconds` as null, so output is byte-identical across runs.
    #[arg(long)]
    no_timing: bool,
}

#[derive(Args, Debug)]
struct RecordArgs {
    /// Save a Rerun recording (.rrd) of the run.
    #[arg(long, value_name = "FILE.rrd")]
    record: Option<PathBuf>,
    /// Stream to a running Rerun viewer instead (default address 127.0.0.1:9876).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "", conflicts_with = "record")]
    connect: Option<String>,
    /// Overwrite an existing recording.
    #[arg(long)]
    force: bool,
}

impl RecordArgs {
    /// Opens the recorder before any work, so a bad path fails fast.
    fn open(&self, s: &Scenario, seed: u64) -> Result<Option<crate::record::Recorder>, Failure> {
        use crate::record::{Recorder, RecordingMeta, Sink};
        let sink = match (&self.record, &self.connect) {
            (Some(p), _) => Sink::File(p.clone()),
            (None, Some(a)) => Sink::Connect((!a.is_empty()).then(|| a.clone())),
            (None, None) => return Ok(None),
        };
        if let Sink::File(p) = &sink {
            if std::fs::canonicalize(p).ok() == std::fs::canonicalize(&s.file).ok() && p.exists() {
                return Err(Failure::input(format!(
                    "gridpoll: --record {} would overwrite the scenario itself",
                    p.display()
                )));
            }
        }
        let meta = RecordingMeta {
            scenario_name: s.name.clone(),
            scenario_text: s.source.clone(),
            seed,
            version: env!("CARGO_PKG_VERSION").to_string(),
            sensor_names: s.model.sensors.iter().map(|x| x.name.clone()).collect(),
        };
        Recorder::open(sink, self.force, &meta)
            .map(Some)
            .map_err(|e| Failure::input(format!("gridpoll: {e}")))
    }
}

fn record_err(e: crate::record::RecordError) -> Failure {
    Failure::other(format!("gridpoll: {e}"))
}

#[derive(Args, Debug)]
struct SimArgs {
    /// Monte Carlo runs (default: the scenario's `simulation.runs`).
    #[arg(long)]
    runs: Option<usize>,
    /// Seed of the common random numbers (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads (default: all cores); results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
enum Format {
    Table,
    Json,
    Csv,
}

/// A failure with its exit code.
#[derive(Debug)]
pub struct Failure {
    /// Process exit code.
    pub code: i32,
    /// One-line message.
    pub message: String,
}

impl Failure {
    fn input(message: impl Into<String>) -> Failure {
        Failure {
            code: 2,
            message: message.into(),
        }
    }
    fn other(message: impl Into<String>) -> Failure {
        Failure {
            code: 1,
            message: message.into(),
        }
    }
}

impl From<ScheduleError> for Failure {
    fn from(e: ScheduleError) -> Failure {
        match e {
            ScheduleError::TooLarge(_) | ScheduleError::Unknown(_) => {
                Failure::input(format!("gridpoll: {e}"))
            }
            ScheduleError::Failed(_) => Failure::other(format!("gridpoll: {e}")),
        }
    }
}

fn load(path: &std::path::Path) -> Result<Scenario, Failure> {
    Scenario::load(path).map_err(|e| Failure::input(e.to_string()))
}

/// The scenario's problem, with `--objective` applied.
fn problem_of(s: &mut Scenario, plan: &PlanArgs) -> Result<crate::problem::Problem, Failure> {
    if let Some(o) = &plan.objective {
        s.objective = match o.as_str() {
            "trace" => ObjectiveSpec::Trace,
            "lqg" => ObjectiveSpec::Lqg,
            "weighted" => match &s.objective {
                ObjectiveSpec::Weighted(w) => ObjectiveSpec::Weighted(w.clone()),
                _ => {
                    return Err(Failure::input(format!(
                        "gridpoll: --objective weighted needs schedule.W in {}",
                        s.file
                    )))
                }
            },
            other => {
                return Err(Failure::input(format!(
                    "gridpoll: --objective must be trace, weighted or lqg ({other})"
                )))
            }
        };
    }
    s.problem()
        .map_err(|e| Failure::input(format!("{}: schedule: {e}", s.file)))
}

fn options(s: &Scenario, plan: &PlanArgs) -> Result<SchedulerOptions, Failure> {
    let window = plan.window.unwrap_or(s.window);
    if window == 0 {
        return Err(Failure::input("gridpoll: --window must be at least 1"));
    }
    if plan.time_limit.is_some_and(|t| !(t > 0.0 && t.is_finite())) {
        return Err(Failure::input(
            "gridpoll: --time-limit must be a positive number of seconds",
        ));
    }
    Ok(SchedulerOptions {
        window,
        max_nodes: plan.max_nodes,
        time_limit: plan.time_limit,
        seed: s.seed,
    })
}

fn sim_config(s: &Scenario, sim: &SimArgs) -> Result<SimConfig, Failure> {
    let runs = sim.runs.unwrap_or(s.runs);
    if runs == 0 {
        return Err(Failure::input("gridpoll: --runs must be at least 1"));
    }
    if let Some(t) = sim.threads {
        // Only the first call can set the global pool; later calls are no-ops.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global();
    }
    Ok(SimConfig {
        runs,
        seed: sim.seed.unwrap_or(s.seed),
        keep_example: false,
        keep_bands: false,
    })
}

/// Ctrl-C during a Monte Carlo: the output above holds the finished runs.
fn interrupted_failure(rows: usize, kept: usize, asked: usize) -> Failure {
    Failure {
        code: crate::interrupt::EXIT_CODE,
        message: format!(
            "gridpoll: interrupted (Ctrl-C): the output above has {rows} scheduler(s) with the \
             first {kept} of {asked} runs each (\"interrupted\": true in JSON)"
        ),
    }
}

fn emit(text: &str) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|_| out.flush())
        .map_err(|e| Failure::other(format!("gridpoll: cannot write output: {e}")))
}

fn json_text(v: &serde_json::Value) -> String {
    let mut s = serde_json::to_string_pretty(v).expect("JSON values always serialise");
    s.push('\n');
    s
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Check { scenario, json } => {
            let s = load(&scenario)?;
            s.problem()
                .map_err(|e| Failure::input(format!("{}: schedule: {e}", s.file)))?;
            if json {
                emit(&json_text(&report::check_json(&s)))
            } else {
                emit(&report::check_text(&s))
            }
        }
        Command::Schedule {
            scenario,
            scheduler,
            plan,
            rec,
            json,
        } => {
            let mut s = load(&scenario)?;
            let problem = problem_of(&mut s, &plan)?;
            let opts = options(&s, &plan)?;
            let mut recorder = rec.open(&s, s.seed)?;
            let planned = experiment::plan(&problem, &scheduler, &opts)?;
            if let Some(r) = recorder.as_mut() {
                r.log_scheduler(&experiment::trace_of(&problem, &planned, None))
                    .map_err(record_err)?;
                if let Some(rt) = experiment::relax_trace_of(&planned) {
                    r.log_relaxation(&rt).map_err(record_err)?;
                }
            }
            if let Some(r) = recorder {
                r.finish().map_err(record_err)?;
            }
            let timing = Timing(!plan.no_timing);
            if json {
                emit(&json_text(&serde_json::Value::Object(
                    report::schedule_json(&problem, &planned, timing),
                )))
            } else {
                let alloc = planned.schedule.allocation(problem.n_sensors());
                let mut text = format!(
                    "{} on {} (K = {}):\n  sequence: {}\n  allocation: {}\n  Σ trace(P_k) = {:.6}\n",
                    planned.schedule.scheduler,
                    s.name,
                    problem.horizon(),
                    report::sequence_text(&planned.schedule.slots),
                    alloc
                        .iter()
                        .enumerate()
                        .map(|(i, c)| format!("{} {c}", problem.model.sensors[i].name))
                        .collect::<Vec<_>>()
                        .join(", "),
                    planned.trace_cost
                );
                if problem.objective.label() != "trace" {
                    text.push_str(&format!(
                        "  {} objective = {:.6}\n",
                        problem.objective.label(),
                        planned.objective_cost
                    ));
                }
                if let Some(lb) = planned.schedule.lower_bound {
                    text.push_str(&format!("  certified lower bound = {lb:.6}\n"));
                }
                if timing.0 {
                    text.push_str(&format!("  planned in {:.4} s\n", planned.seconds));
                }
                emit(&text)
            }
        }
        Command::Run {
            scenario,
            scheduler,
            plan,
            sim,
            rec,
            json,
        } => {
            let mut s = load(&scenario)?;
            let problem = problem_of(&mut s, &plan)?;
            let opts = options(&s, &plan)?;
            let mut cfg = sim_config(&s, &sim)?;
            let mut recorder = rec.open(&s, cfg.seed)?;
            cfg.keep_example = recorder.is_some();
            cfg.keep_bands = recorder.is_some();
            let lqr = s
                .lqr()
                .map_err(|e| Failure::other(format!("gridpoll: LQR: {e}")))?;
            crate::interrupt::install().map_err(|m| Failure::other(format!("gridpoll: {m}")))?;
            let planned = experiment::plan(&problem, &scheduler, &opts)?;
            let bar = spinner(sim.quiet, &format!("simulating {} runs", cfg.runs));
            let result = experiment::simulate(&problem, &lqr, planned, &cfg);
            bar.finish_and_clear();
            let result = result?;
            if let Some(mut r) = recorder.take() {
                r.log_scheduler(&experiment::trace_of(
                    &problem,
                    &result.planned,
                    Some(&result.mc),
                ))
                .map_err(record_err)?;
                if let Some(rt) = experiment::relax_trace_of(&result.planned) {
                    r.log_relaxation(&rt).map_err(record_err)?;
                }
                r.finish().map_err(record_err)?;
            }
            let timing = Timing(!plan.no_timing);
            let runs = result.mc.costs.len();
            if result.mc.interrupted {
                // Printed (below) like a finished run of `runs` runs.
                cfg.runs = runs;
            }
            let printed = if json {
                emit(&json_text(&serde_json::Value::Object(report::run_json(
                    &problem, &result, cfg.runs, cfg.seed, timing,
                ))))
            } else {
                let m = result.mc.mean;
                emit(&format!(
                    "{} on {}: mean J = {:.4}  95% CI [{:.4}, {:.4}]  ({} runs, seed {})\n  exact E[J] = {}\n  Σ trace(P_k) = {:.6}\n  sequence: {}\n",
                    result.planned.schedule.scheduler,
                    s.name,
                    m.mean,
                    m.lo,
                    m.hi,
                    cfg.runs,
                    cfg.seed,
                    result.expected_cost.map_or(
                        "not defined under packet loss (Monte Carlo only)".into(),
                        |c| format!("{c:.4}")
                    ),
                    result.planned.trace_cost,
                    report::sequence_text(&result.planned.schedule.slots)
                ))
            };
            printed?;
            if result.mc.interrupted {
                return Err(interrupted_failure(1, runs, sim_config(&s, &sim)?.runs));
            }
            Ok(())
        }
        Command::Report {
            scenario,
            out,
            force,
            schedulers,
            plan,
            sim,
        } => {
            let mut s = load(&scenario)?;
            let problem = problem_of(&mut s, &plan)?;
            let opts = options(&s, &plan)?;
            let mut cfg = sim_config(&s, &sim)?;
            cfg.keep_example = true;
            cfg.keep_bands = true;
            // The figures every report writes, checked before the long part;
            // the optional relaxed-weights figure is checked by the writer.
            let probe = crate::plot::FigureSet::default();
            for f in crate::plot::figure_files(&probe, &out) {
                if f.exists() {
                    crate::output::check(&f, force, &[scenario.as_path()], "--out")
                        .map_err(Failure::input)?;
                }
            }
            let rows = compare_rows(&s, &problem, schedulers, &opts, &cfg, sim.quiet)?;
            let set = experiment::figures_of(&s, &problem, &rows, &cfg);
            let files =
                crate::plot::write_figures_with(&set, &out, force).map_err(|e| match e {
                    crate::plot::PlotError::Exists { .. } => {
                        Failure::input(format!("gridpoll: {e}"))
                    }
                    e => Failure::other(format!("gridpoll: {e}")),
                })?;
            emit(
                &files
                    .iter()
                    .map(|f| format!("{}\n", f.display()))
                    .collect::<String>(),
            )
        }
        Command::Study {
            scenario,
            schedulers,
            plan,
            json,
        } => {
            let mut s = load(&scenario)?;
            let problem = problem_of(&mut s, &plan)?;
            let opts = options(&s, &plan)?;
            let names = schedulers.unwrap_or_else(crate::study::default_schedulers);
            let study = crate::study::run(&problem, &names, &opts);
            let timing = Timing(!plan.no_timing);
            if json {
                let rows: Vec<serde_json::Value> = study
                    .rows
                    .iter()
                    .map(|r| {
                        serde_json::json!({
                            "scheduler": r.scheduler, "cost": r.cost, "gap_pct": r.gap_pct,
                            "seconds": if timing.0 { serde_json::json!(r.seconds) } else { serde_json::Value::Null },
                            "proven": r.proven, "lower_bound": r.lower_bound, "skipped": r.skipped,
                        })
                    })
                    .collect();
                emit(&json_text(&serde_json::json!({
                    "scenario": s.name, "objective": problem.objective.label(),
                    "reference": study.reference, "reference_kind": study.reference_kind, "rows": rows,
                })))
            } else {
                let mut t = format!(
                    "Scaling study on '{}' (objective {}, K = {}); reference: {} {}\n\n\
                     | scheduler | cost | gap to reference | seconds | proven optimal | note |\n|---|---|---|---|---|---|\n",
                    s.name,
                    problem.objective.label(),
                    problem.horizon(),
                    study.reference_kind,
                    study.reference.map_or("none".to_string(), |v| format!("{v:.6}")),
                );
                for r in &study.rows {
                    t.push_str(&format!(
                        "| {} | {} | {} | {} | {} | {} |\n",
                        r.scheduler,
                        r.cost.map_or("-".into(), |c| format!("{c:.6}")),
                        r.gap_pct.map_or("-".into(), |g| format!("{g:.3} %")),
                        if timing.0 {
                            format!("{:.4}", r.seconds)
                        } else {
                            "-".into()
                        },
                        if r.proven { "yes" } else { "" },
                        r.skipped.clone().unwrap_or_default()
                    ));
                }
                emit(&t)
            }
        }
        Command::Reproduce { scenario, json } => {
            let s = load(&scenario)?;
            if s.model.n_sensors() != 3 || s.model.horizon != 40 {
                return Err(Failure::input(format!(
                    "{}: sensors: the reproduction study needs the paper's 3 sensors and K = 40",
                    s.file
                )));
            }
            let rows = crate::reproduce::study(&s)
                .map_err(|e| Failure::other(format!("gridpoll: {e}")))?;
            if json {
                emit(&json_text(
                    &serde_json::to_value(&rows).expect("rows serialise"),
                ))
            } else {
                emit(&crate::reproduce::markdown(&rows))
            }
        }
        Command::Sweep(args) => sweep_command(args),
        Command::Merge { shards, out } => merge_command(&shards, &out),
        Command::Feeder(args) => feeder_command(args),
        Command::Compare {
            scenario,
            schedulers,
            plan,
            sim,
            rec,
            format,
        } => {
            let mut s = load(&scenario)?;
            let problem = problem_of(&mut s, &plan)?;
            let opts = options(&s, &plan)?;
            let mut cfg = sim_config(&s, &sim)?;
            let recorder = rec.open(&s, cfg.seed)?;
            cfg.keep_example = recorder.is_some();
            cfg.keep_bands = recorder.is_some();
            crate::interrupt::install().map_err(|m| Failure::other(format!("gridpoll: {m}")))?;
            let rows = compare_rows(&s, &problem, schedulers, &opts, &cfg, sim.quiet)?;
            let interrupted = rows.iter().any(|r| r.sim.mc.interrupted);
            // After Ctrl-C every row holds the same first runs (paired).
            let runs = rows.first().map_or(cfg.runs, |r| r.sim.mc.costs.len());
            if let Some(mut r) = recorder {
                for row in &rows {
                    let p = &row.sim.planned;
                    r.log_scheduler(&experiment::trace_of(&problem, p, Some(&row.sim.mc)))
                        .map_err(record_err)?;
                }
                if let Some(rt) = rows
                    .iter()
                    .find_map(|row| experiment::relax_trace_of(&row.sim.planned))
                {
                    r.log_relaxation(&rt).map_err(record_err)?;
                }
                r.finish().map_err(record_err)?;
            }
            let timing = Timing(!plan.no_timing);
            let text = match format {
                Format::Table => report::compare_table(&problem, &rows, runs, cfg.seed, timing),
                Format::Json => json_text(&report::compare_json(
                    &problem, &rows, runs, cfg.seed, timing,
                )),
                Format::Csv => report::compare_csv(&problem, &rows, runs, cfg.seed, timing),
            };
            emit(&text)?;
            if interrupted {
                return Err(interrupted_failure(rows.len(), runs, cfg.runs));
            }
            Ok(())
        }
    }
}

/// Plans and simulates the named strategies (default: the scenario's
/// `schedule.compare`) with a progress spinner; shared by compare and report.
fn compare_rows(
    s: &Scenario,
    problem: &crate::problem::Problem,
    schedulers: Option<Vec<String>>,
    opts: &SchedulerOptions,
    cfg: &SimConfig,
    quiet: bool,
) -> Result<Vec<experiment::CompareRow>, Failure> {
    let lqr = s
        .lqr()
        .map_err(|e| Failure::other(format!("gridpoll: LQR: {e}")))?;
    let names = schedulers.unwrap_or_else(|| s.compare.clone());
    let bar = spinner(quiet, "comparing");
    let rows = experiment::compare(problem, &lqr, &names, &s.baseline, opts, cfg, |name| {
        bar.set_message(format!("{name}: planning and {} runs", cfg.runs));
    })?;
    bar.finish_and_clear();
    Ok(rows)
}

/// A spinner on stderr, drawn only on a terminal and never with `--quiet`.
fn spinner(quiet: bool, msg: &str) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} [{elapsed}]").expect("static template"),
    );
    bar.set_message(msg.to_string());
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// `gridpoll sweep`: validate the grid, check every output path, run the
/// points (stopping cleanly on Ctrl-C), write the outputs.
fn sweep_command(a: SweepArgs) -> Result<(), Failure> {
    use crate::sweep;
    let base = load(&a.scenario)?;
    let sets = a
        .set
        .iter()
        .map(|s| sweep::parse_set(s).map_err(|m| Failure::input(format!("gridpoll: {m}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let shard = a
        .shard
        .as_deref()
        .map(sweep::parse_shard)
        .transpose()
        .map_err(|m| Failure::input(format!("gridpoll: {m}")))?;
    if let Some(t) = a.threads {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global();
    }
    let spec = sweep::SweepSpec {
        sets,
        schedulers: a.schedulers.clone(),
        runs: a.runs,
        max_nodes: a.max_nodes,
        time_limit: a.time_limit,
    };
    let sw = sweep::Sweep::new(base.clone(), spec).map_err(sweep_failure)?;
    let protect = [a.scenario.as_path()];
    a.out.check(&protect)?;
    let mut recorder = match &a.record {
        Some(p) => {
            crate::output::check(p, a.out.force, &protect, "--record").map_err(Failure::input)?;
            let meta = crate::record::RecordingMeta {
                scenario_name: base.name.clone(),
                scenario_text: base.source.clone(),
                seed: base.seed,
                version: env!("CARGO_PKG_VERSION").to_string(),
                sensor_names: base.model.sensors.iter().map(|x| x.name.clone()).collect(),
            };
            Some(
                crate::record::Recorder::open(
                    crate::record::Sink::File(p.clone()),
                    a.out.force,
                    &meta,
                )
                .map_err(|e| Failure::input(format!("gridpoll: {e}")))?,
            )
        }
        None => None,
    };
    crate::interrupt::install().map_err(|m| Failure::other(format!("gridpoll: {m}")))?;
    let todo = sw.shard_points(shard).len();
    let bar = progress_bar(a.out.quiet, todo as u64);
    let quiet = a.out.quiet;
    let log_lines = !quiet && !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let started = std::time::Instant::now();
    let run = sw
        .run(
            shard,
            |done, of, label| {
                bar.set_position(done as u64);
                bar.set_message(label.to_string());
                if log_lines {
                    // Batch logs (Slurm, parallel) get one line per point instead of a bar.
                    eprintln!("gridpoll sweep: point {done}/{of} done ({label})");
                }
            },
            crate::interrupt::interrupted,
        )
        .map_err(sweep_failure)?;
    bar.finish_and_clear();
    let doc = &run.document;
    let written = a.out.write(doc, &base.name)?;
    if let Some(mut r) = recorder.take() {
        r.log_sweep(&sweep_trace(doc)).map_err(record_err)?;
        r.finish().map_err(record_err)?;
    }
    emit(&sweep::table_text(doc))?;
    let mut files: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    files.extend(a.record.iter().map(|p| p.display().to_string()));
    if !quiet {
        eprintln!(
            "gridpoll sweep: {} of {} points{} in {:.1} s{}",
            run.done(),
            run.planned,
            shard.map_or(String::new(), |(i, n)| format!(
                " (shard {i}/{n} of {})",
                sw.len()
            )),
            started.elapsed().as_secs_f64(),
            if files.is_empty() {
                String::new()
            } else {
                format!("; wrote {}", files.join(", "))
            }
        );
    }
    if run.interrupted() {
        return Err(Failure {
            code: crate::interrupt::EXIT_CODE,
            message: format!(
                "gridpoll sweep: interrupted after {} of {} points; the completed points are in {} (marked \"interrupted\": true)",
                run.done(),
                run.planned,
                if files.is_empty() { "the table above".to_string() } else { files.join(", ") }
            ),
        });
    }
    Ok(())
}

fn sweep_failure(e: crate::sweep::SweepError) -> Failure {
    match e {
        crate::sweep::SweepError::Input(m) => Failure::input(m),
        crate::sweep::SweepError::Failed(m) => Failure::other(m),
    }
}

impl SweepOutputs {
    /// Checks every output path before any work.
    fn check(&self, protect: &[&std::path::Path]) -> Result<(), Failure> {
        for (flag, p) in [
            ("--json", &self.json),
            ("--csv", &self.csv),
            ("--plot", &self.plot),
        ] {
            if let Some(p) = p {
                crate::output::check(p, self.force, protect, flag).map_err(Failure::input)?;
            }
        }
        Ok(())
    }

    /// Writes the requested outputs of a sweep document; returns the paths.
    fn write(&self, doc: &serde_json::Value, scenario: &str) -> Result<Vec<PathBuf>, Failure> {
        use crate::sweep;
        let mut written = Vec::new();
        if let Some(p) = &self.json {
            crate::output::write(p, sweep::json_text(doc).as_bytes()).map_err(Failure::other)?;
            written.push(p.clone());
        }
        if let Some(p) = &self.csv {
            crate::output::write(p, sweep::csv_text(doc).as_bytes()).map_err(Failure::other)?;
            written.push(p.clone());
        }
        if let Some(p) = &self.plot {
            let lines: Vec<crate::plot::Band> = sweep::cost_lines(doc)
                .into_iter()
                .map(|l| crate::plot::Band {
                    label: l.label,
                    x: l.x,
                    mean: l.mean,
                    lo: l.lo,
                    hi: l.hi,
                })
                .collect();
            if lines.iter().any(|l| !l.x.is_empty()) {
                let first = doc["sets"][0]["path"].as_str().unwrap_or("parameter");
                let fig = crate::plot::SweepFigure {
                    title: format!("Mean cost against {first}"),
                    subtitle: format!(
                        "scenario “{scenario}” · {} Monte Carlo runs per point · 95 % CI shaded",
                        doc["runs"]
                            .as_u64()
                            .map_or("the scenario's".to_string(), |r| r.to_string())
                    ),
                    x_desc: first.to_string(),
                    y_desc: "mean cost J".into(),
                    lines,
                };
                crate::plot::write_sweep_figure(&fig, p)
                    .map_err(|e| Failure::other(format!("gridpoll: {e}")))?;
                written.push(p.clone());
            }
        }
        Ok(written)
    }
}

/// The recorder's view of a sweep document.
fn sweep_trace(doc: &serde_json::Value) -> crate::record::SweepTrace {
    crate::record::SweepTrace {
        parameter: doc["sets"][0]["path"]
            .as_str()
            .unwrap_or("parameter")
            .to_string(),
        lines: crate::sweep::cost_lines(doc)
            .into_iter()
            .map(|l| crate::record::SweepLine {
                name: l.label,
                x: l.x,
                mean: l.mean,
                lo: l.lo,
                hi: l.hi,
                expected: l.expected,
            })
            .collect(),
    }
}

/// `gridpoll merge`: read every shard, check they belong together, write.
fn merge_command(shards: &[PathBuf], out: &SweepOutputs) -> Result<(), Failure> {
    let protect: Vec<&std::path::Path> = shards.iter().map(PathBuf::as_path).collect();
    out.check(&protect)?;
    let mut docs = Vec::with_capacity(shards.len());
    for p in shards {
        let text = std::fs::read_to_string(p)
            .map_err(|e| Failure::input(format!("{}: cannot read: {e}", p.display())))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            Failure::input(format!(
                "{}: not a gridpoll sweep output (invalid JSON: {e})",
                p.display()
            ))
        })?;
        docs.push((p.display().to_string(), v));
    }
    let doc = crate::sweep::merge(&docs).map_err(Failure::input)?;
    let name = doc["scenario"]["name"].as_str().unwrap_or("").to_string();
    let written = out.write(&doc, &name)?;
    if written.is_empty() {
        emit(&crate::sweep::json_text(&doc))
    } else {
        if !out.quiet {
            eprintln!(
                "gridpoll merge: {} shards, {} points; wrote {}",
                shards.len(),
                doc["points_done"],
                written
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        Ok(())
    }
}

/// `gridpoll feeder`: the IEEE 33-bus scenario from the CSV data.
fn feeder_command(a: FeederArgs) -> Result<(), Failure> {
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

/// A bar of points done, drawn only on a terminal and never with `--quiet`.
fn progress_bar(quiet: bool, len: u64) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} points [{elapsed} < {eta}] {msg}")
            .expect("static template"),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}
