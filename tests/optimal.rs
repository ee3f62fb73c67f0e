//! The branch-and-bound scheduler (`optimal`) against brute force, rule by
//! rule, and its certificates: bounds never above the true remaining
//! optimum, hand-built dominance cases, limit-stopped searches.

mod common;

use common::{
    paper, random_diagonal_problem, random_problem, random_problem_with, random_psd_of_rank,
};
use gridpoll::model::kalman::CovWorkspace;
use gridpoll::model::problem::Problem;
use gridpoll::model::Objective;
use gridpoll::schedule::brute_force::BruteForce;
use gridpoll::schedule::optimal::bounds::{self, EnvelopeScratch, LookaheadScratch};
use gridpoll::schedule::optimal::dominance::{self, Candidate};
use gridpoll::schedule::optimal::{Optimal, Rules};
use gridpoll::schedule::{self, Schedule, Scheduler, SchedulerOptions};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn brute(problem: &Problem) -> (Schedule, f64) {
    let s = BruteForce {
        max_nodes: u64::MAX,
    }
    .schedule(problem)
    .expect("small tree");
    let c = problem.cost_of(&s.slots);
    (s, c)
}

fn optimal(problem: &Problem, rules: Rules) -> (Schedule, f64) {
    let s = Optimal::new(u64::MAX, None)
        .with_rules(rules)
        .schedule(problem)
        .expect("search runs");
    let c = problem.cost_of(&s.slots);
    (s, c)
}

/// Each rule alone (with the incumbent it needs), none, and all together.
fn rule_sets() -> Vec<(&'static str, Rules)> {
    let base = Rules::none();
    let with_inc = Rules {
        seed_incumbent: true,
        ..Rules::none()
    };
    vec![
        ("none", base.clone()),
        (
            "incumbent+dives",
            Rules {
                dives: true,
                ..with_inc.clone()
            },
        ),
        (
            "prefix",
            Rules {
                prefix: true,
                ..with_inc.clone()
            },
        ),
        (
            "all_sensors",
            Rules {
                all_sensors: true,
                ..with_inc.clone()
            },
        ),
        (
            "per_slot",
            Rules {
                per_slot: true,
                ..with_inc.clone()
            },
        ),
        (
            "table",
            Rules {
                table: true,
                ..with_inc.clone()
            },
        ),
        (
            "table_d2",
            Rules {
                table: true,
                table_window: 2,
                ..with_inc.clone()
            },
        ),
        (
            "lookahead",
            Rules {
                lookahead: 2,
                ..with_inc.clone()
            },
        ),
        (
            "dominance",
            Rules {
                dominance: true,
                ..base.clone()
            },
        ),
        (
            "dominance+incumbent",
            Rules {
                dominance: true,
                ..with_inc.clone()
            },
        ),
        (
            "relaxation (root bound, one solve and cut per depth)",
            Rules {
                relaxation: true,
                ..with_inc.clone()
            },
        ),
        (
            "relaxation+linear",
            Rules {
                relaxation: true,
                linear: true,
                ..with_inc.clone()
            },
        ),
        (
            "relaxation+node_solves",
            Rules {
                relaxation: true,
                node_solves: true,
                ..with_inc.clone()
            },
        ),
        (
            "relaxed seed and polished dives",
            Rules {
                relaxation: true,
                seed_relaxed: true,
                dives: true,
                polish_dives: true,
                ..with_inc.clone()
            },
        ),
        ("default", Rules::default()),
        (
            "everything",
            Rules {
                all_sensors: true,
                per_slot: true,
                lookahead: 3,
                ..Rules::default()
            },
        ),
    ]
}

fn assert_same(problem: &Problem, label: &str) {
    let (b, bc) = brute(problem);
    for (name, rules) in rule_sets() {
        let (o, oc) = optimal(problem, rules);
        assert_eq!(o.slots, b.slots, "{label}, rules {name}: sequence differs");
        assert_eq!(
            oc.to_bits(),
            bc.to_bits(),
            "{label}, rules {name}: cost differs"
        );
        assert_eq!(o.info["optimal"], true, "{label}, rules {name}");
        assert_eq!(o.lower_bound, Some(oc), "{label}, rules {name}");
    }
}

#[test]
fn equals_brute_force_on_random_coupled_problems_with_every_rule() {
    for seed in 0..24u64 {
        let n = 1 + (seed % 3) as usize;
        let sensors = 2 + (seed % 2) as usize;
        let k = 4 + (seed % 4) as usize;
        let p = random_problem(1000 + seed, n, sensors, k);
        assert_same(&p, &format!("seed {seed} n {n} N {sensors} K {k}"));
    }
}

#[test]
fn equals_brute_force_on_decoupled_problems_where_nodes_nearly_tie() {
    for seed in 0..30u64 {
        let k = 6 + (seed % 3) as usize;
        let p = random_diagonal_problem(10_000 + seed, 3, k);
        assert_same(&p, &format!("diagonal seed {seed} K {k}"));
    }
}

