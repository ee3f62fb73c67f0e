//! Parameter sweeps: the `compare` experiment repeated over a grid of scenario
//! values, with deterministic shards that `merge` joins back.
//!
//! A sweep is `SCENARIO` plus one or more `--set PATH=v1,v2,…`. `PATH`
//! addresses the TOML document as written: dotted keys and **0-based**
//! indices, the same spelling the scenario errors use (`schedule.window`,
//! `sensors[2].R[0][0]` = sensor 3's noise variance, `simulation.seed`,
//! `events[0].p`). A value is a number or a range `lo:hi:step` (inclusive of
//! `hi`). Several `--set` form the cartesian grid, the first varying slowest.
//!
//! Every point is the scenario document with its values substituted,
//! re-serialised and validated by [`Scenario::parse`] exactly like a file, so a
//! bad value is reported as `FILE [PATH=v]: field: message` before anything
//! runs. Each point then plans every scheduler and runs the Monte Carlo with
//! the point's own seed (common random numbers across schedulers, so gains are
//! paired), the exact expected cost and the paired/exact gains against the
//! baseline; a scheduler that refuses a point (a tree too large, an objective
//! it does not support) leaves its reason in its row and the sweep goes on.
//!
//! Results are one JSON document ([`SweepRun::document`]); the CSV, the plot
//! and the recording are all derived from that document, so a merged set of
//! shards produces the same bytes as the unsharded sweep. No wall times are
//! stored: the same inputs give byte-identical output for any thread count.
//! (`--time-limit` is the exception by nature: where it stops a search
//! depends on the machine.)
//!
//! Shard `I/N` (1-based, as Slurm array ids and GNU parallel's `{#}` are) runs
//! the points whose index `p` has `p mod N = I − 1`: interleaved, so expensive
//! corners of a grid spread over the shards. Every shard stores the sweep's
//! fingerprint (a hash of the gridpoll version, the scenario text, the grid,
//! the schedulers, runs, seed and search limits); [`merge`] refuses shards of
//! different sweeps, duplicates, gaps and interrupted shards.
//!
//! Every finished point is also appended to a crash journal
//! ([`journal`], `FILE.journal` next to the first output), so a sweep or
//! shard killed outright continues with `--resume` where it stopped, and
//! gives the same bytes as if it had never been killed.

pub mod journal;

use crate::experiment;
use crate::report;
use crate::scenario::{one_line, Scenario};
use crate::schedule::{self, SchedulerOptions};
use crate::simulate::SimConfig;
use crate::stats;
use serde_json::{json, Map, Value};

/// Version of the JSON document layout (`gridpoll_sweep` key).
pub const FORMAT: u64 = 1;

/// Most points a sweep may have (a typo like `0:1e9:1` should not allocate).
pub const MAX_POINTS: usize = 1_000_000;

/// A value of a swept field, kept as the user typed it (integer or float).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Num {
    /// An integer (`3`).
    Int(i64),
    /// A float (`0.5`).
    Float(f64),
}

impl Num {
    fn json(self) -> Value {
        match self {
            Num::Int(i) => json!(i),
            Num::Float(f) => json!(f),
        }
    }
    fn text(self) -> String {
        match self {
            Num::Int(i) => i.to_string(),
            Num::Float(f) => format!("{f}"),
        }
    }
    fn as_f64(self) -> f64 {
        match self {
            Num::Int(i) => i as f64,
            Num::Float(f) => f,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Seg {
    Key(String),
    Index(usize),
}

/// One `--set PATH=v1,v2,…`.
#[derive(Clone, Debug, PartialEq)]
pub struct SetSpec {
    /// The path as written.
    pub path: String,
    segs: Vec<Seg>,
    /// The values, in order.
    pub values: Vec<Num>,
}

/// Parses `PATH=v1,v2,…` (values may be `lo:hi:step` ranges).
pub fn parse_set(arg: &str) -> Result<SetSpec, String> {
    let (path, list) = arg.split_once('=').ok_or_else(|| {
        format!(
            "--set {}: expected PATH=v1,v2,… (e.g. schedule.window=1:8:1)",
            one_line(arg)
        )
    })?;
    let path = path.trim().to_string();
    let named = one_line(&path);
    let segs = parse_path(&path).map_err(|m| format!("--set {named}: {m}"))?;
    let mut values = Vec::new();
    for item in list.split(',') {
        let item = item.trim();
        if item.is_empty() {
            return Err(format!(
                "--set {named}: empty value in '{}'",
                one_line(list)
            ));
        }
        if item.contains(':') {
            values.extend(parse_range(item).map_err(|m| format!("--set {named}: {m}"))?);
        } else {
            values.push(parse_num(item).map_err(|m| format!("--set {named}: {m}"))?);
        }
        if values.len() > MAX_POINTS {
            return Err(format!("--set {named}: more than {MAX_POINTS} values"));
        }
    }
    Ok(SetSpec { path, segs, values })
}

fn parse_path(path: &str) -> Result<Vec<Seg>, String> {
    let mut segs = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if key.is_empty()
            || !key
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(format!(
                "'{}' is not a key (paths look like schedule.window or sensors[2].R[0][0])",
                one_line(part)
            ));
        }
        segs.push(Seg::Key(key.to_string()));
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .filter(|_| rest.starts_with('['))
                .ok_or_else(|| {
                    format!("'{}': malformed index (write name[0][1])", one_line(part))
                })?;
            let idx: usize = rest[1..close].parse().map_err(|_| {
                format!(
                    "'{}': index '{}' is not a number from 0",
                    one_line(part),
                    one_line(&rest[1..close])
                )
            })?;
            segs.push(Seg::Index(idx));
            rest = &rest[close + 1..];
        }
    }
    Ok(segs)
}

