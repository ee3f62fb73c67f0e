//! The relaxation of a tail of the horizon from a node of the schedule tree:
//! the relaxation-based node bounds of the branch and bound
//! (`crate::schedule::optimal`), built on the first-order method of
//! [`super::first_order`].
//!
//! A node at depth `t` fixes slots `1..t`; its covariance is `P_t`. The
//! remaining cost of a completion `σ` is the first-order objective `F(σ, J)`
//! of slots `t+1..K` with the prior information `J = (A P_t Aᵀ + Q)⁻¹`
//! (Claim 3 of [`super::first_order`], with `P_start = P_t`). Three bounds
//! come out of one (possibly unfinished) solve at a node:
//!
//! 1. **The node's bound** `LB(π)`, the Frank–Wolfe bound at the best iterate
//!    ([`TailSolve::bound`]), valid at every iterate — so a solve may stop as
//!    soon as it exceeds the incumbent ([`Stop::bound_above`]) or as soon as
//!    the relaxed value is below it and it never will ([`Stop::value_below`]).
//!
//! 2. **A cut valid for every node of the same depth** ([`TailCut`]).
//!    `F(π, J)` is *jointly* convex in `(π, J)` on `π ≥ 0`, `J ≻ 0`: in the
//!    SDP of `super::sdp`, `J` enters only the first slot's cone
//!    `J + S_1 − X_1 ⪰ 0`, linearly, so the feasible set is convex in
//!    `(π, J, X, T)` and the partial minimum over `(X, T)` — which is `F` by
//!    Claim 1, for every `J ≻ 0` — is convex in `(π, J)`. Its gradient in `J`
//!    is `−Z` with `Z = P_1 Λ_1 P_1` (differentiate `P_1 = (J + S_1)⁻¹`; the
//!    same adjoint term as `∂F/∂π_{i,1}`). So for the iterate `π` of a solve
//!    at `J_0`, every admissible `σ` and every `J ≻ 0`,
//!    `F(σ, J) ≥ F(π, J_0) + min_{v∈Π} ∇_πFᵀ(v − π) − ⟨Z, J − J_0⟩ = c − ⟨Z, J⟩`
//!    with `c = LB_raw + ⟨Z, J_0⟩`: at another node of depth `t` one inner
//!    product with its own `J` bounds its remaining cost. The relaxation's
//!    value is convex in `J`, so the cut is its tangent plane; several cuts
//!    (from several solves at that depth) are combined by their maximum.
//!
//! 3. **A linear bound for every descendant** ([`TailSolve::descendant_bound`]).
//!    A descendant fixes some further slots `k` to selections `S_k`; its
//!    completions are the `σ ∈ Π` with `σ_k = 1_{S_k}` there, so by the same
//!    convexity inequality at the node's own `J_0`,
//!    `F(σ, J_0) ≥ F(π) + Σ_{free k} min_v g_kᵀ(v − π_k) + Σ_{fixed k} g_kᵀ(1_{S_k} − π_k)
//!    = LB_raw + Σ_{fixed k} r_k(S_k)`, with the reduced cost
//!    `r_k(S) = Σ_{i∈S} g_{k,i} − min_v g_kᵀv ≥ 0`. The running sum along a
//!    path costs one addition per slot. This bounds the remaining cost *from
//!    the node* (the slots fixed below it included), so a descendant's total
//!    is at least `cost(node) + LB_raw + Σ r − margin`.
//!
//! Floating point, as in [`super::first_order`]: every bound subtracts
//! `FO_REL_MARGIN` times the sum of the absolute values of its terms; the
//! linear bound uses `|F| + Σ_i |g_i| (1 + π_i)`, which is at least
//! `|F| + Σ_i |g_i||v_i − π_i|` for every `v ∈ [0, 1]`.
//!
//! The objective here is a covariance objective (trace, weighted, per-slot);
//! for the lqg objective the search hands in its bounding problem and state
//! ([`crate::model::problem::Problem::bounding_problem`]).

use super::solvers::first_order::{self, CutData, Stop, WeightProblem, FO_REL_MARGIN};
use super::spec::{RelaxSpec, SolveSettings, Weight};
use super::RelaxError;
use crate::model::kalman::CovWorkspace;
use crate::model::problem::Problem;
use nalgebra::DMatrix;
use std::time::Instant;

