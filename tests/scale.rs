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

/// The relaxation's memory is `8·K·(N + 3)·n²` bytes: 96·53·532²·8 ≈ 1.2e10
/// at case533, over the 4 GiB limit; the message carries the sizes.
#[test]
fn relaxed_refuses_case533_with_its_memory() {
    let p = case533();
    assert_eq!((p.n(), p.n_sensors(), p.horizon()), (532, 50, 96));
    let expected = 8u64 * 96 * 53 * 532 * 532;
    for name in ["relaxed", "relaxed-fo-argmax", "relaxed-polish"] {
        let why = refusal(&p, name);
        assert!(why.contains("n = 532") && why.contains("N = 50"), "{why}");
        assert!(
            why.contains(&gridpoll::util::text::fmt_count(expected)),
            "{name}: {why}"
        );
    }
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
            "relaxed",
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
    let stopped = polish::polish_until(&p, start.clone(), 10, Some(std::time::Instant::now()));
    assert!(stopped.stopped);
    assert_eq!(stopped.slots, start);
    assert_eq!(stopped.cost, cost);
    assert_eq!(stopped.replaces + stopped.swaps, 0);
    let free = polish::polish_until(&p, start.clone(), 10, None);
    let plain = polish::polish(&p, start, 10);
    assert!(!free.stopped);
    assert_eq!(free.slots, plain.slots);
    assert!(free.cost < cost, "{} vs {cost}", free.cost);
}
