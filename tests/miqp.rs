//! The mixed-integer program over the linear estimator's coefficients (Dutta,
//! Wilde & Smith's formulation, `miqp` and `miqp-perspective`) against
//! independent references: brute force on random small problems (trace,
//! weighted, lqg with a consistent prior × one or two sensors a slot × with
//! and without outages), where a finished search must reach the optimum and
//! every bound, of a finished or a stopped search, must stay below it; and
//! the SDP relaxation of `relaxed`, which the perspective root must equal.

mod common;

use common::{alternating_outages, objective, paper, random_model, Obj};
use gridpoll::model::events::Timeline;
use gridpoll::model::problem::Problem;
use gridpoll::model::Objective;
use gridpoll::schedule::brute_force::BruteForce;
use gridpoll::schedule::miqp::formulation::Form;
use gridpoll::schedule::miqp::Miqp;
use gridpoll::schedule::{from_name, Scheduler, SchedulerOptions};

const SENSORS: usize = 4;

fn problem(seed: u64, obj: Obj, s: usize, outages: bool) -> Problem {
    let n = 2 + (seed % 2) as usize;
    let k = 4;
    let mut model = random_model(seed, n, SENSORS, k);
    let objective = objective(obj, &mut model, seed, k);
    let timeline = Timeline {
        availability: outages.then_some(alternating_outages(k, SENSORS)),
        ..Timeline::default()
    };
    Problem::with_timeline(model, objective, s, (0..SENSORS).collect(), &timeline)
        .expect("valid problem")
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-7 * (1.0 + b.abs())
}

#[test]
fn finished_searches_reach_brute_force_and_every_bound_stays_below_it() {
    let mut checked = 0;
    for seed in 0..4u64 {
        for obj in [Obj::Trace, Obj::Weighted, Obj::LqgConsistent] {
            for s in [1, 2] {
                for outages in [false, true] {
                    let p = problem(seed, obj, s, outages);
                    let brute = BruteForce {
                        max_nodes: 10_000_000,
                    }
                    .schedule(&p)
                    .expect("brute force");
                    let best = p.cost_of(&brute.slots);
                    for form in [Form::BigM, Form::Perspective] {
                        let what = format!("seed {seed} {obj:?} s={s} outages={outages} {form:?}");
                        let done = Miqp::new(form, 1_000_000, None)
                            .schedule(&p)
                            .expect("miqp plans");
                        assert_eq!(done.info["optimal"], true, "{what}");
                        let cost = p.cost_of(&done.slots);
                        assert!(
                            close(cost, best),
                            "{what}: {cost} against brute force {best}"
                        );
                        let lb = done.lower_bound.expect("a bound");
                        assert!(
                            lb <= best * (1.0 + 1e-9) + 1e-12,
                            "{what}: bound {lb} > {best}"
                        );
                        assert!(
                            lb >= best * (1.0 - 1e-5),
                            "{what}: finished but bound {lb} far below {best}"
                        );
                        let root = done.info["root_bound"].as_f64().expect("root bound");
                        assert!(
                            root <= best * (1.0 + 1e-9) + 1e-12,
                            "{what}: root {root} > {best}"
                        );
                        for (i, sel) in done.slots.iter().enumerate() {
                            assert!(
                                p.choices(i).contains(sel),
                                "{what}: slot {i} {sel:?} not admissible"
                            );
                        }
                        // Stopped after two relaxations: still a bracket.
                        let stopped = Miqp::new(form, 2, None).schedule(&p).expect("miqp plans");
                        let lb = stopped.lower_bound.expect("a bound");
                        assert!(
                            lb <= best * (1.0 + 1e-9) + 1e-12,
                            "{what}: stopped bound {lb} > {best}"
                        );
                        assert!(p.cost_of(&stopped.slots) >= best * (1.0 - 1e-12), "{what}");
                        checked += 1;
                    }
                }
            }
        }
    }
    assert_eq!(checked, 96);
}

/// The perspective relaxation at the root is the weight relaxation of the
/// SDP (a fractional `z` is a Kalman filter with information `z hhᵀ`), so
/// the two solvers' optima agree to their tolerances; big-M's is another,
/// also below the optimum.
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
