//! The three-phase network and its power flow on hand-worked cases: a
//! coupled two-bus line against Kirchhoff's voltage law `V_r = V_s − Z I`,
//! wye and delta loads of the same power against their closed forms, each
//! load model's voltage dependence, transformers against their per-unit
//! equivalents and their 30° shifts, the power balance, warm starts,
//! injections and multipliers against a second formulation, an open switch,
//! and a balanced three-phase copy of a MATPOWER feeder against the
//! single-phase AC power flow.

mod common;

use gridpoll::feeder::opendss::{network, parse_script, DssSource};
use gridpoll::feeder::phased::{Operating, PfSettings, PhasedNetwork, C};
use gridpoll::feeder::{feeder_from_case, read_case, AcPowerFlow};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Scripts held in memory, by path.
struct Mem(HashMap<PathBuf, String>);

impl DssSource for Mem {
    fn read(&self, path: &Path) -> Result<String, String> {
        self.0
            .get(path)
            .cloned()
            .ok_or_else(|| "no such file".into())
    }
}

fn net_of(script: &str) -> PhasedNetwork {
    let src = Mem(HashMap::from([(
        PathBuf::from("t.dss"),
        script.to_string(),
    )]));
    let c = parse_script(Path::new("t.dss"), &src).expect("script reads");
    network(&c).expect("network builds").network
}

fn solve(net: &PhasedNetwork, op: &Operating) -> Vec<C> {
    let mut v = Vec::new();
    let out = net
        .solve(op, &mut v, &PfSettings::default())
        .expect("solves");
    assert!(out.converged, "{out:?}");
    v
}

fn node(net: &PhasedNetwork, bus: &str, phase: u8) -> usize {
    net.node(bus, phase)
        .unwrap_or_else(|| panic!("node {bus}.{phase}"))
}

/// A stiff 12.47 kV source (0.1 mΩ) on bus `s`.
const STIFF: &str = "New Circuit.t basekv=12.47 pu=1.0 bus1=s R1=0.0001 X1=0 R0=0.0001 X0=0\n";

const R: [[f64; 3]; 3] = [[0.30, 0.10, 0.09], [0.10, 0.32, 0.11], [0.09, 0.11, 0.31]];
const X: [[f64; 3]; 3] = [[0.80, 0.31, 0.26], [0.31, 0.83, 0.29], [0.26, 0.29, 0.79]];

fn matrix_text(m: &[[f64; 3]; 3]) -> String {
    format!(
        "({} | {} {} | {} {} {})",
        m[0][0], m[1][0], m[1][1], m[2][0], m[2][1], m[2][2]
    )
}

/// The coupled line s → r: R, X in ohms (length 1, units none), no charging.
fn line(bus1: &str, bus2: &str) -> String {
    format!(
        "New Line.l bus1={bus1} bus2={bus2} phases=3 rmatrix={} xmatrix={} \
         cmatrix=(0 | 0 0 | 0 0 0) length=1\n",
        matrix_text(&R),
        matrix_text(&X)
    )
}

/// Oracle: Kirchhoff's voltage law along the line, `V_r = V_s − Z I`, with
/// each phase's current computed by hand from its constant-power load,
/// `I_k = (S_k / V_r,k)*`, for an unbalanced load on a coupled line.
#[test]
fn two_bus_line_obeys_kvl_with_the_load_currents_by_hand() {
    let s = [
        C::new(400e3, 150e3),
        C::new(250e3, 90e3),
        C::new(600e3, 300e3),
    ];
    let mut script = String::from(STIFF) + &line("s", "r");
    for (k, sk) in s.iter().enumerate() {
        script += &format!(
            "New Load.p{k} bus1=r.{} phases=1 kv=7.2 kw={} kvar={} model=1 vminpu=0.5\n",
            k + 1,
            sk.re / 1e3,
            sk.im / 1e3
        );
    }
    let net = net_of(&script);
    let v = solve(&net, &Operating::default());
    let vs: Vec<C> = (1..=3).map(|p| v[node(&net, "s", p)]).collect();
    let vr: Vec<C> = (1..=3).map(|p| v[node(&net, "r", p)]).collect();
    let i: Vec<C> = (0..3).map(|k| (s[k] / vr[k]).conj()).collect();
    for r in 0..3 {
        let drop: C = (0..3).map(|c| C::new(R[r][c], X[r][c]) * i[c]).sum();
        let err = (vs[r] - drop - vr[r]).norm();
        assert!(err < 1e-6, "phase {}: KVL off by {err} V", r + 1);
    }
    // The loads' power is what they were given (all in band).
    let t = net.totals(&Operating::default(), &v);
    let total: C = s.iter().sum();
    assert!((t.loads - total).norm() < 1e-3, "{} vs {}", t.loads, total);
}

