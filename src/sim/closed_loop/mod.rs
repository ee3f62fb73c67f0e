//! Closed-loop Monte Carlo of the paper's loop (Eqs. sysDelta, measDelta,
//! processUpdate, measUpdate, ctrlInput, cost) with common random numbers.
//!
//! Run `r` of every scheduler draws from the same ChaCha8 stream
//! (`seed`, stream `r`) in the same order — per slot the process noise, then a
//! measurement noise for *every* sensor whether it reports or not — so two
//! schedules face identical disturbances and their difference is paired.
//! Runs are independent, spread over threads with rayon and reduced in run
//! order, so results are identical for any thread count.
//!
//! The schedule is fixed before the run, so the filter's covariances and gains
//! are precomputed once ([`FilterPlan`]); an episode only moves vectors.
//! [`ClosedLoop`] flattens everything an episode reads into contiguous slices
//! and runs it with a reusable [`EpisodeWorkspace`] (one per rayon job), so
//! the episode loop never allocates; small systems get a kernel with the
//! dimensions fixed at compile time. Both change speed only, never a number.
//!
//! Bands for a recording or the figures ([`SimConfig::keep_bands`]) are the
//! statistics of a bounded prefix of the runs, the first [`band_runs`] (at
//! most [`BAND_RUNS`]): those runs are simulated with their trajectories and
//! folded into a [`Bands`] accumulator in run order, the others only yield
//! their cost, so memory does not grow with the number of runs. Runs are
//! independent streams of one seed, so the prefix is a seeded random sample.
//!
//! Nothing else is kept per run either: a result folds each chunk of runs
//! into merged moments ([`crate::sim::stats::Moments`]) and keeps the costs
//! of the first [`KEPT_COSTS`] runs only (the sample of its quantiles), so
//! `10^8` runs take the memory of `10^6`. Paired statistics across
//! schedules come from [`side_by_side`], which simulates every schedule's
//! chunk before the next chunk and hands the caller each chunk's costs.
//!
//! Scripted events ([`crate::model::events`]): noise changes and load steps enter
//! the same kernel (per-slot `Q^{1/2}`, whitened rows and a jump of the true
//! state). Under packet loss the gains depend on which reports arrived, so
//! each run propagates its own covariance ([`monte_carlo`] switches to a
//! per-run filter); arrivals come from a second ChaCha8 stream per run, so
//! the noise of a run is the same whatever the loss probabilities.
//!
//! One concern a file: this one holds the entry points and the Monte Carlo
//! loop shared by both channels; [`kernel`] the flattened loop of a planned
//! schedule (and its fixed-size variants), [`lossy`] the per-run filter of
//! packet loss, [`bands`] the band accumulator. They share one stream layout
//! (the noise draws of a run, in one order), which [`kernel`]'s episode loop
//! and [`lossy`]'s must keep in step.

mod bands;
mod kernel;
mod lossy;

pub use bands::{band_runs, Bands, BAND_RUNS};
pub use kernel::{ClosedLoop, EpisodeWorkspace, FilterPlan, RunOutcome};

use crate::model::lqr::FiniteLqr;
use crate::model::problem::{Problem, Selection};
use crate::schedule::{Online, ScheduleError, Scheduler};
use crate::sim::day::UtilityCounts;
use crate::sim::stats;
use crate::sim::truth::{AcModel, DerLimits, PfFailure, Plant, Truth};
use bands::{BandAccumulator, BAND_BYTES};
use rayon::prelude::*;

/// What to simulate.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Monte Carlo runs `M`.
    pub runs: usize,
    /// Seed of the common random numbers.
    pub seed: u64,
    /// Keep the first run's full trajectory.
    pub keep_example: bool,
    /// Compute per-slot bands (mean, 5 %, 95 %, RMS error) over the first
    /// [`band_runs`] runs: `8·K·(n + 1)` bytes for each of those runs, and
    /// nothing that grows with `M` (a result keeps at most [`KEPT_COSTS`]
    /// costs).
    pub keep_bands: bool,
}

