//! The closed loop on a plant (`crate::sim::truth`): the AC truth against its
//! first-order expansion, the linearised experiment against the exact
//! `E[J]`, DER saturation, power-flow failures, the scenario fields, and the
//! report functions, all through the library API.

mod common;

use gridpoll::feeder::{build_feeder_model, Feeder, ModelSpec};
use gridpoll::output::report::truth::{truth_json, truth_table};
use gridpoll::scenario::Scenario;
use gridpoll::scenario::TruthKind;
use gridpoll::schedule::SchedulerOptions;
use gridpoll::sim::closed_loop::{self, ClosedLoop, FilterPlan, SimConfig};
use gridpoll::sim::experiment::{self, TruthCompare};
use gridpoll::sim::truth::{AcModel, AcTruth, DerLimits, Plant, Truth};
use std::path::PathBuf;

fn dir() -> PathBuf {
    common::root().join("scenarios")
}

/// `scenarios/<name>.toml` with text replacements applied.
fn scenario(name: &str, replace: &[(&str, &str)]) -> Scenario {
    let mut text = std::fs::read_to_string(dir().join(format!("{name}.toml"))).expect("reads");
    for (from, to) in replace {
        assert!(text.contains(from), "{name} has no {from:?}");
        text = text.replace(from, to);
    }
    Scenario::parse_in(&format!("{name}.toml"), &text, &dir()).expect("valid scenario")
}

fn parse_err(name: &str, replace: &[(&str, &str)]) -> gridpoll::scenario::ScenarioError {
    let mut text = std::fs::read_to_string(dir().join(format!("{name}.toml"))).expect("reads");
    for (from, to) in replace {
        assert!(text.contains(from), "{name} has no {from:?}");
        text = text.replace(from, to);
    }
    match Scenario::parse_in(&format!("{name}.toml"), &text, &dir()) {
        Ok(_) => panic!("{replace:?} accepted"),
        Err(e) => e,
    }
}

fn cfg(runs: usize) -> SimConfig {
    SimConfig {
        runs,
        seed: 7,
        keep_example: false,
        keep_bands: false,
    }
}

fn opts(s: &Scenario) -> SchedulerOptions {
    SchedulerOptions {
        window: s.window,
        ..Default::default()
    }
}

/// The feeder and model spec with every load, the voltage unit, the DER
/// step and all noise scaled by `alpha`: in state units the linear model is
/// the same for every `alpha`, while the AC flow's nonlinearity shrinks
/// with the loading.
fn scaled(feeder: &Feeder, spec: &ModelSpec, alpha: f64) -> (Feeder, ModelSpec) {
    let mut f = feeder.clone();
    f.p_load_pu.iter_mut().for_each(|p| *p *= alpha);
    f.q_load_pu.iter_mut().for_each(|q| *q *= alpha);
    let mut s = spec.clone();
    s.voltage_unit_pu *= alpha;
    s.der_step_mvar *= alpha;
    s.noise_floor_std_pu *= alpha;
    s.sensors.iter_mut().for_each(|m| m.noise_std_pu *= alpha);
    (f, s)
}

