//! The certified-gap benchmark (a bench command, not a test):
//! the branch and bound on a list of cases, each run `--reps` times, with
//! the median time, the final incumbent, proven bound and gap, and — from
//! the search's `trace` of the median run — the time at which the proven
//! gap first fell to 5 %, 2 %, 1 % and the gap after 1, 10, 60, 120, 600 s.
//!
//! ```text
//! cargo run --release --example certified -- [--reps R] [--trace] CASE...
//! CASE = SCENARIO:K:LIMIT      optimal on SCENARIO with horizon K, LIMIT s ("none")
//!      | miqp:SCENARIO:K:LIMIT  Dutta et al.'s mixed-integer program, big-M relaxations
//!      | miqp-perspective:SCENARIO:K:LIMIT  the same with perspective relaxations
//!      | sliding:SCENARIO:K:D  the sliding window of depth D (time and cost only)
//! ```
//!
//! `root_bound` and `root_s` are the first bound the search proves and when;
//! `nodes` is `optimal`'s expanded nodes or the mixed-integer search's
//! relaxations.
//!
//! `--trace` prints every `(seconds, incumbent, bound)` point of the median
//! run as CSV lines prefixed `trace,<case>,` (for papers/certified.md's
//! figure). Quote the load average (`uptime`) with the figures: the machine
//! is shared and timings swing 2–3× with load.

use gridpoll::scenario::Scenario;
use gridpoll::schedule::miqp::formulation::Form;
use gridpoll::schedule::miqp::Miqp;
use gridpoll::schedule::optimal::Optimal;
use gridpoll::schedule::sliding_window::SlidingWindow;
use gridpoll::schedule::{gap_pct, Scheduler};
use std::path::Path;
use std::time::Instant;

fn problem(scenario: &str, k: usize) -> gridpoll::model::problem::Problem {
    let mut sc = Scenario::load(Path::new(scenario))
        .unwrap_or_else(|e| panic!("{scenario}: cannot load the scenario: {e}"));
    sc.model.horizon = k;
    sc.problem()
        .unwrap_or_else(|e| panic!("{scenario}: no problem at K = {k}: {e}"))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn usage() -> ! {
    eprintln!("usage: certified [--reps R] [--trace] SCENARIO:K:LIMIT | sliding:SCENARIO:K:D ...");
    std::process::exit(2)
}

fn main() {
    let mut reps = 3usize;
    let mut print_trace = false;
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
            "--trace" => print_trace = true,
            _ => cases.push(a),
        }
    }
    if cases.is_empty() {
        usage();
    }
    println!(
        "case,n,N,K,reps,median_s,min_s,max_s,optimal,stopped_by,incumbent,bound,gap_pct,\
         t_gap5_s,t_gap2_s,t_gap1_s,gap_1s,gap_10s,gap_60s,gap_120s,gap_600s,nodes,root_bound,root_s"
    );
    for case in &cases {
        let parts: Vec<&str> = case.split(':').collect();
        if parts.first() == Some(&"sliding") {
            let [_, scenario, k, d] = parts[..] else {
                usage()
            };
            let k: usize = k.parse().unwrap_or_else(|_| usage());
            let d: usize = d.parse().unwrap_or_else(|_| usage());
            let p = problem(scenario, k);
            let sw = SlidingWindow::new(d, u64::MAX).expect("d >= 1");
            let mut secs = Vec::new();
            let mut cost = f64::NAN;
            for _ in 0..reps {
                let t = Instant::now();
                let s = sw.schedule(&p).expect("sliding plans");
                secs.push(t.elapsed().as_secs_f64());
                cost = p.cost_of(&s.slots);
            }
            let (lo, hi) = (
                secs.iter().copied().fold(f64::INFINITY, f64::min),
                secs.iter().copied().fold(0.0, f64::max),
            );
            println!(
                "{case},{},{},{k},{reps},{:.4},{lo:.4},{hi:.4},,,{cost:.6},,,,,,,,,,,,,",
                p.n(),
                p.n_sensors(),
                median(secs)
            );
            continue;
        }
        let (form, rest) = match parts.first() {
            Some(&"miqp") => (Some(Form::BigM), &parts[1..]),
            Some(&"miqp-perspective") => (Some(Form::Perspective), &parts[1..]),
            _ => (None, &parts[..]),
        };
        let [scenario, k, limit] = rest[..] else {
            usage()
        };
        let k: usize = k.parse().unwrap_or_else(|_| usage());
        let limit: Option<f64> = match limit {
            "none" => None,
            v => Some(v.parse().unwrap_or_else(|_| usage())),
        };
        let p = problem(scenario, k);
        let mut runs = Vec::new();
        for _ in 0..reps {
            let t = Instant::now();
            let s = match form {
                None => Optimal::new(u64::MAX, limit).schedule(&p),
                Some(f) => Miqp::new(f, u64::MAX, limit).schedule(&p),
            }
            .unwrap_or_else(|e| panic!("{case}: {e}"));
            runs.push((t.elapsed().as_secs_f64(), s));
        }
        runs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (lo, hi) = (runs[0].0, runs[runs.len() - 1].0);
        let (med, s) = &runs[runs.len() / 2];
        let trace: Vec<(f64, f64, f64)> = s.info["trace"]
            .as_array()
            .expect("optimal reports a trace")
            .iter()
            .map(|pt| {
                let x = |i: usize| pt[i].as_f64().expect("finite trace values");
                (x(0), x(1), x(2))
            })
            .collect();
        let gap_of = |&(_, inc, lb): &(f64, f64, f64)| gap_pct(inc, lb).unwrap_or(f64::INFINITY);
        let first_below = |g: f64| {
            trace
                .iter()
                .find(|pt| gap_of(pt) <= g)
                .map_or(String::new(), |pt| format!("{:.3}", pt.0))
        };
        let ran = *med;
        let gap_at = |sec: f64| {
            if sec > ran + 1e-3 * sec && s.info["optimal"] != true {
                // The search ended before `sec`: no point to report there.
                return String::new();
            }
            trace
                .iter()
                .rfind(|pt| pt.0 <= sec)
                .map_or(String::new(), |pt| format!("{:.3}", gap_of(pt)))
        };
        let lb = s.lower_bound.expect("optimal reports its bound");
        let cost = p.cost_of(&s.slots);
        println!(
            "{case},{},{},{k},{reps},{med:.3},{lo:.3},{hi:.3},{},{},{cost:.6},{lb:.6},{:.4},{},{},{},{},{},{},{},{},{},{:.6},{:.3}",
            p.n(),
            p.n_sensors(),
            s.info["optimal"],
            s.info["stopped_by"].as_str().unwrap_or(""),
            gap_pct(cost, lb).unwrap_or(f64::NAN),
            first_below(5.0),
            first_below(2.0),
            first_below(1.0),
            gap_at(1.0),
            gap_at(10.0),
            gap_at(60.0),
            gap_at(120.0),
            gap_at(600.0),
            s.info.get("nodes_expanded").or(s.info.get("relaxations")).unwrap_or(&serde_json::Value::Null),
            trace.first().map_or(f64::NAN, |pt| pt.2),
            trace.first().map_or(f64::NAN, |pt| pt.0),
        );
        if print_trace {
            for (t, inc, lb) in &trace {
                println!("trace,{case},{t:.4},{inc:.6},{lb:.6}");
            }
        }
    }
}
