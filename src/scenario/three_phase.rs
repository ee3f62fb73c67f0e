//! The `[feeder]` section of a three-phase feeder (`opendss = "…"`, an
//! OpenDSS script relative to the scenario's directory): the script read,
//! imported and solved, and its closed-loop model built at the operating
//! point (`crate::feeder::phased::PhasedModel`) with the section's options,
//! every error naming the section's field.
//!
//! The keys are the MATPOWER feeder's load-walk keys (`rho`, `walk_step`,
//! `der_step_mvar`, `voltage_unit_pu`, `noise_floor_std_pu`, `load_step`,
//! `deviation_weight`, `der_cost`, `q_max_mvar`, `v_ref`, `slot_minutes`
//! with a `v_ref`), with DERs and meters named by node: `der_nodes =
//! ["675.1", "611.3", "692"]` (a bus meaning all its phases) and
//! `[[feeder.meters]] buses = [...]` of the same names, `"all"` or
//! `"leaves"`. A day: `profile` (one `load` and one `pv` column),
//! `profile_start`, `slot_minutes`, PV plants at `pv_nodes` of `pv_mw` each
//! (one number, or one per node), and `s_rating_mva` for inverter DERs whose
//! headroom the PV at their node narrows (PV at the DER nodes, as large as
//! the inverter, when `pv_nodes` is not given).

use super::*;
use crate::feeder::opendss::PhasedInfo;
use crate::feeder::phased::{
    default_der_nodes, leaf_nodes, resolve_nodes, Operating, PhasedDay, PhasedModel, PhasedSpec,
};
use crate::feeder::VoltageTarget;

/// MVAr of one DER step at one phase, by default: a tenth of the largest
/// single-phase loads of the IEEE 13- and 123-node feeders (100–485 kVAr).
pub const DEFAULT_PHASE_DER_STEP_MVAR: f64 = 0.01;
/// Reactive capability of a phase's DER, MVAr each way, by default: a
/// 100 kVA single-phase inverter.
pub const DEFAULT_PHASE_Q_MAX_MVAR: f64 = 0.1;

/// Resolves a list of node or bus names under a field's key.
type NamesFn<'a> = dyn Fn(&str, &[RawName]) -> Result<Vec<usize>, ScenarioError> + 'a;

