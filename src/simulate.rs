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

use crate::kalman::CovWorkspace;
use crate::lqr::FiniteLqr;
use crate::problem::{Problem, Selection};
use crate::schedule::{Online, ScheduleError, Scheduler};
use crate::stats;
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
    /// Keep per-slot percentile bands across runs (costs memory `M·K·n`).
    pub keep_bands: bool,
}

/// The precomputed filter of one schedule: for each slot, the whitened rows
/// of the reporting sensors with their Kalman gains, in processing order.
#[derive(Clone, Debug)]
pub struct FilterPlan {
    /// Per slot: `(sensor, row within sensor, gain k)`.
    pub updates: Vec<Vec<(usize, usize, Vec<f64>)>>,
    /// `P_1..P_K`.
    pub covariances: Vec<Vec<f64>>,
}

impl FilterPlan {
    /// Runs the covariance recursion of `slots` and records every gain.
    pub fn new(problem: &Problem, slots: &[Selection]) -> FilterPlan {
        let n = problem.n();
        let mut ws = CovWorkspace::new(n);
        let mut p = problem.model.p0.as_slice().to_vec();
        let mut next = vec![0.0; n * n];
        let mut updates = Vec::with_capacity(slots.len());
        let mut covariances = Vec::with_capacity(slots.len());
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
            covariances.push(p.clone());
            updates.push(slot);
        }
        FilterPlan {
            updates,
            covariances,
        }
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
    /// Running cost after slot `k`, `k = 1..K`.
    pub cumulative_cost: Vec<f64>,
}

