//! Cumulative (sigma-delta) rounding: the weights read as a duty cycle.
//!
//! Every sensor carries an accumulator `e_i`. At slot `k`, `e_i += π_{i,k}`;
//! the `s` available sensors with the largest `e_i` report and each pays 1.
//! So `Σ_{j≤k} 1[i chosen at j]` tracks `Σ_{j≤k} π_{i,j}` — a sensor with
//! weight 0.2 reports about every fifth slot, in the slots where its share
//! has built up — which is the time-sharing the relaxation describes and
//! argmax throws away. Deterministic; ties go to the lower sensor number.

use super::top_s;
use crate::model::problem::{Problem, Selection};
use crate::relax::spec::Relaxation;

/// Rounds the slots `first_slot..K` of `relax`.
pub fn round(problem: &Problem, relax: &Relaxation) -> Vec<Selection> {
    round_weights(problem, relax.first_slot, &relax.weights)
}

/// Rounds weights `weights[i][j]` (sensor `i`, slot `first_slot + j`), e.g.
/// a node's tail relaxation in the branch and bound.
pub fn round_weights(problem: &Problem, first_slot: usize, weights: &[Vec<f64>]) -> Vec<Selection> {
    let mut acc = vec![0.0; problem.n_sensors()];
    (first_slot..problem.horizon())
        .map(|k| {
            for (a, row) in acc.iter_mut().zip(weights) {
                *a += row.get(k - first_slot).copied().unwrap_or(0.0);
            }
            let sel = top_s(problem, k, &acc);
            for &i in &sel {
                acc[i] -= 1.0;
            }
            sel
        })
        .collect()
}
