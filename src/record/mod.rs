//! Rerun recorder: writes a scheduling run (one or several schedulers, an optional
//! relaxation) into a Rerun `.rrd` recording, or streams it to a running viewer,
//! together with a ready dashboard layout (a blueprint built here in Rust and sent
//! with the data, so the viewer opens on it without any extra file).
//!
//! This module depends on no other gridpoll module: the caller maps its results
//! into the plain input types below.
//!
//! # API
//!
//! ```text
//! RecordingMeta   { scenario_name, scenario_text (TOML), seed, version, sensor_names }
//! SchedulerTrace  { name, sequence[k-1] = sensors reporting in slot k (0-based),
//!                   trace_p[k-1], covariances[k-1] (n*n column-major),
//!                   example: Option<EpisodeTrace>, bands: Option<MonteCarloBands> }
//! EpisodeTrace    { state[k] k=0..K, estimate[k] k=0..K, control[k] k=0..K-1,
//!                   cumulative_cost[k-1] k=1..K }
//! MonteCarloBands { runs (the first runs of the Monte Carlo the bands summarise),
//!                   cost_{mean,p05,p95}[k-1] k=1..K, state_{mean,p05,p95}[k] k=0..K }
//! RelaxTrace      { weights[i][k-1] (N rows x K columns), lower_bound }
//! Sink            File(PathBuf) | Connect(Option<String>)
//!
//! Recorder::open(sink, force, &meta)   -> Result<Recorder, RecordError>  // checks the destination first
//! recorder.log_scheduler(&trace)       -> Result<(), RecordError>       // once per scheduler
//! recorder.log_relaxation(&relax)      -> Result<(), RecordError>       // at most once
//! recorder.finish()                    -> Result<(), RecordError>       // layout, flush, rename
//! ```
//!
//! A file recording is written to a hidden temporary file next to the target
//! (`.NAME.partial-PID`) and renamed to the final name only by [`Recorder::finish`];
//! a [`Recorder`] dropped without `finish` (an error, a panic unwinding) deletes the
//! temporary file, so an interrupted run never leaves a truncated recording under
//! the requested name. (A process killed outright runs no destructor: then only the
//! hidden partial file can remain, never a half-written `NAME`.)
//!
//! `Sink::Connect(None)` streams to `rerun+http://127.0.0.1:9876/proxy` (the default
//! of `rerun`); `Some("host:port")` or a full `rerun+http://…/proxy` URL picks
//! another viewer. `open` checks that something listens there, so a forgotten
//! viewer is reported before the computation starts.
//!
//! # Entity paths
//!
//! All temporal data is on the sequence timeline `step` (= slot k). `<s>` is the
//! scheduler name, `i` is 1-based (state / sensor number), `j` is 1-based (control).
//! Sensor entity names are always `S{i}`; the labels shown are `sensor_names[i-1]`.
//!
//! | entity path | archetype | steps | content |
//! |---|---|---|---|
//! | `meta/scenario` | TextDocument (markdown), static | – | scenario name, seed, version, sensors, TOML source |
//! | `meta/seed` | TextDocument, static | – | the seed |
//! | `meta/version` | TextDocument, static | – | gridpoll version |
//! | `meta/summary` | TextDocument (markdown), static | – | comparison table of all schedulers (+ lower bound), written by `finish` |
//! | `<s>/state/v{i}` | Scalars + SeriesLines | 0..K | true voltage deviation of the example episode |
//! | `<s>/estimate/v{i}` | Scalars + SeriesLines | 0..K | Kalman estimate |
//! | `<s>/estimate/v{i}/upper`, `…/lower` | Scalars + SeriesLines | 1..K | estimate ± 2σ, σ² = P_k(i,i) |
//! | `<s>/covariance/trace` | Scalars + SeriesLines | 1..K | trace(P_k) |
//! | `<s>/covariance/var{i}` | Scalars + SeriesLines | 1..K | P_k(i,i) |
//! | `<s>/covariance/trace_sum` | Scalars + SeriesLines | 1..K | Σ_{j≤k} trace(P_j) (compare with `relaxed/lower_bound`) |
//! | `<s>/covariance/matrix` | Tensor n×n | 1..K | P_k |
//! | `<s>/selection` | StateChange (+ StateConfiguration, static) | 1..K | names of the reporting sensors, e.g. `S2` (`S1+S3` if several) |
//! | `<s>/selection/S{i}` | Scalars + SeriesPoints | slots where S{i} reports | height i: a per-sensor scatter |
//! | `<s>/selection/log` | TextLog | 1..K | `slot k: S2 reports` |
//! | `<s>/allocation` | BarChart | 1..K | slots per sensor so far (at step K: the paper's Table I) |
//! | `<s>/allocation/S{i}` | BarChart (one bar, colour of S{i}) | 1..K | slots of S{i} so far |
//! | `<s>/allocation/table` | TextDocument (markdown), static | – | slots and share per sensor |
//! | `<s>/control/u{j}` | Scalars + SeriesLines | 0..K-1 | control input of the example episode |
//! | `<s>/cost/cumulative` | Scalars + SeriesLines | 1..K | cumulative LQR cost of the example episode |
//! | `<s>/mc/cost/{mean,p05,p95}` | Scalars + SeriesLines | 1..K | Monte Carlo cumulative cost band over the first `runs` runs (named so) |
//! | `<s>/mc/state/v{i}/{mean,p05,p95}` | Scalars + SeriesLines | 0..K | Monte Carlo state band, same runs |
//! | `relaxed/weights` | Tensor N×K, static | – | relaxed weights π_{i,k} (heatmap; rows = sensors, columns = slots) |
//! | `relaxed/weights/S{i}` | Scalars + SeriesLines | 1..K | π_{i,k} |
//! | `relaxed/lower_bound` | Scalars + SeriesLines (1..K), TextDocument (static) | 1..K | lower bound on Σ_k trace(P_k), constant |
//!
//! Colours: sensor S{i} has the same colour in the selection lane, scatter, text
//! log, allocation bars and relaxed weights; state v{i} has the same colour in every
//! voltage view (true, estimate, band, Monte Carlo). The layout is described in
//! `viz/README.md`.

