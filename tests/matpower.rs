//! The MATPOWER reader and importer: every shipped case (sizes, totals,
//! radiality, conversions), a hand-written case with each construct the
//! distribution cases use, every refusal with its exact one-line message, the
//! two-source cross-check with the Baran–Wu CSV data, and the AC power flow
//! against published voltages, against LinDistFlow at light load and against
//! an independent Newton power flow with shunts, line charging and taps.

mod common;

use gridpoll::feeder::{
    feeder_from_case, min_voltage, parse_case, read_case, AcPowerFlow, Feeder, FeederError,
};
use nalgebra::{Complex, DMatrix, DVector};

type C = Complex<f64>;

fn case_path(name: &str) -> std::path::PathBuf {
    common::root().join(format!("scenarios/data/matpower/{name}.m"))
}

fn shipped(name: &str) -> Feeder {
    let case = read_case(&case_path(name)).expect("shipped case parses");
    feeder_from_case(&case).expect("shipped case imports").0
}

/// The rows of `mpc.NAME = [ … ];` split on whitespace, written here
/// independently of the reader: enough for the plain-number columns.
fn raw_rows(name: &str, table: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(case_path(name)).expect("read");
    let start = text
        .find(&format!("mpc.{table} = ["))
        .expect("table present");
    let body = &text[start..];
    let body = &body[body.find('\n').expect("rows follow") + 1..];
    let end = body.find("];").expect("table closes");
    body[..end]
        .lines()
        .map(|l| l.split('%').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .map(|l| {
            l.trim_end_matches(';')
                .split_whitespace()
                .map(str::to_string)
                .collect()
        })
        .collect()
}

fn col(rows: &[Vec<String>], c: usize) -> Vec<f64> {
    rows.iter()
        .map(|r| r[c - 1].parse::<f64>().expect("plain number"))
        .collect()
}

#[test]
fn shipped_cases_import_with_their_sizes_totals_and_conversions() {
    // (case, buses, branches in the file, open switches, MW factor, Q from P
    // at power factor, statements applied after the tables)
    struct Want {
        name: &'static str,
        buses: usize,
        branches: usize,
        open: usize,
        kw: bool,
        pf: Option<f64>,
        applied: usize,
    }
    let cases = [
        Want {
            name: "case33bw",
            buses: 33,
            branches: 37,
            open: 5,
            kw: true,
            pf: None,
            applied: 2,
        },
        Want {
            name: "case69",
            buses: 69,
            branches: 68,
            open: 0,
            kw: true,
            pf: None,
            applied: 2,
        },
        Want {
            name: "case141",
            buses: 141,
            branches: 140,
            open: 0,
            kw: true,
            pf: Some(0.85),
            applied: 4,
        },
        Want {
            name: "case533mt_lo",
            buses: 533,
            branches: 577,
            open: 45,
            kw: false,
            pf: None,
            applied: 0,
        },
    ];
    for w in cases {
        let case = read_case(&case_path(w.name)).expect("parses");
        assert_eq!(case.name.as_deref(), Some(w.name));
        assert_eq!(case.buses.len(), w.buses, "{}", w.name);
        assert_eq!(case.branches.len(), w.branches, "{}", w.name);
        assert_eq!(case.gens.len(), 1, "{}", w.name);
        assert_eq!(case.applied.len(), w.applied, "{}", w.name);
        let (f, notes) = feeder_from_case(&case).expect("imports");
        assert_eq!(f.n_buses(), w.buses);
        assert_eq!(f.open_branches, w.open, "{}", w.name);
        assert_eq!(notes.open_switches.len(), w.open);
        // Radial: a spanning tree of the in-service branches.
        assert_eq!(w.branches - w.open, w.buses - 1, "{}", w.name);
        assert!(f.parent[0].is_none() && f.parent[1..].iter().all(Option::is_some));
        // Totals from the raw columns, converted by hand as the file's
        // statements say.
        let rows = raw_rows(w.name, "bus");
        let scale = if w.kw { 1e-3 } else { 1.0 };
        let pd: f64 = col(&rows, 3).iter().sum::<f64>() * scale;
        let (p_want, q_want) = match w.pf {
            Some(pf) => (pd * pf, pd * (1.0 - pf * pf).sqrt()),
            None => (pd, col(&rows, 4).iter().sum::<f64>() * scale),
        };
        let p: f64 = f.p_load_pu.iter().sum::<f64>() * f.base_mva;
        let q: f64 = f.q_load_pu.iter().sum::<f64>() * f.base_mva;
        assert!((p - p_want).abs() < 1e-9, "{}: P {p} vs {p_want}", w.name);
        assert!((q - q_want).abs() < 1e-9, "{}: Q {q} vs {q_want}", w.name);
        // Impedances: ohms / (kV² / MVA) where the file converts them.
        let br = raw_rows(w.name, "branch");
        let (r_raw, x_raw) = (col(&br, 3)[0], col(&br, 4)[0]);
        let (a, b) = (br[0][0].parse().unwrap(), br[0][1].parse().unwrap());
        let child = if f.parent[f.index_of(b).unwrap()] == f.index_of(a) {
            b
        } else {
            a
        };
        let k = f.index_of(child).unwrap();
        let z_base = if w.kw {
            let kv: f64 = rows[0][9].parse().unwrap();
            kv * kv / f.base_mva
        } else {
            1.0
        };
        assert!((f.r_pu[k] - r_raw / z_base).abs() < 1e-15 * (1.0 + f.r_pu[k]));
        assert!((f.x_pu[k] - x_raw / z_base).abs() < 1e-15 * (1.0 + f.x_pu[k]));
    }
}

#[test]
fn published_base_case_figures() {
    // Baran & Wu 1989: 3715 kW + 2300 kvar on case33bw; on case69 the file
    // totals 3802.1 kW + 2694.7 kvar, quoted as 3802.19 kW + 2694.6 kvar.
    let f = shipped("case33bw");
    assert!((f.p_load_pu.iter().sum::<f64>() * 1e4 - 3715.0).abs() < 1e-6);
    assert!((f.q_load_pu.iter().sum::<f64>() * 1e4 - 2300.0).abs() < 1e-6);
    let f = shipped("case69");
    assert!((f.p_load_pu.iter().sum::<f64>() * 1e4 - 3802.19).abs() < 0.1);
    assert!((f.q_load_pu.iter().sum::<f64>() * 1e4 - 2694.6).abs() < 0.11);
}

#[test]
fn ac_power_flow_gives_the_published_minimum_voltages() {
    for (name, bus, v) in [("case33bw", 18, 0.9131), ("case69", 65, 0.9092)] {
        let f = shipped(name);
        let ac = f.ac_profile(1.0).expect("converges");
        let (b, vmin) = min_voltage(&f.bus_ids, &ac);
        assert_eq!(b, bus, "{name}");
        assert!((vmin - v).abs() < 5e-5, "{name}: {vmin} vs published {v}");
        // The figure the reports quote beside the AC solution is the one the
        // solution rounds to: bus and four digits.
        let (quoted_bus, quoted) =
            gridpoll::feeder::published_min_voltage(name).expect("a published figure");
        assert_eq!(quoted_bus, b, "{name}");
        assert_eq!(
            (quoted * 1e4).round(),
            (vmin * 1e4).round(),
            "{name}: {quoted} vs {vmin}"
        );
    }
    // case141 (Khodr et al. 2008) has no published figure in the table; its
    // minimum, 0.9279 p.u. at bus 87, is the Newton power flow's of
    // `shipped_feeders_match_newton_bus_by_bus` (derived there from the
    // admittance matrix, not from the sweep).
    assert_eq!(gridpoll::feeder::published_min_voltage("case141"), None);
    let f = shipped("case141");
    let ac = f.ac_profile(1.0).expect("converges");
    let (b, vmin) = min_voltage(&f.bus_ids, &ac);
    assert_eq!(b, 87, "case141");
    assert_eq!((vmin * 1e4).round(), 9279.0, "case141: {vmin}");
}

#[test]
fn case33bw_gives_the_sensitivities_of_the_baran_wu_csv_data() {
    let csv = Feeder::load(
        &common::root().join("scenarios/data/ieee33-baran-wu"),
        12.66,
        10.0,
    )
    .expect("CSV loads");
    let mp = shipped("case33bw");
    assert_eq!(csv.bus_ids, mp.bus_ids);
    let (a, b) = (csv.sensitivities(), mp.sensitivities());
    assert_eq!(a.buses, b.buses);
    // The two sources convert ohms with 12.66²/10 and (12.66e3)²/10e6: the
    // same number up to the last bit or so.
    let dr = (&a.r - &b.r).amax();
    let dx = (&a.x - &b.x).amax();
    assert!(dr < 1e-9 && dx < 1e-9, "R differs by {dr}, X by {dx}");
    assert!(a.r.amax() > 0.5, "not trivially zero");
    for k in 0..33 {
        assert!((csv.p_load_pu[k] - mp.p_load_pu[k]).abs() < 1e-15);
        assert!((csv.q_load_pu[k] - mp.q_load_pu[k]).abs() < 1e-15);
    }
}

#[test]
fn ac_power_flow_is_lindistflow_to_first_order_at_light_load() {
    // 1 − Σ(R p + X q) is the first-order expansion of |V| in the loads, so
    // its error against the AC flow is second order: halving the load
    // quarters it.
    for name in ["case33bw", "case69", "case141", "case533mt_lo"] {
        let f = shipped(name);
        let err = |scale: f64| {
            let lin = f.lindistflow_profile(scale).expect("profile");
            let ac = f.ac_profile(scale).expect("ac");
            lin.v_first_order
                .iter()
                .zip(&ac)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        };
        let (e1, e2) = (err(0.02), err(0.01));
        let ratio = e1 / e2;
        assert!(ratio > 3.8 && ratio < 4.2, "{name}: ratio {ratio}");
        // And the first-order drop itself is resolved: the error is a small
        // part of it.
        let lin = f.lindistflow_profile(0.02).expect("profile");
        let drop = lin
            .v_first_order
            .iter()
            .fold(0.0f64, |m, v| m.max((v - f.slack_voltage).abs()));
        assert!(e1 < 0.05 * drop, "{name}: error {e1} vs drop {drop}");
    }
}

#[test]
fn reusable_power_flow_warm_starts_and_reports_its_mismatch() {
    let f = shipped("case141");
    let mut pf = AcPowerFlow::new(&f);
    let cold = pf.solve(&f.p_load_pu, &f.q_load_pu);
    assert!(cold.converged && cold.max_mismatch_pu < pf.settings.tolerance_pu);
    let reference = f.ac_power_flow(&f.p_load_pu, &f.q_load_pu).expect("ref");
    for (a, b) in pf.voltages().iter().zip(&reference) {
        assert!((a - b).norm() < 1e-8);
    }
    // A 1 % change of every load, warm-started: fewer sweeps than cold.
    let p2: Vec<f64> = f.p_load_pu.iter().map(|p| p * 1.01).collect();
    let q2: Vec<f64> = f.q_load_pu.iter().map(|q| q * 1.01).collect();
    let warm = pf.solve(&p2, &q2);
    assert!(warm.converged);
    assert!(
        warm.sweeps < cold.sweeps,
        "{} vs {}",
        warm.sweeps,
        cold.sweeps
    );
    // Solved again at the same point: nothing to do.
    let again = pf.solve(&p2, &q2);
    assert!(again.converged && again.sweeps == 0);
    // An impossible load: no convergence, no panic, a finite report of where.
    pf.flat_start();
    let huge: Vec<f64> = f.p_load_pu.iter().map(|p| p * 50.0).collect();
    let q_huge: Vec<f64> = f.q_load_pu.iter().map(|q| q * 50.0).collect();
    let r = pf.solve(&huge, &q_huge);
    assert!(!r.converged);
    assert!(r.max_mismatch_pu > 1e-3);
    assert!(f.index_of(r.worst_bus).is_some());
    let err = f.ac_power_flow(&huge, &q_huge).expect_err("diverges");
    assert!(
        err.to_string()
            .starts_with("numerics: AC power flow (backward/forward sweep) did not converge in"),
        "{err}"
    );
}

// ---------------------------------------------------------------------------
// A hand-written case with each construct
// ---------------------------------------------------------------------------

/// `scenarios/data/matpower/test-cases/tiny.m`: non-consecutive, unsorted bus numbers (slack 7 listed second); a PV bus
/// without a generator; a capacitor and a conductance shunt; an isolated
/// bus; a row continued with `...`; an expression for baseMVA; an
/// out-of-service second generator; line charging; TAP 0 and TAP 1; branches
/// listed child-first; an open switch that would close a loop; a cell array;
/// gencost; the conversions of the distribution cases after the tables,
/// one with a range and `end`; block and line comments.
pub const TINY: &str = include_str!("../scenarios/data/matpower/test-cases/tiny.m");

fn tiny() -> (
    gridpoll::feeder::Case,
    Feeder,
    gridpoll::feeder::ImportNotes,
) {
    let case = parse_case(TINY, "tiny.m").expect("tiny parses");
    let (f, notes) = feeder_from_case(&case).expect("tiny imports");
    (case, f, notes)
}

#[test]
fn hand_written_case_reads_every_construct() {
    let (case, f, notes) = tiny();
    assert_eq!(case.name.as_deref(), Some("tiny"));
    assert_eq!(case.base_mva, 10.0);
    assert_eq!(case.buses.len(), 6);
    assert_eq!(case.buses[5].line, 20, "a continued row is one row");
    // Applied statements, in order, with what they wrote.
    let applied: Vec<(usize, &str, usize)> = case
        .applied
        .iter()
        .map(|a| (a.line, a.target.as_str(), a.entries))
        .collect();
    assert_eq!(
        applied,
        vec![
            (54, "branch", 10),
            (55, "bus", 12),
            (57, "bus", 1),
            (58, "bus", 5)
        ]
    );
    assert_eq!(
        case.applied[0].text,
        "mpc.branch(:, [BR_R BR_X]) = mpc.branch(:, [BR_R BR_X]) / (Vbase^2 / Sbase)"
    );
    assert_eq!(
        case.ignored,
        vec![("gencost".to_string(), 40), ("bus_name".to_string(), 44)]
    );
    assert_eq!(case.buses[0].vmax, 1.1, "row 1 keeps its VMAX");
    assert!(case.buses[1..].iter().all(|b| b.vmax == 1.05), "2:end");

    // The tree: slack first, then ascending bus numbers; bus 99 dropped.
    assert_eq!(f.bus_ids, vec![7, 3, 5, 10, 42]);
    assert_eq!(f.parent_buses(), vec![5, 10, 7, 10]);
    assert_eq!(f.leaves(), vec![3, 42]);
    assert_eq!(f.slack_voltage, 1.02);
    assert_eq!(notes.isolated_dropped, vec![99]);
    assert_eq!(notes.pv_as_pq, vec![10]);
    assert_eq!(notes.inactive_gens, 1);
    assert_eq!(notes.open_switches, vec![(42, 3)]);
    assert_eq!(notes.slack_gen_line, 26);
    // Per unit by hand: Z_base = 12.66² / 10 Ω, loads / 10 MVA.
    let zb = 12.66f64 * 12.66 / 10.0;
    let at = |bus| f.index_of(bus).unwrap();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-14 * (1.0 + b.abs());
    assert!(close(f.r_pu[at(10)], 0.5 / zb) && close(f.x_pu[at(10)], 0.4 / zb));
    assert!(close(f.r_pu[at(42)], 0.8 / zb) && close(f.x_pu[at(42)], 0.6 / zb));
    assert!(close(f.r_pu[at(3)], 0.7 / zb));
    assert_eq!(f.b_charging_pu[at(10)], 1e-4);
    assert_eq!(f.tap_ratio[at(10)], 1.0, "TAP 0 is a ratio of 1");
    assert!(f.tap_at_parent[at(10)] && f.tap_at_parent[at(5)]);
    assert!(
        !f.tap_at_parent[at(42)] && !f.tap_at_parent[at(3)],
        "child-first rows"
    );
    assert!(close(f.p_load_pu[at(42)], 0.01));
    assert!(close(f.q_load_pu[at(42)], 0.01 * (1.0 - 0.81f64).sqrt()));
    assert!(close(f.q_load_pu[at(10)], -0.004));
    assert_eq!(f.b_shunt_pu[at(5)], 0.02);
    assert_eq!(f.g_shunt_pu[at(3)], 0.001);
    assert_eq!(f.depth[at(3)], 3);
}

/// Newton–Raphson on the bus admittance matrix with MATPOWER's branch model
/// (`Y_ff = (y + jb/2)/τ²`, `Y_ft = Y_tf = −y/τ`, `Y_tt = y + jb/2`, the tap
/// at the from end) and shunts `g + jb` on the diagonal, written from the
/// nodal equations only: no tree, no sweep. Bus 0 is the slack at `v0∠0`;
/// branches are `(from, to, r, x, b, τ)` in index space. In rectangular
/// coordinates `V_j = e_j + i f_j`, `S_i = V_i conj(I_i)` has the exact
/// Jacobian `∂S_i/∂e_j = V_i conj(Y_ij) + δ_ij conj(I_i)`,
/// `∂S_i/∂f_j = −i V_i conj(Y_ij) + i δ_ij conj(I_i)`. Iterates until the
/// step stops shrinking; the mismatch it reaches is returned beside the
/// voltages (its rounding floor grows as `ε |Y|`: case141's 1e-5 Ω branch
/// puts it near 1e-10).
fn newton(
    n: usize,
    branches: &[(usize, usize, f64, f64, f64, f64)],
    shunt: &[C],
    p: &[f64],
    q: &[f64],
    v0: f64,
) -> (Vec<C>, f64) {
    let mut y = vec![vec![C::new(0.0, 0.0); n]; n];
    for &(f, t, r, x, b, tau) in branches {
        let ys = C::new(1.0, 0.0) / C::new(r, x);
        let hb = C::new(0.0, b / 2.0);
        y[f][f] += (ys + hb) / (tau * tau);
        y[t][t] += ys + hb;
        y[f][t] -= ys / tau;
        y[t][f] -= ys / tau;
    }
    for k in 0..n {
        y[k][k] += shunt[k];
    }
    let volts = |z: &DVector<f64>| {
        let mut v = vec![C::new(v0, 0.0)];
        for k in 1..n {
            v.push(C::new(z[2 * (k - 1)], z[2 * (k - 1) + 1]));
        }
        v
    };
    let currents = |v: &[C]| -> Vec<C> {
        (0..n)
            .map(|i| (0..n).map(|j| y[i][j] * v[j]).sum())
            .collect()
    };
    let residual = |z: &DVector<f64>| {
        let v = volts(z);
        let cur = currents(&v);
        let mut f = DVector::zeros(2 * (n - 1));
        for i in 1..n {
            let s = v[i] * cur[i].conj();
            f[2 * (i - 1)] = s.re + p[i];
            f[2 * (i - 1) + 1] = s.im + q[i];
        }
        f
    };
    let jacobian = |z: &DVector<f64>| {
        let v = volts(z);
        let cur = currents(&v);
        let i1 = C::new(0.0, 1.0);
        let mut jac = DMatrix::zeros(2 * (n - 1), 2 * (n - 1));
        for i in 1..n {
            for (j, yij) in y[i].iter().enumerate().skip(1) {
                let mut de = v[i] * yij.conj();
                let mut df = -i1 * v[i] * yij.conj();
                if i == j {
                    de += cur[i].conj();
                    df += i1 * cur[i].conj();
                }
                let (r, c) = (2 * (i - 1), 2 * (j - 1));
                jac[(r, c)] = de.re;
                jac[(r + 1, c)] = de.im;
                jac[(r, c + 1)] = df.re;
                jac[(r + 1, c + 1)] = df.im;
            }
        }
        jac
    };
    let mut z = DVector::from_fn(2 * (n - 1), |k, _| if k % 2 == 0 { v0 } else { 0.0 });
    for _ in 0..30 {
        let step = jacobian(&z)
            .lu()
            .solve(&residual(&z))
            .expect("regular Jacobian");
        z -= &step;
        if step.amax() < 1e-15 {
            break;
        }
    }
    let mismatch = residual(&z).amax();
    (volts(&z), mismatch)
}

/// Newton on a feeder's own data (its tree as branches, from = the row's
/// from end: the parent when the tap sits there).
fn newton_of(f: &Feeder, p: &[f64], q: &[f64]) -> (Vec<C>, f64) {
    let branches: Vec<_> = (1..f.n_buses())
        .map(|k| {
            let par = f.parent[k].unwrap();
            let (from, to) = if f.tap_at_parent[k] {
                (par, k)
            } else {
                (k, par)
            };
            (
                from,
                to,
                f.r_pu[k],
                f.x_pu[k],
                f.b_charging_pu[k],
                f.tap_ratio[k],
            )
        })
        .collect();
    let shunt: Vec<C> = (0..f.n_buses())
        .map(|k| C::new(f.g_shunt_pu[k], f.b_shunt_pu[k]))
        .collect();
    newton(f.n_buses(), &branches, &shunt, p, q, f.slack_voltage)
}

#[test]
fn shipped_feeders_match_newton_bus_by_bus() {
    // The published loads of every shipped radial case: the sweep's voltages
    // against Newton on the admittance matrix, bus by bus. Newton's own
    // mismatch floor is ε|Y| (about 1e-10 on case141's 1e-5 Ω branch); the
    // sweep stops at a 1e-14 change, so 1e-9 leaves room for both.
    for (name, min_bus, min_pu) in [
        ("case33bw", 18, 0.9131_f64),
        ("case69", 65, 0.9092),
        ("case141", 87, 0.9279),
    ] {
        let f = shipped(name);
        let (exact, mismatch) = newton_of(&f, &f.p_load_pu, &f.q_load_pu);
        assert!(mismatch < 1e-9, "{name}: Newton mismatch {mismatch:e}");
        // The minimum as Newton has it: the published figures for the two
        // Baran & Wu feeders (four digits), and case141's, which rests on
        // this solution alone.
        let (k, v) = exact
            .iter()
            .map(|v| v.norm())
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("buses");
        let b = f.bus_ids[k];
        assert_eq!(b, min_bus, "{name}");
        assert_eq!((v * 1e4).round(), (min_pu * 1e4).round(), "{name}: {v}");
        let sweep = f
            .ac_power_flow(&f.p_load_pu, &f.q_load_pu)
            .expect("sweep converges");
        for k in 0..f.n_buses() {
            assert!(
                (sweep[k] - exact[k]).norm() < 1e-9,
                "{name}: bus {}: {} vs {}",
                f.bus_ids[k],
                sweep[k],
                exact[k]
            );
        }
    }
}

#[test]
fn sweep_matches_newton_with_shunts_charging_and_taps() {
    let (_, mut f, _) = tiny();
    // Loads large enough that every term matters (|V| down to about 0.97).
    let p: Vec<f64> = f.p_load_pu.iter().map(|v| v * 10.0).collect();
    let q: Vec<f64> = f.q_load_pu.iter().map(|v| v * 10.0).collect();
    let check = |f: &Feeder, what: &str| {
        let sweep = f.ac_power_flow(&p, &q).expect("sweep converges");
        let (exact, mismatch) = newton_of(f, &p, &q);
        assert!(
            mismatch < 1e-12,
            "{what}: Newton converged: mismatch {mismatch:e}"
        );
        for k in 0..f.n_buses() {
            assert!(
                (sweep[k] - exact[k]).norm() < 1e-10,
                "{what}: bus {}: {} vs {}",
                f.bus_ids[k],
                sweep[k],
                exact[k]
            );
        }
        sweep
    };
    let plain = check(&f, "as read");
    let vmin = plain.iter().map(|v| v.norm()).fold(f64::INFINITY, f64::min);
    assert!(vmin < 0.99, "a loaded point: {vmin}");
    // Off-nominal taps at both kinds of end (MATPOWER's model, tested here
    // on the power flow alone: the importer refuses them).
    let (k10, k42) = (f.index_of(10).unwrap(), f.index_of(42).unwrap());
    f.tap_ratio[k10] = 1.05; // at the parent end (7 → 10)
    f.tap_ratio[k42] = 0.97; // at the child end (42 is the row's from bus)
    let tapped = check(&f, "taps");
    assert!(
        (tapped[k10].norm() - plain[k10].norm()).abs() > 0.02,
        "taps act"
    );
    // Without shunts and charging the answer moves: they are modelled.
    f.b_shunt_pu.iter_mut().for_each(|b| *b = 0.0);
    f.b_charging_pu.iter_mut().for_each(|b| *b = 0.0);
    let bare = check(&f, "no shunts");
    let k5 = f.index_of(5).unwrap();
    assert!((bare[k5].norm() - tapped[k5].norm()).abs() > 1e-3);
}

// ---------------------------------------------------------------------------
// Refusals: one line, file and line, what to do
// ---------------------------------------------------------------------------

fn refusal(text: &str) -> String {
    let case = match parse_case(text, "tiny.m") {
        Err(e) => return e.to_string(),
        Ok(c) => c,
    };
    match feeder_from_case(&case) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted"),
    }
}

