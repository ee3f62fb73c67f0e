//! The Feeder tab of a recording, decoded with Rerun's own decoder: a small
//! feeder with two schedulers, then what a viewer reads back — the network
//! and markers once, one colour per bus at every step equal to the colour of
//! that step's deviation, the polled meters at exactly the slots the sequence
//! says, the Feeder tab in the blueprint — and refusals of bad layouts.

use std::collections::BTreeMap;
use std::fs;
use std::io::BufReader;
use std::path::Path;

use gridpoll::output::record::{
    deviation_color, tree_layout, FeederLayout, FeederSeries, RecordError, Recorder, RecordingMeta,
    Sink, VoltageBand,
};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

/// A 7-bus feeder: trunk 0–1–2–3, lateral 1–4–5, lateral 2–6.
fn layout() -> FeederLayout {
    FeederLayout {
        bus_names: ["1", "2", "3", "4", "5", "6", "7"]
            .map(String::from)
            .to_vec(),
        parent: vec![None, Some(0), Some(1), Some(2), Some(1), Some(4), Some(2)],
        state_of_bus: vec![None, Some(0), Some(1), Some(2), Some(3), Some(4), Some(5)],
        der_buses: vec![3, 5],
        meter_buses: vec![3, 5, 6],
        state_unit: "0.01 p.u.".into(),
        band: None,
        positions: None,
    }
}

fn meta() -> RecordingMeta {
    RecordingMeta {
        scenario_name: "feeder-test".into(),
        scenario_text: "name = \"feeder-test\"".into(),
        seed: 1,
        version: "test".into(),
        sensor_names: vec!["V4".into(), "V6".into(), "V7".into()],
    }
}

const K: usize = 5;

/// Deterministic trajectories: state i at step k is a different value for
/// every (scheduler, i, k), spanning negative and positive deviations.
fn trajectory(offset: f64) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let state = (0..=K)
        .map(|k| {
            (0..6)
                .map(|i| offset + (k as f64 - 2.0) * 0.7 + i as f64 * 0.3 - 1.0)
                .collect()
        })
        .collect();
    let est = (0..=K)
        .map(|k| {
            (0..6)
                .map(|i| offset - (k as f64) * 0.4 + i as f64 * 0.1)
                .collect()
        })
        .collect();
    (state, est)
}

#[derive(Default)]
struct Decoded {
    /// entity → (step, colours as packed RGBA), static data at step -1.
    colors: BTreeMap<String, Vec<(i64, Vec<u32>)>>,
    /// entity → (step, labels).
    labels: BTreeMap<String, Vec<(i64, Vec<String>)>>,
    /// entity → (step, number of positions).
    positions: BTreeMap<String, Vec<(i64, usize)>>,
    /// entity → (step, scalar values).
    scalars: BTreeMap<String, Vec<(i64, Vec<f64>)>>,
    blueprint_bytes: Vec<u8>,
    /// Every entity path with recording data (not the blueprint's).
    entities: std::collections::BTreeSet<String>,
    /// The tab names in the order the viewer shows them.
    tabs: Vec<String>,
}

