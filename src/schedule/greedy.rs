//! Greedy scheduling: each slot takes the selection that minimises that slot's
//! cost `trace(W_k P_k)` alone — the sliding window with `d = 1`, written out
//! on its own so the two can check each other.
//!
//! The search uses the structure of the problem so that it scales to real
//! feeders (n = 532 states, N = 50 meters): the prediction
//! `P⁻ = A P Aᵀ + Q` is the same for every candidate of a slot, so it is made
//! once per slot (and is `O(n²)` for a diagonal `A`, see
//! [`crate::model::kalman::CovWorkspace::predict`]); a scalar sensor's candidate is
//! scored by its cost reduction, `trace(W P⁻) − q ‖P⁻h‖²_W / (hᵀP⁻h + 1)`,
//! one sparse matrix-vector product instead of a Joseph update; only the
//! candidates whose score ties the best to within rounding are then updated
//! in full, exactly as [`Problem::step`] does, and the old rule picks among
//! them (lowest cost, ties to the earlier choice). The schedule is therefore
//! the one a full evaluation of every candidate gives, bit for bit in its
//! covariances. Selections of several sensors, multi-row sensors and the
//! LQG objective (which carries the true error moment) are evaluated in
//! full from the shared prediction.

use super::{Schedule, ScheduleError, Scheduler};
use crate::model::kalman::CovWorkspace;
use crate::model::problem::Problem;
use crate::model::Objective;
use crate::util::text::fmt_count;

/// Most floating-point operations greedy takes on: about two minutes on one
/// core of the machines measured in README's Performance section.
pub const MAX_GREEDY_FLOPS: f64 = 5e11;

/// One-step look-ahead.
#[derive(Clone, Debug, Default)]
pub struct Greedy;

/// Relative width of the band of fast scores treated as a tie and settled by
/// full updates: far above the rounding of either evaluation (≈ n ε), far
/// below any real difference between two meters.
const TIE_BAND: f64 = 1e-9;

impl Greedy {
    /// Estimated floating-point operations of a plan, `None` when it is
    /// within [`MAX_GREEDY_FLOPS`]; otherwise the reason with the numbers.
    pub fn refusal(problem: &Problem) -> Option<String> {
        let n = problem.n() as f64;
        let k = problem.horizon() as f64;
        let dense_a = !crate::util::linalg::is_diagonal(&problem.model.a);
        let predict = if dense_a {
            3.0 * n * n * n
        } else {
            2.0 * n * n
        };
        let states = if problem.objective.needs_true_error() {
            2.0
        } else {
            1.0
        };
        // The largest slot: its choices times the rows of a selection.
        let mut per_slot: f64 = 0.0;
        for slot in 0..problem.horizon() {
            let rows: f64 = problem
                .choices(slot)
                .iter()
                .map(|sel| {
                    sel.iter()
                        .map(|&i| problem.rows_at(slot).dim(i) as f64)
                        .sum::<f64>()
                })
                .sum();
            per_slot = per_slot.max(states * predict + rows * 8.0 * n * n * states);
        }
        let flops = k * per_slot;
        (flops > MAX_GREEDY_FLOPS).then(|| {
            format!(
                "greedy: about {:.1e} floating-point operations (K = {}, n = {}, {} selections \
                 per slot{}) exceed the limit of {:.0e}; use fewer sensors per slot, fewer \
                 meters or a smaller feeder",
                flops,
                problem.horizon(),
                problem.n(),
                fmt_count(problem.choices(0).len() as u64),
                if dense_a { ", dense A" } else { "" },
                MAX_GREEDY_FLOPS
            )
        })
    }
}

impl Scheduler for Greedy {
    fn online(&self) -> super::Online {
        super::Online::LookAhead(1)
    }

    fn label(&self) -> String {
        "greedy".into()
    }

