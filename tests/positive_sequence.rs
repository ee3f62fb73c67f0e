//! The balanced single-phase (positive-sequence) equivalent of a
//! three-phase network (`gridpoll::feeder::phased::positive_sequence`) and
//! its MATPOWER text: a balanced copy of a MATPOWER feeder reduced back to
//! the original, IEEE 123 against its own three-phase power flow and its
//! script's load total, the shipped case against the command that writes
//! it, and the command's refusals.

mod common;

use common::balanced::balanced_copy;
use gridpoll::feeder::opendss::load_feeder;
use gridpoll::feeder::phased::{
    matpower_text, positive_sequence, PhasedNetwork, PositiveSequence, SequenceBranch, SequenceBus,
    TapColumn, C,
};
use gridpoll::feeder::{feeder_from_case, parse_case, read_case, Feeder};
use std::process::Command;

const IEEE123: &str = "scenarios/data/opendss/IEEETestCases/123Bus/Run_IEEE123Bus.DSS";
const SHIPPED: &str = "scenarios/data/matpower/ieee123_positive_sequence.m";

/// The equivalent's text read back through gridpoll's MATPOWER reader.
fn reread(ps: &PositiveSequence, taps: TapColumn) -> Feeder {
    let text = matpower_text(ps, "t", &[], taps);
    let case = parse_case(&text, "t.m").expect("the written case parses");
    feeder_from_case(&case).expect("it is a radial feeder").0
}

/// Mean over its phases of every bus's three-phase `|V|`, p.u.
fn mean_magnitudes(net: &PhasedNetwork, v: &[gridpoll::feeder::phased::C]) -> Vec<f64> {
    let base = net.base_volts();
    net.buses
        .iter()
        .map(|b| {
            let k = b.phases.len();
            (b.first_node..b.first_node + k)
                .map(|n| v[n].norm() / base[n])
                .sum::<f64>()
                / k as f64
        })
        .collect()
}

/// Oracle: the MATPOWER case itself (`case33bw.m`, read by the MATPOWER
/// reader) and the single-phase AC power flow of that case. A balanced
/// three-phase copy with uncoupled phases is three copies of the case's
/// network, so its equivalent must give back the case's branch impedances,
/// loads and voltages. Fails when the `3/k²` lateral factor is applied to a
/// three-phase branch, when loads are not summed over phases, or when a
/// bus's base is taken from the wrong end.
#[test]
fn a_balanced_copy_reduces_back_to_its_case() {
    let path = common::root().join("scenarios/data/matpower/case33bw.m");
    let (feeder, _) = feeder_from_case(&read_case(&path).unwrap()).unwrap();
    let net = balanced_copy(&feeder);
    let ps = positive_sequence(&net, feeder.base_mva).unwrap();
    assert_eq!(ps.buses.len(), feeder.n_buses());
    assert!(ps.stubs.is_empty());
    let back = reread(&ps, TapColumn::Ratio);
    // The reduced case numbers buses in tree order; map them by name.
    let orig_index = |name: &str| {
        let id: usize = name.parse().unwrap();
        feeder.bus_ids.iter().position(|&b| b == id).unwrap()
    };
    let mut worst_z: f64 = 0.0;
    for (k, b) in ps.buses.iter().enumerate() {
        let o = orig_index(&b.name);
        let r = back.bus_ids.iter().position(|&id| id == k + 1).unwrap();
        assert!((back.p_load_pu[r] - feeder.p_load_pu[o]).abs() < 1e-12);
        assert!((back.q_load_pu[r] - feeder.q_load_pu[o]).abs() < 1e-12);
        if b.parent.is_some() {
            worst_z = worst_z
                .max((back.r_pu[r] - feeder.r_pu[o]).abs() / feeder.r_pu[o])
                .max((back.x_pu[r] - feeder.x_pu[o]).abs() / feeder.x_pu[o]);
            assert_eq!(back.b_charging_pu[r], 0.0);
            assert_eq!(back.tap_ratio[r], 1.0);
        }
    }
    assert!(worst_z < 1e-9, "branch impedances within {worst_z:e}");
    let v_orig = feeder
        .ac_power_flow(&feeder.p_load_pu, &feeder.q_load_pu)
        .unwrap();
    let v_back = back
        .ac_power_flow(&back.p_load_pu, &back.q_load_pu)
        .unwrap();
    let mut worst_v: f64 = 0.0;
    for (k, b) in ps.buses.iter().enumerate() {
        let o = orig_index(&b.name);
        let r = back.bus_ids.iter().position(|&id| id == k + 1).unwrap();
        worst_v = worst_v.max((v_back[r].norm() - v_orig[o].norm()).abs());
    }
    assert!(worst_v < 1e-8, "voltages within {worst_v:e}");
}

