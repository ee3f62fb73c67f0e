//! The load-walk model of an imported feeder and the structure the planners
//! exploit at feeder scale: `Q` against a Monte Carlo of the load model
//! (through LinDistFlow and through the AC power flow at light load), the
//! model's shape and defaults, the diagonal prediction against the dense
//! kernel bit for bit, the greedy against a greedy that evaluates every
//! candidate in full, the structured exact `E[J]` against the dense one, and
//! the refusals with their numbers.

mod common;

use gridpoll::feeder::{
    import_file, AcPowerFlow, Dynamics, FeederOptions, Imported, MeterClass, MeterSet,
};
use gridpoll::model::kalman::CovWorkspace;
use gridpoll::model::problem::{Problem, Selection};
use gridpoll::model::{Model, Objective, Sensor};
use gridpoll::scenario::Scenario;
use gridpoll::schedule::{greedy::Greedy, Scheduler};
use gridpoll::sim::expected::{self, Prior};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn case(name: &str) -> std::path::PathBuf {
    common::root().join(format!("scenarios/data/matpower/{name}.m"))
}

fn import(name: &str, opts: &FeederOptions) -> Imported {
    import_file(&case(name), opts).expect("imports")
}

fn scenario(name: &str) -> Scenario {
    Scenario::load(&common::root().join(format!("scenarios/{name}.toml"))).expect("loads")
}

// ---------------------------------------------------------------------------
// The load-walk model
// ---------------------------------------------------------------------------

#[test]
fn load_walk_q_is_the_covariance_of_the_load_model() {
    // Draw the per-slot load changes the model states (independent across
    // buses, std = step × |load|, P and Q separately), map them to voltage
    // changes with LinDistFlow, and compare every entry of the sample
    // covariance with Q minus its floor, within 5 standard errors.
    let step = 0.05;
    let opts = FeederOptions {
        dynamics: Dynamics::LoadWalk { rho: 1.0, step },
        ..FeederOptions::imported()
    };
    let imp = import("case33bw", &opts);
    let (f, m) = (&imp.feeder, &imp.model);
    let n = m.state_buses.len();
    let unit = 1.0 / opts.voltage_unit_pu;
    let floor = (opts.noise_floor_std_pu * unit).powi(2);
    let q_load = &m.q - DMatrix::identity(n, n) * floor;
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let runs = 20_000;
    let mut sum = DMatrix::<f64>::zeros(n, n);
    for _ in 0..runs {
        let dp = DVector::from_fn(n, |k, _| {
            step * f.p_load_pu[k + 1].abs() * {
                let z: f64 = StandardNormal.sample(&mut rng);
                z
            }
        });
        let dq = DVector::from_fn(n, |k, _| {
            step * f.q_load_pu[k + 1].abs() * {
                let z: f64 = StandardNormal.sample(&mut rng);
                z
            }
        });
        // A load increase lowers the voltages: Δ|V| = −(R δp + X δq).
        let dv = -(&m.r_sens * dp + &m.x_sens * dq) * unit;
        sum += &dv * dv.transpose();
    }
    let c = sum / runs as f64;
    for i in 0..n {
        for j in 0..n {
            let se =
                ((q_load[(i, i)] * q_load[(j, j)] + q_load[(i, j)].powi(2)) / runs as f64).sqrt();
            assert!(
                (c[(i, j)] - q_load[(i, j)]).abs() < 5.0 * se,
                "Q[{i}][{j}]: sample {} vs model {} (se {se})",
                c[(i, j)],
                q_load[(i, j)]
            );
        }
    }
    // The network shapes the noise: far from diagonal.
    let corr = q_load[(16, 31)] / (q_load[(16, 16)] * q_load[(31, 31)]).sqrt();
    assert!(corr > 0.3, "buses 18 and 33 correlated: {corr}");
}

