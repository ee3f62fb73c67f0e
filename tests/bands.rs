//! Monte Carlo bands in bounded memory: the bands (mean, 5 % and 95 %,
//! RMS estimation error per slot) summarise exactly the first
//! `closed_loop::band_runs` runs, checked against a brute-force computation over
//! those episodes run one by one; the costs and mean of every run are the
//! same as without bands; the numbers do not depend on the thread count; and
//! over a lossy channel the bands agree with the run costs.

mod common;

use gridpoll::model::problem::Problem;
use gridpoll::scenario::Scenario;
use gridpoll::schedule::{self, SchedulerOptions};
use gridpoll::sim::closed_loop::{
    self, Bands, ClosedLoop, FilterPlan, McResult, SimConfig, BAND_RUNS,
};

fn paper_with(extra: &str) -> Scenario {
    let text = std::fs::read_to_string(common::root().join("scenarios/paper.toml")).unwrap();
    Scenario::parse("paper+", &format!("{text}\n{extra}")).expect("valid")
}

fn slots(p: &Problem, name: &str) -> Vec<Vec<usize>> {
    schedule::from_name(name, &SchedulerOptions::default())
        .unwrap()
        .schedule(p)
        .unwrap()
        .slots
}

fn mc(s: &Scenario, runs: usize, bands: bool) -> McResult {
    let p = s.problem().unwrap();
    let cfg = SimConfig {
        runs,
        seed: 77,
        keep_example: true,
        keep_bands: bands,
    };
    closed_loop::monte_carlo(&p, &s.lqr().unwrap(), &slots(&p, "greedy"), &cfg)
}

/// Quantile by definition: linear between the order statistics around
/// `q·(m − 1)`, found by selection (not by sorting, as the library does).
fn quantile(xs: &[f64], q: f64) -> f64 {
    let pos = q * (xs.len() - 1) as f64;
    let nth = |k: usize| {
        let mut v = xs.to_vec();
        *v.select_nth_unstable_by(k, f64::total_cmp).1
    };
    let (lo, hi) = (nth(pos.floor() as usize), nth(pos.ceil() as usize));
    lo + (hi - lo) * (pos - pos.floor())
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-300)
}

/// Bands of runs `0..r` by brute force: every episode simulated on its own.
fn brute_force(s: &Scenario, r: usize) -> Bands {
    let p = s.problem().unwrap();
    let plan = FilterPlan::new(&p, &slots(&p, "greedy"));
    let cl = ClosedLoop::new(&p, &s.lqr().unwrap(), &plan);
    let mut ws = cl.workspace();
    let eps: Vec<_> = (0..r as u64)
        .map(|run| cl.episode(&mut ws, 77, run))
        .collect();
    let band = |xs: Vec<f64>| {
        let mean = xs.iter().fold(0.0, |a, x| a + x) / xs.len() as f64;
        (mean, quantile(&xs, 0.05), quantile(&xs, 0.95))
    };
    let (k, n) = (p.horizon(), p.n());
    Bands {
        runs: r,
        cost: (0..k)
            .map(|j| band(eps.iter().map(|e| e.cumulative_cost[j]).collect()))
            .collect(),
        state: (0..=k)
            .map(|j| {
                (0..n)
                    .map(|i| band(eps.iter().map(|e| e.state[j][i]).collect()))
                    .collect()
            })
            .collect(),
        error_rms: (0..=k)
            .map(|j| {
                (0..n)
                    .map(|i| {
                        let ss: f64 = eps
                            .iter()
                            .map(|e| (e.state[j][i] - e.estimate[j][i]).powi(2))
                            .sum();
                        (ss / r as f64).sqrt()
                    })
                    .collect()
            })
            .collect(),
    }
}

fn assert_bands_close(got: &Bands, want: &Bands) {
    assert_eq!(got.runs, want.runs);
    let flat = |b: &Bands| -> Vec<f64> {
        let mut v: Vec<f64> = b.cost.iter().flat_map(|c| [c.0, c.1, c.2]).collect();
        v.extend(b.state.iter().flatten().flat_map(|c| [c.0, c.1, c.2]));
        v.extend(b.error_rms.iter().flatten());
        v
    };
    let (g, w) = (flat(got), flat(want));
    assert_eq!(g.len(), w.len());
    for (k, (a, b)) in g.iter().zip(&w).enumerate() {
        assert!(close(*a, *b), "value {k}: {a} vs brute force {b}");
    }
}

