//! The sweep's JSON document: per point and scheduler the compare rows, assembled in grid order,
//! merged from shards, and written as JSON, CSV, a text table or the plot's cost lines.

use super::*;

pub(super) fn grid_values(sets: &[SetSpec], mut p: usize) -> Vec<Num> {
    let mut out = vec![Num::Int(0); sets.len()];
    for (k, s) in sets.iter().enumerate().rev() {
        out[k] = s.values[p % s.values.len()];
        p /= s.values.len();
    }
    out
}

pub(super) fn point_label(sets: &[SetSpec], values: &[Num]) -> String {
    sets.iter()
        .zip(values)
        .map(|(s, v)| format!("{}={}", s.path, v.text()))
        .collect::<Vec<_>>()
        .join(" ")
}

pub(super) fn sets_json(sets: &[SetSpec]) -> Value {
    Value::from(
        sets.iter()
            .map(|s| json!({"path": s.path, "values": s.values.iter().map(|v| v.json()).collect::<Vec<_>>()}))
            .collect::<Vec<_>>(),
    )
}

/// Header keys in their fixed order (shared by a sweep and a merge, so both
/// print the same bytes whatever the JSON map's ordering).
pub(super) const HEADER_KEYS: [&str; 12] = [
    "gridpoll_sweep",
    "version",
    "fingerprint",
    "scenario",
    "sets",
    "schedulers",
    "baseline",
    "runs",
    "seed",
    "max_nodes",
    "time_limit",
    "points_total",
];

pub(super) fn assemble(
    header: &Map<String, Value>,
    shard: Option<(usize, usize)>,
    interrupted: bool,
    points: Vec<Value>,
) -> Value {
    let mut d = Map::new();
    for k in HEADER_KEYS {
        if let Some(v) = header.get(k) {
            d.insert(k.into(), v.clone());
        }
    }
    d.insert(
        "shard".into(),
        shard.map_or(Value::Null, |(i, n)| json!({"index": i, "count": n})),
    );
    d.insert("interrupted".into(), json!(interrupted));
    d.insert("points_done".into(), json!(points.len()));
    d.insert("points".into(), Value::from(points));
    Value::Object(d)
}

/// Joins shard documents into the document of the unsharded sweep. `files`
/// name the documents in messages.
pub fn merge(docs: &[(String, Value)]) -> Result<Value, String> {
    let (first_file, first) = docs.first().ok_or("gridpoll merge: no shard files given")?;
    let mut seen: Vec<Option<&str>> = Vec::new();
    let mut count = 0;
    let mut points: Vec<Value> = Vec::new();
    for (file, d) in docs {
        if d["gridpoll_sweep"] != json!(FORMAT) {
            return Err(format!(
                "{file}: not a gridpoll sweep output (no \"gridpoll_sweep\": {FORMAT})"
            ));
        }
        if d["fingerprint"] != first["fingerprint"] {
            return Err(format!(
                "{file}: from a different sweep than {first_file} (fingerprint {} vs {}): shards must share the scenario, --set, --schedulers, --runs and gridpoll version",
                d["fingerprint"], first["fingerprint"]
            ));
        }
        let (Some(i), Some(n)) = (d["shard"]["index"].as_u64(), d["shard"]["count"].as_u64())
        else {
            return Err(format!(
                "{file}: not a shard (it was run without --shard); nothing to merge"
            ));
        };
        let (i, n) = (i as usize, n as usize);
        if seen.is_empty() {
            count = n;
            seen = vec![None; n];
        }
        if n != count || i == 0 || i > n {
            return Err(format!(
                "{file}: shard {i}/{n} does not belong with {first_file}'s {count} shards"
            ));
        }
        if let Some(other) = seen[i - 1] {
            return Err(format!("{file}: duplicate shard {i}/{n} (also {other})"));
        }
        seen[i - 1] = Some(file.as_str());
        if d["interrupted"] == json!(true) {
            return Err(format!(
                "{file}: shard {i}/{n} was interrupted after {} points; finish it: run its command again with --resume",
                d["points_done"]
            ));
        }
        points.extend(d["points"].as_array().cloned().unwrap_or_default());
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| format!("{}/{count}", i + 1))
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "gridpoll merge: missing shard(s) {}",
            missing.join(", ")
        ));
    }
    points.sort_by_key(|p| p["index"].as_u64().unwrap_or(u64::MAX));
    let total = first["points_total"].as_u64().unwrap_or(0) as usize;
    let ok = points.len() == total
        && points
            .iter()
            .enumerate()
            .all(|(k, p)| p["index"].as_u64() == Some(k as u64));
    if !ok {
        return Err(format!(
            "gridpoll merge: the shards hold {} points, the sweep has {total}; a shard file was edited or truncated",
            points.len()
        ));
    }
    let header = first.as_object().cloned().unwrap_or_default();
    Ok(assemble(&header, None, false, points))
}