/// One closed-loop episode.
#[derive(Clone, Debug, Default)]
pub struct Episode {
    /// `Δx_k`, `k = 0..K`.
    pub state: Vec<Vec<f64>>,
    /// `Δx̂_k`, `k = 0..K`.
    pub estimate: Vec<Vec<f64>>,
    /// `u_k`, `k = 0..K−1`.
    pub control: Vec<Vec<f64>>,
    /// The DER set-points `c_k` after slot `k`, `k = 1..K`, in DER steps
    /// (all zero on a run without DER limits, which has no set-points).
    pub setpoint: Vec<Vec<f64>>,
    /// Running cost after slot `k`, `k = 1..K`.
    pub cumulative_cost: Vec<f64>,
}

/// Runs whose cost a Monte Carlo result keeps one by one
/// ([`McResult::costs`]): the sample its quantiles are read from. Means, CIs
/// and paired gains cover every run through merged moments, so a result
/// holds at most this many costs (8 MiB) whatever the number of runs.
pub const KEPT_COSTS: usize = 1 << 20;

/// Failed runs a result lists one by one ([`McResult::failures`]); all of
/// them are counted ([`McResult::failed`]).
pub const LISTED_FAILURES: usize = 1000;

/// The Monte Carlo result of one schedule.
#[derive(Clone, Debug)]
pub struct McResult {
    /// Cost `J` of the first `min(runs, KEPT_COSTS)` runs, in run order (NaN
    /// for a run whose plant failed): the sample of the quantiles.
    pub costs: Vec<f64>,
    /// Runs simulated: all that were asked for, fewer after Ctrl-C.
    pub runs: usize,
    /// Moments of `J` over every run whose plant was solved.
    pub moments: stats::Moments,
    /// Mean cost with its 95 % CI (of [`McResult::moments`]).
    pub mean: stats::Estimate,
    /// The first run, when asked for.
    pub example: Option<Episode>,
    /// Bands across the first [`band_runs`] runs, when asked for.
    pub bands: Option<Bands>,
    /// Ctrl-C stopped the runs: `runs` counts the first runs only (a whole
    /// number of chunks), exactly those an uninterrupted Monte Carlo with
    /// that many runs would give.
    pub interrupted: bool,
    /// (slot, DER) pairs whose command the DER limits clipped, over all runs
    /// (0 without limits, [`monte_carlo_on`]).
    pub saturated: u64,
    /// Runs whose plant could not be solved (never with the linear truth);
    /// `mean` leaves them out.
    pub failed: usize,
    /// The first [`LISTED_FAILURES`] of them, in run order.
    pub failures: Vec<PfFailure>,
    /// What utilities count, summed over the solved runs (a day only).
    pub utility: Option<UtilityCounts>,
    /// Wall time spent simulating this schedule's runs.
    pub seconds: f64,
}

/// Runs per chunk between two looks at Ctrl-C ([`crate::util::interrupt`]): large
/// enough that the check costs nothing, small enough to stop within a moment.
const CHUNK: usize = 4096;

/// How one schedule of a [`side_by_side`] Monte Carlo is simulated: as
/// [`monte_carlo`], [`monte_carlo_replanned`] or [`monte_carlo_on`] would
/// simulate it alone.
#[derive(Clone, Copy)]
pub enum Channel<'a> {
    /// The model as its own plant ([`monte_carlo`]).
    Model,
    /// The model, re-planned by this strategy from the realised covariance
    /// under packet loss ([`monte_carlo_replanned`]).
    Replanned(&'a dyn Scheduler),
    /// A plant's truth and DER limits ([`monte_carlo_on`]).
    Plant(&'a Plant),
}

/// One schedule of a [`side_by_side`] Monte Carlo.
#[derive(Clone, Copy)]
pub struct Job<'a> {
    /// The planned schedule.
    pub slots: &'a [Selection],
    /// What it runs on.
    pub channel: Channel<'a>,
    /// Gains instead of the shared ones (the uncontrolled reference's zero
    /// gains); `None`: the shared LQR's.
    pub lqr: Option<&'a FiniteLqr>,
    /// Keep the first run's trajectory ([`SimConfig::keep_example`]).
    pub keep_example: bool,
    /// Bands over the first runs ([`SimConfig::keep_bands`]).
    pub keep_bands: bool,
}

