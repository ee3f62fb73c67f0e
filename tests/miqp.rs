//! The mixed-integer program over the linear estimator's coefficients (Dutta,
//! Wilde & Smith's formulation, `miqp` and `miqp-perspective`) against
//! references outside it: the formulation's value at every 0/1 assignment
//! against the textbook Kalman filter of `tests/common/kalman.rs`; searches
//! started from round-robin's and from the worst schedule, on problems where
//! greedy (the default start) is not optimal, against enumeration; the
//! stopped searches' bounds against the enumerated optimum; the coefficient
//! and nonzero counts against their closed forms; and the perspective root
//! against the SDP relaxation of `relaxed`.

mod common;

use common::{alternating_outages, objective, paper, random_model, Obj};
use gridpoll::model::events::Timeline;
use gridpoll::model::problem::{Problem, Selection};
use gridpoll::model::{Model, Objective};
use gridpoll::schedule::miqp::formulation::{Estimation, Form, MAX_HESSIAN_NNZ};
use gridpoll::schedule::miqp::Miqp;
use gridpoll::schedule::{from_name, Schedule, ScheduleError, Scheduler, SchedulerOptions};

const SENSORS: usize = 4;

/// A random problem with its model and objective as written (the Kalman
/// reference reads them), `k` slots of `s` sensors among `sensors`.
fn case(
    seed: u64,
    obj: Obj,
    sensors: usize,
    k: usize,
    s: usize,
    outages: bool,
) -> (Problem, Model, Objective) {
    let n = 2 + (seed % 2) as usize;
    let mut model = random_model(seed, n, sensors, k);
    let objective = objective(obj, &mut model, seed, k);
    let timeline = Timeline {
        availability: outages.then_some(alternating_outages(k, sensors)),
        ..Timeline::default()
    };
    let p = Problem::with_timeline(
        model.clone(),
        objective.clone(),
        s,
        (0..sensors).collect(),
        &timeline,
    )
    .expect("valid problem");
    (p, model, objective)
}

fn problem(seed: u64, obj: Obj, s: usize, outages: bool) -> Problem {
    case(seed, obj, SENSORS, 4, s, outages).0
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-7 * (1.0 + b.abs())
}

/// Every schedule of `p` with its cost, by enumeration of the choices.
fn all_schedules(p: &Problem) -> Vec<(Vec<Selection>, f64)> {
    let mut out = Vec::new();
    let mut cur = vec![0usize; p.horizon()];
    loop {
        let slots: Vec<Selection> = (0..p.horizon())
            .map(|k| p.choices(k)[cur[k]].clone())
            .collect();
        let c = p.cost_of(&slots);
        out.push((slots, c));
        let mut k = 0;
        loop {
            if k == p.horizon() {
                return out;
            }
            cur[k] += 1;
            if cur[k] < p.choices(k).len() {
                break;
            }
            cur[k] = 0;
            k += 1;
        }
    }
}

/// Random problems on which greedy's schedule, the search's default start,
/// is not optimal, found by enumerating the K = 4 problems of seeds 0..24
/// (about one in nine) and kept where the searches are short: trace,
/// weighted and lqg, one and two sensors a slot, with and without outages.
const GREEDY_NOT_OPTIMAL: [(u64, Obj, usize, bool); 10] = [
    (13, Obj::Weighted, 2, true),
    (9, Obj::Weighted, 1, true),
    (14, Obj::Trace, 1, true),
    (3, Obj::LqgConsistent, 1, true),
    (7, Obj::LqgConsistent, 2, true),
    (9, Obj::Trace, 2, true),
    (22, Obj::Trace, 1, false),
    (14, Obj::Weighted, 1, false),
    (7, Obj::LqgConsistent, 2, false),
    (5, Obj::Weighted, 2, true),
];

