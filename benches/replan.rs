//! Realised-loss re-planning on ieee33 (not a timed
//! test): `monte_carlo_replanned` with every report lost with probability
//! 0.2 and `loss_planning = "realised"`, so every slot of every run solves
//! a [`Problem::tail`] with the planner; and one `Problem::tail` call alone
//! (trace objective, and the lqg objective whose tail carries `K` weights).
//! Run with `cargo bench --bench replan`; `GRIDPOLL_BENCH_RUNS` sets the
//! Monte Carlo runs (200 by default), `GRIDPOLL_BENCH_PLANNER` the planner
//! (`greedy` by default, e.g. `sliding-d2`). Pin the thread count
//! (`RAYON_NUM_THREADS=1`) when comparing builds.
//!
//! The bench reads only API that predates the shared tail (`tail`,
//! `initial_state`), so the same file measures the build before and after.

use criterion::{criterion_group, criterion_main, Criterion, SamplingMode};
use gridpoll::model::events::LossPlanning;
use gridpoll::model::problem::Problem;
use gridpoll::scenario::{ObjectiveSpec, Scenario};
use gridpoll::schedule::{from_name, SchedulerOptions};
use gridpoll::sim::closed_loop::{monte_carlo_replanned, SimConfig};
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

const LOSS: f64 = 0.2;

fn ieee33() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/ieee33.toml");
    Scenario::load(&path).expect("ieee33 scenario is valid")
}

/// ieee33 with every report lost with probability [`LOSS`], re-planned on
/// the realised covariance.
fn lossy(sc: &mut Scenario) {
    let (k, n_sensors) = (sc.model.horizon, sc.model.n_sensors());
    sc.timeline.loss = Some(vec![vec![LOSS; n_sensors]; k]);
    sc.timeline.loss_planning = LossPlanning::Realised;
}

fn replanned(c: &mut Criterion) {
    let runs: usize = std::env::var("GRIDPOLL_BENCH_RUNS")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(200);
    let planner_name =
        std::env::var("GRIDPOLL_BENCH_PLANNER").unwrap_or_else(|_| "greedy".to_string());
    let mut sc = ieee33();
    lossy(&mut sc);
    let problem = sc.problem().expect("ieee33 problem is valid");
    let lqr = sc.lqr().expect("ieee33 LQR exists");
    let planner = from_name(&planner_name, &SchedulerOptions::default()).expect("known planner");
    let slots = planner.schedule(&problem).expect("plans").slots;
    let cfg = SimConfig {
        runs,
        seed: 7,
        keep_example: false,
        keep_bands: false,
    };
    let mean = monte_carlo_replanned(&problem, &lqr, &slots, &cfg, planner.as_ref())
        .expect("re-plans")
        .mean
        .mean;
    println!(
        "ieee33, loss {LOSS} on every sensor, realised, {planner_name}, {runs} runs: mean cost {mean:.6}"
    );
    let mut group = c.benchmark_group("replan");
    group.sample_size(10);
    group.sampling_mode(SamplingMode::Flat);
    group.warm_up_time(Duration::from_secs(1));
    group.bench_function(
        format!("monte_carlo_replanned/ieee33/{planner_name}/{runs}"),
        |b| {
            b.iter(|| {
                monte_carlo_replanned(&problem, &lqr, &slots, &cfg, planner.as_ref())
                    .expect("re-plans")
                    .mean
                    .mean
            })
        },
    );
    group.finish();
}

fn tail_alone(c: &mut Criterion) {
    let mut lossy_sc = ieee33();
    lossy(&mut lossy_sc);
    let mut lqg_sc = ieee33();
    lqg_sc.objective = ObjectiveSpec::Lqg;
    let problems: [(&str, Problem); 2] = [
        ("trace-loss", lossy_sc.problem().expect("valid")),
        ("lqg", lqg_sc.problem().expect("valid")),
    ];
    let mut group = c.benchmark_group("tail");
    for (name, problem) in &problems {
        let p = problem.initial_state();
        // Slot 10 with the greedy look-ahead 1 and the sliding one 5.
        for len in [1, 5] {
            group.bench_function(format!("{name}/slot10/len{len}"), |b| {
                b.iter(|| black_box(problem.tail(black_box(10), &p, len)))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, replanned, tail_alone);
criterion_main!(benches);
