//! `gridpoll feeder --opendss` and `gridpoll check` on a scenario naming a
//! three-phase feeder, end to end: the summary, the JSON keys and node
//! voltages, the scenario `--out` writes, byte-identical repeats, and every
//! bad input as one line on stderr with exit code 2 and nothing written.

mod common;

use std::process::{Command, Output};

fn gridpoll(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args(args)
        .current_dir(common::root())
        .output()
        .expect("binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}
fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A refusal: exit 2, one line on stderr starting with `want`, no stdout.
fn refused(o: &Output, want: &str) {
    assert_eq!(
        o.status.code(),
        Some(2),
        "stdout {} stderr {}",
        stdout(o),
        stderr(o)
    );
    let e = stderr(o);
    assert_eq!(e.lines().count(), 1, "one line: {e}");
    assert!(e.starts_with(want), "got  {e}want {want}");
    assert!(o.stdout.is_empty());
}

const IEEE13: &str = "scenarios/data/opendss/ieee13-published-taps.dss";

/// Oracle: the 13-node feeder's contents (41 nodes; 15 loads of 3466 kW;
/// three regulators at 1.0625, 1.05, 1.06875) counted from its script.
#[test]
fn feeder_opendss_prints_the_summary_and_every_node() {
    let o = gridpoll(&["feeder", "--opendss", IEEE13]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    for want in [
        "three-phase feeder 'ieee13nodeckt'",
        "buses 16, nodes 41 (phase a 13, b 13, c 15)",
        "regulator reg1 1-phase 1666 kVA",
        "taps 1 / 1.0625",
        "3 RegControls read, not run (Set ControlMode=OFF)",
        "loads 15: 3466.0 kW + 2102.0 kvar",
        "model 5 (constant |I|), delta: 1",
        "capacitor cap1 on 675: 3-phase wye 600 kvar at 4.16 kV",
        "skipped, no effect on the network: CalcVoltageBases",
        "power flow: converged",
        "lowest 611.3",
    ] {
        assert!(text.contains(want), "missing `{want}` in\n{text}");
    }
    let table: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("node "))
        .collect();
    assert_eq!(table.len(), 42, "header and 41 nodes");
    assert!(table[1].starts_with("sourcebus.1 "));
}

#[test]
fn feeder_opendss_json_has_the_documented_keys_and_repeats_byte_for_byte() {
    let a = gridpoll(&["feeder", "--opendss", IEEE13, "--json"]);
    assert!(a.status.success(), "{}", stderr(&a));
    let b = gridpoll(&["feeder", "--opendss", IEEE13, "--json"]);
    assert_eq!(a.stdout, b.stdout);
    let v: serde_json::Value = serde_json::from_slice(&a.stdout).unwrap();
    for key in [
        "file",
        "circuit",
        "files_read",
        "frequency_hz",
        "voltage_bases_kv",
        "buses",
        "nodes",
        "nodes_per_phase",
        "source",
        "lines",
        "switches",
        "transformers",
        "regulators",
        "taps_fixed",
        "control_mode",
        "capacitors",
        "loads",
        "opened",
        "disabled",
        "capacitors_out",
        "skipped",
        "power_flow",
        "node_voltages",
        "out",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["nodes"], 41);
    assert_eq!(v["node_voltages"].as_array().unwrap().len(), 41);
    assert_eq!(v["regulators"].as_array().unwrap().len(), 3);
    assert_eq!(v["regulators"][0]["taps"], serde_json::json!([1.0, 1.0625]));
    assert_eq!(v["regulators"][0]["regcontrols"][0]["vreg"], 122.0);
    assert_eq!(v["loads"]["count"], 15);
    assert_eq!(v["power_flow"]["converged"], true);
    let kw = v["power_flow"]["losses_kw"].as_f64().unwrap();
    assert!((kw - 110.4875).abs() < 1e-3, "{kw}");
}

/// Oracle: the scenario text `--out` writes (read back here) and the
/// feeder's counts in the OpenDSS script (41 nodes, 3 of them on the source
/// bus). The scenario names the script relative to itself; check reads it
/// and builds the three-phase model; run simulates it.
#[test]
fn out_writes_a_scenario_that_check_reads_and_run_simulates() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ieee13.toml");
    let out_s = out.to_str().unwrap();
    let o = gridpoll(&[
        "feeder",
        "--opendss",
        IEEE13,
        "--out",
        out_s,
        "--horizon",
        "48",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains("horizon = 48") && text.contains("[feeder]\nopendss = \""),
        "{text}"
    );
    assert!(text.contains("ieee13-published-taps.dss"));
    let o = gridpoll(&["check", out_s]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = stdout(&o);
    assert!(
        t.starts_with(&format!("{out_s}: valid scenario 'ieee13nodeckt'")),
        "{t}"
    );
    assert!(
        t.contains("state n = 38,") && t.contains("horizon K = 48"),
        "{t}"
    );
    assert!(t.contains("nodes 41"), "{t}");
    let o = gridpoll(&["check", out_s, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["three_phase"]["states"].as_array().unwrap().len(), 38);
    assert_eq!(v["three_phase"]["feeder"]["nodes"], 41);
    assert!(v["three_phase"]["feeder"].get("node_voltages").is_none());
    let o = gridpoll(&["run", out_s, "--scheduler", "greedy", "--runs", "4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // An existing --out is not overwritten without --force.
    let o = gridpoll(&["feeder", "--opendss", IEEE13, "--out", out_s]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn bad_scripts_and_flags_are_one_line_with_exit_2_and_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.dss");
    std::fs::write(
        &bad,
        "Clear\nNew Circuit.t bus1=s\nNew PVSystem.pv bus1=s\n",
    )
    .unwrap();
    let out = dir.path().join("x.toml");
    let o = gridpoll(&[
        "feeder",
        "--opendss",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    refused(
        &o,
        &format!(
            "gridpoll: feeder: {}:3: PVSystem.pv: generation is not modelled",
            bad.display()
        ),
    );
    assert!(!out.exists(), "nothing written");
    let o = gridpoll(&["feeder", "--opendss", "no/such/file.dss"]);
    refused(
        &o,
        "gridpoll: feeder: no/such/file.dss:1: cannot read `no/such/file.dss`",
    );
    let o = gridpoll(&["feeder", "--opendss", IEEE13, "--rho", "0.9"]);
    refused(&o, "gridpoll: feeder: --rho applies to --matpower");
    let o = gridpoll(&["feeder", "--opendss", IEEE13, "--matpower", "x.m"]);
    assert_eq!(o.status.code(), Some(2));
    // A scenario mixing the three-phase feeder with MATPOWER options.
    let sc = dir.path().join("s.toml");
    let script = common::root().join(IEEE13);
    std::fs::write(
        &sc,
        format!(
            "name = \"x\"\nhorizon = 4\n[feeder]\nopendss = {:?}\nder_buses = [3]\n",
            script.display().to_string()
        ),
    )
    .unwrap();
    let o = gridpoll(&["check", sc.to_str().unwrap()]);
    refused(
        &o,
        &format!(
            "{}: feeder.der_buses: a three-phase feeder names its DERs by node",
            sc.display()
        ),
    );
    // A DER or a meter on a phase its bus lacks is refused, naming the node.
    let with = |extra: &str| {
        std::fs::write(
            &sc,
            format!(
                "name = \"x\"\nhorizon = 4\n[feeder]\nopendss = {:?}\n{extra}",
                script.display().to_string()
            ),
        )
        .unwrap();
        gridpoll(&["check", sc.to_str().unwrap()])
    };
    let o = with("der_nodes = [\"675\", \"611.1\"]\n");
    refused(
        &o,
        &format!(
            "{}: feeder.der_nodes[1]: \"611.1\": bus 611 has no phase 1 (its phases: 3)",
            sc.display()
        ),
    );
    let o = with("[[feeder.meters]]\nstd = 0.005\nbuses = [\"632\", \"652.2\"]\n");
    refused(
        &o,
        &format!(
            "{}: feeder.meters[0].buses[1]: \"652.2\": bus 652 has no phase 2 (its phases: 1)",
            sc.display()
        ),
    );
    let o = with("der_nodes = [\"sourcebus.1\"]\n");
    refused(
        &o,
        &format!(
            "{}: feeder.der_nodes[0]: \"sourcebus.1\": bus sourcebus is the source bus",
            sc.display()
        ),
    );
    let o = with("pv_buses = [675]\n");
    refused(
        &o,
        &format!(
            "{}: feeder.pv_buses: a three-phase feeder names its PV by node",
            sc.display()
        ),
    );
    let o = with("profile = \"day.csv\"\n");
    refused(
        &o,
        &format!(
            "{}: feeder.profile: {}: cannot read",
            sc.display(),
            dir.path().join("day.csv").display()
        ),
    );
    std::fs::write(
        &sc,
        "name = \"x\"\nhorizon = 4\n[feeder]\nopendss = \"missing.dss\"\n",
    )
    .unwrap();
    let o = gridpoll(&["check", sc.to_str().unwrap()]);
    refused(&o, &format!("{}: feeder.opendss: ", sc.display()));
    assert!(
        stderr(&o).contains("missing.dss:1: cannot read"),
        "{}",
        stderr(&o)
    );
}
