//! The relaxed weights heatmap: sensors × slots, viridis with a colour bar.

use super::*;

pub(super) fn draw_relaxed<DB: DrawingBackend>(
    root: &Area<DB>,
    set: &FigureSet,
    th: Theme,
) -> Result<(), DrawError> {
    let Some(w) = &set.relaxed_weights else {
        return Ok(());
    };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in w.iter().flatten().filter(|v| v.is_finite()) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let (c0, c1) = if lo >= -1e-9 && hi <= 1.0 + 1e-9 {
        (0.0, 1.0)
    } else if hi - lo < 1e-12 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    };
    let body = title_block(
        root,
        "Relaxed selection weights",
        &subtitle(
            set,
            &format!(
                "weight of each sensor in each slot from the convex relaxation; range [{}, {}]",
                fmt_sig(lo),
                fmt_sig(hi)
            ),
        ),
        th,
    )?;
    let k = w[0].len();
    let n = w.len();
    let (bw, _) = body.dim_in_pixel();
    let name_style = th
        .bold(F_PANEL, INK)
        .pos(Pos::new(HPos::Right, VPos::Center));
    let mut name_w = 0;
    for s in &set.sensor_names {
        name_w = name_w.max(text_size(&body, s, &name_style)?.0);
    }
    let x0 = th.px(24.0) + name_w.max(th.px(40.0)) + th.px(14.0);
    let x1 = bw as i32 - th.px(30.0);
    let cell = (x1 - x0) as f64 / k as f64;
    let row_h = th.px(42.0);
    let y0 = th.px(22.0);
    let na = RGBColor(200, 200, 200);
    for (i, row) in w.iter().enumerate() {
        let y = y0 + i as i32 * row_h;
        body.draw_text(
            &set.sensor_names[i],
            &name_style,
            (x0 - th.px(12.0), y + row_h / 2),
        )?;
        for (t, &v) in row.iter().enumerate() {
            let cx0 = x0 + (t as f64 * cell).round() as i32;
            let cx1 = x0 + ((t + 1) as f64 * cell).round() as i32;
            let color = if v.is_finite() {
                viridis((v - c0) / (c1 - c0))
            } else {
                na
            };
            body.draw(&Rectangle::new(
                [(cx0, y), (cx1, y + row_h)],
                color.filled(),
            ))?;
        }
    }
    let grid_bottom = y0 + n as i32 * row_h;
    body.draw(&Rectangle::new(
        [(x0, y0), (x1, grid_bottom)],
        th.line(AXIS, 1.0),
    ))?;
    slot_axis(&body, k, (x0, x1), grid_bottom, th)?;

    // Colour bar, horizontal, under the axis.
    let cb_y = grid_bottom + th.px(82.0);
    let cb_w = th.px(420.0);
    let cb_x0 = x0;
    let cb_h = th.px(18.0);
    for p in 0..cb_w {
        let t = p as f64 / (cb_w - 1).max(1) as f64;
        body.draw(&Rectangle::new(
            [(cb_x0 + p, cb_y), (cb_x0 + p + 1, cb_y + cb_h)],
            viridis(t).filled(),
        ))?;
    }
    body.draw(&Rectangle::new(
        [(cb_x0, cb_y), (cb_x0 + cb_w, cb_y + cb_h)],
        th.line(AXIS, 1.0),
    ))?;
    let step = nice_step(c1 - c0, 5);
    let tick_style = th.text(F_TICK, INK).pos(Pos::new(HPos::Center, VPos::Top));
    let mut v = (c0 / step).ceil() * step;
    while v <= c1 + step * 1e-9 {
        let px = cb_x0 + (((v - c0) / (c1 - c0)) * cb_w as f64).round() as i32;
        body.draw(&plotters::element::PathElement::new(
            vec![(px, cb_y + cb_h), (px, cb_y + cb_h + th.px(5.0))],
            th.line(AXIS, 1.2),
        ))?;
        body.draw_text(
            &fmt_tick(v, step),
            &tick_style,
            (px, cb_y + cb_h + th.px(7.0)),
        )?;
        v += step;
    }
    let label_style = th.text(F_AXIS, INK).pos(Pos::new(HPos::Left, VPos::Center));
    let unit_range = (c0, c1) == (0.0, 1.0);
    body.draw_text(
        if unit_range {
            "relaxed weight (0 = never, 1 = always selected)"
        } else {
            "relaxed weight"
        },
        &label_style,
        (cb_x0 + cb_w + th.px(24.0), cb_y + cb_h / 2),
    )?;
    Ok(())
}
