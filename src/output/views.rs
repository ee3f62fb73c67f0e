//! The output stage's views of simulation results: the recorder's layout
//! ([`layout_of`], known before the runs) and traces ([`trace_of`],
//! [`relax_trace_of`]), and the figures' data ([`figures_of`]),
//! built from what [`crate::sim::experiment`] returns. The recorder and the
//! plots themselves take plain vectors and know nothing of the simulation.

use crate::model::problem::Problem;
use crate::model::Objective;
use crate::output::plot::{Band, FigureSet, SchedulerFigureData};
use crate::output::record::{
    EpisodeTrace, MonteCarloBands, RecordingLayout, RelaxTrace, SchedulerTrace,
};
use crate::scenario::Scenario;
use crate::schedule::SchedulerOptions;
use crate::sim::closed_loop::{McResult, SimConfig};
use crate::sim::experiment::{CompareRow, Planned};

/// The recording's layout for the schedulers `names` (strategy names, as given to
/// `compare`; `baseline` is added first when none of them is it), known before
/// anything runs: their labels, the model's sizes, the feeder's bus numbers as the
/// state names, and whether episodes (a simulation) and a relaxation will follow.
/// Names that do not build are left out (the caller checked them already).
pub fn layout_of(
    scenario: &Scenario,
    problem: &Problem,
    names: &[String],
    baseline: Option<&str>,
    opts: &SchedulerOptions,
    episodes: bool,
) -> RecordingLayout {
    let label = |n: &str| crate::schedule::from_name(n, opts).ok().map(|s| s.label());
    let mut labels: Vec<String> = Vec::new();
    for l in names.iter().filter_map(|n| label(n)) {
        if !labels.contains(&l) {
            labels.push(l);
        }
    }
    if let Some(b) = baseline.and_then(label) {
        if !labels.contains(&b) {
            labels.insert(0, b);
        }
    }
    let feeder = feeder_layout(scenario);
    let n = problem.n();
    let state_names = feeder
        .as_ref()
        .map(|f| {
            let mut names = vec![String::new(); n];
            for (b, s) in f.state_of_bus.iter().enumerate() {
                if let Some(i) = s.filter(|&i| i < n) {
                    let what = if scenario.phased.is_some() {
                        "node"
                    } else {
                        "bus"
                    };
                    names[i] = format!("{what} {}", f.bus_names[b]);
                }
            }
            names
        })
        .filter(|v| v.iter().all(|s| !s.is_empty()))
        .unwrap_or_default();
    RecordingLayout {
        relaxation: labels.iter().any(|l| l.starts_with("relaxed")),
        schedulers: labels,
        horizon: problem.horizon(),
        n_state: n,
        n_control: problem.model.m(),
        state_names,
        episodes,
        feeder,
    }
}

/// The recorder's view of a planned (and possibly simulated) schedule.
pub fn trace_of<'a>(
    problem: &Problem,
    planned: &'a Planned,
    sim: Option<&McResult>,
) -> SchedulerTrace<'a> {
    let n = problem.n();
    let example = sim.and_then(|m| m.example.as_ref()).map(|e| EpisodeTrace {
        state: e.state.clone(),
        estimate: e.estimate.clone(),
        control: e.control.clone(),
        cumulative_cost: e.cumulative_cost.clone(),
        setpoint: e.setpoint.clone(),
    });
    let bands = sim.and_then(|m| {
        m.bands.as_ref().map(|b| MonteCarloBands {
            // The first `b.runs` runs (at most closed_loop::BAND_RUNS).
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
        covariances: &planned.covariances,
        example,
        bands,
        reference: planned.schedule.reference.is_some(),
    }
}

/// The relaxation's weights and bound, when a schedule carries them.
pub fn relax_trace_of(planned: &Planned) -> Option<RelaxTrace> {
    let lb = planned.schedule.lower_bound?;
    let rows = planned.schedule.info.get("relaxed_weights")?.as_array()?;
    let weights = rows
        .iter()
        .map(|r| {
            r.as_array()
                .map(|v| v.iter().filter_map(|x| x.as_f64()).collect())
        })
        .collect::<Option<Vec<Vec<f64>>>>()?;
    Some(RelaxTrace {
        weights,
        lower_bound: lb,
    })
}

/// The figures' view of a compare (`gridpoll report`).
pub fn figures_of(
    scenario: &Scenario,
    problem: &Problem,
    rows: &[CompareRow],
    cfg: &SimConfig,
) -> FigureSet {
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
        // A feeder's states are bus voltages: named by their bus, as the
        // meters are.
        state_names: match &scenario.feeder {
            Some(f) => f.state_buses().iter().map(|b| format!("V{b}")).collect(),
            None => (1..=n).map(|i| format!("V{i}")).collect(),
        },
        unit: "scenario units".into(),
        transition_state: None,
        schedulers,
        relaxed_weights: rows
            .iter()
            .find_map(|r| relax_trace_of(&r.sim.planned))
            .map(|t| t.weights),
        // The bands and RMS curves summarise the first runs only
        // (closed_loop::band_runs); every row has the same number.
        runs: rows
            .iter()
            .find_map(|r| r.sim.mc.bands.as_ref().map(|b| b.runs))
            .unwrap_or(cfg.runs),
        seed: cfg.seed,
        truth_note: (scenario.truth == crate::scenario::TruthKind::Ac)
            .then(|| "linear truth with the DER limits (the AC truth: report's table)".into()),
    }
}

/// The Feeder tab's network of a scenario on a feeder (MATPOWER or three
/// phase), `None` for an explicit model.
pub fn feeder_layout(scenario: &Scenario) -> Option<crate::output::record::FeederLayout> {
    scenario
        .feeder
        .as_ref()
        .map(|f| f.recording_layout())
        .or_else(|| scenario.phased.as_ref().map(|p| p.recording_layout()))
}
