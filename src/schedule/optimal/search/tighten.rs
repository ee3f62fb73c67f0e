//! Tightening a level after its expansion and dominance: the look-ahead
//! bound (tried first on a sample), relaxation solves at the nodes with the
//! smallest bounds and their cuts on the whole level, and the dives and
//! seeds that improve the incumbent.

use super::super::bounds::{self, LookaheadScratch};
use super::super::incumbent;
use super::super::level::{path_of, Level, NO_MODEL};
use super::{fo_slot_flops, Search, Solved, CHUNK, LOOKAHEAD_TRIAL, SOLVE_BATCH};
use crate::model::kalman::CovWorkspace;
use crate::relax::solvers::first_order::Stop;
use crate::relax::tail::{TailRelaxation, TailSolve};
use rayon::prelude::*;
use std::sync::Arc;

/// Seeds from the root relaxation: its weights rounded as `relaxed` does
/// (argmax per slot, cumulative, the best of seeded samples), each polished
/// on the exact objective.
pub(super) fn seed_from_relaxation(s: &mut Search<'_>, rs: &TailSolve) {
    let p = s.p;
    let argmax: Vec<usize> = (0..p.horizon())
        .map(|k| {
            let score: Vec<f64> = rs
                .weights
                .iter()
                .map(|row| row.get(k).copied().unwrap_or(0.0))
                .collect();
            let sel = crate::relax::rounding::top_s(p, k, &score);
            p.choices(k)
                .iter()
                .position(|c| *c == sel)
                .expect("top_s returns an admissible selection")
        })
        .collect();
    let cumulative = incumbent::rounded_completion(p, 0, &rs.weights);
    let random = incumbent::sampled(
        p,
        &rs.weights,
        crate::relax::rounding::randomised::RANDOM_SAMPLES,
    );
    for (path, name) in [
        (argmax, "relaxed-argmax"),
        (cumulative, "relaxed-sigma-delta"),
        (random, "relaxed-random"),
    ] {
        let cost = incumbent::path_cost(p, &path);
        s.offer(&path, cost, name);
        s.stats.polishes += 1;
        if let Some((pp, pc)) = incumbent::polished(p, &path) {
            s.offer(&pp, pc, &format!("{name}-polish"));
        }
    }
}

impl<'a> Search<'a> {
    /// The look-ahead bound (and the external one) on every node of a level.
    pub(super) fn lookahead(&mut self, level: &mut Level, d: usize) {
        let depth = self.rules.lookahead;
        if depth == 0 && self.opt.extra_bound.is_none() {
            return;
        }
        let thr = self.thr();
        let count = level.len();
        // A trial on the first nodes decides whether the rest of the level
        // is worth the `C^depth` steps a node: the look-ahead cuts much for
        // some objectives (lqg) and next to nothing for others.
        let trial = LOOKAHEAD_TRIAL.min(count);
        let mut results = self.lookahead_range(level, d, thr, 0, trial);
        let cut = results.iter().filter(|r| r.1 != 0).count();
        if trial < count && cut * 50 >= trial && !self.interrupted() && !self.past_time() {
            results.extend(self.lookahead_range(level, d, thr, trial, count));
        }
        let mut mask = vec![true; count];
        let cap = self.inc.cost + self.tau;
        for (y, (lb, why)) in results.into_iter().enumerate() {
            level.lb[y] = lb;
            if why != 0 && lb <= cap {
                self.exceeded.push(lb);
            }
            match why {
                1 => {
                    self.stats.pruned_lookahead += 1;
                    mask[y] = false;
                }
                2 => {
                    self.stats.pruned_extra += 1;
                    mask[y] = false;
                }
                _ => {}
            }
        }
        level.retain(&mask);
    }

