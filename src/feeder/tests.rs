//! Unit tests of the feeder module: hand-worked networks, an independent
//! Newton power flow, the IEEE 33-bus data and every validation error.

use super::*;
use nalgebra::{Cholesky, Complex, DMatrix, DVector, SymmetricEigen};
use std::path::{Path, PathBuf};

/// The data set as shipped with gridpoll (`scenarios/data/ieee33-baran-wu`).
fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/data/ieee33-baran-wu")
}

fn ieee33() -> Feeder {
    Feeder::load(&data_dir(), 12.66, 10.0).expect("IEEE 33 data loads")
}

fn csv_feeder(buses: &str, lines: &str) -> Result<Feeder> {
    let b = parse_buses(buses, "buses.csv")?;
    let l = parse_lines(lines, "lines.csv")?;
    Feeder::new(&b, &l, 12.66, 10.0, "buses.csv", "lines.csv")
}

// ----- an independent AC power flow: Newton on the bus admittance matrix

/// Newton–Raphson power flow in rectangular coordinates, written from the
/// nodal equations S_i = V_i conj((Y V)_i) only (no tree, no sweep), with
/// a finite-difference Jacobian. Bus 0 is the slack at 1∠0; loads are
/// consumption in p.u.; branches are (from, to, r, x) in p.u.
fn newton_pf(
    n: usize,
    branches: &[(usize, usize, f64, f64)],
    p: &[f64],
    q: &[f64],
) -> Vec<Complex<f64>> {
    let mut y = vec![vec![Complex::new(0.0, 0.0); n]; n];
    for &(a, b, r, x) in branches {
        let g = Complex::new(1.0, 0.0) / Complex::new(r, x);
        y[a][a] += g;
        y[b][b] += g;
        y[a][b] -= g;
        y[b][a] -= g;
    }
    let volts = |z: &DVector<f64>| {
        let mut v = vec![Complex::new(1.0, 0.0)];
        for k in 1..n {
            v.push(Complex::new(z[2 * (k - 1)], z[2 * (k - 1) + 1]));
        }
        v
    };
    let residual = |z: &DVector<f64>| {
        let v = volts(z);
        let mut f = DVector::zeros(2 * (n - 1));
        for i in 1..n {
            let mut cur = Complex::new(0.0, 0.0);
            for j in 0..n {
                cur += y[i][j] * v[j];
            }
            let s_inj = v[i] * cur.conj();
            f[2 * (i - 1)] = s_inj.re + p[i];
            f[2 * (i - 1) + 1] = s_inj.im + q[i];
        }
        f
    };
    let mut z = DVector::from_fn(2 * (n - 1), |k, _| if k % 2 == 0 { 1.0 } else { 0.0 });
    for _ in 0..50 {
        let f = residual(&z);
        if f.amax() < 1e-14 {
            break;
        }
        let h = 1e-7;
        let mut jac = DMatrix::zeros(f.len(), f.len());
        for c in 0..f.len() {
            let mut zp = z.clone();
            let mut zm = z.clone();
            zp[c] += h;
            zm[c] -= h;
            jac.set_column(c, &((residual(&zp) - residual(&zm)) / (2.0 * h)));
        }
        let step = jac.lu().solve(&f).expect("Newton Jacobian is regular");
        z -= step;
    }
    assert!(residual(&z).amax() < 1e-12, "Newton converged");
    volts(&z)
}

// A 3-bus line 1–2–3 worked by hand in per unit.
const R1: f64 = 0.01;
const X1: f64 = 0.03;
const R2: f64 = 0.02;
const X2: f64 = 0.05;

fn three_bus_line(p2: f64, q2: f64, p3: f64, q3: f64) -> Feeder {
    let zb = 12.66 * 12.66 / 10.0;
    let buses = format!(
        "bus,p_kw,q_kvar\n1,0,0\n2,{},{}\n3,{},{}\n",
        p2 * 1e4,
        q2 * 1e4,
        p3 * 1e4,
        q3 * 1e4
    );
    let lines = format!(
        "from,to,r_ohm,x_ohm,in_service\n1,2,{},{},1\n3,2,{},{},1\n",
        R1 * zb,
        X1 * zb,
        R2 * zb,
        X2 * zb
    );
    csv_feeder(&buses, &lines).expect("3-bus line is a tree")
}

