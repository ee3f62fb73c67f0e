//! The search itself: passes over the tree, level by level, each level
//! expanded in parallel, bounded, filtered by dominance, and tightened by
//! relaxation solves at the nodes where they pay.
//!
//! **Passes.** A pass with threshold `T` searches every node whose proven
//! bound is at most `min(T, incumbent + τ)`, breadth first. When it
//! completes, every schedule cheaper than `T` has been found, so the optimum
//! is at least `min(incumbent, T)`. The exact pass has `T = ∞` and proves
//! the incumbent optimal. The first pass is the exact one under a node
//! budget; when the budget is exceeded (a tree too large to finish soon)
//! passes with `T` between the bound and the target follow, each halving the
//! proven gap, then the exact pass (or the pass at `incumbent / (1 + gap_tol)`
//! that proves the requested gap). Relaxation solves are cached by path and
//! cuts kept per depth, so a later pass pays only for the cheap steps of the
//! nodes an earlier pass saw.
//!
//! **Anytime bound.** At any moment the bound is the largest of the root
//! bound, the last completed pass's and `min(incumbent, min over the open
//! nodes of their bounds)`: every schedule goes through an open node, or a
//! node pruned because its bound exceeded the threshold (`≥` every open
//! bound), or a node dominated by one of these.
//!
//! **Determinism.** Parents are split into chunks of a fixed size and the
//! chunks' children concatenated in order; relaxation solves run on a set of
//! nodes chosen before they start and are applied in order; the incumbent
//! changes only between levels. So the nodes, bounds, counters and the
//! returned schedule do not depend on the number of threads — only a time
//! limit or Ctrl-C, which stop at a point that depends on the clock, do.

use super::bounds::{self, EnvelopeScratch, LookaheadScratch};
use super::dominance;
use super::incumbent::{self, Incumbent};
use super::level::{path_of, Level, NO_MODEL};
use super::progress::{Progress, StopReason, Trace};
use super::{Optimal, Rules, MARGIN};
use crate::kalman::CovWorkspace;
use crate::problem::Problem;
use crate::relax::first_order::Stop;
use crate::relax::sdp::SolveSettings;
use crate::relax::tail::{TailCut, TailRelaxation, TailSolve};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Parents per parallel task. Fixed, so that the children — and so every
/// count — are the same for any number of threads.
const CHUNK: usize = 64;

/// Relaxation solves started together (fixed for the same reason).
const SOLVE_BATCH: usize = 4;

/// Generated nodes the first, exact pass may take (for `n = 3`; scaled by
/// the cost of a step for larger states) before the search turns to passes
/// with lower thresholds.
const DIRECT_BUDGET: f64 = 4.0e6;

/// Counters of one search, reported in `Schedule.info`.
#[derive(Clone, Debug, Default)]
pub(super) struct Stats {
    pub expanded: u64,
    pub generated: u64,
    pub pruned_prefix: u64,
    pub pruned_table: u64,
    pub pruned_all_sensors: u64,
    pub pruned_per_slot: u64,
    pub pruned_lookahead: u64,
    pub pruned_linear: u64,
    pub pruned_cut: u64,
    pub pruned_solve: u64,
    pub pruned_extra: u64,
    pub pruned_stale: u64,
    pub pruned_dominance: u64,
    pub max_level: u64,
    pub incumbent_updates: u64,
    pub solves: u64,
    pub solve_iterations: u64,
    pub solves_cached: u64,
    pub cuts: u64,
    pub dives: u64,
    pub polishes: u64,
    /// Nodes kept at each depth in the last pass.
    pub level_sizes: Vec<u64>,
}

impl Stats {
    pub fn pruned_bound(&self) -> u64 {
        self.pruned_prefix
            + self.pruned_table
            + self.pruned_all_sensors
            + self.pruned_per_slot
            + self.pruned_lookahead
            + self.pruned_linear
            + self.pruned_cut
            + self.pruned_solve
            + self.pruned_extra
            + self.pruned_stale
    }

