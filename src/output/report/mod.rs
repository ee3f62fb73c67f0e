//! Reports: the JSON objects of `schedule`, `run` and `compare` (keys
//! documented in README), the comparison table and CSV, and the `check`
//! summary. Sensor numbers are 1-based here and only here on output.

pub mod three_phase;
pub mod truth;

use crate::model::problem::Problem;
use crate::model::sensor_number;
use crate::scenario::{ObjectiveSpec, Scenario};
use crate::schedule::Reference;
use crate::sim::experiment::{CompareRow, Planned, Share, Simulated, TruthCompare};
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
    let reference = p.schedule.reference;
    if let Some(r) = reference {
        // A reference row has no plan of the channel: no sequence, no
        // allocation (and without control no covariance cost to speak of).
        o.insert("reference".into(), json!(r.label()));
        o.insert("sequence".into(), Value::Null);
    } else {
        o.insert("sequence".into(), sequence_json(problem, &p.schedule.slots));
    }
    let costs = reference != Some(Reference::Uncontrolled);
    o.insert("trace_cost".into(), json!(costs.then_some(p.trace_cost)));
    o.insert(
        "objective_cost".into(),
        json!(costs.then_some(p.objective_cost)),
    );
    o.insert(
        "allocation".into(),
        if reference.is_some() {
            Value::Null
        } else {
            json!(p.schedule.allocation(problem.n_sensors()))
        },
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
    o.insert(
        "cost_quantiles_runs".into(),
        json!(quantile_runs(&s.mc.costs)),
    );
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
/// (what a lossy channel spreads, beyond the mean), of the costs a result
/// keeps: every run up to [`crate::sim::closed_loop::KEPT_COSTS`], the
/// first that many beyond (exact quantiles need every value; the runs are
/// independent streams of one seed, so the first ones are a seeded random
/// sample), [`quantile_runs`] of them.
fn cost_quantiles(costs: &[f64]) -> Value {
    let mut xs: Vec<f64> = costs.iter().copied().filter(|c| c.is_finite()).collect();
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

/// The runs [`cost_quantiles`] are read from (`cost_quantiles_runs`).
fn quantile_runs(costs: &[f64]) -> usize {
    costs.iter().filter(|c| c.is_finite()).count()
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
                    o.insert("gap_pct".into(), json!(row_gap(r, lb)));
                }
                share_json(&mut o, "", &r.share_of_reachable);
                Value::Object(o)
            })
            .collect::<Vec<_>>(),
    )
}

/// A row's gap to the comparison's lower bound (none for a reference row,
/// whose cost is no schedule's).
fn row_gap(r: &CompareRow, lb: f64) -> Option<f64> {
    if r.sim.planned.schedule.reference.is_some() {
        return None;
    }
    crate::schedule::gap_pct(r.sim.planned.objective_cost, lb)
}

/// `share_of_reachable_gain_pct` and `share_ci95` (prefixed) when the
/// comparison has an all-meters row; `null` where the reachable gain is not
/// significant.
pub(crate) fn share_json(o: &mut Map<String, Value>, prefix: &str, share: &Share) {
    match share {
        Share::NoReference => {}
        Share::Undefined | Share::NotApplicable => {
            o.insert(format!("{prefix}share_of_reachable_gain_pct"), Value::Null);
            o.insert(format!("{prefix}share_ci95"), Value::Null);
        }
        Share::Of(e) => {
            o.insert(
                format!("{prefix}share_of_reachable_gain_pct"),
                json!(e.mean),
            );
            o.insert(format!("{prefix}share_ci95"), ci(e));
        }
    }
}

/// A share as the tables print it: `+62.3 % [+55.1, +69.4]`, `n/a`.
pub(crate) fn share_text(share: &Share) -> String {
    match share {
        Share::NoReference => String::new(),
        Share::Undefined => "n/a".into(),
        Share::NotApplicable => "—".into(),
        Share::Of(e) => format!("{:+.1} % [{:+.1}, {:+.1}]", e.mean, e.lo, e.hi),
    }
}

