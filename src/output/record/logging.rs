//! The few ways the recorder writes: series over the timeline, styled lines, static text, and
//! the recording's metadata.

use super::*;

// ---------------------------------------------------------------------------
// Logging helpers

pub(super) fn steps(from: usize, len: usize) -> Vec<i64> {
    (from..from + len).map(|k| k as i64).collect()
}

impl Recorder {
    /// A scalar series in one chunk: `values[idx]` at step `steps[idx]`.
    pub(super) fn series(
        &self,
        path: &str,
        steps: Vec<i64>,
        values: Vec<f64>,
    ) -> Result<(), RecordError> {
        let cols = rerun::Scalars::new(values)
            .columns_of_unit_batches()
            .map_err(|e| self.err(e))?;
        self.rec()
            .send_columns(
                path,
                [rerun::TimeColumn::new_sequence(TIMELINE, steps)],
                cols,
            )
            .map_err(|e| self.err(e))
    }

    /// A family of series in one entity: `rows[r]` (one value per instance) at step
    /// `from + r`, drawn as lines named `names` with one colour each and width `width`;
    /// only the instances where `visible` is true are drawn at first (all when `None`),
    /// the others stay in the legend — up to [`NETWORK_SCALE`] instances: above it only the
    /// visible ones are logged (a heat map or the JSON holds every state).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn family<'r>(
        &self,
        path: &str,
        names: Vec<String>,
        colors: Vec<rerun::Color>,
        width: f32,
        visible: Option<&[bool]>,
        from: usize,
        rows: impl ExactSizeIterator<Item = &'r [f64]>,
    ) -> Result<(), RecordError> {
        if let Some(v) = visible.filter(|_| names.len() > NETWORK_SCALE) {
            let keep: Vec<usize> = (0..names.len()).filter(|&i| v[i]).collect();
            let names = keep.iter().map(|&i| names[i].clone()).collect();
            let colors = keep.iter().map(|&i| colors[i]).collect();
            let rows: Vec<Vec<f64>> = rows.map(|r| keep.iter().map(|&i| r[i]).collect()).collect();
            return self.family(
                path,
                names,
                colors,
                width,
                None,
                from,
                rows.iter().map(Vec::as_slice),
            );
        }
        let n = names.len();
        let mut style = rerun::SeriesLines::new()
            .with_names(names)
            .with_colors(colors)
            .with_widths(vec![width; n]);
        if let Some(v) = visible {
            style = style.with_visible_series(v.iter().copied());
        }
        self.rec()
            .log_static(path, &style)
            .map_err(|e| self.err(e))?;
        self.family_values(path, n, from, rows)
    }

    /// The values of a family (see [`Recorder::family`]) in one chunk.
    pub(super) fn family_values<'r>(
        &self,
        path: &str,
        n: usize,
        from: usize,
        rows: impl ExactSizeIterator<Item = &'r [f64]>,
    ) -> Result<(), RecordError> {
        let len = rows.len();
        let mut flat = Vec::with_capacity(n * len);
        for r in rows {
            flat.extend_from_slice(&r[..n]);
        }
        let cols = rerun::Scalars::new(flat)
            .columns(std::iter::repeat_n(n, len))
            .map_err(|e| self.err(e))?;
        self.rec()
            .send_columns(
                path,
                [rerun::TimeColumn::new_sequence(TIMELINE, steps(from, len))],
                cols,
            )
            .map_err(|e| self.err(e))
    }

    pub(super) fn line_style(
        &self,
        path: &str,
        name: &str,
        color: rerun::Color,
        width: f32,
    ) -> Result<(), RecordError> {
        self.rec()
            .log_static(
                path,
                &rerun::SeriesLines::new()
                    .with_names([name])
                    .with_colors([color])
                    .with_widths([width]),
            )
            .map_err(|e| self.err(e))
    }

    pub(super) fn styled_line(
        &self,
        path: &str,
        name: &str,
        color: rerun::Color,
        width: f32,
        steps: Vec<i64>,
        values: Vec<f64>,
    ) -> Result<(), RecordError> {
        self.line_style(path, name, color, width)?;
        self.series(path, steps, values)
    }

    pub(super) fn text_static(
        &self,
        path: &str,
        text: &str,
        markdown: bool,
    ) -> Result<(), RecordError> {
        let doc = if markdown {
            rerun::TextDocument::from_markdown(text)
        } else {
            rerun::TextDocument::new(text)
        };
        self.rec().log_static(path, &doc).map_err(|e| self.err(e))
    }

    pub(super) fn log_meta(&mut self, meta: &RecordingMeta) -> Result<(), RecordError> {
        let sensors = meta
            .sensor_names
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let entity = format!("S{}", i + 1);
                if *s == entity {
                    format!("`{s}`")
                } else {
                    format!("`{s}` (entity `{entity}`)")
                }
            })
            .collect::<Vec<_>>()
            .join(", ");
        let doc = format!(
            "# {}\n\n* seed: `{}`\n* gridpoll version: `{}`\n* sensors: {}\n\n## Scenario (TOML)\n\n```toml\n{}\n```\n",
            if meta.scenario_name.is_empty() {
                "scenario"
            } else {
                &meta.scenario_name
            },
            meta.seed,
            meta.version,
            if sensors.is_empty() { "none" } else { &sensors },
            meta.scenario_text.trim_end()
        );
        self.text_static("meta/scenario", &doc, true)?;
        self.text_static("meta/seed", &meta.seed.to_string(), false)?;
        self.text_static("meta/version", &meta.version, false)
    }
}
