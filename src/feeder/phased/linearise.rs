//! The unbalanced power flow's first-order response at an operating point:
//! how every node's voltage magnitude moves per watt or var injected at a
//! node, and per unit of a load element's active or reactive multiplier.
//!
//! At a solution the node voltages satisfy
//!
//! ```text
//! G(V) = Y_net V + Σ_e stamp_e(i_e(v_e)) − I_inj(V) − Y_s E = 0
//! ```
//!
//! with `Y_net` the branches, shunts and source admittance (the loads'
//! nominal admittances that the fixed point keeps inside `Y` cancel against
//! its compensation currents), `i_e` each load element's current at the
//! voltage `v_e` across it (into its first node, out of its second) and
//! `I_inj,k = (S_k / V_k)*` the injected powers. A constant-power current
//! depends on `V*` as well as `V`, so `G` is linearised as a real map of the
//! `2n` real and imaginary parts: `J dV = dI`, where `dI` is the
//! perturbation's current (`(dS_k / V_k)*` for an injection, minus the
//! element's `∂i_e/∂s` stamped for a load multiplier). The magnitudes follow
//! from `d|V_k| = Re(V_k* dV_k) / |V_k|`.
//!
//! Regulators are transformers at their fixed taps here, as in the power
//! flow. `papers/three-phase.md` derives the model built on this and what it
//! leaves out (LinDist3Flow's lossless, nearly balanced approximation is not
//! used: this is the exact derivative of the solver's own equations).

use nalgebra::{DMatrix, DVector, Dyn, LU};

use super::network::PhasedNetwork;
use super::powerflow::Operating;
use super::C;

/// The power flow's derivative at one operating point, factored.
#[derive(Debug, Clone)]
pub struct Linearisation {
    /// Node voltages at the point (V).
    v: Vec<C>,
    /// Per-node line-to-neutral base (V).
    base: Vec<f64>,
    lu: LU<f64, Dyn, Dyn>,
    /// Per load element: its nodes and `∂i/∂sp`, `∂i/∂sq` at the point.
    elements: Vec<(usize, Option<usize>, C, C)>,
}

/// Adds the complex `y` (as its real 2×2 block) at node block `(i, j)`.
fn add_complex(j: &mut DMatrix<f64>, i: usize, k: usize, y: C) {
    j[(2 * i, 2 * k)] += y.re;
    j[(2 * i, 2 * k + 1)] -= y.im;
    j[(2 * i + 1, 2 * k)] += y.im;
    j[(2 * i + 1, 2 * k + 1)] += y.re;
}

fn add_real(j: &mut DMatrix<f64>, i: usize, k: usize, sign: f64, m: &[[f64; 2]; 2]) {
    for r in 0..2 {
        for c in 0..2 {
            j[(2 * i + r, 2 * k + c)] += sign * m[r][c];
        }
    }
}

/// Stamps a primitive admittance over its terminals (ground terms dropped).
fn stamp(j: &mut DMatrix<f64>, terms: &[Option<usize>], y: &[C]) {
    let m = terms.len();
    for (r, tr) in terms.iter().enumerate() {
        for (c, tc) in terms.iter().enumerate() {
            if let (Some(a), Some(b)) = (tr, tc) {
                add_complex(j, *a, *b, y[r * m + c]);
            }
        }
    }
}

