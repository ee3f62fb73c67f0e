//! Nodes and time of the branch and bound against the horizon `K` on the
//! paper scenario (a benchmark, not a timed test). Run with
//! `cargo bench --bench optimal` (horizons `GRIDPOLL_BENCH_K=10,20,30,40` by
//! default); the nodes expanded of each `K` are printed beside criterion's
//! timing, with the nodes generated per second (each generated node is one
//! covariance step, see `benches/core.rs` for its flops). `K = 40` is the
//! paper's exact optimum: ten samples of one solve each (flat sampling).

use criterion::{criterion_group, criterion_main, Criterion, SamplingMode};
use gridpoll::scenario::Scenario;
use gridpoll::schedule::optimal::Optimal;
use gridpoll::schedule::Scheduler;
use std::path::Path;
use std::time::Duration;

fn paper_with_horizon(k: usize) -> gridpoll::model::problem::Problem {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper.toml");
    let mut sc = Scenario::load(&path).expect("paper scenario is valid");
    sc.model.horizon = k;
    sc.problem().expect("paper problem is valid")
}

fn horizons(c: &mut Criterion) {
    let ks: Vec<usize> = std::env::var("GRIDPOLL_BENCH_K")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![10, 20, 30, 40]);
    let mut group = c.benchmark_group("optimal_paper");
    group.sample_size(10);
    group.sampling_mode(SamplingMode::Flat);
    group.warm_up_time(Duration::from_secs(1));
    for k in ks {
        let problem = paper_with_horizon(k);
        let solver = Optimal::new(u64::MAX, None);
        let s = solver.schedule(&problem).expect("solves");
        println!(
            "K = {k}: nodes expanded {}, generated {}, pruned bound {}, pruned dominance {}, \
             largest level {}, optimal {}, cost {:.6}, {:.3} s, {:.3e} nodes generated/s",
            s.info["nodes_expanded"],
            s.info["nodes_generated"],
            s.info["nodes_pruned_bound"],
            s.info["nodes_pruned_dominance"],
            s.info["max_level_size"],
            s.info["optimal"],
            problem.cost_of(&s.slots),
            s.info["search_seconds"].as_f64().unwrap_or(f64::NAN),
            s.info["nodes_generated"].as_f64().unwrap_or(f64::NAN)
                / s.info["search_seconds"].as_f64().unwrap_or(f64::NAN),
        );
        group.bench_function(format!("K={k}"), |b| {
            b.iter(|| solver.schedule(&problem).expect("solves"))
        });
    }
    group.finish();
}

criterion_group!(benches, horizons);
criterion_main!(benches);