#[test]
fn three_bus_sensitivities_by_hand() {
    let f = three_bus_line(0.0, 0.0, 0.0, 0.0);
    let s = f.sensitivities();
    assert_eq!(s.buses, vec![2, 3]);
    // Paths: 1→2 = {b12}, 1→3 = {b12, b23}; common paths by hand.
    let x_hand = [[X1, X1], [X1, X1 + X2]];
    let r_hand = [[R1, R1], [R1, R1 + R2]];
    for i in 0..2 {
        for j in 0..2 {
            assert!((s.x[(i, j)] - x_hand[i][j]).abs() < 1e-12, "X[{i}][{j}]");
            assert!((s.r[(i, j)] - r_hand[i][j]).abs() < 1e-12, "R[{i}][{j}]");
        }
    }
}

#[test]
fn branched_four_bus_common_path_by_hand() {
    // 1–2, 2–3, 2–4: buses 3 and 4 share only branch 1–2.
    let f = csv_feeder(
        "bus,p_kw,q_kvar\n1,0,0\n2,0,0\n3,0,0\n4,0,0\n",
        "from,to,r_ohm,x_ohm,in_service\n1,2,1.0,2.0,1\n2,3,3.0,5.0,1\n4,2,7.0,11.0,1\n",
    )
    .expect("tree");
    let zb = f.z_base();
    let s = f.sensitivities();
    let x_hand = [[2.0, 2.0, 2.0], [2.0, 7.0, 2.0], [2.0, 2.0, 13.0]];
    let r_hand = [[1.0, 1.0, 1.0], [1.0, 4.0, 1.0], [1.0, 1.0, 8.0]];
    for i in 0..3 {
        for j in 0..3 {
            assert!((s.x[(i, j)] * zb - x_hand[i][j]).abs() < 1e-9);
            assert!((s.r[(i, j)] * zb - r_hand[i][j]).abs() < 1e-9);
        }
    }
}

/// Central differences of the Newton solution with respect to injected
/// power at bus j (index 1 or 2), for the 3-bus line at a given load.
fn newton_derivatives(p: [f64; 3], q: [f64; 3]) -> ([[f64; 2]; 2], [[f64; 2]; 2]) {
    let br = [(0, 1, R1, X1), (1, 2, R2, X2)];
    let h = 1e-5;
    let mag = |p: &[f64], q: &[f64]| -> Vec<f64> {
        newton_pf(3, &br, p, q).iter().map(|v| v.norm()).collect()
    };
    let mut dq = [[0.0; 2]; 2];
    let mut dp = [[0.0; 2]; 2];
    for j in 0..2 {
        let (mut qp, mut qm) = (q, q);
        qp[j + 1] -= h; // injection +h = consumption −h
        qm[j + 1] += h;
        let (mut pp, mut pm) = (p, p);
        pp[j + 1] -= h;
        pm[j + 1] += h;
        let (vqp, vqm) = (mag(&p, &qp), mag(&p, &qm));
        let (vpp, vpm) = (mag(&pp, &q), mag(&pm, &q));
        for i in 0..2 {
            dq[i][j] = (vqp[i + 1] - vqm[i + 1]) / (2.0 * h);
            dp[i][j] = (vpp[i + 1] - vpm[i + 1]) / (2.0 * h);
        }
    }
    (dp, dq)
}

#[test]
fn sensitivities_are_the_ac_derivative_at_the_unloaded_point() {
    let f = three_bus_line(0.0, 0.0, 0.0, 0.0);
    let s = f.sensitivities();
    let (dp, dq) = newton_derivatives([0.0; 3], [0.0; 3]);
    for i in 0..2 {
        for j in 0..2 {
            assert!(
                (dq[i][j] - s.x[(i, j)]).abs() < 1e-7,
                "dV{i}/dq{j}: {} vs {}",
                dq[i][j],
                s.x[(i, j)]
            );
            assert!(
                (dp[i][j] - s.r[(i, j)]).abs() < 1e-7,
                "dV{i}/dp{j}: {} vs {}",
                dp[i][j],
                s.r[(i, j)]
            );
        }
    }
}