use std::io::Write as _;
use std::net::{TcpStream, ToSocketAddrs as _};
use std::path::{Path, PathBuf};
use std::time::Duration;

use rerun::blueprint::components::{Corner2D, PanelState, PlayState, ViewFit};
use rerun::blueprint::{
    BarChartView, Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Horizontal,
    SelectionPanel, Spatial2DView, StateTimelineView, Tabs, TensorView, TextDocumentView,
    TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::external::re_sdk_types::blueprint::archetypes::{
    PlotLegend, ScalarAxis, TensorScalarMapping, TensorViewFit,
};
use rerun::external::re_uri::RedapUri;
use rerun::log::LogMsg;
use rerun::{RecordingStream, RecordingStreamBuilder};

mod blueprint;
mod feeder;

pub use feeder::{branch_strips, deviation_color, tree_layout, FeederLayout, FeederSeries};

/// The timeline every temporal value is logged on: slot k.
pub const TIMELINE: &str = "step";

/// Application id of the recordings (the viewer groups recordings and layouts by it).
const APP_ID: &str = "gridpoll";

/// Viewer version that opens the recordings (the SDK is pinned to the same one).
pub const VIEWER_VERSION: &str = "0.36.3";

/// Width of an allocation bar (sensor numbers are 1 apart).
const BAR_WIDTH: f64 = 0.8;

/// Scheduler names that would collide with the recorder's own top-level entities.
const RESERVED_NAMES: &[&str] = &["meta"];

/// Cost against a swept parameter (`gridpoll sweep --record`).
#[derive(Debug, Clone, Default)]
pub struct SweepTrace {
    /// The swept path shown on the x axis (`schedule.window`).
    pub parameter: String,
    /// One line per scheduler (and per value of any other swept path).
    pub lines: Vec<SweepLine>,
}

/// One line of a [`SweepTrace`]: values at the grid points, NaN where the
/// scheduler refused the point.
#[derive(Debug, Clone, Default)]
pub struct SweepLine {
    pub name: String,
    /// Parameter values.
    pub x: Vec<f64>,
    /// Monte Carlo mean cost and its 95 % CI.
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// Exact expected cost.
    pub expected: Vec<f64>,
}

/// Timeline of sweep recordings: the position along the swept values.
pub const SWEEP_TIMELINE: &str = "point";

/// Static facts about the run, shown in `meta/*`.
#[derive(Debug, Clone, Default)]
pub struct RecordingMeta {
    pub scenario_name: String,
    /// TOML source of the scenario.
    pub scenario_text: String,
    pub seed: u64,
    pub version: String,
    /// "S1", "S2", … as the user sees them; index = 0-based sensor id.
    pub sensor_names: Vec<String>,
}

/// One scheduler's result.
#[derive(Debug, Clone, Default)]
pub struct SchedulerTrace {
    /// Entity-path-safe label (letters, digits, `-`, `_`, `.`), e.g. "round-robin".
    pub name: String,
    /// `sequence[k-1]` = sensors (0-based) reporting in slot k, k = 1..K.
    pub sequence: Vec<Vec<usize>>,
    /// trace(P_k), k = 1..K.
    pub trace_p: Vec<f64>,
    /// P_k column-major n×n, k = 1..K.
    pub covariances: Vec<Vec<f64>>,
    /// One closed-loop episode (the first Monte Carlo run).
    pub example: Option<EpisodeTrace>,
    pub bands: Option<MonteCarloBands>,
}

/// One closed-loop episode.
#[derive(Debug, Clone, Default)]
pub struct EpisodeTrace {
    /// k = 0..K, n values each.
    pub state: Vec<Vec<f64>>,
    /// k = 0..K, n values each.
    pub estimate: Vec<Vec<f64>>,
    /// u_k, k = 0..K-1, m values each.
    pub control: Vec<Vec<f64>>,
    /// k = 1..K.
    pub cumulative_cost: Vec<f64>,
}

/// Percentile bands over Monte Carlo runs.
#[derive(Debug, Clone, Default)]
pub struct MonteCarloBands {
    /// Runs the bands summarise: the first `runs` runs of the Monte Carlo
    /// (gridpoll keeps at most 10 000, so the bands' memory is bounded; the
    /// series and the summary say so).
    pub runs: usize,
    /// Cumulative cost, k = 1..K.
    pub cost_mean: Vec<f64>,
    pub cost_p05: Vec<f64>,
    pub cost_p95: Vec<f64>,
    /// k = 0..K, n values each.
    pub state_mean: Vec<Vec<f64>>,
    pub state_p05: Vec<Vec<f64>>,
    pub state_p95: Vec<Vec<f64>>,
}

/// The relaxed (convex) scheduling problem's solution.
#[derive(Debug, Clone, Default)]
pub struct RelaxTrace {
    /// N rows (sensors) × K columns: π_{i,k}.
    pub weights: Vec<Vec<f64>>,
    /// Lower bound on Σ_k trace(P_k).
    pub lower_bound: f64,
}

/// Where the recording goes.
#[derive(Debug, Clone)]
pub enum Sink {
    /// An `.rrd` file.
    File(PathBuf),
    /// A running viewer (`rerun`), at the given address or the default one.
    Connect(Option<String>),
}

/// Everything that can go wrong; each message names the place and the way out.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot record to {path}: directory {dir} does not exist; create it or choose another output path")]
    NoSuchDirectory { path: PathBuf, dir: PathBuf },
    #[error("cannot record to {path}: {dir} is not a directory; choose an output path inside a directory")]
    ParentNotDirectory { path: PathBuf, dir: PathBuf },
    #[error("cannot record to {path}: it is a directory; give a file name such as {}", path.join("run.rrd").display())]
    IsDirectory { path: PathBuf },
    #[error("{path} already exists; pass --force to overwrite it or choose another output path")]
    AlreadyExists { path: PathBuf },
    #[error(
        "cannot write in {dir} ({source}); check its permissions or choose another output path"
    )]
    NotWritable {
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "invalid viewer address {addr:?} ({reason}); use host:port or rerun+http://host:port/proxy"
    )]
    BadAddress { addr: String, reason: String },
    #[error("no Rerun viewer is listening at {url} ({source}); start one with `rerun` (version {VIEWER_VERSION}) or record to a file instead")]
    ViewerUnreachable {
        url: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot record scheduler {scheduler:?}: {reason} (this is a bug in the caller, please report it)")]
    InvalidInput { scheduler: String, reason: String },
    #[error(
        "Rerun failed while recording to {dest}: {message}; the recording is incomplete, run again"
    )]
    Rerun { dest: String, message: String },
    #[error("could not finish the recording {dest}: {message}; nothing was written under that name, run again")]
    Flush { dest: String, message: String },
    #[error("could not move the finished recording from {tmp} to {path} ({source}); check the directory and run again")]
    Rename {
        tmp: PathBuf,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

enum Dest {
    File { path: PathBuf, tmp: PathBuf },
    Viewer { url: String },
}

impl Dest {
    fn describe(&self) -> String {
        match self {
            Dest::File { path, .. } => path.display().to_string(),
            Dest::Viewer { url } => format!("the viewer at {url}"),
        }
    }
}

/// What `finish` needs to lay out the dashboard and the summary table.
struct SchedulerSummary {
    name: String,
    n_state: usize,
    n_control: usize,
    has_example: bool,
    has_bands: bool,
    sum_trace: f64,
    slots: Vec<usize>,
    final_cost: Option<f64>,
    mc_final: Option<(usize, f64, f64, f64)>,
}

struct RelaxSummary {
    lower_bound: f64,
}

/// An open recording. Log schedulers and the relaxation, then call [`Recorder::finish`].
pub struct Recorder {
    rec: Option<RecordingStream>,
    dest: Dest,
    sensor_names: Vec<String>,
    schedulers: Vec<SchedulerSummary>,
    relax: Option<RelaxSummary>,
    /// Entity names of the sweep lines, when a sweep was logged.
    sweep: Option<Vec<String>>,
    /// Scheduler entity names of the Feeder tab, when a feeder was logged.
    feeder: Option<feeder::FeederTab>,
}

// ---------------------------------------------------------------------------
// Colours

/// Sensors: a categorical palette (Tableau 10), cycled past ten sensors.
const SENSOR_PALETTE: [[u8; 3]; 10] = [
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
const STATE_PALETTE: [[u8; 3]; 8] = [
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
const BOUND_COLOR: [u8; 3] = [200, 200, 200];

/// Schedulers in the overlay views.
const SCHEDULER_PALETTE: [[u8; 3]; 6] = [
    [27, 158, 119],
    [217, 95, 2],
    [117, 112, 179],
    [231, 41, 138],
    [102, 166, 30],
    [166, 118, 29],
];

fn rgb(c: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

fn rgba(c: [u8; 3], a: u8) -> rerun::Color {
    rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], a)
}

fn sensor_color(i: usize) -> [u8; 3] {
    SENSOR_PALETTE[i % SENSOR_PALETTE.len()]
}

fn state_color(i: usize) -> [u8; 3] {
    STATE_PALETTE[i % STATE_PALETTE.len()]
}

fn scheduler_color(i: usize) -> [u8; 3] {
    SCHEDULER_PALETTE[i % SCHEDULER_PALETTE.len()]
}

// ---------------------------------------------------------------------------
// Opening

impl Recorder {
    /// Checks the destination before any work, so the caller can fail fast.
    ///
    /// For a file: the parent directory must exist and be writable, the path must
    /// not be a directory, and an existing file is refused unless `force`.
    /// For a viewer: something must accept connections at the address.
    pub fn open(sink: Sink, force: bool, meta: &RecordingMeta) -> Result<Recorder, RecordError> {
        let (dest, rec) = match sink {
            Sink::File(path) => {
                let tmp = prepare_file(&path, force)?;
                let dest = Dest::File {
                    path: path.clone(),
                    tmp: tmp.clone(),
                };
                let rec = builder(meta).save(&tmp).map_err(|e| {
                    // The probe file must not outlive a failed open.
                    let _ = std::fs::remove_file(&tmp);
                    RecordError::Rerun {
                        dest: path.display().to_string(),
                        message: e.to_string(),
                    }
                })?;
                (dest, rec)
            }
            Sink::Connect(addr) => {
                let url = viewer_url(addr.as_deref());
                probe_viewer(&url)?;
                let rec = builder(meta).connect_grpc_opts(url.clone()).map_err(|e| {
                    RecordError::Rerun {
                        dest: url.clone(),
                        message: e.to_string(),
                    }
                })?;
                (Dest::Viewer { url }, rec)
            }
        };
        // Only `step` should show in the time panel: the wall-clock and tick
        // timelines would only confuse a reader of slot-indexed data.
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);

        let mut recorder = Recorder {
            rec: Some(rec),
            dest,
            sensor_names: meta.sensor_names.clone(),
            schedulers: Vec::new(),
            relax: None,
            sweep: None,
            feeder: None,
        };
        recorder.log_meta(meta)?;
        Ok(recorder)
    }

    fn rec(&self) -> &RecordingStream {
        // `rec` is only taken by `finish` (which consumes self) and by `drop`.
        self.rec
            .as_ref()
            .expect("recording stream is present until finish")
    }

    fn err(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError::Rerun {
            dest: self.dest.describe(),
            message: e.to_string(),
        }
    }

    fn sensor_label(&self, i: usize) -> String {
        self.sensor_names
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("S{}", i + 1))
    }
}

