//! What the closed loop's plant is: the [`Truth`] trait (the true state and
//! what the meters see, slot by slot, given the loads and the applied DER
//! inputs), one file per strategy, and the [`Plant`] a scenario asks for —
//! a truth plus the DERs' reactive limits.
//!
//! - [`linear`] — the model itself: `Δx_{k+1} = A Δx_k + B u_k + Q^{1/2} z`
//!   (Eq. sysDelta), what every closed-loop result was computed on;
//! - [`ac`] — the feeder's AC power flow: the bus loads walk as the
//!   load-walk dynamics state, the DERs inject their (saturated) set-points,
//!   and the state is the AC voltage-magnitude deviation; its first-order
//!   expansion is the linear truth (`papers/ac-truth.md`);
//! - [`phased`] — a three-phase feeder's unbalanced power flow: every load
//!   element's P and Q walk, the DERs inject on their phases
//!   (`papers/three-phase.md`).
//!
//! The filter and the LQR always keep the linear model; only the plant
//! changes. The DER limits ([`DerLimits`]) are applied by the simulator with
//! either truth: the controller's command is clipped so that each DER's
//! set-point stays within its capability, and the filter predicts with the
//! applied input (the centre knows its inverters' limits).
//!
//! [`report`] turns a comparison under a plant
//! ([`crate::sim::experiment::TruthCompare`]) into JSON and text.

pub mod ac;
pub mod linear;
pub mod phased;
#[cfg(test)]
mod tests;

pub use ac::AcTruth;
pub use linear::LinearTruth;
pub use phased::PhasedTruth;

use crate::feeder::PfReport;
use crate::scenario::{Scenario, TruthKind};
use rand_chacha::ChaCha8Rng;

/// The DERs' reactive capability in input units (DER steps), and how a
/// set-point follows the inputs: `c_{k+1} = ρ c_k + u_k` (the load-walk
/// model's input is the set-point change; `ρ = 1` for stylised dynamics).
#[derive(Clone, Debug, PartialEq)]
pub struct DerLimits {
    pub rho: f64,
    /// Lowest and highest set-point of each DER (`lo ≤ 0 ≤ hi`).
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// Over a day, the per-slot headroom of rated inverters,
    /// `√(S² − P(k)²)` in DER steps, `K × m` row-major (NaN: the DER's
    /// `lo`/`hi` hold); empty otherwise.
    pub headroom: Vec<f64>,
}

impl DerLimits {
    /// No limit on any of `m` DERs.
    pub fn unlimited(m: usize, rho: f64) -> DerLimits {
        DerLimits {
            rho,
            lo: vec![f64::NEG_INFINITY; m],
            hi: vec![f64::INFINITY; m],
            headroom: Vec::new(),
        }
    }

    /// [`DerLimits::apply`] in slot `k`: a rated inverter's set-point stays
    /// within `±` its headroom of the slot.
    #[inline]
    pub fn apply_at(&self, k: usize, u: &mut [f64], c: &mut [f64]) -> u32 {
        if self.headroom.is_empty() {
            return self.apply(u, c);
        }
        let m = u.len();
        let room = &self.headroom[k * m..(k + 1) * m];
        let mut clipped = 0;
        for j in 0..m {
            let (lo, hi) = if room[j].is_nan() {
                (self.lo[j], self.hi[j])
            } else {
                (-room[j], room[j])
            };
            let carried = self.rho * c[j];
            let wanted = carried + u[j];
            let got = wanted.clamp(lo, hi);
            if got != wanted {
                clipped += 1;
                u[j] = got - carried;
            }
            c[j] = got;
        }
        clipped
    }

