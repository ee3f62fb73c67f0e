//! The selection timeline: which sensor reports in each slot, one row of numbered cells per
//! scheduler.

use super::*;

/// Draws slot ticks `k = 1..=K` under a cell grid spanning `x0..x1` pixels at height `y`.
pub(super) fn slot_axis<DB: DrawingBackend>(
    area: &Area<DB>,
    k: usize,
    (x0, x1): (i32, i32),
    y: i32,
    th: Theme,
) -> Result<(), DrawError> {
    let cell = (x1 - x0) as f64 / k as f64;
    let step = (nice_step(k as f64, 10) as usize).max(1);
    let style = th.text(F_TICK, INK).pos(Pos::new(HPos::Center, VPos::Top));
    area.draw(&plotters::element::PathElement::new(
        vec![(x0, y), (x1, y)],
        th.line(AXIS, 1.2),
    ))?;
    let mut ticks: Vec<usize> = (step..=k).step_by(step).collect();
    if step > 1 {
        ticks.insert(0, 1);
    }
    for t in ticks {
        let cx = x0 + ((t as f64 - 0.5) * cell).round() as i32;
        area.draw(&plotters::element::PathElement::new(
            vec![(cx, y), (cx, y + th.px(5.0))],
            th.line(AXIS, 1.2),
        ))?;
        area.draw_text(&t.to_string(), &style, (cx, y + th.px(8.0)))?;
    }
    let desc = th.text(F_AXIS, INK).pos(Pos::new(HPos::Center, VPos::Top));
    area.draw_text("time slot k", &desc, ((x0 + x1) / 2, y + th.px(34.0)))?;
    Ok(())
}

pub(super) fn draw_selection<DB: DrawingBackend>(
    root: &Area<DB>,
    set: &FigureSet,
    th: Theme,
) -> Result<(), DrawError> {
    let body = title_block(
        root,
        "Sensor selection per time slot",
        &subtitle(set, "colour and number: the sensor that reports in slot k"),
        th,
    )?;
    let k = horizon(set);
    let (bw, _) = body.dim_in_pixel();
    let name_style = th
        .bold(F_PANEL, INK)
        .pos(Pos::new(HPos::Right, VPos::Center));
    let mut name_w = 0;
    for s in &set.schedulers {
        name_w = name_w.max(text_size(&body, &s.name, &name_style)?.0);
    }
    let x0 = th.px(24.0) + name_w + th.px(14.0);
    let x1 = bw as i32 - th.px(30.0);
    let cell = (x1 - x0) as f64 / k as f64;
    let row_h = th.px(46.0);
    let row_gap = th.px(16.0);
    let y_start = th.px(22.0);
    let gap = th.px(if cell > th.px(8.0) as f64 { 1.5 } else { 0.0 });
    let num_style = |c: RGBColor| {
        th.text(F_TICK - 1.0, if luma(c) > 150.0 { INK } else { WHITE })
            .pos(Pos::new(HPos::Center, VPos::Center))
    };
    let widest_number = text_size(&body, &set.sensor_names.len().to_string(), &num_style(INK))?.0;
    for (j, s) in set.schedulers.iter().enumerate() {
        let y = y_start + j as i32 * (row_h + row_gap);
        body.draw_text(&s.name, &name_style, (x0 - th.px(14.0), y + row_h / 2))?;
        for t in 0..k {
            let cx0 = x0 + (t as f64 * cell).round() as i32;
            let cx1 = x0 + ((t + 1) as f64 * cell).round() as i32;
            let sel = s.sequence.get(t).map(Vec::as_slice).unwrap_or(&[]);
            if sel.is_empty() {
                body.draw(&Rectangle::new(
                    [(cx0 + gap, y), (cx1 - gap, y + row_h)],
                    th.line(RGBColor(200, 200, 200), 1.0),
                ))?;
                continue;
            }
            let m = sel.len() as i32;
            for (q, &sensor) in sel.iter().enumerate() {
                let color = component_color(sensor - 1);
                let sy0 = y + row_h * q as i32 / m;
                let sy1 = y + row_h * (q as i32 + 1) / m;
                body.draw(&Rectangle::new(
                    [
                        (cx0 + gap, sy0 + if q > 0 { gap } else { 0 }),
                        (cx1 - gap, sy1),
                    ],
                    color.filled(),
                ))?;
                let sub_h = sy1 - sy0;
                if widest_number + th.px(4.0) <= cx1 - cx0 && sub_h >= th.px(15.0) {
                    body.draw_text(
                        &sensor.to_string(),
                        &num_style(color),
                        ((cx0 + cx1) / 2, (sy0 + sy1) / 2),
                    )?;
                }
            }
        }
    }
    let axis_y = y_start + set.schedulers.len() as i32 * (row_h + row_gap) - row_gap + th.px(6.0);
    slot_axis(&body, k, (x0, x1), axis_y, th)?;
    let entries: Vec<LegendEntry> = set
        .sensor_names
        .iter()
        .enumerate()
        .map(|(i, n)| LegendEntry::new(Key::Patch(component_color(i)), format!("{} = {n}", i + 1)))
        .collect();
    draw_legend_row(&body, &entries, (x0, axis_y + th.px(70.0)), x1 - x0, th)?;
    Ok(())
}
