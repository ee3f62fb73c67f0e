//! `gridpoll sweep` and `gridpoll merge` through the binary: outputs,
//! determinism across thread counts, sharded + merged = unsharded byte for
//! byte, refusals kept in rows, path and value errors naming the field, output
//! files never clobbered, and Ctrl-C keeping the points already done (kills
//! and `--resume` are in `sweep_resume.rs`).

mod common;
#[cfg(target_os = "linux")]
mod signals;

use std::path::Path;
use std::process::{Command, Output};

fn gridpoll(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args(args)
        .current_dir(common::root())
        .output()
        .expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 temp path")
}

fn json_file(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).expect("file written")).expect("valid JSON")
}

/// A one-line error with exit code 2 whose text contains every `needle`.
fn input_error(o: &Output, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "one line: {e}");
    for n in needles {
        assert!(e.contains(n), "{n:?} not in {e}");
    }
}

#[test]
fn window_sweep_writes_json_and_csv_identical_for_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for threads in ["1", "3"] {
        let (j, c) = (
            dir.path().join(format!("w{threads}.json")),
            dir.path().join(format!("w{threads}.csv")),
        );
        let o = gridpoll(&[
            "sweep",
            "scenarios/paper.toml",
            "--set",
            "schedule.window=1:3:1",
            "--schedulers",
            "sliding,greedy",
            "--runs",
            "40",
            "--threads",
            threads,
            "--json",
            p(&j),
            "--csv",
            p(&c),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        files.push((std::fs::read(&j).unwrap(), std::fs::read(&c).unwrap()));
    }
    assert!(files[0] == files[1], "thread count changed the output");

    let v = json_file(&dir.path().join("w1.json"));
    assert_eq!(v["points_total"], 3);
    assert_eq!(v["points_done"], 3);
    assert_eq!(v["interrupted"], false);
    assert!(v["shard"].is_null());
    assert_eq!(
        v["schedulers"],
        serde_json::json!(["round-robin", "sliding", "greedy"]),
        "the baseline is prepended"
    );
    let points = v["points"].as_array().unwrap();
    for (k, pt) in points.iter().enumerate() {
        assert_eq!(pt["values"][0], k + 1);
        let rows = pt["rows"].as_array().unwrap();
        assert_eq!(rows[0]["baseline"], true);
        assert_eq!(rows[0]["gain_vs_baseline_pct"], 0.0);
        // `sliding` follows the swept window.
        assert_eq!(rows[1]["label"], format!("sliding-d{}", k + 1));
        for r in rows {
            assert_eq!(r["status"], "ok");
            let m = r["mean_cost"].as_f64().unwrap();
            let ci = r["cost_ci95"].as_array().unwrap();
            assert!(ci[0].as_f64().unwrap() < m && m < ci[1].as_f64().unwrap());
            assert!(r["expected_cost"].as_f64().unwrap() > 0.0);
        }
    }
    // Window 1 is greedy: same plan, same cost under common random numbers.
    let r0 = &points[0]["rows"];
    assert_eq!(r0[1]["trace_cost"], r0[2]["trace_cost"]);
    assert_eq!(r0[1]["mean_cost"], r0[2]["mean_cost"]);
    // A longer window never plans a worse Σ trace here (the paper's d = 1..3).
    let tc = |k: usize| points[k]["rows"][1]["trace_cost"].as_f64().unwrap();
    assert!(tc(2) <= tc(0) + 1e-9, "{} vs {}", tc(2), tc(0));

    let csv = String::from_utf8(files[0].1.clone()).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("point,schedule.window,scheduler,label,"));
    assert_eq!(lines.len(), 1 + 3 * 3, "a row per point and scheduler");
    let cols = lines[0].split(',').count();
    assert!(lines.iter().all(|l| l.split(',').count() == cols));
    assert!(
        lines[5].starts_with("1,2,sliding,sliding-d2,false,ok,"),
        "{}",
        lines[5]
    );
}