/// The label of a row in the tables: `(baseline)` or `(reference)` marked.
fn row_label(r: &CompareRow) -> String {
    let p = &r.sim.planned;
    format!(
        "{}{}",
        p.schedule.scheduler,
        if r.is_baseline {
            " (baseline)"
        } else if p.schedule.reference.is_some() {
            " (reference)"
        } else {
            ""
        }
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

/// A 95 % CI as text, or `n/a` when one run leaves no interval.
fn ci_text(e: &Estimate, runs: usize, fmt: impl Fn(f64) -> String) -> String {
    if runs < 2 {
        "n/a (1 run)".into()
    } else {
        format!("[{}, {}]", fmt(e.lo), fmt(e.hi))
    }
}

/// Why a schedule stopped early, as a sentence for the text outputs (the
/// JSON has `stopped_by` and `polish_stopped_by_time`), or `None`.
pub fn stopped_text(p: &Planned) -> Option<String> {
    let info = &p.schedule.info;
    let name = &p.schedule.scheduler;
    match info.get("stopped_by").and_then(Value::as_str) {
        Some("time_limit") => Some(format!(
            "{name}: stopped on the time limit (--time-limit): the schedule is the best found, \
             the lower bound is proven, optimality is not"
        )),
        Some("max_nodes") => Some(format!(
            "{name}: stopped at the node limit (--max-nodes): the schedule is the best found, \
             the lower bound is proven, optimality is not"
        )),
        Some("memory") => Some(format!(
            "{name}: stopped at the memory limit: the schedule is the best found, the lower \
             bound is proven, optimality is not"
        )),
        _ if info.get("polish_stopped_by_time") == Some(&Value::Bool(true)) => Some(format!(
            "{name}: the polishing stopped on the time limit (--time-limit)"
        )),
        _ => None,
    }
}

/// Why a simulation has no exact `E[J]`: the table cell and the footnote.
pub fn not_exact(_sim: &crate::sim::experiment::Simulated) -> (&'static str, &'static str) {
    (
        "n/a (loss)",
        "E[J] exact and exact gain are not defined under packet loss: Monte Carlo only",
    )
}

/// The comparison as an aligned text table. With a plant comparison
/// (`truth`, feeder scenarios) the Monte Carlo columns are labelled with the
/// truth they ran on, the linear one (the plant's table follows).
pub fn compare_table(
    problem: &Problem,
    rows: &[CompareRow],
    runs: usize,
    seed: u64,
    timing: Timing,
    truth: Option<&TruthCompare>,
) -> String {
    let lb = best_bound(rows);
    let on = if truth.is_some() { " linear" } else { "" };
    let obj = problem.objective.label();
    let mut head = vec!["scheduler".to_string(), "Σ trace(P_k)".to_string()];
    if obj != "trace" {
        head.push(format!("{obj} objective"));
    }
    if lb.is_some() {
        head.push("gap to LB".into());
    }
    head.extend([
        format!("mean J{on}"),
        "95% CI".to_string(),
        "E[J] exact".to_string(),
        "gain vs baseline".to_string(),
        "95% CI".to_string(),
        "exact gain".to_string(),
        "allocation".to_string(),
    ]);
    let shares = rows
        .iter()
        .any(|r| r.share_of_reachable != Share::NoReference);
    if shares {
        head.push("share of reachable".into());
    }
    if timing.0 {
        head.push("plan s".into());
    }
    let mut table = vec![head];
    for r in rows {
        let p = &r.sim.planned;
        let reference = p.schedule.reference;
        let costs = reference != Some(Reference::Uncontrolled);
        let mut line = vec![
            row_label(r),
            if costs {
                format!("{:.4}", p.trace_cost)
            } else {
                "—".into()
            },
        ];
        if obj != "trace" {
            line.push(if costs {
                format!("{:.4}", p.objective_cost)
            } else {
                "—".into()
            });
        }
        if let Some(lb) = lb {
            line.push(if reference.is_some() {
                "—".into()
            } else {
                row_gap(r, lb).map_or("n/a".into(), |g| format!("{g:.2} %"))
            });
        }
        let m = &r.sim.mc.mean;
        let g = &r.gain_vs_baseline;
        line.extend([
            format!("{:.2}", m.mean),
            ci_text(m, r.sim.mc.runs, |x| format!("{x:.2}")),
            r.sim
                .expected_cost
                .map_or_else(|| not_exact(&r.sim).0.into(), |c| format!("{c:.2}")),
            format!("{:+.2} %", g.mean),
            ci_text(g, r.sim.mc.runs, |x| format!("{x:+.2}")),
            r.exact_gain_vs_baseline
                .map_or("n/a".into(), |g| format!("{g:+.2} %")),
            if reference.is_some() {
                "—".into()
            } else {
                p.schedule
                    .allocation(problem.n_sensors())
                    .iter()
                    .map(|c| c.to_string())
                    .collect::<Vec<_>>()
                    .join("/")
            },
        ]);
        if shares {
            line.push(share_text(&r.share_of_reachable));
        }
        if timing.0 {
            line.push(format!("{:.4}", p.seconds));
        }
        table.push(line);
    }
    let mut out = align(&table);
    let exact = match rows.iter().find(|r| r.sim.expected_cost.is_none()) {
        None => "E[J] exact and exact gain by moment propagation (no sampling)",
        Some(r) => not_exact(&r.sim).1,
    };
    let plant = if truth.is_some() {
        "; mean J on the linear truth with the DER limits"
    } else {
        ""
    };
    out.push_str(&format!(
        "\n{runs} closed-loop runs per scheduler, seed {seed}, common random numbers; \
         gain = 1 − mean J / mean J(baseline), paired{plant};\n{exact}.\n"
    ));
    if let Some(lb) = lb {
        out.push_str(&format!(
            "Certified lower bound on Σ {obj} of every schedule: {lb:.4}\n"
        ));
    }
    if rows
        .iter()
        .any(|r| r.sim.planned.schedule.reference.is_some())
    {
        out.push_str(&reference_note(rows));
    }
    for r in rows {
        if let Some(why) = stopped_text(&r.sim.planned) {
            out.push_str(&why);
            out.push('\n');
        }
    }
    if problem.has_loss() && problem.loss_planning() == crate::model::events::LossPlanning::Realised
    {
        // The runs did not follow these sequences: each re-planned.
        out.push_str(
            "loss_planning = \"realised\": the strategies that re-plan (greedy, sliding) chose \
             every slot of every run from its realised covariance; their sequences below are \
             the offline plans, not what the runs polled.\n",
        );
    }
    for r in rows
        .iter()
        .filter(|r| r.sim.planned.schedule.reference.is_none())
    {
        out.push_str(&format!(
            "{:>16}: {}\n",
            r.sim.planned.schedule.scheduler,
            sequence_text(&r.sim.planned.schedule.slots)
        ));
    }
    out
}

/// What the reference rows of a table are, and what the share column says.
fn reference_note(rows: &[CompareRow]) -> String {
    let mut out = String::from(
        "Reference rows (no plan of the channel): uncontrolled = the DERs idle (u = 0), \
         all-meters = every sensor reports in every slot (no schedule's filter does better).\n",
    );
    if let Some(r) = rows.iter().find(|r| {
        !matches!(
            r.share_of_reachable,
            Share::NoReference | Share::NotApplicable
        )
    }) {
        out.push_str(
            "share of reachable = (J_baseline − J) / (J_baseline − J_all-meters), paired, with \
             its 95 % CI",
        );
        if r.share_of_reachable == Share::Undefined {
            out.push_str(
                "; n/a: all-meters' own gain over the baseline is within the noise (its CI \
                 contains 0), so no schedule can gain measurably here",
            );
        }
        out.push_str(".\n");
    }
    out
}

/// The comparison as CSV (one header row): the columns of
/// `compare --format json`, flattened (`cost_ci95` → `cost_ci95_lo`,
/// `cost_ci95_hi`; `cost_quantiles` → `cost_p05` … `cost_p95`, then `cost_quantiles_runs`), and with a
/// plant comparison (`truth`) its numbers per schedule, prefixed `truth_`.
pub fn compare_csv(
    problem: &Problem,
    rows: &[CompareRow],
    runs: usize,
    seed: u64,
    timing: Timing,
    truth: Option<&TruthCompare>,
) -> String {
    let lb = best_bound(rows);
    let mut out = String::from(
        "scheduler,objective,baseline,trace_cost,objective_cost,lower_bound,gap_pct,mean_cost,cost_ci95_lo,cost_ci95_hi,\
         cost_p05,cost_p25,cost_p50,cost_p75,cost_p95,cost_quantiles_runs,\
         expected_cost,gain_vs_baseline_pct,gain_ci95_lo,gain_ci95_hi,exact_gain_vs_baseline_pct,runs,seed,allocation,sequence,\
         seconds,simulation_seconds",
    );
    if truth.is_some() {
        out.push_str(
            ",truth,truth_linear_mean_cost,truth_linear_ci95_lo,truth_linear_ci95_hi,\
             truth_mean_cost,truth_ci95_lo,truth_ci95_hi,truth_linear_gain_vs_baseline_pct,\
             truth_gain_vs_baseline_pct,truth_gain_ci95_lo,truth_gain_ci95_hi,\
             truth_linear_saturated_fraction,truth_saturated_fraction,truth_converged_runs",
        );
    }
    // Reference rows and shares, only when the comparison has them (the
    // columns of a comparison without them are as they always were).
    let references = rows
        .iter()
        .any(|r| r.sim.planned.schedule.reference.is_some());
    if references {
        out.push_str(",reference,share_of_reachable_gain_pct,share_ci95_lo,share_ci95_hi");
        if truth.is_some() {
            out.push_str(
                ",truth_linear_share_of_reachable_gain_pct,truth_share_of_reachable_gain_pct,\
                 truth_share_ci95_lo,truth_share_ci95_hi",
            );
        }
    }
    // Over a day, what utilities count on each truth (the JSON's `day`).
    let day = truth.filter(|tc| tc.rows.iter().any(|t| t.truth_utility.is_some()));
    if day.is_some() {
        for side in ["linear", "truth"] {
            for k in truth::UTILITY_KEYS {
                out.push_str(&format!(",day_{side}_{k}"));
            }
        }
    }
    out.push('\n');
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
    for (i, r) in rows.iter().enumerate() {
        let p = &r.sim.planned;
        let m = &r.sim.mc.mean;
        let g = &r.gain_vs_baseline;
        let q = cost_quantiles(&r.sim.mc.costs);
        let qs: Vec<String> = ["p05", "p25", "p50", "p75", "p95"]
            .iter()
            .map(|k| opt(q[k].as_f64()))
            .collect();
        let reference = p.schedule.reference;
        let costs = reference != Some(Reference::Uncontrolled);
        let mut f: Vec<String> = vec![
            p.schedule.scheduler.clone(),
            problem.objective.label().to_string(),
            r.is_baseline.to_string(),
            opt(costs.then_some(p.trace_cost)),
            opt(costs.then_some(p.objective_cost)),
            opt(lb),
            opt(lb.and_then(|lb| row_gap(r, lb))),
            format!("{}", m.mean),
            format!("{}", m.lo),
            format!("{}", m.hi),
        ];
        f.extend(qs);
        f.push(quantile_runs(&r.sim.mc.costs).to_string());
        f.extend([
            opt(r.sim.expected_cost),
            format!("{}", g.mean),
            format!("{}", g.lo),
            format!("{}", g.hi),
            opt(r.exact_gain_vs_baseline),
            runs.to_string(),
            seed.to_string(),
            if reference.is_some() {
                String::new()
            } else {
                p.schedule
                    .allocation(problem.n_sensors())
                    .iter()
                    .map(|c| c.to_string())
                    .collect::<Vec<_>>()
                    .join(" ")
            },
            if reference.is_some() {
                String::new()
            } else {
                sequence_text(&p.schedule.slots)
            },
            if timing.0 {
                format!("{}", p.seconds + r.sim.mc_seconds)
            } else {
                String::new()
            },
            if timing.0 {
                format!("{}", r.sim.mc_seconds)
            } else {
                String::new()
            },
        ]);
        if let Some(tc) = truth {
            let pairs = (tc.runs * tc.horizon * tc.ders).max(1) as f64;
            match tc.rows.get(i) {
                Some(t) => f.extend([
                    tc.kind.name().to_string(),
                    format!("{}", t.linear.mean),
                    format!("{}", t.linear.lo),
                    format!("{}", t.linear.hi),
                    format!("{}", t.truth.mean),
                    format!("{}", t.truth.lo),
                    format!("{}", t.truth.hi),
                    format!("{}", t.linear_gain_vs_baseline.mean),
                    format!("{}", t.truth_gain_vs_baseline.mean),
                    format!("{}", t.truth_gain_vs_baseline.lo),
                    format!("{}", t.truth_gain_vs_baseline.hi),
                    format!("{}", t.linear_saturated as f64 / pairs),
                    format!("{}", t.truth_saturated as f64 / pairs),
                    (t.runs - t.failed).to_string(),
                ]),
                None => f.extend(std::iter::repeat_n(String::new(), 14)),
            }
        }
        if references {
            let share = |s: &Share| match s {
                Share::Of(e) => [
                    format!("{}", e.mean),
                    format!("{}", e.lo),
                    format!("{}", e.hi),
                ],
                _ => [String::new(), String::new(), String::new()],
            };
            f.push(reference.map_or(String::new(), |r| r.label().to_string()));
            f.extend(share(&r.share_of_reachable));
            if let Some(tc) = truth {
                let t = tc.rows.get(i);
                let lin = t.map_or(Share::NoReference, |t| t.linear_share);
                let tru = t.map_or(Share::NoReference, |t| t.truth_share);
                f.push(share(&lin)[0].clone());
                f.extend(share(&tru));
            }
        }
        if let Some(tc) = day {
            let row = tc.rows.get(i);
            let solved = row.map_or(0, |t| t.runs - t.failed);
            for (u, n) in [
                (
                    row.and_then(|t| t.linear_utility.as_ref()),
                    row.map_or(0, |t| t.runs),
                ),
                (row.and_then(|t| t.truth_utility.as_ref()), solved),
            ] {
                match u {
                    Some(u) => f.extend(truth::utility_values(u, n).map(|v| format!("{v}"))),
                    None => f.extend(std::iter::repeat_n(
                        String::new(),
                        truth::UTILITY_KEYS.len(),
                    )),
                }
            }
        }
        out.push_str(&f.join(","));
        out.push('\n');
    }
    out
}

/// The `check` summary as JSON.
pub fn check_json(s: &Scenario) -> Value {
    let mut o = check_json_base(s);
    // The target is named where it is not the operating point of a scenario
    // without a day (whose output stays what it always was).
    if let Some(f) = s.feeder.as_ref().filter(|f| stated_target(f)) {
        o["feeder"]["v_ref"] = v_ref_json(&f.v_ref);
    }
    if let Some(p) = &s.phased {
        o["three_phase"] = three_phase::check_json(p);
    }
    o
}

/// Whether `check` names the regulation target: a reference voltage, or a
/// day (whose default target is 1.0 p.u., so either is worth saying).
fn stated_target(f: &crate::feeder::FeederInfo) -> bool {
    f.v_ref.reference().is_some() || f.day.as_ref().is_some_and(|d| !d.is_flat())
}

fn check_json_base(s: &Scenario) -> Value {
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
        "truth": s.truth.name(),
        "feeder": s.feeder.as_ref().map(|f| json!({
            "matpower": f.path.display().to_string(),
            "case_name": f.case_name,
            "buses": f.feeder.n_buses(),
            "ders": f.spec.der_buses.iter().zip(&f.der_q_limits_mvar).map(|(b, l)| json!({
                "bus": b, "q_min_mvar": l.0, "q_max_mvar": l.1,
            })).collect::<Vec<_>>(),
        })),
    })
}