/// Simulates `cfg.runs` closed-loop episodes of one schedule.
pub fn monte_carlo(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    cfg: &SimConfig,
) -> McResult {
    alone(problem, lqr, slots, Channel::Model, cfg).expect("the model's own plant always runs")
}

/// Like [`monte_carlo`], but when reports can be lost the strategy re-plans
/// at every slot from the realised covariance (`loss_planning =
/// "realised"`): `planner` must be a receding-horizon strategy
/// ([`Online::LookAhead`]); a state-free one uses `slots` unchanged.
pub fn monte_carlo_replanned(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    cfg: &SimConfig,
    planner: &dyn Scheduler,
) -> Result<McResult, ScheduleError> {
    alone(problem, lqr, slots, Channel::Replanned(planner), cfg)
}

/// Simulates `cfg.runs` closed-loop episodes of one schedule on `plant`
/// (its truth and DER limits; [`Plant::model`] gives [`monte_carlo`]'s
/// numbers). Runs whose power flow fails are counted in
/// [`McResult::failed`] and left out of [`McResult::mean`]; with the AC
/// truth bands are not computed (`keep_bands` is ignored there: a failed run
/// has no full trajectory), with the linear truth they are as usual. Under
/// packet loss the limits apply on the linear truth with the planned schedule
/// (no re-planning); the AC truth is refused there.
pub fn monte_carlo_on(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    cfg: &SimConfig,
    plant: &Plant,
) -> Result<McResult, ScheduleError> {
    alone(problem, lqr, slots, Channel::Plant(plant), cfg)
}

/// One schedule's Monte Carlo on `channel`: [`side_by_side`] with one job,
/// which keeps the example and the bands `cfg` asks for.
pub fn monte_carlo_via(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    channel: Channel<'_>,
    cfg: &SimConfig,
) -> Result<McResult, ScheduleError> {
    alone(problem, lqr, slots, channel, cfg)
}

/// Whether [`side_by_side`] would accept a job of `slots` on `channel` (what
/// it checks before any run), without running it.
pub fn check(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    channel: Channel<'_>,
) -> Result<(), ScheduleError> {
    let job = Job {
        slots,
        channel,
        lqr: None,
        keep_example: false,
        keep_bands: false,
    };
    Runner::new(problem, lqr, &job).map(|_| ())
}

fn alone(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    channel: Channel<'_>,
    cfg: &SimConfig,
) -> Result<McResult, ScheduleError> {
    let job = Job {
        slots,
        channel,
        lqr: None,
        keep_example: cfg.keep_example,
        keep_bands: cfg.keep_bands,
    };
    Ok(side_by_side(problem, lqr, &[job], cfg, |_, _| {})?.remove(0))
}

