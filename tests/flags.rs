//! Every bad value of every flag of every subcommand is bad input: exit code
//! 2, one line on stderr, naming the flag, and nothing on stdout.
//!
//! The flags are read from clap's own command tree (`Cli::command()`), not
//! listed by hand: a flag added to any command without a bad value in
//! [`bad_value`] fails the walk by name, and the tree as the walk reads it
//! is checked against a second source, the flags each command's `--help`
//! prints. A boolean flag (no value) is refused when given one
//! (`--quiet=x`); positional arguments are the scenario files, whose errors
//! have tests of their own.

mod common;

use clap::CommandFactory;
use gridpoll::cli::Cli;
use std::collections::BTreeSet;
use std::process::Command;

const P: &str = "scenarios/paper.toml";
const CASE: &str = "scenarios/data/matpower/case33bw.m";
/// A directory that does not exist: an output path in it is refused up front.
const NOWHERE: &str = "/nonexistent-gridpoll-dir";

/// The arguments a subcommand needs before a flag can be tried on it.
fn base(cmd: &str) -> Vec<String> {
    let v: Vec<&str> = match cmd {
        "check" | "reproduce" => vec![P],
        "schedule" => vec![P, "--scheduler", "greedy"],
        "run" => vec![P, "--scheduler", "greedy", "--runs", "3"],
        "compare" => vec![P, "--runs", "3"],
        "study" => vec![P, "--schedulers", "greedy"],
        "report" => vec![P, "--out", "/tmp/gridpoll-flags-never", "--runs", "3"],
        "sweep" => vec![P, "--set", "horizon=4", "--runs", "3"],
        "merge" => vec!["/nonexistent/shard-1.json"],
        "feeder" => vec![],
        other => panic!("no base arguments for `{other}`: add them to tests/flags.rs"),
    };
    v.into_iter().map(String::from).collect()
}

/// For flag `flag` of `cmd`: extra arguments it needs, a value it must
/// refuse, and the text the one-line error must contain.
fn bad_value(cmd: &str, flag: &str) -> Option<(Vec<&'static str>, String, String)> {
    let plain = |bad: &str| Some((vec![], bad.to_string(), flag.to_string()));
    let walk = ["--matpower", CASE];
    match (cmd, flag) {
        ("feeder", "--data") => Some((vec![], NOWHERE.into(), NOWHERE.into())),
        ("feeder", "--matpower") => {
            Some((vec![], "/nonexistent.m".into(), "/nonexistent.m".into()))
        }
        ("feeder", "--opendss") => {
            Some((vec![], "/nonexistent.dss".into(), "/nonexistent.dss".into()))
        }
        ("feeder", "--out") => plain("/proc/gridpoll-x.toml"),
        ("feeder", "--positive-sequence") => Some((
            vec![
                "--opendss",
                "scenarios/data/opendss/ieee13-published-taps.dss",
            ],
            "gridpoll-x.txt".into(),
            flag.into(),
        )),
        // Bus numbers that are not on the feeder: the message names the bus.
        ("feeder", "--der-buses") => Some((vec![], "999".into(), "999".into())),
        ("feeder", "--sensors") => Some((vec![], "999:0.1".into(), "999".into())),
        ("feeder", "--q-max-mvar") => Some((walk.to_vec(), "-1".into(), flag.into())),
        ("feeder", "--truth") => Some((walk.to_vec(), "dc".into(), flag.into())),
        ("feeder", "--v-ref") => Some((walk.to_vec(), "0".into(), flag.into())),
        // The load walk's options, and the name, belong to a MATPOWER case.
        ("feeder", "--rho") => Some((walk.to_vec(), "nan".into(), flag.into())),
        ("feeder", "--walk-step" | "--meter-std") => {
            Some((walk.to_vec(), "-1".into(), flag.into()))
        }
        ("feeder", "--name") => Some((walk.to_vec(), String::new(), flag.into())),
        ("feeder", "--dynamics") => plain("chaotic"),
        ("feeder", "--der-step-mvar" | "--voltage-unit-pu" | "--horizon" | "--window") => {
            plain("0")
        }
        ("feeder", "--slots-per-step" | "--runs") => plain("0"),
        ("feeder", "--a-self" | "--a-coupling" | "--load-step") => plain("nan"),
        ("feeder", "--load-fluctuation" | "--noise-floor-std-pu") => plain("-1"),
        ("feeder", "--deviation-weight" | "--der-cost") => plain("-1"),
        ("feeder", "--seed") => plain("x"),
        ("sweep", "--set") => plain("horizon"),
        ("sweep", "--shard") => plain("0/2"),
        ("sweep", "--max-nodes") => plain("-5"),
        (_, "--window") => plain("0"),
        (_, "--max-nodes") => plain("many"),
        (_, "--objective") => plain("trace2"),
        (_, "--time-limit") => plain("0"),
        (_, "--gap-tol") => plain("-1"),
        (_, "--runs" | "--threads") => plain("0"),
        (_, "--seed") => plain("x"),
        (_, "--record") => plain("/proc/gridpoll-x.rrd"),
        (_, "--connect") => plain("bad:addr:x"),
        (_, "--open-tab") => Some((
            vec!["--record", "/tmp/gridpoll-open-tab-never.rrd"],
            "foo".into(),
            flag.into(),
        )),
        (_, "--format") => plain("yaml"),
        (_, "--scheduler") => plain("sliding-d0"),
        (_, "--schedulers") => plain("greedy,sliding-d0"),
        ("report", "--out") => plain("/proc/gridpoll-x"),
        ("schedule", "--resume") => plain(&format!("{NOWHERE}/ck.json")),
        (_, "--checkpoint" | "--json" | "--csv" | "--plot") => {
            Some((vec![], format!("{NOWHERE}/x.out"), flag.into()))
        }
        _ => None,
    }
}

