//! The certificates of the branch and bound, on every objective (trace,
//! weighted, lqg with an inconsistent and a consistent prior) × sensors per
//! slot `s ∈ {1, 2}` × events (none, outages, packet loss, both): on random
//! small problems a finished search is brute force's schedule and cost, bit
//! for bit, and the bound of a finished or stopped search — every bounding
//! rule alone, and all together — is at most brute force's optimum while its
//! incumbent is at least it.

mod common;

use common::{alternating_outages, objective, random_model, Obj};
use gridpoll::model::events::{LossPlanning, Timeline};
use gridpoll::model::problem::Problem;
use gridpoll::schedule::brute_force::BruteForce;
use gridpoll::schedule::optimal::{Optimal, Rules};
use gridpoll::schedule::Scheduler;

const SENSORS: usize = 4;

#[derive(Clone, Copy, Debug)]
enum Events {
    None,
    Outages,
    Loss,
    Both,
}

fn problem(seed: u64, obj: Obj, s: usize, events: Events) -> Problem {
    let n = 2 + (seed % 2) as usize;
    let k = 5;
    let mut model = random_model(seed, n, SENSORS, k);
    let objective = objective(obj, &mut model, seed, k);
    // Sensor (slot mod 4) is down in every other slot.
    let outages = alternating_outages(k, SENSORS);
    // Loss probabilities between 0 and 0.6, different per sensor and slot.
    let loss = (0..k)
        .map(|j| {
            (0..SENSORS)
                .map(|i| 0.6 * (((seed as usize + 3 * j + 5 * i) % 7) as f64) / 6.0)
                .collect()
        })
        .collect();
    let timeline = Timeline {
        availability: matches!(events, Events::Outages | Events::Both).then_some(outages),
        loss: matches!(events, Events::Loss | Events::Both).then_some(loss),
        loss_planning: LossPlanning::Expected,
        ..Timeline::default()
    };
    Problem::with_timeline(model, objective, s, (0..SENSORS).collect(), &timeline)
        .expect("valid problem")
}

/// Each bounding rule alone (with the seeded incumbent), and the default.
fn rule_sets() -> Vec<(&'static str, Rules)> {
    let inc = Rules {
        seed_incumbent: true,
        ..Rules::none()
    };
    vec![
        (
            "prefix",
            Rules {
                prefix: true,
                ..inc.clone()
            },
        ),
        (
            "table",
            Rules {
                table: true,
                ..inc.clone()
            },
        ),
        (
            "envelopes",
            Rules {
                all_sensors: true,
                per_slot: true,
                ..inc.clone()
            },
        ),
        (
            "lookahead",
            Rules {
                table: true,
                lookahead: 2,
                ..inc.clone()
            },
        ),
        (
            "dominance",
            Rules {
                dominance: true,
                ..inc.clone()
            },
        ),
        (
            "relaxation, cuts and linear bounds",
            Rules {
                relaxation: true,
                linear: true,
                node_solves: true,
                ..inc.clone()
            },
        ),
        ("default", Rules::default()),
    ]
}

#[test]
fn finished_searches_are_brute_force_and_every_bound_is_below_it() {
    let mut stopped = 0;
    let mut cases = 0;
    for (oi, obj) in [Obj::Trace, Obj::Weighted, Obj::Lqg, Obj::LqgConsistent]
        .into_iter()
        .enumerate()
    {
        for s in [1, 2] {
            for (ei, events) in [Events::None, Events::Outages, Events::Loss, Events::Both]
                .into_iter()
                .enumerate()
            {
                let seed = 31_000 + 100 * oi as u64 + 10 * ei as u64 + s as u64;
                let p = problem(seed, obj, s, events);
                let label = format!("{obj:?}, s = {s}, {events:?}");
                let b = BruteForce {
                    max_nodes: u64::MAX,
                }
                .schedule(&p)
                .expect("small tree");
                let opt = p.cost_of(&b.slots);
                let tol = opt.abs() * 1e-12;
                cases += 1;
                for (name, rules) in rule_sets() {
                    let ctx = format!("{label}, rules {name}");
                    let o = Optimal::new(u64::MAX, None)
                        .with_rules(rules.clone())
                        .schedule(&p)
                        .expect("search runs");
                    assert_eq!(o.info["optimal"], true, "{ctx}");
                    assert_eq!(o.slots, b.slots, "{ctx}: schedule");
                    assert_eq!(p.cost_of(&o.slots).to_bits(), opt.to_bits(), "{ctx}");
                    assert_eq!(o.lower_bound, Some(opt), "{ctx}");
                    for max_nodes in [0u64, 2, 6, 20] {
                        let o = Optimal::new(max_nodes, None)
                            .with_rules(rules.clone())
                            .schedule(&p)
                            .expect("returns its incumbent");
                        let lb = o.lower_bound.expect("always a bound");
                        let inc = p.cost_of(&o.slots);
                        assert!(lb <= opt + tol, "{ctx}, {max_nodes} nodes: {lb} > {opt}");
                        assert!(opt <= inc + tol, "{ctx}, {max_nodes} nodes: {inc} < {opt}");
                        if o.info["optimal"] == true {
                            assert_eq!(o.slots, b.slots, "{ctx}, {max_nodes} nodes");
                        } else {
                            assert_eq!(o.info["stopped_by"], "max_nodes", "{ctx}");
                            stopped += 1;
                        }
                    }
                }
            }
        }
    }
    assert_eq!(cases, 32);
    // Most limited searches really stopped (the bound was tested unproven).
    assert!(stopped > 32 * 7, "only {stopped} stopped searches");
}
