//! The unbalanced power flow: OpenDSS's fixed point on the factored
//! admittance matrix.
//!
//! `Y` holds every constant element and each load element's nominal
//! admittance `Y₀`. With the voltages `V` of the previous iterate, each load
//! element injects its compensation current `Y₀ v − i(v)` (`v` across the
//! element, `i` its model's current), each node its injected power's
//! current `(S/V)*`, the source its Norton current `Y_s E`; solving
//! `Y V' = I` gives the next iterate. A constant-impedance load needs no
//! compensation, so the iteration only corrects the loads' departure from
//! their nominal impedance — a few iterations on the IEEE feeders.
//!
//! Converged when no node's voltage moves by more than
//! [`PfSettings::tolerance_pu`] of its base in an iteration.

use super::network::PhasedNetwork;
use super::C;

/// Stopping rule of [`PhasedNetwork::solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PfSettings {
    /// Largest change of a node voltage in the last iteration, per unit of
    /// the node's base.
    pub tolerance_pu: f64,
    pub max_iterations: usize,
}

impl Default for PfSettings {
    fn default() -> Self {
        PfSettings {
            tolerance_pu: 1e-10,
            max_iterations: 100,
        }
    }
}

/// The operating point a solve is asked for.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Operating {
    /// A multiplier per load (in the network's load order) on its nominal
    /// power; empty means 1 for every load.
    pub load_scale: Vec<f64>,
    /// Per load element (loads in order, each load's elements in order: the
    /// order of [`PhasedNetwork::load_elements`]), multipliers of its active
    /// and of its reactive power on top of `load_scale`; empty means 1 for
    /// every element. The closed loop's load walk moves each phase's P and Q
    /// apart through these.
    pub element_scale: Vec<(f64, f64)>,
    /// Power injected at each node, W + j var, generation positive (a DER
    /// on phase `p` of a bus injects at that node, to ground); empty means
    /// none.
    pub injection: Vec<C>,
}

impl Operating {
    /// Every load at zero (the no-load flow of the voltage bases).
    pub fn no_load(net: &PhasedNetwork) -> Operating {
        Operating {
            load_scale: vec![0.0; net.loads.len()],
            ..Operating::default()
        }
    }
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PfOutcome {
    pub converged: bool,
    pub iterations: usize,
    /// The largest per-unit change of a node voltage in the last iteration.
    pub max_change_pu: f64,
}

/// A solve that could not run (a bad request), as opposed to one that did
/// not converge (which returns a [`PfOutcome`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PowerFlowError {
    #[error("{what} has {got} entries; the network has {want}")]
    Size {
        what: &'static str,
        got: usize,
        want: usize,
    },
    #[error("the voltages are not finite after {iterations} iterations (the loads exceed what the feeder can carry)")]
    Diverged { iterations: usize },
}

/// A node's solved voltage.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeVoltage {
    pub bus: String,
    pub phase: u8,
    /// Line-to-neutral magnitude, per unit of the bus's base.
    pub pu: f64,
    pub angle_deg: f64,
    /// Volts.
    pub volts: f64,
}

/// Power balance of a solved operating point (W + j var).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Totals {
    /// Delivered by the source into the network (at its bus).
    pub source: C,
    /// Drawn by the loads.
    pub loads: C,
    /// Consumed by lines, switches and transformers (the losses; their
    /// reactive part includes the lines' charging).
    pub losses: C,
    /// Consumed by the shunts (capacitors: negative var).
    pub shunts: C,
    /// Injected at the nodes (DERs).
    pub injected: C,
}

impl PhasedNetwork {
    /// The no-load starting point: `Y V = Y_s E` with the loads at their
    /// nominal impedance.
    pub fn start_voltages(&self) -> Vec<C> {
        let mut v = self.norton.clone();
        self.lu.solve(&mut v);
        v
    }

