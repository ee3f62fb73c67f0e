//! The sliding window against its definition (§III-B-3), written here
//! apart from `SlidingWindow`: per window, every sequence enumerated from
//! the committed state, the cheapest one's first selection applied. For
//! 1 < d < K (d = K is brute force and d = 1 greedy in tests/core.rs) on
//! random problems: s = 1 and 2; trace, weighted and lqg; outages; packet
//! loss; each case also showing that pruning cut something. And the pruned
//! search (bounds from the root, bounds carried over from earlier windows,
//! dominance, children visited by cost) against the plain search that
//! evaluates every node of every window: the same schedule and the same
//! cost bit for bit, on random problems of every kind the pruning treats
//! differently, and on the paper at window d = 10.

mod common;

use common::{paper, random_model, random_problem_with};
use gridpoll::model::events::Timeline;
use gridpoll::model::kalman::CovWorkspace;
use gridpoll::model::lqr;
use gridpoll::model::problem::{Problem, Selection};
use gridpoll::model::Objective;
use gridpoll::schedule::sliding_window::SlidingWindow;
use gridpoll::schedule::{Schedule, Scheduler};

/// Counters of a pruned run, for the checks that pruning did something.
#[derive(Default, Debug)]
struct Cuts {
    pruned: u64,
    dominated: u64,
    saved: u64,
}

/// Runs both searches, asserts they agree exactly, returns what pruning cut.
fn assert_same_as_plain(problem: &Problem, d: usize, what: &str) -> Cuts {
    let plain = SlidingWindow::new(d, u64::MAX)
        .expect("d >= 1")
        .plain()
        .schedule(problem)
        .expect("plans");
    let pruned = SlidingWindow::new(d, u64::MAX)
        .expect("d >= 1")
        .schedule(problem)
        .expect("plans");
    assert_eq!(pruned.slots, plain.slots, "{what}, d = {d}");
    assert_eq!(
        problem.cost_of(&pruned.slots).to_bits(),
        problem.cost_of(&plain.slots).to_bits(),
        "{what}, d = {d}"
    );
    let count = |s: &Schedule, key: &str| s.info[key].as_u64().expect("a counter");
    let (a, b) = (
        count(&pruned, "covariance_evaluations"),
        count(&plain, "covariance_evaluations"),
    );
    assert!(
        a <= b,
        "{what}, d = {d}: pruned {a} > plain {b} evaluations"
    );
    assert_eq!(
        count(&plain, "nodes_pruned"),
        0,
        "{what}: plain cuts nothing"
    );
    assert_eq!(
        count(&plain, "nodes_dominated"),
        0,
        "{what}: plain cuts nothing"
    );
    Cuts {
        pruned: count(&pruned, "nodes_pruned"),
        dominated: count(&pruned, "nodes_dominated"),
        saved: b - a,
    }
}

/// The paper's sliding window from its definition (§III-B-3), written apart
/// from `SlidingWindow`: at every slot `t`, enumerate every sequence of the
/// window `t .. min(t + d, K)` from the committed state, sum its slot costs
/// from the window's root, keep the cheapest (the lexicographically first of
/// equal sums), commit its first selection and slide. No tree is stored, no
/// node is reused, nothing is cut. Returns the schedule, per slot the margin
/// by which the committed first selection beat every other one (relative to
/// the window's minimum), and the number of leaves enumerated.
fn window_oracle(problem: &Problem, d: usize) -> (Vec<Selection>, Vec<f64>, u64) {
    let k = problem.horizon();
    let mut ws = CovWorkspace::new(problem.n());
    let mut root = problem.initial_state();
    let mut slots = Vec::with_capacity(k);
    let mut margins = Vec::with_capacity(k);
    let mut leaves = 0u64;
    for t in 0..k {
        let end = (t + d).min(k);
        // Best window cost per first selection, in lexicographic order.
        let firsts = problem.choices(t).to_vec();
        let mut best_by_first = Vec::with_capacity(firsts.len());
        for first in &firsts {
            let mut state = vec![0.0; root.len()];
            let c = problem.step(&mut ws, t, &root, first, &mut state);
            let best = cheapest_completion(problem, &mut ws, t + 1, end, &state, c, &mut leaves);
            best_by_first.push(best);
        }
        let (mut arg, mut min) = (0, f64::INFINITY);
        for (j, &c) in best_by_first.iter().enumerate() {
            if c < min {
                (arg, min) = (j, c);
            }
        }
        let runner_up = best_by_first
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != arg)
            .map(|(_, &c)| c)
            .fold(f64::INFINITY, f64::min);
        margins.push((runner_up - min) / min.abs().max(f64::MIN_POSITIVE));
        let mut next = vec![0.0; root.len()];
        problem.step(&mut ws, t, &root, &firsts[arg], &mut next);
        root = next;
        slots.push(firsts[arg].clone());
    }
    (slots, margins, leaves)
}

