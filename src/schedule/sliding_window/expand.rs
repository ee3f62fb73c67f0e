//! All children of one node of the schedule tree in one call: the prediction
//! `A P Aᵀ + Q` is the same for every selection of a slot, so it is computed
//! once and each child only applies its own rows.
//!
//! Bit for bit [`Problem::step`]: the same kernels of [`CovWorkspace`] run on
//! the same inputs in the same order (the prediction fills every entry of its
//! output, so updating a copy of it is updating it in place), and the slot
//! cost is the objective's own. The unit test below holds the two side by
//! side on every kind of problem `step` distinguishes (lqg's `[P, P̃]` state,
//! packet loss, noise regimes, multi-row sensors, several sensors a slot).
//! At `n = 32` with a dense `A` the prediction is most of a step, so a node's
//! eight children cost little more than one.

use crate::model::kalman::CovWorkspace;
use crate::model::problem::{Problem, Selection};

/// Writes the children of the state `parent` for the selections `choices`
/// of slot index `slot` into `out` (`choices.len()` states of `nn =
/// problem.state_len()` entries) and their slot costs into `costs`;
/// `predicted` is scratch of `nn` entries.
#[allow(clippy::too_many_arguments)]
pub(super) fn children(
    problem: &Problem,
    ws: &mut CovWorkspace,
    slot: usize,
    parent: &[f64],
    choices: &[Selection],
    predicted: &mut [f64],
    out: &mut [f64],
    costs: &mut [f64],
) {
    let n = problem.n();
    let nn = n * n;
    let len = problem.state_len();
    let (a, q, rows) = (&problem.model.a, problem.q_at(slot), problem.rows_at(slot));
    let lqg = problem.objective.needs_true_error();
    ws.predict(a, q, &parent[..nn], &mut predicted[..nn]);
    if lqg {
        ws.predict(a, q, &parent[nn..2 * nn], &mut predicted[nn..2 * nn]);
    }
    for ((sel, child), cost) in choices
        .iter()
        .zip(out.chunks_exact_mut(len))
        .zip(costs.iter_mut())
    {
        child.copy_from_slice(&predicted[..len]);
        if lqg {
            let (p, pt) = child.split_at_mut(nn);
            for &i in sel {
                for row in rows.of(i) {
                    ws.update_row_pair(row, p, pt);
                }
            }
        } else {
            for &i in sel {
                let arrive = problem.delivery(slot, i);
                for row in rows.of(i) {
                    if arrive == 1.0 {
                        ws.update_row(row, child, None);
                    } else {
                        ws.update_row_expected(row, arrive, child);
                    }
                }
            }
        }
        *cost = problem.objective.slot_cost(slot, child, n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::events::{NoiseRegime, Timeline};
    use crate::model::{Model, Objective, Sensor};
    use nalgebra::{DMatrix, DVector};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn mat(rng: &mut ChaCha8Rng, r: usize, c: usize) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| rng.random::<f64>() * 2.0 - 1.0)
    }

    fn pd(rng: &mut ChaCha8Rng, n: usize) -> DMatrix<f64> {
        let g = mat(rng, n, n);
        &g * g.transpose() + DMatrix::identity(n, n) * 0.1
    }

    fn sensors(rng: &mut ChaCha8Rng, n: usize, count: usize) -> Vec<Sensor> {
        (0..count)
            .map(|i| {
                let m = 1 + i % 2;
                let h = mat(rng, m, n);
                Sensor::new(format!("S{i}"), h, pd(rng, m)).expect("positive definite R")
            })
            .collect()
    }

    /// Problems of every kind `Problem::step` tells apart.
    fn problems(seed: u64) -> Vec<Problem> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::new();
        for n in [2usize, 3, 5, 9] {
            let k = 6;
            let model = Model {
                a: mat(&mut rng, n, n) * 1.1,
                b: mat(&mut rng, n, 2),
                q: pd(&mut rng, n),
                d: DMatrix::identity(n, n),
                e: DMatrix::identity(2, 2),
                sensors: sensors(&mut rng, n, 4),
                x0: DVector::from_element(n, 1.0),
                x0_hat: DVector::zeros(n),
                p0: pd(&mut rng, n),
                horizon: k,
            };
            let order: Vec<usize> = (0..4).collect();
            let w = pd(&mut rng, n);
            for (objective, s) in [
                (Objective::Trace, 1),
                (Objective::Weighted(w.clone()), 2),
                (Objective::Lqg(vec![w.clone(); k]), 1),
            ] {
                let lqg = matches!(objective, Objective::Lqg(_));
                let timeline = Timeline {
                    regimes: vec![NoiseRegime {
                        from: 3,
                        q: pd(&mut rng, n),
                        sensors: model
                            .sensors
                            .iter()
                            .map(|old| {
                                let r = pd(&mut rng, old.h.nrows());
                                Sensor::new(old.name.clone(), old.h.clone(), r)
                                    .expect("positive definite R")
                            })
                            .collect(),
                    }],
                    loss: (!lqg).then(|| {
                        (0..k)
                            .map(|t| (0..4).map(|i| [0.0, 0.3][(t + i) % 2]).collect())
                            .collect()
                    }),
                    ..Timeline::default()
                };
                let p =
                    Problem::with_timeline(model.clone(), objective, s, order.clone(), &timeline)
                        .expect("valid problem");
                out.push(p);
            }
        }
        out
    }

    #[test]
    fn children_are_problem_step_bit_for_bit() {
        for seed in 0..3 {
            for p in problems(seed) {
                let len = p.state_len();
                let mut ws = CovWorkspace::new(p.n());
                let mut state = p.initial_state();
                let mut predicted = vec![0.0; len];
                for slot in 0..p.horizon() {
                    let choices = p.choices(slot);
                    let mut out = vec![0.0; choices.len() * len];
                    let mut costs = vec![0.0; choices.len()];
                    children(
                        &p,
                        &mut ws,
                        slot,
                        &state,
                        choices,
                        &mut predicted,
                        &mut out,
                        &mut costs,
                    );
                    let mut want = vec![0.0; len];
                    for (c, sel) in choices.iter().enumerate() {
                        let cost = p.step(&mut ws, slot, &state, sel, &mut want);
                        assert_eq!(cost.to_bits(), costs[c].to_bits(), "slot {slot} {sel:?}");
                        let got = &out[c * len..(c + 1) * len];
                        assert!(
                            got.iter()
                                .zip(&want)
                                .all(|(a, b)| a.to_bits() == b.to_bits()),
                            "slot {slot} {sel:?}"
                        );
                    }
                    // Walk on along the last child, so later slots start
                    // from an updated state (and the regime change is met).
                    let last = choices.len() - 1;
                    state.copy_from_slice(&out[last * len..]);
                }
            }
        }
    }
}