/// A lower bound on the remaining cost of **every** node at one depth `t`,
/// affine in the node's prior information `J = (A P_t Aᵀ + Q)⁻¹`:
/// `c − ⟨Z, J⟩`, minus a rounding margin (bound 2 of the module doc).
#[derive(Clone, Debug)]
pub struct TailCut {
    /// The depth `t` (the first relaxed slot, 0-based).
    pub first_slot: usize,
    data: CutData,
}

impl TailCut {
    /// The bound at prior information `j` (from [`TailRelaxation::information`]).
    pub fn at(&self, j: &DMatrix<f64>) -> f64 {
        let zj = crate::relax::svec::dot(&self.data.z, j);
        self.data.constant - zj - FO_REL_MARGIN * (self.data.abs + zj.abs())
    }

    /// [`TailCut::at`] for `j` stored column-major in a slice.
    pub fn at_slice(&self, j: &[f64]) -> f64 {
        let zj: f64 = self
            .data
            .z
            .as_slice()
            .iter()
            .zip(j)
            .map(|(a, b)| a * b)
            .sum();
        self.data.constant - zj - FO_REL_MARGIN * (self.data.abs + zj.abs())
    }

    /// A cut that is zero everywhere (the remaining cost is `≥ 0`).
    fn zero(first_slot: usize, n: usize) -> TailCut {
        TailCut {
            first_slot,
            data: CutData {
                constant: 0.0,
                abs: 0.0,
                z: DMatrix::zeros(n, n),
            },
        }
    }
}

/// One solve of a tail from one node's covariance.
#[derive(Clone, Debug)]
pub struct TailSolve {
    /// Lower bound on the remaining cost of every completion of the node.
    pub bound: f64,
    /// The best relaxed value seen (`≥` the relaxation's optimum).
    pub value: f64,
    /// The cut from the iterate that gave `bound`: valid for every node at
    /// this depth, about `bound` at this node.
    pub cut: TailCut,
    /// Weights of the best iterate, `weights[i][j]` for sensor `i` at slot
    /// `first_slot + j` (to warm-start a child's solve).
    pub weights: Vec<Vec<f64>>,
    /// `LB_raw − margin` of the linear bound (bound 3 of the module doc).
    pub lin_base: f64,
    /// `reduced[j][c]`: the reduced cost `r` of choice `c` (index into
    /// `Problem::choices`) at slot `first_slot + j`, `≥ 0`.
    pub reduced: Vec<Vec<f64>>,
    /// Iterations run.
    pub iterations: u32,
    /// Why it stopped: `Converged`, `IterationLimit`, `TimeLimit`,
    /// `BoundAbove` or `ValueBelow` (see [`Stop`]).
    pub status: &'static str,
}

impl TailSolve {
    /// The linear bound on the remaining cost from the node (its own slots
    /// `first_slot..`) of every completion that starts with `choices`
    /// (indices into `Problem::choices`, one per slot from `first_slot`).
    pub fn descendant_bound(&self, choices: &[usize]) -> f64 {
        self.lin_base
            + choices
                .iter()
                .enumerate()
                .map(|(j, &c)| self.reduced.get(j).map_or(0.0, |r| r[c]))
                .sum::<f64>()
    }
}

/// The relaxation of slots `t..K` with every available weight free, set up
/// once per depth and solved from any node's covariance.
#[derive(Clone, Debug)]
pub struct TailRelaxation {
    first_slot: usize,
    wp: Option<WeightProblem>,
    weights: Vec<Vec<Weight>>,
    a: DMatrix<f64>,
    q: DMatrix<f64>,
}

impl TailRelaxation {
    /// Slots `first_slot..K` of `problem` (a covariance objective: trace,
    /// weighted or per-slot). `first_slot = K` is allowed: nothing remains.
    pub fn new(problem: &Problem, first_slot: usize) -> Result<TailRelaxation, RelaxError> {
        let n = problem.n();
        let a = problem.model.a.clone();
        let horizon = problem.horizon();
        let q = problem
            .q_at(first_slot.min(horizon.saturating_sub(1)))
            .clone();
        if first_slot >= horizon {
            return Ok(TailRelaxation {
                first_slot,
                wp: None,
                weights: Vec::new(),
                a,
                q,
            });
        }
        let spec = RelaxSpec::tail(problem, first_slot, DMatrix::identity(n, n));
        let (wp, weights) = WeightProblem::new(problem, &spec)?;
        Ok(TailRelaxation {
            first_slot,
            wp: Some(wp),
            weights,
            a,
            q,
        })
    }

