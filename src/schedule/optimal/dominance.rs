//! Dominance between nodes at the same depth (after Vitus, Zhang, Abate, Hu
//! & Tomlin, "On efficient sensor scheduling for linear dynamical systems",
//! Automatica 2012), and the safe test `P_a ⪯ P_b` it needs.
//!
//! **Rule.** Two nodes `a`, `b` at depth `t` with covariances `P_a ⪯ P_b` and
//! costs so far `c_a ≤ c_b`: any completion `σ` of `b` applied to `a` gives,
//! slot by slot, a covariance `⪯` (monotonicity of the step in `P`, see
//! [`super::bounds`]) and so a slot cost `≤` (`W_k ⪰ 0`). Hence
//! `c_a + cost_σ(P_a) ≤ c_b + cost_σ(P_b)`: `b`'s subtree cannot hold a
//! schedule strictly better than `a`'s.
//!
//! **Ties, exactly as brute force breaks them.** Brute force returns the
//! lexicographically first of the floating-point minima. Removing `b` is safe
//! if `b`'s best completion is either strictly worse in floating point than
//! one of `a`'s, or ties with one that is lexicographically earlier. The search
//! prunes `b` only in two cases where that is guaranteed:
//! - `c_b − c_a > τ` (a relative margin, `1e-9` of the cost scale) and
//!   `P_a ⪯ P_b`: the exact-arithmetic gap is at least the margin, orders of
//!   magnitude above the rounding of a `K`-slot evaluation, so `a + σ`
//!   is strictly cheaper in floating point too;
//! - `P_a = P_b` bit for bit, `c_a ≤ c_b` and `a` lexicographically before `b`:
//!   the same completion from the same bits produces the same slot costs bit
//!   for bit, and adding them to `c_a ≤ c_b` keeps `≤` (rounding is monotone),
//!   so `a + σ` costs no more and comes first.
//!
//! Nothing is pruned when `a` is lexicographically later and only
//! marginally cheaper: that could change which of two equal-cost schedules
//! is returned.
//!
//! **Relative dominance.** Pairwise `⪯` is brittle: two nodes that differ by
//! `1e-8` in one state's variance and much more in the cost do not compare.
//! The step preserves a *relative* order: `P_a ⪯ (1+β) P_b` ⇒ `f_S(P_a) ⪯
//! (1+β) f_S(P_b)`, because `A(1+β)PAᵀ + Q ⪯ (1+β)(APAᵀ + Q)` (`Q ⪰ 0`) and the
//! update satisfies `g((1+β)M) = (1+β) g_{R/(1+β)}(M) ⪯ (1+β) g_R(M)` (less
//! noise, more information). So every completion costs at most `(1+β)` times
//! as much from `a` as from `b`, and `V(P_a) ≤ (1+β) V(P_b)` for the optimal
//! remaining cost `V`. Let `U = incumbent + τ − c_b`. Either `V(P_b) > U` —
//! then `b`'s subtree loses to the incumbent by more than `τ` and may go — or
//! `c_a + V(P_a) ≤ c_a + V(P_b) + βU`, strictly below `c_b + V(P_b) − τ` when
//! `c_b − c_a > βU + τ`. The filter therefore certifies `P_a ⪯ (1+β)P_b` with
//! the largest `β = (c_b − c_a − τ)/U` the cost gap allows (`β = 0` without an
//! incumbent), which reduces to the plain rule when `β = 0`.

