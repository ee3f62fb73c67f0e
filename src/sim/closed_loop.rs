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
//! Scripted events ([`crate::model::events`]): noise changes and load steps enter
//! the same kernel (per-slot `Q^{1/2}`, whitened rows and a jump of the true
//! state). Under packet loss the gains depend on which reports arrived, so
//! each run propagates its own covariance ([`monte_carlo`] switches to a
//! per-run filter); arrivals come from a second ChaCha8 stream per run, so
//! the noise of a run is the same whatever the loss probabilities.
//!
//! One file of about a thousand lines, on purpose: the planned-filter kernel,
//! its fixed-size variants, the per-run filter of packet loss and the band
//! accumulator share one stream layout and one flattened model, and the
//! common-random-numbers guarantee is only auditable with all of them in view.

use crate::feeder::PfReport;
use crate::model::kalman::CovWorkspace;
use crate::model::lqr::FiniteLqr;
use crate::model::problem::{Problem, Selection};
use crate::schedule::{Online, ScheduleError, Scheduler};
use crate::sim::day::{DayTerms, Utility, UtilityCounts};
use crate::sim::stats;
use crate::sim::truth::linear::{affine, diagonal_of, LinearPlant};
use crate::sim::truth::{DerLimits, LinearTruth, PfFailure, Plant, Truth};
use crate::util::linalg::{dot, row_major};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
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
    /// nothing that grows with `M` beyond the 8 bytes of each run's cost.
    pub keep_bands: bool,
}

/// Most runs the bands summarise (the 5 % and 95 % quantiles need every
/// value of the runs they cover, so those runs' trajectories are kept).
pub const BAND_RUNS: usize = 10_000;

/// Memory the bands may hold (the kept trajectories, and a block of whole
/// episodes in flight): caps the runs behind the bands of very large models.
const BAND_BYTES: usize = 256 << 20;

/// The runs the bands of an `M = runs` Monte Carlo summarise: the first
/// `min(M, BAND_RUNS)`, fewer only if `K·(n + 1)` values per run would need
/// more than 256 MiB (never below one run). Depends on the sizes alone, so
/// the same scenario always gets the same bands.
pub fn band_runs(runs: usize, horizon: usize, n: usize) -> usize {
    let per_run = 8 * (horizon + (horizon + 1) * n).max(1);
    runs.min(BAND_RUNS).min((BAND_BYTES / per_run).max(1))
}

/// The precomputed filter of one schedule: for each slot, the whitened rows
/// of the reporting sensors with their Kalman gains, in processing order.
#[derive(Clone, Debug)]
pub struct FilterPlan {
    /// Per slot: `(sensor, row within sensor, gain k)`. The covariances
    /// themselves are not kept: the episodes need only the gains, and at
    /// n = 532 the `K` matrices are 217 MB a schedule (the recording's views
    /// read the planner's own, `Planned::covariances`).
    pub updates: Vec<Vec<(usize, usize, Vec<f64>)>>,
}

