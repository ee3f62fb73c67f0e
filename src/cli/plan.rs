//! `check` and `schedule`: a scenario validated and summarised, and one schedule planned
//! (with its certificate, checkpoint and recording).

use super::common;
use super::common::{
    emit, install_interrupt, interrupted_search, json_text, log_search, plan_with_progress,
    record_err, Failure, PlanArgs, RecordArgs, Setup,
};
use crate::output::report::{self, Timing};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub(super) struct CheckArgs {
    /// Scenario file (TOML).
    pub(super) scenario: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub(super) json: bool,
}

/// `gridpoll check`.
pub(super) fn check(a: CheckArgs) -> Result<(), Failure> {
    let CheckArgs { scenario, json } = a;
    let s =
        crate::scenario::Scenario::load(&scenario).map_err(|e| Failure::input(e.to_string()))?;
    s.problem()
        .map_err(|e| Failure::input(format!("{}: schedule: {e}", s.file)))?;
    // Every closed loop needs the gains: a recursion that breaks down is
    // found here, not by the first compare.
    common::lqr_of(&s)?;
    if json {
        emit(&json_text(&report::check_json(&s)))
    } else {
        emit(&report::check_text(&s))
    }
}

#[derive(Args, Debug)]
pub(super) struct ScheduleArgs {
    /// Scenario file (TOML).
    pub(super) scenario: PathBuf,
    /// Strategy: round-robin, greedy, sliding (window --window), sliding-dN,
    /// brute-force, relaxed (also relaxed-argmax, -sigma-delta, -random,
    /// -receding, -best, -polish, relaxed-sdp…, relaxed-fo…), optimal,
    /// optimal-gP, miqp (also miqp-perspective, miqp-gP).
    #[arg(long)]
    pub(super) scheduler: String,
    #[command(flatten)]
    pub(super) plan: PlanArgs,
    #[command(flatten)]
    pub(super) rec: RecordArgs,
    /// Keep the search's certificate (incumbent, proven bound, gap) in
    /// FILE while it runs, and the schedule when it ends (optimal).
    #[arg(long, value_name = "FILE.json")]
    pub(super) checkpoint: Option<PathBuf>,
    /// Continue the optimal search saved by `--checkpoint FILE` (its open
    /// nodes are in FILE.nodes), checkpointing into FILE unless
    /// --checkpoint names another file.
    #[arg(long, value_name = "FILE.json")]
    pub(super) resume: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub(super) json: bool,
}

/// `gridpoll schedule`.
pub(super) fn schedule(a: ScheduleArgs) -> Result<(), Failure> {
    let ScheduleArgs {
        scenario,
        scheduler,
        plan,
        rec,
        checkpoint,
        resume,
        json,
    } = a;
    let setup = Setup::new(&scenario, &plan)?;
    let scheduler = setup
        .schedulers(std::slice::from_ref(&scheduler), "--scheduler", &plan)?
        .remove(0);
    if let Some(r) = crate::schedule::from_name(&scheduler, &setup.opts)?.reference() {
        return Err(Failure::input(format!(
            "gridpoll: --scheduler {}: a reference row of a comparison, not a schedule of the \
             channel (it has no plan to print); use compare or run",
            r.label()
        )));
    }
    let saved = match &resume {
        Some(p) => Some(super::resume::read(p, &setup.problem, &scheduler)?),
        None => None,
    };
    let checkpoint = match checkpoint.or_else(|| resume.clone()) {
        Some(path) => {
            let force = rec.force || resume.as_ref() == Some(&path);
            crate::output::atomic::check(&path, force, &[scenario.as_path()], "--checkpoint")
                .map_err(Failure::input)?;
            Some(common::Checkpoint {
                path,
                scenario: setup.s.file.clone(),
                scheduler: scheduler.clone(),
            })
        }
        None => None,
    };
    install_interrupt()?;
    let mut recorder = rec.open(&setup.s, setup.s.seed)?;
    if let Some(r) = recorder.as_mut() {
        let names = std::slice::from_ref(&scheduler);
        let layout = crate::output::views::layout_of(
            &setup.s,
            &setup.problem,
            names,
            None,
            &setup.opts,
            false,
        );
        r.declare_layout(&layout).map_err(record_err)?;
    }
    let planned = {
        let _session = super::resume::SessionGuard::attach(
            checkpoint.as_ref().map(|c| c.path.as_path()),
            saved,
        );
        plan_with_progress(&setup, &scheduler, false, plan.progress, checkpoint.clone())?
    };
    let Setup { s, problem, .. } = setup;
    if let Some(ck) = &checkpoint {
        ck.write_final(report::schedule_json(
            &problem,
            &planned,
            Timing(!plan.no_timing),
        ))?;
    }
    if let Some(r) = recorder.as_mut() {
        r.log_scheduler(&crate::output::views::trace_of(&problem, &planned, None))
            .map_err(record_err)?;
        if let Some(rt) = crate::output::views::relax_trace_of(&planned) {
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
        let solver_bound = planned.schedule.info.get("solver_bound");
        if let Some(lb) = solver_bound.and_then(|v| v.as_f64()) {
            text.push_str(&format!(
                "  solver bound = {lb:.6} (to Clarabel's tolerance, not certified)"
            ));
            if let Some(g) = crate::schedule::gap_pct(planned.objective_cost, lb) {
                text.push_str(&format!(" (gap {g:.4} %)"));
            }
            text.push('\n');
        }
        if let Some(v) = planned.schedule.info.get("optimal") {
            let why = planned.schedule.info["stopped_by"]
                .as_str()
                .map_or(String::new(), |w| format!(", stopped by {w}"));
            let what = if solver_bound.is_some() {
                "optimal to the solver's tolerance"
            } else {
                "proven optimal"
            };
            text.push_str(&format!("  {what}: {v}{why}\n"));
        }
        if let Some(why) = report::stopped_text(&planned) {
            text.push_str(&format!("  {why}\n"));
        }
        if timing.0 {
            text.push_str(&format!("  planned in {:.4} s\n", planned.seconds));
        }
        emit(&text)
    }?;
    if crate::util::interrupt::interrupted() {
        return Err(interrupted_search());
    }
    Ok(())
}
