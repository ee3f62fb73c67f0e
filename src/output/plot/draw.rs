//! Drawing primitives every figure shares: panels, axes, titles and text.

use super::*;

/// An error while drawing; carries plotters' message.
#[derive(Debug)]
pub(super) struct DrawError(pub(super) String);

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for DrawError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        DrawError(e.to_string())
    }
}
impl fmt::Display for DrawError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

pub(super) type Area<DB> = DrawingArea<DB, Shift>;
pub(super) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

pub(super) fn text_size<DB: DrawingBackend>(
    area: &Area<DB>,
    text: &str,
    style: &TextStyle,
) -> Result<(i32, i32), DrawError> {
    let (w, h) = area.estimate_text_size(text, style)?;
    Ok((w as i32, h as i32))
}

/// Title and subtitle at the top; returns the area below.
pub(super) fn title_block<DB: DrawingBackend>(
    root: &Area<DB>,
    title: &str,
    subtitle: &str,
    th: Theme,
) -> Result<Area<DB>, DrawError> {
    let (top, rest) = root.split_vertically(th.px(TITLE_H));
    draw_title(&top, title, subtitle, th)?;
    Ok(rest)
}

pub(super) fn draw_title<DB: DrawingBackend>(
    top: &Area<DB>,
    title: &str,
    subtitle: &str,
    th: Theme,
) -> Result<(), DrawError> {
    top.draw_text(title, &th.bold(F_TITLE, INK), (th.px(24.0), th.px(14.0)))?;
    // A long scenario name must not run off the figure: shrink the subtitle, then cut it.
    let room = top.dim_in_pixel().0 as i32 - th.px(48.0);
    let mut size = F_SUBTITLE;
    let mut text = subtitle.to_string();
    while text_size(top, &text, &th.text(size, MUTED))?.0 > room {
        if size > 14.0 {
            size -= 1.0;
        } else {
            let mut chars: Vec<char> = text.chars().collect();
            chars.truncate(chars.len().saturating_sub(2));
            text = chars.into_iter().collect::<String>().trim_end().to_string() + "…";
        }
    }
    top.draw_text(&text, &th.text(size, MUTED), (th.px(24.0), th.px(52.0)))?;
    Ok(())
}

/// A y-axis label shared by stacked panels: rotated, centred in `strip`.
pub(super) fn vertical_label<DB: DrawingBackend>(
    strip: &Area<DB>,
    text: &str,
    th: Theme,
) -> Result<(), DrawError> {
    let style = th
        .text(F_AXIS, INK)
        .transform(FontTransform::Rotate270)
        .pos(Pos::new(HPos::Center, VPos::Center));
    let (w, h) = strip.dim_in_pixel();
    strip.draw_text(text, &style, (w as i32 / 2, h as i32 / 2))?;
    Ok(())
}

/// Splits `pts` into runs of finite points.
pub(super) fn finite_runs(x: &[f64], y: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for (&a, &b) in x.iter().zip(y) {
        if a.is_finite() && b.is_finite() {
            cur.push((a, b));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Padded range of the finite values; `include_zero` keeps 0 inside.
pub(super) fn value_range(
    values: impl Iterator<Item = f64>,
    include_zero: bool,
    pad: f64,
) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    if include_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    if hi - lo < 1e-12 {
        let d = if hi.abs() > 0.0 { hi.abs() * 0.1 } else { 1.0 };
        return (lo - d, hi + d);
    }
    let p = (hi - lo) * pad;
    let lo = if include_zero && lo == 0.0 {
        0.0
    } else {
        lo - p
    };
    (lo, hi + p)
}

/// Horizon K over all schedulers' data.
pub(super) fn horizon(set: &FigureSet) -> usize {
    let mut k = 1;
    for s in &set.schedulers {
        k = k
            .max(s.state.len().saturating_sub(1))
            .max(s.estimate.len().saturating_sub(1))
            .max(s.error_rms.len().saturating_sub(1))
            .max(s.trace_p.len())
            .max(s.variance.len())
            .max(s.sequence.len());
        for &x in &s.cost_band.x {
            if x.is_finite() && x > 0.0 {
                k = k.max(x.ceil() as usize);
            }
        }
    }
    if let Some(w) = &set.relaxed_weights {
        k = k.max(w[0].len());
    }
    k
}

pub(super) fn component_series(rows: &[Vec<f64>], i: usize, k0: usize) -> (Vec<f64>, Vec<f64>) {
    let x = (0..rows.len()).map(|j| (j + k0) as f64).collect();
    let y = rows.iter().map(|r| r[i]).collect();
    (x, y)
}

pub(super) fn with_unit(desc: &str, unit: &str) -> String {
    if unit.trim().is_empty() {
        desc.to_string()
    } else {
        format!("{desc} ({unit})")
    }
}

/// "trace(Pₖ) (p.u.²)", "trace(Pₖ) in (paper units)²", or bare without a unit.
pub(super) fn with_unit_squared(desc: &str, unit: &str) -> String {
    let unit = unit.trim();
    if unit.is_empty() {
        desc.to_string()
    } else if unit.contains(' ') {
        format!("{desc} in ({unit})²")
    } else {
        format!("{desc} ({unit}²)")
    }
}
