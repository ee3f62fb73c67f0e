//! `Problem::tail` shares its parent's data: a tail of a tail
//! against the tail taken at once, a tail over an outage, a noise change,
//! packet loss and per-slot weights against the parent's own slots (and
//! against the scenario's events and a problem built afresh from the
//! weights), and the sharing itself (`shares_data_with`, `Shared::ptr_eq`)
//! with copy-on-write of the model.

mod common;

use common::{random_model, random_psd_of_rank};
use gridpoll::model::kalman::CovWorkspace;
use gridpoll::model::problem::{Problem, Shared};
use gridpoll::model::Objective;
use gridpoll::scenario::{ObjectiveSpec, Scenario};
use nalgebra::DMatrix;

fn scenario(name: &str) -> Scenario {
    Scenario::load(&common::root().join("scenarios").join(name)).expect("valid scenario")
}

/// paper-events: S1 out for slots 10..19, S2's R changes at 25, S3 loses
/// 30 % of its reports, a load step at 30.
fn events() -> Problem {
    scenario("paper-events.toml").problem().expect("valid")
}

fn lqg() -> Problem {
    let mut sc = scenario("paper.toml");
    sc.objective = ObjectiveSpec::Lqg;
    sc.problem().expect("valid")
}

/// Per-slot weights, S2 out at slots 3..5 (0-based 2..=4).
fn per_slot() -> Problem {
    let (n, sensors, k) = (3, 3, 12);
    let model = random_model(41, n, sensors, k);
    let ws = (0..k)
        .map(|j| random_psd_of_rank(500 + j as u64, n, 2))
        .collect();
    let avail = (0..k)
        .map(|j| {
            (0..sensors)
                .map(|i| !(i == 1 && (2..5).contains(&j)))
                .collect()
        })
        .collect();
    Problem::new(model, Objective::PerSlot(ws), 1, vec![0, 1, 2], Some(avail)).expect("valid")
}

