//! The summary of a three-phase feeder read from an OpenDSS script, as text
//! and JSON: what `gridpoll feeder --opendss` and `gridpoll check` (on a
//! scenario with `[feeder] opendss = …`) print — buses, nodes per phase,
//! loads by model and connection, transformers, regulators and their taps,
//! capacitors, open switches, the skipped commands, and the nominal power
//! flow (losses, extreme voltages, and with `nodes` every node's voltage).

use crate::feeder::opendss::{DssCircuit, LoadConn, ThreePhaseFeeder};
use crate::feeder::phased::{BranchKind, NodeVoltage};
use serde_json::{json, Value};

fn model_name(m: u8) -> &'static str {
    match m {
        1 => "constant P, Q",
        2 => "constant Z",
        4 => "CVR: P ∝ |V|, Q ∝ |V|²",
        _ => "constant |I|",
    }
}

/// Loads grouped by (model, connection): count, kW, kvar.
fn load_groups(c: &DssCircuit) -> Vec<(u8, &'static str, usize, f64, f64)> {
    let mut out: Vec<(u8, &'static str, usize, f64, f64)> = Vec::new();
    for l in c.loads.iter().filter(|l| l.enabled) {
        let conn = match l.conn {
            LoadConn::Wye => "wye",
            LoadConn::Delta => "delta",
        };
        let (p, q) = l.kw_kvar();
        match out.iter_mut().find(|g| g.0 == l.model && g.1 == conn) {
            Some(g) => {
                g.2 += 1;
                g.3 += p;
                g.4 += q;
            }
            None => out.push((l.model, conn, 1, p, q)),
        }
    }
    out.sort_by(|a, b| (a.0, a.1).cmp(&(b.0, b.1)));
    out
}

/// Skipped commands grouped by what they are, with their first place.
fn skipped_groups(c: &DssCircuit) -> Vec<(String, usize, String)> {
    let mut out: Vec<(String, usize, String)> = Vec::new();
    for s in &c.skipped {
        match out.iter_mut().find(|g| g.0 == s.what) {
            Some(g) => g.1 += 1,
            None => out.push((s.what.clone(), 1, s.at.to_string())),
        }
    }
    out
}

fn extremes(v: &[NodeVoltage]) -> (usize, usize) {
    let mut lo = 0;
    let mut hi = 0;
    for (k, x) in v.iter().enumerate() {
        if x.pu < v[lo].pu {
            lo = k;
        }
        if x.pu > v[hi].pu {
            hi = k;
        }
    }
    (lo, hi)
}

/// Buses of the network the script's `BusCoords` place.
fn placed_buses(f: &ThreePhaseFeeder) -> usize {
    f.bus_xy().iter().flatten().count()
}

fn conn_word(delta: bool) -> &'static str {
    if delta {
        "delta"
    } else {
        "wye"
    }
}