/// Percentile bands across runs, per slot.
#[derive(Clone, Debug, Default)]
pub struct Bands {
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
    /// Bands across runs, when asked for.
    pub bands: Option<Bands>,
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

/// How the filter's gains are obtained during an episode.
enum Gains<'a> {
    /// Fixed schedule, every report arrives: precomputed once.
    Planned(&'a FilterPlan),
    /// Reports may be lost: the covariance is propagated per run; with a
    /// re-planner, the selection is re-planned from it at every slot.
    Online {
        slots: &'a [Selection],
        replan: Option<(&'a dyn Scheduler, usize)>,
    },
}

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
            let first = problem.tail(0, problem.model.p0.as_slice(), d);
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

fn run_all(
    problem: &Problem,
    lqr: &FiniteLqr,
    slots: &[Selection],
    cfg: &SimConfig,
    replan: Option<(&dyn Scheduler, usize)>,
) -> McResult {
    let plan;
    let gains = if problem.has_loss() {
        Gains::Online { slots, replan }
    } else {
        // Without loss the realised covariance is the planned one, so a
        // re-planner would only repeat its own plan.
        plan = FilterPlan::new(problem, slots);
        Gains::Planned(&plan)
    };
    let noise = Noise::new(problem);
    let record = cfg.keep_bands;
    let outcomes: Vec<(f64, Option<Episode>)> = (0..cfg.runs)
        .into_par_iter()
        .map(|r| {
            let keep = record || (cfg.keep_example && r == 0);
            episode(problem, lqr, &gains, &noise, cfg.seed, r as u64, keep)
        })
        .collect();
    let costs: Vec<f64> = outcomes.iter().map(|o| o.0).collect();
    let mean = stats::mean_ci(&costs);
    let example = if cfg.keep_example {
        outcomes.first().and_then(|o| o.1.clone())
    } else {
        None
    };
    let bands = if record {
        let eps: Vec<&Episode> = outcomes.iter().filter_map(|o| o.1.as_ref()).collect();
        Some(bands_of(&eps, problem.horizon(), problem.n()))
    } else {
        None
    };
    McResult {
        costs,
        mean,
        example,
        bands,
    }
}

fn bands_of(eps: &[&Episode], horizon: usize, n: usize) -> Bands {
    let band = |mut xs: Vec<f64>| {
        let mean = xs.iter().sum::<f64>() / xs.len().max(1) as f64;
        let lo = stats::quantile(&mut xs, 0.05);
        let hi = stats::quantile(&mut xs, 0.95);
        (mean, lo, hi)
    };
    let cost = (0..horizon)
        .map(|k| band(eps.iter().map(|e| e.cumulative_cost[k]).collect()))
        .collect();
    let state = (0..=horizon)
        .map(|k| {
            (0..n)
                .map(|i| band(eps.iter().map(|e| e.state[k][i]).collect()))
                .collect()
        })
        .collect();
    let error_rms = (0..=horizon)
        .map(|k| {
            (0..n)
                .map(|i| {
                    let ss: f64 = eps
                        .iter()
                        .map(|e| (e.state[k][i] - e.estimate[k][i]).powi(2))
                        .sum();
                    (ss / eps.len().max(1) as f64).sqrt()
                })
                .collect()
        })
        .collect();
    Bands {
        cost,
        state,
        error_rms,
    }
}

/// One episode; returns its cost `J` and, when `keep`, the trajectory.
fn episode(
    problem: &Problem,
    lqr: &FiniteLqr,
    gains: &Gains,
    noise: &Noise,
    seed: u64,
    run: u64,
    keep: bool,
) -> (f64, Option<Episode>) {
    let model = &problem.model;
    let (n, m) = (model.n(), model.m());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(run);
    let mut x = model.x0.as_slice().to_vec();
    let mut xh = model.x0_hat.as_slice().to_vec();
    let mut u = vec![0.0; m];
    let mut z = vec![0.0; n];
    let mut v = vec![0.0; noise.total_rows];
    let mut tmp = vec![0.0; n];
    let mut cost = 0.0;
    // Per-run filter state, only when reports can be lost.
    let mut online = match gains {
        Gains::Online { .. } => {
            let mut loss_rng = ChaCha8Rng::seed_from_u64(seed ^ LOSS_SALT);
            loss_rng.set_stream(run);
            Some((
                loss_rng,
                CovWorkspace::new(n),
                model.p0.as_slice().to_vec(),
                vec![0.0; n * n],
                vec![0.0; n],
                vec![false; problem.n_sensors()],
            ))
        }
        Gains::Planned(_) => None,
    };
    let mut ep = keep.then(|| Episode {
        state: vec![x.clone()],
        estimate: vec![xh.clone()],
        ..Episode::default()
    });
    for k in 0..problem.horizon() {
        // u_k = −L_k x̂_k (Eq. ctrlInput), cost uᵀEu.
        let l = &lqr.l[k];
        for (j, uj) in u.iter_mut().enumerate() {
            *uj = -(0..n).map(|c| l[(j, c)] * xh[c]).sum::<f64>();
        }
        cost += quad(&model.e, &u);
        // Common random numbers: always the same draws in the same order.
        for zi in z.iter_mut() {
            *zi = rng.sample(StandardNormal);
        }
        for vi in v.iter_mut() {
            *vi = rng.sample(StandardNormal);
        }
        // Δx_{k+1} = A Δx_k + B u_k + Q_k^{1/2} z (+ a load step the centre
        // is not told about).
        let q_half = &noise.q_half[problem.regime_at(k)];
        crate::kalman::predict_mean(&model.a, &model.b, &x, &u, &mut tmp);
        for i in 0..n {
            x[i] = tmp[i] + (0..n).map(|c| q_half[(i, c)] * z[c]).sum::<f64>();
        }
        for step in problem.load_steps().iter().filter(|s| s.slot == k) {
            for (xi, di) in x.iter_mut().zip(step.delta.iter()) {
                *xi += di;
            }
        }
        crate::kalman::predict_mean(&model.a, &model.b, &xh, &u, &mut tmp);
        xh.copy_from_slice(&tmp);
        // Whitened measurements ỹ = H̃ x + ṽ, processed row by row
        // (Eq. measUpdate).
        let rows = problem.rows_at(k);
        let apply = |sensor: usize, row: usize, gain: &[f64], xh: &mut [f64]| {
            let h: &[f64] = rows
                .of(sensor)
                .nth(row)
                .expect("gains come from the same sensor rows");
            let y = dot(h, &x) + v[noise.row_offset[sensor] + row];
            let innov = y - dot(h, xh);
            for (xi, gi) in xh.iter_mut().zip(gain) {
                *xi += gi * innov;
            }
        };
        match (gains, online.as_mut()) {
            (Gains::Planned(plan), _) => {
                for (sensor, row, gain) in &plan.updates[k] {
                    apply(*sensor, *row, gain, &mut xh);
                }
            }
            (Gains::Online { slots, replan }, Some((loss_rng, ws, p, next, gain, lost))) => {
                // Arrivals of every sensor, reporting or not (paired draws).
                for (i, li) in lost.iter_mut().enumerate() {
                    let draw: f64 = loss_rng.random();
                    *li = draw >= problem.delivery(k, i);
                }
                let chosen;
                let sel: &[usize] = match replan {
                    Some((planner, d)) => {
                        let tail = problem.tail(k, p, *d);
                        chosen = planner
                            .schedule(&tail)
                            .expect("the first tail was planned before the runs")
                            .slots
                            .swap_remove(0);
                        &chosen
                    }
                    None => &slots[k],
                };
                ws.predict(&model.a, problem.q_at(k), p, next);
                for &i in sel {
                    if lost[i] {
                        continue;
                    }
                    for (r, h) in rows.of(i).enumerate() {
                        ws.update_row(h, next, Some(gain));
                        apply(i, r, gain, &mut xh);
                    }
                }
                std::mem::swap(p, next);
            }
            (Gains::Online { .. }, None) => unreachable!("online state is built with the gains"),
        }
        cost += quad(&model.d, &x);
        if let Some(e) = ep.as_mut() {
            e.state.push(x.clone());
            e.estimate.push(xh.clone());
            e.control.push(u.clone());
            e.cumulative_cost.push(cost);
        }
    }
    (cost, ep)
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `xᵀ W x`.
#[inline]
fn quad(w: &DMatrix<f64>, x: &[f64]) -> f64 {
    let n = x.len();
    let mut s = 0.0;
    for c in 0..n {
        let mut col = 0.0;
        for r in 0..n {
            col += w[(r, c)] * x[r];
        }
        s += col * x[c];
    }
    s
}