fn decode(path: &Path) -> Decoded {
    let file = fs::File::open(path).expect("recording exists");
    let step = rerun::TimelineName::from_static_str("step");
    let color_id = rerun::Points2D::descriptor_colors().component;
    let label_id = rerun::Points2D::descriptor_labels().component;
    let pos_id = rerun::Points2D::descriptor_positions().component;
    let scalar_id = rerun::Scalars::descriptor_scalars().component;
    use rerun::external::re_sdk_types::blueprint::archetypes::ContainerBlueprint;
    let name_id = ContainerBlueprint::descriptor_display_name().component;
    let contents_id = ContainerBlueprint::descriptor_contents().component;
    let mut names: BTreeMap<String, String> = BTreeMap::new();
    let mut contents: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut out = Decoded::default();
    for msg in DecoderApp::decode_lazy(BufReader::new(file)) {
        let LogMsg::ArrowMsg(store, arrow) = msg.expect("the file decodes") else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(&arrow).expect("a valid chunk");
        if store.kind() == rerun::StoreKind::Blueprint {
            let path = chunk.entity_path().to_string();
            let path = path.trim_start_matches('/');
            for n in chunk.iter_slices::<String>(name_id) {
                if let Some(n) = n.first() {
                    names.insert(path.to_owned(), n.to_string());
                }
            }
            for c in chunk.iter_slices::<String>(contents_id) {
                contents.insert(
                    path.to_owned(),
                    c.iter()
                        .map(|p| p.trim_start_matches('/').to_owned())
                        .collect(),
                );
            }
            // The container and view names and the views' entity paths are
            // strings in the blueprint's columns; arrow's Debug prints them.
            for array in chunk.components().list_arrays() {
                out.blueprint_bytes
                    .extend(format!("{array:?}").into_bytes());
            }
            continue;
        }
        let entity = chunk
            .entity_path()
            .to_string()
            .trim_start_matches('/')
            .to_owned();
        if !entity.starts_with("__") {
            out.entities.insert(entity.clone());
        }
        if !entity.starts_with("feeder/") {
            continue;
        }
        let times: Vec<i64> = match chunk.timelines().get(&step) {
            Some(col) => col.times_raw().to_vec(),
            None => vec![-1; chunk.num_rows()],
        };
        for (t, vals) in times.iter().zip(chunk.iter_slices::<u32>(color_id)) {
            out.colors
                .entry(entity.clone())
                .or_default()
                .push((*t, vals.to_vec()));
        }
        for (t, vals) in times.iter().zip(chunk.iter_slices::<String>(label_id)) {
            out.labels
                .entry(entity.clone())
                .or_default()
                .push((*t, vals.iter().map(ToString::to_string).collect()));
        }
        for (t, vals) in times.iter().zip(chunk.iter_slices::<f64>(scalar_id)) {
            out.scalars
                .entry(entity.clone())
                .or_default()
                .push((*t, vals.to_vec()));
        }
        if chunk.components().get_array(pos_id).is_some() {
            for (t, n) in times.iter().zip(chunk.iter_component_offsets(pos_id)) {
                out.positions
                    .entry(entity.clone())
                    .or_default()
                    .push((*t, n.len));
            }
        }
    }
    // The tabs container is the one holding the Scenario tab.
    let named = |p: &String| names.get(p).cloned().unwrap_or_default();
    if let Some(children) = contents
        .values()
        .find(|c| c.iter().any(|p| named(p) == "Scenario"))
    {
        out.tabs = children.iter().map(named).collect();
    }
    out
}

fn rgba([r, g, b]: [u8; 3]) -> u32 {
    u32::from_be_bytes([r, g, b, 255])
}

/// The legend's colour scale written from its published definition, not from
/// the recorder: ColorBrewer's 5-class RdBu (#2166ac #67a9cf #f7f7f7 #ef8a62
/// #b2182b, blue = low), the class centres at −scale, −scale/2, 0, scale/2,
/// scale, straight lines between them in RGB, clamped outside ±scale.
fn rdbu(v: f64, scale: f64) -> [u8; 3] {
    let hex = ["2166ac", "67a9cf", "f7f7f7", "ef8a62", "b2182b"];
    let rgb = |h: &str| -> [f64; 3] {
        [0, 2, 4].map(|o| f64::from(u8::from_str_radix(&h[o..o + 2], 16).unwrap()))
    };
    let at = [-scale, -scale / 2.0, 0.0, scale / 2.0, scale];
    let v = v.clamp(-scale, scale);
    let j = (0..4).find(|&j| v <= at[j + 1]).unwrap_or(3);
    let f = (v - at[j]) / (at[j + 1] - at[j]);
    let (a, b) = (rgb(hex[j]), rgb(hex[j + 1]));
    [0, 1, 2].map(|c| (a[c] + f * (b[c] - a[c])).round() as u8)
}

