//! The exact optimal schedule by branch and bound, with a certificate
//! (`--scheduler optimal`).
//!
//! The tree of schedules is searched level by level (breadth first, one
//! depth at a time, nodes of a level kept in lexicographic order of their
//! paths), which is the natural order for dominance between nodes at the same
//! depth (Vitus et al. 2012). A node is a prefix `i_1 … i_t` with its
//! covariance `P_t` and cost so far `Σ_{k≤t} trace(W_k P_k)`, both computed by
//! [`Problem::step`] along the prefix exactly as brute force does, so costs
//! agree bit for bit.
//!
//! Each child goes through, cheapest first: the prefix rule (its cost so far
//! already exceeds the incumbent), the depth table `G_t`, the envelope
//! bounds when enabled (all sensors in every remaining slot; the per-slot
//! minimum), then — for the whole level — dominance, then the look-ahead
//! bound and an optional external [`NodeBound`] (the hook for the SDP
//! relaxation from a node). The validity argument of each is in
//! [`bounds`] and [`dominance`]. A node is cut by a bound only when the bound
//! exceeds the incumbent by more than `τ = 1e-9 ×` the cost scale, so the
//! lexicographically first floating-point optimum — the answer brute force
//! gives — is never cut, even when the incumbent ties with it.
//!
//! The incumbent starts as the best of greedy and sliding windows with small
//! `d`, and after each level a greedy completion of the most promising node
//! may improve it. When `max_nodes` or `time_limit` stops the search, the
//! incumbent is returned with the proven lower bound `min(incumbent, min over
//! open nodes of their bounds)` and `optimal = false`. Memory: the covariances
//! of one level at a time, plus a parent pointer and choice per surviving node
//! of every level for the paths.

pub mod bounds;
pub mod dominance;

use super::{Schedule, ScheduleError, Scheduler};
use crate::kalman::CovWorkspace;
use crate::problem::{Problem, Selection};
use bounds::{EnvelopeScratch, LookaheadScratch, NodeBound};
use serde_json::Value;
use std::sync::Arc;
use std::time::Instant;

/// Relative cost margin of every prune (see the module doc).
pub const MARGIN: f64 = 1e-9;

/// Which pruning rules the search uses. Each can be switched on or off
/// alone, which the tests use to check every rule against brute force on its
/// own; the defaults are the fastest set measured on the paper scenario
/// (dominance does nearly all the work there).
#[derive(Clone, Debug)]
pub struct Rules {
    /// Cut a node whose cost so far exceeds the incumbent (remaining cost ≥ 0).
    pub prefix: bool,
    /// Rule (a): remaining cost ≥ its value with every available sensor
    /// reporting in every remaining slot.
    pub all_sensors: bool,
    /// Per-slot minimum from the node's all-sensor envelope.
    pub per_slot: bool,
    /// The depth table `G_t` from the root envelope, window `table_window`
    /// (0 = choose from the branching so a window has ≈ 20 000 leaves).
    pub table: bool,
    /// Window of the depth table (0 = automatic).
    pub table_window: usize,
    /// Look-ahead depth from the node's own covariance, table as tail
    /// (0 = off).
    pub lookahead: usize,
    /// Dominance between nodes at the same depth.
    pub dominance: bool,
    /// Seed the incumbent with greedy and sliding windows with small `d`.
    pub seed_incumbent: bool,
    /// After each level, complete the best node greedily to improve the
    /// incumbent.
    pub dives: bool,
}

impl Default for Rules {
    fn default() -> Self {
        Rules {
            prefix: true,
            // Valid and tested, but on the paper scenario they cut nothing
            // the depth table and look-ahead do not, at O(K·C) steps a child.
            all_sensors: false,
            per_slot: false,
            table: true,
            table_window: 0,
            lookahead: 2,
            dominance: true,
            seed_incumbent: true,
            dives: true,
        }
    }
}

impl Rules {
    /// Every rule off: plain breadth-first enumeration (for tests).
    pub fn none() -> Self {
        Rules {
            prefix: false,
            all_sensors: false,
            per_slot: false,
            table: false,
            table_window: 0,
            lookahead: 0,
            dominance: false,
            seed_incumbent: false,
            dives: false,
        }
    }
}

