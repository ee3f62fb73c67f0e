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
    if n <= SMALL {
        return preceq_small(p_a, p_b, s, n);
    }
    let mut idx = [0usize; 64];
    let mut big: Vec<usize> = Vec::new();
    let mut m = 0usize;
    let scale = nonzero_rows(p_a, p_b, s, n, |i| {
        if n <= 64 {
            idx[m] = i;
        } else {
            big.push(i);
        }
        m += 1;
    });
    if m == 0 {
        return true;
    }
    let idx: &mut [usize] = if n <= 64 { &mut idx[..m] } else { &mut big };
    let delta = 1e-10 * s * scale;
    let d_at = |r: usize, c: usize| s * p_b[c * n + r] - p_a[c * n + r];
    // The factorisation fails at the first leading minor that is not
    // positive, so the rows with the least relative slack go first: most
    // failures then cost a few rows instead of m³/6.
    if m > 2 {
        idx.sort_by(|&x, &y| {
            let rx = (d_at(x, x) - delta) / (s * p_b[x * n + x]).abs().max(f64::MIN_POSITIVE);
            let ry = (d_at(y, y) - delta) / (s * p_b[y * n + y]).abs().max(f64::MIN_POSITIVE);
            rx.total_cmp(&ry).then(x.cmp(&y))
        });
        // Necessary too: every 2 × 2 principal minor is positive. Checking
        // them costs m² and rejects most non-dominated pairs before any
        // factorisation.
        for r in 1..m {
            let dr = d_at(idx[r], idx[r]) - delta;
            for c in 0..r {
                let off = d_at(idx[r], idx[c]);
                if off * off >= dr * (d_at(idx[c], idx[c]) - delta) {
                    return false;
                }
            }
        }
    }
    scratch.clear();
    scratch.resize(m * m, 0.0);
    cholesky_passes(m, |r, c| d_at(idx[r], idx[c]), delta, scratch)
}

/// Calls `keep` with each row `i` of `D = s P_b − P_a` that is not exactly
/// zero (see [`preceq_scaled`]: `P_a` and `P_b` agree bit for bit there and
/// `s = 1`, or both are `0.0`), in order, and returns `max |P_b|`.
#[inline(always)]
fn nonzero_rows(p_a: &[f64], p_b: &[f64], s: f64, n: usize, mut keep: impl FnMut(usize)) -> f64 {
    let mut scale = 0.0f64;
    for i in 0..n {
        let mut zero_row = true;
        for j in 0..n {
            let (a, b) = (p_a[j * n + i], p_b[j * n + i]);
            zero_row &= a == b && (s == 1.0 || b == 0.0);
            scale = scale.max(b.abs());
        }
        if !zero_row {
            keep(i);
        }
    }
    scale
}