#[test]
fn equals_brute_force_with_weighted_and_per_slot_objectives() {
    for seed in 0..8u64 {
        let n = 2 + (seed % 2) as usize;
        let k = 5 + (seed % 3) as usize;
        let w = random_psd_of_rank(seed, n, 1 + (seed % 2) as usize);
        let p = random_problem_with(2000 + seed, n, 3, k, Objective::Weighted(w), 1, None);
        assert_same(&p, &format!("weighted seed {seed}"));
        // Per-slot weights, the last one zero as in the LQG weights.
        let mut ws: Vec<DMatrix<f64>> = (0..k)
            .map(|j| random_psd_of_rank(seed * 31 + j as u64, n, n))
            .collect();
        ws[k - 1] = DMatrix::zeros(n, n);
        let p = random_problem_with(3000 + seed, n, 3, k, Objective::PerSlot(ws), 1, None);
        assert_same(&p, &format!("per-slot seed {seed}"));
    }
}

#[test]
fn equals_brute_force_with_two_sensors_per_slot_and_outages() {
    for seed in 0..8u64 {
        let k = 4 + (seed % 4) as usize;
        let p = random_problem_with(4000 + seed, 3, 3, k, Objective::Trace, 2, None);
        assert_same(&p, &format!("s = 2 seed {seed}"));
        // Outages: sensor (slot mod 3) is down every third slot.
        let avail: Vec<Vec<bool>> = (0..k)
            .map(|j| (0..3).map(|i| j % 3 != 0 || i != j % 3).collect())
            .collect();
        let p = random_problem_with(
            5000 + seed,
            2,
            3,
            k,
            Objective::Trace,
            1,
            Some(avail.clone()),
        );
        assert_same(&p, &format!("outage seed {seed}"));
        let avail2: Vec<Vec<bool>> = (0..k)
            .map(|j| (0..4).map(|i| i != j % 4).collect())
            .collect();
        let p = random_problem_with(6000 + seed, 2, 4, k, Objective::Trace, 2, Some(avail2));
        assert_same(&p, &format!("s = 2 with outages seed {seed}"));
    }
}

#[test]
fn an_indefinite_weight_disables_the_rules_and_stays_exact() {
    let n = 2;
    let w = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -0.5]);
    let p = random_problem_with(7000, n, 3, 5, Objective::Weighted(w), 1, None);
    let (b, _) = brute(&p);
    let (o, _) = optimal(&p, Rules::default());
    assert_eq!(o.slots, b.slots);
    assert_eq!(o.info["monotone_objective"], false);
}

#[test]
fn paper_scenario_with_a_short_horizon_equals_brute_force() {
    for k in [6, 9] {
        let mut sc = paper();
        sc.model.horizon = k;
        let p = sc.problem().expect("valid");
        assert_same(&p, &format!("paper K = {k}"));
    }
}

#[test]
fn optimal_is_registered_and_beats_or_ties_every_heuristic() {
    let opts = SchedulerOptions::default();
    let mut sc = paper();
    sc.model.horizon = 12;
    let p = sc.problem().expect("valid");
    let s = schedule::from_name("optimal", &opts)
        .expect("registered")
        .schedule(&p)
        .expect("solves");
    let c = p.cost_of(&s.slots);
    for name in ["round-robin", "greedy", "sliding-d3", "sliding-d5"] {
        let h = schedule::from_name(name, &opts)
            .expect("known")
            .schedule(&p)
            .expect("runs");
        assert!(c <= p.cost_of(&h.slots), "{name} beats optimal");
    }
    assert_eq!(s.info["optimal"], true);
    assert_eq!(s.info["stopped_by"], serde_json::Value::Null);
}

/// The optimal cost of slots `depth..K` from covariance `p`, by exhaustion.
fn remaining_optimum(problem: &Problem, ws: &mut CovWorkspace, depth: usize, p: &[f64]) -> f64 {
    if depth == problem.horizon() {
        return 0.0;
    }
    let mut out = vec![0.0; p.len()];
    let mut best = f64::INFINITY;
    for sel in problem.choices(depth) {
        let c = problem.step(ws, depth, p, sel, &mut out);
        let rest = remaining_optimum(problem, ws, depth + 1, &out.clone());
        best = best.min(c + rest);
    }
    best
}

