//! The AC truth on a three-phase feeder: the load walk of the three-phase
//! model (`crate::feeder::phased::PhasedModel`) put through the unbalanced
//! power flow every slot, the DERs injecting their (saturated) set-points
//! on their phases, regulators at their fixed taps.
//!
//! Per run the plant holds every load element's active and reactive
//! multiplier deviations `δa, δb`, the set-points `c` (from the simulator)
//! and the unmodelled per-node offset `f` (state units). Slot `k`:
//!
//! ```text
//! δa ← ρ δa + σ ε_a,   δb ← ρ δb + σ ε_b,   f ← ρ f + s ξ   (+ a load step's δ into f)
//! element e draws P₀(1 + δa_e) + j Q₀(1 + δb_e);  DER j injects j·c_j·step on its phase
//! Δx_{k+1} = (|V| − v_zero) / unit + f       (per state node, p.u. of its base)
//! ```
//!
//! with `ε_a, ε_b` one standard normal per element each and `ξ` one per
//! state (drawn in that order), `σ` the walk step and `s` the noise floor.
//! A run starts with every element at `1 + load_step` (`f = 0`), solved once
//! and kept, so a run never depends on which runs its thread did before;
//! each slot's power flow is warm-started from the previous slot's
//! voltages. Over a day ([`PhasedTruth::with_day`]) the elements walk
//! around each slot's profile multiplier and the PV plants inject their
//! output. `v_zero` is the operating point's `|V|`, or the reference
//! voltage the controller regulates toward. The linear model is this
//! experiment's first-order expansion, so on the model's own map the states
//! follow `x_{k+1} = ρ x_k + B u_k + w_k` with `Cov w = Q`.

use super::Truth;
use crate::feeder::phased::{Operating, PfSettings, PhasedNetwork, C};
use crate::feeder::PfReport;
use crate::model::events::LoadStep;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// What builds a [`PhasedTruth`]: the walk and the units of the model.
#[derive(Clone, Debug)]
pub struct PhasedWalk {
    pub rho: f64,
    pub walk_step: f64,
    pub load_step: f64,
    /// Noise floor and state unit, p.u.
    pub noise_floor_std_pu: f64,
    pub voltage_unit_pu: f64,
    /// Node of every state and every DER; var of one DER step.
    pub state_nodes: Vec<usize>,
    pub der_nodes: Vec<usize>,
    pub var_per_step: f64,
}

/// The unbalanced power flow as the closed loop's plant.
#[derive(Clone, Debug)]
pub struct PhasedTruth {
    net: PhasedNetwork,
    walk: PhasedWalk,
    elements: usize,
    settings: PfSettings,
    /// The solution at each run's initial loads, and the initial state.
    v_start: Vec<C>,
    x0: Vec<f64>,
    /// `|V|` at the operating point, and of a zero state, per state (p.u.).
    v_op: Vec<f64>,
    v_zero: Vec<f64>,
    load_steps: Vec<LoadStep>,
    /// A day: every slot's load multiplier and PV injections per node
    /// (W); empty without one (multiplier 1, no PV).
    day_load: Vec<f64>,
    day_injection: Vec<Vec<C>>,
}

/// Per-run state of [`PhasedTruth`].
#[derive(Clone, Debug)]
pub struct PhasedPlant {
    v: Vec<C>,
    da: Vec<f64>,
    db: Vec<f64>,
    f: Vec<f64>,
    op: Operating,
}

/// A power-flow outcome in the closed loop's report (the worst "bus" is the
/// node index: the three-phase flow reports its largest change, not where).
fn report(out: &crate::feeder::phased::PfOutcome) -> PfReport {
    PfReport {
        converged: out.converged,
        sweeps: out.iterations,
        max_mismatch_pu: out.max_change_pu,
        worst_bus: 0,
    }
}

