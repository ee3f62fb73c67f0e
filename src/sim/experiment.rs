//! Experiments: plan a schedule, evaluate it, simulate it, and compare several
//! side by side with paired gains. The CLI and the tests both go through here;
//! it names no concrete scheduler (names are resolved by `schedule::from_name`).

use crate::model::events::LossPlanning;
use crate::model::lqr::FiniteLqr;
use crate::model::problem::Problem;
use crate::model::Objective;
use crate::scenario::TruthKind;
use crate::schedule::{self, Reference, Schedule, ScheduleError, SchedulerOptions};
use crate::sim::closed_loop::{self, McResult, SimConfig};
use crate::sim::day::UtilityCounts;
use crate::sim::expected;
use crate::sim::stats::{self, Estimate};
use crate::sim::truth::{PfFailure, Plant};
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
    simulate_on(&Plant::model(), problem, lqr, planned, cfg)
}

/// [`fn@simulate`] on the linear truth of `plant` with its DER limits (the AC
/// truth, if any, is [`compare_on`]'s: this is the model's world, which the
/// exact `E[J]` describes when no limit binds).
pub fn simulate_on(
    plant: &Plant,
    problem: &Problem,
    lqr: &FiniteLqr,
    planned: Planned,
    cfg: &SimConfig,
) -> Result<Simulated, ScheduleError> {
    let off;
    let lqr = match planned.schedule.reference {
        Some(Reference::Uncontrolled) => {
            off = FiniteLqr::off(problem.n(), problem.model.m(), problem.horizon());
            &off
        }
        _ => lqr,
    };
    let t = Instant::now();
    let slots = &planned.schedule.slots;
    let planner = replanner(problem, &planned)?;
    let twin = plant.linear_twin();
    let channel = linear_channel(&twin, problem, planner.as_deref())?;
    let mc = closed_loop::monte_carlo_via(problem, lqr, slots, channel, cfg)?;
    let mc_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    // Over a day (or toward a reference voltage) the means move with the
    // known terms; they stay deterministic, so E[J] is still exact.
    let known = plant.day.as_ref().map(|d| d.terms(&problem.model, lqr));
    let expected_cost = (!problem.has_loss()).then(|| {
        expected::expected_cost_known(problem, lqr, slots, expected::Prior::Fixed, known.as_ref())
    });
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
    /// The row's share of the gain every meter reaching the centre would
    /// bring over the baseline ([`Share`]).
    pub share_of_reachable: Share,
}

/// A row's share of the reachable gain, `(J_b − J_s) / (J_b − J_all-meters)`
/// in percent with its paired CI ([`stats::PairMoments::ratio_pct`] of the
/// two differences).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Share {
    /// The comparison has no all-meters row.
    NoReference,
    /// The reachable gain's own 95 % CI contains 0: no schedule can gain
    /// measurably here, and the share of nothing is not a number.
    Undefined,
    /// The share and its 95 % CI.
    Of(Estimate),
    /// The row without control: what it loses is control, not information,
    /// so it is no share of the information's gain.
    NotApplicable,
}

/// Which rows run without control (the uncontrolled reference).
fn uncontrolled_rows<'a>(schedules: impl Iterator<Item = &'a Schedule>) -> Vec<bool> {
    schedules
        .map(|s| s.reference == Some(Reference::Uncontrolled))
        .collect()
}

/// The gains a row runs with instead of the scenario's: the zero gains
/// `off` for the uncontrolled reference, `None` (the LQR's) otherwise.
fn row_lqr<'a>(schedule: &Schedule, off: &'a FiniteLqr) -> Option<&'a FiniteLqr> {
    (schedule.reference == Some(Reference::Uncontrolled)).then_some(off)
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
    progress: impl FnMut(&str),
) -> Result<Vec<CompareRow>, ScheduleError> {
    Ok(compare_rows_on(
        &Plant::model(),
        problem,
        lqr,
        names,
        baseline,
        opts,
        cfg,
        progress,
    )?
    .0)
}