fn edit(from: &str, to: &str) -> String {
    assert!(TINY.contains(from), "{from}");
    TINY.replacen(from, to, 1)
}

#[test]
fn every_refusal_is_one_line_with_file_line_and_remedy() {
    let cases: Vec<(String, &str)> =
        vec![
        (
            edit("42	3	2	2	0	0	0	0	0	0	0", "42	3	2	2	0	0	0	0	0	0	1"),
            "tiny.m:36: in-service branches form a cycle 5-10-42-3-5 (found at branch 3-5); a \
             radial feeder needs exactly one path from bus 7 to every bus: set BR_STATUS (column \
             11) to 0 on one branch of the loop, as the case's open switches have",
        ),
        (
            edit("42	0.05	0	1	-1	1	100	0", "42	0.05	0	1	-1	1	100	1"),
            "tiny.m:27: a second in-service generator (at bus 42): gridpoll models the substation \
             (bus 7) as the only source; set its GEN_STATUS to 0, or enter its output as a \
             negative load (PD, QD) at its bus",
        ),
        (
            edit("pf = 0.9;", "for k = 1:3\n  mpc.bus(k, PD) = 0;\nend\npf = 0.9;"),
            "tiny.m:56: `for` statements are not supported in a case file; write the tables out \
             or convert the case with MATPOWER's savecase",
        ),
        (
            edit("pf = 0.9;", "mpc.bus(:, PD) = mpc.bus(:, PD) * mpc.bus(:, QD);\npf = 0.9;"),
            "tiny.m:56: matrix product (6×1 * 6×1) is not supported; only scalar and \
             element-wise arithmetic",
        ),
        (
            edit("pf = 0.9;", "pf = loadfactor(0.9);"),
            "tiny.m:56: `loadfactor(…)` is not a function gridpoll evaluates (sqrt, abs, exp, \
             log, log10, sin, cos, tan, asin, acos, atan, round, floor, ceil)",
        ),
        (
            edit("pf = 0.9;", "disp(pf)"),
            "tiny.m:56: cannot interpret this statement (it starts with `disp`); gridpoll reads \
             assignments to mpc fields and scalar variables only",
        ),
        (
            edit("mpc.version = '2';", "mpc.version = '1';"),
            "tiny.m:7: case format version '1' is not supported; gridpoll reads version 2 \
             (convert with MATPOWER's savecase)",
        ),
        (
            edit("10	2	90", "10	3	90"),
            "tiny.m:17: bus 10 is a second reference bus (BUS_TYPE = 3; bus 7 at line 16 is the \
             first): gridpoll models one substation; make it a load bus (type 1)",
        ),
        (
            edit("7	3	0	0", "7	1	0	0"),
            "tiny.m:15: mpc.bus has no reference bus (BUS_TYPE = 3); mark the substation bus with \
             type 3",
        ),
        (
            edit("7	10	0.5	0.4	0.0001	0	0	0	0	0", "7	10	0.5	0.4	0.0001	0	0	0	0	30"),
            "tiny.m:33: branch 7-10 is a phase shifter (SHIFT = 30°), which is not modelled; set \
             SHIFT to 0",
        ),
        (
            edit("42	10	0.8	0.6	0	0	0	0	1", "42	10	0.8	0.6	0	0	0	0	1.05"),
            "tiny.m:34: branch 42-10 has an off-nominal turns ratio (TAP = 1.05): the LinDistFlow \
             sensitivities assume nominal ratios; set TAP to 0 or 1",
        ),
        (
            edit("10	5	1.0	0.9", "10	5	-1.0	0.9"),
            "tiny.m:35: branch 10-5 has a negative impedance (r = -0.062392528869023106, x = \
             0.0561532759821208): series compensation is not modelled",
        ),
        (
            edit("10	5	1.0	0.9", "10	5	0	0"),
            "tiny.m:35: branch 10-5 has zero impedance (a closed switch): gridpoll needs r or x \
             > 0; merge its two buses",
        ),
        (
            edit("3	5	0.7", "3	8	0.7"),
            "tiny.m:36: branch 3-8 refers to bus 8, which is not in mpc.bus",
        ),
        (
            edit("5	1	120	80", "3	1	120	80"),
            "tiny.m:20: bus 3 listed twice (lines 18 and 20)",
        ),
        (
            edit("10	5	1.0	0.9	0	0	0	0	0	0	1", "10	5	1.0	0.9	0	0	0	0	0	0	0"),
            "tiny.m:20: bus(es) 3, 5 not reachable from slack bus 7 through in-service branches; \
             close a switch to connect them (BR_STATUS = 1) or remove them",
        ),
        (
            edit("7	3	0	0	0	0	1	1	0	12.66	1	1	1;", "7	3	0	0	0	0	1	1	0	12.66	1	1;"),
            "tiny.m:16: this row has 12 entries, the row at line 15 has 13 (every row of a matrix \
             needs the same number)",
        ),
        (
            edit("];\n\n%% generator data", "\n%% generator data"),
            "tiny.m:14: `[` is never closed by `]` (an assignment follows at line 24)",
        ),
        (
            edit("	7	0	0	10	-10	1.02	100	1	10	0;\n", ""),
            "tiny.m:16: no in-service generator at the reference bus 7: gridpoll takes the slack \
             voltage from its VG; add a row to mpc.gen for bus 7",
        ),
        (
            edit("mpc.baseMVA = 50/5;", "mpc.baseMVA = 50/0;"),
            "tiny.m:10: mpc.baseMVA must be positive and finite (inf)",
        ),
        (
            edit("mpc.bus(1, QD)", "mpc.bus(7, QD)"),
            "tiny.m:57: row index 7 of mpc.bus is not an integer in 1..6 (mpc.bus is never \
             enlarged by an assignment here)",
        ),
        (
            edit("42	1	100	60", "42.5	1	100	60"),
            "tiny.m:15: mpc.bus: column BUS_I = 42.5 is not a bus number (a positive integer)",
        ),
        (
            edit("12.66	1	1	1;", "12.66	1	1	1;\n	8	1	0	0	0	0	1	1	0	12.66	1	1.1;"),
            "tiny.m:17: this row has 12 entries, the row at line 15 has 13 (every row of a matrix \
             needs the same number)",
        ),
    ];
    let mut wrong = Vec::new();
    for (text, want) in cases {
        let got = refusal(&text);
        if got != want {
            wrong.push(format!("got:  {got}\nwant: {want}"));
        }
        assert_eq!(got.lines().count(), 1);
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n\n"));
    // Missing tables and an unclosed block comment.
    let e = parse_case("mpc.version = '2';\nmpc.baseMVA = 10;\n", "x.m").unwrap_err();
    assert_eq!(e.to_string(), "x.m:3: the case defines no mpc.bus");
    let e = parse_case("%{\nmpc.version = '2';\n", "x.m").unwrap_err();
    assert_eq!(
        e.to_string(),
        "x.m:1: block comment `%{` is never closed by `%}`"
    );
    let e = parse_case("mpc.baseMVA = 10;\n", "x.m").unwrap_err();
    assert_eq!(
        e.to_string(),
        "x.m:1: no `mpc.version = '2';`: gridpoll reads MATPOWER case format version 2 (convert \
         a version 1 case with MATPOWER's savecase)"
    );
}

#[test]
fn hostile_input_is_an_error_not_a_crash() {
    // Deep nesting, a huge range, stray bytes, an empty file.
    let deep = format!(
        "mpc.version = '2';\nx = {}1{};\n",
        "(".repeat(10_000),
        ")".repeat(10_000)
    );
    assert!(parse_case(&deep, "d.m")
        .unwrap_err()
        .message
        .contains("nested"));
    let range =
        "mpc.version = '2';\nmpc.bus = [1 3 0 0 0 0 1 1 0 1 1 1 1];\nmpc.bus(1:1e12, 1) = 0;\n";
    assert!(parse_case(range, "r.m").is_err());
    assert!(parse_case("mpc.version = '2'; \u{7}", "b.m").is_err());
    assert!(parse_case("", "e.m").is_err());
    let err = read_case(&common::root().join("scenarios")).unwrap_err();
    assert!(matches!(err, FeederError::Io { .. }), "{err}");
}
