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
        /// Comma-separated strategies (default: the scenario's `schedule.compare`).
        #[arg(long, value_delimiter = ',')]
        schedulers: Option<Vec<String>>,
        #[command(flatten)]
        plan: PlanArgs,
        #[command(flatten)]
        sim: SimArgs,
    },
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
            if json {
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
            }
        }
        Command::Report {
            scenario,
            out,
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
            let rows = compare_rows(&s, &problem, schedulers, &opts, &cfg, sim.quiet)?;
            let set = experiment::figures_of(&s, &problem, &rows, &cfg);
            let files = crate::plot::write_figures(&set, &out)
                .map_err(|e| Failure::other(format!("gridpoll: {e}")))?;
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
            let rows = compare_rows(&s, &problem, schedulers, &opts, &cfg, sim.quiet)?;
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
                Format::Table => report::compare_table(&problem, &rows, cfg.runs, cfg.seed, timing),
                Format::Json => json_text(&report::compare_json(
                    &problem, &rows, cfg.runs, cfg.seed, timing,
                )),
                Format::Csv => report::compare_csv(&problem, &rows, cfg.runs, cfg.seed, timing),
            };
            emit(&text)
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
