//! The closed loop on the AC truth (issue 16): wall time of `compare` with
//! `truth = "linear"` and `truth = "ac"` (planning, the linear-truth rows with
//! the DER limits, and for `ac` every schedule again on the AC power flow) on
//! case33bw, case69 and case141, 1 000 runs each, medians of 3 side by side;
//! then the ranking table of `papers/ac-truth.md` from the last AC run.
//!
//! `cargo bench --bench ac` (set `GRIDPOLL_AC_RUNS` for another run count).

use gridpoll::experiment;
use gridpoll::scenario::Scenario;
use gridpoll::schedule::SchedulerOptions;
use gridpoll::simulate::SimConfig;
use gridpoll::truth::{report::truth_table, Plant, TruthKind};
use std::path::Path;
use std::time::Instant;

fn scenario(name: &str) -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&p).expect("valid")
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; a filter word picks the feeders.
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let runs: usize = std::env::var("GRIDPOLL_AC_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("{runs} runs per schedule, medians of 3; load average {load}");
    println!("feeder      n    K   schedules  linear s  ac s");
    let mut tables = Vec::new();
    for name in ["case33bw_ac", "case69_ac", "case141_ac"] {
        if !filter.is_empty() && !filter.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        let ac_scenario = scenario(name);
        let mut lin_scenario = ac_scenario.clone();
        lin_scenario.truth = TruthKind::Linear;
        let problem = ac_scenario.problem().expect("problem");
        let lqr = ac_scenario.lqr().expect("lqr");
        let opts = SchedulerOptions {
            window: ac_scenario.window,
            ..Default::default()
        };
        let cfg = SimConfig {
            runs,
            seed: ac_scenario.seed,
            keep_example: false,
            keep_bands: false,
        };
        let time = |s: &Scenario| {
            let plant = Plant::of(s).expect("plant");
            let t = Instant::now();
            let (_, tc) = experiment::compare_on(
                &plant,
                &problem,
                &lqr,
                &s.compare,
                &s.baseline,
                &opts,
                &cfg,
                |_| {},
            )
            .expect("compares");
            (t.elapsed().as_secs_f64(), tc)
        };
        let (mut lin, mut ac) = (Vec::new(), Vec::new());
        let mut last = None;
        for _ in 0..3 {
            lin.push(time(&lin_scenario).0);
            let (secs, tc) = time(&ac_scenario);
            ac.push(secs);
            last = tc;
        }
        println!(
            "{:<10} {:>4} {:>4} {:>10}  {:>8.2}  {:>6.2}",
            name.trim_end_matches("_ac"),
            problem.n(),
            problem.horizon(),
            ac_scenario.compare.len(),
            median(lin),
            median(ac)
        );
        if let Some(tc) = last {
            tables.push(format!("{name}:\n{}", truth_table(&tc)));
        }
    }
    for t in tables {
        println!("\n{t}");
    }
}
