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
    let mut o = fd::ImportOptions::default();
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
            let d = fd::FeederOptions::default();
            let finite = |key: &str, v: Option<f64>, default: f64| match v {
                Some(x) if !x.is_finite() => Err(err(
                    &format!("feeder.{key}"),
                    format!("must be finite ({x})"),
                )),
                _ => Ok(v.unwrap_or(default)),
            };
            Dynamics::Stylised {
                a_self: finite("a_self", f.a_self, d.a_self)?,
                a_coupling: finite("a_coupling", f.a_coupling, d.a_coupling)?,
                load_fluctuation: non_negative(
                    "load_fluctuation",
                    f.load_fluctuation,
                    d.load_fluctuation,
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
    let path = dir.join(&f.matpower);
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
    o.horizon = horizon;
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
