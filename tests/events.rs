//! Scripted events (`[[events]]`) against independent formulations: an
//! outage against the schedules, packet loss at `p = 0` and `p = 1` against
//! the loss-free scenario and the scenario without the sensor, realised
//! re-planning against expected planning where the two must agree, noise
//! changes against a covariance recursion split at the change, and the Monte
//! Carlo with noise changes and a load step against the exact `E[J]`.

use gridpoll::model::kalman::CovWorkspace;
use gridpoll::model::problem::Problem;
use gridpoll::scenario::Scenario;
use gridpoll::schedule::{self, SchedulerOptions};
use gridpoll::sim::closed_loop::{monte_carlo, SimConfig};
use gridpoll::sim::expected::{expected_cost, Prior};
use gridpoll::sim::experiment;

fn paper_text() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper.toml")).unwrap()
}

/// The paper scenario with `extra` appended (events) and `replace` applied.
fn scenario(extra: &str, replace: &[(&str, &str)]) -> Scenario {
    let mut text = paper_text();
    for (a, b) in replace {
        assert!(text.contains(a), "paper.toml has no {a:?}");
        text = text.replace(a, b);
    }
    text.push_str(extra);
    Scenario::parse("events.toml", &text).unwrap()
}

fn parse_err(extra: &str) -> String {
    let mut text = paper_text();
    text.push_str(extra);
    Scenario::parse("events.toml", &text)
        .map(|_| ())
        .expect_err("must be rejected")
        .to_string()
}

fn plan(problem: &Problem, name: &str) -> Vec<Vec<usize>> {
    schedule::from_name(name, &SchedulerOptions::default())
        .unwrap()
        .schedule(problem)
        .unwrap()
        .slots
}

fn cfg(runs: usize) -> SimConfig {
    SimConfig {
        runs,
        seed: 31,
        keep_example: false,
        keep_bands: false,
    }
}

const OUTAGES: &str = r#"
[[events]]
kind = "sensor_outage"
sensor = 1
at = 3
until = 12

[[events]]
kind = "sensor_outage"
sensor = 3
at = 8
until = 20
"#;

#[test]
fn no_scheduler_selects_a_sensor_in_outage() {
    let s = scenario(OUTAGES, &[]);
    let problem = s.problem().unwrap();
    let opts = SchedulerOptions {
        time_limit: Some(60.0),
        ..SchedulerOptions::default()
    };
    let mut checked = 0;
    for name in [
        "round-robin",
        "greedy",
        "sliding-d3",
        "sliding-d5",
        "optimal",
        "relaxed",
        "relaxed-sigma-delta",
        "relaxed-random",
    ] {
        let sched = schedule::from_name(name, &opts)
            .unwrap()
            .schedule(&problem)
            .unwrap();
        assert_eq!(sched.slots.len(), 40, "{name}");
        for (k, sel) in sched.slots.iter().enumerate() {
            let slot = k + 1;
            for &i in sel {
                let out =
                    (i == 0 && (3..12).contains(&slot)) || (i == 2 && (8..20).contains(&slot));
                assert!(
                    !out,
                    "{name} polls S{} at slot {slot} during its outage",
                    i + 1
                );
            }
        }
        if let Some(w) = sched.info.get("relaxed_weights") {
            // N × K, sensor-major.
            let w: Vec<Vec<f64>> = serde_json::from_value(w.clone()).unwrap();
            // Slots 3..11 for S1 and 8..19 for S3 (0-based 2..11, 7..19).
            assert!(
                w[0][2..11].iter().all(|&v| v == 0.0),
                "{name}: S1 {:?}",
                w[0]
            );
            assert!(
                w[2][7..19].iter().all(|&v| v == 0.0),
                "{name}: S3 {:?}",
                w[2]
            );
            checked += 1;
        }
    }
    assert!(checked >= 1, "no relaxed weights were checked");
}

