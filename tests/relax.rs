//! The relaxed convex schedule through the library: the certified bound
//! against brute force on random small systems (trace, weighted, per-slot
//! objectives, outages, several sensors per slot), tightness with fixed 0/1
//! weights, the roundings' admissibility and determinism, the polish's local
//! optimality, the singular-Q error, and the paper-scenario floor — for both
//! solvers of the relaxation (Clarabel's SDP, `relaxed-sdp…`, and the
//! first-order method, `relaxed-fo…`; `relaxed…` is whichever
//! `Solver::Auto` picks).
//!
//! Nothing here compares against numbers produced by this code: references
//! are brute force, `Problem::cost_of`, or independent re-enumerations.
//! A certified bound is a promise, so `LB ≤ optimum` is checked with no
//! slack at all; "the bound equals the cost" is checked to what each
//! solver's stopping rule justifies ([`sdp_tight`], [`fo_tight`]).

mod common;

use gridpoll::model::problem::{Problem, Selection};
use gridpoll::model::Objective;
use gridpoll::relax::polish::polish;
use gridpoll::relax::solvers;
use gridpoll::relax::spec::{RelaxSpec, SolveSettings, Solver};
use gridpoll::schedule::{from_name, Schedule, ScheduleError, SchedulerOptions};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Every relaxed rounding whose cost is checked against brute force, as a
/// name suffix after `relaxed` and the solver's infix.
const ROUNDINGS: &[&str] = &[
    "",
    "-argmax",
    "-sigma-delta",
    "-random",
    "-best",
    "-polish",
    "-sigma-delta-polish",
];

/// The solver infixes of the scheduler names: Clarabel, first-order, auto.
const SOLVERS: &[&str] = &["-sdp", "-fo", ""];

/// Clarabel's stopping tolerances, its defaults, which `sdp.rs` keeps: it
/// reports `Solved` once the duality gap is below `tol_gap_abs +
/// tol_gap_rel·|objective|` and the residuals below `tol_feas`, all 1e-8.
const CLARABEL_TOL: f64 = 1e-8;

/// How far below a schedule's exact cost `c` Clarabel's certified bound may
/// lie when the relaxation is tight: the gap tolerance, plus what the
/// certificate charges for the remaining dual residual over the region the
/// optimum lies in. Measured here at most 8 times the gap tolerance (7.8e-8
/// relative at `c = 3.6`, `fixing_the_weights…`; 6.1e-8 absolute at
/// `c = 0.04`, the sandwich cases), so 20 times it leaves a margin of 2.5.
fn sdp_tight(c: f64) -> f64 {
    20.0 * CLARABEL_TOL * (1.0 + c.abs())
}

/// The same for the first-order method: it stops when
/// `F_best − LB ≤ fo_rel_gap · F_best`, so that is its promise.
fn fo_tight(c: f64) -> f64 {
    SolveSettings::default().fo_rel_gap * c.abs()
}

/// The tightness tolerance at cost `c` of the solver a scheduler name uses.
fn tight_for(problem: &Problem, name: &str, c: f64) -> f64 {
    let clarabel = if name.starts_with("relaxed-sdp") {
        true
    } else if name.starts_with("relaxed-fo") {
        false
    } else {
        SolveSettings::default().solver_for(problem) == Solver::Clarabel
    };
    if clarabel {
        sdp_tight(c)
    } else {
        fo_tight(c)
    }
}