#[test]
fn the_colour_scale_is_colorbrewer_rdbu() {
    // The class colours themselves, and the oracle against the recorder on a grid.
    assert_eq!(rdbu(-2.0, 2.0), [0x21, 0x66, 0xac]);
    assert_eq!(rdbu(0.0, 2.0), [0xf7, 0xf7, 0xf7]);
    assert_eq!(rdbu(5.0, 2.0), [0xb2, 0x18, 0x2b]);
    assert_eq!(rdbu(1.0, 2.0), [0xef, 0x8a, 0x62]);
    // A grid off the points where a channel is a rounding tie (x.5), where the two
    // formulas may round apart by floating-point noise alone.
    for k in -25..=25 {
        let v = f64::from(k) * 0.0937;
        assert_eq!(deviation_color(v, 2.0), rdbu(v, 2.0), "v = {v}");
    }
}

#[test]
fn feeder_tab_decodes_to_what_was_logged() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("feeder.rrd");
    let l = layout();
    let (s_a, e_a) = trajectory(0.0);
    let (s_b, e_b) = trajectory(1.5);
    let seq_a: Vec<Vec<usize>> = vec![vec![0], vec![1], vec![2], vec![0], vec![1]];
    let seq_b: Vec<Vec<usize>> = vec![vec![2], vec![2], vec![0], vec![1], vec![2]];
    let series = [
        FeederSeries {
            name: "round-robin",
            sequence: &seq_a,
            state: &s_a,
            estimate: &e_a,
            setpoint: &[],
        },
        FeederSeries {
            name: "greedy",
            sequence: &seq_b,
            state: &s_b,
            estimate: &e_b,
            setpoint: &[],
        },
    ];
    let mut rec = Recorder::open(Sink::File(path.clone()), false, &meta()).expect("open");
    rec.log_feeder(&l, &series).expect("log feeder");
    rec.finish().expect("finish");
    let d = decode(&path);

    // One colour scale over every trajectory of the recording.
    let scale = [&s_a, &e_a, &s_b, &e_b]
        .iter()
        .flat_map(|t| t.iter().flatten())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for s in &series {
        for (what, values) in [("true", s.state), ("estimate", s.estimate)] {
            let entity = format!("feeder/{}/{what}", s.name);
            let mut steps: Vec<(i64, Vec<u32>)> = d.colors[&entity]
                .iter()
                .filter(|(t, _)| *t >= 0)
                .cloned()
                .collect();
            steps.sort_by_key(|(t, _)| *t);
            assert_eq!(steps.len(), K + 1, "{entity}: a colour set for k = 0..K");
            for (k, (t, colors)) in steps.iter().enumerate() {
                assert_eq!(*t, k as i64);
                let want: Vec<u32> = l
                    .state_of_bus
                    .iter()
                    .map(|i| rgba(rdbu(i.map_or(0.0, |i| values[k][i]), scale)))
                    .collect();
                assert_eq!(colors, &want, "{entity} at step {k}");
            }
            // Positions are static: one set of 7 buses.
            assert_eq!(d.positions[&entity], vec![(-1, 7)], "{entity}");
        }
        // The polled meters: at step k exactly the sensors of slot k.
        let entity = format!("feeder/{}/polled", s.name);
        let mut polled: Vec<(i64, Vec<String>)> = d.labels[&entity].clone();
        polled.sort_by_key(|(t, _)| *t);
        let want: Vec<(i64, Vec<String>)> = s
            .sequence
            .iter()
            .enumerate()
            .map(|(k, sel)| {
                let names = sel
                    .iter()
                    .map(|&i| format!("{} reports", meta().sensor_names[i]))
                    .collect();
                (k as i64 + 1, names)
            })
            .collect();
        assert_eq!(polled, want, "{entity}");
    }
    // Network and markers, once and static.
    assert_eq!(d.positions["feeder/meters"], vec![(-1, 3)]);
    assert_eq!(
        d.labels["feeder/meters/names"],
        vec![(-1, vec!["V4".to_string(), "V6".into(), "V7".into()])]
    );
    assert_eq!(
        d.labels["feeder/substation"],
        vec![(-1, vec!["substation 1".to_string()])]
    );
    // The blueprint has the Feeder tab with a true and an estimate view per scheduler.
    let bp = String::from_utf8_lossy(&d.blueprint_bytes);
    assert!(bp.contains("Feeder"), "no Feeder tab in the blueprint");
    for name in ["round-robin", "greedy"] {
        assert!(
            bp.contains(&format!("/feeder/{name}/true")),
            "{name}: true view"
        );
        assert!(
            bp.contains(&format!("/feeder/{name}/estimate")),
            "{name}: estimate view"
        );
    }
}

