//! The interpreter: runs a script's commands in order and leaves the
//! circuit they define.
//!
//! Supported: `New`, `Edit`, `~`/`More` (continue the last element),
//! `Class.name.prop=value` (edit one element), `Redirect` and `Compile`
//! (relative to the file that names them; `Compile` also moves the
//! directory later relative paths start from, as in OpenDSS), `Clear`,
//! `Set` (`VoltageBases`, `DefaultBaseFrequency`, `LoadMult`, `ControlMode`
//! and the options that only steer OpenDSS's solver or displays), `Open` and
//! `Close` of a line's terminal. Commands that do not change the network
//! (`Solve`, `Show`, `Plot`, `CalcVoltageBases`, …) are skipped and
//! listed; `BusCoords` is read for the drawing (module `coords`); any other
//! command, and any other `Set` option, is refused with its file and line:
//! it might change the network.

use super::circuit::{DssCircuit, Opened, Origin, Skipped};
use super::classes::{
    resolve, Capacitor, Class, Context, Elements, Line, LineCode, Load, RegControl, Transformer,
    Vsource,
};
use super::lex::{params, Comments, Param};
use super::value::{integer, number, numbers};
use super::{DssError, DssSource, MAX_DEPTH, MAX_ELEMENTS, MAX_LINES};
use std::path::{Path, PathBuf};

/// The element classes gridpoll builds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Vsource,
    LineCode,
    Line,
    Load,
    Transformer,
    Capacitor,
    RegControl,
}

/// What `New`/`Edit` of a class name does.
enum ClassRole {
    Built(Kind),
    /// Defines something with no effect on the network (meters, shapes,
    /// curves, conductor data): skipped and listed.
    Skip,
    /// Changes the network in a way gridpoll does not model.
    Refuse(&'static str),
}

fn class_role(class: &str) -> ClassRole {
    match class {
        "vsource" => ClassRole::Built(Kind::Vsource),
        "linecode" => ClassRole::Built(Kind::LineCode),
        "line" => ClassRole::Built(Kind::Line),
        "load" => ClassRole::Built(Kind::Load),
        "transformer" => ClassRole::Built(Kind::Transformer),
        "capacitor" => ClassRole::Built(Kind::Capacitor),
        "regcontrol" => ClassRole::Built(Kind::RegControl),
        "energymeter" | "monitor" | "loadshape" | "growthshape" | "tshape" | "priceshape"
        | "xycurve" | "spectrum" | "tcc_curve" | "wiredata" | "cndata" | "tsdata"
        | "linegeometry" | "linespacing" | "xfmrcode" | "sensor" => ClassRole::Skip,
        "generator" | "pvsystem" | "storage" | "windgen" => {
            ClassRole::Refuse("generation is not modelled in the network (the DERs come later)")
        }
        "capcontrol" | "swtcontrol" | "invcontrol" | "expcontrol" | "storagecontroller"
        | "relay" | "recloser" | "fuse" | "gensdispatcher" | "upfccontrol" | "esp_control" => {
            ClassRole::Refuse("controls that switch or move network elements are not modelled")
        }
        "reactor" | "fault" | "isource" | "vccs" | "indmach012" | "upfc" | "gicline"
        | "gictransformer" | "autotrans" | "vsconverter" | "gicsource" | "equivalent" => {
            ClassRole::Refuse("this element is not modelled")
        }
        _ => ClassRole::Refuse("unknown class"),
    }
}

/// How a command word is handled.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Cmd {
    New,
    Edit,
    More,
    Redirect,
    Compile,
    BusCoords,
    Set,
    Clear,
    Open,
    Close,
    Skip,
    Refuse,
}