fn run(problem: &Problem, name: &str) -> Schedule {
    from_name(name, &SchedulerOptions::default())
        .and_then(|s| s.schedule(problem))
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn cost(problem: &Problem, s: &Schedule) -> f64 {
    problem.cost_of(&s.slots)
}

/// Relative slack for comparing two exact evaluations of covariances.
fn tol(x: f64) -> f64 {
    1e-9 * x.abs().max(1e-12)
}

/// Every selection has `s` distinct sorted sensors, all available.
fn assert_admissible(problem: &Problem, slots: &[Selection], who: &str) {
    assert_eq!(slots.len(), problem.horizon(), "{who}: horizon");
    for (k, sel) in slots.iter().enumerate() {
        assert_eq!(sel.len(), problem.slots_per_step, "{who}: slot {k} {sel:?}");
        assert!(
            sel.windows(2).all(|w| w[0] < w[1]),
            "{who}: slot {k} {sel:?}"
        );
        for &i in sel {
            assert!(problem.is_available(k, i), "{who}: S{} at slot {k}", i + 1);
        }
    }
}

/// LB ≤ brute-force optimum ≤ cost of every scheduler, and every schedule
/// admissible; every rounding of one solver reports that solver's one
/// bound, and the two solvers' bounds agree to their tolerances. Returns
/// (the bound of the automatic choice, optimum).
fn check_sandwich(problem: &Problem, what: &str) -> (f64, f64) {
    let opt = cost(problem, &run(problem, "brute-force"));
    for name in ["round-robin", "greedy", "sliding-d2"] {
        let s = run(problem, name);
        assert_admissible(problem, &s.slots, name);
        let c = cost(problem, &s);
        assert!(opt <= c + tol(c), "{what}: brute force {opt} > {name} {c}");
    }
    let mut bounds = Vec::new();
    for solver in SOLVERS {
        let mut lb: Option<f64> = None;
        for rounding in ROUNDINGS {
            let name = format!("relaxed{solver}{rounding}");
            let s = run(problem, &name);
            assert_admissible(problem, &s.slots, &name);
            let c = cost(problem, &s);
            assert!(opt <= c + tol(c), "{what}: brute force {opt} > {name} {c}");
            let b = s.lower_bound.expect("relaxed schedules carry a bound");
            assert!(b <= opt, "{what}: {name} bound {b} > optimum {opt}");
            // Every rounding of one solver rounds the same solve (Clarabel's
            // certificate charges its residual over a region sized by the
            // rounded schedule's cost, hence the small slack).
            if let Some(prev) = lb {
                assert!(
                    (b - prev).abs() <= 1e-9 * opt.max(1.0),
                    "{what}: {name} {b} vs {prev}"
                );
            }
            lb = Some(b);
        }
        bounds.push(lb.expect("at least one rounding"));
    }
    // Both bound the same relaxed optimum from below, each within its
    // stopping tolerance of it.
    let (sdp, fo) = (bounds[0], bounds[1]);
    assert!(
        (sdp - fo).abs() <= sdp_tight(opt) + fo_tight(opt),
        "{what}: Clarabel bound {sdp} vs first-order {fo}"
    );
    (bounds[2], opt)
}

#[test]
fn bound_is_below_brute_force_which_is_below_every_scheduler_on_random_systems() {
    let mut tight = 0;
    let mut cases = 0;
    for seed in 0..24u64 {
        let n = 1 + (seed % 3) as usize;
        let sensors = 1 + ((seed / 3) % 3) as usize;
        let k = 1 + ((seed * 7) % 6) as usize;
        let p = common::random_problem(500 + seed, n, sensors, k);
        let (lb, opt) = check_sandwich(&p, &format!("seed {seed} n {n} N {sensors} K {k}"));
        cases += 1;
        if (opt - lb) <= 1e-6 * opt {
            tight += 1;
        }
    }
    // Not all tight: the relaxation is a real relaxation on these systems.
    assert!(tight < cases, "every bound was tight — suspicious");
}

#[test]
fn with_one_sensor_the_bound_equals_the_cost() {
    for seed in 0..6u64 {
        let n = 1 + (seed % 3) as usize;
        let p = common::random_problem(900 + seed, n, 1, 6);
        for name in ["relaxed-sdp", "relaxed-fo", "relaxed"] {
            let s = run(&p, name);
            let c = cost(&p, &s);
            let lb = s.lower_bound.expect("bound");
            assert!(lb <= c, "seed {seed} {name}: {lb} > {c}");
            assert!(
                (c - lb) <= tight_for(&p, name, c),
                "seed {seed} {name}: bound {lb} vs cost {c}"
            );
        }
    }
}

/// A random admissible schedule.
fn random_schedule(problem: &Problem, seed: u64) -> Vec<Selection> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..problem.horizon())
        .map(|k| {
            let ch = problem.choices(k);
            ch[(rng.random::<u32>() as usize) % ch.len()].clone()
        })
        .collect()
}

/// Fixes the weights to `slots` — folded into the constants, and again as
/// variables pinned by equality rows, so both paths of the formulation are
/// checked against the exact cost.
fn fixed_relaxation_matches_cost(problem: &Problem, slots: &[Selection], what: &str) {
    for keep in [false, true] {
        let mut spec = RelaxSpec::whole(problem);
        spec.keep_fixed_as_variables = keep;
        for (k, sel) in slots.iter().enumerate() {
            spec.fix(k, sel).expect("slot in range");
        }
        fixed_spec_matches_cost(
            problem,
            &spec,
            slots,
            &format!("{what}, pinned vars {keep}"),
        );
    }
}