fn bits(b: &Bands) -> Vec<u64> {
    let mut v: Vec<u64> = b
        .cost
        .iter()
        .flat_map(|c| [c.0, c.1, c.2])
        .map(f64::to_bits)
        .collect();
    v.extend(
        b.state
            .iter()
            .flatten()
            .flat_map(|c| [c.0, c.1, c.2])
            .map(f64::to_bits),
    );
    v.extend(b.error_rms.iter().flatten().map(|x| x.to_bits()));
    v.push(b.runs as u64);
    v
}

#[test]
fn bands_are_those_of_every_run_up_to_the_cap() {
    let s = paper_with("");
    let r = mc(&s, 700, true);
    assert_eq!(closed_loop::band_runs(700, 40, 3), 700);
    assert_bands_close(r.bands.as_ref().unwrap(), &brute_force(&s, 700));
}

#[test]
fn past_the_cap_bands_are_those_of_the_first_runs_and_costs_are_every_run() {
    let s = paper_with("");
    let runs = BAND_RUNS + 2345;
    assert_eq!(closed_loop::band_runs(runs, 40, 3), BAND_RUNS);
    let with = mc(&s, runs, true);
    let without = mc(&s, runs, false);
    let b = with.bands.as_ref().unwrap();
    assert_eq!(b.runs, BAND_RUNS);
    assert_bands_close(b, &brute_force(&s, BAND_RUNS));
    // The costs (all runs) and the example do not depend on the bands.
    assert_eq!(with.costs.len(), runs);
    assert!(with.costs == without.costs, "costs differ with bands on");
    assert_eq!(with.mean, without.mean);
    assert_eq!(
        with.example.as_ref().unwrap().state,
        without.example.as_ref().unwrap().state
    );
    // The bands of M > cap runs are the bands of exactly `cap` runs.
    assert_eq!(
        bits(b),
        bits(mc(&s, BAND_RUNS, true).bands.as_ref().unwrap())
    );
}

#[test]
fn very_large_models_keep_fewer_runs_in_the_bands() {
    // 256 MiB of kept values: K·(n + 1) doubles per run.
    assert_eq!(closed_loop::band_runs(10_000, 40, 32), 10_000);
    let (k, n) = (1000, 100);
    let per_run = 8 * (k + (k + 1) * n);
    assert_eq!(closed_loop::band_runs(10_000, k, n), (256 << 20) / per_run);
    assert_eq!(
        closed_loop::band_runs(10_000, 100_000, 10_000),
        1,
        "never none"
    );
    assert_eq!(closed_loop::band_runs(3, 40, 3), 3);
}

#[test]
fn bands_do_not_depend_on_the_thread_count() {
    let s = paper_with("");
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| mc(&s, 9000, true))
    };
    let (one, three) = (run(1), run(3));
    assert_eq!(
        bits(one.bands.as_ref().unwrap()),
        bits(three.bands.as_ref().unwrap())
    );
    assert!(one.costs == three.costs);
}

#[test]
fn over_a_lossy_channel_the_bands_agree_with_the_run_costs() {
    let s = paper_with("[[events]]\nkind = \"packet_loss\"\nsensor = 3\np = 0.3\n");
    assert!(s.problem().unwrap().has_loss());
    let runs = BAND_RUNS + 1000;
    let with = mc(&s, runs, true);
    let without = mc(&s, runs, false);
    assert!(with.costs == without.costs, "costs differ with bands on");
    let b = with.bands.as_ref().unwrap();
    assert_eq!(b.runs, BAND_RUNS);
    // J = cumulative cost after slot K: its band is that of the first runs' costs.
    let first = &with.costs[..BAND_RUNS];
    let (mean, lo, hi) = b.cost[39];
    assert!(close(mean, first.iter().sum::<f64>() / BAND_RUNS as f64));
    assert!(close(lo, quantile(first, 0.05)) && close(hi, quantile(first, 0.95)));
    assert!(
        !close(lo, quantile(&with.costs, 0.05)),
        "the band is of the first runs, not all of them"
    );
    // The initial state is the same in every run: a degenerate band at x0.
    let x0 = s.problem().unwrap().model.x0.clone();
    for (i, c) in b.state[0].iter().enumerate() {
        assert_eq!(*c, (x0[i], x0[i], x0[i]));
    }
}
