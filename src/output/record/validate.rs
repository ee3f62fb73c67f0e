//! Checks on every trace before anything is logged, so a bad input is an error naming the
//! series, never a half-written recording.

use super::*;

// ---------------------------------------------------------------------------
// Validation

pub(super) fn invalid(name: &str, reason: impl Into<String>) -> RecordError {
    RecordError::InvalidInput {
        scheduler: name.to_owned(),
        reason: reason.into(),
    }
}

pub(super) fn check_rows(
    name: &str,
    what: &str,
    rows: &[Vec<f64>],
    len: usize,
    width: usize,
) -> Result<(), RecordError> {
    if rows.len() != len {
        return Err(invalid(
            name,
            format!("{what} has {} rows, expected {len}", rows.len()),
        ));
    }
    if let Some((k, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != width) {
        return Err(invalid(
            name,
            format!("{what}[{k}] has {} values, expected {width}", r.len()),
        ));
    }
    Ok(())
}

pub(super) fn check_len(name: &str, what: &str, v: &[f64], len: usize) -> Result<(), RecordError> {
    if v.len() != len {
        return Err(invalid(
            name,
            format!("{what} has {} values, expected {len}", v.len()),
        ));
    }
    Ok(())
}

/// Returns (K, n, m).
pub(super) fn validate_scheduler(
    t: &SchedulerTrace<'_>,
    n_sensors: usize,
    taken: &[SchedulerSummary],
) -> Result<(usize, usize, usize), RecordError> {
    let name = t.name.as_str();
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
    {
        return Err(invalid(
            name,
            "the name must be non-empty and use only letters, digits, '-', '_' and '.'",
        ));
    }
    if RESERVED_NAMES.contains(&name) {
        return Err(invalid(
            name,
            "this name is reserved for the recording's metadata",
        ));
    }
    if taken.iter().any(|s| s.name == name) {
        return Err(invalid(
            name,
            "a scheduler with this name was already recorded",
        ));
    }
    let k_len = t.sequence.len();
    if k_len == 0 {
        return Err(invalid(name, "the schedule is empty (K = 0)"));
    }
    if let Some((k, bad)) = t
        .sequence
        .iter()
        .enumerate()
        .find_map(|(k, s)| s.iter().find(|&&i| i >= n_sensors).map(|&i| (k, i)))
    {
        return Err(invalid(
            name,
            format!(
                "slot {} uses sensor index {bad}, but only {n_sensors} sensor names were given",
                k + 1
            ),
        ));
    }
    check_len(name, "trace_p", &t.trace_p, k_len)?;
    if t.covariances.len() != k_len {
        return Err(invalid(
            name,
            format!(
                "covariances has {} matrices, expected {k_len}",
                t.covariances.len()
            ),
        ));
    }
    let nn = t.covariances[0].len();
    let n = (nn as f64).sqrt().round() as usize;
    if n == 0 || n * n != nn {
        return Err(invalid(
            name,
            format!("covariance has {nn} entries, not n*n"),
        ));
    }
    check_rows(name, "covariances", t.covariances, k_len, nn)?;
    let mut m = 0;
    if let Some(ep) = &t.example {
        check_rows(name, "example.state", &ep.state, k_len + 1, n)?;
        check_rows(name, "example.estimate", &ep.estimate, k_len + 1, n)?;
        m = ep.control.first().map_or(0, Vec::len);
        check_rows(name, "example.control", &ep.control, k_len, m)?;
        check_len(name, "example.cumulative_cost", &ep.cumulative_cost, k_len)?;
    }
    if let Some(b) = &t.bands {
        check_len(name, "bands.cost_mean", &b.cost_mean, k_len)?;
        check_len(name, "bands.cost_p05", &b.cost_p05, k_len)?;
        check_len(name, "bands.cost_p95", &b.cost_p95, k_len)?;
        check_rows(name, "bands.state_mean", &b.state_mean, k_len + 1, n)?;
        check_rows(name, "bands.state_p05", &b.state_p05, k_len + 1, n)?;
        check_rows(name, "bands.state_p95", &b.state_p95, k_len + 1, n)?;
    }
    Ok((k_len, n, m))
}
