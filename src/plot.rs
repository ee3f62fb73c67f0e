//! Publication figures (PNG) for a scheduling study, after Mao & Li's Figs. 3–6 and Table I.
//!
//! This module owns the pictures only: it knows nothing of the simulator or the schedulers.
//! The caller maps its results into a [`FigureSet`] and calls [`write_figures`], which writes
//!
//! | file | what it shows | paper |
//! | --- | --- | --- |
//! | `fig3_voltages.png` | one closed-loop run: every voltage deviation (solid) and its Kalman estimate (dashed), one panel per scheduler, shared axes | Fig. 3 |
//! | `fig4_cost.png` | cumulative cost `J_k`: Monte Carlo mean (line) and 5–95 % band (shaded) per scheduler; legend gives `J_K` and the change against `round-robin` | Fig. 4 |
//! | `fig5_estimation_error.png` | top: RMS estimation error per voltage over the runs (solid) and the filter's `√P_ii` (dashed), one panel per scheduler; bottom: `trace(P_k)` per scheduler with the Monte Carlo `Σ RMS²` as circles | Fig. 5 |
//! | `fig6_transition.png` | one voltage (largest initial deviation unless [`FigureSet::transition_state`] says) under every scheduler, overlaid | Fig. 6 |
//! | `allocation.png` | slots per sensor per scheduler, grouped bars with counts and shares | Table I |
//! | `selection.png` | which sensor reports in each slot: one row of coloured, numbered cells per scheduler | sequence in §IV |
//! | `relaxed_weights.png` | relaxed selection weights, sensors × slots, viridis with a colour bar (only when given) | — |
//!
//! Colours are fixed by position, so every figure agrees: voltage/sensor `i` takes the
//! `i`-th Okabe–Ito colour (V3 is green, as in the paper's text), scheduler `j` the `j`-th
//! colour of Paul Tol's high-contrast set plus line dashes, so both survive colour-blindness
//! and greyscale printing. Text uses DejaVu Sans embedded in the binary (`viz/fonts/`,
//! Bitstream Vera licence) through plotters' `ab_glyph` path, which never asks the system for
//! a font. Figures are drawn at twice their size and averaged down, so lines are anti-aliased.
//! Each file is written under a temporary name in the output directory and renamed, so a
//! failed run never leaves a half-written figure under a final name.

use std::fmt;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Once;

use plotters::chart::{ChartBuilder, ChartContext};
use plotters::coord::cartesian::Cartesian2d;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::drawing::{DrawingArea, DrawingAreaErrorKind, IntoDrawingArea};
use plotters::element::{Circle, Polygon, Rectangle};
use plotters::prelude::{BitMapBackend, DrawingBackend};
use plotters::series::{DashedLineSeries, LineSeries};
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{
    register_font, Color, FontDesc, FontFamily, FontStyle, FontTransform, RGBColor, ShapeStyle,
    TextStyle, WHITE,
};

// ---------------------------------------------------------------------------------------------
// Public data types
// ---------------------------------------------------------------------------------------------

/// One line: `y[j]` against `x[j]`. Non-finite points break the line.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Abscissae (time slots).
    pub x: Vec<f64>,
    /// Ordinates, same length as `x`.
    pub y: Vec<f64>,
}

/// A mean line with a shaded band `lo..hi` around it (all four vectors the same length).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Band {
    /// Legend text (the figures label bands by scheduler name instead).
    pub label: String,
    /// Abscissae (time slots).
    pub x: Vec<f64>,
    /// The line.
    pub mean: Vec<f64>,
    /// Lower edge of the band (e.g. the 5 % quantile).
    pub lo: Vec<f64>,
    /// Upper edge of the band (e.g. the 95 % quantile).
    pub hi: Vec<f64>,
}

/// Everything the figures need from one scheduler.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SchedulerFigureData {
    /// Shown exactly as given ("sliding-d5", "round-robin"); `round-robin` is the cost baseline.
    pub name: String,
    /// One closed-loop run: `state[k][i]`, k = 0..K, n components (voltage deviations).
    pub state: Vec<Vec<f64>>,
    /// The Kalman estimate of that run, k = 0..K.
    pub estimate: Vec<Vec<f64>>,
    /// diag P_k, k = 1..K (index k−1).
    pub variance: Vec<Vec<f64>>,
    /// trace(P_k), k = 1..K (index k−1).
    pub trace_p: Vec<f64>,
    /// Cumulative cost over the Monte Carlo runs: mean and 5–95 % band, k = 1..K.
    pub cost_band: Band,
    /// RMS estimation error per component across runs, k = 0..K (n each).
    pub error_rms: Vec<Vec<f64>>,
    /// Sensors reporting in each slot, numbered from 1, k = 1..K (index k−1); usually one per
    /// slot, several when the channel carries several, none for an idle slot.
    pub sequence: Vec<Vec<usize>>,
    /// Slots given to each sensor (one entry per sensor, the paper's Table I).
    pub allocation: Vec<usize>,
}

/// One scenario's figures.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FigureSet {
    /// Scenario name, shown in every subtitle.
    pub scenario: String,
    /// Sensor names, in sensor order ("S1", "S2", …).
    pub sensor_names: Vec<String>,
    /// State component names ("V1", "V2", …).
    pub state_names: Vec<String>,
    /// Unit of the state, used in axis labels ("p.u.", "paper units"); may be empty.
    pub unit: String,
    /// Component shown in `fig6_transition.png` (0-based); `None` picks the one with the
    /// largest initial deviation |Δx_0| in the first scheduler's run.
    pub transition_state: Option<usize>,
    /// The schedulers, in the order they are drawn (Fig. 3 stacks them top to bottom).
    pub schedulers: Vec<SchedulerFigureData>,
    /// Relaxed selection weights, `N × K` (sensor rows, slot columns); `None` skips the figure.
    pub relaxed_weights: Option<Vec<Vec<f64>>>,
    /// Monte Carlo runs behind the bands and RMS curves.
    pub runs: usize,
    /// Seed of those runs.
    pub seed: u64,
}

/// Why figures could not be written. Every message names the path and what to do.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The output directory could not be created.
    #[error("cannot create figure directory {}: {source}; pass a directory you can write to, or create it first", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
    /// A figure file could not be written or renamed into place.
    #[error("cannot write figure {}: {source}; check that {} is a writable directory with free space", path.display(), path.parent().map(|p| p.display().to_string()).unwrap_or_default())]
    Write {
        /// The final file name.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
    /// The PNG could not be encoded or written (disk full, file system gone).
    #[error("cannot write figure {} as PNG: {message}; check the free space and that {} is still writable", path.display(), path.parent().map(|p| p.display().to_string()).unwrap_or_default())]
    Encode {
        /// The final file name.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
    /// Drawing failed inside plotters.
    #[error("cannot draw figure {}: {message}; this is a bug in gridpoll's plot module, please report it with the scenario", path.display())]
    Render {
        /// The final file name.
        path: PathBuf,
        /// plotters' message.
        message: String,
    },
    /// A figure file exists and overwriting was not asked for.
    #[error("{} already exists; pass --force to overwrite it or choose another directory", path.display())]
    Exists {
        /// The existing file.
        path: PathBuf,
    },
    /// The data do not fit together (lengths, sensor numbers, indices).
    #[error(
        "figure data are inconsistent: {0}; fix how the results are mapped into plot::FigureSet"
    )]
    InvalidData(String),
    /// The embedded font could not be registered (a corrupt build).
    #[error("the embedded DejaVu Sans font could not be loaded; rebuild gridpoll from a clean checkout (viz/fonts/)")]
    Font,
}

