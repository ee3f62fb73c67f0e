//! Every bad value of every flag of every subcommand is bad input: exit code
//! 2, one line on stderr, naming the flag, and nothing on stdout. The walk
//! lists each flag that takes a value with a value it must refuse; boolean
//! flags have none.

mod common;

use std::process::Command;

const P: &str = "scenarios/paper.toml";
const CASE: &str = "scenarios/data/matpower/case33bw.m";

/// (arguments, the text the error must contain)
fn cases() -> Vec<(Vec<String>, String)> {
    let mut v: Vec<(Vec<&str>, &str)> = Vec::new();
    let plan_flags: [(&str, &str); 5] = [
        ("--window", "0"),
        ("--max-nodes", "many"),
        ("--objective", "trace2"),
        ("--time-limit", "0"),
        ("--gap-tol", "-1"),
    ];
    let sim_flags: [(&str, &str); 3] = [("--runs", "0"), ("--seed", "x"), ("--threads", "0")];
    let rec_flags: [(&str, &str); 2] = [
        ("--record", "/proc/gridpoll-x.rrd"),
        ("--connect", "bad:addr:x"),
    ];
    type Cmd = (&'static str, Vec<&'static str>, bool, bool);
    // (subcommand, its own required arguments, has SimArgs, has RecordArgs)
    let cmds: Vec<Cmd> = vec![
        ("schedule", vec![P, "--scheduler", "greedy"], false, true),
        (
            "run",
            vec![P, "--scheduler", "greedy", "--runs", "3"],
            true,
            true,
        ),
        ("compare", vec![P, "--runs", "3"], true, true),
        ("study", vec![P, "--schedulers", "greedy"], false, false),
        (
            "report",
            vec![P, "--out", "/tmp/gridpoll-flags-never"],
            true,
            false,
        ),
    ];
    for (c, base, sim, rec) in &cmds {
        let mut flags: Vec<(&str, &str)> = plan_flags.to_vec();
        if *sim {
            flags.extend(sim_flags);
        }
        if *rec {
            flags.extend(rec_flags);
        }
        for (f, bad) in flags {
            let mut a = vec![*c];
            a.extend(base.iter().copied());
            a.extend([f, bad]);
            v.push((a, f));
        }
    }
    v.push((
        vec!["schedule", P, "--scheduler", "sliding-d0"],
        "--scheduler",
    ));
    v.push((
        vec!["run", P, "--scheduler", "sliding-d0", "--runs", "3"],
        "--scheduler",
    ));
    v.push((
        vec!["compare", P, "--schedulers", "greedy,sliding-d0"],
        "--schedulers",
    ));
    v.push((vec!["study", P, "--schedulers", "nosuch"], "--schedulers"));
    v.push((
        vec![
            "report",
            P,
            "--out",
            "/tmp/gridpoll-flags-never",
            "--schedulers",
            "sliding-d0",
        ],
        "--schedulers",
    ));
    v.push((vec!["report", P, "--out", "/proc/gridpoll-x"], "--out"));
    v.push((vec!["compare", P, "--format", "yaml"], "--format"));
    let sw = |extra: &[&'static str]| {
        let mut a = vec!["sweep", P, "--set", "horizon=4", "--runs", "3"];
        a.extend_from_slice(extra);
        a
    };
    v.push((vec!["sweep", P, "--set", "horizon"], "--set"));
    v.push((
        vec!["sweep", "scenarios/case33bw_ac.toml", "--set", "horizon=4"],
        "simulation.truth",
    ));
    v.push((sw(&["--schedulers", "sliding-d0"]), "--schedulers"));
    v.push((sw(&["--runs", "0"]), "--runs"));
    v.push((sw(&["--threads", "0"]), "--threads"));
    v.push((sw(&["--max-nodes", "-5"]), "--max-nodes"));
    v.push((sw(&["--time-limit", "0"]), "--time-limit"));
    v.push((sw(&["--gap-tol", "-1"]), "--gap-tol"));
    v.push((sw(&["--shard", "0/2"]), "--shard"));
    v.push((sw(&["--record", "/proc/gridpoll-x.rrd"]), "--record"));
    v.push((sw(&["--json", "/proc/gridpoll-x.json"]), "--json"));
    v.push((sw(&["--csv", "/proc/gridpoll-x.csv"]), "--csv"));
    v.push((sw(&["--plot", "/proc/gridpoll-x.png"]), "--plot"));
    v.push((
        vec!["merge", "/nonexistent/shard-1.json"],
        "/nonexistent/shard-1.json",
    ));
    let feeder: [(&str, &str, &str); 20] = [
        ("--dynamics", "chaotic", "--dynamics"),
        ("--rho", "nan", "--rho"),
        ("--walk-step", "-1", "--walk-step"),
        ("--der-buses", "999", "999"),
        ("--sensors", "999:0.1", "999"),
        ("--meter-std", "-1", "--meter-std"),
        ("--der-step-mvar", "0", "--der-step-mvar"),
        ("--voltage-unit-pu", "0", "--voltage-unit-pu"),
        ("--a-self", "nan", "--a-self"),
        ("--a-coupling", "nan", "--a-coupling"),
        ("--load-fluctuation", "-1", "--load-fluctuation"),
        ("--noise-floor-std-pu", "-1", "--noise-floor-std-pu"),
        ("--load-step", "nan", "--load-step"),
        ("--deviation-weight", "-1", "--deviation-weight"),
        ("--der-cost", "-1", "--der-cost"),
        ("--horizon", "0", "--horizon"),
        ("--window", "0", "--window"),
        ("--slots-per-step", "0", "--slots-per-step"),
        ("--runs", "0", "--runs"),
        ("--seed", "x", "--seed"),
    ];
    for (f, bad, needle) in feeder {
        // The stylised options on the CSV path, the load walk's on a case.
        let walk = matches!(f, "--rho" | "--walk-step" | "--meter-std");
        let mut a = vec!["feeder"];
        if walk {
            a.extend(["--matpower", CASE]);
        }
        a.extend([f, bad]);
        v.push((a, needle));
    }
    v.push((
        vec!["feeder", "--data", "/nonexistent-dir"],
        "/nonexistent-dir",
    ));
    v.push((
        vec!["feeder", "--matpower", "/nonexistent.m"],
        "/nonexistent.m",
    ));
    v.push((vec!["feeder", "--out", "/proc/gridpoll-x.toml"], "--out"));
    v.into_iter()
        .map(|(a, n)| (a.into_iter().map(String::from).collect(), n.to_string()))
        .collect()
}

#[test]
fn every_bad_flag_value_is_one_line_exit_2_naming_the_flag() {
    let mut wrong = Vec::new();
    let all = cases();
    for (args, needle) in &all {
        let o = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
            .args(args)
            .current_dir(common::root())
            .output()
            .expect("binary runs");
        let err = String::from_utf8_lossy(&o.stderr);
        let ok = o.status.code() == Some(2)
            && err.trim_end().lines().count() == 1
            && err.contains(needle.as_str())
            && o.stdout.is_empty();
        if !ok {
            wrong.push(format!(
                "{} -> exit {:?}, stderr {:?}, {} bytes of stdout (want {needle:?})",
                args.join(" "),
                o.status.code(),
                err.trim_end(),
                o.stdout.len()
            ));
        }
    }
    assert!(all.len() > 60, "the walk covers every flag: {}", all.len());
    assert!(
        wrong.is_empty(),
        "{} of {}:\n{}",
        wrong.len(),
        all.len(),
        wrong.join("\n")
    );
}
