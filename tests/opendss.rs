//! The OpenDSS reader: the shipped IEEE scripts read with the element
//! counts a plain scan of their text gives, the taps their edits and RPN set,
//! each construct of the language the files use, and every refusal as one
//! line naming the file, the line and the element.

mod common;

use gridpoll::feeder::opendss::{
    network, parse_script, read_script, DssCircuit, DssError, DssSource, Units,
};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

struct Mem(HashMap<PathBuf, String>);

impl DssSource for Mem {
    fn read(&self, path: &Path) -> Result<String, String> {
        self.0
            .get(path)
            .cloned()
            .ok_or_else(|| "no such file".into())
    }
}

/// Runs `main.dss` among `files` (path, text) held in memory.
fn read(files: &[(&str, &str)]) -> Result<DssCircuit, DssError> {
    let src = Mem(files
        .iter()
        .map(|(p, t)| (PathBuf::from(p), t.to_string()))
        .collect());
    parse_script(Path::new("main.dss"), &src)
}

/// The error of `main.dss` (reading, or importing what it reads).
fn refusal(text: &str) -> String {
    match read(&[("main.dss", text)]) {
        Err(e) => e.to_string(),
        Ok(c) => match network(&c) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("accepted:\n{text}"),
        },
    }
}

const HEAD: &str = "Clear\nNew Circuit.t basekv=12.47 bus1=s\n";

fn shipped(rel: &str) -> PathBuf {
    common::root().join("scenarios/data/opendss").join(rel)
}

/// `New <class>.` definitions in files, counted by a plain scan of the text
/// (comments and the continuation lines skipped): the oracle for what the
/// reader keeps.
fn count_new(files: &[&str], class: &str) -> usize {
    let mut n = 0;
    let mut in_block = false;
    for f in files {
        let text = std::fs::read_to_string(shipped(f)).unwrap();
        for line in text.lines() {
            let t = line.trim().to_ascii_lowercase();
            if t.starts_with("/*") {
                in_block = true;
            }
            if in_block {
                if t.contains("*/") {
                    in_block = false;
                }
                continue;
            }
            if t.starts_with(&format!("new {class}."))
                || t.starts_with(&format!("new object={class}."))
            {
                n += 1;
            }
        }
    }
    n
}

/// Oracle: the counts of definitions in the files themselves.
#[test]
fn shipped_scripts_read_with_the_elements_their_text_defines() {
    let c = read_script(&shipped("ieee13-published-taps.dss")).unwrap();
    let files = ["IEEETestCases/13Bus/IEEE13Nodeckt.dss"];
    assert_eq!(c.lines.len(), count_new(&files, "line"));
    assert_eq!(c.loads.len(), count_new(&files, "load"));
    assert_eq!(c.capacitors.len(), count_new(&files, "capacitor"));
    assert_eq!(c.transformers.len(), count_new(&files, "transformer"));
    assert_eq!(c.regcontrols.len(), count_new(&files, "regcontrol"));
    assert_eq!(
        c.linecodes,
        count_new(&files, "linecode") + count_new(&["IEEETestCases/IEEELineCodes.DSS"], "linecode")
    );
    assert_eq!(c.voltage_bases_kv, vec![115.0, 4.16, 0.48]);
    assert_eq!(c.control_mode.as_deref(), Some("OFF"));
    assert_eq!(c.files.len(), 4, "{:?}", c.files);

    // The 123-node run script compiles its master twice, the second time
    // after `Clear`: one master's worth of elements remains.
    let c = read_script(&shipped("IEEETestCases/123Bus/Run_IEEE123Bus.DSS")).unwrap();
    let master = [
        "IEEETestCases/123Bus/IEEE123Master.dss",
        "IEEETestCases/123Bus/IEEE123Regulators.DSS",
        "IEEETestCases/123Bus/IEEE123Loads.DSS",
    ];
    assert_eq!(c.lines.len(), count_new(&master, "line"));
    assert_eq!(c.loads.len(), count_new(&master, "load"));
    assert_eq!(c.transformers.len(), count_new(&master, "transformer"));
    assert_eq!(c.regcontrols.len(), count_new(&master, "regcontrol"));
    assert_eq!(c.capacitors.len(), count_new(&master, "capacitor"));
    for rel in [
        "IEEETestCases/34Bus/Run_IEEE34Mod1.dss",
        "IEEETestCases/34Bus/Run_IEEE34Mod2.dss",
        "IEEETestCases/37Bus/ieee37.dss",
    ] {
        let c = read_script(&shipped(rel)).unwrap();
        assert!(!c.lines.is_empty() && !c.loads.is_empty(), "{rel}");
    }
}