#[test]
fn load_walk_q_matches_the_ac_power_flow_at_light_load() {
    // The same load model through the AC power flow, at 5 % of the case's
    // loads (where LinDistFlow is the AC derivative to about 1 %): every
    // bus's variance within the statistical error plus 3 %.
    let step = 0.05;
    let opts = FeederOptions {
        dynamics: Dynamics::LoadWalk { rho: 1.0, step },
        ..FeederOptions::imported()
    };
    let imp = import("case69", &opts);
    let (f, m) = (&imp.feeder, &imp.model);
    let n = m.state_buses.len();
    let unit = 1.0 / opts.voltage_unit_pu;
    let floor = (opts.noise_floor_std_pu * unit).powi(2);
    let light = 0.05;
    let p0: Vec<f64> = f.p_load_pu.iter().map(|p| p * light).collect();
    let q0: Vec<f64> = f.q_load_pu.iter().map(|q| q * light).collect();
    let mut pf = AcPowerFlow::new(f);
    assert!(pf.solve(&p0, &q0).converged);
    let mut v0 = vec![0.0; f.n_buses()];
    pf.magnitudes_into(&mut v0);
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let runs = 3000;
    let mut var = vec![0.0; n];
    let (mut p, mut q, mut v) = (p0.clone(), q0.clone(), vec![0.0; f.n_buses()]);
    for _ in 0..runs {
        for k in 1..f.n_buses() {
            let z: f64 = StandardNormal.sample(&mut rng);
            p[k] = p0[k] + step * f.p_load_pu[k].abs() * z;
            let z: f64 = StandardNormal.sample(&mut rng);
            q[k] = q0[k] + step * f.q_load_pu[k].abs() * z;
        }
        assert!(pf.solve(&p, &q).converged);
        pf.magnitudes_into(&mut v);
        for k in 0..n {
            var[k] += ((v[k + 1] - v0[k + 1]) * unit).powi(2) / runs as f64;
        }
    }
    for (k, got) in var.iter().enumerate() {
        let model = m.q[(k, k)] - floor;
        let tol = model * (5.0 * (2.0 / runs as f64).sqrt() + 0.03);
        assert!(
            (got - model).abs() < tol,
            "bus {}: AC variance {got} vs model {model}",
            m.state_buses[k]
        );
    }
}

#[test]
fn load_walk_model_has_the_stated_shape() {
    let opts = FeederOptions {
        dynamics: Dynamics::LoadWalk {
            rho: 0.9,
            step: 0.02,
        },
        ..FeederOptions::imported()
    };
    let imp = import("case141", &opts);
    let (f, m) = (&imp.feeder, &imp.model);
    let n = 140;
    assert_eq!(m.a, DMatrix::identity(n, n) * 0.9);
    assert_eq!(m.a_eigenvalues, vec![0.9; n]);
    // B: the X columns of the DER buses, in state units per DER step.
    let step_pu = opts.der_step_mvar / f.base_mva;
    for (j, bus) in m.der_buses.iter().enumerate() {
        let k = f.index_of(*bus).unwrap() - 1;
        for i in 0..n {
            let want = m.x_sens[(i, k)] * step_pu / opts.voltage_unit_pu;
            assert!((m.b[(i, j)] - want).abs() <= 1e-15 * want.abs().max(1.0));
        }
    }
    // The default DER rule, recomputed: the 6 largest |P + jQ|.
    let mut loads: Vec<(f64, usize)> = (1..f.n_buses())
        .map(|k| (f.p_load_pu[k].hypot(f.q_load_pu[k]), f.bus_ids[k]))
        .collect();
    loads.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap().then(a.1.cmp(&b.1)));
    let mut top: Vec<usize> = loads[..6].iter().map(|l| l.1).collect();
    top.sort_unstable();
    assert_eq!(m.der_buses, top);
    assert!(imp.default_ders);
    // Default meters: one AMI meter (0.5 %) at every leaf of the tree.
    let parents = f.parent_buses();
    let leaves: Vec<usize> = f.bus_ids[1..]
        .iter()
        .copied()
        .filter(|b| !parents.contains(b))
        .collect();
    assert_eq!(imp.meter_buses(), leaves);
    assert!(m
        .sensors
        .iter()
        .all(|s| s.r[(0, 0)] == (0.005 / opts.voltage_unit_pu).powi(2)));
    // x0: a uniform load step lowers every voltage.
    assert!(m.x0.iter().all(|v| *v < 0.0));
    assert!(m.q.clone().cholesky().is_some() && m.p0.clone().cholesky().is_some());
}

