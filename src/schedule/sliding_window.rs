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
//!
//! **Pruning** (on by default, [`SlidingWindow::plain`] turns it off): each
//! window first completes one path — the previous window's best path, whose
//! nodes are all still stored, plus its best child at the new level (a greedy
//! dive in the first window) — and its cost `U` is the incumbent. Levels are
//! then filled in order, and a node whose path cost plus a lower bound on the
//! window's remaining levels exceeds `U` (by a relative `1e-9`, far above
//! rounding) gets no children. The bound is zero, or, when the slot costs are
//! monotone in `P` (every `W_k ⪰ 0`, not the lqg objective), the envelope of
//! [`super::optimal::bounds`]: from the window's root, every available sensor
//! reporting in every slot stays below every node of the window. Every best
//! path's prefixes stay within the bound, so every minimal leaf is still
//! reached and the lexicographically first one is chosen as in the plain
//! search. Nodes not computed are marked so; a later window computes one
//! only when its parent survives there (the bound is relative to a new root).
//! Level buffers are reused from slide to slide: after the first window the
//! per-slide loop allocates nothing.

use super::optimal::bounds;
use super::{fmt_count, saturating_pow, Schedule, ScheduleError, Scheduler};
use crate::kalman::CovWorkspace;
use crate::problem::Problem;

/// Memory the tree of one window may take, in bytes.
const MEMORY_LIMIT: u64 = 4 << 30;

/// Most floating-point operations of a plan's worst case (every window's
/// tree searched in full) the sliding window takes on: twenty times greedy's
/// limit (`greedy::MAX_GREEDY_FLOPS`), since pruning usually saves most of
/// it, but a plan of certain hours is refused up front rather than started.
const MAX_FLOPS: f64 = 1e13;

/// Floating-point operations of one covariance step: the prediction (`3n³`
/// with a dense `A`, `2n²` with a diagonal one) and `8n²` per measured row
/// of the average sensor, twice for the lqg objective's `[P, P̃]` state.
fn step_flops(problem: &Problem) -> f64 {
    let n = problem.n() as f64;
    let a = &problem.model.a;
    let diagonal = (0..a.nrows()).all(|r| (0..a.ncols()).all(|c| r == c || a[(r, c)] == 0.0));
    let predict = if diagonal {
        2.0 * n * n
    } else {
        3.0 * n * n * n
    };
    let rows = (0..problem.n_sensors())
        .map(|i| problem.rows.dim(i))
        .sum::<usize>() as f64
        / problem.n_sensors().max(1) as f64;
    let states = if problem.objective.needs_true_error() {
        2.0
    } else {
        1.0
    };
    states * (predict + 8.0 * n * n * rows * problem.slots_per_step as f64)
}

/// A node is cut when its bound exceeds the incumbent by this much (relative):
/// the envelope argument is exact arithmetic, and the rounding of a window's
/// sums is many orders below it.
const PRUNE_MARGIN: f64 = 1e-9;

/// Sliding-window search with window `d`.
#[derive(Clone, Debug)]
pub struct SlidingWindow {
    window: usize,
    max_nodes: u64,
    prune: bool,
}

impl SlidingWindow {
    /// A window of `d ≥ 1` slots; `max_nodes` bounds the nodes of one window.
    pub fn new(window: usize, max_nodes: u64) -> Result<Self, ScheduleError> {
        if window == 0 {
            return Err(ScheduleError::Failed(
                "sliding: window must be at least 1".into(),
            ));
        }
        Ok(SlidingWindow {
            window,
            max_nodes,
            prune: true,
        })
    }

    /// The same search without pruning: every node of every window is
    /// evaluated (the reference the pruned search is tested against).
    pub fn plain(mut self) -> Self {
        self.prune = false;
        self
    }

    /// The window `d`.
    pub fn window(&self) -> usize {
        self.window
    }
}

/// One level of the window's tree: for every node of the level in
/// lexicographic order, the covariances after that slot, the slot's own cost
/// (valid when `done`), and the path cost from the window's root (`+∞` for
/// nodes the current window did not reach).
#[derive(Default)]
struct Level {
    covs: Vec<f64>,
    cost: Vec<f64>,
    done: Vec<bool>,
    cum: Vec<f64>,
    /// Choices per parent at this level (the branching of its slot).
    branch: usize,
}

impl Level {
    /// Resizes to `len` nodes of state length `nn`, none computed; reuses
    /// the buffers' capacity.
    fn reset(&mut self, len: usize, nn: usize, branch: usize) {
        self.covs.resize(len * nn, 0.0);
        self.cost.resize(len, 0.0);
        self.done.clear();
        self.done.resize(len, false);
        self.cum.resize(len, f64::INFINITY);
        self.branch = branch;
    }

