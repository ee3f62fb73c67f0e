//! A comparison under a plant ([`TruthCompare`]) as JSON and as text, for
//! `compare` and `report` to print beside the usual table.
//!
//! JSON keys ([`truth_json`]):
//!
//! | key | meaning |
//! |---|---|
//! | `truth` | `"linear"` or `"ac"` (`[simulation] truth`) |
//! | `runs`, `seed` | Monte Carlo runs per schedule and the seed |
//! | `paired_runs` | runs every schedule's power flow solved: the sample of the truth's means and gains |
//! | `ders` | per DER: `bus`, `q_min_mvar`, `q_max_mvar` (its reactive capability) |
//! | `exact_cost_label` | what `expected_cost` is: the linear model's exact `E[J]`, no limits |
//! | `schedulers[]` | per schedule, in the comparison's order (below) |
//! | `ranking_linear`, `ranking_truth` | scheduler labels from cheapest to dearest on each truth |
//! | `same_order` | the two rankings are identical (`null`, undefined, with fewer than 2 paired runs; `ranking_truth` is then empty) |
//! | `reversals[]` | pairs ordered differently: `cheaper_on_linear`, `cheaper_on_truth`, `significant` (both paired differences' 95 % CIs exclude 0) |
//! | `ranking_holds` | no significant reversal (`null`, undefined, with fewer than 2 paired runs) |
//! | `failed_runs` | runs whose power flow failed, all schedules together |
//!
//! Per scheduler: `scheduler`, `baseline`, `expected_cost` (exact `E[J]`,
//! linear model, no limits), `linear_mean_cost` and `linear_ci95` (linear
//! truth with the limits, all runs), `truth_mean_cost` and `truth_ci95`
//! (the scenario's truth, its converged runs), `linear_gain_vs_baseline_pct`
//! / `linear_gain_ci95` and `truth_gain_vs_baseline_pct` / `truth_gain_ci95`
//! (paired, percent; the truth's over the paired runs), `linear_saturated`
//! and `truth_saturated` ((slot, DER) pairs clipped) with
//! `…_saturated_fraction` (of `runs·K·m`), `converged_runs`, `failures[]`
//! (the first 1000 failed runs, in run order; `run` 1-based, `slot`
//! `1..=K` whose `Δx_slot` failed, 0 for `Δx_0`, `max_mismatch_pu`,
//! `worst_bus`, `sweeps`), and with timing
//! `truth_seconds`. A reference row has `reference` (`uncontrolled`,
//! `all-meters`; the rankings leave it out); when the comparison has an
//! all-meters row, every row has `linear_share_of_reachable_gain_pct` /
//! `linear_share_ci95` and `truth_share_of_reachable_gain_pct` /
//! `truth_share_ci95` (`null` where all-meters' gain over the baseline is
//! within the noise). Over a day (`[feeder] profile`) or toward a reference
//! voltage (`[feeder] v_ref`) also `day`: for
//! `linear` and `truth` each, what utilities count over the solved runs —
//! `outside_range_a` and `outside_range_a_fraction` ((bus, slot) pairs
//! outside ANSI C84.1 Range A, 0.95–1.05 p.u., of all pairs), `v_min_pu`,
//! `v_max_pu` (the extreme bus voltages), `reactive_mvarh_per_run` (the
//! energy `Σ |Q_DER|·Δt` of the DERs' reactive power, mean per run).

use crate::sim::day::UtilityCounts;
use crate::sim::experiment::{Share, TruthCompare};
use crate::sim::stats::Estimate;
use serde_json::{json, Value};

fn ci(e: &Estimate) -> Value {
    json!([e.lo, e.hi])
}

/// The names of [`utility_values`], as JSON keys and CSV columns.
pub(super) const UTILITY_KEYS: [&str; 5] = [
    "outside_range_a",
    "outside_range_a_fraction",
    "v_min_pu",
    "v_max_pu",
    "reactive_mvarh_per_run",
];

/// What utilities count on one truth over `runs` solved runs, in the order
/// of [`UTILITY_KEYS`].
pub(super) fn utility_values(u: &UtilityCounts, runs: usize) -> [f64; 5] {
    [
        u.outside as f64,
        u.outside as f64 / u.pairs.max(1) as f64,
        u.v_min,
        u.v_max,
        u.reactive_mvarh / runs.max(1) as f64,
    ]
}

