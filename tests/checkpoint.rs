//! `schedule --checkpoint FILE` and `--resume FILE`: a search killed
//! outright still leaves its certificate and its open nodes, a search
//! continued from them keeps its bound and ends where an uninterrupted one
//! ends, and a finished one leaves its schedule.
//!
//! Kill moments are states of the search, not times: the child is sent
//! SIGKILL once the saved state shows the moment (the first state, then one
//! with open nodes inside a pass), on the IEEE 33-bus feeder over a day of
//! 96 slots — `8^96` schedules, a search no machine proves while the test
//! waits (the 40-slot one still has a 2.8 % gap after ten minutes). The
//! runs that must finish are stopped by node counts, which are the same on
//! every machine.

mod common;

use gridpoll::schedule::optimal::resume::SavedSearch;
use gridpoll::schedule::SchedulerOptions;
use gridpoll::sim::experiment;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

fn read(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).expect("checkpoint written")).expect("valid JSON")
}

fn nodes_of(ck: &Path) -> PathBuf {
    let mut s = ck.as_os_str().to_owned();
    s.push(".nodes");
    PathBuf::from(s)
}

/// The saved state, if one is there (it is renamed into place whole).
fn saved(ck: &Path) -> Option<SavedSearch> {
    let bytes = std::fs::read(nodes_of(ck)).ok()?;
    Some(SavedSearch::from_bytes(&bytes).expect("a saved state is always whole"))
}

fn gridpoll(dir: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gridpoll"));
    c.arg("schedule").args(args).current_dir(dir);
    c
}

