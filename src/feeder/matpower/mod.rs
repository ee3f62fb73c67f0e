//! MATPOWER case files (format version 2) read into a [`Case`]: the bus,
//! generator and branch tables in MATPOWER's units (MW, MVAr, p.u. on
//! `baseMVA`), after the statements that follow the tables have been applied.
//!
//! A case file is a MATLAB function, not a table, and the distribution cases
//! rely on that: their matrices are written in ohms and kW (or kVA) and
//! converted by statements after the data (`mpc.branch(:, [BR_R BR_X]) =
//! mpc.branch(:, [BR_R BR_X]) / (Vbase^2 / Sbase);`), entries can be
//! expressions (`135/sqrt(3)`), the column names come from `idx_bus` /
//! `idx_brch` / `idx_gen`. [`parse_case`] therefore interprets the small part
//! of MATLAB these files use — scalar and element-wise arithmetic, the
//! elementary functions, indexed reads and writes of the `mpc` matrices with
//! `:`, `end`, ranges and index lists — and stops with `FILE:LINE: what` at
//! anything else (a matrix product, a loop, a call it does not know), since a
//! statement skipped would silently change the network.
//!
//! The reader is a pure function of the text and a file name (for messages),
//! so a fuzz target can call it directly; it bounds nesting depth, matrix
//! sizes and text length so that no input makes it recurse or allocate
//! without limit.

mod import;
mod interp;
mod lex;
mod tables;

pub use import::{feeder_from_case, ImportNotes};

/// Longest case file accepted (the largest distribution case shipped is
/// 89 kB; MATPOWER's largest transmission cases are about 60 MB).
pub const MAX_CASE_BYTES: usize = 64 * 1024 * 1024;
/// Most rows in one matrix.
const MAX_ROWS: usize = 200_000;
/// Most columns in one matrix (MATPOWER's widest table has 25 + a few).
const MAX_COLS: usize = 1_000;
/// Deepest nesting of parentheses, brackets and operators in an expression.
const MAX_DEPTH: usize = 64;

/// A reading error: `FILE:LINE: message`, on one line: the message quotes
/// the file's own text, which may hold a lone carriage return or other
/// control characters (found by `fuzz/fuzz_targets/matpower.rs`), so both
/// parts are shown through [`crate::util::text::one_line`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{}:{line}: {}",
    crate::util::text::one_line(file),
    crate::util::text::one_line(message)
)]
pub struct CaseError {
    /// The case file as the user named it.
    pub file: String,
    /// 1-based line of the offending statement, row or token.
    pub line: usize,
    /// What is wrong and, where it helps, what to do.
    pub message: String,
}

/// MATPOWER bus types (column `BUS_TYPE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusType {
    /// Load bus (1).
    Pq,
    /// Generator bus with a voltage set-point (2).
    Pv,
    /// The reference (slack) bus (3).
    Ref,
    /// Isolated bus (4).
    Isolated,
}

/// One row of `mpc.bus`, in MATPOWER's units (MW, MVAr at 1 p.u., kV).
#[derive(Debug, Clone, PartialEq)]
pub struct CaseBus {
    /// `BUS_I`: the bus number (any positive integer; not necessarily
    /// consecutive or sorted).
    pub number: usize,
    /// `BUS_TYPE`.
    pub kind: BusType,
    /// `PD`, `QD`: demand, MW and MVAr (negative = net generation).
    pub pd: f64,
    pub qd: f64,
    /// `GS`, `BS`: shunt conductance and susceptance, MW and MVAr consumed
    /// and injected at 1 p.u. (`BS > 0` is a capacitor).
    pub gs: f64,
    pub bs: f64,
    /// `VM`, `VA`: initial voltage magnitude (p.u.) and angle (degrees).
    pub vm: f64,
    pub va: f64,
    /// `BASE_KV`.
    pub base_kv: f64,
    /// `VMAX`, `VMIN` (p.u.).
    pub vmax: f64,
    pub vmin: f64,
    /// 1-based line of the row in the file.
    pub line: usize,
}

/// One row of `mpc.gen` (the columns a power flow reads).
#[derive(Debug, Clone, PartialEq)]
pub struct CaseGen {
    /// `GEN_BUS`.
    pub bus: usize,
    /// `PG`, `QG` (MW, MVAr).
    pub pg: f64,
    pub qg: f64,
    /// `QMAX`, `QMIN` (MVAr): the reactive capability, which the closed
    /// loop's DER limits take for a DER on this bus (the simulation stage reads it).
    pub qmax: f64,
    pub qmin: f64,
    /// `VG`: voltage set-point (p.u.); for the reference bus, the slack voltage.
    pub vg: f64,
    /// `GEN_STATUS > 0`.
    pub in_service: bool,
    /// 1-based line of the row in the file.
    pub line: usize,
}

/// One row of `mpc.branch` (the columns a power flow reads), p.u. on `baseMVA`.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseBranch {
    /// `F_BUS`, `T_BUS`.
    pub from: usize,
    pub to: usize,
    /// `BR_R`, `BR_X`: series resistance and reactance (p.u.).
    pub r: f64,
    pub x: f64,
    /// `BR_B`: total line-charging susceptance (p.u.), half at each end.
    pub b: f64,
    /// `TAP`: off-nominal turns ratio at the `from` end; 0 in the file means 1.
    pub ratio: f64,
    /// `SHIFT`: phase shift (degrees).
    pub angle: f64,
    /// `BR_STATUS`: `false` is an open switch.
    pub in_service: bool,
    /// 1-based line of the row in the file.
    pub line: usize,
}

/// A statement after the tables that changed them (a unit conversion).
#[derive(Debug, Clone, PartialEq)]
pub struct Applied {
    /// 1-based line where the statement starts.
    pub line: usize,
    /// The statement as written (whitespace collapsed).
    pub text: String,
    /// Which matrix it wrote and how many entries.
    pub target: String,
    pub entries: usize,
}

/// A parsed MATPOWER case, tables in MATPOWER's units after every statement.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// The file as named by the caller.
    pub file: String,
    /// From `function mpc = NAME`, if the file has that line.
    pub name: Option<String>,
    /// `mpc.baseMVA`.
    pub base_mva: f64,
    /// `mpc.bus`, in file order.
    pub buses: Vec<CaseBus>,
    /// `mpc.gen`, in file order.
    pub gens: Vec<CaseGen>,
    /// `mpc.branch`, in file order.
    pub branches: Vec<CaseBranch>,
    /// Statements that wrote into `mpc.bus`, `mpc.gen` or `mpc.branch`
    /// after their definition, in order.
    pub applied: Vec<Applied>,
    /// Fields of `mpc` that a power flow does not read (`gencost`,
    /// `bus_name`, …), with the line of their definition.
    pub ignored: Vec<(String, usize)>,
}

/// Reads a MATPOWER case (format version 2) from its text. `file` only
/// labels the errors.
pub fn parse_case(text: &str, file: &str) -> Result<Case, CaseError> {
    let err = |line: usize, message: String| CaseError {
        file: file.to_string(),
        line,
        message,
    };
    if text.len() > MAX_CASE_BYTES {
        return Err(err(
            1,
            format!(
                "the file has {} bytes, more than the {} a case file may have",
                text.len(),
                MAX_CASE_BYTES
            ),
        ));
    }
    let tokens = lex::lex(text).map_err(|(line, m)| err(line, m))?;
    let parsed = interp::run(text, &tokens).map_err(|(line, m)| err(line, m))?;
    tables::tables(parsed, file).map_err(|(line, m)| err(line, m))
}
