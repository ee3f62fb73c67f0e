//! The building block of the branch and bound's large-neighbourhood search,
//! against enumeration on small random problems: a problem with some slots
//! fixed costs every schedule the same bits, and its optimum is the best
//! filling of its free slots.

mod common;

use common::{enumerated_optimum, random_problem_with};
use gridpoll::model::problem::{Problem, Selection};
use gridpoll::model::Objective;
use gridpoll::schedule::optimal::Optimal;
use gridpoll::schedule::Scheduler;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn problems() -> Vec<Problem> {
    let mut out = Vec::new();
    for seed in 0..4u64 {
        out.push(random_problem_with(
            seed,
            3,
            3,
            8,
            Objective::Trace,
            1,
            None,
        ));
    }
    // Two sensors a slot, with an outage.
    let mut avail = vec![vec![true; 4]; 7];
    avail[2][1] = false;
    out.push(random_problem_with(
        11,
        3,
        4,
        7,
        Objective::Trace,
        2,
        Some(avail),
    ));
    // The lqg objective (a state of two covariances, an inconsistent prior).
    let mut sc = common::paper();
    sc.model.horizon = 8;
    sc.objective = gridpoll::scenario::ObjectiveSpec::Lqg;
    out.push(sc.problem().expect("paper problem"));
    out
}

fn random_schedule(p: &Problem, rng: &mut ChaCha8Rng) -> Vec<Selection> {
    (0..p.horizon())
        .map(|k| {
            let c = p.choices(k);
            c[rng.random::<u32>() as usize % c.len()].clone()
        })
        .collect()
}

#[test]
fn a_problem_with_fixed_slots_costs_the_same_and_its_optimum_is_the_best_filling() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (i, p) in problems().iter().enumerate() {
        let horizon = p.horizon();
        for (a, b) in [(0, 3), (2, 6), (horizon - 4, horizon)] {
            let sched = random_schedule(p, &mut rng);
            let fixed: Vec<Option<Selection>> = (0..horizon)
                .map(|k| (k < a || k >= b).then(|| sched[k].clone()))
                .collect();
            let m = p.with_fixed_slots(&fixed);
            for (k, sel) in sched.iter().enumerate() {
                if k < a || k >= b {
                    assert_eq!(m.choices(k), &[sel.clone()][..], "problem {i} slot {k}");
                } else {
                    assert_eq!(m.choices(k), p.choices(k), "problem {i} slot {k}");
                }
            }
            let other = random_schedule(p, &mut rng);
            let mixed: Vec<Selection> = (0..horizon)
                .map(|k| {
                    if k < a || k >= b {
                        sched[k].clone()
                    } else {
                        other[k].clone()
                    }
                })
                .collect();
            assert_eq!(
                p.cost_of(&mixed).to_bits(),
                m.cost_of(&mixed).to_bits(),
                "problem {i}: the same schedule, the same bits"
            );
            let best = enumerated_optimum(&m);
            let s = Optimal::new(u64::MAX, None).schedule(&m).expect("optimal");
            assert_eq!(s.info["optimal"], true);
            assert_eq!(
                s.info["cost"].as_f64().unwrap().to_bits(),
                best.to_bits(),
                "problem {i}, window {a}..{b}: optimal {} vs enumeration {best}",
                s.info["cost"]
            );
            for (k, sel) in s.slots.iter().enumerate() {
                if k < a || k >= b {
                    assert_eq!(sel, &sched[k], "problem {i}: a fixed slot kept");
                }
            }
        }
    }
}
