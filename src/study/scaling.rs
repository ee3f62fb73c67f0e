//! The scaling study of every scheduler on one problem: cost, gap to the
//! proven optimum (or, when the search was stopped, to the best proven lower
//! bound), time, and whether the result is certified optimal.
//!
//! The library half of the `study` command: the CLI
//! only formats the [`Study`]. Schedulers are looked up by name through
//! [`crate::schedule::from_name`] at run time, so one that is not part of
//! this build (e.g. `relaxed` before the relaxation lands) or that refuses the
//! problem as too large is listed as skipped with its reason, not an error.

use crate::model::problem::Problem;
use crate::schedule::{self, ScheduleError, SchedulerOptions};
use serde::Serialize;
use std::time::Instant;

/// One scheduler's line of the study.
#[derive(Clone, Debug, Serialize)]
pub struct StudyRow {
    /// The name asked for ("sliding-d5").
    pub scheduler: String,
    /// Objective `Σ_k trace(W_k P_k)` of its schedule; `None` when skipped.
    pub cost: Option<f64>,
    /// `100 (cost − reference) / reference` ([`schedule::gap_pct`]), see
    /// [`Study::reference_kind`].
    pub gap_pct: Option<f64>,
    /// Wall-clock seconds of `schedule()`.
    pub seconds: f64,
    /// The scheduler proved its schedule optimal (`info.optimal = true`).
    pub proven: bool,
    /// The certified lower bound it reported, if any.
    pub lower_bound: Option<f64>,
    /// Why it was skipped (unknown in this build, too large, failed).
    pub skipped: Option<String>,
}

/// The whole study.
#[derive(Clone, Debug, Serialize)]
pub struct Study {
    /// One row per scheduler, in the order asked.
    pub rows: Vec<StudyRow>,
    /// What gaps are measured against.
    pub reference: Option<f64>,
    /// `"optimum"` (a proven optimum), `"bound"` (the best certified lower
    /// bound: gaps are then upper bounds on the true gaps) or `"none"`.
    pub reference_kind: String,
}

/// The default line-up: round-robin, greedy, sliding `d = 1…8`, relaxed,
/// optimal.
pub fn default_schedulers() -> Vec<String> {
    let mut v = vec!["round-robin".to_string(), "greedy".to_string()];
    v.extend((1..=8).map(|d| format!("sliding-d{d}")));
    v.push("relaxed".into());
    v.push("optimal".into());
    v
}

/// Runs every scheduler of `names` on `problem`.
pub fn run(problem: &Problem, names: &[String], opts: &SchedulerOptions) -> Study {
    let mut rows = Vec::with_capacity(names.len());
    for name in names {
        let mut row = StudyRow {
            scheduler: name.clone(),
            cost: None,
            gap_pct: None,
            seconds: 0.0,
            proven: false,
            lower_bound: None,
            skipped: None,
        };
        let strategy = match schedule::from_name(name, opts) {
            Ok(s) => s,
            Err(e) => {
                row.skipped = Some(match e {
                    ScheduleError::Unknown(_) => format!("not available in this build ({e})"),
                    other => other.to_string(),
                });
                rows.push(row);
                continue;
            }
        };
        let start = Instant::now();
        let result = strategy.schedule(problem);
        row.seconds = start.elapsed().as_secs_f64();
        match result {
            Ok(s) => {
                row.cost = Some(problem.cost_of(&s.slots));
                row.proven = s.info.get("optimal").and_then(|v| v.as_bool()) == Some(true);
                row.lower_bound = s.lower_bound;
            }
            Err(e) => row.skipped = Some(e.to_string()),
        }
        rows.push(row);
    }
    let optimum = rows
        .iter()
        .filter(|r| r.proven)
        .filter_map(|r| r.cost)
        .fold(None, |m: Option<f64>, c| Some(m.map_or(c, |m| m.min(c))));
    let bound = rows
        .iter()
        .filter_map(|r| r.lower_bound)
        .fold(None, |m: Option<f64>, b| Some(m.map_or(b, |m| m.max(b))));
    let (reference, kind) = match (optimum, bound) {
        (Some(o), _) => (Some(o), "optimum"),
        (None, Some(b)) => (Some(b), "bound"),
        _ => (None, "none"),
    };
    if let Some(r) = reference {
        for row in &mut rows {
            row.gap_pct = row.cost.and_then(|c| schedule::gap_pct(c, r));
        }
    }
    Study {
        rows,
        reference,
        reference_kind: kind.into(),
    }
}
