//! A sweep's cost lines over the grid of points.

use super::*;

// ---------------------------------------------------------------------------
// Sweeps

/// An entity-path-safe name: letters, digits, `-` and `_` kept, the rest `_`.
pub(super) fn entity_name(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl Recorder {
    /// Logs cost against the swept parameter on the `point` timeline (the
    /// position along the swept values; the values themselves are the series
    /// `sweep/parameter`): `sweep/<line>/{mean_cost,ci95_lo,ci95_hi,expected_cost}`.
    pub fn log_sweep(&mut self, sweep: &SweepTrace) -> Result<(), RecordError> {
        self.begin()?;
        let mut names = Vec::new();
        let sweep_series = |rec: &Recorder, path: &str, v: &[f64]| -> Result<(), RecordError> {
            let (steps, vals): (Vec<i64>, Vec<f64>) = v
                .iter()
                .enumerate()
                .filter(|(_, x)| x.is_finite())
                .map(|(k, &x)| (k as i64, x))
                .unzip();
            let cols = rerun::Scalars::new(vals)
                .columns_of_unit_batches()
                .map_err(|e| rec.err(e))?;
            rec.rec()
                .send_columns(
                    path,
                    [rerun::TimeColumn::new_sequence(SWEEP_TIMELINE, steps)],
                    cols,
                )
                .map_err(|e| rec.err(e))
        };
        if let Some(first) = sweep.lines.first() {
            self.line_style("sweep/parameter", &sweep.parameter, rgb(BOUND_COLOR), 1.5)?;
            sweep_series(self, "sweep/parameter", &first.x)?;
        }
        for (j, l) in sweep.lines.iter().enumerate() {
            let n = entity_name(&l.name);
            let c = scheduler_color(j);
            for (leaf, label, v, color, width) in [
                (
                    "mean_cost",
                    format!("{} mean J", l.name),
                    &l.mean,
                    rgb(c),
                    2.5,
                ),
                (
                    "ci95_lo",
                    format!("{} 95% CI", l.name),
                    &l.lo,
                    rgba(c, 120),
                    1.0,
                ),
                (
                    "ci95_hi",
                    format!("{} 95% CI", l.name),
                    &l.hi,
                    rgba(c, 120),
                    1.0,
                ),
                (
                    "expected_cost",
                    format!("{} E[J]", l.name),
                    &l.expected,
                    rgba(c, 200),
                    1.5,
                ),
            ] {
                let path = format!("sweep/{n}/{leaf}");
                self.line_style(&path, &label, color, width)?;
                sweep_series(self, &path, v)?;
            }
            names.push(n);
        }
        self.sweep = Some(names);
        Ok(())
    }
}
