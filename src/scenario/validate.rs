//! Raw schema → [`Scenario`]: every check of a scenario file, each failure one line naming
//! the file and the field. The model comes from `[model]`/`[cost]`/`[[sensors]]` as written
//! ([`explicit_model`]) or from a `[feeder]` section (`feeder_section`).

use super::*;

/// The counts of a scenario, as written: `horizon`, `[schedule] window` and
/// `slots_per_step`, `[simulation] runs` and `seed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counts {
    pub horizon: i64,
    pub window: i64,
    pub slots_per_step: i64,
    pub runs: i64,
    pub seed: i64,
}

impl From<&crate::feeder::ScenarioCounts> for Counts {
    /// The counts a generated scenario will write, as the loader reads them
    /// (values past `i64::MAX` saturate, so the check still refuses them).
    fn from(c: &crate::feeder::ScenarioCounts) -> Counts {
        let wide = |v: u64| i64::try_from(v).unwrap_or(i64::MAX);
        Counts {
            horizon: wide(c.horizon as u64),
            window: wide(c.window as u64),
            slots_per_step: wide(c.slots_per_step as u64),
            runs: wide(c.runs as u64),
            seed: wide(c.seed),
        }
    }
}

/// Most Monte Carlo runs a scenario may ask for.
pub const MAX_RUNS: i64 = 100_000_000;

/// The horizon, checked: at least 1 and at most [`MAX_HORIZON`]; else the
/// field and what is wrong.
pub fn check_horizon(horizon: i64) -> Result<usize, (&'static str, String)> {
    if horizon < 1 {
        return Err(("horizon", format!("must be at least 1 ({horizon})")));
    }
    if horizon as u64 > MAX_HORIZON {
        return Err((
            "horizon",
            format!("{horizon} exceeds the limit of {MAX_HORIZON} slots"),
        ));
    }
    Ok(horizon as usize)
}

/// Every check of the counts, for scenario files and for the scenarios
/// `gridpoll feeder` writes alike: on failure the scenario field
/// (`schedule.window`) and what is wrong.
pub fn check_counts(c: &Counts, n_sensors: usize) -> Result<(), (&'static str, String)> {
    check_horizon(c.horizon)?;
    if c.slots_per_step < 1 || c.slots_per_step as u64 > n_sensors as u64 {
        return Err((
            "schedule.slots_per_step",
            format!(
                "must be between 1 and the {n_sensors} sensors ({})",
                c.slots_per_step
            ),
        ));
    }
    if c.window < 1 {
        return Err((
            "schedule.window",
            format!("must be at least 1 ({})", c.window),
        ));
    }
    if c.runs < 1 || c.runs > MAX_RUNS {
        return Err((
            "simulation.runs",
            format!("must be between 1 and 1e8 ({})", c.runs),
        ));
    }
    if c.seed < 0 {
        return Err((
            "simulation.seed",
            format!("must be non-negative ({})", c.seed),
        ));
    }
    Ok(())
}