#[test]
fn meter_classes_resolve_in_order() {
    let opts = FeederOptions {
        meters: vec![
            MeterClass {
                name: "monitor".into(),
                std_pu: 0.001,
                buses: MeterSet::Buses(vec![6, 3]),
            },
            MeterClass {
                name: "AMI".into(),
                std_pu: 0.004,
                buses: MeterSet::All,
            },
        ],
        ..FeederOptions::imported()
    };
    let imp = import("case33bw", &opts);
    let buses = imp.meter_buses();
    assert_eq!(buses.len(), 32, "all = every bus, each once");
    assert_eq!(&buses[..3], &[6, 3, 2]);
    assert_eq!(imp.spec.sensors[0].noise_std_pu, 0.001);
    assert!(imp.spec.sensors[2..]
        .iter()
        .all(|s| s.noise_std_pu == 0.004));
    let twice = FeederOptions {
        meters: vec![MeterClass {
            name: "x".into(),
            std_pu: 0.001,
            buses: MeterSet::Buses(vec![6, 6]),
        }],
        ..FeederOptions::imported()
    };
    let e = import_file(&case("case33bw"), &twice).unwrap_err();
    assert_eq!(e.to_string(), "options: sensor bus 6 listed twice");
}

// ---------------------------------------------------------------------------
// The structure the planners use
// ---------------------------------------------------------------------------

#[test]
fn diagonal_prediction_is_the_dense_kernel_bit_for_bit() {
    for (seed, n) in [(1u64, 6usize), (2, 17), (3, 64), (4, 141)] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let g = DMatrix::from_fn(n, n, |_, _| rng.random::<f64>() - 0.5);
        let p = &g * g.transpose();
        let h = DMatrix::from_fn(n, n, |_, _| rng.random::<f64>() - 0.5);
        let q = &h * h.transpose() * 0.1;
        for a in [
            DMatrix::identity(n, n),
            DMatrix::identity(n, n) * 0.97,
            DMatrix::from_diagonal(&DVector::from_fn(n, |i, _| 0.9 + 0.01 * i as f64)),
        ] {
            let mut fast = vec![0.0; n * n];
            let mut dense = vec![0.0; n * n];
            CovWorkspace::new(n).predict(&a, &q, p.as_slice(), &mut fast);
            CovWorkspace::with_dense_predict(n).predict(&a, &q, p.as_slice(), &mut dense);
            let same = fast
                .iter()
                .zip(&dense)
                .all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(
                same,
                "n = {n}: diagonal path differs from the dense product"
            );
            // And it is A P Aᵀ + Q.
            let want = &a * &p * a.transpose() + &q;
            let got = DMatrix::from_column_slice(n, n, &fast);
            assert!((got - want).amax() < 1e-12 * p.amax());
        }
    }
}

/// The greedy as defined: every candidate's full step from the previous
/// posterior, the lowest cost, ties to the earlier choice.
fn reference_greedy(problem: &Problem) -> Vec<Selection> {
    let mut ws = CovWorkspace::new(problem.n());
    let mut p = problem.initial_state();
    let mut cand = vec![0.0; p.len()];
    let mut best_p = vec![0.0; p.len()];
    let mut out = Vec::new();
    for k in 0..problem.horizon() {
        let mut best: Option<(f64, usize)> = None;
        for (c, sel) in problem.choices(k).iter().enumerate() {
            let cost = problem.step(&mut ws, k, &p, sel, &mut cand);
            if best.is_none_or(|(b, _)| cost < b) {
                best = Some((cost, c));
                best_p.copy_from_slice(&cand);
            }
        }
        let c = best.unwrap().1;
        out.push(problem.choices(k)[c].clone());
        std::mem::swap(&mut p, &mut best_p);
    }
    out
}

fn greedy(problem: &Problem) -> Vec<Selection> {
    Greedy.schedule(problem).expect("plans").slots
}