#[test]
fn packet_loss_zero_reproduces_the_loss_free_run_bit_for_bit() {
    let free = scenario("", &[]);
    let zero = scenario("\n[[events]]\nkind = \"packet_loss\"\np = 0.0\n", &[]);
    // A loss probability so small that the planner's delivery rounds to 1.0
    // but the episode still takes the per-run (lossy-channel) filter path.
    let tiny = scenario(
        "\n[[events]]\nkind = \"packet_loss\"\nsensor = 2\np = 1e-300\n",
        &[],
    );
    let (pf, pz, pt) = (
        free.problem().unwrap(),
        zero.problem().unwrap(),
        tiny.problem().unwrap(),
    );
    assert!(!pz.has_loss());
    assert!(pt.has_loss());
    let lqr = free.lqr().unwrap();
    for name in ["round-robin", "greedy", "sliding-d4"] {
        let sf = plan(&pf, name);
        assert_eq!(sf, plan(&pz, name), "{name}");
        assert_eq!(sf, plan(&pt, name), "{name}");
        let mf = monte_carlo(&pf, &lqr, &sf, &cfg(300));
        let mz = monte_carlo(&pz, &lqr, &sf, &cfg(300));
        let mt = monte_carlo(&pt, &lqr, &sf, &cfg(300));
        assert_eq!(mf.costs, mz.costs, "{name}: p = 0");
        assert_eq!(mf.costs, mt.costs, "{name}: per-run filter path");
    }
}

#[test]
fn packet_loss_one_equals_removing_the_sensor() {
    // S3 in outage over the whole horizon vs S3 reporting into a dead link.
    let removed = scenario(
        "\n[[events]]\nkind = \"sensor_outage\"\nsensor = 3\nat = 1\n",
        &[("horizon = 40", "horizon = 12")],
    );
    let dead = scenario(
        "\n[[events]]\nkind = \"packet_loss\"\nsensor = 3\np = 1.0\n",
        &[("horizon = 40", "horizon = 12")],
    );
    let (pr, pd) = (removed.problem().unwrap(), dead.problem().unwrap());
    let lqr = removed.lqr().unwrap();
    for name in ["greedy", "sliding-d3", "brute-force", "optimal"] {
        let sr = plan(&pr, name);
        let sd = plan(&pd, name);
        let (cr, cd) = (pr.cost_of(&sr), pd.cost_of(&sd));
        assert!(
            (cr - cd).abs() <= 1e-12 * cr,
            "{name}: removed {cr} vs dead link {cd}"
        );
        assert!(
            sd.iter().flatten().all(|&i| i != 2),
            "{name} polls the dead S3"
        );
        assert_eq!(sr, sd, "{name}");
        let a = monte_carlo(&pr, &lqr, &sr, &cfg(200));
        let b = monte_carlo(&pd, &lqr, &sd, &cfg(200));
        assert_eq!(a.costs, b.costs, "{name}: Monte Carlo");
    }
}

#[test]
fn realised_planning_matches_expected_planning_when_the_loss_is_certain() {
    // With p = 1 the realised covariance is the planned one, so re-planning
    // every slot from it must reproduce the open-loop plan's runs exactly;
    // this exercises the re-planning path with nothing left to chance.
    let events = "\n[[events]]\nkind = \"packet_loss\"\nsensor = 1\np = 1.0\nat = 5\nuntil = 30\n";
    let exp = scenario(events, &[]);
    let real = scenario(
        events,
        &[(
            "baseline = \"round-robin\"",
            "baseline = \"round-robin\"\nloss_planning = \"realised\"",
        )],
    );
    let (pe, pr) = (exp.problem().unwrap(), real.problem().unwrap());
    let lqr = exp.lqr().unwrap();
    for name in ["greedy", "sliding-d3"] {
        let planned = experiment::plan(&pe, name, &SchedulerOptions::default()).unwrap();
        let a = experiment::simulate(&pe, &lqr, planned.clone(), &cfg(100)).unwrap();
        let b = experiment::simulate(&pr, &lqr, planned, &cfg(100)).unwrap();
        assert_eq!(a.mc.costs, b.mc.costs, "{name}");
        assert!(a.expected_cost.is_none(), "no exact E[J] under loss");
    }
}

