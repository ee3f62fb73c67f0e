//! Per-slot argmax: slot `k` takes the `s` sensors with the largest `π_{i,k}`.
//!
//! It ignores how weights combine over time, and that is why it fails: when
//! the relaxation spreads a slot's weight (paper: S3 ≈ 0.6, S1, S2 ≈ 0.2 in
//! almost every slot) argmax picks the same sensor every time, and the other
//! states are never measured — a time-sharing is what the weights describe.
//! It is kept as the baseline the other roundings are measured against.

use super::top_s;
use crate::model::problem::{Problem, Selection};
use crate::relax::spec::Relaxation;

/// Rounds the slots `first_slot..K` of `relax`.
pub fn round(problem: &Problem, relax: &Relaxation) -> Vec<Selection> {
    (relax.first_slot..problem.horizon())
        .map(|k| top_s(problem, k, &relax.slot_weights(k)))
        .collect()
}
