//! Rerun recorder: writes a scheduling run (one or several schedulers, an optional
//! relaxation) into a Rerun `.rrd` recording, or streams it to a running viewer,
//! together with a ready dashboard layout (a blueprint built here in Rust and sent
//! with the data, so the viewer opens on it without any extra file).
//!
//! This module depends on no other gridpoll module but [`crate::util::cleanup`]
//! (its temporary file): the caller maps its results into the plain input types
//! below.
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
//! recorder.declare_layout(&layout)     -> Result<(), RecordError>       // optional: the blueprint, sent first
//! recorder.log_scheduler(&trace)       -> Result<(), RecordError>       // once per scheduler
//! recorder.log_relaxation(&relax)      -> Result<(), RecordError>       // at most once
//! recorder.finish()                    -> Result<(), RecordError>       // summary, flush, rename
//! ```
//!
//! With a declared [`RecordingLayout`] the blueprint is the first thing in the
//! recording (before the metadata), so a viewer opening a file still being
//! written, or a live stream, shows gridpoll's tabs at once; `finish` sends the
//! layout again only when something was logged that the declaration did not name.
//! Without one, `finish` sends it after the data.
//!
//! A file recording is written to a hidden temporary file next to the target
//! (`.NAME.partial-PID`) and renamed to the final name only by [`Recorder::finish`];
//! a [`Recorder`] dropped without `finish` (an error, a panic unwinding) deletes the
//! temporary file, so an interrupted run never leaves a truncated recording under
//! the requested name. A process stopped by SIGTERM, SIGHUP or a second Ctrl-C
//! deletes it too ([`crate::util::cleanup`]); one killed outright (SIGKILL) runs
//! no handler: then only the hidden partial file can remain, never a half-written
//! `NAME`.
//!
//! `Sink::Connect(None)` streams to `rerun+http://127.0.0.1:9876/proxy` (the default
//! of `rerun`); `Some("host:port")` or a full `rerun+http://…/proxy` URL picks
//! another viewer. `open` checks that something listens there, so a forgotten
//! viewer is reported before the computation starts.
//!
//! # Entity paths
//!
//! All temporal data is on the sequence timeline `step` (= slot k). `<s>` is the
//! scheduler name, `i` is 1-based (sensor number). One entity holds a whole
//! family (every state, every sensor) as a multi-instance `Scalars`, the
//! instances named in its `SeriesLines`/`SeriesPoints` (`v{i}`, or the bus
//! numbers the layout declares, e.g. `bus 87`), so the entity tree and the
//! number of chunks do not grow with n. Above [`FEEDER_SCALE`] states only the
//! [`WORST_BUSES`] largest are drawn at first (`visible_series`; the others are in
//! the legend) and (bus, slot) heat maps are added.
//!
//! | entity path | archetype | steps | content |
//! |---|---|---|---|
//! | `meta/scenario` | TextDocument (markdown), static | – | scenario name, seed, version, sensors, TOML source |
//! | `meta/seed` | TextDocument, static | – | the seed |
//! | `meta/version` | TextDocument, static | – | gridpoll version |
//! | `meta/summary` | TextDocument (markdown), static | – | comparison table of all schedulers (+ lower bound), written by `finish` |
//! | `<s>/state` | Scalars ×n + SeriesLines | 0..K | true voltage deviations of the example episode |
//! | `<s>/estimate` | Scalars ×n + SeriesLines | 0..K | Kalman estimates |
//! | `<s>/estimate/upper`, `…/lower` | Scalars ×n + SeriesLines | 1..K | estimate ± 2σ, σ² = P_k(i,i) |
//! | `<s>/covariance/trace` | Scalars + SeriesLines | 1..K | trace(P_k) |
//! | `<s>/covariance/variance` | Scalars ×n + SeriesLines | 1..K | P_k(i,i) |
//! | `<s>/covariance/trace_sum` | Scalars + SeriesLines | 1..K | Σ_{j≤k} trace(P_j) (compare with `relaxed/lower_bound`) |
//! | `<s>/covariance/matrix` | Tensor n×n (f32) | 1..K | P_k (at feeder scale every few slots, within a fixed budget) |
//! | `<s>/heatmap/voltage` | Tensor n×(K+1) (f32), static | – | feeder scale: true deviations, rows bus, columns slot |
//! | `<s>/heatmap/variance` | Tensor n×K (f32), static | – | feeder scale: P_k(i,i), rows bus, columns slot |
//! | `<s>/selection` | StateChange (+ StateConfiguration, static) | 1..K | names of the reporting sensors, e.g. `S2` (`S1+S3` if several) |
//! | `<s>/selection/sensors` | Scalars ×N + SeriesPoints | 1..K | height i where S{i} reports, NaN (no point) elsewhere |
//! | `<s>/selection/log` | TextLog | 1..K | `slot k: S2 reports` |
//! | `<s>/allocation` | BarChart | 1..K | slots per sensor so far (at step K: the paper's Table I) |
//! | `<s>/allocation/S{i}` | BarChart (one bar, colour of S{i}) | 1..K | slots of S{i} so far (up to ten sensors) |
//! | `<s>/allocation/table` | TextDocument (markdown), static | – | slots and share per sensor |
//! | `<s>/control` | Scalars ×m + SeriesLines | 0..K-1 | control inputs u1..um of the example episode |
//! | `<s>/cost/cumulative` | Scalars + SeriesLines | 1..K | cumulative LQR cost of the example episode |
//! | `<s>/mc/cost/{mean,p05,p95}` | Scalars + SeriesLines | 1..K | Monte Carlo cumulative cost band over the first `runs` runs (named so) |
//! | `<s>/mc/state/{mean,p05,p95}` | Scalars ×n + SeriesLines | 0..K | Monte Carlo state band, same runs |
//! | `relaxed/weights` | Tensor N×K, static | – | relaxed weights π_{i,k} (heatmap; rows = sensors, columns = slots) |
//! | `relaxed/weights/sensors` | Scalars ×N + SeriesLines | 1..K | π_{i,k} |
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
mod feeder_band;
mod feeder_layout;
mod finish;
mod layout;
mod logging;
mod open;
mod palette;
mod scheduler;
mod sweep;
mod validate;