    /// Moves the set-points `c` by the commands `u` and clips them to the
    /// limits; a clipped command is replaced in `u` by the input actually
    /// applied, `c_{k+1} − ρ c_k`. Returns how many DERs were clipped.
    #[inline]
    pub fn apply(&self, u: &mut [f64], c: &mut [f64]) -> u32 {
        let mut clipped = 0;
        for j in 0..u.len() {
            let carried = self.rho * c[j];
            let wanted = carried + u[j];
            let got = wanted.clamp(self.lo[j], self.hi[j]);
            if got != wanted {
                clipped += 1;
                u[j] = got - carried;
            }
            c[j] = got;
        }
        clipped
    }
}

/// A power flow that did not converge during a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PfFailure {
    /// Run (0-based, as the seed's stream).
    pub run: usize,
    /// Slot whose state `Δx_slot` could not be solved, `1..=K`; 0 for the
    /// initial state.
    pub slot: usize,
    /// What the solve reported.
    pub report: PfReport,
}

/// The plant of a closed loop: given the applied inputs, where the true
/// state goes. One value per scenario, shared by every run and thread;
/// everything a run changes lives in its [`Truth::Plant`] (one per rayon
/// job, reset at the start of every run so a run never depends on which
/// runs the same thread did before).
pub trait Truth: Sync {
    /// Per-run state and scratch.
    type Plant: Send;

    /// A fresh per-thread plant.
    fn plant(&self) -> Self::Plant;

    /// Resets the plant to the start of a run and writes the true `Δx_0`;
    /// `Err` if even the initial state cannot be solved.
    fn start(&self, plant: &mut Self::Plant, x: &mut [f64]) -> Result<(), PfReport>;

    /// Slot `k`: draws the slot's process noise from `rng` (always the same
    /// number of draws, so schedules stay paired), applies the input `u`
    /// (the set-points are then `c`) and writes `Δx_{k+1}`, in state units
    /// (what the meters read before their noise, `y = H Δx + v`).
    fn advance(
        &self,
        plant: &mut Self::Plant,
        rng: &mut ChaCha8Rng,
        k: usize,
        u: &[f64],
        c: &[f64],
        x: &mut [f64],
    ) -> Result<(), PfReport>;
}

/// The AC truth of a scenario: the radial power flow of a MATPOWER feeder,
/// or the unbalanced one of a three-phase feeder.
// One value per scenario: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum AcModel {
    Radial(AcTruth),
    Phased(PhasedTruth),
}

impl AcModel {
    /// The radial single-phase truth, if this is one.
    pub fn radial(&self) -> Option<&AcTruth> {
        match self {
            AcModel::Radial(t) => Some(t),
            AcModel::Phased(_) => None,
        }
    }
}

/// Per-run state of an [`AcModel`] (one per thread: its size does not
/// matter either).
#[allow(clippy::large_enum_variant)]
pub enum AcModelPlant {
    Radial(ac::AcPlant),
    Phased(phased::PhasedPlant),
}

impl Truth for AcModel {
    type Plant = AcModelPlant;

    fn plant(&self) -> AcModelPlant {
        match self {
            AcModel::Radial(t) => AcModelPlant::Radial(t.plant()),
            AcModel::Phased(t) => AcModelPlant::Phased(t.plant()),
        }
    }

    fn start(&self, plant: &mut AcModelPlant, x: &mut [f64]) -> Result<(), PfReport> {
        match (self, plant) {
            (AcModel::Radial(t), AcModelPlant::Radial(p)) => t.start(p, x),
            (AcModel::Phased(t), AcModelPlant::Phased(p)) => t.start(p, x),
            _ => unreachable!("a plant comes from its own truth"),
        }
    }

    fn advance(
        &self,
        plant: &mut AcModelPlant,
        rng: &mut ChaCha8Rng,
        k: usize,
        u: &[f64],
        c: &[f64],
        x: &mut [f64],
    ) -> Result<(), PfReport> {
        match (self, plant) {
            (AcModel::Radial(t), AcModelPlant::Radial(p)) => t.advance(p, rng, k, u, c, x),
            (AcModel::Phased(t), AcModelPlant::Phased(p)) => t.advance(p, rng, k, u, c, x),
            _ => unreachable!("a plant comes from its own truth"),
        }
    }
}