/// Simulates several schedules of one problem on the same runs `0..cfg.runs`
/// (common random numbers), chunk by chunk in run order, every schedule's
/// chunk before the next chunk: `fold(first, costs)` sees the chunk's costs
/// of every job (`costs[j][i]` is job `j`'s run `first + i`, NaN if its
/// plant failed), so paired statistics across the schedules need no cost
/// per run. Ctrl-C stops all of them after the same chunk. Each job is
/// checked before any run (what [`monte_carlo_replanned`] and
/// [`monte_carlo_on`] refuse). `cfg` gives the runs and the seed; each job
/// its own example and bands.
pub fn side_by_side(
    problem: &Problem,
    lqr: &FiniteLqr,
    jobs: &[Job<'_>],
    cfg: &SimConfig,
    mut fold: impl FnMut(usize, &[&[f64]]),
) -> Result<Vec<McResult>, ScheduleError> {
    let runners = jobs
        .iter()
        .map(|j| Runner::new(problem, j.lqr.unwrap_or(lqr), j))
        .collect::<Result<Vec<_>, _>>()?;
    let mut tallies: Vec<Tally> = jobs
        .iter()
        .zip(&runners)
        .map(|(j, r)| Tally::new(problem, cfg.runs, j, r))
        .collect();
    let mut start = 0;
    let mut interrupted = false;
    while start < cfg.runs {
        let end = (start + CHUNK).min(cfg.runs);
        let costs: Vec<Vec<f64>> = runners
            .iter()
            .zip(&mut tallies)
            .map(|(r, t)| {
                let clock = std::time::Instant::now();
                let outcomes = r.chunk(problem, cfg.seed, start..end, t);
                let costs = t.add(start, outcomes);
                t.seconds += clock.elapsed().as_secs_f64();
                costs
            })
            .collect();
        let views: Vec<&[f64]> = costs.iter().map(Vec::as_slice).collect();
        fold(start, &views);
        start = end;
        if start < cfg.runs && crate::util::interrupt::interrupted() {
            interrupted = true;
            break;
        }
    }
    Ok(tallies.into_iter().map(|t| t.finish(interrupted)).collect())
}

/// One job set up once for all its chunks: the flattened loop and what it
/// runs on.
enum Runner<'a> {
    /// Every report arrives, on the model's own plant.
    Planned(ClosedLoop),
    /// Every report arrives, on a plant: its linear truth (`ac` `None`) or
    /// the AC power flow, with DER limits.
    OnPlant {
        cl: ClosedLoop,
        ac: Option<&'a AcModel>,
        limits: std::borrow::Cow<'a, DerLimits>,
    },
    /// Reports may be lost: a per-run filter.
    Lossy(lossy::LossyRuns<'a>),
}

impl<'a> Runner<'a> {
    fn new(
        problem: &'a Problem,
        lqr: &FiniteLqr,
        job: &Job<'a>,
    ) -> Result<Runner<'a>, ScheduleError> {
        let slots = job.slots;
        let planned = || {
            let plan = FilterPlan::new(problem, slots);
            Runner::Planned(ClosedLoop::new(problem, lqr, &plan))
        };
        match job.channel {
            // Without loss the realised covariance is the planned one, so a
            // re-planner would only repeat its own plan.
            Channel::Model if !problem.has_loss() => Ok(planned()),
            Channel::Model => Ok(Runner::Lossy(lossy::LossyRuns::new(
                problem, lqr, slots, None, None,
            ))),
            Channel::Replanned(planner) => match planner.online() {
                Online::StateFree | Online::LookAhead(_) if !problem.has_loss() => Ok(planned()),
                Online::StateFree => Ok(Runner::Lossy(lossy::LossyRuns::new(
                    problem, lqr, slots, None, None,
                ))),
                Online::LookAhead(d) => {
                    // Every later tail is this one's size or shorter with the
                    // same choices, so if the first re-plan is within the
                    // strategy's limits, all are.
                    let first = problem.tail(0, problem.p0().as_slice(), d);
                    planner.schedule(&first)?;
                    Ok(Runner::Lossy(lossy::LossyRuns::new(
                        problem,
                        lqr,
                        slots,
                        Some((planner, d)),
                        None,
                    )))
                }
                Online::Unsupported => Err(ScheduleError::Unsupported(format!(
                    "{} cannot plan on the realised covariance (it would re-solve the whole tail \
                     at every slot of every run); use loss_planning = \"expected\" or a \
                     receding-horizon strategy (greedy, sliding-dN)",
                    planner.label()
                ))),
            },
            Channel::Plant(plant) => Runner::on_plant(problem, lqr, slots, plant),
        }
    }

    fn on_plant(
        problem: &'a Problem,
        lqr: &FiniteLqr,
        slots: &'a [Selection],
        plant: &'a Plant,
    ) -> Result<Runner<'a>, ScheduleError> {
        if plant.limits.is_none() && plant.ac.is_none() {
            return Runner::new(
                problem,
                lqr,
                &Job {
                    slots,
                    channel: Channel::Model,
                    lqr: None,
                    keep_example: false,
                    keep_bands: false,
                },
            );
        }
        if problem.has_loss() {
            if plant.day.is_some() {
                return Err(ScheduleError::Unsupported(
                    "a day ([feeder] profile) is simulated with every report arriving only; this \
                     scenario has packet_loss events"
                        .into(),
                ));
            }
            if plant.ac.is_some() {
                return Err(ScheduleError::Unsupported(
                    "the AC truth is simulated with every report arriving only; this scenario has \
                     packet_loss events"
                        .into(),
                ));
            }
            // The lossy filter on the linear truth, with the DER limits (the
            // expected-loss plan; `loss_planning = "realised"` re-plans on the
            // model's own plant only).
            return Ok(Runner::Lossy(lossy::LossyRuns::new(
                problem,
                lqr,
                slots,
                None,
                plant.limits.as_ref(),
            )));
        }
        let plan = FilterPlan::new(problem, slots);
        let mut cl = ClosedLoop::new(problem, lqr, &plan);
        if let Some(day) = &plant.day {
            let utility = plant
                .utility()
                .expect("a plant with a day reads its states");
            cl = cl.with_day(&day.terms(&problem.model, lqr), utility);
        }
        let limits = match &plant.limits {
            Some(l) => std::borrow::Cow::Borrowed(l),
            // An AC truth without limits still needs the set-points.
            None => std::borrow::Cow::Owned(DerLimits::unlimited(problem.model.m(), 1.0)),
        };
        Ok(Runner::OnPlant {
            cl,
            ac: plant.ac.as_ref(),
            limits,
        })
    }

    /// Whether a run can give a full trajectory for the bands (a failed run
    /// of the AC truth stops early).
    fn bands_possible(&self) -> bool {
        !matches!(self, Runner::OnPlant { ac: Some(_), .. })
    }

    /// The outcomes of `runs`, in run order; the runs the tally traces pass
    /// their trajectories to it as they come.
    fn chunk(
        &self,
        problem: &Problem,
        seed: u64,
        runs: std::ops::Range<usize>,
        tally: &mut Tally,
    ) -> Vec<RunOutcome> {
        match self {
            Runner::Planned(cl) => chunk_with(
                problem,
                runs,
                tally,
                || cl.workspace(),
                |ws, r| RunOutcome::of_cost(cl.cost(ws, seed, r as u64)),
                |ws, r| {
                    // The trajectory kernel gives the same cost as the
                    // cost-only one.
                    let e = cl.episode(ws, seed, r as u64);
                    let cost = e.cumulative_cost.last().copied().unwrap_or(0.0);
                    (e, RunOutcome::of_cost(cost))
                },
            ),
            Runner::OnPlant { cl, ac, limits } => match ac {
                Some(ac) => chunk_on(problem, runs, tally, cl, *ac, limits, seed),
                None => chunk_on(problem, runs, tally, cl, &cl.linear, limits, seed),
            },
            Runner::Lossy(l) => chunk_with(
                problem,
                runs,
                tally,
                || (),
                |_, r| l.run(problem, seed, r, false).0,
                |_, r| {
                    let (out, e) = l.run(problem, seed, r, true);
                    (e.expect("kept when asked"), out)
                },
            ),
        }
    }
}