    fn add(&mut self, o: &Stats) {
        self.expanded += o.expanded;
        self.generated += o.generated;
        self.pruned_prefix += o.pruned_prefix;
        self.pruned_table += o.pruned_table;
        self.pruned_all_sensors += o.pruned_all_sensors;
        self.pruned_per_slot += o.pruned_per_slot;
        self.pruned_linear += o.pruned_linear;
        self.pruned_cut += o.pruned_cut;
        self.pruned_stale += o.pruned_stale;
    }
}

/// What a finished search hands back.
pub(super) struct Outcome {
    pub inc: Incumbent,
    pub lower_bound: f64,
    pub proven: bool,
    pub stopped_by: Option<StopReason>,
    pub stats: Stats,
    pub trace: Trace,
    pub root_bound: f64,
    pub relaxation_bound: Option<f64>,
    pub relaxation_note: Option<String>,
    pub table_window: usize,
    pub monotone: bool,
    pub passes: Vec<(f64, bool)>,
    pub seconds: f64,
}

/// How a pass ended.
enum PassEnd {
    /// Every node below the threshold was searched.
    Complete,
    /// A limit (or Ctrl-C) stopped it.
    Stopped,
    /// The node budget of a direct pass ran out.
    OverBudget,
}

/// A node's relaxation: what a solve (or the cache) gave.
type Solved = Arc<TailSolve>;

struct Search<'a> {
    p: &'a Problem,
    /// The bounding problem (the problem itself but for lqg).
    b: Problem,
    opt: &'a Optimal,
    rules: Rules,
    n: usize,
    sl: usize,
    tau: f64,
    start: Instant,
    all: Vec<Vec<usize>>,
    table: Option<Vec<f64>>,
    table_window: usize,
    tails: Vec<Option<Arc<TailRelaxation>>>,
    relax_on: bool,
    relax_note: Option<String>,
    cuts: Vec<Vec<TailCut>>,
    cache: HashMap<Vec<u32>, Solved>,
    /// Solved tail relaxations that nodes refer to ([`Level::model`]), with
    /// their depth.
    models: Vec<(usize, Solved)>,
    inc: Incumbent,
    stats: Stats,
    trace: Trace,
    /// Largest proven bound so far.
    lb: f64,
    pass: u32,
    stop: Option<StopReason>,
    /// Flop estimates of the work done by steps and by solves, for the
    /// solve budget (counts, not time, so the choice is deterministic).
    step_work: f64,
    solve_work: f64,
    /// Threshold of the current pass.
    t_pass: f64,
    /// Dives already polished (a path is polished once).
    polished: std::collections::HashSet<Vec<usize>>,
}

/// Flops of one covariance step (prediction `2n³`, updates `4n²` a row).
fn step_flops(problem: &Problem) -> f64 {
    let n = problem.n() as f64;
    let rows = (0..problem.n_sensors())
        .map(|i| problem.rows.dim(i))
        .sum::<usize>() as f64
        / problem.n_sensors().max(1) as f64;
    let per = if problem.objective.needs_true_error() {
        2.0
    } else {
        1.0
    };
    per * (2.0 * n * n * n + 4.0 * n * n * rows * problem.slots_per_step as f64) + 50.0
}

/// Flops of one relaxed slot of one first-order iteration (about three
/// evaluations of a dozen `n × n` products, plus the allocations).
fn fo_slot_flops(n: usize) -> f64 {
    let n = n as f64;
    3.0 * (14.0 * n * n * n + 3000.0)
}

impl<'a> Search<'a> {
    fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn past_time(&self) -> bool {
        self.opt
            .time_limit
            .is_some_and(|l| self.start.elapsed().as_secs_f64() > l)
    }

    fn interrupted(&self) -> bool {
        self.opt.interruptible && crate::interrupt::interrupted()
    }

    /// The pruning threshold now.
    fn thr(&self) -> f64 {
        self.t_pass.min(self.inc.cost + self.tau)
    }

    /// The target of the search: the incumbent (exact), or the bound that
    /// proves the requested gap.
    fn target(&self) -> f64 {
        match self.opt.gap_tol {
            Some(g) => self.inc.cost / (1.0 + g / 100.0),
            None => f64::INFINITY,
        }
    }

    fn gap_reached(&self) -> bool {
        let Some(g) = self.opt.gap_tol else {
            return false;
        };
        crate::schedule::gap_pct(self.inc.cost, self.lb).is_some_and(|v| v <= g)
    }