pub(super) fn csv_field(v: &Value) -> String {
    let s = match v {
        Value::Null => String::new(),
        Value::String(s) => s.clone(),
        Value::Array(a) => a.iter().map(csv_field).collect::<Vec<_>>().join(" "),
        other => other.to_string(),
    };
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

/// One CSV row per point and scheduler; a column per swept path.
pub fn csv_text(doc: &Value) -> String {
    let paths: Vec<String> = doc["sets"]
        .as_array()
        .map(|a| a.iter().map(|s| csv_field(&s["path"])).collect())
        .unwrap_or_default();
    let mut out = String::from("point,");
    for p in &paths {
        out.push_str(p);
        out.push(',');
    }
    out.push_str(
        "scheduler,label,baseline,status,trace_cost,objective_cost,mean_cost,cost_ci95_lo,cost_ci95_hi,\
         expected_cost,gain_vs_baseline_pct,gain_ci95_lo,gain_ci95_hi,exact_gain_vs_baseline_pct,\
         lower_bound,gap_pct,objective,runs,seed,allocation,sequence,refusal",
    );
    // A sweep on the AC truth adds the plant's numbers of every row.
    let ac = doc["points"]
        .as_array()
        .into_iter()
        .flatten()
        .any(|p| p.get("ac").is_some());
    if ac {
        out.push_str(
            ",ac_mean_cost,ac_cost_ci95_lo,ac_cost_ci95_hi,ac_gain_vs_baseline_pct,\
             ac_gain_ci95_lo,ac_gain_ci95_hi,ac_saturated_fraction,ac_converged_runs",
        );
    }
    out.push('\n');
    for p in doc["points"].as_array().into_iter().flatten() {
        for r in p["rows"].as_array().into_iter().flatten() {
            let mut f = vec![csv_field(&p["index"])];
            f.extend(p["values"].as_array().into_iter().flatten().map(csv_field));
            for k in [
                "scheduler",
                "label",
                "baseline",
                "status",
                "trace_cost",
                "objective_cost",
                "mean_cost",
            ] {
                f.push(csv_field(&r[k]));
            }
            f.push(csv_field(&r["cost_ci95"][0]));
            f.push(csv_field(&r["cost_ci95"][1]));
            for k in ["expected_cost", "gain_vs_baseline_pct"] {
                f.push(csv_field(&r[k]));
            }
            f.push(csv_field(&r["gain_ci95"][0]));
            f.push(csv_field(&r["gain_ci95"][1]));
            for k in ["exact_gain_vs_baseline_pct", "lower_bound", "gap_pct"] {
                f.push(csv_field(&r[k]));
            }
            for k in ["objective", "runs", "seed"] {
                f.push(csv_field(&p[k]));
            }
            for k in ["allocation", "sequence", "refusal"] {
                f.push(csv_field(&r[k]));
            }
            if ac {
                let a = &r["ac"];
                f.push(csv_field(&a["mean_cost"]));
                f.push(csv_field(&a["cost_ci95"][0]));
                f.push(csv_field(&a["cost_ci95"][1]));
                f.push(csv_field(&a["gain_vs_baseline_pct"]));
                f.push(csv_field(&a["gain_ci95"][0]));
                f.push(csv_field(&a["gain_ci95"][1]));
                f.push(csv_field(&a["saturated_fraction"]));
                f.push(csv_field(&a["converged_runs"]));
            }
            out.push_str(&f.join(","));
            out.push('\n');
        }
    }
    out
}

/// A short aligned table for the terminal.
pub fn table_text(doc: &Value) -> String {
    let points: Vec<&Value> = doc["points"].as_array().into_iter().flatten().collect();
    let all_rows = || {
        points
            .iter()
            .flat_map(|p| p["rows"].as_array().into_iter().flatten())
    };
    // The bound and gap columns appear when a relaxed or optimal row proved
    // a bound, the plant's when the sweep ran on the AC truth.
    let bounded = all_rows().any(|r| r["lower_bound"].is_number());
    let ac = points.iter().any(|p| p.get("ac").is_some());
    let mut head: Vec<String> = [
        "point",
        "scheduler",
        "Σ trace(P)",
        "mean J",
        "95% CI",
        "E[J] exact",
        "gain",
    ]
    .map(String::from)
    .to_vec();
    if ac {
        head[3] = "mean J linear".into();
        head[6] = "gain linear".into();
        head.extend(["mean J ac".into(), "95% CI".into(), "gain ac".into()]);
    }
    if bounded {
        head.extend(["lower bound".into(), "gap".into()]);
    }
    head.push("note".into());
    let note = head.len() - 1;
    let mut rows = vec![head];
    let f = |v: &Value, d: usize| v.as_f64().map_or("-".to_string(), |x| format!("{x:.d$}"));
    let ci = |v: &Value| {
        if v.is_array() {
            format!("[{}, {}]", f(&v[0], 2), f(&v[1], 2))
        } else {
            "-".into()
        }
    };
    let pct = |v: &Value| v.as_f64().map_or("-".into(), |g| format!("{g:+.2} %"));
    for p in &points {
        for r in p["rows"].as_array().into_iter().flatten() {
            let mut line = vec![
                p["label"].as_str().unwrap_or("").to_string(),
                r["label"]
                    .as_str()
                    .or(r["scheduler"].as_str())
                    .unwrap_or("")
                    .to_string(),
                f(&r["trace_cost"], 4),
                f(&r["mean_cost"], 2),
                ci(&r["cost_ci95"]),
                f(&r["expected_cost"], 2),
                pct(&r["gain_vs_baseline_pct"]),
            ];
            if ac {
                let a = &r["ac"];
                line.extend([
                    f(&a["mean_cost"], 2),
                    ci(&a["cost_ci95"]),
                    pct(&a["gain_vs_baseline_pct"]),
                ]);
            }
            if bounded {
                line.extend([
                    f(&r["lower_bound"], 4),
                    r["gap_pct"]
                        .as_f64()
                        .map_or("-".into(), |g| format!("{g:.2} %")),
                ]);
            }
            line.push(r["refusal"].as_str().unwrap_or("").to_string());
            rows.push(line);
        }
    }
    report::align_columns(&rows, &[0, 1, note])
}

/// One line of cost against the first swept path.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CostLine {
    /// Scheduler as requested (plus the other swept paths' values, if any).
    pub label: String,
    /// Values of the first swept path.
    pub x: Vec<f64>,
    /// Monte Carlo mean cost and its 95 % CI (NaN where refused).
    pub mean: Vec<f64>,
    /// Lower end of the CI.
    pub lo: Vec<f64>,
    /// Upper end of the CI.
    pub hi: Vec<f64>,
    /// Exact expected cost.
    pub expected: Vec<f64>,
}