/// OpenDSS's commands (an abbreviation means the first that starts with it).
const COMMANDS: &[(&str, Cmd)] = &[
    ("new", Cmd::New),
    ("edit", Cmd::Edit),
    ("more", Cmd::More),
    ("m", Cmd::More),
    ("~", Cmd::More),
    ("select", Cmd::Refuse),
    ("save", Cmd::Skip),
    ("show", Cmd::Skip),
    ("solve", Cmd::Skip),
    ("enable", Cmd::Refuse),
    ("disable", Cmd::Refuse),
    ("plot", Cmd::Skip),
    ("reset", Cmd::Skip),
    ("compile", Cmd::Compile),
    ("set", Cmd::Set),
    ("dump", Cmd::Skip),
    ("open", Cmd::Open),
    ("close", Cmd::Close),
    ("redirect", Cmd::Redirect),
    ("help", Cmd::Skip),
    ("quit", Cmd::Refuse),
    ("?", Cmd::Skip),
    ("next", Cmd::Refuse),
    ("panel", Cmd::Skip),
    ("sample", Cmd::Skip),
    ("clear", Cmd::Clear),
    ("about", Cmd::Skip),
    ("calcvoltagebases", Cmd::Skip),
    ("setkvbase", Cmd::Refuse),
    ("buildy", Cmd::Skip),
    ("get", Cmd::Skip),
    ("init", Cmd::Skip),
    ("export", Cmd::Skip),
    ("fileedit", Cmd::Skip),
    ("voltages", Cmd::Skip),
    ("currents", Cmd::Skip),
    ("powers", Cmd::Skip),
    ("seqvoltages", Cmd::Skip),
    ("seqcurrents", Cmd::Skip),
    ("seqpowers", Cmd::Skip),
    ("losses", Cmd::Skip),
    ("phaselosses", Cmd::Skip),
    ("cktlosses", Cmd::Skip),
    ("allocateloads", Cmd::Refuse),
    ("formedit", Cmd::Skip),
    ("totals", Cmd::Skip),
    ("capacity", Cmd::Skip),
    ("classes", Cmd::Skip),
    ("userclasses", Cmd::Skip),
    ("zsc", Cmd::Skip),
    ("zsc10", Cmd::Skip),
    ("zscrefresh", Cmd::Skip),
    ("zsc012", Cmd::Skip),
    ("yprims", Cmd::Skip),
    ("ysc", Cmd::Skip),
    ("makebuslist", Cmd::Skip),
    ("summary", Cmd::Skip),
    ("visualize", Cmd::Skip),
    ("buscoords", Cmd::BusCoords),
    ("latlongcoords", Cmd::Skip),
    ("setbusxy", Cmd::Skip),
    ("interpolate", Cmd::Skip),
    ("clearbusmarkers", Cmd::Skip),
    ("addbusmarker", Cmd::Skip),
    ("nodelist", Cmd::Skip),
    ("nodediff", Cmd::Skip),
    ("guids", Cmd::Skip),
    ("relcalc", Cmd::Skip),
    ("pstcalc", Cmd::Skip),
    ("var", Cmd::Skip),
    ("variable", Cmd::Skip),
    ("estimate", Cmd::Skip),
    ("uuids", Cmd::Skip),
    ("reprocessbuses", Cmd::Skip),
    ("finishtimestep", Cmd::Skip),
    ("cleanup", Cmd::Skip),
    ("rephase", Cmd::Refuse),
    ("batchedit", Cmd::Refuse),
    ("remove", Cmd::Refuse),
    ("connect", Cmd::Refuse),
    ("disconnect", Cmd::Refuse),
    ("setloadandgenkv", Cmd::Refuse),
    ("reconductor", Cmd::Refuse),
    ("obfuscate", Cmd::Refuse),
    ("updatestorage", Cmd::Refuse),
    ("cvrtloadshapes", Cmd::Skip),
];

/// `Set` options that change nothing in gridpoll's network: OpenDSS's
/// solver and control iteration, reporting thresholds, display and file
/// settings.
const SET_NO_EFFECT: &[&str] = &[
    "maxiterations",
    "maxiter",
    "maxcontroliter",
    "tolerance",
    "algorithm",
    "trapezoidal",
    "marktransformers",
    "markcapacitors",
    "markregulators",
    "markswitches",
    "markpvsystems",
    "markstorage",
    "markfuses",
    "markreclosers",
    "markrelays",
    "showexport",
    "editor",
    "normvminpu",
    "normvmaxpu",
    "emergvminpu",
    "emergvmaxpu",
    "casename",
    "log",
    "demandinterval",
    "overloadreport",
    "voltexceptionreport",
    "keeplist",
    "ueweight",
    "lossweight",
    "ueregs",
    "lossregs",
    "nodewidth",
    "switchmarkercode",
    "transmarkercode",
    "capmarkercode",
    "regmarkercode",
    "daisysize",
    "markercode",
    "terminal",
    "bus",
    "class",
    "element",
    "object",
    "genmult",
    "pricesignal",
    "pricecurve",
    "sampleenergymeters",
    "ztype",
    "earthmodel",
    "totaltime",
    "processtime",
    "stepsize",
];