/// The problems of [`GREEDY_NOT_OPTIMAL`] with their enumerated optimum and
/// worst schedule, each checked here to be one where greedy is not optimal.
fn greedy_is_not_optimal() -> Vec<(String, Problem, f64, Vec<Selection>)> {
    GREEDY_NOT_OPTIMAL
        .iter()
        .map(|&(seed, obj, s, outages)| {
            let what = format!("seed {seed} {obj:?} s={s} outages={outages}");
            let p = problem(seed, obj, s, outages);
            let all = all_schedules(&p);
            let best = all.iter().map(|e| e.1).fold(f64::INFINITY, f64::min);
            let worst = all
                .iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .expect("schedules")
                .0
                .clone();
            let greedy = from_name("greedy", &SchedulerOptions::default())
                .and_then(|g| g.schedule(&p))
                .expect("greedy");
            let g = p.cost_of(&greedy.slots);
            assert!(
                g > best * (1.0 + 1e-6),
                "{what}: greedy {g} is optimal ({best})"
            );
            (what, p, best, worst)
        })
        .collect()
}

/// The search's bound, which it reports as `solver_bound` (safe to
/// Clarabel's tolerances only, not the certified `lower_bound`).
fn solver_bound(s: &Schedule) -> f64 {
    assert!(s.lower_bound.is_none(), "miqp claims no certified bound");
    s.info["solver_bound"].as_f64().expect("a solver bound")
}

fn improvements(s: &Schedule) -> u64 {
    s.info["incumbent_improvements"]
        .as_u64()
        .expect("incumbent_improvements")
}

/// Oracle: enumeration of every schedule. On the problems where greedy is
/// not optimal, a search started from round-robin's schedule, from the
/// worst schedule (both forms) and from greedy's ends at the enumerated optimum,
/// proven, with its bound at the optimum and its root below it; every start
/// costs more than the optimum, so the search must have improved it.
#[test]
fn searches_from_bad_starts_improve_them_to_the_enumerated_optimum() {
    let cases = greedy_is_not_optimal();
    let mut from_round_robin = 0;
    for (what, p, best, worst) in &cases {
        let rr = from_name("round-robin", &SchedulerOptions::default())
            .and_then(|r| r.schedule(p))
            .expect("round-robin")
            .slots;
        for form in [Form::BigM, Form::Perspective] {
            for (start_name, start) in [
                ("greedy", None),
                ("round-robin", Some(rr.clone())),
                ("worst", Some(worst.clone())),
            ] {
                if start.is_none() && form == Form::BigM {
                    continue; // greedy's start once, with the faster form
                }
                if let Some(st) = &start {
                    if p.cost_of(st) <= best * (1.0 + 1e-6) {
                        continue; // round-robin happens to be optimal here
                    }
                }
                from_round_robin += usize::from(start_name == "round-robin");
                let what = format!("{what} {form:?} from {start_name}");
                let mut m = Miqp::new(form, 1_000_000, None);
                m.start = start;
                let done = m.schedule(p).expect("miqp plans");
                assert_eq!(done.info["optimal"], true, "{what}");
                let cost = p.cost_of(&done.slots);
                assert!(
                    close(cost, *best),
                    "{what}: {cost} against the optimum {best}"
                );
                assert!(
                    improvements(&done) > 0,
                    "{what}: a worse start, no improvement"
                );
                let lb = solver_bound(&done);
                assert!(
                    lb <= best * (1.0 + 1e-9) && lb >= best * (1.0 - 1e-5),
                    "{what}: finished with the bound {lb}, optimum {best}"
                );
                let root = done.info["root_bound"].as_f64().expect("root bound");
                assert!(root <= best * (1.0 + 1e-9), "{what}: root {root} > {best}");
            }
        }
    }
    assert!(from_round_robin > 0, "round-robin was optimal everywhere");
}

/// Oracle: enumeration. Stopped after 1 to 8 relaxations from the worst
/// schedule, on the problems where greedy is not optimal, a search reports
/// that it stopped (`optimal: false`, `max_nodes`) unless it had finished,
/// and its bound is below the enumerated optimum.
#[test]
fn a_stopped_search_keeps_its_bound_below_the_optimum() {
    let mut stopped = 0;
    for (what, p, best, worst) in greedy_is_not_optimal().iter().take(6) {
        for form in [Form::BigM, Form::Perspective] {
            for nodes in [1, 2, 3, 5, 8] {
                let mut m = Miqp::new(form, nodes, None);
                m.start = Some(worst.clone());
                let s = m.schedule(p).expect("miqp plans");
                let what = format!("{what} {form:?} after {nodes}");
                let lb = solver_bound(&s);
                assert!(
                    lb <= best * (1.0 + 1e-9),
                    "{what}: bound {lb} > optimum {best}"
                );
                if s.info["optimal"] == false {
                    assert_eq!(s.info["stopped_by"], "max_nodes", "{what}");
                    stopped += 1;
                } else {
                    assert!(
                        close(p.cost_of(&s.slots), *best),
                        "{what}: proven, not optimal"
                    );
                }
            }
        }
    }
    assert!(stopped > 10, "only {stopped} searches were stopped");
}