impl FilterPlan {
    /// Runs the covariance recursion of `slots` and records every gain.
    pub fn new(problem: &Problem, slots: &[Selection]) -> FilterPlan {
        let n = problem.n();
        let mut ws = CovWorkspace::new(n);
        let mut p = problem.p0().as_slice().to_vec();
        let mut next = vec![0.0; n * n];
        let mut updates = Vec::with_capacity(slots.len());
        for (k, sel) in slots.iter().enumerate() {
            ws.predict(&problem.model.a, problem.q_at(k), &p, &mut next);
            let mut slot = Vec::new();
            for &i in sel {
                for (r, row) in problem.rows_at(k).of(i).enumerate() {
                    let mut k = vec![0.0; n];
                    ws.update_row(row, &mut next, Some(&mut k));
                    slot.push((i, r, k));
                }
            }
            std::mem::swap(&mut p, &mut next);
            updates.push(slot);
        }
        FilterPlan { updates }
    }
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

/// Bands across the first [`Bands::runs`] runs, per slot.
#[derive(Clone, Debug, Default)]
pub struct Bands {
    /// Runs summarised: the first `runs` of the Monte Carlo ([`band_runs`]).
    pub runs: usize,
    /// Cumulative cost `k = 1..K`: (mean, 5 %, 95 %).
    pub cost: Vec<(f64, f64, f64)>,
    /// State `k = 0..K`, per component: (mean, 5 %, 95 %).
    pub state: Vec<Vec<(f64, f64, f64)>>,
    /// Root-mean-square estimation error `Δx − Δx̂` per component, `k = 0..K`.
    pub error_rms: Vec<Vec<f64>>,
}

/// The Monte Carlo result of one schedule.
#[derive(Clone, Debug)]
pub struct McResult {
    /// Cost `J` of each run, in run order.
    pub costs: Vec<f64>,
    /// Mean cost with its 95 % CI.
    pub mean: stats::Estimate,
    /// The first run, when asked for.
    pub example: Option<Episode>,
    /// Bands across the first [`band_runs`] runs, when asked for.
    pub bands: Option<Bands>,
    /// Ctrl-C stopped the runs: `costs` holds the first runs only (a whole
    /// number of chunks), exactly those an uninterrupted Monte Carlo with
    /// that many runs would give.
    pub interrupted: bool,
    /// (slot, DER) pairs whose command the DER limits clipped, over all runs
    /// (0 without limits, [`monte_carlo_on`]).
    pub saturated: u64,
    /// Runs whose plant could not be solved, in run order (never with the
    /// linear truth); their `costs` entry is NaN and `mean` leaves them out.
    pub failures: Vec<PfFailure>,
    /// What utilities count, summed over the solved runs (a day only).
    pub utility: Option<UtilityCounts>,
}

/// Runs per chunk between two looks at Ctrl-C ([`crate::util::interrupt`]): large
/// enough that the check costs nothing, small enough to stop within a moment.
const CHUNK: usize = 4096;

/// Runs `0..runs` through `f` in parallel, chunk by chunk in run order, and
/// stops after the chunk during which Ctrl-C was pressed.
fn chunked<T: Send>(
    runs: usize,
    mut f: impl FnMut(std::ops::Range<usize>) -> Vec<T>,
) -> (Vec<T>, bool) {
    let mut out = Vec::with_capacity(runs);
    let mut start = 0;
    while start < runs {
        let end = (start + CHUNK).min(runs);
        out.extend(f(start..end));
        start = end;
        if start < runs && crate::util::interrupt::interrupted() {
            return (out, true);
        }
    }
    (out, false)
}

/// Noise shaping shared by all runs: `Q^{1/2}` per noise regime (eigen
/// square root, so a singular `Q` is fine) and the sensors' row counts.
struct Noise {
    q_half: Vec<DMatrix<f64>>,
    total_rows: usize,
    row_offset: Vec<usize>,
}

impl Noise {
    fn new(problem: &Problem) -> Noise {
        let q_half = (0..problem.regime_count())
            .map(|r| {
                let eig = problem.regime_q(r).clone().symmetric_eigen();
                let sqrt_vals = eig.eigenvalues.map(|v| v.max(0.0).sqrt());
                &eig.eigenvectors * DMatrix::from_diagonal(&sqrt_vals)
            })
            .collect();
        let mut row_offset = Vec::with_capacity(problem.n_sensors());
        let mut total_rows = 0;
        for i in 0..problem.n_sensors() {
            row_offset.push(total_rows);
            total_rows += problem.rows.dim(i);
        }
        Noise {
            q_half,
            total_rows,
            row_offset,
        }
    }
}

/// Salt of the packet-loss stream: arrivals are drawn from their own ChaCha8
/// stream per run, so the process and measurement noise of a run are the
/// same whatever the loss probabilities (and `p = 0` changes nothing).
const LOSS_SALT: u64 = 0x6c6f_7373_2d73_616c;

/// Simulates `cfg.runs` closed-loop episodes of one schedule.
pub fn monte_carlo(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    cfg: &SimConfig,
) -> McResult {
    run_all(problem, lqr, slots, cfg, None)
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
    match planner.online() {
        Online::StateFree => Ok(run_all(problem, lqr, slots, cfg, None)),
        Online::LookAhead(d) => {
            // Every later tail is this one's size or shorter with the same
            // choices, so if the first re-plan is within the strategy's
            // limits, all are.
            let first = problem.tail(0, problem.p0().as_slice(), d);
            planner.schedule(&first)?;
            Ok(run_all(problem, lqr, slots, cfg, Some((planner, d))))
        }
        Online::Unsupported => Err(ScheduleError::Failed(format!(
            "{} cannot plan on the realised covariance (it would re-solve the whole tail at \
             every slot of every run); use loss_planning = \"expected\" or a receding-horizon \
             strategy (greedy, sliding-dN)",
            planner.label()
        ))),
    }
}

/// Every report arrives: the schedule's gains are precomputed once.
fn planned_runs(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    cfg: &SimConfig,
) -> McResult {
    let plan = FilterPlan::new(problem, slots);
    let cl = ClosedLoop::new(problem, lqr, &plan);
    // One workspace per rayon job (map_init), so the episode loop never
    // allocates; every run depends only on (seed, run), and collect keeps
    // run order, so any thread count gives the same numbers. The trajectory
    // kernel gives the same cost as the cost-only one.
    traced_runs(
        problem,
        cfg,
        || cl.workspace(),
        |ws, r| RunOutcome::of_cost(cl.cost(ws, cfg.seed, r as u64)),
        |ws, r| {
            let e = cl.episode(ws, cfg.seed, r as u64);
            let cost = e.cumulative_cost.last().copied().unwrap_or(0.0);
            (e, RunOutcome::of_cost(cost))
        },
    )
}

/// Simulates `cfg.runs` closed-loop episodes of one schedule on `plant`
/// (its truth and DER limits; [`Plant::model`] gives [`monte_carlo`]'s
/// numbers). Runs whose power flow fails are listed in
/// [`McResult::failures`], their cost NaN, and left out of
/// [`McResult::mean`]; with the AC truth bands are not computed
/// (`keep_bands` is ignored there: a failed run has no full trajectory),
/// with the linear truth they are as usual. Under packet loss the limits apply
/// on the linear truth with the planned schedule (no re-planning); the AC
/// truth is refused there.
pub fn monte_carlo_on(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    cfg: &SimConfig,
    plant: &Plant,
) -> Result<McResult, ScheduleError> {
    if plant.limits.is_none() && plant.ac.is_none() {
        return Ok(monte_carlo(problem, lqr, slots, cfg));
    }
    if problem.has_loss() {
        if plant.day.is_some() {
            return Err(ScheduleError::Failed(
                "a day ([feeder] profile) is simulated with every report arriving only; this \
                 scenario has packet_loss events"
                    .into(),
            ));
        }
        if plant.ac.is_some() {
            return Err(ScheduleError::Failed(
                "the AC truth is simulated with every report arriving only; this scenario has \
                 packet_loss events"
                    .into(),
            ));
        }
        // The lossy filter on the linear truth, with the DER limits (the
        // expected-loss plan; `loss_planning = "realised"` re-plans on the
        // model's own plant only).
        return Ok(lossy_runs(
            problem,
            lqr,
            slots,
            cfg,
            None,
            plant.limits.as_ref(),
        ));
    }
    let cfg = SimConfig {
        keep_bands: cfg.keep_bands && plant.ac.is_none(),
        ..cfg.clone()
    };
    let plan = FilterPlan::new(problem, slots);
    let mut cl = ClosedLoop::new(problem, lqr, &plan);
    if let Some(day) = &plant.day {
        let utility = plant
            .utility()
            .expect("a plant with a day reads its states");
        cl = cl.with_day(&day.terms(&problem.model, lqr), utility);
    }
    let unlimited;
    let limits = match &plant.limits {
        Some(l) => l,
        None => {
            // An AC truth without limits still needs the set-points.
            unlimited = DerLimits::unlimited(problem.model.m(), 1.0);
            &unlimited
        }
    };
    Ok(match &plant.ac {
        Some(ac) => runs_on(problem, &cfg, &cl, ac, limits),
        None => runs_on(problem, &cfg, &cl, &cl.linear, limits),
    })
}

fn runs_on<T: Truth>(
    problem: &Problem,
    cfg: &SimConfig,
    cl: &ClosedLoop,
    truth: &T,
    limits: &DerLimits,
) -> McResult {
    traced_runs(
        problem,
        cfg,
        || (cl.workspace(), truth.plant()),
        |(ws, plant), r| cl.outcome(truth, limits, plant, ws, cfg.seed, r as u64),
        |(ws, plant), r| cl.episode_on(truth, limits, plant, ws, cfg.seed, r as u64),
    )
}

/// Reports may be lost: every run propagates its own covariance, and with a
/// re-planner the selection is re-planned from it at every slot.
fn lossy_runs(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    cfg: &SimConfig,
    replan: Option<(&dyn Scheduler, usize)>,
    limits: Option<&DerLimits>,
) -> McResult {
    let noise = Noise::new(problem);
    let flat = LossyFlat::new(problem, lqr, &noise);
    let run = |r: usize, keep: bool| {
        lossy_episode(
            problem, slots, replan, limits, &noise, &flat, cfg.seed, r as u64, keep,
        )
    };
    traced_runs(
        problem,
        cfg,
        || (),
        |_, r| run(r, false).0,
        |_, r| {
            let (out, e) = run(r, true);
            (e.expect("kept when asked"), out)
        },
    )
}

/// The Monte Carlo loop shared by both channels: runs `0..cfg.runs` in
/// parallel, chunk by chunk (Ctrl-C), costs in run order. The first runs that
/// the example and the bands need are simulated with their trajectories, in
/// blocks small enough for [`BAND_BYTES`], and folded into the bands in run
/// order; the rest only through `cost`. A failed run (only a plant's) keeps
/// no example and enters no band.
fn traced_runs<W>(
    problem: &Problem,
    cfg: &SimConfig,
    init: impl Fn() -> W + Sync + Send,
    cost: impl Fn(&mut W, usize) -> RunOutcome + Sync + Send,
    episode: impl Fn(&mut W, usize) -> (Episode, RunOutcome) + Sync + Send,
) -> McResult {
    let (horizon, n) = (problem.horizon(), problem.n());
    let band_runs = if cfg.keep_bands {
        band_runs(cfg.runs, horizon, n)
    } else {
        0
    };
    let traced = band_runs.max(usize::from(cfg.keep_example)).min(cfg.runs);
    let episode_bytes = 8 * ((horizon + 1) * 2 * n + horizon * (problem.model.m() + 1)) + 64;
    let block = (BAND_BYTES / episode_bytes).clamp(1, CHUNK);
    let mut bands = BandAccumulator::new(horizon, n, band_runs);
    let mut example = None;
    // Only the costs are kept per run (8 bytes); a chunk's outcomes are
    // folded into the saturation count and the (rare) failures.
    let mut saturated = 0u64;
    let mut failures = Vec::new();
    let mut utility: Option<UtilityCounts> = None;
    let (costs, interrupted) = chunked(cfg.runs, |runs| {
        let first = runs.start;
        let mut out = Vec::with_capacity(runs.len());
        let mut start = runs.start;
        while start < traced.min(runs.end) {
            let end = (start + block).min(traced).min(runs.end);
            let eps: Vec<(Episode, RunOutcome)> = (start..end)
                .into_par_iter()
                .map_init(&init, |ws, r| episode(ws, r))
                .collect();
            for (r, (e, o)) in (start..end).zip(eps) {
                out.push(o);
                if o.failure.is_some() {
                    continue;
                }
                if r < band_runs {
                    bands.push(&e);
                }
                if r == 0 && cfg.keep_example {
                    example = Some(e);
                }
            }
            start = end;
        }
        out.par_extend(
            (start..runs.end)
                .into_par_iter()
                .map_init(&init, |ws, r| cost(ws, r)),
        );
        let mut chunk_costs = Vec::with_capacity(out.len());
        for (i, o) in out.iter().enumerate() {
            saturated += u64::from(o.saturated);
            if let Some((slot, report)) = o.failure {
                failures.push(PfFailure {
                    run: first + i,
                    slot,
                    report,
                });
            } else if let Some(u) = &o.utility {
                utility.get_or_insert_with(UtilityCounts::default).add(u);
            }
            chunk_costs.push(o.cost);
        }
        chunk_costs
    });
    // A copy of the costs only when some runs failed (memory stays 8 bytes
    // a run otherwise).
    let mean = if failures.is_empty() {
        stats::mean_ci(&costs)
    } else {
        let finite: Vec<f64> = costs.iter().copied().filter(|c| c.is_finite()).collect();
        stats::mean_ci(&finite)
    };
    McResult {
        mean,
        saturated,
        failures,
        utility,
        costs,
        example,
        bands: cfg.keep_bands.then(|| bands.finish()),
        interrupted,
    }
}

fn run_all(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    cfg: &SimConfig,
    replan: Option<(&dyn Scheduler, usize)>,
) -> McResult {
    if problem.has_loss() {
        lossy_runs(problem, lqr, slots, cfg, replan, None)
    } else {
        // Without loss the realised covariance is the planned one, so a
        // re-planner would only repeat its own plan.
        planned_runs(problem, lqr, slots, cfg)
    }
}

/// The bands of the first runs, folded in one run at a time in run order:
/// the states and cumulative costs of every run it covers are kept (the 5 %
/// and 95 % quantiles need them all), the squared estimation errors summed.
/// Memory `8·runs·(K + (K + 1)·n)` bytes, fixed when it is created.
struct BandAccumulator {
    horizon: usize,
    n: usize,
    runs: usize,
    /// Run-major: `cost[r·K + k−1]` is run r's cumulative cost after slot k.
    cost: Vec<f64>,
    /// Run-major: `state[(r·(K+1) + k)·n + i]` is `Δx_k[i]` of run r.
    state: Vec<f64>,
    /// `Σ_r (Δx_k[i] − Δx̂_k[i])²`, `k·n + i`.
    err_sq: Vec<f64>,
}

impl BandAccumulator {
    fn new(horizon: usize, n: usize, runs: usize) -> BandAccumulator {
        BandAccumulator {
            horizon,
            n,
            runs: 0,
            cost: Vec::with_capacity(runs * horizon),
            state: Vec::with_capacity(runs * (horizon + 1) * n),
            err_sq: vec![0.0; (horizon + 1) * n],
        }
    }