#[test]
fn sensitivities_are_first_order_accurate_at_a_loaded_point() {
    // Away from the unloaded point the exact derivative picks up terms
    // proportional to the loading (losses, angle, 1/|V|). So (a) at a
    // point with |V_3| ≈ 0.98 the mismatch is a few percent of the
    // sensitivity scale, and (b) halving the load halves the mismatch.
    let br = [(0, 1, R1, X1), (1, 2, R2, X2)];
    let f = three_bus_line(0.0, 0.0, 0.0, 0.0);
    let s = f.sensitivities();
    let scale = s.x.amax();
    let mismatch = |load: f64| {
        let (p, q) = ([0.0, 0.2 * load, 0.2 * load], [0.0, 0.1 * load, 0.1 * load]);
        let (dp, dq) = newton_derivatives(p, q);
        let mut worst: f64 = 0.0;
        for i in 0..2 {
            for j in 0..2 {
                worst = worst
                    .max((dq[i][j] - s.x[(i, j)]).abs())
                    .max((dp[i][j] - s.r[(i, j)]).abs());
            }
        }
        let v3 = newton_pf(3, &br, &p, &q)[2].norm();
        (worst / scale, v3)
    };
    let (full, v3) = mismatch(1.0);
    assert!(v3 < 0.985 && v3 > 0.95, "operating point |V3| = {v3}");
    assert!(full < 0.05, "mismatch {full} of the sensitivity scale");
    let (half, _) = mismatch(0.5);
    let ratio = full / half;
    assert!(
        ratio > 1.7 && ratio < 2.3,
        "mismatch is first order in the load: ratio {ratio}"
    );
}

#[test]
fn sweep_matches_newton() {
    let (p, q) = ([0.0, 0.3, 0.2], [0.0, 0.1, 0.15]);
    let f = three_bus_line(p[1], q[1], p[2], q[2]);
    let sweep = f
        .ac_power_flow(&f.p_load_pu, &f.q_load_pu)
        .expect("sweep converges");
    let newton = newton_pf(3, &[(0, 1, R1, X1), (1, 2, R2, X2)], &p, &q);
    for k in 0..3 {
        assert!((sweep[k] - newton[k]).norm() < 1e-10, "bus {}", k + 1);
    }
}

#[test]
fn ieee33_sweep_matches_newton() {
    let f = ieee33();
    let branches: Vec<(usize, usize, f64, f64)> = (1..f.n_buses())
        .filter_map(|k| f.parent[k].map(|p| (p, k, f.r_pu[k], f.x_pu[k])))
        .collect();
    let newton = newton_pf(f.n_buses(), &branches, &f.p_load_pu, &f.q_load_pu);
    let sweep = f
        .ac_power_flow(&f.p_load_pu, &f.q_load_pu)
        .expect("sweep converges");
    for k in 0..f.n_buses() {
        assert!((sweep[k] - newton[k]).norm() < 1e-9, "bus {}", f.bus_ids[k]);
    }
}

#[test]
fn lindistflow_error_is_second_order_in_load() {
    // Dropping the losses is a second-order approximation: halving the
    // load should quarter the profile error against the exact AC flow.
    let f = ieee33();
    let err = |scale: f64| {
        let lin = f.lindistflow_profile(scale).expect("profile");
        let ac = f.ac_profile(scale).expect("ac");
        lin.v_magnitude
            .iter()
            .zip(&ac)
            .fold(0.0, |m: f64, (a, b)| m.max((a - b).abs()))
    };
    let ratio = err(0.2) / err(0.1);
    assert!(ratio > 3.5 && ratio < 4.5, "error ratio {ratio}");
}