/// Largest |x_ac − x_lin| over 10 runs of the round-robin closed loop,
/// relative to the largest |x_lin|, at loading `alpha`.
fn first_order_error(s: &Scenario, alpha: f64) -> f64 {
    let info = s.feeder.as_ref().expect("a feeder scenario");
    let (feeder, spec) = scaled(&info.feeder, &info.spec, alpha);
    // The model in state units does not depend on alpha (so the scenario's
    // filter and LQR are the right ones for the scaled feeder).
    let m = build_feeder_model(&feeder, &spec).expect("builds");
    for (a, b, what) in [
        (&m.a, &s.model.a, "A"),
        (&m.b, &s.model.b, "B"),
        (&m.q, &s.model.q, "Q"),
    ] {
        let tol = 1e-9 * b.amax();
        assert!((a - b).amax() <= tol, "{what} changes with alpha = {alpha}");
    }
    let ac = AcTruth::new(&feeder, &spec, Vec::new()).expect("solves");
    let lin = ac.linearised(&feeder);
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let planned = experiment::plan(&problem, "round-robin", &opts(s)).expect("plans");
    let cl = ClosedLoop::new(
        &problem,
        &lqr,
        &FilterPlan::new(&problem, &planned.schedule.slots),
    );
    let limits = DerLimits::unlimited(problem.model.m(), 1.0);
    let (mut ws, mut pa, mut pl) = (cl.workspace(), ac.plant(), lin.plant());
    let (mut err, mut scale) = (0.0f64, 0.0f64);
    for run in 0..10 {
        let (ea, oa) = cl.episode_on(&ac, &limits, &mut pa, &mut ws, 3, run);
        let (el, ol) = cl.episode_on(&lin, &limits, &mut pl, &mut ws, 3, run);
        assert!(oa.failure.is_none() && ol.failure.is_none());
        assert_eq!(ea.state.len(), problem.horizon() + 1);
        for (xa, xl) in ea.state.iter().zip(&el.state) {
            for (a, l) in xa.iter().zip(xl) {
                err = err.max((a - l).abs());
                scale = scale.max(l.abs());
            }
        }
    }
    err / scale
}

#[test]
fn ac_truth_equals_linear_truth_to_first_order() {
    let s = scenario("case33bw_ac", &[]);
    let e: Vec<f64> = [0.2, 0.1, 0.05]
        .iter()
        .map(|&a| first_order_error(&s, a))
        .collect();
    eprintln!("relative |x_ac − x_lin| at loading 0.2, 0.1, 0.05: {e:?}");
    // Second-order remainder: halving the loading halves the relative
    // error (measured 0.49 per halving: 3.2e-2, 1.5e-2, 7.6e-3).
    for w in e.windows(2) {
        let ratio = w[1] / w[0];
        assert!((0.4..0.6).contains(&ratio), "errors {e:?}: ratio {ratio}");
    }
    assert!(e[2] < 0.02, "errors {e:?}");
}

#[test]
fn linearised_experiment_has_the_exact_expected_cost() {
    // The physical experiment (load walk, set-points, floor) put through
    // LinDistFlow is the linear model in distribution: its Monte Carlo mean
    // matches the exact E[J] of moment propagation.
    let s = scenario("case33bw_ac", &[]);
    let info = s.feeder.as_ref().expect("feeder");
    let plant = Plant::of(&s).expect("plant");
    let lin = plant
        .ac
        .as_ref()
        .and_then(AcModel::radial)
        .expect("a radial AC truth")
        .linearised(&info.feeder);
    let twin = Plant {
        limits: Some(DerLimits::unlimited(info.spec.der_buses.len(), 1.0)),
        ac: Some(AcModel::Radial(lin)),
        ..plant.clone()
    };
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    for name in ["round-robin", "greedy"] {
        let planned = experiment::plan(&problem, name, &opts(&s)).expect("plans");
        let sim = experiment::simulate(&problem, &lqr, planned.clone(), &cfg(1)).expect("sim");
        let exact = sim.expected_cost.expect("no loss");
        let mc =
            closed_loop::monte_carlo_on(&problem, &lqr, &planned.schedule.slots, &cfg(4000), &twin)
                .expect("runs");
        assert!(mc.failures.is_empty());
        let half = mc.mean.hi - mc.mean.mean;
        eprintln!(
            "{name}: linearised MC {} ± {half}, exact {exact}",
            mc.mean.mean
        );
        assert!(
            (mc.mean.mean - exact).abs() <= 1.5 * half,
            "{name}: linearised MC {} ± {half} vs exact {exact}",
            mc.mean.mean
        );
    }
}