fn parse_num(s: &str) -> Result<Num, String> {
    if let Ok(i) = s.parse::<i64>() {
        return Ok(Num::Int(i));
    }
    match s.parse::<f64>() {
        Ok(f) if f.is_finite() => Ok(Num::Float(f)),
        _ => Err(format!("'{}' is not a finite number", one_line(s))),
    }
}

/// Decimals written after the point (None with an exponent: no rounding).
fn decimals(s: &str) -> Option<usize> {
    if s.contains(['e', 'E']) {
        return None;
    }
    Some(s.split_once('.').map_or(0, |(_, d)| d.len()))
}

fn parse_range(s: &str) -> Result<Vec<Num>, String> {
    let parts: Vec<&str> = s.split(':').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("range '{}' must be lo:hi:step", one_line(s)));
    }
    let (lo, hi, step) = (
        parse_num(parts[0])?,
        parse_num(parts[1])?,
        parse_num(parts[2])?,
    );
    let never = || {
        format!(
            "range '{}': step {} never reaches {}",
            one_line(s),
            step.text(),
            hi.text()
        )
    };
    let too_many = || format!("range '{}' has more than {MAX_POINTS} values", one_line(s));
    if let (Num::Int(l), Num::Int(h), Num::Int(st)) = (lo, hi, step) {
        // Exactly, in i128: in f64, 2^63 − 1000 and 2^63 − 1 are the same
        // number, and lo + i·step may overflow i64 on the way.
        let (l, h, st) = (i128::from(l), i128::from(h), i128::from(st));
        if st == 0 || (h - l) * st.signum() < 0 {
            return Err(never());
        }
        let count = (h - l) / st + 1;
        if count > MAX_POINTS as i128 {
            return Err(too_many());
        }
        // Every value lies between lo and hi, so it fits in an i64.
        return Ok((0..count)
            .map(|i| Num::Int(i64::try_from(l + i * st).expect("between lo and hi")))
            .collect());
    }
    let (l, h, st) = (lo.as_f64(), hi.as_f64(), step.as_f64());
    if st == 0.0 || (h - l) * st < 0.0 {
        return Err(never());
    }
    let count = ((h - l) / st + 1e-9).floor() + 1.0;
    if count > MAX_POINTS as f64 {
        return Err(too_many());
    }
    let count = count as usize;
    // lo + i·step, rounded to the decimals the user wrote, so 0:0.5:0.1 gives
    // 0.3 and not 0.30000000000000004.
    let dec = parts
        .iter()
        .map(|p| decimals(p))
        .try_fold(0, |a, d| d.map(|d| a.max(d)));
    Ok((0..count)
        .map(|i| {
            let v = l + i as f64 * st;
            Num::Float(match dec {
                Some(d) => format!("{v:.d$}").parse().unwrap_or(v),
                None => v,
            })
        })
        .collect())
}