#[test]
fn every_bound_is_at_most_the_true_remaining_optimum_from_random_nodes() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for seed in 0..20u64 {
        let n = 1 + (seed % 3) as usize;
        let k = 6;
        let objective = match seed % 3 {
            0 => Objective::Trace,
            1 => Objective::Weighted(random_psd_of_rank(seed, n, 1)),
            _ => Objective::PerSlot(
                (0..k)
                    .map(|j| random_psd_of_rank(seed + 7 * j as u64, n, n))
                    .collect(),
            ),
        };
        let s = 1 + (seed % 2) as usize;
        let p = random_problem_with(8000 + seed, n, 3, k, objective, s, None);
        let all = bounds::all_available(&p);
        let table = bounds::depth_table(&p, &all, 2);
        let table3 = bounds::depth_table(&p, &all, 3);
        let mut ws = CovWorkspace::new(n);
        let (full, _) = brute(&p);
        let opt_total = p.cost_of(&full.slots);
        assert!(
            table[0] <= opt_total * (1.0 + 1e-12),
            "G_0 above the optimum"
        );
        for _ in 0..6 {
            // A random prefix of random length.
            let depth = rng.random_range(0..k);
            let mut cov = p.p0().as_slice().to_vec();
            let mut out = cov.clone();
            for j in 0..depth {
                let ch = p.choices(j);
                let sel = &ch[rng.random_range(0..ch.len())];
                p.step(&mut ws, j, &cov, sel, &mut out);
                std::mem::swap(&mut cov, &mut out);
            }
            let truth = remaining_optimum(&p, &mut ws, depth, &cov);
            let tol = 1e-12 * (1.0 + truth.abs());
            let mut es = EnvelopeScratch::new(n);
            for tab in [None, Some(table.as_slice()), Some(table3.as_slice())] {
                let e = bounds::envelope_bounds(
                    &p,
                    &mut ws,
                    &mut es,
                    &all,
                    tab,
                    depth,
                    &cov,
                    true,
                    f64::INFINITY,
                );
                assert!(
                    e.all_sensors <= truth + tol,
                    "all-sensors {} > {truth}",
                    e.all_sensors
                );
                assert!(
                    e.per_slot <= truth + tol,
                    "per-slot {} > {truth}",
                    e.per_slot
                );
                assert!(
                    e.per_slot + tol >= e.all_sensors,
                    "per-slot weaker than all-sensors"
                );
            }
            assert!(
                table[depth] <= truth + tol,
                "G_t {} > {truth}",
                table[depth]
            );
            assert!(
                table3[depth] <= truth + tol,
                "G_t (d=3) {} > {truth}",
                table3[depth]
            );
            for d in 1..4 {
                let mut ls = LookaheadScratch::new(n, d);
                for tab in [None, Some(table.as_slice())] {
                    let v = bounds::lookahead_bound(
                        &p,
                        &mut ws,
                        &mut ls,
                        tab,
                        depth,
                        &cov,
                        d,
                        f64::INFINITY,
                    );
                    assert!(v <= truth + tol, "look-ahead {d}: {v} > {truth}");
                    // With a cut-off the value is still a valid bound.
                    let v = bounds::lookahead_bound(
                        &p,
                        &mut ws,
                        &mut ls,
                        tab,
                        depth,
                        &cov,
                        d,
                        0.5 * truth,
                    );
                    assert!(v <= truth + tol, "cut look-ahead {d}: {v} > {truth}");
                }
            }
        }
    }
}

#[test]
fn the_bounds_are_tight_where_they_must_be() {
    // One slot left: the per-slot and one-step look-ahead bounds are exact.
    let p = random_problem(42, 2, 3, 4);
    let mut ws = CovWorkspace::new(2);
    let all = bounds::all_available(&p);
    let (full, _) = brute(&p);
    let (covs, _) = p.evaluate(&full.slots);
    let truth = remaining_optimum(&p, &mut ws, 3, &covs[2]);
    let mut es = EnvelopeScratch::new(2);
    let e = bounds::envelope_bounds(
        &p,
        &mut ws,
        &mut es,
        &all,
        None,
        3,
        &covs[2],
        true,
        f64::INFINITY,
    );
    assert_eq!(e.per_slot, truth);
    let mut ls = LookaheadScratch::new(2, 4);
    let v = bounds::lookahead_bound(
        &p,
        &mut ws,
        &mut ls,
        None,
        0,
        p.p0().as_slice(),
        4,
        f64::INFINITY,
    );
    assert_eq!(
        v,
        p.cost_of(&full.slots),
        "a full-depth look-ahead is brute force"
    );
}

fn diag(v: &[f64]) -> Vec<f64> {
    let n = v.len();
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = v[i];
    }
    m
}