    fn schedule(&self, problem: &Problem) -> Result<Schedule, ScheduleError> {
        if let Some(why) = Greedy::refusal(problem) {
            return Err(ScheduleError::TooLarge(why));
        }
        let n = problem.n();
        let mut ws = CovWorkspace::new(n);
        let mut p = problem.initial_state();
        let mut prior = vec![0.0; p.len()];
        let mut cand = vec![0.0; p.len()];
        let mut best_p = vec![0.0; p.len()];
        let mut ph = vec![0.0; n];
        let mut scores: Vec<f64> = Vec::new();
        // Nonzero entries of every whitened row, per noise regime and
        // sensor: a meter's row has one.
        let sparse: Vec<Vec<Vec<(usize, f64)>>> = (0..problem.regime_count())
            .map(|r| {
                let slot = (0..problem.horizon()).find(|&k| problem.regime_at(k) == r);
                let rows = slot.map_or(&*problem.rows, |k| problem.rows_at(k));
                (0..problem.n_sensors())
                    .map(|i| {
                        rows.of(i)
                            .next()
                            .map(|h| {
                                h.iter()
                                    .enumerate()
                                    .filter(|(_, v)| **v != 0.0)
                                    .map(|(j, v)| (j, *v))
                                    .collect()
                            })
                            .unwrap_or_default()
                    })
                    .collect()
            })
            .collect();
        let mut slots = Vec::with_capacity(problem.horizon());
        for k in 0..problem.horizon() {
            let choices = problem.choices(k);
            let c = if problem.objective.needs_true_error() {
                // [P, P̃]: every candidate's full step, as the definition reads.
                let mut best: Option<(f64, usize)> = None;
                for (c, sel) in choices.iter().enumerate() {
                    let cost = problem.step(&mut ws, k, &p, sel, &mut cand);
                    // Strictly less: ties keep the earlier (lower-numbered) choice.
                    if best.is_none_or(|(b, _)| cost < b) {
                        best = Some((cost, c));
                        best_p.copy_from_slice(&cand);
                    }
                }
                best.expect("validated: every slot has a choice").1
            } else {
                // The prediction is the same for every candidate.
                ws.predict(&problem.model.a, problem.q_at(k), &p, &mut prior);
                let rows = problem.rows_at(k);
                let scalar =
                    problem.slots_per_step == 1 && choices.iter().all(|sel| rows.dim(sel[0]) == 1);
                let mut exact = |c: usize, cand: &mut [f64]| -> f64 {
                    cand.copy_from_slice(&prior);
                    for &i in &choices[c] {
                        let arrive = problem.delivery(k, i);
                        for row in rows.of(i) {
                            if arrive == 1.0 {
                                ws.update_row(row, cand, None);
                            } else {
                                ws.update_row_expected(row, arrive, cand);
                            }
                        }
                    }
                    problem.objective.slot_cost(k, cand, n)
                };
                let mut best: Option<(f64, usize)> = None;
                if scalar {
                    let base = problem.objective.slot_cost(k, &prior, n);
                    let sparse = &sparse[problem.regime_at(k)];
                    scores.clear();
                    for sel in choices {
                        let i = sel[0];
                        let h = &sparse[i];
                        // ph = P⁻ h over the row's nonzeros (P⁻ symmetric).
                        ph.iter_mut().for_each(|x| *x = 0.0);
                        for &(j, hj) in h {
                            for (x, pj) in ph.iter_mut().zip(&prior[j * n..(j + 1) * n]) {
                                *x += pj * hj;
                            }
                        }
                        let s: f64 = h.iter().map(|&(j, hj)| ph[j] * hj).sum::<f64>() + 1.0;
                        // (The lqg objective never gets here: it has its own branch.)
                        let reduction = match (&problem.objective, problem.objective.slot_weights())
                        {
                            (Objective::Weighted(w), _) => quad(w.as_slice(), &ph, n),
                            (_, Some(ws)) => quad(ws[k].as_slice(), &ph, n),
                            _ => ph.iter().map(|x| x * x).sum(),
                        };
                        scores.push(base - problem.delivery(k, i) * reduction / s);
                    }
                    let low = scores.iter().copied().fold(f64::INFINITY, f64::min);
                    let band = TIE_BAND * (base.abs() + (base - low).abs());
                    for (c, &score) in scores.iter().enumerate() {
                        if score <= low + band {
                            let cost = exact(c, &mut cand);
                            if best.is_none_or(|(b, _)| cost < b) {
                                best = Some((cost, c));
                                best_p.copy_from_slice(&cand);
                            }
                        }
                    }
                }
                if best.is_none() {
                    // Not a scalar slot, or scores that are not numbers: the
                    // full evaluation of every candidate decides.
                    for c in 0..choices.len() {
                        let cost = exact(c, &mut cand);
                        if best.is_none_or(|(b, _)| cost < b) {
                            best = Some((cost, c));
                            best_p.copy_from_slice(&cand);
                        }
                    }
                }
                best.expect("validated: every slot has a choice").1
            };
            slots.push(choices[c].clone());
            std::mem::swap(&mut p, &mut best_p);
        }
        Ok(Schedule::plain(self.label(), slots))
    }
}

/// `xᵀ W x` for a column-major `n × n` `W`.
fn quad(w: &[f64], x: &[f64], n: usize) -> f64 {
    w.chunks_exact(n)
        .zip(x)
        .map(|(col, xc)| xc * col.iter().zip(x).map(|(a, b)| a * b).sum::<f64>())
        .sum()
}