#[test]
fn no_binding_limit_changes_nothing_on_the_linear_truth() {
    // The plant kernel with limits that never bind gives the model's own
    // closed loop bit for bit.
    let s = scenario(
        "case69_ac",
        &[("walk_step = 0.02", "walk_step = 0.02\nq_max_mvar = 1e6")],
    );
    let plant = Plant::of(&s).expect("plant").linear_twin();
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let planned = experiment::plan(&problem, "greedy", &opts(&s)).expect("plans");
    let slots = &planned.schedule.slots;
    let banded = SimConfig {
        keep_bands: true,
        keep_example: true,
        ..cfg(300)
    };
    let a = closed_loop::monte_carlo(&problem, &lqr, slots, &banded);
    let b = closed_loop::monte_carlo_on(&problem, &lqr, slots, &banded, &plant).expect("runs");
    assert_eq!(b.saturated, 0);
    // Bands and the example are kept on the linear truth with limits.
    let (ba, bb) = (a.bands.expect("bands"), b.bands.expect("bands"));
    assert_eq!(ba.runs, bb.runs);
    assert_eq!(ba.cost, bb.cost);
    assert_eq!(a.example.expect("ex").state, b.example.expect("ex").state);
    assert_eq!(
        a.costs.iter().map(|c| c.to_bits()).collect::<Vec<_>>(),
        b.costs.iter().map(|c| c.to_bits()).collect::<Vec<_>>()
    );
}

#[test]
fn der_saturation_never_exceeds_q_max_and_is_counted() {
    let s = scenario(
        "case33bw_ac",
        &[("walk_step = 0.02", "walk_step = 0.02\nq_max_mvar = 0.15")],
    );
    let plant = Plant::of(&s).expect("plant");
    let limits = plant.limits.clone().expect("limits");
    let step = s.feeder.as_ref().expect("feeder").spec.der_step_mvar;
    assert!(limits.hi.iter().all(|h| (h - 0.15 / step).abs() < 1e-12));
    assert!(limits.lo.iter().all(|l| (l + 0.15 / step).abs() < 1e-12));
    let ac = plant.ac.as_ref().expect("ac");
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let planned = experiment::plan(&problem, "greedy", &opts(&s)).expect("plans");
    let cl = ClosedLoop::new(
        &problem,
        &lqr,
        &FilterPlan::new(&problem, &planned.schedule.slots),
    );
    let (mut ws, mut pa) = (cl.workspace(), ac.plant());
    let runs = 40;
    let mut total = 0u64;
    for run in 0..runs {
        let (ep, out) = cl.episode_on(ac, &limits, &mut pa, &mut ws, 7, run);
        assert!(out.failure.is_none());
        // Rebuild the set-points from the applied inputs: never beyond the
        // capability, and at a bound exactly when the command was clipped.
        let mut c = vec![0.0; limits.hi.len()];
        let mut at_bound = 0u32;
        for u in &ep.control {
            for j in 0..c.len() {
                c[j] = limits.rho * c[j] + u[j];
                assert!(
                    c[j] <= limits.hi[j] + 1e-9 && c[j] >= limits.lo[j] - 1e-9,
                    "run {run}: DER {j} at {} steps, limit {}",
                    c[j],
                    limits.hi[j]
                );
                if (c[j] - limits.hi[j]).abs() < 1e-9 || (c[j] - limits.lo[j]).abs() < 1e-9 {
                    at_bound += 1;
                }
            }
        }
        assert_eq!(at_bound, out.saturated, "run {run}");
        total += u64::from(out.saturated);
    }
    assert!(
        total > 0,
        "0.15 MVAr never binds: the test would prove nothing"
    );
    let mc = closed_loop::monte_carlo_on(
        &problem,
        &lqr,
        &planned.schedule.slots,
        &cfg(runs as usize),
        &plant,
    )
    .expect("runs");
    assert_eq!(mc.saturated, total);
    // Saturation applies with the linear truth too, and is counted there.
    let lin = closed_loop::monte_carlo_on(
        &problem,
        &lqr,
        &planned.schedule.slots,
        &cfg(runs as usize),
        &plant.linear_twin(),
    )
    .expect("runs");
    assert!(lin.saturated > 0);
}