/// Oracle: the textbook Kalman filter (`tests/common/kalman.rs`). At every
/// 0/1 assignment of the selections of K = 3 problems (trace, weighted, lqg
/// with a consistent prior; one and two sensors a slot; with outages), a
/// node whose fixings leave one pair free where the slot's equality forces
/// it to 1 (a node with every pair fixed is the leaf, which the solver does
/// not see) has, in both relaxations, the value of the schedule's Kalman
/// cost: both relaxations are exact at 0/1. An assignment that is not a
/// schedule (a slot with more or fewer than `s` sensors on) is infeasible.
#[test]
fn the_formulation_at_every_0_1_assignment_is_the_kalman_filters_cost() {
    let mut schedules = 0;
    let mut infeasible = 0;
    for (seed, obj, s, outages) in [
        (0, Obj::Trace, 1, false),
        (1, Obj::Weighted, 1, true),
        (2, Obj::LqgConsistent, 1, false),
        (3, Obj::Trace, 2, true),
        (5, Obj::Weighted, 2, false),
    ] {
        let (p, model, written) = case(seed, obj, 3, 3, s, outages);
        let plan = p.bounding_problem();
        let data = Estimation::new(&plan).expect("small");
        let pairs = data.pairs.clone();
        for code in 0..1u32 << pairs.len() {
            let on = |q: usize| code & (1 << q) != 0;
            let mut fixed: Vec<Option<bool>> = (0..pairs.len()).map(|q| Some(on(q))).collect();
            let per_slot: Vec<Vec<usize>> = (0..3)
                .map(|t| {
                    (0..pairs.len())
                        .filter(|&q| pairs[q].0 == t && on(q))
                        .map(|q| pairs[q].1)
                        .collect()
                })
                .collect();
            let what = format!("seed {seed} {obj:?} s={s}: {per_slot:?}");
            if per_slot.iter().any(|sel| sel.len() != s) {
                assert!(!data.fixings_feasible(&fixed), "{what}: not a schedule");
                infeasible += 1;
                continue;
            }
            let want = common::kalman::cost(&model, &written, &per_slot);
            let free = (0..pairs.len()).find(|&q| on(q)).expect("a pair on");
            fixed[free] = None;
            for form in [Form::BigM, Form::Perspective] {
                let sol = data.solve(form, &fixed).expect("a feasible node solves");
                assert!(
                    sol.bound <= want * (1.0 + 1e-9) + 1e-12
                        && sol.bound >= want - 1e-6 * (1.0 + want),
                    "{what} {form:?}: value {} against the Kalman cost {want}",
                    sol.bound
                );
                assert!(
                    (sol.z[free] - 1.0).abs() < 1e-6,
                    "{what} {form:?}: z {}",
                    sol.z[free]
                );
            }
            schedules += 1;
        }
    }
    assert!(
        schedules >= 90 && infeasible > 0,
        "{schedules} schedules, {infeasible} not"
    );
}

