//! The three-phase closed-loop model against references outside its code: a
//! two-bus coupled feeder worked by hand, central finite differences of the
//! unbalanced power flow on the IEEE 13- and 123-node feeders, and the
//! single-phase LinDistFlow model of the feeder a balanced copy was made of.

mod common;

use gridpoll::feeder::opendss::load_feeder;
use gridpoll::feeder::phased::{
    line_yprim, resolve_nodes, source_thevenin, BranchKind, Builder, Conductor, LoadModel,
    Operating, PfSettings, PhasedModel, PhasedNetwork, PhasedSpec, C,
};
use gridpoll::feeder::{
    build_feeder_model, feeder_from_case, read_case, Dynamics, ModelSpec, SensorSpec,
};

fn tight() -> PfSettings {
    PfSettings {
        tolerance_pu: 1e-12,
        max_iterations: 500,
    }
}

fn solve(net: &PhasedNetwork, op: &Operating) -> Vec<C> {
    let mut v = Vec::new();
    let out = net.solve(op, &mut v, &tight()).expect("solves");
    assert!(out.converged, "{out:?}");
    v
}

fn spec(der_nodes: Vec<usize>, meters: Vec<(usize, f64)>) -> PhasedSpec {
    PhasedSpec {
        rho: 0.97,
        walk_step: 0.03,
        der_nodes,
        der_step_mvar: 0.05,
        meters,
        pv_nodes: Vec::new(),
        voltage_unit_pu: 0.01,
        noise_floor_std_pu: 1e-4,
        load_step: 0.2,
        deviation_weight: 1.0,
        der_cost: 5.0,
    }
}