/// Oracle: a balanced delta load of S per element draws, at balanced
/// voltages, the same line currents as a balanced wye load of S per phase
/// (`I_a = (S/V_ab)* − (S/V_ca)* = (S/V_a)*`), so the two give the same
/// voltages; and each is its closed form at the receiving end (KCL with the
/// line's currents recovered from the drop on an uncoupled line).
#[test]
fn wye_and_delta_loads_of_the_same_power_match_their_closed_forms() {
    let uncoupled = "New Line.l bus1=s bus2=r phases=3 rmatrix=(0.3 | 0 0.3 | 0 0 0.3) \
                     xmatrix=(0.8 | 0 0.8 | 0 0 0.8) cmatrix=(0 | 0 0 | 0 0 0) length=1\n";
    let wye = String::from(STIFF)
        + uncoupled
        + "New Load.y bus1=r phases=3 conn=wye kv=12.47 kw=1500 kvar=600 model=1 vminpu=0.5\n";
    let delta = String::from(STIFF)
        + uncoupled
        + "New Load.d bus1=r phases=3 conn=delta kv=12.47 kw=1500 kvar=600 model=1 vminpu=0.5\n";
    let (nw, nd) = (net_of(&wye), net_of(&delta));
    let (vw, vd) = (
        solve(&nw, &Operating::default()),
        solve(&nd, &Operating::default()),
    );
    let z = C::new(0.3, 0.8);
    let s = C::new(500e3, 200e3);
    for p in 1..=3u8 {
        let (a, b) = (node(&nw, "r", p), node(&nd, "r", p));
        assert!(
            (vw[a] - vd[b]).norm() < 1e-6,
            "phase {p}: wye and delta differ"
        );
        // Wye closed form: I = (S/V)*.
        let vs = vw[node(&nw, "s", p)];
        let i_line = (vs - vw[a]) / z;
        assert!((i_line - (s / vw[a]).conj()).norm() < 1e-8 * i_line.norm());
    }
    // Delta closed form, phase by phase: I_a = (S/V_ab)* − (S/V_ca)*.
    let v = |p: u8| vd[node(&nd, "r", p)];
    for (a, b, c) in [(1u8, 2u8, 3u8), (2, 3, 1), (3, 1, 2)] {
        let want = (s / (v(a) - v(b))).conj() - (s / (v(c) - v(a))).conj();
        let got = (vd[node(&nd, "s", a)] - v(a)) / z;
        assert!((got - want).norm() < 1e-8 * want.norm(), "delta phase {a}");
    }
}

/// Oracle: each model's closed form at the solved voltage — constant P, Q
/// draws S₀; constant Z, S₀|V/V₀|²; constant |I|, S₀|V/V₀|; CVR,
/// P₀|V/V₀| + jQ₀|V/V₀|² — with the load's current recovered from the
/// drop on an uncoupled line, at three source voltages.
#[test]
fn each_load_model_has_its_voltage_dependence_in_the_network() {
    for model in [1u8, 2, 4, 5] {
        for pu in [0.97, 1.0, 1.03] {
            let script = format!(
                "New Circuit.t basekv=12.47 pu={pu} bus1=s R1=0.0001 X1=0 R0=0.0001 X0=0\n\
                 New Line.l bus1=s.1 bus2=r.1 phases=1 r1=0.4 x1=0.9 c1=0 length=1\n\
                 New Load.m bus1=r.1 phases=1 kv=7.2 kw=300 kvar=120 model={model} \
                 vminpu=0.8 vmaxpu=1.2\n"
            );
            let net = net_of(&script);
            let v = solve(&net, &Operating::default());
            let (vs, vr) = (v[node(&net, "s", 1)], v[node(&net, "r", 1)]);
            let i = (vs - vr) / C::new(0.4, 0.9);
            let got = vr * i.conj();
            let r = vr.norm() / 7200.0;
            let (a, b) = match model {
                1 => (0.0, 0.0),
                2 => (2.0, 2.0),
                4 => (1.0, 2.0),
                _ => (1.0, 1.0),
            };
            let want = C::new(300e3 * r.powf(a), 120e3 * r.powf(b));
            assert!(
                (got - want).norm() < 1e-6 * want.norm(),
                "model {model} at {pu}: {got} vs {want}"
            );
        }
    }
}