/// The feeder summary as JSON; `nodes` adds `node_voltages`.
pub fn three_phase_json(f: &ThreePhaseFeeder, file: &str, nodes: bool) -> Value {
    let c = &f.circuit;
    let net = &f.imported.network;
    let nv = net.node_voltages(&f.voltages);
    let (lo, hi) = extremes(&nv);
    let [a, b, cc] = net.nodes_per_phase();
    let count = |k: BranchKind| net.branches.iter().filter(|b| b.kind == k).count();
    let (r1, x1, r0, x0) = c.source.sequence_ohms();
    let regulated: Vec<&str> = c
        .regcontrols
        .iter()
        .map(|r| r.transformer.as_str())
        .collect();
    let transformer = |t: &crate::feeder::opendss::Transformer| {
        json!({
            "name": t.name,
            "phases": t.phases,
            "buses": t.windings.iter().map(|w| w.bus.to_string()).collect::<Vec<_>>(),
            "conns": t.windings.iter().map(|w| conn_word(w.delta)).collect::<Vec<_>>(),
            "kv": t.windings.iter().map(|w| w.kv).collect::<Vec<_>>(),
            "kva": t.windings[0].kva,
            "taps": t.windings.iter().map(|w| w.tap).collect::<Vec<_>>(),
            "xhl_pct": t.xhl_pct,
            "r_pct": t.windings.iter().map(|w| w.r_pct).collect::<Vec<_>>(),
        })
    };
    let transformers: Vec<Value> = c
        .transformers
        .iter()
        .filter(|t| t.enabled && !regulated.contains(&t.name.as_str()))
        .map(transformer)
        .collect();
    let regulators: Vec<Value> = c
        .transformers
        .iter()
        .filter(|t| t.enabled && regulated.contains(&t.name.as_str()))
        .map(|t| {
            let mut v = transformer(t);
            let controls: Vec<Value> = c
                .regcontrols
                .iter()
                .filter(|r| r.transformer == t.name)
                .map(|r| {
                    json!({
                        "name": r.name,
                        "winding": r.winding,
                        "vreg": r.vreg,
                        "band": r.band,
                        "ptratio": r.ptratio,
                        "ctprim": r.ctprim,
                        "r": r.r,
                        "x": r.x,
                        "maxtapchange": r.maxtapchange,
                    })
                })
                .collect();
            v["bank"] = json!(t.bank);
            v["regcontrols"] = json!(controls);
            v
        })
        .collect();
    let capacitors: Vec<Value> = c
        .capacitors
        .iter()
        .filter(|x| x.enabled)
        .map(|x| {
            json!({
                "name": x.name,
                "bus": x.bus1.to_string(),
                "phases": x.phases,
                "conn": conn_word(x.delta),
                "kvar": x.kvar,
                "kv": x.kv,
                "in_service": x.on,
            })
        })
        .collect();
    let (total_kw, total_kvar) = c
        .loads
        .iter()
        .filter(|l| l.enabled)
        .map(|l| l.kw_kvar())
        .fold((0.0, 0.0), |s, x| (s.0 + x.0, s.1 + x.1));
    let groups: Vec<Value> = load_groups(c)
        .into_iter()
        .map(|(m, conn, n, p, q)| json!({"model": m, "conn": conn, "count": n, "kw": p, "kvar": q}))
        .collect();
    let skipped: Vec<Value> = c
        .skipped
        .iter()
        .map(|s| json!({"at": s.at.to_string(), "what": s.what, "text": s.text}))
        .collect();
    let opened: Vec<Value> = f
        .imported
        .opened
        .iter()
        .map(|(e, t, what)| json!({"element": e, "terminal": t, "effect": what}))
        .collect();
    let t = &f.totals;
    let mut out = json!({
        "file": file,
        "circuit": c.name,
        "files_read": c.files,
        "frequency_hz": c.frequency,
        "voltage_bases_kv": c.voltage_bases_kv,
        "buses": net.buses.len(),
        "nodes": net.nodes.len(),
        "nodes_per_phase": {"a": a, "b": b, "c": cc},
        "source": {
            "bus": c.source.bus1.to_string(),
            "kv": c.source.base_kv,
            "pu": c.source.pu,
            "angle_deg": c.source.angle_deg,
            "z1_ohm": [r1, x1],
            "z0_ohm": [r0, x0],
        },
        "lines": count(BranchKind::Line),
        "switches": count(BranchKind::Switch),
        "transformers": transformers,
        "regulators": regulators,
        "taps_fixed": true,
        "control_mode": c.control_mode,
        "capacitors": capacitors,
        "loads": {
            "count": c.loads.iter().filter(|l| l.enabled).count(),
            "kw": total_kw,
            "kvar": total_kvar,
            "load_mult": c.load_mult,
            "groups": groups,
        },
        "opened": opened,
        "disabled": f.imported.disabled,
        "capacitors_out": f.imported.capacitors_out,
        "skipped": skipped,
        "bus_coordinates": {"given": c.bus_coords.len(), "buses_placed": placed_buses(f)},
        "power_flow": {
            "converged": f.outcome.converged,
            "iterations": f.outcome.iterations,
            "max_change_pu": f.outcome.max_change_pu,
            "source_kw": t.source.re / 1000.0,
            "source_kvar": t.source.im / 1000.0,
            "load_kw": t.loads.re / 1000.0,
            "load_kvar": t.loads.im / 1000.0,
            "losses_kw": t.losses.re / 1000.0,
            "losses_kvar": t.losses.im / 1000.0,
            "capacitor_kvar": t.shunts.im / 1000.0,
            "min_pu": {"node": format!("{}.{}", nv[lo].bus, nv[lo].phase), "pu": nv[lo].pu},
            "max_pu": {"node": format!("{}.{}", nv[hi].bus, nv[hi].phase), "pu": nv[hi].pu},
        },
    });
    if nodes {
        out["node_voltages"] = nv
            .iter()
            .enumerate()
            .map(|(k, x)| {
                json!({
                    "node": format!("{}.{}", x.bus, x.phase),
                    "pu": x.pu,
                    "angle_deg": x.angle_deg,
                    "kv_base": net.buses[net.nodes[k].bus].kv_base,
                })
            })
            .collect::<Vec<_>>()
            .into();
    }
    out
}

