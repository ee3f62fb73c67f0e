//! The reproduction study of the seed paper (§IV): which of the settings the
//! paper leaves unstated reproduce its published sensor sequence, its Table I
//! and its ≈ 40 % cost reduction. Every number of `papers/REPRODUCTION.md`'s
//! study table comes from [`study`]; a test regenerates it and fails if the
//! committed table is out of date.
//!
//! Varied: the initial covariance `P0`, the initial estimate `x̂0`, the window
//! `d` and the window objective (the sum of `trace(P)` over the window, as in
//! Eq. trace, or the trace at the window's end only), and for the cost the
//! LQR index reading of Eq. (feedbackMatrix) (`M_{k+1}`, gridpoll's, or `M_k`
//! literally) and whether noise is counted (exact `E[J]`) or not (the
//! noise-free trajectory). Gains are exact (no sampling error).

use crate::model::kalman::CovWorkspace;
use crate::model::lqr::FiniteLqr;
use crate::model::problem::{Problem, Selection};
use crate::scenario::Scenario;
use crate::schedule::{self, SchedulerOptions};
use crate::sim::expected::{expected_cost, noise_free_cost, Prior};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// The sensor querying sequence printed in the paper (§IV), sensors from 1.
pub const PAPER_SEQUENCE: [usize; 40] = [
    1, 2, 3, 3, 1, 3, 2, 3, 1, 3, 1, 3, 2, 1, 3, 3, 1, 2, 3, 1, 3, 1, 2, 3, 1, 3, 1, 3, 2, 1, 3, 3,
    1, 2, 3, 1, 3, 1, 2, 3,
];
/// Table I of the paper: slots per sensor.
pub const PAPER_ALLOCATION: [usize; 3] = [14, 8, 18];
/// The paper's claimed cost reduction over round-robin, percent.
pub const PAPER_GAIN_PCT: f64 = 40.0;

/// One setting of the study.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// `P0` as a multiple of the identity.
    pub p0_scale: f64,
    /// `x̂0` used ("0" or "x0").
    pub x0_hat: &'static str,
    /// Window `d`.
    pub window: usize,
    /// Window objective: "sum" or "terminal".
    pub window_objective: &'static str,
    /// Slots where the schedule agrees with the published sequence (of 40).
    pub sequence_matches: usize,
    /// Slots per sensor.
    pub allocation: Vec<usize>,
    /// Σ trace(P_k) of the schedule.
    pub trace_cost: f64,
    /// Exact gain over round-robin in `E[J]`, percent (gridpoll's LQR index).
    pub gain_pct: f64,
    /// Exact gain with the literal `M_k` in Eq. (feedbackMatrix).
    pub gain_literal_lqr_pct: f64,
    /// Gain of the noise-free trajectories.
    pub gain_noise_free_pct: f64,
}

/// Sliding window whose window objective is the trace at the window's end
/// only (one reading of §III-B-3), ties to the lowest sensor numbers.
fn sliding_terminal(problem: &Problem, d: usize) -> Vec<Selection> {
    let n = problem.n();
    let nn = problem.state_len();
    let mut ws = CovWorkspace::new(n);
    let mut root = problem.initial_state();
    let mut out = Vec::new();
    let horizon = problem.horizon();
    for t in 0..horizon {
        let w = d.min(horizon - t);
        let c = problem.choices(t).len();
        let mut best = (f64::INFINITY, 0usize);
        for code in 0..c.pow(w as u32) {
            let mut p = root.clone();
            let mut next = vec![0.0; nn];
            let mut last = 0.0;
            for j in 0..w {
                let choice = (code / c.pow((w - 1 - j) as u32)) % c;
                last = problem.step(
                    &mut ws,
                    t + j,
                    &p,
                    &problem.choices(t + j)[choice],
                    &mut next,
                );
                std::mem::swap(&mut p, &mut next);
            }
            if last < best.0 {
                best = (last, code / c.pow((w - 1) as u32));
            }
        }
        let sel = problem.choices(t)[best.1].clone();
        let mut next = vec![0.0; nn];
        problem.step(&mut ws, t, &root, &sel, &mut next);
        root = next;
        out.push(sel);
    }
    out
}

/// Gains read with `M_k` in Eq. (feedbackMatrix), literally.
fn literal_lqr(s: &Scenario, base: &FiniteLqr) -> FiniteLqr {
    let m = &s.model;
    let l = (0..m.horizon)
        .map(|k| {
            let mk = &base.m[k];
            let sm = &m.e + m.b.transpose() * mk * &m.b;
            let rhs = m.b.transpose() * mk * &m.a;
            sm.cholesky().expect("E positive definite").solve(&rhs)
        })
        .collect();
    FiniteLqr {
        m: base.m.clone(),
        l,
    }
}

