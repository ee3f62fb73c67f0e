//! Fig. 6: one voltage under every scheduler, overlaid.

use super::*;

/// The component of Fig. 6 and whether it was picked automatically.
pub(super) fn transition_component(set: &FigureSet) -> (usize, bool) {
    if let Some(c) = set.transition_state {
        return (c, false);
    }
    let x0 = &set.schedulers[0].state[0];
    let mut best = 0;
    for (i, v) in x0.iter().enumerate() {
        if v.abs() > x0[best].abs() || !x0[best].is_finite() {
            best = i;
        }
    }
    (best, true)
}

pub(super) fn draw_transition<DB: DrawingBackend>(
    root: &Area<DB>,
    set: &FigureSet,
    th: Theme,
) -> Result<(), DrawError> {
    let (c, auto) = transition_component(set);
    let name = &set.state_names[c];
    let why = if auto {
        format!(
            "{name} has the largest initial deviation (|Δx₀| = {})",
            fmt_sig(set.schedulers[0].state[0][c].abs())
        )
    } else {
        format!("{name} as requested")
    };
    let body = title_block(
        root,
        &format!("Voltage state transition of {name}"),
        &subtitle(set, &format!("one closed-loop run per scheduler; {why}")),
        th,
    )?;
    let k = horizon(set) as f64;
    let values = set
        .schedulers
        .iter()
        .flat_map(|s| s.state.iter().map(|r| r[c]));
    let mut p = LinePanel::new((0.0, k), value_range(values, true, 0.06));
    p.x_desc = Some("time slot k".into());
    p.y_desc = Some(with_unit(&format!("deviation of {name}"), &set.unit));
    p.zero_line = true;
    let mut entries = Vec::new();
    for (j, s) in set.schedulers.iter().enumerate() {
        let (x, y) = component_series(&s.state, c, 0);
        p.lines.push(Line {
            series: Series {
                label: s.name.clone(),
                x,
                y,
            },
            color: scheduler_color(j),
            width: 2.8,
            dash: scheduler_dash(j),
        });
        entries.push(LegendEntry::new(
            Key::Line {
                color: scheduler_color(j),
                width: 2.8,
                dash: scheduler_dash(j),
            },
            s.name.clone(),
        ));
    }
    p.legend = LegendPlace::Auto(entries);
    draw_line_panel(&body.margin(0, th.px(10.0), th.px(10.0), 0), &p, th)
}
