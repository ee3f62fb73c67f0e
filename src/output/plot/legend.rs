//! Legends: boxes of coloured samples with labels, placed where they cover no data.

use super::*;

#[derive(Clone, Debug)]
pub(super) enum Key {
    Line {
        color: RGBColor,
        width: f64,
        dash: Dash,
    },
    /// A shaded band with its mean line.
    Band {
        color: RGBColor,
        dash: Dash,
    },
    Patch(RGBColor),
    Marker(RGBColor),
}

#[derive(Clone, Debug)]
pub(super) struct LegendEntry {
    pub(super) key: Key,
    pub(super) label: String,
}

impl LegendEntry {
    pub(super) fn new(key: Key, label: impl Into<String>) -> Self {
        LegendEntry {
            key,
            label: label.into(),
        }
    }
}

pub(super) const KEY_W: f64 = 38.0;
pub(super) const LEGEND_ROW: f64 = 26.0;
pub(super) const LEGEND_PAD: f64 = 10.0;

/// Draws a dashed or solid horizontal or sloped path in pixel coordinates.
pub(super) fn draw_pixel_path<DB: DrawingBackend>(
    area: &Area<DB>,
    pts: &[(i32, i32)],
    style: ShapeStyle,
    dash: Dash,
    th: Theme,
) -> Result<(), DrawError> {
    match dash.pattern() {
        None => area.draw(&plotters::element::PathElement::new(pts.to_vec(), style))?,
        Some((d, g)) => {
            let series = DashedLineSeries::new(pts.iter().copied(), th.px(d), th.px(g), style);
            for e in series {
                area.draw(&e)?;
            }
        }
    }
    Ok(())
}

pub(super) fn draw_key<DB: DrawingBackend>(
    area: &Area<DB>,
    key: &Key,
    (x, y): (i32, i32),
    th: Theme,
) -> Result<(), DrawError> {
    let w = th.px(KEY_W - 8.0);
    let cy = y + th.px(LEGEND_ROW / 2.0);
    match *key {
        Key::Line { color, width, dash } => draw_pixel_path(
            area,
            &[(x, cy), (x + w, cy)],
            th.line(color, width),
            dash,
            th,
        )?,
        Key::Band { color, dash } => {
            let hgt = th.px(8.0);
            area.draw(&Rectangle::new(
                [(x, cy - hgt), (x + w, cy + hgt)],
                color.mix(0.22).filled(),
            ))?;
            draw_pixel_path(area, &[(x, cy), (x + w, cy)], th.line(color, 2.5), dash, th)?;
        }
        Key::Patch(color) => {
            let hgt = th.px(8.0);
            area.draw(&Rectangle::new(
                [(x + th.px(4.0), cy - hgt), (x + w - th.px(4.0), cy + hgt)],
                color.filled(),
            ))?;
        }
        Key::Marker(color) => {
            area.draw(&Circle::new(
                (x + w / 2, cy),
                th.px(4.5),
                th.line(color, 1.8),
            ))?;
        }
    }
    Ok(())
}

/// Size of a one-column legend box.
pub(super) fn legend_size<DB: DrawingBackend>(
    area: &Area<DB>,
    entries: &[LegendEntry],
    th: Theme,
) -> Result<(i32, i32), DrawError> {
    let style = th.text(F_LEGEND, INK);
    let mut w = 0;
    for e in entries {
        w = w.max(text_size(area, &e.label, &style)?.0);
    }
    let w = w + th.px(KEY_W + 2.0 * LEGEND_PAD);
    let h = th.px(entries.len() as f64 * LEGEND_ROW + 2.0 * LEGEND_PAD - 4.0);
    Ok((w, h))
}

/// A one-column legend with its top-left corner at `at` (area pixels).
pub(super) fn draw_legend<DB: DrawingBackend>(
    area: &Area<DB>,
    entries: &[LegendEntry],
    at: (i32, i32),
    frame: bool,
    th: Theme,
) -> Result<(), DrawError> {
    let (w, h) = legend_size(area, entries, th)?;
    if frame {
        area.draw(&Rectangle::new(
            [at, (at.0 + w, at.1 + h)],
            WHITE.mix(0.92).filled(),
        ))?;
        area.draw(&Rectangle::new(
            [at, (at.0 + w, at.1 + h)],
            th.line(RGBColor(190, 190, 190), 1.0),
        ))?;
    }
    let style = th
        .text(F_LEGEND, INK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (r, e) in entries.iter().enumerate() {
        let y = at.1 + th.px(LEGEND_PAD - 2.0 + r as f64 * LEGEND_ROW);
        draw_key(area, &e.key, (at.0 + th.px(LEGEND_PAD), y), th)?;
        area.draw_text(
            &e.label,
            &style,
            (
                at.0 + th.px(LEGEND_PAD + KEY_W),
                y + th.px(LEGEND_ROW / 2.0),
            ),
        )?;
    }
    Ok(())
}

/// A legend laid out in rows across `width` pixels starting at `at`; returns its height.
pub(super) fn draw_legend_row<DB: DrawingBackend>(
    area: &Area<DB>,
    entries: &[LegendEntry],
    at: (i32, i32),
    width: i32,
    th: Theme,
) -> Result<i32, DrawError> {
    let style = th
        .text(F_LEGEND, INK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let gap = th.px(26.0);
    let (mut x, mut y) = (at.0, at.1);
    for e in entries {
        let w = th.px(KEY_W) + text_size(area, &e.label, &style)?.0;
        if x > at.0 && x + w > at.0 + width {
            x = at.0;
            y += th.px(LEGEND_ROW);
        }
        draw_key(area, &e.key, (x, y), th)?;
        area.draw_text(
            &e.label,
            &style,
            (x + th.px(KEY_W), y + th.px(LEGEND_ROW / 2.0)),
        )?;
        x += w + gap;
    }
    Ok(y - at.1 + th.px(LEGEND_ROW))
}

/// Picks the corner of the plotting area whose legend box covers the fewest data pixels.
/// `obstacles` are data points in backend pixels; returns the box's top-left in area pixels.
pub(super) fn place_legend<DB: DrawingBackend>(
    area: &Area<DB>,
    plot: (std::ops::Range<i32>, std::ops::Range<i32>),
    obstacles: &[(i32, i32)],
    size: (i32, i32),
    th: Theme,
) -> (i32, i32) {
    let base = area.get_base_pixel();
    let m = th.px(12.0);
    let (xr, yr) = plot;
    let corners = [
        (xr.end - m - size.0, yr.start + m),              // upper right
        (xr.start + m, yr.start + m),                     // upper left
        (xr.end - m - size.0, yr.end - m - size.1),       // lower right
        (xr.start + m, yr.end - m - size.1),              // lower left
        ((xr.start + xr.end - size.0) / 2, yr.start + m), // top centre
    ];
    let pad = th.px(6.0);
    let mut best = (usize::MAX, corners[0]);
    for &c in &corners {
        let hits = obstacles
            .iter()
            .filter(|&&(x, y)| {
                x >= c.0 - pad
                    && x <= c.0 + size.0 + pad
                    && y >= c.1 - pad
                    && y <= c.1 + size.1 + pad
            })
            .count();
        if hits < best.0 {
            best = (hits, c);
        }
    }
    (best.1 .0 - base.0, best.1 .1 - base.1)
}