/// Oracle: the taps the scripts write, worked by hand — the 123-node
/// script's `Tap=(0.00625 N * 1 +)` is `1 + N/160`, the 13-node
/// alternate solution's `Taps=[1.0 t]`.
#[test]
fn regulator_taps_are_the_scripts_edits() {
    let c = read_script(&shipped("IEEETestCases/123Bus/Run_IEEE123Bus.DSS")).unwrap();
    for (name, steps) in [
        ("reg1a", 7.0),
        ("reg2a", -1.0),
        ("reg3a", 0.0),
        ("reg3c", -1.0),
        ("reg4a", 8.0),
        ("reg4b", 1.0),
        ("reg4c", 5.0),
    ] {
        let t = c.transformers.iter().find(|t| t.name == name).unwrap();
        assert_eq!(t.windings[1].tap, 1.0 + steps * 0.00625, "{name}");
        assert_eq!(t.windings[0].tap, 1.0, "{name}");
    }
    let c = read_script(&shipped("ieee13-published-taps.dss")).unwrap();
    let taps: Vec<f64> = ["reg1", "reg2", "reg3"]
        .iter()
        .map(|n| {
            c.transformers
                .iter()
                .find(|t| t.name == *n)
                .unwrap()
                .windings[1]
                .tap
        })
        .collect();
    assert_eq!(taps, vec![1.0625, 1.05, 1.06875]);
}

/// Oracle: each construct's meaning written out by hand.
#[test]
fn the_language_constructs_the_files_use() {
    let main = "Clear\n\
        /* a block comment\n   spanning lines */\n\
        New Circuit.t basekv=12.47 bus1=s ! trailing\n\
        // a whole-line comment\n\
        Redirect sub/codes.dss\n\
        New Line.a bus1=s bus2=b lineCode=mi3 length=2640 units=ft\n\
        New Line.b b c\n\
        ~ linecode=mi3 length=(1 2 /) units=mi\n\
        New Load.x bus=c.1 phases=1 kv=7.2 kw=(100 2 *) kvar=50\n\
        New Load.y like=x bus1=c.2\n\
        Load.y.kw=30 kvar=10\n\
        New Transformer.t phases=1 buses=[c.3 d.3] kvs=\"7.2 7.2\" kvas=(500, 500) \
        %Rs=[0.5 0.5] xhl=2 taps=[1 1.025]\n\
        Transformer.t.wdg=2 tap=(0.00625 2 * 1 +)\n\
        New EnergyMeter.m Line.a 1\n\
        ~ option=x\n\
        Set VoltageBases=\"12.47\" maxiterations=50\n\
        Solve\n";
    let codes = "New Linecode.MI3 nphases=3 units=mi\n\
                 ~ rmatrix=[0.3 | 0.1 0.3 | 0.1 0.1 0.3] xmatrix=(0.9 | 0.4 0.9 | 0.4 0.4 0.9)\n\
                 ~ cmatrix=[10 | -2 10 | -2 -2 10]\n";
    let c = read(&[("main.dss", main), ("sub/codes.dss", codes)]).unwrap();
    assert_eq!(c.files, vec!["main.dss", "sub/codes.dss"]);
    let a = &c.lines[0];
    assert_eq!((a.bus1.name.as_str(), a.bus2.name.as_str()), ("s", "b"));
    assert_eq!(a.length_units, Units::Ft);
    // 2640 ft of a per-mile code is half a mile.
    let (r, x, cap) = a.totals();
    assert!((r[0] - 0.15).abs() < 1e-12 && (x[1] - 0.2).abs() < 1e-12);
    assert!((cap[0] - 5e-9).abs() < 1e-20 && (cap[1] + 1e-9).abs() < 1e-20);
    // Positional bus1, bus2; `~` continues; RPN length; units=mi.
    let b = &c.lines[1];
    assert_eq!((b.bus1.name.as_str(), b.bus2.name.as_str()), ("b", "c"));
    assert!((b.totals().0[0] - 0.15).abs() < 1e-12);
    // `bus` abbreviates bus1; `like` copies, the edit changes.
    let x = &c.loads[0];
    assert_eq!(x.bus1.nodes, vec![1]);
    assert_eq!(x.kw_kvar(), (200.0, 50.0));
    let y = &c.loads[1];
    assert_eq!(
        (y.bus1.nodes.clone(), y.kw_kvar(), y.kv),
        (vec![2], (30.0, 10.0), 7.2)
    );
    // Arrays in every quote style; `Class.name.prop=`; wdg then tap.
    let t = &c.transformers[0];
    assert_eq!(t.windings[1].bus.to_string(), "d.3");
    assert_eq!((t.windings[0].kv, t.windings[1].kva), (7.2, 500.0));
    assert_eq!(t.windings[1].tap, 1.0125);
    assert_eq!(t.windings[0].r_pct, 0.5);
    // Skipped: the meter (and its continuation), Set maxiterations, Solve.
    let what: Vec<&str> = c.skipped.iter().map(|s| s.what.as_str()).collect();
    assert_eq!(
        what,
        vec![
            "New EnergyMeter",
            "New EnergyMeter",
            "Set maxiterations",
            "Solve"
        ]
    );
    assert_eq!(c.skipped[3].at.to_string(), "main.dss:18");
    assert_eq!(c.voltage_bases_kv, vec![12.47]);
}

