//! The figures' style: theme, palettes (Okabe–Ito for voltages and sensors, Paul Tol for
//! schedulers), dashes and number formats, fixed by position so every figure agrees.

use super::*;

/// Sizes are given in final pixels and scaled by the supersampling factor `s`.
#[derive(Clone, Copy)]
pub(super) struct Theme {
    pub(super) s: f64,
}

impl Theme {
    pub(super) fn px(self, v: f64) -> i32 {
        (v * self.s).round() as i32
    }
    pub(super) fn upx(self, v: f64) -> u32 {
        (v * self.s).round().max(0.0) as u32
    }
    pub(super) fn text(self, size: f64, color: RGBColor) -> TextStyle<'static> {
        TextStyle {
            font: FontDesc::new(FontFamily::Name(FAMILY), size * self.s, FontStyle::Normal),
            color: color.to_backend_color(),
            pos: Pos::new(HPos::Left, VPos::Top),
        }
    }
    pub(super) fn bold(self, size: f64, color: RGBColor) -> TextStyle<'static> {
        TextStyle {
            font: FontDesc::new(FontFamily::Name(FAMILY), size * self.s, FontStyle::Bold),
            ..self.text(size, color)
        }
    }
    pub(super) fn line(self, color: RGBColor, width: f64) -> ShapeStyle {
        ShapeStyle {
            color: color.to_rgba(),
            filled: false,
            stroke_width: self.upx(width).max(1),
        }
    }
}

pub(super) const INK: RGBColor = RGBColor(25, 25, 25);
pub(super) const MUTED: RGBColor = RGBColor(85, 85, 85);
pub(super) const GRID: RGBColor = RGBColor(225, 225, 225);
pub(super) const AXIS: RGBColor = RGBColor(60, 60, 60);

// Font sizes in final pixels.
pub(super) const F_TITLE: f64 = 28.0;
pub(super) const F_SUBTITLE: f64 = 18.0;
pub(super) const F_PANEL: f64 = 20.0;
pub(super) const F_AXIS: f64 = 20.0;
pub(super) const F_TICK: f64 = 17.0;
pub(super) const F_LEGEND: f64 = 17.0;

/// Voltages and sensors (index = component/sensor): Okabe & Ito's colour-blind-safe palette
/// (yellow last: it is faint as a line), then Paul Tol's muted set for larger feeders.
pub(super) const COMPONENT_COLORS: [RGBColor; 16] = [
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(0, 158, 115),   // bluish green (V3 green, as in the paper's Fig. 3 text)
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(0, 114, 178),   // blue
    RGBColor(0, 0, 0),       // black
    RGBColor(240, 228, 66),  // yellow
    RGBColor(51, 34, 136),   // indigo
    RGBColor(204, 102, 119), // rose
    RGBColor(68, 170, 153),  // teal
    RGBColor(153, 153, 51),  // olive
    RGBColor(136, 34, 85),   // wine
    RGBColor(136, 204, 238), // cyan
    RGBColor(221, 204, 119), // sand
    RGBColor(17, 119, 51),   // green
];

/// Paul Tol's high-contrast set (dark blue, red, ochre) then his muted colours, for schedulers.
pub(super) const SCHEDULER_COLORS: [RGBColor; 8] = [
    RGBColor(0, 68, 136),   // dark blue
    RGBColor(187, 85, 102), // red
    RGBColor(221, 170, 51), // ochre
    RGBColor(17, 119, 51),  // green
    RGBColor(170, 68, 153), // purple
    RGBColor(68, 170, 153), // teal
    RGBColor(153, 153, 51), // olive
    RGBColor(0, 0, 0),      // black
];

pub(super) fn component_color(i: usize) -> RGBColor {
    COMPONENT_COLORS[i % COMPONENT_COLORS.len()]
}
pub(super) fn scheduler_color(j: usize) -> RGBColor {
    SCHEDULER_COLORS[j % SCHEDULER_COLORS.len()]
}
pub(super) fn scheduler_dash(j: usize) -> Dash {
    [Dash::Solid, Dash::Long, Dash::Short][j % 3]
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Dash {
    Solid,
    /// Long dashes: estimates, filter predictions, the second scheduler.
    Long,
    /// Short dashes: the third scheduler.
    Short,
}

impl Dash {
    /// (dash, gap) in final pixels.
    pub(super) fn pattern(self) -> Option<(f64, f64)> {
        match self {
            Dash::Solid => None,
            Dash::Long => Some((11.0, 6.0)),
            Dash::Short => Some((4.0, 4.0)),
        }
    }
}

pub(super) fn luma(c: RGBColor) -> f64 {
    0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64
}

/// Viridis (matplotlib's default, perceptually uniform, colour-blind safe), `t` in [0, 1].
pub(super) fn viridis(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (72, 40, 120),
        (62, 74, 137),
        (49, 104, 142),
        (38, 130, 142),
        (31, 158, 137),
        (53, 183, 121),
        (109, 205, 89),
        (253, 231, 37),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let f = t * (STOPS.len() - 1) as f64;
    let i = (f.floor() as usize).min(STOPS.len() - 2);
    let u = f - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * u).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A "nice" tick step (1, 2 or 5 × 10^e) giving at most `max_ticks` ticks over `span`.
pub(super) fn nice_step(span: f64, max_ticks: usize) -> f64 {
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let raw = span / max_ticks.max(1) as f64;
    let e = raw.log10().floor();
    let base = 10f64.powf(e);
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * base >= raw {
            return m * base;
        }
    }
    10.0 * base
}

/// Decimals that show a tick step exactly.
pub(super) fn decimals_for(step: f64) -> usize {
    // Steps come from `nice_step`: 1, 2 or 5 × 10^e, so −e decimals are exact.
    if step >= 1.0 || !step.is_finite() || step <= 0.0 {
        0
    } else {
        (-(step.log10() + 1e-9).floor()) as usize
    }
}

/// Tick label for `v` on an axis whose ticks are `step` apart.
pub(super) fn fmt_tick(v: f64, step: f64) -> String {
    let a = v.abs();
    let dec = decimals_for(step);
    if a < step * 1e-6 {
        return format!("{:.*}", dec, 0.0);
    }
    if !(1e-3..1e5).contains(&a) {
        return fmt_sci(v);
    }
    format!("{:.*}", dec, v).replace('-', "−")
}

pub(super) fn fmt_sci(v: f64) -> String {
    let s = format!("{:.1e}", v);
    s.replace("e", "×10^").replace('-', "−")
}

/// A relative change as "−37 %", "+4.2 %", "−0.3 %", "±0 %".
pub(super) fn fmt_change(r: f64) -> String {
    let pct = r * 100.0;
    let sign = if pct < 0.0 { "−" } else { "+" };
    let a = pct.abs();
    if a < 0.05 {
        "±0 %".into()
    } else if a < 10.0 {
        format!("{sign}{a:.1} %")
    } else {
        format!("{sign}{a:.0} %")
    }
}

/// An integer in Unicode subscript digits (J₄₀).
pub(super) fn subscript(v: i64) -> String {
    v.to_string()
        .chars()
        .map(|c| match c {
            '-' => '₋',
            d => char::from_u32(0x2080 + d.to_digit(10).unwrap_or(0)).unwrap_or(d),
        })
        .collect()
}

/// `v` with three significant digits, for legends.
pub(super) fn fmt_sig(v: f64) -> String {
    if !v.is_finite() {
        return "n/a".into();
    }
    let a = v.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e6).contains(&a) {
        return format!("{:.2e}", v).replace('-', "−");
    }
    let d = (2 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{:.*}", d, v);
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    s.replace('-', "−")
}
