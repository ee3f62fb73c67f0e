//! Does the convex-combination dominance of Vitus et al. pay inside the
//! branch and bound? A bench command, not a test: each case is
//! searched with the default rules, pairwise dominance only and pairwise
//! plus convex, the variants alternating `--reps` times; it prints the
//! median time, nodes expanded, nodes each dominance rule dropped, the SDPs
//! solved and the result (its cost; proven, or the gap at the time limit).
//!
//! ```text
//! cargo run --release --example vitus -- [--reps R] SCENARIO:K:LIMIT...
//! ```
//!
//! Quote the load average (`uptime`) with the figures.

use gridpoll::scenario::Scenario;
use gridpoll::schedule::optimal::{Optimal, Rules};
use gridpoll::schedule::{gap_pct, Scheduler};
use std::path::Path;
use std::time::Instant;

fn usage() -> ! {
    eprintln!("usage: vitus [--reps R] SCENARIO:K:LIMIT ...");
    std::process::exit(2)
}

fn count(s: &gridpoll::schedule::Schedule, key: &str) -> u64 {
    s.info.get(key).and_then(|v| v.as_u64()).unwrap_or(0)
}

fn main() {
    let mut reps = 3usize;
    let mut cases = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--reps" => {
                reps = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|&r| r > 0)
                    .unwrap_or_else(|| usage())
            }
            _ => cases.push(a),
        }
    }
    if cases.is_empty() {
        usage();
    }
    println!(
        "case,variant,median_s,expanded,pruned_pairwise,pruned_convex,sdps,optimal,cost,gap_pct"
    );
    for case in &cases {
        let parts: Vec<&str> = case.split(':').collect();
        let [scenario, k, limit] = parts[..] else {
            usage()
        };
        let k: usize = k.parse().unwrap_or_else(|_| usage());
        let limit: Option<f64> =
            (limit != "none").then(|| limit.parse().unwrap_or_else(|_| usage()));
        let mut sc = Scenario::load(Path::new(scenario))
            .unwrap_or_else(|e| panic!("{scenario}: cannot load the scenario: {e}"));
        sc.model.horizon = k;
        let problem = sc.problem().unwrap_or_else(|e| panic!("{scenario}: {e}"));
        let variants = [
            ("default (pairwise)", Rules::default()),
            (
                "default + convex",
                Rules {
                    convex_dominance: true,
                    ..Rules::default()
                },
            ),
        ];
        let mut times = vec![Vec::new(); variants.len()];
        let mut last = vec![None; variants.len()];
        for _ in 0..reps {
            for (j, (_, rules)) in variants.iter().enumerate() {
                let t = Instant::now();
                let s = Optimal::new(u64::MAX, limit)
                    .with_rules(rules.clone())
                    .schedule(&problem)
                    .unwrap_or_else(|e| panic!("{case}: {e}"));
                times[j].push(t.elapsed().as_secs_f64());
                last[j] = Some(s);
            }
        }
        for (j, (name, _)) in variants.iter().enumerate() {
            let s = last[j].as_ref().expect("at least one rep");
            let mut t = times[j].clone();
            t.sort_by(f64::total_cmp);
            println!(
                "{case},{name},{:.3},{},{},{},{},{},{:.6},{:.3}",
                t[t.len() / 2],
                count(s, "nodes_expanded"),
                count(s, "nodes_pruned_dominance"),
                count(s, "nodes_pruned_convex"),
                count(s, "convex_tests"),
                s.info["optimal"],
                problem.cost_of(&s.slots),
                s.lower_bound
                    .and_then(|b| gap_pct(problem.cost_of(&s.slots), b))
                    .unwrap_or(f64::NAN),
            );
        }
    }
}