    /// The look-ahead (and external) bound of nodes `from..to`: the new
    /// bound and why it cut (0 none, 1 look-ahead, 2 external).
    fn lookahead_range(
        &self,
        level: &Level,
        d: usize,
        thr: f64,
        from: usize,
        to: usize,
    ) -> Vec<(f64, u8)> {
        let depth = self.rules.lookahead;
        let chunks: Vec<(usize, usize)> = (from..to)
            .step_by(CHUNK)
            .map(|lo| (lo, (lo + CHUNK).min(to)))
            .collect();
        let lv = level;
        let results: Vec<Vec<(f64, u8)>> = chunks
            .par_iter()
            .map(|&(lo, hi)| {
                let mut ws = CovWorkspace::new(self.n);
                let mut scratch = LookaheadScratch::new(self.n, depth);
                (lo..hi)
                    .map(|y| {
                        let cost = lv.cost[y];
                        let mut lb = lv.lb[y];
                        if depth > 0 {
                            let v = bounds::lookahead_bound(
                                &self.b,
                                &mut ws,
                                &mut scratch,
                                self.table.as_deref(),
                                d,
                                self.p.bounding_state(lv.state(y)),
                                depth,
                                thr - cost,
                            );
                            lb = lb.max(cost + v);
                            if lb > thr {
                                return (lb, 1);
                            }
                        }
                        if let Some(b) = &self.opt.extra_bound {
                            if let Some(v) = b.remaining(self.p, d, lv.state(y)) {
                                lb = lb.max(cost + v);
                                if lb > thr {
                                    return (lb, 2);
                                }
                            }
                        }
                        (lb, 0)
                    })
                    .collect()
            })
            .collect();
        results.into_iter().flatten().collect()
    }

