//! `[[events]]` → the model's [`Timeline`]: outages, noise changes, packet loss and load
//! steps, checked slot by slot.

use super::*;

/// Validates `[[events]]` into a [`Timeline`].
pub(super) fn events(
    err: &ErrFn,
    raw: &[RawEvent],
    horizon: usize,
    q: &DMatrix<f64>,
    sensors: &[Sensor],
    slots_per_step: usize,
    loss_planning: LossPlanning,
) -> Result<Timeline, ScenarioError> {
    let n = q.nrows();
    let n_sensors = sensors.len();
    let k_max = horizon as i64;
    let mut timeline = Timeline {
        loss_planning,
        ..Timeline::default()
    };
    let mut available = vec![vec![true; n_sensors]; horizon];
    // Which event took each sensor away at each slot (for the message).
    let mut outage_of = vec![vec![None::<usize>; n_sensors]; horizon];
    let mut loss = vec![vec![0.0; n_sensors]; horizon];
    let mut loss_of = vec![vec![None::<usize>; n_sensors]; horizon];
    // (slot index, event index, target: None = Q, Some(i) = R_i, value)
    let mut changes: Vec<(usize, usize, Option<usize>, DMatrix<f64>)> = Vec::new();
    for (e, ev) in raw.iter().enumerate() {
        let field = |f: &str| format!("events[{e}].{f}");
        let allowed: &[&str] = match ev.kind.as_str() {
            "load_step" => &["at", "delta"],
            "sensor_outage" => &["at", "until", "sensor"],
            "noise_change" => &["at", "sensor", "R", "Q"],
            "packet_loss" => &["at", "until", "sensor", "p"],
            other => {
                return Err(err(
                    &field("kind"),
                    format!(
                        "must be \"load_step\", \"sensor_outage\", \"noise_change\" or \
                         \"packet_loss\" (\"{other}\")"
                    ),
                ))
            }
        };
        let present = [
            ("at", ev.at.is_some()),
            ("until", ev.until.is_some()),
            ("sensor", ev.sensor.is_some()),
            ("delta", ev.delta.is_some()),
            ("R", ev.R.is_some()),
            ("Q", ev.Q.is_some()),
            ("p", ev.p.is_some()),
        ];
        if let Some((name, _)) = present.iter().find(|(f, on)| *on && !allowed.contains(f)) {
            return Err(err(
                &field(name),
                format!("does not apply to kind = \"{}\"", ev.kind),
            ));
        }
        let slot_of = |name: &str, v: Option<i64>, default: Option<i64>, hi: i64| {
            let v = v.or(default).ok_or_else(|| {
                err(
                    &field(name),
                    format!("is required for kind = \"{}\"", ev.kind),
                )
            })?;
            if v < 1 || v > hi {
                return Err(err(
                    &field(name),
                    format!("slot {v} is outside 1..={hi} (horizon = {horizon})"),
                ));
            }
            Ok(v as usize)
        };
        let sensor_of = |v: i64| {
            if v < 1 || v as usize > n_sensors {
                return Err(err(
                    &field("sensor"),
                    format!("sensor {v} does not exist (sensors are 1..{n_sensors})"),
                ));
            }
            Ok(v as usize - 1)
        };
        let needs_sensor = || {
            ev.sensor.ok_or_else(|| {
                err(
                    &field("sensor"),
                    format!("is required for kind = \"{}\"", ev.kind),
                )
            })
        };
        match ev.kind.as_str() {
            "load_step" => {
                let at = slot_of("at", ev.at, None, k_max)?;
                let d = ev.delta.as_ref().ok_or_else(|| {
                    err(
                        &field("delta"),
                        "is required for kind = \"load_step\"".into(),
                    )
                })?;
                let delta = vector(err, &field("delta"), d, n)?;
                timeline
                    .descriptions
                    .push(format!("load step at slot {at}: Δx += {:?}", d));
                timeline.load_steps.push(LoadStep {
                    slot: at - 1,
                    delta,
                });
            }
            "sensor_outage" | "packet_loss" => {
                let at = slot_of("at", ev.at, Some(1), k_max)?;
                let until = slot_of("until", ev.until, Some(k_max + 1), k_max + 1)?;
                if until <= at {
                    return Err(err(
                        &field("until"),
                        format!("must be after at = {at} (until = {until} is exclusive)"),
                    ));
                }
                let targets: Vec<usize> = if ev.kind == "sensor_outage" {
                    vec![sensor_of(needs_sensor()?)?]
                } else {
                    match ev.sensor {
                        Some(v) => vec![sensor_of(v)?],
                        None => (0..n_sensors).collect(),
                    }
                };
                let who = match ev.sensor {
                    Some(_) => sensors[targets[0]].name.clone(),
                    None => "every sensor".into(),
                };
                if ev.kind == "sensor_outage" {
                    timeline
                        .descriptions
                        .push(format!("{who} out in slots {at}..{}", until - 1));
                    for k in at - 1..until - 1 {
                        for &i in &targets {
                            available[k][i] = false;
                            outage_of[k][i].get_or_insert(e);
                        }
                    }
                } else {
                    let p = ev.p.ok_or_else(|| {
                        err(&field("p"), "is required for kind = \"packet_loss\"".into())
                    })?;
                    if !(0.0..=1.0).contains(&p) {
                        return Err(err(
                            &field("p"),
                            format!("must be a probability in [0, 1] ({p})"),
                        ));
                    }
                    timeline.descriptions.push(format!(
                        "{who}: reports lost with p = {p} in slots {at}..{} (planning: {})",
                        until - 1,
                        loss_planning.label()
                    ));
                    for k in at - 1..until - 1 {
                        for &i in &targets {
                            if let Some(other) = loss_of[k][i] {
                                return Err(err(
                                    &field("at"),
                                    format!(
                                        "overlaps events[{other}]: both set the loss of sensor \
                                         {} at slot {}",
                                        i + 1,
                                        k + 1
                                    ),
                                ));
                            }
                            loss_of[k][i] = Some(e);
                            loss[k][i] = p;
                        }
                    }
                }
            }
            _ => {
                // noise_change
                let at = slot_of("at", ev.at, None, k_max)?;
                let (target, value) = match (&ev.Q, &ev.R) {
                    (Some(_), Some(_)) => {
                        return Err(err(
                            &field("R"),
                            "give either Q or sensor + R, not both".into(),
                        ))
                    }
                    (Some(qm), None) => {
                        if ev.sensor.is_some() {
                            return Err(err(
                                &field("sensor"),
                                "does not apply to a change of Q".into(),
                            ));
                        }
                        let qm = matrix(err, &field("Q"), qm, Some(n), Some(n))?;
                        symmetric_psd(err, &field("Q"), &qm, false)?;
                        (None, qm)
                    }
                    (None, Some(rm)) => {
                        let i = sensor_of(needs_sensor()?)?;
                        let m = sensors[i].dim();
                        let rm = matrix(err, &field("R"), rm, Some(m), Some(m))?;
                        symmetric_psd(err, &field("R"), &rm, true)?;
                        (Some(i), rm)
                    }
                    (None, None) => {
                        return Err(err(
                            &field("R"),
                            "noise_change needs R (with sensor) or Q".into(),
                        ))
                    }
                };
                if let Some(c) = changes.iter().find(|c| c.0 == at - 1 && c.2 == target) {
                    return Err(err(
                        &field("at"),
                        format!("changes the same noise at slot {at} as events[{}]", c.1),
                    ));
                }
                timeline.descriptions.push(match target {
                    None => format!("Q changes from slot {at} on"),
                    Some(i) => format!("R of {} changes from slot {at} on", sensors[i].name),
                });
                changes.push((at - 1, e, target, value));
            }
        }
    }
    for k in 0..horizon {
        let count = available[k].iter().filter(|&&a| a).count();
        if count < slots_per_step {
            let culprits: Vec<String> = outage_of[k]
                .iter()
                .filter_map(|o| o.map(|e| format!("events[{e}]")))
                .collect();
            let last = outage_of[k].iter().flatten().max().copied().unwrap_or(0);
            return Err(err(
                &format!("events[{last}]"),
                format!(
                    "with the outages of {} only {count} of {n_sensors} sensor(s) remain at \
                     slot {} but slots_per_step = {slots_per_step}",
                    culprits.join(", "),
                    k + 1
                ),
            ));
        }
    }
    if available.iter().flatten().any(|a| !a) {
        timeline.availability = Some(available);
    }
    if loss.iter().flatten().any(|&p| p > 0.0) {
        timeline.loss = Some(loss);
    }
    timeline.load_steps.sort_by_key(|l| l.slot);
    // Noise regimes: the state after all changes up to each change slot.
    changes.sort_by_key(|c| (c.0, c.1));
    let mut cur_q = q.clone();
    let mut cur_sensors = sensors.to_vec();
    let mut idx = 0;
    while idx < changes.len() {
        let from = changes[idx].0;
        while idx < changes.len() && changes[idx].0 == from {
            let (_, e, target, value) = &changes[idx];
            match target {
                None => cur_q = value.clone(),
                Some(i) => {
                    let old = &cur_sensors[*i];
                    cur_sensors[*i] = Sensor::new(old.name.clone(), old.h.clone(), value.clone())
                        .ok_or_else(|| {
                        err(
                            &format!("events[{e}].R"),
                            "must be positive definite".into(),
                        )
                    })?;
                }
            }
            idx += 1;
        }
        timeline.regimes.push(NoiseRegime {
            from,
            q: cur_q.clone(),
            sensors: cur_sensors.clone(),
        });
    }
    Ok(timeline)
}
