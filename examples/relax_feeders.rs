//! The relaxation at feeder scale (a bench command, not a test): greedy,
//! sliding-d2 and the relaxed schedule on real feeders at several horizons,
//! with time, cost, certified bound, gap, the first-order method's
//! iterations and its estimated flops per iteration; and the log–log figure
//! of papers/scaling.md from such CSV lines.
//!
//! ```text
//! cargo run --release --example relax_feeders -- [--schedulers a,b] [--time-limit S] SCENARIO:K ...
//! cargo run --release --example relax_feeders -- --plot OUT.png FILE.csv ...
//! ```
//!
//! One CSV line per case and scheduler:
//! `case,n,N,R,K,scheduler,seconds,cost,bound,gap_pct,iterations,status,winner,flops_per_iter`.
//! `gap_pct` is `100 (cost − bound) / bound` with the relaxed schedule's
//! certified bound (so greedy's and sliding's gaps are certified too);
//! `flops_per_iter` models one value-and-gradient evaluation plus one
//! backtracking value of the path that ran (`relax::solvers::low_rank`'s
//! module doc: `K (18 n² R)` low-rank, `K (20 n³ + 4 N n²)` dense). Peak
//! memory is the process's: run one case per process under
//! `/usr/bin/time -v`. Quote the load average with the figures.

use gridpoll::relax::solvers::first_order::low_rank_applies;
use gridpoll::scenario::Scenario;
use gridpoll::schedule::{from_name, SchedulerOptions};
use plotters::prelude::*;
use std::path::Path;
use std::time::Instant;

fn usage() -> ! {
    eprintln!(
        "usage: relax_feeders [--schedulers a,b] [--time-limit S] SCENARIO:K ... | --plot OUT.png FILE.csv ..."
    );
    std::process::exit(2)
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--plot") {
        if args.len() < 3 {
            usage();
        }
        let out = args.remove(1);
        plot(&out, &args[1..]);
        return;
    }
    let mut names = vec!["greedy".to_string(), "sliding-d2".into(), "relaxed".into()];
    let mut time_limit = None;
    let mut cases = Vec::new();
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--schedulers" => {
                names = it
                    .next()
                    .unwrap_or_else(|| usage())
                    .split(',')
                    .map(str::to_string)
                    .collect()
            }
            "--time-limit" => {
                time_limit = Some(
                    it.next()
                        .and_then(|v| v.parse::<f64>().ok())
                        .unwrap_or_else(|| usage()),
                )
            }
            _ => cases.push(a),
        }
    }
    if cases.is_empty() {
        usage();
    }
    println!(
        "case,n,N,R,K,scheduler,seconds,cost,bound,gap_pct,iterations,status,winner,flops_per_iter"
    );
    for case in &cases {
        let Some((scenario, k)) = case.split_once(':') else {
            usage()
        };
        let k: usize = k.parse().unwrap_or_else(|_| usage());
        let mut sc = Scenario::load(Path::new(scenario))
            .unwrap_or_else(|e| panic!("{scenario}: cannot load the scenario: {e}"));
        sc.model.horizon = k;
        let p = sc
            .problem()
            .unwrap_or_else(|e| panic!("{scenario}: no problem at K = {k}: {e}"));
        let (n, ns) = (p.n() as f64, p.n_sensors() as f64);
        let rows = p.measurement_rows();
        let r = rows as f64;
        let flops = if low_rank_applies(&p) {
            k as f64 * 18.0 * n * n * r
        } else {
            k as f64 * (20.0 * n * n * n + 4.0 * ns * n * n)
        };
        let opts = SchedulerOptions {
            time_limit,
            ..SchedulerOptions::default()
        };
        let mut results = Vec::new();
        let mut bound = None;
        for name in &names {
            let t = Instant::now();
            let s = from_name(name, &opts)
                .and_then(|s| s.schedule(&p))
                .unwrap_or_else(|e| panic!("{case} {name}: {e}"));
            let secs = t.elapsed().as_secs_f64();
            if let Some(lb) = s.lower_bound {
                bound = Some(lb);
            }
            results.push((name.clone(), secs, p.cost_of(&s.slots), s));
        }
        for (name, secs, cost, s) in &results {
            let gap = bound.map(|b| 100.0 * (cost - b) / b);
            let get = |key: &str| s.info.get(key).map(|v| v.to_string()).unwrap_or_default();
            println!(
                "{},{},{},{rows},{k},{name},{secs:.3},{cost:.6},{},{},{},{},{},{}",
                scenario,
                p.n(),
                p.n_sensors(),
                bound.map(|b| format!("{b:.6}")).unwrap_or_default(),
                gap.map(|g| format!("{g:.3}")).unwrap_or_default(),
                get("solver_iterations"),
                get("solver_status").trim_matches('"'),
                get("polish_winner").trim_matches('"'),
                if name.starts_with("relaxed") {
                    format!("{flops:.3e}")
                } else {
                    String::new()
                },
            );
        }
    }
}

/// Log–log seconds against `n`, one line per scheduler and horizon, from
/// the CSV lines this example printed.
fn plot(out: &str, files: &[String]) {
    // The project's embedded font (plotters asks no system font then).
    if plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        include_bytes!("../viz/fonts/DejaVuSans.ttf"),
    )
    .is_err()
    {
        panic!("the embedded font does not load");
    }
    let mut pts: Vec<(String, f64, f64)> = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{f}: {e}"));
        for line in text.lines().filter(|l| !l.starts_with("case,")) {
            let c: Vec<&str> = line.split(',').collect();
            if c.len() < 7 {
                continue;
            }
            let (Ok(n), Ok(secs)) = (c[1].parse::<f64>(), c[6].parse::<f64>()) else {
                continue;
            };
            pts.push((format!("{} K={}", c[5], c[4]), n, secs.max(1e-3)));
        }
    }
    let mut series: Vec<String> = pts.iter().map(|p| p.0.clone()).collect();
    series.sort();
    series.dedup();
    let (xmin, xmax) = (20.0, 800.0);
    let ymax = pts.iter().map(|p| p.2).fold(1.0, f64::max) * 2.0;
    let root = BitMapBackend::new(out, (900, 600)).into_drawing_area();
    root.fill(&WHITE).expect("draw");
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Seconds against state dimension n (log-log)",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((xmin..xmax).log_scale(), (1e-3..ymax).log_scale())
        .expect("chart");
    chart
        .configure_mesh()
        .x_desc("n (states)")
        .y_desc("seconds")
        .x_labels(6)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .expect("mesh");
    for (i, s) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let mut line: Vec<(f64, f64)> = pts
            .iter()
            .filter(|p| &p.0 == s)
            .map(|p| (p.1, p.2))
            .collect();
        line.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))
            .expect("series")
            .label(s.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        chart
            .draw_series(line.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .expect("points");
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .expect("legend");
    root.present().expect("write the PNG");
}