/// Oracle: the closed forms of the program's size. Direction `j` of slot `k`
/// has one coefficient per measurement row of slots `≤ k`, `r_k` of them,
/// and a dense upper triangle of `r_k(r_k + 1)/2` nonzeros; with `d_k`
/// directions (`n` for the trace, the rank of `W` for a weight), the counts
/// are `Σ_k d_k r_k` and `Σ_k d_k r_k(r_k + 1)/2`. Paper K = 40 and ieee33
/// K = 20 are papers/certified.md's table (7 380 and 302 580; 53 760 and
/// 2 965 760); a random case with coupled 1–2 row sensors, outages and a
/// rank-one weight is counted here from its availability table; and the
/// schedule's JSON reports the same counts.
#[test]
fn the_coefficient_and_nonzero_counts_are_their_closed_forms() {
    let counts = |rows_per_slot: &[usize], dirs: usize| -> (usize, usize) {
        let mut r = 0;
        let (mut coef, mut nnz) = (0, 0);
        for rows in rows_per_slot {
            r += rows;
            coef += dirs * r;
            nnz += dirs * r * (r + 1) / 2;
        }
        (coef, nnz)
    };
    let mut sc = paper();
    sc.model.horizon = 40;
    let p = sc.problem().expect("paper");
    let data = Estimation::new(&p).expect("paper K = 40 fits");
    assert_eq!((data.coefficients(), data.hessian_nnz()), (7_380, 302_580));
    assert_eq!(counts(&[3; 40], 3), (7_380, 302_580));
    let ieee = gridpoll::scenario::Scenario::load(&common::root().join("scenarios/ieee33.toml"))
        .expect("ieee33");
    let mut ieee = ieee;
    ieee.model.horizon = 20;
    let p = ieee.problem().expect("ieee33");
    let data = Estimation::new(&p).expect("ieee33 K = 20 fits");
    assert_eq!(
        (data.coefficients(), data.hessian_nnz()),
        (53_760, 2_965_760)
    );
    assert_eq!(counts(&[8; 20], 32), (53_760, 2_965_760));
    // Outages and a rank-one weight.
    let (p, model, _) = case(6, Obj::Weighted, SENSORS, 6, 2, true);
    let avail = alternating_outages(6, SENSORS);
    let rows: Vec<usize> = avail
        .iter()
        .map(|slot| {
            (0..SENSORS)
                .filter(|&i| slot[i])
                .map(|i| model.sensors[i].h.nrows())
                .sum()
        })
        .collect();
    let want = counts(&rows, 1);
    let data = Estimation::new(&p).expect("small");
    assert_eq!(
        (data.coefficients(), data.hessian_nnz()),
        want,
        "rows per slot {rows:?}"
    );
    let s = Miqp::new(Form::BigM, 1, None).schedule(&p).expect("plans");
    assert_eq!(s.info["coefficients"], want.0);
    assert_eq!(s.info["hessian_nnz"], want.1);
}

/// Oracle: the closed form of the nonzeros (as above) and the limit
/// [`MAX_HESSIAN_NNZ`]. The paper's model (n = 3, three one-row sensors)
/// has `3 Σ_k 3k(3k + 1)/2` nonzeros over K slots: the largest horizon within
/// the limit is built, the next is refused as too large (exit 2 from the
/// binary, one line, nothing on stdout); and an lqg objective whose prior does
/// not describe `Δx0` (the paper's) is refused, by the library and the binary.
#[test]
fn miqp_refuses_a_quadratic_over_the_limit_and_an_inconsistent_lqg_prior() {
    let nnz = |k: usize| -> usize { (1..=k).map(|t| 3 * (3 * t) * (3 * t + 1) / 2).sum() };
    let fits = (1..)
        .take_while(|&k| nnz(k) <= MAX_HESSIAN_NNZ)
        .last()
        .expect("some K fits");
    let mut sc = paper();
    sc.model.horizon = fits;
    let data = Estimation::new(&sc.problem().expect("paper")).expect("within the limit");
    assert_eq!(data.hessian_nnz(), nnz(fits));
    sc.model.horizon = fits + 1;
    let err = Miqp::new(Form::BigM, 1, None)
        .schedule(&sc.problem().expect("paper"))
        .unwrap_err();
    assert!(matches!(err, ScheduleError::TooLarge(_)), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains(&MAX_HESSIAN_NNZ.to_string()) && msg.contains(&format!("K = {}", fits + 1)),
        "{msg}"
    );

    let (p, _, _) = case(1, Obj::Lqg, SENSORS, 4, 1, false);
    assert!(!p.consistent_prior());
    let err = Miqp::new(Form::Perspective, 10, None)
        .schedule(&p)
        .unwrap_err();
    assert!(err.to_string().contains("do not describe Δx0"), "{err}");

    let tmp = tempfile::tempdir().expect("tempdir");
    let text = std::fs::read_to_string(common::root().join("scenarios/paper.toml")).expect("reads");
    assert!(text.contains("horizon = 40\n"));
    let long = tmp.path().join("long.toml");
    std::fs::write(
        &long,
        text.replace("horizon = 40\n", &format!("horizon = {}\n", fits + 1)),
    )
    .unwrap();
    let paper = common::root().join("scenarios/paper.toml");
    for (scenario, extra, code, needle) in [
        (&long, &[][..], Some(2), "nonzeros"),
        (&paper, &["--objective", "lqg"][..], None, "lqg"),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_gridpoll"))
            .args(["schedule"])
            .arg(scenario)
            .args(["--scheduler", "miqp", "--json"])
            .args(extra)
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        match code {
            Some(c) => assert_eq!(out.status.code(), Some(c), "{err}"),
            // A refusal, not a success and not a panic.
            None => assert!(!matches!(out.status.code(), Some(0) | Some(101)), "{err}"),
        }
        assert!(
            out.stdout.is_empty(),
            "no output: {}",
            String::from_utf8_lossy(&out.stdout)
        );
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err}");
    }
}

