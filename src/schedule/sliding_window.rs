//! The paper's sliding-window tree search (§III-B-3, after Chung et al. 2004).
//!
//! From the current root, every path of the next `d` slots is evaluated; the
//! first selection of the best path is committed and the window slides by one
//! slot. The tree is kept level by level in flat arrays, children of node `x`
//! at the next level being `x·C … x·C + C − 1`, so the subtree under the
//! committed child is a contiguous block of each level. Sliding therefore
//! moves those blocks down one level and evaluates only the new last level:
//! the first `d − 1` levels of the new window are never recomputed, which is
//! the saving Chung et al. point out. Window costs are summed from the
//! window's root, exactly as a fresh search from that root would, and ties go
//! to the lexicographically first path (lowest sensor numbers), so `d = K`
//! reproduces brute force and `d = 1` reproduces greedy bit for bit.

use super::{fmt_count, saturating_pow, Schedule, ScheduleError, Scheduler};
use crate::kalman::CovWorkspace;
use crate::problem::Problem;

/// Memory the tree of one window may take, in bytes.
const MEMORY_LIMIT: u64 = 4 << 30;

/// Sliding-window search with window `d`.
#[derive(Clone, Debug)]
pub struct SlidingWindow {
    window: usize,
    max_nodes: u64,
}

impl SlidingWindow {
    /// A window of `d ≥ 1` slots; `max_nodes` bounds the nodes of one window.
    pub fn new(window: usize, max_nodes: u64) -> Result<Self, ScheduleError> {
        if window == 0 {
            return Err(ScheduleError::Failed(
                "sliding: window must be at least 1".into(),
            ));
        }
        Ok(SlidingWindow { window, max_nodes })
    }

    /// The window `d`.
    pub fn window(&self) -> usize {
        self.window
    }
}

/// One level of the window's tree: the covariances after that slot and the
/// slot's own cost, for every node of the level in lexicographic order.
#[derive(Default)]
struct Level {
    covs: Vec<f64>,
    cost: Vec<f64>,
    /// Choices per parent at this level (the branching of its slot).
    branch: usize,
}

impl Scheduler for SlidingWindow {
    fn online(&self) -> super::Online {
        super::Online::LookAhead(self.window)
    }

    fn label(&self) -> String {
        format!("sliding-d{}", self.window)
    }

    fn schedule(&self, problem: &Problem) -> Result<Schedule, ScheduleError> {
        let horizon = problem.horizon();
        let n = problem.n();
        // A node's planning state: P, or [P, P̃] for the true-error objective.
        let nn = problem.state_len();
        let d = self.window.min(horizon);
        let c_max = (0..horizon)
            .map(|k| problem.choices(k).len())
            .max()
            .unwrap_or(1) as u64;
        let leaves = saturating_pow(c_max, d as u64);
        let bytes = leaves
            .saturating_mul(nn as u64 + 1)
            .saturating_mul(8 * 3 / 2);
        if leaves > self.max_nodes || bytes > MEMORY_LIMIT {
            return Err(ScheduleError::TooLarge(format!(
                "sliding-d{}: a window has {c_max}^{d} = {} leaves (limit {} nodes, {} GiB of covariances); \
                 use a smaller --window",
                self.window,
                fmt_count(leaves),
                fmt_count(self.max_nodes),
                MEMORY_LIMIT >> 30
            )));
        }

        let mut ws = CovWorkspace::new(n);
        let mut root = problem.initial_state();
        let mut levels: Vec<Level> = Vec::with_capacity(d);
        let mut cum: Vec<Vec<f64>> = vec![Vec::new(); d];
        let mut slots = Vec::with_capacity(horizon);
        let mut evaluations: u64 = 0;

        for t in 0..horizon {
            let w = d.min(horizon - t);
            // Grow the tree to depth w (the first window builds all levels,
            // later ones only the last).
            while levels.len() < w {
                let j = levels.len();
                let slot = t + j;
                let choices = problem.choices(slot);
                let parents = if j == 0 { 1 } else { levels[j - 1].cost.len() };
                let mut next = Level {
                    covs: vec![0.0; parents * choices.len() * nn],
                    cost: vec![0.0; parents * choices.len()],
                    branch: choices.len(),
                };
                for x in 0..parents {
                    let parent: &[f64] = if j == 0 {
                        &root
                    } else {
                        &levels[j - 1].covs[x * nn..(x + 1) * nn]
                    };
                    for (c, sel) in choices.iter().enumerate() {
                        let child = x * choices.len() + c;
                        next.cost[child] = problem.step(
                            &mut ws,
                            slot,
                            parent,
                            sel,
                            &mut next.covs[child * nn..(child + 1) * nn],
                        );
                    }
                }
                evaluations += next.cost.len() as u64;
                levels.push(next);
            }

            // Path costs from the window's root, level by level.
            for j in 0..w {
                let lv = &levels[j];
                cum[j].clear();
                if j == 0 {
                    cum[0].extend_from_slice(&lv.cost);
                } else {
                    let (prev, cur) = cum.split_at_mut(j);
                    let prev = &prev[j - 1];
                    cur[0].extend(
                        lv.cost
                            .iter()
                            .enumerate()
                            .map(|(x, c)| prev[x / lv.branch] + c),
                    );
                }
            }
            let last = &cum[w - 1];
            let mut best = 0;
            for (x, &v) in last.iter().enumerate() {
                if v < last[best] {
                    best = x;
                }
            }
            // The first selection of the best path.
            let below: usize = levels[1..w].iter().map(|l| l.branch).product();
            let first = best / below;
            slots.push(problem.choices(t)[first].clone());

            // Slide: the committed child becomes the root; its subtree at
            // level j+1 is the block [first·S, (first+1)·S) and moves to level j.
            root.copy_from_slice(&levels[0].covs[first * nn..(first + 1) * nn]);
            let mut span = 1usize;
            let mut shifted: Vec<Level> = Vec::with_capacity(d);
            for lv in levels.drain(..).skip(1) {
                span *= lv.branch;
                let (lo, hi) = (first * span, (first + 1) * span);
                let mut lv = lv;
                lv.covs.copy_within(lo * nn..hi * nn, 0);
                lv.covs.truncate((hi - lo) * nn);
                lv.cost.copy_within(lo..hi, 0);
                lv.cost.truncate(hi - lo);
                shifted.push(lv);
            }
            levels = shifted;
        }
        let mut s = Schedule::plain(self.label(), slots);
        s.info.insert("window".into(), (self.window as u64).into());
        s.info
            .insert("covariance_evaluations".into(), evaluations.into());
        Ok(s)
    }
}