#[test]
fn sharded_then_merged_equals_the_unsharded_sweep_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    let base = [
        "sweep",
        "scenarios/paper.toml",
        "--set",
        "sensors[2].R[0][0]=0.5,2",
        "--set",
        "schedule.window=1,2",
        "--schedulers",
        "round-robin,sliding",
        "--runs",
        "30",
        "--quiet",
    ];
    let run = |extra: &[&str]| {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        let o = gridpoll(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let (full_j, full_c) = (d("full.json"), d("full.csv"));
    run(&["--json", p(&full_j), "--csv", p(&full_c)]);
    // 4 points over 3 shards: uneven slices (2, 1, 1), given out of order.
    for i in 1..=3 {
        let f = d(&format!("s{i}.json"));
        run(&["--shard", &format!("{i}/3"), "--json", p(&f)]);
        let v = json_file(&f);
        assert_eq!(v["shard"]["index"], i);
        let idx: Vec<u64> = v["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["index"].as_u64().unwrap())
            .collect();
        assert!(idx.iter().all(|&k| k % 3 == i as u64 - 1), "{idx:?}");
    }
    let (m_j, m_c) = (d("merged.json"), d("merged.csv"));
    let o = gridpoll(&[
        "merge",
        p(&d("s3.json")),
        p(&d("s1.json")),
        p(&d("s2.json")),
        "--json",
        p(&m_j),
        "--csv",
        p(&m_c),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&m_j).unwrap(),
        std::fs::read(&full_j).unwrap()
    );
    assert_eq!(
        std::fs::read(&m_c).unwrap(),
        std::fs::read(&full_c).unwrap()
    );
    let v = json_file(&full_j);
    assert_eq!(v["points_total"], 4);
    assert_eq!(
        v["points"][3]["label"],
        "sensors[2].R[0][0]=2 schedule.window=2"
    );

    // Refusals, each one line, exit 2.
    let o = gridpoll(&["merge", p(&d("s1.json")), p(&d("s2.json"))]);
    input_error(&o, &["missing shard(s) 3/3"]);
    let o = gridpoll(&[
        "merge",
        p(&d("s1.json")),
        p(&d("s1.json")),
        p(&d("s2.json")),
    ]);
    input_error(&o, &["duplicate shard 1/3"]);
    let o = gridpoll(&["merge", p(&full_j)]);
    input_error(&o, &["not a shard"]);
    // A shard of another sweep (other runs): a different fingerprint.
    let mut args = base.to_vec();
    args[9] = "31";
    let other = d("other.json");
    args.extend_from_slice(&["--shard", "3/3", "--json", p(&other)]);
    assert!(gridpoll(&args).status.success());
    let o = gridpoll(&["merge", p(&d("s1.json")), p(&d("s2.json")), p(&other)]);
    input_error(&o, &["other.json", "different sweep"]);
    // An interrupted shard is refused, and so is a file that is no sweep.
    let mut v = json_file(&d("s3.json"));
    v["interrupted"] = serde_json::json!(true);
    let cut = d("cut.json");
    std::fs::write(&cut, serde_json::to_string(&v).unwrap()).unwrap();
    let o = gridpoll(&["merge", p(&d("s1.json")), p(&d("s2.json")), p(&cut)]);
    input_error(&o, &["interrupted", "again with --resume"]);
    let o = gridpoll(&["merge", "scenarios/paper.toml"]);
    input_error(&o, &["paper.toml", "not a gridpoll sweep output"]);
    // merge never overwrites without --force.
    let o = gridpoll(&[
        "merge",
        p(&d("s1.json")),
        p(&d("s2.json")),
        p(&d("s3.json")),
        "--json",
        p(&m_j),
    ]);
    input_error(&o, &["already exists", "--force"]);
}

#[test]
fn bad_paths_and_values_are_one_line_errors_naming_the_field() {
    let sweep =
        |set: &str| gridpoll(&["sweep", "scenarios/paper.toml", "--set", set, "--runs", "5"]);
    input_error(
        &sweep("sensors[9].R[0][0]=1"),
        &["--set sensors[9].R[0][0]: no sensors[9] (sensors has 3 entries; paths count from 0)"],
    );
    input_error(&sweep("sensors[2].R=1"), &["sensors[2].R is a list"]);
    input_error(
        &sweep("schedule.window=2.5"),
        &["schedule.window is an integer"],
    );
    input_error(&sweep("schedule.window=x"), &["'x' is not a finite number"]);
    // Values are validated like a file: FILE [point]: field: message.
    input_error(
        &sweep("sensors[2].R[0][0]=1,-1"),
        &["scenarios/paper.toml [sensors[2].R[0][0]=-1]: sensors[2].R: must be positive definite"],
    );
    input_error(
        &sweep("schedule.window=0,1"),
        &["[schedule.window=0]: schedule.window: must be at least 1"],
    );
    input_error(&sweep("schedule.windw=3"), &["schedule.windw=3]", "windw"]);
    let o = gridpoll(&[
        "sweep",
        "scenarios/paper.toml",
        "--set",
        "schedule.window=1",
        "--shard",
        "4/3",
    ]);
    input_error(&o, &["--shard 4/3"]);
    let o = gridpoll(&[
        "sweep",
        "scenarios/paper.toml",
        "--set",
        "schedule.window=1",
        "--schedulers",
        "nonsense",
    ]);
    input_error(&o, &["--schedulers", "nonsense"]);
}

#[test]
fn a_refusing_scheduler_is_recorded_in_its_row_and_the_sweep_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("bf.json");
    let o = gridpoll(&[
        "sweep",
        "scenarios/paper.toml",
        "--set",
        "horizon=3,12",
        "--schedulers",
        "round-robin,brute-force",
        "--max-nodes",
        "1000",
        "--runs",
        "10",
        "--json",
        p(&j),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json_file(&j);
    let small = &v["points"][0]["rows"][1];
    assert_eq!(small["status"], "ok", "3^3 nodes fit");
    let big = &v["points"][1]["rows"][1];
    assert_eq!(big["status"], "refused");
    assert!(big["refusal"].as_str().unwrap().contains("1000"), "{big}");
    assert!(big["mean_cost"].is_null());
    assert_eq!(v["points"][1]["rows"][0]["status"], "ok");
    // The text table says why.
    let table = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(table.contains("exceed the limit of 1000"), "{table}");
}

#[test]
fn outputs_are_not_overwritten_without_force_and_the_scenario_never() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("s.toml");
    std::fs::copy(common::root().join("scenarios/paper.toml"), &scenario).unwrap();
    let out = dir.path().join("out.json");
    std::fs::write(&out, "keep me").unwrap();
    let args = |json: &Path, force: bool| {
        let mut a = vec![
            "sweep".to_string(),
            p(&scenario).to_string(),
            // A value every scheduler reads (a window would be refused:
            // paper.toml's schedulers name their own).
            "--set".into(),
            "simulation.seed=1".into(),
            "--runs".into(),
            "5".into(),
            "--json".into(),
            p(json).to_string(),
        ];
        if force {
            a.push("--force".into());
        }
        a
    };
    let run = |a: Vec<String>| gridpoll(&a.iter().map(String::as_str).collect::<Vec<_>>());
    input_error(
        &run(args(&out, false)),
        &["out.json already exists", "--force"],
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me");
    let o = run(args(&scenario, true));
    input_error(&o, &["would overwrite the input"]);
    assert!(std::fs::read_to_string(&scenario)
        .unwrap()
        .contains("[[sensors]]"));
    let o = run(args(&out, true));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json_file(&out)["points_done"], 1);
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}

#[test]
fn plot_and_recording_are_written() {
    let dir = tempfile::tempdir().unwrap();
    let (png, rrd) = (dir.path().join("w.png"), dir.path().join("w.rrd"));
    let o = gridpoll(&[
        "sweep",
        "scenarios/paper.toml",
        "--set",
        "sensors[2].R[0][0]=0.5:2:0.5",
        "--schedulers",
        "round-robin,greedy",
        "--runs",
        "20",
        "--plot",
        p(&png),
        "--record",
        p(&rrd),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(bytes.len() > 10_000, "a drawn figure, not a blank one");
    assert!(std::fs::metadata(&rrd).unwrap().len() > 1000);
    let table = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(table.contains("sensors[2].R[0][0]=1.5"), "{table}");
}

/// Ctrl-C (SIGINT) during a sweep: exit 130, and the JSON holds the points
/// finished before it, marked interrupted. The moment is the test's: the
/// sweep is stuck printing "point 1/400 done" into a full stderr pipe
/// (tests/signals) when the signal arrives, so exactly one point is done,
/// however fast the points are.
#[cfg(target_os = "linux")]
#[test]
fn ctrl_c_stops_the_sweep_and_keeps_the_completed_points() {
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("partial.json");
    let (stalled, writer) = signals::stalled_stderr();
    let mut child = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "sweep",
            "scenarios/paper.toml",
            "--set",
            "simulation.seed=1:400:1",
            "--runs",
            "200",
            "--json",
            p(&j),
        ])
        .current_dir(common::root())
        .stdout(Stdio::null())
        .stderr(writer)
        .spawn()
        .expect("binary starts");
    let rest = stalled.interrupt_at_first_line(&child, "the first progress line");
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{rest}");
    assert!(rest.contains("point 1/400 done"), "{rest}");
    assert!(
        rest.contains("interrupted after") && rest.contains("partial.json"),
        "{rest}"
    );
    let v = json_file(&j);
    assert_eq!(v["interrupted"], true);
    assert_eq!(v["points_done"], 1);
    assert_eq!(v["points"].as_array().unwrap().len(), 1);
    assert_eq!(v["points"][0]["rows"][0]["status"], "ok");
}

/// Waits until gridpoll's Ctrl-C handler is installed: SIGINT caught (bit
/// 2 − 1 of `SigCgt` in `/proc/PID/status`) and the ctrlc crate's thread
/// running. An observable event instead of a fixed sleep, which on a loaded
/// machine may end before the handler is there (and the SIGINT then kills
/// the process).
#[cfg(target_os = "linux")]
fn wait_for_sigint_handler(child: &mut std::process::Child) {
    let status = format!("/proc/{}/status", child.id());
    loop {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the process ended before installing its Ctrl-C handler"
        );
        let text = std::fs::read_to_string(&status).unwrap();
        let caught = text
            .lines()
            .find_map(|l| l.strip_prefix("SigCgt:"))
            .and_then(|m| u64::from_str_radix(m.trim(), 16).ok())
            .expect("SigCgt in /proc/PID/status");
        // SIGINT caught is not enough: the cleanup handler, installed first,
        // catches it too and ends the process by it. The Ctrl-C handler is
        // there once the ctrlc crate's thread ("ctrl-c") is.
        let ctrlc_thread = std::fs::read_dir(format!("/proc/{}/task", child.id()))
            .map(|tasks| {
                tasks.flatten().any(|t| {
                    std::fs::read_to_string(t.path().join("comm"))
                        .is_ok_and(|c| c.trim_end() == "ctrl-c")
                })
            })
            .unwrap_or(false);
        if caught & (1 << (2 - 1)) != 0 && ctrlc_thread {
            return;
        }
        // Polling an event, not timing one: any period works.
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Ctrl-C during a compare's Monte Carlo: exit 130, and the output holds
/// the first runs of each finished scheduler — exactly what a compare asked
/// for that many runs prints (common random numbers make the prefix valid).
/// At least one chunk of 4096 runs is always finished before the flag is
/// looked at, so the SIGINT may come at any time once the handler is there.
#[cfg(target_os = "linux")]
#[test]
fn ctrl_c_during_a_monte_carlo_keeps_the_finished_runs() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "compare",
            "scenarios/paper.toml",
            "--runs",
            "100000000",
            "--format",
            "json",
            "--no-timing",
            "--quiet",
        ])
        .current_dir(common::root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("binary starts");
    wait_for_sigint_handler(&mut child);
    signals::send_sigint(&child);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted (Ctrl-C)"), "{err}");
    let mut rows: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert!(!rows.is_empty());
    let kept = rows[0]["runs"].as_u64().unwrap();
    assert!(
        kept > 0 && kept < 100_000_000 && kept.is_multiple_of(4096),
        "{kept}"
    );
    for r in &mut rows {
        assert_eq!(r["interrupted"], true);
        assert_eq!(r["runs"].as_u64(), Some(kept));
        r.as_object_mut().unwrap().remove("interrupted");
    }
    let names: Vec<String> = rows
        .iter()
        .map(|r| r["scheduler"].as_str().unwrap().to_string())
        .collect();
    let fresh = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "compare",
            "scenarios/paper.toml",
            "--runs",
            &kept.to_string(),
            "--schedulers",
            &names.join(","),
            "--format",
            "json",
            "--no-timing",
            "--quiet",
        ])
        .current_dir(common::root())
        .output()
        .unwrap();
    assert!(fresh.status.success());
    let fresh: Vec<serde_json::Value> = serde_json::from_slice(&fresh.stdout).unwrap();
    assert_eq!(rows, fresh);
}