use logging::*;
use palette::*;
use validate::*;

pub use blueprint::{same_tab, TAB_NAMES};
pub use feeder::{branch_strips, deviation_color, tree_layout, FeederLayout, FeederSeries};
pub use feeder_band::VoltageBand;
pub use layout::{RecordingLayout, FEEDER_SCALE, NETWORK_SCALE, WORST_BUSES};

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

/// One scheduler's result. The covariances are borrowed: at feeder scale they are
/// the largest item of a run (n² per slot) and the recorder only reads them.
#[derive(Debug, Clone, Default)]
pub struct SchedulerTrace<'a> {
    /// Entity-path-safe label (letters, digits, `-`, `_`, `.`), e.g. "round-robin".
    pub name: String,
    /// `sequence[k-1]` = sensors (0-based) reporting in slot k, k = 1..K.
    pub sequence: Vec<Vec<usize>>,
    /// trace(P_k), k = 1..K.
    pub trace_p: Vec<f64>,
    /// P_k column-major n×n, k = 1..K.
    pub covariances: &'a [Vec<f64>],
    /// One closed-loop episode (the first Monte Carlo run).
    pub example: Option<EpisodeTrace>,
    pub bands: Option<MonteCarloBands>,
    /// A comparison's reference row (uncontrolled, all meters): its trace
    /// has no selection timeline or allocation (no plan of the channel),
    /// and the summary marks it.
    pub reference: bool,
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
    /// DER set-points after slot k, k = 1..K (for the Feeder tab's reactive
    /// energy; may be empty).
    pub setpoint: Vec<Vec<f64>>,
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
    #[error("--open-tab {want}: this recording has no such tab; it has {}", tabs.join(", "))]
    NoSuchTab { want: String, tabs: Vec<String> },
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
    horizon: usize,
    n_state: usize,
    n_control: usize,
    has_example: bool,
    has_bands: bool,
    sum_trace: f64,
    slots: Vec<usize>,
    final_cost: Option<f64>,
    mc_final: Option<(usize, f64, f64, f64)>,
    reference: bool,
}

struct RelaxSummary {
    lower_bound: f64,
}

/// An open recording. Log schedulers and the relaxation, then call [`Recorder::finish`].
pub struct Recorder {
    rec: Option<RecordingStream>,
    dest: Dest,
    /// The temporary file, registered for deletion should the process be
    /// stopped from outside before `finish` renames it.
    partial: Option<crate::util::cleanup::Registered>,
    /// Logged by the first call that logs anything (after a declared layout's blueprint).
    meta: RecordingMeta,
    started: bool,
    /// The plan whose blueprint was sent first, if a layout was declared.
    declared: Option<layout::Plan>,
    sensor_names: Vec<String>,
    /// Legend names of the states (empty: `v{i}`).
    state_names: Vec<String>,
    schedulers: Vec<SchedulerSummary>,
    relax: Option<RelaxSummary>,
    /// Entity names of the sweep lines, when a sweep was logged.
    sweep: Option<Vec<String>>,
    /// Scheduler entity names of the Feeder tab, when a feeder was logged.
    feeder: Option<feeder::FeederTab>,
    /// The tab the viewer opens on ([`Recorder::open_on_tab`]); `None`: Compare.
    open_tab: Option<String>,
}