pub(super) fn validate(
    file: &str,
    text: &str,
    raw: RawScenario,
    dir: &Path,
) -> Result<Scenario, ScenarioError> {
    let err = |field: &str, message: String| ScenarioError {
        file: file.to_string(),
        field: one_line(field),
        message: one_line(&message),
    };
    let horizon = check_horizon(raw.horizon).map_err(|(f, m)| err(f, m))?;
    let (parts, feeder, phased) = match &raw.feeder {
        Some(f) => {
            for (given, key) in [
                (raw.model.is_some(), "model"),
                (raw.cost.is_some(), "cost"),
                (raw.sensors.is_some(), "sensors"),
            ] {
                if given {
                    return Err(err(
                        key,
                        format!(
                            "a scenario with a [feeder] section derives [model], [cost] and \
                             [[sensors]] from the case; remove the [{key}] given here"
                        ),
                    ));
                }
            }
            if f.opendss.is_some() {
                let (parts, info) = super::three_phase::three_phase_model(&err, f, dir, horizon)?;
                (parts, None, Some(Box::new(info)))
            } else {
                let (parts, info) = feeder_model(&err, f, dir, horizon)?;
                (parts, info, None)
            }
        }
        None => {
            let missing = |key: &str| {
                err(
                    key,
                    format!(
                        "missing: give [{key}] (or a [feeder] section that derives the model \
                         from a MATPOWER case)"
                    ),
                )
            };
            let m = raw.model.as_ref().ok_or_else(|| missing("model"))?;
            let c = raw.cost.as_ref().ok_or_else(|| missing("cost"))?;
            let parts = explicit_model(&err, m, c, raw.sensors.as_deref().unwrap_or(&[]), horizon)?;
            (parts, None, None)
        }
    };
    let ModelParts {
        a,
        b,
        q,
        x0,
        x0_hat,
        p0,
        d,
        e,
        sensors,
    } = parts;
    let n = a.nrows();
    let n_sensors = sensors.len();
    let rows = (horizon as u64 + 1).saturating_mul(n_sensors as u64);
    if rows > MAX_HORIZON_ENTRIES {
        return Err(err(
            "sensors",
            format!(
                "(K + 1) · N = {} · {n_sensors} availability entries exceed the limit of {}",
                horizon + 1,
                crate::util::text::fmt_count(MAX_HORIZON_ENTRIES)
            ),
        ));
    }

    let sch = &raw.schedule;
    let objective = match sch.objective.as_str() {
        "trace" => {
            if sch.W.is_some() {
                return Err(err(
                    "schedule.W",
                    "only used with objective = \"weighted\"".into(),
                ));
            }
            ObjectiveSpec::Trace
        }
        "weighted" => {
            let w = sch.W.as_ref().ok_or_else(|| {
                err(
                    "schedule.W",
                    "objective = \"weighted\" needs W (n×n)".into(),
                )
            })?;
            let w = matrix(&err, "schedule.W", w, Some(n), Some(n))?;
            symmetric_psd(&err, "schedule.W", &w, false)?;
            ObjectiveSpec::Weighted(w)
        }
        "lqg" => ObjectiveSpec::Lqg,
        other => {
            return Err(err(
                "schedule.objective",
                format!("must be \"trace\", \"weighted\" or \"lqg\" (\"{other}\")"),
            ))
        }
    };
    let sim = &raw.simulation;
    check_counts(
        &Counts {
            horizon: raw.horizon,
            window: sch.window,
            slots_per_step: sch.slots_per_step,
            runs: sim.runs,
            seed: sim.seed,
        },
        n_sensors,
    )
    .map_err(|(f, m)| err(f, m))?;
    let choices = binomial(n_sensors as u64, sch.slots_per_step as u64);
    if choices > MAX_CHOICES {
        return Err(err(
            "schedule.slots_per_step",
            format!(
                "C({n_sensors}, {}) = {} selections per slot exceed the limit of {}",
                sch.slots_per_step,
                crate::util::text::fmt_count(choices),
                crate::util::text::fmt_count(MAX_CHOICES)
            ),
        ));
    }
    let order = match &sch.round_robin_order {
        None => (0..n_sensors).collect(),
        Some(o) => {
            if o.is_empty() {
                return Err(err(
                    "schedule.round_robin_order",
                    "must not be empty".into(),
                ));
            }
            let mut out = Vec::with_capacity(o.len());
            for &v in o {
                if v < 1 || v as usize > n_sensors {
                    return Err(err(
                        "schedule.round_robin_order",
                        format!("sensor {v} does not exist (sensors are 1..{n_sensors})"),
                    ));
                }
                out.push(v as usize - 1);
            }
            let mut covered = vec![false; n_sensors];
            out.iter().for_each(|&i| covered[i] = true);
            if let Some(i) = covered.iter().position(|c| !c) {
                return Err(err(
                    "schedule.round_robin_order",
                    format!("never polls sensor {} (every sensor must appear)", i + 1),
                ));
            }
            out
        }
    };
    let compare = sch
        .compare
        .clone()
        .unwrap_or_else(|| vec!["round-robin".into(), "greedy".into(), "sliding".into()]);
    let opts = crate::schedule::SchedulerOptions {
        window: sch.window as usize,
        ..Default::default()
    };
    for (i, name) in compare.iter().enumerate() {
        crate::schedule::from_name(name, &opts)
            .map_err(|e| err(&format!("schedule.compare[{i}]"), e.to_string()))?;
    }
    crate::schedule::from_name(&sch.baseline, &opts)
        .map_err(|e| err("schedule.baseline", e.to_string()))?;
    if raw.name.trim().is_empty() {
        return Err(err("name", "must not be empty".into()));
    }
    let truth = match sim.truth.as_deref() {
        None => TruthKind::Linear,
        Some(word) => TruthKind::parse(word).ok_or_else(|| {
            err(
                "simulation.truth",
                format!("must be \"linear\" or \"ac\" (\"{word}\")"),
            )
        })?,
    };
    if truth == TruthKind::Ac {
        match &feeder {
            None if phased.is_some() => {}
            None => {
                return Err(err(
                    "simulation.truth",
                    "\"ac\" needs a [feeder] section (the AC power flow runs on its network)"
                        .into(),
                ))
            }
            Some(info) if !matches!(info.spec.dynamics, crate::feeder::Dynamics::LoadWalk { .. }) => {
                return Err(err(
                    "simulation.truth",
                    "\"ac\" needs dynamics = \"load-walk\" (the stylised A has no physical load model to put through the AC power flow)"
                        .into(),
                ))
            }
            Some(_) => {}
        }
    }

    let loss_planning = match sch.loss_planning.as_str() {
        "expected" => LossPlanning::Expected,
        "realised" | "realized" => LossPlanning::Realised,
        other => {
            return Err(err(
                "schedule.loss_planning",
                format!("must be \"expected\" or \"realised\" (\"{other}\")"),
            ))
        }
    };
    let timeline = events(
        &err,
        &raw.events,
        horizon,
        &q,
        &sensors,
        sch.slots_per_step as usize,
        loss_planning,
    )?;
    if truth == TruthKind::Ac {
        if timeline.loss.is_some() {
            return Err(err(
                "simulation.truth",
                "\"ac\" cannot be combined with packet_loss events yet (the lossy filter runs on the linear truth only)".into(),
            ));
        }
        if timeline.regimes.iter().any(|r| r.q != q) {
            return Err(err(
                "simulation.truth",
                "\"ac\" cannot follow an event that changes Q (the AC truth draws its process noise as the load walk of [feeder]); change R only, or use truth = \"linear\"".into(),
            ));
        }
    }
    if timeline.loss.is_some() && objective == ObjectiveSpec::Lqg {
        return Err(err(
            "schedule.objective",
            "\"lqg\" cannot be planned with packet_loss events (the true error moment \
             depends on which reports arrived); use \"trace\" or \"weighted\""
                .into(),
        ));
    }
    let model = Model {
        a,
        b,
        q,
        d,
        e,
        sensors,
        x0,
        x0_hat,
        p0,
        horizon,
    };
    Ok(Scenario {
        file: file.to_string(),
        source: text.to_string(),
        name: raw.name,
        description: raw.description,
        model,
        objective,
        slots_per_step: sch.slots_per_step as usize,
        round_robin_order: order,
        window: sch.window as usize,
        compare,
        baseline: sch.baseline.clone(),
        runs: sim.runs as usize,
        seed: sim.seed as u64,
        timeline,
        feeder,
        phased,
        truth,
    })
}