/// Whether the Cholesky factorisation of `D' − δI` succeeds, `D'` the
/// symmetric `m × m` matrix whose entry `(r, c)`, `r ≥ c`, is `d(r, c)`;
/// `l` (at least `m²`) receives the lower factor, row-major.
#[inline(always)]
fn cholesky_passes(m: usize, d: impl Fn(usize, usize) -> f64, delta: f64, l: &mut [f64]) -> bool {
    for r in 0..m {
        for c in 0..=r {
            let mut v = d(r, c);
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

/// Largest `n` that [`preceq_small`] handles.
const SMALL: usize = 4;

/// [`preceq_scaled`] for `n ≤ SMALL` once the diagonal has passed, on the
/// stack: the same exactly-zero rows, the same `δ` and the same
/// factorisation, without the reordering, which pays only when failing early
/// saves most of an `m³/6` factorisation. At the paper's `n = 3` the sliding
/// window and the search call it tens of thousands of times a schedule. The
/// pivot order differs from the general path, so a pair within rounding of
/// the margin may be decided differently; either answer is safe, since
/// success proves `D' ⪰ δI − E` whatever the order.
fn preceq_small(p_a: &[f64], p_b: &[f64], s: f64, n: usize) -> bool {
    let mut idx = [0usize; SMALL];
    let mut m = 0usize;
    let scale = nonzero_rows(p_a, p_b, s, n, |i| {
        idx[m] = i;
        m += 1;
    });
    let delta = 1e-10 * s * scale;
    let mut l = [0.0f64; SMALL * SMALL];
    let d = |r: usize, c: usize| s * p_b[idx[c] * n + idx[r]] - p_a[idx[c] * n + idx[r]];
    cholesky_passes(m, d, delta, &mut l)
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
/// The covariances are the leading `n × n` blocks of `a.cov`, `b.cov`; the
/// bit-for-bit tie rule compares the whole states (for the lqg objective
/// `[P, P̃]`: the same bits give the same completions only if both agree).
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

/// Removes dominated nodes from one level: returns a keep-mask. `states`
/// holds the nodes' planning states, `stride` numbers each, whose leading
/// `n × n` block is the covariance the order is tested on. Nodes are
/// visited in increasing cost (ties by position), each checked against the
/// nodes already kept — enough, because a node dominated by a dropped node
/// is (up to the test's tolerance) dominated by whatever dropped that one,
/// and missing a prune is never wrong. A k-d tree on the diagonals restricts
/// the candidates: `P_a ⪯ s P_b` needs `diag P_a ≤ s diag P_b`. `cap` is the
/// incumbent's cost plus `tau` (infinite without one). Once `stop` says so
/// (a time limit, Ctrl-C) the remaining nodes are kept unchecked (keeping a
/// node is always safe).
#[allow(clippy::too_many_arguments)]
pub fn filter(
    states: &[f64],
    stride: usize,
    costs: &[f64],
    n: usize,
    tau: f64,
    cap: f64,
    stop: &(dyn Fn() -> bool + Sync),
) -> Vec<bool> {
    use rayon::prelude::*;
    let count = costs.len();
    let mut order: Vec<usize> = (0..count).collect();
    order.sort_by(|&x, &y| costs[x].total_cmp(&costs[y]).then(x.cmp(&y)));
    let c_min = order.first().map_or(0.0, |&x| costs[x]);
    let mut keep = vec![false; count];
    let mut index = KdIndex::new(states, stride, n, costs);
    let state = |x: usize| &states[x * stride..(x + 1) * stride];
    // Whether b can beat the incumbent at all (if not, it is cut without a
    // witness), and the scale a node of cost c may be allowed against it.
    let hopeless =
        |b: usize| beta_allowed(c_min, costs[b], tau, cap).is_some_and(|beta| beta.is_infinite());
    let scale_for = |b: usize| Scale::new(costs[b], tau, cap);
    let test = |a: usize, b: usize, scratch: &mut Vec<f64>| {
        let ca = Candidate {
            cov: state(a),
            cost: costs[a],
        };
        let cb = Candidate {
            cov: state(b),
            cost: costs[b],
        };
        dominates(ca, a, cb, b, n, tau, cap, scratch)
    };
    // Blocks of the cost order: each node of a block is first tested, in
    // parallel, against the nodes kept in earlier blocks (the index does not
    // change meanwhile), then, in order, against those kept earlier in its
    // own block. Together that is every node kept before it — the same
    // answer as one node at a time, for any number of threads.
    for block in order.chunks(FILTER_BLOCK) {
        if stop() {
            for &b in block {
                keep[b] = true;
            }
            continue;
        }
        let earlier: Vec<Option<bool>> = block
            .par_iter()
            .with_min_len(16)
            .map_init(
                || (Vec::new(), Query::default()),
                |(scratch, buf), &b| {
                    (!hopeless(b))
                        .then(|| index.any_below(b, scale_for(b), buf, |a| test(a, b, scratch)))
                },
            )
            .collect();
        let mut kept_here: Vec<usize> = Vec::new();
        let mut scratch = Vec::new();
        for (&b, prior) in block.iter().zip(earlier) {
            let Some(dominated) = prior else {
                continue;
            };
            let scale = scale_for(b);
            let dominated = dominated
                || kept_here
                    .iter()
                    .any(|&a| index.diag_le(a, b, scale.at(costs[a])) && test(a, b, &mut scratch));
            if !dominated {
                keep[b] = true;
                kept_here.push(b);
            }
        }
        for a in kept_here {
            index.insert(a);
        }
    }
    keep
}

/// The scale `1 + β` the relative rule allows a node of cost `c` against
/// `b` ([`beta_allowed`], `1` where it allows none — the bit-for-bit tie rule
/// needs equal diagonals, which scale 1 admits): a bound for the cheap
/// diagonal tests, which never reject a pair [`dominates`] accepts.
#[derive(Clone, Copy)]
struct Scale {
    /// `c_b − τ`.
    cbt: f64,
    /// `1/U` with `U = cap − c_b` (0 without an incumbent).
    inv_u: f64,
}

impl Scale {
    fn new(cb: f64, tau: f64, cap: f64) -> Scale {
        let u = cap - cb;
        Scale {
            cbt: cb - tau,
            inv_u: if u.is_finite() && u > 0.0 {
                1.0 / u
            } else {
                0.0
            },
        }
    }

    #[inline]
    fn at(self, c: f64) -> f64 {
        // Slightly above (1 + β) by the rounding of the product, which only
        // widens the candidate set.
        1.0 + ((self.cbt - c) * self.inv_u).max(0.0) * (1.0 + 1e-12)
    }
}

/// Nodes of the cost order tested together (see [`filter`]).
const FILTER_BLOCK: usize = 256;

/// Most diagonal entries the k-d tree splits on (the query checks all `n`
/// on the candidates it visits).
const KD_DIMS: usize = 8;
/// Points per leaf of the k-d tree.
const KD_LEAF: usize = 8;

/// A static k-d tree over the diagonals of one level's nodes (all of them,
/// built once), in which each subtree keeps, over its *kept* nodes, the
/// componentwise minimum of their diagonals and their smallest cost: a query
/// "is some kept `a` with `diag a ≤ s(c_a)·diag b` dominating `b`" (the
/// scale `s` allowed grows as `c_a` falls, see [`beta_allowed`]) descends
/// only into subtrees whose minimum is below `s(min cost)·diag b`, so it
/// visits few nodes even in levels of tens of thousands.
struct KdIndex {
    n: usize,
    /// `diag[x * n + i]`: the diagonal of every node, contiguous.
    diag: Vec<f64>,
    cost: Vec<f64>,
    /// Diagonal entries the tree splits on (those that vary most).
    dims: Vec<usize>,
    /// Per tree node (heap order: children of `t` are `2t+1`, `2t+2`): the
    /// number of level nodes below it (0 for slots never created).
    size: Vec<u32>,
    /// Per tree node, `dims.len()` minima over its kept points (`+∞` while
    /// none is kept), and their smallest cost.
    mins: Vec<f64>,
    min_cost: Vec<f64>,
    /// Per leaf, its kept points.
    kept_in: Vec<Vec<u32>>,
    /// Per level node, its leaf.
    leaf_of: Vec<u32>,
}

/// Buffers of [`KdIndex::any_below`].
#[derive(Default)]
struct Query {
    stack: Vec<u32>,
    q: Vec<f64>,
}

impl KdIndex {
    fn new(states: &[f64], stride: usize, n: usize, costs: &[f64]) -> Self {
        let count = costs.len();
        let mut diag = vec![0.0; count * n];
        for x in 0..count {
            for i in 0..n {
                diag[x * n + i] = states[x * stride + i * n + i];
            }
        }
        // Split on the diagonal entries with the largest spread (relative to
        // their size), at most KD_DIMS of them.
        let mut spread: Vec<(f64, usize)> = (0..n)
            .map(|i| {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for x in 0..count {
                    lo = lo.min(diag[x * n + i]);
                    hi = hi.max(diag[x * n + i]);
                }
                let rel = (hi - lo) / hi.abs().max(lo.abs()).max(f64::MIN_POSITIVE);
                (if rel.is_finite() { rel } else { 0.0 }, i)
            })
            .collect();
        spread.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let dims: Vec<usize> = spread.iter().take(KD_DIMS.min(n)).map(|v| v.1).collect();
        let mut perm: Vec<u32> = (0..count as u32).collect();
        let mut size: Vec<u32> = Vec::new();
        let mut leaf_of = vec![0u32; count];
        // Breadth-first construction in heap order.
        let mut queue = std::collections::VecDeque::new();
        queue.push_back((0usize, 0usize, count, 0usize));
        while let Some((t, lo, hi, depth)) = queue.pop_front() {
            if size.len() <= t {
                size.resize(t + 1, 0);
            }
            size[t] = (hi - lo) as u32;
            // The same test as the query's: a node is a leaf exactly when
            // it holds few points (or there is no axis to split on).
            if hi - lo <= KD_LEAF || dims.is_empty() {
                for &x in &perm[lo..hi] {
                    leaf_of[x as usize] = t as u32;
                }
                continue;
            }
            let axis = dims[depth % dims.len()];
            let mid = lo + (hi - lo) / 2;
            perm[lo..hi].select_nth_unstable_by(mid - lo, |&a, &b| {
                diag[a as usize * n + axis]
                    .total_cmp(&diag[b as usize * n + axis])
                    .then(a.cmp(&b))
            });
            queue.push_back((2 * t + 1, lo, mid, depth + 1));
            queue.push_back((2 * t + 2, mid, hi, depth + 1));
        }
        let nodes = size.len();
        KdIndex {
            n,
            diag,
            cost: costs.to_vec(),
            mins: vec![f64::INFINITY; nodes * dims.len()],
            min_cost: vec![f64::INFINITY; nodes],
            kept_in: vec![Vec::new(); nodes],
            dims,
            size,
            leaf_of,
        }
    }

    fn is_leaf(&self, t: usize) -> bool {
        self.size[t] as usize <= KD_LEAF || self.dims.is_empty()
    }

    fn insert(&mut self, x: usize) {
        let d = self.dims.len();
        let mut t = self.leaf_of[x] as usize;
        self.kept_in[t].push(x as u32);
        loop {
            for (k, &i) in self.dims.iter().enumerate() {
                let v = self.diag[x * self.n + i];
                let m = &mut self.mins[t * d + k];
                if v < *m {
                    *m = v;
                }
            }
            if self.cost[x] < self.min_cost[t] {
                self.min_cost[t] = self.cost[x];
            }
            if t == 0 {
                break;
            }
            t = (t - 1) / 2;
        }
    }

    /// `diag a ≤ s · diag b`, entry by entry.
    #[inline]
    fn diag_le(&self, a: usize, b: usize, s: f64) -> bool {
        let n = self.n;
        let (da, db) = (
            &self.diag[a * n..(a + 1) * n],
            &self.diag[b * n..(b + 1) * n],
        );
        for (x, y) in da.iter().zip(db) {
            if *x > s * y {
                return false;
            }
        }
        true
    }

    /// Whether `test` holds for some kept node `a` whose diagonal is at most
    /// `scale.at(c_a)` times `b`'s.
    fn any_below(
        &self,
        b: usize,
        scale: Scale,
        buf: &mut Query,
        mut test: impl FnMut(usize) -> bool,
    ) -> bool {
        let d = self.dims.len();
        let n = self.n;
        buf.q.clear();
        buf.q
            .extend(self.dims.iter().map(|&i| self.diag[b * n + i]));
        buf.stack.clear();
        buf.stack.push(0);
        while let Some(t) = buf.stack.pop() {
            let t = t as usize;
            let c = self.min_cost[t];
            if c == f64::INFINITY {
                // No kept point below.
                continue;
            }
            let s = scale.at(c);
            let mins = &self.mins[t * d..(t + 1) * d];
            if mins.iter().zip(&buf.q).any(|(m, q)| *m > s * q) {
                continue;
            }
            if self.is_leaf(t) {
                for &a in &self.kept_in[t] {
                    let a = a as usize;
                    if self.diag_le(a, b, scale.at(self.cost[a])) && test(a) {
                        return true;
                    }
                }
            } else {
                buf.stack.push(2 * t as u32 + 2);
                buf.stack.push(2 * t as u32 + 1);
            }
        }
        false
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

    /// The stack path for small `n` against the general one (forced by
    /// padding the pair with a block that is far inside the order) and
    /// against the eigenvalues of `s P_b − P_a`: on pairs whose smallest
    /// eigenvalue is clear of zero both say the same, and the answer is the
    /// eigenvalues'. Pairs that share a row bit for bit (decoupled states)
    /// are included, since those rows are dropped before the factorisation.
    #[test]
    fn the_small_path_agrees_with_the_general_one_and_the_eigenvalues() {
        use nalgebra::DMatrix;
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut yes, mut no) = (0, 0);
        for trial in 0..4000 {
            let n = 1 + trial % SMALL;
            let rand_psd = |rng: &mut rand_chacha::ChaCha8Rng| {
                let g = DMatrix::from_fn(n, n, |_, _| rng.random::<f64>() - 0.5);
                &g * g.transpose() + DMatrix::identity(n, n) * 0.01
            };
            let pb = rand_psd(&mut rng);
            // P_a = P_b − a random PSD part + a little indefinite noise.
            let mut pa = &pb - rand_psd(&mut rng) * rng.random::<f64>();
            let e = DMatrix::from_fn(n, n, |_, _| rng.random::<f64>() - 0.5) * 0.05;
            pa += &e + e.transpose();
            if trial % 7 == 0 {
                // Row/column 0 identical in both.
                for j in 0..n {
                    pa[(0, j)] = pb[(0, j)];
                    pa[(j, 0)] = pb[(j, 0)];
                }
            }
            let s = if trial % 3 == 0 {
                1.0
            } else {
                1.0 + rng.random::<f64>() * 0.1
            };
            let d = &pb * s - &pa;
            let lam = d.symmetric_eigenvalues().min();
            let scale = pb.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            if lam.abs() < 1e-6 * scale {
                continue;
            }
            let mut scratch = Vec::new();
            // n ≤ SMALL: the stack path.
            let small = preceq_scaled(pa.as_slice(), pb.as_slice(), s, n, &mut scratch);
            // The general path: pad with a block D = s·scale·I − 0.
            let big = n + SMALL;
            let mut a2 = DMatrix::zeros(big, big);
            let mut b2 = DMatrix::zeros(big, big);
            a2.view_mut((0, 0), (n, n)).copy_from(&pa);
            b2.view_mut((0, 0), (n, n)).copy_from(&pb);
            for i in n..big {
                b2[(i, i)] = scale;
            }
            let general = preceq_scaled(a2.as_slice(), b2.as_slice(), s, big, &mut scratch);
            assert_eq!(small, general, "trial {trial}: n = {n}, λ_min = {lam:e}");
            assert_eq!(small, lam > 0.0, "trial {trial}: n = {n}, λ_min = {lam:e}");
            if small {
                yes += 1;
            } else {
                no += 1;
            }
        }
        assert!(
            yes > 100 && no > 100,
            "both answers exercised: {yes} / {no}"
        );
    }

    #[test]
    fn beta_allowed_follows_the_margin_rule() {
        assert_eq!(beta_allowed(1.0, 1.0, 1e-9, 10.0), None);
        assert_eq!(beta_allowed(1.0, 2.0, 0.0, f64::INFINITY), Some(0.0));
        assert_eq!(beta_allowed(1.0, 2.0, 0.0, 2.0), Some(f64::INFINITY));
        assert_eq!(beta_allowed(1.0, 2.0, 0.0, 6.0), Some(0.25));
    }

    /// The k-d index must find exactly what a scan of every kept node finds.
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
        let keep = filter(&covs, 9, &costs, n, tau, f64::INFINITY, &|| false);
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
