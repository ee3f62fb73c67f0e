//! The `[feeder]` section: the case file read (relative to the scenario's directory),
//! imported and modelled with the section's options, every error naming the section's field
//! or the case file's line.

use super::*;

/// A `[feeder]` section: the case read (relative to `dir`), imported and
/// modelled with the section's options; every error names the section's
/// field or the case file's line.
pub(super) fn feeder_model(
    err: &ErrFn,
    f: &RawFeeder,
    dir: &Path,
    horizon: usize,
) -> Result<(ModelParts, Option<crate::feeder::FeederInfo>), ScenarioError> {
    use crate::feeder::{self as fd, Dynamics, FeederError, MeterClass, MeterSet};
    let mut o = fd::FeederOptions::imported();
    let positive = |key: &str, v: Option<f64>, default: f64| -> Result<f64, ScenarioError> {
        match v {
            None => Ok(default),
            Some(x) if x > 0.0 && x.is_finite() => Ok(x),
            Some(x) => Err(err(
                &format!("feeder.{key}"),
                format!("must be positive and finite ({x})"),
            )),
        }
    };
    let non_negative = |key: &str, v: Option<f64>, default: f64| -> Result<f64, ScenarioError> {
        match v {
            None => Ok(default),
            Some(x) if x >= 0.0 && x.is_finite() => Ok(x),
            Some(x) => Err(err(
                &format!("feeder.{key}"),
                format!("must be non-negative and finite ({x})"),
            )),
        }
    };
    for (given, key, instead) in [
        (f.der_nodes.is_some(), "der_nodes", "der_buses"),
        (f.pv_nodes.is_some(), "pv_nodes", "pv_buses"),
    ] {
        if given {
            return Err(err(
                &format!("feeder.{key}"),
                format!(
                    "applies to a three-phase feeder (opendss); a MATPOWER feeder takes {instead}"
                ),
            ));
        }
    }
    let dynamics = f.dynamics.as_deref().unwrap_or("load-walk");
    let (walk_keys, stylised_keys) = (
        [
            (f.rho.is_some(), "rho"),
            (f.walk_step.is_some(), "walk_step"),
        ],
        [
            (f.a_self.is_some(), "a_self"),
            (f.a_coupling.is_some(), "a_coupling"),
            (f.load_fluctuation.is_some(), "load_fluctuation"),
        ],
    );
    o.dynamics = match dynamics {
        "load-walk" => {
            if let Some((_, key)) = stylised_keys.iter().find(|(g, _)| *g) {
                return Err(err(
                    &format!("feeder.{key}"),
                    "applies to dynamics = \"stylised\" only".into(),
                ));
            }
            let rho = f.rho.unwrap_or(1.0);
            if !(rho > 0.0 && rho <= 1.0) {
                return Err(err(
                    "feeder.rho",
                    format!("must be in (0, 1] (1: a random walk) ({rho})"),
                ));
            }
            Dynamics::LoadWalk {
                rho,
                step: non_negative("walk_step", f.walk_step, fd::DEFAULT_WALK_STEP)?,
            }
        }
        "stylised" => {
            if let Some((_, key)) = walk_keys.iter().find(|(g, _)| *g) {
                return Err(err(
                    &format!("feeder.{key}"),
                    "applies to dynamics = \"load-walk\" only".into(),
                ));
            }
            let finite = |key: &str, v: Option<f64>, default: f64| match v {
                Some(x) if !x.is_finite() => Err(err(
                    &format!("feeder.{key}"),
                    format!("must be finite ({x})"),
                )),
                _ => Ok(v.unwrap_or(default)),
            };
            Dynamics::Stylised {
                a_self: finite("a_self", f.a_self, fd::DEFAULT_A_SELF)?,
                a_coupling: finite("a_coupling", f.a_coupling, fd::DEFAULT_A_COUPLING)?,
                load_fluctuation: non_negative(
                    "load_fluctuation",
                    f.load_fluctuation,
                    fd::DEFAULT_LOAD_FLUCTUATION,
                )?,
            }
        }
        other => {
            return Err(err(
                "feeder.dynamics",
                format!("must be \"load-walk\" or \"stylised\" (\"{other}\")"),
            ))
        }
    };
    o.der_step_mvar = positive("der_step_mvar", f.der_step_mvar, o.der_step_mvar)?;
    o.voltage_unit_pu = positive("voltage_unit_pu", f.voltage_unit_pu, o.voltage_unit_pu)?;
    o.noise_floor_std_pu = positive(
        "noise_floor_std_pu",
        f.noise_floor_std_pu,
        o.noise_floor_std_pu,
    )?;
    o.load_step = non_negative("load_step", f.load_step, o.load_step)?;
    o.deviation_weight = positive("deviation_weight", f.deviation_weight, o.deviation_weight)?;
    o.der_cost = positive("der_cost", f.der_cost, o.der_cost)?;

    // The case, then the tree: errors carry the case file's line.
    let Some(matpower) = &f.matpower else {
        return Err(err(
            "feeder.matpower",
            "missing: name the case file (matpower = \"…\")".into(),
        ));
    };
    let path = dir.join(matpower);
    let case = fd::read_case(&path).map_err(|e| err("feeder.matpower", e.to_string()))?;
    let (tree, _) =
        fd::feeder_from_case(&case).map_err(|e| err("feeder.matpower", e.to_string()))?;
    let case_name = path.display().to_string();
    let bus_of = |key: &str, v: i64| -> Result<usize, ScenarioError> {
        let ok = usize::try_from(v)
            .ok()
            .and_then(|b| tree.index_of(b).map(|k| (b, k)));
        match ok {
            Some((b, k)) if k > 0 => Ok(b),
            Some(_) => Err(err(
                key,
                format!("bus {v} is the slack bus of {case_name}, whose voltage is fixed"),
            )),
            None => Err(err(key, format!("bus {v} is not a bus of {case_name}"))),
        }
    };
    if let Some(list) = &f.der_buses {
        if list.is_empty() {
            return Err(err("feeder.der_buses", "must not be empty".into()));
        }
        let mut buses = Vec::with_capacity(list.len());
        for (i, &v) in list.iter().enumerate() {
            let b = bus_of(&format!("feeder.der_buses[{i}]"), v)?;
            if buses.contains(&b) {
                return Err(err(
                    &format!("feeder.der_buses[{i}]"),
                    format!("bus {b} listed twice"),
                ));
            }
            buses.push(b);
        }
        o.der_buses = Some(buses);
    }
    if let Some(classes) = &f.meters {
        if classes.is_empty() {
            return Err(err("feeder.meters", "must not be empty".into()));
        }
        let mut out = Vec::with_capacity(classes.len());
        let mut named: Vec<(usize, String)> = Vec::new();
        for (c, class) in classes.iter().enumerate() {
            let key = |k: &str| format!("feeder.meters[{c}].{k}");
            if !(class.std > 0.0 && class.std.is_finite()) {
                return Err(err(
                    &key("std"),
                    format!("must be positive and finite ({})", class.std),
                ));
            }
            let buses = match &class.buses {
                RawBuses::Word(w) if w == "all" => MeterSet::All,
                RawBuses::Word(w) if w == "leaves" => MeterSet::Leaves,
                RawBuses::Word(w) => {
                    return Err(err(
                        &key("buses"),
                        format!("must be a list of bus numbers, \"all\" or \"leaves\" (\"{w}\")"),
                    ))
                }
                RawBuses::Names(_) => {
                    return Err(err(
                        &key("buses"),
                        "must be a list of bus numbers, \"all\" or \"leaves\" (names and \
                         \"bus.phase\" nodes are for a three-phase feeder)"
                            .into(),
                    ))
                }
                RawBuses::List(list) => {
                    let mut buses = Vec::with_capacity(list.len());
                    for (i, &v) in list.iter().enumerate() {
                        let k = format!("feeder.meters[{c}].buses[{i}]");
                        let b = bus_of(&k, v)?;
                        if let Some((_, other)) = named.iter().find(|(x, _)| *x == b) {
                            return Err(err(&k, format!("bus {b} already has a meter ({other})")));
                        }
                        named.push((b, k));
                        buses.push(b);
                    }
                    MeterSet::Buses(buses)
                }
            };
            out.push(MeterClass {
                name: class
                    .name
                    .clone()
                    .unwrap_or_else(|| format!("class {}", c + 1)),
                std_pu: class.std,
                buses,
            });
        }
        o.meters = out;
    }
    let imp = fd::import_case(case, &o).map_err(|e| match e {
        FeederError::Options(m) => err("feeder", m),
        other => err("feeder.matpower", other.to_string()),
    })?;
    let unit = 1.0 / o.voltage_unit_pu;
    let mut sensors = Vec::with_capacity(imp.model.sensors.len());
    for s in &imp.model.sensors {
        let sensor = Sensor::new(s.name.clone(), s.h.clone(), s.r.clone()).ok_or_else(|| {
            err(
                "feeder.meters",
                format!("the noise of the meter at bus {} gives R = 0", s.bus),
            )
        })?;
        debug_assert!((s.r[(0, 0)] - (s.noise_std_pu * unit).powi(2)).abs() <= 1e-12);
        sensors.push(sensor);
    }
    let (mut info, m) = fd::FeederInfo::from_imported(imp, path);
    if let Some(q) = &f.q_max_mvar {
        let per_der = match q {
            RawNumbers::One(v) => vec![*v; info.spec.der_buses.len()],
            RawNumbers::Many(v) => v.clone(),
        };
        info.set_q_max(&per_der)
            .map_err(|m| err("feeder.q_max_mvar", m))?;
    }
    info.day = day(err, f, dir, horizon, &info)?;
    info.v_ref = v_ref(err, f, &info)?;
    if info.day.is_none() {
        if let Some(minutes) = f.slot_minutes {
            info.slot_hours = slot_minutes(err, minutes)? / 60.0;
        }
    }
    if let Some(d) = &info.day {
        for j in 0..info.der_q_limits_mvar.len() {
            if let Some(s) = d.rating_pu(j) {
                let s = s * info.feeder.base_mva;
                info.der_q_limits_mvar[j] = (-s, s);
                info.der_q_limit_source[j] = "inverter";
            }
        }
    }
    Ok((
        ModelParts {
            a: m.a,
            b: m.b,
            q: m.q,
            x0: m.x0,
            x0_hat: m.x0_hat,
            p0: m.p0,
            d: m.d,
            e: m.e,
            sensors,
        },
        Some(info),
    ))
}