/// Branch and bound for the exact optimum.
#[derive(Clone)]
pub struct Optimal {
    /// Stop after this many expanded nodes.
    pub max_nodes: u64,
    /// Stop after this many seconds.
    pub time_limit: Option<f64>,
    /// The pruning rules.
    pub rules: Rules,
    /// An extra node bound (e.g. the SDP relaxation from a node), used after
    /// the built-in ones on nodes that survive them.
    pub extra_bound: Option<Arc<dyn NodeBound>>,
}

impl std::fmt::Debug for Optimal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Optimal")
            .field("max_nodes", &self.max_nodes)
            .field("time_limit", &self.time_limit)
            .field("rules", &self.rules)
            .field(
                "extra_bound",
                &self.extra_bound.as_ref().map(|b| b.name().to_string()),
            )
            .finish()
    }
}

impl Optimal {
    /// The search with every rule on.
    pub fn new(max_nodes: u64, time_limit: Option<f64>) -> Self {
        Optimal {
            max_nodes,
            time_limit,
            rules: Rules::default(),
            extra_bound: None,
        }
    }

    /// The same search with other rules.
    pub fn with_rules(mut self, rules: Rules) -> Self {
        self.rules = rules;
        self
    }

    fn past_time_limit(&self, start: Instant) -> bool {
        self.time_limit
            .is_some_and(|limit| start.elapsed().as_secs_f64() > limit)
    }

    /// The same search with an extra node bound.
    pub fn with_bound(mut self, bound: Arc<dyn NodeBound>) -> Self {
        self.extra_bound = Some(bound);
        self
    }
}

/// Counters of one search, reported in `Schedule.info`.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    /// Nodes whose children were generated.
    pub expanded: u64,
    /// Children generated (covariance steps of the tree itself).
    pub generated: u64,
    /// Cut because the cost so far exceeds the incumbent.
    pub pruned_prefix: u64,
    /// Cut by the depth table.
    pub pruned_table: u64,
    /// Cut by rule (a), all sensors in every remaining slot.
    pub pruned_all_sensors: u64,
    /// Cut by the per-slot envelope bound.
    pub pruned_per_slot: u64,
    /// Cut by the look-ahead bound.
    pub pruned_lookahead: u64,
    /// Cut by the external bound.
    pub pruned_extra: u64,
    /// Cut when expanded, because the incumbent had improved past the
    /// bound it was kept with.
    pub pruned_stale: u64,
    /// Cut by dominance.
    pub pruned_dominance: u64,
    /// Largest level kept.
    pub max_level: u64,
    /// Times the incumbent improved during the search.
    pub incumbent_updates: u64,
    /// Nodes kept at each depth.
    pub level_sizes: Vec<u64>,
}

impl Stats {
    fn pruned_bound(&self) -> u64 {
        self.pruned_prefix
            + self.pruned_table
            + self.pruned_all_sensors
            + self.pruned_per_slot
            + self.pruned_lookahead
            + self.pruned_extra
            + self.pruned_stale
    }
}

/// The best complete schedule known: choice indices per slot and cost.
#[derive(Clone, Debug)]
struct Incumbent {
    path: Vec<usize>,
    cost: f64,
    source: String,
}

impl Incumbent {
    /// Brute force's order: lower cost, then lexicographically first.
    fn offer(&mut self, path: &[usize], cost: f64, source: &str) -> bool {
        let better = cost < self.cost || (cost == self.cost && path < self.path.as_slice());
        if better {
            self.path = path.to_vec();
            self.cost = cost;
            self.source = source.to_string();
        }
        better
    }
}

/// One level of the tree: the nodes kept at a depth, in lexicographic order.
#[derive(Default)]
struct Level {
    covs: Vec<f64>,
    cost: Vec<f64>,
    /// Proven lower bound on the total cost of any schedule through the node.
    lb: Vec<f64>,
    parent: Vec<u32>,
    choice: Vec<u32>,
}

impl Level {
    fn len(&self) -> usize {
        self.cost.len()
    }