/// Waits until the saved state satisfies `moment`, then kills the child.
fn kill_at(child: &mut Child, ck: &Path, moment: impl Fn(&SavedSearch) -> bool) -> SavedSearch {
    let deadline = Instant::now() + Duration::from_secs(900);
    loop {
        if let Some(v) = saved(ck) {
            if moment(&v) {
                child.kill().expect("SIGKILL");
                child.wait().unwrap();
                // The child may have saved once more before it died.
                return saved(ck).expect("still there");
            }
        }
        assert!(Instant::now() < deadline, "the moment did not come");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the search ended before the moment"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The certificate JSON and saved state of a killed search hold for every
/// schedule: checked on two computed here.
fn check_killed(ck: &Path, v: &SavedSearch, costs: &[f64]) {
    let j = read(ck);
    assert_eq!(j["gridpoll_checkpoint"], 1);
    assert_eq!(j["final"], false, "a day of slots is never proven");
    let (cost, lb) = (
        j["objective_cost"].as_f64().unwrap(),
        j["lower_bound"].as_f64().unwrap(),
    );
    assert!(lb > 0.0 && lb <= cost, "{j}");
    let gap = j["gap_pct"].as_f64().unwrap();
    assert!((gap - 100.0 * (cost - lb) / lb).abs() < 1e-9, "{j}");
    assert!(!v.finished());
    assert!(v.lower_bound() > 0.0 && v.lower_bound() <= v.incumbent_cost());
    for &c in costs {
        assert!(
            lb <= c && v.lower_bound() <= c,
            "bound above a schedule's cost {c}"
        );
    }
}

#[test]
fn a_killed_search_leaves_its_certificate_and_resumes_from_it() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(common::root().join("scenarios/ieee33.toml")).unwrap();
    let day = text.replacen("horizon = 40", "horizon = 96", 1);
    assert_ne!(day, text);
    std::fs::write(dir.path().join("day.toml"), day).unwrap();
    let s = gridpoll::scenario::Scenario::load(&dir.path().join("day.toml")).unwrap();
    let problem = s.problem().unwrap();
    assert_eq!(problem.horizon(), 96);
    let costs: Vec<f64> = ["round-robin", "sliding-d2"]
        .iter()
        .map(|name| {
            experiment::plan(&problem, name, &SchedulerOptions::default())
                .unwrap()
                .objective_cost
        })
        .collect();
    let ck = dir.path().join("ck.json");
    let quiet = |mut c: Command| {
        c.stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        c.spawn().expect("binary starts")
    };
    let base = ["day.toml", "--scheduler", "optimal", "--time-limit", "3600"];
    // Moment 1: the first saved state (the root, before any node).
    let mut args = base.to_vec();
    args.extend(["--checkpoint", "ck.json"]);
    let mut child = quiet(gridpoll(dir.path(), &args));
    let first = kill_at(&mut child, &ck, |_| true);
    check_killed(&ck, &first, &costs);
    // Moment 2: resumed, killed once a state has open nodes inside a pass.
    let mut args = base.to_vec();
    args.extend(["--resume", "ck.json"]);
    let mut child = quiet(gridpoll(dir.path(), &args));
    let first_nodes = first.nodes_expanded();
    let inside = kill_at(&mut child, &ck, |v| {
        v.depth() > 0 && v.nodes_expanded() > first_nodes
    });
    check_killed(&ck, &inside, &costs);
    assert!(
        inside.lower_bound() >= first.lower_bound(),
        "the bound is kept"
    );
    assert!(inside.incumbent_cost() <= first.incumbent_cost());
    // Resumed again and stopped by a node count: the bound never falls
    // and the schedule is no worse.
    let max = (inside.nodes_expanded() + 2000).to_string();
    let mut args = base.to_vec();
    args.extend(["--resume", "ck.json", "--json", "--max-nodes", &max]);
    let o = gridpoll(dir.path(), &args).output().expect("binary runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out: Value = serde_json::from_slice(&o.stdout).unwrap();
    let (cost, lb) = (
        out["objective_cost"].as_f64().unwrap(),
        out["lower_bound"].as_f64().unwrap(),
    );
    assert_eq!(out["optimal"], false);
    assert!(
        lb >= inside.lower_bound() && cost <= inside.incumbent_cost(),
        "{out}"
    );
    for &c in &costs {
        assert!(lb <= c, "bound {lb} above a schedule's cost {c}");
    }
    let j = read(&ck);
    assert_eq!(j["final"], true);
    assert_eq!(j["lower_bound"], out["lower_bound"]);
}

fn json(o: &Output) -> Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("JSON")
}

#[test]
fn a_search_stopped_by_a_node_count_resumes_to_the_uninterrupted_answer() {
    let dir = tempfile::tempdir().unwrap();
    let paper = common::root().join("scenarios/paper.toml");
    let paper = paper.to_str().unwrap();
    let plain = ["--scheduler", "optimal", "--json", "--no-timing"];
    let mut args = vec![paper];
    args.extend(plain);
    let whole = json(&gridpoll(dir.path(), &args).output().unwrap());
    assert_eq!(whole["optimal"], true);
    let nodes = whole["nodes_expanded"].as_u64().unwrap();
    assert!(nodes > 100, "{nodes}");
    // Stopped at a tenth and at a half of the whole search's nodes.
    for (i, stop) in [nodes / 10, nodes / 2].into_iter().enumerate() {
        let ck = format!("ck{i}.json");
        let stop = stop.to_string();
        let mut args = vec![paper];
        args.extend(plain);
        args.extend(["--checkpoint", &ck, "--max-nodes", &stop]);
        let stopped = json(&gridpoll(dir.path(), &args).output().unwrap());
        assert_eq!(stopped["optimal"], false);
        assert_eq!(stopped["stopped_by"], "max_nodes");
        let mut args = vec![paper];
        args.extend(plain);
        args.extend(["--resume", &ck]);
        let resumed = json(&gridpoll(dir.path(), &args).output().unwrap());
        for key in ["sequence", "objective_cost", "lower_bound", "optimal"] {
            assert_eq!(resumed[key], whole[key], "stopped at {stop} nodes: {key}");
        }
        assert!(
            resumed["lower_bound"].as_f64() >= stopped["lower_bound"].as_f64(),
            "the bound is kept"
        );
        assert_eq!(read(&dir.path().join(&ck))["final"], true);
    }
}

#[test]
fn resume_refuses_a_missing_file_another_problem_and_another_scheduler() {
    let dir = tempfile::tempdir().unwrap();
    let paper = common::root().join("scenarios/paper.toml");
    let paper = paper.to_str().unwrap();
    let fails = |args: &[&str], what: &str| {
        let o = gridpoll(dir.path(), args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--resume") && err.contains(what), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(o.stdout.is_empty());
    };
    fails(
        &[paper, "--scheduler", "optimal", "--resume", "none.json"],
        "cannot read",
    );
    let o = gridpoll(
        dir.path(),
        &[
            paper,
            "--scheduler",
            "optimal",
            "--checkpoint",
            "ck.json",
            "--max-nodes",
            "10",
        ],
    )
    .output()
    .unwrap();
    assert!(o.status.success());
    fails(
        &[
            paper,
            "--scheduler",
            "optimal",
            "--objective",
            "lqg",
            "--resume",
            "ck.json",
        ],
        "another problem",
    );
    fails(
        &[paper, "--scheduler", "greedy", "--resume", "ck.json"],
        "optimal",
    );
    std::fs::write(dir.path().join("ck.json.nodes"), b"garbage").unwrap();
    fails(
        &[paper, "--scheduler", "optimal", "--resume", "ck.json"],
        "not a saved search",
    );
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