    fn len(&self) -> usize {
        self.done.len()
    }
}

/// Everything one schedule run needs, allocated once.
struct Tree {
    nn: usize,
    root: Vec<f64>,
    levels: Vec<Level>,
    /// Levels in use (the window's depth once built).
    depth: usize,
    /// Node index per level of the best path of the last window.
    best_path: Vec<usize>,
    /// Envelope covariances and per-level lower bounds (suffix sums).
    env: Vec<f64>,
    env_next: Vec<f64>,
    rest: Vec<f64>,
    evaluations: u64,
    envelope_steps: u64,
    pruned: u64,
}

impl Tree {
    /// Computes node `x` of level `j` (window starting at slot `t`) from its
    /// parent unless already done.
    fn ensure(&mut self, problem: &Problem, ws: &mut CovWorkspace, t: usize, j: usize, x: usize) {
        let nn = self.nn;
        if self.levels[j].done[x] {
            return;
        }
        let branch = self.levels[j].branch;
        let sel = &problem.choices(t + j)[x % branch];
        let (above, below) = self.levels.split_at_mut(j);
        let lv = &mut below[0];
        let parent: &[f64] = if j == 0 {
            &self.root
        } else {
            let p = x / branch;
            &above[j - 1].covs[p * nn..(p + 1) * nn]
        };
        lv.cost[x] = problem.step(ws, t + j, parent, sel, &mut lv.covs[x * nn..(x + 1) * nn]);
        lv.done[x] = true;
        self.evaluations += 1;
    }

    /// Path cost of node `x` at level `j` from its parent's (same sum as the
    /// plain search: parent's path cost plus the node's slot cost).
    fn cum_of(&self, j: usize, x: usize) -> f64 {
        let lv = &self.levels[j];
        if j == 0 {
            lv.cost[x]
        } else {
            self.levels[j - 1].cum[x / lv.branch] + lv.cost[x]
        }
    }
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
            .saturating_mul(nn as u64 + 3)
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
        // The worst case of the whole plan, K windows of C + … + C^d steps
        // (pruning saves most of it on small models, but on a feeder of
        // hundreds of states one step costs as much as a paper plan).
        let steps = horizon as f64
            * (1..=d as u32)
                .map(|m| (c_max as f64).powi(m as i32))
                .sum::<f64>();
        let flops = steps * step_flops(problem);
        if flops > MAX_FLOPS {
            return Err(ScheduleError::TooLarge(format!(
                "sliding-d{}: up to {:.1e} covariance steps of about {:.1e} floating-point                  operations each (K = {horizon}, {c_max} choices a slot, n = {n}) exceed the                  limit of {MAX_FLOPS:.0e}; use a smaller --window or greedy",
                self.window,
                steps,
                step_flops(problem),
            )));
        }

        // Pruning needs slot costs ≥ 0; the envelope bound also needs them
        // monotone in P, which the true-error state is not.
        let prune = self.prune && bounds::weights_are_psd(problem);
        let envelope = prune && !problem.objective.needs_true_error();
        let all = if envelope {
            bounds::all_available(problem)
        } else {
            Vec::new()
        };

        let mut ws = CovWorkspace::new(n);
        let mut tree = Tree {
            nn,
            root: problem.initial_state(),
            levels: (0..d).map(|_| Level::default()).collect(),
            depth: 0,
            best_path: Vec::with_capacity(d),
            env: vec![0.0; nn],
            env_next: vec![0.0; nn],
            rest: vec![0.0; d],
            evaluations: 0,
            envelope_steps: 0,
            pruned: 0,
        };
        let mut slots = Vec::with_capacity(horizon);