    /// Adds the next run (in run order).
    fn push(&mut self, e: &Episode) {
        self.runs += 1;
        self.cost
            .extend_from_slice(&e.cumulative_cost[..self.horizon]);
        for (k, (x, xh)) in e.state.iter().zip(&e.estimate).enumerate() {
            self.state.extend_from_slice(&x[..self.n]);
            for i in 0..self.n {
                self.err_sq[k * self.n + i] += (x[i] - xh[i]).powi(2);
            }
        }
    }

    fn finish(self) -> Bands {
        let (horizon, n, runs) = (self.horizon, self.n, self.runs);
        let band = |mut xs: Vec<f64>| {
            let mean = xs.iter().sum::<f64>() / xs.len().max(1) as f64;
            let lo = stats::quantile(&mut xs, 0.05);
            let hi = stats::quantile(&mut xs, 0.95);
            (mean, lo, hi)
        };
        let cost = (0..horizon)
            .map(|k| band((0..runs).map(|r| self.cost[r * horizon + k]).collect()))
            .collect();
        let state = (0..=horizon)
            .map(|k| {
                (0..n)
                    .map(|i| {
                        band(
                            (0..runs)
                                .map(|r| self.state[(r * (horizon + 1) + k) * n + i])
                                .collect(),
                        )
                    })
                    .collect()
            })
            .collect();
        let error_rms = self
            .err_sq
            .chunks(n.max(1))
            .map(|row| {
                row.iter()
                    .map(|ss| (ss / runs.max(1) as f64).sqrt())
                    .collect()
            })
            .collect();
        Bands {
            runs,
            cost,
            state,
            error_rms,
        }
    }
}

/// The closed loop of one schedule, flattened for the episode kernel: every
/// matrix the per-slot loop reads as a contiguous slice in the order it is
/// read, and the schedule's precomputed filter gains, shared by all episodes.
/// The plant is a [`Truth`]: [`ClosedLoop::cost`] and [`ClosedLoop::episode`]
/// run the model's own ([`LinearTruth`]), [`ClosedLoop::outcome`] any.
#[derive(Clone, Debug)]
pub struct ClosedLoop {
    n: usize,
    m: usize,
    horizon: usize,
    /// The filter's `A` (row-major, or its diagonal when it has nothing
    /// off it) and `B` row-major.
    a: Vec<f64>,
    a_diag: Option<Vec<f64>>,
    b: Vec<f64>,
    /// The model as the plant.
    linear: LinearTruth,
    /// `D`, `E` column-major (as [`quad`] reads them), and `D`'s diagonal
    /// when it is diagonal (same sum, `n` terms instead of `n²`).
    d: Vec<f64>,
    d_diag: Option<Vec<f64>>,
    e: Vec<f64>,
    /// `L_k` row-major, `k = 0..K−1`, `m·n` each.
    l: Vec<f64>,
    /// Updates of slot `k` are `upd_start[k]..upd_start[k+1]`; update `u`
    /// has whitened row `upd_h[u·n..]`, gain `upd_gain[u·n..]` and noise draw
    /// `upd_noise[u]` of the slot's `total_rows` draws.
    upd_start: Vec<usize>,
    upd_h: Vec<f64>,
    upd_gain: Vec<f64>,
    upd_noise: Vec<usize>,
    total_rows: usize,
    x0_hat: Vec<f64>,
    /// A day's feedforward `g_k` and drift `c_k` (`K × m`, `K × n`), and
    /// the utility counts' reading of the state; empty / `None` without one.
    feedforward: Vec<f64>,
    drift: Vec<f64>,
    utility: Option<Utility>,
}

/// Per-thread scratch of [`ClosedLoop`]: the episode's vectors, allocated
/// once and reused by every episode run with it.
#[derive(Clone, Debug)]
pub struct EpisodeWorkspace {
    x: Vec<f64>,
    xh: Vec<f64>,
    u: Vec<f64>,
    /// DER set-points (with limits only).
    c: Vec<f64>,
    v: Vec<f64>,
    tmp: Vec<f64>,
    linear: LinearPlant,
}

/// What one run of a plant gave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOutcome {
    /// `J`; NaN when the plant failed.
    pub cost: f64,
    /// (slot, DER) pairs whose command was clipped.
    pub saturated: u32,
    /// The plant could not be solved: the slot (`1..=K`, 0 for `Δx_0`) and
    /// what the power flow reported. The run stops there.
    pub failure: Option<(usize, PfReport)>,
    /// What utilities count, over a day only ([`ClosedLoop::with_day`]).
    pub utility: Option<UtilityCounts>,
}

