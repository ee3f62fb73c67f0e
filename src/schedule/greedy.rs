//! Greedy scheduling: each slot takes the selection that minimises that slot's
//! cost `trace(W_k P_k)` alone — the sliding window with `d = 1`, written out
//! on its own so the two can check each other.

use super::{Schedule, ScheduleError, Scheduler};
use crate::kalman::CovWorkspace;
use crate::problem::Problem;

/// One-step look-ahead.
#[derive(Clone, Debug, Default)]
pub struct Greedy;

impl Scheduler for Greedy {
    fn online(&self) -> super::Online {
        super::Online::LookAhead(1)
    }

    fn label(&self) -> String {
        "greedy".into()
    }

    fn schedule(&self, problem: &Problem) -> Result<Schedule, ScheduleError> {
        let n = problem.n();
        let mut ws = CovWorkspace::new(n);
        let mut p = problem.initial_state();
        let mut cand = vec![0.0; p.len()];
        let mut best_p = vec![0.0; p.len()];
        let mut slots = Vec::with_capacity(problem.horizon());
        for k in 0..problem.horizon() {
            let mut best: Option<(f64, usize)> = None;
            for (c, sel) in problem.choices(k).iter().enumerate() {
                let cost = problem.step(&mut ws, k, &p, sel, &mut cand);
                // Strictly less: ties keep the earlier (lower-numbered) choice.
                if best.is_none_or(|(b, _)| cost < b) {
                    best = Some((cost, c));
                    best_p.copy_from_slice(&cand);
                }
            }
            let (_, c) = best.expect("validated: every slot has a choice");
            slots.push(problem.choices(k)[c].clone());
            std::mem::swap(&mut p, &mut best_p);
        }
        Ok(Schedule::plain(self.label(), slots))
    }
}