fn builder(meta: &RecordingMeta) -> RecordingStreamBuilder {
    let mut b = RecordingStreamBuilder::new(APP_ID)
        // Asked-for recordings ignore a stray `RERUN=off`, which would otherwise
        // leave an empty file under the requested name.
        .enabled(true);
    if !meta.scenario_name.is_empty() {
        b = b.recording_name(meta.scenario_name.clone());
    }
    b
}

/// Validates the file destination and reserves the temporary file.
fn prepare_file(path: &Path, force: bool) -> Result<PathBuf, RecordError> {
    let Some(file_name) = path.file_name() else {
        return Err(RecordError::IsDirectory {
            path: path.to_path_buf(),
        });
    };
    if path.is_dir() {
        return Err(RecordError::IsDirectory {
            path: path.to_path_buf(),
        });
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.exists() {
        return Err(RecordError::NoSuchDirectory {
            path: path.to_path_buf(),
            dir,
        });
    }
    if !dir.is_dir() {
        return Err(RecordError::ParentNotDirectory {
            path: path.to_path_buf(),
            dir,
        });
    }
    if path.exists() && !force {
        return Err(RecordError::AlreadyExists {
            path: path.to_path_buf(),
        });
    }
    let tmp = dir.join(format!(
        ".{}.partial-{}",
        file_name.to_string_lossy(),
        std::process::id()
    ));
    // Creating the file is the only reliable writability test (permission bits
    // say nothing for root, read-only mounts, quotas...).
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&tmp)
        .and_then(|mut f| f.flush())
        .map_err(|source| RecordError::NotWritable {
            dir: dir.clone(),
            source,
        })?;
    Ok(tmp)
}

