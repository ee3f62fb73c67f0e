//! The `gridpoll` command line (clap). A thin layer: parse arguments, load the
//! scenario, call the library, print. Exit codes: 0 success, 2 bad input
//! (scenario file, arguments, a search too large to run), 1 anything else.

use crate::experiment;
use crate::report::{self, Timing};
use crate::scenario::Scenario;
use crate::schedule::SchedulerOptions;
use crate::simulate::SimConfig;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

mod common;
mod feeder;
mod sweep;

pub use common::Failure;
use common::{
    check_schedulers, emit, interrupted_failure, interrupted_search, json_text, load, log_search,
    options, planned_name, plant_of, problem_of, record_err, sim_config, spinner, Format, PlanArgs,
    RecordArgs, SearchProgress, SimArgs,
};
use feeder::{feeder_command, FeederArgs};
use sweep::{merge_command, sweep_command, SweepArgs, SweepOutputs};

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
    // Negative values reach the flag's own check ("--gap-tol -1: must be ≥ 0").
    #[command(allow_negative_numbers = true)]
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
        /// Keep the search's certificate (incumbent, proven bound, gap) in
        /// FILE while it runs, and the schedule when it ends (optimal).
        #[arg(long, value_name = "FILE.json")]
        checkpoint: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Plan a schedule and simulate the closed loop (Monte Carlo).
    // Negative values reach the flag's own check ("--gap-tol -1: must be ≥ 0").
    #[command(allow_negative_numbers = true)]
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
    // Negative values reach the flag's own check ("--gap-tol -1: must be ≥ 0").
    #[command(allow_negative_numbers = true)]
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
    // Negative values reach the flag's own check ("--gap-tol -1: must be ≥ 0").
    #[command(allow_negative_numbers = true)]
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
    // Negative values reach the flag's own check ("--gap-tol -1: must be ≥ 0").
    #[command(allow_negative_numbers = true)]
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
    // Negative values reach the flag's own check ("--gap-tol -1: must be ≥ 0").
    #[command(allow_negative_numbers = true)]
    Feeder(FeederArgs),
    /// Plan and simulate several strategies side by side (paired comparison).
    // Negative values reach the flag's own check ("--gap-tol -1: must be ≥ 0").
    #[command(allow_negative_numbers = true)]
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
            checkpoint,
            json,
        } => {
            let mut s = load(&scenario)?;
            let problem = problem_of(&mut s, &plan)?;
            let opts = options(&s, &plan)?;
            let scheduler = planned_name(&scheduler, &plan)?;
            check_schedulers(std::slice::from_ref(&scheduler), "--scheduler", &opts)?;
            let checkpoint = match checkpoint {
                Some(path) => {
                    crate::output::check(&path, rec.force, &[scenario.as_path()], "--checkpoint")
                        .map_err(Failure::input)?;
                    Some(common::Checkpoint {
                        path,
                        scenario: s.file.clone(),
                        scheduler: scheduler.clone(),
                    })
                }
                None => None,
            };
            let mut recorder = rec.open(&s, s.seed)?;
            crate::interrupt::install().map_err(|m| Failure::other(format!("gridpoll: {m}")))?;
            let bar = spinner(false, &format!("planning {scheduler}"));
            let planned = {
                let _progress = SearchProgress::attach_with(&bar, false, checkpoint.clone());
                experiment::plan(&problem, &scheduler, &opts)
            };
            bar.finish_and_clear();
            let planned = planned?;
            if let Some(ck) = &checkpoint {
                ck.write_final(report::schedule_json(
                    &problem,
                    &planned,
                    Timing(!plan.no_timing),
                ))?;
            }
            if let Some(r) = recorder.as_mut() {
                r.log_scheduler(&experiment::trace_of(&problem, &planned, None))
                    .map_err(record_err)?;
                if let Some(rt) = experiment::relax_trace_of(&planned) {
                    r.log_relaxation(&rt).map_err(record_err)?;
                }
                log_search(r, &planned.schedule)?;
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
                    text.push_str(&format!("  certified lower bound = {lb:.6}"));
                    if let Some(g) = crate::schedule::gap_pct(planned.objective_cost, lb) {
                        text.push_str(&format!(" (gap {g:.4} %)"));
                    }
                    text.push('\n');
                }
                if let Some(v) = planned.schedule.info.get("optimal") {
                    let why = planned.schedule.info["stopped_by"]
                        .as_str()
                        .map_or(String::new(), |w| format!(", stopped by {w}"));
                    text.push_str(&format!("  proven optimal: {v}{why}\n"));
                }
                if timing.0 {
                    text.push_str(&format!("  planned in {:.4} s\n", planned.seconds));
                }
                emit(&text)
            }?;
            if crate::interrupt::interrupted() {
                return Err(interrupted_search());
            }
            Ok(())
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
            let scheduler = planned_name(&scheduler, &plan)?;
            check_schedulers(std::slice::from_ref(&scheduler), "--scheduler", &opts)?;
            if s.truth == crate::truth::TruthKind::Ac {
                return Err(Failure::input(format!(
                    "gridpoll: {}: simulation.truth: \"ac\" is simulated by compare (each \
                     schedule on the linear and the AC truth side by side); run simulates the \
                     linear truth only",
                    s.file
                )));
            }
            // DER limits of a feeder scenario apply to the linear truth too.
            let plant = plant_of(&s)?;
            let mut recorder = rec.open(&s, cfg.seed)?;
            cfg.keep_example = recorder.is_some();
            cfg.keep_bands = recorder.is_some();
            let lqr = s
                .lqr()
                .map_err(|e| Failure::other(format!("gridpoll: LQR: {e}")))?;
            crate::interrupt::install().map_err(|m| Failure::other(format!("gridpoll: {m}")))?;
            let bar = spinner(sim.quiet, &format!("planning {scheduler}"));
            let planned = {
                let _progress = SearchProgress::attach(&bar, sim.quiet);
                experiment::plan(&problem, &scheduler, &opts)
            };
            bar.finish_and_clear();
            let planned = planned?;
            let bar = spinner(sim.quiet, &format!("simulating {} runs", cfg.runs));
            let result = experiment::simulate_on(&plant, &problem, &lqr, planned, &cfg);
            bar.finish_and_clear();
            let result = result?;
            if let Some(mut r) = recorder.take() {
                let trace = experiment::trace_of(&problem, &result.planned, Some(&result.mc));
                r.log_scheduler(&trace).map_err(record_err)?;
                feeder::record_feeder(&mut r, &s, std::slice::from_ref(&trace), None)?;
                if let Some(rt) = experiment::relax_trace_of(&result.planned) {
                    r.log_relaxation(&rt).map_err(record_err)?;
                }
                log_search(&mut r, &result.planned.schedule)?;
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
            if let Some(v) = &schedulers {
                check_schedulers(v, "--schedulers", &opts)?;
            }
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
            let (rows, _) = compare_rows(&s, &problem, schedulers, &opts, &cfg, sim.quiet)?;
            let set = experiment::figures_of(&s, &problem, &rows, &cfg);
            let files =
                crate::plot::write_figures_with(&set, &out, force).map_err(|e| match e {
                    crate::plot::PlotError::Exists { .. } => {
                        Failure::input(format!("gridpoll: {e}"))
                    }
                    // Where the figures go is the user's --out.
                    crate::plot::PlotError::CreateDir { .. } => {
                        Failure::input(format!("gridpoll: --out: {e}"))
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
            let names = schedulers
                .unwrap_or_else(crate::study::default_schedulers)
                .iter()
                .map(|n| planned_name(n, &plan))
                .collect::<Result<Vec<_>, _>>()?;
            check_schedulers(&names, "--schedulers", &opts)?;
            crate::interrupt::install().map_err(|m| Failure::other(format!("gridpoll: {m}")))?;
            let bar = spinner(false, "study");
            let study = {
                let _progress = SearchProgress::attach(&bar, false);
                crate::study::run(&problem, &names, &opts)
            };
            bar.finish_and_clear();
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
            }?;
            if crate::interrupt::interrupted() {
                return Err(interrupted_search());
            }
            Ok(())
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
            if let Some(v) = &schedulers {
                check_schedulers(v, "--schedulers", &opts)?;
            }
            let recorder = rec.open(&s, cfg.seed)?;
            cfg.keep_example = recorder.is_some();
            cfg.keep_bands = recorder.is_some();
            crate::interrupt::install().map_err(|m| Failure::other(format!("gridpoll: {m}")))?;
            let schedulers = schedulers
                .map(|v| {
                    v.iter()
                        .map(|n| planned_name(n, &plan))
                        .collect::<Result<Vec<_>, _>>()
                })
                .transpose()?;
            let (rows, truth) = compare_rows(&s, &problem, schedulers, &opts, &cfg, sim.quiet)?;
            let interrupted =
                rows.iter().any(|r| r.sim.mc.interrupted) || crate::interrupt::interrupted();
            // After Ctrl-C every row holds the same first runs (paired).
            let runs = rows.first().map_or(cfg.runs, |r| r.sim.mc.costs.len());
            if let Some(mut r) = recorder {
                let traces: Vec<_> = rows
                    .iter()
                    .map(|row| experiment::trace_of(&problem, &row.sim.planned, Some(&row.sim.mc)))
                    .collect();
                for (t, row) in traces.iter().zip(&rows) {
                    r.log_scheduler(t).map_err(record_err)?;
                    log_search(&mut r, &row.sim.planned.schedule)?;
                }
                feeder::record_feeder(&mut r, &s, &traces, truth.as_ref())?;
                if let Some(rt) = rows
                    .iter()
                    .find_map(|row| experiment::relax_trace_of(&row.sim.planned))
                {
                    r.log_relaxation(&rt).map_err(record_err)?;
                }
                r.finish().map_err(record_err)?;
            }
            let timing = Timing(!plan.no_timing);
            let mut text = match format {
                Format::Table => report::compare_table(&problem, &rows, runs, cfg.seed, timing),
                Format::Json => {
                    let rows_json = report::compare_json(&problem, &rows, runs, cfg.seed, timing);
                    json_text(&match &truth {
                        // Feeder scenarios: the rows and the plant comparison.
                        Some(tc) => serde_json::json!({
                            "schedulers": rows_json,
                            "truth": crate::truth::report::truth_json(tc, timing.0),
                        }),
                        None => rows_json,
                    })
                }
                Format::Csv => report::compare_csv(&problem, &rows, runs, cfg.seed, timing),
            };
            if let (Some(tc), Format::Table) = (&truth, &format) {
                text.push('\n');
                text.push_str(&crate::truth::report::truth_table(tc));
            }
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
/// For feeder scenarios the runs are on the scenario's plant (DER limits,
/// and `truth = "ac"`), and the plant comparison comes back beside the rows.
fn compare_rows(
    s: &Scenario,
    problem: &crate::problem::Problem,
    schedulers: Option<Vec<String>>,
    opts: &SchedulerOptions,
    cfg: &SimConfig,
    quiet: bool,
) -> Result<
    (
        Vec<experiment::CompareRow>,
        Option<experiment::TruthCompare>,
    ),
    Failure,
> {
    let lqr = s
        .lqr()
        .map_err(|e| Failure::other(format!("gridpoll: LQR: {e}")))?;
    let plant = plant_of(s)?;
    let names = schedulers.unwrap_or_else(|| s.compare.clone());
    let bar = spinner(quiet, "comparing");
    let _progress = SearchProgress::attach(&bar, quiet);
    let out = experiment::compare_on(
        &plant,
        problem,
        &lqr,
        &names,
        &s.baseline,
        opts,
        cfg,
        |name| bar.set_message(format!("{name}: planning and {} runs", cfg.runs)),
    )?;
    bar.finish_and_clear();
    Ok(out)
}