/// `v_ref` as `check --json` gives it: `"operating-point"`, one number
/// when every bus has the same, else one per non-slack bus.
fn v_ref_json(v: &crate::feeder::VoltageTarget) -> Value {
    match v.reference() {
        None => json!("operating-point"),
        Some(v) if v.iter().all(|x| *x == v[0]) => json!(v[0]),
        Some(v) => json!(v),
    }
}

/// What a zero state means, as `check` prints it.
fn v_ref_text(v: &crate::feeder::VoltageTarget) -> String {
    match v.reference() {
        None => "the case's operating point (v_ref = \"operating-point\")".into(),
        Some(v) if v.iter().all(|x| *x == v[0]) => format!("v_ref = {} p.u. at every bus", v[0]),
        Some(v) => {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            format!("v_ref per bus, {lo}–{hi} p.u.")
        }
    }
}

/// The plant a scenario's closed loop runs on, as `check` prints it.
fn plant_text(s: &Scenario) -> String {
    let truth = match s.truth {
        crate::scenario::TruthKind::Linear => "linear (the model itself)",
        crate::scenario::TruthKind::Ac => "ac (the AC power flow of the feeder)",
    };
    if let Some(p) = &s.phased {
        let truth = match s.truth {
            crate::scenario::TruthKind::Linear => truth,
            crate::scenario::TruthKind::Ac => "ac (the three-phase power flow of the feeder)",
        };
        return format!(
            "  plant: {truth}; three-phase feeder {} ({} nodes), DER limits below\n",
            p.path.display(),
            p.network().nodes.len()
        );
    }
    let Some(f) = &s.feeder else {
        return format!("  plant: {truth}; no feeder, no DER limits\n");
    };
    let ders: Vec<String> = f
        .spec
        .der_buses
        .iter()
        .zip(&f.der_q_limits_mvar)
        .map(|(b, l)| format!("{b} [{}, {}]", l.0, l.1))
        .collect();
    format!(
        "  plant: {truth}; feeder {} ({} buses{}), DERs at bus [q_min, q_max] MVAr: {}\n{}{}",
        f.path.display(),
        f.feeder.n_buses(),
        f.case_name
            .as_ref()
            .map_or(String::new(), |n| format!(", case {n}")),
        ders.join(", "),
        // A flat day is no day (the plant drops it): nothing to say.
        f.day
            .as_ref()
            .filter(|d| !d.is_flat())
            .map_or(String::new(), |d| day_text(f, d)),
        if stated_target(f) {
            format!("  regulated toward {}\n", v_ref_text(&f.v_ref))
        } else {
            String::new()
        }
    )
}