/// Writes every figure of `set` into `out_dir` (created if missing) and returns the paths written,
/// in the order of the table in the module docs. `relaxed_weights.png` is written only when
/// `set.relaxed_weights` is `Some`. All data are checked before any file is touched.
pub fn write_figures(set: &FigureSet, out_dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    write_figures_with(set, out_dir, true)
}

/// The files [`write_figures`] writes for `set` into `out_dir`.
pub fn figure_files(set: &FigureSet, out_dir: &Path) -> Vec<PathBuf> {
    Figure::ALL
        .iter()
        .filter(|f| f.applies(set))
        .map(|f| out_dir.join(f.file_name()))
        .collect()
}

/// Like [`write_figures`], but with `overwrite = false` an existing figure file is an
/// error ([`PlotError::Exists`]) and nothing is written.
pub fn write_figures_with(
    set: &FigureSet,
    out_dir: &Path,
    overwrite: bool,
) -> Result<Vec<PathBuf>, PlotError> {
    ensure_fonts()?;
    validate(set)?;
    if !overwrite {
        if let Some(path) = figure_files(set, out_dir).into_iter().find(|p| p.exists()) {
            return Err(PlotError::Exists { path });
        }
    }
    fs::create_dir_all(out_dir).map_err(|source| PlotError::CreateDir {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    for fig in Figure::ALL {
        if !fig.applies(set) {
            continue;
        }
        let path = out_dir.join(fig.file_name());
        write_one(fig, set, &path)?;
        written.push(path);
    }
    Ok(written)
}

// ---------------------------------------------------------------------------------------------
// Figures, sizes, writing
// ---------------------------------------------------------------------------------------------

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Figure {
    Voltages,
    Cost,
    EstimationError,
    Transition,
    Allocation,
    Selection,
    RelaxedWeights,
}

impl Figure {
    const ALL: [Figure; 7] = [
        Figure::Voltages,
        Figure::Cost,
        Figure::EstimationError,
        Figure::Transition,
        Figure::Allocation,
        Figure::Selection,
        Figure::RelaxedWeights,
    ];

    fn file_name(self) -> &'static str {
        match self {
            Figure::Voltages => "fig3_voltages.png",
            Figure::Cost => "fig4_cost.png",
            Figure::EstimationError => "fig5_estimation_error.png",
            Figure::Transition => "fig6_transition.png",
            Figure::Allocation => "allocation.png",
            Figure::Selection => "selection.png",
            Figure::RelaxedWeights => "relaxed_weights.png",
        }
    }

    fn applies(self, set: &FigureSet) -> bool {
        self != Figure::RelaxedWeights || set.relaxed_weights.is_some()
    }

    /// Final size in pixels (width 1200; height grows with the number of panels or rows).
    fn size(self, set: &FigureSet) -> (u32, u32) {
        let s = set.schedulers.len().max(1) as u32;
        let h = match self {
            Figure::Voltages => (130 + 335 * s).max(800),
            Figure::Cost | Figure::Transition => 800,
            Figure::EstimationError => {
                let (rows, _) = grid_shape(set.schedulers.len());
                (100 + 350 * (rows as u32 + 1)).max(800)
            }
            Figure::Allocation => 700,
            // Title, rows, slot axis, legend: see `draw_selection`.
            Figure::Selection => 212 + 62 * s,
            // Title, sensor rows, slot axis, colour bar: see `draw_relaxed`.
            Figure::RelaxedWeights => 262 + 42 * set.sensor_names.len().max(1) as u32,
        };
        (WIDTH, h)
    }

    fn draw<DB: DrawingBackend>(
        self,
        root: &DrawingArea<DB, Shift>,
        set: &FigureSet,
        th: Theme,
    ) -> Result<(), DrawError> {
        match self {
            Figure::Voltages => draw_voltages(root, set, th),
            Figure::Cost => draw_cost(root, set, th),
            Figure::EstimationError => draw_estimation_error(root, set, th),
            Figure::Transition => draw_transition(root, set, th),
            Figure::Allocation => draw_allocation(root, set, th),
            Figure::Selection => draw_selection(root, set, th),
            Figure::RelaxedWeights => draw_relaxed(root, set, th),
        }
    }
}

const WIDTH: u32 = 1200;
/// Supersampling factor: figures are drawn this many times larger and averaged down.
const SUPERSAMPLE: u32 = 2;
/// Height of the title block (final pixels).
const TITLE_H: f64 = 84.0;

/// Draws `fig` and returns its final-size RGB buffer.
fn render(fig: Figure, set: &FigureSet) -> Result<(u32, u32, Vec<u8>), String> {
    let (w, h) = fig.size(set);
    let (bw, bh) = (w * SUPERSAMPLE, h * SUPERSAMPLE);
    let mut big = vec![255u8; bw as usize * bh as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut big, (bw, bh)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        fig.draw(
            &root,
            set,
            Theme {
                s: SUPERSAMPLE as f64,
            },
        )
        .map_err(|e| e.0)?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok((w, h, downsample(&big, bw, bh, SUPERSAMPLE)))
}

/// Box-filters an RGB buffer by an integer factor. Plain index loops: this runs unoptimised
/// in debug builds and tests, where iterator adaptors would dominate the drawing time.
fn downsample(src: &[u8], w: u32, h: u32, f: u32) -> Vec<u8> {
    let (w, h, f) = (w as usize, h as usize, f as usize);
    let (ow, oh) = (w / f, h / f);
    let mut out = vec![0u8; ow * oh * 3];
    let mut acc = vec![0u32; ow * 3];
    let n = (f * f) as u32;
    let mut oy = 0;
    while oy < oh {
        acc.fill(0);
        let mut y = oy * f;
        while y < (oy + 1) * f {
            let row = &src[y * w * 3..(y + 1) * w * 3];
            let mut x = 0;
            while x < ow * f {
                let o = (x / f) * 3;
                let i = x * 3;
                acc[o] += row[i] as u32;
                acc[o + 1] += row[i + 1] as u32;
                acc[o + 2] += row[i + 2] as u32;
                x += 1;
            }
            y += 1;
        }
        let line = &mut out[oy * ow * 3..(oy + 1) * ow * 3];
        let mut i = 0;
        while i < ow * 3 {
            line[i] = ((acc[i] + n / 2) / n) as u8;
            i += 1;
        }
        oy += 1;
    }
    out
}

fn write_one(fig: Figure, set: &FigureSet, path: &Path) -> Result<(), PlotError> {
    let (w, h, rgb) = render(fig, set).map_err(|message| PlotError::Render {
        path: path.to_path_buf(),
        message,
    })?;
    write_png(path, w, h, &rgb)
}

/// Encodes an RGB buffer to `path` through a temporary file and a rename.
fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), PlotError> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    // Unique per process and call (tests write in parallel); the extension must stay `.png`
    // because plotters picks the encoder from it.
    static SERIAL: AtomicUsize = AtomicUsize::new(0);
    let stem = path
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".png").to_string())
        .unwrap_or_default();
    let tmp = dir.join(format!(
        ".{}.{}-{}.tmp.png",
        stem,
        std::process::id(),
        SERIAL.fetch_add(1, Ordering::Relaxed)
    ));
    // Create the file ourselves first so that an unwritable directory gives the OS's reason.
    fs::File::create(&tmp).map_err(|source| PlotError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    let encoded = (|| -> Result<(), String> {
        let mut backend = BitMapBackend::new(&tmp, (w, h));
        backend
            .blit_bitmap((0, 0), (w, h), rgb)
            .map_err(|e| e.to_string())?;
        backend.present().map_err(|e| e.to_string())
    })();
    if let Err(message) = encoded {
        let _ = fs::remove_file(&tmp);
        return Err(PlotError::Encode {
            path: path.to_path_buf(),
            message,
        });
    }
    fs::rename(&tmp, path).map_err(|source| {
        let _ = fs::remove_file(&tmp);
        PlotError::Write {
            path: path.to_path_buf(),
            source,
        }
    })
}