/// Oracle: the per-unit equivalent of a delta–wye transformer feeding a
/// balanced constant-impedance load from a stiff source:
/// `V₂ = V₁ Z_L / (Z_L + Z_T)` with `Z_T = (r₁ + r₂) + j x` in per unit on
/// its rating, shifted 30° back (ANSI: the low side lags in Dy); and the
/// lead connection shifts it 30° forward.
#[test]
fn delta_wye_transformer_matches_its_per_unit_equivalent() {
    for (leadlag, shift) in [("lag", -30.0f64), ("lead", 30.0)] {
        let script = format!(
            "New Circuit.t basekv=12.47 pu=1.0 bus1=s R1=1e-7 X1=0 R0=1e-7 X0=0\n\
             New Transformer.t phases=3 windings=2 xhl=6 ppm=0 leadlag={leadlag}\n\
             ~ wdg=1 bus=s conn=delta kv=12.47 kva=1000 %r=0.5\n\
             ~ wdg=2 bus=lv conn=wye kv=4.16 kva=1000 %r=0.5\n\
             New Load.z bus1=lv phases=3 conn=wye kv=4.16 kw=600 kvar=300 model=2\n\
             Set VoltageBases=[12.47, 4.16]\n"
        );
        let net = net_of(&script);
        let v = solve(&net, &Operating::default());
        let zt = C::new(0.01, 0.06);
        // 600 + j300 kVA at 1 pu on 1000 kVA: Z_L = 1 / conj(0.6 + j0.3).
        let zl = C::new(1.0, 0.0) / C::new(0.6, -0.3);
        let want = zl / (zl + zt);
        for p in 1..=3u8 {
            let v1 = v[node(&net, "s", p)] / (12470.0 / 3f64.sqrt());
            let v2 = v[node(&net, "lv", p)] / (4160.0 / 3f64.sqrt());
            let ratio = v2 / v1;
            assert!(
                (ratio.norm() - want.norm()).abs() < 1e-9,
                "{leadlag} |V2/V1|"
            );
            let ang = ratio.arg().to_degrees() - want.arg().to_degrees();
            assert!((ang - shift).abs() < 1e-7, "{leadlag}: shift {ang}");
        }
    }
}

/// Oracle: at no load a regulator's output is its input times the tap
/// ratio of winding 2, and a wye–delta bank's low side lags 30° (ANSI) at
/// its turns ratio (its ungrounded delta side held to ground only by the
/// 1 ppm anti-float shunts, which move nothing at a balanced point).
#[test]
fn taps_and_wye_delta_shift_at_no_load() {
    let script = "New Circuit.t basekv=4.16 pu=1.0 bus1=s R1=1e-7 X1=0 R0=1e-7 X0=0\n\
                  New Transformer.reg phases=1 xhl=0.01 %loadloss=0.01 ppm=0\n\
                  ~ buses=[s.1 o.1] kvs=[2.4 2.4] kvas=[1666 1666] taps=[1 1.0625]\n\
                  New Transformer.yd phases=3 xhl=2 buses=[s x] conns=[wye delta] \
                  kvs=[4.16 0.48] kvas=[500 500]\n\
                  New Line.lx bus1=x bus2=x2 phases=3 r1=0.01 x1=0.01 c1=0 length=1\n\
                  New Load.tiny bus1=x2 phases=3 conn=delta kv=0.48 kw=0.001 kvar=0 model=2\n\
                  Set VoltageBases=[4.16, 0.48]\n";
    let net = net_of(script);
    let v = solve(&net, &Operating::default());
    let ratio = v[node(&net, "o", 1)] / v[node(&net, "s", 1)];
    assert!((ratio - C::new(1.0625, 0.0)).norm() < 1e-9, "{ratio}");
    let r = v[node(&net, "x", 1)] / v[node(&net, "s", 1)];
    assert!((r.norm() - 0.48 / 4.16).abs() < 1e-7);
    assert!(
        (r.arg().to_degrees() + 30.0).abs() < 1e-5,
        "{}",
        r.arg().to_degrees()
    );
}

/// Oracle: Tellegen — the source's power equals what loads, branches and
/// shunts absorb minus what is injected, computed element by element; and a
/// warm start from the solution converges at once.
#[test]
fn power_balances_and_a_warm_start_is_already_converged() {
    let script = String::from(STIFF)
        + &line("s", "r")
        + "New Load.a bus1=r.1 phases=1 kv=7.2 kw=400 kvar=100 model=5 vminpu=0.5\n\
           New Load.b bus1=r.2.3 phases=1 conn=delta kv=12.47 kw=300 kvar=50 model=2\n\
           New Capacitor.c bus1=r phases=3 kvar=300 kv=12.47\n";
    let net = net_of(&script);
    let mut injection = vec![C::new(0.0, 0.0); net.nodes.len()];
    injection[node(&net, "r", 3)] = C::new(150e3, -40e3);
    let op = Operating {
        injection,
        ..Operating::default()
    };
    let mut v = Vec::new();
    let first = net.solve(&op, &mut v, &PfSettings::default()).unwrap();
    assert!(first.converged && first.iterations > 1);
    let t = net.totals(&op, &v);
    let balance = t.source + t.injected - t.loads - t.losses - t.shunts;
    assert!(balance.norm() < 1e-3, "mismatch {balance} VA");
    let again = net.solve(&op, &mut v, &PfSettings::default()).unwrap();
    assert_eq!(again.iterations, 1, "{again:?}");
}