fn far_loads() -> Scenario {
    // A load walk of 80 % of each load per slot takes case33bw far outside
    // its range within the day: some runs' power flows collapse.
    scenario("case33bw_ac", &[("walk_step = 0.02", "walk_step = 0.8")])
}

fn compare_truth(s: &Scenario, runs: usize) -> TruthCompare {
    let plant = Plant::of(s).expect("plant");
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let (rows, tc) = experiment::compare_on(
        &plant,
        &problem,
        &lqr,
        &s.compare,
        &s.baseline,
        &opts(s),
        &cfg(runs),
        |_| {},
    )
    .expect("compares");
    let tc = tc.expect("a plant comparison");
    assert_eq!(rows.len(), tc.rows.len());
    tc
}

#[test]
fn far_loads_give_the_non_convergence_report_not_a_panic() {
    let s = far_loads();
    let plant = Plant::of(&s).expect("plant");
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let planned = experiment::plan(&problem, "round-robin", &opts(&s)).expect("plans");
    let mc = closed_loop::monte_carlo_on(&problem, &lqr, &planned.schedule.slots, &cfg(40), &plant)
        .expect("runs");
    assert!(!mc.failures.is_empty(), "no run failed");
    assert!(mc.failures.len() < 40, "every run failed");
    let tol = gridpoll::feeder::PfSettings::default().tolerance_pu;
    for f in &mc.failures {
        assert!(!f.report.converged);
        assert!((1..=problem.horizon()).contains(&f.slot), "{f:?}");
        assert!(f.report.max_mismatch_pu >= tol, "{f:?}");
        assert!(mc.costs[f.run].is_nan());
    }
    let failed: Vec<usize> = mc.failures.iter().map(|f| f.run).collect();
    for (r, c) in mc.costs.iter().enumerate() {
        assert_eq!(c.is_nan(), failed.contains(&r), "run {r}");
    }
    // The mean is over the converged runs only.
    let ok: Vec<f64> = mc.costs.iter().copied().filter(|c| c.is_finite()).collect();
    assert_eq!(mc.mean, gridpoll::sim::stats::mean_ci(&ok));

    // And the comparison counts them, names them, and leaves them out.
    let tc = compare_truth(&s, 40);
    assert!(tc.failure_count() > 0);
    assert!(tc.paired_runs < 40);
    let text = truth_table(&tc);
    let f = tc.rows[0].failures[0];
    assert!(
        text.contains(&format!(
            "power flow failed in run {} at slot {} (largest mismatch {:.3e}",
            f.run + 1,
            f.slot,
            f.report.max_mismatch_pu
        )),
        "{text}"
    );
    let json = truth_json(&tc, false);
    assert_eq!(json["failed_runs"], tc.failure_count());
    let row = &json["schedulers"][0];
    assert_eq!(
        row["converged_runs"].as_u64().expect("count") as usize + tc.rows[0].failures.len(),
        40
    );
    assert_eq!(row["failures"][0]["run"], f.run + 1);
    assert_eq!(row["failures"][0]["slot"], f.slot);
}

#[test]
fn an_unsolvable_initial_state_fails_every_run_at_slot_0() {
    // The initial loads (1 + load_step)·p̄ far beyond the feeder's limit.
    let s = scenario(
        "case33bw_ac",
        &[("walk_step = 0.02", "walk_step = 0.02\nload_step = 30.0")],
    );
    let plant = Plant::of(&s).expect("the case's own loads still solve");
    let ac = plant.ac.as_ref().and_then(AcModel::radial).expect("ac");
    assert!(!ac.start_report().converged);
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let planned = experiment::plan(&problem, "round-robin", &opts(&s)).expect("plans");
    let mc = closed_loop::monte_carlo_on(&problem, &lqr, &planned.schedule.slots, &cfg(5), &plant)
        .expect("runs");
    assert_eq!(mc.failures.len(), 5);
    assert!(mc.failures.iter().all(|f| f.slot == 0));
    assert!(mc.mean.mean.is_nan() || mc.costs.iter().all(|c| c.is_nan()));
}