    /// Relaxation solves at depth `d`: the node with the smallest bound
    /// (for the level's cuts), then more in order of their bounds while the
    /// solves' share of the work allows; their cuts are then applied to the
    /// whole level.
    pub(super) fn solve_level(
        &mut self,
        level: &mut Level,
        history: &[(Vec<u32>, Vec<u32>)],
        d: usize,
        tail: &Arc<TailRelaxation>,
    ) {
        if level.len() == 0 {
            return;
        }
        let mut order: Vec<usize> = (0..level.len()).collect();
        order.sort_by(|&a, &b| level.lb[a].total_cmp(&level.lb[b]).then(a.cmp(&b)));
        let mut next = 0usize;
        let first_cut = self.cuts[d].len();
        let horizon = self.p.horizon();
        let fo_cost = fo_slot_flops(self.n) * (horizon - d) as f64;
        let mut first = self.cuts[d].is_empty();
        loop {
            // After the level's first solve (its cut), more only when asked
            // and while they take at most about as much work as the steps
            // (a solve may prune a whole subtree, a step is one node).
            if !first
                && (!self.rules.node_solves
                    || self.solve_work > self.step_work + 50.0 * fo_cost
                    || self.past_time()
                    || self.interrupted())
            {
                break;
            }
            let thr = self.thr();
            let mut batch = Vec::new();
            while next < order.len() && batch.len() < if first { 1 } else { SOLVE_BATCH } {
                let y = order[next];
                next += 1;
                if level.solved[y] || level.lb[y] > thr {
                    continue;
                }
                batch.push(y);
            }
            if batch.is_empty() {
                break;
            }
            // The paths (cache keys) and warm starts of the batch.
            let jobs: Vec<(usize, Vec<u32>, Option<Solved>)> = batch
                .iter()
                .map(|&y| {
                    let mut path = Vec::new();
                    // The level's own parent/choice arrays are still in place.
                    let mut tmp = Vec::new();
                    path_of(history, level.parent[y] as usize, &mut tmp);
                    path.extend(tmp.iter().map(|&c| c as u32));
                    path.push(level.choice[y]);
                    let cached = self.cache.get(&path).cloned();
                    (y, path, cached)
                })
                .collect();
            let settings = if first {
                self.ref_settings()
            } else {
                self.node_settings()
            };
            let b = &self.b;
            let p = self.p;
            let models = &self.models;
            let lv = &*level;
            let results: Vec<Option<(Solved, bool)>> = jobs
                .par_iter()
                .map(|(y, _, cached)| {
                    if let Some(c) = cached {
                        return Some((c.clone(), true));
                    }
                    let cost = lv.cost[*y];
                    let mi = lv.model[*y];
                    let warm = (mi != NO_MODEL).then(|| {
                        let (md, m) = &models[mi as usize];
                        let shift = d - md;
                        m.weights
                            .iter()
                            .map(|row| row.get(shift..).map_or(Vec::new(), |r| r.to_vec()))
                            .collect::<Vec<_>>()
                    });
                    let stop = if first {
                        Stop::never()
                    } else {
                        Stop {
                            bound_above: thr - cost,
                            value_below: thr - cost,
                        }
                    };
                    tail.solve(
                        b,
                        p.bounding_state(lv.state(*y)),
                        warm.as_deref(),
                        &settings,
                        stop,
                    )
                    .ok()
                    .map(|s| (Arc::new(s), false))
                })
                .collect();
            for ((y, path, _), res) in jobs.into_iter().zip(results) {
                let Some((sol, cached)) = res else {
                    continue;
                };
                if cached {
                    self.stats.solves_cached += 1;
                } else {
                    self.stats.solves += 1;
                    self.stats.solve_iterations += sol.iterations as u64;
                    self.solve_work += sol.iterations.max(1) as f64 * fo_cost;
                    self.cache.insert(path, sol.clone());
                }
                let cost = level.cost[y];
                level.lb[y] = level.lb[y].max(cost + sol.bound);
                if self.rules.linear {
                    level.lin[y] = cost + sol.lin_base;
                    level.lb[y] = level.lb[y].max(level.lin[y]);
                    self.models.push((d, sol.clone()));
                    level.model[y] = (self.models.len() - 1) as u32;
                }
                level.solved[y] = true;
                if self.cuts[d].len() < 64 {
                    self.cuts[d].push(sol.cut.clone());
                    self.stats.cuts += 1;
                }
                if self.rules.dives && !sol.weights.is_empty() {
                    let mut prefix = Vec::new();
                    path_of(history, level.parent[y] as usize, &mut prefix);
                    prefix.push(level.choice[y] as usize);
                    let tail_path = incumbent::rounded_completion(p, d, &sol.weights);
                    prefix.extend_from_slice(&tail_path);
                    let c = incumbent::path_cost(p, &prefix);
                    self.stats.dives += 1;
                    self.offer(&prefix, c, "relaxation dive");
                }
            }
            first = false;
        }
        // The level's new cuts on every node, then the cut.
        let new_cuts = &self.cuts[d][first_cut..];
        if !new_cuts.is_empty() && level.info_len > 0 {
            let nn = level.info_len;
            let lv = &*level;
            let lbs: Vec<f64> = (0..lv.len())
                .into_par_iter()
                .with_min_len(CHUNK)
                .map(|y| {
                    let j = lv.info_of(y);
                    if j[0].is_nan() {
                        return lv.lb[y];
                    }
                    new_cuts.iter().fold(lv.lb[y], |m, cut| {
                        m.max(lv.cost[y] + cut.at_slice(&j[..nn]))
                    })
                })
                .collect();
            level.lb = lbs;
        }
        let thr = self.thr();
        let mask: Vec<bool> = level.lb.iter().map(|&v| v <= thr).collect();
        let cap = self.inc.cost + self.tau;
        for (y, &keep) in mask.iter().enumerate() {
            if !keep && level.lb[y] <= cap {
                self.exceeded.push(level.lb[y]);
            }
            if !keep {
                if level.solved[y] {
                    self.stats.pruned_solve += 1;
                } else {
                    self.stats.pruned_cut += 1;
                }
            }
        }
        level.retain(&mask);
    }

    /// Improves the incumbent from the level's most promising node: a
    /// greedy completion, polished when it comes close.
    pub(super) fn dive(&mut self, level: &Level, history: &[(Vec<u32>, Vec<u32>)], d: usize) {
        let best = (0..level.len())
            .min_by(|&a, &b| level.lb[a].total_cmp(&level.lb[b]).then(a.cmp(&b)))
            .expect("nonempty level");
        let mut path = Vec::new();
        path_of(history, best, &mut path);
        let mut ws = CovWorkspace::new(self.n);
        let (tail, cost) =
            incumbent::greedy_completion(self.p, &mut ws, d, level.state(best), level.cost[best]);
        path.extend_from_slice(&tail);
        self.stats.dives += 1;
        let before = self.inc.cost;
        self.offer(&path, cost, "dive");
        if self.rules.polish_dives
            && cost <= before * (1.0 + 1e-3)
            && cost > self.lb
            && self.polished.insert(path.clone())
        {
            self.stats.polishes += 1;
            if let Some((pp, pc)) = incumbent::polished(self.p, &path) {
                self.offer(&pp, pc, "dive+polish");
            }
        }
    }
}