fn failed() -> PfReport {
    PfReport {
        converged: false,
        sweeps: 0,
        max_mismatch_pu: f64::INFINITY,
        worst_bus: 0,
    }
}

impl PhasedTruth {
    /// The truth of `net` at its nominal loads (solved as `v_op`) under
    /// `walk`, with the scenario's load steps. `Err` if a run's initial
    /// loads have no solution.
    pub fn new(
        net: &PhasedNetwork,
        v_op: &[C],
        walk: PhasedWalk,
        load_steps: Vec<LoadStep>,
    ) -> Result<PhasedTruth, String> {
        let elements = net.load_elements().count();
        // 1e-9 p.u. is 1e-7 of a state unit (0.01 p.u.): far below what
        // the meters or the cost see, and a few iterations a slot fewer
        // than the 1e-10 a standalone solve uses.
        let settings = PfSettings {
            tolerance_pu: 1e-9,
            ..PfSettings::default()
        };
        let mag = |v: &[C]| -> Vec<f64> {
            walk.state_nodes
                .iter()
                .map(|&k| v[k].norm() / net.base_volts()[k])
                .collect()
        };
        let op_mag = mag(v_op);
        let start = Operating {
            element_scale: vec![(1.0 + walk.load_step, 1.0 + walk.load_step); elements],
            ..Operating::default()
        };
        let mut v = v_op.to_vec();
        let out = net
            .solve(&start, &mut v, &settings)
            .map_err(|e| format!("the three-phase power flow at a run's start: {e}"))?;
        if !out.converged {
            return Err(format!(
                "the three-phase power flow at a run's start (every load stepped by {}) does not \
                 converge (largest change {:.3e} p.u. after {} iterations)",
                walk.load_step, out.max_change_pu, out.iterations
            ));
        }
        let unit = walk.voltage_unit_pu;
        let x0 = mag(&v)
            .iter()
            .zip(&op_mag)
            .map(|(m, o)| (m - o) / unit)
            .collect();
        Ok(PhasedTruth {
            net: net.clone(),
            elements,
            settings,
            v_start: v,
            x0,
            v_zero: op_mag.clone(),
            v_op: op_mag,
            walk,
            load_steps,
            day_load: Vec::new(),
            day_injection: Vec::new(),
        })
    }

    /// The same truth over a day: slot `k`'s elements walk around the
    /// profile's multiplier `m_k` (`m_k + δa`, `m_k + δb`), the PV plants
    /// inject their output, and a run starts at slot 0's loads plus the load
    /// step. `v_zero` stays the nominal point's, so the state includes the
    /// day's own voltage change. `Err` if the start has no solution.
    pub fn with_day(
        mut self,
        day: &crate::feeder::phased::PhasedDay,
    ) -> Result<PhasedTruth, String> {
        let nodes = self.net.nodes.len();
        self.day_load = day.load.clone();
        self.day_injection = (0..day.slots).map(|k| day.injection(k, nodes)).collect();
        let m0 = self.day_load[0] + self.walk.load_step;
        let start = Operating {
            element_scale: vec![(m0, m0); self.elements],
            injection: self.day_injection[0].clone(),
            ..Operating::default()
        };
        let mut v = self.v_start.clone();
        let out = self
            .net
            .solve(&start, &mut v, &self.settings)
            .map_err(|e| format!("the three-phase power flow at the day's first slot: {e}"))?;
        if !out.converged {
            return Err(format!(
                "the three-phase power flow at the day's first slot does not converge (largest \
                 change {:.3e} p.u. after {} iterations)",
                out.max_change_pu, out.iterations
            ));
        }
        let base = self.net.base_volts();
        let unit = self.walk.voltage_unit_pu;
        self.x0 = self
            .walk
            .state_nodes
            .iter()
            .enumerate()
            .map(|(i, &k)| (v[k].norm() / base[k] - self.v_zero[i]) / unit)
            .collect();
        self.v_start = v;
        Ok(self)
    }

