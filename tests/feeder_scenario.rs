//! Scenarios that name their feeder (`[feeder] matpower = "…"`) and the
//! `gridpoll feeder --matpower` command: the committed scenarios load and
//! equal the expanded matrices the command writes, the network is kept for
//! consumers, loading is deterministic, every bad field is one line naming
//! it (or the case file's line), and the command's output, JSON and errors.

mod common;

use gridpoll::scenario::Scenario;
use std::process::{Command, Output};

const TINY: &str = include_str!("../scenarios/data/matpower/test-cases/tiny.m");

fn gridpoll(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args(args)
        .current_dir(common::root())
        .output()
        .expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn load(name: &str) -> Scenario {
    Scenario::load(&common::root().join(format!("scenarios/{name}.toml"))).expect("loads")
}

/// Entries equal to the 7 significant digits the expanded file prints.
fn close(a: &nalgebra::DMatrix<f64>, b: &nalgebra::DMatrix<f64>, what: &str) {
    assert_eq!(a.shape(), b.shape(), "{what}");
    let scale = b.amax();
    for (x, y) in a.iter().zip(b.iter()) {
        assert!(
            (x - y).abs() <= 1e-6 * y.abs() + 1e-12 * scale,
            "{what}: {x} vs {y}"
        );
    }
}

#[test]
fn committed_feeder_scenarios_load_with_their_sizes() {
    for (name, n, sensors, ders) in [
        ("case33bw", 32, 8, 6),
        ("case69", 68, 11, 6),
        ("case141", 140, 20, 6),
        ("case533mt_lo", 532, 50, 6),
    ] {
        let s = load(name);
        assert_eq!(s.model.n(), n, "{name}");
        assert_eq!(s.model.n_sensors(), sensors, "{name}");
        assert_eq!(s.model.m(), ders, "{name}");
        assert_eq!(s.model.horizon, 96);
        let info = s.feeder.as_ref().expect("the network is kept");
        assert_eq!(info.state_buses().len(), n);
        assert_eq!(info.parent_buses().len(), n);
        assert_eq!(info.der_buses().len(), ders);
        assert_eq!(info.meter_buses().len(), sensors);
        assert_eq!(info.case_name.as_deref(), Some(name));
        // H picks the meter's bus, in state order.
        for (s, bus) in s.model.sensors.iter().zip(info.meter_buses()) {
            let k = info.state_buses().iter().position(|b| *b == bus).unwrap();
            assert_eq!(s.h[(0, k)], 1.0);
            assert_eq!(s.h.sum(), 1.0);
        }
        s.problem().expect("plannable");
    }
    // case33bw names the DERs and meters of scenarios/ieee33.toml.
    let a = load("case33bw");
    let b = load("ieee33");
    assert_eq!(a.model.b.shape(), b.model.b.shape());
    assert_eq!(
        a.model.sensors.iter().map(|s| &s.name).collect::<Vec<_>>(),
        b.model.sensors.iter().map(|s| &s.name).collect::<Vec<_>>()
    );
    for (x, y) in a.model.sensors.iter().zip(&b.model.sensors) {
        assert!((x.r[(0, 0)] - y.r[(0, 0)]).abs() < 1e-12);
    }
    close(&a.model.b, &b.model.b, "B: the X columns of the same buses");
}

#[test]
fn a_named_feeder_equals_the_expanded_scenario_the_command_writes() {
    let dir = tempfile::tempdir().unwrap();
    for (name, extra) in [
        (
            "case33bw",
            vec![
                "--der-buses",
                "12,18,22,25,30,33",
                "--sensors",
                "6:0.001,9:0.001,14:0.001,18:0.005,22:0.005,25:0.005,29:0.005,33:0.005",
                "--window",
                "3",
            ],
        ),
        (
            "case141",
            vec![
                "--sensors",
                "5:0.001,15:0.001,44:0.001,79:0.001,32:0.005,52:0.005,59:0.005,68:0.005,\
                 77:0.005,82:0.005,83:0.005,84:0.005,87:0.005,130:0.005,134:0.005,137:0.005,\
                 138:0.005,139:0.005,140:0.005,141:0.005",
            ],
        ),
    ] {
        let out = dir.path().join(format!("{name}.toml"));
        let case = format!("scenarios/data/matpower/{name}.m");
        let mut args = vec![
            "feeder",
            "--matpower",
            &case,
            "--expanded",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        let o = gridpoll(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(o.stdout.is_empty(), "with --out, nothing on stdout");
        let expanded = Scenario::load(&out).expect("expanded scenario loads");
        assert!(expanded.feeder.is_none());
        let named = load(name);
        let (a, b) = (&named.model, &expanded.model);
        close(&a.a, &b.a, "A");
        close(&a.b, &b.b, "B");
        close(&a.q, &b.q, "Q");
        close(&a.p0, &b.p0, "P0");
        close(&a.d, &b.d, "D");
        close(&a.e, &b.e, "E");
        close(
            &nalgebra::DMatrix::from_column_slice(a.n(), 1, a.x0.as_slice()),
            &nalgebra::DMatrix::from_column_slice(b.n(), 1, b.x0.as_slice()),
            "x0",
        );
        assert_eq!(a.n_sensors(), b.n_sensors());
        for (x, y) in a.sensors.iter().zip(&b.sensors) {
            assert_eq!(x.name, y.name);
            assert_eq!(x.h, y.h);
            close(&x.r, &y.r, "R");
        }
        assert_eq!(named.window, expanded.window);
    }
}

#[test]
fn loading_a_named_feeder_is_deterministic() {
    let a = load("case69");
    let b = load("case69");
    for (x, y) in [
        (&a.model.a, &b.model.a),
        (&a.model.q, &b.model.q),
        (&a.model.p0, &b.model.p0),
        (&a.model.b, &b.model.b),
    ] {
        assert!(x
            .iter()
            .zip(y.iter())
            .all(|(p, q)| p.to_bits() == q.to_bits()));
    }
}

/// A scenario text around `[feeder]` lines, in a directory holding tiny.m.
fn tiny_scenario(feeder: &str, rest: &str) -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("tiny.m"), TINY).unwrap();
    let text = format!("name = \"tiny\"\nhorizon = 5\n\n[feeder]\n{feeder}\n{rest}");
    (dir, text)
}

fn parse_err(feeder: &str, rest: &str) -> String {
    let (dir, text) = tiny_scenario(feeder, rest);
    let file = dir.path().join("x.toml");
    let msg = Scenario::parse(&file.display().to_string(), &text)
        .map(|_| ())
        .expect_err("rejected")
        .to_string();
    // Messages name the temporary directory; compare without it.
    msg.replace(&format!("{}/", dir.path().display()), "DIR/")
}

#[test]
fn a_feeder_section_reads_its_case_relative_to_the_scenario() {
    let (dir, text) = tiny_scenario(
        "matpower = \"tiny.m\"\nder_buses = [5, 42]\nmeters = [{ std = 0.002, buses = \"all\" }]",
        "[schedule]\nwindow = 2\n",
    );
    let path = dir.path().join("tiny.toml");
    std::fs::write(&path, &text).unwrap();
    let s = Scenario::load(&path).expect("loads");
    assert_eq!(s.model.n(), 4);
    assert_eq!(s.model.n_sensors(), 4);
    let info = s.feeder.unwrap();
    assert_eq!(info.state_buses(), &[3, 5, 10, 42]);
    assert_eq!(info.parent_buses(), vec![5, 10, 7, 10]);
    assert_eq!(info.der_buses(), &[5, 42]);
    assert_eq!(info.feeder.slack_voltage, 1.02);
    assert_eq!(info.notes.isolated_dropped, vec![99]);
    assert_eq!(info.path, dir.path().join("tiny.m"));
    // A power flow can be built from what the scenario keeps.
    let f = &info.feeder;
    let mut pf = gridpoll::feeder::AcPowerFlow::new(f);
    assert!(pf.solve(&f.p_load_pu, &f.q_load_pu).converged);
}

#[test]
fn every_bad_feeder_field_is_one_line_naming_it() {
    let m = "matpower = \"tiny.m\"";
    let cases: Vec<(String, &str, &str)> = vec![
        (
            m.into(),
            "[cost]\nD = [[1.0]]\nE = [[1.0]]\n",
            "DIR/x.toml: cost: a scenario with a [feeder] section derives [model], [cost] and \
             [[sensors]] from the case; remove the [cost] given here",
        ),
        (
            "matpower = \"nope.m\"".into(),
            "",
            "DIR/x.toml: feeder.matpower: DIR/nope.m: cannot read: No such file or directory (os \
             error 2)",
        ),
        (
            format!("{m}\nder_buses = [5, 99]"),
            "",
            "DIR/x.toml: feeder.der_buses[1]: bus 99 is not a bus of DIR/tiny.m",
        ),
        (
            format!("{m}\nder_buses = [7]"),
            "",
            "DIR/x.toml: feeder.der_buses[0]: bus 7 is the slack bus of DIR/tiny.m, whose \
             voltage is fixed",
        ),
        (
            format!("{m}\nder_buses = [5, 5]"),
            "",
            "DIR/x.toml: feeder.der_buses[1]: bus 5 listed twice",
        ),
        (
            format!("{m}\nmeters = [{{ std = 0.01, buses = \"every\" }}]"),
            "",
            "DIR/x.toml: feeder.meters[0].buses: must be a list of bus numbers, \"all\" or \
             \"leaves\" (\"every\")",
        ),
        (
            format!(
                "{m}\nmeters = [{{ std = 0.01, buses = [3, 5] }}, {{ std = 0.02, buses = [5] }}]"
            ),
            "",
            "DIR/x.toml: feeder.meters[1].buses[0]: bus 5 already has a meter \
             (feeder.meters[0].buses[1])",
        ),
        (
            format!("{m}\nmeters = [{{ std = 0, buses = [3] }}]"),
            "",
            "DIR/x.toml: feeder.meters[0].std: must be positive and finite (0)",
        ),
        (
            format!("{m}\nrho = 1.5"),
            "",
            "DIR/x.toml: feeder.rho: must be in (0, 1] (1: a random walk) (1.5)",
        ),
        (
            format!("{m}\na_self = 0.9"),
            "",
            "DIR/x.toml: feeder.a_self: applies to dynamics = \"stylised\" only",
        ),
        (
            format!("{m}\ndynamics = \"stylised\"\nwalk_step = 0.1"),
            "",
            "DIR/x.toml: feeder.walk_step: applies to dynamics = \"load-walk\" only",
        ),
        (
            format!("{m}\ndynamics = \"random\""),
            "",
            "DIR/x.toml: feeder.dynamics: must be \"load-walk\" or \"stylised\" (\"random\")",
        ),
        (
            format!("{m}\nder_cost = -1"),
            "",
            "DIR/x.toml: feeder.der_cost: must be positive and finite (-1)",
        ),
        (
            format!("{m}\nrh = 1"),
            "",
            "DIR/x.toml: feeder.rh: unknown field `rh`, expected one of `matpower`, `opendss`, \
             `dynamics`, `rho`, `walk_step`, `a_self`, `a_coupling`, `load_fluctuation`, `der_buses`, \
             `der_nodes`, `der_step_mvar`, `meters`, `voltage_unit_pu`, `noise_floor_std_pu`, `load_step`, \
             `deviation_weight`, `der_cost`, `q_max_mvar`, `profile`, `profile_start`, \
             `slot_minutes`, `pv_buses`, `pv_nodes`, `pv_mw`, `s_rating_mva`, `v_ref` (line 6)",
        ),
        (
            m.into(),
            "[schedule]\nslots_per_step = 3\n",
            "DIR/x.toml: schedule.slots_per_step: must be between 1 and the 2 sensors (3)",
        ),
    ];
    let mut wrong = Vec::new();
    for (feeder, rest, want) in &cases {
        let got = parse_err(feeder, rest);
        assert_eq!(got.lines().count(), 1, "{got}");
        if got != *want {
            wrong.push(format!("got:  {got}\nwant: {want}"));
        }
    }
    // An error inside the case file names its line.
    let (dir, text) = tiny_scenario(m, "");
    let bad = TINY.replace("mpc.version = '2';", "mpc.version = '1';");
    std::fs::write(dir.path().join("tiny.m"), bad).unwrap();
    let got = Scenario::parse(&dir.path().join("x.toml").display().to_string(), &text)
        .map(|_| ())
        .unwrap_err()
        .to_string()
        .replace(&format!("{}/", dir.path().display()), "DIR/");
    let want = "DIR/x.toml: feeder.matpower: DIR/tiny.m:7: case format version '1' is not \
                supported; gridpoll reads version 2 (convert with MATPOWER's savecase)";
    if got != want {
        wrong.push(format!("got:  {got}\nwant: {want}"));
    }
    // Without [feeder], [model] stays required.
    let e = Scenario::parse("y.toml", "name = \"y\"\nhorizon = 3\n")
        .map(|_| ())
        .unwrap_err()
        .to_string();
    let want = "y.toml: model: missing: give [model] (or a [feeder] section that derives the \
                model from a MATPOWER case)";
    if e != want {
        wrong.push(format!("got:  {e}\nwant: {want}"));
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n\n"));
}

#[test]
fn feeder_command_json_summary_has_the_documented_keys() {
    let o = gridpoll(&[
        "feeder",
        "--matpower",
        "scenarios/data/matpower/case69.m",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    for key in [
        "source",
        "format",
        "case",
        "buses",
        "branches_in_service",
        "open_switches",
        "leaves",
        "depth",
        "slack_bus",
        "slack_voltage_pu",
        "base_mva",
        "total_load_mw",
        "total_load_mvar",
        "lindistflow_min_voltage",
        "ac_min_voltage",
        "ac_max_voltage_pu",
        "ac_power_flow",
        "published_min_voltage",
        "n",
        "der_buses",
        "der_rule",
        "meters",
        "spectral_radius",
        "dynamics",
        "applied",
        "ignored_fields",
        "isolated_dropped",
        "pv_as_pq",
        "inactive_generators",
        "out",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["buses"], 69);
    assert_eq!(v["ac_min_voltage"]["bus"], 65);
    // The computed AC minimum rounds to the published one (Das 2008 /
    // MATPOWER case69: 0.9092 p.u. at bus 65), which the JSON quotes beside it.
    let ac = v["ac_min_voltage"]["pu"].as_f64().expect("a number");
    assert_eq!((ac * 1e4).round(), 9092.0, "AC min {ac}");
    assert_eq!(
        v["published_min_voltage"]["bus"],
        v["ac_min_voltage"]["bus"]
    );
    assert_eq!(v["published_min_voltage"]["pu"], 0.9092);
    assert_eq!(v["dynamics"]["kind"], "load-walk");
    assert_eq!(v["der_rule"], "largest apparent load");
    assert_eq!(v["meters"].as_array().unwrap().len(), 8, "the leaves");
    assert_eq!(v["applied"].as_array().unwrap().len(), 2);
    assert_eq!(v["out"], serde_json::Value::Null);
    // The CSV path has the same keys it can fill.
    let o = gridpoll(&["feeder", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(v["format"], "csv");
    assert_eq!(v["ac_min_voltage"]["bus"], 18);
}

#[test]
fn feeder_command_options_and_errors() {
    let dir = tempfile::tempdir().unwrap();
    let tiny = dir.path().join("tiny.m");
    std::fs::write(&tiny, TINY).unwrap();
    let t = tiny.to_str().unwrap();
    // Stylised dynamics on an imported case, meters everywhere.
    let out = dir.path().join("s.toml");
    let o = gridpoll(&[
        "feeder",
        "--matpower",
        t,
        "--dynamics",
        "stylised",
        "--sensors",
        "all",
        "--meter-std",
        "0.002",
        "--der-buses",
        "42",
        "--horizon",
        "7",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["dynamics"]["kind"], "stylised");
    assert_eq!(v["out"], out.to_str().unwrap());
    let s = Scenario::load(&out).unwrap();
    assert_eq!(
        (s.model.n(), s.model.n_sensors(), s.model.horizon),
        (4, 4, 7)
    );
    assert!(s.model.a[(0, 1)] != 0.0, "stylised A is coupled");
    // Errors: one line, exit 2, nothing written.
    let bad = dir.path().join("bad.m");
    std::fs::write(&bad, TINY.replace("10	5	1.0	0.9", "10	5	-1.0	0.9")).unwrap();
    let none = dir.path().join("none.toml");
    let b = bad.to_str().unwrap();
    for (args, want) in [
        (
            vec!["feeder", "--matpower", b, "--out", none.to_str().unwrap()],
            format!(
                "gridpoll: feeder: {b}:35: branch 10-5 has a negative impedance (r = \
                 -0.062392528869023106, x = 0.0561532759821208): series compensation is not \
                 modelled"
            ),
        ),
        (
            vec!["feeder", "--matpower", t, "--der-buses", "6"],
            format!("gridpoll: feeder: {t}: options: DER bus 6 is not a bus of the feeder"),
        ),
        (
            vec!["feeder", "--matpower", t, "--a-self", "0.9"],
            "gridpoll: feeder: --a-self does not apply to --dynamics load-walk".to_string(),
        ),
        (
            vec!["feeder", "--matpower", t, "--dynamics", "walk"],
            "gridpoll: feeder: --dynamics walk: expected load-walk or stylised".to_string(),
        ),
        (
            vec!["feeder", "--dynamics", "load-walk"],
            "gridpoll: feeder: --dynamics load-walk: the CSV path has the stylised dynamics only; \
             use --matpower scenarios/data/matpower/case33bw.m (the same feeder) for load-walk"
                .to_string(),
        ),
        (
            vec!["feeder", "--matpower", t, "--sensors", "3"],
            "gridpoll: --sensors 3: expected BUS:NOISE_STD_PU (e.g. 18:0.005), all or leaves"
                .to_string(),
        ),
        (
            vec!["feeder", "--matpower", t, "--rho", "2"],
            format!(
                "gridpoll: feeder: {t}: options: --rho must be in (0, 1] (1: a random walk; got 2)"
            ),
        ),
        (
            vec!["feeder", "--matpower", "nope.m"],
            "gridpoll: feeder: nope.m: cannot read: No such file or directory (os error 2)"
                .to_string(),
        ),
    ] {
        let o = gridpoll(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o).trim_end(), want, "{args:?}");
        assert!(!none.exists());
    }
}

/// The `sequence` of a `schedule --json`, sensors numbered from 1 there,
/// back to 0-based selections; each slot checked: distinct sensors of the
/// feeder, available at that slot, as many as the channel carries.
fn sequence_of(
    v: &serde_json::Value,
    problem: &gridpoll::model::problem::Problem,
    what: &str,
) -> Vec<Vec<usize>> {
    let seq = v["sequence"].as_array().expect("a sequence");
    seq.iter()
        .enumerate()
        .map(|(t, slot)| {
            let numbers: Vec<u64> = match slot.as_array() {
                Some(list) => list.iter().map(|x| x.as_u64().expect("a number")).collect(),
                None => vec![slot.as_u64().expect("a number")],
            };
            let mut sel: Vec<usize> = numbers
                .iter()
                .map(|&i| {
                    assert!(
                        (1..=problem.n_sensors() as u64).contains(&i),
                        "{what}: slot {}: sensor {i}",
                        t + 1
                    );
                    i as usize - 1
                })
                .collect();
            sel.sort_unstable();
            sel.dedup();
            assert_eq!(sel.len(), problem.slots_per_step, "{what}: slot {}", t + 1);
            assert!(
                sel.iter().all(|&i| problem.is_available(t, i)),
                "{what}: slot {}",
                t + 1
            );
            sel
        })
        .collect()
}

#[test]
fn committed_scenarios_schedule_and_simulate() {
    // The greedy plans on both large feeders; a short Monte Carlo on case69
    // agrees with the exact E[J] (the JSON of `run`).
    let mut case141 = None;
    for name in ["case141", "case533mt_lo"] {
        let plan = |scheduler: &str| {
            let o = gridpoll(&[
                "schedule",
                &format!("scenarios/{name}.toml"),
                "--scheduler",
                scheduler,
                "--json",
                "--no-timing",
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
            serde_json::from_slice::<serde_json::Value>(&o.stdout).expect("JSON")
        };
        let v = plan("greedy");
        let problem = load(name).problem().expect("problem");
        let slots = sequence_of(&v, &problem, name);
        assert_eq!(slots.len(), 96, "{name}");
        // The cost the command reports is the schedule's, evaluated here.
        let cost = v["trace_cost"].as_f64().expect("a number");
        let (_, own) = problem.evaluate(&slots);
        assert!((cost - own).abs() <= 1e-9 * own, "{name}: {cost} vs {own}");
        // Below: every meter at every slot costs less than any schedule (a
        // measurement never raises P). Above: the fixed rotation, which
        // ignores where the meters are; greedy beating it is not a theorem,
        // but on feeders this uneven losing to it would mean greedy is not
        // choosing at all.
        let all: Vec<Vec<usize>> = (0..96)
            .map(|t| {
                (0..problem.n_sensors())
                    .filter(|&i| problem.is_available(t, i))
                    .collect()
            })
            .collect();
        let floor = problem.cost_of(&all);
        let rr = plan("round-robin")["trace_cost"]
            .as_f64()
            .expect("a number");
        assert!(
            floor < cost && cost < rr,
            "{name}: all meters {floor}, greedy {cost}, round-robin {rr}"
        );
        if name == "case141" {
            case141 = Some((problem, slots));
        }
    }
    // Greedy's definition on case141's first slots: each selection is the
    // cheapest single slot from the covariance the earlier ones left.
    let (problem, slots) = case141.expect("case141 planned");
    let mut ws = gridpoll::model::kalman::CovWorkspace::new(problem.n());
    let mut state = problem.initial_state();
    let mut next = vec![0.0; state.len()];
    for (t, chosen) in slots.iter().enumerate().take(3) {
        let costs: Vec<f64> = problem
            .choices(t)
            .iter()
            .map(|sel| problem.step(&mut ws, t, &state, sel, &mut next))
            .collect();
        let best = costs.iter().copied().fold(f64::INFINITY, f64::min);
        let mine = problem.step(&mut ws, t, &state, chosen, &mut next);
        assert!(
            mine <= best * (1.0 + 1e-12),
            "slot {}: {mine} vs {best}",
            t + 1
        );
        assert!(
            costs.iter().any(|&c| c > best * (1.0 + 1e-6)),
            "slot {}: a real choice",
            t + 1
        );
        std::mem::swap(&mut state, &mut next);
    }
    let o = gridpoll(&[
        "run",
        "scenarios/case69.toml",
        "--scheduler",
        "greedy",
        "--runs",
        "2000",
        "--json",
        "--quiet",
        "--no-timing",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (lo, hi) = (
        v["cost_ci95"][0].as_f64().unwrap(),
        v["cost_ci95"][1].as_f64().unwrap(),
    );
    let exact = v["expected_cost"].as_f64().unwrap();
    let width = hi - lo;
    assert!(
        exact > lo - width && exact < hi + width,
        "E[J] {exact} vs the Monte Carlo interval [{lo}, {hi}]"
    );
}
