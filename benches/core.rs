//! Core benchmarks: one covariance step (n = 3, n = 32), the sliding window
//! (paper d = 2, 5, 10 and ieee33 d = 2, 3, pruned and plain side by side), and
//! 10^5 closed-loop Monte Carlo episodes on all cores (and on one, for the
//! parallel speed-up). Throughput and flop counts are printed beside the
//! criterion timings so the distance to the machine's limit is visible.
//!
//! `cargo bench --bench core` (criterion writes medians to
//! `target/criterion/*/new/estimates.json`).

use criterion::{criterion_group, criterion_main, Criterion};
use gridpoll::model::kalman::CovWorkspace;
use gridpoll::scenario::Scenario;
use gridpoll::schedule::sliding_window::SlidingWindow;
use gridpoll::schedule::{from_name, Scheduler, SchedulerOptions};
use gridpoll::sim::closed_loop::{monte_carlo, SimConfig};
use std::path::Path;
use std::time::{Duration, Instant};

fn scenario(name: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name),
    )
    .expect("valid")
}

/// Flops of one covariance step as `CovWorkspace` does it: the predict
/// `A P` (2n³) plus the upper triangle of `(A P) Aᵀ + Q` (n²(n+1) + n(n+1)/2),
/// and per whitened row of the Joseph update `P h` and `T h` (2n² each), the
/// two rank-one corrections (3n² + 4n²) and the symmetrisation (n²).
fn flops(n: usize, rows: usize) -> f64 {
    let n = n as f64;
    let predict = 2.0 * n * n * n + n * n * (n + 1.0) + n * (n + 1.0) / 2.0;
    let row = 2.0 * n * n + 2.0 * n + 3.0 * n * n + 2.0 * n * n + 4.0 * n * n + n * n;
    predict + rows as f64 * row
}