/// [`compare`] on a scenario's plant ([`Plant::of`]): the rows are the
/// linear truth with the DER limits; with limits or an AC truth the
/// [`TruthCompare`] gives, per schedule, the linear and the plant's cost,
/// saturation, power-flow failures and whether the ranking holds.
#[allow(clippy::too_many_arguments)]
pub fn compare_on(
    plant: &Plant,
    problem: &Problem,
    lqr: &FiniteLqr,
    names: &[String],
    baseline: &str,
    opts: &SchedulerOptions,
    cfg: &SimConfig,
    progress: impl FnMut(&str),
) -> Result<(Vec<CompareRow>, Option<TruthCompare>), ScheduleError> {
    compare_rows_on(plant, problem, lqr, names, baseline, opts, cfg, progress)
}

#[allow(clippy::too_many_arguments)]
fn compare_rows_on(
    plant: &Plant,
    problem: &Problem,
    lqr: &FiniteLqr,
    names: &[String],
    baseline: &str,
    opts: &SchedulerOptions,
    cfg: &SimConfig,
    mut progress: impl FnMut(&str),
) -> Result<(Vec<CompareRow>, Option<TruthCompare>), ScheduleError> {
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
    let base = match labels.iter().position(|l| *l == base_label) {
        Some(i) => i,
        None => {
            order.insert(0, baseline.to_string());
            0
        }
    };
    progress(&order.join(", "));
    let planned = plan_rows(problem, &order, base, opts)?;
    let base_idx = planned
        .iter()
        .position(|p| p.schedule.scheduler == base_label)
        .ok_or_else(|| {
            ScheduleError::Failed(
                "interrupted (Ctrl-C) before the baseline was planned; nothing to compare".into(),
            )
        })?;
    progress("simulating");
    side_by_side(plant, problem, lqr, planned, base_idx, cfg, &mut progress)
}

/// Plans every row of `order` at once, one row a task on the worker pool,
/// so a comparison waits for its slowest planner rather than for their sum
/// (on IEEE 123 the sliding window and the relaxation take half a minute
/// each). Each plan is deterministic on its own, so the rows are those of
/// planning them one after the other, in `order`.
///
/// After Ctrl-C only rows whose plan finished before it are kept (a search
/// the flag stopped early is not passed on as planned), with the row
/// `base` (the baseline), which is always planned, as the comparison needs
/// it; rows not yet started are not started. After a refusal no further row
/// starts, and the first refusal in `order` is returned.
fn plan_rows(
    problem: &Problem,
    order: &[String],
    base: usize,
    opts: &SchedulerOptions,
) -> Result<Vec<Planned>, ScheduleError> {
    use crate::util::interrupt::interrupted;
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicBool, Ordering};
    let refused = AtomicBool::new(false);
    let rows: Vec<Option<Result<Planned, ScheduleError>>> = order
        .par_iter()
        .enumerate()
        // One row a task: the slow rows must not queue behind each other.
        .with_max_len(1)
        .map(|(i, name)| {
            if refused.load(Ordering::Relaxed) || (i != base && interrupted()) {
                return None;
            }
            let row = plan(problem, name, opts);
            if row.is_err() {
                refused.store(true, Ordering::Relaxed);
            }
            // Read after the plan returned: a row that finished before the
            // flag rose is whole.
            (i == base || row.is_err() || !interrupted()).then_some(row)
        })
        .collect();
    let mut planned = Vec::with_capacity(rows.len());
    for row in rows.into_iter().flatten() {
        planned.push(row?);
    }
    Ok(planned)
}

/// How `planned` runs on the linear truth of `plant` with its DER limits,
/// as [`simulate_on`] runs it: the planner is the one that re-plans under
/// `loss_planning = "realised"`.
fn linear_channel<'a>(
    plant: &'a Plant,
    problem: &Problem,
    planner: Option<&'a dyn schedule::Scheduler>,
) -> Result<closed_loop::Channel<'a>, ScheduleError> {
    let realised = problem.has_loss() && problem.loss_planning() == LossPlanning::Realised;
    if plant.limits.is_some() && realised {
        return Err(ScheduleError::Unsupported(
            "DER limits with loss_planning = \"realised\" are not simulated (the re-planning \
             loop runs without limits); use loss_planning = \"expected\""
                .into(),
        ));
    }
    Ok(match planner {
        _ if plant.limits.is_some() => closed_loop::Channel::Plant(plant),
        Some(p) if realised => closed_loop::Channel::Replanned(p),
        _ => closed_loop::Channel::Model,
    })
}