/// Oracle: the closed form of a two-bus feeder worked by hand. A stiff
/// source (`Z_s = r_s I`) feeds bus `r` through a coupled line `Z`; at no
/// load every node sits at the source's balanced voltage `v₀∠θ_p`, and a
/// current `dI` injected at `r` moves the voltages by `(Z + Z_s) dI`, so a
/// power `s` injected at phase `p` moves `|V_i|` by
/// `Re(e^{j(θ_p−θ_i)} Z_ip s*) / v₀` volts. Hence `B` (an injection of
/// `j·step`), the walk's `S_P` (`s = −P₀`) and `S_Q` (`s = −jQ₀`), `Q`,
/// `x₀` and `P₀` by hand; `H` picks the metered node.
#[test]
fn two_bus_model_is_its_hand_worked_closed_form() {
    let r = [[0.30, 0.10, 0.09], [0.10, 0.32, 0.11], [0.09, 0.11, 0.31]];
    let x = [[0.80, 0.31, 0.26], [0.31, 0.83, 0.29], [0.26, 0.29, 0.79]];
    let rs = 1e-3;
    let kv = 12.47;
    let v0 = kv * 1000.0 / 3f64.sqrt();
    let mut b = Builder::new("two-bus");
    let (s, rb) = (b.bus("s"), b.bus("r"));
    let flat: Vec<f64> = r.iter().flatten().copied().collect();
    let flat_x: Vec<f64> = x.iter().flatten().copied().collect();
    let y = line_yprim(&flat, &flat_x, &[0.0; 9], 3, 0.0).unwrap();
    let mut cs: Vec<Conductor> = (1..=3).map(|p| Conductor { bus: s, node: p }).collect();
    cs.extend((1..=3).map(|p| Conductor { bus: rb, node: p }));
    b.branch("Line.l", BranchKind::Line, cs, y);
    // An unbalanced constant-power load on phases 1 and 3 of r.
    let loads = [(1u32, C::new(400e3, 150e3)), (3, C::new(250e3, 90e3))];
    for (p, s0) in loads {
        let model = LoadModel::opendss(1, (1.0, 2.0), 0.0, 100.0, 0.0);
        let el = (
            Conductor { bus: rb, node: p },
            Conductor { bus: rb, node: 0 },
            s0,
            v0,
        );
        b.load(&format!("Load.{p}"), rb, false, model, vec![el]);
    }
    let zs = C::new(rs, 0.0);
    let (ys, e) = source_thevenin(zs, zs, kv, 1.0, 0.0).unwrap();
    b.source(s, [1, 2, 3], ys, e);
    let net = b.finish(&[kv]).unwrap();
    let op = Operating::no_load(&net);
    let v = solve(&net, &op);
    let node = |p: u8| net.node("r", p).unwrap();
    let ders = vec![node(2), node(3)];
    let sp = spec(ders.clone(), vec![(node(1), 0.002), (node(3), 0.005)]);
    let m = PhasedModel::build(&net, &op, &v, &sp).unwrap();
    // States: the three nodes of r (the source bus is not a state).
    assert_eq!(m.labels, ["r.1", "r.2", "r.3"]);
    let theta = [0.0f64, -120.0, 120.0].map(|d| d.to_radians());
    let z = |i: usize, k: usize| C::new(r[i][k] + if i == k { rs } else { 0.0 }, x[i][k]);
    // d|V_i| in p.u. per injected `s` at phase k (0-based).
    let response = |i: usize, k: usize, s: C| {
        (C::from_polar(1.0, theta[k] - theta[i]) * z(i, k) * s.conj()).re / (v0 * v0)
    };
    let unit = 1.0 / sp.voltage_unit_pu;
    let step_var = sp.der_step_mvar * 1e6;
    for (c, k) in [1usize, 2].into_iter().enumerate() {
        for i in 0..3 {
            let want = response(i, k, C::new(0.0, step_var)) * unit;
            assert!(
                (m.b[(i, c)] - want).abs() < 1e-9 * want.abs().max(1e-3),
                "B[{i},{c}] = {} vs {want}",
                m.b[(i, c)]
            );
        }
    }
    // The walk: S_P and S_Q per element, then Q, x0 and P0.
    let mut cols_p = Vec::new();
    let mut cols_q = Vec::new();
    for (p, s0) in loads {
        let k = p as usize - 1;
        cols_p.push(
            (0..3)
                .map(|i| response(i, k, -s0.re * C::new(1.0, 0.0)))
                .collect::<Vec<_>>(),
        );
        cols_q.push(
            (0..3)
                .map(|i| response(i, k, C::new(0.0, -s0.im)))
                .collect::<Vec<_>>(),
        );
    }
    let floor = (sp.noise_floor_std_pu * unit).powi(2);
    for i in 0..3 {
        let x0: f64 = (0..2)
            .map(|e| (cols_p[e][i] + cols_q[e][i]) * sp.load_step * unit)
            .sum();
        assert!((m.x0[i] - x0).abs() < 1e-9, "x0[{i}] {} vs {x0}", m.x0[i]);
        for j in 0..3 {
            let spread: f64 = (0..2)
                .map(|e| cols_p[e][i] * cols_p[e][j] + cols_q[e][i] * cols_q[e][j])
                .sum::<f64>()
                * unit
                * unit;
            let diag = if i == j { floor } else { 0.0 };
            let q = spread * sp.walk_step.powi(2) + diag;
            assert!(
                (m.q[(i, j)] - q).abs() < 1e-9 * q.abs().max(1e-6),
                "Q[{i},{j}]"
            );
            let x0j: f64 = (0..2)
                .map(|e| (cols_p[e][j] + cols_q[e][j]) * sp.load_step * unit)
                .sum();
            let p0 = spread * sp.load_step.powi(2) + x0 * x0j + diag;
            assert!(
                (m.p0[(i, j)] - p0).abs() < 1e-9 * p0.abs().max(1e-6),
                "P0[{i},{j}]"
            );
            let a = if i == j { sp.rho } else { 0.0 };
            assert_eq!(m.a[(i, j)], a);
        }
    }
    // Meters: one node each, R = (std/unit)².
    assert_eq!(m.sensors[0].name, "Vr.1");
    assert_eq!(
        m.sensors[1].h.iter().copied().collect::<Vec<_>>(),
        [0.0, 0.0, 1.0]
    );
    assert!((m.sensors[1].r[(0, 0)] - (0.005f64 * unit).powi(2)).abs() < 1e-12);
}