#[test]
fn preceq_by_hand() {
    let mut s = Vec::new();
    let a = diag(&[1.0, 2.0, 3.0]);
    let b = diag(&[1.5, 2.0, 3.5]);
    assert!(
        dominance::preceq(&a, &b, 3, &mut s),
        "componentwise below, one equal"
    );
    assert!(!dominance::preceq(&b, &a, 3, &mut s));
    assert!(dominance::preceq(&a, &a, 3, &mut s), "equal matrices");
    // Indefinite difference: below on the diagonal, not in the PSD order.
    let c = vec![2.0, 1.5, 1.5, 2.0];
    let d = vec![1.0, 0.0, 0.0, 1.0];
    assert!(
        !dominance::preceq(&d, &c, 2, &mut s),
        "diag below but C − D indefinite"
    );
    let e = vec![2.0, 0.5, 0.5, 2.0];
    assert!(
        dominance::preceq(&d, &e, 2, &mut s),
        "E − D = [[1,.5],[.5,1]] ≻ 0"
    );
    // A difference that is PSD but singular on rows that differ: not certified.
    let f = vec![2.0, 1.0, 1.0, 2.0];
    assert!(
        !dominance::preceq(&d, &f, 2, &mut s),
        "F − D = [[1,1],[1,1]] singular: in doubt"
    );
    // A tiny negative direction is never accepted.
    let g = diag(&[1.0, 2.0 - 1e-14]);
    let h = diag(&[1.0, 2.0]);
    assert!(!dominance::preceq(&h, &g, 2, &mut s));
    // Scaled: diag(1, 2) ⪯ 1.1 · diag(0.95, 2).
    let k = diag(&[0.95, 2.0]);
    assert!(!dominance::preceq(&h, &k, 2, &mut s));
    assert!(dominance::preceq_scaled(&h, &k, 1.1, 2, &mut s));
    assert!(!dominance::preceq_scaled(&h, &k, 1.05, 2, &mut s));
}

#[test]
fn dominance_rules_by_hand() {
    let mut s = Vec::new();
    let lo = diag(&[1.0, 1.0]);
    let hi = diag(&[1.0, 2.0]);
    let tau = 1e-9;
    // Clear margin, a below b: prune regardless of order.
    assert!(dominance::dominates(
        cand(&lo, 1.0),
        5,
        cand(&hi, 2.0),
        1,
        2,
        tau,
        f64::INFINITY,
        &mut s
    ));
    // Equal cost, a below b but not identical, a earlier: no prune (float tie risk).
    assert!(!dominance::dominates(
        cand(&lo, 1.0),
        0,
        cand(&hi, 1.0),
        1,
        2,
        tau,
        f64::INFINITY,
        &mut s
    ));
    // Identical covariance and cost: only the lexicographically earlier node wins.
    assert!(dominance::dominates(
        cand(&lo, 1.0),
        0,
        cand(&lo, 1.0),
        1,
        2,
        tau,
        f64::INFINITY,
        &mut s
    ));
    assert!(!dominance::dominates(
        cand(&lo, 1.0),
        1,
        cand(&lo, 1.0),
        0,
        2,
        tau,
        f64::INFINITY,
        &mut s
    ));
    // Identical covariance, a cheaper by less than the margin but later: keep b.
    assert!(!dominance::dominates(
        cand(&lo, 1.0),
        1,
        cand(&lo, 1.0 + 1e-12),
        0,
        2,
        tau,
        f64::INFINITY,
        &mut s
    ));
    // Cheaper a with a larger covariance never dominates without an incumbent.
    assert!(!dominance::dominates(
        cand(&hi, 1.0),
        0,
        cand(&lo, 2.0),
        1,
        2,
        tau,
        f64::INFINITY,
        &mut s
    ));
    // Relative rule: a is 1 % larger in one variance, cheaper by 0.5; with
    // at most U = 10 left for b, β = 0.05 ≥ 1 % suffices.
    let a = diag(&[1.01, 1.0]);
    assert!(dominance::dominates(
        cand(&a, 1.0),
        0,
        cand(&lo, 1.5),
        1,
        2,
        tau,
        11.5,
        &mut s
    ));
    // …but not when b may still have 100 to go (β = 0.005 < 1 %).
    assert!(!dominance::dominates(
        cand(&a, 1.0),
        0,
        cand(&lo, 1.5),
        1,
        2,
        tau,
        101.5,
        &mut s
    ));
}

fn cand(cov: &[f64], cost: f64) -> Candidate<'_> {
    Candidate { cov, cost }
}

/// A brute-force check of the relative rule's premise: `P_a ⪯ (1+β)P_b`
/// survives every step, so every completion from `a` costs at most `1+β`
/// times the one from `b`.
#[test]
fn relative_order_survives_every_schedule() {
    let p = random_problem(77, 3, 3, 6);
    let mut ws = CovWorkspace::new(3);
    let pb = p.p0().as_slice().to_vec();
    // P_a = 1.2 P_b − a PSD rank-one piece, so P_a ⪯ 1.2 P_b but not ⪯ P_b.
    let v = [0.3, -0.2, 0.1];
    let mut pa = pb.iter().map(|x| 1.2 * x).collect::<Vec<_>>();
    for i in 0..3 {
        for j in 0..3 {
            pa[j * 3 + i] -= v[i] * v[j];
        }
    }
    let mut s = Vec::new();
    // 1.2 P_b − P_a is singular (rank one): the safe test declines it…
    assert!(!dominance::preceq_scaled(&pa, &pb, 1.2, 3, &mut s));
    // …and certifies any larger scale.
    assert!(dominance::preceq_scaled(&pa, &pb, 1.25, 3, &mut s));
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..50 {
        let slots: Vec<Vec<usize>> = (0..6)
            .map(|j| p.choices(j)[rng.random_range(0..p.choices(j).len())].clone())
            .collect();
        let (mut a, mut b) = (pa.clone(), pb.clone());
        let (mut oa, mut ob) = (a.clone(), b.clone());
        let (mut ca, mut cb) = (0.0, 0.0);
        for (j, sel) in slots.iter().enumerate() {
            ca += p.step(&mut ws, j, &a, sel, &mut oa);
            cb += p.step(&mut ws, j, &b, sel, &mut ob);
            std::mem::swap(&mut a, &mut oa);
            std::mem::swap(&mut b, &mut ob);
            assert!(dominance::preceq_scaled(&a, &b, 1.25, 3, &mut s));
        }
        assert!(ca <= 1.2 * cb * (1.0 + 1e-12));
    }
}

