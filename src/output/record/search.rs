//! The branch and bound's anytime curve in a recording: the incumbent and
//! the proven lower bound against wall time, as two series on their own
//! timeline, with the final gap as text. Declared from `blueprint.rs`
//! (`#[path]`), which draws the "Search" tab for it.
//!
//! | entity path | archetype | timeline | content |
//! |---|---|---|---|
//! | `<s>/search/incumbent` | Scalars + SeriesLines | `search_time` | objective of the best schedule found |
//! | `<s>/search/bound` | Scalars + SeriesLines | `search_time` | proven lower bound on the optimum |
//! | `<s>/search/summary` | TextDocument, static | – | final incumbent, bound, gap, points |

use super::super::*;

/// Timeline of the search curve: seconds since the search started.
pub const SEARCH_TIMELINE: &str = "search_time";

/// Colour of the incumbent curve (the bound uses the relaxation's colour).
const INCUMBENT_COLOR: [u8; 3] = [214, 39, 40];

impl Recorder {
    /// Logs the `(seconds, incumbent, bound)` points of scheduler `name`'s
    /// search (the `trace` of `optimal`), in time order.
    pub fn log_search(
        &mut self,
        name: &str,
        points: &[(f64, f64, f64)],
    ) -> Result<(), RecordError> {
        if points.is_empty() {
            return Err(invalid(name, "the search trace has no points"));
        }
        if points
            .iter()
            .any(|&(s, i, b)| !(s.is_finite() && i.is_finite() && b.is_finite()))
        {
            return Err(invalid(name, "the search trace has non-finite values"));
        }
        if points.windows(2).any(|w| w[1].0 < w[0].0) {
            return Err(invalid(name, "the search trace is not in time order"));
        }
        self.begin()?;
        let secs: Vec<f64> = points.iter().map(|p| p.0).collect();
        for (leaf, label, color, width, values) in [
            (
                "incumbent",
                format!("{name} incumbent"),
                rgb(INCUMBENT_COLOR),
                2.0,
                points.iter().map(|p| p.1).collect::<Vec<f64>>(),
            ),
            (
                "bound",
                format!("{name} proven lower bound"),
                rgb(BOUND_COLOR),
                2.0,
                points.iter().map(|p| p.2).collect(),
            ),
        ] {
            let path = format!("{name}/search/{leaf}");
            self.line_style(&path, &label, color, width)?;
            let cols = rerun::Scalars::new(values)
                .columns_of_unit_batches()
                .map_err(|e| self.err(e))?;
            self.rec()
                .send_columns(
                    path.as_str(),
                    [rerun::TimeColumn::new_duration_secs(
                        SEARCH_TIMELINE,
                        secs.iter().copied(),
                    )],
                    cols,
                )
                .map_err(|e| self.err(e))?;
        }
        let &(s, inc, lb) = points.last().expect("nonempty");
        let gap = if lb > 0.0 {
            format!("{:.4} %", 100.0 * (inc - lb) / lb)
        } else {
            "n/a".to_string()
        };
        self.text_static(
            &format!("{name}/search/summary"),
            &format!(
                "incumbent {inc}\nproven lower bound {lb}\ngap 100·(incumbent − bound)/bound = {gap}\n\
                 after {s:.3} s, {} points",
                points.len()
            ),
            false,
        )?;
        Ok(())
    }
}
