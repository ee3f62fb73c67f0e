//! Fig. 4: the cumulative cost `J_k`, Monte Carlo mean and 5–95 % band per scheduler.

use super::*;

pub(super) fn draw_cost<DB: DrawingBackend>(
    root: &Area<DB>,
    set: &FigureSet,
    th: Theme,
) -> Result<(), DrawError> {
    let body = title_block(
        root,
        "Cumulative cost",
        &subtitle(
            set,
            &format!(
                "mean (line) and 5–95 % band (shaded) over {} Monte Carlo runs",
                set.runs
            ),
        ),
        th,
    )?;
    let k = horizon(set) as f64;
    let values = set
        .schedulers
        .iter()
        .flat_map(|s| {
            s.cost_band
                .mean
                .iter()
                .chain(&s.cost_band.lo)
                .chain(&s.cost_band.hi)
        })
        .copied();
    let y_range = value_range(values, true, 0.04);
    let mut p = LinePanel::new((0.0, k), y_range);
    p.x_desc = Some("time slot k".into());
    p.y_desc = Some("cumulative cost Jₖ".into());

    let final_mean = |s: &SchedulerFigureData| {
        s.cost_band
            .mean
            .iter()
            .rev()
            .copied()
            .find(|v| v.is_finite())
    };
    let baseline = set
        .schedulers
        .iter()
        .find(|s| s.name == "round-robin")
        .and_then(final_mean);
    let mut entries = Vec::new();
    for (j, s) in set.schedulers.iter().enumerate() {
        let b = &s.cost_band;
        p.shades.push(Shade {
            band: b.clone(),
            color: scheduler_color(j),
        });
        p.lines.push(Line {
            series: Series {
                label: s.name.clone(),
                x: b.x.clone(),
                y: b.mean.clone(),
            },
            color: scheduler_color(j),
            width: 2.8,
            dash: scheduler_dash(j),
        });
        let mut label = s.name.clone();
        if let Some(v) = final_mean(s) {
            let kk = s
                .cost_band
                .x
                .iter()
                .rev()
                .copied()
                .find(|x| x.is_finite())
                .unwrap_or(0.0);
            label.push_str(&format!(
                ":  mean J{} = {}",
                subscript(kk.round() as i64),
                fmt_sig(v)
            ));
            if let Some(base) = baseline {
                if s.name != "round-robin" && base.abs() > 0.0 {
                    label.push_str(&format!(
                        "  ({} vs round-robin)",
                        fmt_change(v / base - 1.0)
                    ));
                }
            }
        }
        entries.push(LegendEntry::new(
            Key::Band {
                color: scheduler_color(j),
                dash: scheduler_dash(j),
            },
            label,
        ));
    }
    p.legend = LegendPlace::Auto(entries);
    draw_line_panel(&body.margin(0, th.px(10.0), th.px(10.0), 0), &p, th)
}