/// Interpreter state: the circuit being built and where we are.
struct Script<'a> {
    src: &'a dyn DssSource,
    frequency: f64,
    ckt: Option<Ckt>,
    /// Skipped commands, across `Clear`s (they are listed, not applied).
    skipped: Vec<Skipped>,
    files: Vec<String>,
    lines_read: usize,
    /// The directory relative paths start from.
    cwd: PathBuf,
}

/// The circuit under construction.
struct Ckt {
    name: String,
    source: Vsource,
    linecodes: Elements<LineCode>,
    lines: Elements<Line>,
    loads: Elements<Load>,
    transformers: Elements<Transformer>,
    capacitors: Elements<Capacitor>,
    regcontrols: Elements<RegControl>,
    voltage_bases: Vec<f64>,
    load_mult: f64,
    control_mode: Option<String>,
    /// Open terminals: (line index, terminal, where).
    opened: Vec<(usize, usize, Origin)>,
    /// `BusCoords`, in reading order (a later one wins).
    bus_coords: Vec<super::coords::BusCoord>,
    /// What `~` continues: a built element, or a skipped definition.
    active: Option<Active>,
}

#[derive(Clone)]
enum Active {
    Built(Kind, usize),
    /// A skipped definition (`New EnergyMeter`…), listed under that name.
    Skipped(String),
}

impl Ckt {
    fn count(&self) -> usize {
        self.linecodes.items.len()
            + self.lines.items.len()
            + self.loads.items.len()
            + self.transformers.items.len()
            + self.capacitors.items.len()
            + self.regcontrols.items.len()
    }
}

/// Runs the script `root` (read through `src`) and returns its circuit.
pub(super) fn run(root: &Path, src: &dyn DssSource) -> Result<DssCircuit, DssError> {
    let mut s = Script {
        src,
        frequency: 60.0,
        ckt: None,
        skipped: Vec::new(),
        files: Vec::new(),
        lines_read: 0,
        cwd: root.parent().map(Path::to_path_buf).unwrap_or_default(),
    };
    let top = root.display().to_string();
    s.file(root, 0, None)?;
    let Some(ckt) = s.ckt else {
        return Err(DssError {
            file: top,
            line: 1,
            message: "the script defines no circuit (`New Circuit.NAME`)".into(),
        });
    };
    let opened = ckt
        .opened
        .iter()
        .map(|(i, t, at)| Opened {
            at: at.clone(),
            element: format!("Line.{}", ckt.lines.items[*i].name),
            terminal: *t,
        })
        .collect();
    Ok(DssCircuit {
        name: ckt.name,
        frequency: s.frequency,
        source: ckt.source,
        lines: ckt.lines.items,
        transformers: ckt.transformers.items,
        loads: ckt.loads.items,
        capacitors: ckt.capacitors.items,
        regcontrols: ckt.regcontrols.items,
        linecodes: ckt.linecodes.items.len(),
        voltage_bases_kv: ckt.voltage_bases,
        load_mult: ckt.load_mult,
        control_mode: ckt.control_mode,
        skipped: s.skipped,
        opened,
        bus_coords: ckt.bus_coords,
        files: s.files,
    })
}

