//! Reports: the JSON objects of `schedule`, `run` and `compare` (keys
//! documented in README), the comparison table and CSV, and the `check`
//! summary. Sensor numbers are 1-based here and only here on output.

pub mod truth;

use crate::model::problem::Problem;
use crate::model::sensor_number;
use crate::scenario::{ObjectiveSpec, Scenario};
use crate::sim::experiment::{CompareRow, Planned, Simulated};
use crate::sim::stats::Estimate;
use serde_json::{json, Map, Value};

/// Whether to report wall times (off for byte-identical output).
#[derive(Clone, Copy, Debug)]
pub struct Timing(pub bool);

impl Timing {
    fn secs(self, s: f64) -> Value {
        if self.0 {
            json!(s)
        } else {
            Value::Null
        }
    }
}

/// The sequence as users read it: sensor numbers from 1, a flat list when one
/// sensor reports per slot, a list of lists otherwise.
pub fn sequence_json(problem: &Problem, slots: &[Vec<usize>]) -> Value {
    if problem.slots_per_step == 1 {
        Value::from(
            slots
                .iter()
                .map(|s| sensor_number(s[0]))
                .collect::<Vec<_>>(),
        )
    } else {
        Value::from(
            slots
                .iter()
                .map(|s| s.iter().map(|&i| sensor_number(i)).collect::<Vec<_>>())
                .collect::<Vec<_>>(),
        )
    }
}