#[test]
fn realised_planning_is_refused_for_strategies_that_cannot_replan() {
    let s = scenario(
        "\n[[events]]\nkind = \"packet_loss\"\nsensor = 3\np = 0.4\n",
        &[
            ("horizon = 40", "horizon = 10"),
            (
                "baseline = \"round-robin\"",
                "baseline = \"round-robin\"\nloss_planning = \"realised\"",
            ),
        ],
    );
    let p = s.problem().unwrap();
    let lqr = s.lqr().unwrap();
    let planned = experiment::plan(&p, "optimal", &SchedulerOptions::default()).unwrap();
    let err = experiment::simulate(&p, &lqr, planned, &cfg(10))
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("cannot plan on the realised covariance"),
        "{err}"
    );
    // A receding strategy runs, and losing S3's reports costs something.
    let planned = experiment::plan(&p, "sliding-d3", &SchedulerOptions::default()).unwrap();
    let lossy = experiment::simulate(&p, &lqr, planned.clone(), &cfg(400)).unwrap();
    let free = scenario("", &[("horizon = 40", "horizon = 10")]);
    let clean = experiment::simulate(&free.problem().unwrap(), &lqr, planned, &cfg(400)).unwrap();
    // Paired (common random numbers): losing 40 % of S3's reports must cost
    // more, with the 95 % confidence interval of the mean paired difference
    // above zero.
    let diff: Vec<f64> = lossy
        .mc
        .costs
        .iter()
        .zip(&clean.mc.costs)
        .map(|(l, c)| l - c)
        .collect();
    let d = gridpoll::sim::stats::mean_ci(&diff);
    assert!(
        d.lo > 0.0,
        "losing reports did not cost more: mean paired difference {} [{}, {}]",
        d.mean,
        d.lo,
        d.hi
    );
}

#[test]
fn noise_change_equals_the_recursion_split_at_the_change() {
    let changed = scenario(
        "\n[[events]]\nkind = \"noise_change\"\nsensor = 2\nR = [[3.0]]\nat = 15\n\n[[events]]\nkind = \"noise_change\"\nQ = [[0.2, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.3]]\nat = 22\n",
        &[],
    );
    let p = changed.problem().unwrap();
    assert!(p.noise_varies());
    let sched = plan(&p, "sliding-d3");
    let (covs, total) = p.evaluate(&sched);
    // Independent: step by hand with the matrices of each period.
    let q_old = changed.model.q.clone();
    let q_new = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.2, 0.1, 0.3]));
    let r = [0.1, 0.2, 2.0];
    let mut ws = CovWorkspace::new(3);
    let mut cur = changed.model.p0.as_slice().to_vec();
    let mut next = vec![0.0; 9];
    let mut sum = 0.0;
    for (k, sel) in sched.iter().enumerate() {
        let slot = k + 1;
        let q = if slot >= 22 { &q_new } else { &q_old };
        ws.predict(&changed.model.a, q, &cur, &mut next);
        for &i in sel {
            let var = if i == 1 && slot >= 15 { 3.0 } else { r[i] };
            let mut h = vec![0.0; 3];
            h[i] = 1.0 / f64::sqrt(var);
            ws.update_row(&h, &mut next, None);
        }
        std::mem::swap(&mut cur, &mut next);
        for (a, b) in cur.iter().zip(&covs[k]) {
            assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()), "slot {slot}");
        }
        sum += cur[0] + cur[4] + cur[8];
    }
    assert!((sum - total).abs() <= 1e-11 * total);
    // And the planner used the new values: without the events the plan differs.
    assert_ne!(
        sched,
        plan(&scenario("", &[]).problem().unwrap(), "sliding-d3")
    );
}