impl Script<'_> {
    /// Runs one file; `from` is the command that named it (for messages).
    fn file(&mut self, path: &Path, depth: usize, from: Option<&Origin>) -> Result<(), DssError> {
        let name = path.display().to_string();
        let fail_from = |message: String| match from {
            Some(at) => DssError {
                file: at.file.clone(),
                line: at.line,
                message,
            },
            None => DssError {
                file: name.clone(),
                line: 1,
                message,
            },
        };
        if depth > MAX_DEPTH {
            return Err(fail_from(format!(
                "`{name}`: Redirect/Compile nested deeper than {MAX_DEPTH} files (does a file \
                 redirect to itself?)"
            )));
        }
        let text = self
            .src
            .read(path)
            .map_err(|e| fail_from(format!("cannot read `{name}`: {e}")))?;
        self.files.push(name.clone());
        let mut comments = Comments::default();
        let mut block_start = 0;
        for (k, raw) in text.split('\n').enumerate() {
            let line = k + 1;
            self.lines_read += 1;
            if self.lines_read > MAX_LINES {
                return Err(DssError {
                    file: name.clone(),
                    line,
                    message: format!("more than {MAX_LINES} lines in all the files read"),
                });
            }
            let was_open = comments.open();
            let clean = comments.strip(raw.trim_end_matches('\r'));
            if !was_open && comments.open() {
                block_start = line;
            }
            let at = Origin {
                file: name.clone(),
                line,
            };
            if clean.trim().is_empty() {
                continue;
            }
            self.command(clean.trim(), &at, depth)
                .map_err(|e| e.unwrap_or_at(&at))?;
        }
        if comments.open() {
            return Err(DssError {
                file: name,
                line: block_start,
                message: "block comment `/*` is never closed by `*/`".into(),
            });
        }
        Ok(())
    }

    fn command(&mut self, line: &str, at: &Origin, depth: usize) -> Result<(), Fail> {
        // The first word decides; `~` may touch its first property (`~rmatrix=…`).
        let (word, rest) = if let Some(r) = line.strip_prefix('~') {
            ("~".to_string(), r)
        } else {
            let end = line
                .find(|c: char| c.is_whitespace() || c == '=' || c == ',')
                .unwrap_or(line.len());
            (line[..end].to_ascii_lowercase(), &line[end..])
        };
        // `Class.name.prop=value …`: an edit of one element.
        if rest.trim_start().starts_with('=') && word.contains('.') {
            return self.property_edit(line, at);
        }
        let Some(cmd) = command_of(&word) else {
            return Err(Fail::msg(format!(
                "`{word}` is not an OpenDSS command gridpoll knows (the line is not read)"
            )));
        };
        match cmd {
            Cmd::Skip => {
                self.skip(&display_command(&word), line, at);
                Ok(())
            }
            Cmd::Refuse => Err(Fail::msg(format!(
                "`{word}`: this command can change the network and is not supported"
            ))),
            Cmd::Clear => {
                self.ckt = None;
                Ok(())
            }
            Cmd::BusCoords => {
                let path = self.named_file(&word, rest)?;
                let coords = super::coords::read(self.src, &path, at).map_err(Fail::Located)?;
                self.ckt_mut()?.bus_coords.extend(coords);
                Ok(())
            }
            Cmd::Redirect | Cmd::Compile => {
                let path = self.named_file(&word, rest)?;
                let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
                let saved = std::mem::replace(&mut self.cwd, dir);
                self.file(&path, depth + 1, Some(at))
                    .map_err(Fail::Located)?;
                if cmd == Cmd::Redirect {
                    self.cwd = saved;
                }
                Ok(())
            }
            Cmd::Set => self.set(rest, line, at),
            Cmd::New | Cmd::Edit => {
                let ps = params(rest).map_err(Fail::msg)?;
                self.define(cmd == Cmd::New, &ps, line, at)
            }
            Cmd::More => {
                let ps = params(rest).map_err(Fail::msg)?;
                let Some(ckt) = self.ckt.as_ref() else {
                    return Err(Fail::msg("`~` before any element is defined".into()));
                };
                match ckt.active.clone() {
                    Some(Active::Built(kind, i)) => self.edit(kind, i, &ps),
                    Some(Active::Skipped(what)) => {
                        // Part of the skipped definition it continues.
                        self.skip(&what, line, at);
                        Ok(())
                    }
                    None => Err(Fail::msg("`~` before any element is defined".into())),
                }
            }
            Cmd::Open | Cmd::Close => {
                let ps = params(rest).map_err(Fail::msg)?;
                self.open_close(cmd == Cmd::Open, &ps, at)
            }
        }
    }

    /// The file a command names first, relative to where relative paths start.
    fn named_file(&self, word: &str, rest: &str) -> Result<PathBuf, Fail> {
        let ps = params(rest).map_err(Fail::msg)?;
        let Some(p) = ps.first() else {
            return Err(Fail::msg(format!("`{word}` needs a file name")));
        };
        Ok(normalize(&self.cwd.join(p.value.trim())))
    }

    /// Lists a skipped command under `what` (the command in OpenDSS's
    /// spelling, `Set Option` or `New Class`).
    fn skip(&mut self, what: &str, line: &str, at: &Origin) {
        self.skipped.push(Skipped {
            at: at.clone(),
            what: what.to_string(),
            text: line.split_whitespace().collect::<Vec<_>>().join(" "),
        });
    }

    fn ckt_mut(&mut self) -> Result<&mut Ckt, Fail> {
        self.ckt.as_mut().ok_or_else(|| {
            Fail::msg("no circuit yet: the script must start with `New Circuit.NAME`".into())
        })
    }

    /// `New`/`Edit` with its parameters (the first names the object).
    fn define(&mut self, new: bool, ps: &[Param], line: &str, at: &Origin) -> Result<(), Fail> {
        let Some(first) = ps.first() else {
            return Err(Fail::msg(
                "the object to define is missing (`New Class.name …`)".into(),
            ));
        };
        let object = match &first.name {
            None => first.value.clone(),
            Some(n) if n.eq_ignore_ascii_case("object") => first.value.clone(),
            Some(n) => {
                return Err(Fail::msg(format!(
                    "`{n}={}`: the first parameter must be the object (`Class.name`)",
                    first.value
                )))
            }
        };
        let (class, name) = split_object(&object)?;
        let props = &ps[1..];
        if class == "circuit" {
            if !new {
                return self.edit_source(props);
            }
            if self.ckt.is_some() {
                return Err(Fail::msg(format!(
                    "a second circuit `{name}`: one circuit per script (put `Clear` before it)"
                )));
            }
            let linecodes = Elements::default();
            let cx = Context {
                frequency: self.frequency,
                linecodes: &linecodes,
            };
            let source = Vsource::new("source", at.clone(), &cx);
            self.ckt = Some(Ckt {
                name: name.clone(),
                source,
                linecodes,
                lines: Elements::default(),
                loads: Elements::default(),
                transformers: Elements::default(),
                capacitors: Elements::default(),
                regcontrols: Elements::default(),
                voltage_bases: Vec::new(),
                load_mult: 1.0,
                control_mode: None,
                opened: Vec::new(),
                bus_coords: Vec::new(),
                active: Some(Active::Built(Kind::Vsource, 0)),
            });
            return self.edit(Kind::Vsource, 0, props);
        }
        match class_role(&class) {
            ClassRole::Skip => {
                let what = format!("New {}", canonical_class(&class));
                self.ckt_mut()?.active = Some(Active::Skipped(what.clone()));
                self.skip(&what, line, at);
                Ok(())
            }
            ClassRole::Refuse(why) => Err(Fail::msg(format!(
                "{}.{name}: {why}",
                canonical_class(&class)
            ))),
            ClassRole::Built(kind) => {
                let frequency = self.frequency;
                let ckt = self.ckt_mut()?;
                if kind == Kind::Vsource {
                    if name != "source" {
                        return Err(Fail::msg(format!(
                            "Vsource.{name}: a second source is not modelled (edit \
                             Vsource.source, the circuit's)"
                        )));
                    }
                    ckt.active = Some(Active::Built(Kind::Vsource, 0));
                    return self.edit(Kind::Vsource, 0, props);
                }
                if ckt.count() >= MAX_ELEMENTS {
                    return Err(Fail::msg(format!("more than {MAX_ELEMENTS} elements")));
                }
                let existing = position(ckt, kind, &name);
                let i = match (existing, new) {
                    (Some(i), _) => i,
                    (None, false) => {
                        return Err(Fail::msg(format!(
                            "Edit {}.{name}: no such element",
                            canonical_class(&class)
                        )))
                    }
                    (None, true) => create(ckt, kind, &name, at, frequency),
                };
                ckt.active = Some(Active::Built(kind, i));
                self.edit(kind, i, props)
            }
        }
    }

    /// `New Circuit` continued through `Edit Circuit…` edits the source.
    fn edit_source(&mut self, props: &[Param]) -> Result<(), Fail> {
        self.ckt_mut()?;
        self.edit(Kind::Vsource, 0, props)
    }

    /// `Class.name.prop=value more=…`.
    fn property_edit(&mut self, line: &str, at: &Origin) -> Result<(), Fail> {
        let mut ps = params(line).map_err(Fail::msg)?;
        let full = ps[0].name.clone().expect("the line starts with `name=`");
        let dot = full.rfind('.').expect("checked: contains a dot");
        let (object, prop) = (&full[..dot], &full[dot + 1..]);
        if !object.contains('.') {
            return Err(Fail::msg(format!(
                "`{full}=`: name the element as Class.name.property"
            )));
        }
        ps[0].name = Some(prop.to_string());
        let mut all = vec![Param {
            name: None,
            value: object.to_string(),
            quoted: false,
        }];
        all.extend(ps);
        self.define(false, &all, line, at)
    }

    /// Applies properties to one element, then its end-of-edit step.
    fn edit(&mut self, kind: Kind, i: usize, ps: &[Param]) -> Result<(), Fail> {
        let frequency = self.frequency;
        let ckt = self.ckt.as_mut().expect("callers made sure");
        macro_rules! apply {
            ($list:ident, $T:ty) => {{
                // The element is taken out while it is edited so that `like`
                // and the line codes can be read beside it.
                let mut el = ckt.$list.items[i].clone();
                let r = apply_props::<$T>(&mut el, ps, frequency, &ckt.linecodes, &ckt.$list);
                ckt.$list.items[i] = el;
                r
            }};
        }
        match kind {
            Kind::Vsource => {
                let mut el = ckt.source.clone();
                let empty: Elements<Vsource> = Elements::default();
                let r = apply_props::<Vsource>(&mut el, ps, frequency, &ckt.linecodes, &empty);
                ckt.source = el;
                r
            }
            Kind::LineCode => {
                let mut el = ckt.linecodes.items[i].clone();
                let r =
                    apply_props::<LineCode>(&mut el, ps, frequency, &ckt.linecodes, &ckt.linecodes);
                ckt.linecodes.items[i] = el;
                r
            }
            Kind::Line => apply!(lines, Line),
            Kind::Load => apply!(loads, Load),
            Kind::Transformer => apply!(transformers, Transformer),
            Kind::Capacitor => apply!(capacitors, Capacitor),
            Kind::RegControl => apply!(regcontrols, RegControl),
        }
    }

    fn set(&mut self, rest: &str, line: &str, at: &Origin) -> Result<(), Fail> {
        let ps = params(rest).map_err(Fail::msg)?;
        for p in &ps {
            let Some(name) = &p.name else {
                return Err(Fail::msg(format!(
                    "`Set {}`: expected option=value",
                    p.value
                )));
            };
            let opt = name.to_ascii_lowercase();
            match opt.as_str() {
                "voltagebases" => {
                    let v = numbers(p).map_err(Fail::msg)?;
                    if v.is_empty() || v.iter().any(|x| *x <= 0.0) {
                        return Err(Fail::msg(format!(
                            "`Set VoltageBases={}`: kV values must be positive",
                            p.value
                        )));
                    }
                    self.ckt_mut()?.voltage_bases = v;
                }
                "defaultbasefrequency" | "basefrequency" | "frequency" => {
                    let f = number(p).map_err(Fail::msg)?;
                    if f.is_nan() || f <= 0.0 {
                        return Err(Fail::msg(format!("`Set {name}={f}`: must be positive")));
                    }
                    if let Some(_ckt) = &self.ckt {
                        if f != self.frequency {
                            return Err(Fail::msg(format!(
                                "`Set {name}={f}` after the circuit was defined at {} Hz: \
                                 frequency scaling is not modelled",
                                self.frequency
                            )));
                        }
                    }
                    self.frequency = f;
                }
                "loadmult" => {
                    let m = number(p).map_err(Fail::msg)?;
                    if m.is_nan() || m < 0.0 {
                        return Err(Fail::msg(format!("`Set LoadMult={m}`: must be ≥ 0")));
                    }
                    self.ckt_mut()?.load_mult = m;
                }
                "controlmode" => {
                    self.ckt_mut()?.control_mode = Some(p.value.trim().to_string());
                    self.skip("Set ControlMode", line, at);
                }
                "mode" => {
                    if !p.value.trim().to_ascii_lowercase().starts_with('s') {
                        return Err(Fail::msg(format!(
                            "`Set Mode={}`: only snapshot solutions are modelled",
                            p.value
                        )));
                    }
                }
                "loadmodel" => {
                    if !p.value.trim().to_ascii_lowercase().starts_with('p') {
                        return Err(Fail::msg(format!(
                            "`Set LoadModel={}`: loads are solved with their own models \
                             (powerflow)",
                            p.value
                        )));
                    }
                }
                o if SET_NO_EFFECT.contains(&o) => self.skip(&format!("Set {name}"), line, at),
                _ => {
                    return Err(Fail::msg(format!(
                        "`Set {name}`: this option is not supported (it may change the network)"
                    )))
                }
            }
        }
        Ok(())
    }

    fn open_close(&mut self, open: bool, ps: &[Param], at: &Origin) -> Result<(), Fail> {
        let word = if open { "Open" } else { "Close" };
        let (mut object, mut term, mut cond) = (None, None, None);
        for (k, p) in ps.iter().enumerate() {
            let key = match &p.name {
                Some(n) => n.to_ascii_lowercase(),
                None => ["object", "term", "cond"].get(k).unwrap_or(&"").to_string(),
            };
            if key.starts_with("obj") {
                object = Some(p.value.clone());
            } else if key.starts_with("term") {
                term = Some(integer(p).map_err(Fail::msg)?);
            } else if key.starts_with("cond") {
                cond = Some(integer(p).map_err(Fail::msg)?);
            } else {
                return Err(Fail::msg(format!("`{word}`: unexpected `{}`", p.value)));
            }
        }
        let Some(object) = object else {
            return Err(Fail::msg(format!("`{word}` needs an element (Line.name)")));
        };
        let (class, name) = split_object(&object)?;
        if class != "line" {
            return Err(Fail::msg(format!(
                "`{word} {object}`: only line (switch) terminals can be opened"
            )));
        }
        if cond.is_some_and(|c| c != 0) {
            return Err(Fail::msg(format!(
                "`{word} {object}`: opening single conductors is not modelled (open the \
                 whole terminal)"
            )));
        }
        let term = term.unwrap_or(1);
        if term != 1 && term != 2 {
            return Err(Fail::msg(format!(
                "`{word} {object}`: a line has terminals 1 and 2 ({term})"
            )));
        }
        let ckt = self.ckt_mut()?;
        let Some(i) = ckt.lines.position(&name) else {
            return Err(Fail::msg(format!("`{word} {object}`: no such line")));
        };
        ckt.opened
            .retain(|(j, t, _)| !(*j == i && *t == term as usize));
        if open {
            ckt.opened.push((i, term as usize, at.clone()));
        }
        Ok(())
    }
}

