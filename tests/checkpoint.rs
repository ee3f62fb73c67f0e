//! `schedule --checkpoint FILE`: a search killed outright still leaves its
//! certificate, and a finished one its schedule.
//!
//! The killed search is a real child process sent SIGKILL once the
//! checkpoint exists (an observable event, polled; no sleep-then-expect).
//! Its certificate is checked against schedules computed here: any
//! schedule's cost is at least a proven lower bound.

mod common;

use gridpoll::schedule::SchedulerOptions;
use gridpoll::sim::experiment;
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn read(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).expect("checkpoint written")).expect("valid JSON")
}

#[test]
fn a_killed_search_leaves_a_valid_certificate() {
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("ck.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "schedule",
            "scenarios/ieee33.toml",
            "--scheduler",
            "optimal",
        ])
        .args(["--time-limit", "600", "--checkpoint"])
        .arg(&ck)
        .current_dir(common::root())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("binary starts");
    let deadline = Instant::now() + Duration::from_secs(300);
    while !ck.exists() {
        assert!(Instant::now() < deadline, "no checkpoint within 300 s");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the search ended early"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().expect("SIGKILL");
    child.wait().unwrap();
    let v = read(&ck);
    assert_eq!(v["gridpoll_checkpoint"], 1);
    assert_eq!(v["final"], false, "killed long before a proof");
    let (cost, lb) = (
        v["objective_cost"].as_f64().unwrap(),
        v["lower_bound"].as_f64().unwrap(),
    );
    assert!(lb > 0.0 && lb <= cost, "{v}");
    let gap = v["gap_pct"].as_f64().unwrap();
    assert!((gap - 100.0 * (cost - lb) / lb).abs() < 1e-9, "{v}");
    // The bound holds for every schedule: check it on two computed here.
    let s =
        gridpoll::scenario::Scenario::load(&common::root().join("scenarios/ieee33.toml")).unwrap();
    let problem = s.problem().unwrap();
    for name in ["round-robin", "sliding-d2"] {
        let p = experiment::plan(&problem, name, &SchedulerOptions::default()).unwrap();
        assert!(
            lb <= p.objective_cost,
            "{name}: {} < bound {lb}",
            p.objective_cost
        );
    }
}

#[test]
fn a_finished_search_checkpoints_its_schedule() {
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("ck.json");
    let run = |force: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_gridpoll"));
        c.args([
            "schedule",
            "scenarios/paper.toml",
            "--scheduler",
            "optimal",
            "--json",
        ])
        .args(["--no-timing", "--checkpoint"])
        .arg(&ck)
        .current_dir(common::root());
        if force {
            c.arg("--force");
        }
        c.output().expect("binary runs")
    };
    let o = run(false);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out: Value = serde_json::from_slice(&o.stdout).unwrap();
    let v = read(&ck);
    assert_eq!(v["final"], true);
    assert_eq!(v["optimal"], true);
    for key in [
        "sequence",
        "objective_cost",
        "lower_bound",
        "gap_pct",
        "stopped_by",
    ] {
        assert_eq!(v[key], out[key], "{key}");
    }
    // An existing checkpoint is not overwritten without --force.
    let again = run(false);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--checkpoint"));
    assert!(run(true).status.success());
}