/// The field `spec` addresses in `doc`, created (as `value`) if its last key
/// is missing; checks the path and that the field is a number.
fn assign(doc: &mut toml::Value, spec: &SetSpec, value: Num) -> Result<(), String> {
    let mut cur = doc;
    let mut prefix = String::new();
    let last = spec.segs.len() - 1;
    for (k, seg) in spec.segs.iter().enumerate() {
        match seg {
            Seg::Key(key) => {
                let here = if prefix.is_empty() {
                    key.clone()
                } else {
                    format!("{prefix}.{key}")
                };
                let table = cur
                    .as_table_mut()
                    .ok_or_else(|| format!("{prefix} is not a table, so it has no key {key}"))?;
                if !table.contains_key(key) {
                    if k == last {
                        // A key the file leaves at its default (schedule.window);
                        // an unknown one is rejected by the scenario parser.
                        table.insert(key.clone(), toml_num(value));
                        return Ok(());
                    }
                    if matches!(spec.segs[k + 1], Seg::Key(_)) {
                        table.insert(key.clone(), toml::Value::Table(Default::default()));
                    } else {
                        return Err(format!("no {here} in the scenario"));
                    }
                }
                cur = table.get_mut(key).expect("present");
                prefix = here;
            }
            Seg::Index(i) => {
                let arr = cur
                    .as_array_mut()
                    .ok_or_else(|| format!("{prefix} is not a list, so it has no entry [{i}]"))?;
                let len = arr.len();
                if *i >= len {
                    return Err(format!(
                        "no {prefix}[{i}] ({prefix} has {len} {}; paths count from 0)",
                        if len == 1 { "entry" } else { "entries" }
                    ));
                }
                cur = &mut arr[*i];
                prefix = format!("{prefix}[{i}]");
            }
        }
    }
    *cur = match (&*cur, value) {
        (toml::Value::Integer(_), Num::Int(_)) | (toml::Value::Float(_), Num::Float(_)) => {
            toml_num(value)
        }
        (toml::Value::Float(_), Num::Int(i)) => toml::Value::Float(i as f64),
        (toml::Value::Integer(_), Num::Float(f)) => {
            if f.fract() == 0.0 && f.abs() < 9.0e15 {
                toml::Value::Integer(f as i64)
            } else {
                return Err(format!("{prefix} is an integer; {f} is not"));
            }
        }
        (other, _) => {
            let what = match other {
                toml::Value::Array(_) => "a list (address one entry, e.g. R[0][0])",
                toml::Value::Table(_) => "a table",
                toml::Value::String(_) => "a string",
                toml::Value::Boolean(_) => "a boolean",
                _ => "not a number",
            };
            return Err(format!("{prefix} is {what}, not a number"));
        }
    };
    Ok(())
}

fn toml_num(v: Num) -> toml::Value {
    match v {
        Num::Int(i) => toml::Value::Integer(i),
        Num::Float(f) => toml::Value::Float(f),
    }
}

/// What to sweep and how to run each point.
#[derive(Clone, Debug)]
pub struct SweepSpec {
    /// The `--set` specs, in order (the first varies slowest).
    pub sets: Vec<SetSpec>,
    /// Strategies as named (default: the scenario's `schedule.compare`).
    pub schedulers: Option<Vec<String>>,
    /// Monte Carlo runs per point (default: each point's `simulation.runs`).
    pub runs: Option<usize>,
    /// Tree-node limit of exhaustive searches.
    pub max_nodes: u64,
    /// Wall-clock limit of searches that can stop early.
    pub time_limit: Option<f64>,
}

/// A validated sweep: every point parsed and checked.
pub struct Sweep {
    base: Scenario,
    spec: SweepSpec,
    schedulers: Vec<String>,
    points: Vec<(Vec<Num>, Scenario)>,
    fingerprint: String,
}

/// An input error of a sweep (exit code 2), or a failure while running (1).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// Bad `--set`, scheduler, shard or scenario value.
    #[error("{0}")]
    Input(String),
    /// Something failed while running a point.
    #[error("{0}")]
    Failed(String),
}

/// `I/N` with `1 ≤ I ≤ N`.
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let bad = || {
        format!(
            "--shard {}: expected I/N with 1 ≤ I ≤ N (e.g. 3/8)",
            one_line(s)
        )
    };
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if i == 0 || n == 0 || i > n {
        return Err(bad());
    }
    Ok((i, n))
}

/// FNV-1a, 64 bits: a stable, dependency-free fingerprint (it detects shards
/// of different sweeps; it is not meant to resist forgery).
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

