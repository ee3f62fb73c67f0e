//! The element classes the reader supports, one file each, every one a
//! state that properties edit in the order they are written — with
//! OpenDSS's side effects (a `Switch=y` resets the impedances, a winding's
//! `kVA` sets all windings', a line code is copied when it is named).
//!
//! Each class lists its properties in OpenDSS's order, which decides what an
//! abbreviated name means (the first property that starts with it, as
//! OpenDSS resolves them) and which property a positional value sets (the
//! one after the last). A property that would change the network in a way
//! gridpoll does not model is refused, with its name; one that changes
//! nothing in a snapshot power flow (ratings, reliability data, load shapes
//! for time series, harmonics) is accepted and has no effect.

mod capacitor;
mod line;
mod linecode;
mod load;
mod regcontrol;
mod transformer;
mod vsource;

pub use capacitor::Capacitor;
pub use line::Line;
pub use linecode::LineCode;
pub use load::{Load, LoadConn};
pub use regcontrol::RegControl;
pub use transformer::{Transformer, Winding};
pub use vsource::{Vsource, ZSpec};

use super::lex::Param;
use super::origin::Origin;
use std::collections::HashMap;

/// What an edit may look at besides the element itself.
pub(super) struct Context<'a> {
    /// The circuit's base frequency (Hz).
    pub(super) frequency: f64,
    pub(super) linecodes: &'a Elements<LineCode>,
}

/// A class of elements the reader builds.
pub(super) trait Class: Clone {
    /// The class name as OpenDSS spells it (`Line`).
    const CLASS: &'static str;
    /// Property names in OpenDSS's order, lower case, inherited ones last.
    const PROPS: &'static [&'static str];
    /// A new element with OpenDSS's defaults.
    fn new(name: &str, at: Origin, cx: &Context) -> Self;
    /// Its name (lower case).
    fn name(&self) -> &str;
    /// Sets one property (its canonical name from [`Class::PROPS`]).
    fn set(&mut self, prop: &str, v: &Param, cx: &Context) -> Result<(), String>;
    /// `like=other`: the other element's data, keeping this one's name,
    /// origin and connections.
    fn like(&mut self, other: &Self);
    /// The end of one `New`/`Edit` command (a line code recomputes its
    /// matrices from sequence data here, as OpenDSS does).
    fn end_edit(&mut self) {}
}

/// The property `given` names among `props`: an exact match, else the first
/// that starts with it.
pub(super) fn resolve(props: &'static [&'static str], given: &str) -> Option<usize> {
    let g = given.to_ascii_lowercase();
    props
        .iter()
        .position(|p| *p == g)
        .or_else(|| props.iter().position(|p| p.starts_with(&g)))
}

/// Elements of one class in definition order, found by (lower-case) name.
#[derive(Debug, Clone)]
pub(super) struct Elements<T> {
    pub(super) items: Vec<T>,
    index: HashMap<String, usize>,
}

impl<T> Default for Elements<T> {
    fn default() -> Self {
        Elements {
            items: Vec::new(),
            index: HashMap::new(),
        }
    }
}

impl<T> Elements<T> {
    pub(super) fn get(&self, name: &str) -> Option<&T> {
        self.index.get(name).map(|&i| &self.items[i])
    }
    pub(super) fn position(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }
    pub(super) fn push(&mut self, name: &str, item: T) -> usize {
        let i = self.items.len();
        self.items.push(item);
        self.index.insert(name.to_string(), i);
        i
    }
}

/// The inherited properties of power-delivery elements (lines,
/// transformers, capacitors), after their own.
pub(super) const PD_INHERITED: [&str; 8] = [
    "normamps",
    "emergamps",
    "faultrate",
    "pctperm",
    "repair",
    "basefreq",
    "enabled",
    "like",
];

/// Properties with no effect on a snapshot power flow: ratings,
/// reliability data, harmonics, time-series shapes, labels.
pub(super) fn no_effect(prop: &str) -> bool {
    matches!(
        prop,
        "normamps"
            | "emergamps"
            | "faultrate"
            | "pctperm"
            | "repair"
            | "spectrum"
            | "seasons"
            | "ratings"
            | "linetype"
            | "yearly"
            | "daily"
            | "duty"
            | "growth"
            | "cvrcurve"
            | "class"
            | "numcust"
            | "relweight"
            | "%seriesrl"
            | "puxharm"
            | "xrharm"
            | "vminnorm"
            | "vminemerg"
            | "%mean"
            | "%stddev"
            | "bank"
            | "sub"
            | "subname"
            | "thermal"
            | "n"
            | "m"
            | "flrise"
            | "hsrise"
            | "normhkva"
            | "emerghkva"
            | "maxtap"
            | "mintap"
            | "numtaps"
            | "xrconst"
            | "rg"
            | "xg"
            | "rho"
            | "earthmodel"
            | "scantype"
            | "harm"
    )
}

/// A `basefreq`/`frequency` value: the circuit's, or refused (the element
/// models are evaluated at one frequency; no frequency scaling).
pub(super) fn same_frequency(prop: &str, v: &Param, cx: &Context) -> Result<f64, String> {
    let f = crate::feeder::opendss::value::number(v)?;
    if f != cx.frequency {
        return Err(unsupported(
            prop,
            &format!("{f} Hz differs from the circuit's {} Hz", cx.frequency),
        ));
    }
    Ok(f)
}

/// A connection as OpenDSS reads it: `wye`/`y`/`ln` or `delta`/`d`/`ll`;
/// `true` for delta.
pub(super) fn delta_conn(text: &str) -> Result<bool, String> {
    let c = text.trim().to_ascii_lowercase();
    if c.starts_with('y') || c.starts_with('w') || c.starts_with("ln") {
        Ok(false)
    } else if c.starts_with('d') || c.starts_with("ll") {
        Ok(true)
    } else {
        Err(format!("`{text}` is neither wye nor delta"))
    }
}

/// The refusal of a property gridpoll does not model.
pub(super) fn unsupported(prop: &str, why: &str) -> String {
    format!("property `{prop}` is not supported ({why})")
}