/// A `[feeder]` with `opendss`: the model parts and what the scenario keeps.
pub(super) fn three_phase_model(
    err: &ErrFn,
    f: &RawFeeder,
    dir: &Path,
    horizon: usize,
) -> Result<(ModelParts, PhasedInfo), ScenarioError> {
    let refused = [
        (
            f.matpower.is_some(),
            "matpower",
            "give either matpower or opendss, not both",
        ),
        (
            f.der_buses.is_some(),
            "der_buses",
            "a three-phase feeder names its DERs by node: der_nodes = [\"675.1\", \"692\"]",
        ),
        (
            f.a_self.is_some() || f.a_coupling.is_some() || f.load_fluctuation.is_some(),
            "dynamics",
            "a three-phase feeder has the load-walk dynamics only (rho, walk_step)",
        ),
        (
            f.pv_buses.is_some(),
            "pv_buses",
            "a three-phase feeder names its PV by node: pv_nodes = [\"675.1\", \"692\"]",
        ),
    ];
    if let Some((_, key, what)) = refused.iter().find(|r| r.0) {
        let key = match *key {
            "dynamics" => ["a_self", "a_coupling", "load_fluctuation"]
                .into_iter()
                .zip([&f.a_self, &f.a_coupling, &f.load_fluctuation])
                .find(|(_, v)| v.is_some())
                .map_or("dynamics", |(k, _)| k),
            k => k,
        };
        return Err(err(&format!("feeder.{key}"), what.to_string()));
    }
    if let Some(d) = f.dynamics.as_deref() {
        if d != "load-walk" {
            return Err(err(
                "feeder.dynamics",
                format!("a three-phase feeder has the load-walk dynamics only (\"{d}\")"),
            ));
        }
    }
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
    let defaults = crate::feeder::FeederOptions::imported();
    let rho = f.rho.unwrap_or(1.0);
    if !(rho > 0.0 && rho <= 1.0) {
        return Err(err(
            "feeder.rho",
            format!("must be in (0, 1] (1: a random walk) ({rho})"),
        ));
    }
    let script = f.opendss.clone().expect("callers checked [feeder] opendss");
    let path = dir.join(&script);
    let feeder = crate::feeder::opendss::load_feeder(&path)
        .map_err(|e| err("feeder.opendss", e.to_string()))?;
    if !feeder.outcome.converged {
        return Err(err(
            "feeder.opendss",
            format!(
                "the power flow at the nominal loads does not converge (largest change {:.3e} \
                 p.u. after {} iterations)",
                feeder.outcome.max_change_pu, feeder.outcome.iterations
            ),
        ));
    }
    let net = &feeder.imported.network;
    let names = |key: &str, list: &[RawName]| -> Result<Vec<usize>, ScenarioError> {
        let texts: Vec<String> = list.iter().map(RawName::text).collect();
        resolve_nodes(net, &texts).map_err(|(i, m)| err(&format!("{key}[{i}]"), m))
    };
    let default_ders = f.der_nodes.is_none();
    let der_nodes = match &f.der_nodes {
        Some(list) if list.is_empty() => {
            return Err(err("feeder.der_nodes", "must not be empty".into()))
        }
        Some(list) => names("feeder.der_nodes", list)?,
        None => default_der_nodes(net, crate::feeder::DEFAULT_DER_COUNT),
    };
    let meters = meters(err, f, net, &names)?;
    let spec = PhasedSpec {
        rho,
        walk_step: non_negative("walk_step", f.walk_step, crate::feeder::DEFAULT_WALK_STEP)?,
        der_nodes,
        der_step_mvar: positive(
            "der_step_mvar",
            f.der_step_mvar,
            DEFAULT_PHASE_DER_STEP_MVAR,
        )?,
        meters,
        pv_nodes: Vec::new(),
        voltage_unit_pu: positive(
            "voltage_unit_pu",
            f.voltage_unit_pu,
            defaults.voltage_unit_pu,
        )?,
        noise_floor_std_pu: positive(
            "noise_floor_std_pu",
            f.noise_floor_std_pu,
            defaults.noise_floor_std_pu,
        )?,
        load_step: non_negative("load_step", f.load_step, defaults.load_step)?,
        deviation_weight: positive(
            "deviation_weight",
            f.deviation_weight,
            defaults.deviation_weight,
        )?,
        der_cost: positive("der_cost", f.der_cost, defaults.der_cost)?,
    };
    let m = spec.der_nodes.len();
    let mut spec = spec;
    let plan = day_plan(err, f, dir, &spec.der_nodes, &names)?;
    if let Some(p) = &plan {
        spec.pv_nodes = p.pv.iter().map(|s| s.0).collect();
    }
    let model = PhasedModel::build(net, &Operating::default(), &feeder.voltages, &spec)
        .map_err(|m| err("feeder", m))?;
    if f.s_rating_mva.is_some() && f.q_max_mvar.is_some() {
        return Err(err(
            "feeder.s_rating_mva",
            "give s_rating_mva (an inverter's headroom follows its PV) or q_max_mvar (fixed \
             limits), not both"
                .into(),
        ));
    }
    let q_max = match &f.q_max_mvar {
        None => match plan.as_ref().map(|p| &p.ratings) {
            Some(Some(r)) => r.clone(),
            _ => vec![DEFAULT_PHASE_Q_MAX_MVAR; m],
        },
        Some(RawNumbers::One(v)) => vec![*v; m],
        Some(RawNumbers::Many(v)) if v.len() == m => v.clone(),
        Some(RawNumbers::Many(v)) => {
            return Err(err(
                "feeder.q_max_mvar",
                format!(
                    "{} values for {m} DERs (give one number, or one per DER)",
                    v.len()
                ),
            ))
        }
    };
    if let Some((j, q)) = q_max
        .iter()
        .enumerate()
        .find(|(_, q)| !(**q > 0.0 && q.is_finite()))
    {
        return Err(err(
            "feeder.q_max_mvar",
            format!(
                "must be positive and finite (DER {} at {}: {q})",
                j + 1,
                net.label(spec.der_nodes[j])
            ),
        ));
    }
    let v_ref = v_ref(err, f, &model.labels, &path, plan.is_some())?;
    let slot_hours = match f.slot_minutes {
        Some(_) if f.v_ref.is_none() && plan.is_none() => {
            return Err(err(
                "feeder.slot_minutes",
                "applies to a day or a reference voltage only: give feeder.profile or \
                 feeder.v_ref"
                    .into(),
            ))
        }
        Some(x) if x > 0.0 && x.is_finite() => x / 60.0,
        Some(x) => {
            return Err(err(
                "feeder.slot_minutes",
                format!("must be positive and finite ({x})"),
            ))
        }
        None => 0.25,
    };
    let mut sensors = Vec::with_capacity(model.sensors.len());
    for s in &model.sensors {
        sensors.push(
            Sensor::new(s.name.clone(), s.h.clone(), s.r.clone()).ok_or_else(|| {
                err(
                    "feeder.meters",
                    format!(
                        "the noise of the meter at {} gives R = 0",
                        net.label(s.node)
                    ),
                )
            })?,
        );
    }
    let day = match plan {
        None => None,
        Some(p) => {
            let ders: Vec<(usize, Option<f64>)> = spec
                .der_nodes
                .iter()
                .enumerate()
                .map(|(j, &k)| (k, p.ratings.as_ref().map(|r| r[j])))
                .collect();
            let d = PhasedDay::new(&p.profile, p.start, horizon, slot_hours, &p.pv, &ders)
                .map_err(|m| err("feeder.profile", m))?;
            Some(d)
        }
    };
    let day_offsets_pu = day.as_ref().map_or_else(Vec::new, |d| {
        (0..d.slots).map(|k| d.offset_pu(&model, k)).collect()
    });
    let info = PhasedInfo {
        path,
        spec,
        state_nodes: model.state_nodes.clone(),
        labels: model.labels.clone(),
        v_op: model.v_op.clone(),
        der_q_limits_mvar: q_max.iter().map(|q| (-q, *q)).collect(),
        default_ders,
        v_ref,
        slot_hours,
        day,
        day_offsets_pu,
        feeder,
    };
    Ok((
        ModelParts {
            a: model.a,
            b: model.b,
            q: model.q,
            x0: model.x0,
            x0_hat: model.x0_hat,
            p0: model.p0,
            d: model.d,
            e: model.e,
            sensors,
        },
        info,
    ))
}