impl RunOutcome {
    fn of_cost(cost: f64) -> RunOutcome {
        RunOutcome {
            cost,
            saturated: 0,
            failure: None,
            utility: None,
        }
    }
}

impl ClosedLoop {
    /// Flattens the model, the LQR gains and the filter plan of one schedule.
    pub fn new(problem: &Problem, lqr: &FiniteLqr, plan: &FilterPlan) -> ClosedLoop {
        let model = &problem.model;
        let (n, m) = (model.n(), model.m());
        let noise = Noise::new(problem);
        let horizon = problem.horizon();
        let mut upd_start = Vec::with_capacity(horizon + 1);
        let (mut upd_h, mut upd_gain, mut upd_noise) = (Vec::new(), Vec::new(), Vec::new());
        upd_start.push(0);
        for (k, slot) in plan.updates.iter().take(horizon).enumerate() {
            for (sensor, row, gain) in slot {
                let h = problem
                    .rows_at(k)
                    .of(*sensor)
                    .nth(*row)
                    .expect("plan rows come from the same sensor rows");
                upd_h.extend_from_slice(h);
                upd_gain.extend_from_slice(gain);
                upd_noise.push(noise.row_offset[*sensor] + row);
            }
            upd_start.push(upd_noise.len());
        }
        ClosedLoop {
            n,
            m,
            horizon,
            a: row_major(&model.a),
            a_diag: diagonal_of(&model.a),
            b: row_major(&model.b),
            linear: LinearTruth::new(problem),
            d: model.d.as_slice().to_vec(),
            d_diag: diagonal_of(&model.d),
            e: model.e.as_slice().to_vec(),
            l: lqr.l.iter().take(horizon).flat_map(row_major).collect(),
            upd_start,
            upd_h,
            upd_gain,
            upd_noise,
            total_rows: noise.total_rows,
            x0_hat: model.x0_hat.as_slice().to_vec(),
            feedforward: Vec::new(),
            drift: Vec::new(),
            utility: None,
        }
    }