    /// Keeps the nodes of `mask`, in order.
    fn retain(&mut self, mask: &[bool], nn: usize) {
        let mut w = 0;
        for (r, &keep) in mask.iter().enumerate() {
            if keep {
                if w != r {
                    self.covs.copy_within(r * nn..(r + 1) * nn, w * nn);
                    self.cost[w] = self.cost[r];
                    self.lb[w] = self.lb[r];
                    self.parent[w] = self.parent[r];
                    self.choice[w] = self.choice[r];
                }
                w += 1;
            }
        }
        self.covs.truncate(w * nn);
        self.cost.truncate(w);
        self.lb.truncate(w);
        self.parent.truncate(w);
        self.choice.truncate(w);
    }
}

/// Window of the depth table: the largest `d` with `C^d ≤ 20 000`.
fn auto_window(problem: &Problem) -> usize {
    let c = (0..problem.horizon())
        .map(|k| problem.choices(k).len())
        .max()
        .unwrap_or(1)
        .max(2) as f64;
    ((20_000f64).ln() / c.ln()).floor().max(1.0) as usize
}

impl Scheduler for Optimal {
    fn label(&self) -> String {
        "optimal".into()
    }

    fn schedule(&self, problem: &Problem) -> Result<Schedule, ScheduleError> {
        if problem.objective.needs_true_error() {
            // The planning state is then [P, P̃]; P̃ follows the filter's gains
            // and is not monotone in P, so neither the bounds nor dominance
            // below are valid for it.
            return Err(ScheduleError::TooLarge(
                "optimal: the lqg objective (true error moment) has no valid pruning bound here; \
                 use --scheduler sliding-dN or brute-force, or --objective trace"
                    .into(),
            ));
        }
        let start = Instant::now();
        let horizon = problem.horizon();
        let n = problem.n();
        let nn = n * n;
        let mut rules = self.rules.clone();
        // Lqg is refused before this point, so its weights never reach here.
        let monotone = bounds::weights_are_psd(problem);
        if !monotone {
            // No rule is valid without W_k ⪰ 0: enumerate.
            rules = Rules {
                seed_incumbent: rules.seed_incumbent,
                ..Rules::none()
            };
        }
        let mut ws = CovWorkspace::new(n);
        let all = bounds::all_available(problem);

        // Cost scale for the margin: the greedy cost (always finite).
        let greedy = super::greedy::Greedy.schedule(problem)?;
        let scale = problem.cost_of(&greedy.slots).abs().max(f64::MIN_POSITIVE);
        let tau = MARGIN * scale;

        let mut inc = Incumbent {
            path: Vec::new(),
            cost: f64::INFINITY,
            source: "none".into(),
        };
        if rules.seed_incumbent {
            seed(problem, &mut inc)?;
        }
        let table_window = if rules.table_window > 0 {
            rules.table_window
        } else {
            auto_window(problem)
        };
        let table = (rules.table || rules.lookahead > 0)
            .then(|| bounds::depth_table(problem, &all, table_window));
        let table_ref = if rules.table { table.as_deref() } else { None };
        let root_bound = table_ref.map_or(0.0, |g| g[0]);

        let mut stats = Stats::default();
        let mut env_scratch = EnvelopeScratch::new(n);
        let mut look_scratch = LookaheadScratch::new(n, rules.lookahead);
        let mut history: Vec<(Vec<u32>, Vec<u32>)> = Vec::with_capacity(horizon);
        let mut level = Level {
            covs: problem.model.p0.as_slice().to_vec(),
            cost: vec![0.0],
            lb: vec![root_bound],
            parent: vec![0],
            choice: vec![0],
        };
        let mut stopped_by: Option<&'static str> = None;
        let mut open_bound = f64::INFINITY;
        let mut child = vec![0.0; nn];
        let mut path_buf = Vec::with_capacity(horizon);

        'levels: for t in 0..horizon {
            let choices = problem.choices(t);
            let mut next = Level::default();
            let threshold = |inc: &Incumbent| inc.cost + tau;
            for x in 0..level.len() {
                if stats.expanded >= self.max_nodes {
                    stopped_by = Some("max_nodes");
                } else if stats.expanded % 64 == 0 && self.past_time_limit(start) {
                    stopped_by = Some("time_limit");
                }
                if stopped_by.is_some() {
                    // Open: the unexpanded rest of this level and the children so far.
                    open_bound = level.lb[x..]
                        .iter()
                        .chain(&next.lb)
                        .fold(f64::INFINITY, |m, &v| m.min(v));
                    break 'levels;
                }
                let thr = threshold(&inc);
                if level.lb[x] > thr {
                    // The incumbent improved since this node was kept.
                    stats.pruned_stale += 1;
                    continue;
                }
                stats.expanded += 1;
                let parent_cov = &level.covs[x * nn..(x + 1) * nn];
                for (c, sel) in choices.iter().enumerate() {
                    stats.generated += 1;
                    let cost =
                        level.cost[x] + problem.step(&mut ws, t, parent_cov, sel, &mut child);
                    let d = t + 1;
                    let mut lb = cost;
                    if rules.prefix && lb > thr {
                        stats.pruned_prefix += 1;
                        continue;
                    }
                    if let Some(g) = table_ref {
                        lb = lb.max(cost + g[d]);
                        if lb > thr {
                            stats.pruned_table += 1;
                            continue;
                        }
                    }
                    if rules.all_sensors || rules.per_slot {
                        let e = bounds::envelope_bounds(
                            problem,
                            &mut ws,
                            &mut env_scratch,
                            &all,
                            table_ref,
                            d,
                            &child,
                            rules.per_slot,
                            thr - cost,
                        );
                        if rules.all_sensors {
                            lb = lb.max(cost + e.all_sensors);
                            if lb > thr {
                                stats.pruned_all_sensors += 1;
                                continue;
                            }
                        }
                        if rules.per_slot {
                            lb = lb.max(cost + e.per_slot);
                            if lb > thr {
                                stats.pruned_per_slot += 1;
                                continue;
                            }
                        }
                    }
                    next.covs.extend_from_slice(&child);
                    next.cost.push(cost);
                    next.lb.push(lb);
                    next.parent.push(x as u32);
                    next.choice.push(c as u32);
                }
            }
            let depth = t + 1;
            if rules.dominance && next.len() > 1 {
                let cap = inc.cost + tau;
                let deadline = self
                    .time_limit
                    .map(|l| start + std::time::Duration::from_secs_f64(l.max(0.0)));
                let mask = dominance::filter(&next.covs, &next.cost, n, tau, cap, deadline);
                stats.pruned_dominance += mask.iter().filter(|&&k| !k).count() as u64;
                next.retain(&mask, nn);
            }
            if rules.lookahead > 0 || self.extra_bound.is_some() {
                let thr = threshold(&inc);
                let mut mask = vec![true; next.len()];
                for (y, keep) in mask.iter_mut().enumerate() {
                    if y % 64 == 0 && self.past_time_limit(start) {
                        // Keep the rest with the bounds they have; the
                        // expansion loop reports the stop.
                        break;
                    }
                    let cov = &next.covs[y * nn..(y + 1) * nn];
                    let cost = next.cost[y];
                    if rules.lookahead > 0 {
                        let v = bounds::lookahead_bound(
                            problem,
                            &mut ws,
                            &mut look_scratch,
                            table.as_deref(),
                            depth,
                            cov,
                            rules.lookahead,
                            thr - cost,
                        );
                        next.lb[y] = next.lb[y].max(cost + v);
                        if next.lb[y] > thr {
                            stats.pruned_lookahead += 1;
                            *keep = false;
                            continue;
                        }
                    }
                    if let Some(b) = &self.extra_bound {
                        if let Some(v) = b.remaining(problem, depth, cov) {
                            next.lb[y] = next.lb[y].max(cost + v);
                            if next.lb[y] > thr {
                                stats.pruned_extra += 1;
                                *keep = false;
                            }
                        }
                    }
                }
                next.retain(&mask, nn);
            }
            stats.max_level = stats.max_level.max(next.len() as u64);
            stats.level_sizes.push(next.len() as u64);
            history.push((
                std::mem::take(&mut next.parent),
                std::mem::take(&mut next.choice),
            ));
            level = next;

            if depth == horizon {
                // Leaves: offer each, in lexicographic order.
                for y in 0..level.len() {
                    path_of(&history, y, &mut path_buf);
                    if inc.offer(&path_buf, level.cost[y], "search") {
                        stats.incumbent_updates += 1;
                    }
                }
            } else if rules.dives && level.len() > 0 {
                let best = (0..level.len())
                    .min_by(|&a, &b| level.lb[a].total_cmp(&level.lb[b]))
                    .expect("nonempty level");
                path_of(&history, best, &mut path_buf);
                let (tail, cost) = greedy_completion(
                    problem,
                    &mut ws,
                    depth,
                    &level.covs[best * nn..(best + 1) * nn],
                    level.cost[best],
                );
                path_buf.extend_from_slice(&tail);
                if inc.offer(&path_buf, cost, "dive") {
                    stats.incumbent_updates += 1;
                }
            }
            if level.len() == 0 {
                break;
            }
        }

