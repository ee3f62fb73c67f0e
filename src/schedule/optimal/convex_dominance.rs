//! Convex-combination dominance (Vitus, Zhang, Abate, Hu & Tomlin, "On
//! efficient sensor scheduling for linear dynamical systems", Automatica
//! 2012): a node is dropped when a *convex combination* of cheaper nodes of
//! its depth dominates it, which can hold where no single node does.
//!
//! **Rule.** Let `V(P)` be the least remaining cost from covariance `P` at
//! depth `t` over every completion. For a fixed completion `σ`, the cost is
//! a sum of `trace(W_k ·)` of compositions of covariance steps; each step
//! `P ↦ update(A P Aᵀ + Q)` is concave and monotone in `P` (the Kalman update
//! `M − M hᵀ (h M hᵀ + r)⁻¹ h M` is concave in `M`, and so is its
//! expected-arrival form, a convex combination of it and `M`), so the cost
//! of `σ` is concave and monotone and `V`, a minimum of such functions, is
//! too. Take nodes `j` with costs so far `c_j`, weights `α` in the simplex
//! and `β ≥ 0` with `Σ α_j P_j ⪯ (1+β) P_b`. Concavity gives
//! `V(Σ α_j P_j) ≥ Σ α_j V(P_j)`, and the relative order of
//! [`super::dominance`] gives `V(Σ α_j P_j) ≤ (1+β) V(P_b)`. With
//! `U = cap − c_b` (`cap` the incumbent or the pass's threshold plus `τ`),
//! either `V(P_b) > U` — `b`'s subtree is above `cap` — or
//! `Σ α_j (c_j + V(P_j)) ≤ Σ α_j c_j + V(P_b) + βU`, which is below
//! `c_b + V(P_b) − τ` when `c_b − Σ α_j c_j > βU + τ`: some `j`'s subtree
//! then holds a schedule cheaper than every one of `b`'s by more than `τ`,
//! so dropping `b` can change neither the optimum nor which of two tied
//! schedules is returned (the margin is far above a `K`-slot evaluation's
//! rounding, as for the pairwise rule). With one node (`α = e_j`) this is
//! the pairwise rule; without an incumbent `β = 0`.
//!
//! **Finding `α`.** A small SDP (Clarabel): maximise `t` subject to
//! `(1+β) P̂_b − Σ α_j P̂_j ⪰ t I`, `Σ α_j = 1`, `α ≥ 0`, `β ≥ 0`,
//! `Σ α_j ĉ_j + Û β ≤ ĉ_b − τ̂`, `t ≤ 1` (hats: scaled by `max diag P_b` and by
//! the cost scale). The solver's answer is a suggestion, never trusted:
//! `α` is clipped to `≥ 0` and normalised, `β` clipped, and both conditions
//! are re-checked on the stored numbers — the order by the safe Cholesky
//! test of [`super::dominance::preceq_scaled`] (whose margin
//! `δ = 1e-10 · (1+β) max|P_b|` dwarfs the rounding of forming `Σ α_j P_j`
//! and of `Σ α_j ≠ 1` by an ulp), the cost gap with a further `1e-12`
//! relative slack. Only a node that passes both is dropped.
//!
//! **Which nodes.** The SDP costs far more than a pairwise test, so it is
//! tried only on nodes the pairwise filter kept, against at most
//! [`MAX_CANDIDATES`] kept nodes that are cheaper by more than `τ`, chosen
//! by how far their diagonals sit below the node's, and only when every
//! diagonal entry of the node is reached by some candidate within the scale
//! the cost gap allows (a necessary condition for the order). Each node is
//! tested against the pairwise-kept set alone (not against nodes this pass
//! drops), in parallel: a node dropped here against a node that is itself
//! dropped here is still dominated through it (costs strictly fall along
//! every chain), and the result is the same for any number of threads.

use super::dominance::{beta_allowed, preceq_scaled};
use crate::relax::svec;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    SupportedConeT::{NonnegativeConeT, PSDTriangleConeT, ZeroConeT},
};

/// Most cheaper nodes one SDP combines.
pub const MAX_CANDIDATES: usize = 12;

