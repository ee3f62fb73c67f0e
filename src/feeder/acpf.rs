//! The AC power flow of a radial feeder: a backward/forward sweep on the tree
//! with constant-power loads, constant-admittance shunts, line charging and
//! off-nominal taps (MATPOWER's branch model: an ideal transformer at one end
//! of a π section).
//!
//! [`AcPowerFlow`] is built once per feeder and owns every buffer, so a solve
//! allocates nothing; it starts from the voltages it holds (the previous
//! solution), which is what a closed loop that re-solves every slot wants.
//! A solve never panics: it returns a [`PfReport`] with the largest nodal
//! power mismatch, converged or not.
//!
//! One sweep: children before parents, each bus's current draw (load, shunt,
//! the branches to its children) is summed and carried through the branch to
//! its parent (Kirchhoff's current law with the voltages of the previous
//! sweep); then parents before children, each voltage is its parent's minus
//! the drop of that current (Kirchhoff's voltage law). The mismatch is
//! computed from scratch from the voltages alone, with every branch current
//! implied by the voltages at its two ends, so it measures the solution and
//! not the iteration.

use nalgebra::Complex;

use super::network::Feeder;
use super::{FeederError, Result};

type C = Complex<f64>;

/// Stopping rule of [`AcPowerFlow::solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PfSettings {
    /// Converged when the largest nodal power mismatch is below this (p.u.
    /// on the feeder's `base_mva`; 1e-9 on 10 MVA is 10 VA). The mismatch is
    /// computed from the voltages, so its rounding floor grows as `ε/|z|`
    /// for the smallest branch impedance `z` (case141's 1e-5 Ω branch puts
    /// it near 8e-11): tolerances far below 1e-9 may never be met.
    pub tolerance_pu: f64,
    /// Sweeps before giving up.
    pub max_sweeps: usize,
}

impl Default for PfSettings {
    fn default() -> Self {
        PfSettings {
            tolerance_pu: 1e-9,
            max_sweeps: 100,
        }
    }
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PfReport {
    /// The mismatch fell below the tolerance.
    pub converged: bool,
    /// Sweeps performed.
    pub sweeps: usize,
    /// Largest `|S_k^specified − S_k(V)|` over the non-slack buses, p.u.
    /// (infinite when the voltages are not finite).
    pub max_mismatch_pu: f64,
    /// Bus number where that mismatch is.
    pub worst_bus: usize,
}

/// A reusable AC power flow of one radial feeder.
#[derive(Debug, Clone)]
pub struct AcPowerFlow {
    bus_ids: Vec<usize>,
    order: Vec<usize>,
    /// Parent index, `usize::MAX` for the slack.
    parent: Vec<usize>,
    /// Series impedance of the branch to the parent.
    z: Vec<C>,
    /// `j b / 2` of the branch to the parent.
    half_b: Vec<C>,
    tap: Vec<f64>,
    tap_at_parent: Vec<bool>,
    /// Shunt admittance `g + j b` (current drawn `y V`).
    y_shunt: Vec<C>,
    slack: C,
    /// Bus voltages: the current iterate, and after a solve its result.
    v: Vec<C>,
    /// Current through the series impedance of the branch to the parent,
    /// towards the child.
    i_series: Vec<C>,
    /// Current drawn at each bus by the branches to its children.
    i_children: Vec<C>,
    /// Stopping rule.
    pub settings: PfSettings,
}

const NO_PARENT: usize = usize::MAX;

impl AcPowerFlow {
    /// The power flow of `feeder`, at a flat start.
    pub fn new(feeder: &Feeder) -> AcPowerFlow {
        let n = feeder.n_buses();
        let mut pf = AcPowerFlow {
            bus_ids: feeder.bus_ids.clone(),
            order: feeder.order.clone(),
            parent: feeder
                .parent
                .iter()
                .map(|p| p.unwrap_or(NO_PARENT))
                .collect(),
            z: (0..n)
                .map(|k| C::new(feeder.r_pu[k], feeder.x_pu[k]))
                .collect(),
            half_b: feeder
                .b_charging_pu
                .iter()
                .map(|b| C::new(0.0, 0.5 * b))
                .collect(),
            tap: feeder.tap_ratio.clone(),
            tap_at_parent: feeder.tap_at_parent.clone(),
            y_shunt: (0..n)
                .map(|k| C::new(feeder.g_shunt_pu[k], feeder.b_shunt_pu[k]))
                .collect(),
            slack: C::new(feeder.slack_voltage, 0.0),
            v: vec![C::new(0.0, 0.0); n],
            i_series: vec![C::new(0.0, 0.0); n],
            i_children: vec![C::new(0.0, 0.0); n],
            settings: PfSettings::default(),
        };
        pf.flat_start();
        pf
    }

