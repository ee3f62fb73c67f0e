//! Experiments: plan a schedule, evaluate it, simulate it, and compare several
//! side by side with paired gains. The CLI and the tests both go through here;
//! it names no concrete scheduler (names are resolved by `schedule::from_name`).

use crate::events::LossPlanning;
use crate::expected;
use crate::lqr::FiniteLqr;
use crate::model::Objective;
use crate::problem::Problem;
use crate::schedule::{self, Schedule, ScheduleError, SchedulerOptions};
use crate::simulate::{self, McResult, SimConfig};
use crate::stats::{self, Estimate};
use std::time::Instant;

/// A planned schedule with its exact covariance costs.
#[derive(Clone, Debug)]
pub struct Planned {
    /// The schedule.
    pub schedule: Schedule,
    /// `Σ_k trace(P_k)` (Eq. trace), whatever the objective.
    pub trace_cost: f64,
    /// The scenario's objective `Σ_k trace(W_k P_k)`.
    pub objective_cost: f64,
    /// `P_1..P_K`.
    pub covariances: Vec<Vec<f64>>,
    /// Wall time of planning.
    pub seconds: f64,
}

/// Plans with the named strategy and evaluates the result exactly.
pub fn plan(
    problem: &Problem,
    name: &str,
    opts: &SchedulerOptions,
) -> Result<Planned, ScheduleError> {
    let scheduler = schedule::from_name(name, opts)?;
    let t = Instant::now();
    let schedule = scheduler.schedule(problem)?;
    let seconds = t.elapsed().as_secs_f64();
    Ok(evaluate(problem, schedule, seconds))
}

/// Exact costs of a given schedule.
pub fn evaluate(problem: &Problem, schedule: Schedule, seconds: f64) -> Planned {
    let (covariances, objective_cost) = problem.evaluate(&schedule.slots);
    let n = problem.n();
    let trace_cost = match problem.objective {
        Objective::Trace => objective_cost,
        _ => covariances
            .iter()
            .enumerate()
            .map(|(k, p)| Objective::Trace.slot_cost(k, p, n))
            .sum(),
    };
    Planned {
        schedule,
        trace_cost,
        objective_cost,
        covariances,
        seconds,
    }
}

/// A planned and simulated schedule.
#[derive(Clone, Debug)]
pub struct Simulated {
    /// The plan.
    pub planned: Planned,
    /// Its Monte Carlo.
    pub mc: McResult,
    /// Wall time of the Monte Carlo.
    pub mc_seconds: f64,
    /// Exact `E[J]` by moment propagation (no sampling), same initial
    /// condition as the Monte Carlo; `None` under packet loss, where the
    /// gains depend on which reports arrived (the Monte Carlo alone answers).
    pub expected_cost: Option<f64>,
    /// Wall time of the exact expected cost.
    pub expected_seconds: f64,
}

/// Simulates a plan. Under packet loss with `loss_planning = "realised"`
/// the strategy that made the plan re-plans at every slot of every run from
/// the realised covariance (and is refused if it cannot).
pub fn simulate(
    problem: &Problem,
    lqr: &FiniteLqr,
    planned: Planned,
    cfg: &SimConfig,
) -> Result<Simulated, ScheduleError> {
    let t = Instant::now();
    let slots = &planned.schedule.slots;
    let mc = if problem.has_loss() && problem.loss_planning() == LossPlanning::Realised {
        // The label names the strategy with its parameters ("sliding-d5").
        let planner =
            schedule::from_name(&planned.schedule.scheduler, &SchedulerOptions::default())?;
        simulate::monte_carlo_replanned(problem, lqr, slots, cfg, planner.as_ref())?
    } else {
        simulate::monte_carlo(problem, lqr, slots, cfg)
    };
    let mc_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let expected_cost = (!problem.has_loss())
        .then(|| expected::expected_cost(problem, lqr, slots, expected::Prior::Fixed));
    let expected_seconds = t.elapsed().as_secs_f64();
    Ok(Simulated {
        planned,
        mc,
        mc_seconds,
        expected_cost,
        expected_seconds,
    })
}

