//! Every command says what it did: refusals are one clean line before any
//! work, flags that cannot act are refused, and the text, CSV and check
//! outputs carry what the README says they carry — each checked against a
//! second route to the same fact (the JSON of the same run, the scenario
//! file, a second command), not against the code's own output.

mod common;

use std::path::Path;
use std::process::{Command, Output};

const P: &str = "scenarios/paper.toml";

fn gridpoll(args: &[&str]) -> Output {
    gridpoll_env(args, &[])
}

fn gridpoll_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gridpoll"));
    c.args(args).current_dir(common::root());
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("JSON on stdout")
}

/// The paper scenario with sensor 3 losing packets and the plan re-made
/// from the realised covariance, written into `dir`.
fn realised_loss(dir: &Path) -> String {
    let text = std::fs::read_to_string(common::root().join(P)).expect("paper scenario");
    let text = text.replacen(
        "[schedule]\n",
        "[schedule]\nloss_planning = \"realised\"\n",
        1,
    ) + "\n[[events]]\nkind = \"packet_loss\"\nsensor = 3\np = 0.2\nat = 1\n";
    let path = dir.join("paper-realised.toml");
    std::fs::write(&path, text).expect("write scenario");
    path.display().to_string()
}

/// Exit 2, one line on stderr, no run of spaces in it (a broken string
/// continuation), nothing on stdout.
fn clean_refusal(args: &[&str]) -> Result<String, String> {
    let o = gridpoll(args);
    let err = stderr(&o);
    let line = err.trim_end();
    if o.status.code() == Some(2)
        && line.lines().count() == 1
        && !line.contains("  ")
        && o.stdout.is_empty()
    {
        Ok(line.to_string())
    } else {
        Err(format!(
            "{} -> exit {:?}, {} bytes of stdout, stderr {line:?}",
            args.join(" "),
            o.status.code(),
            o.stdout.len()
        ))
    }
}

#[test]
fn every_refusal_is_one_clean_line() {
    let dir = tempfile::tempdir().expect("temp dir");
    let realised = realised_loss(dir.path());
    let same = dir.path().join("same.out");
    let same = same.to_str().expect("utf-8");
    let cases: Vec<Vec<&str>> = vec![
        // Planners too large for the problem, each with its numbers (the
        // first-order relaxation runs case533 on its low-rank path; the
        // interior-point one needs the dense matrices).
        vec![
            "schedule",
            "scenarios/case533mt_lo.toml",
            "--scheduler",
            "relaxed-sdp",
        ],
        vec![
            "schedule",
            "scenarios/case533mt_lo.toml",
            "--scheduler",
            "optimal",
        ],
        vec![
            "schedule",
            "scenarios/case533mt_lo.toml",
            "--scheduler",
            "sliding-d2",
        ],
        vec![
            "schedule",
            "scenarios/case533mt_lo.toml",
            "--scheduler",
            "brute-force",
        ],
        vec![
            "schedule",
            "scenarios/ieee33.toml",
            "--scheduler",
            "sliding-d7",
        ],
        vec![
            "schedule",
            P,
            "--scheduler",
            "sliding-d5",
            "--max-nodes",
            "100",
        ],
        vec!["schedule", P, "--scheduler", "brute-force"],
        // Flags that cannot act, and settings that cannot be simulated.
        vec!["schedule", P, "--scheduler", "greedy", "--window", "3"],
        vec!["compare", P, "--window", "3"],
        vec!["run", &realised, "--scheduler", "optimal"],
        vec!["compare", &realised, "--schedulers", "greedy,relaxed"],
        vec!["run", "scenarios/case33bw_ac.toml", "--scheduler", "greedy"],
        vec![
            "schedule",
            P,
            "--scheduler",
            "greedy",
            "--objective",
            "weighted",
        ],
        vec!["reproduce", "scenarios/paper-events.toml"],
        vec!["reproduce", "scenarios/ieee33.toml"],
        vec!["check", "/nonexistent/scenario.toml"],
        vec![
            "sweep",
            P,
            "--set",
            "schedule.window=1:2:1",
            "--schedulers",
            "greedy",
            "--runs",
            "3",
        ],
        vec![
            "sweep",
            P,
            "--set",
            "horizon=4",
            "--runs",
            "3",
            "--json",
            same,
            "--csv",
            same,
        ],
        vec![
            "merge",
            "/nonexistent/a.json",
            "--json",
            same,
            "--plot",
            same,
        ],
        vec!["feeder", "--truth", "ac"],
        vec![
            "feeder",
            "--matpower",
            "scenarios/data/matpower/case33bw.m",
            "--expanded",
            "--truth",
            "ac",
        ],
    ];
    let wrong: Vec<String> = cases
        .iter()
        .filter_map(|a| clean_refusal(a).err())
        .collect();
    assert!(!Path::new(same).exists(), "a refused command wrote nothing");
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// Oracle: the README (`--open-tab TAB` opens the viewer of a recording on
/// another tab) and this file's rule that a flag which cannot act is
/// refused. Without `--record` or `--connect` there is no recording to open
/// on a tab, so `run`, `compare` and `schedule` refuse a valid tab in one
/// line naming `--open-tab` and `--record`, before any work (nothing on
/// stdout). Fails when the flag is accepted and ignored.
#[test]
fn open_tab_without_a_recording_is_refused() {
    let cases: [&[&str]; 3] = [
        &["run", P, "--scheduler", "greedy", "--runs", "2"],
        &["compare", P, "--runs", "2"],
        &["schedule", P, "--scheduler", "greedy"],
    ];
    for args in cases {
        let mut args = args.to_vec();
        args.extend(["--open-tab", "estimation"]);
        let line = clean_refusal(&args).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            line.contains("--open-tab") && line.contains("--record"),
            "{args:?}: {line}"
        );
    }
}