#[test]
fn x_is_path_incidence_congruence() {
    // X = Mᵀ diag(x) M with M[e][k] = 1 iff branch e lies on the path to
    // bus k; built by walking parents, independently of the LCA code.
    let f = ieee33();
    let n = f.n_buses();
    let mut m = DMatrix::zeros(n - 1, n - 1);
    for k in 1..n {
        let mut c = k;
        while f.parent[c].is_some() {
            m[(c - 1, k - 1)] = 1.0;
            c = f.parent[c].unwrap_or(0);
        }
    }
    let xd = DMatrix::from_diagonal(&DVector::from_iterator(n - 1, f.x_pu[1..].iter().copied()));
    let x = m.transpose() * xd * &m;
    let s = f.sensitivities();
    assert!((x - &s.x).amax() < 1e-12);
    assert!(
        Cholesky::new(s.x.clone()).is_some(),
        "X is positive definite"
    );
    assert!(
        Cholesky::new(s.r.clone()).is_some(),
        "R is positive definite"
    );
}

// ----- the IEEE 33-bus data

#[test]
fn ieee33_parses_to_the_published_feeder() {
    let f = ieee33();
    assert_eq!(f.n_buses(), 33);
    let p_kw: f64 = f.p_load_pu.iter().sum::<f64>() * 1e4;
    let q_kvar: f64 = f.q_load_pu.iter().sum::<f64>() * 1e4;
    assert!((p_kw - 3715.0).abs() < 1e-6, "{p_kw}");
    assert!((q_kvar - 2300.0).abs() < 1e-6, "{q_kvar}");
    // Bus 18 is the end of the main trunk, 17 branches from the substation.
    let k18 = f.index_of(18).expect("bus 18");
    assert_eq!(f.depth[k18], 17);
    assert!((f.z_base() - 16.02756).abs() < 1e-5);
}

#[test]
fn ieee33_ac_power_flow_matches_published_minimum() {
    let ac = ieee33().ac_profile(1.0).expect("converges");
    let (bus, v) = min_voltage(&ieee33().bus_ids, &ac);
    assert_eq!(bus, 18);
    // Baran & Wu publish four digits, 0.9131: the solution must round to
    // them (it agrees with the Newton solution to 1e-9 bus by bus, see
    // `ieee33_sweep_matches_newton`, so the only slack left is the
    // publication's rounding, half a unit of its last digit).
    assert_eq!((v * 1e4).round(), 9131.0, "AC min {v}");
}

#[test]
fn ieee33_lindistflow_minimum_is_at_bus_18_and_optimistic() {
    let f = ieee33();
    let lin = f.lindistflow_profile(1.0).expect("profile");
    let (bus, v) = min_voltage(&lin.buses, &lin.v_magnitude);
    assert_eq!(bus, 18);
    let (ac_bus, ac) = min_voltage(&f.bus_ids, &f.ac_profile(1.0).expect("ac"));
    assert_eq!(ac_bus, 18);
    assert!(v > ac && v < ac + 0.01, "LinDistFlow {v} vs AC {ac}");
    let (fo_bus, fo) = min_voltage(&lin.buses, &lin.v_first_order);
    assert_eq!(fo_bus, 18);
    assert!(fo > v, "first-order magnitude is the more optimistic");
}

// ----- validation errors

const BUSES4: &str = "bus,p_kw,q_kvar\n1,0,0\n2,10,5\n3,10,5\n4,10,5\n";

#[test]
fn cycle_is_rejected_with_its_branch() {
    let lines = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,3,1,1,1\n3,4,1,1,1\n4,2,1,1,1\n";
    let err = csv_feeder(BUSES4, lines).expect_err("cycle").to_string();
    assert!(err.contains("cycle"), "{err}");
    assert!(err.contains("lines.csv:"), "{err}");
    // A tie switch left out of service is fine.
    let open = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,3,1,1,1\n3,4,1,1,1\n4,2,1,1,0\n";
    assert!(csv_feeder(BUSES4, open).is_ok());
}

