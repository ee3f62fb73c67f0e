//! The closed-loop model of a three-phase feeder: the load walk of the
//! single-phase model (`papers/feeder-model.md`) per load element, seen
//! through the unbalanced power flow's linearisation at its operating point.
//!
//! **States** are the voltage-magnitude deviations of every node off the
//! source bus (`bus.phase`, in network order), in units of
//! `voltage_unit_pu` of each node's own base. **Inputs** are reactive-power
//! DERs, one per node named (a bus naming all its phases), each moving its
//! phase's injection by `der_step_mvar` per unit. **The walk**: every load
//! element's active and reactive multipliers follow
//! `δs_{k+1} = ρ δs_k + ε`, `ε ~ N(0, step²)`, independently (a phase of a
//! three-phase load walks apart from the others), so within the
//! linearisation the state obeys `x_{k+1} = ρ x_k + B u_k + w_k` exactly,
//!
//! ```text
//! A = ρ I,   B = S_q · step_var / unit,   Q = step² (S_P S_Pᵀ + S_Q S_Qᵀ) / unit² + floor² I
//! ```
//!
//! with `S_q` the magnitude response per var at the DER nodes and `S_P`,
//! `S_Q` per unit of each element's multipliers (`Linearisation`); the
//! floor is an independent per-node voltage noise, as in the single-phase
//! model (it keeps `Q` positive definite where elements are fewer than
//! nodes). A run starts from every load stepped by `load_step`: `x₀` its
//! linear response, `P₀` the step's spread plus `x₀x₀ᵀ` plus the floor, as
//! for a MATPOWER feeder. Meters read one node each.

use nalgebra::{Cholesky, DMatrix, DVector};

use super::network::PhasedNetwork;
use super::powerflow::Operating;
use super::C;

/// A node whose own voltage moves by more than this (p.u.) per kVAr
/// injected floats: nothing ties it to ground but the small shunts (IEEE
/// 123's bus 610, behind a delta–delta transformer), so a DER between its
/// phase and ground is refused. Grounded nodes of the IEEE feeders move by
/// less than 1e-3.
pub const FLOATING_PU_PER_KVAR: f64 = 0.01;

/// What the model needs besides the network and its operating point.
#[derive(Debug, Clone, PartialEq)]
pub struct PhasedSpec {
    /// Walk persistence `ρ ∈ (0, 1]` and per-slot standard deviation of
    /// each element's multipliers.
    pub rho: f64,
    pub walk_step: f64,
    /// Node of every DER, in input order.
    pub der_nodes: Vec<usize>,
    /// MVAr of one input unit at one phase.
    pub der_step_mvar: f64,
    /// Node and noise standard deviation (p.u.) of every meter.
    pub meters: Vec<(usize, f64)>,
    /// Nodes of the PV plants of a day (their responses per watt are kept
    /// for the day's offset); empty without one.
    pub pv_nodes: Vec<usize>,
    pub voltage_unit_pu: f64,
    pub noise_floor_std_pu: f64,
    pub load_step: f64,
    pub deviation_weight: f64,
    pub der_cost: f64,
}

/// A meter of the model.
#[derive(Debug, Clone)]
pub struct PhasedSensor {
    /// `V` and the node's label, `V675.1`.
    pub name: String,
    pub node: usize,
    pub noise_std_pu: f64,
    pub h: DMatrix<f64>,
    pub r: DMatrix<f64>,
}

/// The model of a three-phase feeder, in scenario units.
#[derive(Debug, Clone)]
pub struct PhasedModel {
    /// Node of every state, in state order, and its label.
    pub state_nodes: Vec<usize>,
    pub labels: Vec<String>,
    pub der_nodes: Vec<usize>,
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub x0: DVector<f64>,
    pub x0_hat: DVector<f64>,
    pub p0: DMatrix<f64>,
    pub d: DMatrix<f64>,
    pub e: DMatrix<f64>,
    pub sensors: Vec<PhasedSensor>,
    /// `|V|` of every state's node at the operating point, p.u.
    pub v_op: Vec<f64>,
    /// Magnitude response (p.u.) of every state per unit of every load
    /// element's active and reactive multiplier, states × elements.
    pub s_p: DMatrix<f64>,
    pub s_q: DMatrix<f64>,
    /// Magnitude response (p.u. per W) of every state to each PV node's
    /// injection, states × `pv_nodes`.
    pub s_w: DMatrix<f64>,
}