/// A compact text form of a sequence: `1 2 3 3 1 …` (or `1+2 3+1 …`).
pub fn sequence_text(slots: &[Vec<usize>]) -> String {
    slots
        .iter()
        .map(|s| {
            s.iter()
                .map(|&i| sensor_number(i).to_string())
                .collect::<Vec<_>>()
                .join("+")
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn ci(e: &Estimate) -> Value {
    json!([e.lo, e.hi])
}

/// The `schedule --json` object.
pub fn schedule_json(problem: &Problem, p: &Planned, timing: Timing) -> Map<String, Value> {
    let mut o = Map::new();
    o.insert("scheduler".into(), json!(p.schedule.scheduler));
    o.insert("objective".into(), json!(problem.objective.label()));
    o.insert("sequence".into(), sequence_json(problem, &p.schedule.slots));
    o.insert("trace_cost".into(), json!(p.trace_cost));
    o.insert("objective_cost".into(), json!(p.objective_cost));
    o.insert(
        "allocation".into(),
        json!(p.schedule.allocation(problem.n_sensors())),
    );
    o.insert("lower_bound".into(), json!(p.schedule.lower_bound));
    let gap = p
        .schedule
        .lower_bound
        .and_then(|lb| crate::schedule::gap_pct(p.objective_cost, lb));
    o.insert("gap_pct".into(), json!(gap));
    o.insert("seconds".into(), timing.secs(p.seconds));
    for (k, v) in &p.schedule.info {
        // The documented keys above are the report's own: a strategy's
        // facts never replace them (one gap definition everywhere).
        if !o.contains_key(k) {
            o.insert(k.clone(), timed_fact(k, v, timing));
        }
    }
    o
}

/// A strategy fact as reported: wall times (`*_seconds`, the search
/// `trace`'s first column) become `null` without timing, so the same
/// inputs give the same bytes.
fn timed_fact(key: &str, v: &Value, timing: Timing) -> Value {
    if timing.0 {
        return v.clone();
    }
    if key.ends_with("_seconds") {
        return Value::Null;
    }
    if key == "trace" {
        if let Value::Array(points) = v {
            return Value::from(
                points
                    .iter()
                    .map(|pt| match pt {
                        Value::Array(xs) if !xs.is_empty() => {
                            let mut xs = xs.clone();
                            xs[0] = Value::Null;
                            Value::Array(xs)
                        }
                        other => other.clone(),
                    })
                    .collect::<Vec<_>>(),
            );
        }
    }
    v.clone()
}

/// The `run --json` object.
pub fn run_json(
    problem: &Problem,
    s: &Simulated,
    runs: usize,
    seed: u64,
    timing: Timing,
) -> Map<String, Value> {
    let mut o = schedule_json(problem, &s.planned, timing);
    o.insert("runs".into(), json!(runs));
    o.insert("seed".into(), json!(seed));
    if s.mc.interrupted {
        o.insert("interrupted".into(), json!(true));
    }
    o.insert("mean_cost".into(), json!(s.mc.mean.mean));
    o.insert("cost_ci95".into(), ci(&s.mc.mean));
    o.insert("cost_quantiles".into(), cost_quantiles(&s.mc.costs));
    o.insert("expected_cost".into(), json!(s.expected_cost));
    o.insert("simulation_seconds".into(), timing.secs(s.mc_seconds));
    o.insert(
        "expected_cost_seconds".into(),
        timing.secs(s.expected_seconds),
    );
    if timing.0 {
        o.insert("seconds".into(), json!(s.planned.seconds + s.mc_seconds));
    }
    o
}

/// The distribution of `J` over the runs: 5, 25, 50, 75 and 95 % quantiles
/// (what a lossy channel spreads, beyond the mean).
fn cost_quantiles(costs: &[f64]) -> Value {
    let mut xs = costs.to_vec();
    let mut o = Map::new();
    for (key, q) in [
        ("p05", 0.05),
        ("p25", 0.25),
        ("p50", 0.5),
        ("p75", 0.75),
        ("p95", 0.95),
    ] {
        o.insert(key.into(), json!(crate::sim::stats::quantile(&mut xs, q)));
    }
    Value::Object(o)
}

/// The `compare --format json` array.
pub fn compare_json(
    problem: &Problem,
    rows: &[CompareRow],
    runs: usize,
    seed: u64,
    timing: Timing,
) -> Value {
    let lb = best_bound(rows);
    Value::from(
        rows.iter()
            .map(|r| {
                let mut o = run_json(problem, &r.sim, runs, seed, timing);
                o.insert(
                    "gain_vs_baseline_pct".into(),
                    json!(r.gain_vs_baseline.mean),
                );
                o.insert("gain_ci95".into(), ci(&r.gain_vs_baseline));
                o.insert(
                    "exact_gain_vs_baseline_pct".into(),
                    json!(r.exact_gain_vs_baseline),
                );
                o.insert("baseline".into(), json!(r.is_baseline));
                if let Some(lb) = lb {
                    o.insert("lower_bound".into(), json!(lb));
                    o.insert(
                        "gap_pct".into(),
                        json!(crate::schedule::gap_pct(r.sim.planned.objective_cost, lb)),
                    );
                }
                Value::Object(o)
            })
            .collect::<Vec<_>>(),
    )
}

/// The best certified lower bound any row proved (the bound holds for every
/// schedule, so one bound serves the whole table).
pub fn best_bound(rows: &[CompareRow]) -> Option<f64> {
    rows.iter()
        .filter_map(|r| r.sim.planned.schedule.lower_bound)
        .fold(None, |acc: Option<f64>, v| {
            Some(acc.map_or(v, |a| a.max(v)))
        })
}

/// The comparison as an aligned text table.
pub fn compare_table(
    problem: &Problem,
    rows: &[CompareRow],
    runs: usize,
    seed: u64,
    timing: Timing,
) -> String {
    let lb = best_bound(rows);
    let obj = problem.objective.label();
    let mut head = vec!["scheduler".to_string(), "Σ trace(P_k)".to_string()];
    if obj != "trace" {
        head.push(format!("{obj} objective"));
    }
    if lb.is_some() {
        head.push("gap to LB".into());
    }
    head.extend([
        "mean J".to_string(),
        "95% CI".to_string(),
        "E[J] exact".to_string(),
        "gain vs baseline".to_string(),
        "95% CI".to_string(),
        "exact gain".to_string(),
        "allocation".to_string(),
    ]);
    if timing.0 {
        head.push("plan s".into());
    }
    let mut table = vec![head];
    for r in rows {
        let p = &r.sim.planned;
        let mut line = vec![
            format!(
                "{}{}",
                p.schedule.scheduler,
                if r.is_baseline { " (baseline)" } else { "" }
            ),
            format!("{:.4}", p.trace_cost),
        ];
        if obj != "trace" {
            line.push(format!("{:.4}", p.objective_cost));
        }
        if let Some(lb) = lb {
            line.push(
                crate::schedule::gap_pct(p.objective_cost, lb)
                    .map_or("n/a".into(), |g| format!("{g:.2} %")),
            );
        }
        let m = &r.sim.mc.mean;
        let g = &r.gain_vs_baseline;
        line.extend([
            format!("{:.2}", m.mean),
            format!("[{:.2}, {:.2}]", m.lo, m.hi),
            r.sim
                .expected_cost
                .map_or("n/a (loss)".into(), |c| format!("{c:.2}")),
            format!("{:+.2} %", g.mean),
            format!("[{:+.2}, {:+.2}]", g.lo, g.hi),
            r.exact_gain_vs_baseline
                .map_or("n/a".into(), |g| format!("{g:+.2} %")),
            p.schedule
                .allocation(problem.n_sensors())
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join("/"),
        ]);
        if timing.0 {
            line.push(format!("{:.4}", p.seconds));
        }
        table.push(line);
    }
    let mut out = align(&table);
    out.push_str(&format!(
        "\n{runs} closed-loop runs per scheduler, seed {seed}, common random numbers; \
         gain = 1 − mean J / mean J(baseline), paired;\nE[J] exact and exact gain by moment propagation (no sampling).\n"
    ));
    if let Some(lb) = lb {
        out.push_str(&format!(
            "Certified lower bound on Σ {obj} of every schedule: {lb:.4}\n"
        ));
    }
    for r in rows {
        out.push_str(&format!(
            "{:>16}: {}\n",
            r.sim.planned.schedule.scheduler,
            sequence_text(&r.sim.planned.schedule.slots)
        ));
    }
    out
}

/// The comparison as CSV (one header row).
pub fn compare_csv(
    problem: &Problem,
    rows: &[CompareRow],
    runs: usize,
    seed: u64,
    timing: Timing,
) -> String {
    let lb = best_bound(rows);
    let mut out = String::from(
        "scheduler,objective,trace_cost,objective_cost,lower_bound,gap_pct,mean_cost,cost_ci95_lo,cost_ci95_hi,\
         expected_cost,gain_vs_baseline_pct,gain_ci95_lo,gain_ci95_hi,exact_gain_vs_baseline_pct,runs,seed,allocation,sequence,seconds\n",
    );
    for r in rows {
        let p = &r.sim.planned;
        let m = &r.sim.mc.mean;
        let g = &r.gain_vs_baseline;
        let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            p.schedule.scheduler,
            problem.objective.label(),
            p.trace_cost,
            p.objective_cost,
            opt(lb),
            opt(lb.and_then(|lb| crate::schedule::gap_pct(p.objective_cost, lb))),
            m.mean,
            m.lo,
            m.hi,
            opt(r.sim.expected_cost),
            g.mean,
            g.lo,
            g.hi,
            opt(r.exact_gain_vs_baseline),
            runs,
            seed,
            p.schedule
                .allocation(problem.n_sensors())
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(" "),
            sequence_text(&p.schedule.slots),
            if timing.0 {
                format!("{}", p.seconds + r.sim.mc_seconds)
            } else {
                String::new()
            },
        ));
    }
    out
}

/// The `check` summary as JSON.
pub fn check_json(s: &Scenario) -> Value {
    let m = &s.model;
    json!({
        "file": s.file,
        "name": s.name,
        "valid": true,
        "n": m.n(),
        "m": m.m(),
        "sensors": m.sensors.iter().map(|x| json!({"name": x.name, "rows": x.dim()})).collect::<Vec<_>>(),
        "horizon": m.horizon,
        "objective": match s.objective { ObjectiveSpec::Trace => "trace", ObjectiveSpec::Weighted(_) => "weighted", ObjectiveSpec::Lqg => "lqg" },
        "slots_per_step": s.slots_per_step,
        "window": s.window,
        "round_robin_order": s.round_robin_order.iter().map(|&i| sensor_number(i)).collect::<Vec<_>>(),
        "compare": s.compare,
        "baseline": s.baseline,
        "runs": s.runs,
        "seed": s.seed,
        "spectral_radius_A": spectral_radius(&m.a),
        "events": s.timeline.descriptions,
        "loss_planning": s.timeline.loss_planning.label(),
    })
}

/// The `check` summary as text.
pub fn check_text(s: &Scenario) -> String {
    let m = &s.model;
    let events: String = s
        .timeline
        .descriptions
        .iter()
        .map(|d| format!("  event: {d}\n"))
        .collect();
    let head = format!(
        "{}: valid scenario '{}'\n  state n = {}, inputs m = {}, sensors N = {} ({}), horizon K = {}\n  \
         spectral radius of A = {:.4}\n  objective {}, {} sensor(s) per slot, window d = {}, \
         round-robin order {}\n  compare: {} (baseline {}), {} runs, seed {}\n",
        s.file,
        s.name,
        m.n(),
        m.m(),
        m.n_sensors(),
        m.sensors.iter().map(|x| x.name.as_str()).collect::<Vec<_>>().join(", "),
        m.horizon,
        spectral_radius(&m.a),
        match s.objective {
            ObjectiveSpec::Trace => "trace",
            ObjectiveSpec::Weighted(_) => "weighted",
            ObjectiveSpec::Lqg => "lqg",
        },
        s.slots_per_step,
        s.window,
        s.round_robin_order.iter().map(|&i| sensor_number(i).to_string()).collect::<Vec<_>>().join(" "),
        s.compare.join(", "),
        s.baseline,
        s.runs,
        s.seed
    );
    head + &events
}

fn spectral_radius(a: &nalgebra::DMatrix<f64>) -> f64 {
    a.complex_eigenvalues()
        .iter()
        .map(|c| c.norm())
        .fold(0.0, f64::max)
}

fn align(rows: &[Vec<String>]) -> String {
    align_columns(rows, &[0])
}

/// A plain-text table: the first row is the header, underlined; columns in
/// `left` are left-aligned, the others right-aligned (numbers).
pub fn align_columns(rows: &[Vec<String>], left: &[usize]) -> String {
    let cols = rows.iter().map(|r| r.len()).max().unwrap_or(0);
    let widths: Vec<usize> = (0..cols)
        .map(|c| {
            rows.iter()
                .filter_map(|r| r.get(c))
                .map(|s| s.chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for (i, r) in rows.iter().enumerate() {
        let line: Vec<String> = r
            .iter()
            .enumerate()
            .map(|(c, s)| {
                let pad = widths[c] - s.chars().count();
                if left.contains(&c) {
                    format!("{s}{}", " ".repeat(pad))
                } else {
                    format!("{}{s}", " ".repeat(pad))
                }
            })
            .collect();
        out.push_str(line.join("  ").trim_end());
        out.push('\n');
        if i == 0 {
            let total: usize = widths.iter().sum::<usize>() + 2 * (cols.saturating_sub(1));
            out.push_str(&"-".repeat(total));
            out.push('\n');
        }
    }
    out
}