#[test]
fn parallel_branches_are_a_cycle() {
    let lines = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,1,1,1,1\n2,3,1,1,1\n3,4,1,1,1\n";
    let err = csv_feeder(BUSES4, lines).expect_err("2-cycle").to_string();
    assert!(err.contains("cycle"), "{err}");
}

#[test]
fn disconnected_bus_is_named() {
    // 3–4 is an island (only its tie to the rest is open).
    let lines = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n3,4,1,1,1\n2,3,1,1,0\n";
    let err = csv_feeder(BUSES4, lines).expect_err("island").to_string();
    assert!(
        err.contains("3, 4") && err.contains("not reachable"),
        "{err}"
    );
}

#[test]
fn ieee33_with_a_tie_closed_or_a_branch_opened_is_rejected() {
    let dir = data_dir();
    let buses = std::fs::read_to_string(dir.join("buses.csv")).expect("read");
    let lines = std::fs::read_to_string(dir.join("lines.csv")).expect("read");
    let closed = lines.replace("18,33,0.5000,0.5000,0", "18,33,0.5000,0.5000,1");
    assert_ne!(closed, lines);
    let err = csv_feeder(&buses, &closed).expect_err("loop").to_string();
    assert!(
        err.contains("cycle") && err.contains("18") && err.contains("33"),
        "{err}"
    );
    let opened = lines.replace("17,18,0.7320,0.5740,1", "17,18,0.7320,0.5740,0");
    assert_ne!(opened, lines);
    let err = csv_feeder(&buses, &opened).expect_err("island").to_string();
    assert!(err.contains("bus(es) 18 not reachable"), "{err}");
}

#[test]
fn bad_number_names_file_line_and_column() {
    let buses = "bus,p_kw,q_kvar\n1,0,0\n\n2,1O0,5\n";
    let err = parse_buses(buses, "buses.csv")
        .expect_err("bad number")
        .to_string();
    assert!(err.starts_with("buses.csv:4: column p_kw:"), "{err}");
    assert!(err.contains("1O0"), "{err}");
    let inf = parse_buses("bus,p_kw,q_kvar\n1,0,inf\n", "b.csv")
        .expect_err("inf")
        .to_string();
    assert!(inf.starts_with("b.csv:2: column q_kvar:"), "{inf}");
    let neg = parse_lines("from,to,r_ohm,x_ohm,in_service\n1,2,-1,1,1\n", "l.csv")
        .expect_err("neg")
        .to_string();
    assert!(neg.starts_with("l.csv:2: column r_ohm:"), "{neg}");
    let flag = parse_lines("from,to,r_ohm,x_ohm,in_service\n1,2,1,1,yes\n", "l.csv")
        .expect_err("flag")
        .to_string();
    assert!(flag.starts_with("l.csv:2: column in_service:"), "{flag}");
    let bus0 = parse_lines("from,to,r_ohm,x_ohm,in_service\n0,2,1,1,1\n", "l.csv")
        .expect_err("bus 0")
        .to_string();
    assert!(bus0.starts_with("l.csv:2: column from:"), "{bus0}");
}

#[test]
fn header_and_row_shape_errors() {
    let err = parse_buses("bus,p,q_kvar\n1,0,0\n", "b.csv")
        .expect_err("missing column")
        .to_string();
    assert!(err.starts_with("b.csv:1: column p_kw: missing"), "{err}");
    let err = parse_buses("bus,p_kw,q_kvar\n1,0\n", "b.csv")
        .expect_err("short row")
        .to_string();
    assert!(err.starts_with("b.csv:2: expected 3"), "{err}");
    assert!(parse_buses("", "b.csv").is_err());
    // Column order, case, spaces, CRLF and comments do not matter.
    let ok = parse_buses("# loads\r\nQ_KVAR, bus ,p_kw\r\n5,2,10\r\n", "b.csv").expect("parses");
    assert_eq!(
        ok,
        vec![BusRecord {
            bus: 2,
            p_kw: 10.0,
            q_kvar: 5.0,
            line: 3
        }]
    );
}