#[test]
fn a_limit_stopped_search_brackets_the_optimum_and_never_claims_it() {
    for seed in 0..6u64 {
        let p = random_problem(9000 + seed, 3, 3, 7);
        let (_, opt) = brute(&p);
        for max_nodes in [0u64, 3, 20] {
            let s = Optimal::new(max_nodes, None)
                .schedule(&p)
                .expect("returns the incumbent");
            let inc = p.cost_of(&s.slots);
            let lb = s.lower_bound.expect("a bound is always reported");
            assert!(lb <= opt * (1.0 + 1e-12), "bound {lb} above optimum {opt}");
            assert!(
                opt <= inc * (1.0 + 1e-12),
                "incumbent {inc} below optimum {opt}"
            );
            if s.info["optimal"] == true {
                assert_eq!(inc, opt);
                assert_eq!(lb, inc);
            } else {
                assert_eq!(s.info["stopped_by"], "max_nodes");
            }
        }
        // Weak rules and a tiny limit: certainly stopped.
        let weak = Rules {
            seed_incumbent: true,
            ..Rules::none()
        };
        let s = Optimal::new(5, None)
            .with_rules(weak.clone())
            .schedule(&p)
            .expect("returns the incumbent");
        assert_eq!(s.info["optimal"], false);
        assert_eq!(s.info["stopped_by"], "max_nodes");
        let lb = s.lower_bound.expect("bound");
        assert!(lb <= opt && opt <= p.cost_of(&s.slots));
        let s = Optimal::new(u64::MAX, Some(0.0))
            .with_rules(weak.clone())
            .schedule(&p)
            .expect("returns the incumbent");
        assert_eq!(s.info["optimal"], false);
        assert_eq!(s.info["stopped_by"], "time_limit");
        let lb = s.lower_bound.expect("bound");
        assert!(lb <= opt && opt <= p.cost_of(&s.slots));
        // The trace ends at the reported incumbent and bound and never
        // brackets the optimum wrongly on the way.
        let s = Optimal::new(u64::MAX, None).schedule(&p).expect("solves");
        let trace = s.info["trace"].as_array().expect("trace");
        assert!(!trace.is_empty());
        for pt in trace {
            let (i, b) = (pt[1].as_f64().unwrap(), pt[2].as_f64().unwrap());
            assert!(b <= opt * (1.0 + 1e-12) && opt <= i * (1.0 + 1e-12), "{pt}");
        }
        let last = trace.last().unwrap();
        assert_eq!(last[1].as_f64().unwrap(), opt);
        assert_eq!(last[2].as_f64().unwrap(), opt);
    }
}

#[test]
fn a_gap_tolerance_stops_with_a_proven_gap_within_it() {
    for seed in 0..6u64 {
        let p = random_problem(9100 + seed, 3, 3, 8);
        let (_, opt) = brute(&p);
        for tol in [0.5, 5.0, 50.0] {
            let s = Optimal::new(u64::MAX, None)
                .with_gap_tol(Some(tol))
                .schedule(&p)
                .expect("solves");
            let inc = p.cost_of(&s.slots);
            let lb = s.lower_bound.expect("bound");
            assert!(lb <= opt * (1.0 + 1e-12) && opt <= inc * (1.0 + 1e-12));
            let gap = gridpoll::schedule::gap_pct(inc, lb).expect("positive bound");
            assert!(gap <= tol + 1e-9, "seed {seed}: gap {gap} > tol {tol}");
            match s.info["stopped_by"].as_str() {
                Some("gap_tol") => assert_eq!(s.info["optimal"], false),
                None => assert_eq!(s.info["optimal"], true),
                other => panic!("stopped by {other:?}"),
            }
        }
    }
}

/// At `--gap-tol 0` the search stops only once its bound reaches the
/// incumbent, which proves the incumbent optimal: it says so.
#[test]
fn a_zero_gap_tolerance_reports_a_proven_optimum() {
    for seed in 0..6u64 {
        let p = random_problem(9100 + seed, 3, 3, 8);
        let (_, opt) = brute(&p);
        let s = Optimal::new(u64::MAX, None)
            .with_gap_tol(Some(0.0))
            .schedule(&p)
            .expect("solves");
        assert_eq!(s.info["optimal"], true, "seed {seed}");
        assert!(s.info["stopped_by"].is_null(), "seed {seed}");
        let inc = p.cost_of(&s.slots);
        assert!(
            (inc - opt).abs() <= 1e-12 * opt,
            "seed {seed}: {inc} against {opt}"
        );
        assert_eq!(s.lower_bound, Some(s.info["cost"].as_f64().unwrap()));
    }
}

