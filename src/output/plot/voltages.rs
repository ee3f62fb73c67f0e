//! Fig. 3: one closed-loop run, every voltage deviation and its Kalman estimate, one panel
//! per scheduler.

use super::*;

pub(super) fn draw_voltages<DB: DrawingBackend>(
    root: &Area<DB>,
    set: &FigureSet,
    th: Theme,
) -> Result<(), DrawError> {
    let body = title_block(
        root,
        "Voltage state evolution",
        &subtitle(
            set,
            "one closed-loop run per scheduler: true state (solid) and Kalman estimate (dashed)",
        ),
        th,
    )?;
    let k = horizon(set) as f64;
    let values = set
        .schedulers
        .iter()
        .flat_map(|s| s.state.iter().chain(&s.estimate))
        .flatten()
        .copied();
    let y_range = value_range(values, true, 0.06);

    let n = set.state_names.len();
    let mut entries: Vec<LegendEntry> = (0..n)
        .map(|i| {
            LegendEntry::new(
                Key::Line {
                    color: component_color(i),
                    width: 2.5,
                    dash: Dash::Solid,
                },
                set.state_names[i].clone(),
            )
        })
        .collect();
    entries.push(LegendEntry::new(
        Key::Line {
            color: MUTED,
            width: 2.5,
            dash: Dash::Solid,
        },
        "true state Δx",
    ));
    entries.push(LegendEntry::new(
        Key::Line {
            color: MUTED,
            width: 1.8,
            dash: Dash::Long,
        },
        "Kalman estimate",
    ));
    let legend_w = legend_size(&body, &entries, th)?.0 + th.px(16.0);
    let (strip, rest) = body.split_horizontally(th.px(34.0));
    let (w, _) = rest.dim_in_pixel();
    let (panels_area, legend_area) = rest.split_horizontally(w as i32 - legend_w);
    vertical_label(&strip, &with_unit("voltage deviation Δx", &set.unit), th)?;
    draw_legend(&legend_area, &entries, (0, th.px(40.0)), false, th)?;

    let panels_area = panels_area.margin(0, th.px(10.0), 0, 0);
    let panels = panels_area.split_evenly((set.schedulers.len(), 1));
    let last = set.schedulers.len() - 1;
    for (j, (s, area)) in set.schedulers.iter().zip(&panels).enumerate() {
        let mut p = LinePanel::new((0.0, k), y_range);
        p.caption = Some(s.name.clone());
        p.zero_line = true;
        if j == last {
            p.x_desc = Some("time slot k".into());
        }
        for i in 0..n {
            let (x, y) = component_series(&s.estimate, i, 0);
            p.lines.push(Line {
                series: Series {
                    label: format!("{} estimate", set.state_names[i]),
                    x,
                    y,
                },
                color: component_color(i),
                width: 1.8,
                dash: Dash::Long,
            });
        }
        for i in 0..n {
            let (x, y) = component_series(&s.state, i, 0);
            p.lines.push(Line {
                series: Series {
                    label: set.state_names[i].clone(),
                    x,
                    y,
                },
                color: component_color(i),
                width: 2.5,
                dash: Dash::Solid,
            });
        }
        draw_line_panel(area, &p, th)?;
    }
    Ok(())
}