#[test]
fn bus_list_errors() {
    let lines = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,3,1,1,1\n";
    let dup = csv_feeder("bus,p_kw,q_kvar\n1,0,0\n2,0,0\n2,0,0\n3,0,0\n", lines)
        .expect_err("dup")
        .to_string();
    assert!(dup.contains("bus 2 listed twice"), "{dup}");
    let no_slack = csv_feeder("bus,p_kw,q_kvar\n2,0,0\n3,0,0\n", lines)
        .expect_err("slack")
        .to_string();
    assert!(no_slack.contains("slack bus 1"), "{no_slack}");
    let unknown = csv_feeder("bus,p_kw,q_kvar\n1,0,0\n2,0,0\n", lines)
        .expect_err("unknown")
        .to_string();
    assert!(
        unknown.contains("lines.csv:3") && unknown.contains("bus 3"),
        "{unknown}"
    );
    let self_loop = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,2,1,1,0\n";
    let err = csv_feeder("bus,p_kw,q_kvar\n1,0,0\n2,0,0\n", self_loop)
        .expect_err("self loop")
        .to_string();
    assert!(err.contains("itself"), "{err}");
}

#[test]
fn missing_data_dir_is_an_io_error() {
    let err = Feeder::load(Path::new("/nonexistent/feeder"), 12.66, 10.0).expect_err("no dir");
    assert!(matches!(err, FeederError::Io { .. }));
    assert!(err.to_string().contains("buses.csv"));
}

// ----- the model

#[test]
fn model_is_coupled_and_mildly_unstable() {
    let f = ieee33();
    let opts = FeederOptions::ieee33();
    let m = build_model(&f, &opts).expect("model");
    let n = 32;
    assert_eq!((m.a.nrows(), m.a.ncols()), (n, n));
    let off: f64 = (0..n)
        .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
        .map(|ij| m.a[ij].abs())
        .sum();
    assert!(off > 0.1, "A has substantial off-diagonal mass: {off}");
    // Neighbours along the trunk are coupled more than buses on different
    // laterals (which share only the first branch).
    let (k17, k18, k22) = (17 - 2, 18 - 2, 22 - 2);
    assert!(m.a[(k18, k17)] > 10.0 * m.a[(k18, k22)]);
    // Spectral radius from an independent power iteration.
    let mut v = DVector::from_element(n, 1.0);
    let mut rho = 0.0;
    for _ in 0..2000 {
        let w = &m.a * &v;
        rho = w.norm() / v.norm();
        v = w.normalize();
    }
    assert!(
        (rho - (DEFAULT_A_SELF + DEFAULT_A_COUPLING)).abs() < 1e-6,
        "rho {rho}"
    );
    assert!((m.spectral_radius() - rho).abs() < 1e-6);
    assert!(rho > 1.0 && rho < 1.06);
}

#[test]
fn q_and_p0_are_symmetric_positive_definite() {
    let m = build_model(&ieee33(), &FeederOptions::ieee33()).expect("model");
    for (name, mat) in [("Q", &m.q), ("P0", &m.p0)] {
        assert_eq!(mat, &mat.transpose(), "{name} symmetric");
        assert!(Cholesky::new(mat.clone()).is_some(), "{name} PD");
    }
}

#[test]
fn unstable_modes_are_controllable_and_observable() {
    // PBH: every eigenvector of A with |λ| ≥ 1 must be seen by some DER
    // column and by some sensor, or regulation would be impossible.
    let m = build_model(&ieee33(), &FeederOptions::ieee33()).expect("model");
    let eig = SymmetricEigen::new(m.a.clone());
    let mut unstable = 0;
    for (k, l) in eig.eigenvalues.iter().enumerate() {
        if l.abs() >= 1.0 {
            unstable += 1;
            let v = eig.eigenvectors.column(k);
            assert!(
                (m.b.transpose() * v).amax() > 1e-3,
                "mode {l} uncontrollable"
            );
            let seen = m
                .sensors
                .iter()
                .map(|s| (&s.h * v)[0].abs())
                .fold(0.0, f64::max);
            assert!(seen > 1e-3, "mode {l} unobservable");
        }
    }
    assert_eq!(unstable, m.unstable_modes());
    assert!(unstable >= 1);
}

