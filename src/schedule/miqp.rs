//! The mixed-integer formulation of Dutta, Wilde & Smith (2023) as a second
//! exact scheduler: the Kalman filter's error is the smallest error of any
//! linear estimator, so a schedule's cost is the minimum over the estimator's
//! coefficients of a convex quadratic, and the selections enter as 0/1
//! variables that switch coefficients off. gridpoll solves it by its own
//! branch and bound on those variables, each node a continuous relaxation
//! solved by Clarabel ([`formulation`]).
//!
//! Two relaxations of the switch (`--scheduler miqp`, `miqp-perspective`):
//! the big-M constraints of the paper, and the perspective of the noise
//! term, whose root value is exactly `relaxed`'s bound. What this scheduler
//! is for is the comparison: the same problem, a different formulation, its
//! bound and its time to a proof beside `optimal`'s (papers/certified.md).
//! It is not the default exact scheduler, and it refuses horizons whose
//! quadratic would not fit ([`formulation::MAX_HESSIAN_NNZ`]).
//!
//! The search: best first on the node bound, branching on the most
//! fractional selection (`z` nearest ½; ties to the earliest slot, then the
//! lowest sensor), both children solved at once. Each relaxation's `z` is
//! rounded (per slot the admissible selection of largest total `z`) and
//! evaluated exactly for the incumbent, which starts from greedy's schedule
//! (or [`Miqp::start`]).
//! It stops when no open node can beat the incumbent, at `--gap-tol`,
//! `--time-limit`, or after `max_nodes` relaxations, and reports the lowest
//! open bound. After each node it branches on it reports to the same
//! observer as `optimal` (the CLI's progress line, `--checkpoint`'s
//! certificate so far).
//!
//! That bound is Clarabel's node values less a margin for its tolerances
//! ([`formulation`], "How safe the bound is"), not a rounding-safe
//! certificate like `relaxed`'s and `optimal`'s: so it is reported as
//! `solver_bound` and `solver_gap_pct` (with [`SOLVER_BOUND_NOTE`]), never as
//! the schedule's certified `lower_bound`, and no comparison takes it for
//! one. "Optimal" for this search means optimal to that tolerance. Where a
//! `--time-limit` stops it depends on the machine, as for `optimal`;
//! `--max-nodes` (relaxations) is the limit that gives the same result on
//! every run. It keeps no open nodes on disk, so it cannot be resumed.

pub mod formulation;

use super::greedy::Greedy;
use super::{gap_pct, Schedule, ScheduleError, Scheduler};
use crate::model::problem::{Problem, Selection};
use formulation::{Estimation, Form};
use serde_json::Value;
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::Instant;

/// What `solver_bound` is, in the JSON beside it.
pub const SOLVER_BOUND_NOTE: &str = "safe to Clarabel's tolerances only: each node's value less \
     1e-7·(1 + |value|) (1e-4 when almost solved) and its primal-dual gap; not a rounding-safe \
     certificate like lower_bound";

/// The mixed-integer program over the linear estimator's coefficients.
#[derive(Clone, Debug)]
pub struct Miqp {
    /// Which relaxation bounds a node.
    pub form: Form,
    /// Most relaxations solved.
    pub max_nodes: u64,
    /// Wall-clock limit in seconds.
    pub time_limit: Option<f64>,
    /// Stop once the proven gap is at most this many percent.
    pub gap_tol: Option<f64>,
    /// Stop with the incumbent and bound on Ctrl-C (a command's search).
    pub interruptible: bool,
    /// The schedule the search starts from; `None`: greedy's. A start far
    /// from the optimum makes the search find its way there (the tests).
    pub start: Option<Vec<Selection>>,
}

impl Miqp {
    /// The search with relaxation `form` and the limits.
    pub fn new(form: Form, max_nodes: u64, time_limit: Option<f64>) -> Miqp {
        Miqp {
            form,
            max_nodes,
            time_limit,
            gap_tol: None,
            interruptible: false,
            start: None,
        }
    }
}

/// The search a command names: `miqp` (or `miqp-big-m`) and
/// `miqp-perspective`, each with an optional `-gP` gap tolerance in percent
/// (`p` for the decimal point); `None` for any other name.
pub fn from_name(name: &str, opts: &super::SchedulerOptions) -> Option<Miqp> {
    let (form, rest) = if let Some(r) = name.strip_prefix("miqp-perspective") {
        (Form::Perspective, r)
    } else if let Some(r) = name.strip_prefix("miqp-big-m") {
        (Form::BigM, r)
    } else {
        (Form::BigM, name.strip_prefix("miqp")?)
    };
    let gap_tol = match rest {
        "" => None,
        g => Some(super::parse_gap_tol(g.strip_prefix("-g")?)?),
    };
    let mut m = Miqp::new(form, opts.max_nodes, opts.time_limit);
    m.gap_tol = gap_tol;
    m.interruptible = true;
    Some(m)
}