/// The `[[feeder.meters]]` classes of a three-phase feeder, as `(node,
/// std)` in class order; `"all"` and `"leaves"` take the nodes earlier
/// classes left. Default: the leaves' nodes at the AMI noise.
fn meters(
    err: &ErrFn,
    f: &RawFeeder,
    net: &crate::feeder::phased::PhasedNetwork,
    names: &NamesFn,
) -> Result<Vec<(usize, f64)>, ScenarioError> {
    let Some(classes) = &f.meters else {
        return Ok(leaf_nodes(net)
            .into_iter()
            .map(|k| (k, crate::feeder::DEFAULT_METER_STD_PU))
            .collect());
    };
    if classes.is_empty() {
        return Err(err("feeder.meters", "must not be empty".into()));
    }
    let source = net.source.bus;
    let mut out: Vec<(usize, f64)> = Vec::new();
    for (c, class) in classes.iter().enumerate() {
        let key = |k: &str| format!("feeder.meters[{c}].{k}");
        if !(class.std > 0.0 && class.std.is_finite()) {
            return Err(err(
                &key("std"),
                format!("must be positive and finite ({})", class.std),
            ));
        }
        let taken = |out: &[(usize, f64)], k: usize| out.iter().any(|m| m.0 == k);
        let nodes: Vec<usize> = match &class.buses {
            RawBuses::Word(w) if w == "all" => (0..net.nodes.len())
                .filter(|&k| net.nodes[k].bus != source && !taken(&out, k))
                .collect(),
            RawBuses::Word(w) if w == "leaves" => leaf_nodes(net)
                .into_iter()
                .filter(|&k| !taken(&out, k))
                .collect(),
            RawBuses::Word(w) => {
                return Err(err(
                    &key("buses"),
                    format!(
                        "must be a list of nodes (\"bus.phase\") or buses, \"all\" or \
                         \"leaves\" (\"{w}\")"
                    ),
                ))
            }
            RawBuses::List(list) => {
                let list: Vec<RawName> = list.iter().map(|n| RawName::Number(*n)).collect();
                names(&key("buses"), &list)?
            }
            RawBuses::Names(list) => names(&key("buses"), list)?,
        };
        for k in nodes {
            if taken(&out, k) {
                return Err(err(
                    &key("buses"),
                    format!("node {} already has a meter", net.label(k)),
                ));
            }
            out.push((k, class.std));
        }
    }
    Ok(out)
}

