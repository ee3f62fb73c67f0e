//! Randomised rounding: the weights read as marginals `P(i reports at k)`.
//!
//! Each sample draws every slot independently with inclusion probabilities
//! `π_{·,k}` by systematic (Madow) sampling — cumulate the weights on
//! `[0, s)`, draw `u ∈ [0, 1)`, take the sensors whose intervals contain
//! `u, u + 1, …, u + s − 1`; since every `π ≤ 1` this yields `s` distinct
//! sensors with exactly those marginals (for `s = 1`, inverse-CDF sampling).
//! The best of `M` samples by exact cost is kept. The generator is a
//! `ChaCha8Rng` seeded with `SchedulerOptions::seed`, so the result is
//! deterministic for a given seed.

use super::top_s;
use crate::model::problem::{Problem, Selection};
use crate::relax::spec::Relaxation;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Samples drawn by randomised rounding.
pub const RANDOM_SAMPLES: usize = 256;

/// One slot: `s` distinct available sensors with marginals ≈ `w`.
pub fn sample_slot(problem: &Problem, slot: usize, w: &[f64], u: f64) -> Selection {
    let s = problem.slots_per_step;
    let ids: Vec<usize> = (0..problem.n_sensors())
        .filter(|&i| problem.is_available(slot, i))
        .collect();
    let total: f64 = ids.iter().map(|&i| w[i].max(0.0)).sum();
    let mut sel = Selection::with_capacity(s);
    if total > 0.0 {
        // Rescale to sum s exactly, so solver round-off cannot lose a point.
        let scale = s as f64 / total;
        let mut lo = 0.0;
        let mut next = u;
        for &i in &ids {
            let hi = lo + (w[i].max(0.0) * scale).min(1.0);
            if next < hi && sel.len() < s {
                sel.push(i);
                next += 1.0;
            }
            lo = hi;
        }
    }
    if sel.len() < s {
        // Round-off left a point beyond the last interval: fill with the
        // largest remaining weights.
        let rest: Vec<f64> = (0..problem.n_sensors())
            .map(|i| {
                if sel.contains(&i) {
                    f64::NEG_INFINITY
                } else {
                    w[i]
                }
            })
            .collect();
        let extra = top_s(problem, slot, &rest);
        for i in extra {
            if sel.len() < s && !sel.contains(&i) {
                sel.push(i);
            }
        }
    }
    sel.sort_unstable();
    sel
}

/// Best of `samples` sampled schedules for slots `first_slot..K` by exact
/// cost from the relaxation's starting covariance.
pub fn round(problem: &Problem, relax: &Relaxation, samples: usize, seed: u64) -> Vec<Selection> {
    round_until(problem, relax, samples, seed, None)
}

/// [`round`], drawing no further sample once `deadline` has passed (at
/// least one is drawn). A sample's evaluation stops as soon as its partial
/// cost reaches the best so far (slot costs are nonnegative, and only a
/// strictly cheaper sample replaces the best), so without a deadline the
/// result is [`round`]'s bit for bit, at a fraction of the covariance steps
/// on a feeder, where a step costs `O(n²)` per row and most samples lose.
pub fn round_until(
    problem: &Problem,
    relax: &Relaxation,
    samples: usize,
    seed: u64,
    deadline: Option<std::time::Instant>,
) -> Vec<Selection> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let weights: Vec<Vec<f64>> = (relax.first_slot..problem.horizon())
        .map(|k| relax.slot_weights(k))
        .collect();
    let mut best: Option<(f64, Vec<Selection>)> = None;
    let mut tail = Tail::new(problem, relax);
    for _ in 0..samples.max(1) {
        if best.is_some() && deadline.is_some_and(|d| std::time::Instant::now() >= d) {
            break;
        }
        let cand: Vec<Selection> = weights
            .iter()
            .enumerate()
            .map(|(j, w)| sample_slot(problem, relax.first_slot + j, w, rng.random::<f64>()))
            .collect();
        let limit = best.as_ref().map(|(b, _)| *b);
        // Strictly less: the first of equal samples is kept.
        if let Some(cost) = tail.cost_below(problem, relax, &cand, limit) {
            best = Some((cost, cand));
        }
    }
    best.expect("at least one sample").1
}

/// Buffers for exact costs of tails run from the relaxation's starting
/// covariance (from the problem's own planning state for a whole-horizon
/// relaxation, so the lqg objective's `[P, P̃]` is judged exactly too).
struct Tail {
    ws: crate::model::kalman::CovWorkspace,
    start: Vec<f64>,
    p: Vec<f64>,
    next: Vec<f64>,
}

impl Tail {
    fn new(problem: &Problem, relax: &Relaxation) -> Tail {
        let start = if relax.first_slot == 0 {
            problem.initial_state()
        } else {
            relax.start_covariance().as_slice().to_vec()
        };
        Tail {
            ws: crate::model::kalman::CovWorkspace::new(problem.n()),
            p: start.clone(),
            next: start.clone(),
            start,
        }
    }

    /// The cost of `tail` if it is strictly below `limit` (always without
    /// one), `None` once its partial sum reaches `limit`.
    fn cost_below(
        &mut self,
        problem: &Problem,
        relax: &Relaxation,
        tail: &[Selection],
        limit: Option<f64>,
    ) -> Option<f64> {
        self.p.copy_from_slice(&self.start);
        let mut total = 0.0;
        for (j, sel) in tail.iter().enumerate() {
            total += problem.step(
                &mut self.ws,
                relax.first_slot + j,
                &self.p,
                sel,
                &mut self.next,
            );
            std::mem::swap(&mut self.p, &mut self.next);
            if limit.is_some_and(|l| total >= l) {
                return None;
            }
        }
        match limit {
            Some(l) if total.partial_cmp(&l) != Some(std::cmp::Ordering::Less) => None,
            _ => Some(total),
        }
    }
}