/// An open node: its fixings and the bound its parent's solve gave it.
struct Open {
    bound: f64,
    id: u64,
    fixed: Vec<Option<bool>>,
    z: Vec<f64>,
}

impl PartialEq for Open {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Open {
    // The max-heap pops the lowest bound first, then the oldest node.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .bound
            .total_cmp(&self.bound)
            .then(other.id.cmp(&self.id))
    }
}

/// The problem the search works on, or why it cannot.
fn planning_problem(problem: &Problem) -> Result<Problem, ScheduleError> {
    if problem.has_loss() {
        return Err(ScheduleError::Unsupported(
            "miqp: with packet loss a schedule's planned cost is not a linear estimator's error; use optimal".into(),
        ));
    }
    if problem.objective.needs_true_error() {
        // The bounding problem is the Kalman cost from the true error moment;
        // it equals the lqg cost of every schedule only for a consistent prior.
        if !problem.consistent_prior() {
            return Err(ScheduleError::Unsupported(
                "miqp: the lqg objective with x̂0, P0 that do not describe Δx0 is not a linear estimator's error; use optimal".into(),
            ));
        }
        return Ok(problem.bounding_problem());
    }
    Ok(problem.clone())
}

/// Per slot, the admissible selection with the largest total `z` that keeps
/// the node's fixings (ties to the first in lexicographic order); `None`
/// when some slot has no admissible selection that keeps them.
fn round(
    problem: &Problem,
    data: &Estimation,
    z: &[f64],
    fixed: &[Option<bool>],
) -> Option<Vec<Selection>> {
    let mut by_slot: Vec<Vec<(usize, usize)>> = vec![Vec::new(); problem.horizon()];
    for (p, &(t, i)) in data.pairs.iter().enumerate() {
        by_slot[t].push((i, p));
    }
    (0..problem.horizon())
        .map(|t| {
            let mut best: Option<(f64, &Selection)> = None;
            for sel in problem.choices(t) {
                let keeps = by_slot[t].iter().all(|&(i, p)| match fixed[p] {
                    Some(on) => sel.contains(&i) == on,
                    None => true,
                });
                if !keeps {
                    continue;
                }
                let score: f64 = sel
                    .iter()
                    .filter_map(|&i| data.pair(t, i))
                    .map(|p| z[p])
                    .sum();
                if best.is_none_or(|(b, _)| score > b + 1e-12) {
                    best = Some((score, sel));
                }
            }
            best.map(|(_, s)| s.clone())
        })
        .collect()
}

/// The free pair to branch on: `z` nearest ½ (the first of ties); `None`
/// only when no pair is free. A node whose free `z` are all 0 or 1 is still
/// branched, on the same rule, so that the search closes.
fn branch_pair(z: &[f64], fixed: &[Option<bool>]) -> Option<usize> {
    let mut best: Option<(f64, usize)> = None;
    for (p, f) in fixed.iter().enumerate() {
        if f.is_none() {
            let frac = z[p].min(1.0 - z[p]);
            if best.is_none_or(|(b, _)| frac > b) {
                best = Some((frac, p));
            }
        }
    }
    best.map(|(_, p)| p)
}

impl Scheduler for Miqp {
    fn label(&self) -> String {
        let base = match self.form {
            Form::BigM => "miqp",
            Form::Perspective => "miqp-perspective",
        };
        super::with_gap_tol(base, self.gap_tol)
    }

    fn reads(&self) -> super::Reads {
        super::Reads::SEARCH
    }

