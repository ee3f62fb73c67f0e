//! Core benchmarks: one covariance step (n = 3, n = 33), the sliding window
//! on the paper scenario (d = 5, d = 10), and 10^5 closed-loop Monte Carlo
//! episodes on all cores. Throughput and flop counts are printed beside the
//! criterion timings so the distance to the machine's limit is visible.
//!
//! `cargo bench --bench core`

use criterion::{criterion_group, criterion_main, Criterion};
use gridpoll::kalman::CovWorkspace;
use gridpoll::scenario::Scenario;
use gridpoll::schedule::{from_name, SchedulerOptions};
use gridpoll::simulate::{monte_carlo, SimConfig};
use std::path::Path;
use std::time::Instant;

fn scenario(name: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name),
    )
    .expect("valid")
}

/// Flops of one predict (2n³ + n²) plus one scalar Joseph row update (≈ 6n²).
fn flops(n: usize) -> f64 {
    let n = n as f64;
    2.0 * n * n * n + n * n + 6.0 * n * n
}

fn covariance_step(c: &mut Criterion) {
    for file in ["paper.toml", "ieee33.toml"] {
        let s = scenario(file);
        let p = s.problem().expect("problem");
        let n = p.n();
        let mut ws = CovWorkspace::new(n);
        let prev = p.initial_state();
        let mut out = vec![0.0; prev.len()];
        c.bench_function(&format!("covariance step n={n}"), |b| {
            b.iter(|| p.step(&mut ws, 0, std::hint::black_box(&prev), &[0], &mut out))
        });
        let reps = 200_000 / (n * n);
        let t = Instant::now();
        for _ in 0..reps {
            p.step(&mut ws, 0, &prev, &[0], &mut out);
        }
        let per = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "  n={n}: {:.3e} covariance updates/s, {:.0} flops/update, {:.2} GFLOP/s",
            1.0 / per,
            flops(n),
            flops(n) / per / 1e9
        );
    }
}

fn sliding(c: &mut Criterion) {
    let s = scenario("paper.toml");
    let p = s.problem().expect("problem");
    let mut g = c.benchmark_group("sliding window, paper K=40");
    g.sample_size(10);
    for d in [5usize, 10] {
        let sched =
            from_name(&format!("sliding-d{d}"), &SchedulerOptions::default()).expect("known");
        g.bench_function(format!("d={d}"), |b| {
            b.iter(|| sched.schedule(&p).expect("plans"))
        });
        let r = sched.schedule(&p).expect("plans");
        println!(
            "  d={d}: {} covariance evaluations",
            r.info["covariance_evaluations"]
        );
    }
    g.finish();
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
    let mut g = c.benchmark_group("monte carlo, paper K=40");
    g.sample_size(10);
    g.bench_function("1e5 episodes, all cores", |b| {
        b.iter(|| monte_carlo(&p, &lqr, &slots, &cfg))
    });
    g.finish();
    let t = Instant::now();
    monte_carlo(&p, &lqr, &slots, &cfg);
    println!(
        "  {:.3e} episodes/s ({} threads)",
        1e5 / t.elapsed().as_secs_f64(),
        rayon::current_num_threads()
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
        g.bench_function("exact moments", |b| {
            b.iter(|| {
                gridpoll::expected::expected_cost(
                    &p,
                    &lqr,
                    &slots,
                    gridpoll::expected::Prior::Fixed,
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