#[test]
fn monte_carlo_with_noise_changes_and_a_load_step_agrees_with_the_exact_cost() {
    let s = scenario(
        "\n[[events]]\nkind = \"noise_change\"\nQ = [[0.5, 0.1, 0.0], [0.1, 0.4, 0.0], [0.0, 0.0, 0.3]]\nat = 10\n\n[[events]]\nkind = \"noise_change\"\nsensor = 1\nR = [[1.5]]\nat = 18\n\n[[events]]\nkind = \"load_step\"\nat = 25\ndelta = [4.0, -3.0, 6.0]\n",
        &[],
    );
    let p = s.problem().unwrap();
    let lqr = s.lqr().unwrap();
    let without_step = scenario(
        "\n[[events]]\nkind = \"noise_change\"\nQ = [[0.5, 0.1, 0.0], [0.1, 0.4, 0.0], [0.0, 0.0, 0.3]]\nat = 10\n\n[[events]]\nkind = \"noise_change\"\nsensor = 1\nR = [[1.5]]\nat = 18\n",
        &[],
    );
    for name in ["round-robin", "sliding-d3"] {
        let sl = plan(&p, name);
        let exact = expected_cost(&p, &lqr, &sl, Prior::Fixed);
        let mc = monte_carlo(&p, &lqr, &sl, &cfg(4000));
        let half = mc.mean.hi - mc.mean.mean;
        assert!(
            (mc.mean.mean - exact).abs() <= half * 3.29 / 1.96,
            "{name}: MC {} ± {half} vs exact {exact}",
            mc.mean.mean
        );
        // The load step is invisible to planning but costs something.
        let q = without_step.problem().unwrap();
        assert_eq!(sl, plan(&q, name));
        assert!(exact > expected_cost(&q, &lqr, &sl, Prior::Fixed) + 1.0);
    }
}

#[test]
fn event_errors_name_the_field() {
    let cases: &[(&str, &str)] = &[
        ("[[events]]\nkind = \"blackout\"\nat = 1\n", "events[0].kind"),
        ("[[events]]\nkind = \"sensor_outage\"\nsensor = 4\nat = 1\n", "sensor 4 does not exist"),
        ("[[events]]\nkind = \"sensor_outage\"\nsensor = 1\nat = 41\n", "events[0].at: slot 41"),
        ("[[events]]\nkind = \"sensor_outage\"\nsensor = 1\nat = 5\nuntil = 5\n", "events[0].until"),
        ("[[events]]\nkind = \"sensor_outage\"\nat = 5\n", "events[0].sensor: is required"),
        ("[[events]]\nkind = \"load_step\"\nat = 5\ndelta = [1.0, 2.0]\n", "events[0].delta: must have 3 entries"),
        ("[[events]]\nkind = \"load_step\"\nat = 5\ndelta = [1.0, 2.0, 3.0]\np = 0.5\n", "events[0].p: does not apply"),
        ("[[events]]\nkind = \"packet_loss\"\np = 1.5\n", "events[0].p: must be a probability"),
        ("[[events]]\nkind = \"packet_loss\"\np = 0.1\n[[events]]\nkind = \"packet_loss\"\nsensor = 2\np = 0.2\nat = 30\n", "events[1].at: overlaps events[0]"),
        ("[[events]]\nkind = \"noise_change\"\nsensor = 2\nR = [[-1.0]]\nat = 3\n", "events[0].R: must be positive definite"),
        ("[[events]]\nkind = \"noise_change\"\nat = 3\n", "events[0].R: noise_change needs"),
        ("[[events]]\nkind = \"noise_change\"\nQ = [[1.0]]\nat = 3\n", "events[0].Q: must be 3×3"),
        (
            "[[events]]\nkind = \"sensor_outage\"\nsensor = 1\nat = 5\nuntil = 9\n[[events]]\nkind = \"sensor_outage\"\nsensor = 2\nat = 7\n[[events]]\nkind = \"sensor_outage\"\nsensor = 3\nat = 8\nuntil = 10\n",
            "events[2]: with the outages of events[0], events[1], events[2] only 0 of 3 sensor(s) remain at slot 8",
        ),
        ("[[events]]\nkind = \"sensor_outage\"\nsensor = 1\nat = 1\nwhen = 3\n", "events[0]"),
    ];
    for (extra, want) in cases {
        let msg = parse_err(&format!("\n{extra}"));
        assert!(msg.starts_with("events.toml: "), "{msg}");
        assert!(msg.contains(want), "{extra:?}: got {msg:?}, want {want:?}");
        assert!(!msg.contains('\n'), "{msg}");
    }
    let lqg = {
        let mut text = paper_text().replace("objective = \"trace\"", "objective = \"lqg\"");
        text.push_str("\n[[events]]\nkind = \"packet_loss\"\np = 0.1\n");
        Scenario::parse("events.toml", &text)
            .unwrap_err()
            .to_string()
    };
    assert!(lqg.contains("schedule.objective"), "{lqg}");
}

