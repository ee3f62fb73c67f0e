//! The schedulers of `src/schedule` at feeder sizes: each refuses up front,
//! with the numbers, what it cannot do within its limits (n = 532 states,
//! N = 50 meters, K = 96 of `scenarios/case533mt_lo.toml`), and the polish
//! that `relaxed` runs after its solve stops at its deadline.

mod common;

use gridpoll::model::problem::Problem;
use gridpoll::relax::polish;
use gridpoll::scenario::Scenario;
use gridpoll::schedule::{from_name, ScheduleError, SchedulerOptions};
use std::process::Command;

fn case533() -> Problem {
    Scenario::load(&common::root().join("scenarios/case533mt_lo.toml"))
        .expect("the committed feeder scenario is valid")
        .problem()
        .expect("it builds a problem")
}

fn refusal(p: &Problem, name: &str) -> String {
    let opts = SchedulerOptions {
        time_limit: Some(5.0),
        ..SchedulerOptions::default()
    };
    match from_name(name, &opts).expect("known").schedule(p) {
        Err(ScheduleError::TooLarge(why)) => why,
        Err(e) => panic!("{name}: expected a size refusal, got {e}"),
        Ok(_) => panic!("{name}: planned a problem it should refuse"),
    }
}

/// The interior-point relaxation's memory is `8·K·(N + 3)·n²` bytes:
/// 96·53·532²·8 ≈ 1.2e10 at case533, over the 4 GiB limit; the message
/// carries the sizes. The first-order relaxation takes the low-rank path
/// there (`A = I`, 50 rows ≤ n / 2), `8·K·(3n² + 3nR)` bytes = 0.71 GB, and
/// is refused only where that passes the limit too: at K = 600, 4.5e9.
#[test]
fn relaxed_refuses_case533_with_the_memory_of_its_path() {
    let p = case533();
    assert_eq!((p.n(), p.n_sensors(), p.horizon()), (532, 50, 96));
    let expected = 8u64 * 96 * 53 * 532 * 532;
    for name in ["relaxed-sdp", "relaxed-sdp-argmax", "relaxed-sdp-polish"] {
        let why = refusal(&p, name);
        assert!(why.contains("n = 532") && why.contains("N = 50"), "{why}");
        assert!(
            why.contains(&gridpoll::util::text::fmt_count(expected)),
            "{name}: {why}"
        );
    }
    let low = |k: u64| 8 * k * (3 * 532 * 532 + 3 * 532 * 50);
    assert!(low(96) < 4 << 30 && low(600) > 4 << 30);
    use gridpoll::relax::spec::Solver;
    use gridpoll::schedule::relaxed::{Relaxed, Rounding};
    let opts = SchedulerOptions::default();
    for r in [
        Relaxed::default_choice(&opts),
        Relaxed::with_solver(Rounding::Argmax, false, Solver::FirstOrder, &opts),
    ] {
        assert_eq!(r.refusal(&p), None, "case533 at K = 96");
    }
    let mut s = Scenario::load(&common::root().join("scenarios/case533mt_lo.toml")).expect("valid");
    s.model.horizon = 600;
    let long = s.problem().expect("a problem at K = 600");
    let why = refusal(&long, "relaxed");
    assert!(
        why.contains("R = 50 rows") && why.contains("K = 600"),
        "{why}"
    );
    assert!(
        why.contains(&gridpoll::util::text::fmt_count(low(600))),
        "{why}"
    );
}

/// Optimal's level of a thousand expanded nodes and sliding-d2's worst case
/// (96·(50 + 50²) steps of an n = 532 covariance) are refused at once.
#[test]
fn optimal_and_sliding_refuse_case533_up_front() {
    let p = case533();
    let why = refusal(&p, "optimal");
    assert!(why.contains("n = 532") && why.contains("GiB"), "{why}");
    let why = refusal(&p, "sliding-d2");
    assert!(
        why.contains("sliding-d2") && why.contains("2500 leaves"),
        "{why}"
    );
}