/// The SDP with every weight fixed (the formulation itself, so Clarabel).
fn fixed_spec_matches_cost(problem: &Problem, spec: &RelaxSpec, slots: &[Selection], what: &str) {
    let settings = SolveSettings {
        solver: Solver::Clarabel,
        ..SolveSettings::default()
    };
    let r = solvers::solve(problem, spec, &settings).expect("solved");
    let exact = problem.cost_of(slots);
    assert!(
        (r.primal_objective - exact).abs() <= sdp_tight(exact),
        "{what}: relaxed {} vs exact {exact}",
        r.primal_objective
    );
    let cert = r.certified_bound(problem, slots).expect("certificate");
    assert!(
        cert.bound <= exact,
        "{what}: bound {} > {exact}",
        cert.bound
    );
    assert!(
        exact - cert.bound <= sdp_tight(exact),
        "{what}: bound {} far below {exact} ({:.2e} relative)",
        cert.bound,
        (exact - cert.bound) / exact
    );
    // The fixed weights are reported as given.
    for (k, sel) in slots.iter().enumerate() {
        for i in 0..problem.n_sensors() {
            let want = if sel.contains(&i) { 1.0 } else { 0.0 };
            assert_eq!(r.weights[i][k], want, "{what}: weight S{} slot {k}", i + 1);
        }
    }
}

#[test]
fn fixing_the_weights_to_a_schedule_reproduces_its_exact_cost() {
    for seed in 0..8u64 {
        let n = 1 + (seed % 3) as usize;
        let p = common::random_problem(1300 + seed, n, 3, 6);
        let slots = random_schedule(&p, seed);
        fixed_relaxation_matches_cost(&p, &slots, &format!("trace seed {seed}"));
    }
    // Weighted with a singular W, and per-slot weights ending in W_K = 0 (as
    // the LQG weights do): the factored epigraph stays tight.
    for seed in 0..4u64 {
        let w = common::random_psd_of_rank(seed, 3, 2);
        let p = common::random_problem_with(1400 + seed, 3, 3, 5, Objective::Weighted(w), 1, None);
        fixed_relaxation_matches_cost(&p, &random_schedule(&p, seed), "weighted rank 2");
        let mut ws: Vec<DMatrix<f64>> = (0..5)
            .map(|k| common::random_psd_of_rank(10 * seed + k, 3, 3))
            .collect();
        ws[4] = DMatrix::zeros(3, 3);
        let p = common::random_problem_with(1500 + seed, 3, 3, 5, Objective::PerSlot(ws), 1, None);
        fixed_relaxation_matches_cost(&p, &random_schedule(&p, seed), "per-slot");
    }
}

/// A sensor that sees everything precisely and one that sees nothing: the
/// relaxation, with its weights free, must put all weight on the first
/// (any weight on the useless one is information lost), so the bound equals
/// the cost of always polling it — through the free-weight path.
#[test]
fn a_dominant_sensor_takes_all_the_free_weight_and_the_bound_is_tight() {
    use gridpoll::model::Sensor;
    for seed in 0..4u64 {
        let n = 1 + (seed % 3) as usize;
        let mut model = common::random_model(2500 + seed, n, 1, 5);
        model.sensors = vec![
            Sensor::new("blind", DMatrix::zeros(1, n), DMatrix::identity(1, 1)).expect("PD R"),
            Sensor::new(
                "all",
                DMatrix::identity(n, n),
                DMatrix::identity(n, n) * 0.3,
            )
            .expect("PD R"),
        ];
        let p = Problem::new(model, Objective::Trace, 1, vec![0, 1], None).expect("problem");
        let always = vec![vec![1usize]; 5];
        let exact = p.cost_of(&always);
        for name in ["relaxed-sdp-argmax", "relaxed-fo-argmax"] {
            let s = run(&p, name);
            let lb = s.lower_bound.expect("bound");
            assert!(lb <= exact, "seed {seed} {name}: bound {lb} > {exact}");
            assert!(
                exact - lb <= tight_for(&p, name, exact),
                "seed {seed} {name}: bound {lb} vs {exact}"
            );
            assert_eq!(s.slots, always, "{name}");
            let w = s.info["relaxed_weights"].as_array().expect("array");
            let all = w[1].as_array().expect("sensor row");
            for (k, v) in all.iter().enumerate() {
                assert!(v.as_f64().expect("number") > 1.0 - 1e-6, "{name} slot {k}");
            }
        }
    }
}

#[test]
fn weighted_and_per_slot_objectives_keep_the_bound_below_the_optimum() {
    for seed in 0..5u64 {
        let rank = 1 + (seed % 3) as usize;
        let w = common::random_psd_of_rank(70 + seed, 3, rank);
        let p = common::random_problem_with(1600 + seed, 3, 3, 5, Objective::Weighted(w), 1, None);
        check_sandwich(&p, &format!("weighted rank {rank} seed {seed}"));
        let ws: Vec<DMatrix<f64>> = (0..5)
            .map(|k| {
                if k == 4 {
                    DMatrix::zeros(3, 3)
                } else {
                    common::random_psd_of_rank(80 + 10 * seed + k, 3, 1 + (k as usize % 3))
                }
            })
            .collect();
        let p = common::random_problem_with(1700 + seed, 3, 3, 5, Objective::PerSlot(ws), 1, None);
        check_sandwich(&p, &format!("per-slot seed {seed}"));
    }
}