/// Applies `ps` to `el` in order (resolving names and positions against the
/// class's list), then ends the edit.
fn apply_props<T: Class>(
    el: &mut T,
    ps: &[Param],
    frequency: f64,
    linecodes: &Elements<LineCode>,
    same: &Elements<T>,
) -> Result<(), Fail> {
    let cx = Context {
        frequency,
        linecodes,
    };
    let mut pointer: Option<usize> = None;
    for p in ps {
        let idx = match &p.name {
            Some(n) => resolve(T::PROPS, n).ok_or_else(|| {
                Fail::msg(format!(
                    "{}.{}: `{n}` is not a property of {}",
                    T::CLASS,
                    el.name(),
                    T::CLASS
                ))
            })?,
            None => {
                let next = pointer.map_or(0, |k| k + 1);
                if next >= T::PROPS.len() {
                    return Err(Fail::msg(format!(
                        "{}: value `{}` has no property to go to",
                        T::CLASS,
                        p.value
                    )));
                }
                next
            }
        };
        pointer = Some(idx);
        let prop = T::PROPS[idx];
        if prop == "like" {
            let other = p.value.trim().to_ascii_lowercase();
            let Some(o) = same.get(&other) else {
                return Err(Fail::msg(format!(
                    "like={other}: {}.{other} is not defined before it",
                    T::CLASS
                )));
            };
            el.like(o);
            continue;
        }
        el.set(prop, p, &cx).map_err(|e| {
            let who = format!("{}.{}", T::CLASS, el.name());
            let shown = p.name.as_deref().unwrap_or(prop);
            if e.starts_with("property ") || e.starts_with(&format!("`{shown}")) {
                Fail::msg(format!("{who}: {e}"))
            } else {
                Fail::msg(format!("{who}: `{shown}={}`: {e}", p.value))
            }
        })?;
    }
    el.end_edit();
    Ok(())
}

