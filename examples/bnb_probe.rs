//! Probes of the branch and bound's node bounds on one schedule (a
//! diagnostic, not a test): how far the tail relaxation at the nodes along
//! a schedule's path lies below that schedule's cost, how much looser a
//! depth's cut is than a node's own solve, and whether re-optimising a window
//! of slots with the rest fixed (large-neighbourhood search) finds anything
//! cheaper.
//!
//! ```text
//! cargo run --release --example bnb_probe -- SCENARIO K SEQ [--path] [--cuts D]
//!     [--weights D] [--window W STRIDE LIMIT] [--subtree D LIMIT]
//! SEQ = the schedule, one sensor a slot, numbered from 1, comma-separated
//!       (every sensor available, so a sensor's index is its choice's)
//! ```
//!
//! `--path` prints, every 4 slots, the cost so far plus the converged tail
//! relaxation from the path's node (a lower bound on every completion) and
//! the gap to the schedule's cost. `--cuts D` compares, at the siblings of
//! the path's node at depth `D`, the cut of the path node with each sibling's
//! own solve. `--weights D` prints the converged relaxation's weights from
//! the path's node at depth `D`, slot by slot. `--window` re-optimises every
//! window of `W` slots (one every `STRIDE` slots) exactly, the rest of the
//! schedule fixed (`optimal` on `Problem::with_fixed_slots`), with `LIMIT`
//! seconds each. `--subtree D LIMIT` solves the subtree of the path's
//! node at depth `D` (its first `D` slots fixed). The options run in the
//! order given. `papers/certified.md` quotes its output.

use gridpoll::model::kalman::CovWorkspace;
use gridpoll::model::problem::Problem;
use gridpoll::relax::solvers::first_order::Stop;
use gridpoll::relax::spec::SolveSettings;
use gridpoll::relax::tail::TailRelaxation;
use gridpoll::scenario::Scenario;
use gridpoll::schedule::optimal::Optimal;
use gridpoll::schedule::Scheduler;
use std::path::Path;
use std::time::Instant;

fn scenario(path: &str, k: usize) -> Scenario {
    let mut sc = Scenario::load(Path::new(path)).expect("the scenario loads");
    sc.model.horizon = k;
    sc
}

/// The problem with only `seq`'s sensor available outside `free` slots.
fn masked(p: &Problem, seq: &[usize], free: impl Fn(usize) -> bool) -> Problem {
    let fixed: Vec<Option<Vec<usize>>> = (0..p.horizon())
        .map(|k| (!free(k)).then(|| vec![seq[k]]))
        .collect();
    p.with_fixed_slots(&fixed)
}

fn converged() -> SolveSettings {
    SolveSettings {
        fo_rel_gap: 1e-6,
        fo_max_iter: 3000,
        ..SolveSettings::default()
    }
}