#[test]
fn an_indefinite_weight_is_refused() {
    let mut w = DMatrix::identity(2, 2);
    w[(1, 1)] = -0.5;
    let p = common::random_problem_with(1, 2, 2, 3, Objective::Weighted(w), 1, None);
    let err = from_name("relaxed", &SchedulerOptions::default())
        .and_then(|s| s.schedule(&p))
        .expect_err("must fail");
    assert!(err.to_string().contains("positive semidefinite"), "{err}");
}

#[test]
fn unavailable_sensors_get_zero_weight_and_are_never_scheduled() {
    for seed in 0..4u64 {
        let k = 6;
        // S2 out in slots 2–4, S1 out in slot 6.
        let mut avail = vec![vec![true; 3]; k];
        for row in avail.iter_mut().take(4).skip(1) {
            row[1] = false;
        }
        avail[5][0] = false;
        let p = common::random_problem_with(
            1800 + seed,
            2,
            3,
            k,
            Objective::Trace,
            1,
            Some(avail.clone()),
        );
        check_sandwich(&p, &format!("outage seed {seed}"));
        let s = run(&p, "relaxed");
        let w = s.info["relaxed_weights"].as_array().expect("array");
        for (slot, row) in avail.iter().enumerate() {
            for (i, &ok) in row.iter().enumerate() {
                let v = w[i][slot].as_f64().expect("number");
                if !ok {
                    assert_eq!(v, 0.0, "S{} slot {slot}", i + 1);
                }
            }
        }
    }
}

#[test]
fn several_sensors_per_slot_round_to_subsets() {
    for seed in 0..4u64 {
        let p = common::random_problem_with(1900 + seed, 3, 3, 5, Objective::Trace, 2, None);
        check_sandwich(&p, &format!("s = 2 seed {seed}"));
        let s = run(&p, "relaxed-sigma-delta");
        let w = s.info["relaxed_weights"].as_array().expect("array");
        for k in 0..p.horizon() {
            let sum: f64 = w.iter().map(|row| row[k].as_f64().expect("number")).sum();
            assert!((sum - 2.0).abs() < 1e-6, "slot {k}: weights sum to {sum}");
        }
    }
    // s = 2 of 4 with an outage leaving exactly two: the slot is forced.
    let mut avail = vec![vec![true; 4]; 4];
    avail[2] = vec![true, false, true, false];
    let p = common::random_problem_with(2000, 2, 4, 4, Objective::Trace, 2, Some(avail));
    check_sandwich(&p, "s = 2 of 4 with outage");
    assert_eq!(run(&p, "relaxed-random").slots[2], vec![0, 2]);
}

#[test]
fn a_singular_or_ill_conditioned_q_gives_the_clear_error() {
    let mut model = common::random_model(3, 3, 2, 4);
    model.q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.1, 0.0, 0.2]));
    let p = Problem::new(model.clone(), Objective::Trace, 1, vec![0, 1], None).expect("problem");
    let msg = match from_name("relaxed", &SchedulerOptions::default()).and_then(|s| s.schedule(&p))
    {
        Err(ScheduleError::Failed(m)) => m,
        other => panic!("expected Failed, got {other:?}"),
    };
    assert!(msg.contains("positive definite process noise Q"), "{msg}");
    assert!(
        msg.contains("not be a lower bound") || msg.contains("not a lower bound"),
        "{msg}"
    );
    // Brute force still works on the same problem: the error is the relaxation's.
    run(&p, "brute-force");
    model.q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 1e-10, 1.0]));
    let p = Problem::new(model, Objective::Trace, 1, vec![0, 1], None).expect("problem");
    let err = from_name("relaxed", &SchedulerOptions::default())
        .and_then(|s| s.schedule(&p))
        .expect_err("must fail");
    assert!(err.to_string().contains("condition number"), "{err}");
}

#[test]
fn randomised_rounding_is_deterministic_for_a_seed() {
    let p = common::random_problem(2100, 3, 3, 6);
    let a = run(&p, "relaxed-random");
    let b = run(&p, "relaxed-random");
    assert_eq!(a.slots, b.slots);
    let opts = SchedulerOptions {
        seed: 99,
        ..SchedulerOptions::default()
    };
    let c = from_name("relaxed-random", &opts)
        .and_then(|s| s.schedule(&p))
        .expect("schedule");
    let d = from_name("relaxed-random", &opts)
        .and_then(|s| s.schedule(&p))
        .expect("schedule");
    assert_eq!(c.slots, d.slots);
}