    /// The first relaxed slot.
    pub fn first_slot(&self) -> usize {
        self.first_slot
    }

    /// The prior information `J = (A P Aᵀ + Q)⁻¹` of a node with covariance
    /// `p` (column-major `n × n`), formed exactly as the relaxation forms it.
    pub fn information(&self, p: &[f64]) -> Result<DMatrix<f64>, RelaxError> {
        let n = self.a.nrows();
        let pm = DMatrix::from_column_slice(n, n, &p[..n * n]);
        let prior = first_order::prior_of(&self.a, &self.q, &pm);
        first_order::spd_inverse(&prior, "the prediction A P Aᵀ + Q", self.first_slot).map_err(
            |what| RelaxError::FirstOrder {
                what,
                iterations: 0,
            },
        )
    }

    /// [`TailRelaxation::information`] into `out` (`n²`, column-major)
    /// without allocating: the prediction by the covariance kernel of the
    /// search's own steps, inverted by Cholesky. `false` when the prediction
    /// is not positive definite in floating point (no cut is used then).
    /// The cut is valid at any `J ≻ 0`; the two ways of forming it differ by
    /// rounding, which the cut's relative margin covers.
    pub fn information_into(&self, ws: &mut CovWorkspace, p: &[f64], out: &mut [f64]) -> bool {
        let n = self.a.nrows();
        ws.predict(&self.a, &self.q, &p[..n * n], out);
        spd_inverse_in_place(out, n)
    }

    /// Solves the tail from covariance `p`, warm-started near `warm` (see
    /// [`TailSolve::weights`]; uniform weights without one).
    pub fn solve(
        &self,
        problem: &Problem,
        p: &[f64],
        warm: Option<&[Vec<f64>]>,
        settings: &SolveSettings,
        stop: Stop,
    ) -> Result<TailSolve, RelaxError> {
        let n = self.a.nrows();
        let Some(wp) = &self.wp else {
            return Ok(TailSolve {
                bound: 0.0,
                value: 0.0,
                cut: TailCut::zero(self.first_slot, n),
                weights: Vec::new(),
                lin_base: 0.0,
                reduced: Vec::new(),
                iterations: 0,
                status: "Converged",
            });
        };
        let start = Instant::now();
        let info = self.information(p)?;
        let x = match warm {
            Some(w) => wp.start_near(w),
            None => wp.start(),
        };
        let run = wp.run(x, settings, stop, None, start, Some(&info))?;
        let weights = wp.expanded_weights(problem, &self.weights, &run.best_x);
        let cut = if run.cut.constant.is_finite() {
            TailCut {
                first_slot: self.first_slot,
                data: run.cut,
            }
        } else {
            TailCut::zero(self.first_slot, n)
        };
        // Reduced costs of every choice at every relaxed slot, from the
        // gradient of the bound's iterate.
        let lin = &run.lin;
        let mut reduced = Vec::with_capacity(wp.slots.len());
        let mut abs = lin.f.abs();
        let mut raw = lin.f;
        let complete = lin.x.len() == wp.vars() && lin.g.len() == wp.vars();
        for (j, slot) in wp.slots.iter().enumerate() {
            let k = self.first_slot + j;
            if !complete {
                reduced.push(vec![0.0; problem.choices(k).len()]);
                continue;
            }
            let g_of = |i: usize| {
                slot.free
                    .iter()
                    .position(|f| f.0 == i)
                    .map_or(0.0, |t| lin.g[slot.off + t])
            };
            // The slot's linear minimum over Π: every free weight at `lo`,
            // the rest of the sum to the smallest gradients first.
            let mut gs: Vec<(f64, f64, f64, f64)> = slot
                .free
                .iter()
                .enumerate()
                .map(|(t, &(_, lo, hi))| (lin.g[slot.off + t], lo, hi, lin.x[slot.off + t]))
                .collect();
            gs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut left = slot.rem - gs.iter().map(|v| v.1).sum::<f64>();
            let mut vmin = 0.0;
            for &(g, lo, hi, x) in &gs {
                let add = (hi - lo).min(left.max(0.0));
                left -= add;
                vmin += g * (lo + add);
                raw -= g * x;
                abs += g.abs() * (1.0 + x.abs());
            }
            raw += vmin;
            // r ≥ 0 in exact arithmetic (every selection is a point of Π);
            // clipping rounding below 0 is covered by the margin (Σ|g|).
            reduced.push(
                problem
                    .choices(k)
                    .iter()
                    .map(|sel| (sel.iter().map(|&i| g_of(i)).sum::<f64>() - vmin).max(0.0))
                    .collect(),
            );
        }
        let lin_base = if complete && raw.is_finite() {
            raw - FO_REL_MARGIN * abs
        } else {
            f64::NEG_INFINITY
        };
        Ok(TailSolve {
            bound: run.bound,
            value: run.best_f,
            cut,
            weights,
            lin_base,
            reduced,
            iterations: run.iterations,
            status: run.status,
        })
    }
}