/// The matrices and sensors of a model, however the scenario gave them
/// (`[model]`/`[cost]`/`[[sensors]]`, or a `[feeder]` section).
pub(super) struct ModelParts {
    pub(super) a: DMatrix<f64>,
    pub(super) b: DMatrix<f64>,
    pub(super) q: DMatrix<f64>,
    pub(super) x0: DVector<f64>,
    pub(super) x0_hat: DVector<f64>,
    pub(super) p0: DMatrix<f64>,
    pub(super) d: DMatrix<f64>,
    pub(super) e: DMatrix<f64>,
    pub(super) sensors: Vec<Sensor>,
}

/// `[model]`, `[cost]` and `[[sensors]]` as written.
pub(super) fn explicit_model(
    err: &ErrFn,
    raw_model: &RawModel,
    raw_cost: &RawCost,
    raw_sensors: &[RawSensor],
    horizon: usize,
) -> Result<ModelParts, ScenarioError> {
    let m = raw_model;
    let a = matrix(&err, "model.A", &m.A, None, None)?;
    let n = a.nrows();
    if n != a.ncols() {
        return Err(err(
            "model.A",
            format!("must be square, is {}×{}", n, a.ncols()),
        ));
    }
    let b = matrix(&err, "model.B", &m.B, Some(n), None)?;
    let entries = (horizon as u64 + 1).saturating_mul((n * n) as u64);
    if entries > MAX_HORIZON_ENTRIES {
        return Err(err(
            "horizon",
            format!(
                "(K + 1) · n² = {} · {n}² = {} stored numbers exceed the limit of {} \
                 (shorten the horizon or the state)",
                horizon + 1,
                crate::util::text::fmt_count(entries),
                crate::util::text::fmt_count(MAX_HORIZON_ENTRIES)
            ),
        ));
    }
    let q = matrix(&err, "model.Q", &m.Q, Some(n), Some(n))?;
    symmetric_psd(&err, "model.Q", &q, false)?;
    let x0 = vector(&err, "model.x0", &m.x0, n)?;
    let x0_hat = vector(&err, "model.x0_hat", &m.x0_hat, n)?;
    let p0 = matrix(&err, "model.P0", &m.P0, Some(n), Some(n))?;
    symmetric_psd(&err, "model.P0", &p0, false)?;
    let d = matrix(&err, "cost.D", &raw_cost.D, Some(n), Some(n))?;
    symmetric_psd(&err, "cost.D", &d, false)?;
    let e = matrix(
        &err,
        "cost.E",
        &raw_cost.E,
        Some(b.ncols()),
        Some(b.ncols()),
    )?;
    symmetric_psd(&err, "cost.E", &e, true)?;

    if raw_sensors.is_empty() {
        return Err(err(
            "sensors",
            "at least one [[sensors]] entry is required".into(),
        ));
    }
    if raw_sensors.len() > MAX_SENSORS {
        return Err(err(
            "sensors",
            format!(
                "{} sensors exceed the limit of {MAX_SENSORS}",
                raw_sensors.len()
            ),
        ));
    }
    let mut sensors = Vec::with_capacity(raw_sensors.len());
    for (i, s) in raw_sensors.iter().enumerate() {
        let field = |f: &str| format!("sensors[{i}].{f}");
        let h = matrix(&err, &field("H"), &s.H, None, Some(n))?;
        let r = matrix(&err, &field("R"), &s.R, Some(h.nrows()), Some(h.nrows()))?;
        symmetric_psd(&err, &field("R"), &r, true)?;
        let name = s.name.clone().unwrap_or_else(|| format!("S{}", i + 1));
        let sensor = Sensor::new(name, h, r)
            .ok_or_else(|| err(&field("R"), "must be positive definite".into()))?;
        sensors.push(sensor);
    }
    Ok(ModelParts {
        a,
        b,
        q,
        x0,
        x0_hat,
        p0,
        d,
        e,
        sensors,
    })
}