#[test]
fn receding_rounding_is_admissible_and_above_the_bound() {
    let mut avail = vec![vec![true; 3]; 4];
    avail[1][2] = false;
    let p = common::random_problem_with(2200, 2, 3, 4, Objective::Trace, 1, Some(avail));
    let (lb, opt) = check_sandwich(&p, "receding problem");
    for name in ["relaxed-receding", "relaxed-receding-polish"] {
        let s = run(&p, name);
        assert_admissible(&p, &s.slots, name);
        let c = cost(&p, &s);
        assert!(opt <= c + tol(c));
        assert!((s.lower_bound.expect("bound") - lb).abs() <= 1e-9 * opt);
        assert_eq!(s.info["receding_solves"], 3);
    }
}

/// The polish tests' case `seed`: a random 3-state, 3-sensor problem over
/// six slots and a random start on it.
fn polish_case(seed: u64) -> (Problem, Vec<Selection>) {
    let p = common::random_problem(2300 + seed, 3, 3, 6);
    let start = random_schedule(&p, 7 + seed);
    (p, start)
}

#[test]
fn polish_never_raises_the_cost_and_stops_at_a_local_optimum() {
    for seed in 0..6u64 {
        let (p, start) = polish_case(seed);
        let start_cost = p.cost_of(&start);
        let out = polish(&p, start.clone(), 100);
        assert_admissible(&p, &out.slots, "polish");
        assert!((out.cost - p.cost_of(&out.slots)).abs() <= tol(out.cost));
        assert!(out.cost <= start_cost + tol(start_cost));
        assert!((out.start_cost - start_cost).abs() <= tol(start_cost));
        assert!(out.passes < 100, "did not converge");
        // No single replacement or swap improves it (re-enumerated here).
        let base = out.cost;
        for k in 0..p.horizon() {
            for c in p.choices(k) {
                let mut alt = out.slots.clone();
                alt[k] = c.clone();
                assert!(p.cost_of(&alt) >= base - 1e-9 * base, "replace at {k}");
            }
            for l in k + 1..p.horizon() {
                let mut alt = out.slots.clone();
                alt.swap(k, l);
                assert!(p.cost_of(&alt) >= base - 1e-9 * base, "swap {k} {l}");
            }
        }
    }
}

/// Oracle: counting by hand. A sensor that sees every state with noise
/// `1e-9·I` and one that sees the same with noise `1e9·I`: the first one's
/// schedule is optimal, and a move to the second is abandoned after its
/// first step, whose cost alone (about `trace Q`) exceeds the whole
/// remaining schedule's (about `1e-9` a slot). Started at the optimum, the
/// polish fills its cache (K steps), evaluates one replacement a slot (one
/// step each), takes no move and ends after one pass: `2K` steps. Fails
/// when either count is dropped.
#[test]
fn a_polish_that_finds_nothing_takes_the_steps_counted_by_hand() {
    for (seed, k) in [(1u64, 3usize), (2, 5), (3, 8)] {
        let mut model = common::random_model(seed, 2, 2, k);
        let eye = DMatrix::<f64>::identity(2, 2);
        model.sensors = [1e-9, 1e9]
            .iter()
            .enumerate()
            .map(|(i, &r)| {
                gridpoll::model::Sensor::new(format!("S{}", i + 1), eye.clone(), &eye * r)
                    .expect("PD")
            })
            .collect();
        let p = Problem::new(model, Objective::Trace, 1, vec![0, 1], None).expect("valid");
        let out = polish(&p, vec![vec![0]; k], 10);
        assert_eq!(out.slots, vec![vec![0]; k], "K = {k}");
        assert_eq!((out.passes, out.replaces, out.swaps), (1, 0, 0), "K = {k}");
        assert_eq!(out.steps, 2 * k as u64, "K = {k}");
    }
}

/// Oracle: the documented contract of `polish_until`, against the plain
/// `polish` of the same start. A deadline an hour away changes nothing (the
/// same moves, the same schedule, not `stopped`); a deadline already past
/// stops it before its first move (the start back, `stopped`). Fails when
/// the clock's comparison is turned round.
#[test]
fn a_polish_deadline_stops_it_only_once_it_has_passed() {
    use gridpoll::relax::polish::polish_until;
    use std::time::{Duration, Instant};
    for seed in 0..3u64 {
        let (p, start) = polish_case(seed);
        let plain = polish(&p, start.clone(), 100);
        assert!(
            plain.replaces + plain.swaps > 0,
            "seed {seed}: no move to stop"
        );
        let later = Instant::now() + Duration::from_secs(3600);
        let timed = polish_until(&p, start.clone(), 100, Some(later), None);
        assert!(!timed.stopped, "seed {seed}");
        assert_eq!(timed.slots, plain.slots, "seed {seed}");
        assert_eq!((timed.replaces, timed.swaps), (plain.replaces, plain.swaps));
        let past = polish_until(&p, start.clone(), 100, Some(Instant::now()), None);
        assert!(past.stopped, "seed {seed}");
        assert_eq!(past.slots, start, "seed {seed}");
        assert_eq!((past.replaces, past.swaps), (0, 0), "seed {seed}");
    }
}