#[test]
fn the_layout_puts_the_heaviest_branch_on_the_trunk() {
    let pos = tree_layout(&layout().parent).expect("a tree");
    // Trunk 1–2–3–4 (bus 3 has the 2-bus lateral 3–7, bus 2 the 2-bus lateral 2–5–6
    // and the 3-bus continuation 3…): row 0.
    for b in [0, 1, 2, 3] {
        assert_eq!(pos[b][1], 0.0, "bus {}", b + 1);
    }
    for b in [4, 5, 6] {
        assert!(pos[b][1] > 0.0, "bus {} is on a lateral", b + 1);
    }
    assert_eq!(pos[4][1], pos[5][1], "the lateral 5–6 is one row");
}

#[test]
fn bad_layouts_and_series_are_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (s, e) = trajectory(0.0);
    let seq = vec![vec![0]; K];
    let ok = FeederSeries {
        name: "x",
        sequence: &seq,
        state: &s,
        estimate: &e,
        setpoint: &[],
    };
    let cases: Vec<(FeederLayout, &str)> = vec![
        (
            FeederLayout {
                parent: vec![None; 7],
                ..layout()
            },
            "exactly one",
        ),
        (
            FeederLayout {
                meter_buses: vec![3, 5, 60],
                ..layout()
            },
            "meter at bus index 60",
        ),
        (
            FeederLayout {
                state_of_bus: vec![None, Some(0), Some(1), Some(2), Some(3), Some(4), Some(9)],
                ..layout()
            },
            "state index 9",
        ),
        (
            FeederLayout {
                positions: Some(vec![[0.0, 0.0]; 6]),
                ..layout()
            },
            "6 positions for 7 buses",
        ),
        (
            FeederLayout {
                positions: Some(vec![
                    [0.0, 0.0],
                    [1.0, f32::NAN],
                    [0.0, 0.0],
                    [0.0, 0.0],
                    [0.0, 0.0],
                    [0.0, 0.0],
                    [0.0, 0.0],
                ]),
                ..layout()
            },
            "bus index 1 has no finite position",
        ),
    ];
    for (i, (bad, needle)) in cases.into_iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.rrd"));
        let mut rec = Recorder::open(Sink::File(path.clone()), false, &meta()).expect("open");
        let err = rec.log_feeder(&bad, &[ok]).expect_err("must be refused");
        assert!(matches!(err, RecordError::InvalidInput { .. }), "{err}");
        assert!(err.to_string().contains(needle), "{err}");
    }
    let short = &s[..K];
    let path = dir.path().join("short.rrd");
    let mut rec = Recorder::open(Sink::File(path), false, &meta()).expect("open");
    let err = rec
        .log_feeder(&layout(), &[FeederSeries { state: short, ..ok }])
        .expect_err("K states for K slots must be refused");
    assert!(err.to_string().contains("need K + 1"), "{err}");
}

/// A committed feeder scenario maps onto the Feeder tab consistently with its
/// own model: every meter's bus is the state its measurement row reads, and
/// every DER's bus is where its B column (the reactance sensitivities X_{·j})
/// peaks, since X_jj is the largest entry of column j on a radial feeder.
#[test]
fn a_feeder_scenario_maps_onto_the_tab_consistently_with_its_model() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/case33bw.toml");
    let s = gridpoll::scenario::Scenario::load(Path::new(root)).expect("case33bw loads");
    let info = s
        .feeder
        .as_ref()
        .expect("a [feeder] scenario keeps its network");
    let l = info.recording_layout();
    let n = s.model.a.nrows();
    assert_eq!(l.bus_names.len(), n + 1, "the slack has no state");
    assert!(tree_layout(&l.parent).is_ok(), "a radial tree");
    assert_eq!(l.state_of_bus.iter().flatten().count(), n);
    assert_eq!(l.meter_buses.len(), s.model.sensors.len());
    for (i, (sensor, &bus)) in s.model.sensors.iter().zip(&l.meter_buses).enumerate() {
        let state = l.state_of_bus[bus].expect("meters are not at the slack");
        let row = sensor.h.row(0);
        let (argmax, _) =
            row.iter().enumerate().fold(
                (0, 0.0),
                |m, (j, v)| if v.abs() > m.1 { (j, v.abs()) } else { m },
            );
        assert_eq!(
            argmax,
            state,
            "sensor {} ({}) reads bus {}",
            i + 1,
            sensor.name,
            l.bus_names[bus]
        );
    }
    assert_eq!(l.der_buses.len(), s.model.b.ncols());
    for (j, &bus) in l.der_buses.iter().enumerate() {
        let col = s.model.b.column(j);
        let argmax = col.iamax();
        assert_eq!(
            Some(argmax),
            l.state_of_bus[bus],
            "DER {} at bus {}",
            j + 1,
            l.bus_names[bus]
        );
    }
}