/// The largest gap between the linearisation's prediction and a central
/// difference of the power flow, over every node, for a 1 kVAr step at each
/// of `nodes` and a 1e-3 step of each load element's multipliers.
fn largest_fd_gap(net: &PhasedNetwork, nodes: &[usize]) -> (f64, f64) {
    let op = Operating::default();
    let v = solve(net, &op);
    let lin = net.linearise(&op, &v).expect("regular");
    let n = net.nodes.len();
    let mags =
        |v: &[C]| -> Vec<f64> { (0..n).map(|k| v[k].norm() / net.base_volts()[k]).collect() };
    let mut worst_q: f64 = 0.0;
    let q = 1000.0;
    for &k in nodes {
        let at = |sign: f64| {
            let mut inj = vec![C::new(0.0, 0.0); n];
            inj[k] = C::new(0.0, sign * q);
            let mut w = v.clone();
            let out = net
                .solve(
                    &Operating {
                        injection: inj,
                        ..Operating::default()
                    },
                    &mut w,
                    &tight(),
                )
                .unwrap();
            assert!(out.converged, "{}: {out:?}", net.label(k));
            mags(&w)
        };
        let (up, down) = (at(1.0), at(-1.0));
        let pred = lin.per_var(k);
        for i in 0..n {
            let fd = (up[i] - down[i]) / 2.0;
            worst_q = worst_q.max((pred[i] * q - fd).abs());
        }
    }
    let mut worst_e: f64 = 0.0;
    let h = 1e-3;
    let elements = lin.n_elements();
    for e in 0..elements {
        for reactive in [false, true] {
            let at = |sign: f64| {
                let mut scale = vec![(1.0, 1.0); elements];
                if reactive {
                    scale[e].1 += sign * h;
                } else {
                    scale[e].0 += sign * h;
                }
                let mut w = v.clone();
                net.solve(
                    &Operating {
                        element_scale: scale,
                        ..Operating::default()
                    },
                    &mut w,
                    &tight(),
                )
                .unwrap();
                mags(&w)
            };
            let (up, down) = (at(1.0), at(-1.0));
            let pred = lin.per_element(e, reactive);
            for i in 0..n {
                worst_e = worst_e.max((pred[i] * h - (up[i] - down[i]) / 2.0).abs());
            }
        }
    }
    (worst_q, worst_e)
}

/// Oracle: central finite differences of the unbalanced power flow (solved
/// to 1e-13 p.u.), a second route to the same derivative: for a 1 kVAr step
/// at every node off the source bus, the linearisation's Δ|V| at every
/// node is within 1e-8 p.u. of the difference (the floor asked of the model
/// is 1e-6); likewise for a 1e-3 step of every load element's active and
/// reactive multiplier. IEEE 13 has constant-power, constant-current and
/// constant-impedance, wye and delta loads, regulators and a delta-wye
/// transformer; IEEE 123 is the feeder the study runs on. The nodes of a
/// delta-only bus are left out (a 1 kVAr step moves them by more than 0.01
/// p.u.: they float), and the test names them.
#[test]
fn linearisation_matches_central_differences_of_the_power_flow() {
    for rel in [
        "ieee13-published-taps.dss",
        "IEEETestCases/123Bus/Run_IEEE123Bus.DSS",
    ] {
        let f = load_feeder(&common::root().join("scenarios/data/opendss").join(rel)).unwrap();
        let net = &f.imported.network;
        let op = Operating::default();
        let lin = net.linearise(&op, &solve(net, &op)).unwrap();
        let (grounded, floating): (Vec<usize>, Vec<usize>) = (0..net.nodes.len())
            .filter(|&k| net.nodes[k].bus != net.source.bus)
            .partition(|&k| lin.per_var(k)[k] * 1e3 < 0.01);
        let floating: Vec<String> = floating.iter().map(|&k| net.label(k)).collect();
        // IEEE 123's bus 610 hangs off the delta–delta XFM1: no path to
        // ground, so a phase-to-ground injection there has no meaning (the
        // model refuses a DER on it).
        let want: &[&str] = if rel.contains("123") {
            &["610.1", "610.2", "610.3"]
        } else {
            &[]
        };
        assert_eq!(floating, want, "{rel}: nodes without a path to ground");
        let firmest = grounded
            .iter()
            .map(|&k| lin.per_var(k)[k] * 1e3)
            .fold(0.0, f64::max);
        assert!(
            firmest < 1e-3,
            "{rel}: a grounded node moves {firmest} p.u./kVAr"
        );
        let nodes = grounded;
        let (q, e) = largest_fd_gap(net, &nodes);
        eprintln!("{rel}: largest gap {q:.2e} p.u. (1 kVAr), {e:.2e} p.u. (loads)");
        assert!(q < 1e-8, "{rel}: {q:e} p.u. off for a 1 kVAr step");
        assert!(e < 1e-8, "{rel}: {e:e} p.u. off for a load step");
    }
}