        if inc.path.is_empty() {
            // Only possible when a limit stopped a search seeded with nothing.
            let (path, cost) = (
                choice_path(problem, &greedy.slots),
                problem.cost_of(&greedy.slots),
            );
            inc.offer(&path, cost, "greedy");
        }
        let proven = stopped_by.is_none();
        let lower_bound = if proven {
            inc.cost
        } else {
            open_bound.min(inc.cost)
        };
        let gap_pct = if inc.cost > 0.0 {
            100.0 * (inc.cost - lower_bound) / inc.cost
        } else {
            0.0
        };
        let slots: Vec<Selection> = inc
            .path
            .iter()
            .enumerate()
            .map(|(k, &c)| problem.choices(k)[c].clone())
            .collect();
        let mut s = Schedule::plain(self.label(), slots);
        s.lower_bound = Some(lower_bound);
        let info = &mut s.info;
        info.insert("optimal".into(), proven.into());
        info.insert("cost".into(), inc.cost.into());
        info.insert("lower_bound".into(), lower_bound.into());
        info.insert("gap_pct".into(), gap_pct.into());
        info.insert(
            "stopped_by".into(),
            stopped_by.map_or(Value::Null, |v| v.into()),
        );
        info.insert(
            "search_seconds".into(),
            start.elapsed().as_secs_f64().into(),
        );
        info.insert("nodes_expanded".into(), stats.expanded.into());
        info.insert("nodes_generated".into(), stats.generated.into());
        info.insert("nodes_pruned_bound".into(), stats.pruned_bound().into());
        info.insert(
            "nodes_pruned_bound_prefix".into(),
            stats.pruned_prefix.into(),
        );
        info.insert("nodes_pruned_bound_table".into(), stats.pruned_table.into());
        info.insert(
            "nodes_pruned_bound_all_sensors".into(),
            stats.pruned_all_sensors.into(),
        );
        info.insert(
            "nodes_pruned_bound_per_slot".into(),
            stats.pruned_per_slot.into(),
        );
        info.insert(
            "nodes_pruned_bound_lookahead".into(),
            stats.pruned_lookahead.into(),
        );
        info.insert("nodes_pruned_bound_stale".into(), stats.pruned_stale.into());
        if let Some(b) = &self.extra_bound {
            info.insert(
                format!("nodes_pruned_bound_{}", b.name()),
                stats.pruned_extra.into(),
            );
        }
        info.insert(
            "nodes_pruned_dominance".into(),
            stats.pruned_dominance.into(),
        );
        info.insert("max_level_size".into(), stats.max_level.into());
        info.insert("level_sizes".into(), stats.level_sizes.clone().into());
        info.insert("root_bound".into(), root_bound.into());
        info.insert("table_window".into(), (table_window as u64).into());
        info.insert("incumbent_source".into(), inc.source.clone().into());
        info.insert("incumbent_updates".into(), stats.incumbent_updates.into());
        info.insert("monotone_objective".into(), monotone.into());
        Ok(s)
    }
}