pub(super) type ErrFn<'a> = dyn Fn(&str, String) -> ScenarioError + 'a;

/// `C(n, k)`, saturating at `u64::MAX`.
pub(super) fn binomial(n: u64, k: u64) -> u64 {
    let k = k.min(n.saturating_sub(k));
    let mut acc: u128 = 1;
    for i in 0..k {
        // acc · (n − i) / (i + 1) is C(n, i + 1), an integer at every step.
        acc = acc * u128::from(n - i) / u128::from(i + 1);
        if acc > u128::from(u64::MAX) {
            return u64::MAX;
        }
    }
    acc as u64
}

/// A row-major list of rows → matrix, checking shape and finiteness.
pub(super) fn matrix(
    err: &ErrFn,
    field: &str,
    rows: &[Vec<f64>],
    want_rows: Option<usize>,
    want_cols: Option<usize>,
) -> Result<DMatrix<f64>, ScenarioError> {
    if rows.is_empty() || rows[0].is_empty() {
        return Err(err(field, "must not be empty".into()));
    }
    let (r, c) = (rows.len(), rows[0].len());
    if r > MAX_STATE_DIM || c > MAX_STATE_DIM {
        return Err(err(
            field,
            format!("{r}×{c} exceeds the size limit of {MAX_STATE_DIM} (state dimension)"),
        ));
    }
    for (i, row) in rows.iter().enumerate() {
        if row.len() != c {
            return Err(err(
                field,
                format!(
                    "row {} has {} entries, row 1 has {c} (rows must have equal length)",
                    i + 1,
                    row.len()
                ),
            ));
        }
        if let Some((j, v)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(err(
                field,
                format!("entry ({}, {}) is not finite ({v})", i + 1, j + 1),
            ));
        }
    }
    if want_rows.is_some_and(|w| w != r) || want_cols.is_some_and(|w| w != c) {
        let want = format!(
            "{}×{}",
            want_rows.map_or("?".to_string(), |v| v.to_string()),
            want_cols.map_or("?".to_string(), |v| v.to_string())
        );
        return Err(err(field, format!("must be {want}, is {r}×{c}")));
    }
    Ok(DMatrix::from_fn(r, c, |i, j| rows[i][j]))
}

pub(super) fn vector(
    err: &ErrFn,
    field: &str,
    v: &[f64],
    n: usize,
) -> Result<DVector<f64>, ScenarioError> {
    if v.len() != n {
        return Err(err(
            field,
            format!("must have {n} entries, has {}", v.len()),
        ));
    }
    if let Some((j, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(err(field, format!("entry {} is not finite ({x})", j + 1)));
    }
    Ok(DVector::from_column_slice(v))
}

/// Symmetric and positive semidefinite (or definite when `strict`), with a
/// relative tolerance so that rounding in a file is not an error.
pub(super) fn symmetric_psd(
    err: &ErrFn,
    field: &str,
    m: &DMatrix<f64>,
    strict: bool,
) -> Result<(), ScenarioError> {
    let scale = m.amax().max(f64::MIN_POSITIVE);
    let asym = (m - m.transpose()).amax();
    if asym > 1e-9 * scale {
        return Err(err(
            field,
            format!("must be symmetric (max |M − Mᵀ| = {asym:.3e})"),
        ));
    }
    let eig = m.clone().symmetric_eigen();
    let min = eig.eigenvalues.min();
    if strict {
        if min <= 1e-12 * scale {
            return Err(err(
                field,
                format!("must be positive definite (smallest eigenvalue {min:.3e})"),
            ));
        }
    } else if min < -1e-10 * scale {
        return Err(err(
            field,
            format!("must be positive semidefinite (smallest eigenvalue {min:.3e})"),
        ));
    }
    Ok(())
}