/// Two sensors that see every state, the second with its noise lowered by
/// `factor` (`1.0`: the same sensor twice), on a system whose costs are
/// about `1e7`, from a random seed.
fn near_twins(seed: u64, k: usize, factor: f64) -> Problem {
    let mut model = common::random_model(seed, 2, 2, k);
    model.q *= 1e7;
    model.p0 *= 1e7;
    let eye = DMatrix::<f64>::identity(2, 2);
    let r = &model.sensors[0].r.clone_owned();
    let r = if r.nrows() == 2 {
        r.clone()
    } else {
        &eye * r[(0, 0)]
    };
    model.sensors = [1.0, factor]
        .iter()
        .enumerate()
        .map(|(i, &f)| {
            gridpoll::model::Sensor::new(format!("S{}", i + 1), eye.clone(), &r * (1e7 * f))
                .expect("PD")
        })
        .collect();
    Problem::new(model, Objective::Trace, 1, vec![0, 1], None).expect("valid")
}

/// Oracle: the module's contract, a move is taken only when it lowers the
/// cost by more than `1e-12` of it. With the same sensor twice every
/// replacement costs exactly what it replaces; with the second's noise
/// lowered by `1e-13` a replacement gains about `1e-14` of the cost (checked
/// here with `Problem::cost_of`): neither is taken, and the start comes back
/// after one pass. Fails when the threshold lets equal or barely better
/// moves through (its sign or its scale changed).
#[test]
fn a_polish_takes_no_move_that_gains_less_than_its_threshold() {
    for (seed, factor) in [(4u64, 1.0), (5, 1.0 - 1e-13), (6, 1.0 - 1e-13)] {
        let k = 4;
        let p = near_twins(seed, k, factor);
        let start = vec![vec![0]; k];
        let base = p.cost_of(&start);
        let mut moved = start.clone();
        moved[0] = vec![1];
        let gain = (base - p.cost_of(&moved)) / base;
        assert!(
            (0.0..1e-12).contains(&gain) && base > 1e6,
            "seed {seed}: gain {gain}, cost {base}"
        );
        if factor < 1.0 {
            assert!(gain > 0.0, "seed {seed}: the better twin gains nothing");
        }
        let out = polish(&p, start.clone(), 10);
        assert_eq!(out.slots, start, "seed {seed}: gain {gain}");
        assert_eq!(
            (out.passes, out.replaces, out.swaps),
            (1, 0, 0),
            "seed {seed}"
        );
    }
}

/// Oracle: the contracts of `max_passes` and `max_steps` together. A step
/// budget of at most two thirds of what the first pass alone takes (measured
/// by a polish capped at one pass; its last moves, one slot's, take a few
/// steps) ends the search inside that pass, in most cases after it has taken
/// a move: one pass, `out_of_steps`, and no more steps than the budget plus
/// one move's evaluation and the refresh of the cache after it (at most `K`
/// steps each). Fails when a pass cut short by the budget lets another begin.
#[test]
fn a_step_budget_spent_in_the_first_pass_ends_the_polish_there() {
    use gridpoll::relax::polish::polish_until;
    let mut cut = 0;
    for seed in 0..6u64 {
        let (p, start) = polish_case(seed);
        let first = polish(&p, start.clone(), 1);
        for budget in [first.steps / 4, first.steps / 2, first.steps * 2 / 3] {
            let out = polish_until(&p, start.clone(), 100, None, Some(budget));
            assert!(out.out_of_steps, "seed {seed}: budget {budget}");
            assert_eq!(out.passes, 1, "seed {seed}: budget {budget}");
            let k = p.horizon() as u64;
            assert!(
                out.steps < budget + 2 * k,
                "seed {seed}: {} > {budget}",
                out.steps
            );
            cut += usize::from(out.replaces + out.swaps > 0);
        }
    }
    assert!(
        cut > 3,
        "only {cut} budgets cut a pass that had taken a move"
    );
}

/// Oracle: the contract of `max_passes`. Random starts that take moves in
/// each of several passes, polished with at most 1, 2 and 3 passes, use no
/// more than allowed, and at least one.
#[test]
fn a_polish_makes_at_most_the_passes_it_is_given() {
    let mut capped = 0;
    for seed in 0..6u64 {
        let (p, start) = polish_case(seed);
        let free = polish(&p, start.clone(), 100).passes;
        for max in 1..=3 {
            let out = polish(&p, start.clone(), max);
            assert!(
                (1..=max).contains(&out.passes),
                "seed {seed}: {} of {max}",
                out.passes
            );
            capped += usize::from(free > max);
        }
    }
    assert!(capped > 0, "no search needed more passes than it was given");
}