/// The walk: every (arguments, needle), the flags it has no bad value for,
/// every `command --flag` it read from the tree and those it has a case for.
struct Walk {
    cases: Vec<(Vec<String>, String)>,
    missing: Vec<String>,
    seen: BTreeSet<String>,
    tried: BTreeSet<String>,
}

fn walk() -> Walk {
    let mut w = Walk {
        cases: Vec::new(),
        missing: Vec::new(),
        seen: BTreeSet::new(),
        tried: BTreeSet::new(),
    };
    let cli = Cli::command();
    for sub in cli.get_subcommands() {
        let cmd = sub.get_name();
        for arg in sub.get_arguments() {
            if arg.is_positional() {
                continue;
            }
            // A flag with a short form only would be invisible to the walk.
            let Some(long) = arg.get_long() else {
                w.missing
                    .push(format!("{cmd} -{:?} (no long form)", arg.get_short()));
                continue;
            };
            let flag = format!("--{long}");
            w.seen.insert(format!("{cmd} {flag}"));
            if !arg.get_action().takes_values() {
                // Help and version print and exit 0 whatever else is there.
                if long != "help" && long != "version" {
                    let mut a = vec![cmd.to_string()];
                    a.extend(base(cmd));
                    a.push(format!("{flag}=x"));
                    w.tried.insert(format!("{cmd} {flag}"));
                    w.cases.push((a, flag));
                }
                continue;
            }
            match bad_value(cmd, &flag) {
                Some((extra, bad, needle)) => {
                    let mut a = vec![cmd.to_string()];
                    a.extend(base(cmd));
                    // A flag already in the base gets the bad value instead.
                    if let Some(i) = a.iter().position(|x| *x == flag) {
                        if flag != "--set" {
                            a.drain(i..i + 2);
                        }
                    }
                    a.extend(extra.iter().map(|s| s.to_string()));
                    a.extend([flag.clone(), bad]);
                    w.tried.insert(format!("{cmd} {flag}"));
                    w.cases.push((a, needle));
                }
                None => w.missing.push(format!("{cmd} {flag}")),
            }
        }
    }
    w
}