#[test]
fn realised_loss_planning_refuses_a_tree_search_before_planning() {
    let dir = tempfile::tempdir().expect("temp dir");
    let realised = realised_loss(dir.path());
    // With --progress a branch and bound that ran would leave its last line.
    let line = clean_refusal(&["run", &realised, "--scheduler", "optimal", "--progress"])
        .expect("refused up front");
    assert!(line.contains("schedule.loss_planning"), "{line}");
    assert!(line.contains("optimal"), "{line}");
    // A receding-horizon strategy is accepted on the same scenario.
    let o = gridpoll(&[
        "run",
        &realised,
        "--scheduler",
        "greedy",
        "--runs",
        "4",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn window_flag_and_swept_window_must_reach_a_scheduler() {
    let line = clean_refusal(&["compare", P, "--window", "3", "--runs", "3"]).expect("refused");
    // paper.toml's set names sliding-d5, which has its own window.
    assert!(
        line.contains("--window 3") && line.contains("sliding-d5"),
        "{line}"
    );
    let line = clean_refusal(&["sweep", P, "--set", "schedule.window=1:3:1", "--runs", "3"])
        .expect("refused");
    assert!(line.contains("schedule.window"), "{line}");
    // With `sliding` named the window acts: d = 1 is greedy, d = 3 is not
    // (the paper's sliding-d3 and greedy sequences differ).
    let seq = |extra: &[&str]| {
        let mut a = vec!["schedule", P, "--json", "--no-timing"];
        a.extend_from_slice(extra);
        json(&gridpoll(&a))["sequence"].clone()
    };
    assert_eq!(
        seq(&["--scheduler", "sliding", "--window", "1"]),
        seq(&["--scheduler", "greedy"])
    );
    assert_eq!(
        seq(&["--scheduler", "sliding", "--window", "3"]),
        seq(&["--scheduler", "sliding-d3"])
    );
}

#[test]
fn size_refusals_name_the_limit_that_binds() {
    // 3 sensors, d = 5: 3^5 = 243 leaves, over a node limit of 100.
    let line = clean_refusal(&[
        "schedule",
        P,
        "--scheduler",
        "sliding-d5",
        "--max-nodes",
        "100",
    ])
    .expect("refused");
    assert!(
        line.contains("243") && line.contains("100") && line.contains("--max-nodes"),
        "{line}"
    );
    // case533: 50 sensors, d = 2: 2 500 leaves, far below the default node
    // limit (2e7), so the memory limit is the one that binds.
    let line = clean_refusal(&[
        "schedule",
        "scenarios/case533mt_lo.toml",
        "--scheduler",
        "sliding-d2",
    ])
    .expect("refused");
    assert!(
        line.contains("2500") && line.contains("memory limit of 4 GiB"),
        "{line}"
    );
    assert!(!line.contains("--max-nodes"), "{line}");
}

#[test]
fn brute_force_suggests_only_what_runs() {
    let big = "scenarios/case533mt_lo.toml";
    let line = clean_refusal(&["schedule", big, "--scheduler", "brute-force"]).expect("refused");
    assert!(
        clean_refusal(&["schedule", big, "--scheduler", "optimal"]).is_ok(),
        "optimal refuses case533"
    );
    assert!(!line.contains("optimal"), "{line}");
    assert!(line.contains("greedy"), "{line}");
    // On the paper the tree search fits: it is suggested, and it runs.
    let line = clean_refusal(&["schedule", P, "--scheduler", "brute-force"]).expect("refused");
    assert!(line.contains("optimal"), "{line}");
    let o = gridpoll(&[
        "schedule",
        P,
        "--scheduler",
        "optimal",
        "--json",
        "--no-timing",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn progress_goes_to_a_terminal_only_and_progress_gives_the_final_line() {
    // Piped stderr is no terminal: nothing is drawn.
    let o = gridpoll(&[
        "schedule",
        P,
        "--scheduler",
        "optimal",
        "--json",
        "--no-timing",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        stderr(&o),
        "",
        "no progress line in a log without --progress"
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    let o = gridpoll(&[
        "schedule",
        P,
        "--scheduler",
        "optimal",
        "--json",
        "--no-timing",
        "--progress",
    ]);
    let err = stderr(&o);
    let lines: Vec<&str> = err.lines().collect();
    // Off a terminal, --progress logs one line as each pass starts and the
    // final one; the paper's search is one pass.
    let passes = v["passes"].as_array().expect("passes").len();
    assert_eq!(lines.len(), passes + 1, "{err}");
    assert!(lines.iter().all(|l| l.starts_with("optimal:")), "{err}");
    for (p, l) in lines[..passes].iter().enumerate() {
        assert!(l.contains(&format!("pass {} ", p + 1)), "{err}");
    }
    // The final line is the search's end state: its incumbent is the cost
    // of the schedule the JSON reports.
    let want = format!(
        "incumbent {:.6}",
        v["objective_cost"].as_f64().expect("cost")
    );
    let last = lines.last().expect("a final line");
    assert!(last.contains(&want), "{err} / {want}");
    assert!(last.contains("gap 0.000 %"), "{err}");
}

#[test]
fn miqp_reports_its_search_on_the_same_progress_line() {
    // The paper over 8 slots, stopped after 5 relaxations: quick, unfinished.
    let dir = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(common::root().join(P)).expect("paper scenario");
    let path = dir.path().join("paper-8.toml");
    std::fs::write(&path, text.replacen("horizon = 40", "horizon = 8", 1)).expect("write");
    let path = path.display().to_string();
    let o = gridpoll(&[
        "schedule",
        &path,
        "--scheduler",
        "miqp-perspective",
        "--max-nodes",
        "5",
        "--json",
        "--no-timing",
        "--progress",
    ]);
    let v = json(&o);
    assert_eq!(v["stopped_by"], "max_nodes", "{v}");
    let err = stderr(&o);
    let lines: Vec<&str> = err.lines().collect();
    // No passes, so off a terminal only the final line is printed, and it
    // is the search's end state as the JSON reports it.
    assert_eq!(lines.len(), 1, "{err}");
    let last = lines[0];
    assert!(last.starts_with("miqp:") && !last.contains("pass"), "{err}");
    let want = format!(
        "incumbent {:.6}",
        v["objective_cost"].as_f64().expect("cost")
    );
    assert!(last.contains(&want), "{err} / {want}");
    // Its bound holds to Clarabel's tolerance only: named so on the line
    // and in the JSON, never the certified `lower_bound`.
    assert!(v["lower_bound"].is_null(), "{v}");
    let bound = format!(
        "solver bound {:.6}",
        v["solver_bound"].as_f64().expect("solver bound")
    );
    assert!(last.contains(&bound), "{err} / {bound}");
    assert!(last.contains("5 nodes"), "{err}");
}

#[test]
fn a_time_limit_that_stops_the_search_is_said_in_the_text() {
    let o = gridpoll(&[
        "schedule",
        "scenarios/ieee33.toml",
        "--scheduler",
        "optimal",
        "--time-limit",
        "1",
        "--json",
    ]);
    let v = json(&o);
    assert_eq!(
        v["stopped_by"], "time_limit",
        "ieee33 K = 40 is not proven in 1 s"
    );
    let o = gridpoll(&[
        "schedule",
        "scenarios/ieee33.toml",
        "--scheduler",
        "optimal",
        "--time-limit",
        "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("stopped on the time limit"),
        "{}",
        stdout(&o)
    );
}

#[test]
fn one_run_has_no_confidence_interval() {
    let o = gridpoll(&["run", P, "--scheduler", "greedy", "--runs", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("95% CI n/a"), "{text}");
    let o = gridpoll(&["compare", P, "--runs", "1", "--schedulers", "greedy"]);
    assert!(stdout(&o).contains("n/a (1 run)"), "{}", stdout(&o));
    let o = gridpoll(&["run", P, "--scheduler", "greedy", "--runs", "2"]);
    assert!(stdout(&o).contains("95% CI ["), "{}", stdout(&o));
}

/// The header line of the plant comparison (the line after "plant: …").
fn plant_header(text: &str) -> String {
    let mut it = text.lines().skip_while(|l| !l.starts_with("plant: "));
    it.next();
    it.next().unwrap_or("").to_string()
}

#[test]
fn each_truth_has_one_set_of_columns_labelled_the_same_everywhere() {
    let o = gridpoll(&[
        "compare",
        "scenarios/case33bw.toml",
        "--runs",
        "3",
        "--schedulers",
        "round-robin,greedy",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let head = plant_header(&stdout(&o));
    assert_eq!(head.matches("J linear").count(), 1, "{head}");
    assert_eq!(head.matches("gain linear").count(), 1, "{head}");
    assert!(!stdout(&o).contains("J truth"), "{}", stdout(&o));
    let o = gridpoll(&[
        "compare",
        "scenarios/case33bw_ac.toml",
        "--runs",
        "3",
        "--schedulers",
        "round-robin,greedy",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let head = plant_header(&text);
    assert!(head.contains("J linear") && head.contains("J ac"), "{head}");
    assert!(
        text.contains("mean J linear"),
        "the main table names its truth: {text}"
    );
    assert!(
        text.contains("J linear / J ac"),
        "the footer uses the header's label: {text}"
    );
}

/// CSV as (header, rows of fields); no field here contains a comma.
fn csv(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let head = lines
        .next()
        .expect("header")
        .split(',')
        .map(String::from)
        .collect();
    (
        head,
        lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect(),
    )
}

#[test]
fn compare_csv_has_the_json_columns_with_the_same_values() {
    let args = |fmt: &str| {
        gridpoll(&[
            "compare",
            "scenarios/case33bw_ac.toml",
            "--runs",
            "3",
            "--schedulers",
            "round-robin,greedy",
            "--format",
            fmt,
            "--no-timing",
        ])
    };
    let v = json(&args("json"));
    let o = args("csv");
    assert!(o.status.success(), "{}", stderr(&o));
    let (head, rows) = csv(&stdout(&o));
    let col = |k: &str| {
        head.iter()
            .position(|h| h == k)
            .unwrap_or_else(|| panic!("no CSV column {k}: {head:?}"))
    };
    let schedulers = v["schedulers"].as_array().expect("rows");
    assert_eq!(rows.len(), schedulers.len());
    for (r, j) in rows.iter().zip(schedulers) {
        for k in [
            "trace_cost",
            "objective_cost",
            "mean_cost",
            "expected_cost",
            "gain_vs_baseline_pct",
        ] {
            let x: f64 = r[col(k)].parse().expect("number");
            assert_eq!(x, j[k].as_f64().expect(k), "{k}");
        }
        for (k, q) in [
            ("cost_p05", "p05"),
            ("cost_p50", "p50"),
            ("cost_p95", "p95"),
        ] {
            let x: f64 = r[col(k)].parse().expect("number");
            assert_eq!(x, j["cost_quantiles"][q].as_f64().expect(q), "{k}");
        }
        assert_eq!(
            r[col("cost_ci95_lo")].parse::<f64>().ok(),
            j["cost_ci95"][0].as_f64()
        );
        assert_eq!(r[col("baseline")], j["baseline"].to_string());
        assert_eq!(r[col("simulation_seconds")], "", "--no-timing");
    }
    for (r, t) in rows
        .iter()
        .zip(v["truth"]["schedulers"].as_array().expect("truth rows"))
    {
        for k in [
            "truth_mean_cost",
            "truth_gain_vs_baseline_pct",
            "linear_mean_cost",
        ] {
            let c = if k == "linear_mean_cost" {
                "truth_linear_mean_cost"
            } else {
                k
            };
            let x: f64 = r[col(c)].parse().expect("number");
            assert_eq!(x, t[k].as_f64().expect(k), "{k}");
        }
    }
}

#[test]
fn check_names_the_plant() {
    let v = json(&gridpoll(&[
        "check",
        "scenarios/case33bw_ac.toml",
        "--json",
    ]));
    assert_eq!(v["truth"], "ac");
    // The DER buses as the scenario file lists them.
    let buses: Vec<u64> = v["feeder"]["ders"]
        .as_array()
        .expect("ders")
        .iter()
        .map(|d| d["bus"].as_u64().expect("bus"))
        .collect();
    assert_eq!(buses, [12, 18, 22, 25, 30, 33]);
    assert!(v["feeder"]["matpower"]
        .as_str()
        .expect("path")
        .ends_with("case33bw.m"));
    let o = gridpoll(&["check", "scenarios/case33bw_ac.toml"]);
    assert!(stdout(&o).contains("plant: ac"), "{}", stdout(&o));
    let v = json(&gridpoll(&["check", P, "--json"]));
    assert_eq!(
        (v["truth"].as_str(), v["feeder"].is_null()),
        (Some("linear"), true)
    );
}

#[test]
fn a_sweep_runs_on_the_ac_truth_as_compare_does() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("ac.json");
    let o = gridpoll(&[
        "sweep",
        "scenarios/case33bw_ac.toml",
        "--set",
        "simulation.seed=1,2",
        "--schedulers",
        "round-robin,greedy",
        "--runs",
        "3",
        "--quiet",
        "--json",
        out.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&out).expect("written")).expect("JSON");
    // Point 0 is seed 1: compare with seed 1 and the same runs is the
    // second route to the same AC numbers.
    let c = json(&gridpoll(&[
        "compare",
        "scenarios/case33bw_ac.toml",
        "--schedulers",
        "round-robin,greedy",
        "--runs",
        "3",
        "--seed",
        "1",
        "--format",
        "json",
        "--no-timing",
    ]));
    let rows = doc["points"][0]["rows"].as_array().expect("rows");
    let truth = c["truth"]["schedulers"].as_array().expect("truth");
    let linear = c["schedulers"].as_array().expect("rows");
    assert_eq!((rows.len(), truth.len()), (2, 2));
    for ((r, t), l) in rows.iter().zip(truth).zip(linear) {
        assert_eq!(r["ac"]["mean_cost"], t["truth_mean_cost"], "{r}");
        assert_eq!(r["mean_cost"], l["mean_cost"], "{r}");
    }
    assert!(stdout(&o).contains("mean J ac"), "{}", stdout(&o));
}

#[test]
fn feeder_writes_the_compact_form_that_runs_on_the_ac_truth() {
    let dir = tempfile::tempdir().expect("temp dir");
    let compact = dir.path().join("compact.toml");
    let expanded = dir.path().join("expanded.toml");
    let case = "scenarios/data/matpower/case69.m";
    let common_args = ["--der-buses", "11,12,49,50,61,64"];
    let mut a = vec![
        "feeder",
        "--matpower",
        case,
        "--truth",
        "ac",
        "--q-max-mvar",
        "0.5",
    ];
    a.extend(common_args);
    a.extend(["--out", compact.to_str().expect("utf-8")]);
    let o = gridpoll(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut a = vec!["feeder", "--matpower", case, "--expanded"];
    a.extend(common_args);
    a.extend(["--out", expanded.to_str().expect("utf-8")]);
    let o = gridpoll(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&compact).expect("written");
    assert!(
        text.contains("[feeder]") && text.len() < 8_000,
        "compact: {} bytes",
        text.len()
    );
    let c = gridpoll::scenario::Scenario::load(&compact).expect("compact loads");
    let e = gridpoll::scenario::Scenario::load(&expanded).expect("expanded loads");
    assert_eq!(c.truth, gridpoll::scenario::TruthKind::Ac);
    // The same model by two routes: derived at load time, and written out
    // to seven significant digits.
    let close = |x: &nalgebra::DMatrix<f64>, y: &nalgebra::DMatrix<f64>| {
        x.shape() == y.shape()
            && x.iter()
                .zip(y.iter())
                .all(|(a, b)| (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1e-12))
    };
    for (name, x, y) in [
        ("A", &c.model.a, &e.model.a),
        ("B", &c.model.b, &e.model.b),
        ("Q", &c.model.q, &e.model.q),
        ("P0", &c.model.p0, &e.model.p0),
    ] {
        assert!(close(x, y), "{name} differs");
    }
    assert_eq!(c.model.n_sensors(), e.model.n_sensors());
    let v = json(&gridpoll(&[
        "check",
        compact.to_str().expect("utf-8"),
        "--json",
    ]));
    for d in v["feeder"]["ders"].as_array().expect("ders") {
        assert_eq!(d["q_max_mvar"], 0.5, "{d}");
    }
}

#[test]
fn sweep_scripts_take_the_binary_from_gridpoll() {
    let dir = tempfile::tempdir().expect("temp dir");
    for script in ["window", "sensor3-noise", "packet-loss"] {
        let o = Command::new("sh")
            .arg(format!("scenarios/sweeps/{script}.sh"))
            .arg(dir.path())
            .env("GRIDPOLL", "echo")
            .current_dir(common::root())
            .output()
            .expect("sh runs");
        assert!(o.status.success(), "{script}: {}", stderr(&o));
        assert!(stdout(&o).starts_with("sweep "), "{script}: {}", stdout(&o));
    }
}

#[test]
fn help_names_every_scheduler_and_what_feeder_does() {
    let help = stdout(&gridpoll(&["schedule", "--help"]));
    for name in [
        "round-robin",
        "greedy",
        "sliding-dN",
        "brute-force",
        "relaxed",
        "optimal",
    ] {
        assert!(help.contains(name), "{name} missing from schedule --help");
    }
    let top = stdout(&gridpoll(&["--help"]));
    assert!(!top.contains("Generate the IEEE 33-bus"), "{top}");
    assert!(top.contains("MATPOWER"), "{top}");
}

/// Oracle: the scenario's `loss_planning = "realised"`, under which greedy
/// re-plans every slot of every run: the table says its printed sequence is
/// the offline plan; without packet loss it says nothing of the kind.
#[test]
fn a_realised_plan_table_says_its_sequences_are_offline_plans() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = realised_loss(dir.path());
    let args = |s: &str| {
        vec![
            "compare".to_string(),
            s.to_string(),
            "--schedulers".into(),
            "round-robin,greedy".into(),
            "--runs".into(),
            "2".into(),
        ]
    };
    let run = |s: &str| {
        let a = args(s);
        let o = gridpoll(&a.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(o.status.success(), "{}", stderr(&o));
        stdout(&o)
    };
    assert!(run(&path).contains("not what the runs polled"));
    assert!(!run(P).contains("not what the runs polled"));
}

/// Oracle: the documented rule of brute force's refusal (no second route
/// exists for what a message suggests): it points to `optimal` only where
/// the branch and bound finishes — the paper's K = 40 — and not at a horizon
/// past `OPTIMAL_SUGGESTED_HORIZON` (60), where it would run for ever; greedy
/// is always offered. Exit 2, one line, nothing on stdout.
#[test]
fn brute_force_suggests_optimal_only_where_it_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(common::root().join("scenarios/paper.toml")).unwrap();
    let long = dir.path().join("paper-k200.toml");
    std::fs::write(&long, text.replace("horizon = 40", "horizon = 200")).unwrap();
    for (scenario, optimal) in [
        ("scenarios/paper.toml", true),
        (long.to_str().unwrap(), false),
    ] {
        let o = gridpoll(&["schedule", scenario, "--scheduler", "brute-force"]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(o.stdout.is_empty());
        assert!(e.contains("plan with greedy"), "{e}");
        assert_eq!(e.contains("optimal"), optimal, "{scenario}: {e}");
    }
}
