//! Fig. 5: RMS estimation error per voltage against the filter's `√P_ii`, and `trace(P_k)`
//! against the Monte Carlo `Σ RMS²`.

use super::*;

/// Rows and columns of the per-scheduler panel grid (at most three columns).
pub(super) fn grid_shape(s: usize) -> (usize, usize) {
    let s = s.max(1);
    let rows = s.div_ceil(3);
    (rows, s.div_ceil(rows))
}

pub(super) fn draw_estimation_error<DB: DrawingBackend>(
    root: &Area<DB>,
    set: &FigureSet,
    th: Theme,
) -> Result<(), DrawError> {
    let body = title_block(
        root,
        "State estimation error",
        &subtitle(
            set,
            &format!(
                "RMS error over {} Monte Carlo runs against the Kalman filter's own prediction",
                set.runs
            ),
        ),
        th,
    )?;
    let k = horizon(set) as f64;
    let n = set.state_names.len();
    let (rows, cols) = grid_shape(set.schedulers.len());
    let (_, bh) = body.dim_in_pixel();
    let top_h = bh as i32 * rows as i32 / (rows as i32 + 1);
    let (top, bottom) = body.split_vertically(top_h);

    // Top: RMS error and sqrt(P_ii) per component, one panel per scheduler.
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
        "RMS error (Monte Carlo)",
    ));
    entries.push(LegendEntry::new(
        Key::Line {
            color: MUTED,
            width: 1.8,
            dash: Dash::Long,
        },
        "√Pᵢᵢ (filter)",
    ));
    let mut trace_entries: Vec<LegendEntry> = set
        .schedulers
        .iter()
        .enumerate()
        .map(|(j, s)| {
            LegendEntry::new(
                Key::Line {
                    color: scheduler_color(j),
                    width: 2.5,
                    dash: scheduler_dash(j),
                },
                s.name.clone(),
            )
        })
        .collect();
    trace_entries.push(LegendEntry::new(
        Key::Line {
            color: MUTED,
            width: 2.5,
            dash: Dash::Solid,
        },
        "trace(Pₖ) (filter)",
    ));
    trace_entries.push(LegendEntry::new(Key::Marker(MUTED), "Σ RMS² (Monte Carlo)"));
    let legend_w = legend_size(&top, &entries, th)?
        .0
        .max(legend_size(&top, &trace_entries, th)?.0)
        + th.px(16.0);
    let (tw, _) = top.dim_in_pixel();
    let (grid_area, legend_area) = top.split_horizontally(tw as i32 - legend_w);
    draw_legend(&legend_area, &entries, (0, th.px(40.0)), false, th)?;
    let values = set.schedulers.iter().flat_map(|s| {
        s.error_rms
            .iter()
            .flatten()
            .copied()
            .chain(s.variance.iter().flatten().map(|v| v.max(0.0).sqrt()))
    });
    let y_range = value_range(values, true, 0.05);
    let cells = grid_area
        .margin(0, 0, th.px(10.0), 0)
        .split_evenly((rows, cols));
    for (j, (s, area)) in set.schedulers.iter().zip(&cells).enumerate() {
        let mut p = LinePanel::new((0.0, k), y_range);
        p.caption = Some(s.name.clone());
        if j % cols == 0 {
            p.y_desc = Some(with_unit("RMS error", &set.unit));
        }
        p.x_desc = Some("time slot k".into());
        for i in 0..n {
            let (x, y) = component_series(&s.variance, i, 1);
            let y = y.into_iter().map(|v| v.max(0.0).sqrt()).collect();
            p.lines.push(Line {
                series: Series {
                    label: format!("√P {}", set.state_names[i]),
                    x,
                    y,
                },
                color: component_color(i),
                width: 1.8,
                dash: Dash::Long,
            });
        }
        for i in 0..n {
            let (x, y) = component_series(&s.error_rms, i, 0);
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

    // Bottom: trace(P_k) per scheduler, with the Monte Carlo sum of squared RMS errors.
    let values = set.schedulers.iter().flat_map(|s| {
        s.trace_p.iter().copied().chain(
            s.error_rms
                .iter()
                .skip(1)
                .map(|r| r.iter().map(|e| e * e).sum::<f64>()),
        )
    });
    let mut p = LinePanel::new((0.0, k), value_range(values, true, 0.05));
    p.caption = Some("trace(Pₖ): total error variance".into());
    p.x_desc = Some("time slot k".into());
    p.y_desc = Some(with_unit_squared("trace(Pₖ)", &set.unit));
    for (j, s) in set.schedulers.iter().enumerate() {
        p.lines.push(Line {
            series: Series {
                label: s.name.clone(),
                x: (1..=s.trace_p.len()).map(|k| k as f64).collect(),
                y: s.trace_p.clone(),
            },
            color: scheduler_color(j),
            width: 2.5,
            dash: scheduler_dash(j),
        });
        p.markers.push(Markers {
            series: Series {
                label: format!("{} Monte Carlo", s.name),
                x: (1..s.error_rms.len()).map(|k| k as f64).collect(),
                y: s.error_rms
                    .iter()
                    .skip(1)
                    .map(|r| r.iter().map(|e| e * e).sum())
                    .collect(),
            },
            color: scheduler_color(j),
        });
    }
    let (bottom_plot, bottom_legend) = bottom.split_horizontally(tw as i32 - legend_w);
    draw_legend(&bottom_legend, &trace_entries, (0, th.px(40.0)), false, th)?;
    draw_line_panel(&bottom_plot.margin(th.px(8.0), 0, th.px(10.0), 0), &p, th)
}