/// What one level's convex pass did.
#[derive(Clone, Copy, Debug, Default)]
pub struct ConvexStats {
    /// Nodes the SDP was solved for.
    pub tried: u64,
    /// Nodes dropped (every one verified).
    pub pruned: u64,
}

/// Drops, in `keep`, the kept nodes that a convex combination of cheaper
/// kept nodes dominates (module doc). Arguments as [`super::dominance::filter`];
/// `keep` is its mask. Once `stop` says so the remaining nodes stay kept.
#[allow(clippy::too_many_arguments)]
pub fn filter(
    states: &[f64],
    stride: usize,
    costs: &[f64],
    n: usize,
    tau: f64,
    cap: f64,
    keep: &mut [bool],
    stop: &(dyn Fn() -> bool + Sync),
) -> ConvexStats {
    use rayon::prelude::*;
    let mut kept: Vec<usize> = (0..costs.len()).filter(|&x| keep[x]).collect();
    kept.sort_by(|&x, &y| costs[x].total_cmp(&costs[y]).then(x.cmp(&y)));
    let cov = |x: usize| &states[x * stride..x * stride + n * n];
    let verdicts: Vec<Option<bool>> = kept
        .par_iter()
        .enumerate()
        .map(|(pos, &b)| {
            if stop() {
                return None;
            }
            // `kept` is in cost order, so the nodes cheaper by more than
            // τ are a prefix of it.
            let cheaper = &kept[..kept[..pos].partition_point(|&a| costs[b] - costs[a] > tau)];
            let cands = candidates(cheaper, b, cov, costs, n, tau, cap)?;
            Some(dominated(&cands, b, cov, costs, n, tau, cap))
        })
        .collect();
    let mut st = ConvexStats::default();
    for (&b, v) in kept.iter().zip(verdicts) {
        if let Some(d) = v {
            st.tried += 1;
            if d {
                keep[b] = false;
                st.pruned += 1;
            }
        }
    }
    st
}

/// The nodes worth combining against `b` (`cheaper` in cost order), or
/// `None` when no combination
/// can dominate it (fewer than two cheaper nodes — the pairwise filter has
/// seen each alone — or some diagonal entry of `b` below every candidate's
/// even at the largest scale the cost gap allows).
fn candidates<'a>(
    cheaper: &[usize],
    b: usize,
    cov: impl Fn(usize) -> &'a [f64],
    costs: &[f64],
    n: usize,
    tau: f64,
    cap: f64,
) -> Option<Vec<usize>> {
    if cheaper.len() < 2 {
        return None;
    }
    let pb = cov(b);
    // The most a candidate's gap allows: that of the cheapest one.
    let beta = beta_allowed(costs[cheaper[0]], costs[b], tau, cap)?;
    let s_max = (1.0 + beta) * (1.0 + 1e-12);
    // Score: the mean of diag P_a / diag P_b (lower dominates more easily).
    let mut scored: Vec<(f64, usize)> = cheaper
        .iter()
        .map(|&a| {
            let pa = cov(a);
            let r = (0..n)
                .map(|i| pa[i * n + i] / pb[i * n + i].max(f64::MIN_POSITIVE))
                .sum::<f64>()
                / n as f64;
            (r, a)
        })
        .collect();
    scored.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    let mut out: Vec<usize> = scored
        .iter()
        .take(MAX_CANDIDATES / 2)
        .map(|v| v.1)
        .collect();
    // Then, entry by entry, the candidate lowest there, so that every
    // diagonal entry can be covered if any candidate covers it.
    for i in 0..n {
        let (best, a) = cheaper
            .iter()
            .map(|&a| (cov(a)[i * n + i], a))
            .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)))
            .expect("at least two candidates");
        if best > s_max * pb[i * n + i] {
            return None;
        }
        if out.len() < MAX_CANDIDATES && !out.contains(&a) {
            out.push(a);
        }
    }
    for &(_, a) in &scored {
        if out.len() >= MAX_CANDIDATES {
            break;
        }
        if !out.contains(&a) {
            out.push(a);
        }
    }
    out.sort_unstable();
    (out.len() >= 2).then_some(out)
}