    /// The loop over a day: the filter's prior moves by `o_0`, it predicts
    /// with the drift `c_k`, the LQR adds the feedforward
    /// (`u_k = −L_k Δx̂_k − g_k`), the model's own plant follows the drift
    /// too, and every run counts what `utility` reads.
    pub fn with_day(mut self, day: &DayTerms, utility: Utility) -> ClosedLoop {
        for (x, o) in self.x0_hat.iter_mut().zip(&day.o0) {
            *x += o;
        }
        self.feedforward = day.feedforward.clone();
        self.drift = day.drift.clone();
        self.linear = self.linear.with_day(day);
        self.utility = Some(utility);
        self
    }

    /// The model's own plant (with a day's drift when there is one).
    pub fn linear_truth(&self) -> &LinearTruth {
        &self.linear
    }

    /// A fresh scratch for [`ClosedLoop::cost`] and [`ClosedLoop::episode`].
    pub fn workspace(&self) -> EpisodeWorkspace {
        EpisodeWorkspace {
            x: vec![0.0; self.n],
            xh: vec![0.0; self.n],
            u: vec![0.0; self.m],
            c: vec![0.0; self.m],
            v: vec![0.0; self.total_rows],
            tmp: vec![0.0; self.n],
            linear: self.linear.plant(),
        }
    }