/// What a closed loop runs on: the truth and the DER limits, with what the
/// results need to name them.
#[derive(Clone, Debug)]
pub struct Plant {
    pub kind: TruthKind,
    /// `None`: no limits, the model's own closed loop.
    pub limits: Option<DerLimits>,
    /// The AC truth (for `kind == Ac`).
    pub ac: Option<AcModel>,
    /// DER buses and their limits in MVAr (`(q_min, q_max)`), input order;
    /// on a three-phase feeder the DERs' nodes (`bus.phase`) in `der_nodes`
    /// and no buses.
    pub der_buses: Vec<usize>,
    pub der_nodes: Vec<String>,
    pub limits_mvar: Vec<(f64, f64)>,
    /// Per-unit voltage of one state unit, and the `|V|` a zero state stands
    /// for at every state's bus (p.u.: the operating point's, or the
    /// reference voltage `v_ref`), to turn states into bus voltages.
    pub voltage_unit_pu: f64,
    pub v_zero: Vec<f64>,
    /// The known offsets of a day or of a reference voltage, if any.
    pub day: Option<PlantDay>,
}

/// What the closed loop knows in advance of a day or of a reference
/// voltage: the known offsets and the units of the utility counts.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantDay {
    /// `o_k` per state `Δx_k`, `k = 0..K`, state units: the LinDistFlow
    /// offset of the slot that produced it (slot 0 for the start too), plus
    /// the reference's `(|V_op| − v_ref)/unit` (`papers/feeder-model.md`,
    /// "A reference voltage").
    pub offsets: Vec<Vec<f64>>,
    /// MVArh of one DER step held for one slot.
    pub step_mvarh: f64,
    /// The offsets include a day's profile (not only a reference voltage).
    pub profile: bool,
}

impl PlantDay {
    /// The day's known terms for `model` and its LQR.
    pub fn terms(
        &self,
        model: &crate::model::Model,
        lqr: &crate::model::lqr::FiniteLqr,
    ) -> crate::sim::day::DayTerms {
        crate::sim::day::DayTerms::new(model, lqr, &self.offsets)
    }
}

impl Plant {
    /// The model as its own plant: linear truth, no limits (what
    /// [`crate::sim::closed_loop::monte_carlo`] runs).
    pub fn model() -> Plant {
        Plant {
            kind: TruthKind::Linear,
            limits: None,
            ac: None,
            der_buses: Vec::new(),
            der_nodes: Vec::new(),
            limits_mvar: Vec::new(),
            voltage_unit_pu: 1.0,
            v_zero: Vec::new(),
            day: None,
        }
    }