#[test]
fn greedy_equals_the_full_evaluation_greedy() {
    let mut problems: Vec<(String, Problem)> = Vec::new();
    for name in ["paper", "paper-events", "ieee33", "case33bw", "case69"] {
        problems.push((name.into(), scenario(name).problem().unwrap()));
    }
    // Other objectives and selections on the feeders.
    for (objective, s) in [("lqg", 1), ("trace", 2)] {
        let mut sc = scenario("case33bw");
        sc.objective = match objective {
            "lqg" => gridpoll::scenario::ObjectiveSpec::Lqg,
            _ => gridpoll::scenario::ObjectiveSpec::Trace,
        };
        sc.slots_per_step = s;
        problems.push((format!("case33bw {objective} s={s}"), sc.problem().unwrap()));
    }
    let mut sc = scenario("case33bw");
    let n = sc.model.n();
    let w = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 + i as f64 } else { 0.1 });
    sc.objective = gridpoll::scenario::ObjectiveSpec::Weighted(w);
    problems.push(("case33bw weighted".into(), sc.problem().unwrap()));
    for seed in 0..40u64 {
        let (n, sensors, k) = (1 + (seed % 7) as usize, 2 + (seed % 4) as usize, 12);
        problems.push((
            format!("random {seed}"),
            common::random_problem(seed, n, sensors, k),
        ));
        let mut p = common::random_problem(seed + 100, 8, sensors, k);
        p.model.a = DMatrix::identity(8, 8) * 0.99;
        let p = Problem::new(p.model, Objective::Trace, 1, (0..sensors).collect(), None).unwrap();
        problems.push((format!("random diagonal {seed}"), p));
    }
    for (name, problem) in &problems {
        assert_eq!(greedy(problem), reference_greedy(problem), "{name}");
    }
}

#[test]
fn greedy_keeps_the_earlier_of_two_identical_meters() {
    let mut sc = scenario("case33bw");
    let twin = sc.model.sensors[0].clone();
    sc.model.sensors.insert(
        1,
        Sensor::new("twin", twin.h.clone(), twin.r.clone()).unwrap(),
    );
    let order = (0..sc.model.n_sensors()).collect();
    let p = Problem::new(sc.model, Objective::Trace, 1, order, None).unwrap();
    let slots = greedy(&p);
    assert!(slots.iter().any(|s| s[0] == 0), "the meter is used");
    assert!(slots.iter().all(|s| s[0] != 1), "its twin never is");
    assert_eq!(slots, reference_greedy(&p));
}

fn dense_model(n: usize, k: usize) -> Model {
    let mut m = common::random_model(7, n, 2, k);
    m.a = DMatrix::from_fn(n, n, |i, j| if i == j { 0.99 } else { 1e-3 });
    m
}

/// `E[J]` of a two-slot loop from `x_0` fixed, written out moment by moment
/// with the batch Kalman gain `K = P⁻Hᵀ(HP⁻Hᵀ + R)⁻¹` (not the whitened row
/// updates of the library):
///
/// ```text
/// u_0 = −L_0 x̂_0,  x_1 ~ N(m_1 = A x_0 + B u_0, Q)
/// x̂_1 = x̂⁻ + K_1 (H x_1 + v − H x̂⁻),  x̂⁻ = A x̂_0 + B u_0
/// u_1 = −L_1 x̂_1,  x_2 = A x_1 + B u_1 + w_1
/// J = x_1ᵀD x_1 + x_2ᵀD x_2 + u_0ᵀE u_0 + u_1ᵀE u_1
/// ```
///
/// each term `E[yᵀWy] = trace(W Σ_y) + μ_yᵀ W μ_y`.
fn two_slot_expected_cost(m: &Model, l: &[DMatrix<f64>], slots: &[Selection]) -> f64 {
    let quad = |w: &DMatrix<f64>, mean: &DVector<f64>, cov: &DMatrix<f64>| {
        (w * cov).trace() + (mean.transpose() * w * mean)[(0, 0)]
    };
    let (a, b, q) = (&m.a, &m.b, &m.q);
    let u0 = -&l[0] * &m.x0_hat;
    let m1 = a * &m.x0 + b * &u0;
    let pred = a * &m.x0_hat + b * &u0;
    let p_minus = a * &m.p0 * a.transpose() + q;
    let s1 = &m.sensors[slots[0][0]];
    let innovation = &s1.h * &p_minus * s1.h.transpose() + &s1.r;
    let gain = &p_minus * s1.h.transpose() * innovation.try_inverse().expect("R > 0");
    // x̂_1 − E x̂_1 = K (H (x_1 − m_1) + v): its covariance and its covariance with x_1.
    let xhat_mean = &pred + &gain * (&s1.h * (&m1 - &pred));
    let xhat_cov = &gain * (&s1.h * q * s1.h.transpose() + &s1.r) * gain.transpose();
    let x_xhat = q * s1.h.transpose() * gain.transpose();
    let bl = b * &l[1];
    let m2 = a * &m1 - &bl * &xhat_mean;
    let x2_cov = a * q * a.transpose()
        - a * &x_xhat * bl.transpose()
        - &bl * x_xhat.transpose() * a.transpose()
        + &bl * &xhat_cov * bl.transpose()
        + q;
    let none = DMatrix::zeros(u0.len(), u0.len());
    quad(&m.d, &m1, q)
        + quad(&m.d, &m2, &x2_cov)
        + quad(&m.e, &u0, &none)
        + quad(
            &m.e,
            &(-&l[1] * &xhat_mean),
            &(&l[1] * &xhat_cov * l[1].transpose()),
        )
}