#[test]
fn truth_json_is_the_same_for_any_thread_count() {
    let s = scenario("case69_ac", &[]);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool");
    let a = one.install(|| truth_json(&compare_truth(&s, 60), false).to_string());
    let b = two.install(|| truth_json(&compare_truth(&s, 60), false).to_string());
    assert_eq!(a, b);
}

#[test]
fn truth_report_matches_the_comparison() {
    let s = scenario(
        "case141_ac",
        &[("walk_step = 0.02", "walk_step = 0.02\nq_max_mvar = 0.8")],
    );
    let tc = compare_truth(&s, 30);
    assert_eq!(tc.kind, TruthKind::Ac);
    let json = truth_json(&tc, false);
    assert_eq!(json["truth"], "ac");
    assert_eq!(json["runs"], 30);
    assert!(json["schedulers"][0].get("truth_seconds").is_none());
    assert!(truth_json(&tc, true)["schedulers"][0]["truth_seconds"].is_number());
    let pairs = (30 * 96 * 6) as f64;
    for (i, r) in tc.rows.iter().enumerate() {
        let j = &json["schedulers"][i];
        assert_eq!(j["scheduler"], r.scheduler.as_str());
        assert_eq!(j["truth_mean_cost"], r.truth.mean);
        assert_eq!(j["linear_mean_cost"], r.linear.mean);
        assert_eq!(j["truth_saturated"], r.truth_saturated);
        assert_eq!(
            j["truth_saturated_fraction"].as_f64().expect("number"),
            r.truth_saturated as f64 / pairs
        );
        assert!(r.truth_saturated > 0, "0.8 MVAr binds on case141");
    }
    // The rankings are the rows sorted by cost.
    let names: Vec<&str> = json["ranking_truth"]
        .as_array()
        .expect("list")
        .iter()
        .map(|v| v.as_str().expect("name"))
        .collect();
    let mut by_cost: Vec<&experiment::TruthRow> = tc.rows.iter().collect();
    by_cost.sort_by(|a, b| a.truth.mean.total_cmp(&b.truth.mean));
    // paired means equal the row means when nothing failed
    assert_eq!(tc.paired_runs, 30);
    assert_eq!(
        names,
        by_cost
            .iter()
            .map(|r| r.scheduler.as_str())
            .collect::<Vec<_>>()
    );
    assert_eq!(
        json["same_order"],
        json["ranking_linear"] == json["ranking_truth"]
    );
    let text = truth_table(&tc);
    for r in &tc.rows {
        assert!(text.contains(&r.scheduler));
        assert!(text.contains(&format!("{:.4}", r.truth.mean)));
    }
    assert!(text.contains("ranking: linear"));
    // The example run's voltages for the Feeder tab: K + 1 slots, one per
    // state bus, true near the AC operating point.
    let ex = tc.rows[0].example_true_pu.as_ref().expect("example");
    assert_eq!(ex.len(), 97);
    assert!(ex.iter().all(|v| v.len() == 140));
    assert!(ex.iter().flatten().all(|v| (0.8..1.1).contains(v)));
    assert_eq!(
        tc.rows[0].example_estimated_pu.as_ref().expect("est").len(),
        97
    );
    // The deviations the Feeder tab colours are the magnitudes' offsets
    // from the operating point, in state units.
    let ep = tc.rows[0].example.as_ref().expect("episode");
    let plant = Plant::of(&s).expect("plant");
    for (x, v) in ep.state.iter().zip(ex) {
        for ((xi, vi), op) in x.iter().zip(v).zip(&plant.v_zero) {
            assert!((op + 0.01 * xi - vi).abs() < 1e-12);
        }
    }
}

