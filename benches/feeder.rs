//! Feeder-scale benchmarks: loading a scenario that names its
//! MATPOWER case, the greedy on case141 (n = 140, 20 meters, K = 96) beside a
//! greedy that evaluates every candidate in full (the algorithm before the
//! shared prediction and the trace-reduction scores), the greedy on
//! case533mt_lo (n = 532, 50 meters), the exact E[J] on case141 with the
//! structured and the dense moment propagation side by side, one warm-started
//! AC power flow (the per-slot truth of the closed loop that builds on this)
//! and 1 000 Monte Carlo runs on case141.
//!
//! `cargo bench --bench feeder` (criterion medians in
//! `target/criterion/feeder*/*/new/estimates.json`).

use criterion::{criterion_group, criterion_main, Criterion};
use gridpoll::feeder::AcPowerFlow;
use gridpoll::model::kalman::CovWorkspace;
use gridpoll::model::problem::{Problem, Selection};
use gridpoll::scenario::Scenario;
use gridpoll::schedule::{greedy::Greedy, Scheduler};
use gridpoll::sim::closed_loop::{monte_carlo, SimConfig};
use std::path::Path;
use std::time::Duration;

fn path(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"))
}

fn scenario(name: &str) -> Scenario {
    Scenario::load(&path(name)).expect("valid")
}

/// The greedy as defined, every candidate's full step from the previous
/// posterior (prediction included): the reference the fast greedy is
/// tested against, and what it replaced.
fn full_evaluation_greedy(problem: &Problem) -> Vec<Selection> {
    let mut ws = CovWorkspace::with_dense_predict(problem.n());
    let mut p = problem.initial_state();
    let mut cand = vec![0.0; p.len()];
    let mut best_p = vec![0.0; p.len()];
    let mut out = Vec::with_capacity(problem.horizon());
    for k in 0..problem.horizon() {
        let mut best: Option<(f64, usize)> = None;
        for (c, sel) in problem.choices(k).iter().enumerate() {
            let cost = problem.step(&mut ws, k, &p, sel, &mut cand);
            if best.is_none_or(|(b, _)| cost < b) {
                best = Some((cost, c));
                best_p.copy_from_slice(&cand);
            }
        }
        out.push(problem.choices(k)[best.expect("a choice").1].clone());
        std::mem::swap(&mut p, &mut best_p);
    }
    out
}

fn load(c: &mut Criterion) {
    let mut g = c.benchmark_group("feeder load");
    g.sample_size(10);
    for name in ["case141", "case533mt_lo"] {
        g.bench_function(name, |b| b.iter(|| scenario(name)));
    }
    g.finish();
}

fn greedy(c: &mut Criterion) {
    let p141 = scenario("case141").problem().expect("plannable");
    let p533 = scenario("case533mt_lo").problem().expect("plannable");
    assert_eq!(
        Greedy.schedule(&p141).expect("plans").slots,
        full_evaluation_greedy(&p141),
        "the benchmark compares equal schedules"
    );
    let mut g = c.benchmark_group("feeder greedy");
    g.sample_size(10);
    g.warm_up_time(Duration::from_secs(1));
    g.bench_function("case141", |b| b.iter(|| Greedy.schedule(&p141)));
    g.bench_function("case141 full evaluation", |b| {
        b.iter(|| full_evaluation_greedy(&p141))
    });
    g.bench_function("case533mt_lo", |b| b.iter(|| Greedy.schedule(&p533)));
    g.finish();
}

fn exact_and_sampled(c: &mut Criterion) {
    let s = scenario("case141");
    let p = s.problem().expect("plannable");
    let lqr = s.lqr().expect("lqr");
    let slots = Greedy.schedule(&p).expect("plans").slots;
    // A perturbation far below rounding sends the moments down the dense path.
    let mut dense = p.clone();
    dense.model.a[(1, 0)] = 1e-300;
    let mut g = c.benchmark_group("feeder case141");
    g.sample_size(10);
    g.warm_up_time(Duration::from_secs(1));
    g.bench_function("exact E[J], A = rho I", |b| {
        b.iter(|| {
            gridpoll::sim::expected::expected_cost(
                &p,
                &lqr,
                &slots,
                gridpoll::sim::expected::Prior::Fixed,
            )
        })
    });
    g.bench_function("exact E[J], dense", |b| {
        b.iter(|| {
            gridpoll::sim::expected::expected_cost(
                &dense,
                &lqr,
                &slots,
                gridpoll::sim::expected::Prior::Fixed,
            )
        })
    });
    let cfg = SimConfig {
        runs: 1000,
        seed: 1,
        keep_example: false,
        keep_bands: false,
    };
    g.bench_function("1e3 Monte Carlo runs", |b| {
        b.iter(|| monte_carlo(&p, &lqr, &slots, &cfg))
    });
    // One warm-started AC solve after a 1 % change of every load.
    let info = s.feeder.as_ref().expect("a named feeder");
    let f = &info.feeder;
    let mut pf = AcPowerFlow::new(f);
    let (p0, q0) = (f.p_load_pu.clone(), f.q_load_pu.clone());
    let p1: Vec<f64> = p0.iter().map(|v| v * 1.01).collect();
    let q1: Vec<f64> = q0.iter().map(|v| v * 1.01).collect();
    assert!(pf.solve(&p0, &q0).converged);
    let mut flip = false;
    g.bench_function("AC power flow, warm start", |b| {
        b.iter(|| {
            flip = !flip;
            let r = if flip {
                pf.solve(&p1, &q1)
            } else {
                pf.solve(&p0, &q0)
            };
            assert!(r.converged);
            r.sweeps
        })
    });
    g.finish();
}

criterion_group!(benches, load, greedy, exact_and_sampled);
criterion_main!(benches);