/// Oracle: the 13-node feeder's coordinates file, read here. Its Feeder tab
/// draws every node where the file places its bus: one scale for x and y
/// (y flipped: the file's y is up, the view's down), the phases of a bus on
/// one row in phase order, equally spaced with room between the dots, and
/// the source bus at its own coordinates.
#[test]
fn a_three_phase_feeder_is_drawn_at_its_scripts_bus_coordinates() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/ieee13.toml");
    let s = gridpoll::scenario::Scenario::load(Path::new(root)).expect("ieee13 loads");
    let l = s.phased.as_ref().expect("three-phase").recording_layout();
    let pos = l
        .positions
        .clone()
        .expect("drawn at the file's coordinates");
    assert_eq!(pos.len(), l.bus_names.len());
    let xy_file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/data/opendss/IEEETestCases/13Bus/IEEE13Node_BusXY.csv"
    );
    let file: BTreeMap<String, [f64; 2]> = fs::read_to_string(xy_file)
        .unwrap()
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').map(str::trim).collect();
            (f.len() == 3).then(|| {
                (
                    f[0].to_lowercase(),
                    [f[1].parse().unwrap(), f[2].parse().unwrap()],
                )
            })
        })
        .collect();
    // Vertex 0 is the source bus; the others are named `bus.phase`.
    let node = |v: usize| -> (String, f64) {
        match l.bus_names[v].rsplit_once('.') {
            Some((b, p)) if v > 0 => (b.to_lowercase(), p.parse().unwrap()),
            _ => (l.bus_names[v].to_lowercase(), 2.0),
        }
    };
    let at = |bus: &str, phase: f64| {
        (0..pos.len())
            .find(|&v| node(v) == (bus.to_string(), phase))
            .unwrap_or_else(|| panic!("no vertex {bus}.{phase}"))
    };
    let (p1, p2, p3) = (
        pos[at("632", 1.0)],
        pos[at("632", 2.0)],
        pos[at("632", 3.0)],
    );
    let spacing = p2[0] - p1[0];
    assert!(spacing > 0.56, "the dots (radius 0.28) overlap: {spacing}");
    assert!((p3[0] - p2[0] - spacing).abs() < 1e-4 && p1[1] == p2[1] && p2[1] == p3[1]);
    // The drawn centre of each bus against the file: x' = a x + c, y' = −a y + d.
    let centre = |v: usize| {
        let (_, phase) = node(v);
        let phase = if v == 0 { 2.0 } else { phase };
        [
            f64::from(pos[v][0]) - (phase - 2.0) * f64::from(spacing),
            f64::from(pos[v][1]),
        ]
    };
    let (v632, v611) = (at("632", 2.0), at("611", 3.0));
    let (f632, f611) = (file["632"], file["611"]);
    let a = (centre(v632)[0] - centre(v611)[0]) / (f632[0] - f611[0]);
    assert!(a > 0.0);
    let c = centre(v632)[0] - a * f632[0];
    let d = centre(v632)[1] + a * f632[1];
    let mut checked = 0;
    for v in 0..pos.len() {
        let (bus, _) = node(v);
        let Some(f) = file.get(&bus) else { continue };
        let [x, y] = centre(v);
        assert!(
            (x - (a * f[0] + c)).abs() < 1e-3 && (y - (-a * f[1] + d)).abs() < 1e-3,
            "{}: drawn at ({x}, {y}), the file's ({}, {}) maps to ({}, {})",
            l.bus_names[v],
            f[0],
            f[1],
            a * f[0] + c,
            -a * f[1] + d
        );
        checked += 1;
    }
    assert_eq!(checked, pos.len(), "every bus of IEEE 13 is in its file");
}