#[test]
fn scenario_fields_of_the_truth_are_checked() {
    let e = parse_err("case33bw", &[("seed = 1", "seed = 1\ntruth = \"dc\"")]);
    assert_eq!(e.field, "simulation.truth");
    assert!(e.message.contains("\"linear\" or \"ac\""), "{}", e.message);
    let e = parse_err("paper", &[("[simulation]", "[simulation]\ntruth = \"ac\"")]);
    assert_eq!(e.field, "simulation.truth");
    assert!(e.message.contains("[feeder]"), "{}", e.message);
    let e = parse_err(
        "case33bw_ac",
        &[(
            "dynamics = \"load-walk\"\nrho = 1.0         # a random walk of every bus load\nwalk_step = 0.02",
            "dynamics = \"stylised\"\n#",
        )],
    );
    assert_eq!(e.field, "simulation.truth");
    let e = parse_err(
        "case33bw",
        &[("walk_step = 0.02", "walk_step = 0.02\nq_max_mvar = -1.0")],
    );
    assert_eq!(e.field, "feeder.q_max_mvar");
    let e = parse_err(
        "case33bw",
        &[(
            "walk_step = 0.02",
            "walk_step = 0.02\nq_max_mvar = [1.0, 2.0]",
        )],
    );
    assert_eq!(e.field, "feeder.q_max_mvar");
    assert!(e.message.contains("6 DERs"), "{}", e.message);
    assert!(!e.to_string().contains('\n'));
    // Per-DER limits are taken in DER order.
    let s = scenario(
        "case33bw",
        &[(
            "walk_step = 0.02",
            "walk_step = 0.02\nq_max_mvar = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]",
        )],
    );
    let lim = &s.feeder.as_ref().expect("feeder").der_q_limits_mvar;
    assert_eq!(lim[3], (-0.4, 0.4));
    assert_eq!(s.truth, TruthKind::Linear);
    assert_eq!(scenario("case33bw_ac", &[]).truth, TruthKind::Ac);
}

#[test]
fn limits_apply_under_packet_loss_and_the_ac_truth_is_refused_there() {
    let lossy = "\n[[events]]\nkind = \"packet_loss\"\np = 0.3\n";
    let s = scenario(
        "case33bw",
        &[
            ("walk_step = 0.02", "walk_step = 0.02\nq_max_mvar = 0.15"),
            ("\n[simulation]\n", &format!("{lossy}\n[simulation]\n")),
        ],
    );
    let plant = Plant::of(&s).expect("plant");
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let planned = experiment::plan(&problem, "round-robin", &opts(&s)).expect("plans");
    let limited = experiment::simulate_on(&plant, &problem, &lqr, planned.clone(), &cfg(30))
        .expect("simulates");
    assert!(limited.mc.saturated > 0);
    let free = experiment::simulate(&problem, &lqr, planned, &cfg(30)).expect("simulates");
    assert_eq!(free.mc.saturated, 0);
    assert_ne!(limited.mc.costs, free.mc.costs);
    let e = parse_err(
        "case33bw_ac",
        &[("\n[simulation]\n", &format!("{lossy}\n[simulation]\n"))],
    );
    assert_eq!(e.field, "simulation.truth");
    assert!(e.message.contains("packet_loss"), "{}", e.message);
}

#[test]
fn every_shipped_feeder_scenario_has_a_plant() {
    for name in [
        "case33bw",
        "case69",
        "case141",
        "case533mt_lo",
        "case33bw_ac",
        "case69_ac",
        "case141_ac",
    ] {
        let s = scenario(name, &[]);
        let plant = Plant::of(&s).unwrap_or_else(|e| panic!("{name}: {e}"));
        let m = s.model.b.ncols();
        let lim = plant.limits.as_ref().expect("feeder scenarios have limits");
        assert_eq!((lim.lo.len(), lim.hi.len()), (m, m), "{name}");
        assert_eq!(plant.v_zero.len(), s.model.a.nrows(), "{name}");
        assert_eq!(plant.ac.is_some(), name.ends_with("_ac"), "{name}");
    }
    // A scenario without a feeder runs the model as its own plant.
    let p = Plant::of(&common::paper()).expect("plant");
    assert!(p.limits.is_none() && p.ac.is_none());
}