/// Whether `P_a ⪯ s·P_b` holds with certainty for the stored values
/// (column-major `n × n`, symmetric, `s ≥ 1`): returns `false` whenever in
/// doubt.
///
/// Test: `D = s·P_b − P_a`. Rows that are exactly zero in `D` — `P_a` and
/// `P_b` agree bit for bit there and `s = 1` (an exact float subtraction), or
/// both are `0.0` — are dropped: that keeps the test exact for covariances
/// that share a block, as decoupled states do. The rest must pass a Cholesky
/// factorisation of `D' − δ I` with `δ = 1e-10 · s · max|P_b|`: success
/// proves `D' ⪰ δ I − E` where `E`, the rounding of forming `D'` and of the
/// factorisation (`O(n³ ε ‖P‖)`), is far below `δ`, so `D ⪰ 0` in exact
/// arithmetic. A `D` that is PSD but singular on the kept rows, or positive by
/// less than `δ`, is not declared dominated: the test errs on the side of not
/// pruning.
pub fn preceq_scaled(p_a: &[f64], p_b: &[f64], s: f64, n: usize, scratch: &mut Vec<f64>) -> bool {
    // Necessary: the diagonal of D is nonnegative.
    for i in 0..n {
        if p_a[i * n + i] > s * p_b[i * n + i] {
            return false;
        }
    }
    let mut idx = [0usize; 64];
    let mut big: Vec<usize> = Vec::new();
    let mut m = 0usize;
    let mut scale = 0.0f64;
    for i in 0..n {
        let zero_row = (0..n).all(|j| {
            let (a, b) = (p_a[j * n + i], p_b[j * n + i]);
            a == b && (s == 1.0 || b == 0.0)
        });
        if !zero_row {
            if n <= 64 {
                idx[m] = i;
            } else {
                big.push(i);
            }
            m += 1;
        }
        for j in 0..n {
            scale = scale.max(p_b[j * n + i].abs());
        }
    }
    if m == 0 {
        return true;
    }
    let idx: &[usize] = if n <= 64 { &idx[..m] } else { &big };
    let delta = 1e-10 * s * scale;
    scratch.clear();
    scratch.resize(m * m, 0.0);
    let l = scratch;
    // Lower Cholesky factor of D' − δI, row-major in l.
    for r in 0..m {
        for c in 0..=r {
            let (ir, ic) = (idx[r], idx[c]);
            let mut v = s * p_b[ic * n + ir] - p_a[ic * n + ir];
            if r == c {
                v -= delta;
            }
            for k in 0..c {
                v -= l[r * m + k] * l[c * m + k];
            }
            if r == c {
                if v <= 0.0 || !v.is_finite() {
                    return false;
                }
                l[r * m + r] = v.sqrt();
            } else {
                l[r * m + c] = v / l[c * m + c];
            }
        }
    }
    true
}

/// `P_a ⪯ P_b` with certainty (see [`preceq_scaled`]).
pub fn preceq(p_a: &[f64], p_b: &[f64], n: usize, scratch: &mut Vec<f64>) -> bool {
    preceq_scaled(p_a, p_b, 1.0, n, scratch)
}

/// One node as the dominance filter sees it.
#[derive(Clone, Copy, Debug)]
pub struct Candidate<'a> {
    /// Covariance after the node's slots.
    pub cov: &'a [f64],
    /// Cost so far.
    pub cost: f64,
}

/// The largest `β` the cost gap allows in the relative rule:
/// `(c_b − c_a − τ) / (cap − c_b)`, where `cap = incumbent + τ`; `None` when
/// the gap is not positive. Infinite when `b` cannot beat the incumbent.
pub fn beta_allowed(c_a: f64, c_b: f64, tau: f64, cap: f64) -> Option<f64> {
    let gap = c_b - c_a - tau;
    if gap <= 0.0 {
        return None;
    }
    let u = cap - c_b;
    if u <= 0.0 {
        return Some(f64::INFINITY);
    }
    if u.is_infinite() {
        return Some(0.0);
    }
    Some(gap / u)
}

/// Whether `a` (at lexicographic position `ia`) makes `b` (at `ib`) safe to
/// drop, by the rules in the module doc. `tau` is the absolute cost margin,
/// `cap` the incumbent's cost plus `tau` (infinite without an incumbent).
#[allow(clippy::too_many_arguments)]
pub fn dominates(
    a: Candidate<'_>,
    ia: usize,
    b: Candidate<'_>,
    ib: usize,
    n: usize,
    tau: f64,
    cap: f64,
    scratch: &mut Vec<f64>,
) -> bool {
    if let Some(beta) = beta_allowed(a.cost, b.cost, tau, cap) {
        if beta.is_infinite() {
            // b's subtree cannot reach the incumbent: dropping it is safe.
            return true;
        }
        if preceq_scaled(a.cov, b.cov, 1.0 + beta, n, scratch) {
            return true;
        }
    }
    a.cost <= b.cost && ia < ib && a.cov == b.cov
}