/// Every `command --flag` the binary's `--help` pages list: the option
/// lines (`  -q, --quiet  …`, `      --runs <RUNS>  …`), read as text.
fn help_flags() -> BTreeSet<String> {
    let o = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .arg("--help")
        .output()
        .expect("binary runs");
    let top = String::from_utf8_lossy(&o.stdout).into_owned();
    // The commands, from the top page's "Commands:" section.
    let commands: Vec<String> = top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(String::from))
        .filter(|c| c != "help")
        .collect();
    assert!(commands.len() >= 10, "commands in --help: {commands:?}");
    let mut out = BTreeSet::new();
    for cmd in commands {
        let o = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
            .args([cmd.as_str(), "--help"])
            .output()
            .expect("binary runs");
        assert!(o.status.success(), "{cmd} --help");
        for line in String::from_utf8_lossy(&o.stdout).lines() {
            let t = line.trim_start();
            // An option line starts with its flag; a short form comes first.
            let t = match t.as_bytes() {
                [b'-', c, b',', b' ', ..] if c.is_ascii_alphanumeric() => &t[4..],
                _ => t,
            };
            let Some(rest) = t.strip_prefix("--") else {
                continue;
            };
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                .collect();
            // clap adds --help to every page; it is no flag of ours.
            if !name.is_empty() && name != "help" {
                out.insert(format!("{cmd} --{name}"));
            }
        }
    }
    out
}

#[test]
fn the_walk_covers_every_flag_of_every_command() {
    let w = walk();
    assert!(
        w.missing.is_empty(),
        "flags with no bad value in tests/flags.rs: {}",
        w.missing.join(", ")
    );
    // The tree as the walk read it is the command line the user sees.
    let help = help_flags();
    let only_help: Vec<_> = help.difference(&w.seen).collect();
    let only_tree: Vec<_> = w.seen.difference(&help).collect();
    assert!(
        only_help.is_empty() && only_tree.is_empty(),
        "in --help only: {only_help:?}; in the tree only: {only_tree:?}"
    );
    // Every flag read, except help and version, has its case.
    let untried: Vec<_> = w
        .seen
        .iter()
        .filter(|f| !f.ends_with(" --help") && !f.ends_with(" --version") && !w.tried.contains(*f))
        .collect();
    assert!(untried.is_empty(), "flags with no case: {untried:?}");
    // Flags a hand-kept list once missed are in it.
    for want in [
        "schedule --checkpoint",
        "feeder --name",
        "merge --json",
        "merge --csv",
        "merge --plot",
        "sweep --shard",
    ] {
        let (cmd, flag) = want.split_once(' ').expect("pair");
        assert!(
            w.cases
                .iter()
                .any(|(a, n)| a[0] == cmd && a.contains(&flag.to_string()) && n == flag),
            "{want} is not walked"
        );
    }
}

#[test]
fn every_bad_flag_value_is_one_line_exit_2_naming_the_flag() {
    let all = walk().cases;
    let mut wrong = Vec::new();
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
    assert!(
        wrong.is_empty(),
        "{} of {}:\n{}",
        wrong.len(),
        all.len(),
        wrong.join("\n")
    );
}

/// Scenario-level refusals the walk above cannot reach from one flag.
#[test]
fn scenario_refusals_are_one_line_exit_2() {
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["compare", P, "--runs", "3", "--window", "3"],
            "--window",
        ),
        (
            vec!["schedule", P, "--scheduler", "sliding-d5", "--window", "3"],
            "--window",
        ),
        (
            vec![
                "sweep",
                P,
                "--set",
                "schedule.window=1:3:1",
                "--runs",
                "3",
                "--schedulers",
                "greedy,sliding-d5",
            ],
            "schedule.window",
        ),
        (
            vec![
                "merge",
                "/nonexistent/shard-1.json",
                "--json",
                "/tmp/gridpoll-flags-same.out",
                "--plot",
                "/tmp/gridpoll-flags-same.out",
            ],
            "--plot",
        ),
        (
            vec![
                "sweep",
                P,
                "--set",
                "horizon=4",
                "--runs",
                "3",
                "--json",
                "/tmp/gridpoll-flags-same.out",
                "--csv",
                "/tmp/gridpoll-flags-same.out",
            ],
            "--csv",
        ),
        (
            vec!["reproduce", "scenarios/paper-events.toml"],
            "reproduce",
        ),
    ];
    let mut wrong = Vec::new();
    for (args, needle) in &cases {
        let o = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
            .args(args)
            .current_dir(common::root())
            .output()
            .expect("binary runs");
        let err = String::from_utf8_lossy(&o.stderr);
        if !(o.status.code() == Some(2)
            && err.trim_end().lines().count() == 1
            && err.contains(needle)
            && o.stdout.is_empty())
        {
            wrong.push(format!(
                "{} -> exit {:?}, stderr {:?} (want {needle:?})",
                args.join(" "),
                o.status.code(),
                err.trim_end()
            ));
        }
    }
    assert!(!std::path::Path::new("/tmp/gridpoll-flags-same.out").exists());
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// Runs `args` and returns what is wrong with its refusal, if anything: exit
/// 2, one line on stderr containing every `needle`, nothing on stdout.
fn refusal_problem(args: &[&str], env: &[(&str, &str)], needles: &[&str]) -> Option<String> {
    let o = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args(args)
        .envs(env.iter().copied())
        .current_dir(common::root())
        .output()
        .expect("binary runs");
    let err = String::from_utf8_lossy(&o.stderr);
    let ok = o.status.code() == Some(2)
        && err.trim_end().lines().count() == 1
        && needles.iter().all(|n| err.contains(n))
        && o.stdout.is_empty();
    (!ok).then(|| {
        format!(
            "{} -> exit {:?}, stderr {:?} (want {needles:?})",
            args.join(" "),
            o.status.code(),
            err.trim_end()
        )
    })
}