fn position(ckt: &Ckt, kind: Kind, name: &str) -> Option<usize> {
    match kind {
        Kind::Vsource => Some(0),
        Kind::LineCode => ckt.linecodes.position(name),
        Kind::Line => ckt.lines.position(name),
        Kind::Load => ckt.loads.position(name),
        Kind::Transformer => ckt.transformers.position(name),
        Kind::Capacitor => ckt.capacitors.position(name),
        Kind::RegControl => ckt.regcontrols.position(name),
    }
}

fn create(ckt: &mut Ckt, kind: Kind, name: &str, at: &Origin, frequency: f64) -> usize {
    let empty = Elements::default();
    let cx = Context {
        frequency,
        linecodes: &empty,
    };
    match kind {
        Kind::Vsource => 0,
        Kind::LineCode => {
            let el = LineCode::new(name, at.clone(), &cx);
            ckt.linecodes.push(name, el)
        }
        Kind::Line => ckt.lines.push(name, Line::new(name, at.clone(), &cx)),
        Kind::Load => ckt.loads.push(name, Load::new(name, at.clone(), &cx)),
        Kind::Transformer => ckt
            .transformers
            .push(name, Transformer::new(name, at.clone(), &cx)),
        Kind::Capacitor => ckt
            .capacitors
            .push(name, Capacitor::new(name, at.clone(), &cx)),
        Kind::RegControl => ckt
            .regcontrols
            .push(name, RegControl::new(name, at.clone(), &cx)),
    }
}

