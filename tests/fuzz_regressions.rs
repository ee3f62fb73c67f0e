//! Regression cases from fuzzing (fuzz/; see fuzz/README.md): the targets
//! `scenario` (`Scenario::parse`), `sweep_set` (the `--set` grammar of
//! `sweep`) and `feeder` (feeder data to scenario text). Each test is one
//! input the fuzzer or the analysis behind a target turned up, minimised,
//! with the outcome the contract asks for: a rejection is one line naming
//! the field (or the flag, or the CSV file), an accepted input runs without a
//! panic, and nothing accepted needs unbounded memory.
//!
//! Fixes 1–5 are described in fuzz/PROPOSED_FIXES.md (all applied).
//! Every case stops at parsing or a tiny problem, so none can hang.

use gridpoll::feeder;
use gridpoll::scenario::Scenario;
use gridpoll::schedule::{self, SchedulerOptions};
use gridpoll::study::sweep::{self, Num};

/// A valid one-state scenario with horizon `horizon`, `A = [[a]]` and
/// `sensors` identical one-row sensors; `extra` (TOML tables) is appended.
fn scenario(horizon: u64, a: &str, sensors: usize, extra: &str) -> String {
    let mut s = format!(
        "name = \"fuzz\"\nhorizon = {horizon}\n[model]\nA = [[{a}]]\nB = [[1.0]]\nQ = [[0.0]]\n\
         x0 = [1.0]\nx0_hat = [0.0]\nP0 = [[1.0]]\n[cost]\nD = [[1.0]]\nE = [[1.0]]\n"
    );
    for _ in 0..sensors {
        s.push_str("[[sensors]]\nH = [[1.0]]\nR = [[1.0]]\n");
    }
    s.push_str(extra);
    s
}

fn assert_one_line_rejection(text: &str, field: &str) {
    let e = Scenario::parse("fuzz.toml", text).expect_err("must be rejected");
    let msg = e.to_string();
    assert!(msg.starts_with("fuzz.toml: "), "{msg:?}");
    assert!(
        !msg.contains(['\n', '\r', '\u{2028}', '\u{2029}', '\u{85}']),
        "one line: {msg:?}"
    );
    assert_eq!(e.field, field, "{msg:?}");
}

/// Every seed of the fuzz corpus is a valid scenario that plans (a seed that
/// rots into a rejection would leave the fuzzer exploring error paths only).
#[test]
fn fuzz_seeds_parse_and_plan() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let s = Scenario::parse("seed.toml", &text).unwrap_or_else(|e| panic!("{e}"));
        let p = s.problem().unwrap();
        let opts = SchedulerOptions {
            window: 2,
            max_nodes: 10_000,
            ..Default::default()
        };
        for name in ["round-robin", "greedy"] {
            let sched = schedule::from_name(name, &opts)
                .unwrap()
                .schedule(&p)
                .unwrap();
            assert_eq!(sched.slots.len(), s.model.horizon, "{}", path.display());
        }
        seen += 1;
    }
    assert!(seen >= 5, "fuzz/seeds has {seen} files");
}

/// A control character in an echoed objective made the rejection two lines:
/// `schedule.objective: must be "trace", … ("a` / `")`.
#[test]
fn newline_in_objective_stays_one_line() {
    for esc in ["\\n", "\\r", "\\u2028", "\\u0085"] {
        let text = scenario(
            1,
            "1.0",
            1,
            &format!("[schedule]\nobjective = \"a{esc}\"\n"),
        );
        assert_one_line_rejection(&text, "schedule.objective");
    }
}

/// The same through `schedule::from_name`'s "unknown scheduler 'NAME'".
#[test]
fn newline_in_scheduler_name_stays_one_line() {
    let text = scenario(1, "1.0", 1, "[schedule]\nbaseline = \"a\\nb\"\n");
    assert_one_line_rejection(&text, "schedule.baseline");
    let text = scenario(1, "1.0", 1, "[schedule]\ncompare = [\"\"\"x\ny\"\"\"]\n");
    assert_one_line_rejection(&text, "schedule.compare[0]");
}

/// Found by the fuzzer in its first two minutes: `' '= ""` (tmin: 6 bytes
/// `' '=""`) and `"\u2000"=7775#`. An unknown key is its own path segment,
/// so a blank quoted key became the field: `fuzz.toml:  : unknown field \` \`, …`.
#[test]
fn blank_unknown_key_still_names_a_field() {
    for text in ["' '=\"\"", "\"\\u2000\"=1", "''=1"] {
        let e = Scenario::parse("fuzz.toml", text).unwrap_err();
        assert_eq!(e.field, "(top level)", "{text}: {e}");
    }
}