impl Sweep {
    /// Resolves the grid against `base`, validates every point like a file and
    /// every scheduler name.
    pub fn new(base: Scenario, spec: SweepSpec) -> Result<Sweep, SweepError> {
        let input = SweepError::Input;
        if spec.sets.is_empty() {
            return Err(input(
                "gridpoll: sweep needs at least one --set PATH=v1,v2,…".into(),
            ));
        }
        for (i, a) in spec.sets.iter().enumerate() {
            if spec.sets[..i].iter().any(|b| b.path == a.path) {
                return Err(input(format!("gridpoll: --set {} is given twice", a.path)));
            }
        }
        if spec.runs == Some(0) {
            return Err(input("gridpoll: --runs must be at least 1".into()));
        }
        if spec.time_limit.is_some_and(|t| !(t > 0.0 && t.is_finite())) {
            return Err(input(
                "gridpoll: --time-limit must be a positive number of seconds".into(),
            ));
        }
        let doc: toml::Value = toml::from_str(&base.source)
            .map_err(|e| input(format!("{}: (file): {e}", base.file)))?;
        let total = spec
            .sets
            .iter()
            .try_fold(1usize, |acc, s| {
                acc.checked_mul(s.values.len()).filter(|&t| t <= MAX_POINTS)
            })
            .ok_or_else(|| {
                input(format!(
                    "gridpoll: the grid has more than {MAX_POINTS} points"
                ))
            })?;
        // Check every path once on the base document, so a typo is named as a
        // path error rather than as the first point's.
        for s in &spec.sets {
            assign(&mut doc.clone(), s, s.values[0])
                .map_err(|m| input(format!("gridpoll: --set {}: {m}", s.path)))?;
        }
        let mut points = Vec::with_capacity(total);
        for p in 0..total {
            let values = grid_values(&spec.sets, p);
            let mut d = doc.clone();
            for (s, &v) in spec.sets.iter().zip(&values) {
                assign(&mut d, s, v)
                    .map_err(|m| input(format!("gridpoll: --set {}: {m}", s.path)))?;
            }
            let text = toml::to_string(&d).map_err(|e| {
                SweepError::Failed(format!("gridpoll: cannot re-serialise the scenario: {e}"))
            })?;
            let label = format!("{} [{}]", base.file, point_label(&spec.sets, &values));
            let s = Scenario::parse(&label, &text).map_err(|e| input(e.to_string()))?;
            s.problem()
                .map_err(|e| input(format!("{label}: schedule: {e}")))?;
            points.push((values, s));
        }
        let schedulers = spec
            .schedulers
            .clone()
            .unwrap_or_else(|| base.compare.clone());
        if schedulers.is_empty() {
            return Err(input("gridpoll: --schedulers is empty".into()));
        }
        let opts = SchedulerOptions {
            window: base.window,
            ..Default::default()
        };
        let mut names: Vec<String> = Vec::new();
        let mut labels = Vec::new();
        for n in &schedulers {
            let l = schedule::from_name(n, &opts)
                .map_err(|e| input(format!("gridpoll: --schedulers: {e}")))?
                .label();
            if !names.contains(n) {
                names.push(n.clone());
                labels.push(l);
            }
        }
        let base_label = schedule::from_name(&base.baseline, &opts)
            .map_err(|e| input(format!("{}: schedule.baseline: {e}", base.file)))?
            .label();
        if !labels.contains(&base_label) {
            names.insert(0, base.baseline.clone());
        }
        let canon = json!({
            "format": FORMAT,
            "version": env!("CARGO_PKG_VERSION"),
            "scenario": base.source,
            "sets": sets_json(&spec.sets),
            "schedulers": names,
            "runs": spec.runs,
            "seed": base.seed,
            "max_nodes": spec.max_nodes,
            "time_limit": spec.time_limit,
        });
        let fingerprint = format!("{:016x}", fnv1a(canon.to_string().as_bytes()));
        Ok(Sweep {
            base,
            spec,
            schedulers: names,
            points,
            fingerprint,
        })
    }