/// One row of a comparison.
#[derive(Clone, Debug)]
pub struct CompareRow {
    /// The simulated schedule.
    pub sim: Simulated,
    /// Paired gain over the baseline, percent, with its CI.
    pub gain_vs_baseline: Estimate,
    /// Exact gain `100·(1 − E[J]/E[J_baseline])`, no sampling error (`None`
    /// when the exact costs are not defined, under packet loss).
    pub exact_gain_vs_baseline: Option<f64>,
    /// Whether this row is the baseline.
    pub is_baseline: bool,
}

/// Plans and simulates every named strategy under common random numbers and
/// computes each one's paired gain over `baseline` (added first if absent).
pub fn compare(
    problem: &Problem,
    lqr: &FiniteLqr,
    names: &[String],
    baseline: &str,
    opts: &SchedulerOptions,
    cfg: &SimConfig,
    mut progress: impl FnMut(&str),
) -> Result<Vec<CompareRow>, ScheduleError> {
    // The user's order, duplicates (by label) dropped, baseline prepended
    // when it was not named.
    let base_label = schedule::from_name(baseline, opts)?.label();
    let mut order: Vec<String> = Vec::new();
    let mut labels: Vec<String> = Vec::new();
    for name in names {
        let label = schedule::from_name(name, opts)?.label();
        if !labels.contains(&label) {
            labels.push(label);
            order.push(name.clone());
        }
    }
    if !labels.contains(&base_label) {
        order.insert(0, baseline.to_string());
    }
    let mut sims: Vec<Simulated> = Vec::with_capacity(order.len());
    for name in &order {
        progress(name);
        let planned = plan(problem, name, opts)?;
        sims.push(simulate(problem, lqr, planned, cfg)?);
        if sims.last().is_some_and(|s| s.mc.interrupted) {
            break;
        }
    }
    if sims.iter().any(|s| s.mc.interrupted) {
        // Keep what is paired: the first runs every finished row has, which
        // common random numbers make a valid, shorter comparison.
        let kept = sims.iter().map(|s| s.mc.costs.len()).min().unwrap_or(0);
        for s in &mut sims {
            s.mc.costs.truncate(kept);
            s.mc.mean = stats::mean_ci(&s.mc.costs);
            s.mc.interrupted = true;
        }
    }
    let base_idx = sims
        .iter()
        .position(|s| s.planned.schedule.scheduler == base_label)
        .ok_or_else(|| {
            ScheduleError::Failed(
                "interrupted (Ctrl-C) before the baseline was simulated; nothing to compare".into(),
            )
        })?;
    let base_costs = sims[base_idx].mc.costs.clone();
    let base_exact = sims[base_idx].expected_cost;
    Ok(sims
        .into_iter()
        .enumerate()
        .map(|(i, sim)| CompareRow {
            gain_vs_baseline: stats::paired_gain_pct(&sim.mc.costs, &base_costs),
            exact_gain_vs_baseline: sim
                .expected_cost
                .zip(base_exact)
                .map(|(c, b)| 100.0 * (1.0 - c / b)),
            is_baseline: i == base_idx,
            sim,
        })
        .collect())
}

/// The recorder's view of a planned (and possibly simulated) schedule.
pub fn trace_of(
    problem: &Problem,
    planned: &Planned,
    sim: Option<&McResult>,
) -> crate::record::SchedulerTrace {
    use crate::record::{EpisodeTrace, MonteCarloBands, SchedulerTrace};
    let n = problem.n();
    let example = sim.and_then(|m| m.example.as_ref()).map(|e| EpisodeTrace {
        state: e.state.clone(),
        estimate: e.estimate.clone(),
        control: e.control.clone(),
        cumulative_cost: e.cumulative_cost.clone(),
    });
    let bands = sim.and_then(|m| {
        m.bands.as_ref().map(|b| MonteCarloBands {
            // The first `b.runs` runs (at most simulate::BAND_RUNS).
            runs: b.runs,
            cost_mean: b.cost.iter().map(|c| c.0).collect(),
            cost_p05: b.cost.iter().map(|c| c.1).collect(),
            cost_p95: b.cost.iter().map(|c| c.2).collect(),
            state_mean: b
                .state
                .iter()
                .map(|s| s.iter().map(|c| c.0).collect())
                .collect(),
            state_p05: b
                .state
                .iter()
                .map(|s| s.iter().map(|c| c.1).collect())
                .collect(),
            state_p95: b
                .state
                .iter()
                .map(|s| s.iter().map(|c| c.2).collect())
                .collect(),
        })
    });
    SchedulerTrace {
        name: planned.schedule.scheduler.clone(),
        sequence: planned.schedule.slots.clone(),
        trace_p: planned
            .covariances
            .iter()
            .enumerate()
            .map(|(k, p)| Objective::Trace.slot_cost(k, p, n))
            .collect(),
        covariances: planned.covariances.clone(),
        example,
        bands,
    }
}