/// The strategy that re-plans `planned` at every slot, when the problem
/// asks for it (packet loss with `loss_planning = "realised"`).
fn replanner(
    problem: &Problem,
    planned: &Planned,
) -> Result<Option<Box<dyn schedule::Scheduler>>, ScheduleError> {
    if problem.has_loss() && problem.loss_planning() == LossPlanning::Realised {
        // The label names the strategy with its parameters ("sliding-d5").
        schedule::from_name(&planned.schedule.scheduler, &SchedulerOptions::default()).map(Some)
    } else {
        Ok(None)
    }
}

/// Whether `planned` can be simulated on `plant` as [`side_by_side`] would
/// (the refusals of [`simulate_on`]), without running it.
pub fn check_simulatable(
    plant: &Plant,
    problem: &Problem,
    lqr: &FiniteLqr,
    planned: &Planned,
) -> Result<(), ScheduleError> {
    let planner = replanner(problem, planned)?;
    let twin = plant.linear_twin();
    let channel = linear_channel(&twin, problem, planner.as_deref())?;
    closed_loop::check(problem, lqr, planned.schedule.slots.as_slice(), channel)?;
    if plant.ac.is_some() {
        closed_loop::check(
            problem,
            lqr,
            planned.schedule.slots.as_slice(),
            closed_loop::Channel::Plant(plant),
        )?;
    }
    Ok(())
}

/// Simulates `planned` side by side on the same runs (common random
/// numbers), each on the linear truth with `plant`'s DER limits and, for an
/// AC plant, on the AC truth too, in one pass of [`closed_loop::side_by_side`]:
/// the paired gains over row `baseline` and, with limits or an AC truth, the
/// [`TruthCompare`] are folded in chunk by chunk, so nothing is kept per run.
/// After Ctrl-C every row and truth holds the same first runs.
pub fn side_by_side(
    plant: &Plant,
    problem: &Problem,
    lqr: &FiniteLqr,
    planned: Vec<Planned>,
    baseline: usize,
    cfg: &SimConfig,
    mut progress: impl FnMut(&str),
) -> Result<(Vec<CompareRow>, Option<TruthCompare>), ScheduleError> {
    let rows = planned.len();
    let planners = planned
        .iter()
        .map(|p| replanner(problem, p))
        .collect::<Result<Vec<_>, _>>()?;
    let twin = plant.linear_twin();
    let off = FiniteLqr::off(problem.n(), problem.model.m(), problem.horizon());
    let mut jobs = Vec::with_capacity(2 * rows);
    for (p, planner) in planned.iter().zip(&planners) {
        jobs.push(closed_loop::Job {
            slots: &p.schedule.slots,
            channel: linear_channel(&twin, problem, planner.as_deref())?,
            lqr: row_lqr(&p.schedule, &off),
            keep_example: cfg.keep_example,
            keep_bands: cfg.keep_bands,
        });
    }
    let ac = plant.ac.is_some();
    if ac {
        progress("simulating on the linear and the AC truth");
        for p in &planned {
            jobs.push(closed_loop::Job {
                slots: &p.schedule.slots,
                channel: closed_loop::Channel::Plant(plant),
                lqr: row_lqr(&p.schedule, &off),
                keep_example: true,
                keep_bands: false,
            });
        }
    }
    let all_meters = planned
        .iter()
        .position(|p| p.schedule.reference == Some(Reference::AllMeters));
    let mut fold = PairedFold::new(rows, baseline, all_meters);
    let mut mcs = closed_loop::side_by_side(problem, lqr, &jobs, cfg, |_, costs| {
        let (linear, truth) = costs.split_at(rows);
        fold.add(linear, if ac { truth } else { linear });
    })?
    .into_iter();
    let linear_mc: Vec<McResult> = mcs.by_ref().take(rows).collect();
    let truth_mc: Vec<McResult> = mcs.collect();
    let sims: Vec<Simulated> = planned
        .into_iter()
        .zip(linear_mc)
        .map(|(planned, mc)| {
            let t = Instant::now();
            // Over a day (or toward a reference voltage) the means move with
            // the known terms; they stay deterministic, so E[J] is exact.
            let gains = row_lqr(&planned.schedule, &off).unwrap_or(lqr);
            let known = plant.day.as_ref().map(|d| d.terms(&problem.model, gains));
            let expected_cost = (!problem.has_loss()).then(|| {
                expected::expected_cost_known(
                    problem,
                    gains,
                    &planned.schedule.slots,
                    expected::Prior::Fixed,
                    known.as_ref(),
                )
            });
            Simulated {
                mc_seconds: mc.seconds,
                planned,
                mc,
                expected_cost,
                expected_seconds: t.elapsed().as_secs_f64(),
            }
        })
        .collect();
    let base_exact = sims[baseline].expected_cost;
    let uncontrolled = uncontrolled_rows(sims.iter().map(|s| &s.planned.schedule));
    let shares = fold.shares(&fold.linear_gain, &fold.linear_share, &uncontrolled);
    let compare_rows: Vec<CompareRow> = sims
        .into_iter()
        .zip(shares)
        .enumerate()
        .map(|(i, (sim, share))| CompareRow {
            gain_vs_baseline: fold.linear_gain[i].gain_pct(),
            exact_gain_vs_baseline: sim
                .expected_cost
                .zip(base_exact)
                .map(|(c, b)| 100.0 * (1.0 - c / b)),
            is_baseline: i == baseline,
            share_of_reachable: share,
            sim,
        })
        .collect();
    if plant.limits.is_none() && !ac {
        return Ok((compare_rows, None));
    }
    let truth = truth_compare(plant, problem, &compare_rows, truth_mc, &fold, cfg);
    Ok((compare_rows, Some(truth)))
}