/// The nodes named by `names` (`bus.phase`, or `bus` for all its phases),
/// in order; a message naming the entry otherwise.
pub fn resolve_nodes(net: &PhasedNetwork, names: &[String]) -> Result<Vec<usize>, (usize, String)> {
    let mut out: Vec<usize> = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let (bus, phase) = match name.split_once('.') {
            Some((b, p)) => {
                let phase = match p {
                    "1" => 1u8,
                    "2" => 2,
                    "3" => 3,
                    _ => {
                        return Err((
                            i,
                            format!("\"{name}\": the phase after the dot must be 1, 2 or 3"),
                        ))
                    }
                };
                (b, Some(phase))
            }
            None => (name.as_str(), None),
        };
        let Some(b) = net
            .buses
            .iter()
            .position(|x| x.name.eq_ignore_ascii_case(bus))
        else {
            return Err((i, format!("\"{name}\": no bus {bus} in {}", net.name)));
        };
        if b == net.source.bus {
            return Err((
                i,
                format!("\"{name}\": bus {bus} is the source bus, whose voltage is fixed"),
            ));
        }
        let info = &net.buses[b];
        let nodes: Vec<usize> = match phase {
            Some(p) => match info.phases.iter().position(|&x| x == p) {
                Some(k) => vec![info.first_node + k],
                None => {
                    let have: Vec<String> = info.phases.iter().map(|p| p.to_string()).collect();
                    return Err((
                        i,
                        format!(
                            "\"{name}\": bus {} has no phase {p} (its phases: {})",
                            info.name,
                            have.join(", ")
                        ),
                    ));
                }
            },
            None => (0..info.phases.len())
                .map(|k| info.first_node + k)
                .collect(),
        };
        for k in nodes {
            if out.contains(&k) {
                return Err((i, format!("\"{name}\": node {} named twice", net.label(k))));
            }
            out.push(k);
        }
    }
    Ok(out)
}

/// Every node of the buses with no child bus that carry a load (the
/// laterals' ends where a customer's meter is: an open switch's stub or a
/// transformer's unloaded secondary has none), in network order.
pub fn leaf_nodes(net: &PhasedNetwork) -> Vec<usize> {
    let mut has_child = vec![false; net.buses.len()];
    for b in &net.buses {
        if let Some(p) = b.parent {
            has_child[p] = true;
        }
    }
    let mut loaded = vec![false; net.buses.len()];
    for l in &net.loads {
        loaded[l.bus] = true;
    }
    net.buses
        .iter()
        .enumerate()
        .filter(|(k, _)| !has_child[*k] && loaded[*k] && *k != net.source.bus)
        .flat_map(|(_, b)| b.first_node..b.first_node + b.phases.len())
        .collect()
}

/// The nodes of the `count` buses with the largest total apparent load
/// (ties to the earlier bus), all their phases, in network order.
pub fn default_der_nodes(net: &PhasedNetwork, count: usize) -> Vec<usize> {
    let mut load = vec![C::new(0.0, 0.0); net.buses.len()];
    for l in &net.loads {
        for e in &l.elements {
            load[l.bus] += e.s0;
        }
    }
    let mut ranked: Vec<(f64, usize)> = load
        .iter()
        .enumerate()
        .filter(|(k, s)| *k != net.source.bus && s.norm() > 0.0)
        .map(|(k, s)| (s.norm(), k))
        .collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut buses: Vec<usize> = ranked.iter().take(count).map(|r| r.1).collect();
    buses.sort_unstable();
    buses
        .iter()
        .flat_map(|&b| {
            let info = &net.buses[b];
            info.first_node..info.first_node + info.phases.len()
        })
        .collect()
}