    /// Number of grid points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the grid is empty (never, once built).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The sweep's fingerprint (16 hex digits).
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }

    /// Indices of the points shard `i/n` runs (all with `None`).
    pub fn shard_points(&self, shard: Option<(usize, usize)>) -> Vec<usize> {
        (0..self.len())
            .filter(|p| shard.is_none_or(|(i, n)| p % n == i - 1))
            .collect()
    }

    fn header(&self) -> Map<String, Value> {
        let mut h = Map::new();
        h.insert("gridpoll_sweep".into(), json!(FORMAT));
        h.insert("version".into(), json!(env!("CARGO_PKG_VERSION")));
        h.insert("fingerprint".into(), json!(self.fingerprint));
        h.insert(
            "scenario".into(),
            json!({
                "file": self.base.file,
                "name": self.base.name,
                "hash": format!("{:016x}", fnv1a(self.base.source.as_bytes())),
            }),
        );
        h.insert("sets".into(), sets_json(&self.spec.sets));
        h.insert("schedulers".into(), json!(self.schedulers));
        h.insert("baseline".into(), json!(self.base.baseline));
        h.insert("runs".into(), json!(self.spec.runs));
        h.insert("seed".into(), json!(self.base.seed));
        h.insert("max_nodes".into(), json!(self.spec.max_nodes));
        h.insert("time_limit".into(), json!(self.spec.time_limit));
        h.insert("points_total".into(), json!(self.len()));
        h
    }

    /// Runs point `p` (an index into the grid): every scheduler, planned,
    /// simulated and compared with the baseline. `None`: Ctrl-C stopped one of
    /// its Monte Carlo runs early ([`crate::interrupt`]), so the point is not
    /// done (its numbers would be those of fewer runs) and is dropped.
    pub fn run_point(&self, p: usize) -> Result<Option<Value>, SweepError> {
        let (values, s) = &self.points[p];
        let problem = s
            .problem()
            .map_err(|e| SweepError::Input(format!("{}: schedule: {e}", s.file)))?;
        let lqr = s
            .lqr()
            .map_err(|e| SweepError::Failed(format!("{}: LQR: {e}", s.file)))?;
        let opts = SchedulerOptions {
            window: s.window,
            max_nodes: self.spec.max_nodes,
            time_limit: self.spec.time_limit,
            seed: s.seed,
        };
        let cfg = SimConfig {
            runs: self.spec.runs.unwrap_or(s.runs),
            seed: s.seed,
            keep_example: false,
            keep_bands: false,
        };
        let base_label = schedule::from_name(&s.baseline, &opts)
            .map(|b| b.label())
            .map_err(|e| SweepError::Input(format!("{}: schedule.baseline: {e}", s.file)))?;
        // A feeder scenario's DER limits apply at every point, as in compare.
        let plant = crate::truth::Plant::of(s).map_err(SweepError::Input)?;
        let mut sims = Vec::with_capacity(self.schedulers.len());
        for name in &self.schedulers {
            // A refusal (too large, unsupported objective, solver failure) is a
            // result of this point, not a reason to stop the sweep.
            let sim = experiment::plan(&problem, name, &opts)
                .and_then(|planned| experiment::simulate_on(&plant, &problem, &lqr, planned, &cfg))
                .map_err(|e| e.to_string());
            if sim.as_ref().is_ok_and(|s| s.mc.interrupted) {
                return Ok(None);
            }
            sims.push(sim);
        }
        let base = sims.iter().find_map(|r| {
            r.as_ref()
                .ok()
                .filter(|sim| sim.planned.schedule.scheduler == base_label)
        });
        let lb = sims
            .iter()
            .filter_map(|r| r.as_ref().ok()?.planned.schedule.lower_bound)
            .fold(None, |acc: Option<f64>, v| {
                Some(acc.map_or(v, |a| a.max(v)))
            });
        let rows: Vec<Value> = self
            .schedulers
            .iter()
            .zip(&sims)
            .map(|(name, r)| match r {
                Ok(sim) => {
                    let p = &sim.planned;
                    let m = &sim.mc.mean;
                    let gain = base.map(|b| stats::paired_gain_pct(&sim.mc.costs, &b.mc.costs));
                    json!({
                        "scheduler": name,
                        "label": p.schedule.scheduler,
                        "baseline": p.schedule.scheduler == base_label,
                        "status": "ok",
                        "refusal": null,
                        "trace_cost": p.trace_cost,
                        "objective_cost": p.objective_cost,
                        "mean_cost": m.mean,
                        "cost_ci95": [m.lo, m.hi],
                        "expected_cost": sim.expected_cost,
                        "gain_vs_baseline_pct": gain.map(|g| g.mean),
                        "gain_ci95": gain.map(|g| [g.lo, g.hi]),
                        "exact_gain_vs_baseline_pct": sim
                            .expected_cost
                            .zip(base.and_then(|b| b.expected_cost))
                            .map(|(c, b)| 100.0 * (1.0 - c / b)),
                        "lower_bound": lb,
                        "gap_pct": lb.map(|lb| 100.0 * (p.objective_cost - lb) / lb),
                        "allocation": p.schedule.allocation(problem.n_sensors()),
                        "sequence": report::sequence_text(&p.schedule.slots),
                    })
                }
                Err(reason) => json!({
                    "scheduler": name,
                    "label": null,
                    "baseline": false,
                    "status": "refused",
                    "refusal": reason,
                    "trace_cost": null,
                    "objective_cost": null,
                    "mean_cost": null,
                    "cost_ci95": null,
                    "expected_cost": null,
                    "gain_vs_baseline_pct": null,
                    "gain_ci95": null,
                    "exact_gain_vs_baseline_pct": null,
                    "lower_bound": lb,
                    "gap_pct": null,
                    "allocation": null,
                    "sequence": null,
                }),
            })
            .collect();
        Ok(Some(json!({
            "index": p,
            "label": point_label(&self.spec.sets, values),
            "values": values.iter().map(|v| v.json()).collect::<Vec<_>>(),
            "objective": problem.objective.label(),
            "runs": cfg.runs,
            "seed": cfg.seed,
            "rows": rows,
        })))
    }

    /// Runs the points of `shard` in order, calling `progress(done, of, label)`
    /// after each, and stops early when `stop()` says so (Ctrl-C).
    pub fn run(
        &self,
        shard: Option<(usize, usize)>,
        progress: impl FnMut(usize, usize, &str),
        stop: impl Fn() -> bool,
    ) -> Result<SweepRun, SweepError> {
        self.run_resumed(shard, Vec::new(), |_| Ok(()), progress, stop)
    }

    /// The journal header of shard `shard` of this sweep.
    pub fn journal_header(&self, shard: Option<(usize, usize)>) -> journal::JournalHeader {
        journal::JournalHeader {
            fingerprint: self.fingerprint.clone(),
            shard,
            points_total: self.len(),
        }
    }

    /// Like [`Sweep::run`], continuing from `done` (points finished by an
    /// earlier run of the same sweep and shard, e.g. from its
    /// [`journal::Journal`]): those are not computed again. `finished` sees
    /// every newly computed point before `progress` does (the journal appends
    /// it there, so a point reported done is on disk). The document is the one
    /// an uninterrupted run gives, byte for byte.
    pub fn run_resumed(
        &self,
        shard: Option<(usize, usize)>,
        done: Vec<Value>,
        mut finished: impl FnMut(&Value) -> Result<(), SweepError>,
        mut progress: impl FnMut(usize, usize, &str),
        stop: impl Fn() -> bool,
    ) -> Result<SweepRun, SweepError> {
        let todo = self.shard_points(shard);
        let have: std::collections::BTreeSet<u64> =
            done.iter().filter_map(|p| p["index"].as_u64()).collect();
        let mut points = done;
        let mut interrupted = false;
        for &p in todo.iter().filter(|&&p| !have.contains(&(p as u64))) {
            if stop() {
                interrupted = true;
                break;
            }
            let Some(v) = self.run_point(p)? else {
                interrupted = true;
                break;
            };
            finished(&v)?;
            points.push(v);
            progress(
                points.len(),
                todo.len(),
                &point_label(&self.spec.sets, &self.points[p].0),
            );
        }
        points.sort_by_key(|p| p["index"].as_u64());
        Ok(SweepRun {
            document: assemble(&self.header(), shard, interrupted, points),
            planned: todo.len(),
        })
    }
}