/// Found by the fuzzer: `"\nnOOOOOO1u6000"=777755#;7` — a quoted key with
/// an escaped newline reaches the field the same way and splits the line.
#[test]
fn newline_in_unknown_key_stays_one_line() {
    let nested = scenario(1, "1.0", 1, "\"a\\nb\" = 1\n");
    for text in ["\"\\n\"=1", "\"\\r\"=1", nested.as_str()] {
        let e = Scenario::parse("fuzz.toml", text).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("fuzz.toml: "), "{msg:?}");
        assert!(!msg.contains(['\n', '\r']), "one line: {msg:?}");
    }
}

/// `objective = "lqg"` with a large A: the Riccati recursion overflows, and
/// `Scenario::problem` panicked on `expect("validated: E positive definite")`.
#[test]
fn lqr_overflow_is_an_error_not_a_panic() {
    let text = scenario(3, "1e200", 1, "[schedule]\nobjective = \"lqg\"\n");
    // Validation accepts it (every matrix is finite and well formed) …
    let s = Scenario::parse("fuzz.toml", &text).unwrap();
    assert!(s.lqr().is_err());
    // … and the problem reports the failed recursion instead of panicking.
    let e = s.problem().expect_err("the LQG weights cannot be formed");
    assert!(e.to_string().contains("LQR"), "{e}");
}

/// 40 sensors with `slots_per_step = 20`: `Problem::new` lists all
/// C(40, 20) = 1.4e11 selections of a slot and `gridpoll check` runs out of
/// memory on a 1.6 kB file. Validation must refuse it with the numbers.
#[test]
fn combinatorial_choice_sets_are_refused() {
    let text = scenario(1, "1.0", 40, "[schedule]\nslots_per_step = 20\n");
    assert_one_line_rejection(&text, "schedule.slots_per_step");
    let msg = Scenario::parse("fuzz.toml", &text).unwrap_err().to_string();
    assert!(msg.contains("C(40, 20)") && msg.contains("1.4e11"), "{msg}");
    // A large but listable set stays accepted: C(40, 3) = 9880.
    let text = scenario(1, "1.0", 40, "[schedule]\nslots_per_step = 3\n");
    Scenario::parse("fuzz.toml", &text).unwrap();
}

/// n = 60, K = 10^6 passes every per-field limit, but the LQR stores K + 1
/// matrices of 60²: 29 GB, and `gridpoll run` aborts out of memory.
#[test]
fn horizon_times_state_size_is_refused() {
    let n = 60;
    let diag = |v: &str| {
        let rows: Vec<String> = (0..n)
            .map(|i| {
                let row: Vec<&str> = (0..n).map(|j| if i == j { v } else { "0" }).collect();
                format!("[{}]", row.join(","))
            })
            .collect();
        format!("[{}]", rows.join(","))
    };
    let zeros = format!("[{}]", vec!["0"; n].join(","));
    let ones = format!("[{}]", vec!["1"; n].join(","));
    let text = format!(
        "name = \"big\"\nhorizon = 1000000\n[model]\nA = {a}\nB = {i}\nQ = {i}\nx0 = {zeros}\n\
         x0_hat = {zeros}\nP0 = {i}\n[cost]\nD = {i}\nE = {i}\n[[sensors]]\nH = [{ones}]\nR = [[1.0]]\n",
        a = diag("0.5"),
        i = diag("1"),
    );
    assert_one_line_rejection(&text, "horizon");
    // The same state over the paper's K = 40 is fine.
    let short = text.replace("horizon = 1000000", "horizon = 40");
    Scenario::parse("fuzz.toml", &short).unwrap();
}

fn assert_one_line(msg: &str) {
    assert!(
        !msg.contains(['\n', '\r', '\u{2028}', '\u{2029}', '\u{85}']),
        "one line: {msg:?}"
    );
}

/// Every line of every `sweep_set` seed is a `--set` that parses, and each
/// seed is a sweep of `scenarios/paper-events.toml` that validates (the
/// target's base), so the fuzzer starts from inputs that get past parsing.
#[test]
fn sweep_set_seeds_parse_and_validate() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let base = Scenario::load(&root.join("scenarios/paper-events.toml")).unwrap();
    let mut seen = 0;
    for entry in std::fs::read_dir(root.join("fuzz/seeds-sweep_set")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let sets = text
            .lines()
            .map(|l| sweep::parse_set(l).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
            .collect();
        let spec = sweep::SweepSpec {
            sets,
            schedulers: Some(vec!["round-robin".into()]),
            runs: Some(1),
            max_nodes: 1000,
            time_limit: None,
        };
        if let Err(e) = sweep::Sweep::new(base.clone(), spec) {
            panic!("{}: {e}", path.display());
        }
        seen += 1;
    }
    assert!(seen >= 5, "fuzz/seeds-sweep_set has {seen} files");
}