/// Whether a convex combination of `cands` verifiably dominates `b`.
fn dominated<'a>(
    cands: &[usize],
    b: usize,
    cov: impl Fn(usize) -> &'a [f64],
    costs: &[f64],
    n: usize,
    tau: f64,
    cap: f64,
) -> bool {
    let pb = cov(b);
    let u = cap - costs[b];
    if u <= 0.0 {
        // Cannot reach the cap at all: the pairwise filter drops these.
        return false;
    }
    let with_beta = u.is_finite();
    let Some((alpha, beta)) = solve(cands, pb, &cov, costs, costs[b], n, tau, u, with_beta) else {
        return false;
    };
    verify(cands, &alpha, beta, pb, cov, costs, costs[b], n, tau, u)
}

/// The SDP of the module doc; returns `(α, β)` as the solver gives them,
/// when it reports a positive margin `t`.
#[allow(clippy::too_many_arguments)]
fn solve<'a>(
    cands: &[usize],
    pb: &[f64],
    cov: impl Fn(usize) -> &'a [f64],
    costs: &[f64],
    cb: f64,
    n: usize,
    tau: f64,
    u: f64,
    with_beta: bool,
) -> Option<(Vec<f64>, f64)> {
    crate::relax::lapack::ensure_linked();
    let m = cands.len();
    let p_scale = (0..n)
        .map(|i| pb[i * n + i])
        .fold(0.0f64, f64::max)
        .max(f64::MIN_POSITIVE);
    let c_scale = cb.abs().max(f64::MIN_POSITIVE);
    // Variables: α_1..α_m, [β], t.
    let nv = m + usize::from(with_beta) + 1;
    let (ib, it) = (m, nv - 1);
    let sv = svec::len(n);
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nv];
    let mut b = Vec::new();
    let mut row = 0usize;
    // Σ α = 1.
    for col in cols.iter_mut().take(m) {
        col.push((row, 1.0));
    }
    b.push(1.0);
    row += 1;
    // α ≥ 0, β ≥ 0.
    for (j, col) in cols.iter_mut().enumerate().take(m + usize::from(with_beta)) {
        col.push((row + j, -1.0));
        b.push(0.0);
    }
    row += m + usize::from(with_beta);
    // Σ α c + U β ≤ c_b − τ (scaled).
    for (j, &a) in cands.iter().enumerate() {
        cols[j].push((row, costs[a] / c_scale));
    }
    if with_beta {
        cols[ib].push((row, u / c_scale));
    }
    b.push((cb - tau) / c_scale);
    row += 1;
    // t ≤ 1.
    cols[it].push((row, 1.0));
    b.push(1.0);
    row += 1;
    // (1+β) P̂_b − Σ α P̂_j − t I ⪰ 0, as s = b − A x in svec form.
    let psd0 = row;
    b.resize(psd0 + sv, 0.0);
    for c in 0..n {
        for r in 0..=c {
            let k = psd0 + svec::index(r, c);
            let f = svec::scale(r, c) / p_scale;
            for (j, &a) in cands.iter().enumerate() {
                let v = cov(a)[c * n + r] * f;
                if v != 0.0 {
                    cols[j].push((k, v));
                }
            }
            let vb = pb[c * n + r] * f;
            b[k] = vb;
            if with_beta && vb != 0.0 {
                cols[ib].push((k, -vb));
            }
            if r == c {
                cols[it].push((k, 1.0));
            }
        }
    }
    let rows = psd0 + sv;
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for col in &mut cols {
        col.sort_by_key(|e| e.0);
        for &(r, v) in col.iter() {
            rowval.push(r);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows, nv, colptr, rowval, nzval);
    let p = CscMatrix::zeros((nv, nv));
    let mut q = vec![0.0; nv];
    q[it] = -1.0;
    let cones: Vec<SupportedConeT<f64>> = vec![
        ZeroConeT(1),
        NonnegativeConeT(m + usize::from(with_beta) + 2),
        PSDTriangleConeT(n),
    ];
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 60,
        // A single-threaded direct solver: the same answer on every run.
        direct_solve_method: "qdldl".to_string(),
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    let sol = &solver.solution;
    if !matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return None;
    }
    let x = &sol.x;
    // NaN fails too.
    if x[it].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let beta = if with_beta { x[ib] } else { 0.0 };
    Some((x[..m].to_vec(), beta))
}