        for t in 0..horizon {
            let w = d.min(horizon - t);
            // Grow the tree to depth w (the first window builds all levels,
            // later ones only the last); new nodes are not computed yet.
            while tree.depth < w {
                let j = tree.depth;
                let parents = if j == 0 { 1 } else { tree.levels[j - 1].len() };
                let branch = problem.choices(t + j).len();
                tree.levels[j].reset(parents * branch, nn, branch);
                tree.depth += 1;
            }
            for lv in &mut tree.levels[..w] {
                lv.cum.fill(f64::INFINITY);
            }

            // Lower bounds on the slot costs of levels j+1..w of this window.
            tree.rest.fill(0.0);
            if envelope {
                // Slot costs of the envelope X_{j+1} = f_All(X_j), X_0 = root,
                // then rest[j] = Σ_{i>j} of them (clamped at 0: still valid).
                tree.env.copy_from_slice(&tree.root);
                for j in 0..w {
                    let c =
                        problem.step(&mut ws, t + j, &tree.env, &all[t + j], &mut tree.env_next);
                    std::mem::swap(&mut tree.env, &mut tree.env_next);
                    tree.rest[j] = c;
                }
                tree.envelope_steps += w as u64;
                let mut acc = 0.0;
                for j in (0..w).rev() {
                    let c = tree.rest[j];
                    tree.rest[j] = acc;
                    acc += c.max(0.0);
                }
            }

            // Incumbent: the last window's best path (its nodes are stored),
            // completed by the best child at each level it does not reach.
            let limit = if prune {
                let mut cum = 0.0;
                let mut parent = 0usize;
                for j in 0..w {
                    let branch = tree.levels[j].branch;
                    let x = if j < tree.best_path.len() {
                        tree.best_path[j]
                    } else {
                        let mut best = parent * branch;
                        for x in parent * branch..(parent + 1) * branch {
                            tree.ensure(problem, &mut ws, t, j, x);
                            if tree.levels[j].cost[x] < tree.levels[j].cost[best] {
                                best = x;
                            }
                        }
                        best
                    };
                    tree.ensure(problem, &mut ws, t, j, x);
                    cum += tree.levels[j].cost[x];
                    parent = x;
                }
                cum + PRUNE_MARGIN * cum.abs()
            } else {
                f64::INFINITY
            };

            // Fill the levels in order; children only under surviving nodes.
            for j in 0..w {
                for x in 0..tree.levels[j].len() {
                    let alive = j == 0 || {
                        let p = x / tree.levels[j].branch;
                        let lp = &tree.levels[j - 1];
                        let bound = lp.cum[p] + tree.rest[j - 1];
                        // A NaN cost or incumbent never cuts anything.
                        bound <= limit || bound.is_nan() || limit.is_nan()
                    };
                    if !alive {
                        continue;
                    }
                    tree.ensure(problem, &mut ws, t, j, x);
                    let c = tree.cum_of(j, x);
                    tree.levels[j].cum[x] = c;
                    if j + 1 < w && c + tree.rest[j] > limit {
                        // Its children will not be generated.
                        tree.pruned += 1;
                    }
                }
            }
            let last = &tree.levels[w - 1].cum;
            let mut best = 0;
            for (x, &v) in last.iter().enumerate() {
                if v < last[best] {
                    best = x;
                }
            }
            // The best path, level by level, and its first selection.
            tree.best_path.clear();
            tree.best_path.resize(w, 0);
            let mut x = best;
            for j in (0..w).rev() {
                tree.best_path[j] = x;
                x /= tree.levels[j].branch;
            }
            let first = tree.best_path[0];
            slots.push(problem.choices(t)[first].clone());

            // Slide: the committed child becomes the root; its subtree at
            // level j+1 is the block [first·S, (first+1)·S) and moves to level
            // j (copied into level j's buffer, so no buffer is reallocated);
            // the best path moves with it.
            tree.root
                .copy_from_slice(&tree.levels[0].covs[first * nn..(first + 1) * nn]);
            let mut span = 1usize;
            for j in 0..w - 1 {
                let (lo_lv, hi_lv) = tree.levels.split_at_mut(j + 1);
                let (dst, src) = (&mut lo_lv[j], &hi_lv[0]);
                span *= src.branch;
                let (lo, hi) = (first * span, (first + 1) * span);
                dst.covs.clear();
                dst.covs.extend_from_slice(&src.covs[lo * nn..hi * nn]);
                dst.cost.clear();
                dst.cost.extend_from_slice(&src.cost[lo..hi]);
                dst.done.clear();
                dst.done.extend_from_slice(&src.done[lo..hi]);
                dst.cum.resize(hi - lo, f64::INFINITY);
                dst.branch = src.branch;
                tree.best_path[j] = tree.best_path[j + 1] - lo;
            }
            tree.best_path.truncate(w - 1);
            tree.depth = w - 1;
        }
        let mut s = Schedule::plain(self.label(), slots);
        s.info.insert("window".into(), (self.window as u64).into());
        s.info
            .insert("covariance_evaluations".into(), tree.evaluations.into());
        s.info.insert("pruning".into(), prune.into());
        s.info.insert("nodes_pruned".into(), tree.pruned.into());
        s.info
            .insert("envelope_steps".into(), tree.envelope_steps.into());
        Ok(s)
    }
}