/// The `[feeder]` keys of a day (`profile`, `slot_minutes`, `pv_buses`,
/// `pv_mw`, `s_rating_mva`): the profile read and put on the network, or
/// `None` without a `profile`.
fn day(
    err: &ErrFn,
    f: &RawFeeder,
    dir: &Path,
    horizon: usize,
    info: &crate::feeder::FeederInfo,
) -> Result<Option<crate::feeder::Day>, ScenarioError> {
    use crate::feeder::{Day, PvSite};
    let Some(file) = &f.profile else {
        // A reference voltage counts the reactive energy too, per slot.
        let energy = f.v_ref.is_some();
        for (given, key) in [
            (f.slot_minutes.is_some() && !energy, "slot_minutes"),
            (f.profile_start.is_some(), "profile_start"),
            (f.pv_buses.is_some(), "pv_buses"),
            (f.pv_mw.is_some(), "pv_mw"),
            (f.s_rating_mva.is_some(), "s_rating_mva"),
        ] {
            if given {
                return Err(err(
                    &format!("feeder.{key}"),
                    if key == "slot_minutes" {
                        "applies to a day or a reference voltage only: give feeder.profile or \
                         feeder.v_ref"
                            .into()
                    } else {
                        "applies to a day only: give feeder.profile".into()
                    },
                ));
            }
        }
        return Ok(None);
    };
    let (profile, start) = read_profile(err, f, dir, file)?;
    let minutes = slot_minutes(err, f.slot_minutes.unwrap_or(15.0))?;
    let tree = &info.feeder;
    let ders = info.der_buses();
    let numbers =
        |key: &str, v: &RawNumbers, count: usize| per_site(err, key, v, count, ("sites", "site"));
    if f.s_rating_mva.is_some() && f.q_max_mvar.is_some() {
        return Err(err(
            "feeder.s_rating_mva",
            "give s_rating_mva (an inverter's headroom follows its PV) or q_max_mvar (fixed \
             limits), not both"
                .into(),
        ));
    }
    let rating = match &f.s_rating_mva {
        Some(v) => Some(numbers("s_rating_mva", v, ders.len())?),
        None => None,
    };
    // PV sites: the buses named, or the DER buses when they are rated inverters.
    let pv_buses: Vec<usize> = match (&f.pv_buses, &rating) {
        (Some(list), _) => {
            let mut out = Vec::with_capacity(list.len());
            for (i, &v) in list.iter().enumerate() {
                let key = format!("feeder.pv_buses[{i}]");
                let b = usize::try_from(v)
                    .ok()
                    .filter(|b| tree.index_of(*b).is_some_and(|k| k > 0))
                    .ok_or_else(|| {
                        err(
                            &key,
                            format!("bus {v} is not a non-slack bus of {}", info.path.display()),
                        )
                    })?;
                if out.contains(&b) {
                    return Err(err(&key, format!("bus {b} listed twice")));
                }
                out.push(b);
            }
            out
        }
        (None, Some(_)) => ders.to_vec(),
        (None, None) => {
            if f.pv_mw.is_some() {
                return Err(err(
                    "feeder.pv_mw",
                    "needs feeder.pv_buses (or s_rating_mva: PV at the DER buses)".into(),
                ));
            }
            Vec::new()
        }
    };
    let pv_mw = match (&f.pv_mw, &f.pv_buses, &rating) {
        (Some(v), _, _) => numbers("pv_mw", v, pv_buses.len())?,
        // PV at the rated DERs, as large as the inverter.
        (None, None, Some(r)) => r.clone(),
        (None, _, _) if pv_buses.is_empty() => Vec::new(),
        (None, _, _) => {
            return Err(err(
                "feeder.pv_mw",
                "missing: the rating of the PV at pv_buses (MW, one or one per site)".into(),
            ))
        }
    };
    let sites: Vec<PvSite> = pv_buses
        .iter()
        .zip(&pv_mw)
        .map(|(&bus, &mw)| PvSite { bus, mw })
        .collect();
    // Only a DER without a generator's own limits is a rated inverter.
    let rated: Vec<(usize, Option<f64>)> = ders
        .iter()
        .enumerate()
        .map(|(j, &bus)| {
            let s = rating
                .as_ref()
                .filter(|_| info.der_q_limit_source[j] == "option")
                .map(|r| r[j]);
            (bus, s)
        })
        .collect();
    let day = Day::new(
        tree,
        &profile,
        start,
        horizon,
        minutes / 60.0,
        &sites,
        &rated,
    )
    .map_err(|e| match e {
        crate::feeder::FeederError::Options(m) => err("feeder.profile", m),
        other => err("feeder.profile", other.to_string()),
    })?;
    Ok(Some(day))
}

