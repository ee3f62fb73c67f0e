//! The binary end to end: outputs, JSON keys, determinism, and every
//! validation error as one line naming file and field, exit code 2, no panic.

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

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}
fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn schedule_json_has_the_documented_keys() {
    let o = gridpoll(&[
        "schedule",
        "scenarios/paper.toml",
        "--scheduler",
        "sliding",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "scheduler",
        "sequence",
        "trace_cost",
        "allocation",
        "lower_bound",
        "seconds",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["scheduler"], "sliding-d5");
    let seq = v["sequence"].as_array().unwrap();
    assert_eq!(seq.len(), 40);
    assert!(
        seq.iter().all(|s| (1..=3).contains(&s.as_u64().unwrap())),
        "sensors from 1"
    );
    let alloc: u64 = v["allocation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_u64().unwrap())
        .sum();
    assert_eq!(alloc, 40);
    assert!(v["lower_bound"].is_null());
}

#[test]
fn run_and_compare_json_have_the_documented_keys() {
    let o = gridpoll(&[
        "run",
        "scenarios/paper.toml",
        "--scheduler",
        "greedy",
        "--runs",
        "20",
        "--seed",
        "3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "scheduler",
        "runs",
        "seed",
        "mean_cost",
        "cost_ci95",
        "trace_cost",
        "seconds",
    ] {
        assert!(v.get(key).is_some(), "run: missing {key}");
    }
    assert_eq!(v["runs"], 20);
    assert_eq!(v["seed"], 3);
    let ci = v["cost_ci95"].as_array().unwrap();
    let mean = v["mean_cost"].as_f64().unwrap();
    assert!(ci[0].as_f64().unwrap() < mean && mean < ci[1].as_f64().unwrap());

    let o = gridpoll(&[
        "compare",
        "scenarios/paper.toml",
        "--runs",
        "20",
        "--format",
        "json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v.as_array().unwrap();
    // The scenario's compare set: three heuristics, relaxed-sdp, optimal.
    assert_eq!(rows.len(), 5);
    for r in rows {
        for key in [
            "scheduler",
            "sequence",
            "trace_cost",
            "allocation",
            "lower_bound",
            "seconds",
            "mean_cost",
            "cost_ci95",
            "gain_vs_baseline_pct",
        ] {
            assert!(r.get(key).is_some(), "compare: missing {key}");
        }
    }
    assert_eq!(rows[0]["scheduler"], "round-robin");
    assert_eq!(rows[0]["gain_vs_baseline_pct"], 0.0);
}

#[test]
fn compare_table_and_csv() {
    let o = gridpoll(&["compare", "scenarios/paper.toml", "--runs", "30"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = stdout(&o);
    assert!(
        t.contains("round-robin (baseline)")
            && t.contains("sliding-d5")
            && t.contains("gain vs baseline"),
        "{t}"
    );
    let o = gridpoll(&[
        "compare",
        "scenarios/paper.toml",
        "--runs",
        "30",
        "--format",
        "csv",
    ]);
    let c = stdout(&o);
    let lines: Vec<&str> = c.lines().collect();
    assert_eq!(lines.len(), 6, "{c}");
    let cols = lines[0].split(',').count();
    assert!(lines.iter().all(|l| l.split(',').count() == cols));
}

#[test]
fn output_is_byte_identical_across_thread_counts() {
    let args = |t: &'static str| {
        vec![
            "compare",
            "scenarios/paper.toml",
            "--runs",
            "300",
            "--seed",
            "9",
            "--format",
            "json",
            "--no-timing",
            "--threads",
            t,
        ]
    };
    let one = gridpoll(&args("1"));
    let two = gridpoll(&args("2"));
    let four = gridpoll(&args("4"));
    assert!(one.status.success(), "{}", stderr(&one));
    assert_eq!(one.stdout, two.stdout);
    assert_eq!(one.stdout, four.stdout);
    let csv1 = gridpoll(&[
        "compare",
        "scenarios/paper.toml",
        "--runs",
        "100",
        "--format",
        "csv",
        "--no-timing",
        "--threads",
        "1",
    ]);
    let csv2 = gridpoll(&[
        "compare",
        "scenarios/paper.toml",
        "--runs",
        "100",
        "--format",
        "csv",
        "--no-timing",
        "--threads",
        "2",
    ]);
    assert_eq!(csv1.stdout, csv2.stdout);
}

#[test]
fn brute_force_on_the_paper_is_refused_with_the_numbers() {
    let o = gridpoll(&[
        "schedule",
        "scenarios/paper.toml",
        "--scheduler",
        "brute-force",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("3^40") && e.contains("--window"), "{e}");
    assert_eq!(e.trim().lines().count(), 1);
}

/// Writes the paper scenario with one substitution and checks the error line.
fn bad(name: &str, from: &str, to: &str, field: &str, what: &str) {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(common::root().join("scenarios/paper.toml")).unwrap();
    assert!(
        text.contains(from),
        "{name}: pattern {from:?} not in paper.toml"
    );
    let path = dir.path().join(format!("{name}.toml"));
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    let p = path.to_str().unwrap();
    for cmd in ["check", "schedule"] {
        let mut args = vec![cmd, p];
        if cmd == "schedule" {
            args.extend(["--scheduler", "greedy"]);
        }
        let o = gridpoll(&args);
        assert_eq!(o.status.code(), Some(2), "{name}/{cmd}: {}", stderr(&o));
        let e = stderr(&o);
        let line = e.trim_end();
        assert_eq!(line.lines().count(), 1, "{name}: one line, got {e:?}");
        assert!(
            line.starts_with(&format!("{p}: {field}: ")),
            "{name}: {line}"
        );
        assert!(line.contains(what), "{name}: {line:?} should say {what:?}");
        assert!(!e.contains("panicked"), "{name}");
        assert!(o.stdout.is_empty(), "{name}: no partial output");
    }
}

#[test]
fn validation_errors_name_file_and_field() {
    bad(
        "dimA",
        "[0.0, 0.0, 1.05]]",
        "[0.0, 0.0, 1.05], [1.0, 2.0, 3.0]]",
        "model.A",
        "must be square",
    );
    bad(
        "dimB",
        "[0.2, 0.15, 0.8]]",
        "[0.2, 0.15, 0.8], [0.0, 0.0, 0.0]]",
        "model.B",
        "must be 3×?",
    );
    bad(
        "ragged",
        "[0.0, 1.02, 0.0],",
        "[0.0, 1.02],",
        "model.A",
        "row 2 has 2 entries",
    );
    bad(
        "x0",
        "x0 = [30.0, 10.0, 20.0]",
        "x0 = [30.0, 10.0]",
        "model.x0",
        "must have 3 entries",
    );
    bad(
        "qsym",
        "Q = [[0.05, 0.0, 0.0],",
        "Q = [[0.05, 0.01, 0.0],",
        "model.Q",
        "must be symmetric",
    );
    bad(
        "qpsd",
        "Q = [[0.05, 0.0, 0.0],",
        "Q = [[-0.05, 0.0, 0.0],",
        "model.Q",
        "positive semidefinite",
    );
    bad(
        "p0psd",
        "P0 = [[1.0, 0.0, 0.0],",
        "P0 = [[-1.0, 0.0, 0.0],",
        "model.P0",
        "positive semidefinite",
    );
    bad(
        "rpd",
        "R = [[2.0]]",
        "R = [[0.0]]",
        "sensors[2].R",
        "positive definite",
    );
    bad(
        "rdim",
        "R = [[2.0]]",
        "R = [[2.0, 0.0]]",
        "sensors[2].R",
        "must be 1×1",
    );
    bad(
        "hdim",
        "H = [[0.0, 0.0, 1.0]]",
        "H = [[0.0, 1.0]]",
        "sensors[2].H",
        "must be ?×3",
    );
    bad(
        "epd",
        "E = [[5.0, 0.0, 0.0],",
        "E = [[0.0, 0.0, 0.0],",
        "cost.E",
        "positive definite",
    );
    bad(
        "horizon0",
        "horizon = 40",
        "horizon = 0",
        "horizon",
        "at least 1",
    );
    bad(
        "horizon_huge",
        "horizon = 40",
        "horizon = 1000000000",
        "horizon",
        "exceeds the limit",
    );
    bad(
        "unknown",
        "horizon = 40",
        "horizon = 40\nhorizn = 3",
        "horizn",
        "unknown field `horizn`",
    );
    bad(
        "unknown_nested",
        "slots_per_step = 1",
        "slots_per_step = 1\nwindw = 2",
        "schedule.windw",
        "unknown field `windw`",
    );
    bad(
        "nan",
        "x0 = [30.0, 10.0, 20.0]",
        "x0 = [nan, 10.0, 20.0]",
        "model.x0",
        "not finite",
    );
    bad(
        "inf",
        "[0.0, 1.02, 0.0],",
        "[0.0, inf, 0.0],",
        "model.A",
        "not finite (inf)",
    );
    bad(
        "type",
        "horizon = 40",
        "horizon = \"forty\"",
        "horizon",
        "invalid type",
    );
    bad(
        "order",
        "round_robin_order = [2, 3, 1]",
        "round_robin_order = [2, 4, 1]",
        "schedule.round_robin_order",
        "sensor 4 does not exist",
    );
    bad(
        "objective",
        "objective = \"trace\"",
        "objective = \"speed\"",
        "schedule.objective",
        "must be",
    );
    bad(
        "sched",
        "\"greedy\", \"sliding-d5\"",
        "\"greedy\", \"slidin\"",
        "schedule.compare[2]",
        "unknown scheduler",
    );
    bad(
        "sps",
        "slots_per_step = 1",
        "slots_per_step = 4",
        "schedule.slots_per_step",
        "between 1 and the 3 sensors",
    );
}

#[test]
fn missing_file_and_bad_syntax_are_one_line_errors() {
    let o = gridpoll(&["check", "scenarios/does-not-exist.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).starts_with("scenarios/does-not-exist.toml: (file): cannot read"),
        "{}",
        stderr(&o)
    );
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("broken.toml");
    std::fs::write(&p, "name = \"x\"\nhorizon = [1,\n").unwrap();
    let o = gridpoll(&["check", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
    assert!(Path::new(&p).exists());
}

#[test]
fn check_summarises_the_paper() {
    let o = gridpoll(&["check", "scenarios/paper.toml"]);
    assert!(o.status.success());
    let t = stdout(&o);
    assert!(
        t.contains("n = 3") && t.contains("N = 3") && t.contains("K = 40"),
        "{t}"
    );
}

#[test]
fn report_writes_the_paper_figures_as_png() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("figs");
    let o = gridpoll(&[
        "report",
        "scenarios/paper.toml",
        "--runs",
        "40",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "fig3_voltages",
        "fig4_cost",
        "fig5_estimation_error",
        "fig6_transition",
        "allocation",
        "selection",
        "relaxed_weights",
    ] {
        let bytes = std::fs::read(out.join(format!("{f}.png")))
            .unwrap_or_else(|_| panic!("{f}.png written"));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f}");
        assert!(
            bytes.len() > 10_000,
            "{f}: a real figure, not an empty canvas"
        );
    }
    let listed = stdout(&o);
    assert_eq!(listed.lines().count(), 7, "{listed}");

    // A second report into the same directory is refused before any work
    // and leaves the figures alone; --force overwrites them.
    let fig = out.join("fig4_cost.png");
    std::fs::write(&fig, b"not a figure").unwrap();
    let again = |force: bool| {
        let mut args = vec![
            "report",
            "scenarios/paper.toml",
            "--runs",
            "40",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        if force {
            args.push("--force");
        }
        gridpoll(&args)
    };
    let o = again(false);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("already exists") && e.contains("--force"), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert_eq!(std::fs::read(&fig).unwrap(), b"not a figure");
    let o = again(true);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(&std::fs::read(&fig).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn feeder_command_regenerates_the_committed_ieee33_scenario() {
    let committed = std::fs::read(common::root().join("scenarios/ieee33.toml")).unwrap();
    let o = gridpoll(&["feeder"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        o.stdout == committed,
        "stdout differs from scenarios/ieee33.toml"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ieee33.toml");
    let o = gridpoll(&["feeder", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(&out).unwrap() == committed, "--out differs");
    // Not overwritten without --force.
    let o = gridpoll(&["feeder", "--out", out.to_str().unwrap(), "--horizon", "10"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("already exists"), "{}", stderr(&o));
    assert!(std::fs::read(&out).unwrap() == committed);
    // Options reach the model, and what is written is a valid scenario.
    let o = gridpoll(&[
        "feeder",
        "--out",
        out.to_str().unwrap(),
        "--force",
        "--horizon",
        "10",
        "--der-buses",
        "18,33",
        "--sensors",
        "18:0.002,33:0.004",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = gridpoll(&["check", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["horizon"], 10);
    assert_eq!(v["m"], 2);
    assert_eq!(v["sensors"].as_array().unwrap().len(), 2);
    // Bad input is one line, exit 2.
    let o = gridpoll(&["feeder", "--sensors", "18"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("BUS:NOISE_STD_PU"), "{}", stderr(&o));
    let o = gridpoll(&["feeder", "--der-buses", "99"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
}

/// The branch and bound stopped by a limit: the top-level `gap_pct` is the
/// documented `100·(objective_cost − lower_bound)/lower_bound`, and the
/// anytime `trace` ends at the reported incumbent and bound.
#[test]
fn a_limit_stopped_optimal_reports_the_documented_gap() {
    let o = gridpoll(&[
        "schedule",
        "scenarios/paper.toml",
        "--scheduler",
        "optimal",
        "--max-nodes",
        "5",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["optimal"], false);
    assert_eq!(v["stopped_by"], "max_nodes");
    let cost = v["objective_cost"].as_f64().unwrap();
    let lb = v["lower_bound"].as_f64().unwrap();
    let gap = v["gap_pct"].as_f64().unwrap();
    assert!(lb > 0.0 && lb < cost, "{lb} {cost}");
    assert!((gap - 100.0 * (cost - lb) / lb).abs() < 1e-9 * gap, "{gap}");
    let trace = v["trace"].as_array().unwrap();
    let last = trace.last().unwrap();
    assert_eq!(last[1].as_f64().unwrap(), cost);
    assert_eq!(last[2].as_f64().unwrap(), lb);
    // A proven optimum has gap 0 by the same formula, and with --no-timing
    // the trace's times are null (the rest is the same bytes on every run).
    let o = gridpoll(&[
        "schedule",
        "scenarios/paper.toml",
        "--scheduler",
        "optimal",
        "--gap-tol",
        "0.5",
        "--no-timing",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["scheduler"], "optimal-g0p5");
    let gap = v["gap_pct"].as_f64().unwrap();
    assert!((0.0..=0.5).contains(&gap), "{gap}");
    assert!(v["search_seconds"].is_null());
    assert!(v["trace"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p[0].is_null()));
}

#[test]
fn bad_gap_tol_and_time_limit_are_one_line_errors_naming_the_flag() {
    for (flag, value) in [
        ("--gap-tol", "-1"),
        ("--gap-tol", "abc"),
        ("--gap-tol", "NaN"),
        ("--gap-tol", "inf"),
        ("--time-limit", "0"),
        ("--time-limit", "-2"),
        ("--time-limit", "soon"),
    ] {
        let o = gridpoll(&[
            "schedule",
            "scenarios/paper.toml",
            "--scheduler",
            "optimal",
            flag,
            value,
        ]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {}", stderr(&o));
        let err = stderr(&o);
        assert_eq!(err.trim_end().lines().count(), 1, "{flag} {value}: {err}");
        assert!(err.contains(flag) && err.contains(value), "{err}");
        assert!(o.stdout.is_empty());
    }
}

/// `compare` plans `optimal` with `--gap-tol`: the row is `optimal-gP` and
/// its gap to the table's best bound is within P.
#[test]
fn compare_accepts_optimal_with_a_gap_tolerance() {
    let o = gridpoll(&[
        "compare",
        "scenarios/paper.toml",
        "--schedulers",
        "round-robin,optimal",
        "--gap-tol",
        "1",
        "--runs",
        "40",
        "--format",
        "json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v.as_array().unwrap();
    let opt = rows
        .iter()
        .find(|r| r["scheduler"] == "optimal-g1")
        .expect("optimal-g1 row");
    let gap = opt["gap_pct"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&gap), "{gap}");
    let rr = rows
        .iter()
        .find(|r| r["scheduler"] == "round-robin")
        .unwrap();
    assert!(rr["gap_pct"].as_f64().unwrap() > gap);
}

/// Ctrl-C during the branch and bound: exit 130, and the JSON printed is
/// the incumbent with its proven bound, marked `stopped_by: interrupted`.
/// The moment is made by the test: stderr is a full pipe, so the search
/// stops in its first progress line (`pass 1`, printed by the searching
/// thread) until the test reads; Ctrl-C arrives while it waits there, and
/// the search can go no further before it sees it.
#[cfg(target_os = "linux")]
#[test]
fn ctrl_c_stops_the_search_and_reports_incumbent_and_bound() {
    use std::io::Read;
    use std::process::Stdio;
    let (stalled, writer) = signals::stalled_stderr();
    let mut child = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "schedule",
            "scenarios/ieee33.toml",
            "--scheduler",
            "optimal",
            // A safety net only: should Ctrl-C be ignored the search ends
            // by this limit and `stopped_by` says so (the test fails).
            "--time-limit",
            "600",
            "--json",
            "--progress",
        ])
        .current_dir(common::root())
        .stdout(Stdio::piped())
        .stderr(writer)
        .spawn()
        .expect("binary starts");
    let mut stdout = child.stdout.take().expect("piped");
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        stdout.read_to_string(&mut s).expect("stdout readable");
        s
    });
    let rest = stalled.interrupt_at_first_line(&child, "the search's first progress line");
    let status = child.wait().expect("reaped");
    let out = out.join().expect("reader thread");
    assert_eq!(status.code(), Some(130), "{rest}");
    let first = rest.lines().find(|l| !l.is_empty()).unwrap_or_default();
    assert!(
        first.starts_with("optimal:") && first.contains("pass 1"),
        "stopped in its first progress line: {rest}"
    );
    assert!(rest.contains("interrupted (Ctrl-C)"), "{rest}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("JSON on stdout");
    assert_eq!(v["stopped_by"], "interrupted");
    assert_eq!(v["optimal"], false);
    let (cost, lb) = (
        v["objective_cost"].as_f64().unwrap(),
        v["lower_bound"].as_f64().unwrap(),
    );
    assert!(0.0 < lb && lb <= cost, "{lb} {cost}");
}