/// Removes dominated nodes from one level: returns a keep-mask. Nodes are
/// visited in increasing cost (ties by position), each checked against the
/// nodes already kept — enough, because a node dominated by a dropped node
/// is (up to the test's tolerance) dominated by whatever dropped that one,
/// and missing a prune is never wrong. A grid on the diagonal restricts the
/// candidates: `P_a ⪯ s P_b` needs `diag P_a ≤ s diag P_b`. `cap` is the
/// incumbent's cost plus `tau` (infinite without one). Past `deadline` the
/// remaining nodes are kept unchecked (keeping a node is always safe).
pub fn filter(
    covs: &[f64],
    costs: &[f64],
    n: usize,
    tau: f64,
    cap: f64,
    deadline: Option<std::time::Instant>,
) -> Vec<bool> {
    let count = costs.len();
    let nn = n * n;
    let mut order: Vec<usize> = (0..count).collect();
    order.sort_by(|&x, &y| costs[x].total_cmp(&costs[y]).then(x.cmp(&y)));
    let c_min = order.first().map_or(0.0, |&x| costs[x]);
    let mut keep = vec![false; count];
    let mut index = DiagIndex::new(covs, n, count);
    let mut scratch = Vec::new();
    let mut out_of_time = false;
    for (visited, &b) in order.iter().enumerate() {
        if !out_of_time && visited % 64 == 0 {
            out_of_time = deadline.is_some_and(|d| std::time::Instant::now() > d);
        }
        if out_of_time {
            keep[b] = true;
            continue;
        }
        let cb = Candidate {
            cov: &covs[b * nn..(b + 1) * nn],
            cost: costs[b],
        };
        // The largest scale any kept node could be allowed against b.
        let s_max = match beta_allowed(c_min, costs[b], tau, cap) {
            Some(beta) if beta.is_infinite() => {
                // b cannot beat the incumbent: cut without a witness.
                continue;
            }
            Some(beta) => 1.0 + beta,
            None => 1.0,
        };
        let dominated = index.any_below(b, s_max, |a| {
            let ca = Candidate {
                cov: &covs[a * nn..(a + 1) * nn],
                cost: costs[a],
            };
            dominates(ca, a, cb, b, n, tau, cap, &mut scratch)
        });
        if !dominated {
            keep[b] = true;
            index.insert(b);
        }
    }
    keep
}

/// Buckets of kept nodes by the first two diagonal entries of their
/// covariance (quantiles of the level), so a query visits only buckets that
/// can hold a node with a small enough diagonal.
struct DiagIndex<'a> {
    covs: &'a [f64],
    n: usize,
    /// Bucket edges per axis (ascending); bucket `i` holds values `< edges[i]`.
    edges: [Vec<f64>; 2],
    buckets: Vec<Vec<u32>>,
    dims: usize,
}

impl<'a> DiagIndex<'a> {
    fn new(covs: &'a [f64], n: usize, count: usize) -> Self {
        let dims = n.min(2);
        let per_axis = if dims == 0 {
            1
        } else {
            ((count as f64).powf(1.0 / (2.0 * dims as f64)).ceil() as usize).clamp(1, 64)
        };
        let nn = n * n;
        let mut edges: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        for (axis, e) in edges.iter_mut().enumerate().take(dims) {
            let mut v: Vec<f64> = (0..count).map(|x| covs[x * nn + axis * n + axis]).collect();
            v.sort_by(f64::total_cmp);
            for q in 1..per_axis {
                let val = v[q * count / per_axis];
                if e.last().is_none_or(|&l| val > l) {
                    e.push(val);
                }
            }
        }
        let size = (0..dims)
            .map(|a| edges[a].len() + 1)
            .product::<usize>()
            .max(1);
        DiagIndex {
            covs,
            n,
            edges,
            buckets: vec![Vec::new(); size],
            dims,
        }
    }