/// A day's profile file (relative to `dir`) read, and its first row
/// (`profile_start`, default 0) checked against it.
pub(super) fn read_profile(
    err: &ErrFn,
    f: &RawFeeder,
    dir: &Path,
    file: &str,
) -> Result<(crate::feeder::Profile, usize), ScenarioError> {
    let profile = crate::feeder::Profile::read(&dir.join(file))
        .map_err(|e| err("feeder.profile", e.to_string()))?;
    let start = match f.profile_start {
        None => 0,
        Some(v) if v >= 0 && (v as u64) < profile.slots as u64 => v as usize,
        Some(v) => {
            return Err(err(
                "feeder.profile_start",
                format!(
                    "must be a row of the profile, 0..{} ({v})",
                    profile.slots.saturating_sub(1)
                ),
            ))
        }
    };
    Ok((profile, start))
}

/// `feeder.{key}` as one positive number for each of `count` sites, or one
/// per site; `what` names them (plural, singular) in the message.
pub(super) fn per_site(
    err: &ErrFn,
    key: &str,
    v: &RawNumbers,
    count: usize,
    what: (&str, &str),
) -> Result<Vec<f64>, ScenarioError> {
    let list = match v {
        RawNumbers::One(x) => vec![*x; count],
        RawNumbers::Many(v) => v.clone(),
    };
    if list.len() != count {
        return Err(err(
            &format!("feeder.{key}"),
            format!(
                "{} values for {count} {} (give one number, or one per {})",
                list.len(),
                what.0,
                what.1
            ),
        ));
    }
    if let Some(x) = list.iter().find(|x| !(**x > 0.0 && x.is_finite())) {
        return Err(err(
            &format!("feeder.{key}"),
            format!("must be positive and finite ({x})"),
        ));
    }
    Ok(list)
}