/// Runs the study on the paper scenario `s`.
pub fn study(s: &Scenario) -> Result<Vec<Row>, String> {
    let base_lqr = s.lqr().map_err(|e| e.to_string())?;
    let lit_lqr = literal_lqr(s, &base_lqr);
    let mut rows = Vec::new();
    for &p0_scale in &[1.0, 0.1, 10.0, 100.0] {
        for x0_hat in ["0", "x0"] {
            let mut sc = s.clone();
            sc.model.p0 = DMatrix::identity(sc.model.n(), sc.model.n()) * p0_scale;
            sc.model.x0_hat = if x0_hat == "0" {
                DVector::zeros(sc.model.n())
            } else {
                sc.model.x0.clone()
            };
            let problem = sc.problem().map_err(|e| e.to_string())?;
            let opts = SchedulerOptions::default();
            let rr = schedule::from_name("round-robin", &opts)
                .and_then(|x| x.schedule(&problem))
                .map_err(|e| e.to_string())?
                .slots;
            let gain = |slots: &[Selection], l: &FiniteLqr, noise: bool| {
                let j = |x: &[Selection]| {
                    if noise {
                        expected_cost(&problem, l, x, Prior::Fixed)
                    } else {
                        noise_free_cost(&problem, l, x)
                    }
                };
                100.0 * (1.0 - j(slots) / j(&rr))
            };
            for &(window, objective) in &[(1, "sum"), (5, "sum"), (5, "terminal")] {
                let slots = if objective == "sum" {
                    schedule::from_name(&format!("sliding-d{window}"), &opts)
                        .and_then(|x| x.schedule(&problem))
                        .map_err(|e| e.to_string())?
                        .slots
                } else {
                    sliding_terminal(&problem, window)
                };
                let numbers: Vec<usize> = slots
                    .iter()
                    .map(|x| crate::model::sensor_number(x[0]))
                    .collect();
                let matches = numbers
                    .iter()
                    .zip(PAPER_SEQUENCE.iter())
                    .filter(|(a, b)| a == b)
                    .count();
                let mut allocation = vec![0; problem.n_sensors()];
                slots.iter().for_each(|x| allocation[x[0]] += 1);
                rows.push(Row {
                    p0_scale,
                    x0_hat,
                    window,
                    window_objective: objective,
                    sequence_matches: matches,
                    allocation,
                    trace_cost: problem.cost_of(&slots),
                    gain_pct: gain(&slots, &base_lqr, true),
                    gain_literal_lqr_pct: gain(&slots, &lit_lqr, true),
                    gain_noise_free_pct: gain(&slots, &base_lqr, false),
                });
            }
        }
    }
    Ok(rows)
}

/// The study as a Markdown table (what papers/REPRODUCTION.md embeds).
pub fn markdown(rows: &[Row]) -> String {
    let mut out = String::from(
        "| P0 | x̂0 | d | window objective | matches published sequence | allocation S1/S2/S3 | Σ trace(P_k) | gain E[J] | gain, literal M_k | gain, noise-free |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        out.push_str(&format!(
            "| {}·I | {} | {} | {} | {}/40 | {} | {:.4} | {:.2} % | {:.2} % | {:.2} % |\n",
            r.p0_scale,
            r.x0_hat,
            r.window,
            r.window_objective,
            r.sequence_matches,
            r.allocation
                .iter()
                .map(|a| a.to_string())
                .collect::<Vec<_>>()
                .join("/"),
            r.trace_cost,
            r.gain_pct,
            r.gain_literal_lqr_pct,
            r.gain_noise_free_pct
        ));
    }
    out
}

/// What the columns of [`markdown`] mean, printed below the table.
pub fn legend() -> &'static str {
    "\nP0: the prior covariance as a multiple of I; x̂0: the filter's initial estimate (0, or the \
         true x0); d: the sliding window; window objective: Σ trace(P) over the window (sum) or \
         trace(P) at its end (terminal); matches: slots equal to the paper's published sequence; \
         allocation: slots per sensor (the paper's Table I); gain E[J]: exact gain over \
         round-robin in the expected cost (the paper claims 40 %), with gridpoll's LQR index, \
         with M_k read literally in Eq. (feedbackMatrix), and of the noise-free trajectories.\n"
}
