//! Round-robin polling, the paper's baseline (§IV: 2 3 1 2 3 1 …).
//!
//! Walks the configured order cyclically, giving each slot the next `s`
//! available sensors; a sensor in outage is skipped, not waited for.

use super::{Schedule, ScheduleError, Scheduler};
use crate::model::problem::Problem;

/// Cyclic polling in the scenario's `round_robin_order`.
#[derive(Clone, Debug, Default)]
pub struct RoundRobin;

impl Scheduler for RoundRobin {
    fn online(&self) -> super::Online {
        super::Online::StateFree
    }

    fn label(&self) -> String {
        "round-robin".into()
    }

    fn schedule(&self, problem: &Problem) -> Result<Schedule, ScheduleError> {
        let order = &problem.round_robin_order;
        if order.is_empty() {
            return Err(ScheduleError::Failed("round-robin order is empty".into()));
        }
        let s = problem.slots_per_step;
        let mut cursor = 0usize;
        let mut slots = Vec::with_capacity(problem.horizon());
        for k in 0..problem.horizon() {
            let mut sel = Vec::with_capacity(s);
            let mut tried = 0;
            while sel.len() < s && tried < order.len() {
                let i = order[cursor % order.len()];
                cursor += 1;
                tried += 1;
                if problem.is_available(k, i) && !sel.contains(&i) {
                    sel.push(i);
                }
            }
            if sel.len() < s {
                return Err(ScheduleError::Failed(format!(
                    "round-robin: slot {} has fewer than {s} available sensors in its order",
                    k + 1
                )));
            }
            sel.sort_unstable();
            slots.push(sel);
        }
        Ok(Schedule::plain(self.label(), slots))
    }
}
