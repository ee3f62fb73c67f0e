//! Receding-horizon rounding: commit one slot, re-solve the rest.
//!
//! Slot 1 takes the argmax of the whole-horizon relaxation; then, for each
//! `k = 2..K`, the relaxation of slots `k..K` is solved again from the exact
//! covariance `P_{k−1}` of the committed prefix (a [`RelaxSpec::tail`]: the
//! fixed prefix is exact, so nothing is lost by not re-solving it) and slot
//! `k` takes its argmax. Each commitment thus sees the consequences of the
//! earlier ones, which the one-shot roundings cannot.
//!
//! Cost: `K − 1` further SDP solves of sizes `K − 1, …, 1` slots, about
//! `K/2` whole-horizon solves in all — seconds on the paper scenario, far
//! more for large `n`. It is therefore only run when asked for
//! (`relaxed-receding`). A tail solve that ends in any status other than
//! `Solved` is not used; that slot falls back to the previous solve's weights
//! (counted in `receding_fallbacks`). The reported lower bound always comes
//! from the first, whole-horizon solve.

use super::top_s;
use crate::model::kalman::CovWorkspace;
use crate::model::problem::{Problem, Selection};
use crate::relax::solvers;
use crate::relax::spec::{RelaxSpec, Relaxation, SolveSettings};
use crate::relax::RelaxError;
use nalgebra::DMatrix;
use std::time::Instant;

/// The receding-horizon schedule and what it cost.
#[derive(Clone, Debug)]
pub struct Receding {
    /// The schedule, slots `1..K`.
    pub slots: Vec<Selection>,
    /// Weights each slot was rounded from, `N × K` (sensor rows).
    pub used_weights: Vec<Vec<f64>>,
    /// Tail solves run.
    pub solves: usize,
    /// Tail solves not `Solved` (their slot used the previous weights).
    pub fallbacks: usize,
    /// Wall time of the tail solves, seconds.
    pub seconds: f64,
}

/// Rounds with re-solves, starting from the whole-horizon `first`.
pub fn round(
    problem: &Problem,
    first: &Relaxation,
    settings: &SolveSettings,
) -> Result<Receding, RelaxError> {
    if first.first_slot != 0 {
        return Err(RelaxError::Spec(
            "receding rounding starts from a whole-horizon relaxation".into(),
        ));
    }
    let t0 = Instant::now();
    let n = problem.n();
    let horizon = problem.horizon();
    let mut ws = CovWorkspace::new(n);
    let mut p = problem.p0().as_slice().to_vec();
    let mut next = vec![0.0; n * n];
    let mut slots = Vec::with_capacity(horizon);
    let mut used = vec![vec![0.0; horizon]; problem.n_sensors()];
    let (mut solves, mut fallbacks) = (0, 0);
    // The most recent solve whose weights are trusted for later slots.
    let mut last: Option<Relaxation> = None;
    for k in 0..horizon {
        let w = if k == 0 {
            first.slot_weights(0)
        } else {
            let spec = RelaxSpec::tail(problem, k, DMatrix::from_column_slice(n, n, &p));
            solves += 1;
            match solvers::solve(problem, &spec, settings) {
                Ok(r) => {
                    let w = r.slot_weights(k);
                    last = Some(r);
                    w
                }
                Err(RelaxError::Solver { .. }) => {
                    fallbacks += 1;
                    last.as_ref().unwrap_or(first).slot_weights(k)
                }
                Err(e) => return Err(e),
            }
        };
        let sel = top_s(problem, k, &w);
        for (row, wi) in used.iter_mut().zip(&w) {
            row[k] = *wi;
        }
        problem.step(&mut ws, k, &p, &sel, &mut next);
        std::mem::swap(&mut p, &mut next);
        slots.push(sel);
    }
    Ok(Receding {
        slots,
        used_weights: used,
        solves,
        fallbacks,
        seconds: t0.elapsed().as_secs_f64(),
    })
}
