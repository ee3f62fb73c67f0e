//! Criterion benchmark of the relaxation's SDP solve (build + Clarabel
//! solve, no rounding): the paper scenario at K = 40 and a random
//! n = N = 10 system at K = 40.
//!
//! ```text
//! CARGO_TARGET_DIR=… cargo bench --bench relax
//! ```
//!
//! The n = N = 33 case is far too heavy for criterion's repetitions; it is
//! measured once per horizon by `examples/relax_scaling.rs`.

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use gridpoll::relax::sdp::{solve, RelaxSpec, SolveSettings};
use std::hint::black_box;
use std::time::Duration;

fn sdp_solve(c: &mut Criterion) {
    let paper = common::paper().problem().expect("paper problem");
    let random10 = common::random_problem_scaled(10, 10, 10, 40);
    let mut group = c.benchmark_group("relax_sdp");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(30));
    for (name, problem) in [("paper_K40", &paper), ("random_n10_N10_K40", &random10)] {
        let spec = RelaxSpec::whole(problem);
        let settings = SolveSettings::default();
        group.bench_function(name, |b| {
            b.iter(|| {
                let r = solve(problem, &spec, &settings).expect("solved");
                black_box(r.primal_objective)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, sdp_solve);
criterion_main!(benches);