/// `slot_minutes`, checked.
fn slot_minutes(err: &ErrFn, minutes: f64) -> Result<f64, ScenarioError> {
    if minutes > 0.0 && minutes.is_finite() {
        Ok(minutes)
    } else {
        Err(err(
            "feeder.slot_minutes",
            format!("must be positive and finite ({minutes})"),
        ))
    }
}

/// Lowest and highest reference voltage accepted, p.u.: a value outside is
/// a unit mistake (volts, percent), not a target.
pub const V_REF_RANGE: (f64, f64) = (0.5, 1.5);

/// `v_ref`: one value for every bus, one per non-slack bus in bus order, or
/// `"operating-point"`; absent, 1.0 p.u. over a day (a utility's target) and
/// the operating point otherwise (the model's own zero).
fn v_ref(
    err: &ErrFn,
    f: &RawFeeder,
    info: &crate::feeder::FeederInfo,
) -> Result<crate::feeder::VoltageTarget, ScenarioError> {
    use crate::feeder::VoltageTarget;
    let n = info.feeder.n_buses() - 1;
    let values = match &f.v_ref {
        None if f.profile.is_some() => vec![1.0; n],
        None => return Ok(VoltageTarget::OperatingPoint),
        Some(RawVRef::Word(w)) if w == "operating-point" => {
            return Ok(VoltageTarget::OperatingPoint)
        }
        Some(RawVRef::Word(w)) => {
            return Err(err(
                "feeder.v_ref",
                format!(
                    "must be a voltage in p.u., one per non-slack bus, or \"operating-point\" \
                     (\"{w}\")"
                ),
            ))
        }
        Some(RawVRef::One(v)) => vec![*v; n],
        Some(RawVRef::Many(list)) => {
            if list.len() != n {
                return Err(err(
                    "feeder.v_ref",
                    format!(
                        "{} values for the {n} non-slack buses of {} (give one number, or one \
                         per non-slack bus in bus order)",
                        list.len(),
                        info.path.display()
                    ),
                ));
            }
            list.clone()
        }
    };
    reference_in_range(err, f, values)
}

/// A reference voltage per state, each inside [`V_REF_RANGE`]; the error
/// names the entry of a list.
pub(super) fn reference_in_range(
    err: &ErrFn,
    f: &RawFeeder,
    values: Vec<f64>,
) -> Result<crate::feeder::VoltageTarget, ScenarioError> {
    use crate::feeder::VoltageTarget;
    let (lo, hi) = V_REF_RANGE;
    if let Some((i, v)) = values
        .iter()
        .enumerate()
        .find(|(_, v)| !(**v >= lo && **v <= hi))
    {
        let at = match &f.v_ref {
            Some(RawVRef::Many(_)) => format!("feeder.v_ref[{i}]"),
            _ => "feeder.v_ref".to_string(),
        };
        return Err(err(
            &at,
            format!("must be a per-unit voltage in [{lo}, {hi}] ({v})"),
        ));
    }
    Ok(VoltageTarget::Reference(values))
}