impl PhasedNetwork {
    /// The derivative of the power flow at `op`, whose solution is `v`;
    /// `None` if the Jacobian is singular there (a collapsed operating
    /// point).
    pub fn linearise(&self, op: &Operating, v: &[C]) -> Option<Linearisation> {
        let n = self.nodes.len();
        assert_eq!(v.len(), n, "one voltage per node");
        let mut j = DMatrix::zeros(2 * n, 2 * n);
        for b in &self.branches {
            stamp(&mut j, &b.terms, &b.y);
        }
        for s in &self.shunts {
            stamp(&mut j, &s.terms, &s.y);
        }
        let s = &self.source;
        for r in 0..3 {
            for c in 0..3 {
                add_complex(&mut j, s.nodes[r], s.nodes[c], s.y[r * 3 + c]);
            }
        }
        let zero = C::new(0.0, 0.0);
        let mut elements = Vec::new();
        for (l, e, (sp, sq)) in self.scaled_elements(op) {
            let ve = v[e.a] - e.b.map_or(zero, |b| v[b]);
            let ji = e.voltage_jacobian(&l.model, ve, sp, sq);
            add_real(&mut j, e.a, e.a, 1.0, &ji);
            if let Some(b) = e.b {
                add_real(&mut j, e.a, b, -1.0, &ji);
                add_real(&mut j, b, e.a, -1.0, &ji);
                add_real(&mut j, b, b, 1.0, &ji);
            }
            elements.push((
                e.a,
                e.b,
                e.current_pq(&l.model, ve, 1.0, 0.0),
                e.current_pq(&l.model, ve, 0.0, 1.0),
            ));
        }
        // An injection's current (S/V)* = S*/V* moves with the voltage too.
        for (k, s) in op.injection.iter().enumerate() {
            if *s != zero {
                let w = v[k].conj();
                let w2 = w * w;
                let col0 = -s.conj() / w2;
                let col1 = C::new(0.0, 1.0) * s.conj() / w2;
                let m = [[col0.re, col1.re], [col0.im, col1.im]];
                add_real(&mut j, k, k, -1.0, &m);
            }
        }
        let lu = j.lu();
        if !lu.is_invertible() {
            return None;
        }
        Some(Linearisation {
            v: v.to_vec(),
            base: self.v_base.clone(),
            lu,
            elements,
        })
    }
}

impl Linearisation {
    /// Node voltages at the point (V).
    pub fn voltages(&self) -> &[C] {
        &self.v
    }

    /// Number of load elements (the order of
    /// [`PhasedNetwork::load_elements`]).
    pub fn n_elements(&self) -> usize {
        self.elements.len()
    }

    /// Every node's `d|V|` (p.u. of its base) for the current perturbation
    /// `di` (A, one per node).
    pub fn magnitude_response(&self, di: &[C]) -> Vec<f64> {
        let n = self.v.len();
        let mut rhs = DVector::zeros(2 * n);
        for (k, d) in di.iter().enumerate() {
            rhs[2 * k] = d.re;
            rhs[2 * k + 1] = d.im;
        }
        let dv = self.lu.solve(&rhs).expect("factored as invertible");
        (0..n)
            .map(|k| {
                let d = C::new(dv[2 * k], dv[2 * k + 1]);
                (self.v[k].conj() * d).re / (self.v[k].norm() * self.base[k])
            })
            .collect()
    }

    /// `d|V|` per unit of `s` (W + j var) injected at `node`, to ground.
    pub fn per_injection(&self, node: usize, s: C) -> Vec<f64> {
        let mut di = vec![C::new(0.0, 0.0); self.v.len()];
        di[node] = (s / self.v[node]).conj();
        self.magnitude_response(&di)
    }

    /// `d|V|` per var injected at `node`.
    pub fn per_var(&self, node: usize) -> Vec<f64> {
        self.per_injection(node, C::new(0.0, 1.0))
    }

    /// `d|V|` per watt injected at `node`.
    pub fn per_watt(&self, node: usize) -> Vec<f64> {
        self.per_injection(node, C::new(1.0, 0.0))
    }

    /// `d|V|` per unit of load element `k`'s active multiplier (`q`
    /// false) or reactive multiplier (`q` true): the element draws more, so
    /// its current leaves the network at its first node.
    pub fn per_element(&self, k: usize, q: bool) -> Vec<f64> {
        let (a, b, dp, dq) = self.elements[k];
        let d = if q { dq } else { dp };
        let mut di = vec![C::new(0.0, 0.0); self.v.len()];
        di[a] -= d;
        if let Some(b) = b {
            di[b] += d;
        }
        self.magnitude_response(&di)
    }
}