/// `--runs` is bounded as the scenario file's `simulation.runs` is (1e8,
/// the oracle: `MAX_RUNS`, the file's limit), and `--threads` (or
/// `RAYON_NUM_THREADS`) at 256: a billion runs or a hundred thousand
/// threads are refused at once, naming the flag and the limit, before any
/// planning (each case must finish in seconds, not hang).
#[test]
fn runs_and_threads_past_their_limits_are_refused_at_once() {
    let limit = gridpoll::scenario::MAX_RUNS.to_string();
    assert_eq!(
        limit, "100000000",
        "the file's limit this test spells as 1e8"
    );
    let too_many = "100000001";
    // (arguments, environment variables, what the refusal names)
    type Case<'a> = (Vec<&'a str>, Vec<(&'a str, &'a str)>, Vec<&'a str>);
    let cases: Vec<Case> = vec![
        (
            vec!["run", P, "--scheduler", "greedy", "--runs", "1000000000"],
            vec![],
            vec!["--runs", "1e8"],
        ),
        (
            vec!["run", P, "--scheduler", "greedy", "--runs", too_many],
            vec![],
            vec!["--runs", "1e8"],
        ),
        (
            vec!["compare", P, "--runs", too_many],
            vec![],
            vec!["--runs", "1e8"],
        ),
        (
            vec![
                "report",
                P,
                "--out",
                "/tmp/gridpoll-flags-never",
                "--runs",
                too_many,
            ],
            vec![],
            vec!["--runs"],
        ),
        (
            vec!["sweep", P, "--set", "horizon=4", "--runs", too_many],
            vec![],
            vec!["--runs", "1e8"],
        ),
        (
            vec![
                "run",
                P,
                "--scheduler",
                "greedy",
                "--runs",
                "3",
                "--threads",
                "100000",
            ],
            vec![],
            vec!["--threads", "256"],
        ),
        (
            vec!["compare", P, "--runs", "3", "--threads", "257"],
            vec![],
            vec!["--threads", "256"],
        ),
        (
            vec![
                "sweep",
                P,
                "--set",
                "horizon=4",
                "--runs",
                "3",
                "--threads",
                "5000",
            ],
            vec![],
            vec!["--threads"],
        ),
        (
            vec!["compare", P, "--runs", "3"],
            vec![("RAYON_NUM_THREADS", "100000")],
            vec!["RAYON_NUM_THREADS", "256"],
        ),
    ];
    let start = std::time::Instant::now();
    let wrong: Vec<String> = cases
        .iter()
        .filter_map(|(args, env, needles)| refusal_problem(args, env, needles))
        .collect();
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert!(
        start.elapsed() < std::time::Duration::from_secs(60),
        "refusals took {:?}",
        start.elapsed()
    );
    // The limits themselves are accepted.
    let o = Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "run",
            P,
            "--scheduler",
            "greedy",
            "--runs",
            "3",
            "--threads",
            "256",
        ])
        .current_dir(common::root())
        .output()
        .expect("binary runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