/// `path` with `dir/..` pairs removed, so that a file reached through
/// `../` is named as the user would name it (`IEEETestCases/IEEELineCodes.DSS`,
/// not `IEEETestCases/13Bus/../IEEELineCodes.DSS`).
fn normalize(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component> = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out.iter().collect()
}

/// `Class.name` in lower case.
fn split_object(object: &str) -> Result<(String, String), Fail> {
    let o = object.trim().to_ascii_lowercase();
    match o.split_once('.') {
        Some((c, n)) if !c.is_empty() && !n.is_empty() => Ok((c.to_string(), n.to_string())),
        _ => Err(Fail::msg(format!(
            "`{object}`: name the object as Class.name (e.g. Line.L1)"
        ))),
    }
}

fn canonical_class(class: &str) -> String {
    match class {
        "vsource" => "Vsource".into(),
        "linecode" => "LineCode".into(),
        "line" => "Line".into(),
        "load" => "Load".into(),
        "transformer" => "Transformer".into(),
        "capacitor" => "Capacitor".into(),
        "regcontrol" => "RegControl".into(),
        "energymeter" => "EnergyMeter".into(),
        "loadshape" => "LoadShape".into(),
        "capcontrol" => "CapControl".into(),
        "pvsystem" => "PVSystem".into(),
        other => {
            let mut c = other.chars();
            c.next()
                .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                .unwrap_or_default()
        }
    }
}

