//! `BusCoords FILE`: the x, y of buses as the feeder's drawing places them
//! (`bus, x, y` a line, commas or blanks between), read through the same
//! [`DssSource`] as the scripts. They change nothing in the network; the
//! recording's Feeder tab draws the buses there.

use super::{DssError, DssSource, Origin};
use std::path::Path;

/// A bus's drawing position as a coordinates file gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct BusCoord {
    /// Lower case, as OpenDSS compares bus names.
    pub bus: String,
    pub xy: [f64; 2],
}

/// Most coordinates read over all files (a bound like the reader's others).
const MAX_COORDS: usize = 1_000_000;

/// The coordinates in `path`: `bus, x, y` a line (commas, blanks or tabs
/// between), blank lines and `!`/`//` comments skipped, further columns
/// ignored as OpenDSS ignores them. A line without a bus and two finite
/// numbers is refused with its file and line; a file that cannot be read,
/// at the command `at` that names it.
pub(super) fn read(
    src: &dyn DssSource,
    path: &Path,
    at: &Origin,
) -> Result<Vec<BusCoord>, DssError> {
    let file = path.display().to_string();
    let text = src.read(path).map_err(|e| DssError {
        file: at.file.clone(),
        line: at.line,
        message: format!("BusCoords: cannot read `{file}`: {e}"),
    })?;
    let mut out = Vec::new();
    for (k, raw) in text.split('\n').enumerate() {
        let line = raw.trim_end_matches('\r');
        let line = [line.find('!'), line.find("//")]
            .into_iter()
            .flatten()
            .min()
            .map_or(line, |c| &line[..c]);
        let mut fields = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|f| !f.is_empty());
        let Some(bus) = fields.next() else { continue };
        let number = |f: Option<&str>, what: &str| -> Result<f64, DssError> {
            let located = |message: String| DssError {
                file: file.clone(),
                line: k + 1,
                message,
            };
            let f = f.ok_or_else(|| located(format!("bus `{bus}` has no {what}")))?;
            f.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| located(format!("bus `{bus}`: {what} `{f}` is not a finite number")))
        };
        let x = number(fields.next(), "x")?;
        let y = number(fields.next(), "y")?;
        if out.len() == MAX_COORDS {
            return Err(DssError {
                file: file.clone(),
                line: k + 1,
                message: format!("more than {MAX_COORDS} bus coordinates"),
            });
        }
        out.push(BusCoord {
            bus: bus.to_ascii_lowercase(),
            xy: [x, y],
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    struct One(&'static str);
    impl DssSource for One {
        fn read(&self, _: &Path) -> Result<String, String> {
            Ok(self.0.to_string())
        }
    }

    fn parse(text: &'static str) -> Result<Vec<BusCoord>, String> {
        let at = Origin {
            file: "main.dss".into(),
            line: 7,
        };
        read(&One(text), &PathBuf::from("xy.csv"), &at).map_err(|e| e.to_string())
    }

    #[test]
    fn commas_blanks_comments_and_case_are_read_as_opendss_reads_them() {
        let c = parse(
            "SourceBus, 200, 400\n\n! a comment\n650 200\t350 // tail\r\n611,-1e2,0.5,extra\n",
        )
        .unwrap();
        let got: Vec<(&str, [f64; 2])> = c.iter().map(|b| (b.bus.as_str(), b.xy)).collect();
        assert_eq!(
            got,
            vec![
                ("sourcebus", [200.0, 400.0]),
                ("650", [200.0, 350.0]),
                ("611", [-100.0, 0.5])
            ]
        );
    }

    #[test]
    fn a_line_without_two_numbers_names_its_file_and_line() {
        assert_eq!(
            parse("a, 1, 2\nb, 3\n").unwrap_err(),
            "xy.csv:2: bus `b` has no y"
        );
        assert_eq!(
            parse("a, 1, x\n").unwrap_err(),
            "xy.csv:1: bus `a`: y `x` is not a finite number"
        );
        assert!(parse("a, inf, 1\n").unwrap_err().contains("x `inf`"));
    }
}
