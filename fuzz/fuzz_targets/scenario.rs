//! Fuzz target `scenario`: bytes → UTF-8 → `Scenario::parse` → (if accepted)
//! the planning problem, the finite-horizon LQR, and two cheap schedules.
//!
//! What it checks:
//! - nothing panics, aborts or runs away (libFuzzer's `-timeout` and
//!   `-rss_limit_mb` catch the last two);
//! - a rejection is one line, starts with `fuzz.toml: ` and names a field;
//! - an accepted scenario yields schedules of the right shape.
//!
//! Validation lets through scenarios that are legitimately expensive
//! (n = 2000 states, K = 10^6 slots, 4096 sensors). Planning those would make
//! one input run for minutes, which hides real hangs behind legal ones, so
//! the target estimates the work of each stage first and skips the stages
//! over [`WORK_BUDGET`] floating-point operations (or bytes of memory).

#![no_main]

use gridpoll::scenario::{ObjectiveSpec, Scenario};
use gridpoll::schedule::{self, SchedulerOptions};
use libfuzzer_sys::fuzz_target;

const FILE: &str = "fuzz.toml";

/// Rough cap on the operations (or bytes) one stage may cost: 2·10^7 keeps a
/// single input well under 0.1 s in a release build.
const WORK_BUDGET: u128 = 20_000_000;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match Scenario::parse(FILE, text) {
        Err(e) => check_rejection(&e),
        Ok(s) => plan(&s),
    }
});

fn check_rejection(e: &gridpoll::scenario::ScenarioError) {
    let msg = e.to_string();
    assert!(
        msg.starts_with("fuzz.toml: "),
        "rejection must start with the file name: {msg:?}"
    );
    assert!(
        !msg.contains(['\n', '\r', '\u{2028}', '\u{2029}', '\u{85}']),
        "rejection must be one line: {msg:?}"
    );
    assert!(
        !e.field.trim().is_empty(),
        "rejection must name a field: {msg:?}"
    );
}

/// `C(n, k)`, saturating at `u128::MAX`.
fn binomial(n: usize, k: usize) -> u128 {
    let k = k.min(n.saturating_sub(k));
    let mut acc: u128 = 1;
    for i in 0..k {
        // acc · (n − i) / (i + 1) stays an integer at every step.
        acc = match acc.checked_mul((n - i) as u128) {
            Some(v) => v / (i as u128 + 1),
            None => return u128::MAX,
        };
    }
    acc
}

fn plan(s: &Scenario) {
    let m = &s.model;
    let (n, k, inputs) = (m.n() as u128, m.horizon as u128, m.m() as u128);
    let n_sensors = m.n_sensors() as u128;
    let rows: u128 = m.sensors.iter().map(|x| x.dim() as u128).sum();
    let choices = binomial(m.n_sensors(), s.slots_per_step);

    // Problem::new: a K × N availability table and every s-subset of sensors.
    let problem_work = k
        .saturating_mul(n_sensors)
        .saturating_add(choices.saturating_mul(s.slots_per_step as u128))
        .saturating_add(rows.saturating_mul(n));
    // Riccati recursion: K steps of (n + m)³, storing K matrices n × n.
    let d = n + inputs;
    let lqr_work = k.saturating_mul(d * d * d + n * n);
    if lqr_work <= WORK_BUDGET {
        if let Ok(lqr) = s.lqr() {
            assert_eq!(lqr.l.len(), m.horizon);
            assert_eq!(lqr.m.len(), m.horizon + 1);
        }
    }
    let lqg = matches!(s.objective, ObjectiveSpec::Lqg);
    if problem_work > WORK_BUDGET || (lqg && lqr_work > WORK_BUDGET) {
        return;
    }
    let Ok(p) = s.problem() else {
        return;
    };
    let opts = SchedulerOptions {
        window: 2,
        max_nodes: 10_000,
        time_limit: Some(1.0),
        seed: 1,
    };
    // One slot: predict (n³) and one rank-one update per measurement row (n²).
    let step = n * n * n + rows * n * n;
    let rr_work = k.saturating_mul(step + n_sensors);
    let greedy_work = k.saturating_mul(choices).saturating_mul(step);
    for (name, work) in [("round-robin", rr_work), ("greedy", greedy_work)] {
        if work > WORK_BUDGET {
            continue;
        }
        let scheduler = schedule::from_name(name, &opts).expect("known scheduler");
        if let Ok(sched) = scheduler.schedule(&p) {
            assert_eq!(
                sched.slots.len(),
                m.horizon,
                "{name}: one selection per slot"
            );
            for sel in &sched.slots {
                assert_eq!(sel.len(), s.slots_per_step, "{name}: {sel:?}");
                assert!(sel.windows(2).all(|w| w[0] < w[1]), "{name}: {sel:?}");
                assert!(sel.iter().all(|&i| i < m.n_sensors()), "{name}: {sel:?}");
            }
            let _ = p.evaluate(&sched.slots);
        }
    }
}
