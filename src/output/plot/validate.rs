//! Checks on a [`FigureSet`] before anything is drawn: consistent lengths and finite values, so
//! a bad input is an error naming the series, not a panic inside plotters.

use super::*;

pub(super) fn validate(set: &FigureSet) -> Result<(), PlotError> {
    let bad = |m: String| Err(PlotError::InvalidData(m));
    let n = set.state_names.len();
    let n_sensors = set.sensor_names.len();
    if set.schedulers.is_empty() {
        return bad("no schedulers to plot (FigureSet::schedulers is empty)".into());
    }
    if n == 0 {
        return bad("no state components (FigureSet::state_names is empty)".into());
    }
    if n_sensors == 0 {
        return bad("no sensors (FigureSet::sensor_names is empty)".into());
    }
    if let Some(c) = set.transition_state {
        if c >= n {
            return bad(format!(
                "transition_state = {c} but there are only {n} state components (0-based index)"
            ));
        }
    }
    for s in &set.schedulers {
        let name = &s.name;
        if s.state.is_empty() {
            return bad(format!(
                "scheduler {name:?}: state is empty (expected k = 0..K)"
            ));
        }
        for (field, rows) in [
            ("state", &s.state),
            ("estimate", &s.estimate),
            ("variance", &s.variance),
            ("error_rms", &s.error_rms),
        ] {
            if let Some((k, row)) = rows.iter().enumerate().find(|(_, r)| r.len() != n) {
                return bad(format!(
                    "scheduler {name:?}: {field}[{k}] has {} components, state_names has {n}",
                    row.len()
                ));
            }
        }
        let b = &s.cost_band;
        let l = b.x.len();
        if b.mean.len() != l || b.lo.len() != l || b.hi.len() != l {
            return bad(format!(
                "scheduler {name:?}: cost_band has x/mean/lo/hi of lengths {}/{}/{}/{}",
                l,
                b.mean.len(),
                b.lo.len(),
                b.hi.len()
            ));
        }
        if s.allocation.len() != n_sensors {
            return bad(format!(
                "scheduler {name:?}: allocation has {} entries, sensor_names has {n_sensors}",
                s.allocation.len()
            ));
        }
        for (k, sel) in s.sequence.iter().enumerate() {
            if let Some(&i) = sel.iter().find(|&&i| i == 0 || i > n_sensors) {
                return bad(format!(
                    "scheduler {name:?}: sequence slot k = {} names sensor {i}; sensors are numbered 1..={n_sensors}",
                    k + 1
                ));
            }
        }
    }
    if let Some(w) = &set.relaxed_weights {
        if w.len() != n_sensors {
            return bad(format!(
                "relaxed_weights has {} rows, expected one per sensor ({n_sensors})",
                w.len()
            ));
        }
        let k = w[0].len();
        if k == 0 || w.iter().any(|r| r.len() != k) {
            return bad("relaxed_weights rows must all have the same, non-zero length K".into());
        }
    }
    Ok(())
}
