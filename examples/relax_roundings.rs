//! Compares the roundings of the relaxed schedule on the paper scenario and
//! on random small problems (against brute force), for choosing the default
//! of `relaxed`. Prints markdown tables.
//!
//! ```text
//! cargo run --release --example relax_roundings [-- --seeds 20 --receding --also sliding-d10 --big]
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use gridpoll::model::problem::Problem;
use gridpoll::schedule::{from_name, SchedulerOptions};

const ROUNDINGS: &[&str] = &[
    "relaxed-argmax",
    "relaxed-sigma-delta",
    "relaxed-random",
    "relaxed-best",
    "relaxed-argmax-polish",
    "relaxed-sigma-delta-polish",
    "relaxed-random-polish",
    "relaxed-polish",
];
const RECEDING: &[&str] = &["relaxed-receding", "relaxed-receding-polish"];
const BASELINES: &[&str] = &["round-robin", "greedy", "sliding-d5"];

fn run(problem: &Problem, name: &str) -> (f64, Option<f64>, f64) {
    let opts = SchedulerOptions::default();
    let t = std::time::Instant::now();
    let s = from_name(name, &opts)
        .and_then(|s| s.schedule(problem))
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    (
        problem.cost_of(&s.slots),
        s.lower_bound,
        t.elapsed().as_secs_f64(),
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args
        .iter()
        .position(|a| a == "--seeds")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let receding = args.iter().any(|a| a == "--receding");
    // Extra schedulers for the paper table only (e.g. --also sliding-d10).
    let also: Vec<&str> = args
        .iter()
        .enumerate()
        .filter(|(_, a)| *a == "--also")
        .filter_map(|(i, _)| args.get(i + 1).map(String::as_str))
        .collect();
    let mut names: Vec<&str> = ROUNDINGS.to_vec();
    if receding {
        names.extend(RECEDING);
    }

    // Paper scenario.
    let paper = common::paper().problem().expect("paper problem");
    let (_, lb, _) = run(&paper, "relaxed-argmax");
    let lb = lb.expect("relaxed carries a bound");
    println!("## paper (K = 40, P0 = I): LB = {lb:.4}\n");
    println!("| schedule | Σ trace P | gap to LB % | seconds |");
    println!("|---|---|---|---|");
    for name in BASELINES.iter().chain(&also).chain(names.iter()) {
        let (c, _, t) = run(&paper, name);
        println!(
            "| {name} | {c:.4} | {:.2} | {t:.2} |",
            100.0 * (c - lb) / lb
        );
    }

    // A larger random system (no brute force): gaps to the bound only.
    if args.iter().any(|a| a == "--big") {
        let big = common::random_problem_scaled(10, 10, 10, 40);
        let (_, lb, _) = run(&big, "relaxed-argmax");
        let lb = lb.expect("relaxed carries a bound");
        println!(
            "\n## random n = N = 10, K = 40 (common::random_problem_scaled(10, …)): LB = {lb:.4}\n"
        );
        println!("| schedule | Σ trace P | gap to LB % | seconds |");
        println!("|---|---|---|---|");
        for name in BASELINES.iter().chain(&["sliding-d3"]).chain(names.iter()) {
            let (c, _, t) = run(&big, name);
            println!(
                "| {name} | {c:.4} | {:.2} | {t:.2} |",
                100.0 * (c - lb) / lb
            );
        }
    }

    // Random problems with brute force.
    for &(n, ns, k) in &[(3usize, 3usize, 6usize), (3, 3, 10), (2, 3, 8)] {
        println!(
            "\n## random n = {n}, N = {ns}, K = {k}, {seeds} seeds (common::random_problem)\n"
        );
        println!("| schedule | mean gap to optimum % | max gap % | optimal (of {seeds}) | mean gap to LB % |");
        println!("|---|---|---|---|---|");
        let mut rows: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
        let mut lb_gap = Vec::new();
        for seed in 0..seeds {
            let p = common::random_problem(1000 + seed, n, ns, k);
            let (opt, _, _) = run(&p, "brute-force");
            let (_, lb, _) = run(&p, "relaxed-argmax");
            let lb = lb.expect("bound");
            lb_gap.push(100.0 * (opt - lb) / opt);
            for (j, name) in BASELINES.iter().chain(names.iter()).enumerate() {
                let (c, _, _) = run(&p, name);
                if rows.len() <= j {
                    rows.push((name.to_string(), Vec::new(), Vec::new()));
                }
                rows[j].1.push(100.0 * (c - opt) / opt);
                rows[j].2.push(100.0 * (c - lb) / lb.abs().max(1e-300));
            }
        }
        for (name, gaps, lbg) in &rows {
            let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
            let max = gaps.iter().copied().fold(0.0, f64::max);
            let hits = gaps.iter().filter(|&&g| g < 1e-9).count();
            let lbm = lbg.iter().sum::<f64>() / lbg.len() as f64;
            println!("| {name} | {mean:.3} | {max:.3} | {hits} | {lbm:.2} |");
        }
        let m = lb_gap.iter().sum::<f64>() / lb_gap.len() as f64;
        let mx = lb_gap.iter().copied().fold(0.0, f64::max);
        println!("\nrelaxation gap (optimum − LB)/optimum: mean {m:.2} %, max {mx:.2} %");
    }
}