#[test]
fn an_external_node_bound_is_used_and_counted() {
    use gridpoll::schedule::optimal::bounds::NodeBound;
    use std::sync::Arc;
    /// The exact remaining optimum: the strongest valid bound.
    struct Oracle;
    impl NodeBound for Oracle {
        fn name(&self) -> &str {
            "oracle"
        }
        fn remaining(&self, problem: &Problem, depth: usize, p: &[f64]) -> Option<f64> {
            let mut ws = CovWorkspace::new(problem.n());
            // Slightly below, so ties are never cut.
            Some(remaining_optimum(problem, &mut ws, depth, p) * (1.0 - 1e-6))
        }
    }
    let p = random_problem(11, 2, 3, 6);
    let (b, _) = brute(&p);
    let s = Optimal::new(u64::MAX, None)
        .with_rules(Rules {
            seed_incumbent: true,
            ..Rules::none()
        })
        .with_bound(Arc::new(Oracle))
        .schedule(&p)
        .expect("solves");
    assert_eq!(s.slots, b.slots);
    assert!(
        s.info["nodes_pruned_bound_oracle"]
            .as_u64()
            .expect("counted")
            > 0
    );
}

#[test]
fn the_study_lists_every_scheduler_with_gaps_to_the_optimum_and_skips_refusals() {
    use gridpoll::study::scaling as study;
    let mut sc = paper();
    sc.model.horizon = 10;
    let p = sc.problem().expect("valid");
    let mut names = study::default_schedulers();
    names.push("brute-force".into());
    names.push("no-such-scheduler".into());
    let opts = SchedulerOptions {
        max_nodes: 1000,
        ..Default::default()
    };
    let st = study::run(&p, &names, &opts);
    assert_eq!(st.rows.len(), names.len());
    assert_eq!(st.reference_kind, "optimum");
    let opt = st
        .rows
        .iter()
        .find(|r| r.scheduler == "optimal")
        .expect("row");
    assert!(opt.proven);
    // The reference is the optimum, checked against exhaustion (3^10 leaves).
    let (_, truth) = brute(&p);
    assert_eq!(st.reference, Some(truth));
    assert_eq!(opt.cost, Some(truth));
    for r in &st.rows {
        if let (Some(g), Some(c)) = (r.gap_pct, r.cost) {
            assert!(
                (g - 100.0 * (c - truth) / truth).abs() < 1e-9,
                "{}: gap {g} is not against the optimum",
                r.scheduler
            );
            assert!(g >= -1e-9, "{} below the optimum", r.scheduler);
        }
    }
    let bf = st
        .rows
        .iter()
        .find(|r| r.scheduler == "brute-force")
        .expect("row");
    assert!(
        bf.skipped.as_deref().is_some_and(|m| m.contains("exceed")),
        "{:?}",
        bf.skipped
    );
    let unknown = st
        .rows
        .iter()
        .find(|r| r.scheduler == "no-such-scheduler")
        .expect("row");
    assert!(unknown.skipped.is_some() && unknown.cost.is_none());
}

/// The certified optimum of `papers/REPRODUCTION.md` (between the
/// `optimum:begin`/`optimum:end` markers: objective, cost, sequence), which
/// its gap tables are built on.
fn documented_optimum(objective: &str) -> (f64, Vec<usize>) {
    let doc = std::fs::read_to_string(common::root().join("papers/REPRODUCTION.md")).expect("doc");
    let begin = doc.find("<!-- optimum:begin -->").expect("begin marker");
    let end = doc.find("<!-- optimum:end -->").expect("end marker");
    let line = doc[begin..end]
        .lines()
        .find(|l| l.starts_with(&format!("| {objective} |")))
        .unwrap_or_else(|| panic!("no {objective} row"));
    let cells: Vec<&str> = line.split('|').map(str::trim).collect();
    let cost: f64 = cells[2].parse().expect("cost");
    let seq = cells[4]
        .split_whitespace()
        .map(|v| v.parse().expect("sensor number"))
        .collect();
    (cost, seq)
}