    /// Number of buses (the slack included).
    pub fn n_buses(&self) -> usize {
        self.v.len()
    }

    /// Resets the iterate to the no-load voltages (the slack voltage carried
    /// through the turns ratios).
    pub fn flat_start(&mut self) {
        for idx in 0..self.order.len() {
            let k = self.order[idx];
            let p = self.parent[k];
            self.v[k] = if p == NO_PARENT {
                self.slack
            } else if self.tap_at_parent[k] {
                self.v[p] / self.tap[k]
            } else {
                self.v[p] * self.tap[k]
            };
        }
    }

    /// The bus voltages (index order of the feeder: slack first).
    pub fn voltages(&self) -> &[C] {
        &self.v
    }

    /// Sets the iterate the next solve starts from (a warm start kept from
    /// an earlier solve); `v` must be `n_buses` long (a caller's bug
    /// otherwise, and it panics).
    pub fn set_voltages(&mut self, v: &[C]) {
        self.v.copy_from_slice(v);
    }

    /// Writes `|V_k|` into `out` (length `n_buses`).
    pub fn magnitudes_into(&self, out: &mut [f64]) {
        for (o, v) in out.iter_mut().zip(&self.v) {
            *o = v.norm();
        }
    }

    /// Solves for constant-power loads `p_load + j q_load` (consumption,
    /// p.u., one per bus index; the slack's entry is ignored), starting from
    /// the voltages held. Allocates nothing (tested). Panics only if the
    /// slices are not `n_buses` long, a caller's bug; every numerical
    /// outcome, divergence included, is a report.
    pub fn solve(&mut self, p_load: &[f64], q_load: &[f64]) -> PfReport {
        let n = self.n_buses();
        assert!(
            p_load.len() == n && q_load.len() == n,
            "AcPowerFlow::solve: {n} loads expected"
        );
        let mut report = PfReport {
            converged: false,
            sweeps: 0,
            max_mismatch_pu: f64::INFINITY,
            worst_bus: self.bus_ids[0],
        };
        let (mismatch, worst) = self.mismatch(p_load, q_load);
        report.max_mismatch_pu = mismatch;
        report.worst_bus = worst;
        if mismatch < self.settings.tolerance_pu {
            report.converged = true;
            return report;
        }
        for sweep in 1..=self.settings.max_sweeps {
            self.sweep(p_load, q_load);
            let (mismatch, worst) = self.mismatch(p_load, q_load);
            report.sweeps = sweep;
            report.max_mismatch_pu = mismatch;
            report.worst_bus = worst;
            if mismatch < self.settings.tolerance_pu {
                report.converged = true;
                break;
            }
            if !mismatch.is_finite() {
                break;
            }
        }
        report
    }

    /// One backward/forward sweep from the voltages held; returns the largest
    /// change of a bus voltage (p.u.).
    pub fn sweep(&mut self, p_load: &[f64], q_load: &[f64]) -> f64 {
        self.backward(p_load, q_load);
        self.forward()
    }

    /// Largest nodal power mismatch of the voltages held, p.u.
    pub fn max_mismatch(&mut self, p_load: &[f64], q_load: &[f64]) -> f64 {
        self.mismatch(p_load, q_load).0
    }

    /// Kirchhoff's current law, children first, with the current voltages.
    fn backward(&mut self, p_load: &[f64], q_load: &[f64]) {
        self.i_children
            .iter_mut()
            .for_each(|c| *c = C::new(0.0, 0.0));
        for idx in (0..self.order.len()).rev() {
            let k = self.order[idx];
            let p = self.parent[k];
            if p == NO_PARENT {
                continue;
            }
            let vk = self.v[k];
            let drawn = (C::new(p_load[k], q_load[k]) / vk).conj()
                + self.y_shunt[k] * vk
                + self.i_children[k];
            let (tau, hb) = (self.tap[k], self.half_b[k]);
            let at_parent = if self.tap_at_parent[k] {
                // parent ─ τ:1 ─ π(z, jb/2) ─ k
                let iz = drawn + hb * vk;
                self.i_series[k] = iz;
                (iz + hb * (self.v[p] / tau)) / tau
            } else {
                // parent ─ π(z, jb/2) ─ 1:τ ─ k
                let iz = drawn * tau + hb * (vk / tau);
                self.i_series[k] = iz;
                iz + hb * self.v[p]
            };
            self.i_children[p] += at_parent;
        }
    }