/// States and costs so far along `seq` (choice index = sensor index).
fn walk(p: &Problem, seq: &[usize]) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut ws = CovWorkspace::new(p.n());
    let mut s = p.initial_state();
    let mut out = vec![0.0; s.len()];
    let mut states = vec![s.clone()];
    let mut costs = vec![0.0];
    for (k, &c) in seq.iter().enumerate() {
        let v = p.step(&mut ws, k, &s, &p.choices(k)[c], &mut out);
        std::mem::swap(&mut s, &mut out);
        states.push(s.clone());
        costs.push(costs[k] + v);
    }
    (states, costs)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sc = scenario(&args[0], args[1].parse().expect("K"));
    let seq: Vec<usize> = args[2]
        .split(',')
        .map(|v| v.trim().parse::<usize>().expect("sensor number") - 1)
        .collect();
    let p = sc.problem().expect("problem");
    let horizon = p.horizon();
    assert_eq!(seq.len(), horizon, "one sensor a slot");
    let (states, costs) = walk(&p, &seq);
    let total = costs[horizon];
    println!("schedule cost {total:.6}");
    let mut i = 3;
    while i < args.len() {
        match args[i].as_str() {
            "--path" => {
                println!("depth,cost_so_far,tail_bound,node_bound,gap_pct,tail_gap_pct,iters,s");
                for d in (0..horizon).step_by(4) {
                    let t = TailRelaxation::new(&p, d).expect("tail");
                    let t0 = Instant::now();
                    let sol = t
                        .solve(&p, &states[d], None, &converged(), Stop::never())
                        .expect("solve");
                    let lb = costs[d] + sol.bound;
                    println!(
                        "{d},{:.6},{:.6},{:.6},{:.3},{:.3},{},{:.2}",
                        costs[d],
                        sol.bound,
                        lb,
                        100.0 * (total - lb) / lb,
                        100.0 * (total - lb) / (total - costs[d]),
                        sol.iterations,
                        t0.elapsed().as_secs_f64()
                    );
                }
                i += 1;
            }
            "--weights" => {
                let d: usize = args[i + 1].parse().expect("D");
                let t = TailRelaxation::new(&p, d).expect("tail");
                let sol = t
                    .solve(&p, &states[d], None, &converged(), Stop::never())
                    .expect("solve");
                for j in 0..horizon - d {
                    let w: Vec<String> = sol
                        .weights
                        .iter()
                        .map(|row| format!("{:.2}", row.get(j).copied().unwrap_or(0.0)))
                        .collect();
                    println!(
                        "slot {}: {} (schedule {})",
                        d + j + 1,
                        w.join(" "),
                        seq[d + j] + 1
                    );
                }
                i += 2;
            }
            "--cuts" => {
                let d: usize = args[i + 1].parse().expect("D");
                let t = TailRelaxation::new(&p, d).expect("tail");
                let sol = t
                    .solve(&p, &states[d], None, &converged(), Stop::never())
                    .expect("solve");
                let mut ws = CovWorkspace::new(p.n());
                let mut info = vec![0.0; p.n() * p.n()];
                let mut out = vec![0.0; states[d].len()];
                println!("sibling,cost_so_far,cut_bound,own_bound,own_value");
                for c in 0..p.choices(d - 1).len() {
                    let v = p.step(
                        &mut ws,
                        d - 1,
                        &states[d - 1],
                        &p.choices(d - 1)[c],
                        &mut out,
                    );
                    let cost = costs[d - 1] + v;
                    assert!(t.information_into(&mut ws, &out, &mut info));
                    let cut = cost + sol.cut.at_slice(&info);
                    let own = t
                        .solve(&p, &out, None, &converged(), Stop::never())
                        .expect("solve");
                    println!(
                        "{},{cost:.6},{cut:.6},{:.6},{:.6}",
                        c + 1,
                        cost + own.bound,
                        cost + own.value
                    );
                }
                i += 2;
            }
            "--window" => {
                let w: usize = args[i + 1].parse().expect("W");
                let stride: usize = args[i + 2].parse().expect("STRIDE");
                let limit: f64 = args[i + 3].parse().expect("LIMIT");
                println!("window_from,window_to,cost,bound,proven,nodes,s");
                let mut a = 0;
                loop {
                    let b = (a + w).min(horizon);
                    let m = masked(&p, &seq, |k| k >= a && k < b);
                    let t0 = Instant::now();
                    let s = Optimal::new(u64::MAX, Some(limit))
                        .schedule(&m)
                        .expect("optimal");
                    println!(
                        "{},{},{:.9},{:.9},{},{},{:.1}",
                        a + 1,
                        b,
                        s.info["cost"].as_f64().unwrap_or(f64::NAN),
                        s.info["lower_bound"].as_f64().unwrap_or(f64::NAN),
                        s.info["optimal"],
                        s.info["nodes_expanded"],
                        t0.elapsed().as_secs_f64()
                    );
                    if b == horizon {
                        break;
                    }
                    a += stride;
                }
                i += 4;
            }
            "--subtree" => {
                let d: usize = args[i + 1].parse().expect("D");
                let limit: f64 = args[i + 2].parse().expect("LIMIT");
                let m = masked(&p, &seq, |k| k >= d);
                let t0 = Instant::now();
                let s = Optimal::new(u64::MAX, Some(limit))
                    .schedule(&m)
                    .expect("optimal");
                println!(
                    "subtree {d}: cost {:.9} bound {:.9} relaxation {:.9} proven {} nodes {} in {:.1} s",
                    s.info["cost"].as_f64().unwrap_or(f64::NAN),
                    s.info["lower_bound"].as_f64().unwrap_or(f64::NAN),
                    s.info["relaxation_bound"].as_f64().unwrap_or(f64::NAN),
                    s.info["optimal"],
                    s.info["nodes_expanded"],
                    t0.elapsed().as_secs_f64()
                );
                i += 3;
            }
            other => panic!("unknown option {other}"),
        }
    }
}
