//! One-shot timings of the relaxation's SDP for large systems, where a
//! criterion benchmark would take hours: random `n = N` systems
//! (`common::random_problem_scaled`) at several horizons, printing sizes,
//! solve time, iterations, status and the process's peak memory.
//!
//! ```text
//! CARGO_TARGET_DIR=… cargo run --release --example relax_scaling -- 33 5 10 20
//! CARGO_TARGET_DIR=… cargo run --release --example relax_scaling -- fo 33 40
//! CARGO_TARGET_DIR=… cargo run --release --example relax_scaling -- both 10 40
//! ```
//! A leading `fo` uses the first-order method, `sdp` (the default) Clarabel,
//! `both` runs each and prints the bounds side by side;
//! `verbose` anywhere prints the solver's log; `nochordal`, `parent_child`,
//! `nomerge` change Clarabel's chordal decomposition; `reps=N` reports the
//! median wall and CPU time of N solves. The bound column is
//! the certified lower bound (for the SDP: against the round-robin schedule
//! as incumbent), `objective` the solver's primal objective.
//! (first argument `n = N`, then the horizons; run one horizon per process
//! for a clean peak-memory figure, which is the process's high-water mark).

#[path = "../tests/common/mod.rs"]
mod common;

use gridpoll::relax::sdp::{solve, RelaxSpec, SolveSettings, Solver};

/// CPU seconds (user + system) this process has used so far (Linux
/// `/proc/self/stat`, assuming the usual 100 clock ticks per second): on a
/// shared machine wall time overstates the solver's cost.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime, stime are 14, 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Peak resident memory of this process in MiB (Linux `VmHWM`).
fn peak_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let raw: Vec<String> = std::env::args().skip(1).collect();
    let solvers: Vec<Solver> = match raw.first().map(String::as_str) {
        Some("fo") => vec![Solver::FirstOrder],
        Some("both") => vec![Solver::Clarabel, Solver::FirstOrder],
        _ => vec![Solver::Clarabel],
    };
    let args: Vec<usize> = raw.iter().filter_map(|a| a.parse().ok()).collect();
    let reps: usize = raw
        .iter()
        .find_map(|a| a.strip_prefix("reps=").and_then(|r| r.parse().ok()))
        .unwrap_or(1)
        .max(1);
    let Some((&n, horizons)) = args.split_first() else {
        eprintln!("usage: relax_scaling [sdp|fo|both] N K1 [K2 …]");
        std::process::exit(2);
    };
    println!("| solver | n = N | K | variables | rows | nnz(A) | largest cone | status | iterations | wall s | CPU s | peak MiB | objective | bound |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for &k in horizons {
        let p = common::random_problem_scaled(33, n, n, k);
        let spec = RelaxSpec::whole(&p);
        // Round robin as the certificate's incumbent (any schedule will do).
        let rr: Vec<Vec<usize>> = (0..k).map(|j| vec![j % n]).collect();
        for &solver in &solvers {
            let settings = SolveSettings {
                solver,
                verbose: raw.iter().any(|a| a == "verbose"),
                chordal: if raw.iter().any(|a| a == "nochordal") {
                    None
                } else if raw.iter().any(|a| a == "parent_child") {
                    Some("parent_child")
                } else if raw.iter().any(|a| a == "nomerge") {
                    Some("none")
                } else {
                    Some("clique_graph")
                },
                max_iter: 200,
                ..SolveSettings::default()
            };
            // Median of `reps` runs (wall and CPU separately).
            let (mut walls, mut cpus) = (Vec::new(), Vec::new());
            let mut res = None;
            for _ in 0..reps {
                let t = std::time::Instant::now();
                let cpu0 = cpu_seconds().unwrap_or(f64::NAN);
                res = Some(solve(&p, &spec, &settings));
                walls.push(t.elapsed().as_secs_f64());
                cpus.push(cpu_seconds().unwrap_or(f64::NAN) - cpu0);
            }
            let res = res.expect("reps ≥ 1");
            let (secs, cpu) = (median(&mut walls), median(&mut cpus));
            match res {
                Ok(r) => {
                    let bound = r
                        .certified_bound(&p, &rr)
                        .map(|c| format!("{:.10e}", c.bound))
                        .unwrap_or_else(|e| format!("error: {e}"));
                    println!(
                        "| {} | {n} | {k} | {} | {} | {} | {} | {} | {} | {secs:.2} | {cpu:.2} | {:.0} | {:.10e} | {bound} |",
                        r.solver,
                        r.sizes.variables,
                        r.sizes.rows,
                        r.sizes.nonzeros,
                        r.sizes.psd_orders.iter().max().copied().unwrap_or(0),
                        r.status,
                        r.iterations,
                        peak_mib().unwrap_or(f64::NAN),
                        r.primal_objective,
                    )
                }
                Err(e) => println!(
                    "| {solver:?} | {n} | {k} | – | – | – | – | error: {e} | – | {secs:.1} | {cpu:.1} | {:.0} | – | – |",
                    peak_mib().unwrap_or(f64::NAN)
                ),
            }
        }
    }
}