    /// The plant a scenario asks for: its `[simulation] truth`, and for a
    /// `[feeder]` scenario the DER limits of [`crate::feeder::FeederInfo`].
    /// A scenario without a feeder gets [`Plant::model`]. `Err` (one line,
    /// `FILE: simulation.truth: …`) if the feeder's operating point has no
    /// AC solution.
    pub fn of(s: &Scenario) -> Result<Plant, String> {
        if let Some(p) = &s.phased {
            return Plant::of_phased(s, p);
        }
        let Some(info) = &s.feeder else {
            return Ok(Plant::model());
        };
        let located = |m: String| {
            format!(
                "{}: simulation.truth: {}",
                s.file,
                crate::util::text::one_line(&m)
            )
        };
        let spec = &info.spec;
        let rho = match spec.dynamics {
            crate::feeder::Dynamics::LoadWalk { rho, .. } => rho,
            crate::feeder::Dynamics::Stylised { .. } => 1.0,
        };
        let step = spec.der_step_mvar;
        // A flat day (every multiplier 1, no PV) is the case's operating
        // point: the loop is today's, to the byte.
        let moving = info.day.as_ref().filter(|d| !d.is_flat());
        let limits = DerLimits {
            rho,
            lo: info.der_q_limits_mvar.iter().map(|l| l.0 / step).collect(),
            hi: info.der_q_limits_mvar.iter().map(|l| l.1 / step).collect(),
            headroom: moving.map_or_else(Vec::new, |d| {
                let per_step = step / info.feeder.base_mva;
                (0..d.slots)
                    .flat_map(|k| {
                        (0..spec.der_buses.len())
                            .map(move |j| d.q_headroom_pu(k, j).map_or(f64::NAN, |q| q / per_step))
                    })
                    .collect()
            }),
        };
        let reference = info.v_ref.reference();
        let ac = match AcTruth::new(&info.feeder, spec, s.timeline.load_steps.clone()) {
            Ok(ac) => match moving {
                Some(d) => match ac.with_day(&info.feeder, d) {
                    Ok(ac) => Some(ac),
                    Err(e) if s.truth == TruthKind::Ac => return Err(located(e)),
                    Err(_) => None,
                },
                None => Some(ac),
            },
            Err(e) if s.truth == TruthKind::Ac => return Err(located(e)),
            // The linear truth needs the AC operating point only to draw bus
            // voltages; LinDistFlow's profile stands in.
            Err(_) => None,
        };
        let v_op = match &ac {
            Some(ac) => ac.v_op().to_vec(),
            None => info
                .feeder
                .lindistflow_profile(1.0)
                .map(|p| p.v_magnitude[1..].to_vec())
                .map_err(|e| located(e.to_string()))?,
        };
        let unit = spec.voltage_unit_pu;
        // The reference's offset: a zero state at v_ref is |V_op| − v_ref
        // away from the operating point.
        let r: Option<Vec<f64>> =
            reference.map(|v| v_op.iter().zip(v).map(|(op, v)| (op - v) / unit).collect());
        let horizon = s.model.horizon;
        let day = match (moving, &r) {
            (Some(d), _) => {
                let sens = info.feeder.sensitivities();
                let of_slot = |k: usize| -> Vec<f64> {
                    let o = d.offset_pu(&info.feeder, &sens.r, &sens.x, k);
                    match &r {
                        Some(r) => o.iter().zip(r).map(|(v, ri)| v / unit + ri).collect(),
                        None => o.iter().map(|v| v / unit).collect(),
                    }
                };
                let mut offsets = Vec::with_capacity(d.slots + 1);
                offsets.push(of_slot(0));
                offsets.extend((0..d.slots).map(of_slot));
                Some(PlantDay {
                    offsets,
                    step_mvarh: spec.der_step_mvar * d.slot_hours,
                    profile: true,
                })
            }
            (None, Some(r)) => Some(PlantDay {
                offsets: vec![r.clone(); horizon + 1],
                step_mvarh: spec.der_step_mvar * info.slot_hours,
                profile: false,
            }),
            (None, None) => None,
        };
        let ac = match (ac, reference) {
            (Some(ac), Some(v)) => Some(ac.with_reference(v)),
            (ac, _) => ac,
        };
        Ok(Plant {
            kind: s.truth,
            day,
            limits: Some(limits),
            v_zero: reference.map_or(v_op, |v| v.to_vec()),
            ac: ac.filter(|_| s.truth == TruthKind::Ac).map(AcModel::Radial),
            der_buses: spec.der_buses.clone(),
            der_nodes: Vec::new(),
            limits_mvar: info.der_q_limits_mvar.clone(),
            voltage_unit_pu: spec.voltage_unit_pu,
        })
    }