/// Median of `reps` timed calls of `f` after one warm-up, in seconds.
fn median_secs(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn covariance_step(c: &mut Criterion) {
    for file in ["paper.toml", "ieee33.toml"] {
        let s = scenario(file);
        let p = s.problem().expect("problem");
        let n = p.n();
        let rows = p.rows.dim(0);
        let mut ws = CovWorkspace::new(n);
        let prev = p.initial_state();
        let mut out = vec![0.0; prev.len()];
        c.bench_function(&format!("covariance step n={n}"), |b| {
            b.iter(|| p.step(&mut ws, 0, std::hint::black_box(&prev), &[0], &mut out))
        });
        let reps = (2_000_000 / (n * n * n)).max(100);
        let per = median_secs(11, || {
            for _ in 0..reps {
                p.step(&mut ws, 0, std::hint::black_box(&prev), &[0], &mut out);
            }
        }) / reps as f64;
        println!(
            "  n={n}: {:.3e} covariance updates/s, {:.0} flops/update ({rows} row), {:.2} GFLOP/s",
            1.0 / per,
            flops(n, rows),
            flops(n, rows) / per / 1e9
        );
    }
}

fn sliding(c: &mut Criterion) {
    // The paper (n = 3, the goal is d = 10) and the feeder (n = 32,
    // where a step is expensive and pruning must not cost more than it saves).
    for (file, group, windows) in [
        (
            "paper.toml",
            "sliding window, paper K=40",
            &[2usize, 5, 10][..],
        ),
        (
            "ieee33.toml",
            "sliding window, ieee33 K=40",
            &[2usize, 3][..],
        ),
    ] {
        let s = scenario(file);
        let p = s.problem().expect("problem");
        let flops_per = flops(p.n(), 1);
        let mut g = c.benchmark_group(group);
        g.sample_size(10);
        g.warm_up_time(Duration::from_secs(1));
        for &d in windows {
            let pruned = SlidingWindow::new(d, u64::MAX).expect("d >= 1");
            let plain = pruned.clone().plain();
            for (label, sched) in [("pruned", &pruned), ("plain", &plain)] {
                g.bench_function(format!("d={d} {label}"), |b| {
                    b.iter(|| sched.schedule(&p).expect("plans"))
                });
            }
            let (a, b) = (pruned.schedule(&p).unwrap(), plain.schedule(&p).unwrap());
            assert_eq!(a.slots, b.slots, "pruning must not change the schedule");
            let ev = |s: &gridpoll::schedule::Schedule| {
                s.info["covariance_evaluations"].as_u64().unwrap_or(0)
                    + s.info["envelope_steps"].as_u64().unwrap_or(0)
            };
            let reps = if d <= 5 { 51 } else { 5 };
            let ta = median_secs(reps, || drop(pruned.schedule(&p)));
            let tb = median_secs(reps, || drop(plain.schedule(&p)));
            println!(
                "  {file} d={d}: pruned {} steps ({} nodes cut) in {:.3} ms, plain {} steps in \
                 {:.3} ms: {:.2}x fewer steps, {:.2}x faster; {:.3e} steps/s = {:.2} GFLOP/s plain",
                ev(&a),
                a.info["nodes_pruned"],
                ta * 1e3,
                ev(&b),
                tb * 1e3,
                ev(&b) as f64 / ev(&a) as f64,
                tb / ta,
                ev(&b) as f64 / tb,
                ev(&b) as f64 * flops_per / tb / 1e9,
            );
        }
        g.finish();
    }
}

fn monte_carlo_1e5(c: &mut Criterion) {
    let s = scenario("paper.toml");
    let p = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let slots = from_name("sliding-d5", &SchedulerOptions::default())
        .expect("known")
        .schedule(&p)
        .expect("plans")
        .slots;
    let cfg = SimConfig {
        runs: 100_000,
        seed: 1,
        keep_example: false,
        keep_bands: false,
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let mut g = c.benchmark_group("monte carlo, paper K=40");
    g.sample_size(10);
    g.warm_up_time(Duration::from_secs(1));
    g.bench_function("1e5 episodes, all cores", |b| {
        b.iter(|| monte_carlo(&p, &lqr, &slots, &cfg))
    });
    g.bench_function("1e5 episodes, 1 thread", |b| {
        b.iter(|| one.install(|| monte_carlo(&p, &lqr, &slots, &cfg)))
    });
    g.finish();
    let all = median_secs(5, || drop(monte_carlo(&p, &lqr, &slots, &cfg)));
    let single = median_secs(3, || {
        drop(one.install(|| monte_carlo(&p, &lqr, &slots, &cfg)))
    });
    println!(
        "  all cores ({} threads): {:.3e} episodes/s, {:.3e} slots/s; 1 thread: {:.3e} episodes/s; \
         speed-up {:.2}x",
        rayon::current_num_threads(),
        1e5 / all,
        1e5 * p.horizon() as f64 / all,
        1e5 / single,
        single / all
    );
}

/// Exact E[J] by moment propagation against 10^4 Monte Carlo runs, n = 3 and n = 32.
fn exact_vs_sampled(c: &mut Criterion) {
    for file in ["paper.toml", "ieee33.toml"] {
        let s = scenario(file);
        let p = s.problem().expect("problem");
        let lqr = s.lqr().expect("lqr");
        let slots = from_name("round-robin", &SchedulerOptions::default())
            .expect("known")
            .schedule(&p)
            .expect("plans")
            .slots;
        let n = p.n();
        let mut g = c.benchmark_group(format!("expected cost n={n}"));
        g.sample_size(10);
        g.warm_up_time(Duration::from_secs(1));
        g.bench_function("exact moments", |b| {
            b.iter(|| {
                gridpoll::sim::expected::expected_cost(
                    &p,
                    &lqr,
                    &slots,
                    gridpoll::sim::expected::Prior::Fixed,
                )
            })
        });
        let cfg = SimConfig {
            runs: 10_000,
            seed: 1,
            keep_example: false,
            keep_bands: false,
        };
        g.bench_function("1e4 Monte Carlo runs", |b| {
            b.iter(|| monte_carlo(&p, &lqr, &slots, &cfg))
        });
        g.finish();
    }
}

criterion_group!(
    benches,
    covariance_step,
    sliding,
    monte_carlo_1e5,
    exact_vs_sampled
);
criterion_main!(benches);