    fn schedule(&self, problem: &Problem) -> Result<Schedule, ScheduleError> {
        let start = Instant::now();
        let plan = planning_problem(problem)?;
        let data =
            Estimation::new(&plan).map_err(|e| ScheduleError::TooLarge(format!("miqp: {e}")))?;
        let npairs = data.pairs.len();
        let mut incumbent = match &self.start {
            Some(slots) => {
                let admissible = slots.len() == problem.horizon()
                    && slots
                        .iter()
                        .enumerate()
                        .all(|(k, sel)| problem.choices(k).contains(sel));
                if !admissible {
                    return Err(ScheduleError::Failed(
                        "miqp: the start is not an admissible schedule of the problem".into(),
                    ));
                }
                slots.clone()
            }
            None => Greedy.schedule(problem)?.slots,
        };
        let mut best_cost = problem.cost_of(&incumbent);
        let mut relaxations = 0u64;
        let mut iterations = 0u64;
        let mut improvements = 0u64;
        let mut pruned_min = f64::INFINITY;
        let mut trace: Vec<Value> = Vec::new();
        let mut next_id = 0u64;
        let mut heap = BinaryHeap::new();
        let limit_hit = |relaxations: u64| -> Option<&'static str> {
            if relaxations >= self.max_nodes {
                return Some("max_nodes");
            }
            if self.interruptible && crate::util::interrupt::interrupted() {
                return Some("interrupted");
            }
            match self.time_limit {
                Some(t) if start.elapsed().as_secs_f64() >= t => Some("time_limit"),
                _ => None,
            }
        };

        let root_fixed = vec![None; npairs];
        let root = data.solve(self.form, &root_fixed).ok_or_else(|| {
            ScheduleError::Failed("miqp: Clarabel did not solve the root relaxation".into())
        })?;
        relaxations += 1;
        iterations += u64::from(root.iterations);
        let root_bound = root.bound;
        let root_seconds = start.elapsed().as_secs_f64();
        let consider =
            |slots: Option<Vec<Selection>>, best_cost: &mut f64, incumbent: &mut Vec<Selection>| {
                let Some(slots) = slots else {
                    return false;
                };
                let c = problem.cost_of(&slots);
                if c < *best_cost {
                    *best_cost = c;
                    *incumbent = slots;
                    true
                } else {
                    false
                }
            };
        if consider(
            round(&plan, &data, &root.z, &root_fixed),
            &mut best_cost,
            &mut incumbent,
        ) {
            improvements += 1;
        }
        heap.push(Open {
            bound: root.bound,
            id: next_id,
            fixed: root_fixed,
            z: root.z,
        });
        next_id += 1;
        let mut stopped_by: Option<&'static str> = None;
        point(
            root_seconds,
            best_cost,
            root_bound.min(best_cost),
            &mut trace,
        );
        let mut last_lb = root_bound;
        // The CLI's progress line (and --checkpoint's certificate so far).
        let observer = super::optimal::progress::global_observer();
        let report = |relaxations: u64, incumbent: f64, bound: f64, depth: usize| {
            if let Some(obs) = &observer {
                let seconds = start.elapsed().as_secs_f64();
                obs(&super::optimal::progress::Progress {
                    search: "miqp",
                    seconds,
                    incumbent,
                    bound: bound.min(incumbent),
                    nodes_expanded: relaxations,
                    nodes_per_second: relaxations as f64 / seconds.max(1e-9),
                    pass: 0,
                    depth,
                });
            }
        };
        let mut depth = 0;
        report(relaxations, best_cost, root_bound, depth);
        while let Some(node) = heap.pop() {
            if node.bound >= best_cost {
                pruned_min = pruned_min.min(node.bound);
                continue;
            }
            let lb = node.bound;
            if lb > last_lb {
                last_lb = lb;
                point(start.elapsed().as_secs_f64(), best_cost, lb, &mut trace);
            }
            if let Some(tol) = self.gap_tol {
                if gap_pct(best_cost, lb).is_some_and(|g| g <= tol) {
                    heap.push(node);
                    stopped_by = Some("gap_tol");
                    break;
                }
            }
            if let Some(why) = limit_hit(relaxations) {
                heap.push(node);
                stopped_by = Some(why);
                break;
            }
            let Some(p) = branch_pair(&node.z, &node.fixed) else {
                // Every selection fixed: a leaf, its cost exact.
                let slots = round(&plan, &data, &node.z, &node.fixed);
                if consider(slots, &mut best_cost, &mut incumbent) {
                    improvements += 1;
                }
                continue;
            };
            for on in [true, false] {
                let mut fixed = node.fixed.clone();
                fixed[p] = Some(on);
                let all_fixed = fixed.iter().all(Option::is_some);
                if all_fixed {
                    // A leaf needs no relaxation (and is infeasible when a
                    // slot is left without an admissible selection).
                    let slots = round(&plan, &data, &node.z, &fixed);
                    if consider(slots, &mut best_cost, &mut incumbent) {
                        improvements += 1;
                    }
                    continue;
                }
                let Some(sol) = data.solve(self.form, &fixed) else {
                    relaxations += 1;
                    // Infeasible fixings close the branch; a failed solve
                    // keeps the parent's bound, valid for every child.
                    if data.fixings_feasible(&fixed) {
                        heap.push(Open {
                            bound: node.bound,
                            id: next_id,
                            fixed,
                            z: node.z.clone(),
                        });
                        next_id += 1;
                    }
                    continue;
                };
                relaxations += 1;
                iterations += u64::from(sol.iterations);
                let bound = sol.bound.max(node.bound);
                if consider(
                    round(&plan, &data, &sol.z, &fixed),
                    &mut best_cost,
                    &mut incumbent,
                ) {
                    improvements += 1;
                    point(
                        start.elapsed().as_secs_f64(),
                        best_cost,
                        last_lb,
                        &mut trace,
                    );
                }
                if bound >= best_cost {
                    pruned_min = pruned_min.min(bound);
                    continue;
                }
                heap.push(Open {
                    bound,
                    id: next_id,
                    fixed,
                    z: sol.z,
                });
                next_id += 1;
            }
            depth = node.fixed.iter().filter(|f| f.is_some()).count() + 1;
            report(relaxations, best_cost, last_lb, depth);
        }
        let open_min = heap.peek().map_or(f64::INFINITY, |o| o.bound);
        let lower_bound = best_cost.min(open_min).min(pruned_min);
        let proven = stopped_by.is_none();
        report(relaxations, best_cost, lower_bound, depth);
        point(
            start.elapsed().as_secs_f64(),
            best_cost,
            lower_bound,
            &mut trace,
        );

