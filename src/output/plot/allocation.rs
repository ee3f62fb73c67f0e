//! Table I: slots per sensor per scheduler as grouped bars with counts and shares.

use super::*;

pub(super) fn draw_allocation<DB: DrawingBackend>(
    root: &Area<DB>,
    set: &FigureSet,
    th: Theme,
) -> Result<(), DrawError> {
    let k = horizon(set);
    let (top, body) = root.split_vertically(th.px(TITLE_H));
    let n_sensors = set.sensor_names.len();
    let n_sched = set.schedulers.len();
    let entries: Vec<LegendEntry> = set
        .schedulers
        .iter()
        .enumerate()
        .map(|(j, s)| LegendEntry::new(Key::Patch(scheduler_color(j)), s.name.clone()))
        .collect();
    let (bw, _) = body.dim_in_pixel();
    let legend_h = draw_legend_row(
        &body,
        &entries,
        (th.px(120.0), th.px(4.0)),
        bw as i32 - th.px(140.0),
        th,
    )?;
    let chart_area = body.margin(
        legend_h + th.px(10.0),
        th.px(10.0),
        th.px(10.0),
        th.px(24.0),
    );

    let max = set
        .schedulers
        .iter()
        .flat_map(|s| s.allocation.iter().copied())
        .max()
        .unwrap_or(0);
    let y1 = (max as f64 * 1.16).max(1.0);
    let x_range = -0.5..(n_sensors as f64 - 0.5);
    let mut chart = ChartBuilder::on(&chart_area)
        .x_label_area_size(th.px(62.0))
        .y_label_area_size(th.px(90.0))
        .build_cartesian_2d(x_range, 0.0..y1)?;
    let y_step = nice_step(y1, 8).max(1.0);
    let y_fmt = |v: &f64| fmt_tick(*v, y_step);
    let x_fmt = |_: &f64| String::new();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .x_label_formatter(&x_fmt)
        .y_labels(9)
        .max_light_lines(0)
        .bold_line_style(th.line(GRID, 1.0))
        .axis_style(th.line(AXIS, 1.2))
        .set_all_tick_mark_size(th.px(5.0))
        .label_style(th.text(F_TICK, INK))
        .axis_desc_style(th.text(F_AXIS, INK))
        .y_label_formatter(&y_fmt)
        .x_desc("sensor")
        .y_desc("allocated slots")
        .draw()?;

    let group = 0.8;
    let bar = group / n_sched as f64;
    let gap = bar * 0.06;
    let name_style = th.text(F_AXIS, INK).pos(Pos::new(HPos::Center, VPos::Top));
    let plot_area = chart.plotting_area().strip_coord_spec();
    let base = plot_area.get_base_pixel();
    let cbase = chart_area.get_base_pixel();
    for i in 0..n_sensors {
        let (cx, cy) = chart.backend_coord(&(i as f64, 0.0));
        chart_area.draw_text(
            &set.sensor_names[i],
            &name_style,
            (cx - cbase.0, cy - cbase.1 + th.px(10.0)),
        )?;
    }

    // Bars, then labels: counts in the largest font that fits every bar (none if even the
    // small one does not), shares only if every share fits.
    let bar_px = {
        let (a, _) = chart.backend_coord(&(gap, 0.0));
        let (b, _) = chart.backend_coord(&(bar - gap, 0.0));
        b - a
    };
    let share = |s: &SchedulerFigureData, count: usize| {
        let total: usize = s.allocation.iter().sum();
        (total > 0).then(|| format!("({:.0} %)", 100.0 * count as f64 / total as f64))
    };
    let fits = |style: &TextStyle,
                texts: &mut dyn Iterator<Item = String>,
                slack: f64|
     -> Result<bool, DrawError> {
        for t in texts {
            if text_size(&plot_area, &t, style)?.0 > bar_px + th.px(slack) {
                return Ok(false);
            }
        }
        Ok(true)
    };
    let counts = || {
        set.schedulers
            .iter()
            .flat_map(|s| s.allocation.iter().map(|c| c.to_string()))
    };
    let count_style = [F_TICK, F_TICK - 4.0]
        .into_iter()
        .map(|f| th.bold(f, INK).pos(Pos::new(HPos::Center, VPos::Bottom)))
        .find(|st| fits(st, &mut counts(), 6.0).unwrap_or(false));
    let pct_style = th
        .text(F_TICK - 2.0, MUTED)
        .pos(Pos::new(HPos::Center, VPos::Bottom));
    let show_pct = count_style.is_some()
        && fits(
            &pct_style,
            &mut set
                .schedulers
                .iter()
                .flat_map(|s| s.allocation.iter().filter_map(|&c| share(s, c))),
            10.0,
        )?;
    for (j, s) in set.schedulers.iter().enumerate() {
        for (i, &count) in s.allocation.iter().enumerate() {
            let left = i as f64 - group / 2.0 + j as f64 * bar;
            let right = left + bar;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(left + gap, 0.0), (right - gap, count as f64)],
                scheduler_color(j).filled(),
            )))?;
            let Some(count_style) = &count_style else {
                continue;
            };
            let (cx, top) = chart.backend_coord(&((left + right) / 2.0, count as f64));
            let (cx, mut y) = (cx - base.0, top - base.1 - th.px(4.0));
            if show_pct {
                if let Some(p) = share(s, count) {
                    plot_area.draw_text(&p, &pct_style, (cx, y))?;
                    y -= th.px(18.0);
                }
            }
            plot_area.draw_text(&count.to_string(), count_style, (cx, y))?;
        }
    }
    let what = if show_pct {
        format!("slots given to each sensor over K = {k} slots; share of each scheduler's reports in brackets")
    } else {
        format!("slots given to each sensor over K = {k} slots")
    };
    draw_title(
        &top,
        "Channel allocation per sensor",
        &subtitle(set, &what),
        th,
    )
}