    /// Kirchhoff's voltage law, parents first, with the series currents;
    /// returns the largest voltage change.
    fn forward(&mut self) -> f64 {
        let mut change: f64 = 0.0;
        for idx in 0..self.order.len() {
            let k = self.order[idx];
            let p = self.parent[k];
            if p == NO_PARENT {
                self.v[k] = self.slack;
                continue;
            }
            let drop = self.z[k] * self.i_series[k];
            let new = if self.tap_at_parent[k] {
                self.v[p] / self.tap[k] - drop
            } else {
                (self.v[p] - drop) * self.tap[k]
            };
            change = change.max((new - self.v[k]).norm());
            self.v[k] = new;
        }
        if change.is_nan() {
            f64::INFINITY
        } else {
            change
        }
    }

    /// Current a branch delivers into its child bus `k` and draws from the
    /// parent `p`, from the two voltages alone.
    fn branch_currents(&self, k: usize, p: usize) -> (C, C) {
        let (tau, hb, z) = (self.tap[k], self.half_b[k], self.z[k]);
        let (vp, vk) = (self.v[p], self.v[k]);
        if self.tap_at_parent[k] {
            let vp_inner = vp / tau;
            let iz = (vp_inner - vk) / z;
            (iz - hb * vk, (iz + hb * vp_inner) / tau)
        } else {
            let vk_inner = vk / tau;
            let iz = (vp - vk_inner) / z;
            ((iz - hb * vk_inner) / tau, iz + hb * vp)
        }
    }

    /// Largest nodal power mismatch over the non-slack buses and its bus.
    fn mismatch(&mut self, p_load: &[f64], q_load: &[f64]) -> (f64, usize) {
        // Reuses `i_children` as the scratch sum of currents drawn by the
        // branches to each bus's children (recomputed by the next backward).
        self.i_children
            .iter_mut()
            .for_each(|c| *c = C::new(0.0, 0.0));
        for k in 0..self.n_buses() {
            let p = self.parent[k];
            if p != NO_PARENT {
                let (_, drawn) = self.branch_currents(k, p);
                self.i_children[p] += drawn;
            }
        }
        let mut worst = (0.0f64, self.bus_ids[0]);
        for k in 0..self.n_buses() {
            let p = self.parent[k];
            if p == NO_PARENT {
                continue;
            }
            let (delivered, _) = self.branch_currents(k, p);
            let vk = self.v[k];
            // Power the network delivers to bus k minus what it consumes.
            let net = vk * (delivered - self.y_shunt[k] * vk - self.i_children[k]).conj();
            let m = (net - C::new(p_load[k], q_load[k])).norm();
            if !m.is_finite() {
                return (f64::INFINITY, self.bus_ids[k]);
            }
            if m > worst.0 {
                worst = (m, self.bus_ids[k]);
            }
        }
        worst
    }
}

impl Feeder {
    /// AC power flow from a flat start with constant-power loads
    /// `p_load_pu + j q_load_pu` (consumption, one entry per bus index, the
    /// slack entry ignored), the slack at [`Feeder::slack_voltage`]∠0, the
    /// feeder's shunts, line charging and taps. The reference solution: it
    /// sweeps until the voltages stop changing (1e-14 p.u.), then requires a
    /// mismatch below 1e-9 p.u. Returns the complex bus voltages, or an
    /// error naming the mismatch if it does not converge.
    pub fn ac_power_flow(&self, p_load_pu: &[f64], q_load_pu: &[f64]) -> Result<Vec<C>> {
        let n = self.n_buses();
        if p_load_pu.len() != n || q_load_pu.len() != n {
            return Err(FeederError::Options(format!(
                "power flow needs {n} loads, got {} and {}",
                p_load_pu.len(),
                q_load_pu.len()
            )));
        }
        let mut pf = AcPowerFlow::new(self);
        let mut sweeps = 0;
        while sweeps < 500 {
            sweeps += 1;
            let change = pf.sweep(p_load_pu, q_load_pu);
            if change.is_nan() || change <= 1e-14 {
                break;
            }
        }
        let (mismatch, bus) = pf.mismatch(p_load_pu, q_load_pu);
        if mismatch.is_nan() || mismatch >= 1e-9 {
            return Err(FeederError::Numeric(format!(
                "AC power flow (backward/forward sweep) did not converge in {sweeps} sweeps: \
                 largest power mismatch {mismatch:.3e} p.u. at bus {bus}"
            )));
        }
        Ok(pf.voltages().to_vec())
    }

    /// AC voltage magnitudes with all published loads scaled by `load_scale`.
    pub fn ac_profile(&self, load_scale: f64) -> Result<Vec<f64>> {
        let p: Vec<f64> = self.p_load_pu.iter().map(|p| p * load_scale).collect();
        let q: Vec<f64> = self.q_load_pu.iter().map(|q| q * load_scale).collect();
        Ok(self
            .ac_power_flow(&p, &q)?
            .iter()
            .map(|v| v.norm())
            .collect())
    }
}