fn viewer_url(addr: Option<&str>) -> String {
    match addr.map(str::trim) {
        None | Some("") => rerun::DEFAULT_CONNECT_URL.to_owned(),
        Some(a) if a.contains("://") => a.to_owned(),
        Some(a) => format!("rerun+http://{a}/proxy"),
    }
}

fn probe_viewer(url: &str) -> Result<(), RecordError> {
    let bad = |reason: String| RecordError::BadAddress {
        addr: url.to_owned(),
        reason,
    };
    let parsed: RedapUri = url.parse().map_err(|e| bad(format!("{e}")))?;
    let RedapUri::Proxy(proxy) = parsed else {
        return Err(bad("not a viewer (proxy) endpoint".to_owned()));
    };
    let host = proxy.origin.host.to_string();
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let addrs: Vec<_> = (host, proxy.origin.port)
        .to_socket_addrs()
        .map_err(|e| bad(format!("cannot resolve host: {e}")))?
        .collect();
    let mut last = std::io::Error::other("host resolved to no address");
    for a in addrs {
        match TcpStream::connect_timeout(&a, Duration::from_secs(2)) {
            Ok(_) => return Ok(()),
            Err(e) => last = e,
        }
    }
    Err(RecordError::ViewerUnreachable {
        url: url.to_owned(),
        source: last,
    })
}

// ---------------------------------------------------------------------------
// Logging helpers

fn steps(from: usize, len: usize) -> Vec<i64> {
    (from..from + len).map(|k| k as i64).collect()
}

impl Recorder {
    /// A scalar series in one chunk: `values[idx]` at step `steps[idx]`.
    fn series(&self, path: &str, steps: Vec<i64>, values: Vec<f64>) -> Result<(), RecordError> {
        let cols = rerun::Scalars::new(values)
            .columns_of_unit_batches()
            .map_err(|e| self.err(e))?;
        self.rec()
            .send_columns(
                path,
                [rerun::TimeColumn::new_sequence(TIMELINE, steps)],
                cols,
            )
            .map_err(|e| self.err(e))
    }

    fn line_style(
        &self,
        path: &str,
        name: &str,
        color: rerun::Color,
        width: f32,
    ) -> Result<(), RecordError> {
        self.rec()
            .log_static(
                path,
                &rerun::SeriesLines::new()
                    .with_names([name])
                    .with_colors([color])
                    .with_widths([width]),
            )
            .map_err(|e| self.err(e))
    }

    fn styled_line(
        &self,
        path: &str,
        name: &str,
        color: rerun::Color,
        width: f32,
        steps: Vec<i64>,
        values: Vec<f64>,
    ) -> Result<(), RecordError> {
        self.line_style(path, name, color, width)?;
        self.series(path, steps, values)
    }

    fn text_static(&self, path: &str, text: &str, markdown: bool) -> Result<(), RecordError> {
        let doc = if markdown {
            rerun::TextDocument::from_markdown(text)
        } else {
            rerun::TextDocument::new(text)
        };
        self.rec().log_static(path, &doc).map_err(|e| self.err(e))
    }

    fn log_meta(&mut self, meta: &RecordingMeta) -> Result<(), RecordError> {
        let sensors = meta
            .sensor_names
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let entity = format!("S{}", i + 1);
                if *s == entity {
                    format!("`{s}`")
                } else {
                    format!("`{s}` (entity `{entity}`)")
                }
            })
            .collect::<Vec<_>>()
            .join(", ");
        let doc = format!(
            "# {}\n\n* seed: `{}`\n* gridpoll version: `{}`\n* sensors: {}\n\n## Scenario (TOML)\n\n```toml\n{}\n```\n",
            if meta.scenario_name.is_empty() {
                "scenario"
            } else {
                &meta.scenario_name
            },
            meta.seed,
            meta.version,
            if sensors.is_empty() { "none" } else { &sensors },
            meta.scenario_text.trim_end()
        );
        self.text_static("meta/scenario", &doc, true)?;
        self.text_static("meta/seed", &meta.seed.to_string(), false)?;
        self.text_static("meta/version", &meta.version, false)
    }
}