/// The largest `|V|` difference (p.u.) between the single-phase AC flow of
/// the equivalent and the three-phase flow's mean per-phase magnitude, and
/// the OpenDSS bus where it is.
fn largest_difference(
    ps: &PositiveSequence,
    net: &PhasedNetwork,
    mean: &[f64],
    f: &Feeder,
) -> (f64, String) {
    let v = f.ac_power_flow(&f.p_load_pu, &f.q_load_pu).unwrap();
    let mut worst = (0.0f64, String::new());
    for (k, b) in ps.buses.iter().enumerate() {
        let r = f.bus_ids.iter().position(|&id| id == k + 1).unwrap();
        let d = (v[r].norm() - mean[b.network_bus]).abs();
        if d > worst.0 {
            worst = (d, net.buses[b.network_bus].name.clone());
        }
    }
    worst
}

/// The largest error (p.u.) of the voltage drop across a one- or two-phase
/// branch of the equivalent: its single-phase drop `|V_parent| − |V_child|`
/// against the three-phase drop on the phases the lateral carries (the
/// mean over them of the parent's minus the child's magnitude).
fn largest_lateral_drop_error(
    ps: &PositiveSequence,
    net: &PhasedNetwork,
    v3: &[gridpoll::feeder::phased::C],
    f: &Feeder,
) -> (f64, String) {
    let v = f.ac_power_flow(&f.p_load_pu, &f.q_load_pu).unwrap();
    let base = net.base_volts();
    let mag = |k: usize| v[f.bus_ids.iter().position(|&id| id == k + 1).unwrap()].norm();
    let mut worst = (0.0f64, String::new());
    for br in &ps.branches {
        let (p, c) = (ps.buses[br.from].network_bus, ps.buses[br.to].network_bus);
        let child = &net.buses[c];
        if child.phases.len() == 3 {
            continue;
        }
        let drop3: f64 = child
            .phases
            .iter()
            .map(|&ph| {
                let (np, nc) = (
                    net.node(&net.buses[p].name, ph).unwrap(),
                    net.node(&child.name, ph).unwrap(),
                );
                v3[np].norm() / base[np] - v3[nc].norm() / base[nc]
            })
            .sum::<f64>()
            / child.phases.len() as f64;
        let d = (mag(br.from) - mag(br.to) - drop3).abs();
        if d > worst.0 {
            worst = (d, child.name.clone());
        }
    }
    worst
}