/// The utility counts of one truth, `runs` solved runs.
pub(crate) fn utility_json(u: &UtilityCounts, runs: usize) -> Value {
    let mut o = serde_json::Map::new();
    for (k, v) in UTILITY_KEYS.iter().zip(utility_values(u, runs)) {
        // The count is an integer in the JSON, as before.
        o.insert(
            k.to_string(),
            if *k == "outside_range_a" {
                json!(u.outside)
            } else {
                json!(v)
            },
        );
    }
    Value::Object(o)
}

/// The comparison under the plant as a JSON object (keys in the module
/// documentation); `timing` adds the wall times, which are the only values
/// that differ between two runs of the same scenario and seed.
pub fn truth_json(tc: &TruthCompare, timing: bool) -> Value {
    let pairs = (tc.runs * tc.horizon * tc.ders).max(1) as f64;
    let label = |i: usize| tc.rows[i].scheduler.clone();
    let schedulers: Vec<Value> = tc
        .rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let mut o = json!({
                "scheduler": r.scheduler,
                "baseline": i == tc.baseline,
                "expected_cost": r.expected_cost,
                "linear_mean_cost": r.linear.mean,
                "linear_ci95": ci(&r.linear),
                "truth_mean_cost": r.truth.mean,
                "truth_ci95": ci(&r.truth),
                "linear_gain_vs_baseline_pct": r.linear_gain_vs_baseline.mean,
                "linear_gain_ci95": ci(&r.linear_gain_vs_baseline),
                "truth_gain_vs_baseline_pct": r.truth_gain_vs_baseline.mean,
                "truth_gain_ci95": ci(&r.truth_gain_vs_baseline),
                "linear_saturated": r.linear_saturated,
                "linear_saturated_fraction": r.linear_saturated as f64 / pairs,
                "truth_saturated": r.truth_saturated,
                "truth_saturated_fraction": r.truth_saturated as f64 / pairs,
                "converged_runs": r.runs - r.failed,
                "failures": r.failures.iter().map(|f| json!({
                    "run": f.run + 1,
                    "slot": f.slot,
                    "max_mismatch_pu": f.report.max_mismatch_pu,
                    "worst_bus": f.report.worst_bus,
                    "sweeps": f.report.sweeps,
                })).collect::<Vec<_>>(),
            });
            if let Some(reference) = r.reference {
                o["reference"] = json!(reference.label());
            }
            if let Value::Object(map) = &mut o {
                super::share_json(map, "linear_", &r.linear_share);
                super::share_json(map, "truth_", &r.truth_share);
            }
            if let (Some(lin), Some(tru)) = (&r.linear_utility, &r.truth_utility) {
                o["day"] = json!({
                    "linear": utility_json(lin, r.runs),
                    "truth": utility_json(tru, r.runs - r.failed),
                });
            }
            if timing {
                o["truth_seconds"] = json!(r.truth_seconds);
            }
            o
        })
        .collect();
    json!({
        "truth": tc.kind.name(),
        "runs": tc.runs,
        "seed": tc.seed,
        "paired_runs": tc.paired_runs,
        "ders": if tc.der_nodes.is_empty() {
            tc.der_buses.iter().zip(&tc.limits_mvar).map(|(b, l)| json!({
                "bus": b, "q_min_mvar": l.0, "q_max_mvar": l.1,
            })).collect::<Vec<_>>()
        } else {
            tc.der_nodes.iter().zip(&tc.limits_mvar).map(|(n, l)| json!({
                "node": n, "q_min_mvar": l.0, "q_max_mvar": l.1,
            })).collect::<Vec<_>>()
        },
        "exact_cost_label": "exact E[J] of the linear model without DER limits",
        "schedulers": schedulers,
        "ranking_linear": tc.ranking_linear.iter().map(|&i| label(i)).collect::<Vec<_>>(),
        "ranking_truth": tc.ranking_truth.iter().map(|&i| label(i)).collect::<Vec<_>>(),
        "same_order": tc.same_order,
        "reversals": tc.reversals.iter().map(|&(a, b, sig)| json!({
            "cheaper_on_linear": label(a),
            "cheaper_on_truth": label(b),
            "significant": sig,
        })).collect::<Vec<_>>(),
        "ranking_holds": tc.ranking_holds,
        "failed_runs": tc.failure_count(),
    })
}