/// Oracle: the SDP relaxation of `relaxed`, a second formulation solved by
/// another code path. The perspective relaxation at the root is the weight
/// relaxation of the SDP (a fractional `z` is a Kalman filter with
/// information `z hhᵀ`), so the two solvers' optima agree to their
/// tolerances.
#[test]
fn the_perspective_root_is_the_sdp_relaxation() {
    let mut sc = paper();
    sc.model.horizon = 10;
    let p = sc.problem().expect("paper problem");
    let mut cases = vec![("paper K = 10", p)];
    for seed in 0..3 {
        cases.push(("random", problem(seed, Obj::Trace, 1, seed == 2)));
        cases.push(("random weighted", problem(seed, Obj::Weighted, 2, false)));
    }
    for (what, p) in cases {
        let sdp = from_name("relaxed-sdp", &SchedulerOptions::default())
            .expect("relaxed-sdp")
            .schedule(&p)
            .expect("relaxed plans");
        let relaxed = sdp.info["relaxed_objective"].as_f64().expect("objective");
        let persp = Miqp::new(Form::Perspective, 1, None)
            .schedule(&p)
            .expect("miqp plans");
        let root = persp.info["root_bound"].as_f64().expect("root bound");
        assert!(
            (root - relaxed).abs() <= 2e-6 * relaxed.abs().max(1.0),
            "{what}: perspective root {root} against the SDP's {relaxed}"
        );
    }
}

/// Oracle: the names, the formulation each reports and the refusal the
/// module documents (packet loss).
#[test]
fn the_names_build_both_forms_and_packet_loss_is_refused() {
    let opts = SchedulerOptions::default();
    assert_eq!(from_name("miqp", &opts).unwrap().label(), "miqp");
    assert_eq!(
        from_name("MIQP-Perspective", &opts).unwrap().label(),
        "miqp-perspective"
    );
    let mut sc = paper();
    sc.model.horizon = 4;
    let mut p = sc.problem().expect("paper problem");
    for (name, form) in [
        ("miqp", "big-m"),
        ("miqp-big-m", "big-m"),
        ("miqp-perspective", "perspective"),
    ] {
        let s = from_name(name, &opts).unwrap().schedule(&p).expect("plans");
        assert_eq!(s.info["formulation"], form, "{name}");
    }
    let loss = vec![vec![0.2; p.n_sensors()]; 4];
    let timeline = Timeline {
        loss: Some(loss),
        ..Timeline::default()
    };
    p = Problem::with_timeline(
        (*p.model).clone(),
        Objective::Trace,
        1,
        p.round_robin_order.clone(),
        &timeline,
    )
    .expect("valid problem");
    let err = from_name("miqp", &opts).unwrap().schedule(&p).unwrap_err();
    assert!(err.to_string().contains("packet loss"), "{err}");
}

/// Three sensors that see the same `H`, the middle one with a tenth of the
/// first one's noise and the last with three times it, on random `A`, `Q`.
fn one_sensor_dominates(seed: u64) -> Problem {
    let (_, mut model, objective) = case(seed, Obj::Trace, 3, 3, 1, false);
    let h = model.sensors[0].h.clone();
    let r = model.sensors[0].r.clone();
    model.sensors = [1.0, 0.1, 3.0]
        .iter()
        .enumerate()
        .map(|(i, &f)| {
            gridpoll::model::Sensor::new(format!("S{}", i + 1), h.clone(), &r * f).expect("PD")
        })
        .collect();
    Problem::with_timeline(model, objective, 1, vec![0, 1, 2], &Timeline::default())
        .expect("valid problem")
}

