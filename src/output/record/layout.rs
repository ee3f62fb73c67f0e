//! The dashboard's plan, known before any run: which schedulers, how many states and controls,
//! whether episodes, a relaxation and a feeder follow. Declared right after `open`, it lets the
//! recorder send the blueprint before the first data chunk, so the viewer opens on gridpoll's tabs
//! at once, also on a file still being written or on a live stream.

use super::*;

/// Above this many states a recording is at feeder scale: the voltage and variance families
/// get heat maps over (bus, slot), only the worst buses are drawn by default, and the per-state
/// rows of the Estimation tab give way to one view per scheduler.
pub const FEEDER_SCALE: usize = 10;

/// Buses drawn by default at feeder scale (the others stay in the legend, hidden).
pub const WORST_BUSES: usize = 5;

/// Above this many states (a three-phase feeder's nodes, the largest MATPOWER cases) the
/// per-state families keep only the states drawn by default: each family of a few hundred
/// hidden lines would be most of the file, and the heat maps hold every state.
pub const NETWORK_SCALE: usize = 200;

/// The layout of a recording, declared before any data ([`Recorder::declare_layout`]).
#[derive(Debug, Clone, Default)]
pub struct RecordingLayout {
    /// Scheduler entity names, in the order they will be logged.
    pub schedulers: Vec<String>,
    /// Slots K of the horizon.
    pub horizon: usize,
    /// States n and controls m of the model.
    pub n_state: usize,
    pub n_control: usize,
    /// The name shown for state i (0-based), e.g. "bus 87"; empty: `v{i+1}`.
    pub state_names: Vec<String>,
    /// Whether each scheduler comes with an example episode and Monte Carlo bands.
    pub episodes: bool,
    /// Whether a relaxation (weights and lower bound) will be logged.
    pub relaxation: bool,
    /// The feeder whose Feeder tab will be logged (with the episodes), if any.
    pub feeder: Option<FeederLayout>,
}

/// What the blueprint is built from: a declared layout, or what was logged.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Plan {
    pub(super) scheds: Vec<PlanScheduler>,
    pub(super) relax: bool,
    pub(super) feeder: Option<feeder::FeederTab>,
    pub(super) sweep: Option<Vec<String>>,
}

#[derive(Debug, Clone, PartialEq)]
pub(super) struct PlanScheduler {
    pub(super) name: String,
    pub(super) horizon: usize,
    pub(super) n_state: usize,
    pub(super) n_control: usize,
    pub(super) has_example: bool,
    pub(super) has_bands: bool,
}

impl Recorder {
    /// Sends the dashboard for `layout` now, before any data, so that the viewer shows
    /// gridpoll's tabs from the first byte on. Call it once, right after [`Recorder::open`].
    /// Whatever is logged later and was not declared still gets its views: `finish` then
    /// sends the completed layout again.
    pub fn declare_layout(&mut self, layout: &RecordingLayout) -> Result<(), RecordError> {
        if self.started || self.declared.is_some() {
            return Err(invalid(
                "layout",
                "the layout must be declared once, before anything is logged",
            ));
        }
        let feeder = match &layout.feeder {
            Some(f) if layout.episodes => Some(feeder::FeederTab::of(f, &layout.schedulers)?),
            _ => None,
        };
        let plan = Plan {
            scheds: layout
                .schedulers
                .iter()
                .map(|name| PlanScheduler {
                    name: name.clone(),
                    horizon: layout.horizon,
                    n_state: layout.n_state,
                    // Controls are drawn from the episodes only.
                    n_control: if layout.episodes { layout.n_control } else { 0 },
                    has_example: layout.episodes,
                    has_bands: layout.episodes,
                })
                .collect(),
            relax: layout.relaxation,
            feeder,
            sweep: None,
        };
        if !layout.state_names.is_empty() {
            if layout.state_names.len() != layout.n_state {
                return Err(invalid(
                    "layout",
                    format!(
                        "{} state names for {} states",
                        layout.state_names.len(),
                        layout.n_state
                    ),
                ));
            }
            self.state_names = layout.state_names.clone();
        }
        self.send_blueprint(&plan)?;
        // The data goes through the SDK's batcher thread: without a flush its first
        // chunk can overtake the blueprint on its way to the sink.
        self.rec()
            .flush_with_timeout(Duration::from_secs(60))
            .map_err(|e| self.err(e))?;
        self.declared = Some(plan);
        self.begin()
    }

    /// The plan of what was actually logged (the complete dashboard).
    pub(super) fn logged_plan(&self) -> Plan {
        Plan {
            scheds: self
                .schedulers
                .iter()
                .map(|s| PlanScheduler {
                    name: s.name.clone(),
                    horizon: s.horizon,
                    n_state: s.n_state,
                    n_control: s.n_control,
                    has_example: s.has_example,
                    has_bands: s.has_bands,
                })
                .collect(),
            relax: self.relax.is_some(),
            feeder: self.feeder.clone(),
            sweep: self.sweep.clone(),
        }
    }

    /// Writes the metadata the first time anything is logged (after a declared layout, so
    /// that the blueprint comes first).
    pub(super) fn begin(&mut self) -> Result<(), RecordError> {
        if self.started {
            return Ok(());
        }
        self.started = true;
        let meta = std::mem::take(&mut self.meta);
        self.log_meta(&meta)
    }

    /// The label of state i (0-based) in legends: the declared name or `v{i+1}`.
    pub(super) fn state_label(&self, i: usize) -> String {
        self.state_names
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("v{}", i + 1))
    }
}