/// Re-checks the rule on the stored numbers for the solver's `(α, β)`.
#[allow(clippy::too_many_arguments)]
fn verify<'a>(
    cands: &[usize],
    alpha: &[f64],
    beta: f64,
    pb: &[f64],
    cov: impl Fn(usize) -> &'a [f64],
    costs: &[f64],
    cb: f64,
    n: usize,
    tau: f64,
    u: f64,
) -> bool {
    let mut w: Vec<f64> = alpha.iter().map(|&a| a.max(0.0)).collect();
    let sum: f64 = w.iter().sum();
    if sum.is_nan() || sum <= 0.0 {
        return false;
    }
    for x in &mut w {
        *x /= sum;
    }
    let beta = if u.is_finite() { beta.max(0.0) } else { 0.0 };
    let c_comb: f64 = cands.iter().zip(&w).map(|(&a, &x)| x * costs[a]).sum();
    let need = beta * if u.is_finite() { u } else { 0.0 } + tau;
    let gap = cb - c_comb;
    if gap.is_nan() || gap <= need + 1e-12 * cb.abs() {
        return false;
    }
    let mut m = vec![0.0; n * n];
    for (&a, &x) in cands.iter().zip(&w) {
        for (mi, pi) in m.iter_mut().zip(cov(a)) {
            *mi += x * pi;
        }
    }
    let mut scratch = Vec::new();
    preceq_scaled(&m, pb, 1.0 + beta, n, &mut scratch)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diag(v: &[f64]) -> Vec<f64> {
        let n = v.len();
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            m[i * n + i] = v[i];
        }
        m
    }

    /// [`filter`] on all-kept diagonal `2 × 2` nodes, no incumbent: the mask
    /// and the counters.
    fn run(states: &[f64], costs: &[f64]) -> (Vec<bool>, ConvexStats) {
        let mut keep = vec![true; costs.len()];
        let st = filter(states, 4, costs, 2, 1e-9, f64::INFINITY, &mut keep, &|| {
            false
        });
        (keep, st)
    }

    /// Two cheap nodes each good in one coordinate; their average is below
    /// the third node in both, though neither alone is.
    #[test]
    fn a_combination_drops_what_no_single_node_does() {
        let n = 2;
        let states: Vec<f64> = [diag(&[1.0, 3.0]), diag(&[3.0, 1.0]), diag(&[2.5, 2.5])].concat();
        let costs = [1.0, 1.0, 2.0];
        // The pairwise test keeps all three.
        let mut s = Vec::new();
        for a in 0..2 {
            assert!(!preceq_scaled(
                &states[a * 4..a * 4 + 4],
                &states[8..12],
                1.0,
                n,
                &mut s
            ));
        }
        let (keep, st) = run(&states, &costs);
        assert_eq!(keep, vec![true, true, false]);
        assert_eq!((st.tried, st.pruned), (1, 1));
    }

    /// The same node is kept when the combination costs too much: `c_b`
    /// must exceed `Σ α c_j` by the margin.
    #[test]
    fn a_combination_that_is_not_cheaper_keeps_the_node() {
        let states: Vec<f64> = [diag(&[1.0, 3.0]), diag(&[3.0, 1.0]), diag(&[2.5, 2.5])].concat();
        let costs = [1.0, 2.0 - 1e-12, 2.0];
        assert_eq!(run(&states, &costs).0, vec![true, true, true]);
        // And when no weight puts the combination below in both entries
        // (the first needs α ≥ 1/4 on node 0, the second α ≤ 1/6).
        let states: Vec<f64> = [diag(&[1.0, 5.0]), diag(&[3.0, 2.0]), diag(&[2.5, 2.5])].concat();
        let costs = [1.0, 1.0, 2.0];
        assert_eq!(run(&states, &costs).0, vec![true, true, true]);
    }
}