/// The feeder summary as text (indented two spaces, one topic a line).
pub fn three_phase_text(f: &ThreePhaseFeeder, file: &str) -> String {
    let c = &f.circuit;
    let net = &f.imported.network;
    let nv = net.node_voltages(&f.voltages);
    let (lo, hi) = extremes(&nv);
    let [a, b, cc] = net.nodes_per_phase();
    let count = |k: BranchKind| net.branches.iter().filter(|b| b.kind == k).count();
    let mut s = String::new();
    let files = if c.files.len() == 1 {
        String::new()
    } else {
        format!("; {} files read", c.files.len())
    };
    s += &format!("  three-phase feeder '{}' ({file}{files})\n", c.name);
    s += &format!(
        "  buses {}, nodes {} (phase a {a}, b {b}, c {cc}); voltage bases {} kV\n",
        net.buses.len(),
        net.nodes.len(),
        c.voltage_bases_kv
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let (r1, x1, r0, x0) = c.source.sequence_ohms();
    s += &format!(
        "  source: {} {} kV at {} pu, {}°; Z1 = {:.4} + j{:.4} Ω, Z0 = {:.4} + j{:.4} Ω\n",
        c.source.bus1, c.source.base_kv, c.source.pu, c.source.angle_deg, r1, x1, r0, x0
    );
    s += &format!(
        "  lines {}, switches {}\n",
        count(BranchKind::Line),
        count(BranchKind::Switch)
    );
    let regulated: Vec<&str> = c
        .regcontrols
        .iter()
        .map(|r| r.transformer.as_str())
        .collect();
    for t in c.transformers.iter().filter(|t| t.enabled) {
        let w = &t.windings;
        let line = format!(
            "{} {}-phase {} kVA: {} {} kV {} / {} {} kV {}, taps {} / {}",
            t.name,
            t.phases,
            w[0].kva,
            w[0].bus,
            w[0].kv,
            conn_word(w[0].delta),
            w[1].bus,
            w[1].kv,
            conn_word(w[1].delta),
            w[0].tap,
            w[1].tap
        );
        if regulated.contains(&t.name.as_str()) {
            let ctl: Vec<String> = c
                .regcontrols
                .iter()
                .filter(|r| r.transformer == t.name)
                .map(|r| {
                    format!(
                        "RegControl.{} vreg {} band {} ptratio {} R {} X {}",
                        r.name, r.vreg, r.band, r.ptratio, r.r, r.x
                    )
                })
                .collect();
            s += &format!("  regulator {line} ({})\n", ctl.join("; "));
        } else {
            s += &format!("  transformer {line}\n");
        }
    }
    if !c.regcontrols.is_empty() {
        s += &format!(
            "  regulator taps held where the script leaves them: {} RegControl{} read, not run{}\n",
            c.regcontrols.len(),
            if c.regcontrols.len() == 1 { "" } else { "s" },
            c.control_mode
                .as_ref()
                .map_or(String::new(), |m| format!(" (Set ControlMode={m})"))
        );
    }
    for x in c.capacitors.iter().filter(|x| x.enabled) {
        s += &format!(
            "  capacitor {} on {}: {}-phase {} {} kvar at {} kV{}\n",
            x.name,
            x.bus1,
            x.phases,
            conn_word(x.delta),
            x.kvar,
            x.kv,
            if x.on { "" } else { " (switched out)" }
        );
    }
    let (kw, kvar) = c
        .loads
        .iter()
        .filter(|l| l.enabled)
        .map(|l| l.kw_kvar())
        .fold((0.0, 0.0), |s, x| (s.0 + x.0, s.1 + x.1));
    s += &format!(
        "  loads {}: {:.1} kW + {:.1} kvar{}\n",
        c.loads.iter().filter(|l| l.enabled).count(),
        kw,
        kvar,
        if c.load_mult == 1.0 {
            String::new()
        } else {
            format!(", times LoadMult {}", c.load_mult)
        }
    );
    for (m, conn, n, p, q) in load_groups(c) {
        s += &format!(
            "    model {m} ({}), {conn}: {n}, {p:.1} kW + {q:.1} kvar\n",
            model_name(m)
        );
    }
    for (e, t, what) in &f.imported.opened {
        s += &format!("  open: {e} terminal {t} ({what})\n");
    }
    for d in &f.imported.disabled {
        s += &format!("  disabled, left out: {d}\n");
    }
    if !c.bus_coords.is_empty() {
        s += &format!(
            "  bus coordinates (BusCoords): {} of {} buses placed, for the recording's drawing\n",
            placed_buses(f),
            f.imported.network.buses.len()
        );
    }
    let groups = skipped_groups(c);
    if !groups.is_empty() {
        let list: Vec<String> = groups
            .iter()
            .map(|(what, n, first)| {
                if *n == 1 {
                    format!("{what} ({first})")
                } else {
                    format!("{what} ×{n} (first {first})")
                }
            })
            .collect();
        s += &format!("  skipped, no effect on the network: {}\n", list.join(", "));
    }
    let t = &f.totals;
    s += &format!(
        "  power flow: {} in {} iterations (last change {:.1e} pu); source {:.2} kW + {:.2} kvar, \
         losses {:.2} kW + {:.2} kvar\n",
        if f.outcome.converged {
            "converged"
        } else {
            "NOT converged"
        },
        f.outcome.iterations,
        f.outcome.max_change_pu,
        t.source.re / 1000.0,
        t.source.im / 1000.0,
        t.losses.re / 1000.0,
        t.losses.im / 1000.0
    );
    s += &format!(
        "  lowest {}.{} at {:.4} pu, highest {}.{} at {:.4} pu\n",
        nv[lo].bus, nv[lo].phase, nv[lo].pu, nv[hi].bus, nv[hi].phase, nv[hi].pu
    );
    s
}

/// Every node's voltage, one a line.
pub fn node_voltage_table(f: &ThreePhaseFeeder) -> String {
    let net = &f.imported.network;
    let nv = net.node_voltages(&f.voltages);
    let width = nv.iter().map(|x| x.bus.len() + 2).max().unwrap_or(4).max(4);
    let mut s = format!(
        "{:<width$}  {:>8}  {:>9}  {:>8}\n",
        "node", "pu", "angle °", "kV base"
    );
    for (k, x) in nv.iter().enumerate() {
        s += &format!(
            "{:<width$}  {:>8.5}  {:>9.3}  {:>8}\n",
            format!("{}.{}", x.bus, x.phase),
            x.pu,
            x.angle_deg,
            net.buses[net.nodes[k].bus].kv_base
        );
    }
    s
}

/// What `gridpoll check` adds for a scenario on a three-phase feeder: the
/// network and its power flow, then the model's states, DERs and meters.
pub fn check_text(p: &crate::feeder::opendss::PhasedInfo) -> String {
    let ders: Vec<String> = p
        .der_labels()
        .iter()
        .zip(&p.der_q_limits_mvar)
        .map(|(l, q)| format!("{l} ±{}", q.1))
        .collect();
    let lo = p.v_op.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = p.v_op.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!(
        "  three-phase model: {} states (the nodes off the source bus), |V| at the operating \
         point {lo:.4}–{hi:.4} p.u.; load walk rho = {}, step {} per element's P and Q\n  \
         DERs{} ({} MVAr a step, limits MVAr): {}\n  zero state: {}\n{}{}",
        p.labels.len(),
        p.spec.rho,
        p.spec.walk_step,
        if p.default_ders {
            " (default: every phase of the largest loads)"
        } else {
            ""
        },
        p.spec.der_step_mvar,
        ders.join(", "),
        match p.v_ref.reference() {
            None => "the operating point (v_ref = \"operating-point\")".to_string(),
            Some(v) if v.iter().all(|x| *x == v[0]) =>
                format!("v_ref = {} p.u. at every node", v[0]),
            Some(_) => "v_ref per node".to_string(),
        },
        p.day.as_ref().map_or(String::new(), |d| day_text(p, d)),
        three_phase_text(&p.feeder, &p.path.display().to_string())
    )
}

/// A day's line of `check` on a three-phase feeder: the profile's rows, the
/// PV placed and the inverters' least headroom.
fn day_text(
    p: &crate::feeder::opendss::PhasedInfo,
    d: &crate::feeder::phased::PhasedDay,
) -> String {
    let (lo, hi) = d
        .load
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), m| {
            (a.min(*m), b.max(*m))
        });
    let pv: f64 = d.pv_sites.iter().map(|s| s.1).sum();
    let least = (0..d.slots)
        .flat_map(|k| {
            (0..d.ders.len()).filter_map(move |j| d.q_headroom_mvar(k, j).map(|q| (q, k, j)))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let labels = p.der_labels();
    format!(
        "  day: {} rows {}..{} ({} min slots), load multiplier {lo:.3}–{hi:.3}; PV {pv:.3} MW at {} \
         nodes{}\n",
        d.source,
        d.start,
        d.start + d.slots,
        d.slot_hours * 60.0,
        d.pv_sites.len(),
        least.map_or(String::new(), |(q, k, j)| format!(
            "; least inverter headroom {q:.4} MVAr ({} in slot {k})",
            labels[j]
        ))
    )
}

/// The JSON `check` adds under `three_phase` for a three-phase feeder.
pub fn check_json(p: &crate::feeder::opendss::PhasedInfo) -> Value {
    json!({
        "states": p.labels,
        "ders": p.der_labels().iter().zip(&p.der_q_limits_mvar).map(|(l, q)| json!({
            "node": l, "q_min_mvar": q.0, "q_max_mvar": q.1,
        })).collect::<Vec<_>>(),
        "default_ders": p.default_ders,
        "der_step_mvar": p.spec.der_step_mvar,
        "rho": p.spec.rho,
        "walk_step": p.spec.walk_step,
        "v_ref": match p.v_ref.reference() {
            None => json!("operating-point"),
            Some(v) if v.iter().all(|x| *x == v[0]) => json!(v[0]),
            Some(v) => json!(v),
        },
        "feeder": three_phase_json(&p.feeder, &p.path.display().to_string(), false),
    })
}