    /// The plant of a scenario on a three-phase feeder: the DER limits per
    /// phase, the reference voltage's constant offset, and for `truth =
    /// "ac"` the unbalanced power flow ([`PhasedTruth`]).
    fn of_phased(s: &Scenario, p: &crate::feeder::opendss::PhasedInfo) -> Result<Plant, String> {
        let spec = &p.spec;
        let step = spec.der_step_mvar;
        let moving = p.day.as_ref().filter(|d| !d.is_flat());
        let m = spec.der_nodes.len();
        let limits = DerLimits {
            rho: spec.rho,
            lo: p.der_q_limits_mvar.iter().map(|l| l.0 / step).collect(),
            hi: p.der_q_limits_mvar.iter().map(|l| l.1 / step).collect(),
            headroom: moving.map_or_else(Vec::new, |d| {
                (0..d.slots)
                    .flat_map(|k| {
                        (0..m).map(move |j| d.q_headroom_mvar(k, j).map_or(f64::NAN, |q| q / step))
                    })
                    .collect()
            }),
        };
        let unit = spec.voltage_unit_pu;
        let reference = p.v_ref.reference();
        let r: Vec<f64> = match reference {
            Some(v) => p
                .v_op
                .iter()
                .zip(v)
                .map(|(op, v)| (op - v) / unit)
                .collect(),
            None => vec![0.0; p.v_op.len()],
        };
        let day = match moving {
            Some(d) => {
                let of_slot = |k: usize| -> Vec<f64> {
                    p.day_offsets_pu[k]
                        .iter()
                        .zip(&r)
                        .map(|(o, ri)| o / unit + ri)
                        .collect()
                };
                let mut offsets = Vec::with_capacity(d.slots + 1);
                offsets.push(of_slot(0));
                offsets.extend((0..d.slots).map(of_slot));
                Some(PlantDay {
                    offsets,
                    step_mvarh: step * d.slot_hours,
                    profile: true,
                })
            }
            None => reference.map(|_| PlantDay {
                offsets: vec![r.clone(); s.model.horizon + 1],
                step_mvarh: step * p.slot_hours,
                profile: false,
            }),
        };
        let ac = if s.truth == TruthKind::Ac {
            let walk = phased::PhasedWalk {
                rho: spec.rho,
                walk_step: spec.walk_step,
                load_step: spec.load_step,
                noise_floor_std_pu: spec.noise_floor_std_pu,
                voltage_unit_pu: unit,
                state_nodes: p.state_nodes.clone(),
                der_nodes: spec.der_nodes.clone(),
                var_per_step: step * 1e6,
            };
            let t = PhasedTruth::new(
                p.network(),
                &p.feeder.voltages,
                walk,
                s.timeline.load_steps.clone(),
            )
            .map_err(|m| format!("{}: simulation.truth: {m}", s.file))?;
            let t = match moving {
                Some(d) => t
                    .with_day(d)
                    .map_err(|m| format!("{}: simulation.truth: {m}", s.file))?,
                None => t,
            };
            let t = match reference {
                Some(v) => t.with_reference(v),
                None => t,
            };
            Some(AcModel::Phased(t))
        } else {
            None
        };
        Ok(Plant {
            kind: s.truth,
            limits: Some(limits),
            ac,
            der_buses: Vec::new(),
            der_nodes: p.der_labels(),
            limits_mvar: p.der_q_limits_mvar.clone(),
            voltage_unit_pu: unit,
            v_zero: reference.map_or_else(|| p.v_op.clone(), |v| v.to_vec()),
            day,
        })
    }

    /// The same DERs and limits on the linear truth: the "linear" column of
    /// an AC comparison.
    pub fn linear_twin(&self) -> Plant {
        Plant {
            kind: TruthKind::Linear,
            ac: None,
            ..self.clone()
        }
    }

    /// How the utility counts read this plant's states (a day only).
    pub fn utility(&self) -> Option<crate::sim::day::Utility> {
        self.day.as_ref().map(|d| crate::sim::day::Utility {
            v_zero: self.v_zero.clone(),
            unit: self.voltage_unit_pu,
            step_mvarh: d.step_mvarh,
        })
    }

    /// Bus voltage magnitudes (p.u.) of a state in state units: the
    /// voltage of a zero state plus the deviation (empty without a feeder).
    pub fn magnitudes(&self, x: &[f64]) -> Vec<f64> {
        self.v_zero
            .iter()
            .zip(x)
            .map(|(v, xi)| v + self.voltage_unit_pu * xi)
            .collect()
    }
}