/// The cost-vs-parameter lines of a sweep document (for the plot and the
/// recording): one per scheduler and combination of the other swept paths,
/// x = the first path's value; refused points are NaN (gaps).
pub fn cost_lines(doc: &Value) -> Vec<CostLine> {
    let sets = doc["sets"].as_array().cloned().unwrap_or_default();
    let mut lines: Vec<CostLine> = Vec::new();
    for p in doc["points"].as_array().into_iter().flatten() {
        let vals = p["values"].as_array().cloned().unwrap_or_default();
        let x = vals.first().and_then(Value::as_f64).unwrap_or(f64::NAN);
        let rest: Vec<String> = (1..sets.len())
            .map(|k| {
                format!(
                    "{}={}",
                    sets[k]["path"].as_str().unwrap_or(""),
                    vals.get(k).map(|v| v.to_string()).unwrap_or_default()
                )
            })
            .collect();
        for r in p["rows"].as_array().into_iter().flatten() {
            let mut label = r["scheduler"].as_str().unwrap_or("").to_string();
            if !rest.is_empty() {
                label = format!("{label}, {}", rest.join(", "));
            }
            let idx = match lines.iter().position(|l| l.label == label) {
                Some(i) => i,
                None => {
                    lines.push(CostLine {
                        label,
                        ..Default::default()
                    });
                    lines.len() - 1
                }
            };
            let num = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
            let l = &mut lines[idx];
            l.x.push(x);
            l.mean.push(num(&r["mean_cost"]));
            l.lo.push(num(&r["cost_ci95"][0]));
            l.hi.push(num(&r["cost_ci95"][1]));
            l.expected.push(num(&r["expected_cost"]));
        }
    }
    lines
}