    /// The state measured from a reference voltage, `(|V| − v_ref)/unit +
    /// f` (`v_ref` per state node, p.u.), instead of from the operating
    /// point.
    pub fn with_reference(mut self, v_ref: &[f64]) -> PhasedTruth {
        assert_eq!(v_ref.len(), self.v_op.len(), "one reference per state");
        let unit = self.walk.voltage_unit_pu;
        for (i, x) in self.x0.iter_mut().enumerate() {
            *x += (self.v_op[i] - v_ref[i]) / unit;
        }
        self.v_zero = v_ref.to_vec();
        self
    }

    /// `|V|` at the nominal loads, per state (p.u.).
    pub fn v_op(&self) -> &[f64] {
        &self.v_op
    }

    /// The true initial state (state units).
    pub fn x0(&self) -> &[f64] {
        &self.x0
    }
}

impl Truth for PhasedTruth {
    type Plant = PhasedPlant;

    fn plant(&self) -> PhasedPlant {
        PhasedPlant {
            v: self.v_start.clone(),
            da: vec![0.0; self.elements],
            db: vec![0.0; self.elements],
            f: vec![0.0; self.walk.state_nodes.len()],
            op: Operating {
                element_scale: vec![(1.0, 1.0); self.elements],
                injection: vec![C::new(0.0, 0.0); self.net.nodes.len()],
                ..Operating::default()
            },
        }
    }

    fn start(&self, plant: &mut PhasedPlant, x: &mut [f64]) -> Result<(), PfReport> {
        plant.da.fill(self.walk.load_step);
        plant.db.fill(self.walk.load_step);
        plant.f.fill(0.0);
        plant.v.copy_from_slice(&self.v_start);
        x.copy_from_slice(&self.x0);
        Ok(())
    }

    fn advance(
        &self,
        plant: &mut PhasedPlant,
        rng: &mut ChaCha8Rng,
        k: usize,
        _u: &[f64],
        c: &[f64],
        x: &mut [f64],
    ) -> Result<(), PfReport> {
        let w = &self.walk;
        let (rho, sd) = (w.rho, w.walk_step);
        for a in plant.da.iter_mut() {
            let e: f64 = rng.sample(StandardNormal);
            *a = rho * *a + sd * e;
        }
        for b in plant.db.iter_mut() {
            let e: f64 = rng.sample(StandardNormal);
            *b = rho * *b + sd * e;
        }
        let floor = w.noise_floor_std_pu / w.voltage_unit_pu;
        for f in plant.f.iter_mut() {
            let e: f64 = rng.sample(StandardNormal);
            *f = rho * *f + floor * e;
        }
        for step in self.load_steps.iter().filter(|s| s.slot == k) {
            for (fi, di) in plant.f.iter_mut().zip(&step.delta) {
                *fi += di;
            }
        }
        let m = self.day_load.get(k).copied().unwrap_or(1.0);
        for (s, (a, b)) in plant
            .op
            .element_scale
            .iter_mut()
            .zip(plant.da.iter().zip(&plant.db))
        {
            *s = (m + a, m + b);
        }
        match self.day_injection.get(k) {
            Some(pv) => plant.op.injection.copy_from_slice(pv),
            None => plant.op.injection.fill(C::new(0.0, 0.0)),
        }
        for (&node, cj) in w.der_nodes.iter().zip(c) {
            plant.op.injection[node] += C::new(0.0, cj * w.var_per_step);
        }
        let out = self
            .net
            .solve(&plant.op, &mut plant.v, &self.settings)
            .map_err(|_| failed())?;
        if !out.converged {
            return Err(report(&out));
        }
        let base = self.net.base_volts();
        for (i, xi) in x.iter_mut().enumerate() {
            let node = w.state_nodes[i];
            *xi = (plant.v[node].norm() / base[node] - self.v_zero[i]) / w.voltage_unit_pu
                + plant.f[i];
        }
        Ok(())
    }
}
