//! The admittance matrix of a radial network factored bus block by bus
//! block, leaves first: eliminating a leaf bus touches only its parent's
//! block, so the factorisation has no fill and a solve costs a few small
//! dense products per bus.
//!
//! With `D_b` the (updated) diagonal block of bus `b`, `B_b` its coupling
//! to its parent `p` (`Y[b, p]`; `Y` is complex symmetric, so `Y[p, b] =
//! B_bᵀ`), eliminating `b` stores `D_b⁻¹` and `W_b = D_b⁻¹ B_b` and updates
//! `D_p ← D_p − B_bᵀ W_b`. A solve of `Y V = I` then runs leaves-up
//! (`I_p ← I_p − W_bᵀ I_b`), solves the source bus, and runs root-down
//! (`V_b = D_b⁻¹ I_b − W_b V_p`).

use super::elements::invert;
use super::C;

/// The factors, bus by bus in the network's (tree) order.
#[derive(Debug, Clone)]
pub(crate) struct TreeLu {
    /// Per bus: offset of its node block, its size, its parent's.
    first: Vec<usize>,
    size: Vec<usize>,
    parent: Vec<Option<usize>>,
    /// Per bus: `D⁻¹` (size²) and `W` (size × parent size), flattened.
    dinv: Vec<Vec<C>>,
    w: Vec<Vec<C>>,
}

impl TreeLu {
    pub(crate) fn empty() -> TreeLu {
        TreeLu {
            first: Vec::new(),
            size: Vec::new(),
            parent: Vec::new(),
            dinv: Vec::new(),
            w: Vec::new(),
        }
    }

    /// Factors `Y`, given as its `(u, v, y)` entries (duplicates add) over
    /// a tree of buses: each bus's first node, node count and parent, and
    /// the bus of every node. Fails with the bus whose block is singular.
    pub(crate) fn factor(
        first: Vec<usize>,
        size: Vec<usize>,
        parent: Vec<Option<usize>>,
        node_bus: &[usize],
        entries: Vec<(usize, usize, C)>,
    ) -> Result<TreeLu, usize> {
        let nb = size.len();
        let zero = C::new(0.0, 0.0);
        let mut d: Vec<Vec<C>> = size.iter().map(|&n| vec![zero; n * n]).collect();
        let mut bmat: Vec<Vec<C>> = (0..nb)
            .map(|b| vec![zero; size[b] * parent[b].map_or(0, |p| size[p])])
            .collect();
        for (u, v, y) in entries {
            let (bu, bv) = (node_bus[u], node_bus[v]);
            let (lu, lv) = (u - first[bu], v - first[bv]);
            if bu == bv {
                d[bu][lu * size[bu] + lv] += y;
            } else if parent[bu] == Some(bv) {
                bmat[bu][lu * size[bv] + lv] += y;
            }
            // The transposed entry (parent row, child column) is B's by
            // symmetry and is not stored twice.
        }
        let mut dinv: Vec<Vec<C>> = vec![Vec::new(); nb];
        let mut w: Vec<Vec<C>> = vec![Vec::new(); nb];
        for b in (0..nb).rev() {
            let n = size[b];
            let inv = if n == 0 {
                Vec::new()
            } else {
                invert(&d[b], n).ok_or(b)?
            };
            if let Some(p) = parent[b] {
                let np = size[p];
                // W = D⁻¹ B  (n × np)
                let mut wb = vec![zero; n * np];
                for i in 0..n {
                    for j in 0..np {
                        let mut s = zero;
                        for k in 0..n {
                            s += inv[i * n + k] * bmat[b][k * np + j];
                        }
                        wb[i * np + j] = s;
                    }
                }
                // D_p −= Bᵀ W
                for i in 0..np {
                    for j in 0..np {
                        let mut s = zero;
                        for k in 0..n {
                            s += bmat[b][k * np + i] * wb[k * np + j];
                        }
                        d[p][i * np + j] -= s;
                    }
                }
                w[b] = wb;
            }
            dinv[b] = inv;
        }
        Ok(TreeLu {
            first,
            size,
            parent,
            dinv,
            w,
        })
    }

    /// Solves `Y V = rhs` in place (`rhs` becomes `V`).
    pub(crate) fn solve(&self, x: &mut [C]) {
        let nb = self.size.len();
        let zero = C::new(0.0, 0.0);
        // Leaves up: I_p −= Wᵀ I_b.
        for b in (1..nb).rev() {
            let Some(p) = self.parent[b] else { continue };
            let (n, np) = (self.size[b], self.size[p]);
            let (fb, fp) = (self.first[b], self.first[p]);
            for j in 0..np {
                let mut s = zero;
                for k in 0..n {
                    s += self.w[b][k * np + j] * x[fb + k];
                }
                x[fp + j] -= s;
            }
        }
        // Every bus: y_b ← D_b⁻¹ y_b (the root's is its voltage).
        let mut tmp = [zero; 3];
        for b in 0..nb {
            let (n, f) = (self.size[b], self.first[b]);
            for (i, t) in tmp.iter_mut().enumerate().take(n) {
                let mut s = zero;
                for k in 0..n {
                    s += self.dinv[b][i * n + k] * x[f + k];
                }
                *t = s;
            }
            x[f..f + n].copy_from_slice(&tmp[..n]);
        }
        // Root down: V_b = D_b⁻¹ y_b − W_b V_p.
        for b in 1..nb {
            let Some(p) = self.parent[b] else { continue };
            let (n, np) = (self.size[b], self.size[p]);
            let (fb, fp) = (self.first[b], self.first[p]);
            for i in 0..n {
                let mut s = zero;
                for j in 0..np {
                    s += self.w[b][i * np + j] * x[fp + j];
                }
                x[fb + i] -= s;
            }
        }
    }
}