/// Oracle: OpenDSS's documented rule — `Compile` moves the directory later
/// relative paths start from, `Redirect` returns to the caller's.
#[test]
fn compile_moves_the_directory_and_redirect_does_not() {
    let main = "Redirect a/one.dss\nRedirect two.dss\nCompile b/three.dss\nRedirect four.dss\n";
    let files = [
        ("main.dss", main),
        ("a/one.dss", "Clear\nNew Circuit.t bus1=s\n"),
        ("two.dss", "New Line.l2 bus1=s bus2=x\n"),
        ("b/three.dss", "New Line.l3 bus1=x bus2=y\n"),
        ("b/four.dss", "New Line.l4 bus1=y bus2=z\n"),
    ];
    let c = read(&files).unwrap();
    assert_eq!(c.lines.len(), 3);
    assert_eq!(c.files.last().unwrap(), "b/four.dss");
}

/// Oracle: a file named in another case is found, as on the file systems
/// OpenDSS runs on.
#[test]
fn file_names_match_without_case() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("Main.DSS"),
        "New Circuit.t bus1=s\nRedirect lines.dss\n",
    )
    .unwrap();
    std::fs::write(dir.path().join("LINES.DSS"), "New Line.l bus1=s bus2=x\n").unwrap();
    let c = read_script(&dir.path().join("main.dss")).unwrap();
    assert_eq!(c.lines.len(), 1);
}