#[test]
fn physical_signs() {
    let f = ieee33();
    let m = build_model(&f, &FeederOptions::ieee33()).expect("model");
    // A load increase lowers every voltage, most at the trunk end.
    assert!(m.x0.iter().all(|v| *v < 0.0));
    assert_eq!(m.state_buses[m.x0.imin()], 18);
    // Injecting reactive power raises every voltage, most at its own bus.
    assert!(m.b.iter().all(|v| *v > 0.0));
    for (j, bus) in m.der_buses.iter().enumerate() {
        assert_eq!(m.state_buses[m.b.column(j).imax()], *bus);
    }
}

#[test]
fn bad_options_are_rejected() {
    let f = ieee33();
    let with = |g: &dyn Fn(&mut FeederOptions)| {
        let mut o = FeederOptions::ieee33();
        g(&mut o);
        build_model(&f, &o)
    };
    let meters = |bus, std_pu| {
        vec![MeterClass {
            name: "m".into(),
            std_pu,
            buses: MeterSet::Buses(vec![bus]),
        }]
    };
    let e = with(&|o| o.der_buses = Some(vec![1]))
        .expect_err("slack DER")
        .to_string();
    assert!(e.contains("slack"), "{e}");
    let e = with(&|o| o.meters = meters(99, 0.001))
        .expect_err("bus 99")
        .to_string();
    assert!(e.contains("99"), "{e}");
    assert!(with(&|o| o.meters = meters(6, 0.0)).is_err());
    assert!(with(&|o| o.der_buses = Some(vec![18, 18])).is_err());
    assert!(with(&|o| o.meters.clear()).is_err());
    assert!(with(&|o| o.noise_floor_std_pu = f64::NAN).is_err());
}

// ----- the scenario text

fn parsed_matrix(v: &toml::Value, key: &str) -> DMatrix<f64> {
    let rows = v[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} is an array"));
    let data: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap_or_else(|| panic!("{key} row"))
                .iter()
                .map(|x| {
                    x.as_float()
                        .or(x.as_integer().map(|i| i as f64))
                        .expect("number")
                })
                .collect()
        })
        .collect();
    let ncols = data.first().map_or(0, Vec::len);
    assert!(
        data.iter().all(|r| r.len() == ncols),
        "{key} is rectangular"
    );
    DMatrix::from_fn(data.len(), ncols, |i, j| data[i][j])
}

fn close(a: &DMatrix<f64>, b: &DMatrix<f64>) -> bool {
    a.shape() == b.shape()
        && a.iter()
            .zip(b.iter())
            .all(|(x, y)| (x - y).abs() <= 1e-6 * y.abs().max(1e-12))
}

