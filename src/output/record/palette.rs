//! The recording's colours: sensors, states and schedulers keep one colour each across every
//! tab, and the viewer's own palette is never relied on.

// ---------------------------------------------------------------------------
// Colours

/// Sensors: a categorical palette (Tableau 10), cycled past ten sensors.
pub(super) const SENSOR_PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// States v_i: a second palette, distinct from the sensors' so that v1 and S1 are
/// not mistaken for the same thing (a sensor need not sit on bus i).
pub(super) const STATE_PALETTE: [[u8; 3]; 8] = [
    [0, 90, 181],
    [220, 50, 32],
    [0, 150, 130],
    [160, 80, 200],
    [200, 150, 0],
    [90, 90, 90],
    [230, 100, 160],
    [120, 70, 20],
];

/// The relaxed lower bound: light grey, visible on the viewer's dark background
/// and distinct from every scheduler's colour.
pub(super) const BOUND_COLOR: [u8; 3] = [200, 200, 200];

/// Schedulers in the overlay views.
pub(super) const SCHEDULER_PALETTE: [[u8; 3]; 6] = [
    [27, 158, 119],
    [217, 95, 2],
    [117, 112, 179],
    [231, 41, 138],
    [102, 166, 30],
    [166, 118, 29],
];

pub(super) fn rgb(c: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

pub(super) fn rgba(c: [u8; 3], a: u8) -> rerun::Color {
    rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], a)
}

pub(super) fn sensor_color(i: usize) -> [u8; 3] {
    SENSOR_PALETTE[i % SENSOR_PALETTE.len()]
}

pub(super) fn state_color(i: usize) -> [u8; 3] {
    STATE_PALETTE[i % STATE_PALETTE.len()]
}

pub(super) fn scheduler_color(i: usize) -> [u8; 3] {
    SCHEDULER_PALETTE[i % SCHEDULER_PALETTE.len()]
}
