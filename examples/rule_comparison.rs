//! Which pruning rules pay on the paper scenario (a measurement, not a
//! check): the branch and bound under each rule set, with its nodes,
//! dominance prunes, widest level and time, for each horizon in
//! `GRIDPOLL_K` (comma-separated; default 16,20).
//!
//! ```text
//! GRIDPOLL_K=16,20 cargo run --release --example rule_comparison
//! ```
//!
//! Quote the load average (`uptime`) with the times.

use gridpoll::scenario::Scenario;
use gridpoll::schedule::optimal::{Optimal, Rules};
use gridpoll::schedule::Scheduler;
use std::path::Path;

fn paper() -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper.toml"))
        .expect("the paper scenario loads")
}

fn main() {
    let ks: Vec<usize> = std::env::var("GRIDPOLL_K")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or_else(|| vec![16, 20]);
    let sets: Vec<(&str, Rules)> = vec![
        ("default", Rules::default()),
        (
            "no per-slot/all-sensors",
            Rules {
                per_slot: false,
                all_sensors: false,
                ..Rules::default()
            },
        ),
        (
            "look-ahead 5",
            Rules {
                per_slot: false,
                all_sensors: false,
                lookahead: 5,
                ..Rules::default()
            },
        ),
        (
            "no look-ahead",
            Rules {
                lookahead: 0,
                ..Rules::default()
            },
        ),
        (
            "look-ahead 2",
            Rules {
                per_slot: false,
                all_sensors: false,
                lookahead: 2,
                ..Rules::default()
            },
        ),
        (
            "no dominance",
            Rules {
                dominance: false,
                ..Rules::default()
            },
        ),
    ];
    for k in ks {
        let mut sc = paper();
        sc.model.horizon = k;
        let p = sc.problem().expect("valid");
        for (name, r) in &sets {
            let s = Optimal::new(u64::MAX, Some(60.0))
                .with_rules(r.clone())
                .schedule(&p)
                .expect("runs");
            eprintln!(
                "K={k} {name:28} optimal {} nodes {} dom {} max_level {} {:.2}s cost {}",
                s.info["optimal"],
                s.info["nodes_expanded"],
                s.info["nodes_pruned_dominance"],
                s.info["max_level_size"],
                s.info["search_seconds"].as_f64().unwrap_or(0.0),
                s.info["cost"]
            );
        }
    }
}
