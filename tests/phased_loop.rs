//! The closed loop on a three-phase feeder: the Monte Carlo on the linear
//! truth against the model's exact E[J], and the three-phase AC truth's
//! bookkeeping (the walk, the DER injections on their phases, the
//! reference voltage) against its first-order expansion on the same draws.

mod common;

use gridpoll::feeder::opendss::load_feeder;
use gridpoll::feeder::phased::{Operating, PhasedModel, PhasedSpec};
use gridpoll::sim::truth::phased::{PhasedTruth, PhasedWalk};
use gridpoll::sim::truth::Truth;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::process::{Command, Output};

fn gridpoll(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args(args)
        .current_dir(common::root())
        .output()
        .expect("runs")
}

/// `scenarios/ieee13.toml` with `replace` applied, written into `dir`
/// (the script's path made absolute).
fn ieee13_variant(dir: &std::path::Path, replace: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(common::root().join("scenarios/ieee13.toml")).unwrap();
    let script = common::root().join("scenarios/data/opendss");
    text = text.replace("\"data/opendss", &format!("\"{}", script.display()));
    for (a, b) in replace {
        assert!(text.contains(a), "{a} not in the scenario");
        text = text.replace(a, b);
    }
    let path = dir.join("ieee13.toml");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// Oracle: the Monte Carlo of the closed loop on the linear truth, a second
/// route (sampling) to the model's exact E[J] (moment propagation with the
/// reference voltage's known offset): with the DERs' limits out of reach,
/// the sample mean's 95 % CI covers E[J] for three schedules of the 13-node
/// feeder regulated toward 1.0 p.u. The offset is most of that cost (620
/// toward the operating point, about 5 000 toward 1.0 p.u.), so the check
/// holds the three-phase reference terms, not only the walk.
#[test]
fn the_loop_on_the_linear_truth_has_the_model_s_exact_expected_cost() {
    let dir = tempfile::tempdir().unwrap();
    let sc = ieee13_variant(
        dir.path(),
        &[
            ("truth = \"ac\"", "truth = \"linear\""),
            ("q_max_mvar = 0.1 ", "q_max_mvar = 1000.0 "),
        ],
    );
    for scheduler in ["round-robin", "greedy", "relaxed"] {
        let o = gridpoll(&[
            "run",
            &sc,
            "--scheduler",
            scheduler,
            "--runs",
            "400",
            "--json",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let exact = v["expected_cost"].as_f64().unwrap();
        let ci = v["cost_ci95"].as_array().unwrap();
        let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
        assert!(
            lo <= exact && exact <= hi,
            "{scheduler}: E[J] {exact} outside the Monte Carlo's CI [{lo}, {hi}]"
        );
        assert!(
            exact > 2000.0,
            "{scheduler}: the offset's cost is missing ({exact})"
        );
    }
}

/// Oracle: the first-order expansion of the AC truth, assembled here from
/// the linearisation's responses (themselves checked against central
/// differences in tests/phased_model.rs) and the draws replayed from the
/// same seed in the documented order (every element's ε_a, then ε_b, then
/// one ξ per state): `x = S_P δa + S_Q δb + B c + f + (|V_op| − v_ref)/unit`.
/// With a small walk and DER set-points of a few steps (up to 60 kVAr a
/// phase) the power flow's states agree to second order: within 1e-2 state
/// units (1e-4 p.u.), and halving every set-point and the walk quarters the
/// gap. A DER injecting with the wrong sign, on the wrong phase, or a walk
/// reading another draw order leaves a first-order gap (0.1 or more, halving
/// with the scale).
#[test]
fn the_ac_truth_follows_its_first_order_expansion_on_the_same_draws() {
    let f = load_feeder(&common::root().join("scenarios/data/opendss/ieee13-published-taps.dss"))
        .unwrap();
    let net = &f.imported.network;
    let ders: Vec<usize> = ["675.1", "675.3", "611.3", "652.1"]
        .iter()
        .map(|l| {
            let (b, p) = l.split_once('.').unwrap();
            net.node(b, p.parse().unwrap()).unwrap()
        })
        .collect();
    let spec = PhasedSpec {
        rho: 0.95,
        walk_step: 1e-3,
        der_nodes: ders.clone(),
        der_step_mvar: 0.01,
        meters: vec![(ders[0], 0.005)],
        pv_nodes: Vec::new(),
        voltage_unit_pu: 0.01,
        noise_floor_std_pu: 1e-4,
        load_step: 0.0,
        deviation_weight: 1.0,
        der_cost: 1.0,
    };
    let model = PhasedModel::build(net, &Operating::default(), &f.voltages, &spec).unwrap();
    let v_ref: Vec<f64> = (0..model.state_nodes.len())
        .map(|i| 0.99 + 0.001 * i as f64)
        .collect();
    let truth_at = |scale: f64| {
        let walk = PhasedWalk {
            rho: spec.rho,
            walk_step: spec.walk_step * scale,
            load_step: spec.load_step,
            noise_floor_std_pu: spec.noise_floor_std_pu,
            voltage_unit_pu: spec.voltage_unit_pu,
            state_nodes: model.state_nodes.clone(),
            der_nodes: ders.clone(),
            var_per_step: spec.der_step_mvar * 1e6,
        };
        PhasedTruth::new(net, &f.voltages, walk, Vec::new())
            .unwrap()
            .with_reference(&v_ref)
    };
    let n = model.state_nodes.len();
    let e = model.s_p.ncols();
    let unit = spec.voltage_unit_pu;
    let r: Vec<f64> = (0..n).map(|i| (model.v_op[i] - v_ref[i]) / unit).collect();
    // The gap to the expansion at set-points scaled by `scale`, and how far
    // the states moved.
    let gap = |scale: f64| -> (f64, f64) {
        let truth = truth_at(scale);
        let mut plant = truth.plant();
        let mut x = vec![0.0; n];
        truth.start(&mut plant, &mut x).unwrap();
        for i in 0..n {
            assert!((x[i] - r[i]).abs() < 1e-9, "x0[{i}] {} vs {}", x[i], r[i]);
        }
        let seed = 7;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut replay = ChaCha8Rng::seed_from_u64(seed);
        let (mut da, mut db, mut fl) = (vec![0.0; e], vec![0.0; e], vec![0.0; n]);
        let mut worst: f64 = 0.0;
        let mut moved: f64 = 0.0;
        for k in 0..6 {
            let c: Vec<f64> = (0..ders.len())
                .map(|j| scale * (k as f64 + 1.0) * if j % 2 == 0 { 1.0 } else { -0.5 })
                .collect();
            truth
                .advance(&mut plant, &mut rng, k, &[0.0; 4], &c, &mut x)
                .unwrap();
            for a in da.iter_mut() {
                let z: f64 = replay.sample(StandardNormal);
                *a = spec.rho * *a + spec.walk_step * scale * z;
            }
            for b in db.iter_mut() {
                let z: f64 = replay.sample(StandardNormal);
                *b = spec.rho * *b + spec.walk_step * scale * z;
            }
            for fi in fl.iter_mut() {
                let z: f64 = replay.sample(StandardNormal);
                *fi = spec.rho * *fi + spec.noise_floor_std_pu / unit * z;
            }
            for i in 0..n {
                let walk: f64 = (0..e)
                    .map(|j| model.s_p[(i, j)] * da[j] + model.s_q[(i, j)] * db[j])
                    .sum::<f64>()
                    / unit;
                let ders: f64 = (0..c.len()).map(|j| model.b[(i, j)] * c[j]).sum();
                let want = walk + ders + fl[i] + r[i];
                worst = worst.max((x[i] - want).abs());
                moved = moved.max((x[i] - r[i]).abs());
            }
        }
        (worst, moved)
    };
    let (worst, moved) = gap(1.0);
    let (half, _) = gap(0.5);
    // Second order: halving the set-points and the walk quarters the gap.
    let ratio = worst / half;
    assert!(
        (3.0..5.0).contains(&ratio),
        "gap {worst} at full scale, {half} at half: ratio {ratio}, not second order"
    );
    assert!(
        moved > 0.1,
        "the DERs and the walk moved the states by {moved}"
    );
    assert!(
        worst < 1e-2,
        "AC truth off its first-order expansion by {worst}"
    );
}