/// Failures the text lists per schedule before "and N more".
const LISTED_FAILURES: usize = 5;

/// The comparison under the plant as text: one line per schedule (linear and
/// truth cost with CIs, gains, saturation), the power-flow failures, and
/// whether the ranking holds.
pub fn truth_table(tc: &TruthCompare) -> String {
    let pairs = (tc.runs * tc.horizon * tc.ders).max(1) as f64;
    let truth = tc.kind.name();
    let mut out = String::new();
    let names: Vec<String> = if tc.der_nodes.is_empty() {
        tc.der_buses.iter().map(|b| b.to_string()).collect()
    } else {
        tc.der_nodes.clone()
    };
    let limits: Vec<String> = names
        .iter()
        .zip(&tc.limits_mvar)
        .map(|(b, l)| format!("{b}: [{}, {}]", fmt_mvar(l.0), fmt_mvar(l.1)))
        .collect();
    out.push_str(&format!(
        "plant: {truth} truth, DER limits (MVAr) {}; {}, seed {}, {} paired\n",
        limits.join(", "),
        crate::util::text::counted(tc.runs as u64, "run"),
        tc.seed,
        tc.paired_runs
    ));
    // One set of columns per truth: on the linear truth (DER limits only)
    // the model's world and the plant's are the same columns.
    let two = tc.kind != crate::scenario::TruthKind::Linear;
    let mut head: Vec<String> = vec!["scheduler".into(), "E[J] linear model".into()];
    head.extend(["J linear".into(), "95% CI".into()]);
    if two {
        head.extend([format!("J {truth}"), "95% CI".into()]);
    }
    head.push("gain linear".into());
    if two {
        head.push(format!("gain {truth}"));
    }
    head.push("saturated linear".into());
    if two {
        head.push(format!("saturated {truth}"));
    }
    head.push("failed runs".into());
    let shares = tc.rows.iter().any(|r| r.linear_share != Share::NoReference);
    if shares {
        head.push("share linear".into());
        if two {
            head.push(format!("share {truth}"));
        }
    }
    let mut table: Vec<Vec<String>> = vec![head];
    for (i, r) in tc.rows.iter().enumerate() {
        let mut line = vec![
            format!(
                "{}{}",
                r.scheduler,
                if i == tc.baseline {
                    " (baseline)"
                } else if r.reference.is_some() {
                    " (reference)"
                } else {
                    ""
                }
            ),
            r.expected_cost.map_or("—".into(), |c| format!("{c:.4}")),
            format!("{:.4}", r.linear.mean),
            format!("[{:.4}, {:.4}]", r.linear.lo, r.linear.hi),
        ];
        // Without a solved run there is no mean to print, not a NaN.
        let none = "n/a (no run solved)".to_string();
        if two {
            line.extend(if r.truth.mean.is_finite() {
                [
                    format!("{:.4}", r.truth.mean),
                    format!("[{:.4}, {:.4}]", r.truth.lo, r.truth.hi),
                ]
            } else {
                [none.clone(), "—".into()]
            });
        }
        line.push(format!("{:+.2} %", r.linear_gain_vs_baseline.mean));
        if two {
            line.push(if r.truth_gain_vs_baseline.mean.is_finite() {
                format!("{:+.2} %", r.truth_gain_vs_baseline.mean)
            } else {
                "—".into()
            });
        }
        line.push(format!(
            "{:.2} %",
            100.0 * r.linear_saturated as f64 / pairs
        ));
        if two {
            line.push(format!("{:.2} %", 100.0 * r.truth_saturated as f64 / pairs));
        }
        line.push(format!("{}", r.failed));
        if shares {
            line.push(super::share_text(&r.linear_share));
            if two {
                line.push(super::share_text(&r.truth_share));
            }
        }
        table.push(line);
    }
    let widths: Vec<usize> = (0..table[0].len())
        .map(|c| {
            table
                .iter()
                .map(|r| r[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    for row in &table {
        let cells: Vec<String> = row
            .iter()
            .zip(&widths)
            .map(|(cell, w)| format!("{cell:<w$}"))
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
    }
    for r in &tc.rows {
        for f in r.failures.iter().take(LISTED_FAILURES) {
            out.push_str(&format!(
                "{}: power flow failed in run {} at slot {} (largest mismatch {:.3e} p.u. at bus {} after {} sweeps); the run is left out of the {truth} cost\n",
                r.scheduler,
                f.run + 1,
                f.slot,
                f.report.max_mismatch_pu,
                f.report.worst_bus,
                f.report.sweeps
            ));
        }
        if r.failed > LISTED_FAILURES.min(r.failures.len()) {
            out.push_str(&format!(
                "{}: and {} more failed runs\n",
                r.scheduler,
                r.failed - LISTED_FAILURES.min(r.failures.len())
            ));
        }
    }
    if tc.rows.iter().any(|r| r.truth_utility.is_some()) {
        let mut table = vec![vec!["scheduler".to_string()]];
        for t in ["linear", truth] {
            table[0].extend([
                format!("outside A {t}"),
                format!("V min {t}"),
                format!("V max {t}"),
                format!("MVArh/run {t}"),
            ]);
        }
        for r in &tc.rows {
            let (Some(lin), Some(tru)) = (&r.linear_utility, &r.truth_utility) else {
                continue;
            };
            let mut line = vec![r.scheduler.clone()];
            for (u, runs) in [(lin, r.runs), (tru, r.runs - r.failed)] {
                line.extend([
                    format!("{:.2} %", 100.0 * u.outside as f64 / u.pairs.max(1) as f64),
                    format!("{:.4}", u.v_min),
                    format!("{:.4}", u.v_max),
                    format!("{:.3}", u.reactive_mvarh / runs.max(1) as f64),
                ]);
            }
            table.push(line);
        }
        out.push_str(&format!(
            "over the {}, what utilities count: (bus, slot) pairs outside ANSI C84.1 Range A \
             (0.95–1.05 p.u.), extreme bus voltages (p.u.), DER reactive energy\n",
            if tc.day { "day" } else { "horizon" }
        ));
        out.push_str(&super::align_columns(&table, &[0]));
    }
    let names = |order: &[usize]| -> String {
        order
            .iter()
            .map(|&i| tc.rows[i].scheduler.as_str())
            .collect::<Vec<_>>()
            .join(" < ")
    };
    let verdict = match (tc.same_order, tc.ranking_holds) {
        (None, _) | (_, None) => format!(
            "undefined ({} paired run{}: a ranking on the {truth} truth needs at least {})",
            tc.paired_runs,
            if tc.paired_runs == 1 { "" } else { "s" },
            crate::sim::experiment::MIN_PAIRED_RUNS
        ),
        (Some(true), _) => "holds (same order)".to_string(),
        (_, Some(true)) => "holds (the swapped pairs differ within the noise)".to_string(),
        _ => {
            let broken: Vec<String> = tc
                .reversals
                .iter()
                .filter(|r| r.2)
                .map(|&(a, b, _)| {
                    format!(
                        "{} beats {} on the linear truth, loses on the {truth} truth",
                        tc.rows[a].scheduler, tc.rows[b].scheduler
                    )
                })
                .collect();
            format!("BROKEN: {}", broken.join("; "))
        }
    };
    out.push_str(&format!(
        "ranking: linear {} | {truth} {}: {verdict}\n",
        names(&tc.ranking_linear),
        if tc.ranking_truth.is_empty() {
            "—".to_string()
        } else {
            names(&tc.ranking_truth)
        },
    ));
    out.push_str(&if two {
        format!(
            "E[J] linear model: exact, the linear model without DER limits; J linear / J {truth}: \
             Monte Carlo with the limits\n"
        )
    } else {
        "E[J] linear model: exact, the linear model without DER limits; J linear: Monte Carlo \
         with the limits\n"
            .to_string()
    });
    out
}

fn fmt_mvar(v: f64) -> String {
    if v.is_infinite() {
        if v > 0.0 { "∞" } else { "−∞" }.to_string()
    } else {
        format!("{v}")
    }
}