/// The paired statistics of a side-by-side Monte Carlo, folded in chunk by
/// chunk: on the linear truth each row's gain over the baseline and the
/// difference of every two rows; on the scenario's truth the same over the
/// runs every row's plant solved (the paired sample), and each row's mean
/// there.
struct PairedFold {
    baseline: usize,
    /// The all-meters row, if any, and each row's moments of the pair
    /// `(J_b − J_s, J_b − J_all-meters)`, whose ratio is the share of the
    /// reachable gain, on each truth.
    all_meters: Option<usize>,
    linear_share: Vec<stats::PairMoments>,
    truth_share: Vec<stats::PairMoments>,
    linear_gain: Vec<stats::PairMoments>,
    /// `(a, b)` with `a < b` at `a·rows + b`: moments of `J_a − J_b`.
    linear_diff: Vec<stats::Moments>,
    truth_mean: Vec<stats::Moments>,
    truth_gain: Vec<stats::PairMoments>,
    truth_diff: Vec<stats::Moments>,
    paired_runs: usize,
}

impl PairedFold {
    fn new(rows: usize, baseline: usize, all_meters: Option<usize>) -> PairedFold {
        PairedFold {
            baseline,
            all_meters,
            linear_share: vec![stats::PairMoments::default(); rows],
            truth_share: vec![stats::PairMoments::default(); rows],
            linear_gain: vec![stats::PairMoments::default(); rows],
            linear_diff: vec![stats::Moments::default(); rows * rows],
            truth_mean: vec![stats::Moments::default(); rows],
            truth_gain: vec![stats::PairMoments::default(); rows],
            truth_diff: vec![stats::Moments::default(); rows * rows],
            paired_runs: 0,
        }
    }

