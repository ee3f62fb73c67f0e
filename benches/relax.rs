//! Criterion benchmark of the relaxation's solve (build + solve, no
//! rounding), Clarabel's SDP against the first-order method on the same
//! relaxation: the paper scenario at K = 40, a random n = N = 10 system at
//! K = 40, and (first-order only) a random n = N = 33 system at K = 40.
//!
//! ```text
//! CARGO_TARGET_DIR=… cargo bench --bench relax
//! ```
//!
//! Clarabel at n = N = 33 is far too heavy for criterion's repetitions; it
//! is measured once by `examples/relax_scaling.rs` (`sdp 33 40`).

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use gridpoll::relax::solvers::solve;
use gridpoll::relax::spec::{RelaxSpec, SolveSettings, Solver};
use std::hint::black_box;
use std::time::Duration;

fn sdp_solve(c: &mut Criterion) {
    let paper = common::paper().problem().expect("paper problem");
    let random10 = common::random_problem_scaled(33, 10, 10, 40);
    let random33 = common::random_problem_scaled(33, 33, 33, 40);
    let mut group = c.benchmark_group("relax_solve");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    let cases = [
        ("paper_K40", &paper, Solver::Clarabel),
        ("paper_K40", &paper, Solver::FirstOrder),
        ("random_n10_N10_K40", &random10, Solver::Clarabel),
        ("random_n10_N10_K40", &random10, Solver::FirstOrder),
        ("random_n33_N33_K40", &random33, Solver::FirstOrder),
    ];
    for (name, problem, solver) in cases {
        let spec = RelaxSpec::whole(problem);
        let settings = SolveSettings {
            solver,
            ..SolveSettings::default()
        };
        let tag = match solver {
            Solver::FirstOrder => "fo",
            _ => "clarabel",
        };
        group.bench_function(format!("{name}/{tag}"), |b| {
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