/// Every `feeder` seed (buses CSV, `%%`, lines CSV, `%%`, options) parses.
#[test]
fn feeder_seeds_parse() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut seen = 0;
    for entry in std::fs::read_dir(root.join("fuzz/seeds-feeder")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let parts: Vec<&str> = text.splitn(3, "\n%%\n").collect();
        assert_eq!(parts.len(), 3, "{}", path.display());
        let buses = feeder::parse_buses(parts[0], "buses.csv").unwrap();
        let lines = feeder::parse_lines(parts[1], "lines.csv").unwrap();
        feeder::Feeder::new(&buses, &lines, 12.66, 10.0, "buses.csv", "lines.csv").unwrap();
        seen += 1;
    }
    assert!(seen >= 3, "fuzz/seeds-feeder has {seen} files");
}

/// Found by `sweep_set` in its first seconds (22 crash files of campaign 1,
/// all this class): `parse_set` echoed the argument, and a carriage return in
/// it split the message: `--set model.Q[2][2]: '1e\r9' is not a finite number`.
#[test]
fn set_messages_escape_line_breaks() {
    for arg in [
        "model.Q[2][2]=1e\r9,2.5E2",
        "schedul\r\0\0\0ots_per_stdp=4,2",
        "sched[5].unti[\0\0\0\r30:9",
        "sch\u{2028}x.window=1",
        "horizon=1:2:3\u{85}x",
    ] {
        let e = sweep::parse_set(arg).expect_err("rejected");
        assert_one_line(&e);
        assert!(e.starts_with("--set "), "{e:?}");
    }
}

/// Found writing the `sweep_set` target's exact oracle for integer ranges:
/// the count of `lo:hi:step` was computed in f64, so near the ends of i64
/// `lo + i·step` overflowed (a panic: gridpoll is built with overflow checks)
/// or went past `hi` — `simulation.seed=9223372036854775000:…807:100` gave
/// 11 values, 9 of them real.
#[test]
fn integer_ranges_are_exact_near_the_ends_of_i64() {
    let v = sweep::parse_set("simulation.seed=9223372036854775000:9223372036854775807:100")
        .unwrap()
        .values;
    assert_eq!(v.len(), 9);
    assert_eq!(v[8], Num::Int(9223372036854775800));
    let v = sweep::parse_set(
        "schedule.window=-9223372036854775808:9223372036854775807:9223372036854775807",
    )
    .unwrap()
    .values;
    assert_eq!(v, [i64::MIN, -1, i64::MAX - 1].map(Num::Int).to_vec());
}

/// Found by `feeder` in campaign 1 (9 crash files): the CSV reader echoes
/// the header (and field values) into its messages, so a carriage return
/// inside a line gives a two-line error:
/// `buses.csv:1: column bus: missing from the header (found: b\rs,p_kw,q_kvar)`.
#[test]
fn feeder_messages_escape_line_breaks() {
    let header = feeder::parse_buses("b\rs,p_kw,q_kvar\n1,0,0\n", "buses.csv").unwrap_err();
    let value = feeder::parse_buses("bus,p_kw,q_kvar\n1,0\r5,0\n", "buses.csv").unwrap_err();
    let twice = feeder::parse_lines("from,to,x\u{2028}y,x\u{2028}y\n", "lines.csv").unwrap_err();
    for e in [header, value, twice] {
        let m = e.to_string();
        assert_one_line(&m);
        assert!(
            m.starts_with("buses.csv:") || m.starts_with("lines.csv:"),
            "{m}"
        );
    }
}

/// Found by `fuzz/fuzz_targets/matpower.rs` (2026-12-15, 2 crash files): the
/// MATPOWER reader quoted a statement's text in its error, and a string
/// literal holding a lone carriage return split the message in two
/// (`fuzz.m:2: cannot interpret this statement (it starts with the string
/// 'ٿͮgen\rostd…')`). The minimised input and a plain variant.
#[test]
fn matpower_messages_escape_line_breaks() {
    for text in [
        "\n'\u{67f}\u{36e}gen\rostdS\u{67f}\u{36e}d\t$'",
        "'\r\0cV**\u{8}'****\nc = ",
        "mpc.bus = [1 3 0 0 0 0 1 1 0 12.66 1 1.1 0.9;\n 2\u{2028}1 0 0];",
    ] {
        let e = gridpoll::feeder::parse_case(text, "fuzz.m").unwrap_err();
        let m = e.to_string();
        assert_one_line(&m);
        assert!(m.starts_with("fuzz.m:"), "{m}");
    }
}