/// Oracle: the single-phase model of case33bw (LinDistFlow's `R` and `X`
/// from the branch table, `build_feeder_model`). A balanced copy with
/// uncoupled phases, linearised at no load (where the AC derivative is
/// LinDistFlow's exactly), has per phase the single-phase `A`, `B` (a
/// phase's DER of a third of the step: the per-phase base is a third of the
/// three-phase one), `Q`, `x₀`, the diagonal blocks of `P₀`, and `H`, `R`;
/// `B` and `Q` couple no two phases.
#[test]
fn a_balanced_feeder_reduces_to_the_single_phase_model() {
    let case = read_case(&common::root().join("scenarios/data/matpower/case33bw.m")).unwrap();
    let (feeder, _) = feeder_from_case(&case).unwrap();
    let ders = [12usize, 18, 25, 33];
    let meters = [(6usize, 0.001), (18, 0.005), (30, 0.003)];
    let single = build_feeder_model(
        &feeder,
        &ModelSpec {
            dynamics: Dynamics::LoadWalk {
                rho: 0.97,
                step: 0.03,
            },
            der_buses: ders.to_vec(),
            der_step_mvar: 0.15,
            sensors: meters
                .iter()
                .map(|&(bus, s)| SensorSpec {
                    bus,
                    noise_std_pu: s,
                })
                .collect(),
            voltage_unit_pu: 0.01,
            noise_floor_std_pu: 1e-4,
            load_step: 0.2,
            deviation_weight: 1.0,
            der_cost: 5.0,
        },
    )
    .unwrap();
    let net = common::balanced::balanced_copy(&feeder);
    let op = Operating::no_load(&net);
    let v = solve(&net, &op);
    let names = |buses: &[usize], p: u8| -> Vec<String> {
        buses.iter().map(|b| format!("{b}.{p}")).collect()
    };
    let der_nodes: Vec<usize> = (1..=3u8)
        .flat_map(|p| resolve_nodes(&net, &names(&ders, p)).unwrap())
        .collect();
    let meter_nodes: Vec<(usize, f64)> = (1..=3u8)
        .flat_map(|p| {
            let at = resolve_nodes(&net, &names(&meters.map(|m| m.0), p)).unwrap();
            at.into_iter().zip(meters.map(|m| m.1)).collect::<Vec<_>>()
        })
        .collect();
    let mut sp = spec(der_nodes, meter_nodes);
    sp.der_step_mvar = 0.15 / 3.0;
    let three = PhasedModel::build(&net, &op, &v, &sp).unwrap();
    // State index of bus id `b` (single-phase index `i`) on phase p.
    let n1 = single.state_buses.len();
    let at = |i: usize, p: u8| -> usize {
        let label = format!("{}.{p}", single.state_buses[i]);
        three.labels.iter().position(|l| *l == label).unwrap()
    };
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-7 * b.abs().max(1e-3),
            "{what}: three-phase {a} vs single-phase {b}"
        )
    };
    let m = ders.len();
    for p in 1..=3u8 {
        for pp in 1..=3u8 {
            for i in 0..n1 {
                for c in 0..m {
                    let got = three.b[(at(i, p), (pp as usize - 1) * m + c)];
                    let want = if p == pp { single.b[(i, c)] } else { 0.0 };
                    close(got, want, &format!("B[{i}.{p}, {c}.{pp}]"));
                }
                for j in 0..n1 {
                    let got = three.q[(at(i, p), at(j, pp))];
                    let want = if p == pp { single.q[(i, j)] } else { 0.0 };
                    close(got, want, &format!("Q[{i}.{p}, {j}.{pp}]"));
                    if p == pp {
                        close(three.p0[(at(i, p), at(j, p))], single.p0[(i, j)], "P0");
                        close(three.a[(at(i, p), at(j, p))], single.a[(i, j)], "A");
                    }
                }
            }
        }
        for i in 0..n1 {
            close(three.x0[at(i, p)], single.x0[i], "x0");
        }
        for (s, meter) in meters.iter().enumerate() {
            let t = &three.sensors[(p as usize - 1) * meters.len() + s];
            let o = &single.sensors[s];
            let i = single
                .state_buses
                .iter()
                .position(|b| *b == meter.0)
                .unwrap();
            assert_eq!(t.h[(0, at(i, p))], 1.0);
            assert_eq!(t.h.iter().filter(|v| **v != 0.0).count(), 1);
            close(t.r[(0, 0)], o.r[(0, 0)], "R");
        }
    }
}