// ---------------------------------------------------------------------------
// Validation

fn invalid(name: &str, reason: impl Into<String>) -> RecordError {
    RecordError::InvalidInput {
        scheduler: name.to_owned(),
        reason: reason.into(),
    }
}

fn check_rows(
    name: &str,
    what: &str,
    rows: &[Vec<f64>],
    len: usize,
    width: usize,
) -> Result<(), RecordError> {
    if rows.len() != len {
        return Err(invalid(
            name,
            format!("{what} has {} rows, expected {len}", rows.len()),
        ));
    }
    if let Some((k, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != width) {
        return Err(invalid(
            name,
            format!("{what}[{k}] has {} values, expected {width}", r.len()),
        ));
    }
    Ok(())
}

fn check_len(name: &str, what: &str, v: &[f64], len: usize) -> Result<(), RecordError> {
    if v.len() != len {
        return Err(invalid(
            name,
            format!("{what} has {} values, expected {len}", v.len()),
        ));
    }
    Ok(())
}

/// Returns (K, n, m).
fn validate_scheduler(
    t: &SchedulerTrace,
    n_sensors: usize,
    taken: &[SchedulerSummary],
) -> Result<(usize, usize, usize), RecordError> {
    let name = t.name.as_str();
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
    {
        return Err(invalid(
            name,
            "the name must be non-empty and use only letters, digits, '-', '_' and '.'",
        ));
    }
    if RESERVED_NAMES.contains(&name) {
        return Err(invalid(
            name,
            "this name is reserved for the recording's metadata",
        ));
    }
    if taken.iter().any(|s| s.name == name) {
        return Err(invalid(
            name,
            "a scheduler with this name was already recorded",
        ));
    }
    let k_len = t.sequence.len();
    if k_len == 0 {
        return Err(invalid(name, "the schedule is empty (K = 0)"));
    }
    if let Some((k, bad)) = t
        .sequence
        .iter()
        .enumerate()
        .find_map(|(k, s)| s.iter().find(|&&i| i >= n_sensors).map(|&i| (k, i)))
    {
        return Err(invalid(
            name,
            format!(
                "slot {} uses sensor index {bad}, but only {n_sensors} sensor names were given",
                k + 1
            ),
        ));
    }
    check_len(name, "trace_p", &t.trace_p, k_len)?;
    if t.covariances.len() != k_len {
        return Err(invalid(
            name,
            format!(
                "covariances has {} matrices, expected {k_len}",
                t.covariances.len()
            ),
        ));
    }
    let nn = t.covariances[0].len();
    let n = (nn as f64).sqrt().round() as usize;
    if n == 0 || n * n != nn {
        return Err(invalid(
            name,
            format!("covariance has {nn} entries, not n*n"),
        ));
    }
    check_rows(name, "covariances", &t.covariances, k_len, nn)?;
    let mut m = 0;
    if let Some(ep) = &t.example {
        check_rows(name, "example.state", &ep.state, k_len + 1, n)?;
        check_rows(name, "example.estimate", &ep.estimate, k_len + 1, n)?;
        m = ep.control.first().map_or(0, Vec::len);
        check_rows(name, "example.control", &ep.control, k_len, m)?;
        check_len(name, "example.cumulative_cost", &ep.cumulative_cost, k_len)?;
    }
    if let Some(b) = &t.bands {
        check_len(name, "bands.cost_mean", &b.cost_mean, k_len)?;
        check_len(name, "bands.cost_p05", &b.cost_p05, k_len)?;
        check_len(name, "bands.cost_p95", &b.cost_p95, k_len)?;
        check_rows(name, "bands.state_mean", &b.state_mean, k_len + 1, n)?;
        check_rows(name, "bands.state_p05", &b.state_p05, k_len + 1, n)?;
        check_rows(name, "bands.state_p95", &b.state_p95, k_len + 1, n)?;
    }
    Ok((k_len, n, m))
}

// ---------------------------------------------------------------------------
// Schedulers and relaxation

impl Recorder {
    /// Logs one scheduler under `<name>/…` (see the table in the module doc).
    pub fn log_scheduler(&mut self, trace: &SchedulerTrace) -> Result<(), RecordError> {
        let n_sensors = self.sensor_names.len();
        let (k_len, n, m) = validate_scheduler(trace, n_sensors, &self.schedulers)?;
        let s = trace.name.as_str();
        let idx = self.schedulers.len();

        // Covariance.
        self.styled_line(
            &format!("{s}/covariance/trace"),
            &format!("{s}: trace P"),
            rgb(scheduler_color(idx)),
            2.0,
            steps(1, k_len),
            trace.trace_p.clone(),
        )?;
        let cumsum: Vec<f64> = trace
            .trace_p
            .iter()
            .scan(0.0, |acc, v| {
                *acc += v;
                Some(*acc)
            })
            .collect();
        let sum_trace = cumsum.last().copied().unwrap_or(0.0);
        self.styled_line(
            &format!("{s}/covariance/trace_sum"),
            &format!("{s}: Σ trace P"),
            rgb(scheduler_color(idx)),
            2.0,
            steps(1, k_len),
            cumsum,
        )?;
        for i in 0..n {
            let var: Vec<f64> = trace.covariances.iter().map(|p| p[i * n + i]).collect();
            self.styled_line(
                &format!("{s}/covariance/var{}", i + 1),
                &format!("var v{}", i + 1),
                rgb(state_color(i)),
                1.5,
                steps(1, k_len),
                var,
            )?;
        }
        for (k, p) in trace.covariances.iter().enumerate() {
            // Input is column-major; the tensor is row-major. f32 halves the
            // recording's largest item (n² per slot: 30 of 46 MB at n = 140),
            // and a colour map shows no more; the exact P_k(i,i) are the
            // `var{i}` series and the JSON.
            let row_major: Vec<f32> = (0..n * n).map(|r| p[(r % n) * n + r / n] as f32).collect();
            let data = rerun::TensorData::new(
                vec![n as u64, n as u64],
                rerun::TensorBuffer::F32(row_major.into()),
            )
            .with_dim_names(["row", "col"]);
            self.rec().set_time_sequence(TIMELINE, (k + 1) as i64);
            self.rec()
                .log(format!("{s}/covariance/matrix"), &rerun::Tensor::new(data))
                .map_err(|e| self.err(e))?;
        }

        // Selection: lane (StateChange), scatter per sensor, text log, allocation.
        self.log_selection(s, &trace.sequence)?;

        let mut slots = vec![0usize; n_sensors];
        for set in &trace.sequence {
            for &i in set {
                slots[i] += 1;
            }
        }

        // Example episode.
        let mut final_cost = None;
        if let Some(ep) = &trace.example {
            for i in 0..n {
                let c = state_color(i);
                self.styled_line(
                    &format!("{s}/state/v{}", i + 1),
                    &format!("v{} true", i + 1),
                    rgb(c),
                    2.5,
                    steps(0, k_len + 1),
                    ep.state.iter().map(|x| x[i]).collect(),
                )?;
                self.styled_line(
                    &format!("{s}/estimate/v{}", i + 1),
                    &format!("v{} estimate", i + 1),
                    rgba(c, 170),
                    1.0,
                    steps(0, k_len + 1),
                    ep.estimate.iter().map(|x| x[i]).collect(),
                )?;
                let sigma2: Vec<f64> = trace
                    .covariances
                    .iter()
                    .map(|p| 2.0 * p[i * n + i].max(0.0).sqrt())
                    .collect();
                for (side, sign) in [("upper", 1.0), ("lower", -1.0)] {
                    let vals = ep.estimate[1..]
                        .iter()
                        .zip(&sigma2)
                        .map(|(x, w)| x[i] + sign * w)
                        .collect();
                    self.styled_line(
                        &format!("{s}/estimate/v{}/{side}", i + 1),
                        &format!("v{} ±2σ", i + 1),
                        rgba(c, 80),
                        0.75,
                        steps(1, k_len),
                        vals,
                    )?;
                }
            }
            for j in 0..m {
                self.styled_line(
                    &format!("{s}/control/u{}", j + 1),
                    &format!("u{}", j + 1),
                    rgb(state_color(j)),
                    1.5,
                    steps(0, k_len),
                    ep.control.iter().map(|u| u[j]).collect(),
                )?;
            }
            self.styled_line(
                &format!("{s}/cost/cumulative"),
                &format!("{s}: cumulative cost"),
                rgb(scheduler_color(idx)),
                2.0,
                steps(1, k_len),
                ep.cumulative_cost.clone(),
            )?;
            final_cost = ep.cumulative_cost.last().copied();
        }

        // Monte Carlo bands.
        let mut mc_final = None;
        if let Some(b) = &trace.bands {
            let c = scheduler_color(idx);
            for (stat, vals, alpha, width) in [
                ("mean", &b.cost_mean, 255, 2.0),
                ("p05", &b.cost_p05, 120, 1.0),
                ("p95", &b.cost_p95, 120, 1.0),
            ] {
                self.styled_line(
                    &format!("{s}/mc/cost/{stat}"),
                    &format!("{s}: cost {stat}, first {} runs", b.runs),
                    rgba(c, alpha),
                    width,
                    steps(1, k_len),
                    vals.clone(),
                )?;
            }
            for i in 0..n {
                let c = state_color(i);
                for (stat, rows, alpha, width) in [
                    ("mean", &b.state_mean, 255, 2.0),
                    ("p05", &b.state_p05, 110, 1.0),
                    ("p95", &b.state_p95, 110, 1.0),
                ] {
                    self.styled_line(
                        &format!("{s}/mc/state/v{}/{stat}", i + 1),
                        &format!("v{} {stat}, first {} runs", i + 1, b.runs),
                        rgba(c, alpha),
                        width,
                        steps(0, k_len + 1),
                        rows.iter().map(|x| x[i]).collect(),
                    )?;
                }
            }
            if let (Some(&mean), Some(&lo), Some(&hi)) =
                (b.cost_mean.last(), b.cost_p05.last(), b.cost_p95.last())
            {
                mc_final = Some((b.runs, mean, lo, hi));
            }
        }

        self.schedulers.push(SchedulerSummary {
            name: s.to_owned(),
            n_state: n,
            n_control: m,
            has_example: trace.example.is_some(),
            has_bands: trace.bands.is_some(),
            sum_trace,
            slots,
            final_cost,
            mc_final,
        });
        Ok(())
    }

    fn log_selection(&self, s: &str, sequence: &[Vec<usize>]) -> Result<(), RecordError> {
        let n_sensors = self.sensor_names.len();
        let k_len = sequence.len();
        let labels: Vec<String> = sequence
            .iter()
            .map(|set| {
                if set.is_empty() {
                    "none".to_owned()
                } else {
                    set.iter()
                        .map(|&i| self.sensor_label(i))
                        .collect::<Vec<_>>()
                        .join("+")
                }
            })
            .collect();

        // The lane: one colour per sensor, as everywhere else.
        let names: Vec<String> = (0..n_sensors).map(|i| self.sensor_label(i)).collect();
        self.rec()
            .log_static(
                format!("{s}/selection"),
                &rerun::StateConfiguration::new()
                    .with_values(names.clone())
                    .with_colors((0..n_sensors).map(|i| rgb(sensor_color(i)))),
            )
            .map_err(|e| self.err(e))?;
        let cols = rerun::StateChange::new()
            .with_state(labels.clone())
            .columns_of_unit_batches()
            .map_err(|e| self.err(e))?;
        self.rec()
            .send_columns(
                format!("{s}/selection"),
                [rerun::TimeColumn::new_sequence(TIMELINE, steps(1, k_len))],
                cols,
            )
            .map_err(|e| self.err(e))?;

        // Scatter: sensor i at height i, only where it reports.
        for (i, name) in names.iter().enumerate() {
            let ks: Vec<i64> = sequence
                .iter()
                .enumerate()
                .filter(|(_, set)| set.contains(&i))
                .map(|(k, _)| (k + 1) as i64)
                .collect();
            let path = format!("{s}/selection/S{}", i + 1);
            self.rec()
                .log_static(
                    path.as_str(),
                    &rerun::SeriesPoints::new()
                        .with_names([name.as_str()])
                        .with_colors([rgb(sensor_color(i))])
                        .with_marker_sizes([4.0]),
                )
                .map_err(|e| self.err(e))?;
            let heights = vec![(i + 1) as f64; ks.len()];
            if !ks.is_empty() {
                self.series(&path, ks, heights)?;
            }
        }

        // Text log and growing allocation bars.
        let mut counts = vec![0i64; n_sensors];
        for (k, set) in sequence.iter().enumerate() {
            for &i in set {
                counts[i] += 1;
            }
            self.rec().set_time_sequence(TIMELINE, (k + 1) as i64);
            let who = &labels[k];
            let mut line = rerun::TextLog::new(format!("slot {}: {who} reports", k + 1));
            if let [only] = set.as_slice() {
                line = line.with_color(rgb(sensor_color(*only)));
            }
            self.rec()
                .log(format!("{s}/selection/log"), &line)
                .map_err(|e| self.err(e))?;
            // Bars are drawn from their abscissa rightwards: shift by half a
            // width so that bar i is centred on sensor number i.
            let left: Vec<f64> = (1..=n_sensors)
                .map(|i| i as f64 - BAR_WIDTH / 2.0)
                .collect();
            self.rec()
                .log(
                    format!("{s}/allocation"),
                    &rerun::BarChart::new(counts.as_slice())
                        .with_abscissa(left.as_slice())
                        .with_widths([BAR_WIDTH as f32]),
                )
                .map_err(|e| self.err(e))?;
            // One chart per sensor as well, so each bar carries its sensor's colour.
            for (i, c) in counts.iter().enumerate() {
                self.rec()
                    .log(
                        format!("{s}/allocation/S{}", i + 1),
                        &rerun::BarChart::new([*c].as_slice())
                            .with_abscissa([left[i]].as_slice())
                            .with_widths([BAR_WIDTH as f32])
                            .with_color(rgb(sensor_color(i))),
                    )
                    .map_err(|e| self.err(e))?;
            }
        }
        let total: i64 = counts.iter().sum::<i64>().max(1);
        let mut table = format!("### {s}: slots per sensor (K = {k_len})\n\n| sensor | slots | share |\n|---|---:|---:|\n");
        for (i, c) in counts.iter().enumerate() {
            table.push_str(&format!(
                "| {} | {c} | {:.0} % |\n",
                self.sensor_label(i),
                100.0 * *c as f64 / total as f64
            ));
        }
        self.text_static(&format!("{s}/allocation/table"), &table, true)
    }

    /// Logs the relaxed problem's weights and lower bound under `relaxed/…`.
    pub fn log_relaxation(&mut self, relax: &RelaxTrace) -> Result<(), RecordError> {
        let n_sensors = self.sensor_names.len();
        let name = "relaxed";
        if self.relax.is_some() {
            return Err(invalid(name, "the relaxation was already recorded"));
        }
        if relax.weights.len() != n_sensors {
            return Err(invalid(
                name,
                format!(
                    "weights has {} rows, expected one per sensor ({n_sensors})",
                    relax.weights.len()
                ),
            ));
        }
        let k_len = relax.weights.first().map_or(0, Vec::len);
        if k_len == 0 {
            return Err(invalid(name, "weights has no slots (K = 0)"));
        }
        check_rows(name, "weights", &relax.weights, n_sensors, k_len)?;

        let flat: Vec<f64> = relax.weights.iter().flatten().copied().collect();
        let data = rerun::TensorData::new(
            vec![n_sensors as u64, k_len as u64],
            rerun::TensorBuffer::F64(flat.into()),
        )
        .with_dim_names(["sensor", "slot"]);
        self.rec()
            .log_static(
                "relaxed/weights",
                &rerun::Tensor::new(data)
                    .with_value_range(rerun::components::ValueRange::new(0.0, 1.0)),
            )
            .map_err(|e| self.err(e))?;
        for (i, row) in relax.weights.iter().enumerate() {
            self.styled_line(
                &format!("relaxed/weights/S{}", i + 1),
                &self.sensor_label(i),
                rgb(sensor_color(i)),
                2.0,
                steps(1, k_len),
                row.clone(),
            )?;
        }
        self.styled_line(
            "relaxed/lower_bound",
            "relaxed lower bound on Σ trace P",
            rgb(BOUND_COLOR),
            1.5,
            steps(1, k_len),
            vec![relax.lower_bound; k_len],
        )?;
        self.text_static(
            "relaxed/lower_bound",
            &format!(
                "Relaxed lower bound on Σ_k trace(P_k), k = 1..{k_len}: {}",
                relax.lower_bound
            ),
            false,
        )?;
        self.relax = Some(RelaxSummary {
            lower_bound: relax.lower_bound,
        });
        Ok(())
    }
}

// ---------------------------------------------------------------------------
// Sweeps

/// An entity-path-safe name: letters, digits, `-` and `_` kept, the rest `_`.
fn entity_name(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl Recorder {
    /// Logs cost against the swept parameter on the `point` timeline (the
    /// position along the swept values; the values themselves are the series
    /// `sweep/parameter`): `sweep/<line>/{mean_cost,ci95_lo,ci95_hi,expected_cost}`.
    pub fn log_sweep(&mut self, sweep: &SweepTrace) -> Result<(), RecordError> {
        let mut names = Vec::new();
        let sweep_series = |rec: &Recorder, path: &str, v: &[f64]| -> Result<(), RecordError> {
            let (steps, vals): (Vec<i64>, Vec<f64>) = v
                .iter()
                .enumerate()
                .filter(|(_, x)| x.is_finite())
                .map(|(k, &x)| (k as i64, x))
                .unzip();
            let cols = rerun::Scalars::new(vals)
                .columns_of_unit_batches()
                .map_err(|e| rec.err(e))?;
            rec.rec()
                .send_columns(
                    path,
                    [rerun::TimeColumn::new_sequence(SWEEP_TIMELINE, steps)],
                    cols,
                )
                .map_err(|e| rec.err(e))
        };
        if let Some(first) = sweep.lines.first() {
            self.line_style("sweep/parameter", &sweep.parameter, rgb(BOUND_COLOR), 1.5)?;
            sweep_series(self, "sweep/parameter", &first.x)?;
        }
        for (j, l) in sweep.lines.iter().enumerate() {
            let n = entity_name(&l.name);
            let c = scheduler_color(j);
            for (leaf, label, v, color, width) in [
                (
                    "mean_cost",
                    format!("{} mean J", l.name),
                    &l.mean,
                    rgb(c),
                    2.5,
                ),
                (
                    "ci95_lo",
                    format!("{} 95% CI", l.name),
                    &l.lo,
                    rgba(c, 120),
                    1.0,
                ),
                (
                    "ci95_hi",
                    format!("{} 95% CI", l.name),
                    &l.hi,
                    rgba(c, 120),
                    1.0,
                ),
                (
                    "expected_cost",
                    format!("{} E[J]", l.name),
                    &l.expected,
                    rgba(c, 200),
                    1.5,
                ),
            ] {
                let path = format!("sweep/{n}/{leaf}");
                self.line_style(&path, &label, color, width)?;
                sweep_series(self, &path, v)?;
            }
            names.push(n);
        }
        self.sweep = Some(names);
        Ok(())
    }
}

// ---------------------------------------------------------------------------
// Finishing: summary, blueprint, flush, rename

impl Recorder {
    /// Sends the summary and the dashboard layout, flushes, and (for a file)
    /// renames the temporary file to the requested name.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.log_summary()?;
        self.send_blueprint()?;

        let rec = self.rec.take().expect("present until finish");
        let flushed = rec.flush_with_timeout(Duration::from_secs(60));
        if let Err(e) = flushed {
            drop(rec);
            if let Dest::File { tmp, .. } = &self.dest {
                let _ = std::fs::remove_file(tmp);
            }
            return Err(RecordError::Flush {
                dest: self.dest.describe(),
                message: e.to_string(),
            });
        }
        // Writes the footer and closes the file before we rename it, so whoever
        // opens the final name sees a complete recording.
        rec.finalize_deferred_sinks();
        drop(rec);

        if let Dest::File { path, tmp } = &self.dest {
            if let Err(source) = std::fs::rename(tmp, path) {
                let _ = std::fs::remove_file(tmp);
                return Err(RecordError::Rename {
                    tmp: tmp.clone(),
                    path: path.clone(),
                    source,
                });
            }
        }
        Ok(())
    }

    fn log_summary(&self) -> Result<(), RecordError> {
        let mut md = String::from("## Comparison\n\n");
        let sensors: Vec<String> = (0..self.sensor_names.len())
            .map(|i| self.sensor_label(i))
            .collect();
        md.push_str(&format!(
            "| scheduler | Σ trace P | slots {} | episode cost | MC cost: mean (5–95 %) |\n|---|---:|---:|---:|---:|\n",
            sensors.join("/")
        ));
        for s in &self.schedulers {
            let slots = s
                .slots
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join("/");
            let cost = s.final_cost.map_or("–".to_owned(), |c| format!("{c:.3}"));
            let mc = s.mc_final.map_or("–".to_owned(), |(_, m, lo, hi)| {
                format!("{m:.3} ({lo:.3}–{hi:.3})")
            });
            md.push_str(&format!(
                "| {} | {:.4} | {slots} | {cost} | {mc} |\n",
                s.name, s.sum_trace
            ));
        }
        let runs: Vec<String> = self
            .schedulers
            .iter()
            .filter_map(|s| s.mc_final.map(|(r, ..)| format!("{} {r}", s.name)))
            .collect();
        if !runs.is_empty() {
            md.push_str(&format!(
                "\nMonte Carlo bands (mean and 5–95 %) over the first runs of each scheduler: {}.\n",
                runs.join(", ")
            ));
        }
        if let Some(r) = &self.relax {
            md.push_str(&format!(
                "\nRelaxed lower bound on Σ trace P: **{:.4}**\n",
                r.lower_bound
            ));
        }
        self.text_static("meta/summary", &md, true)
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Reached with the stream still open only when `finish` was not called
        // (error path or interruption): close the file and delete it, so no
        // partial recording survives.
        if let Some(rec) = self.rec.take() {
            rec.finalize_deferred_sinks();
            drop(rec);
            if let Dest::File { tmp, .. } = &self.dest {
                let _ = std::fs::remove_file(tmp);
            }
        }
    }
}