/// A command word in OpenDSS's spelling, for the list of skipped commands.
fn display_command(word: &str) -> String {
    let full = COMMANDS
        .iter()
        .find(|(n, _)| *n == word)
        .or_else(|| COMMANDS.iter().find(|(n, _)| n.starts_with(word)))
        .map_or(word, |(n, _)| n);
    match full {
        "calcvoltagebases" => "CalcVoltageBases".into(),
        "buscoords" => "BusCoords".into(),
        "latlongcoords" => "LatLongCoords".into(),
        "makebuslist" => "MakeBusList".into(),
        "setbusxy" => "SetBusXY".into(),
        "buildy" => "BuildY".into(),
        other => {
            let mut c = other.chars();
            c.next()
                .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                .unwrap_or_default()
        }
    }
}

fn command_of(word: &str) -> Option<Cmd> {
    COMMANDS
        .iter()
        .find(|(n, _)| *n == word)
        .or_else(|| {
            if word.is_empty() {
                None
            } else {
                COMMANDS.iter().find(|(n, _)| n.starts_with(word))
            }
        })
        .map(|(_, c)| *c)
}

/// An error inside a command: a message for the current line, or an error
/// already located in another file (a `Redirect`ed one).
enum Fail {
    Msg(String),
    Located(DssError),
}

impl Fail {
    fn msg(m: String) -> Fail {
        Fail::Msg(m)
    }
    fn unwrap_or_at(self, at: &Origin) -> DssError {
        match self {
            Fail::Msg(message) => DssError {
                file: at.file.clone(),
                line: at.line,
                message,
            },
            Fail::Located(e) => e,
        }
    }
}