/// The headline of `papers/REPRODUCTION.md`: the paper scenario's exact
/// optimum (K = 40), proven here in the test suite. The search's
/// certificate is checked against code it does not share: the cost of the
/// returned sequence by `Problem::cost_of`, Clarabel's SDP bound below it,
/// every heuristic at or above it, and the documented cost and sequence.
#[test]
fn the_paper_optimum_is_proven_and_is_the_documented_one() {
    let p = paper().problem().expect("valid");
    for (objective, p) in [
        ("trace", p),
        ("lqg", {
            let mut sc = paper();
            sc.objective = gridpoll::scenario::ObjectiveSpec::Lqg;
            sc.problem().expect("valid")
        }),
    ] {
        let s = Optimal::new(u64::MAX, None).schedule(&p).expect("runs");
        assert_eq!(s.info["optimal"], true, "{objective}");
        let cost = p.cost_of(&s.slots);
        assert_eq!(s.lower_bound, Some(cost), "{objective}: bound = optimum");
        let (doc_cost, doc_seq) = documented_optimum(objective);
        let seq: Vec<usize> = s.slots.iter().map(|sel| sel[0] + 1).collect();
        assert_eq!(seq, doc_seq, "{objective}: the documented sequence");
        assert!(
            (cost - doc_cost).abs() <= 5e-7 * doc_cost,
            "{objective}: cost {cost} vs documented {doc_cost}"
        );
        let root = s.info["root_bound"].as_f64().expect("root bound");
        assert!(
            root <= cost,
            "{objective}: root bound {root} above the optimum"
        );
        let opts = SchedulerOptions::default();
        for name in [
            "round-robin",
            "greedy",
            "sliding-d3",
            "sliding-d5",
            "relaxed",
        ] {
            let h = schedule::from_name(name, &opts)
                .expect("known")
                .schedule(&p)
                .expect("runs");
            assert!(
                cost <= p.cost_of(&h.slots),
                "{objective}: {name} beats the optimum"
            );
            if let Some(lb) = h.lower_bound {
                assert!(
                    lb <= cost * (1.0 + 1e-9),
                    "{objective}: {name}'s bound {lb} above it"
                );
            }
        }
    }
    // Clarabel's certified SDP bound (trace objective), a second formulation.
    let p = paper().problem().expect("valid");
    let s = schedule::from_name("relaxed-sdp", &SchedulerOptions::default())
        .expect("known")
        .schedule(&p)
        .expect("solves");
    let (doc_cost, _) = documented_optimum("trace");
    assert!(s.lower_bound.expect("bound") <= doc_cost);
}

/// A random problem with the lqg objective `Σ trace(Γ_k P̃_k)`: the prior
/// inconsistent (`x0 = 1`, `x̂0 = 0`, `P0` random) or consistent
/// (`P0 = (x0 − x̂0)(x0 − x̂0)ᵀ`, so `P̃ = P`).
fn lqg_problem(
    seed: u64,
    n: usize,
    sensors: usize,
    k: usize,
    s: usize,
    consistent: bool,
) -> Problem {
    let mut model = common::random_model(seed, n, sensors, k);
    if consistent {
        let e = &model.x0 - &model.x0_hat;
        model.p0 = &e * e.transpose();
    }
    let objective = common::lqg_objective(&model, k);
    let order = (0..sensors).collect();
    Problem::new(model, objective, s, order, None).expect("valid")
}

#[test]
fn equals_brute_force_with_the_lqg_objective_for_any_prior() {
    for seed in 0..10u64 {
        let n = 2 + (seed % 2) as usize;
        let k = 5 + (seed % 3) as usize;
        let s = 1 + (seed % 2) as usize;
        for consistent in [false, true] {
            let p = lqg_problem(12_000 + seed, n, 3, k, s, consistent);
            assert_eq!(p.consistent_prior(), consistent);
            assert_same(&p, &format!("lqg seed {seed} consistent {consistent}"));
        }
    }
}

/// The planning state after a random prefix of length `depth`.
fn random_node(p: &Problem, rng: &mut ChaCha8Rng, depth: usize) -> (Vec<f64>, f64) {
    let mut ws = CovWorkspace::new(p.n());
    let mut s = p.initial_state();
    let mut out = s.clone();
    let mut cost = 0.0;
    for j in 0..depth {
        let ch = p.choices(j);
        cost += p.step(&mut ws, j, &s, &ch[rng.random_range(0..ch.len())], &mut out);
        std::mem::swap(&mut s, &mut out);
    }
    (s, cost)
}