/// Oracle: the three-phase power flow of the same script (itself within
/// 1.5·10⁻⁸ p.u. of OpenDSS, `tests/phased_feeders.rs`). Two measures.
/// The first is the largest, over buses, of |single-phase |V| − the mean
/// of the bus's three-phase phase magnitudes|: what the equivalent gets
/// wrong by being balanced (IEEE 123's laterals are one- and two-phase, its
/// loads unbalanced and partly constant-current or -impedance, so a
/// lateral hangs off a phase above or below the mean). Measured: 0.0184
/// p.u. at bus 59 with the regulators' ratios put back on the single-phase
/// feeder, 0.0831 p.u. at bus 92 as written (ratios at 1, the only ratio
/// gridpoll's MATPOWER reader takes: the regulators boost the three-phase
/// feeder by up to 9 %). The second is the largest error of the voltage
/// drop across a one- or two-phase branch against the three-phase drop on
/// its phases: 7.5·10⁻⁵ p.u. (at bus 109); with a lateral at its self
/// impedance per phase instead of `(3/k²) a'Za` it is 2.8·10⁻³, so that
/// bound catches the lateral rule. The bounds are the measurements rounded
/// up. Folding the ratios into the bus bases (what the command writes)
/// gives the ratio-ful feeder's voltages to 1e-9, in the scaled bases.
#[test]
fn ieee123_against_its_three_phase_power_flow() {
    let f3 = load_feeder(&common::root().join(IEEE123)).unwrap();
    let net = &f3.imported.network;
    let ps = positive_sequence(net, 10.0).unwrap();
    let mean = mean_magnitudes(net, &f3.voltages);

    let mut with_taps = reread(&ps, TapColumn::Nominal);
    for b in &ps.branches {
        let r = with_taps
            .bus_ids
            .iter()
            .position(|&id| id == b.to + 1)
            .unwrap();
        with_taps.tap_ratio[r] = b.ratio;
        with_taps.tap_at_parent[r] = true;
    }
    let (d_taps, at_taps) = largest_difference(&ps, net, &mean, &with_taps);
    let nominal = reread(&ps, TapColumn::Nominal);
    let (d_nominal, at_nominal) = largest_difference(&ps, net, &mean, &nominal);
    let (drop, at_drop) = largest_lateral_drop_error(&ps, net, &f3.voltages, &with_taps);
    eprintln!("largest lateral drop error: {drop:.6} p.u. at {at_drop}");
    eprintln!(
        "largest |V| difference: {d_taps:.6} p.u. at {at_taps} with taps, {d_nominal:.6} p.u. at \
         {at_nominal} as written"
    );
    assert!(drop < 1e-4, "{drop} at {at_drop}");
    assert!(d_taps < 0.019, "{d_taps} at {at_taps}");
    assert!(d_nominal < 0.084, "{d_nominal} at {at_nominal}");
    assert!(d_nominal > 0.05, "the taps matter: {d_nominal}");
    // As the command writes it, the ratios folded into the voltage bases:
    // the same network, so its voltages times each bus's scale are the
    // ratio-ful feeder's (a second formulation of the ideal transformer).
    let mut folded = ps.clone();
    let scale = folded.fold_ratios();
    assert!(folded.branches.iter().all(|b| b.ratio == 1.0));
    let f = reread(&folded, TapColumn::Ratio);
    let v_folded = f.ac_power_flow(&f.p_load_pu, &f.q_load_pu).unwrap();
    let v_taps = with_taps
        .ac_power_flow(&with_taps.p_load_pu, &with_taps.q_load_pu)
        .unwrap();
    for (k, s) in scale.iter().enumerate() {
        let at = |g: &Feeder| g.bus_ids.iter().position(|&id| id == k + 1).unwrap();
        let (a, b) = (v_folded[at(&f)].norm() * s, v_taps[at(&with_taps)].norm());
        assert!(
            (a - b).abs() < 1e-9,
            "bus {}: {a} folded vs {b} with taps",
            k + 1
        );
    }
    assert!(
        scale.iter().any(|s| (s - 1.0).abs() > 0.02),
        "the regulators boost"
    );
}