    /// Cost `J` of run `run` on the model's own plant; allocates nothing.
    pub fn cost(&self, ws: &mut EpisodeWorkspace, seed: u64, run: u64) -> f64 {
        let mut plant = std::mem::take(&mut ws.linear);
        let out = self.dispatch(&self.linear, None, &mut plant, ws, seed, run, |_, _| {});
        ws.linear = plant;
        out.cost
    }

    /// Run `run` with its whole trajectory (same numbers as [`ClosedLoop::cost`]).
    pub fn episode(&self, ws: &mut EpisodeWorkspace, seed: u64, run: u64) -> Episode {
        let mut plant = std::mem::take(&mut ws.linear);
        let (ep, _) = self.traced(&self.linear, None, &mut plant, ws, seed, run);
        ws.linear = plant;
        ep
    }

    /// Run `run` on `truth` with the DER `limits` (which also say how the
    /// set-points follow the inputs, so a truth that reads them sees them;
    /// [`DerLimits::unlimited`] for none): its cost, saturation count and
    /// failure, if any.
    pub fn outcome<T: Truth>(
        &self,
        truth: &T,
        limits: &DerLimits,
        plant: &mut T::Plant,
        ws: &mut EpisodeWorkspace,
        seed: u64,
        run: u64,
    ) -> RunOutcome {
        self.dispatch(truth, Some(limits), plant, ws, seed, run, |_, _| {})
    }

    /// [`ClosedLoop::outcome`] with the trajectory (up to a failure).
    pub fn episode_on<T: Truth>(
        &self,
        truth: &T,
        limits: &DerLimits,
        plant: &mut T::Plant,
        ws: &mut EpisodeWorkspace,
        seed: u64,
        run: u64,
    ) -> (Episode, RunOutcome) {
        self.traced(truth, Some(limits), plant, ws, seed, run)
    }

    fn traced<T: Truth>(
        &self,
        truth: &T,
        limits: Option<&DerLimits>,
        plant: &mut T::Plant,
        ws: &mut EpisodeWorkspace,
        seed: u64,
        run: u64,
    ) -> (Episode, RunOutcome) {
        let mut ep = Episode::default();
        let out = self.dispatch(truth, limits, plant, ws, seed, run, |ws, cost| {
            match cost {
                // The initial state, before the first slot.
                None => {
                    ep.state.push(ws.x.clone());
                    ep.estimate.push(ws.xh.clone());
                }
                Some(cost) => {
                    ep.state.push(ws.x.clone());
                    ep.estimate.push(ws.xh.clone());
                    ep.control.push(ws.u.clone());
                    ep.setpoint.push(ws.c.clone());
                    ep.cumulative_cost.push(cost);
                }
            }
        });
        (ep, out)
    }

    /// Picks a kernel with the dimensions fixed at compile time for small
    /// systems (the loops then unroll and lose their bounds checks); the
    /// arithmetic, and so every result, is the same in all of them.
    #[allow(clippy::too_many_arguments)]
    fn dispatch<T: Truth, O: FnMut(&EpisodeWorkspace, Option<f64>)>(
        &self,
        truth: &T,
        limits: Option<&DerLimits>,
        plant: &mut T::Plant,
        ws: &mut EpisodeWorkspace,
        seed: u64,
        run: u64,
        observe: O,
    ) -> RunOutcome {
        macro_rules! fixed {
            ($($n:literal),*) => {
                match (self.n, self.m) {
                    $(($n, $n) => self.run::<$n, $n, T, O>(truth, limits, plant, ws, seed, run, observe),)*
                    $(($n, _) => self.run::<$n, 0, T, O>(truth, limits, plant, ws, seed, run, observe),)*
                    _ => self.run::<0, 0, T, O>(truth, limits, plant, ws, seed, run, observe),
                }
            };
        }
        fixed!(1, 2, 3, 4, 5, 6)
    }

