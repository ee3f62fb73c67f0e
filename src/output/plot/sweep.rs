//! The sweep figure (`gridpoll sweep --plot`): cost against a swept parameter, one line per
//! scheduler with its 95 % CI shaded.

use super::*;

/// Cost against a swept parameter: one line per scheduler (mean, with its 95 % CI shaded and
/// a marker at every grid point). Non-finite values (a scheduler that refused a point) are gaps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SweepFigure {
    /// Figure title.
    pub title: String,
    /// Subtitle (scenario, runs, seed).
    pub subtitle: String,
    /// x-axis label (the swept path).
    pub x_desc: String,
    /// y-axis label.
    pub y_desc: String,
    /// One band per line: `x` = parameter values, `mean`/`lo`/`hi` = cost and CI.
    pub lines: Vec<Band>,
}

/// Writes a [`SweepFigure`] as PNG to `path` (temporary name, then rename).
pub fn write_sweep_figure(fig: &SweepFigure, path: &Path) -> Result<(), PlotError> {
    ensure_fonts()?;
    if fig.lines.is_empty() {
        return Err(PlotError::InvalidData(
            "a sweep figure needs at least one line".into(),
        ));
    }
    for l in &fig.lines {
        let n = l.x.len();
        if l.mean.len() != n || l.lo.len() != n || l.hi.len() != n {
            return Err(PlotError::InvalidData(format!(
                "sweep line {:?} has x/mean/lo/hi of lengths {}/{}/{}/{}",
                l.label,
                n,
                l.mean.len(),
                l.lo.len(),
                l.hi.len()
            )));
        }
    }
    let (w, h) = (WIDTH, 800);
    let (bw, bh) = (w * SUPERSAMPLE, h * SUPERSAMPLE);
    let mut big = vec![255u8; bw as usize * bh as usize * 3];
    let drawn = (|| -> Result<(), String> {
        let root = BitMapBackend::with_buffer(&mut big, (bw, bh)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw_sweep(
            &root,
            fig,
            Theme {
                s: SUPERSAMPLE as f64,
            },
        )
        .map_err(|e| e.0)?;
        root.present().map_err(|e| e.to_string())
    })();
    drawn.map_err(|message| PlotError::Render {
        path: path.to_path_buf(),
        message,
    })?;
    write_png(path, w, h, &downsample(&big, bw, bh, SUPERSAMPLE))
}

pub(super) fn draw_sweep<DB: DrawingBackend>(
    root: &Area<DB>,
    fig: &SweepFigure,
    th: Theme,
) -> Result<(), DrawError> {
    let body = title_block(root, &fig.title, &fig.subtitle, th)?;
    let xs = fig.lines.iter().flat_map(|l| l.x.iter().copied());
    let x_range = value_range(xs, false, 0.03);
    let ys = fig
        .lines
        .iter()
        .flat_map(|l| l.mean.iter().chain(&l.lo).chain(&l.hi).copied());
    let y_range = value_range(ys, false, 0.05);
    let mut p = LinePanel::new(x_range, y_range);
    p.x_desc = Some(fig.x_desc.clone());
    p.y_desc = Some(fig.y_desc.clone());
    let mut entries = Vec::new();
    for (j, l) in fig.lines.iter().enumerate() {
        let color = scheduler_color(j);
        p.shades.push(Shade {
            band: l.clone(),
            color,
        });
        let series = Series {
            label: l.label.clone(),
            x: l.x.clone(),
            y: l.mean.clone(),
        };
        p.lines.push(Line {
            series: series.clone(),
            color,
            width: 2.6,
            dash: scheduler_dash(j),
        });
        p.markers.push(Markers { series, color });
        entries.push(LegendEntry::new(
            Key::Band {
                color,
                dash: scheduler_dash(j),
            },
            l.label.clone(),
        ));
    }
    p.legend = LegendPlace::Auto(entries);
    draw_line_panel(&body.margin(0, th.px(10.0), th.px(10.0), 0), &p, th)
}