    /// Raises the proven bound (never above the incumbent).
    fn raise_bound(&mut self, v: f64) {
        let v = v.min(self.inc.cost);
        if v > self.lb {
            self.lb = v;
        }
    }

    fn record(&mut self, depth: usize) {
        let s = self.elapsed();
        self.trace.record(s, self.inc.cost, self.lb);
        if let Some(obs) = &self.opt.observer {
            obs(&Progress {
                seconds: s,
                incumbent: self.inc.cost,
                bound: self.lb,
                nodes_expanded: self.stats.expanded,
                nodes_per_second: self.stats.generated as f64 / s.max(1e-9),
                pass: self.pass,
                depth,
            });
        }
    }

    fn offer(&mut self, path: &[usize], cost: f64, source: &str) {
        if self.inc.offer(path, cost, source) {
            self.stats.incumbent_updates += 1;
        }
    }

    /// The tail relaxation of depth `d` (built on first use).
    fn tail(&mut self, d: usize) -> Option<Arc<TailRelaxation>> {
        if !self.relax_on {
            return None;
        }
        if self.tails[d].is_none() {
            match TailRelaxation::new(&self.b, d) {
                Ok(t) => self.tails[d] = Some(Arc::new(t)),
                Err(e) => {
                    self.relax_on = false;
                    self.relax_note = Some(format!("relaxation bounds off: {e}"));
                    return None;
                }
            }
        }
        self.tails[d].clone()
    }

    fn ref_settings(&self) -> SolveSettings {
        SolveSettings {
            fo_rel_gap: 1e-5,
            fo_max_iter: 400,
            time_limit: None,
            ..SolveSettings::default()
        }
    }

    fn node_settings(&self) -> SolveSettings {
        SolveSettings {
            fo_rel_gap: 1e-4,
            fo_max_iter: 60,
            time_limit: None,
            ..SolveSettings::default()
        }
    }
}