    /// One chunk: each row's costs on the linear truth and on the scenario's.
    fn add(&mut self, linear: &[&[f64]], truth: &[&[f64]]) {
        let rows = linear.len();
        let b = self.baseline;
        let diff =
            |x: &[f64], y: &[f64]| -> Vec<f64> { x.iter().zip(y).map(|(p, q)| p - q).collect() };
        let shares = |costs: &[&[f64]], into: &mut [stats::PairMoments]| {
            if let Some(a) = self.all_meters {
                let reachable = diff(costs[b], costs[a]);
                for (i, m) in into.iter_mut().enumerate() {
                    m.merge(&stats::PairMoments::of(
                        &diff(costs[b], costs[i]),
                        &reachable,
                    ));
                }
            }
        };
        shares(linear, &mut self.linear_share);
        for i in 0..rows {
            self.linear_gain[i].merge(&stats::PairMoments::of(linear[i], linear[b]));
            for j in i + 1..rows {
                self.linear_diff[i * rows + j]
                    .merge(&stats::Moments::of(&diff(linear[i], linear[j])));
            }
        }
        let runs = truth.first().map_or(0, |t| t.len());
        let ok: Vec<bool> = (0..runs)
            .map(|r| truth.iter().all(|t| t[r].is_finite()))
            .collect();
        self.paired_runs += ok.iter().filter(|o| **o).count();
        let paired = |costs: &[f64]| -> Vec<f64> {
            costs
                .iter()
                .zip(&ok)
                .filter(|(_, ok)| **ok)
                .map(|(c, _)| *c)
                .collect()
        };
        let truth: Vec<Vec<f64>> = truth.iter().map(|t| paired(t)).collect();
        let views: Vec<&[f64]> = truth.iter().map(Vec::as_slice).collect();
        shares(&views, &mut self.truth_share);
        for i in 0..rows {
            self.truth_mean[i].merge(&stats::Moments::of(&truth[i]));
            self.truth_gain[i].merge(&stats::PairMoments::of(&truth[i], &truth[b]));
            for j in i + 1..rows {
                self.truth_diff[i * rows + j]
                    .merge(&stats::Moments::of(&diff(&truth[i], &truth[j])));
            }
        }
    }

    /// Each row's [`Share`] from one truth's gains and share moments:
    /// undefined where the all-meters row's own gain over the baseline has
    /// a CI containing 0, not applicable to the rows without control.
    fn shares(
        &self,
        gain: &[stats::PairMoments],
        share: &[stats::PairMoments],
        uncontrolled: &[bool],
    ) -> Vec<Share> {
        let Some(a) = self.all_meters else {
            return vec![Share::NoReference; share.len()];
        };
        let defined = stats::significant(&gain[a].gain_pct());
        share
            .iter()
            .zip(uncontrolled)
            .map(|(m, &off)| match (off, defined) {
                (true, _) => Share::NotApplicable,
                (false, false) => Share::Undefined,
                (false, true) => Share::Of(m.ratio_pct()),
            })
            .collect()
    }

    /// The 95 % CI of `J_a − J_b` on one truth.
    fn diff(moments: &[stats::Moments], rows: usize, a: usize, b: usize) -> Estimate {
        if a < b {
            moments[a * rows + b].estimate()
        } else {
            let e = moments[b * rows + a].estimate();
            Estimate {
                mean: -e.mean,
                lo: -e.hi,
                hi: -e.lo,
            }
        }
    }
}

/// One schedule under a plant: its cost on the linear truth and on the
/// scenario's truth, both with the DER limits.
#[derive(Clone, Debug)]
pub struct TruthRow {
    /// Scheduler label.
    pub scheduler: String,
    /// Exact `E[J]` of the linear model without limits (moment propagation).
    pub expected_cost: Option<f64>,
    /// Monte Carlo on the linear truth with the limits (the compare row's).
    pub linear: Estimate,
    /// Monte Carlo on the scenario's truth over its converged runs (the
    /// linear one again for `truth = "linear"`).
    pub truth: Estimate,
    /// Paired gains over the baseline, percent: on the linear truth, and on
    /// the scenario's truth over the runs every schedule solved.
    pub linear_gain_vs_baseline: Estimate,
    pub truth_gain_vs_baseline: Estimate,
    /// (slot, DER) pairs clipped by the limits, on each truth.
    pub linear_saturated: u64,
    pub truth_saturated: u64,
    /// Runs whose power flow failed.
    pub failed: usize,
    /// The first [`closed_loop::LISTED_FAILURES`] of them (run, slot,
    /// mismatch), in run order.
    pub failures: Vec<PfFailure>,
    /// Runs simulated (fewer than asked only after Ctrl-C).
    pub runs: usize,
    /// Wall time of the truth's Monte Carlo (0 when it is the linear one).
    pub truth_seconds: f64,
    /// Run 0 on the scenario's truth (when it converged and the comparison
    /// kept an example; always for the AC truth): `state` is the true voltage
    /// deviation `Δx_k` (the AC one for `ac`), `estimate` the filter's
    /// `Δx̂_k`, both in state units, `k = 0..K` — what the Feeder tab colours.
    pub example: Option<closed_loop::Episode>,
    /// The same run as bus voltage magnitudes, p.u. (operating point plus
    /// deviation), true and estimated.
    pub example_true_pu: Option<Vec<Vec<f64>>>,
    pub example_estimated_pu: Option<Vec<Vec<f64>>>,
    /// Over a day, what utilities count ([`crate::sim::day::UtilityCounts`],
    /// summed over the solved runs) on the linear truth and on the
    /// scenario's truth.
    pub linear_utility: Option<UtilityCounts>,
    pub truth_utility: Option<UtilityCounts>,
    /// A reference row (uncontrolled, all meters), which the ranking leaves
    /// out.
    pub reference: Option<Reference>,
    /// The share of the reachable gain on each truth ([`Share`]; the
    /// scenario's over the paired runs).
    pub linear_share: Share,
    pub truth_share: Share,
}