/// `m ← m⁻¹` for a symmetric positive definite `m` (column-major `n × n`),
/// by the Cholesky factor `L` (`m = L Lᵀ`, then `m⁻¹ = L⁻ᵀ L⁻¹`), in place
/// and without allocating; `false` if a pivot is not positive.
///
/// Every sum runs in increasing index order from the same start as the
/// entry-by-entry formulas (kept in the tests as the reference, which this
/// matches bit for bit), but the factor and the triangular inverse run as
/// `axpy`s down contiguous columns and the product as four independent dot
/// products at a time: a search inverts a prediction at every node it cuts
/// with a tail relaxation, and one chain of dependent additions per entry
/// made this a tenth of ieee33's branch and bound.
fn spd_inverse_in_place(m: &mut [f64], n: usize) -> bool {
    let m = &mut m[..n * n];
    // Lower factor in the lower triangle (column-major: (r, c) at c*n + r):
    // L_cc = √(m_cc − Σ_k L_ck²), L_rc = (m_rc − Σ_k L_rk L_ck) / L_cc, k < c.
    for c in 0..n {
        let (done, rest) = m.split_at_mut(c * n);
        let (upper, below) = rest[..n].split_at_mut(c + 1);
        let mut d = upper[c];
        for prev in done.chunks_exact(n) {
            d -= prev[c] * prev[c];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        upper[c] = d;
        for prev in done.chunks_exact(n) {
            let l_ck = prev[c];
            for (v, &l_rk) in below.iter_mut().zip(&prev[c + 1..]) {
                *v -= l_rk * l_ck;
            }
        }
        for v in below.iter_mut() {
            *v /= d;
        }
    }
    // X = L⁻¹ in place (lower triangle), column by column, by forward
    // substitution: X_cc = 1 / L_cc, X_rc = (0 − Σ_{c ≤ k < r} L_rk X_kc) / L_rr.
    // Row r's sum is complete when k reaches r, so X_rc is finished there
    // and its terms go down the rows below it.
    for c in 0..n {
        let (head, later) = m.split_at_mut((c + 1) * n);
        let col = &mut head[c * n..];
        let x_cc = 1.0 / col[c];
        col[c] = x_cc;
        for v in col[c + 1..].iter_mut() {
            *v = 0.0 - *v * x_cc;
        }
        for (k, l_k) in later.chunks_exact(n).enumerate() {
            let k = k + c + 1;
            let (finished, pending) = col.split_at_mut(k + 1);
            let x_kc = finished[k] / l_k[k];
            finished[k] = x_kc;
            for (v, &l_rk) in pending.iter_mut().zip(&l_k[k + 1..]) {
                *v -= l_rk * x_kc;
            }
        }
    }
    // m⁻¹ = Xᵀ X: entry (r, c), r ≥ c, is Σ_{k ≥ r} X_kr X_kc, into the upper
    // triangle (row c, column r), which no later r reads (they read rows
    // ≥ r of each column); the diagonal, which column r's own products
    // read, is written last. Mirrored below.
    for r in 0..n {
        let (head, rest) = m.split_at_mut(r * n);
        let (upper, lower) = rest[..n].split_at_mut(r);
        let x_r = &*lower;
        let mut dst = upper.chunks_exact_mut(4);
        let mut cols = head.chunks_exact(4 * n);
        for (d4, c4) in (&mut dst).zip(&mut cols) {
            let (c0, c123) = c4.split_at(n);
            let (c1, c23) = c123.split_at(n);
            let (c2, c3) = c23.split_at(n);
            let mut v = [0.0f64; 4];
            let tails = c0[r..]
                .iter()
                .zip(&c1[r..])
                .zip(c2[r..].iter().zip(&c3[r..]));
            for (&x, ((&y0, &y1), (&y2, &y3))) in x_r.iter().zip(tails) {
                v[0] += x * y0;
                v[1] += x * y1;
                v[2] += x * y2;
                v[3] += x * y3;
            }
            d4.copy_from_slice(&v);
        }
        let rest_cols = cols.remainder().chunks_exact(n);
        for (d, col) in dst.into_remainder().iter_mut().zip(rest_cols) {
            *d = dot_from_zero(x_r, &col[r..]);
        }
        let diagonal = dot_from_zero(x_r, x_r);
        lower[0] = diagonal;
    }
    for c in 0..n {
        let (head, later) = m.split_at_mut((c + 1) * n);
        for (x, col) in head[c * n + c + 1..].iter_mut().zip(later.chunks_exact(n)) {
            *x = col[c];
        }
    }
    true
}

/// `0.0 + Σ_k a_k b_k` in increasing `k`.
#[inline(always)]
fn dot_from_zero(a: &[f64], b: &[f64]) -> f64 {
    let mut v = 0.0;
    for (x, y) in a.iter().zip(b) {
        v += x * y;
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_in_place_inverse_matches_nalgebra() {
        let n = 4;
        let b = DMatrix::from_fn(n, n, |r, c| ((r * 7 + c * 3) % 5) as f64 - 1.5);
        let m = &b * b.transpose() + DMatrix::identity(n, n) * 0.7;
        let mut v = m.as_slice().to_vec();
        assert!(spd_inverse_in_place(&mut v, n));
        let inv = m.clone().cholesky().expect("spd").inverse();
        for (x, y) in v.iter().zip(inv.iter()) {
            assert!((x - y).abs() < 1e-12 * (1.0 + y.abs()), "{x} vs {y}");
        }
        let mut bad = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!spd_inverse_in_place(&mut bad, 2));
    }

    /// The inverse as first written, one entry at a time: the reference
    /// [`spd_inverse_in_place`] is checked against bit for bit.
    fn entrywise_inverse(m: &mut [f64], n: usize) -> bool {
        // Lower factor in the lower triangle (column-major: (r, c) at c*n + r).
        for c in 0..n {
            let mut d = m[c * n + c];
            for k in 0..c {
                d -= m[k * n + c] * m[k * n + c];
            }
            if d <= 0.0 || !d.is_finite() {
                return false;
            }
            let d = d.sqrt();
            m[c * n + c] = d;
            for r in c + 1..n {
                let mut v = m[c * n + r];
                for k in 0..c {
                    v -= m[k * n + r] * m[k * n + c];
                }
                m[c * n + r] = v / d;
            }
        }
        // L⁻¹ in place (lower triangle), column by column.
        for c in 0..n {
            m[c * n + c] = 1.0 / m[c * n + c];
            for r in c + 1..n {
                let mut v = 0.0;
                for k in c..r {
                    v -= m[k * n + r] * m[c * n + k];
                }
                m[c * n + r] = v / m[r * n + r];
            }
        }
        // m⁻¹ = L⁻ᵀ L⁻¹: entry (r, c), r ≥ c, is Σ_{k ≥ r} L⁻¹[k, r] L⁻¹[k, c].
        for c in 0..n {
            for r in c..n {
                let mut v = 0.0;
                for k in r..n {
                    v += m[r * n + k] * m[c * n + k];
                }
                // Into the upper triangle (row c, column r), which is never read
                // here; the one lower entry it shares, the diagonal, is read by
                // no later (r, c) pair. Mirrored below.
                m[r * n + c] = v;
            }
        }
        for c in 0..n {
            for r in c + 1..n {
                m[c * n + r] = m[r * n + c];
            }
        }
        true
    }

    #[test]
    fn the_in_place_inverse_is_the_entrywise_one_bit_for_bit() {
        for n in (1..=12).chain([17, 32, 41]) {
            let b = DMatrix::from_fn(n, n, |r, c| (((r * 7 + c * 3 + n) % 11) as f64 - 5.0) / 3.0);
            let m = &b * b.transpose() + DMatrix::identity(n, n) * 0.3;
            let (mut fast, mut slow) = (m.as_slice().to_vec(), m.as_slice().to_vec());
            assert!(spd_inverse_in_place(&mut fast, n));
            assert!(entrywise_inverse(&mut slow, n));
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fast), bits(&slow), "n = {n}");
        }
    }
}