/// Runs the whole search.
pub(super) fn run(opt: &Optimal, problem: &Problem, rules: Rules) -> Outcome {
    let start = Instant::now();
    let horizon = problem.horizon();
    let n = problem.n();
    let b = problem.bounding_problem();
    let mut rules = rules;
    let lqg = problem.objective.needs_true_error();
    // Every rule needs W_k ⪰ 0 (slot costs ≥ 0, monotone in the bounding
    // state); dominance also needs the cost to be a function of P alone,
    // which the lqg objective is only with a consistent prior.
    let monotone = bounds::weights_are_psd(&b);
    if !monotone {
        rules = Rules {
            seed_incumbent: rules.seed_incumbent,
            seed_relaxed: false,
            ..Rules::none()
        };
    }
    if lqg && !problem.consistent_prior() {
        rules.dominance = false;
    }
    let all = bounds::all_available(problem);
    let mut ws = CovWorkspace::new(n);
    let greedy_path = {
        let s0 = problem.initial_state();
        incumbent::greedy_completion(problem, &mut ws, 0, &s0, 0.0)
    };
    let scale = greedy_path.1.abs().max(f64::MIN_POSITIVE);
    let tau = MARGIN * scale;

    let mut s = Search {
        p: problem,
        b,
        opt,
        rules: rules.clone(),
        n,
        sl: problem.state_len(),
        tau,
        start,
        all,
        table: None,
        table_window: 0,
        tails: vec![None; horizon + 1],
        relax_on: rules.relaxation,
        relax_note: None,
        cuts: vec![Vec::new(); horizon + 1],
        cache: HashMap::new(),
        models: Vec::new(),
        inc: Incumbent::none(),
        stats: Stats::default(),
        trace: Trace::default(),
        lb: 0.0,
        pass: 0,
        stop: None,
        step_work: 0.0,
        solve_work: 0.0,
        t_pass: f64::INFINITY,
        polished: Default::default(),
    };
    if rules.seed_incumbent {
        // A scheduler that refuses the problem seeds nothing; the search
        // does not need it.
        let _ = incumbent::seed(problem, &mut s.inc);
    }
    // The depth table, on the bounding problem.
    if rules.table {
        let w = if rules.table_window > 0 {
            rules.table_window
        } else {
            auto_window(problem)
        };
        s.table_window = w;
        s.table = Some(bounds::depth_table(&s.b, &s.all, w));
    }
    // The root relaxation: the whole-horizon bound, the root's linear
    // model, and the weights for the relaxed seeds.
    let mut root_solve: Option<Solved> = None;
    let mut relaxation_bound = None;
    if s.relax_on {
        if let Some(tail) = s.tail(0) {
            let settings = SolveSettings {
                fo_rel_gap: 1e-6,
                fo_max_iter: 2000,
                ..SolveSettings::default()
            };
            let root_state = s.b.initial_state();
            match tail.solve(&s.b, &root_state, None, &settings, Stop::never()) {
                Ok(sol) => {
                    s.stats.solves += 1;
                    s.stats.solve_iterations += sol.iterations as u64;
                    relaxation_bound = Some(sol.bound);
                    root_solve = Some(Arc::new(sol));
                }
                Err(e) => {
                    s.relax_on = false;
                    s.relax_note = Some(format!("relaxation bounds off: {e}"));
                }
            }
        }
    }
    if rules.seed_relaxed {
        if let Some(rs) = &root_solve {
            seed_from_relaxation(&mut s, rs);
        }
    }
    if s.inc.path.is_empty() {
        // Always have a schedule to return.
        s.offer(&greedy_path.0, greedy_path.1, "greedy");
    }
    let root_bound = s
        .table
        .as_ref()
        .map_or(0.0, |g| g[0])
        .max(relaxation_bound.unwrap_or(0.0))
        .max(0.0);
    s.lb = root_bound.min(s.inc.cost);
    s.record(0);

    let mut passes = Vec::new();
    let mut proven = false;
    let budget = DIRECT_BUDGET * step_flops_paper() / step_flops(problem);
    let mut next_t = f64::INFINITY;
    let mut direct = true;
    loop {
        if s.gap_reached() {
            s.stop = Some(StopReason::GapTol);
            break;
        }
        s.pass += 1;
        s.t_pass = next_t;
        let pass_budget = if direct { Some(budget) } else { None };
        let end = s.pass_once(root_solve.clone(), pass_budget);
        match end {
            PassEnd::Stopped => {
                passes.push((s.t_pass, false));
                break;
            }
            PassEnd::OverBudget => {
                passes.push((s.t_pass, false));
                direct = false;
            }
            PassEnd::Complete => {
                passes.push((s.t_pass, true));
                let t = s.t_pass;
                if t == f64::INFINITY {
                    proven = true;
                    s.lb = s.inc.cost;
                    s.record(horizon);
                    break;
                }
                // Every schedule cheaper than t was found.
                s.raise_bound(t);
                s.record(horizon);
                direct = false;
            }
        }
        if s.stop.is_some() {
            break;
        }
        // The next threshold: halve the proven gap, but go straight to the
        // target once that is closer.
        let g = (s.inc.cost - s.lb).max(0.0);
        let half = s.lb + 0.5 * g;
        let target = s.target();
        next_t = if target.is_finite() && half >= target {
            target
        } else if g <= 2.0 * s.tau || half >= s.inc.cost {
            f64::INFINITY
        } else {
            half
        };
        if next_t.is_finite() && next_t <= s.lb {
            next_t = f64::INFINITY;
        }
    }
    if s.gap_reached() && !proven && s.stop.is_none() {
        s.stop = Some(StopReason::GapTol);
    }
    let lower_bound = if proven {
        s.inc.cost
    } else {
        s.lb.min(s.inc.cost)
    };
    s.lb = lower_bound;
    s.record(0);
    Outcome {
        seconds: s.elapsed(),
        inc: s.inc,
        lower_bound,
        proven,
        stopped_by: if proven { None } else { s.stop },
        stats: s.stats,
        trace: s.trace,
        root_bound,
        relaxation_bound,
        relaxation_note: s.relax_note,
        table_window: s.table_window,
        monotone,
        passes,
    }
}