/// The choice indices of node `y` of the deepest level in `history`.
fn path_of(history: &[(Vec<u32>, Vec<u32>)], y: usize, out: &mut Vec<usize>) {
    out.clear();
    let mut y = y;
    for (parent, choice) in history.iter().rev() {
        out.push(choice[y] as usize);
        y = parent[y] as usize;
    }
    out.reverse();
}

/// Choice indices of a schedule given as selections.
fn choice_path(problem: &Problem, slots: &[Selection]) -> Vec<usize> {
    slots
        .iter()
        .enumerate()
        .map(|(k, sel)| {
            problem
                .choices(k)
                .iter()
                .position(|c| c == sel)
                .expect("a scheduler returns admissible selections")
        })
        .collect()
}

/// Greedy completion from a node: choice indices and total cost (summed in
/// the same order as along a path of the tree).
fn greedy_completion(
    problem: &Problem,
    ws: &mut CovWorkspace,
    depth: usize,
    p: &[f64],
    cost: f64,
) -> (Vec<usize>, f64) {
    let nn = p.len();
    let mut cur = p.to_vec();
    let mut cand = vec![0.0; nn];
    let mut best_p = vec![0.0; nn];
    let mut total = cost;
    let mut out = Vec::new();
    for k in depth..problem.horizon() {
        let mut best: Option<(f64, usize)> = None;
        for (c, sel) in problem.choices(k).iter().enumerate() {
            let v = problem.step(ws, k, &cur, sel, &mut cand);
            if best.is_none_or(|(b, _)| v < b) {
                best = Some((v, c));
                best_p.copy_from_slice(&cand);
            }
        }
        let (v, c) = best.expect("validated: every slot has a choice");
        total += v;
        out.push(c);
        std::mem::swap(&mut cur, &mut best_p);
    }
    (out, total)
}