/// Oracle: the refusals, each written out with its file and line.
#[test]
fn refusals_name_the_file_the_line_and_the_element() {
    let cases: &[(&str, &str)] = &[
        ("frobnicate x=1\n", "main.dss:3: `frobnicate` is not an OpenDSS command gridpoll knows"),
        (
            "New Generator.g bus1=s kw=10\n",
            "main.dss:3: Generator.g: generation is not modelled in the network",
        ),
        (
            "New CapControl.cc element=Line.l\n",
            "main.dss:3: CapControl.cc: controls that switch or move network elements are not modelled",
        ),
        (
            "New Line.l bus1=s bus2=x geometry=g1\n",
            "main.dss:3: Line.l: property `geometry` is not supported (line constants from conductor geometry",
        ),
        (
            "New Load.z bus1=s kw=1 model=8\n",
            "main.dss:3: Load.z: property `model` is not supported (model 8;",
        ),
        (
            "New Transformer.t3 windings=3\n",
            "main.dss:3: Transformer.t3: property `windings` is not supported (3 windings;",
        ),
        ("New Line.l bus1=s bus2=x length=abc\n", "main.dss:3: Line.l: `length=abc`: `abc` is not a number"),
        ("New Line.l bus1=s bus2=x wibble=3\n", "main.dss:3: Line.l: `wibble` is not a property of Line"),
        ("New Line.l bus1=s bus2=x linecode=nope\n", "main.dss:3: Line.l: `linecode=nope`: LineCode.nope is not defined"),
        ("New Line.l bus1=s bus2=x rmatrix=(1 2\n", "main.dss:3: `(` is never closed by `)`"),
        ("Edit Line.ghost length=2\n", "main.dss:3: Edit Line.ghost: no such element"),
        ("Set Mode=daily\n", "main.dss:3: `Set Mode=daily`: only snapshot solutions are modelled"),
        ("Set flux=3\n", "main.dss:3: `Set flux`: this option is not supported (it may change the network)"),
        ("Redirect missing.dss\n", "main.dss:3: cannot read `missing.dss`: no such file"),
        ("Open Load.x term=1\n", "main.dss:3: `Open Load.x`: only line (switch) terminals can be opened"),
        ("Disable Line.l\n", "main.dss:3: `disable`: this command can change the network and is not supported"),
        ("New Vsource.second bus1=x\n", "main.dss:3: Vsource.second: a second source is not modelled"),
        (
            "New Line.a bus1=s bus2=x\nNew Line.b bus1=x bus2=y\nNew Line.c bus1=y bus2=s\n",
            "main.dss:5: Line.c closes a loop: buses",
        ),
        (
            "New Line.a bus1=s bus2=x\nNew Load.far bus1=elsewhere kv=12.47 kw=10\n",
            "main.dss:4: Load.far is on bus elsewhere, which no line or transformer connects to the source",
        ),
        (
            "New Line.a bus1=s bus2=x phases=1\nNew Load.b bus1=x.2 phases=1 kv=7.2 kw=10\n",
            "main.dss:4: Load.b uses node x.2, which no line or transformer reaches",
        ),
        (
            "New Load.n bus1=s.1.2.3.4 phases=3 kv=12.47 kw=10\n",
            "main.dss:3: Load.n: node s.4: only phases 1–3 and ground (0) are modelled",
        ),
        (
            "New Load.d bus1=s phases=2 conn=delta kv=12.47 kw=10\n",
            "main.dss:3: Load.d: a two-phase delta (open-delta) load is not modelled",
        ),
        (
            "New Line.z bus1=s bus2=x r1=0 x1=0 r0=0 x0=0\n",
            "main.dss:3: Line.z: its series impedance is zero or singular",
        ),
        // `~` continues the last element: here the circuit's source.
        ("~ kw=3\n", "main.dss:3: Vsource.source: `kw` is not a property of Vsource"),
    ];
    for (body, want) in cases {
        let text = format!("{HEAD}{body}");
        let got = refusal(&text);
        assert!(got.starts_with(want), "for\n{body}got  {got}\nwant {want}…");
        assert!(!got.contains('\n'), "one line: {got}");
    }
    // A circuit is needed first; a file redirecting to itself stops.
    assert!(refusal("New Line.l bus1=a bus2=b\n")
        .starts_with("main.dss:1: no circuit yet: the script must start with `New Circuit.NAME`"));
    let got = read(&[("main.dss", "Redirect main.dss\n")])
        .unwrap_err()
        .to_string();
    assert!(got.contains("nested deeper than 16 files"), "{got}");
    let got = read(&[("main.dss", "New Circuit.t\n/* never closed\n")])
        .unwrap_err()
        .to_string();
    assert_eq!(
        got,
        "main.dss:2: block comment `/*` is never closed by `*/`"
    );
}

/// Oracle: the refusal of a message quoting the user's text with control
/// characters is still one line (escaped).
#[test]
fn messages_stay_on_one_line() {
    let got = refusal(&format!("{HEAD}New Line.l bus1=s bus2=x length=1\u{b}2\n"));
    assert!(!got.contains('\u{b}') && !got.contains('\n'), "{got}");
}

mod mutated {
    //! Robustness: the 13-node script with random edits (bytes deleted,
    //! replaced or inserted, lines duplicated) never panics the reader, the
    //! import or the power flow, and every refusal is one line naming a file
    //! and a line.
    use super::*;
    use gridpoll::feeder::phased::{Operating, PfSettings};
    use proptest::prelude::*;

    fn ieee13() -> String {
        std::fs::read_to_string(shipped("IEEETestCases/13Bus/IEEE13Nodeckt.dss")).unwrap()
    }

    fn run(text: &str) {
        let codes = std::fs::read_to_string(shipped("IEEETestCases/IEEELineCodes.DSS")).unwrap();
        let files = [
            ("main.dss", text),
            ("IEEELineCodes.DSS", "redirect ../IEEELineCodes.DSS\n"),
            ("../IEEELineCodes.DSS", codes.as_str()),
        ];
        match read(&files)
            .map_err(|e| e.to_string())
            .and_then(|c| network(&c).map_err(|e| e.to_string()))
        {
            Ok(imp) => {
                let mut v = Vec::new();
                let settings = PfSettings {
                    tolerance_pu: 1e-8,
                    max_iterations: 30,
                };
                let _ = imp.network.solve(&Operating::default(), &mut v, &settings);
            }
            Err(e) => {
                assert!(!e.contains('\n'), "one line: {e}");
                let (file, rest) = e.split_once(':').expect("FILE:LINE:");
                assert!(file.ends_with(".dss") || file.ends_with(".DSS"), "{e}");
                let line = rest.split(':').next().unwrap();
                assert!(line.parse::<usize>().is_ok(), "{e}");
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 300, rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha, ..ProptestConfig::default() })]
        #[test]
        fn random_edits_never_panic(edits in proptest::collection::vec((0usize..6000, 0u8..4, any::<u8>()), 1..8)) {
            let mut text = ieee13().into_bytes();
            for (at, kind, byte) in edits {
                let at = at % (text.len() + 1);
                let c = b" =.()[]|!~0123456789abcxyzLineLoad\n"[byte as usize % 35];
                match kind {
                    0 if at < text.len() => { text.remove(at); }
                    1 if at < text.len() => text[at] = c,
                    2 => text.insert(at, c),
                    _ => {
                        let s = String::from_utf8_lossy(&text).into_owned();
                        let lines: Vec<&str> = s.lines().collect();
                        let k = at % lines.len().max(1);
                        let mut out: Vec<&str> = lines.clone();
                        if let Some(l) = lines.get(k) { out.insert(k, l); }
                        text = out.join("\n").into_bytes();
                    }
                }
            }
            run(&String::from_utf8_lossy(&text));
        }
    }
}