/// A comparison under a plant ([`compare_on`]).
#[derive(Clone, Debug)]
pub struct TruthCompare {
    /// The scenario's truth.
    pub kind: TruthKind,
    pub runs: usize,
    pub seed: u64,
    /// `K` and the number of DERs `m` (saturation fractions are of
    /// `runs·K·m` pairs).
    pub horizon: usize,
    pub ders: usize,
    /// DER buses (or, on a three-phase feeder, nodes) and limits `(q_min,
    /// q_max)` in MVAr.
    pub der_buses: Vec<usize>,
    pub der_nodes: Vec<String>,
    pub limits_mvar: Vec<(f64, f64)>,
    /// In the comparison's row order.
    pub rows: Vec<TruthRow>,
    /// Index of the baseline row.
    pub baseline: usize,
    /// Runs every schedule's power flow solved (the truth's paired sample).
    pub paired_runs: usize,
    /// Row indices of the schedules (reference rows left out) from cheapest
    /// to dearest: by the linear-truth mean and by the truth's mean over the
    /// paired runs (empty when fewer than [`MIN_PAIRED_RUNS`] runs are
    /// paired: there is nothing to rank).
    pub ranking_linear: Vec<usize>,
    pub ranking_truth: Vec<usize>,
    /// The two rankings are the same order; `None` (undefined) below
    /// [`MIN_PAIRED_RUNS`] paired runs.
    pub same_order: Option<bool>,
    /// Every pair of rows the two truths order differently: `(a, b, both)`
    /// where `a` is cheaper than `b` on the linear truth and dearer on the
    /// scenario's, and `both` says whether both paired differences are
    /// significant (95 % CIs excluding 0).
    pub reversals: Vec<(usize, usize, bool)>,
    /// No significant reversal: the ranking survives the truth (an order
    /// swapped within the noise does not break it); `None` (undefined) below
    /// [`MIN_PAIRED_RUNS`] paired runs.
    pub ranking_holds: Option<bool>,
    /// The plant follows a day's profile (the utility counts are over the
    /// day).
    pub day: bool,
}

/// Paired runs a verdict on the ranking needs: with none there are no
/// means to order, with one no interval to tell a reversal from noise.
pub const MIN_PAIRED_RUNS: usize = 2;

impl TruthCompare {
    /// Failed runs over all schedules.
    pub fn failure_count(&self) -> usize {
        self.rows.iter().map(|r| r.failed).sum()
    }
}

fn ranking(means: &[f64], ranked: &[bool]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..means.len()).filter(|&i| ranked[i]).collect();
    // Stable: ties keep the row order.
    idx.sort_by(|&a, &b| means[a].total_cmp(&means[b]));
    idx
}