/// The least window cost over every completion of slots `slot .. end` from
/// `state`, whose path so far costs `cost` (summed from the window's root).
fn cheapest_completion(
    problem: &Problem,
    ws: &mut CovWorkspace,
    slot: usize,
    end: usize,
    state: &[f64],
    cost: f64,
    leaves: &mut u64,
) -> f64 {
    if slot == end {
        *leaves += 1;
        return cost;
    }
    let mut next = vec![0.0; state.len()];
    let mut best = f64::INFINITY;
    for sel in problem.choices(slot) {
        let c = cost + problem.step(ws, slot, state, sel, &mut next);
        let c = cheapest_completion(problem, ws, slot + 1, end, &next, c, leaves);
        best = best.min(c);
    }
    best
}

/// Counts the leaves of the full windows of a plan, `Σ_t Π_{slot in window}
/// |choices|`, as the oracle enumerates them.
fn oracle_leaves(problem: &Problem, d: usize) -> u64 {
    let k = problem.horizon();
    (0..k)
        .map(|t| {
            (t..(t + d).min(k))
                .map(|s| problem.choices(s).len() as u64)
                .product::<u64>()
        })
        .sum()
}

/// The pruned search against [`window_oracle`]: the same selection at every
/// slot (both sum a window's costs from its root in path order, so even
/// near ties resolve alike; the margins printed on a failure tell such a
/// tie from a wrong choice). Returns what pruning cut, from
/// [`assert_same_as_plain`].
fn assert_as_defined(problem: &Problem, d: usize, what: &str) -> Cuts {
    let pruned = SlidingWindow::new(d, u64::MAX)
        .expect("d >= 1")
        .schedule(problem)
        .expect("plans");
    let (oracle, margins, leaves) = window_oracle(problem, d);
    assert_eq!(
        leaves,
        oracle_leaves(problem, d),
        "{what}: the oracle saw every leaf"
    );
    assert_eq!(pruned.slots.len(), oracle.len(), "{what}, d = {d}");
    assert_eq!(pruned.slots, oracle, "{what}, d = {d}: margins {margins:?}");
    assert_same_as_plain(problem, d, what)
}

/// Availability with an outage pattern, so the branching changes from slot
/// to slot (blocks of several sizes in the tree's pool).
fn outages(seed: u64, sensors: usize, k: usize) -> Vec<Vec<bool>> {
    (0..k)
        .map(|t| {
            (0..sensors)
                .map(|i| !(t + 2 * i + seed as usize).is_multiple_of(4))
                .collect()
        })
        .collect()
}

#[test]
fn pruned_equals_plain_on_random_coupled_problems() {
    // Coupled A, sensors of one or two rows, s = 1 and 2, trace, weighted
    // (full and rank-deficient W) and lqg objectives, d = 1..5, K ≤ 8.
    let mut total = Cuts::default();
    for seed in 0..16u64 {
        let n = 2 + (seed % 3) as usize;
        let sensors = 3 + (seed % 2) as usize;
        let k = 5 + (seed % 4) as usize;
        let w_full = common::random_psd_of_rank(seed, n, n);
        let w_low = common::random_psd_of_rank(seed + 100, n, 1);
        for s in [1usize, 2] {
            for (name, objective) in [
                ("trace", Objective::Trace),
                ("weighted", Objective::Weighted(w_full.clone())),
                ("weighted rank 1", Objective::Weighted(w_low.clone())),
            ] {
                let p = random_problem_with(seed, n, sensors, k, objective, s, None);
                for d in 1..=5 {
                    let c = assert_same_as_plain(&p, d, &format!("{name}, s = {s}, seed {seed}"));
                    total.pruned += c.pruned;
                    total.dominated += c.dominated;
                    total.saved += c.saved;
                }
            }
        }
        let model = random_model(seed, n, sensors, k);
        let l = lqr::finite_horizon(&model.a, &model.b, &model.d, &model.e, k).expect("lqr");
        let g = lqr::lqg_weights(&model, &l);
        let order: Vec<usize> = (0..sensors).collect();
        for s in [1usize, 2] {
            let p = Problem::new(
                model.clone(),
                Objective::Lqg(g.clone()),
                s,
                order.clone(),
                None,
            )
            .expect("valid problem");
            for d in 1..=5 {
                let c = assert_same_as_plain(&p, d, &format!("lqg, s = {s}, seed {seed}"));
                assert_eq!(c.dominated, 0, "no dominance for lqg (P̃ is not monotone)");
                total.pruned += c.pruned;
                total.saved += c.saved;
            }
        }
    }
    // Otherwise the test would show nothing.
    assert!(
        total.pruned > 0 && total.dominated > 0 && total.saved > 0,
        "{total:?}"
    );
}