    /// Solves the power flow at `op`, starting from `v` (the previous
    /// solution; an empty or mis-sized `v` starts from
    /// [`PhasedNetwork::start_voltages`]) and leaving the solution in it.
    pub fn solve(
        &self,
        op: &Operating,
        v: &mut Vec<C>,
        settings: &PfSettings,
    ) -> Result<PfOutcome, PowerFlowError> {
        let n = self.nodes.len();
        if !op.load_scale.is_empty() && op.load_scale.len() != self.loads.len() {
            return Err(PowerFlowError::Size {
                what: "load_scale",
                got: op.load_scale.len(),
                want: self.loads.len(),
            });
        }
        let elements = self.loads.iter().map(|l| l.elements.len()).sum::<usize>();
        if !op.element_scale.is_empty() && op.element_scale.len() != elements {
            return Err(PowerFlowError::Size {
                what: "element_scale",
                got: op.element_scale.len(),
                want: elements,
            });
        }
        if !op.injection.is_empty() && op.injection.len() != n {
            return Err(PowerFlowError::Size {
                what: "injection",
                got: op.injection.len(),
                want: n,
            });
        }
        if v.len() != n {
            *v = self.start_voltages();
        }
        let mut rhs = vec![C::new(0.0, 0.0); n];
        let mut outcome = PfOutcome {
            converged: false,
            iterations: 0,
            max_change_pu: f64::INFINITY,
        };
        for it in 1..=settings.max_iterations {
            rhs.copy_from_slice(&self.norton);
            for (l, e, (sp, sq)) in self.scaled_elements(op) {
                let ve = v[e.a] - e.b.map_or(C::new(0.0, 0.0), |b| v[b]);
                let comp = e.y0(1.0) * ve - e.current_pq(&l.model, ve, sp, sq);
                rhs[e.a] += comp;
                if let Some(b) = e.b {
                    rhs[b] -= comp;
                }
            }
            for (k, s) in op.injection.iter().enumerate() {
                if *s != C::new(0.0, 0.0) {
                    rhs[k] += (s / v[k]).conj();
                }
            }
            self.lu.solve(&mut rhs);
            let mut change: f64 = 0.0;
            for k in 0..n {
                let d = (rhs[k] - v[k]).norm() / self.v_base[k];
                if !d.is_finite() {
                    return Err(PowerFlowError::Diverged { iterations: it });
                }
                change = change.max(d);
            }
            std::mem::swap(v, &mut rhs);
            outcome = PfOutcome {
                converged: change <= settings.tolerance_pu,
                iterations: it,
                max_change_pu: change,
            };
            if outcome.converged {
                break;
            }
        }
        Ok(outcome)
    }

    /// Every load element with its load, in load order.
    pub fn load_elements(&self) -> impl Iterator<Item = (&super::Load, &super::LoadElement)> {
        self.loads
            .iter()
            .flat_map(|l| l.elements.iter().map(move |e| (l, e)))
    }

    /// Every load element with the multipliers of its P and Q at `op`.
    pub(super) fn scaled_elements<'a>(
        &'a self,
        op: &'a Operating,
    ) -> impl Iterator<Item = (&'a super::Load, &'a super::LoadElement, (f64, f64))> + 'a {
        self.loads
            .iter()
            .enumerate()
            .flat_map(|(k, l)| {
                let scale = op.load_scale.get(k).copied().unwrap_or(1.0);
                l.elements.iter().map(move |e| (l, e, scale))
            })
            .enumerate()
            .map(|(i, (l, e, scale))| {
                let (ep, eq) = op.element_scale.get(i).copied().unwrap_or((1.0, 1.0));
                (l, e, (scale * ep, scale * eq))
            })
    }

    /// Every node's voltage in per unit and degrees.
    pub fn node_voltages(&self, v: &[C]) -> Vec<NodeVoltage> {
        self.nodes
            .iter()
            .enumerate()
            .map(|(k, n)| NodeVoltage {
                bus: self.buses[n.bus].name.clone(),
                phase: n.phase,
                pu: v[k].norm() / self.v_base[k],
                angle_deg: v[k].arg().to_degrees(),
                volts: v[k].norm(),
            })
            .collect()
    }

    /// The power balance at voltages `v` for operating point `op`.
    pub fn totals(&self, op: &Operating, v: &[C]) -> Totals {
        let zero = C::new(0.0, 0.0);
        let absorbed = |terms: &[Option<usize>], y: &[C]| -> C {
            let m = terms.len();
            let vt: Vec<C> = terms.iter().map(|t| t.map_or(zero, |k| v[k])).collect();
            (0..m)
                .map(|i| {
                    let cur: C = (0..m).map(|j| y[i * m + j] * vt[j]).sum();
                    vt[i] * cur.conj()
                })
                .sum()
        };
        let losses = self.branches.iter().map(|b| absorbed(&b.terms, &b.y)).sum();
        let shunts = self.shunts.iter().map(|s| absorbed(&s.terms, &s.y)).sum();
        let mut loads = zero;
        for (l, e, (sp, sq)) in self.scaled_elements(op) {
            let ve = v[e.a] - e.b.map_or(zero, |b| v[b]);
            loads += ve * e.current_pq(&l.model, ve, sp, sq).conj();
        }
        let s = &self.source;
        let mut source = zero;
        for r in 0..3 {
            let i: C = (0..3)
                .map(|k| s.y[r * 3 + k] * (s.e[k] - v[s.nodes[k]]))
                .sum();
            source += v[s.nodes[r]] * i.conj();
        }
        let injected = op.injection.iter().sum();
        Totals {
            source,
            loads,
            losses,
            shunts,
            injected,
        }
    }
}
