//! Fuzz target `sweep_set`: the `--set PATH=v1,v2,…` grammar of `gridpoll
//! sweep`, and what a sweep does with the values.
//!
//! Input: UTF-8 text, one `--set` argument per line (at most four lines).
//! Each goes through `sweep::parse_set`; when all parse and the grid is
//! small, `Sweep::new` substitutes every point into `scenarios/paper-events.toml`
//! (which has one event of each kind, so `events[i].…` paths exist) and
//! validates it, and the first point is run (round-robin, one Monte Carlo run).
//!
//! What it checks:
//! - nothing panics (integer overflow included: gridpoll is built with
//!   overflow checks) and nothing runs away;
//! - a rejection is one line; `parse_set`'s starts with `--set `, a sweep's
//!   names the `--set` or the point (`fuzz.toml [PATH=v]: field: …`);
//! - an accepted `--set` has between 1 and `MAX_POINTS` finite values, and a
//!   single range `lo:hi:step` gives exactly the values `lo + i·step` in
//!   `[lo, hi]` (exact integers when all three are integers, else to 1e-9);
//! - a point's result survives the journal round trip bit for bit (what
//!   `--resume` relies on for byte-identical outputs).

#![no_main]

use gridpoll::scenario::Scenario;
use gridpoll::study::sweep::{self, journal, Num, SweepError, SweepSpec, MAX_POINTS};
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

const BASE: &str = include_str!("../../scenarios/paper-events.toml");

/// Grid points a single input may validate (each is a scenario parse).
const MAX_GRID: usize = 16;

/// Largest horizon a run may have (the point's work is linear in it).
const MAX_HORIZON: f64 = 20_000.0;

fn base() -> &'static Scenario {
    static BASE_SCENARIO: OnceLock<Scenario> = OnceLock::new();
    BASE_SCENARIO.get_or_init(|| Scenario::parse("fuzz.toml", BASE).expect("base scenario"))
}

fn one_line(msg: &str) {
    assert!(
        !msg.contains(['\n', '\r', '\u{2028}', '\u{2029}', '\u{85}']),
        "message must be one line: {msg:?}"
    );
}

fn as_f64(v: Num) -> f64 {
    match v {
        Num::Int(i) => i as f64,
        Num::Float(f) => f,
    }
}

/// The values of `lo:hi:step`, from the definition, when all three are
/// integers (exact, in i128); `None` if the range is not of integers.
fn int_range(lo: &str, hi: &str, step: &str) -> Option<Option<Vec<i64>>> {
    let (l, h, s) = (
        lo.trim().parse::<i64>().ok()?,
        hi.trim().parse::<i64>().ok()?,
        step.trim().parse::<i64>().ok()?,
    );
    let (l, h, s) = (l as i128, h as i128, s as i128);
    if s == 0 || (h - l) * s.signum() < 0 {
        return Some(None);
    }
    let count = (h - l) / s + 1;
    if count > MAX_POINTS as i128 {
        return Some(None);
    }
    Some(Some((0..count).map(|i| (l + i * s) as i64).collect()))
}

fn check_range(arg: &str, spec: &sweep::SetSpec) {
    let Some((_, list)) = arg.split_once('=') else {
        return;
    };
    if list.contains(',') || !list.contains(':') {
        return;
    }
    let parts: Vec<&str> = list.split(':').collect();
    let [lo, hi, step] = parts[..] else {
        return;
    };
    if let Some(want) = int_range(lo, hi, step) {
        let want = want.expect("parse_set accepted a range that has no values");
        let got: Vec<i64> = spec
            .values
            .iter()
            .map(|v| match v {
                Num::Int(i) => *i,
                Num::Float(f) => panic!("integer range gave a float {f}"),
            })
            .collect();
        assert_eq!(got, want, "{arg}");
        return;
    }
    let (Ok(l), Ok(h), Ok(s)) = (
        lo.trim().parse::<f64>(),
        hi.trim().parse::<f64>(),
        step.trim().parse::<f64>(),
    ) else {
        return;
    };
    let scale = l.abs().max(h.abs()).max(s.abs());
    let tol = 1e-9 * scale;
    let vals: Vec<f64> = spec.values.iter().map(|&v| as_f64(v)).collect();
    assert!((vals[0] - l).abs() <= tol, "{arg}: first value {}", vals[0]);
    for (i, v) in vals.iter().enumerate() {
        let exact = l + i as f64 * s;
        assert!(
            (v - exact).abs() <= tol + 1e-12 * exact.abs(),
            "{arg}: value {i} is {v}, not {exact}"
        );
        assert!(
            (v - h) * s.signum() <= tol,
            "{arg}: value {i} = {v} is past {h}"
        );
    }
    // The next value would be past hi.
    let next = l + vals.len() as f64 * s;
    assert!(
        (next - h) * s.signum() > -tol,
        "{arg}: {} values stop short of {h}",
        vals.len()
    );
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let args: Vec<&str> = text.lines().take(4).collect();
    let mut sets = Vec::new();
    for arg in &args {
        match sweep::parse_set(arg) {
            Err(m) => {
                one_line(&m);
                assert!(m.starts_with("--set "), "{m:?}");
                return;
            }
            Ok(spec) => {
                assert!(!spec.values.is_empty() && spec.values.len() <= MAX_POINTS);
                assert!(spec.values.iter().all(|&v| as_f64(v).is_finite()));
                let path = arg.split_once('=').expect("accepted").0.trim();
                assert_eq!(spec.path, path);
                check_range(arg, &spec);
                sets.push(spec);
            }
        }
    }
    let total = sets
        .iter()
        .try_fold(1usize, |a, s| a.checked_mul(s.values.len()))
        .unwrap_or(usize::MAX);
    if sets.is_empty() || total > MAX_GRID {
        return;
    }
    let too_long = sets
        .iter()
        .any(|s| s.path.ends_with("horizon") && s.values.iter().any(|&v| as_f64(v) > MAX_HORIZON));
    let spec = SweepSpec {
        sets,
        schedulers: Some(vec!["round-robin".into()]),
        runs: Some(1),
        max_nodes: 1000,
        time_limit: None,
    };
    let sw = match sweep::Sweep::new(base().clone(), spec) {
        Err(SweepError::Input(m)) => {
            one_line(&m);
            assert!(
                m.starts_with("gridpoll: --set ") || m.starts_with("fuzz.toml ["),
                "{m:?}"
            );
            return;
        }
        Err(SweepError::Failed(m)) => panic!("sweep failed on valid --set values: {m}"),
        Ok(sw) => sw,
    };
    assert_eq!(sw.len(), total);
    if too_long {
        return;
    }
    match sw.run_point(0) {
        Err(e) => one_line(&e.to_string()),
        Ok(None) => panic!("no Ctrl-C here, yet the point was interrupted"),
        Ok(Some(point)) => {
            assert_eq!(point["index"], 0);
            let line = journal::record_line(&point);
            let parsed = journal::parse(line.as_bytes()).expect("one record");
            assert_eq!(parsed.torn_at, None);
            assert_eq!(parsed.records.len(), 1);
            let back = &parsed.records[0].1;
            assert_eq!(back, &point, "journal round trip");
            assert_eq!(sweep::json_text(back), sweep::json_text(&point));
        }
    }
});
