//! The closed loop on the AC truth: wall time of `compare` with
//! `truth = "linear"` and `truth = "ac"` (planning, the linear-truth rows with
//! the DER limits, and for `ac` every schedule again on the AC power flow) on
//! case33bw, case69 and case141, 1 000 runs each, medians of 3 side by side;
//! then the ranking table of `papers/ac-truth.md` from the last AC run.
//!
//! `cargo bench --bench ac [FEEDER]`. Environment: `GRIDPOLL_AC_RUNS` (runs,
//! default 1000), `GRIDPOLL_AC_REPEAT` (timings per truth, default 3),
//! `GRIDPOLL_AC_QMAX` (every DER's capability, MVAr), `GRIDPOLL_AC_LOAD_SCALE`
//! (every case load scaled, the model re-derived at the heavier point) — the
//! last two are the stresses of `papers/ac-truth.md`.

use gridpoll::output::report::truth::truth_table;
use gridpoll::scenario::Scenario;
use gridpoll::scenario::TruthKind;
use gridpoll::schedule::SchedulerOptions;
use gridpoll::sim::closed_loop::SimConfig;
use gridpoll::sim::experiment;
use gridpoll::sim::truth::Plant;
use std::path::Path;
use std::time::Instant;

fn scenario(name: &str) -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&p).expect("valid")
}

/// Applies the stresses: every DER's capability `qmax` MVAr, every case
/// load times `load_scale` (with `A`, `B`, `Q`, `x0`, `P0` re-derived).
fn stress(s: &mut Scenario, qmax: Option<f64>, load_scale: Option<f64>) {
    let info = s.feeder.as_mut().expect("a feeder scenario");
    if let Some(q) = qmax {
        let m = info.spec.der_buses.len();
        info.set_q_max(&vec![q; m]).expect("positive");
    }
    if let Some(a) = load_scale {
        info.feeder.p_load_pu.iter_mut().for_each(|p| *p *= a);
        info.feeder.q_load_pu.iter_mut().for_each(|q| *q *= a);
        let m = gridpoll::feeder::build_feeder_model(&info.feeder, &info.spec).expect("model");
        s.model.a = m.a;
        s.model.b = m.b;
        s.model.q = m.q;
        s.model.x0 = m.x0;
        s.model.p0 = m.p0;
    }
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
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let repeat = env("GRIDPOLL_AC_REPEAT").map_or(3, |r| r.max(1.0) as usize);
    let (qmax, load_scale) = (env("GRIDPOLL_AC_QMAX"), env("GRIDPOLL_AC_LOAD_SCALE"));
    println!("q_max {qmax:?} MVAr, load scale {load_scale:?}");
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("{runs} runs per schedule, medians of 3; load average {load}");
    println!("feeder      n    K   schedules  linear s  ac s");
    let mut tables = Vec::new();
    for name in ["case33bw_ac", "case69_ac", "case141_ac"] {
        if !filter.is_empty() && !filter.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        let mut ac_scenario = scenario(name);
        stress(&mut ac_scenario, qmax, load_scale);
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
        for _ in 0..repeat {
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