/// `compare --record` on a scenario that names its feeder draws the Feeder
/// tab with every compared scheduler's episode; a scenario given as matrices
/// (no network) records no feeder entity and no Feeder tab.
#[test]
fn compare_records_the_feeder_tab_for_feeder_scenarios_only() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let run = |scenario: &str, out: &Path| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_gridpoll"))
            .args(["compare", scenario, "--runs", "3", "--quiet", "--record"])
            .arg(out)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("the binary runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        decode(out)
    };
    let feeder = run("scenarios/case33bw.toml", &dir.path().join("f.rrd"));
    assert_eq!(
        feeder.positions["feeder/meters"],
        vec![(-1, 8)],
        "the eight meters, static"
    );
    let scheds: Vec<&str> = feeder
        .colors
        .keys()
        .filter_map(|e| e.strip_prefix("feeder/")?.strip_suffix("/true"))
        .collect();
    // The scenario's three schedules and, on a feeder, the two reference
    // rows a comparison shows by default.
    assert_eq!(
        scheds.len(),
        5,
        "round-robin, greedy, sliding, uncontrolled, all-meters: {scheds:?}"
    );
    for s in scheds {
        let steps = &feeder.colors[&format!("feeder/{s}/true")];
        assert_eq!(steps.len(), 97, "{s}: one colouring per step 0..K");
        assert!(
            steps.iter().all(|(_, c)| c.len() == 33),
            "{s}: every bus coloured"
        );
        assert!(
            feeder.colors.contains_key(&format!("feeder/{s}/estimate")),
            "{s}"
        );
    }
    assert!(String::from_utf8_lossy(&feeder.blueprint_bytes).contains("Feeder"));
    // On the AC truth the tab shows the AC episode: same shape, other colours.
    let ac = run("scenarios/case33bw_ac.toml", &dir.path().join("ac.rrd"));
    for (e, steps) in &feeder.colors {
        if e.ends_with("/true") {
            let on_ac = &ac.colors[e];
            assert_eq!(on_ac.len(), steps.len(), "{e}");
            assert_ne!(
                on_ac, steps,
                "{e}: the AC truth's voltages are not the linear ones"
            );
        }
    }
    let plain = run("scenarios/paper.toml", &dir.path().join("p.rrd"));
    assert!(plain
        .colors
        .keys()
        .chain(plain.positions.keys())
        .all(|e| !e.starts_with("feeder/")));
    assert!(!String::from_utf8_lossy(&plain.blueprint_bytes).contains("Feeder"));
}

/// Oracle: the IEEE 123-node script's node count (278 nodes, three on the
/// source bus) and the shipped scenario's DERs and meters, against what a
/// viewer decodes from the recording of a comparison on the three-phase
/// feeder: one vertex per node plus the source bus, every node coloured at
/// every step, the scenario's DERs and meters marked, the Feeder tab laid
/// out — within a third of 10 MB for two of the six rows the shipped
/// comparison has, and 400 entity paths.
#[test]
fn a_three_phase_comparison_records_every_node_within_its_budget() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let out = dir.path().join("ieee123.rrd");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "compare",
            "scenarios/ieee123.toml",
            "--schedulers",
            "round-robin,greedy",
            "--runs",
            "10",
            "--quiet",
            "--record",
        ])
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the binary runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The budget is 10 MB for the shipped comparison's six rows: a third of it
    // for two.
    let bytes = fs::metadata(&out).unwrap().len();
    assert!(bytes <= (10 << 20) / 3, "{bytes} bytes for two rows");
    let d = decode(&out);
    eprintln!("{bytes} bytes, {} entity paths", d.entities.len());
    assert!(d.entities.len() <= 400, "{} entity paths", d.entities.len());
    assert!(d.tabs.iter().any(|t| t == "Feeder"), "tabs {:?}", d.tabs);
    assert_eq!(d.positions["feeder/meters"], vec![(-1, 12 + 46)]);
    let rows: Vec<&String> = d.colors.keys().filter(|e| e.ends_with("/true")).collect();
    assert_eq!(rows.len(), 2, "round-robin and greedy: {rows:?}");
    for e in rows {
        let steps = &d.colors[e];
        assert_eq!(steps.len(), 97, "{e}: a colouring per step 0..K");
        assert!(
            steps.iter().all(|(_, c)| c.len() == 278 - 3 + 1),
            "{e}: every node and the source bus coloured"
        );
    }
}