/// `--gap-tol` reaches `optimal` at every point: the row is `optimal-gP`,
/// its proven gap is within the tolerance, the tolerance is part of the
/// fingerprint (a sweep without it is another sweep), and a bad value is a
/// one-line error naming the flag.
#[test]
fn gap_tol_stops_optimal_at_every_point_and_is_in_the_fingerprint() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str], out: &Path| {
        let mut args = vec![
            "sweep",
            "scenarios/paper.toml",
            "--set",
            "horizon=8,12",
            "--schedulers",
            "round-robin,optimal",
            "--runs",
            "10",
            "--quiet",
            "--json",
            p(out),
        ];
        args.extend_from_slice(extra);
        let o = gridpoll(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        json_file(out)
    };
    let tol = run(&["--gap-tol", "2.5"], &dir.path().join("tol.json"));
    let exact = run(&[], &dir.path().join("exact.json"));
    for point in tol["points"].as_array().unwrap() {
        let row = &point["rows"][1];
        assert_eq!(row["scheduler"], "optimal-g2p5", "{row}");
        let gap = row["gap_pct"].as_f64().expect("a proven gap");
        assert!((0.0..=2.5).contains(&gap), "{row}");
    }
    assert_eq!(exact["points"][0]["rows"][1]["scheduler"], "optimal");
    assert_ne!(tol["fingerprint"], exact["fingerprint"]);
    let o = gridpoll(&[
        "sweep",
        "scenarios/paper.toml",
        "--set",
        "horizon=8",
        "--gap-tol=-1",
    ]);
    input_error(&o, &["--gap-tol"]);
}