/// A finished (or interrupted) sweep or shard.
pub struct SweepRun {
    /// The JSON document: header, `shard`, `interrupted`, `points`.
    pub document: Value,
    /// Points this run was to do.
    pub planned: usize,
}

impl SweepRun {
    /// Points actually done.
    pub fn done(&self) -> usize {
        self.document["points"].as_array().map_or(0, Vec::len)
    }
    /// Whether Ctrl-C stopped it.
    pub fn interrupted(&self) -> bool {
        self.document["interrupted"] == json!(true)
    }
}

fn grid_values(sets: &[SetSpec], mut p: usize) -> Vec<Num> {
    let mut out = vec![Num::Int(0); sets.len()];
    for (k, s) in sets.iter().enumerate().rev() {
        out[k] = s.values[p % s.values.len()];
        p /= s.values.len();
    }
    out
}

fn point_label(sets: &[SetSpec], values: &[Num]) -> String {
    sets.iter()
        .zip(values)
        .map(|(s, v)| format!("{}={}", s.path, v.text()))
        .collect::<Vec<_>>()
        .join(" ")
}

fn sets_json(sets: &[SetSpec]) -> Value {
    Value::from(
        sets.iter()
            .map(|s| json!({"path": s.path, "values": s.values.iter().map(|v| v.json()).collect::<Vec<_>>()}))
            .collect::<Vec<_>>(),
    )
}