/// Oracle: a second formulation — a multiplier of 2 on every load gives
/// the voltages of the script with every kW and kvar doubled.
#[test]
fn load_multipliers_match_the_doubled_script() {
    let loads = |k: f64| {
        format!(
            "New Load.a bus1=r.1 phases=1 kv=7.2 kw={} kvar={} model=1 vminpu=0.5\n\
             New Load.b bus1=r.2 phases=1 kv=7.2 kw={} kvar={} model=5 vminpu=0.5\n",
            300.0 * k,
            90.0 * k,
            200.0 * k,
            70.0 * k
        )
    };
    let base = net_of(&(String::from(STIFF) + &line("s", "r") + &loads(1.0)));
    let doubled = net_of(&(String::from(STIFF) + &line("s", "r") + &loads(2.0)));
    let op = Operating {
        load_scale: vec![2.0, 2.0],
        ..Operating::default()
    };
    let (a, b) = (solve(&base, &op), solve(&doubled, &Operating::default()));
    for k in 0..a.len() {
        assert!((a[k] - b[k]).norm() < 1e-6, "node {k}");
    }
    assert!(base
        .solve(
            &Operating {
                load_scale: vec![1.0],
                ..Operating::default()
            },
            &mut Vec::new(),
            &PfSettings::default()
        )
        .is_err());
}

/// Oracle: an open switch without charging carries nothing, so the network
/// solves as if the switch and the dead end only it reached were absent.
#[test]
fn an_open_switch_without_charging_is_left_out() {
    let with = String::from(STIFF)
        + &line("s", "r")
        + "New Load.a bus1=r.1 phases=1 kv=7.2 kw=300 kvar=90 model=1 vminpu=0.5\n\
           New Line.sw bus1=r bus2=dead phases=3 switch=y r1=1e-3 r0=1e-3 x1=0 x0=0 c1=0 c0=0\n\
           Open Line.sw term=2\n";
    let without = String::from(STIFF)
        + &line("s", "r")
        + "New Load.a bus1=r.1 phases=1 kv=7.2 kw=300 kvar=90 model=1 vminpu=0.5\n";
    let src = Mem(HashMap::from([(PathBuf::from("t.dss"), with)]));
    let c = parse_script(Path::new("t.dss"), &src).unwrap();
    let imp = network(&c).unwrap();
    assert_eq!(imp.opened.len(), 1);
    assert!(imp.opened[0].2.contains("left out"), "{:?}", imp.opened);
    let (na, nb) = (imp.network, net_of(&without));
    assert_eq!(na.nodes.len(), nb.nodes.len());
    let (va, vb) = (
        solve(&na, &Operating::default()),
        solve(&nb, &Operating::default()),
    );
    for k in 0..va.len() {
        assert!((va[k] - vb[k]).norm() < 1e-9);
    }
}

/// Oracle: the single-phase AC power flow (`AcPowerFlow`, the MATPOWER
/// path). A balanced feeder with uncoupled phases is three copies of its
/// positive-sequence network, so case33bw replicated on three phases (each
/// branch `z·I₃`, each load a third per phase at constant power) has every
/// node at the single-phase magnitude.
#[test]
fn balanced_three_phase_copy_of_case33bw_matches_the_single_phase_power_flow() {
    let case = read_case(&common::root().join("scenarios/data/matpower/case33bw.m")).unwrap();
    let (feeder, _) = feeder_from_case(&case).unwrap();
    assert!(!feeder.has_shunts() && !feeder.has_taps());
    let mut pf = AcPowerFlow::new(&feeder);
    let rep = pf.solve(&feeder.p_load_pu, &feeder.q_load_pu);
    assert!(rep.converged);
    let single: Vec<f64> = pf.voltages().iter().map(|v| v.norm()).collect();

    let v0 = feeder.base_kv * 1000.0 / 3f64.sqrt();
    let net = common::balanced::balanced_copy(&feeder);
    let mut v = Vec::new();
    let out = net
        .solve(&Operating::default(), &mut v, &PfSettings::default())
        .unwrap();
    assert!(out.converged, "{out:?}");
    for (k, id) in feeder.bus_ids.iter().enumerate() {
        for p in 1..=3u8 {
            let pu = v[net.node(&id.to_string(), p).unwrap()].norm() / v0;
            assert!(
                (pu - single[k]).abs() < 1e-8,
                "bus {id}.{p}: {pu} vs {}",
                single[k]
            );
        }
    }
}