/// A feeder scenario's DER limits apply at every point of a sweep, as in
/// `compare` (case141's default limits clip about a fifth of the commands, so
/// the linear model without them would give other numbers).
#[test]
fn a_feeder_sweep_runs_with_the_der_limits_compare_uses() {
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("f.json");
    let args = ["--runs", "8", "--quiet"];
    let o = gridpoll(
        &[
            &["sweep", "scenarios/case141.toml", "--set", "horizon=96"][..],
            &args,
            &["--schedulers", "round-robin", "--json", p(&j)],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let swept = json_file(&j)["points"][0]["rows"][0]["mean_cost"]
        .as_f64()
        .unwrap();
    let c = gridpoll(
        &[
            &[
                "compare",
                "scenarios/case141.toml",
                "--schedulers",
                "round-robin",
            ][..],
            &args,
            &["--format", "json"],
        ]
        .concat(),
    );
    assert!(c.status.success(), "{}", stderr(&c));
    let v: serde_json::Value = serde_json::from_slice(&c.stdout).unwrap();
    assert!(
        v["truth"]["schedulers"][0]["linear_saturated"]
            .as_u64()
            .unwrap()
            > 0
    );
    let compared = v["schedulers"][0]["mean_cost"].as_f64().unwrap();
    assert_eq!(swept, compared, "the same runs with the same limits");
}

/// Oracle: `compare` of the same scenario, seed and runs (a second
/// command). A sweep point over a day carries each row's utility counts
/// (Range A, extremes, reactive energy) on both truths, equal to what
/// compare reports for that schedule.
#[test]
fn a_sweep_over_a_day_reports_the_day_counts_compare_reports() {
    let dir = tempfile::tempdir().unwrap();
    let json_path = dir.path().join("s.json");
    let o = gridpoll(&[
        "sweep",
        "scenarios/case33bw_day.toml",
        "--set",
        "simulation.seed=1:1:1",
        "--schedulers",
        "round-robin",
        "--runs",
        "4",
        "--json",
        json_path.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sweep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    let row = &sweep["points"][0]["rows"][0];
    let o = gridpoll(&[
        "compare",
        "scenarios/case33bw_day.toml",
        "--schedulers",
        "round-robin",
        "--runs",
        "4",
        "--format",
        "json",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cmp: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let want = cmp["truth"]["schedulers"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["scheduler"] == "round-robin")
        .expect("round-robin's row")["day"]
        .clone();
    assert!(want["linear"]["outside_range_a"].is_u64(), "{want}");
    assert_eq!(row["day"], want["linear"], "{row}");
    assert_eq!(row["ac"]["day"], want["truth"], "{row}");
}