/// Every relaxation bound of `relax::tail` — a node's own bound (converged
/// or stopped after two iterations), a cut from another node of the same
/// depth, the linear bound of a descendant — against the exact remaining
/// optimum by exhaustion, on trace, weighted, per-slot and lqg objectives
/// (the lqg ones through the bounding problem, from `P̃`).
#[test]
fn every_relaxation_bound_is_at_most_the_true_remaining_optimum() {
    use gridpoll::relax::solvers::first_order::Stop;
    use gridpoll::relax::spec::SolveSettings;
    use gridpoll::relax::tail::TailRelaxation;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let converged = SolveSettings {
        fo_rel_gap: 1e-7,
        ..SolveSettings::default()
    };
    let early = SolveSettings {
        fo_max_iter: 2,
        ..SolveSettings::default()
    };
    let mut tight = 0;
    for seed in 0..16u64 {
        let n = 1 + (seed % 3) as usize;
        let k = 6;
        let s = 1 + (seed % 2) as usize;
        let p = match seed % 4 {
            0 => random_problem_with(20_000 + seed, n, 3, k, Objective::Trace, s, None),
            1 => random_problem_with(
                20_000 + seed,
                n,
                3,
                k,
                Objective::Weighted(random_psd_of_rank(seed, n, 1)),
                s,
                None,
            ),
            2 => random_problem_with(
                20_000 + seed,
                n,
                3,
                k,
                Objective::PerSlot(
                    (0..k)
                        .map(|j| random_psd_of_rank(seed + 3 * j as u64, n, n))
                        .collect(),
                ),
                s,
                None,
            ),
            _ => lqg_problem(20_000 + seed, n.max(2), 3, k, s, seed % 8 == 3),
        };
        let b = p.bounding_problem();
        let mut ws = CovWorkspace::new(p.n());
        for _ in 0..4 {
            let depth = rng.random_range(0..k);
            let (node, _) = random_node(&p, &mut rng, depth);
            let (other, _) = random_node(&p, &mut rng, depth);
            let truth = remaining_optimum(&p, &mut ws, depth, &node);
            let tol = 1e-9 * (1.0 + truth.abs());
            let tail = TailRelaxation::new(&b, depth).expect("relaxable");
            let own = tail
                .solve(&b, p.bounding_state(&node), None, &converged, Stop::never())
                .expect("solves");
            assert!(
                own.bound <= truth + tol,
                "seed {seed}: bound {} > {truth}",
                own.bound
            );
            if own.bound >= 0.95 * truth {
                tight += 1;
            }
            let stopped = tail
                .solve(&b, p.bounding_state(&node), None, &early, Stop::never())
                .expect("solves");
            assert!(
                stopped.bound <= truth + tol,
                "stopped bound {} > {truth}",
                stopped.bound
            );
            // A cut from another node of the same depth, at this node.
            let theirs = tail
                .solve(&b, p.bounding_state(&other), None, &early, Stop::never())
                .expect("solves");
            let j = tail
                .information(p.bounding_state(&node))
                .expect("information");
            let cut = theirs.cut.at(&j);
            assert!(cut <= truth + tol, "seed {seed}: cut {cut} > {truth}");
            let mut buf = vec![0.0; p.n() * p.n()];
            assert!(tail.information_into(&mut ws, p.bounding_state(&node), &mut buf));
            let cut2 = theirs.cut.at_slice(&buf);
            assert!((cut2 - cut).abs() <= 1e-9 * (1.0 + cut.abs()));
            // The linear bound of a random descendant, from this node.
            let len = rng.random_range(0..=(k - depth));
            let mut st = node.clone();
            let mut out = st.clone();
            let mut path_cost = 0.0;
            let mut choices = Vec::new();
            for j in depth..depth + len {
                let c = rng.random_range(0..p.choices(j).len());
                path_cost += p.step(&mut ws, j, &st, &p.choices(j)[c], &mut out);
                std::mem::swap(&mut st, &mut out);
                choices.push(c);
            }
            let desc_truth = path_cost + remaining_optimum(&p, &mut ws, depth + len, &st);
            for sol in [&own, &stopped] {
                let v = sol.descendant_bound(&choices);
                assert!(
                    v <= desc_truth + tol,
                    "seed {seed}: linear bound {v} > {desc_truth} ({} fixed slots)",
                    choices.len()
                );
            }
        }
    }
    assert!(
        tight > 8,
        "the bounds are not vacuous ({tight} of 64 within 5 %)"
    );
}

/// Workers change neither the schedule nor the bound nor any counter.
#[test]
fn one_two_and_four_threads_give_the_same_search() {
    let strip = |mut info: serde_json::Map<String, serde_json::Value>| {
        info.remove("search_seconds");
        if let Some(t) = info.get_mut("trace") {
            for pt in t.as_array_mut().expect("trace") {
                pt[0] = serde_json::Value::Null;
            }
        }
        info
    };
    let mut sc = paper();
    sc.model.horizon = 24;
    let problems = [
        sc.problem().expect("valid"),
        random_problem_with(31, 3, 4, 9, Objective::Trace, 2, None),
        lqg_problem(32, 3, 3, 9, 1, false),
    ];
    for p in &problems {
        let runs: Vec<Schedule> = [1usize, 2, 4]
            .iter()
            .map(|&t| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .expect("pool")
                    .install(|| Optimal::new(u64::MAX, None).schedule(p).expect("solves"))
            })
            .collect();
        for r in &runs[1..] {
            assert_eq!(r.slots, runs[0].slots);
            assert_eq!(
                r.lower_bound.map(f64::to_bits),
                runs[0].lower_bound.map(f64::to_bits)
            );
            assert_eq!(strip(r.info.clone()), strip(runs[0].info.clone()));
        }
        assert_eq!(runs[0].info["optimal"], true);
    }
}