    /// The episode loop; `N`, `M` are the state and input dimensions, or 0
    /// for "read them at run time". `observe` sees the initial state (with
    /// `None`), then the state after each slot with the running cost.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn run<const N: usize, const M: usize, T: Truth, O: FnMut(&EpisodeWorkspace, Option<f64>)>(
        &self,
        truth: &T,
        limits: Option<&DerLimits>,
        plant: &mut T::Plant,
        ws: &mut EpisodeWorkspace,
        seed: u64,
        run: u64,
        mut observe: O,
    ) -> RunOutcome {
        let n = if N == 0 { self.n } else { N };
        let m = if M == 0 { self.m } else { M };
        debug_assert!(n == self.n && m == self.m);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(run);
        ws.xh.copy_from_slice(&self.x0_hat);
        ws.c.fill(0.0);
        let mut out = RunOutcome::of_cost(0.0);
        if let Err(report) = truth.start(plant, &mut ws.x[..n]) {
            out.cost = f64::NAN;
            out.failure = Some((0, report));
            return out;
        }
        observe(ws, None);
        let mut cost = 0.0;
        let mut counts = UtilityCounts::default();
        for k in 0..self.horizon {
            let EpisodeWorkspace {
                x,
                xh,
                u,
                c,
                v,
                tmp,
                ..
            } = &mut *ws;
            let (x, xh, u, c, tmp) = (
                &mut x[..n],
                &mut xh[..n],
                &mut u[..m],
                &mut c[..m],
                &mut tmp[..n],
            );
            // u_k = −L_k x̂_k (Eq. ctrlInput), clipped to the DERs'
            // capability; the cost uᵀEu is of the input applied.
            let l = &self.l[k * m * n..(k + 1) * m * n];
            for (j, uj) in u.iter_mut().enumerate() {
                *uj = -dot(&l[j * n..(j + 1) * n], xh);
            }
            if !self.feedforward.is_empty() {
                for (uj, gj) in u.iter_mut().zip(&self.feedforward[k * m..(k + 1) * m]) {
                    *uj -= gj;
                }
            }
            if let Some(lim) = limits {
                out.saturated += lim.apply_at(k, u, c);
            }
            cost += quad(&self.e[..m * m], u);
            // Common random numbers: the truth draws its process noise,
            // then a measurement noise for every sensor, always in the same
            // order.
            if let Err(report) = truth.advance(plant, &mut rng, k, u, c, x) {
                out.cost = f64::NAN;
                out.failure = Some((k + 1, report));
                return out;
            }
            for vi in v.iter_mut() {
                *vi = rng.sample(StandardNormal);
            }
            affine(
                &self.a[..n * n],
                self.a_diag.as_deref(),
                &self.b[..n * m],
                xh,
                u,
                tmp,
            );
            xh.copy_from_slice(tmp);
            if !self.drift.is_empty() {
                for (xi, ci) in xh.iter_mut().zip(&self.drift[k * n..(k + 1) * n]) {
                    *xi += ci;
                }
            }
            // Whitened measurements ỹ = H̃ x + ṽ, processed row by row with the
            // precomputed gains (Eq. measUpdate).
            for up in self.upd_start[k]..self.upd_start[k + 1] {
                let h = &self.upd_h[up * n..(up + 1) * n];
                let gain = &self.upd_gain[up * n..(up + 1) * n];
                let y = dot(h, x) + v[self.upd_noise[up]];
                let innov = y - dot(h, xh);
                for (xi, gi) in xh.iter_mut().zip(gain) {
                    *xi += gi * innov;
                }
            }
            cost += match &self.d_diag {
                Some(d) => quad_diag(&d[..n], x),
                None => quad(&self.d[..n * n], x),
            };
            if let Some(util) = &self.utility {
                counts.slot(util, x, c);
            }
            observe(ws, Some(cost));
        }
        out.cost = cost;
        out.utility = self.utility.as_ref().map(|_| counts);
        out
    }
}

/// The model, noise factors and LQR gains of a lossy run, row-major, made
/// once for all runs: the episode loop reads them every slot.
struct LossyFlat {
    a: Vec<f64>,
    b: Vec<f64>,
    q_half: Vec<Vec<f64>>,
    /// `L_k` per slot.
    l: Vec<Vec<f64>>,
}

impl LossyFlat {
    fn new(problem: &Problem, lqr: &FiniteLqr, noise: &Noise) -> LossyFlat {
        LossyFlat {
            a: row_major(&problem.model.a),
            b: row_major(&problem.model.b),
            q_half: noise.q_half.iter().map(row_major).collect(),
            l: lqr
                .l
                .iter()
                .take(problem.horizon())
                .map(row_major)
                .collect(),
        }
    }
}