/// With the bus voltages known ([`VoltageBand`]) the tab draws, per slot of
/// each run, the extreme bus voltages, the buses outside the band and the
/// reactive energy so far: here recomputed from the logged trajectories by
/// hand, on voltages placed on both sides of the band.
#[test]
fn the_band_curves_are_the_voltages_and_set_points_that_were_logged() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("band.rrd");
    let band = VoltageBand {
        v_op_pu: vec![1.0, 0.99, 0.98, 0.97, 0.96, 0.955],
        unit_pu: 0.02,
        range_pu: (0.95, 1.05),
        step_mvarh: Some(0.25),
    };
    let l = FeederLayout {
        band: Some(band.clone()),
        ..layout()
    };
    let (s_a, e_a) = trajectory(0.0);
    let (s_b, e_b) = trajectory(1.5);
    let seq: Vec<Vec<usize>> = (0..K).map(|k| vec![k % 3]).collect();
    let set_a: Vec<Vec<f64>> = (1..=K).map(|k| vec![k as f64, -0.5]).collect();
    let set_b: Vec<Vec<f64>> = (1..=K).map(|k| vec![-(k as f64) * 0.3, 2.0]).collect();
    let series = [
        FeederSeries {
            name: "round-robin",
            sequence: &seq,
            state: &s_a,
            estimate: &e_a,
            setpoint: &set_a,
        },
        FeederSeries {
            name: "greedy",
            sequence: &seq,
            state: &s_b,
            estimate: &e_b,
            setpoint: &set_b,
        },
    ];
    let mut rec = Recorder::open(Sink::File(path.clone()), false, &meta()).expect("open");
    rec.log_feeder(&l, &series).expect("log feeder");
    rec.finish().expect("finish");
    let d = decode(&path);
    let mut outside_seen = 0;
    for (s, states, set) in [("round-robin", &s_a, &set_a), ("greedy", &s_b, &set_b)] {
        let extremes = &d.scalars[&format!("feeder/{s}/extremes")];
        let outside = &d.scalars[&format!("feeder/{s}/outside")];
        let reactive = &d.scalars[&format!("feeder/{s}/reactive")];
        assert_eq!(extremes.len(), K, "{s}: slots 1..K");
        let mut energy = 0.0;
        for k in 1..=K {
            let v: Vec<f64> = states[k]
                .iter()
                .zip(&band.v_op_pu)
                .map(|(x, v0)| v0 + 0.02 * x)
                .collect();
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let out = v.iter().filter(|&&x| !(0.95..=1.05).contains(&x)).count();
            outside_seen += out;
            let (step, e) = &extremes[k - 1];
            assert_eq!(*step, k as i64);
            assert!(
                (e[0] - lo).abs() < 1e-12 && (e[1] - hi).abs() < 1e-12,
                "{s} k={k}"
            );
            assert_eq!(outside[k - 1].1, vec![out as f64], "{s} k={k}");
            energy += set[k - 1].iter().map(|c| c.abs()).sum::<f64>() * 0.25;
            assert!((reactive[k - 1].1[0] - energy).abs() < 1e-12, "{s} k={k}");
        }
    }
    assert!(
        outside_seen > 0,
        "the test's voltages leave the band somewhere"
    );
    assert_eq!(d.scalars["feeder/range_a"][0].1, vec![0.95, 1.05]);
    let bp = String::from_utf8_lossy(&d.blueprint_bytes);
    assert!(bp.contains("/feeder/greedy/outside") && bp.contains("/feeder/round-robin/reactive"));

    // Without a slot length there is no energy, and a band of the wrong size
    // or set-points of the wrong length are refused.
    let no_day = FeederLayout {
        band: Some(VoltageBand {
            step_mvarh: None,
            ..band.clone()
        }),
        ..layout()
    };
    let path = dir.path().join("no-day.rrd");
    let mut rec = Recorder::open(Sink::File(path.clone()), false, &meta()).expect("open");
    rec.log_feeder(&no_day, &series).expect("log feeder");
    rec.finish().expect("finish");
    let d = decode(&path);
    assert!(d.scalars.contains_key("feeder/greedy/outside"));
    assert!(!d.scalars.keys().any(|e| e.ends_with("/reactive")));
    let short_band = FeederLayout {
        band: Some(VoltageBand {
            v_op_pu: vec![1.0; 5],
            ..band.clone()
        }),
        ..layout()
    };
    let mut rec =
        Recorder::open(Sink::File(dir.path().join("x.rrd")), false, &meta()).expect("open");
    let err = rec
        .log_feeder(&short_band, &series)
        .expect_err("5 voltages for 6 states");
    assert!(
        err.to_string().contains("5 operating-point voltages"),
        "{err}"
    );
    let mut rec =
        Recorder::open(Sink::File(dir.path().join("y.rrd")), false, &meta()).expect("open");
    let bad = FeederSeries {
        setpoint: &set_a[..2],
        ..series[0]
    };
    let err = rec
        .log_feeder(&l, &[bad])
        .expect_err("2 set-points for 5 slots");
    assert!(err.to_string().contains("2 set-points"), "{err}");
}