/// The rows side by side on both truths ([`side_by_side`]'s fold): for a
/// linear plant the rows are the truth.
fn truth_compare(
    plant: &Plant,
    problem: &Problem,
    rows: &[CompareRow],
    truth_mc: Vec<McResult>,
    fold: &PairedFold,
    cfg: &SimConfig,
) -> TruthCompare {
    let n = rows.len();
    let runs = rows.first().map_or(0, |r| r.sim.mc.runs);
    let truth_mc: Vec<McResult> = if truth_mc.is_empty() {
        rows.iter().map(|r| r.sim.mc.clone()).collect()
    } else {
        truth_mc
    };
    let to_pu =
        |xs: &Vec<Vec<f64>>| -> Vec<Vec<f64>> { xs.iter().map(|x| plant.magnitudes(x)).collect() };
    let uncontrolled = uncontrolled_rows(rows.iter().map(|r| &r.sim.planned.schedule));
    let linear_shares = fold.shares(&fold.linear_gain, &fold.linear_share, &uncontrolled);
    let truth_shares = if fold.paired_runs == 0 {
        vec![Share::Undefined; n]
    } else {
        fold.shares(&fold.truth_gain, &fold.truth_share, &uncontrolled)
    };
    let mut out_rows = Vec::with_capacity(n);
    let mut truth_means = Vec::with_capacity(n);
    for (i, (row, mc)) in rows.iter().zip(truth_mc).enumerate() {
        truth_means.push(fold.truth_mean[i].estimate().mean);
        let example = mc.example.as_ref().filter(|_| !plant.v_zero.is_empty());
        out_rows.push(TruthRow {
            scheduler: row.sim.planned.schedule.scheduler.clone(),
            expected_cost: row.sim.expected_cost,
            linear: row.sim.mc.mean,
            truth: mc.mean,
            linear_gain_vs_baseline: row.gain_vs_baseline,
            truth_gain_vs_baseline: fold.truth_gain[i].gain_pct(),
            linear_saturated: row.sim.mc.saturated,
            truth_saturated: mc.saturated,
            example_true_pu: example.map(|e| to_pu(&e.state)),
            example_estimated_pu: example.map(|e| to_pu(&e.estimate)),
            failed: mc.failed,
            failures: mc.failures,
            runs,
            truth_seconds: if plant.ac.is_some() { mc.seconds } else { 0.0 },
            example: mc.example,
            linear_utility: row.sim.mc.utility,
            truth_utility: mc.utility,
            reference: row.sim.planned.schedule.reference,
            linear_share: linear_shares[i],
            truth_share: truth_shares[i],
        });
    }
    let linear_means: Vec<f64> = out_rows.iter().map(|r| r.linear.mean).collect();
    let ranked: Vec<bool> = out_rows.iter().map(|r| r.reference.is_none()).collect();
    let ranking_linear = ranking(&linear_means, &ranked);
    let defined = fold.paired_runs >= MIN_PAIRED_RUNS;
    let ranking_truth = if defined {
        ranking(&truth_means, &ranked)
    } else {
        Vec::new()
    };
    let pos = |order: &[usize], i: usize| order.iter().position(|&r| r == i).unwrap_or(i);
    let significant = |e: Estimate| e.lo > 0.0 || e.hi < 0.0;
    let mut reversals = Vec::new();
    for a in (0..n).filter(|&i| defined && ranked[i]) {
        for b in (0..n).filter(|&i| ranked[i]) {
            let cheaper_linear = pos(&ranking_linear, a) < pos(&ranking_linear, b);
            let dearer_truth = pos(&ranking_truth, a) > pos(&ranking_truth, b);
            if cheaper_linear && dearer_truth {
                let lin = PairedFold::diff(&fold.linear_diff, n, a, b);
                let tru = PairedFold::diff(&fold.truth_diff, n, a, b);
                reversals.push((a, b, significant(lin) && significant(tru)));
            }
        }
    }
    TruthCompare {
        kind: plant.kind,
        runs,
        seed: cfg.seed,
        horizon: problem.horizon(),
        ders: problem.model.m(),
        der_buses: plant.der_buses.clone(),
        der_nodes: plant.der_nodes.clone(),
        limits_mvar: plant.limits_mvar.clone(),
        rows: out_rows,
        baseline: fold.baseline,
        paired_runs: fold.paired_runs,
        same_order: defined.then(|| ranking_linear == ranking_truth),
        ranking_holds: defined.then(|| !reversals.iter().any(|r| r.2)),
        day: plant.day.as_ref().is_some_and(|d| d.profile),
        reversals,
        ranking_linear,
        ranking_truth,
    }
}
