//! Solver trouble gives a clear error and no bound — Clarabel
//! stopped by its iteration or time limit, NaN in the model, NaN weights
//! reaching the rounding — through the library and through the binary
//! (non-zero exit, one message, no schedule printed); and the trouble
//! Clarabel meets without iterative refinement is caught by the second
//! attempt of `Refinement::Fallback`.

mod common;

use gridpoll::model::problem::Problem;
use gridpoll::relax::solvers;
use gridpoll::relax::spec::{Refinement, RelaxSpec, SolveSettings, Solver};
use gridpoll::relax::RelaxError;
use gridpoll::schedule::relaxed::{Relaxed, Rounding};
use gridpoll::schedule::{from_name, SchedulerOptions};
use std::process::Command;

fn clarabel(max_iter: u32, time_limit: Option<f64>) -> SolveSettings {
    SolveSettings {
        solver: Solver::Clarabel,
        max_iter,
        time_limit,
        ..SolveSettings::default()
    }
}

#[test]
fn clarabel_stopped_by_its_iteration_limit_is_an_error_without_a_bound() {
    let p = common::random_problem_scaled(7, 4, 4, 8);
    let spec = RelaxSpec::whole(&p);
    // Sanity: solvable with the default limit.
    solvers::solve(&p, &spec, &clarabel(200, None)).expect("solves");
    match solvers::solve(&p, &spec, &clarabel(2, None)) {
        Err(e @ RelaxError::Solver { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("MaxIterations"), "{msg}");
            assert!(msg.contains("no lower bound is reported"), "{msg}");
        }
        other => panic!("expected a solver error, got {other:?}"),
    }
}

#[test]
fn clarabel_stopped_by_its_time_limit_is_an_error_through_the_scheduler() {
    let p = common::random_problem_scaled(8, 6, 6, 20);
    match solvers::solve(&p, &RelaxSpec::whole(&p), &clarabel(200, Some(1e-6))) {
        Err(e @ RelaxError::Solver { .. }) => {
            assert!(e.to_string().contains("MaxTime"), "{e}");
        }
        other => panic!("expected MaxTime, got {other:?}"),
    }
    let opts = SchedulerOptions {
        time_limit: Some(1e-6),
        ..SchedulerOptions::default()
    };
    let err = from_name("relaxed-sdp", &opts)
        .and_then(|s| s.schedule(&p))
        .expect_err("no schedule from an unsolved SDP");
    assert!(err.to_string().contains("no lower bound"), "{err}");
}

fn with_nan_in_a(p: &Problem) -> Problem {
    let mut model = p.model.clone();
    model.a[(0, 1)] = f64::NAN;
    Problem::new(
        model,
        p.objective.clone(),
        1,
        p.round_robin_order.clone(),
        None,
    )
    .unwrap()
}

#[test]
fn nan_in_the_model_is_an_error_for_both_solvers() {
    let p = with_nan_in_a(&common::random_problem(9, 3, 3, 4));
    for solver in [Solver::Clarabel, Solver::FirstOrder] {
        let st = SolveSettings {
            solver,
            ..SolveSettings::default()
        };
        let r = solvers::solve(&p, &RelaxSpec::whole(&p), &st);
        assert!(r.is_err(), "{solver:?}: solved a NaN model: {r:?}");
    }
    for name in ["relaxed-sdp", "relaxed-fo"] {
        let err = from_name(name, &SchedulerOptions::default())
            .and_then(|s| s.schedule(&p))
            .expect_err("NaN model");
        assert!(
            err.to_string().contains("not finite")
                || err.to_string().contains("non-finite")
                || err.to_string().contains("positive definite"),
            "{name}: {err}"
        );
    }
}

#[test]
fn nan_weights_never_reach_the_rounding() {
    let p = common::random_problem(10, 2, 3, 4);
    let sched = Relaxed::new(Rounding::Best, true, &SchedulerOptions::default());
    let st = sched.settings();
    let mut relax = solvers::solve(&p, &RelaxSpec::whole(&p), &st).expect("solves");
    // The undamaged relaxation rounds fine.
    sched.round_and_certify(&p, &relax, &st).expect("rounds");
    relax.weights[1][2] = f64::NAN;
    let err = sched
        .round_and_certify(&p, &relax, &st)
        .expect_err("NaN weight");
    assert!(err.to_string().contains("NaN"), "{err}");
    relax.weights[1][2] = 0.5;
    relax.primal_objective = f64::NAN;
    assert!(sched.round_and_certify(&p, &relax, &st).is_err());
}

#[test]
fn the_binary_exits_non_zero_without_a_bound_when_clarabel_stops_early() {
    let out = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "schedule",
            "scenarios/paper.toml",
            "--scheduler",
            "relaxed-sdp",
            "--time-limit",
            "0.000001",
            "--json",
        ])
        .current_dir(common::root())
        .output()
        .expect("binary runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    assert!(out.stdout.is_empty(), "printed a schedule on failure");
    assert!(err.contains("MaxTime"), "{err}");
    assert!(err.contains("no lower bound"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one-line message: {err}");
}

/// The one problem of a scan (47 random problems, `n` 2–10, `K` 5–40, and
/// 920 smaller ones) on which Clarabel without iterative refinement stops
/// with `NumericalError` (at iteration 4, whatever the thread count). If a
/// Clarabel or faer update makes it solve, the first assertion says so and
/// a new witness is needed for the second half.
#[test]
fn the_fallback_solves_again_with_refinement_where_clarabel_fails_without() {
    let p = common::random_problem_scaled(107, 9, 4, 40);
    let spec = RelaxSpec::whole(&p);
    let with = |refinement| SolveSettings {
        solver: Solver::Clarabel,
        refinement,
        ..SolveSettings::default()
    };
    let first = match solvers::solve(&p, &spec, &with(Refinement::Never)) {
        Err(e @ RelaxError::Solver { .. }) => {
            assert!(e.to_string().contains("NumericalError"), "{e}");
            match e {
                RelaxError::Solver { iterations, .. } => iterations,
                _ => unreachable!("matched above"),
            }
        }
        other => panic!("expected NumericalError without refinement, got {other:?}"),
    };
    let r = solvers::solve(&p, &spec, &with(Refinement::Fallback)).expect("the retry solves it");
    assert_eq!(r.status, "Solved");
    // Both attempts are counted.
    assert!(r.iterations > first, "{} ≤ {first}", r.iterations);
    // Its certificate is valid and useful: below the first-order method's
    // objective at its final weights — a feasible value of the same
    // relaxation, so an upper bound on its optimum (1e-12: that value is
    // evaluated in floating point) — and not far below it. On a problem this
    // ill-conditioned Clarabel's 1e-8 tolerances leave its certificate
    // 4.2e-6 (relative) below that value (measured; 3.1e-6 below the
    // first-order bound itself), so 1e-5 is the check.
    let fo_settings = SolveSettings {
        solver: Solver::FirstOrder,
        ..SolveSettings::default()
    };
    let fo = solvers::solve(&p, &spec, &fo_settings).expect("first-order");
    let rr: Vec<Vec<usize>> = (0..p.horizon()).map(|k| vec![k % p.n_sensors()]).collect();
    let b = r.certified_bound(&p, &rr).expect("certificate").bound;
    let f = fo.primal_objective;
    assert!(b <= f * (1.0 + 1e-12), "Clarabel bound {b} > feasible {f}");
    assert!(f - b <= 1e-5 * f, "Clarabel bound {b} far below {f}");
}