/// Over a day, the Feeder tab's curves of run 1 add up to what `compare`'s
/// JSON counts over its runs when there is one run: the recorder reads the
/// episode it was given, the closed loop counts inside its slots, so this
/// ties the two paths together (on the AC truth of case33bw's day).
#[test]
fn a_day_recording_counts_what_the_comparison_counts() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let rrd = dir.path().join("day.rrd");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_gridpoll"))
        .args([
            "compare",
            "scenarios/case33bw_day.toml",
            "--runs",
            "1",
            "--quiet",
            "--no-timing",
            "--format",
            "json",
            "--open-tab",
            "feeder",
            "--record",
        ])
        .arg(&rrd)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the binary runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(json["truth"]["truth"], "ac");
    let d = decode(&rrd);
    let rows = json["truth"]["schedulers"].as_array().expect("rows");
    assert_eq!(rows.len(), 5, "three schedules and the two reference rows");
    for row in rows {
        let name = row["scheduler"].as_str().expect("a name");
        let day = &row["day"]["truth"];
        let outside: f64 = d.scalars[&format!("feeder/{name}/outside")]
            .iter()
            .map(|(_, v)| v[0])
            .sum();
        assert_eq!(outside, day["outside_range_a"].as_f64().unwrap(), "{name}");
        let ext = &d.scalars[&format!("feeder/{name}/extremes")];
        assert_eq!(ext.len(), 96, "{name}");
        let lo = ext.iter().map(|(_, v)| v[0]).fold(f64::INFINITY, f64::min);
        let hi = ext
            .iter()
            .map(|(_, v)| v[1])
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            (lo - day["v_min_pu"].as_f64().unwrap()).abs() < 1e-12,
            "{name}"
        );
        assert!(
            (hi - day["v_max_pu"].as_f64().unwrap()).abs() < 1e-12,
            "{name}"
        );
        let energy = d.scalars[&format!("feeder/{name}/reactive")]
            .last()
            .expect("slots")
            .1[0];
        let want = day["reactive_mvarh_per_run"].as_f64().unwrap();
        assert!(
            (energy - want).abs() <= 1e-9 * want.max(1.0),
            "{name}: {energy} vs {want}"
        );
    }
    // The tab asked for comes first, where the viewer opens; the others
    // keep their order.
    assert_eq!(
        d.tabs,
        [
            "Feeder",
            "Compare",
            "Estimation",
            "Monte Carlo",
            "Details",
            "Scenario"
        ],
    );
    assert!(
        d.tabs
            .iter()
            .all(|t| gridpoll::output::record::TAB_NAMES.contains(&t.as_str())),
        "every tab is one the command line accepts"
    );
}
