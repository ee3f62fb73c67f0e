//! A day on a three-phase feeder: a profile's load multiplier and PV output
//! per slot put on the network's load elements and on PV plants at single
//! phases, the inverters' reactive headroom per phase, and the day's known
//! voltage offset through the power flow's linearisation — the three-phase
//! counterpart of the single-phase `Day` (`papers/three-phase.md`, "A day").
//!
//! Slot `k` scales every load element's P and Q by the profile's `m_k` and
//! injects `P_pv,k` (unity power factor) at each PV node, curtailed to the
//! rating of an inverter on the same node; an inverter of rating `S` has
//! `√(S² − P_pv,k²)` of reactive headroom. The offset of slot `k` is the
//! first-order change of every state from the nominal point,
//! `(m_k − 1) Σ_e (S_P,e + S_Q,e) + Σ_s S_W,s P_s,k`.

use super::model::PhasedModel;
use super::C;
use crate::feeder::{Profile, Series};

/// A day on a three-phase feeder.
#[derive(Debug, Clone, PartialEq)]
pub struct PhasedDay {
    pub slots: usize,
    pub slot_hours: f64,
    /// The profile file and the first of its rows.
    pub source: String,
    pub start: usize,
    /// Load multiplier per slot.
    pub load: Vec<f64>,
    /// PV node and rating (MW) of every plant, and each plant's output per
    /// slot (MW, after curtailment), `slots × plants` row-major.
    pub pv_sites: Vec<(usize, f64)>,
    pub pv_mw: Vec<f64>,
    /// Node and inverter rating (MVA; `None`: fixed limits) of every DER.
    pub ders: Vec<(usize, Option<f64>)>,
}

impl PhasedDay {
    /// Rows `start .. start + slots` of `profile`, with PV plants
    /// `pv_sites` (node, MW) and the DERs `ders` (node, rating). A profile
    /// with per-bus columns is refused: its bus numbers name MATPOWER
    /// buses, not a three-phase feeder's.
    pub fn new(
        profile: &Profile,
        start: usize,
        slots: usize,
        slot_hours: f64,
        pv_sites: &[(usize, f64)],
        ders: &[(usize, Option<f64>)],
    ) -> Result<PhasedDay, String> {
        if profile.slots < start.saturating_add(slots) {
            return Err(format!(
                "{}: {} slots, shorter than the horizon of {slots} from row {start}",
                profile.file, profile.slots
            ));
        }
        let column = |s: &Series, absent: f64, what: &str| -> Result<Vec<f64>, String> {
            match s {
                Series::Absent => Ok(vec![absent; slots]),
                Series::All(v) => Ok(v[start..start + slots].to_vec()),
                Series::PerBus(_) => Err(format!(
                    "{}: per-bus {what} columns name MATPOWER buses; a three-phase feeder takes \
                     one `{what}` column for every load",
                    profile.file
                )),
            }
        };
        let load = column(&profile.load, 1.0, "load")?;
        let pv = column(&profile.pv, 0.0, "pv")?;
        let mut pv_mw = Vec::with_capacity(slots * pv_sites.len());
        for &share in &pv {
            for &(node, mw) in pv_sites {
                let cap = ders
                    .iter()
                    .find(|d| d.0 == node)
                    .and_then(|d| d.1)
                    .unwrap_or(f64::INFINITY);
                pv_mw.push((share * mw).min(cap));
            }
        }
        Ok(PhasedDay {
            slots,
            slot_hours,
            source: profile.file.clone(),
            start,
            load,
            pv_sites: pv_sites.to_vec(),
            pv_mw,
            ders: ders.to_vec(),
        })
    }

    /// Every multiplier 1 and no PV: the nominal point every slot.
    pub fn is_flat(&self) -> bool {
        self.load.iter().all(|m| *m == 1.0) && self.pv_mw.iter().all(|p| *p == 0.0)
    }

    /// PV output of plant `s` in slot `k`, MW.
    pub fn pv_at(&self, k: usize, s: usize) -> f64 {
        self.pv_mw[k * self.pv_sites.len() + s]
    }

    /// The PV injections of slot `k` per node (W, unity power factor).
    pub fn injection(&self, k: usize, nodes: usize) -> Vec<C> {
        let mut out = vec![C::new(0.0, 0.0); nodes];
        for (s, &(node, _)) in self.pv_sites.iter().enumerate() {
            out[node] += C::new(self.pv_at(k, s) * 1e6, 0.0);
        }
        out
    }

    /// Reactive headroom of DER `j` in slot `k`, MVAr: `√(S² − P²)` with
    /// `P` the PV at its node (`None`: a DER without a rating).
    pub fn q_headroom_mvar(&self, k: usize, j: usize) -> Option<f64> {
        let (node, rating) = self.ders[j];
        rating.map(|s| {
            let p: f64 = self
                .pv_sites
                .iter()
                .enumerate()
                .filter(|(_, site)| site.0 == node)
                .map(|(i, _)| self.pv_at(k, i))
                .sum();
            (s * s - p * p).max(0.0).sqrt()
        })
    }

    /// The known offset of slot `k` per state, p.u.: the linear response of
    /// the model's states to the slot's loads and PV.
    pub fn offset_pu(&self, model: &PhasedModel, k: usize) -> Vec<f64> {
        let n = model.state_nodes.len();
        let dm = self.load[k] - 1.0;
        (0..n)
            .map(|i| {
                let loads: f64 = (0..model.s_p.ncols())
                    .map(|e| model.s_p[(i, e)] + model.s_q[(i, e)])
                    .sum::<f64>()
                    * dm;
                let pv: f64 = (0..self.pv_sites.len())
                    .map(|s| model.s_w[(i, s)] * self.pv_at(k, s) * 1e6)
                    .sum();
                loads + pv
            })
            .collect()
    }
}
