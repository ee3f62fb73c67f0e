//! Exact expected cost by moment propagation against two independent
//! derivations: the Monte Carlo mean, and the separation-principle
//! decomposition `E[J] = const + Σ trace(Γ_k P_k)` for a consistent prior.

mod common;

use common::{paper, random_model};
use gridpoll::model::lqr;
use gridpoll::model::problem::Problem;
use gridpoll::model::Objective;
use gridpoll::schedule::{self, SchedulerOptions};
use gridpoll::sim::closed_loop::{monte_carlo, SimConfig};
use gridpoll::sim::expected::{expected_cost, Prior};

fn slots(problem: &Problem, name: &str) -> Vec<Vec<usize>> {
    schedule::from_name(name, &SchedulerOptions::default())
        .unwrap()
        .schedule(problem)
        .unwrap()
        .slots
}

/// The Monte Carlo mean must sit within its 95 % CI of the exact value. The
/// seeds are fixed, so this is deterministic; with six checks a fair test
/// would fail by chance with probability ≈ 26 %, so a failure here is worth
/// a look but the assertion uses the 99.9 % half-width (3.29/1.96 of the 95 %).
#[test]
fn monte_carlo_mean_agrees_with_the_exact_expected_cost() {
    let s = paper();
    let paper_problem = s.problem().unwrap();
    let paper_lqr = s.lqr().unwrap();
    let coupled = random_model(21, 3, 3, 25);
    let coupled_lqr =
        lqr::finite_horizon(&coupled.a, &coupled.b, &coupled.d, &coupled.e, 25).unwrap();
    let coupled_problem = Problem::new(coupled, Objective::Trace, 1, vec![0, 1, 2], None).unwrap();
    let cfg = SimConfig {
        runs: 4000,
        seed: 77,
        keep_example: false,
        keep_bands: false,
    };
    let mut inside95 = 0;
    for (problem, lqr) in [
        (&paper_problem, &paper_lqr),
        (&coupled_problem, &coupled_lqr),
    ] {
        for name in ["round-robin", "greedy", "sliding-d3"] {
            let sl = slots(problem, name);
            let exact = expected_cost(problem, lqr, &sl, Prior::Fixed);
            let mc = monte_carlo(problem, lqr, &sl, &cfg);
            let half95 = mc.mean.hi - mc.mean.mean;
            let err = (mc.mean.mean - exact).abs();
            assert!(
                err <= half95 * 3.29 / 1.96,
                "{name}: MC {} ± {half95} vs exact {exact}",
                mc.mean.mean
            );
            if err <= half95 {
                inside95 += 1;
            }
        }
    }
    assert!(inside95 >= 5, "only {inside95}/6 inside the 95 % CI");
}

#[test]
fn decomposition_matches_moment_propagation_for_a_consistent_prior() {
    for seed in [3u64, 8, 13] {
        let model = random_model(seed, 3, 3, 12);
        let lqr = lqr::finite_horizon(&model.a, &model.b, &model.d, &model.e, 12).unwrap();
        let weights = lqr::lqg_weights(&model, &lqr);
        let problem =
            Problem::new(model, Objective::PerSlot(weights), 1, vec![0, 1, 2], None).unwrap();
        let a = slots(&problem, "round-robin");
        let b = slots(&problem, "greedy");
        let c: Vec<Vec<usize>> = (0..12).map(|k| vec![(k * 7 + 1) % 3]).collect();
        let ej = |s: &[Vec<usize>]| expected_cost(&problem, &lqr, s, Prior::Consistent);
        // Σ trace(Γ_k P_k) is the PerSlot objective itself.
        for (x, y) in [(&a, &b), (&a, &c), (&b, &c)] {
            let lhs = ej(x) - ej(y);
            let rhs = problem.cost_of(x) - problem.cost_of(y);
            assert!(
                (lhs - rhs).abs() < 1e-8 * ej(x).abs().max(1.0),
                "seed {seed}: {lhs} vs {rhs}"
            );
        }
        assert!(
            (problem.cost_of(&a) - problem.cost_of(&c)).abs() > 1e-9,
            "schedules must differ"
        );
    }
}

#[test]
fn lqg_sliding_schedule_is_no_worse_in_expected_cost_on_the_paper() {
    let mut s = paper();
    let lqr = s.lqr().unwrap();
    let trace_problem = s.problem().unwrap();
    s.objective = gridpoll::scenario::ObjectiveSpec::Lqg;
    let lqg_problem = s.problem().unwrap();
    let trace_sched = slots(&trace_problem, "sliding-d5");
    let lqg_sched = slots(&lqg_problem, "sliding-d5");
    let ej_trace = expected_cost(&trace_problem, &lqr, &trace_sched, Prior::Fixed);
    let ej_lqg = expected_cost(&trace_problem, &lqr, &lqg_sched, Prior::Fixed);
    assert!(
        ej_lqg <= ej_trace * (1.0 + 1e-12),
        "lqg {ej_lqg} vs trace {ej_trace}"
    );
}

#[test]
fn lqg_objective_is_exactly_the_schedule_dependent_part_of_expected_cost() {
    // For the paper's inconsistent prior (x̂0 = 0 far from x0, P0 = I) the
    // true-error objective Σ trace(Γ_k P̃_k) differs from E[J] only by a constant.
    let mut s = paper();
    let lqr = s.lqr().unwrap();
    s.objective = gridpoll::scenario::ObjectiveSpec::Lqg;
    let problem = s.problem().unwrap();
    let scheds: Vec<Vec<Vec<usize>>> = ["round-robin", "greedy", "sliding-d3"]
        .iter()
        .map(|n| slots(&problem, n))
        .collect();
    let ej: Vec<f64> = scheds
        .iter()
        .map(|x| expected_cost(&problem, &lqr, x, Prior::Fixed))
        .collect();
    let obj: Vec<f64> = scheds.iter().map(|x| problem.cost_of(x)).collect();
    for i in 1..3 {
        let lhs = ej[i] - ej[0];
        let rhs = obj[i] - obj[0];
        assert!((lhs - rhs).abs() < 1e-7 * ej[0], "{i}: {lhs} vs {rhs}");
        assert!(lhs.abs() > 1.0, "the schedules must matter");
    }
}