#[test]
fn every_relaxed_schedule_reports_the_documented_info() {
    let p = common::random_problem(2400, 2, 3, 5);
    for solver in SOLVERS {
        for rounding in ROUNDINGS.iter().chain(&["-receding"]) {
            let name = format!("relaxed{solver}{rounding}");
            let sched = from_name(&name, &SchedulerOptions::default()).expect("known name");
            let label = sched.label();
            assert!(
                label.chars().all(|c| c.is_ascii_alphanumeric() || c == '-'),
                "label {label} is not entity-path safe"
            );
            let s = sched.schedule(&p).expect("schedule");
            assert_eq!(s.scheduler, label);
            assert!(s.lower_bound.is_some());
            for key in [
                "relaxed_weights",
                "rounding",
                "solver_status",
                "solver_iterations",
                "solve_seconds",
                "relaxed_objective",
                "relaxation_solver",
            ] {
                assert!(s.info.contains_key(key), "{name}: no {key}");
            }
            // Each solver's status for a finished solve (the first-order
            // method may also stop once its bound is close enough against
            // greedy's certified gap, when greedy is a start).
            let statuses: &[&str] = match s.info["relaxation_solver"].as_str() {
                Some("clarabel") => &["Solved"],
                Some("first-order") if s.info.contains_key("greedy_cost") => {
                    &["Converged", "IncumbentGap"]
                }
                Some("first-order") => &["Converged"],
                other => panic!("{name}: relaxation_solver {other:?}"),
            };
            let st = s.info["solver_status"].as_str().unwrap_or("");
            assert!(statuses.contains(&st), "{name}: status {st}");
            let w = s.info["relaxed_weights"].as_array().expect("array");
            assert_eq!(w.len(), 3, "sensor rows");
            assert!(w.iter().all(|r| r.as_array().map(|r| r.len()) == Some(5)));
        }
    }
    assert!(matches!(
        from_name("relaxed-nonsense", &SchedulerOptions::default()),
        Err(ScheduleError::Unknown(_))
    ));
}

#[test]
fn paper_relaxed_schedule_is_no_worse_than_sliding_d5_and_the_bound_is_below_both() {
    let p = common::paper().problem().expect("paper problem");
    assert_eq!(p.horizon(), 40);
    let relaxed = run(&p, "relaxed");
    let sliding = run(&p, "sliding-d5");
    let (cr, cs) = (cost(&p, &relaxed), cost(&p, &sliding));
    let lb = relaxed.lower_bound.expect("bound");
    assert!(cr <= cs + tol(cs), "relaxed {cr} > sliding-d5 {cs}");
    assert!(lb < cr && lb < cs, "bound {lb} vs {cr}, {cs}");
    assert_admissible(&p, &relaxed.slots, "relaxed");
}

/// A random problem with a symmetric, coupled `A` (`n = 7`, 3 sensors): what
/// the polish judges in `A`'s eigenbasis.
fn symmetric_problem(seed: u64, objective: Objective, k: usize) -> Problem {
    use gridpoll::model::events::{NoiseRegime, Timeline};
    let n = 7;
    let mut model = common::random_model(seed, n, 3, k);
    model.a = (&model.a + model.a.transpose()) * (0.5 / (n as f64).sqrt());
    // A noise change halfway, so the rotated regimes are read too.
    let sensors = model
        .sensors
        .iter()
        .map(|s| gridpoll::model::Sensor::new(s.name.clone(), s.h.clone(), &s.r * 3.0).expect("PD"))
        .collect();
    let timeline = Timeline {
        regimes: vec![NoiseRegime {
            from: k / 2,
            q: &model.q * 2.0,
            sensors,
        }],
        ..Timeline::default()
    };
    Problem::with_timeline(model, objective, 1, vec![0, 1, 2], &timeline).expect("valid problem")
}