/// Header keys in their fixed order (shared by a sweep and a merge, so both
/// print the same bytes whatever the JSON map's ordering).
const HEADER_KEYS: [&str; 12] = [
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

fn assemble(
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

/// The document as pretty JSON with a final newline.
pub fn json_text(doc: &Value) -> String {
    let mut s = serde_json::to_string_pretty(doc).expect("JSON values serialise");
    s.push('\n');
    s
}

fn csv_field(v: &Value) -> String {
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
         lower_bound,gap_pct,objective,runs,seed,allocation,sequence,refusal\n",
    );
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
            out.push_str(&f.join(","));
            out.push('\n');
        }
    }
    out
}

/// A short aligned table for the terminal.
pub fn table_text(doc: &Value) -> String {
    let mut rows = vec![vec![
        "point".to_string(),
        "scheduler".into(),
        "Σ trace(P)".into(),
        "mean J".into(),
        "95% CI".into(),
        "E[J] exact".into(),
        "gain".into(),
        "note".into(),
    ]];
    let f = |v: &Value, d: usize| v.as_f64().map_or("-".to_string(), |x| format!("{x:.d$}"));
    for p in doc["points"].as_array().into_iter().flatten() {
        for r in p["rows"].as_array().into_iter().flatten() {
            rows.push(vec![
                p["label"].as_str().unwrap_or("").to_string(),
                r["label"]
                    .as_str()
                    .or(r["scheduler"].as_str())
                    .unwrap_or("")
                    .to_string(),
                f(&r["trace_cost"], 4),
                f(&r["mean_cost"], 2),
                if r["cost_ci95"].is_array() {
                    format!(
                        "[{}, {}]",
                        f(&r["cost_ci95"][0], 2),
                        f(&r["cost_ci95"][1], 2)
                    )
                } else {
                    "-".into()
                },
                f(&r["expected_cost"], 2),
                r["gain_vs_baseline_pct"]
                    .as_f64()
                    .map_or("-".into(), |g| format!("{g:+.2} %")),
                r["refusal"].as_str().unwrap_or("").to_string(),
            ]);
        }
    }
    report::align_columns(&rows, &[0, 1, 7])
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_parse_keys_and_zero_based_indices() {
        let s = parse_set("sensors[2].R[0][0]=0.5,1").unwrap();
        assert_eq!(
            s.segs,
            vec![
                Seg::Key("sensors".into()),
                Seg::Index(2),
                Seg::Key("R".into()),
                Seg::Index(0),
                Seg::Index(0)
            ]
        );
        assert_eq!(s.values, vec![Num::Float(0.5), Num::Int(1)]);
        assert!(parse_set("schedule.window").is_err());
        assert!(parse_set("sensors[x].R=1").is_err());
        assert!(parse_set("sensors[1.R=1").is_err());
        assert!(parse_set("a..b=1").is_err());
        assert!(parse_set("schedule.window=1,,2").is_err());
        assert!(parse_set("schedule.window=abc").is_err());
    }

    #[test]
    fn ranges_are_inclusive_and_rounded_to_the_written_decimals() {
        assert_eq!(
            parse_set("w=1:8:1").unwrap().values,
            (1..=8).map(Num::Int).collect::<Vec<_>>()
        );
        let v = parse_set("p=0:0.5:0.1").unwrap().values;
        assert_eq!(
            v,
            [0.0, 0.1, 0.2, 0.3, 0.4, 0.5].map(Num::Float).to_vec(),
            "0.3, not 0.30000000000000004"
        );
        assert_eq!(
            parse_set("w=8:2:-3").unwrap().values,
            vec![Num::Int(8), Num::Int(5), Num::Int(2)]
        );
        assert!(parse_set("w=1:8:0").is_err());
        assert!(parse_set("w=1:8:-1").is_err());
        assert!(parse_set("w=1:8").is_err());
    }

    #[test]
    fn integer_ranges_are_exact_to_the_ends_of_i64() {
        // Found writing the sweep_set fuzz target's range oracle (see
        // fuzz/README.md): the count was computed in f64, so these
        // overflowed i64 (a panic) or gave values past hi.
        let max = i64::MAX;
        assert_eq!(
            parse_set(&format!("s={}:{max}:{max}", i64::MIN))
                .unwrap()
                .values,
            vec![Num::Int(i64::MIN), Num::Int(-1), Num::Int(max - 1)]
        );
        let v = parse_set(&format!("s={}:{max}:100", max - 807))
            .unwrap()
            .values;
        assert_eq!(v.len(), 9);
        assert_eq!(v[8], Num::Int(max - 7));
        assert!(parse_set(&format!("s={max}:{}:1", max - 5)).is_err());
        assert!(
            parse_set(&format!("s={}:{max}:1", i64::MIN)).is_err(),
            "2^64 values"
        );
    }

    #[test]
    fn messages_escape_control_characters() {
        // Found by fuzzing (sweep_set): a carriage return in the argument
        // split the error message.
        for arg in [
            "sch\redule.window=1",
            "w=1\r2",
            "w\u{2028}x=1",
            "a[\r]=1",
            "w=1:2:1\rx",
        ] {
            let e = parse_set(arg).unwrap_err();
            assert!(
                !e.contains(['\n', '\r', '\u{2028}', '\u{2029}', '\u{85}']),
                "{e:?}"
            );
            assert!(e.starts_with("--set "), "{e:?}");
        }
        assert!(parse_set("sch\redule.window=1")
            .unwrap_err()
            .contains("sch\\redule"));
        assert!(!parse_shard("1\rx/2").unwrap_err().contains('\r'));
    }

    #[test]
    fn grid_varies_the_last_set_fastest() {
        let sets = vec![
            parse_set("a=1,2").unwrap(),
            parse_set("b=10,20,30").unwrap(),
        ];
        let all: Vec<Vec<Num>> = (0..6).map(|p| grid_values(&sets, p)).collect();
        assert_eq!(all[0], vec![Num::Int(1), Num::Int(10)]);
        assert_eq!(all[2], vec![Num::Int(1), Num::Int(30)]);
        assert_eq!(all[3], vec![Num::Int(2), Num::Int(10)]);
    }

    #[test]
    fn assign_names_the_path_in_errors() {
        let mut doc: toml::Value =
            toml::from_str("[[sensors]]\nR = [[2.0]]\n[schedule]\nwindow = 5\n").unwrap();
        let e = assign(
            &mut doc,
            &parse_set("sensors[9].R[0][0]=1").unwrap(),
            Num::Int(1),
        )
        .unwrap_err();
        assert_eq!(e, "no sensors[9] (sensors has 1 entry; paths count from 0)");
        let e = assign(&mut doc, &parse_set("sensors[0].R=1").unwrap(), Num::Int(1)).unwrap_err();
        assert!(e.starts_with("sensors[0].R is a list"), "{e}");
        let e = assign(
            &mut doc,
            &parse_set("schedule.window=2.5").unwrap(),
            Num::Float(2.5),
        )
        .unwrap_err();
        assert_eq!(e, "schedule.window is an integer; 2.5 is not");
        assign(
            &mut doc,
            &parse_set("sensors[0].R[0][0]=3").unwrap(),
            Num::Int(3),
        )
        .unwrap();
        assert_eq!(
            doc["sensors"][0]["R"][0][0],
            toml::Value::Float(3.0),
            "an int into a float field stays a float"
        );
        assign(
            &mut doc,
            &parse_set("simulation.seed=7").unwrap(),
            Num::Int(7),
        )
        .unwrap();
        assert_eq!(
            doc["simulation"]["seed"],
            toml::Value::Integer(7),
            "missing tables and keys are created"
        );
    }

    #[test]
    fn shards_partition_the_grid() {
        assert_eq!(parse_shard("3/8"), Ok((3, 8)));
        for bad in ["0/3", "4/3", "3", "a/b", "1/0"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn csv_quotes_fields_with_commas_and_quotes() {
        assert_eq!(csv_field(&json!("a, \"b\"")), "\"a, \"\"b\"\"\"");
        assert_eq!(csv_field(&json!([1, 2])), "1 2");
        assert_eq!(csv_field(&Value::Null), "");
    }
}
