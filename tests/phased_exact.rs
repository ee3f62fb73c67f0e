//! The exact schedules on a three-phase feeder: brute force, the branch and
//! bound (`optimal`) and the mixed-integer search (`miqp`) on
//! `scenarios/ieee13_exact.toml` (IEEE 13, five single-phase meters, six
//! slots) against an enumeration of all 5^6 schedules written here with the
//! textbook Kalman filter, and a sweep of that scenario against the same
//! enumeration at each swept value.

mod common;

use gridpoll::scenario::Scenario;
use gridpoll::schedule::SchedulerOptions;
use gridpoll::sim::experiment::plan;
use nalgebra::DMatrix;
use std::process::Command;

/// `scenarios/ieee13_exact.toml`, its script's path made absolute, with
/// `walk_step` replaced, written into `dir`.
fn variant(dir: &std::path::Path, walk_step: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(common::root().join("scenarios/ieee13_exact.toml")).unwrap();
    let script = common::root().join("scenarios/data/opendss");
    let text = text.replace("\"data/opendss", &format!("\"{}", script.display()));
    assert!(text.contains("walk_step = 0.02"));
    let text = text.replace("walk_step = 0.02", &format!("walk_step = {walk_step}"));
    let path = dir.join(format!("exact-{walk_step}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The binary, run from the project root.
fn gridpoll(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args(args)
        .current_dir(common::root())
        .output()
        .expect("runs")
}

/// Every schedule of the scenario by depth-first enumeration with the
/// textbook filter of `common::kalman`: `(least Σ_k trace P_k, cost of each
/// sequence by its sensor numbers)`.
struct Enumeration {
    best: f64,
    costs: std::collections::HashMap<Vec<usize>, f64>,
}

fn enumerate(s: &Scenario) -> Enumeration {
    let problem = s.problem().expect("problem");
    let m = &problem.model;
    let k_max = m.horizon;
    let mut out = Enumeration {
        best: f64::INFINITY,
        costs: Default::default(),
    };
    fn walk(
        m: &gridpoll::model::Model,
        k_max: usize,
        p: &DMatrix<f64>,
        path: &mut Vec<usize>,
        cost: f64,
        out: &mut Enumeration,
    ) {
        if path.len() == k_max {
            out.best = out.best.min(cost);
            out.costs.insert(path.clone(), cost);
            return;
        }
        for i in 0..m.sensors.len() {
            let next = common::kalman::update(m, &common::kalman::predict(m, p), &[i]);
            path.push(i);
            walk(m, k_max, &next, path, cost + next.trace(), out);
            path.pop();
        }
    }
    walk(m, k_max, &m.p0, &mut Vec::new(), 0.0, &mut out);
    out
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs()
}

/// Oracle: the enumeration above (all 15 625 schedules, the tests' own
/// filter, independent of `Problem`'s covariance code). Brute force, optimal
/// and miqp all plan a schedule of the least cost, and optimal's proven
/// bound is below it; greedy pays more (the case was picked so: were the
/// exact schedulers to stop at their greedy start, the test fails).
#[test]
fn exact_schedules_on_a_three_phase_feeder_meet_the_enumeration() {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::load(&variant(dir.path(), "0.02")).expect("loads");
    let problem = s.problem().unwrap();
    assert_eq!(problem.n_sensors(), 5);
    assert_eq!(problem.horizon(), 6);
    let e = enumerate(&s);
    assert_eq!(e.costs.len(), 15_625);
    let opts = SchedulerOptions::default();
    let greedy = plan(&problem, "greedy", &opts).unwrap();
    assert!(
        greedy.objective_cost > e.best * (1.0 + 1e-4),
        "greedy is optimal here ({} vs {}): the case tests nothing",
        greedy.objective_cost,
        e.best
    );
    for name in ["brute-force", "optimal", "miqp"] {
        let p = plan(&problem, name, &opts).unwrap();
        let seq: Vec<usize> = p.schedule.slots.iter().map(|sel| sel[0]).collect();
        let by_enumeration = e.costs[&seq];
        assert!(
            close(p.objective_cost, by_enumeration, 1e-9),
            "{name}: its cost {} is not the enumeration's cost of its sequence {}",
            p.objective_cost,
            by_enumeration
        );
        assert!(
            close(by_enumeration, e.best, 1e-9),
            "{name}: {seq:?} costs {by_enumeration}, the least is {}",
            e.best
        );
    }
    let optimal = plan(&problem, "optimal", &opts).unwrap();
    let lb = optimal
        .schedule
        .lower_bound
        .expect("optimal proves a bound");
    assert!(lb <= e.best * (1.0 + 1e-9), "bound {lb} over {}", e.best);
    assert!(
        lb >= e.best * (1.0 - 1e-6),
        "optimal's bound {lb} is not tight"
    );
}

/// Oracle: the enumeration, at each point of a sweep of the walk's step over
/// the three-phase scenario (the scenario is rebuilt from its OpenDSS script
/// at each point): optimal's Σ trace P is the least, round-robin's the
/// enumeration's cost of `1 2 3 4 5 1`, and the AC truth runs at every point.
#[test]
fn a_sweep_of_a_three_phase_scenario_has_the_enumeration_s_costs_at_each_point() {
    let dir = tempfile::tempdir().unwrap();
    let sc = variant(dir.path(), "0.02");
    let json = dir.path().join("sweep.json");
    let o = gridpoll(&[
        "sweep",
        sc.to_str().unwrap(),
        "--set",
        "feeder.walk_step=0.01,0.03",
        "--schedulers",
        "round-robin,optimal",
        "--runs",
        "8",
        "--quiet",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    for (point, step) in points.iter().zip(["0.01", "0.03"]) {
        let e = enumerate(&Scenario::load(&variant(dir.path(), step)).unwrap());
        let rows = point["rows"].as_array().unwrap();
        let row = |name: &str| {
            rows.iter()
                .find(|r| r["scheduler"] == name)
                .unwrap_or_else(|| panic!("{step}: no {name} row"))
        };
        let rr = row("round-robin")["trace_cost"].as_f64().unwrap();
        assert!(
            close(rr, e.costs[&vec![0, 1, 2, 3, 4, 0]], 1e-9),
            "{step}: round-robin {rr}"
        );
        let opt = row("optimal")["trace_cost"].as_f64().unwrap();
        assert!(
            close(opt, e.best, 1e-9),
            "{step}: optimal {opt} vs {}",
            e.best
        );
        assert_eq!(point["ac"]["failed_runs"], 0, "{step}");
        assert_eq!(row("optimal")["ac"]["converged_runs"], 8, "{step}");
    }
}

/// Oracle: the enumeration again, through `compare` on the shipped scenario
/// as a user runs it: every exact row prints the least Σ trace P, greedy's
/// row more.
#[test]
fn compare_on_the_shipped_scenario_prints_the_least_cost_for_every_exact_row() {
    let dir = tempfile::tempdir().unwrap();
    let e = enumerate(&Scenario::load(&variant(dir.path(), "0.02")).unwrap());
    let o = gridpoll(&[
        "compare",
        "scenarios/ieee13_exact.toml",
        "--runs",
        "8",
        "--format",
        "json",
        "--no-timing",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v["schedulers"].as_array().expect("rows");
    let cost = |name: &str| {
        rows.iter()
            .find(|r| r["scheduler"] == name)
            .and_then(|r| r["trace_cost"].as_f64())
            .unwrap_or_else(|| panic!("no {name} row"))
    };
    for name in ["brute-force", "optimal", "miqp"] {
        assert!(close(cost(name), e.best, 1e-9), "{name}: {}", cost(name));
    }
    assert!(cost("greedy") > e.best * (1.0 + 1e-4));
}