/// A planning state of `p`'s shape, different for each `seed`.
fn state(p: &Problem, seed: u64) -> Vec<f64> {
    let n = p.n();
    let mut s = Vec::new();
    for part in 0..p.state_len() / (n * n) {
        let m = random_psd_of_rank(seed * 7 + part as u64, n, n) + DMatrix::identity(n, n) * 0.1;
        s.extend_from_slice(m.as_slice());
    }
    s
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// Every per-slot read and every step of `a` equals `b`'s at slot `k + shift`.
fn same_slots(a: &Problem, b: &Problem, shift: usize, what: &str) {
    let n = a.n();
    let mut ws = CovWorkspace::new(n);
    let s = a.initial_state();
    let (mut oa, mut ob) = (vec![0.0; s.len()], vec![0.0; s.len()]);
    for k in 0..a.horizon() {
        let kb = k + shift;
        assert_eq!(a.choices(k), b.choices(kb), "{what}: choices at {k}");
        assert_eq!(a.regime_at(k), b.regime_at(kb), "{what}: regime at {k}");
        assert_eq!(a.q_at(k), b.q_at(kb), "{what}: Q at {k}");
        for i in 0..a.n_sensors() {
            assert_eq!(
                a.is_available(k, i),
                b.is_available(kb, i),
                "{what}: {k} {i}"
            );
            assert_eq!(
                a.delivery(k, i).to_bits(),
                b.delivery(kb, i).to_bits(),
                "{what}: delivery at {k} of {i}"
            );
            let (ra, rb): (Vec<&[f64]>, Vec<&[f64]>) =
                (a.rows_at(k).of(i).collect(), b.rows_at(kb).of(i).collect());
            assert_eq!(ra, rb, "{what}: rows at {k} of {i}");
        }
        for sel in a.choices(k) {
            let ca = a.step(&mut ws, k, &s, sel, &mut oa);
            let cb = b.step(&mut ws, kb, &s, sel, &mut ob);
            assert_eq!(ca.to_bits(), cb.to_bits(), "{what}: cost at {k} of {sel:?}");
            assert_eq!(bits(&oa), bits(&ob), "{what}: step at {k} of {sel:?}");
        }
    }
}

/// `a` and `b` are the same problem.
fn same_problem(a: &Problem, b: &Problem, what: &str) {
    assert_eq!(a.horizon(), b.horizon(), "{what}: horizon");
    assert_eq!(a.first_slot(), b.first_slot(), "{what}: first slot");
    assert_eq!(
        a.objective.label(),
        b.objective.label(),
        "{what}: objective"
    );
    assert_eq!(a.state_len(), b.state_len(), "{what}: state length");
    assert_eq!(bits(&a.initial_state()), bits(&b.initial_state()), "{what}");
    assert_eq!(bits(a.p0().as_slice()), bits(b.p0().as_slice()), "{what}");
    assert_eq!(a.availability(), b.availability(), "{what}: availability");
    assert_eq!(a.has_loss(), b.has_loss(), "{what}: loss");
    assert_eq!(a.noise_varies(), b.noise_varies(), "{what}: noise");
    assert_eq!(a.load_steps(), b.load_steps(), "{what}: load steps");
    same_slots(a, b, 0, what);
    let first: Vec<Vec<usize>> = (0..a.horizon()).map(|k| a.choices(k)[0].clone()).collect();
    let last: Vec<Vec<usize>> = (0..a.horizon())
        .map(|k| a.choices(k).last().expect("a choice").clone())
        .collect();
    for sched in [first, last] {
        assert_eq!(
            a.cost_of(&sched).to_bits(),
            b.cost_of(&sched).to_bits(),
            "{what}"
        );
    }
}

#[test]
fn a_tail_of_a_tail_is_the_tail_taken_at_once() {
    // (first slot, length, then of the tail: first slot, length), some
    // lengths past the end so that both clamp.
    let cuts = [
        (0, 40, 0, 40),
        (3, 20, 5, 10),
        (8, 30, 2, 100),
        (12, 5, 4, 3),
        (20, 100, 9, 11),
        (1, 11, 10, 1),
    ];
    for (name, p) in [
        ("events", events()),
        ("lqg", lqg()),
        ("per-slot", per_slot()),
    ] {
        for (c, &(s1, l1, s2, l2)) in cuts.iter().enumerate() {
            let (s1, s2) = (s1.min(p.horizon() - 1), s2);
            let (x1, x2) = (state(&p, 2 * c as u64), state(&p, 2 * c as u64 + 1));
            for from_state in [false, true] {
                let t1 = if from_state {
                    p.tail_from_state(s1, &x1, l1)
                } else {
                    p.tail(s1, &x1, l1)
                };
                let s2 = s2.min(t1.horizon() - 1);
                let len = l2.min(t1.horizon() - s2);
                let (nested, once) = if from_state {
                    (
                        t1.tail_from_state(s2, &x2, l2),
                        p.tail_from_state(s1 + s2, &x2, len),
                    )
                } else {
                    (t1.tail(s2, &x2, l2), p.tail(s1 + s2, &x2, len))
                };
                let what = format!("{name} {s1}+{l1} then {s2}+{l2}, from state {from_state}");
                assert_eq!(once.first_slot(), s1 + s2, "{what}");
                assert_eq!(once.horizon(), len.min(p.horizon() - s1 - s2), "{what}");
                same_problem(&nested, &once, &what);
                // And both are the parent's slots from s1 + s2 on.
                same_slots(&once, &p, s1 + s2, &what);
            }
        }
    }
}

#[test]
fn a_tail_over_the_events_sees_the_right_slots() {
    let p = events();
    assert_eq!(p.load_steps().len(), 1, "the scenario's load step");
    let x = state(&p, 9);
    // Slots around each event (0-based): outage 9..=18, noise from 24, load at 29.
    for slot in [0, 8, 9, 17, 18, 19, 23, 24, 25, 29, 39] {
        let t = p.tail(slot, &x, 40);
        assert_eq!(t.horizon(), 40 - slot);
        assert!(t.load_steps().is_empty(), "a tail plans, it has no truth");
        assert_eq!(bits(t.p0().as_slice()), bits(&x), "the tail's P_0");
        same_slots(&t, &p, slot, &format!("tail at {slot}"));
        // The scenario's own statement of the events, slot by slot.
        for k in 0..t.horizon() {
            let root = slot + k;
            assert_eq!(
                t.is_available(k, 0),
                !(9..=18).contains(&root),
                "S1 at {root}"
            );
            assert_eq!(
                t.choices(k).iter().any(|c| c[..] == [0]),
                t.is_available(k, 0)
            );
            assert_eq!(t.regime_at(k) != 0, root >= 24, "S2's noise at {root}");
            assert_eq!(t.delivery(k, 2), 1.0 - 0.3, "S3's loss at {root}");
            assert_eq!(t.delivery(k, 0), 1.0, "S1 is never lost");
        }
        let short = p.tail(slot, &x, 3);
        let changed = (slot..(slot + 3).min(40)).any(|root| root >= 24);
        assert_eq!(
            short.noise_varies(),
            changed,
            "noise in the 3 slots from {slot}"
        );
        assert!(t.has_loss());
    }
}

#[test]
fn per_slot_weights_of_a_tail_are_the_parents_later_slots() {
    let p = per_slot();
    let Objective::Shared(root) = &p.objective else {
        panic!("per-slot weights are held shared");
    };
    let ws: Vec<DMatrix<f64>> = root.weights().to_vec();
    let n = p.n();
    let x = state(&p, 3);
    for slot in [0, 2, 5, 11] {
        let t = p.tail(slot, &x, 4);
        let tw = t.objective.slot_weights().expect("per-slot");
        assert_eq!(tw.len(), t.horizon());
        assert_eq!(t.objective.label(), "per-slot");
        for k in 0..t.horizon() {
            // trace(W P) by hand, with the parent's weight of slot + k.
            let w = &ws[slot + k];
            let by_hand: f64 = (0..n)
                .flat_map(|i| (0..n).map(move |j| (i, j)))
                .map(|(i, j)| w[(i, j)] * x[j * n + i])
                .sum();
            let cost = t.objective.slot_cost(k, &x, n);
            assert!(
                (cost - by_hand).abs() <= 1e-12 * by_hand.abs().max(1.0),
                "slot {slot}+{k}: {cost} vs {by_hand}"
            );
        }
    }
}

#[test]
fn the_bounding_problem_of_an_lqg_tail_is_the_per_slot_problem_built_afresh() {
    let p = lqg();
    let gammas = p.objective.slot_weights().expect("lqg weights").to_vec();
    let nn = p.n() * p.n();
    for slot in [0, 7, 30] {
        let x = state(&p, 40 + slot as u64);
        let t = p.tail_from_state(slot, &x, 8);
        assert_eq!(bits(&t.initial_state()), bits(&x), "the node's state");
        let b = t.bounding_problem();
        assert_eq!(b.objective.label(), "per-slot");
        assert!(
            b.shares_data_with(&p),
            "the bounding problem copies nothing"
        );
        // The same problem from scratch: P̃ as P_0, the tail's Γ_k per slot.
        let mut model = (*p.model).clone();
        model.horizon = t.horizon();
        model.p0 = DMatrix::from_column_slice(p.n(), p.n(), &x[nn..2 * nn]);
        let fresh = Problem::new(
            model,
            Objective::PerSlot(gammas[slot..slot + t.horizon()].to_vec()),
            p.slots_per_step,
            p.round_robin_order.clone(),
            None,
        )
        .expect("valid");
        same_slots(&b, &fresh, 0, &format!("bounding of the tail at {slot}"));
        assert_eq!(bits(&b.initial_state()), bits(&fresh.initial_state()));
    }
}

#[test]
fn a_tail_shares_its_parents_data_and_a_write_copies_it() {
    for (name, p) in [
        ("events", events()),
        ("lqg", lqg()),
        ("per-slot", per_slot()),
    ] {
        let x = state(&p, 1);
        let t = p.tail_from_state(2, &x, 5);
        let tt = t.tail(1, &x[..p.n() * p.n()], 2);
        assert!(t.shares_data_with(&p), "{name}: tail");
        assert!(tt.shares_data_with(&p), "{name}: tail of a tail");
        assert!(Shared::ptr_eq(&t.model, &p.model), "{name}");
        assert!(Shared::ptr_eq(&tt.rows, &p.rows), "{name}");
        assert!(
            p.bounding_problem().shares_data_with(&p),
            "{name}: bounding"
        );
        // The check can fail: a problem built again holds its own copy.
        let again = match name {
            "events" => events(),
            "lqg" => lqg(),
            _ => per_slot(),
        };
        assert!(!again.shares_data_with(&p), "{name}: rebuilt");
        assert!(!Shared::ptr_eq(&again.model, &p.model), "{name}: rebuilt");

        // A write goes to a copy: neither the parent nor the tail see it.
        let a_before = p.model.a.clone();
        let mut w = t.clone();
        w.model.a[(0, 0)] += 0.5;
        assert_eq!(p.model.a, a_before, "{name}: the parent's A");
        assert_eq!(t.model.a, a_before, "{name}: the tail's A");
        assert!(
            !Shared::ptr_eq(&w.model, &t.model),
            "{name}: copied on write"
        );
        assert!(!w.shares_data_with(&t), "{name}");
        let mut ws = CovWorkspace::new(p.n());
        let s = t.initial_state();
        let (mut o1, mut o2) = (vec![0.0; s.len()], vec![0.0; s.len()]);
        let sel = &t.choices(0)[0];
        t.step(&mut ws, 0, &s, sel, &mut o1);
        w.step(&mut ws, 0, &s, sel, &mut o2);
        assert_ne!(
            bits(&o1),
            bits(&o2),
            "{name}: the written model is the one stepped"
        );
    }
}