impl PhasedModel {
    /// Builds the model of `net` at `op` (solved as `v`) under `spec`.
    pub fn build(
        net: &PhasedNetwork,
        op: &Operating,
        v: &[C],
        spec: &PhasedSpec,
    ) -> Result<PhasedModel, String> {
        if spec.der_nodes.is_empty() {
            return Err("at least one DER node is needed".into());
        }
        if spec.meters.is_empty() {
            return Err("at least one meter is needed".into());
        }
        let lin = net
            .linearise(op, v)
            .ok_or("the power flow's Jacobian is singular at the operating point")?;
        let state_nodes: Vec<usize> = (0..net.nodes.len())
            .filter(|&k| net.nodes[k].bus != net.source.bus)
            .collect();
        let n = state_nodes.len();
        let mut index = vec![usize::MAX; net.nodes.len()];
        for (i, &k) in state_nodes.iter().enumerate() {
            index[k] = i;
        }
        let unit = 1.0 / spec.voltage_unit_pu;
        let pick = |full: Vec<f64>| DVector::from_iterator(n, state_nodes.iter().map(|&k| full[k]));
        let var_per_step = spec.der_step_mvar * 1e6;
        let mut b = DMatrix::zeros(n, spec.der_nodes.len());
        for (c, &k) in spec.der_nodes.iter().enumerate() {
            let response = lin.per_var(k);
            if response[k] * 1e3 > FLOATING_PU_PER_KVAR {
                return Err(format!(
                    "the DER at {} has no firm path to ground: 1 kVAr injected there moves its \
                     own voltage by {:.3} p.u. (a bus fed only through delta windings); put the \
                     DER on a grounded bus",
                    net.label(k),
                    response[k] * 1e3
                ));
            }
            b.set_column(c, &(pick(response) * (var_per_step * unit)));
        }
        let m = lin.n_elements();
        let mut s_p = DMatrix::zeros(n, m);
        let mut s_q = DMatrix::zeros(n, m);
        for e in 0..m {
            s_p.set_column(e, &pick(lin.per_element(e, false)));
            s_q.set_column(e, &pick(lin.per_element(e, true)));
        }
        let mut s_w = DMatrix::zeros(n, spec.pv_nodes.len());
        for (c, &k) in spec.pv_nodes.iter().enumerate() {
            s_w.set_column(c, &pick(lin.per_watt(k)));
        }
        let spread = |sd: f64| (&s_p * s_p.transpose() + &s_q * s_q.transpose()) * (sd * sd);
        let floor = (spec.noise_floor_std_pu * unit).powi(2);
        let mut q = spread(spec.walk_step) * (unit * unit);
        let ones = DVector::from_element(m, 1.0);
        let x0 = (&s_p * &ones + &s_q * &ones) * (spec.load_step * unit);
        let mut p0 = spread(spec.load_step) * (unit * unit) + &x0 * x0.transpose();
        for i in 0..n {
            q[(i, i)] += floor;
            p0[(i, i)] += floor;
        }
        let q = (&q + q.transpose()) * 0.5;
        let p0 = (&p0 + p0.transpose()) * 0.5;
        for (mat, what) in [(&q, "Q"), (&p0, "P0")] {
            if Cholesky::new(mat.clone()).is_none() {
                return Err(format!("{what} is not positive definite"));
            }
        }
        let mut sensors = Vec::with_capacity(spec.meters.len());
        for &(k, std) in &spec.meters {
            if index[k] == usize::MAX {
                return Err(format!(
                    "the meter at {} is on the source bus, whose voltage is fixed",
                    net.label(k)
                ));
            }
            let mut h = DMatrix::zeros(1, n);
            h[(0, index[k])] = 1.0;
            sensors.push(PhasedSensor {
                name: format!("V{}", net.label(k)),
                node: k,
                noise_std_pu: std,
                h,
                r: DMatrix::from_element(1, 1, (std * unit).powi(2)),
            });
        }
        let v_op = state_nodes
            .iter()
            .map(|&k| v[k].norm() / net.base_volts()[k])
            .collect();
        Ok(PhasedModel {
            labels: state_nodes.iter().map(|&k| net.label(k)).collect(),
            state_nodes,
            der_nodes: spec.der_nodes.clone(),
            a: DMatrix::identity(n, n) * spec.rho,
            b,
            q,
            x0,
            x0_hat: DVector::zeros(n),
            p0,
            d: DMatrix::identity(n, n) * spec.deviation_weight,
            e: DMatrix::identity(spec.der_nodes.len(), spec.der_nodes.len()) * spec.der_cost,
            sensors,
            v_op,
            s_p,
            s_q,
            s_w,
        })
    }
}
