//! The scaling study on the paper scenario and the IEEE 33-bus feeder (a
//! measurement for papers/, not a check): every scheduler's cost, gap to
//! the reference, time and certificate; the feeder's time limit in seconds
//! from `GRIDPOLL_STUDY_LIMIT` (default 60).
//!
//! ```text
//! cargo run --release --example study_tables
//! ```
//!
//! Quote the load average (`uptime`) with the times.

use gridpoll::scenario::Scenario;
use gridpoll::schedule::SchedulerOptions;
use gridpoll::study::scaling as study;
use std::path::Path;

fn main() {
    let runs: Vec<(&str, Vec<String>, f64)> = vec![
        ("scenarios/paper.toml", study::default_schedulers(), 600.0),
        (
            "scenarios/ieee33.toml",
            [
                "round-robin",
                "greedy",
                "sliding-d1",
                "sliding-d2",
                "sliding-d3",
                "sliding-d4",
                "sliding-d8",
                "relaxed",
                "optimal",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
            std::env::var("GRIDPOLL_STUDY_LIMIT")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(60.0),
        ),
    ];
    for (file, names, limit) in runs {
        let sc =
            Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(file)).expect("scenario");
        let p = sc.problem().expect("problem");
        let opts = SchedulerOptions {
            time_limit: Some(limit),
            ..Default::default()
        };
        let st = study::run(&p, &names, &opts);
        eprintln!(
            "== {file}: reference {:?} ({})",
            st.reference, st.reference_kind
        );
        eprintln!(
            "{:14} {:>12} {:>9} {:>9} {:>7} {:>12}  skipped",
            "scheduler", "cost", "gap %", "time s", "proven", "bound"
        );
        for r in &st.rows {
            eprintln!(
                "{:14} {:>12} {:>9} {:>9.3} {:>7} {:>12}  {}",
                r.scheduler,
                r.cost.map_or("-".into(), |c| format!("{c:.6}")),
                r.gap_pct.map_or("-".into(), |g| format!("{g:.3}")),
                r.seconds,
                r.proven,
                r.lower_bound.map_or("-".into(), |b| format!("{b:.6}")),
                r.skipped.as_deref().unwrap_or("")
            );
        }
    }
}