/// The flops of a step of the paper scenario (`n = 3`, one row), the unit
/// of the direct budget.
fn step_flops_paper() -> f64 {
    2.0 * 27.0 + 4.0 * 9.0 + 50.0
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

/// Seeds from the root relaxation: its weights rounded (argmax per slot
/// and cumulative), each polished on the exact objective.
fn seed_from_relaxation(s: &mut Search<'_>, rs: &TailSolve) {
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
    for (path, name) in [
        (argmax, "relaxed-argmax"),
        (cumulative, "relaxed-sigma-delta"),
    ] {
        let cost = incumbent::path_cost(p, &path);
        s.offer(&path, cost, name);
        s.stats.polishes += 1;
        if let Some((pp, pc)) = incumbent::polished(p, &path) {
            s.offer(&pp, pc, &format!("{name}-polish"));
        }
    }
}

/// What the expansion of part of a level gives.
struct Expanded {
    level: Level,
    stats: Stats,
    /// Smallest bound of a parent that was not expanded (limits).
    open_min: f64,
    halted: bool,
}

impl<'a> Search<'a> {
    /// One pass with threshold `self.t_pass`.
    fn pass_once(&mut self, root_solve: Option<Solved>, budget: Option<f64>) -> PassEnd {
        let horizon = self.p.horizon();
        let n = self.n;
        let nn = n * n;
        let cuts_on = self.relax_on;
        let info_len = if cuts_on { nn } else { 0 };
        let mut level = Level::new(self.sl, info_len);
        level.states.extend_from_slice(&self.p.initial_state());
        level.cost.push(0.0);
        level.lb.push(self.lb);
        level.parent.push(0);
        level.choice.push(0);
        let root_lin = root_solve
            .as_ref()
            .map_or(f64::NEG_INFINITY, |r| r.lin_base);
        level.lin.push(root_lin);
        level.model.push(match root_solve {
            Some(r) => {
                self.models.push((0, r));
                (self.models.len() - 1) as u32
            }
            None => NO_MODEL,
        });
        level.solved.push(true);
        if cuts_on {
            level.info.extend(std::iter::repeat_n(0.0, nn));
        }
        let mut history: Vec<(Vec<u32>, Vec<u32>)> = Vec::with_capacity(horizon);
        let mut level_sizes = Vec::with_capacity(horizon);
        let generated_at_start = self.stats.generated;
        let mut path_buf = Vec::with_capacity(horizon);

        for t in 0..horizon {
            let d = t + 1;
            if let Some(b) = budget {
                if (self.stats.generated - generated_at_start) as f64 > b {
                    self.note_open(&level, f64::INFINITY);
                    return PassEnd::OverBudget;
                }
            }
            if self.past_time() {
                self.stop = Some(StopReason::TimeLimit);
            } else if self.interrupted() {
                self.stop = Some(StopReason::Interrupted);
            } else if self.stats.expanded >= self.opt.max_nodes {
                self.stop = Some(StopReason::MaxNodes);
            }
            if self.stop.is_some() {
                self.note_open(&level, f64::INFINITY);
                return PassEnd::Stopped;
            }
            let tail = if cuts_on && d < horizon {
                self.tail(d)
            } else {
                None
            };
            let thr = self.thr();
            let limit = (self.opt.max_nodes - self.stats.expanded).min(level.len() as u64) as usize;
            let ex = self.expand(&level, t, thr, limit, tail.as_deref());
            self.stats.add(&ex.stats);
            self.step_work += ex.stats.generated as f64 * step_flops(self.p);
            let mut next = ex.level;
            if ex.halted || limit < level.len() {
                if self.stop.is_none() {
                    self.stop = Some(if limit < level.len() {
                        StopReason::MaxNodes
                    } else if self.interrupted() {
                        StopReason::Interrupted
                    } else {
                        StopReason::TimeLimit
                    });
                }
                self.note_open(&next, ex.open_min);
                return PassEnd::Stopped;
            }
            if self.rules.dominance && next.len() > 1 {
                let cap = self.thr();
                let deadline = self
                    .opt
                    .time_limit
                    .map(|l| self.start + std::time::Duration::from_secs_f64(l.max(0.0)));
                let mask = dominance::filter(
                    &next.states,
                    self.sl,
                    &next.cost,
                    n,
                    self.tau,
                    cap,
                    deadline,
                );
                self.stats.pruned_dominance += mask.iter().filter(|&&k| !k).count() as u64;
                next.retain(&mask);
            }
            if d < horizon {
                self.lookahead(&mut next, d);
                if let Some(tail) = &tail {
                    self.solve_level(&mut next, &history, d, tail);
                }
            }
            self.stats.max_level = self.stats.max_level.max(next.len() as u64);
            level_sizes.push(next.len() as u64);
            history.push((
                std::mem::take(&mut next.parent),
                std::mem::take(&mut next.choice),
            ));
            level = next;
            if d == horizon {
                // Leaves, in lexicographic order.
                for y in 0..level.len() {
                    path_of(&history, y, &mut path_buf);
                    let c = level.cost[y];
                    self.offer(&path_buf, c, "search");
                }
            } else if self.rules.dives && level.len() > 0 {
                self.dive(&level, &history, d);
            }
            // The anytime bound: every schedule goes through this level.
            let open = level.lb.iter().fold(f64::INFINITY, |m, &v| m.min(v));
            let thr_now = self.thr();
            let bound = open.min(thr_now).min(self.inc.cost);
            self.raise_bound(bound);
            self.record(d);
            if self.gap_reached() {
                self.stop = Some(StopReason::GapTol);
                self.stats.level_sizes = level_sizes;
                return PassEnd::Stopped;
            }
            if level.len() == 0 {
                break;
            }
        }
        self.stats.level_sizes = level_sizes;
        PassEnd::Complete
    }

    /// Records the bound of a pass stopped with `level` open (and, for
    /// parents not expanded, `open_min`).
    fn note_open(&mut self, level: &Level, open_min: f64) {
        let open = level
            .lb
            .iter()
            .fold(open_min, |m, &v| m.min(v))
            .min(self.thr());
        self.raise_bound(open);
        self.record(0);
    }

    /// Children of the first `limit` parents of `level` (slot `t`), bounded
    /// and cut at `thr`, in order.
    fn expand(
        &self,
        level: &Level,
        t: usize,
        thr: f64,
        limit: usize,
        tail: Option<&TailRelaxation>,
    ) -> Expanded {
        let count = limit.min(level.len());
        let chunks: Vec<(usize, usize)> = (0..count)
            .step_by(CHUNK)
            .map(|lo| (lo, (lo + CHUNK).min(count)))
            .collect();
        let halt = AtomicBool::new(false);
        let parts: Vec<Expanded> = chunks
            .par_iter()
            .map(|&(lo, hi)| {
                if halt.load(Ordering::Relaxed) || self.past_time() || self.interrupted() {
                    halt.store(true, Ordering::Relaxed);
                    let open_min = level.lb[lo..hi]
                        .iter()
                        .fold(f64::INFINITY, |m, &v| m.min(v));
                    return Expanded {
                        level: Level::new(level.stride, level.info_len),
                        stats: Stats::default(),
                        open_min,
                        halted: true,
                    };
                }
                self.expand_range(level, t, thr, lo, hi, tail)
            })
            .collect();
        let mut out = Expanded {
            level: Level::new(level.stride, level.info_len),
            stats: Stats::default(),
            open_min: level.lb[count..]
                .iter()
                .fold(f64::INFINITY, |m, &v| m.min(v)),
            halted: false,
        };
        for part in parts {
            out.stats.add(&part.stats);
            out.open_min = out.open_min.min(part.open_min);
            out.halted |= part.halted;
            out.level.append(part.level);
        }
        out
    }

    fn expand_range(
        &self,
        level: &Level,
        t: usize,
        thr: f64,
        lo: usize,
        hi: usize,
        tail: Option<&TailRelaxation>,
    ) -> Expanded {
        let p = self.p;
        let r = &self.rules;
        let d = t + 1;
        let horizon = p.horizon();
        let sl = self.sl;
        let mut ws = CovWorkspace::new(self.n);
        let mut env_scratch = EnvelopeScratch::new(self.n);
        let mut child = vec![0.0; sl];
        let mut info = vec![0.0; self.n * self.n];
        let mut out = Level::new(level.stride, level.info_len);
        let mut st = Stats::default();
        let choices = p.choices(t);
        let cuts = &self.cuts[d.min(horizon)];
        for x in lo..hi {
            if level.lb[x] > thr {
                st.pruned_stale += 1;
                continue;
            }
            st.expanded += 1;
            let parent = level.state(x);
            for (c, sel) in choices.iter().enumerate() {
                st.generated += 1;
                let cost = level.cost[x] + p.step(&mut ws, t, parent, sel, &mut child);
                let mut lb = level.lb[x];
                if r.prefix {
                    lb = lb.max(cost);
                    if lb > thr {
                        st.pruned_prefix += 1;
                        continue;
                    }
                }
                if let Some(g) = &self.table {
                    lb = lb.max(cost + g[d]);
                    if lb > thr {
                        st.pruned_table += 1;
                        continue;
                    }
                }
                if (r.all_sensors || r.per_slot) && d < horizon {
                    let e = bounds::envelope_bounds(
                        &self.b,
                        &mut ws,
                        &mut env_scratch,
                        &self.all,
                        self.table.as_deref(),
                        d,
                        p.bounding_state(&child),
                        r.per_slot,
                        thr - cost,
                    );
                    if r.all_sensors {
                        lb = lb.max(cost + e.all_sensors);
                        if lb > thr {
                            st.pruned_all_sensors += 1;
                            continue;
                        }
                    }
                    if r.per_slot {
                        lb = lb.max(cost + e.per_slot);
                        if lb > thr {
                            st.pruned_per_slot += 1;
                            continue;
                        }
                    }
                }
                let mut lin = f64::NEG_INFINITY;
                let mi = level.model[x];
                if r.linear && d < horizon && mi != NO_MODEL {
                    let (md, m) = &self.models[mi as usize];
                    lin = level.lin[x] + m.reduced.get(t - md).map_or(0.0, |row| row[c]);
                    lb = lb.max(lin);
                    if lb > thr {
                        st.pruned_linear += 1;
                        continue;
                    }
                }
                let mut have_info = false;
                if let Some(tail) = tail {
                    if tail.information_into(&mut ws, p.bounding_state(&child), &mut info) {
                        have_info = true;
                        for cut in cuts {
                            lb = lb.max(cost + cut.at_slice(&info));
                        }
                    }
                    if lb > thr {
                        st.pruned_cut += 1;
                        continue;
                    }
                }
                out.states.extend_from_slice(&child);
                out.cost.push(cost);
                out.lb.push(lb);
                out.parent.push(x as u32);
                out.choice.push(c as u32);
                out.model.push(if lin.is_finite() { mi } else { NO_MODEL });
                out.lin.push(lin);
                out.solved.push(false);
                if out.info_len > 0 {
                    if have_info {
                        out.info.extend_from_slice(&info);
                    } else {
                        // NaN: no cut is ever evaluated at this node.
                        out.info.extend(std::iter::repeat_n(f64::NAN, out.info_len));
                    }
                }
            }
        }
        Expanded {
            level: out,
            stats: st,
            open_min: f64::INFINITY,
            halted: false,
        }
    }

    /// The look-ahead bound (and the external one) on every node of a level.
    fn lookahead(&mut self, level: &mut Level, d: usize) {
        let depth = self.rules.lookahead;
        if depth == 0 && self.opt.extra_bound.is_none() {
            return;
        }
        let thr = self.thr();
        let count = level.len();
        let chunks: Vec<(usize, usize)> = (0..count)
            .step_by(CHUNK)
            .map(|lo| (lo, (lo + CHUNK).min(count)))
            .collect();
        let lv = &*level;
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
        let mut mask = vec![true; count];
        for (y, (lb, why)) in results.into_iter().flatten().enumerate() {
            level.lb[y] = lb;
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

    /// Relaxation solves at depth `d`: the node with the smallest bound
    /// (for the level's cuts), then more in order of their bounds while the
    /// solves' share of the work allows; their cuts are then applied to the
    /// whole level.
    fn solve_level(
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
                && (!self.rules.node_solves || self.solve_work > self.step_work + 50.0 * fo_cost)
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
        for (y, &keep) in mask.iter().enumerate() {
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
    fn dive(&mut self, level: &Level, history: &[(Vec<u32>, Vec<u32>)], d: usize) {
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