/// `v_ref` on a three-phase feeder: one value for every state node, one
/// per state node in state order, or `"operating-point"` (the default
/// without a day; over a day 1.0 p.u., a utility's target).
fn v_ref(
    err: &ErrFn,
    f: &RawFeeder,
    labels: &[String],
    path: &Path,
    day: bool,
) -> Result<VoltageTarget, ScenarioError> {
    let n = labels.len();
    let values =
        match &f.v_ref {
            None if day => vec![1.0; n],
            None => return Ok(VoltageTarget::OperatingPoint),
            Some(RawVRef::Word(w)) if w == "operating-point" => {
                return Ok(VoltageTarget::OperatingPoint)
            }
            Some(RawVRef::Word(w)) => {
                return Err(err(
                    "feeder.v_ref",
                    format!(
                        "must be a voltage in p.u., one per node off the source bus, or \
                     \"operating-point\" (\"{w}\")"
                    ),
                ))
            }
            Some(RawVRef::One(v)) => vec![*v; n],
            Some(RawVRef::Many(list)) if list.len() == n => list.clone(),
            Some(RawVRef::Many(list)) => {
                return Err(err(
                    "feeder.v_ref",
                    format!(
                    "{} values for the {n} nodes off the source bus of {} (give one number, or \
                     one per node in network order: {} …)",
                    list.len(),
                    path.display(),
                    labels.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
                ),
                ))
            }
        };
    reference_in_range(err, f, values)
}

/// What a day's keys ask for, before the model exists: the profile and its
/// first row, the PV plants (node, MW) and the DERs' inverter ratings.
struct DayPlan {
    profile: crate::feeder::Profile,
    start: usize,
    pv: Vec<(usize, f64)>,
    ratings: Option<Vec<f64>>,
}

/// The `[feeder]` keys of a day on a three-phase feeder, checked; `None`
/// without a `profile` (its other keys are then refused).
fn day_plan(
    err: &ErrFn,
    f: &RawFeeder,
    dir: &Path,
    der_nodes: &[usize],
    names: &NamesFn,
) -> Result<Option<DayPlan>, ScenarioError> {
    let Some(file) = &f.profile else {
        for (given, key) in [
            (f.profile_start.is_some(), "profile_start"),
            (f.pv_nodes.is_some(), "pv_nodes"),
            (f.pv_mw.is_some(), "pv_mw"),
            (f.s_rating_mva.is_some(), "s_rating_mva"),
        ] {
            if given {
                return Err(err(
                    &format!("feeder.{key}"),
                    "applies to a day only: give feeder.profile".into(),
                ));
            }
        }
        return Ok(None);
    };
    let (profile, start) = read_profile(err, f, dir, file)?;
    let ratings = match &f.s_rating_mva {
        Some(v) => Some(per_site(
            err,
            "s_rating_mva",
            v,
            der_nodes.len(),
            ("DERs", "DER"),
        )?),
        None => None,
    };
    let pv_nodes: Vec<usize> = match (&f.pv_nodes, &ratings) {
        (Some(list), _) => names("feeder.pv_nodes", list)?,
        (None, Some(_)) => der_nodes.to_vec(),
        (None, None) => {
            if f.pv_mw.is_some() {
                return Err(err(
                    "feeder.pv_mw",
                    "needs feeder.pv_nodes (or s_rating_mva: PV at the DER nodes)".into(),
                ));
            }
            Vec::new()
        }
    };
    let pv_mw = match (&f.pv_mw, &f.pv_nodes, &ratings) {
        (Some(v), _, _) => per_site(err, "pv_mw", v, pv_nodes.len(), ("PV nodes", "PV node"))?,
        (None, None, Some(r)) => r.clone(),
        (None, _, _) if pv_nodes.is_empty() => Vec::new(),
        (None, _, _) => {
            return Err(err(
                "feeder.pv_mw",
                "missing: the rating of the PV at pv_nodes (MW a node, one or one per node)".into(),
            ))
        }
    };
    Ok(Some(DayPlan {
        profile,
        start,
        pv: pv_nodes.into_iter().zip(pv_mw).collect(),
        ratings,
    }))
}