// ---------------------------------------------------------------------------------------------
// Sweep figure (`gridpoll sweep --plot`)
// ---------------------------------------------------------------------------------------------

/// Cost against a swept parameter: one line per scheduler (mean, with its 95 % CI shaded and
/// a marker at every grid point). Non-finite values (a scheduler that refused a point) are gaps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SweepFigure {
    /// Figure title.
    pub title: String,
    /// Subtitle (scenario, runs, seed).
    pub subtitle: String,
    /// x-axis label (the swept path).
    pub x_desc: String,
    /// y-axis label.
    pub y_desc: String,
    /// One band per line: `x` = parameter values, `mean`/`lo`/`hi` = cost and CI.
    pub lines: Vec<Band>,
}

/// Writes a [`SweepFigure`] as PNG to `path` (temporary name, then rename).
pub fn write_sweep_figure(fig: &SweepFigure, path: &Path) -> Result<(), PlotError> {
    ensure_fonts()?;
    if fig.lines.is_empty() {
        return Err(PlotError::InvalidData(
            "a sweep figure needs at least one line".into(),
        ));
    }
    for l in &fig.lines {
        let n = l.x.len();
        if l.mean.len() != n || l.lo.len() != n || l.hi.len() != n {
            return Err(PlotError::InvalidData(format!(
                "sweep line {:?} has x/mean/lo/hi of lengths {}/{}/{}/{}",
                l.label,
                n,
                l.mean.len(),
                l.lo.len(),
                l.hi.len()
            )));
        }
    }
    let (w, h) = (WIDTH, 800);
    let (bw, bh) = (w * SUPERSAMPLE, h * SUPERSAMPLE);
    let mut big = vec![255u8; bw as usize * bh as usize * 3];
    let drawn = (|| -> Result<(), String> {
        let root = BitMapBackend::with_buffer(&mut big, (bw, bh)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw_sweep(
            &root,
            fig,
            Theme {
                s: SUPERSAMPLE as f64,
            },
        )
        .map_err(|e| e.0)?;
        root.present().map_err(|e| e.to_string())
    })();
    drawn.map_err(|message| PlotError::Render {
        path: path.to_path_buf(),
        message,
    })?;
    write_png(path, w, h, &downsample(&big, bw, bh, SUPERSAMPLE))
}

fn draw_sweep<DB: DrawingBackend>(
    root: &Area<DB>,
    fig: &SweepFigure,
    th: Theme,
) -> Result<(), DrawError> {
    let body = title_block(root, &fig.title, &fig.subtitle, th)?;
    let xs = fig.lines.iter().flat_map(|l| l.x.iter().copied());
    let x_range = value_range(xs, false, 0.03);
    let ys = fig
        .lines
        .iter()
        .flat_map(|l| l.mean.iter().chain(&l.lo).chain(&l.hi).copied());
    let y_range = value_range(ys, false, 0.05);
    let mut p = LinePanel::new(x_range, y_range);
    p.x_desc = Some(fig.x_desc.clone());
    p.y_desc = Some(fig.y_desc.clone());
    let mut entries = Vec::new();
    for (j, l) in fig.lines.iter().enumerate() {
        let color = scheduler_color(j);
        p.shades.push(Shade {
            band: l.clone(),
            color,
        });
        let series = Series {
            label: l.label.clone(),
            x: l.x.clone(),
            y: l.mean.clone(),
        };
        p.lines.push(Line {
            series: series.clone(),
            color,
            width: 2.6,
            dash: scheduler_dash(j),
        });
        p.markers.push(Markers { series, color });
        entries.push(LegendEntry::new(
            Key::Band {
                color,
                dash: scheduler_dash(j),
            },
            l.label.clone(),
        ));
    }
    p.legend = LegendPlace::Auto(entries);
    draw_line_panel(&body.margin(0, th.px(10.0), th.px(10.0), 0), &p, th)
}

// ---------------------------------------------------------------------------------------------
// Fonts
// ---------------------------------------------------------------------------------------------

static DEJAVU_SANS: &[u8] = include_bytes!("../viz/fonts/DejaVuSans.ttf");
static DEJAVU_SANS_BOLD: &[u8] = include_bytes!("../viz/fonts/DejaVuSans-Bold.ttf");
/// The family every text style here (and plotters' defaults) asks for.
const FAMILY: &str = "sans-serif";

/// Registers the embedded fonts with plotters, once per process.
fn ensure_fonts() -> Result<(), PlotError> {
    static ONCE: Once = Once::new();
    static OK: AtomicBool = AtomicBool::new(false);
    ONCE.call_once(|| {
        let ok = register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok()
            && register_font(FAMILY, FontStyle::Bold, DEJAVU_SANS_BOLD).is_ok();
        OK.store(ok, Ordering::SeqCst);
    });
    if OK.load(Ordering::SeqCst) {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

// ---------------------------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------------------------

fn validate(set: &FigureSet) -> Result<(), PlotError> {
    let bad = |m: String| Err(PlotError::InvalidData(m));
    let n = set.state_names.len();
    let n_sensors = set.sensor_names.len();
    if set.schedulers.is_empty() {
        return bad("no schedulers to plot (FigureSet::schedulers is empty)".into());
    }
    if n == 0 {
        return bad("no state components (FigureSet::state_names is empty)".into());
    }
    if n_sensors == 0 {
        return bad("no sensors (FigureSet::sensor_names is empty)".into());
    }
    if let Some(c) = set.transition_state {
        if c >= n {
            return bad(format!(
                "transition_state = {c} but there are only {n} state components (0-based index)"
            ));
        }
    }
    for s in &set.schedulers {
        let name = &s.name;
        if s.state.is_empty() {
            return bad(format!(
                "scheduler {name:?}: state is empty (expected k = 0..K)"
            ));
        }
        for (field, rows) in [
            ("state", &s.state),
            ("estimate", &s.estimate),
            ("variance", &s.variance),
            ("error_rms", &s.error_rms),
        ] {
            if let Some((k, row)) = rows.iter().enumerate().find(|(_, r)| r.len() != n) {
                return bad(format!(
                    "scheduler {name:?}: {field}[{k}] has {} components, state_names has {n}",
                    row.len()
                ));
            }
        }
        let b = &s.cost_band;
        let l = b.x.len();
        if b.mean.len() != l || b.lo.len() != l || b.hi.len() != l {
            return bad(format!(
                "scheduler {name:?}: cost_band has x/mean/lo/hi of lengths {}/{}/{}/{}",
                l,
                b.mean.len(),
                b.lo.len(),
                b.hi.len()
            ));
        }
        if s.allocation.len() != n_sensors {
            return bad(format!(
                "scheduler {name:?}: allocation has {} entries, sensor_names has {n_sensors}",
                s.allocation.len()
            ));
        }
        for (k, sel) in s.sequence.iter().enumerate() {
            if let Some(&i) = sel.iter().find(|&&i| i == 0 || i > n_sensors) {
                return bad(format!(
                    "scheduler {name:?}: sequence slot k = {} names sensor {i}; sensors are numbered 1..={n_sensors}",
                    k + 1
                ));
            }
        }
    }
    if let Some(w) = &set.relaxed_weights {
        if w.len() != n_sensors {
            return bad(format!(
                "relaxed_weights has {} rows, expected one per sensor ({n_sensors})",
                w.len()
            ));
        }
        let k = w[0].len();
        if k == 0 || w.iter().any(|r| r.len() != k) {
            return bad("relaxed_weights rows must all have the same, non-zero length K".into());
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Style: theme, palettes, number formats
// ---------------------------------------------------------------------------------------------

/// Sizes are given in final pixels and scaled by the supersampling factor `s`.
#[derive(Clone, Copy)]
struct Theme {
    s: f64,
}

impl Theme {
    fn px(self, v: f64) -> i32 {
        (v * self.s).round() as i32
    }
    fn upx(self, v: f64) -> u32 {
        (v * self.s).round().max(0.0) as u32
    }
    fn text(self, size: f64, color: RGBColor) -> TextStyle<'static> {
        TextStyle {
            font: FontDesc::new(FontFamily::Name(FAMILY), size * self.s, FontStyle::Normal),
            color: color.to_backend_color(),
            pos: Pos::new(HPos::Left, VPos::Top),
        }
    }
    fn bold(self, size: f64, color: RGBColor) -> TextStyle<'static> {
        TextStyle {
            font: FontDesc::new(FontFamily::Name(FAMILY), size * self.s, FontStyle::Bold),
            ..self.text(size, color)
        }
    }
    fn line(self, color: RGBColor, width: f64) -> ShapeStyle {
        ShapeStyle {
            color: color.to_rgba(),
            filled: false,
            stroke_width: self.upx(width).max(1),
        }
    }
}

const INK: RGBColor = RGBColor(25, 25, 25);
const MUTED: RGBColor = RGBColor(85, 85, 85);
const GRID: RGBColor = RGBColor(225, 225, 225);
const AXIS: RGBColor = RGBColor(60, 60, 60);

// Font sizes in final pixels.
const F_TITLE: f64 = 28.0;
const F_SUBTITLE: f64 = 18.0;
const F_PANEL: f64 = 20.0;
const F_AXIS: f64 = 20.0;
const F_TICK: f64 = 17.0;
const F_LEGEND: f64 = 17.0;

/// Voltages and sensors (index = component/sensor): Okabe & Ito's colour-blind-safe palette
/// (yellow last: it is faint as a line), then Paul Tol's muted set for larger feeders.
const COMPONENT_COLORS: [RGBColor; 16] = [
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
const SCHEDULER_COLORS: [RGBColor; 8] = [
    RGBColor(0, 68, 136),   // dark blue
    RGBColor(187, 85, 102), // red
    RGBColor(221, 170, 51), // ochre
    RGBColor(17, 119, 51),  // green
    RGBColor(170, 68, 153), // purple
    RGBColor(68, 170, 153), // teal
    RGBColor(153, 153, 51), // olive
    RGBColor(0, 0, 0),      // black
];

fn component_color(i: usize) -> RGBColor {
    COMPONENT_COLORS[i % COMPONENT_COLORS.len()]
}
fn scheduler_color(j: usize) -> RGBColor {
    SCHEDULER_COLORS[j % SCHEDULER_COLORS.len()]
}
fn scheduler_dash(j: usize) -> Dash {
    [Dash::Solid, Dash::Long, Dash::Short][j % 3]
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Dash {
    Solid,
    /// Long dashes: estimates, filter predictions, the second scheduler.
    Long,
    /// Short dashes: the third scheduler.
    Short,
}

impl Dash {
    /// (dash, gap) in final pixels.
    fn pattern(self) -> Option<(f64, f64)> {
        match self {
            Dash::Solid => None,
            Dash::Long => Some((11.0, 6.0)),
            Dash::Short => Some((4.0, 4.0)),
        }
    }
}

fn luma(c: RGBColor) -> f64 {
    0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64
}

/// Viridis (matplotlib's default, perceptually uniform, colour-blind safe), `t` in [0, 1].
fn viridis(t: f64) -> RGBColor {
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
fn nice_step(span: f64, max_ticks: usize) -> f64 {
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
fn decimals_for(step: f64) -> usize {
    // Steps come from `nice_step`: 1, 2 or 5 × 10^e, so −e decimals are exact.
    if step >= 1.0 || !step.is_finite() || step <= 0.0 {
        0
    } else {
        (-(step.log10() + 1e-9).floor()) as usize
    }
}

/// Tick label for `v` on an axis whose ticks are `step` apart.
fn fmt_tick(v: f64, step: f64) -> String {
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

fn fmt_sci(v: f64) -> String {
    let s = format!("{:.1e}", v);
    s.replace("e", "×10^").replace('-', "−")
}

/// A relative change as "−37 %", "+4.2 %", "−0.3 %", "±0 %".
fn fmt_change(r: f64) -> String {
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
fn subscript(v: i64) -> String {
    v.to_string()
        .chars()
        .map(|c| match c {
            '-' => '₋',
            d => char::from_u32(0x2080 + d.to_digit(10).unwrap_or(0)).unwrap_or(d),
        })
        .collect()
}

/// `v` with three significant digits, for legends.
fn fmt_sig(v: f64) -> String {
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

// ---------------------------------------------------------------------------------------------
// Drawing primitives
// ---------------------------------------------------------------------------------------------

/// An error while drawing; carries plotters' message.
#[derive(Debug)]
struct DrawError(String);

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for DrawError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        DrawError(e.to_string())
    }
}
impl fmt::Display for DrawError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

type Area<DB> = DrawingArea<DB, Shift>;
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn text_size<DB: DrawingBackend>(
    area: &Area<DB>,
    text: &str,
    style: &TextStyle,
) -> Result<(i32, i32), DrawError> {
    let (w, h) = area.estimate_text_size(text, style)?;
    Ok((w as i32, h as i32))
}

/// Title and subtitle at the top; returns the area below.
fn title_block<DB: DrawingBackend>(
    root: &Area<DB>,
    title: &str,
    subtitle: &str,
    th: Theme,
) -> Result<Area<DB>, DrawError> {
    let (top, rest) = root.split_vertically(th.px(TITLE_H));
    draw_title(&top, title, subtitle, th)?;
    Ok(rest)
}

fn draw_title<DB: DrawingBackend>(
    top: &Area<DB>,
    title: &str,
    subtitle: &str,
    th: Theme,
) -> Result<(), DrawError> {
    top.draw_text(title, &th.bold(F_TITLE, INK), (th.px(24.0), th.px(14.0)))?;
    // A long scenario name must not run off the figure: shrink the subtitle, then cut it.
    let room = top.dim_in_pixel().0 as i32 - th.px(48.0);
    let mut size = F_SUBTITLE;
    let mut text = subtitle.to_string();
    while text_size(top, &text, &th.text(size, MUTED))?.0 > room {
        if size > 14.0 {
            size -= 1.0;
        } else {
            let mut chars: Vec<char> = text.chars().collect();
            chars.truncate(chars.len().saturating_sub(2));
            text = chars.into_iter().collect::<String>().trim_end().to_string() + "…";
        }
    }
    top.draw_text(&text, &th.text(size, MUTED), (th.px(24.0), th.px(52.0)))?;
    Ok(())
}

/// A y-axis label shared by stacked panels: rotated, centred in `strip`.
fn vertical_label<DB: DrawingBackend>(
    strip: &Area<DB>,
    text: &str,
    th: Theme,
) -> Result<(), DrawError> {
    let style = th
        .text(F_AXIS, INK)
        .transform(FontTransform::Rotate270)
        .pos(Pos::new(HPos::Center, VPos::Center));
    let (w, h) = strip.dim_in_pixel();
    strip.draw_text(text, &style, (w as i32 / 2, h as i32 / 2))?;
    Ok(())
}

/// Splits `pts` into runs of finite points.
fn finite_runs(x: &[f64], y: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for (&a, &b) in x.iter().zip(y) {
        if a.is_finite() && b.is_finite() {
            cur.push((a, b));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Padded range of the finite values; `include_zero` keeps 0 inside.
fn value_range(values: impl Iterator<Item = f64>, include_zero: bool, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    if include_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    if hi - lo < 1e-12 {
        let d = if hi.abs() > 0.0 { hi.abs() * 0.1 } else { 1.0 };
        return (lo - d, hi + d);
    }
    let p = (hi - lo) * pad;
    let lo = if include_zero && lo == 0.0 {
        0.0
    } else {
        lo - p
    };
    (lo, hi + p)
}

/// Horizon K over all schedulers' data.
fn horizon(set: &FigureSet) -> usize {
    let mut k = 1;
    for s in &set.schedulers {
        k = k
            .max(s.state.len().saturating_sub(1))
            .max(s.estimate.len().saturating_sub(1))
            .max(s.error_rms.len().saturating_sub(1))
            .max(s.trace_p.len())
            .max(s.variance.len())
            .max(s.sequence.len());
        for &x in &s.cost_band.x {
            if x.is_finite() && x > 0.0 {
                k = k.max(x.ceil() as usize);
            }
        }
    }
    if let Some(w) = &set.relaxed_weights {
        k = k.max(w[0].len());
    }
    k
}

fn component_series(rows: &[Vec<f64>], i: usize, k0: usize) -> (Vec<f64>, Vec<f64>) {
    let x = (0..rows.len()).map(|j| (j + k0) as f64).collect();
    let y = rows.iter().map(|r| r[i]).collect();
    (x, y)
}

fn with_unit(desc: &str, unit: &str) -> String {
    if unit.trim().is_empty() {
        desc.to_string()
    } else {
        format!("{desc} ({unit})")
    }
}

/// "trace(Pₖ) (p.u.²)", "trace(Pₖ) in (paper units)²", or bare without a unit.
fn with_unit_squared(desc: &str, unit: &str) -> String {
    let unit = unit.trim();
    if unit.is_empty() {
        desc.to_string()
    } else if unit.contains(' ') {
        format!("{desc} in ({unit})²")
    } else {
        format!("{desc} ({unit}²)")
    }
}

// ----- legends -------------------------------------------------------------------------------

#[derive(Clone, Debug)]
enum Key {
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
struct LegendEntry {
    key: Key,
    label: String,
}

impl LegendEntry {
    fn new(key: Key, label: impl Into<String>) -> Self {
        LegendEntry {
            key,
            label: label.into(),
        }
    }
}

const KEY_W: f64 = 38.0;
const LEGEND_ROW: f64 = 26.0;
const LEGEND_PAD: f64 = 10.0;

/// Draws a dashed or solid horizontal or sloped path in pixel coordinates.
fn draw_pixel_path<DB: DrawingBackend>(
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

fn draw_key<DB: DrawingBackend>(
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
fn legend_size<DB: DrawingBackend>(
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
fn draw_legend<DB: DrawingBackend>(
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
fn draw_legend_row<DB: DrawingBackend>(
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
fn place_legend<DB: DrawingBackend>(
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

// ----- line panels ---------------------------------------------------------------------------

struct Line {
    series: Series,
    color: RGBColor,
    width: f64,
    dash: Dash,
}

struct Shade {
    band: Band,
    color: RGBColor,
}

struct Markers {
    series: Series,
    color: RGBColor,
}

enum LegendPlace {
    None,
    /// Inside the plotting area, in the emptiest corner.
    Auto(Vec<LegendEntry>),
}

struct LinePanel {
    caption: Option<String>,
    x_range: (f64, f64),
    y_range: (f64, f64),
    x_desc: Option<String>,
    y_desc: Option<String>,
    zero_line: bool,
    lines: Vec<Line>,
    shades: Vec<Shade>,
    markers: Vec<Markers>,
    legend: LegendPlace,
}

impl LinePanel {
    fn new(x_range: (f64, f64), y_range: (f64, f64)) -> Self {
        LinePanel {
            caption: None,
            x_range,
            y_range,
            x_desc: None,
            y_desc: None,
            zero_line: false,
            lines: Vec::new(),
            shades: Vec::new(),
            markers: Vec::new(),
            legend: LegendPlace::None,
        }
    }
}

fn draw_series_line<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
    dash: Dash,
    th: Theme,
) -> Result<(), DrawError> {
    match dash.pattern() {
        None => {
            chart.draw_series(LineSeries::new(pts, style))?;
        }
        Some((d, g)) => {
            chart.draw_series(DashedLineSeries::new(pts, th.px(d), th.px(g), style))?;
        }
    }
    Ok(())
}

/// Densified pixel positions of a polyline, for legend placement.
fn sample_path<DB: DrawingBackend>(
    chart: &Chart<'_, DB>,
    pts: &[(f64, f64)],
    out: &mut Vec<(i32, i32)>,
) {
    for w in pts.windows(2) {
        for t in 0..8 {
            let u = t as f64 / 8.0;
            let p = (
                w[0].0 + (w[1].0 - w[0].0) * u,
                w[0].1 + (w[1].1 - w[0].1) * u,
            );
            out.push(chart.backend_coord(&p));
        }
    }
    if let Some(p) = pts.last() {
        out.push(chart.backend_coord(p));
    }
}

fn draw_line_panel<DB: DrawingBackend>(
    area: &Area<DB>,
    panel: &LinePanel,
    th: Theme,
) -> Result<(), DrawError> {
    let mut builder = ChartBuilder::on(area);
    builder
        .margin_top(th.px(if panel.caption.is_some() { 6.0 } else { 14.0 }))
        .margin_right(th.px(24.0))
        .margin_left(th.px(6.0))
        .margin_bottom(th.px(6.0))
        .x_label_area_size(th.px(if panel.x_desc.is_some() { 62.0 } else { 34.0 }))
        .y_label_area_size(th.px(if panel.y_desc.is_some() { 96.0 } else { 70.0 }));
    if let Some(c) = &panel.caption {
        builder.caption(c, th.bold(F_PANEL, INK));
    }
    let (x0, x1) = panel.x_range;
    let (y0, y1) = panel.y_range;
    let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1)?;

    // As many x ticks as fit: one per ~55 px, at most 11. Counted on the whole panel width
    // so that panels of one grid agree whether or not they carry a y-axis title.
    let plot_w = area.dim_in_pixel().0 as f64 - th.px(126.0) as f64;
    let x_ticks = ((plot_w / th.px(55.0) as f64) as usize).clamp(3, 11);
    let x_step = nice_step(x1 - x0, x_ticks - 1);
    let y_step = nice_step(y1 - y0, 8);
    // plotters places its own ticks and may halve our step (0.05 apart for a
    // 0.1 step): label with the decimals of half the step so that no two
    // ticks read the same (a 0–0.5 sweep read 0.0 0.1 0.1 0.2 …).
    let x_fmt = |v: &f64| fmt_tick(*v, x_step / 2.0);
    let y_fmt = |v: &f64| fmt_tick(*v, y_step);
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(x_ticks)
        .y_labels(9)
        .max_light_lines(0)
        .bold_line_style(th.line(GRID, 1.0))
        .axis_style(th.line(AXIS, 1.2))
        .set_all_tick_mark_size(th.px(5.0))
        .label_style(th.text(F_TICK, INK))
        .axis_desc_style(th.text(F_AXIS, INK))
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt);
    if let Some(d) = &panel.x_desc {
        mesh.x_desc(d.as_str());
    }
    if let Some(d) = &panel.y_desc {
        mesh.y_desc(d.as_str());
    }
    mesh.draw()?;

    let mut obstacles = Vec::new();
    if panel.zero_line && y0 < 0.0 && y1 > 0.0 {
        chart.draw_series(LineSeries::new(
            vec![(x0, 0.0), (x1, 0.0)],
            th.line(RGBColor(120, 120, 120), 1.2),
        ))?;
    }
    for sh in &panel.shades {
        let b = &sh.band;
        let idx: Vec<usize> = (0..b.x.len())
            .filter(|&j| b.x[j].is_finite() && b.lo[j].is_finite() && b.hi[j].is_finite())
            .collect();
        if idx.len() >= 2 {
            let mut poly: Vec<(f64, f64)> = idx.iter().map(|&j| (b.x[j], b.hi[j])).collect();
            poly.extend(idx.iter().rev().map(|&j| (b.x[j], b.lo[j])));
            chart.draw_series(std::iter::once(Polygon::new(
                poly,
                sh.color.mix(0.20).filled(),
            )))?;
            for edge in [&b.lo, &b.hi] {
                let pts: Vec<(f64, f64)> = idx.iter().map(|&j| (b.x[j], edge[j])).collect();
                sample_path(&chart, &pts, &mut obstacles);
                chart.draw_series(LineSeries::new(
                    pts,
                    th.line(sh.color.mix(0.55).to_rgba().into_rgb(), 1.0),
                ))?;
            }
        }
    }
    for l in &panel.lines {
        for run in finite_runs(&l.series.x, &l.series.y) {
            sample_path(&chart, &run, &mut obstacles);
            draw_series_line(&mut chart, run, th.line(l.color, l.width), l.dash, th)?;
        }
    }
    for m in &panel.markers {
        let pts: Vec<(f64, f64)> = finite_runs(&m.series.x, &m.series.y).concat();
        // At most ~60 markers per series: every k for the paper's K = 40, thinned beyond.
        let every = pts.len().div_ceil(60).max(1);
        let pts: Vec<(f64, f64)> = pts.into_iter().step_by(every).collect();
        obstacles.extend(pts.iter().map(|p| chart.backend_coord(p)));
        let style = th.line(m.color, 1.6);
        let r = th.px(4.0);
        chart.draw_series(pts.into_iter().map(|p| Circle::new(p, r, style)))?;
    }
    if let LegendPlace::Auto(entries) = &panel.legend {
        if !entries.is_empty() {
            let size = legend_size(area, entries, th)?;
            let at = place_legend(
                area,
                chart.plotting_area().get_pixel_range(),
                &obstacles,
                size,
                th,
            );
            draw_legend(area, entries, at, true, th)?;
        }
    }
    Ok(())
}

trait IntoRgb {
    fn into_rgb(self) -> RGBColor;
}
impl IntoRgb for plotters::style::RGBAColor {
    /// Blends onto white.
    fn into_rgb(self) -> RGBColor {
        let a = self.3;
        let m = |v: u8| (v as f64 * a + 255.0 * (1.0 - a)).round() as u8;
        RGBColor(m(self.0), m(self.1), m(self.2))
    }
}

fn subtitle(set: &FigureSet, what: &str) -> String {
    format!("{what} · scenario “{}” · seed {}", set.scenario, set.seed)
}

// ---------------------------------------------------------------------------------------------
// Fig. 3 — voltage state evolution
// ---------------------------------------------------------------------------------------------

fn draw_voltages<DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------------------------
// Fig. 4 — cumulative cost
// ---------------------------------------------------------------------------------------------

fn draw_cost<DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------------------------
// Fig. 5 — estimation error
// ---------------------------------------------------------------------------------------------

/// Rows and columns of the per-scheduler panel grid (at most three columns).
fn grid_shape(s: usize) -> (usize, usize) {
    let s = s.max(1);
    let rows = s.div_ceil(3);
    (rows, s.div_ceil(rows))
}

fn draw_estimation_error<DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------------------------
// Fig. 6 — one voltage under every scheduler
// ---------------------------------------------------------------------------------------------

/// The component of Fig. 6 and whether it was picked automatically.
fn transition_component(set: &FigureSet) -> (usize, bool) {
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

fn draw_transition<DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------------------------
// Table I — channel allocation
// ---------------------------------------------------------------------------------------------

fn draw_allocation<DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------------------------
// Selection timeline
// ---------------------------------------------------------------------------------------------

/// Draws slot ticks `k = 1..=K` under a cell grid spanning `x0..x1` pixels at height `y`.
fn slot_axis<DB: DrawingBackend>(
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

fn draw_selection<DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------------------------
// Relaxed weights heatmap
// ---------------------------------------------------------------------------------------------

fn draw_relaxed<DB: DrawingBackend>(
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

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    /// A unique empty directory under the system temp dir, removed on drop.
    struct TempDir(PathBuf);
    impl TempDir {
        fn new(tag: &str) -> TempDir {
            static COUNTER: AtomicUsize = AtomicUsize::new(0);
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos())
                .unwrap_or(0);
            let dir = std::env::temp_dir().join(format!(
                "gridpoll-plot-{tag}-{}-{}-{nanos}",
                std::process::id(),
                COUNTER.fetch_add(1, Ordering::SeqCst)
            ));
            fs::create_dir_all(&dir).expect("temp dir");
            TempDir(dir)
        }
    }
    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    /// Three sensors, three voltages, K = 40, two schedulers: decaying voltages with wobble.
    fn fixture(relaxed: bool) -> FigureSet {
        let k = 40;
        let x0 = [30.0, 10.0, 20.0];
        let rates = [[0.86, 0.90, 0.84], [0.90, 0.93, 0.91]];
        let seqs: [Vec<usize>; 2] = [
            "1 2 3 3 1 3 2 3 1 3 1 3 2 1 3 3 1 2 3 1 3 1 2 3 1 3 1 3 2 1 3 3 1 2 3 1 3 1 2 3"
                .split(' ')
                .map(|t| t.parse().expect("digit"))
                .collect(),
            (0..k).map(|t| [2, 3, 1][t % 3]).collect(),
        ];
        let names = ["sliding-d5", "round-robin"];
        let schedulers = (0..2)
            .map(|j| {
                let state: Vec<Vec<f64>> = (0..=k)
                    .map(|t| {
                        (0..3)
                            .map(|i| {
                                x0[i] * f64::powi(rates[j][i], t as i32)
                                    + 0.8 * ((t as f64) * (0.7 + 0.3 * i as f64) + j as f64).sin()
                            })
                            .collect()
                    })
                    .collect();
                let estimate = state
                    .iter()
                    .enumerate()
                    .map(|(t, r)| r.iter().map(|v| v + 0.5 * ((t * 7) as f64).cos()).collect())
                    .collect();
                let variance: Vec<Vec<f64>> = (1..=k)
                    .map(|t| {
                        (0..3)
                            .map(|i| {
                                0.05 + 0.1
                                    * (i + 1) as f64
                                    * (1.0 + 0.3 * ((t + i) % 3) as f64)
                                    * (1.0 + j as f64 * 0.4)
                            })
                            .collect()
                    })
                    .collect();
                let trace_p = variance.iter().map(|r| r.iter().sum()).collect();
                let error_rms = (0..=k)
                    .map(|t| {
                        (0..3)
                            .map(|i| {
                                if t == 0 {
                                    1.0
                                } else {
                                    variance[t - 1][i].sqrt() * 1.02
                                }
                            })
                            .collect()
                    })
                    .collect();
                let x: Vec<f64> = (1..=k).map(|t| t as f64).collect();
                let mean: Vec<f64> = (1..=k)
                    .map(|t| (1.0 + 0.6 * j as f64) * 3000.0 * (1.0 - (-(t as f64) / 6.0).exp()))
                    .collect();
                let lo = mean.iter().map(|m| m * 0.85).collect();
                let hi = mean.iter().map(|m| m * 1.18).collect();
                let sequence: Vec<Vec<usize>> = seqs[j].iter().map(|&s| vec![s]).collect();
                let mut allocation = vec![0; 3];
                for sel in &sequence {
                    for &s in sel {
                        allocation[s - 1] += 1;
                    }
                }
                SchedulerFigureData {
                    name: names[j].into(),
                    state,
                    estimate,
                    variance,
                    trace_p,
                    cost_band: Band {
                        label: "cost".into(),
                        x,
                        mean,
                        lo,
                        hi,
                    },
                    error_rms,
                    sequence,
                    allocation,
                }
            })
            .collect();
        let relaxed_weights = relaxed.then(|| {
            (0..3)
                .map(|i| {
                    (0..k)
                        .map(|t| if seqs[0][t] == i + 1 { 0.9 } else { 0.05 })
                        .collect()
                })
                .collect()
        });
        FigureSet {
            scenario: "paper".into(),
            sensor_names: vec!["S1".into(), "S2".into(), "S3".into()],
            state_names: vec!["V1".into(), "V2".into(), "V3".into()],
            unit: "paper units".into(),
            transition_state: None,
            schedulers,
            relaxed_weights,
            runs: 500,
            seed: 7,
        }
    }

    /// A large set: `n` voltages and sensors, horizon `k`, four schedulers (one polling two
    /// sensors per slot, with idle slots), negative deviations and a few non-finite values.
    fn stress_fixture(n: usize, k: usize) -> FigureSet {
        let names = [
            "greedy",
            "sliding-d3",
            "round-robin",
            "relaxed+rounding (s = 2)",
        ];
        let schedulers = names
            .iter()
            .enumerate()
            .map(|(j, name)| {
                let rate = 0.93 - 0.02 * j as f64;
                let state: Vec<Vec<f64>> = (0..=k)
                    .map(|t| {
                        (0..n)
                            .map(|i| {
                                let x0 = if i % 2 == 0 {
                                    -(5.0 + i as f64)
                                } else {
                                    3.0 + i as f64
                                };
                                x0 * rate.powi(t as i32) + 0.4 * ((t + 3 * i) as f64 * 0.3).sin()
                            })
                            .collect()
                    })
                    .collect();
                let estimate = state
                    .iter()
                    .map(|r| r.iter().map(|v| v * 0.97).collect())
                    .collect();
                let variance: Vec<Vec<f64>> = (1..=k)
                    .map(|t| {
                        (0..n)
                            .map(|i| 0.02 * (1 + (t + i + j) % 5) as f64)
                            .collect()
                    })
                    .collect();
                let trace_p = variance.iter().map(|r| r.iter().sum()).collect();
                let error_rms = (0..=k)
                    .map(|t| {
                        (0..n)
                            .map(|i| 0.15 + 0.05 * ((t * (i + 1)) % 4) as f64)
                            .collect()
                    })
                    .collect();
                let x: Vec<f64> = (1..=k).map(|t| t as f64).collect();
                let mean: Vec<f64> = x
                    .iter()
                    .map(|t| (1.0 + 0.1 * j as f64) * 50.0 * t.sqrt())
                    .collect();
                let lo = mean.iter().map(|m| m * 0.9).collect();
                let hi = mean.iter().map(|m| m * 1.1).collect();
                let sequence: Vec<Vec<usize>> = (0..k)
                    .map(|t| match j {
                        3 if t % 17 == 5 => vec![],
                        3 => vec![1 + t % n, 1 + (t + 3) % n],
                        _ => vec![1 + (t * (j + 1) + t / 7) % n],
                    })
                    .collect();
                let mut allocation = vec![0; n];
                for sel in &sequence {
                    for &i in sel {
                        allocation[i - 1] += 1;
                    }
                }
                SchedulerFigureData {
                    name: name.to_string(),
                    state,
                    estimate,
                    variance,
                    trace_p,
                    cost_band: Band {
                        label: String::new(),
                        x,
                        mean,
                        lo,
                        hi,
                    },
                    error_rms,
                    sequence,
                    allocation,
                }
            })
            .collect::<Vec<_>>();
        let mut set = FigureSet {
            scenario: format!("feeder-{n} (stress)"),
            sensor_names: (1..=n).map(|i| format!("S{i}")).collect(),
            state_names: (1..=n).map(|i| format!("V{i}")).collect(),
            unit: "p.u.".into(),
            transition_state: None,
            schedulers,
            relaxed_weights: Some(
                (0..n)
                    .map(|i| {
                        (0..k)
                            .map(|t| 2.0 * (((t + i) % n) as f64 / n as f64))
                            .collect()
                    })
                    .collect(),
            ),
            runs: 2000,
            seed: 12345,
        };
        set.schedulers[0].state[7][2] = f64::NAN;
        set.schedulers[1].cost_band.hi[3] = f64::INFINITY;
        set
    }

    /// CRC-32 (IEEE), bit by bit: enough for checking a PNG chunk.
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in bytes {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }

    /// Checks the PNG signature, the IHDR chunk (length, CRC) and the closing IEND chunk;
    /// returns (width, height).
    fn png_dimensions(bytes: &[u8]) -> (u32, u32) {
        assert!(
            bytes.len() > 57,
            "file too short for a PNG: {} bytes",
            bytes.len()
        );
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        let be =
            |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        assert_eq!(be(8), 13, "IHDR length");
        assert_eq!(&bytes[12..16], b"IHDR", "first chunk must be IHDR");
        assert_eq!(crc32(&bytes[12..29]), be(29), "IHDR CRC");
        assert_eq!(bytes[24], 8, "bit depth");
        assert_eq!(bytes[25], 2, "colour type RGB");
        let end = bytes.len();
        assert_eq!(
            &bytes[end - 8..end - 4],
            b"IEND",
            "file must end with IEND (not truncated)"
        );
        (be(16), be(20))
    }

    #[test]
    fn writes_every_figure_as_png_of_the_expected_size() {
        let set = fixture(true);
        let dir = TempDir::new("all");
        let out = dir.0.join("nested/figures");
        let written = write_figures(&set, &out).expect("figures written");
        let names: Vec<String> = written
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "fig3_voltages.png",
                "fig4_cost.png",
                "fig5_estimation_error.png",
                "fig6_transition.png",
                "allocation.png",
                "selection.png",
                "relaxed_weights.png"
            ]
        );
        for fig in Figure::ALL {
            let path = out.join(fig.file_name());
            let bytes = fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let dims = png_dimensions(&bytes);
            assert_eq!(dims, fig.size(&set), "{}", fig.file_name());
            assert!(
                bytes.len() > 10_000,
                "{} suspiciously small",
                fig.file_name()
            );
        }
        // Two schedulers: the paper-like sizes.
        assert_eq!(Figure::Voltages.size(&set), (1200, 800));
        assert_eq!(Figure::Cost.size(&set), (1200, 800));
        assert_eq!(Figure::EstimationError.size(&set), (1200, 800));
        // Nothing but the figures is left behind (no temporary files).
        let mut left: Vec<String> = fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        let mut expected = names.clone();
        expected.sort();
        assert_eq!(left, expected);
    }

    /// Renders into memory with the same drawing code the files use.
    fn rendered(fig: Figure, set: &FigureSet) -> (u32, u32, Vec<u8>) {
        ensure_fonts().expect("fonts");
        render(fig, set).unwrap_or_else(|e| panic!("{}: {e}", fig.file_name()))
    }

    /// Darker than the subtitle's grey (85): only the title's ink (25) and its core pixels.
    fn is_dark(px: &[u8]) -> bool {
        (px[0] as u32 + px[1] as u32 + px[2] as u32) < 3 * 60
    }

    #[test]
    fn figures_are_not_blank_and_have_a_title() {
        let set = fixture(true);
        for fig in Figure::ALL {
            let (w, h, rgb) = rendered(fig, &set);
            assert_eq!(rgb.len(), (w * h * 3) as usize);
            let inked = rgb.chunks(3).filter(|p| p != &[255, 255, 255]).count();
            let total = (w * h) as usize;
            assert!(
                inked * 100 > total * 3,
                "{}: only {inked} of {total} pixels differ from the background",
                fig.file_name()
            );
            // Title text: near-black (INK) pixels in the title line, above the grey subtitle,
            // spread across a title's width.
            let mut dark = 0;
            let (mut min_x, mut max_x) = (usize::MAX, 0);
            for y in 6..50 {
                for x in 0..w as usize {
                    let i = (y * w as usize + x) * 3;
                    if is_dark(&rgb[i..i + 3]) {
                        dark += 1;
                        min_x = min_x.min(x);
                        max_x = max_x.max(x);
                    }
                }
            }
            assert!(
                dark > 800,
                "{}: only {dark} dark pixels in the title block",
                fig.file_name()
            );
            assert!(
                max_x - min_x > 150,
                "{}: title text too narrow",
                fig.file_name()
            );
        }
    }

    #[test]
    fn every_scheduler_colour_appears_in_the_cost_figure() {
        let set = fixture(false);
        let (_, _, rgb) = rendered(Figure::Cost, &set);
        for j in 0..set.schedulers.len() {
            let c = scheduler_color(j);
            let hits = rgb.chunks(3).filter(|p| p == &[c.0, c.1, c.2]).count();
            assert!(
                hits > 500,
                "scheduler {j} colour drawn on only {hits} pixels"
            );
        }
    }

    #[test]
    fn selection_cells_take_the_sensor_colours() {
        let set = fixture(false);
        let (_, _, rgb) = rendered(Figure::Selection, &set);
        for i in 0..3 {
            let c = component_color(i);
            let hits = rgb.chunks(3).filter(|p| p == &[c.0, c.1, c.2]).count();
            assert!(
                hits > 2_000,
                "sensor {} colour on only {hits} pixels",
                i + 1
            );
        }
    }

    #[test]
    fn missing_relaxation_skips_its_figure() {
        let set = fixture(false);
        let dir = TempDir::new("norelax");
        let written = write_figures(&set, &dir.0).expect("figures written");
        assert_eq!(written.len(), 6);
        // Writing again replaces the files in place.
        assert_eq!(write_figures(&set, &dir.0).expect("rewritten"), written);
        assert_eq!(
            fs::read_dir(&dir.0).unwrap().count(),
            6,
            "no temporary files left"
        );
        assert!(written.iter().all(|p| !p.ends_with("relaxed_weights.png")));
        assert!(!dir.0.join("relaxed_weights.png").exists());
    }

    #[test]
    fn unwritable_out_dir_is_a_clear_error() {
        let set = fixture(false);
        let dir = TempDir::new("unwritable");
        let file = dir.0.join("not-a-dir");
        fs::write(&file, b"x").unwrap();
        // Works as root too: no permission bits involved, a file stands where a directory must.
        for out in [file.join("figs"), file.clone()] {
            let err = write_figures(&set, &out).expect_err("must fail");
            let msg = err.to_string();
            assert!(matches!(err, PlotError::CreateDir { .. }), "{msg}");
            assert!(
                msg.contains(&out.display().to_string()),
                "names the path: {msg}"
            );
            assert!(msg.contains("writable"), "says what to do: {msg}");
        }
    }

    #[test]
    fn inconsistent_data_are_rejected_before_writing() {
        let dir = TempDir::new("invalid");
        let out = dir.0.join("figs");
        let mut set = fixture(false);
        set.schedulers[1].sequence[4] = vec![4];
        let msg = write_figures(&set, &out)
            .expect_err("sensor 4 of 3")
            .to_string();
        assert!(
            msg.contains("round-robin") && msg.contains("k = 5") && msg.contains("sensor 4"),
            "{msg}"
        );
        assert!(!out.exists(), "nothing written for invalid data");

        let mut set = fixture(false);
        set.schedulers[0].state[3].pop();
        let msg = write_figures(&set, &out)
            .expect_err("short row")
            .to_string();
        assert!(msg.contains("state[3]"), "{msg}");

        let mut set = fixture(false);
        set.transition_state = Some(3);
        assert!(write_figures(&set, &out).is_err());
    }

    #[test]
    fn non_finite_values_and_odd_shapes_still_draw() {
        let mut set = fixture(true);
        set.schedulers[0].state[5][1] = f64::NAN;
        set.schedulers[0].cost_band.hi[3] = f64::INFINITY;
        set.schedulers[1].sequence[2] = vec![1, 3]; // two sensors in one slot
        set.schedulers[1].sequence[3] = vec![]; // idle slot
        set.relaxed_weights.as_mut().unwrap()[0][0] = f64::NAN;
        set.schedulers.push(SchedulerFigureData {
            name: "greedy".into(),
            ..set.schedulers[0].clone()
        });
        set.transition_state = Some(2);
        for fig in Figure::ALL {
            rendered(fig, &set);
        }
        assert_eq!(Figure::Voltages.size(&set).1, 130 + 335 * 3);
        assert_eq!(Figure::Selection.size(&set).1, 212 + 62 * 3);
    }

    #[test]
    fn transition_picks_the_largest_initial_deviation() {
        let mut set = fixture(false);
        assert_eq!(transition_component(&set), (0, true));
        for s in &mut set.schedulers {
            s.state[0] = vec![1.0, -40.0, 3.0];
        }
        assert_eq!(transition_component(&set), (1, true));
        set.transition_state = Some(2);
        assert_eq!(transition_component(&set), (2, false));
    }

    #[test]
    fn downsample_averages_blocks() {
        // 4×2 RGB image → 2×1: each output pixel is the rounded mean of its 2×2 block.
        let src: Vec<u8> = vec![
            0, 0, 0, 255, 255, 255, 10, 20, 30, 10, 20, 30, //
            255, 255, 255, 0, 0, 0, 10, 20, 30, 14, 24, 34,
        ];
        assert_eq!(downsample(&src, 4, 2, 2), vec![128, 128, 128, 11, 21, 31]);
    }

    #[test]
    fn tick_and_legend_numbers() {
        assert_eq!(fmt_tick(0.0, 5.0), "0");
        assert_eq!(fmt_tick(0.0, 0.2), "0.0");
        assert_eq!(fmt_change(-0.37), "−37 %");
        assert_eq!(fmt_change(-0.0033), "−0.3 %");
        assert_eq!(fmt_change(0.0001), "±0 %");
        assert_eq!(fmt_tick(15.0, 5.0), "15");
        assert_eq!(fmt_tick(-2.5, 0.5), "−2.5");
        assert_eq!(fmt_tick(0.4, 0.2), "0.4");
        assert_eq!(fmt_tick(0.05, 0.05), "0.05");
        assert_eq!(fmt_tick(2000.0, 500.0), "2000");
        assert_eq!(fmt_sig(1234.6), "1235");
        assert_eq!(subscript(40), "₄₀");
        assert_eq!(fmt_sig(12.345), "12.3");
        assert_eq!(fmt_sig(0.057), "0.057");
        assert_eq!(fmt_sig(30.0), "30");
        assert_eq!(nice_step(40.0, 10), 5.0);
        assert_eq!(nice_step(1.0, 5), 0.2);
    }

    /// Writes the fixture's figures to `$GRIDPOLL_PLOT_SAMPLES` when set (for looking at them).
    #[test]
    fn write_samples_when_asked() {
        if let Some(dir) = std::env::var_os("GRIDPOLL_PLOT_SAMPLES") {
            let dir = Path::new(&dir);
            write_figures(&fixture(true), &dir.join("fixture")).expect("samples");
            write_figures(&stress_fixture(12, 200), &dir.join("stress")).expect("samples");
        }
    }

    #[test]
    fn large_sets_draw() {
        let set = stress_fixture(12, 200);
        for fig in Figure::ALL {
            let (w, h, rgb) = rendered(fig, &set);
            let inked = rgb.chunks(3).filter(|p| p != &[255, 255, 255]).count();
            assert!(inked * 100 > (w * h) as usize * 3, "{}", fig.file_name());
        }
    }
}