/// `(kW, kvar)` summed over the `New Load` lines of a script, read here.
fn script_load_total(text: &str) -> (f64, f64) {
    let value = |line: &str, key: &str| -> f64 {
        let lower = line.to_ascii_lowercase();
        let at = lower
            .find(&format!("{key}="))
            .expect("the property is given");
        lower[at + key.len() + 1..]
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    text.lines()
        .filter(|l| l.trim_start().to_ascii_lowercase().starts_with("new load."))
        .fold((0.0, 0.0), |(p, q), l| {
            (p + value(l, "kw"), q + value(l, "kvar"))
        })
}

/// Oracle: the script's text — the sum of `kW=` and `kvar=` over the 91
/// `New Load` lines of `IEEE123Loads.DSS` (no `LoadMult`), and its bus
/// list: the three-phase network's buses less the two open-point stubs the
/// script's comment names (`300_OPEN`, `94_OPEN`). Fails when a delta or a
/// phase's element is dropped, or when a stub is kept or a real bus lost.
#[test]
fn the_shipped_case_reads_with_every_bus_and_the_scripts_load() {
    let text = std::fs::read_to_string(common::root().join(SHIPPED)).unwrap();
    let case = parse_case(&text, SHIPPED).unwrap();
    let (feeder, _) = feeder_from_case(&case).unwrap();
    let f3 = load_feeder(&common::root().join(IEEE123)).unwrap();
    let net = &f3.imported.network;
    let kept: Vec<&str> = net
        .buses
        .iter()
        .map(|b| b.name.as_str())
        .filter(|n| !["300_open", "94_open"].contains(&n.to_ascii_lowercase().as_str()))
        .collect();
    assert_eq!(kept.len(), net.buses.len() - 2, "both stubs are buses");
    assert_eq!(feeder.n_buses(), kept.len());
    for (k, name) in kept.iter().enumerate() {
        let line = format!("%   bus {} = OpenDSS bus {name}\n", k + 1);
        assert!(text.contains(&line), "{line}");
    }
    let loads = std::fs::read_to_string(
        common::root().join("scenarios/data/opendss/IEEETestCases/123Bus/IEEE123Loads.DSS"),
    )
    .unwrap();
    let (kw, kvar) = script_load_total(&loads);
    let p: f64 = feeder.p_load_pu.iter().sum::<f64>() * feeder.base_mva * 1000.0;
    let q: f64 = feeder.q_load_pu.iter().sum::<f64>() * feeder.base_mva * 1000.0;
    assert!((p - kw).abs() <= 1e-9 * kw, "{p} kW vs {kw}");
    assert!((q - kvar).abs() <= 1e-9 * kvar, "{q} kvar vs {kvar}");
}

fn gridpoll(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args(args)
        .current_dir(common::root())
        .output()
        .expect("binary runs")
}

/// Oracle: the shipped file, byte for byte — it says at its top that this
/// command wrote it, and it must still be what the command writes.
#[test]
fn the_command_writes_the_shipped_case() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ieee123_positive_sequence.m");
    let o = gridpoll(&[
        "feeder",
        "--opendss",
        IEEE123,
        "--positive-sequence",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let written = std::fs::read_to_string(&out).unwrap();
    let shipped = std::fs::read_to_string(common::root().join(SHIPPED)).unwrap();
    assert!(
        written == shipped,
        "the shipped case is stale: rerun the command"
    );
}

/// Oracle: the CLI's documented rule for output names (a refusal is one
/// line on stderr, exit 2, nothing written): `--positive-sequence` writes a
/// MATPOWER case, so a name other than `.m` is refused before any work, and
/// the flag needs `--opendss`.
#[test]
fn a_name_other_than_dot_m_is_refused_and_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["case.txt", "case"] {
        let out = dir.path().join(name);
        let o = gridpoll(&[
            "feeder",
            "--opendss",
            IEEE123,
            "--positive-sequence",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(e.lines().count(), 1, "{e}");
        let why = if name.contains('.') {
            "the name ends in .txt; name it .m"
        } else {
            "the name has no extension; name it .m"
        };
        assert_eq!(
            e.trim_end(),
            format!(
                "gridpoll: --positive-sequence {}: writes a MATPOWER case, and {why}",
                out.display()
            )
        );
        assert!(o.stdout.is_empty());
        assert!(!out.exists(), "nothing written");
    }
    let out = dir.path().join("x.m");
    let o = gridpoll(&["feeder", "--positive-sequence", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
}

/// The equivalent's branch into bus `name` and that bus.
fn into<'a>(ps: &'a PositiveSequence, name: &str) -> (&'a SequenceBranch, &'a SequenceBus) {
    let k = ps
        .buses
        .iter()
        .position(|b| b.name == name)
        .unwrap_or_else(|| panic!("bus {name}"));
    (
        ps.branches.iter().find(|b| b.to == k).unwrap(),
        &ps.buses[k],
    )
}

fn near(got: C, want: C, tol: f64) -> bool {
    (got - want).norm() <= tol * want.norm()
}

/// Oracle: the per-unit algebra of each element, written out here from the
/// element models of `papers/three-phase.md` and the rules of
/// `sequence.rs`'s documentation, on a hand-built feeder. A delta–wye
/// transformer whose leakage `z` is in per unit of its tapped windings
/// (tap `t` on winding 2) is, from its high side, the ratio `1/t` and
/// `z t²` on the system base, its 30° lag dropped. Three single-phase
/// regulators in parallel add their admittances `(S_u/S_base)/(z_u t_i²)`
/// and take the mean tap. A line on `k` phases is `(3/k²) a'Za` ohms (one
/// phase: `3 z`; two: `(3/4)(z₁₁ + z₂₂ − z₁₂)`; three: mean self − mean
/// mutual), its charging `ω (c_s − c_m) Z_base`. A capacitor is its kvar,
/// a load the sum of its phases' kW and kvar, delta or wye; a switch to an
/// empty bus is left out. Fails when a tap's direction, the lateral factor,
/// the charging's halves or the mean tap is wrong.
#[test]
fn each_element_reduces_to_its_per_unit_form() {
    let kv = 2.4 * 3f64.sqrt();
    let script = format!(
        "Clear\n\
         New Circuit.t basekv=12.47 pu=1.02 bus1=s R1=1e-7 X1=0 R0=1e-7 X0=0\n\
         New Transformer.t phases=3 windings=2 xhl=6 ppm=0\n\
         ~ wdg=1 bus=s conn=delta kv=12.47 kva=1000 %r=0.5\n\
         ~ wdg=2 bus=lv conn=wye kv={kv} kva=1000 %r=0.5 tap=1.025\n\
         New Transformer.ra phases=1 xhl=1 ppm=0 buses=[lv.1 lvr.1] kvs=[2.4 2.4] kvas=[1000 1000] %rs=[0.5 0.5] taps=[1 1.0]\n\
         New Transformer.rb phases=1 xhl=1 ppm=0 buses=[lv.2 lvr.2] kvs=[2.4 2.4] kvas=[1000 1000] %rs=[0.5 0.5] taps=[1 1.05]\n\
         New Transformer.rc phases=1 xhl=1 ppm=0 buses=[lv.3 lvr.3] kvs=[2.4 2.4] kvas=[1000 1000] %rs=[0.5 0.5] taps=[1 1.1]\n\
         New RegControl.ca transformer=ra winding=2 vreg=120\n\
         New RegControl.cb transformer=rb winding=2 vreg=120\n\
         New RegControl.cc transformer=rc winding=2 vreg=120\n\
         New Line.one bus1=lvr.2 bus2=lat.2 phases=1 rmatrix=[0.3] xmatrix=[0.6] cmatrix=[0] length=1 units=none\n\
         New Line.two bus1=lvr.1.3 bus2=lat2.1.3 phases=2 rmatrix=[0.3 | 0.1 0.32] xmatrix=[0.6 | 0.25 0.62] cmatrix=[0 | 0 0] length=1 units=none\n\
         New Line.three bus1=lvr bus2=m phases=3 rmatrix=[0.3 | 0.1 0.32 | 0.09 0.11 0.31] xmatrix=[0.6 | 0.31 0.63 | 0.26 0.29 0.59] cmatrix=[12 | -3 11 | -2 -4 13] length=1 units=none\n\
         New Line.sw bus1=m bus2=m_open phases=3 switch=y\n\
         New Capacitor.c1 bus1=lat.2 phases=1 kvar=100 kv=2.4\n\
         New Capacitor.c3 bus1=m phases=3 kvar=300 kv={kv} conn=delta\n\
         New Load.d bus1=m phases=3 conn=delta kv={kv} kw=300 kvar=100 model=1\n\
         New Load.a bus1=lat.2 phases=1 kv=2.4 kw=50 kvar=20 model=2\n\
         New Load.b bus1=lat2.1.3 phases=2 kv={kv} kw=60 kvar=30 model=5\n\
         Set VoltageBases=[12.47, {kv}]\n"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.dss");
    std::fs::write(&path, script).unwrap();
    let f3 = load_feeder(&path).unwrap();
    let net = &f3.imported.network;
    let base_mva = 10.0;
    let ps = positive_sequence(net, base_mva).unwrap();
    let zb = kv * kv / base_mva;
    let tol = 1e-9;

    assert_eq!(ps.stubs, vec!["m_open".to_string()]);
    assert_eq!(ps.buses.len(), net.buses.len() - 1);
    assert!((ps.slack_pu - 1.02).abs() < 1e-12);

    let (t, _) = into(&ps, "lv");
    let t2 = 1.025;
    let want = C::new(0.01, 0.06) * (base_mva / 1.0) * (t2 * t2);
    assert!(
        near(C::new(t.r, t.x), want, 1e-7),
        "{} {} vs {want}",
        t.r,
        t.x
    );
    assert!((t.ratio - 1.0 / t2).abs() < 1e-12, "{}", t.ratio);
    assert!((t.shift_deg.abs() - 30.0).abs() < 1e-9, "{}", t.shift_deg);

    let (r, _) = into(&ps, "lvr");
    let taps = [1.0, 1.05, 1.1f64];
    let zu = C::new(0.01, 0.01);
    let y: C = taps.iter().map(|t| C::new(0.1, 0.0) / (zu * (t * t))).sum();
    let want = C::new(1.0, 0.0) / y;
    assert!(
        near(C::new(r.r, r.x), want, tol),
        "{} {} vs {want}",
        r.r,
        r.x
    );
    assert!((r.ratio - 1.0 / 1.05).abs() < 1e-12, "{}", r.ratio);
    assert_eq!(r.elements.len(), 3);

    let (one, lat) = into(&ps, "lat");
    let want = C::new(0.3, 0.6) * 3.0 / zb;
    assert!(
        near(C::new(one.r, one.x), want, tol),
        "{} {} vs {want}",
        one.r,
        one.x
    );
    assert!((lat.bs_mvar - 0.1).abs() < 1e-12, "{}", lat.bs_mvar);
    assert!((lat.p_mw - 0.05).abs() < 1e-15 && (lat.q_mvar - 0.02).abs() < 1e-15);

    let (two, lat2) = into(&ps, "lat2");
    let want = C::new(0.3 + 0.32 - 0.1, 0.6 + 0.62 - 0.25) * 0.75 / zb;
    assert!(
        near(C::new(two.r, two.x), want, tol),
        "{} {} vs {want}",
        two.r,
        two.x
    );
    assert!((lat2.p_mw - 0.06).abs() < 1e-15 && (lat2.q_mvar - 0.03).abs() < 1e-15);

    let (three, m) = into(&ps, "m");
    let mean = |d: [f64; 3], o: [f64; 3]| d.iter().sum::<f64>() / 3.0 - o.iter().sum::<f64>() / 3.0;
    let want = C::new(
        mean([0.3, 0.32, 0.31], [0.1, 0.09, 0.11]),
        mean([0.6, 0.63, 0.59], [0.31, 0.26, 0.29]),
    ) / zb;
    assert!(
        near(C::new(three.r, three.x), want, tol),
        "{} {} vs {want}",
        three.r,
        three.x
    );
    let omega = 2.0 * std::f64::consts::PI * 60.0;
    let c1 = mean([12.0, 11.0, 13.0], [-3.0, -2.0, -4.0]) * 1e-9;
    let want_b = omega * c1 * zb;
    assert!(
        (three.b - want_b).abs() <= 1e-9 * want_b,
        "{} vs {want_b}",
        three.b
    );
    assert!((m.bs_mvar - 0.3).abs() < 1e-12, "{}", m.bs_mvar);
    assert!((m.p_mw - 0.3).abs() < 1e-15 && (m.q_mvar - 0.1).abs() < 1e-15);
}
