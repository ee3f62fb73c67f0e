//! Robustness: mutated scenario files never panic and are rejected with one
//! line naming a field; long horizons keep P symmetric positive definite and
//! reach the DARE steady state, also with R spanning 1e-6 … 1e6.

mod common;

use gridpoll::model::lqr;
use gridpoll::model::problem::Problem;
use gridpoll::model::{Model, Objective, Sensor};
use gridpoll::scenario::Scenario;
use gridpoll::schedule::{self, SchedulerOptions};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

fn paper_text() -> String {
    std::fs::read_to_string(common::root().join("scenarios/paper.toml")).unwrap()
}

fn check_outcome(text: &str) {
    match Scenario::parse("mutant.toml", text) {
        Ok(s) => {
            // Accepted files must also plan without panicking: either a
            // problem whose schedules fill every slot with `s` available
            // sensors, or a one-line reason (what the CLI prints after the
            // file name).
            match s.problem() {
                Ok(p) => {
                    let opts = SchedulerOptions {
                        window: 2,
                        max_nodes: 100_000,
                        ..Default::default()
                    };
                    for name in ["round-robin", "greedy"] {
                        match schedule::from_name(name, &opts).unwrap().schedule(&p) {
                            Ok(sched) => {
                                assert_eq!(sched.slots.len(), p.horizon(), "{name}");
                                for (k, sel) in sched.slots.iter().enumerate() {
                                    assert_eq!(sel.len(), p.slots_per_step, "{name} slot {k}");
                                    assert!(
                                        sel.iter().all(|&i| p.is_available(k, i)),
                                        "{name} slot {k}: {sel:?} not available"
                                    );
                                }
                            }
                            Err(e) => {
                                let msg = e.to_string();
                                assert!(!msg.is_empty() && !msg.contains('\n'), "{name}: {msg:?}");
                            }
                        }
                    }
                }
                Err(e) => {
                    let msg = e.to_string();
                    assert!(!msg.is_empty() && !msg.contains('\n'), "problem: {msg:?}");
                }
            }
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with("mutant.toml: "), "{msg}");
            assert!(!msg.contains('\n'), "one line: {msg:?}");
            assert!(!e.field.is_empty(), "{msg}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 600, rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha, ..ProptestConfig::default() })]

    #[test]
    fn byte_mutations_never_panic(pos in 0usize..4000, byte in 0u8..128, del in 0usize..3) {
        let mut bytes = paper_text().into_bytes();
        let p = pos % bytes.len();
        match del {
            0 => bytes[p] = byte,
            1 => { bytes.remove(p); }
            _ => bytes.insert(p, byte),
        }
        let text = String::from_utf8_lossy(&bytes).into_owned();
        check_outcome(&text);
    }

    #[test]
    fn number_mutations_never_panic(which in 0usize..200, value in prop_oneof![
        Just("nan".to_string()), Just("-inf".to_string()), Just("0".to_string()), Just("-1".to_string()),
        Just("1e308".to_string()), Just("1e-308".to_string()), Just("99999999999".to_string()),
        (-1000.0f64..1000.0).prop_map(|v| format!("{v}")),
    ]) {
        let text = paper_text();
        // Replace the which-th number-looking token.
        let mut count = 0;
        let mut out = String::new();
        let mut done = false;
        for tok in text.split_inclusive([',', ']', '[', ' ', '\n']) {
            let trimmed = tok.trim_end_matches([',', ']', '[', ' ', '\n']);
            if !done && !trimmed.is_empty() && trimmed.parse::<f64>().is_ok() {
                if count == which {
                    out.push_str(&tok.replacen(trimmed, &value, 1));
                    done = true;
                    continue;
                }
                count += 1;
            }
            out.push_str(tok);
        }
        check_outcome(&out);
    }

    #[test]
    fn line_deletions_never_panic(line in 0usize..120) {
        let text = paper_text();
        let lines: Vec<&str> = text.lines().collect();
        let l = line % lines.len();
        let out: String = lines.iter().enumerate().filter(|(i, _)| *i != l).map(|(_, s)| format!("{s}\n")).collect();
        check_outcome(&out);
    }
}

#[test]
fn hostile_sizes_are_refused_up_front_with_the_numbers() {
    let text = paper_text().replace("horizon = 40", "horizon = 1000000000");
    let e = Scenario::parse("big.toml", &text).unwrap_err().to_string();
    assert!(e.contains("1000000000") && e.contains("limit"), "{e}");
    // N^d = 3^32 ≈ 1.9e15 window leaves.
    let s = common::paper();
    let p = s.problem().unwrap();
    let opts = SchedulerOptions {
        window: 32,
        ..Default::default()
    };
    let e = schedule::from_name("sliding", &opts)
        .unwrap()
        .schedule(&p)
        .unwrap_err()
        .to_string();
    assert!(e.contains("3^32") && e.contains("1.9e15"), "{e}");
    // n = 10^4: a 10^4 × 10^4 A is refused by size before anything is allocated for it.
    let row = format!("[{}]", vec!["0"; 10_000].join(","));
    let text = paper_text().replacen("A = [[1.03, 0.0, 0.0],", &format!("A = [{row},"), 1);
    let e = Scenario::parse("wide.toml", &text).unwrap_err().to_string();
    assert!(
        e.contains("model.A") && e.contains("exceeds the size limit"),
        "{e}"
    );
}

fn ill_conditioned_model(horizon: usize) -> Model {
    let s = |i: usize, r: f64| {
        let mut h = DMatrix::zeros(1, 3);
        h[(0, i)] = 1.0;
        Sensor::new(format!("S{}", i + 1), h, DMatrix::from_element(1, 1, r)).unwrap()
    };
    let a = DMatrix::from_row_slice(3, 3, &[1.03, 0.2, 0.0, 0.0, 1.02, 0.1, 0.05, 0.0, 1.05]);
    Model {
        a,
        b: DMatrix::identity(3, 3),
        q: DMatrix::from_diagonal(&DVector::from_vec(vec![0.05, 0.02, 0.01])),
        d: DMatrix::identity(3, 3),
        e: DMatrix::identity(3, 3),
        sensors: vec![s(0, 1e-6), s(1, 1.0), s(2, 1e6)],
        x0: DVector::from_element(3, 1.0),
        x0_hat: DVector::zeros(3),
        p0: DMatrix::identity(3, 3) * 1e3,
        horizon,
    }
}

fn assert_spd_everywhere(covs: &[Vec<f64>]) {
    for (k, p) in covs.iter().enumerate() {
        let m = DMatrix::from_column_slice(3, 3, p);
        assert_eq!(
            m,
            m.transpose(),
            "slot {}: P must be exactly symmetric",
            k + 1
        );
        assert!(m.iter().all(|v| v.is_finite()), "slot {}", k + 1);
        assert!(
            m.clone().cholesky().is_some(),
            "slot {}: P must be positive definite: {m}",
            k + 1
        );
    }
}

#[test]
fn ten_thousand_slots_stay_positive_definite_and_reach_the_dare() {
    const K: usize = 10_000;
    // Paper scenario, round-robin, K = 10^4.
    let mut s = common::paper();
    s.model.horizon = K;
    let p = s.problem().unwrap();
    let rr = schedule::from_name("round-robin", &SchedulerOptions::default())
        .unwrap()
        .schedule(&p)
        .unwrap();
    let (covs, _) = p.evaluate(&rr.slots);
    assert_spd_everywhere(&covs);
    // Period-3 steady state: P_k and P_{k+3} agree at the end.
    let d: f64 = covs[K - 1]
        .iter()
        .zip(&covs[K - 4])
        .map(|(a, b)| (a - b).abs())
        .sum();
    assert!(d < 1e-12, "periodic steady state, {d}");

    // Ill-conditioned sensors, greedy over 10^4 slots, then a constant
    // schedule, which must converge to kalman_dare for that sensor.
    let model = ill_conditioned_model(K);
    let problem = Problem::new(model.clone(), Objective::Trace, 1, vec![0, 1, 2], None).unwrap();
    let g = schedule::from_name("greedy", &SchedulerOptions::default())
        .unwrap()
        .schedule(&problem)
        .unwrap();
    assert_spd_everywhere(&problem.evaluate(&g.slots).0);
    for i in 0..3 {
        let (covs, _) = problem.evaluate(&vec![vec![i]; K]);
        assert_spd_everywhere(&covs);
        let sensor = &model.sensors[i];
        let (_, post) = lqr::kalman_dare(&model.a, &sensor.h, &model.q, &sensor.r).unwrap();
        let last = DMatrix::from_column_slice(3, 3, &covs[K - 1]);
        assert!(
            (&last - &post).norm() <= 1e-7 * post.norm(),
            "sensor {i}: {last} vs {post}"
        );
    }
}