#[test]
fn greedy_and_exact_cost_refuse_up_front_with_the_numbers() {
    let model = dense_model(400, 3000);
    let p = Problem::new(model, Objective::Trace, 1, vec![0, 1], None).unwrap();
    let e = Greedy.schedule(&p).unwrap_err().to_string();
    assert_eq!(
        e,
        "greedy: about 5.9e11 floating-point operations (K = 3000, n = 400, 2 selections per \
         slot, dense A) exceed the limit of 5e11; use fewer sensors per slot, fewer meters or a \
         smaller feeder"
    );
    assert_eq!(
        expected::refusal(&p).unwrap(),
        "exact E[J]: about 1.8e13 floating-point operations (K = 3000, n = 400, m = 2, 2 row(s) \
         per slot, dense A) exceed the limit of 5e11; use the Monte Carlo mean"
    );
    let small = Problem::new(dense_model(8, 2), Objective::Trace, 1, vec![0, 1], None).unwrap();
    assert!(expected::refusal(&small).is_none());
    let m = &small.model;
    let lqr = gridpoll::model::lqr::finite_horizon(&m.a, &m.b, &m.d, &m.e, 2).expect("LQR");
    let slots = vec![vec![0], vec![1]];
    let exact = expected::try_expected_cost(&small, &lqr, &slots, Prior::Fixed).expect("allowed");
    let by_hand = two_slot_expected_cost(m, &lqr.l, &slots);
    assert!(
        (exact - by_hand).abs() <= 1e-10 * by_hand,
        "E[J] {exact} vs the two-slot moments {by_hand}"
    );
    // The big problem is refused before any work (its LQR is never needed).
    assert!(expected::try_expected_cost(&p, &lqr, &slots, Prior::Fixed).is_err());
    // The two large shipped feeders are within both limits.
    for name in ["case141", "case533mt_lo"] {
        let p = scenario(name).problem().unwrap();
        assert!(Greedy::refusal(&p).is_none(), "{name}");
        assert!(expected::refusal(&p).is_none(), "{name}");
    }
}

#[test]
fn structured_exact_cost_equals_the_dense_one() {
    let events = "\n[[events]]\nkind = \"noise_change\"\nat = 20\nsensor = 2\nR = [[0.5]]\n\n\
                  [[events]]\nkind = \"sensor_outage\"\nsensor = 1\nat = 10\nuntil = 30\n";
    let step = vec!["-0.3"; 32].join(", ");
    let events = format!("{events}\n[[events]]\nkind = \"load_step\"\nat = 40\ndelta = [{step}]\n");
    let root = common::root().join("scenarios");
    let text = std::fs::read_to_string(root.join("case33bw.toml")).unwrap() + &events;
    let with_events = Scenario::parse_in("events.toml", &text, &root).unwrap();
    for (name, sc) in [
        ("case33bw", scenario("case33bw")),
        ("case69", scenario("case69")),
        ("case33bw with events", with_events),
    ] {
        let p = sc.problem().unwrap();
        let lqr = sc.lqr().unwrap();
        let slots = greedy(&p);
        for prior in [Prior::Fixed, Prior::Consistent] {
            let fast = expected::expected_cost(&p, &lqr, &slots, prior);
            // A perturbation far below rounding forces the dense path.
            let mut dense = p.clone();
            dense.model.a[(1, 0)] = 1e-300;
            let slow = expected::expected_cost(&dense, &lqr, &slots, prior);
            assert!(
                (fast - slow).abs() < 1e-12 * slow.abs(),
                "{name} {prior:?}: {fast} vs {slow}"
            );
        }
    }
}
