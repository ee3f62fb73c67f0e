//! Searches that resume: a branch and bound stopped at a node count (a
//! moment fixed by the test, the same on every machine) and continued from
//! its saved state ends with the same schedule, cost and bound, bit for bit,
//! as one that ran uninterrupted; every saved state brackets the optimum
//! computed by brute force; and a saved search is refused for another
//! problem.

mod common;

use common::{paper, random_problem, random_problem_with};
use gridpoll::model::problem::Problem;
use gridpoll::model::Objective;
use gridpoll::schedule::brute_force::BruteForce;
use gridpoll::schedule::optimal::resume::{SavedSearch, Session, StateSink};
use gridpoll::schedule::optimal::Optimal;
use gridpoll::schedule::{Schedule, Scheduler};
use std::sync::{Arc, Mutex};

/// Runs the search with at most `max_nodes` expanded (counted from the
/// start of the saved search it continues) and returns its schedule and
/// every state it saved, each read back from its bytes.
fn run(
    problem: &Problem,
    max_nodes: u64,
    from: Option<&SavedSearch>,
) -> (Schedule, Vec<SavedSearch>) {
    let saved: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
    let store = saved.clone();
    let sink: StateSink = Arc::new(move |v: &SavedSearch| {
        store.lock().unwrap().push(v.to_bytes());
    });
    let s = Optimal::new(max_nodes, None)
        .with_session(Session {
            save: Some(sink),
            resume: from.map(|v| Arc::new(v.clone())),
        })
        .schedule(problem)
        .expect("the search runs");
    let states = saved
        .lock()
        .unwrap()
        .iter()
        .map(|b| SavedSearch::from_bytes(b).expect("a saved state reads back"))
        .collect();
    (s, states)
}

fn brute_optimum(problem: &Problem) -> f64 {
    let s = BruteForce {
        max_nodes: u64::MAX,
    }
    .schedule(problem)
    .expect("small tree");
    problem.cost_of(&s.slots)
}

/// Stops at node counts growing by 4 until a stopped search proves its
/// optimum, resumes each stop, and compares with the uninterrupted search.
/// Returns how many stops were resumed from inside a pass (open nodes below
/// the root).
fn resumes_to_the_same_answer(problem: &Problem, label: &str, optimum: Option<f64>) -> usize {
    let (whole, _) = run(problem, u64::MAX, None);
    assert_eq!(
        whole.info["optimal"], true,
        "{label}: the whole search proves"
    );
    let cost = problem.cost_of(&whole.slots);
    if let Some(opt) = optimum {
        assert_eq!(cost, opt, "{label}: the search is brute force's optimum");
    }
    let mut inside = 0;
    let mut max_nodes = 1u64;
    loop {
        let (stopped, states) = run(problem, max_nodes, None);
        let last = states.last().expect("a stopped search saves its state");
        for v in &states {
            assert!(
                v.lower_bound() <= cost && cost <= v.incumbent_cost(),
                "{label}, {max_nodes} nodes: saved [{}, {}] does not bracket {cost}",
                v.lower_bound(),
                v.incumbent_cost()
            );
        }
        if stopped.info["optimal"] == true {
            assert!(last.finished(), "{label}: a proven search saves it");
            break;
        }
        assert_eq!(stopped.info["stopped_by"], "max_nodes", "{label}");
        assert_eq!(
            last.lower_bound(),
            stopped.lower_bound.unwrap(),
            "{label}: the last state is the stop"
        );
        if last.depth() > 0 {
            inside += 1;
        }
        // Continued to the end, and in two legs.
        let (resumed, _) = run(problem, u64::MAX, Some(last));
        let (leg, leg_states) = run(problem, 4 * max_nodes, Some(last));
        let (twice, _) = match leg_states.last() {
            Some(v) if leg.info["optimal"] != true => run(problem, u64::MAX, Some(v)),
            _ => (leg, Vec::new()),
        };
        for (how, r) in [("resumed", &resumed), ("resumed twice", &twice)] {
            let ctx = format!("{label}, stopped at {max_nodes} nodes, {how}");
            assert_eq!(r.slots, whole.slots, "{ctx}: schedule");
            assert_eq!(problem.cost_of(&r.slots).to_bits(), cost.to_bits(), "{ctx}");
            assert_eq!(r.info["optimal"], true, "{ctx}");
            assert_eq!(
                r.lower_bound.map(f64::to_bits),
                Some(cost.to_bits()),
                "{ctx}"
            );
        }
        assert!(resumed.info["resumed_at_nodes"].as_u64().is_some());
        max_nodes *= 4;
    }
    inside
}

#[test]
fn a_stopped_search_resumes_to_the_uninterrupted_optimum_and_bound() {
    let mut inside = 0;
    for seed in 0..4u64 {
        let p = random_problem(21_000 + seed, 3, 3, 8);
        let opt = brute_optimum(&p);
        inside += resumes_to_the_same_answer(&p, &format!("random seed {seed}"), Some(opt));
    }
    let p = random_problem_with(22_000, 3, 4, 7, Objective::Trace, 2, None);
    let opt = brute_optimum(&p);
    inside += resumes_to_the_same_answer(&p, "two sensors a slot", Some(opt));
    let p = paper().problem().expect("valid");
    inside += resumes_to_the_same_answer(&p, "paper K = 40", None);
    assert!(inside > 0, "some stops fell inside a pass");
}

#[test]
fn a_finished_search_resumes_to_itself_and_another_problem_is_refused() {
    let p = random_problem(23_000, 2, 3, 6);
    let (whole, states) = run(&p, u64::MAX, None);
    let done = states.last().expect("saved at the end");
    assert!(done.finished());
    let (again, _) = run(&p, u64::MAX, Some(done));
    assert_eq!(again.slots, whole.slots);
    assert_eq!(again.lower_bound, whole.lower_bound);
    assert_eq!(again.info["optimal"], true);
    let other = random_problem(23_001, 2, 3, 6);
    assert!(!done.matches(&other));
    let err = Optimal::new(u64::MAX, None)
        .with_session(Session {
            save: None,
            resume: Some(Arc::new(done.clone())),
        })
        .schedule(&other)
        .expect_err("another problem");
    assert!(err.to_string().contains("another problem"), "{err}");
}
