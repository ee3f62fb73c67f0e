//! What a script leaves behind: the circuit after every command, in
//! OpenDSS's own units (ohms per length unit, nF, kV, kW, kVA, percent),
//! each element with the file and line of its definition.

use super::classes::{Capacitor, Line, Load, RegControl, Transformer, Vsource};
pub use super::coords::BusCoord;
pub use super::origin::Origin;

/// A terminal's connection, `bus.n1.n2…`: the bus name (lower case, as
/// OpenDSS compares them) and the nodes written after it (0 is ground).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BusSpec {
    pub name: String,
    pub nodes: Vec<u32>,
}

impl BusSpec {
    /// Reads `name.n1.n2…`.
    pub fn parse(text: &str) -> Result<BusSpec, String> {
        let mut parts = text.trim().split('.');
        let name = parts.next().unwrap_or("").to_ascii_lowercase();
        if name.is_empty() {
            return Err(format!("bus `{text}` has no name"));
        }
        let nodes = parts
            .map(|n| {
                n.parse::<u32>().map_err(|_| {
                    format!("bus `{text}`: node `{n}` is not a node number (0, 1, 2, …)")
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(BusSpec { name, nodes })
    }

    /// The node of each of `conductors` conductors, OpenDSS's defaults
    /// filled in: with no nodes written, phase conductors take 1, 2, 3… and
    /// the rest ground; with some written, the ones not written are ground.
    pub fn conductors(&self, phases: usize, conductors: usize) -> Vec<u32> {
        (0..conductors)
            .map(|k| {
                if self.nodes.is_empty() {
                    if k < phases {
                        k as u32 + 1
                    } else {
                        0
                    }
                } else {
                    self.nodes.get(k).copied().unwrap_or(0)
                }
            })
            .collect()
    }

    /// The bus with every one of `phases` conductors on ground
    /// (`bus.0.0.0`): the default second terminal of sources and capacitors.
    pub fn grounded(&self, phases: usize) -> BusSpec {
        BusSpec {
            name: self.name.clone(),
            nodes: vec![0; phases],
        }
    }
}

impl std::fmt::Display for BusSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.name)?;
        for n in &self.nodes {
            write!(f, ".{n}")?;
        }
        Ok(())
    }
}

/// Length units of lines and line codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Units {
    None,
    Mi,
    Kft,
    Km,
    M,
    Ft,
    In,
    Cm,
    Mm,
}

impl Units {
    /// OpenDSS's reading: the first two letters decide (`ft`, `kft`, `mi`,
    /// `m`/`meter`, `km`, `none`, …); anything else is an error here (OpenDSS
    /// would silently take it as `none`).
    pub fn parse(text: &str) -> Result<Units, String> {
        let t = text.trim().to_ascii_lowercase();
        let two: String = t.chars().take(2).collect();
        Ok(match two.as_str() {
            "no" => Units::None,
            "mi" => Units::Mi,
            "kf" => Units::Kft,
            "km" => Units::Km,
            "m" | "me" => Units::M,
            "ft" => Units::Ft,
            "in" => Units::In,
            "cm" => Units::Cm,
            "mm" => Units::Mm,
            _ => {
                return Err(format!(
                    "`{text}` is not a length unit (none, mi, kft, km, m, ft, in, cm, mm)"
                ))
            }
        })
    }

    fn metres(self) -> Option<f64> {
        match self {
            Units::None => None,
            Units::Mi => Some(1609.344),
            Units::Kft => Some(304.8),
            Units::Km => Some(1000.0),
            Units::M => Some(1.0),
            Units::Ft => Some(0.3048),
            Units::In => Some(0.0254),
            Units::Cm => Some(0.01),
            Units::Mm => Some(0.001),
        }
    }

    /// How many `to` units one `from` unit is (OpenDSS's `ConvertLineUnits`);
    /// 1 when either is `none` (the numbers are taken to agree).
    pub fn convert(from: Units, to: Units) -> f64 {
        match (from.metres(), to.metres()) {
            (Some(a), Some(b)) => a / b,
            _ => 1.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Units::None => "none",
            Units::Mi => "mi",
            Units::Kft => "kft",
            Units::Km => "km",
            Units::M => "m",
            Units::Ft => "ft",
            Units::In => "in",
            Units::Cm => "cm",
            Units::Mm => "mm",
        }
    }
}

/// A command that does not change the network, skipped and listed.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    pub at: Origin,
    /// The command word, or `New <class>` for a definition of a class
    /// without an electrical effect (`EnergyMeter`, `LoadShape`, …).
    pub what: String,
    /// The line as written, comments removed and blanks collapsed.
    pub text: String,
}

/// A switch (or line) whose terminal an `Open` command opened.
#[derive(Debug, Clone, PartialEq)]
pub struct Opened {
    pub at: Origin,
    /// `Line.name`.
    pub element: String,
    /// 1 or 2.
    pub terminal: usize,
}

/// The circuit a script defines, after all its commands.
#[derive(Debug, Clone)]
pub struct DssCircuit {
    /// `New Circuit.NAME`.
    pub name: String,
    /// `Set DefaultBaseFrequency` (60 unless set), Hz.
    pub frequency: f64,
    /// The circuit's source (`Vsource.source`).
    pub source: Vsource,
    /// In definition order.
    pub lines: Vec<Line>,
    pub transformers: Vec<Transformer>,
    pub loads: Vec<Load>,
    pub capacitors: Vec<Capacitor>,
    pub regcontrols: Vec<RegControl>,
    /// Line codes defined (they live on in the lines that copied them).
    pub linecodes: usize,
    /// `Set VoltageBases`, line-to-line kV (empty if never set).
    pub voltage_bases_kv: Vec<f64>,
    /// `Set LoadMult` (1 unless set): every load's multiplier.
    pub load_mult: f64,
    /// `Set ControlMode` as written, if it was (taps are held fixed anyway).
    pub control_mode: Option<String>,
    /// Commands and definitions without an effect on the network.
    pub skipped: Vec<Skipped>,
    /// Terminals opened by `Open`, still open at the end.
    pub opened: Vec<Opened>,
    /// `BusCoords` of the circuit, in reading order (a bus named twice:
    /// the later wins); the drawing's, not the network's.
    pub bus_coords: Vec<BusCoord>,
    /// Every file read, in order (the first is the one named by the caller).
    pub files: Vec<String>,
}