/// A day's lines of `check`: the profile's rows, the PV placed and the
/// inverters whose reactive headroom `√(S² − P²)` the PV narrows (their
/// `[q_min, q_max]` above is `±S`, the night's), with the least headroom.
fn day_text(f: &crate::feeder::FeederInfo, d: &crate::feeder::Day) -> String {
    let minutes = d.slot_hours * 60.0;
    let mut out = format!(
        "  day: {} rows {}..{} ({} slots of {} min)\n",
        d.source,
        d.start,
        d.start + d.slots,
        d.slots,
        toml_number(minutes)
    );
    if !d.pv_sites.is_empty() {
        let sites: Vec<String> = d
            .pv_sites
            .iter()
            .map(|p| format!("{} {} MW", p.bus, toml_number(p.mw)))
            .collect();
        out.push_str(&format!("  PV at bus: {}\n", sites.join(", ")));
    }
    let base = f.feeder.base_mva;
    let rated: Vec<String> = f
        .spec
        .der_buses
        .iter()
        .enumerate()
        .filter_map(|(j, b)| {
            let s = d.rating_pu(j)?;
            let (k, least) = (0..d.slots)
                .map(|k| (k, d.q_headroom_pu(k, j).unwrap_or(s)))
                .fold((0, f64::INFINITY), |m, x| if x.1 < m.1 { x } else { m });
            Some(format!(
                "{b} S = {} MVA (least ±{:.3} MVAr, slot {})",
                toml_number(s * base),
                least * base,
                k + 1
            ))
        })
        .collect();
    if !rated.is_empty() {
        out.push_str(&format!(
            "  inverters (reactive headroom √(S² − P²) narrowed by PV each slot): {}\n",
            rated.join(", ")
        ));
    }
    out
}

/// A number as the scenario file would write it (`15`, `0.5`).
fn toml_number(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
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
        s.compared_by_default().join(", "),
        s.baseline,
        s.runs,
        s.seed
    );
    let phased = s
        .phased
        .as_deref()
        .map_or(String::new(), three_phase::check_text);
    head + &plant_text(s) + &events + &phased
}

/// `ρ(A)`, computed as `s·ρ(A/s)` with `s = max |a_ij|` so that entries
/// whose squares overflow still give their radius; NaN if the eigenvalues
/// cannot be computed (never a silent 0).
fn spectral_radius(a: &nalgebra::DMatrix<f64>) -> f64 {
    let s = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if s == 0.0 {
        return 0.0;
    }
    if !s.is_finite() {
        return f64::NAN;
    }
    let norms: Vec<f64> = (a / s)
        .complex_eigenvalues()
        .iter()
        .map(|c| c.norm())
        .collect();
    if norms.iter().any(|v| !v.is_finite()) {
        return f64::NAN;
    }
    s * norms.into_iter().fold(0.0, f64::max)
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
