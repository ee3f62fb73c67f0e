//! OpenDSS scripts read into a [`DssCircuit`], and that circuit imported
//! into the three-phase [`PhasedNetwork`](crate::feeder::phased::PhasedNetwork).
//!
//! The reader is a pure function of the text of the files: [`parse_script`]
//! takes the first file's path and a [`DssSource`] that returns the text of
//! any file a `Redirect` or `Compile` names (relative to the file naming it,
//! as OpenDSS resolves them); [`FileSource`] reads the file system, tests
//! and the fuzz target can serve text from memory. It bounds the nesting of
//! redirections, the lines read and the elements defined.
//!
//! Coverage (`papers/three-phase.md` has the full list): `New`, `Edit`,
//! `~`, `Class.name.prop=value`, `Redirect`, `Compile`, `Clear`, `Set`
//! (`VoltageBases`, `DefaultBaseFrequency`, `LoadMult`, the solver and
//! display options), `Open`/`Close` of a line terminal, `BusCoords` (for
//! the drawing); positional and abbreviated properties, `like=`; comments
//! `!`, `//`, `/* … */`; RPN arithmetic `( … )`, lists `[ … ]`, matrices
//! `( … | … )`; length units.
//! Elements: `Circuit`/`Vsource`, `LineCode`, `Line` (with `Switch=y`),
//! `Load` (models 1, 2, 4, 5; wye and delta), two-winding `Transformer`
//! (fixed taps), `Capacitor`, `RegControl` (read and reported; its taps
//! held). Commands without an effect on the network are skipped and
//! listed; whatever would change the network and is not modelled is
//! refused as `FILE:LINE: what, and its name` — never approximated.

mod circuit;
mod classes;
mod coords;
mod feeder;
mod import;
mod lex;
mod origin;
mod script;
mod value;

pub use circuit::{BusCoord, BusSpec, DssCircuit, Opened, Origin, Skipped, Units};
pub use classes::{
    Capacitor, Line, LineCode, Load, LoadConn, RegControl, Transformer, Vsource, Winding, ZSpec,
};
pub use feeder::{load_feeder, scenario_toml, PhasedInfo, ThreePhaseFeeder};
pub use import::{network, Imported};

use std::path::Path;

/// Largest file read.
pub const MAX_FILE_BYTES: u64 = 32 * 1024 * 1024;
/// Deepest chain of `Redirect`/`Compile`.
const MAX_DEPTH: usize = 16;
/// Most lines read over all files.
const MAX_LINES: usize = 2_000_000;
/// Most elements defined.
const MAX_ELEMENTS: usize = 500_000;

/// A reading or import error: `FILE:LINE: message`, on one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{}:{line}: {}",
    crate::util::text::one_line(file),
    crate::util::text::one_line(message)
)]
pub struct DssError {
    /// The file as named (the caller's path joined with `Redirect`s).
    pub file: String,
    /// 1-based line of the command or definition at fault.
    pub line: usize,
    pub message: String,
}

/// The text of the files a script names.
pub trait DssSource {
    /// The whole text of `path`, or why it cannot be read.
    fn read(&self, path: &Path) -> Result<String, String>;
}

/// Files on disk. OpenDSS runs on case-insensitive file systems and its
/// scripts are written for them: when `path` does not exist as spelt, a
/// file in the same directory whose name matches it ignoring case is read.
pub struct FileSource;

impl DssSource for FileSource {
    fn read(&self, path: &Path) -> Result<String, String> {
        let found = if path.exists() {
            path.to_path_buf()
        } else {
            let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
            let dir = dir.unwrap_or_else(|| Path::new("."));
            let want = path
                .file_name()
                .map(|n| n.to_string_lossy().to_lowercase())
                .ok_or("no file name")?;
            let entries = std::fs::read_dir(dir).map_err(|e| e.to_string())?;
            let mut hit = None;
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().to_lowercase() == want {
                    hit = Some(e.path());
                    break;
                }
            }
            hit.ok_or("no such file")?
        };
        let meta = std::fs::metadata(&found).map_err(|e| e.to_string())?;
        if !meta.is_file() {
            return Err("not a regular file".into());
        }
        if meta.len() > MAX_FILE_BYTES {
            return Err(format!(
                "{} bytes, more than the {MAX_FILE_BYTES} a script file may have",
                meta.len()
            ));
        }
        let bytes = std::fs::read(&found).map_err(|e| e.to_string())?;
        String::from_utf8(bytes).map_err(|_| "not UTF-8 text".into())
    }
}

/// Runs the script `root`, reading it and what it redirects to through
/// `src`, and returns the circuit it defines.
pub fn parse_script(root: &Path, src: &dyn DssSource) -> Result<DssCircuit, DssError> {
    script::run(root, src)
}

/// [`parse_script`] on the file system.
pub fn read_script(root: &Path) -> Result<DssCircuit, DssError> {
    parse_script(root, &FileSource)
}
