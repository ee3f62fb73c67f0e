//! Exhaustive search over all `C^K` schedules (depth-first, one covariance per
//! depth), for tests and small studies. Refuses up front, with the numbers,
//! when the tree exceeds the node limit.

use super::{Schedule, ScheduleError, Scheduler};
use crate::model::kalman::CovWorkspace;
use crate::model::problem::Problem;
use crate::util::text::fmt_count;

/// Longest horizon at which brute force's refusal points to `optimal`: the
/// shipped searches finish well inside it (the paper's K = 40), and past it
/// a branch and bound over C^K schedules is not an answer to give.
pub const OPTIMAL_SUGGESTED_HORIZON: usize = 60;

/// Exhaustive search with a limit on covariance evaluations.
#[derive(Clone, Debug)]
pub struct BruteForce {
    /// Refuse when the tree has more nodes than this.
    pub max_nodes: u64,
}

impl Scheduler for BruteForce {
    fn label(&self) -> String {
        "brute-force".into()
    }

    fn reads(&self) -> super::Reads {
        super::Reads {
            max_nodes: true,
            ..super::Reads::default()
        }
    }

    fn schedule(&self, problem: &Problem) -> Result<Schedule, ScheduleError> {
        let horizon = problem.horizon();
        // Nodes of the tree: Σ_j Π_{l≤j} C_l, saturating.
        let mut nodes: u64 = 0;
        let mut level: u64 = 1;
        for k in 0..horizon {
            level = level.saturating_mul(problem.choices(k).len() as u64);
            nodes = nodes.saturating_add(level);
        }
        if nodes > self.max_nodes {
            let c = problem.choices(0).len();
            // Suggest only what runs here: greedy always does, the branch
            // and bound only if its levels fit in memory and the horizon is
            // one its search has been seen to finish (its tree grows like
            // C^K; the paper's K = 40 takes about a second, K = 100 000 never
            // ends).
            let exact_reach = horizon <= OPTIMAL_SUGGESTED_HORIZON;
            let also = if exact_reach && super::optimal::Optimal::check_size(problem).is_ok() {
                ", sliding with a small --window, or optimal"
            } else {
                " or sliding with a small --window"
            };
            return Err(ScheduleError::TooLarge(format!(
                "brute-force: {c}^{horizon} = {} schedules ({} tree nodes) exceed the limit of {} \
                 (--max-nodes); plan with greedy{also}",
                fmt_count(level),
                fmt_count(nodes),
                fmt_count(self.max_nodes)
            )));
        }
        let n = problem.n();
        let mut ws = CovWorkspace::new(n);
        // covs[j] = P after j slots on the current path; cum[j] its cost.
        let mut covs = vec![vec![0.0; problem.state_len()]; horizon + 1];
        covs[0].copy_from_slice(&problem.initial_state());
        let mut cum = vec![0.0; horizon + 1];
        let mut path = vec![0usize; horizon];
        let mut best_cost = f64::INFINITY;
        let mut best_path = vec![0usize; horizon];
        let mut depth = 0usize;
        // Iterative DFS: path[depth] is the next child to try at `depth`.
        loop {
            if depth == horizon {
                // Strictly less keeps the lexicographically first optimum.
                if cum[horizon] < best_cost {
                    best_cost = cum[horizon];
                    best_path.copy_from_slice(&path);
                }
                depth -= 1;
                path[depth] += 1;
                continue;
            }
            if path[depth] >= problem.choices(depth).len() {
                if depth == 0 {
                    break;
                }
                path[depth] = 0;
                depth -= 1;
                path[depth] += 1;
                continue;
            }
            let sel = &problem.choices(depth)[path[depth]];
            let (head, tail) = covs.split_at_mut(depth + 1);
            let c = problem.step(&mut ws, depth, &head[depth], sel, &mut tail[0]);
            cum[depth + 1] = cum[depth] + c;
            depth += 1;
        }
        let slots = best_path
            .iter()
            .enumerate()
            .map(|(k, &c)| problem.choices(k)[c].clone())
            .collect();
        let mut s = Schedule::plain(self.label(), slots);
        s.info.insert("tree_nodes".into(), nodes.into());
        Ok(s)
    }
}