fn chunk_on<T: Truth>(
    problem: &Problem,
    runs: std::ops::Range<usize>,
    tally: &mut Tally,
    cl: &ClosedLoop,
    truth: &T,
    limits: &DerLimits,
    seed: u64,
) -> Vec<RunOutcome> {
    chunk_with(
        problem,
        runs,
        tally,
        || (cl.workspace(), truth.plant()),
        |(ws, plant), r| cl.outcome(truth, limits, plant, ws, seed, r as u64),
        |(ws, plant), r| cl.episode_on(truth, limits, plant, ws, seed, r as u64),
    )
}

/// One chunk of the Monte Carlo loop shared by every channel: its runs in
/// parallel, outcomes in run order. The runs the tally traces (the example
/// and the bands need the first ones) are simulated with their
/// trajectories, in blocks small enough for [`BAND_BYTES`], and handed to
/// the tally in run order; the rest only through `cost`. Every run depends
/// only on (seed, run) and collect keeps run order, so any thread count
/// gives the same numbers.
fn chunk_with<W>(
    problem: &Problem,
    runs: std::ops::Range<usize>,
    tally: &mut Tally,
    init: impl Fn() -> W + Sync + Send,
    cost: impl Fn(&mut W, usize) -> RunOutcome + Sync + Send,
    episode: impl Fn(&mut W, usize) -> (Episode, RunOutcome) + Sync + Send,
) -> Vec<RunOutcome> {
    let (horizon, n) = (problem.horizon(), problem.n());
    let episode_bytes = 8 * ((horizon + 1) * 2 * n + horizon * (problem.model.m() + 1)) + 64;
    let block = (BAND_BYTES / episode_bytes).clamp(1, CHUNK);
    let mut out = Vec::with_capacity(runs.len());
    let mut start = runs.start;
    while start < tally.traced.min(runs.end) {
        let end = (start + block).min(tally.traced).min(runs.end);
        // One workspace per rayon job (map_init), so the episode loop
        // never allocates.
        let eps: Vec<(Episode, RunOutcome)> = (start..end)
            .into_par_iter()
            .map_init(&init, |ws, r| episode(ws, r))
            .collect();
        for (r, (e, o)) in (start..end).zip(eps) {
            out.push(o);
            if o.failure.is_none() {
                tally.trace(r, e);
            }
        }
        start = end;
    }
    out.par_extend(
        (start..runs.end)
            .into_par_iter()
            .map_init(&init, |ws, r| cost(ws, r)),
    );
    out
}