/// The relaxation's weights and bound, when a schedule carries them.
pub fn relax_trace_of(planned: &Planned) -> Option<crate::record::RelaxTrace> {
    let lb = planned.schedule.lower_bound?;
    let rows = planned.schedule.info.get("relaxed_weights")?.as_array()?;
    let weights = rows
        .iter()
        .map(|r| {
            r.as_array()
                .map(|v| v.iter().filter_map(|x| x.as_f64()).collect())
        })
        .collect::<Option<Vec<Vec<f64>>>>()?;
    Some(crate::record::RelaxTrace {
        weights,
        lower_bound: lb,
    })
}

/// The figures' view of a compare (`gridpoll report`).
pub fn figures_of(
    scenario: &crate::scenario::Scenario,
    problem: &Problem,
    rows: &[CompareRow],
    cfg: &SimConfig,
) -> crate::plot::FigureSet {
    use crate::plot::{Band, FigureSet, SchedulerFigureData};
    let n = problem.n();
    let schedulers = rows
        .iter()
        .map(|r| {
            let p = &r.sim.planned;
            let ex = r.sim.mc.example.clone().unwrap_or_default();
            let bands = r.sim.mc.bands.clone().unwrap_or_default();
            let x: Vec<f64> = (1..=problem.horizon()).map(|k| k as f64).collect();
            SchedulerFigureData {
                name: p.schedule.scheduler.clone(),
                state: ex.state,
                estimate: ex.estimate,
                variance: p
                    .covariances
                    .iter()
                    .map(|c| (0..n).map(|i| c[i * n + i]).collect())
                    .collect(),
                trace_p: p
                    .covariances
                    .iter()
                    .enumerate()
                    .map(|(k, c)| Objective::Trace.slot_cost(k, c, n))
                    .collect(),
                cost_band: Band {
                    label: p.schedule.scheduler.clone(),
                    x,
                    mean: bands.cost.iter().map(|c| c.0).collect(),
                    lo: bands.cost.iter().map(|c| c.1).collect(),
                    hi: bands.cost.iter().map(|c| c.2).collect(),
                },
                error_rms: bands.error_rms,
                sequence: p
                    .schedule
                    .slots
                    .iter()
                    .map(|s| s.iter().map(|&i| crate::model::sensor_number(i)).collect())
                    .collect(),
                allocation: p.schedule.allocation(problem.n_sensors()),
            }
        })
        .collect();
    FigureSet {
        scenario: scenario.name.clone(),
        sensor_names: scenario
            .model
            .sensors
            .iter()
            .map(|s| s.name.clone())
            .collect(),
        state_names: (1..=n).map(|i| format!("V{i}")).collect(),
        unit: "scenario units".into(),
        transition_state: None,
        schedulers,
        relaxed_weights: rows
            .iter()
            .find_map(|r| relax_trace_of(&r.sim.planned))
            .map(|t| t.weights),
        // The bands and RMS curves summarise the first runs only
        // (simulate::band_runs); every row has the same number.
        runs: rows
            .iter()
            .find_map(|r| r.sim.mc.bands.as_ref().map(|b| b.runs))
            .unwrap_or(cfg.runs),
        seed: cfg.seed,
    }
}