/// Oracle: Loewner order and enumeration. When one sensor's information
/// `HᵀR⁻¹H` dominates every other's, each slot is best served by it, so its
/// schedule is the optimum (checked here by enumeration), and the perspective
/// root, the SDP relaxation, puts every slot's weight on it. The root's
/// rounding, the largest weight per slot, must then find that schedule: the
/// first point of the search's trace, the incumbent after the root, is the
/// optimum although the search starts from the worst schedule. Fails when the
/// rounding takes the first, the last or the smallest weight of a slot.
#[test]
fn the_roots_rounding_finds_the_dominant_sensors_schedule() {
    for seed in 0..4 {
        let p = one_sensor_dominates(seed);
        let all = all_schedules(&p);
        let (best, worst) = (
            all.iter().min_by(|a, b| a.1.total_cmp(&b.1)).expect("some"),
            all.iter().max_by(|a, b| a.1.total_cmp(&b.1)).expect("some"),
        );
        assert!(
            best.0.iter().all(|s| s == &vec![1]),
            "seed {seed}: the dominant sensor's schedule is not the optimum"
        );
        let mut m = Miqp::new(Form::Perspective, 1, None);
        m.start = Some(worst.0.clone());
        let s = m.schedule(&p).expect("miqp plans");
        let first = s.info["trace"][0][1].as_f64().expect("a trace point");
        assert!(
            close(first, best.1),
            "seed {seed}: after the root {first}, the optimum {}",
            best.1
        );
    }
}

/// The search's trace as `(incumbent, bound)` points.
fn trace_points(s: &Schedule) -> Vec<(f64, f64)> {
    s.info["trace"]
        .as_array()
        .expect("a trace")
        .iter()
        .map(|p| {
            (
                p[1].as_f64().expect("incumbent"),
                p[2].as_f64().expect("bound"),
            )
        })
        .collect()
}

/// Oracle: the documented contracts of the search's limits and counters, on
/// problems where greedy is not optimal, searched from the worst schedule.
/// One relaxation allowed is the root alone (one relaxation solved, one node
/// left open); each relaxation takes from one to the 200 interior-point
/// iterations the formulation allows Clarabel; a time
/// limit an hour away or a zero gap tolerance changes nothing, a zero time
/// limit or a gap tolerance no gap exceeds stops at the first node; the
/// scheduler built from its name (which listens for Ctrl-C) finishes; a
/// start that is not a schedule of the problem is refused; a start at the
/// enumerated optimum is never improved. Fails when a limit's comparison is
/// turned round, when the root's relaxation or iterations go uncounted, or
/// when an incumbent of equal cost counts as an improvement.
#[test]
fn the_search_keeps_its_limits_and_counts_its_work() {
    for (what, p, best, worst) in greedy_is_not_optimal().iter().take(4) {
        let run = |edit: &dyn Fn(&mut Miqp)| {
            let mut m = Miqp::new(Form::Perspective, 1_000_000, None);
            m.start = Some(worst.clone());
            edit(&mut m);
            m.schedule(p).expect("miqp plans")
        };
        let full = run(&|_| {});
        let relaxations = full.info["relaxations"].as_u64().expect("count");
        assert!(relaxations > 1, "{what}: the root closed the search");
        // Each solve takes at least one interior-point iteration and at most
        // the 200 the formulation allows Clarabel.
        let iterations = full.info["interior_point_iterations"]
            .as_u64()
            .expect("count");
        assert!(
            (relaxations..=200 * relaxations).contains(&iterations),
            "{what}: {iterations} iterations in {relaxations} relaxations"
        );

        let root = run(&|m| m.max_nodes = 1);
        assert_eq!(root.info["relaxations"], 1, "{what}");
        assert_eq!(root.info["open_nodes"], 1, "{what}");
        assert_eq!(root.info["stopped_by"], "max_nodes", "{what}");
        assert!(
            root.info["interior_point_iterations"]
                .as_u64()
                .expect("count")
                >= 1
        );

        for (edit, stopped) in [
            (
                &(|m: &mut Miqp| m.time_limit = Some(3600.0)) as &dyn Fn(&mut Miqp),
                None,
            ),
            (&|m: &mut Miqp| m.gap_tol = Some(0.0), None),
            (&|m: &mut Miqp| m.interruptible = true, None),
            (&|m: &mut Miqp| m.time_limit = Some(0.0), Some("time_limit")),
            (&|m: &mut Miqp| m.gap_tol = Some(1e9), Some("gap_tol")),
        ] {
            let s = run(edit);
            match stopped {
                None => {
                    assert_eq!(s.info["optimal"], true, "{what}");
                    assert!(s.info["stopped_by"].is_null(), "{what}");
                    assert!(close(p.cost_of(&s.slots), *best), "{what}");
                    assert_eq!(s.info["relaxations"], relaxations, "{what}");
                }
                Some(why) => {
                    assert_eq!(s.info["optimal"], false, "{what}");
                    assert_eq!(s.info["stopped_by"], why, "{what}");
                    assert_eq!(s.info["relaxations"], 1, "{what}: {why}");
                }
            }
        }

        let optimum = all_schedules(p)
            .into_iter()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("some")
            .0;
        let mut m = Miqp::new(Form::Perspective, 1_000_000, None);
        m.start = Some(optimum.clone());
        let s = m.schedule(p).expect("plans");
        assert_eq!(improvements(&s), 0, "{what}: the optimum improved");
        assert_eq!(s.slots, optimum, "{what}");
        for bad in [worst[1..].to_vec(), {
            let mut b = worst.clone();
            b[0] = vec![SENSORS + 1];
            b
        }] {
            let mut m = Miqp::new(Form::Perspective, 10, None);
            m.start = Some(bad);
            let err = m.schedule(p).unwrap_err();
            assert!(
                err.to_string().contains("not an admissible schedule"),
                "{what}: {err}"
            );
        }
    }
}