/// Seeds the incumbent with greedy and sliding windows whose windows have at
/// most a few thousand leaves.
fn seed(problem: &Problem, inc: &mut Incumbent) -> Result<(), ScheduleError> {
    let c = (0..problem.horizon())
        .map(|k| problem.choices(k).len())
        .max()
        .unwrap_or(1)
        .max(2) as u64;
    let mut cands: Vec<Box<dyn Scheduler>> = vec![Box::new(super::greedy::Greedy)];
    let mut d = 2usize;
    while d <= 6 && super::saturating_pow(c, d as u64) <= 5_000 {
        cands.push(Box::new(super::sliding_window::SlidingWindow::new(
            d,
            u64::MAX,
        )?));
        d += 1;
    }
    for s in cands {
        let sched = match s.schedule(problem) {
            Ok(x) => x,
            Err(ScheduleError::TooLarge(_)) => continue,
            Err(e) => return Err(e),
        };
        let path = choice_path(problem, &sched.slots);
        inc.offer(&path, problem.cost_of(&sched.slots), &s.label());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_incumbent_orders_like_brute_force() {
        let mut inc = Incumbent {
            path: vec![1, 0],
            cost: 2.0,
            source: "a".into(),
        };
        assert!(!inc.offer(&[0, 1], 2.5, "worse"));
        assert!(inc.offer(&[0, 1], 2.0, "tie, earlier"));
        assert!(!inc.offer(&[1, 1], 2.0, "tie, later"));
        assert!(inc.offer(&[2, 2], 1.0, "better"));
        assert_eq!((inc.path.as_slice(), inc.cost), (&[2usize, 2][..], 1.0));
    }

    #[test]
    fn paths_follow_parent_pointers() {
        // Depth 1: nodes (choice 0), (choice 2); depth 2: children of node 1.
        let history = vec![(vec![0, 0], vec![0, 2]), (vec![1, 1, 0], vec![0, 1, 2])];
        let mut out = Vec::new();
        path_of(&history, 1, &mut out);
        assert_eq!(out, vec![2, 1]);
        path_of(&history, 2, &mut out);
        assert_eq!(out, vec![0, 2]);
    }

    #[test]
    fn level_retain_keeps_order() {
        let mut l = Level {
            covs: vec![1.0, 2.0, 3.0],
            cost: vec![1.0, 2.0, 3.0],
            lb: vec![1.0, 2.0, 3.0],
            parent: vec![0, 1, 2],
            choice: vec![5, 6, 7],
        };
        l.retain(&[true, false, true], 1);
        assert_eq!(l.covs, vec![1.0, 3.0]);
        assert_eq!(l.choice, vec![5, 7]);
    }
}