#[test]
fn the_eigenbasis_problem_costs_every_schedule_as_the_problem_does() {
    let k = 10;
    let weight = |seed: u64| common::random_psd_of_rank(seed, 7, 7);
    for seed in 0..3u64 {
        let objectives = [
            Objective::Trace,
            Objective::Weighted(weight(seed)),
            Objective::PerSlot((0..k as u64).map(|j| weight(seed * 100 + j)).collect()),
            Objective::Lqg((0..k as u64).map(|j| weight(seed * 200 + j)).collect()),
        ];
        for objective in objectives {
            let label = objective.label();
            let p = symmetric_problem(2500 + seed, objective, k);
            let rotated = p.in_eigenbasis().expect("symmetric, coupled, n > 5");
            assert!(gridpoll::util::linalg::is_diagonal(&rotated.model.a));
            // A tail from a node's state rotates its start state too.
            let state = p.evaluate(&random_schedule(&p, seed)[..3]).0;
            let mut node = p.initial_state();
            node[..49].copy_from_slice(&state[2]);
            let tail = p.tail_from_state(3, &node, 6);
            let rotated_tail = tail.in_eigenbasis().expect("the tail's A is the root's");
            for (q, r) in [(&p, &rotated), (&tail, &rotated_tail)] {
                for s in 0..20 {
                    let slots = random_schedule(q, 10 * seed + s);
                    let (own, there) = (q.cost_of(&slots), r.cost_of(&slots));
                    assert!(
                        (own - there).abs() <= 1e-12 * own.abs(),
                        "{label}, seed {seed}: {own} against {there} in the eigenbasis"
                    );
                }
            }
        }
    }
    // Where the eigenbasis does not apply or pay: no rotation.
    let mut p = symmetric_problem(2510, Objective::Trace, k);
    p.model.a[(0, 1)] += 1e-3;
    assert!(p.in_eigenbasis().is_none(), "A not symmetric");
    p.model.a = DMatrix::identity(7, 7) * 0.98;
    assert!(p.in_eigenbasis().is_none(), "A diagonal");
    let mut small = common::random_problem(2511, 5, 3, k);
    small.model.a = &small.model.a + small.model.a.transpose();
    assert!(
        small.in_eigenbasis().is_none(),
        "n = 5: the fixed-size kernels"
    );
}

/// The polish's move order (module docs of `relax::polish`) written plainly:
/// every move's cost recomputed from scratch in the problem's own
/// coordinates, taken when it is below the incumbent by more than `1e-12`;
/// with the replacements and the swaps it took.
fn plain_polish(
    problem: &Problem,
    mut slots: Vec<Selection>,
    max_passes: usize,
) -> (Vec<Selection>, usize, usize) {
    let (mut replaces, mut swaps) = (0, 0);
    let better = |alt: &[Selection], cost: f64| problem.cost_of(alt) < cost - 1e-12 * cost.abs();
    let admissible = |k: usize, sel: &Selection| sel.iter().all(|&i| problem.is_available(k, i));
    for _ in 0..max_passes {
        let mut improved = false;
        for k in 0..problem.horizon() {
            for cand in problem.choices(k) {
                let mut alt = slots.clone();
                alt[k] = cand.clone();
                if *cand != slots[k] && better(&alt, problem.cost_of(&slots)) {
                    slots = alt;
                    replaces += 1;
                    improved = true;
                }
            }
            for l in k + 1..problem.horizon() {
                if slots[k] == slots[l] || !admissible(k, &slots[l]) || !admissible(l, &slots[k]) {
                    continue;
                }
                let mut alt = slots.clone();
                alt.swap(k, l);
                if better(&alt, problem.cost_of(&slots)) {
                    slots = alt;
                    swaps += 1;
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
    (slots, replaces, swaps)
}

/// Oracle: [`plain_polish`], the move order written plainly. On random
/// systems (judged in their own coordinates) the polish takes the same moves,
/// as many replacements and swaps, to the same schedule.
#[test]
fn the_polish_takes_the_moves_of_the_plain_search() {
    let (mut replaces, mut swaps) = (0, 0);
    for seed in 0..6u64 {
        let (p, start) = polish_case(seed);
        assert!(p.in_eigenbasis().is_none());
        let out = polish(&p, start.clone(), 100);
        let plain = plain_polish(&p, start, 100);
        assert_eq!((out.slots, out.replaces, out.swaps), plain, "seed {seed}");
        replaces += plain.1;
        swaps += plain.2;
    }
    assert!(
        replaces > 0 && swaps > 0,
        "{replaces} replacements, {swaps} swaps"
    );
}

#[test]
fn the_polish_judged_in_the_eigenbasis_takes_the_moves_of_the_plain_search() {
    let mut moves = 0;
    for seed in 0..4u64 {
        for objective in [
            Objective::Trace,
            Objective::Weighted(common::random_psd_of_rank(seed, 7, 3)),
        ] {
            let p = symmetric_problem(2600 + seed, objective, 12);
            assert!(p.in_eigenbasis().is_some());
            let start = random_schedule(&p, 40 + seed);
            let out = polish(&p, start.clone(), 100);
            let (plain, replaces, swaps) = plain_polish(&p, start.clone(), 100);
            assert_eq!(out.slots, plain, "seed {seed}");
            assert_eq!((out.replaces, out.swaps), (replaces, swaps), "seed {seed}");
            // The costs are reported in the problem's coordinates.
            assert_eq!(out.cost.to_bits(), p.cost_of(&out.slots).to_bits());
            assert_eq!(out.start_cost.to_bits(), p.cost_of(&start).to_bits());
            moves += out.replaces + out.swaps;
        }
    }
    assert!(moves > 10, "the starts were improved ({moves} moves)");
}