/// What a result gathers from its chunks, in run order: the kept costs,
/// the moments, the counts, and from the first runs the example and the
/// bands.
struct Tally {
    /// Runs below this are simulated with their trajectories.
    traced: usize,
    band_runs: usize,
    keep_example: bool,
    keep_bands: bool,
    bands: BandAccumulator,
    example: Option<Episode>,
    costs: Vec<f64>,
    runs: usize,
    moments: stats::Moments,
    saturated: u64,
    failed: usize,
    failures: Vec<PfFailure>,
    utility: Option<UtilityCounts>,
    seconds: f64,
}

impl Tally {
    fn new(problem: &Problem, runs: usize, job: &Job<'_>, runner: &Runner<'_>) -> Tally {
        let (horizon, n) = (problem.horizon(), problem.n());
        let keep_bands = job.keep_bands && runner.bands_possible();
        let band_runs = if keep_bands {
            band_runs(runs, horizon, n)
        } else {
            0
        };
        Tally {
            traced: band_runs.max(usize::from(job.keep_example)).min(runs),
            band_runs,
            keep_example: job.keep_example,
            keep_bands,
            bands: BandAccumulator::new(horizon, n, band_runs),
            example: None,
            costs: Vec::with_capacity(runs.min(KEPT_COSTS)),
            runs: 0,
            moments: stats::Moments::default(),
            saturated: 0,
            failed: 0,
            failures: Vec::new(),
            utility: None,
            seconds: 0.0,
        }
    }

    /// Run `r`'s trajectory (a solved run below `traced`, in run order).
    fn trace(&mut self, r: usize, e: Episode) {
        if r < self.band_runs {
            self.bands.push(&e);
        }
        if r == 0 && self.keep_example {
            self.example = Some(e);
        }
    }

    /// Folds in the outcomes of the runs from `first` on; returns their costs.
    fn add(&mut self, first: usize, outcomes: Vec<RunOutcome>) -> Vec<f64> {
        let mut costs = Vec::with_capacity(outcomes.len());
        let mut solved = Vec::with_capacity(outcomes.len());
        for (i, o) in outcomes.iter().enumerate() {
            self.saturated += u64::from(o.saturated);
            if let Some((slot, report)) = o.failure {
                self.failed += 1;
                if self.failures.len() < LISTED_FAILURES {
                    self.failures.push(PfFailure {
                        run: first + i,
                        slot,
                        report,
                    });
                }
            } else {
                if let Some(u) = &o.utility {
                    self.utility
                        .get_or_insert_with(UtilityCounts::default)
                        .add(u);
                }
                solved.push(o.cost);
            }
            costs.push(o.cost);
        }
        self.moments.merge(&stats::Moments::of(&solved));
        let room = KEPT_COSTS.saturating_sub(self.costs.len());
        self.costs
            .extend_from_slice(&costs[..costs.len().min(room)]);
        self.runs += outcomes.len();
        costs
    }

    fn finish(self, interrupted: bool) -> McResult {
        McResult {
            mean: self.moments.estimate(),
            moments: self.moments,
            runs: self.runs,
            saturated: self.saturated,
            failed: self.failed,
            failures: self.failures,
            utility: self.utility,
            costs: self.costs,
            example: self.example,
            bands: self.keep_bands.then(|| self.bands.finish()),
            interrupted,
            seconds: self.seconds,
        }
    }
}
