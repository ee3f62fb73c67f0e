//! The Baran–Wu CSV data (`buses.csv`, `lines.csv`): header-addressed
//! tables parsed into bus and branch records, every bad field named by file,
//! line and column.

use super::{FeederError, Result};
use crate::util::text::one_line;

/// Base voltage of the Baran–Wu data, kV (line to line).
pub const IEEE33_BASE_KV: f64 = 12.66;
/// Base power of the Baran–Wu data, MVA.
pub const IEEE33_BASE_MVA: f64 = 10.0;

/// One row of `buses.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct BusRecord {
    pub bus: usize,
    pub p_kw: f64,
    pub q_kvar: f64,
    /// 1-based line in the file, kept for error messages.
    pub line: usize,
}

/// One row of `lines.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchRecord {
    pub from: usize,
    pub to: usize,
    pub r_ohm: f64,
    pub x_ohm: f64,
    pub in_service: bool,
    /// 1-based line in the file, kept for error messages.
    pub line: usize,
}

// ---------------------------------------------------------------------------
// CSV parsing
// ---------------------------------------------------------------------------

/// A header-addressed CSV table: columns are found by name, so column order
/// and extra columns in the file do not matter.
struct Table<'a> {
    file: &'a str,
    columns: Vec<usize>,
    rows: Vec<(usize, Vec<&'a str>)>,
}

fn read_table<'a>(text: &'a str, file: &'a str, required: &[&str]) -> Result<Table<'a>> {
    let mut header: Option<(usize, Vec<String>)> = None;
    let mut rows = Vec::new();
    for (idx, raw) in text.lines().enumerate() {
        let line_no = idx + 1;
        let line = raw.trim_start_matches('\u{feff}').trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        match &header {
            None => {
                let names: Vec<String> = fields.iter().map(|f| f.to_ascii_lowercase()).collect();
                for (i, n) in names.iter().enumerate() {
                    if names[..i].contains(n) {
                        return Err(FeederError::Field {
                            file: file.to_string(),
                            line: line_no,
                            column: one_line(n),
                            message: "appears twice in the header".into(),
                        });
                    }
                }
                header = Some((line_no, names));
            }
            Some((_, names)) => {
                if fields.len() != names.len() {
                    return Err(FeederError::Row {
                        file: file.to_string(),
                        line: line_no,
                        message: format!(
                            "expected {} comma-separated fields (as in the header), found {}",
                            names.len(),
                            fields.len()
                        ),
                    });
                }
                rows.push((line_no, fields));
            }
        }
    }
    let Some((header_line, names)) = header else {
        return Err(FeederError::Row {
            file: file.to_string(),
            line: 1,
            message: format!("no header line; expected columns {}", required.join(",")),
        });
    };
    let mut columns = Vec::with_capacity(required.len());
    for want in required {
        match names.iter().position(|n| n == want) {
            Some(c) => columns.push(c),
            None => {
                return Err(FeederError::Field {
                    file: file.to_string(),
                    line: header_line,
                    column: (*want).to_string(),
                    message: format!(
                        "missing from the header (found: {})",
                        one_line(&names.join(","))
                    ),
                })
            }
        }
    }
    Ok(Table {
        file,
        columns,
        rows,
    })
}

impl Table<'_> {
    fn field_err(&self, line: usize, column: &str, message: String) -> FeederError {
        FeederError::Field {
            file: self.file.to_string(),
            line,
            column: column.to_string(),
            message,
        }
    }

    fn bus(&self, line: usize, fields: &[&str], k: usize, column: &str) -> Result<usize> {
        let s = fields[self.columns[k]];
        match s.parse::<usize>() {
            Ok(b) if b >= 1 => Ok(b),
            _ => Err(self.field_err(
                line,
                column,
                format!("`{}` is not a bus number (a positive integer)", one_line(s)),
            )),
        }
    }

    fn number(&self, line: usize, fields: &[&str], k: usize, column: &str) -> Result<f64> {
        let s = fields[self.columns[k]];
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.field_err(line, column, format!("`{}` is not finite", one_line(s)))),
            Err(_) => {
                Err(self.field_err(line, column, format!("`{}` is not a number", one_line(s))))
            }
        }
    }
}

/// Parses `buses.csv` text (columns `bus,p_kw,q_kvar`, found by header name).
/// `file` is only used to label errors.
pub fn parse_buses(text: &str, file: &str) -> Result<Vec<BusRecord>> {
    const COLS: [&str; 3] = ["bus", "p_kw", "q_kvar"];
    let t = read_table(text, file, &COLS)?;
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, f) in &t.rows {
        out.push(BusRecord {
            bus: t.bus(*line, f, 0, COLS[0])?,
            p_kw: t.number(*line, f, 1, COLS[1])?,
            q_kvar: t.number(*line, f, 2, COLS[2])?,
            line: *line,
        });
    }
    Ok(out)
}

/// Parses `lines.csv` text (columns `from,to,r_ohm,x_ohm,in_service`).
/// Impedances must be non-negative; `in_service` is 0 or 1.
pub fn parse_lines(text: &str, file: &str) -> Result<Vec<BranchRecord>> {
    const COLS: [&str; 5] = ["from", "to", "r_ohm", "x_ohm", "in_service"];
    let t = read_table(text, file, &COLS)?;
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, f) in &t.rows {
        let r_ohm = t.number(*line, f, 2, COLS[2])?;
        let x_ohm = t.number(*line, f, 3, COLS[3])?;
        for (v, c) in [(r_ohm, COLS[2]), (x_ohm, COLS[3])] {
            if v < 0.0 {
                return Err(t.field_err(*line, c, format!("{v} is negative")));
            }
        }
        let s = f[t.columns[4]];
        let in_service = match s {
            "1" => true,
            "0" => false,
            _ => {
                return Err(t.field_err(
                    *line,
                    COLS[4],
                    format!("`{}` is not 0 or 1", one_line(s)),
                ));
            }
        };
        out.push(BranchRecord {
            from: t.bus(*line, f, 0, COLS[0])?,
            to: t.bus(*line, f, 1, COLS[1])?,
            r_ohm,
            x_ohm,
            in_service,
            line: *line,
        });
    }
    Ok(out)
}