/// One run over a lossy channel; returns its cost `J` and, when `keep`,
/// the trajectory. Same draws, in the same order, as [`ClosedLoop`], plus one
/// arrival draw per sensor per slot from the loss stream; when every report
/// arrives it computes what the planned kernel computes, bit for bit.
#[allow(clippy::too_many_arguments)]
fn lossy_episode(
    problem: &Problem,
    slots: &[Selection],
    replan: Option<(&dyn Scheduler, usize)>,
    limits: Option<&DerLimits>,
    noise: &Noise,
    flat: &LossyFlat,
    seed: u64,
    run: u64,
    keep: bool,
) -> (RunOutcome, Option<Episode>) {
    let model = &problem.model;
    let (n, m) = (model.n(), model.m());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(run);
    let mut loss_rng = ChaCha8Rng::seed_from_u64(seed ^ LOSS_SALT);
    loss_rng.set_stream(run);
    let (a, b, q_half) = (&flat.a, &flat.b, &flat.q_half);
    let mut x = model.x0.as_slice().to_vec();
    let mut xh = model.x0_hat.as_slice().to_vec();
    let mut u = vec![0.0; m];
    let mut z = vec![0.0; n];
    let mut v = vec![0.0; noise.total_rows];
    let mut tmp = vec![0.0; n];
    let mut ws = CovWorkspace::new(n);
    let mut p = problem.p0().as_slice().to_vec();
    let mut next = vec![0.0; n * n];
    let mut gain = vec![0.0; n];
    let mut lost = vec![false; problem.n_sensors()];
    let mut c = vec![0.0; m];
    let mut saturated = 0u32;
    let mut cost = 0.0;
    let mut ep = keep.then(|| Episode {
        state: vec![x.clone()],
        estimate: vec![xh.clone()],
        ..Episode::default()
    });
    for k in 0..problem.horizon() {
        let l = &flat.l[k];
        for (j, uj) in u.iter_mut().enumerate() {
            *uj = -dot(&l[j * n..(j + 1) * n], &xh);
        }
        if let Some(lim) = limits {
            saturated += lim.apply_at(k, &mut u, &mut c);
        }
        cost += quad(model.e.as_slice(), &u);
        for zi in z.iter_mut() {
            *zi = rng.sample(StandardNormal);
        }
        for vi in v.iter_mut() {
            *vi = rng.sample(StandardNormal);
        }
        affine(a, None, b, &x, &u, &mut tmp);
        let qh = &q_half[problem.regime_at(k)];
        for i in 0..n {
            x[i] = tmp[i] + dot(&qh[i * n..(i + 1) * n], &z);
        }
        for step in problem.load_steps().iter().filter(|s| s.slot == k) {
            for (xi, di) in x.iter_mut().zip(step.delta.iter()) {
                *xi += di;
            }
        }
        affine(a, None, b, &xh, &u, &mut tmp);
        xh.copy_from_slice(&tmp);
        // Arrivals of every sensor, reporting or not (paired across schedules).
        for (i, li) in lost.iter_mut().enumerate() {
            let draw: f64 = loss_rng.random();
            *li = draw >= problem.delivery(k, i);
        }
        let chosen;
        let sel: &[usize] = match replan {
            Some((planner, d)) => {
                let tail = problem.tail(k, &p, d);
                chosen = planner
                    .schedule(&tail)
                    .expect("the first tail was planned before the runs")
                    .slots
                    .swap_remove(0);
                &chosen
            }
            None => &slots[k],
        };
        let rows = problem.rows_at(k);
        ws.predict(&model.a, problem.q_at(k), &p, &mut next);
        for &i in sel {
            if lost[i] {
                continue;
            }
            for (r, h) in rows.of(i).enumerate() {
                ws.update_row(h, &mut next, Some(&mut gain));
                let y = dot(h, &x) + v[noise.row_offset[i] + r];
                let innov = y - dot(h, &xh);
                for (xi, gi) in xh.iter_mut().zip(&gain) {
                    *xi += gi * innov;
                }
            }
        }
        std::mem::swap(&mut p, &mut next);
        cost += quad(model.d.as_slice(), &x);
        if let Some(e) = ep.as_mut() {
            e.state.push(x.clone());
            e.estimate.push(xh.clone());
            e.control.push(u.clone());
            e.setpoint.push(c.clone());
            e.cumulative_cost.push(cost);
        }
    }
    (
        RunOutcome {
            cost,
            saturated,
            failure: None,
            utility: None,
        },
        ep,
    )
}

/// `xᵀ W x`, `W` column-major.
#[inline(always)]
fn quad(w: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    let mut s = 0.0;
    for c in 0..n {
        let mut col = 0.0;
        for r in 0..n {
            col += w[c * n + r] * x[r];
        }
        s += col * x[c];
    }
    s
}

/// `xᵀ W x` for a diagonal `W` given by its diagonal: the terms [`quad`]
/// adds, without its exact zeros.
#[inline(always)]
fn quad_diag(w: &[f64], x: &[f64]) -> f64 {
    let mut s = 0.0;
    for (wi, xi) in w.iter().zip(x) {
        s += (wi * xi) * xi;
    }
    s
}