#[test]
fn scenario_toml_parses_with_the_right_dimensions() {
    let opts = FeederOptions::ieee33();
    let text = ieee33_scenario(&data_dir(), &opts, &ScenarioCounts::ieee33()).expect("scenario");
    let v: toml::Value = toml::from_str(&text).expect("valid TOML");
    let m = build_model(&ieee33(), &opts).expect("model");
    let specs = opts.resolve(&ieee33()).expect("meters").sensors;
    let (n, nu, ns) = (32, m.der_buses.len(), specs.len());
    assert_eq!(v["name"].as_str(), Some("ieee33"));
    assert_eq!(v["horizon"].as_integer(), Some(40));
    let model = &v["model"];
    for (key, shape, ours) in [
        ("A", (n, n), &m.a),
        ("B", (n, nu), &m.b),
        ("Q", (n, n), &m.q),
        ("P0", (n, n), &m.p0),
    ] {
        let got = parsed_matrix(model, key);
        assert_eq!(got.shape(), shape, "{key}");
        assert!(close(&got, ours), "{key} round-trips");
    }
    let x0 = model["x0"].as_array().expect("x0");
    assert_eq!(x0.len(), n);
    assert_eq!(model["x0_hat"].as_array().map(Vec::len), Some(n));
    assert_eq!(parsed_matrix(&v["cost"], "D").shape(), (n, n));
    assert_eq!(parsed_matrix(&v["cost"], "E").shape(), (nu, nu));
    let q = parsed_matrix(model, "Q");
    assert!(
        Cholesky::new((&q + q.transpose()) * 0.5).is_some(),
        "parsed Q is PD"
    );
    let a = parsed_matrix(model, "A");
    assert!(
        a.iter()
            .enumerate()
            .any(|(k, x)| k % (n + 1) != 0 && *x != 0.0),
        "parsed A not diagonal"
    );

    let sensors = v["sensors"].as_array().expect("sensors");
    assert_eq!(sensors.len(), ns);
    for (s, spec) in sensors.iter().zip(&specs) {
        assert_eq!(s["name"].as_str(), Some(format!("V{}", spec.bus).as_str()));
        let h = parsed_matrix(s, "H");
        assert_eq!(h.shape(), (1, n));
        assert_eq!(h.sum(), 1.0);
        assert_eq!(h[(0, spec.bus - 2)], 1.0, "H picks bus {}", spec.bus);
        let r = parsed_matrix(s, "R");
        let want = (spec.noise_std_pu / opts.voltage_unit_pu).powi(2);
        assert_eq!(r.shape(), (1, 1));
        assert!((r[(0, 0)] - want).abs() < 1e-9 * want);
    }
    let order: Vec<i64> = v["schedule"]["round_robin_order"]
        .as_array()
        .expect("order")
        .iter()
        .filter_map(toml::Value::as_integer)
        .collect();
    assert_eq!(order, (1..=ns as i64).collect::<Vec<_>>());
    assert_eq!(v["schedule"]["objective"].as_str(), Some("trace"));
    assert_eq!(v["schedule"]["window"].as_integer(), Some(3));
    assert_eq!(v["schedule"]["slots_per_step"].as_integer(), Some(1));
    assert_eq!(v["schedule"]["baseline"].as_str(), Some("round-robin"));
    assert_eq!(v["schedule"]["compare"].as_array().map(Vec::len), Some(3));
    assert_eq!(v["simulation"]["runs"].as_integer(), Some(200));
    assert_eq!(v["simulation"]["seed"].as_integer(), Some(1));
}

#[test]
fn scenario_follows_the_options() {
    let class = |bus, std_pu| MeterClass {
        name: format!("at {bus}"),
        std_pu,
        buses: MeterSet::Buses(vec![bus]),
    };
    let opts = FeederOptions {
        der_buses: Some(vec![18, 33]),
        meters: vec![class(18, 0.002), class(25, 0.004)],
        ..FeederOptions::ieee33()
    };
    let counts = ScenarioCounts {
        horizon: 10,
        ..ScenarioCounts::ieee33()
    };
    let text = ieee33_scenario(&data_dir(), &opts, &counts).expect("scenario");
    let v: toml::Value = toml::from_str(&text).expect("valid TOML");
    assert_eq!(parsed_matrix(&v["model"], "B").shape(), (32, 2));
    assert_eq!(parsed_matrix(&v["cost"], "E").shape(), (2, 2));
    assert_eq!(v["sensors"].as_array().map(Vec::len), Some(2));
    assert_eq!(v["horizon"].as_integer(), Some(10));
}

#[test]
fn scenario_has_exactly_the_gridpoll_keys() {
    // Through gridpoll's own parser and validation (unknown keys are
    // errors there), not a copy of its schema.
    let text = ieee33_scenario(
        &data_dir(),
        &FeederOptions::ieee33(),
        &ScenarioCounts::ieee33(),
    )
    .expect("scenario");
    let s =
        crate::scenario::Scenario::parse("ieee33.toml", &text).expect("a valid gridpoll scenario");
    assert_eq!(s.model.n(), 32);
    assert_eq!(s.model.sensors[0].h.ncols(), 32);
    assert_eq!(s.model.n_sensors(), 8);
    s.problem().expect("plannable");
}