/// The relaxation with noise changes and packet loss, both solvers: its bound
/// stays below the exhaustive optimum, and it is tight where it must be.
#[test]
fn relaxation_bounds_honour_noise_changes_and_packet_loss() {
    // S2 becomes far more accurate from slot 4 and Q shrinks from slot 6: a
    // relaxation that ignored either would see too little information and
    // could bound above the true optimum.
    let events = "\n[[events]]\nkind = \"noise_change\"\nsensor = 2\nR = [[0.001]]\nat = 4\n\n[[events]]\nkind = \"noise_change\"\nQ = [[0.005, 0.0, 0.0], [0.0, 0.002, 0.0], [0.0, 0.0, 0.001]]\nat = 6\n\n[[events]]\nkind = \"packet_loss\"\nsensor = 1\np = 0.35\n\n[[events]]\nkind = \"sensor_outage\"\nsensor = 3\nat = 2\nuntil = 4\n";
    let s = scenario(events, &[("horizon = 40", "horizon = 8")]);
    let p = s.problem().unwrap();
    let best = p.cost_of(&plan(&p, "brute-force"));
    for name in ["relaxed-sdp", "relaxed-fo"] {
        let sched = schedule::from_name(name, &SchedulerOptions::default())
            .unwrap()
            .schedule(&p)
            .unwrap();
        let lb = sched.lower_bound.expect("a bound");
        let cost = p.cost_of(&sched.slots);
        assert!(lb <= best, "{name}: LB {lb} above the optimum {best}");
        assert!(
            best <= cost * (1.0 + 1e-12),
            "{name}: optimum {best} above {cost}"
        );
        assert!(lb > 0.5 * best, "{name}: LB {lb} is vacuous against {best}");
    }
    // s = N leaves one schedule; with delivery 0 or 1 the relaxation is
    // exact, so a bound that ignored the dead link (p = 1) would fall short.
    let dead = "\n[[events]]\nkind = \"packet_loss\"\nsensor = 2\np = 1.0\nat = 3\n\n[[events]]\nkind = \"noise_change\"\nsensor = 3\nR = [[0.05]]\nat = 5\n";
    let s = scenario(
        dead,
        &[
            ("horizon = 40", "horizon = 8"),
            ("slots_per_step = 1", "slots_per_step = 3"),
        ],
    );
    let p = s.problem().unwrap();
    let only = plan(&p, "round-robin");
    let cost = p.cost_of(&only);
    for name in ["relaxed-sdp", "relaxed-fo"] {
        let lb = schedule::from_name(name, &SchedulerOptions::default())
            .unwrap()
            .schedule(&p)
            .unwrap()
            .lower_bound
            .unwrap();
        assert!(
            lb <= cost && lb >= cost * (1.0 - 1e-5),
            "{name}: LB {lb} vs the only schedule's {cost}"
        );
    }
}