        let mut out = Schedule::plain(self.label(), incumbent);
        let info = &mut out.info;
        info.insert("solver_bound".into(), lower_bound.into());
        info.insert(
            "solver_gap_pct".into(),
            gap_pct(best_cost, lower_bound).into(),
        );
        info.insert("solver_bound_note".into(), SOLVER_BOUND_NOTE.into());
        info.insert("formulation".into(), self.form.name().into());
        info.insert("optimal".into(), proven.into());
        info.insert(
            "stopped_by".into(),
            stopped_by.map_or(Value::Null, Value::from),
        );
        info.insert("gap_tol_pct".into(), self.gap_tol.into());
        info.insert("root_bound".into(), root_bound.into());
        info.insert("root_seconds".into(), root_seconds.into());
        info.insert("relaxations".into(), relaxations.into());
        info.insert("interior_point_iterations".into(), iterations.into());
        info.insert("incumbent_improvements".into(), improvements.into());
        info.insert("open_nodes".into(), heap.len().into());
        info.insert("coefficients".into(), data.coefficients().into());
        info.insert("hessian_nnz".into(), data.hessian_nnz().into());
        info.insert(
            "search_seconds".into(),
            start.elapsed().as_secs_f64().into(),
        );
        info.insert("trace".into(), Value::Array(trace));
        Ok(out)
    }
}

/// One `(seconds, incumbent, bound)` point of the search's trace.
fn point(t: f64, incumbent: f64, bound: f64, trace: &mut Vec<Value>) {
    trace.push(serde_json::json!([t, incumbent, bound]));
}

#[cfg(test)]
mod tests {
    use super::branch_pair;

    /// Oracle: the rule as documented, worked by hand. The free pair whose
    /// weight is nearest ½ (0.45 here, 0.05 from it; 0.6 is 0.1 away),
    /// fixed pairs passed over whatever their weight, the first of two
    /// equally near, the same rule when every free weight is nearly 0 or 1,
    /// and none when all are fixed.
    #[test]
    fn the_branching_pair_is_the_free_weight_nearest_a_half() {
        let z = [0.9, 0.45, 0.2, 0.6, 0.5];
        let none = [None; 5];
        assert_eq!(branch_pair(&z, &none[..4]), Some(1));
        let fixed = [None, None, None, None, Some(true)];
        assert_eq!(branch_pair(&z, &fixed), Some(1));
        assert_eq!(branch_pair(&z, &none), Some(4));
        let some_fixed = [Some(false), Some(true), None, None, Some(true)];
        assert_eq!(branch_pair(&z, &some_fixed), Some(3));
        let ties = [0.4, 0.6, 0.4, 0.5, 0.6];
        assert_eq!(branch_pair(&ties, &none[..3]), Some(0));
        let integral = [1.0, 0.0, 2e-9, 1.0 - 1e-9, 0.3];
        let last_fixed = [Some(true), None, None, None, Some(false)];
        assert_eq!(branch_pair(&integral, &last_fixed), Some(2));
        assert_eq!(branch_pair(&z, &[Some(true); 5]), None);
    }
}