/// Oracle: central differences of the unbalanced power flow in the load
/// multiplier and in a PV plant's output, a second route to the day's known
/// offset: a profile of multiplier `1 − h` (no PV) has the offset
/// `−(|V(1+h)| − |V(1−h)|)/2` at every node, and a PV plant of `P` at a
/// node (multiplier 1) the offset `(|V(+P)| − |V(−P)|)/2`, within 1e-9 p.u.
/// (1e-8 for the 10 kW plant, whose difference carries its third-order term);
/// the inverter at the PV node has the headroom `√(S² − P²)` of its rating.
#[test]
fn a_day_s_offset_is_the_power_flow_s_first_order_change() {
    use gridpoll::feeder::phased::PhasedDay;
    use gridpoll::feeder::Profile;
    let f = load_feeder(&common::root().join("scenarios/data/opendss/ieee13-published-taps.dss"))
        .unwrap();
    let net = &f.imported.network;
    let pv_node = net.node("675", 2).unwrap();
    let der = net.node("611", 3).unwrap();
    let mut sp = spec(vec![der, pv_node], vec![(der, 0.005)]);
    sp.pv_nodes = vec![pv_node];
    let op = Operating::default();
    let v = solve(net, &op);
    let model = PhasedModel::build(net, &op, &v, &sp).unwrap();
    let (h, pv_mw) = (1e-3, 0.02);
    // Slot 0: the load down by h; slot 1: PV at half its rating.
    let text = format!("slot,load,pv\n0,{},0\n1,1,0.5\n", 1.0 - h);
    let profile = Profile::parse(&text, "t.csv").unwrap();
    let day = PhasedDay::new(
        &profile,
        0,
        2,
        0.25,
        &[(pv_node, pv_mw)],
        &[(der, None), (pv_node, Some(0.05))],
    )
    .unwrap();
    let mags = |op: &Operating| -> Vec<f64> {
        let w = solve(net, op);
        model
            .state_nodes
            .iter()
            .map(|&k| w[k].norm() / net.base_volts()[k])
            .collect()
    };
    let elements = net.load_elements().count();
    let scaled = |m: f64| Operating {
        element_scale: vec![(m, m); elements],
        ..Operating::default()
    };
    let (up, down) = (mags(&scaled(1.0 + h)), mags(&scaled(1.0 - h)));
    let offset = day.offset_pu(&model, 0);
    let p = pv_mw * 0.5 * 1e6;
    let injected = |sign: f64| {
        let mut inj = vec![C::new(0.0, 0.0); net.nodes.len()];
        inj[pv_node] = C::new(sign * p, 0.0);
        Operating {
            injection: inj,
            ..Operating::default()
        }
    };
    let (plus, minus) = (mags(&injected(1.0)), mags(&injected(-1.0)));
    let with_pv = day.offset_pu(&model, 1);
    for i in 0..model.state_nodes.len() {
        let fd = -(up[i] - down[i]) / 2.0;
        assert!((offset[i] - fd).abs() < 1e-9, "load: {} vs {fd}", offset[i]);
        let fd = (plus[i] - minus[i]) / 2.0;
        assert!((with_pv[i] - fd).abs() < 1e-8, "PV: {} vs {fd}", with_pv[i]);
    }
    assert!(
        offset.iter().any(|o| o.abs() > 1e-6),
        "the load moved the voltages"
    );
    assert!(
        with_pv.iter().any(|o| o.abs() > 1e-5),
        "the PV moved the voltages"
    );
    assert_eq!(day.q_headroom_mvar(0, 0), None);
    let q = day.q_headroom_mvar(1, 1).unwrap();
    assert!(
        (q - (0.05f64.powi(2) - 0.01f64.powi(2)).sqrt()).abs() < 1e-12,
        "{q}"
    );
    assert_eq!(day.q_headroom_mvar(0, 1), Some(0.05));
}
