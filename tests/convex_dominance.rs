//! Convex-combination dominance (Vitus et al.) inside the branch and bound:
//! with it on, the search still returns brute force's schedule bit for bit
//! (alone with the incumbent, and with every other rule), it does prune
//! nodes the pairwise test keeps, and its counters do not depend on the
//! number of threads.

mod common;

use common::{
    paper, random_diagonal_problem, random_problem, random_problem_with, random_psd_of_rank,
};
use gridpoll::model::problem::Problem;
use gridpoll::model::Objective;
use gridpoll::schedule::brute_force::BruteForce;
use gridpoll::schedule::optimal::{Optimal, Rules};
use gridpoll::schedule::{Schedule, Scheduler};

fn brute(problem: &Problem) -> Schedule {
    BruteForce {
        max_nodes: u64::MAX,
    }
    .schedule(problem)
    .expect("small tree")
}

fn rule_sets() -> Vec<(&'static str, Rules)> {
    vec![
        (
            "pairwise+convex+incumbent",
            Rules {
                dominance: true,
                convex_dominance: true,
                seed_incumbent: true,
                ..Rules::none()
            },
        ),
        (
            "pairwise+convex, no incumbent",
            Rules {
                dominance: true,
                convex_dominance: true,
                ..Rules::none()
            },
        ),
        (
            "default+convex",
            Rules {
                convex_dominance: true,
                ..Rules::default()
            },
        ),
    ]
}

/// Checks every rule set against brute force; returns the nodes the convex
/// test pruned over all of them.
fn assert_same(problem: &Problem, label: &str) -> u64 {
    let b = brute(problem);
    let bc = problem.cost_of(&b.slots);
    let mut pruned = 0;
    for (name, rules) in rule_sets() {
        let o = Optimal::new(u64::MAX, None)
            .with_rules(rules)
            .schedule(problem)
            .expect("search runs");
        assert_eq!(o.slots, b.slots, "{label}, {name}: sequence differs");
        assert_eq!(
            problem.cost_of(&o.slots).to_bits(),
            bc.to_bits(),
            "{label}, {name}: cost differs"
        );
        assert_eq!(o.info["optimal"], true, "{label}, {name}");
        if let Some(v) = o.info.get("nodes_pruned_convex") {
            pruned += v.as_u64().expect("a count");
        }
    }
    pruned
}

#[test]
fn convex_dominance_equals_brute_force_and_prunes_beyond_the_pairwise_test() {
    let mut pruned = 0;
    for seed in 0..12u64 {
        let n = 1 + (seed % 3) as usize;
        let sensors = 2 + (seed % 2) as usize;
        let k = 4 + (seed % 4) as usize;
        let p = random_problem(1000 + seed, n, sensors, k);
        pruned += assert_same(&p, &format!("coupled seed {seed}"));
    }
    for seed in 0..12u64 {
        let k = 6 + (seed % 3) as usize;
        let p = random_diagonal_problem(10_000 + seed, 3, k);
        pruned += assert_same(&p, &format!("diagonal seed {seed}"));
    }
    for seed in 0..6u64 {
        let n = 2 + (seed % 2) as usize;
        let k = 5 + (seed % 3) as usize;
        let w = random_psd_of_rank(seed, n, 1 + (seed % 2) as usize);
        let p = random_problem_with(2000 + seed, n, 3, k, Objective::Weighted(w), 1, None);
        pruned += assert_same(&p, &format!("weighted seed {seed}"));
        let p = random_problem_with(4000 + seed, 3, 3, k, Objective::Trace, 2, None);
        pruned += assert_same(&p, &format!("s = 2 seed {seed}"));
    }
    for k in [6, 9] {
        let mut sc = paper();
        sc.model.horizon = k;
        pruned += assert_same(&sc.problem().expect("valid"), &format!("paper K = {k}"));
    }
    // Without this the rule could be inert and every check above pass.
    assert!(pruned > 0, "the convex test never pruned a node");
}

#[test]
fn convex_dominance_counters_do_not_depend_on_the_thread_count() {
    let mut sc = paper();
    sc.model.horizon = 12;
    let p = sc.problem().expect("valid");
    let rules = Rules {
        convex_dominance: true,
        ..Rules::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a pool");
        pool.install(|| {
            Optimal::new(u64::MAX, None)
                .with_rules(rules.clone())
                .schedule(&p)
                .expect("search runs")
        })
    };
    let one = run(1);
    for t in [2, 4] {
        let other = run(t);
        assert_eq!(other.slots, one.slots, "{t} threads");
        for key in [
            "nodes_pruned_convex",
            "convex_tests",
            "nodes_expanded",
            "nodes_pruned_dominance",
        ] {
            assert_eq!(other.info[key], one.info[key], "{key} with {t} threads");
        }
    }
}