#[test]
fn pruned_equals_plain_with_outages_loss_and_near_ties() {
    let mut total = Cuts::default();
    for seed in 0..8u64 {
        let k = 8;
        // Outages: the number of choices changes from slot to slot.
        for s in [1usize, 2] {
            let p = random_problem_with(
                seed,
                3,
                4,
                k,
                Objective::Trace,
                s,
                Some(outages(seed, 4, k)),
            );
            for d in 1..=5 {
                let c = assert_same_as_plain(&p, d, &format!("outages, s = {s}, seed {seed}"));
                total.pruned += c.pruned;
                total.dominated += c.dominated;
            }
        }
        // Packet loss: the expected update enters every step.
        let model = random_model(seed, 3, 3, k);
        let timeline = Timeline {
            loss: Some(
                (0..k)
                    .map(|t| (0..3).map(|i| [0.0, 0.2, 0.5][(t + i) % 3]).collect())
                    .collect(),
            ),
            ..Timeline::default()
        };
        let p = Problem::with_timeline(model, Objective::Trace, 1, vec![0, 1, 2], &timeline)
            .expect("valid problem");
        for d in 1..=5 {
            let c = assert_same_as_plain(&p, d, &format!("loss, seed {seed}"));
            total.pruned += c.pruned;
            total.dominated += c.dominated;
        }
        // Decoupled like the paper: many nodes nearly tie, dominance fires.
        let p = common::random_diagonal_problem(seed, 3, 14);
        for d in [3usize, 6] {
            let c = assert_same_as_plain(&p, d, &format!("diagonal, seed {seed}"));
            total.pruned += c.pruned;
            total.dominated += c.dominated;
        }
        // Two identical sensors: exact ties everywhere, the lower number
        // must win as in the plain search.
        let mut model = random_model(seed, 3, 3, k);
        model.sensors[2] = model.sensors[0].clone();
        let p = Problem::new(model, Objective::Trace, 1, vec![0, 1, 2], None).expect("valid");
        for d in 1..=5 {
            assert_same_as_plain(&p, d, &format!("duplicate sensor, seed {seed}"));
        }
    }
    assert!(total.pruned > 0 && total.dominated > 0, "{total:?}");
}

#[test]
fn pruned_equals_plain_on_the_paper_up_to_d_10() {
    let p = paper().problem().expect("paper problem");
    for d in [2usize, 5, 8, 10] {
        let c = assert_same_as_plain(&p, d, "paper");
        if d >= 5 {
            assert!(c.saved > 0 && c.dominated > 0, "d = {d}: {c:?}");
        }
    }
}

#[test]
fn sliding_window_follows_its_definition_on_random_problems() {
    // 1 < d < K, where neither brute force (d = K) nor greedy (d = 1) is the
    // oracle: s = 1 and 2; trace, weighted and lqg; outages; packet loss.
    let mut cases = Vec::new();
    for seed in 0..6u64 {
        let (n, sensors, k) = (2 + (seed % 3) as usize, 3 + (seed % 2) as usize, 7);
        let w = common::random_psd_of_rank(seed + 7, n, 1 + (seed % 2) as usize);
        for s in [1usize, 2] {
            cases.push((
                format!("trace, s = {s}, seed {seed}"),
                random_problem_with(seed, n, sensors, k, Objective::Trace, s, None),
            ));
            cases.push((
                format!("weighted, s = {s}, seed {seed}"),
                random_problem_with(seed, n, sensors, k, Objective::Weighted(w.clone()), s, None),
            ));
            cases.push((
                format!("outages, s = {s}, seed {seed}"),
                random_problem_with(
                    seed,
                    n,
                    4,
                    k,
                    Objective::Trace,
                    s,
                    Some(outages(seed, 4, k)),
                ),
            ));
            let model = random_model(seed, n, sensors, k);
            let l = lqr::finite_horizon(&model.a, &model.b, &model.d, &model.e, k).expect("lqr");
            let g = lqr::lqg_weights(&model, &l);
            cases.push((
                format!("lqg, s = {s}, seed {seed}"),
                Problem::new(model, Objective::Lqg(g), s, (0..sensors).collect(), None)
                    .expect("valid"),
            ));
        }
        let model = random_model(seed, n, sensors, k);
        let timeline = Timeline {
            loss: Some(
                (0..k)
                    .map(|t| (0..sensors).map(|i| [0.0, 0.3, 0.6][(t + i) % 3]).collect())
                    .collect(),
            ),
            ..Timeline::default()
        };
        cases.push((
            format!("loss, seed {seed}"),
            Problem::with_timeline(
                model,
                Objective::Trace,
                1,
                (0..sensors).collect(),
                &timeline,
            )
            .expect("valid"),
        ));
    }
    for (what, p) in &cases {
        for d in 2..p.horizon() {
            assert_as_defined(p, d, what);
        }
    }
}