/// Oracle: what the trace is documented to hold, the incumbent and the bound
/// as they change. Along a search that closes after many nodes the bounds
/// never fall and the incumbents never rise; the bound is recorded as it
/// rises (some point lies strictly between the root's bound and the last);
/// and no point but the closing one repeats its predecessor. Fails when the
/// bound's rise is recorded on the wrong comparison.
#[test]
fn the_trace_records_the_bound_as_it_rises() {
    let mut between = 0;
    for (what, p, _, worst) in greedy_is_not_optimal() {
        let mut m = Miqp::new(Form::BigM, 1_000_000, None);
        m.start = Some(worst.clone());
        let s = m.schedule(&p).expect("plans");
        let t = trace_points(&s);
        let root = s.info["root_bound"].as_f64().expect("root bound");
        let last = t.last().expect("points").1;
        for w in t.windows(2) {
            assert!(w[1].1 >= w[0].1 && w[1].0 <= w[0].0, "{what}: {w:?}");
        }
        for w in t[..t.len() - 1].windows(2) {
            assert_ne!(w[0], w[1], "{what}: a repeated point");
        }
        between += usize::from(t.iter().any(|&(_, b)| b > root && b < last));
    }
    assert!(
        between > 3,
        "only {between} traces recorded the bound between root and end"
    );
}

/// Oracle: the CLI's contract for search flags, that a flag no named
/// scheduler acts on is refused and one that some scheduler acts on is
/// passed to it. `miqp` takes `--max-nodes`, `--time-limit`, `--gap-tol`
/// and `--progress` (the JSON says it stopped at the node limit, the
/// progress line is on stderr); greedy, the control, refuses them (exit 2).
#[test]
fn the_binary_passes_the_search_flags_to_miqp() {
    let paper = common::root().join("scenarios/paper.toml");
    let flags = [
        "--max-nodes",
        "2",
        "--time-limit",
        "600",
        "--gap-tol",
        "0",
        "--progress",
        "--json",
    ];
    let run = |scheduler: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_gridpoll"))
            .arg("schedule")
            .arg(&paper)
            .args(["--scheduler", scheduler])
            .args(flags)
            .output()
            .expect("runs")
    };
    let out = run("miqp");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(json["stopped_by"], "max_nodes");
    assert_eq!(json["gap_tol_pct"], 0.0);
    let relaxations = json["relaxations"].as_u64().expect("count");
    assert!((2..=3).contains(&relaxations), "{relaxations}");
    assert!(err.lines().any(|l| l.starts_with("miqp: ")), "{err}");
    let greedy = run("greedy");
    assert_eq!(greedy.status.code(), Some(2));
    assert!(greedy.stdout.is_empty());
}

