//! The incumbent of the branch and bound — the best complete schedule known
//! — and the heuristics that improve it: seeds before the search (greedy,
//! sliding windows with small `d`, the rounded and polished root
//! relaxation), and dives from nodes during it (a greedy completion, a
//! rounding of the node's own tail relaxation, the exact-cost polish of a
//! promising one).
//!
//! Every candidate is offered with its cost summed along its path exactly as
//! the tree sums it (`Problem::step` from the planning state, in slot
//! order), so a seed and the same schedule found by the search cost the same
//! bits, and ties go to the lexicographically first path as in brute force.

use super::super::{ScheduleError, Scheduler};
use crate::model::kalman::CovWorkspace;
use crate::model::problem::{Problem, Selection};
use crate::relax::{polish, rounding};

/// Passes of the exact-cost polish on seeds and promising dives.
pub const POLISH_PASSES: usize = 100;

/// The best complete schedule known: choice indices per slot and cost.
#[derive(Clone, Debug)]
pub(super) struct Incumbent {
    pub path: Vec<usize>,
    pub cost: f64,
    pub source: String,
}

impl Incumbent {
    /// No schedule yet.
    pub fn none() -> Incumbent {
        Incumbent {
            path: Vec::new(),
            cost: f64::INFINITY,
            source: "none".into(),
        }
    }

    /// Brute force's order: lower cost, then lexicographically first.
    pub fn offer(&mut self, path: &[usize], cost: f64, source: &str) -> bool {
        let better = cost < self.cost || (cost == self.cost && path < self.path.as_slice());
        if better {
            self.path = path.to_vec();
            self.cost = cost;
            self.source = source.to_string();
        }
        better
    }

    /// The selections of the path.
    pub fn slots(&self, problem: &Problem) -> Vec<Selection> {
        self.path
            .iter()
            .enumerate()
            .map(|(k, &c)| problem.choices(k)[c].clone())
            .collect()
    }
}

/// Choice indices of a schedule given as selections.
pub(super) fn choice_path(problem: &Problem, slots: &[Selection]) -> Vec<usize> {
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

/// The cost of a full path, summed as the tree sums it.
pub(super) fn path_cost(problem: &Problem, path: &[usize]) -> f64 {
    let mut ws = CovWorkspace::new(problem.n());
    let mut p = problem.initial_state();
    let mut out = vec![0.0; p.len()];
    let mut total = 0.0;
    for (k, &c) in path.iter().enumerate() {
        total += problem.step(&mut ws, k, &p, &problem.choices(k)[c], &mut out);
        std::mem::swap(&mut p, &mut out);
    }
    total
}

/// Greedy completion from a node after `depth` slots with state `p` and
/// cost so far `cost`: choice indices of the rest and the total cost.
pub(super) fn greedy_completion(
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
    let mut prior = vec![0.0; nn];
    let mut total = cost;
    let mut out = Vec::new();
    for k in depth..problem.horizon() {
        let mut best: Option<(f64, usize)> = None;
        problem.predict_state(ws, k, &cur, &mut prior);
        for (c, sel) in problem.choices(k).iter().enumerate() {
            let v = problem.update_state(ws, k, &prior, sel, &mut cand);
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

/// The completion of a node by cumulative (sigma-delta) rounding of its
/// tail relaxation's weights `weights[i][j]` (slot `depth + j`), as choice
/// indices.
pub(super) fn rounded_completion(
    problem: &Problem,
    depth: usize,
    weights: &[Vec<f64>],
) -> Vec<usize> {
    let tail = rounding::sigma_delta::round_weights(problem, depth, weights);
    tail.iter()
        .enumerate()
        .map(|(j, sel)| {
            problem
                .choices(depth + j)
                .iter()
                .position(|c| c == sel)
                .expect("rounding returns admissible selections")
        })
        .collect()
}

/// The best of `samples` schedules drawn with the root relaxation's weights
/// as marginals (`relax::rounding::randomised`, seeded, so deterministic).
pub(super) fn sampled(problem: &Problem, weights: &[Vec<f64>], samples: usize) -> Vec<usize> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut best: Option<(f64, Vec<usize>)> = None;
    for _ in 0..samples.max(1) {
        let path: Vec<usize> = (0..problem.horizon())
            .map(|k| {
                let w: Vec<f64> = weights
                    .iter()
                    .map(|row| row.get(k).copied().unwrap_or(0.0))
                    .collect();
                let sel = rounding::randomised::sample_slot(problem, k, &w, rng.random::<f64>());
                problem
                    .choices(k)
                    .iter()
                    .position(|c| *c == sel)
                    .expect("sampling returns admissible selections")
            })
            .collect();
        let cost = path_cost(problem, &path);
        if best.as_ref().is_none_or(|(b, _)| cost < *b) {
            best = Some((cost, path));
        }
    }
    best.expect("at least one sample").1
}

/// The exact-cost polish of a full path; `None` when it finds nothing better.
pub(super) fn polished(problem: &Problem, path: &[usize]) -> Option<(Vec<usize>, f64)> {
    let slots: Vec<Selection> = path
        .iter()
        .enumerate()
        .map(|(k, &c)| problem.choices(k)[c].clone())
        .collect();
    let p = polish::polish(problem, slots, POLISH_PASSES);
    if p.cost < p.start_cost {
        let path = choice_path(problem, &p.slots);
        let cost = path_cost(problem, &path);
        Some((path, cost))
    } else {
        None
    }
}

/// Seeds the incumbent with greedy and sliding windows whose windows have at
/// most a few thousand leaves.
pub(super) fn seed(problem: &Problem, inc: &mut Incumbent) -> Result<(), ScheduleError> {
    let c = (0..problem.horizon())
        .map(|k| problem.choices(k).len())
        .max()
        .unwrap_or(1)
        .max(2) as u64;
    let mut cands: Vec<Box<dyn Scheduler>> = vec![Box::new(super::super::greedy::Greedy)];
    let mut d = 2usize;
    while d <= 6 && super::super::saturating_pow(c, d as u64) <= 5_000 {
        cands.push(Box::new(super::super::sliding_window::SlidingWindow::new(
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
        let cost = path_cost(problem, &path);
        inc.offer(&path, cost, &s.label());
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
}
