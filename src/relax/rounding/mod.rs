//! Rounding relaxed weights `π_{i,k}` to a schedule, one file per method.
//!
//! Each method reads a solved [`Relaxation`] and returns admissible
//! selections: `s` distinct available sensors per slot, sorted. They differ
//! in what they trust the weights for:
//!
//! * [`argmax`] — each slot on its own: the `s` largest weights;
//! * [`sigma_delta`] — the weights as a duty cycle: cumulative rounding keeps
//!   every sensor's count within one slot of its relaxed share at all times;
//! * [`randomised`] — the weights as marginals: best of `M` sampled schedules;
//! * [`receding`] — one slot at a time, re-solving the relaxation of the rest
//!   from the committed prefix (costly: `K` solves).
//!
//! They live under `relax/` rather than `schedule/` because they depend on the
//! relaxation's output and on nothing a scheduler strategy needs; the
//! schedulers that combine them with the solve and the polish are in
//! `crate::schedule::relaxed`.

use super::spec::Relaxation;
use crate::model::problem::{Problem, Selection};

pub mod argmax;
pub mod randomised;
pub mod receding;
pub mod sigma_delta;

/// The `s = slots_per_step` available sensors of slot `slot` with the
/// largest `score`, sorted; ties go to the lower sensor number.
pub fn top_s(problem: &Problem, slot: usize, score: &[f64]) -> Selection {
    let mut ids: Vec<usize> = (0..problem.n_sensors())
        .filter(|&i| problem.is_available(slot, i))
        .collect();
    // Stable sort by descending score keeps lower indices first on ties;
    // total_cmp orders a NaN (never produced by the solver) deterministically.
    ids.sort_by(|&a, &b| score[b].total_cmp(&score[a]));
    let mut sel: Selection = ids.into_iter().take(problem.slots_per_step).collect();
    sel.sort_unstable();
    sel
}

/// Relaxed weights of global slot `slot`, one per sensor.
pub fn weights_at(relax: &Relaxation, slot: usize) -> Vec<f64> {
    relax.slot_weights(slot)
}