/// With a dense `A` the sliding window's worst case is counted in flops:
/// n = 400, N = 10, K = 96, d = 3 is 96·(10 + 100 + 1000) ≈ 1.1e5 steps of
/// about 3·400³ = 1.9e8 flops, 2e13 in all, over the 1e13 limit (its tree,
/// 1000 leaves of 400² doubles, fits in memory).
#[test]
fn sliding_counts_the_worst_case_work_of_a_dense_model() {
    let p = common::random_problem(7, 400, 10, 96);
    let why = refusal(&p, "sliding-d3");
    let steps = 96.0 * (10.0 + 100.0 + 1000.0);
    assert!(
        why.contains(&format!("{steps:.1e} covariance steps")),
        "{why}"
    );
    assert!(why.contains("n = 400"), "{why}");
}

/// On the command line a refusal is one line on stderr, exit 2, no output.
#[test]
fn a_refusal_is_one_line_and_exit_2() {
    let o = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "schedule",
            "scenarios/case533mt_lo.toml",
            "--scheduler",
            "relaxed-sdp",
            "--time-limit",
            "10",
        ])
        .current_dir(common::root())
        .output()
        .expect("binary runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("relaxed") && err.contains("GiB"), "{err}");
    assert!(o.stdout.is_empty());
}

/// A deadline already past stops the polish before its first move: the
/// schedule comes back unchanged, at its own cost, marked stopped; without
/// one the same start is improved (round-robin on the paper is not a local
/// optimum) and not marked.
#[test]
fn the_polish_stops_at_its_deadline_with_the_schedule_it_has() {
    let p = common::paper().problem().expect("valid");
    let start: Vec<Vec<usize>> = (0..p.horizon()).map(|k| vec![k % p.n_sensors()]).collect();
    let cost = p.cost_of(&start);
    let stopped =
        polish::polish_until(&p, start.clone(), 10, Some(std::time::Instant::now()), None);
    assert!(stopped.stopped);
    assert_eq!(stopped.slots, start);
    assert_eq!(stopped.cost, cost);
    assert_eq!(stopped.replaces + stopped.swaps, 0);
    let free = polish::polish_until(&p, start.clone(), 10, None, None);
    let plain = polish::polish(&p, start, 10);
    assert!(!free.stopped && !free.out_of_steps);
    assert_eq!(free.slots, plain.slots);
    assert!(free.cost < cost, "{} vs {cost}", free.cost);
}

/// A step budget ends the polish before the first move past it, with a
/// schedule no worse than its start: the start's own evaluation costs K
/// steps and a move at most 2K (its evaluation and, when taken, the
/// refresh), which bounds the overshoot. A budget above the unbounded run's
/// steps never binds, so that run comes back unchanged.
#[test]
fn the_polish_stops_at_its_step_budget_and_counts_it() {
    let p = common::paper().problem().expect("valid");
    let start: Vec<Vec<usize>> = (0..p.horizon()).map(|k| vec![k % p.n_sensors()]).collect();
    let cost = p.cost_of(&start);
    let free = polish::polish_until(&p, start.clone(), 100, None, None);
    assert!(!free.out_of_steps && free.passes > 1, "{free:?}");
    for budget in [1, 100, free.steps / 2] {
        let cut = polish::polish_until(&p, start.clone(), 100, None, Some(budget));
        assert!(cut.out_of_steps && !cut.stopped, "budget {budget}");
        let k = p.horizon() as u64;
        assert!(
            cut.steps >= budget && cut.steps <= budget.max(k) + 2 * k,
            "{cut:?}"
        );
        assert!(cut.cost <= cost);
        // Deterministic: the same budget gives the same schedule.
        let again = polish::polish_until(&p, start.clone(), 100, None, Some(budget));
        assert_eq!(again.slots, cut.slots);
    }
    let whole = polish::polish_until(&p, start, 100, None, Some(free.steps + 1));
    assert!(!whole.out_of_steps);
    assert_eq!(whole.slots, free.slots);
}