/// Oracle: the documented fields of a progress report. A search from the
/// worst schedule reports the root (one relaxation, nothing fixed), then
/// the root's branching (depth 1: its children fix one selection), and at
/// the end what its JSON says (relaxations, incumbent, bound); every report's
/// rate is its nodes over its seconds. Reports are taken from this test's
/// thread only, as other tests' searches share the observer.
#[test]
fn the_progress_reports_count_the_nodes_and_the_depth() {
    use gridpoll::schedule::optimal::progress::{set_global_observer, Progress};
    use std::sync::{Arc, Mutex};
    let (what, p, _, worst) = greedy_is_not_optimal().swap_remove(0);
    let me = std::thread::current().id();
    let seen: Arc<Mutex<Vec<Progress>>> = Arc::default();
    let sink = seen.clone();
    set_global_observer(Some(Arc::new(move |r: &Progress| {
        if std::thread::current().id() == me {
            sink.lock().expect("lock").push(*r);
        }
    })));
    let mut m = Miqp::new(Form::BigM, 1_000_000, None);
    m.start = Some(worst);
    let s = m.schedule(&p);
    set_global_observer(None);
    let s = s.expect("plans");
    let seen = seen.lock().expect("lock").clone();
    assert!(seen.len() > 2, "{what}: {} reports", seen.len());
    assert_eq!((seen[0].nodes_expanded, seen[0].depth), (1, 0), "{what}");
    assert_eq!(seen[1].depth, 1, "{what}");
    for r in &seen {
        assert_eq!(r.search, "miqp");
        let rate = r.nodes_expanded as f64 / r.seconds;
        assert!(
            (r.nodes_per_second - rate).abs() <= 1e-9 * rate,
            "{what}: {r:?}"
        );
    }
    let last = seen.last().expect("reports");
    assert_eq!(s.info["relaxations"], last.nodes_expanded, "{what}");
    assert_eq!(last.incumbent, p.cost_of(&s.slots), "{what}");
    assert_eq!(last.bound, solver_bound(&s), "{what}");
}

/// Oracle: enumeration of the schedules. For every fixing of every pair
/// (free, on, off) on K = 2 problems (one and two sensors a slot, with and
/// without outages), the fixings are called feasible exactly when some
/// schedule of the problem keeps them: turns every pair fixed on on and
/// every pair fixed off off.
#[test]
fn fixings_are_feasible_exactly_when_some_schedule_keeps_them() {
    for (seed, s, outages) in [
        (1u64, 1usize, false),
        (2, 2, false),
        (3, 1, true),
        (4, 2, true),
    ] {
        let (p, _, _) = case(seed, Obj::Trace, SENSORS, 2, s, outages);
        let data = Estimation::new(&p).expect("small");
        let schedules = all_schedules(&p);
        let npairs = data.pairs.len();
        let (mut feasible, mut infeasible) = (0, 0);
        for code in 0..3usize.pow(npairs as u32) {
            let fixed: Vec<Option<bool>> = (0..npairs)
                .map(|q| match code / 3usize.pow(q as u32) % 3 {
                    0 => None,
                    1 => Some(true),
                    _ => Some(false),
                })
                .collect();
            let kept = schedules.iter().any(|(slots, _)| {
                data.pairs.iter().zip(&fixed).all(|(&(t, i), f)| match f {
                    Some(on) => slots[t].contains(&i) == *on,
                    None => true,
                })
            });
            assert_eq!(
                data.fixings_feasible(&fixed),
                kept,
                "seed {seed} s={s} outages={outages}: {fixed:?}"
            );
            if kept {
                feasible += 1;
            } else {
                infeasible += 1;
            }
        }
        assert!(feasible > 0 && infeasible > 0, "seed {seed}");
    }
}