/// `bus, x, y` rows of a coordinates file as a plain split of its text
/// (commas or blanks): the oracle for what `BusCoords` keeps.
fn coordinate_rows(rel: &str) -> Vec<(String, [f64; 2])> {
    std::fs::read_to_string(shipped(rel))
        .unwrap()
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|f| !f.is_empty())
                .collect();
            (f.len() >= 3).then(|| {
                (
                    f[0].to_ascii_lowercase(),
                    [f[1].parse().unwrap(), f[2].parse().unwrap()],
                )
            })
        })
        .collect()
}

/// Oracle: the coordinates files' own rows (comma-separated for the 13-node
/// feeder, blank-separated for the 123-node one, which reads them after its
/// `Clear`): `BusCoords` keeps every row, in order, and the 34-node run
/// script, which compiles its master again after reading them, keeps none
/// (OpenDSS's `Clear` forgets them too).
#[test]
fn bus_coordinates_are_the_files_own_rows() {
    for (script, xy) in [
        (
            "ieee13-published-taps.dss",
            "IEEETestCases/13Bus/IEEE13Node_BusXY.csv",
        ),
        (
            "IEEETestCases/123Bus/Run_IEEE123Bus.DSS",
            "IEEETestCases/123Bus/BusCoords.dat",
        ),
    ] {
        let c = read_script(&shipped(script)).unwrap();
        let got: Vec<(String, [f64; 2])> =
            c.bus_coords.iter().map(|b| (b.bus.clone(), b.xy)).collect();
        let want = coordinate_rows(xy);
        assert!(want.len() > 10, "{xy}");
        assert_eq!(got, want, "{script}");
    }
    let c = read_script(&shipped("IEEETestCases/34Bus/Run_IEEE34Mod1.dss")).unwrap();
    assert!(c.bus_coords.is_empty(), "{:?}", c.bus_coords.first());
}

/// Oracle: the files and lines written in the test. A coordinates file that
/// cannot be read is refused at the command naming it; a row without two
/// numbers at its own line; `Clear` forgets what was read.
#[test]
fn bad_coordinates_are_refused_where_they_are_written() {
    let text = format!("{HEAD}New Line.l bus1=s bus2=x\nBusCoords xy.csv\n");
    let e = read(&[("main.dss", &text)]).unwrap_err().to_string();
    assert!(
        e.starts_with("main.dss:4: BusCoords: cannot read `xy.csv`"),
        "{e}"
    );
    let e = read(&[("main.dss", &text), ("xy.csv", "s, 0, 0\nx, 1\n")])
        .unwrap_err()
        .to_string();
    assert_eq!(e, "xy.csv:2: bus `x` has no y");
    let e = read(&[("main.dss", &text), ("xy.csv", "s 0 0\nx 1 1e999\n")])
        .unwrap_err()
        .to_string();
    assert_eq!(e, "xy.csv:2: bus `x`: y `1e999` is not a finite number");
    let c = read(&[("main.dss", &text), ("xy.csv", "S 0 0\nx 1 2\n")]).unwrap();
    assert_eq!(c.bus_coords.len(), 2);
    assert_eq!(
        (c.bus_coords[0].bus.as_str(), c.bus_coords[1].xy),
        ("s", [1.0, 2.0])
    );
    let cleared = format!("{text}Clear\n{HEAD}New Line.l bus1=s bus2=x\n");
    let c = read(&[("main.dss", &cleared), ("xy.csv", "s 0 0\n")]).unwrap();
    assert!(c.bus_coords.is_empty());
}