    fn coord_of_value(&self, axis: usize, v: f64) -> usize {
        self.edges[axis].partition_point(|&e| e <= v)
    }

    fn diag(&self, x: usize, axis: usize) -> f64 {
        let n = self.n;
        self.covs[x * n * n + axis * n + axis]
    }

    fn insert(&mut self, x: usize) {
        let b = match self.dims {
            0 => 0,
            1 => self.coord_of_value(0, self.diag(x, 0)),
            _ => {
                self.coord_of_value(0, self.diag(x, 0)) * (self.edges[1].len() + 1)
                    + self.coord_of_value(1, self.diag(x, 1))
            }
        };
        self.buckets[b].push(x as u32);
    }

    /// Whether `test` holds for some kept node whose diagonal is at most
    /// `s` times `b`'s.
    fn any_below(&self, b: usize, s: f64, mut test: impl FnMut(usize) -> bool) -> bool {
        let n = self.n;
        let nn = n * n;
        let db = &self.covs[b * nn..(b + 1) * nn];
        let diag_le = |a: usize| {
            let da = &self.covs[a * nn..(a + 1) * nn];
            (0..n).all(|i| da[i * n + i] <= s * db[i * n + i])
        };
        let mut visit = |bucket: usize| {
            self.buckets[bucket]
                .iter()
                .any(|&a| diag_le(a as usize) && test(a as usize))
        };
        match self.dims {
            0 => visit(0),
            1 => (0..=self.coord_of_value(0, s * self.diag(b, 0))).any(visit),
            _ => {
                let w = self.edges[1].len() + 1;
                let c0 = self.coord_of_value(0, s * self.diag(b, 0));
                let c1 = self.coord_of_value(1, s * self.diag(b, 1));
                (0..=c0).any(|i| (0..=c1).any(|j| visit(i * w + j)))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diag(v: &[f64]) -> Vec<f64> {
        let n = v.len();
        let mut m = vec![0.0; n * n];
        for (i, x) in v.iter().enumerate() {
            m[i * n + i] = *x;
        }
        m
    }

    #[test]
    fn beta_allowed_follows_the_margin_rule() {
        assert_eq!(beta_allowed(1.0, 1.0, 1e-9, 10.0), None);
        assert_eq!(beta_allowed(1.0, 2.0, 0.0, f64::INFINITY), Some(0.0));
        assert_eq!(beta_allowed(1.0, 2.0, 0.0, 2.0), Some(f64::INFINITY));
        assert_eq!(beta_allowed(1.0, 2.0, 0.0, 6.0), Some(0.25));
    }

    /// The grid index must find exactly what a scan of every kept node finds.
    #[test]
    fn the_diagonal_index_agrees_with_a_full_scan() {
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64)
        };
        let n = 3;
        let count = 400;
        let mut covs = Vec::new();
        let mut costs = Vec::new();
        for _ in 0..count {
            covs.extend(diag(&[1.0 + next(), 1.0 + next(), 1.0 + next()]));
            costs.push(next());
        }
        let tau = 1e-9;
        let keep = filter(&covs, &costs, n, tau, f64::INFINITY, None);
        // Reference: the same greedy order, checking against every kept node.
        let mut order: Vec<usize> = (0..count).collect();
        order.sort_by(|&x, &y| costs[x].total_cmp(&costs[y]).then(x.cmp(&y)));
        let mut kept: Vec<usize> = Vec::new();
        let mut s = Vec::new();
        let mut reference = vec![false; count];
        for &b in &order {
            let cb = Candidate {
                cov: &covs[b * 9..(b + 1) * 9],
                cost: costs[b],
            };
            let dominated = kept.iter().any(|&a| {
                let ca = Candidate {
                    cov: &covs[a * 9..(a + 1) * 9],
                    cost: costs[a],
                };
                dominates(ca, a, cb, b, n, tau, f64::INFINITY, &mut s)
            });
            if !dominated {
                reference[b] = true;
                kept.push(b);
            }
        }
        assert_eq!(keep, reference);
        assert!(
            keep.iter().filter(|&&k| !k).count() > 100,
            "the case exercises pruning"
        );
    }
}
