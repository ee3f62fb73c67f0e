//! Packet loss with `0 < p < 1` against oracles that do not share the
//! simulator's code:
//! - the planner's expected one-step update `(1 − q)P⁻ + q·update(P⁻)`
//!   against the Monte Carlo second moment of the simulated estimation error;
//! - the simulator's realised drop rate against `p`, with a stated bound;
//! - `loss_planning = "realised"` against a closed loop stepped by hand in
//!   this file (its own Kalman filter, its own greedy choice on the realised
//!   covariance), run for run.

use gridpoll::scenario::Scenario;
use gridpoll::schedule::{self, SchedulerOptions};
use gridpoll::sim::closed_loop::{monte_carlo, monte_carlo_replanned, SimConfig};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn paper_text() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper.toml"))
        .expect("the paper scenario ships with the crate")
}

/// The paper scenario with `replace` applied and `extra` appended.
fn scenario(replace: &[(&str, &str)], extra: &str) -> Scenario {
    let mut text = paper_text();
    for (a, b) in replace {
        assert!(text.contains(a), "paper.toml has no {a:?}");
        text = text.replace(a, b);
    }
    text.push_str(extra);
    Scenario::parse("loss.toml", &text).expect("a valid scenario")
}

fn example_cfg(seed: u64) -> SimConfig {
    SimConfig {
        runs: 1,
        seed,
        keep_example: true,
        keep_bands: false,
    }
}

/// With the error known at the start (x̂0 = x0, P0 ≈ 0) the error after one
/// slot is the process noise, filtered when S1's report arrives (probability
/// q) and not otherwise, so its second moment is exactly the mixture
/// `(1 − q) P⁻ + q·update(P⁻)` that expected planning uses. The mean of
/// `e_i²` over independent episodes must match the planner's covariance
/// within 4.5 standard errors (measured from the same samples).
#[test]
fn expected_update_is_the_error_moment_after_one_lossy_slot() {
    let p_loss = 0.4;
    let s = scenario(
        &[
            ("horizon = 40", "horizon = 1"),
            ("x0 = [30.0, 10.0, 20.0]", "x0 = [0.0, 0.0, 0.0]"),
            (
                "P0 = [[1.0, 0.0, 0.0],\n      [0.0, 1.0, 0.0],\n      [0.0, 0.0, 1.0]]",
                "P0 = [[1e-9, 0.0, 0.0],\n      [0.0, 1e-9, 0.0],\n      [0.0, 0.0, 1e-9]]",
            ),
            // A correlated Q, so that the update of voltage 1 also moves 2.
            (
                "Q = [[0.05, 0.0, 0.0],\n     [0.0, 0.02, 0.0],",
                "Q = [[0.05, 0.02, 0.0],\n     [0.02, 0.02, 0.0],",
            ),
        ],
        &format!("\n[[events]]\nkind = \"packet_loss\"\nsensor = 1\np = {p_loss}\n"),
    );
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let slots = vec![vec![0usize]];
    let (covs, _) = problem.evaluate(&slots);
    let planned = DMatrix::from_column_slice(3, 3, &covs[0]);

    // Independent check of the planner's formula itself: the mixture of the
    // prediction and its Kalman update, written out here.
    let q = &s.model.q;
    let pm = q + &s.model.a * &s.model.p0 * s.model.a.transpose();
    let h = DVector::from_vec(vec![1.0 / 0.1f64.sqrt(), 0.0, 0.0]);
    let ph = &pm * &h;
    let upd = &pm - &ph * ph.transpose() / (h.dot(&ph) + 1.0);
    let mixture = &pm * p_loss + &upd * (1.0 - p_loss);
    assert!(
        (&planned - &mixture).abs().max() <= 1e-12 * mixture.abs().max(),
        "planned {planned} vs mixture {mixture}"
    );

    let runs = 20_000;
    let mut sq: Vec<Vec<f64>> = (0..3).map(|_| Vec::with_capacity(runs)).collect();
    let mut cross = Vec::with_capacity(runs);
    for seed in 0..runs as u64 {
        let mc = monte_carlo(&problem, &lqr, &slots, &example_cfg(1000 + seed));
        let ep = mc.example.expect("example kept");
        let e: Vec<f64> = (0..3).map(|i| ep.state[1][i] - ep.estimate[1][i]).collect();
        for i in 0..3 {
            sq[i].push(e[i] * e[i]);
        }
        cross.push(e[0] * e[1]);
    }
    let check = |xs: &[f64], want: f64, what: &str| {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        let se = (var / n).sqrt();
        assert!(
            (mean - want).abs() <= 4.5 * se,
            "{what}: Monte Carlo {mean} ± {se} vs expected update {want}"
        );
        se
    };
    let mut se1 = 0.0;
    for (i, xs) in sq.iter().enumerate() {
        let se = check(xs, planned[(i, i)], &format!("E[e{}²]", i + 1));
        if i == 0 {
            se1 = se;
        }
    }
    check(&cross, planned[(0, 1)], "E[e1 e2]");
    // The check can tell: the mixture is more than 10 standard errors from
    // both the always-arrives and the never-arrives moments, so a simulator
    // that ignored the loss (or lost every report) would fail above.
    let want = planned[(0, 0)];
    assert!(
        (want - upd[(0, 0)]).abs() > 10.0 * se1,
        "{want} vs {}",
        upd[(0, 0)]
    );
    assert!(
        (want - pm[(0, 0)]).abs() > 10.0 * se1,
        "{want} vs {}",
        pm[(0, 0)]
    );
}

/// S1 polled in every slot of a long horizon, each report lost with
/// probability p. A lost report leaves the estimate at its prediction
/// `A x̂ + B u`, bit for bit (`kalman::predict_mean` sums in the simulator's
/// order); an arrival moves it (the innovation is never exactly 0). The
/// count of lost slots is Binomial(K·runs, p): it must fall within 4.5 of its
/// standard deviations of K·runs·p (a false alarm has probability < 1e-5).
#[test]
fn realised_drop_rate_matches_the_loss_probability() {
    let p_loss = 0.3;
    let horizon = 3000;
    let s = scenario(
        &[("horizon = 40", &format!("horizon = {horizon}"))],
        &format!("\n[[events]]\nkind = \"packet_loss\"\nsensor = 1\np = {p_loss}\n"),
    );
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let slots = vec![vec![0usize]; horizon];
    let (a, b) = (&s.model.a, &s.model.b);
    let mut lost = 0usize;
    let seeds = 4u64;
    let mut pred = vec![0.0; 3];
    for seed in 0..seeds {
        let ep = monte_carlo(&problem, &lqr, &slots, &example_cfg(77 + seed))
            .example
            .expect("example kept");
        for k in 1..=horizon {
            gridpoll::model::kalman::predict_mean(
                a,
                b,
                &ep.estimate[k - 1],
                &ep.control[k - 1],
                &mut pred,
            );
            if pred == ep.estimate[k] {
                lost += 1;
            }
        }
    }
    let trials = (horizon as u64 * seeds) as f64;
    let sd = (trials * p_loss * (1.0 - p_loss)).sqrt();
    assert!(
        (lost as f64 - trials * p_loss).abs() <= 4.5 * sd,
        "{lost} of {trials} reports lost; expected {} ± {sd}",
        trials * p_loss
    );
}

/// The simulator's stream layout (documented in `src/sim/closed_loop.rs`): run `r`
/// draws from ChaCha8(seed) on stream r the process noise (n normals), then
/// the measurement noise of every sensor row (here one per sensor); arrivals
/// come from ChaCha8(seed ^ this salt) on stream r, one uniform per sensor
/// per slot, lost when the draw ≥ the delivery probability.
const LOSS_SALT: u64 = 0x6c6f_7373_2d73_616c;

/// One closed-loop run with greedy re-planning on the realised covariance,
/// written from the equations: u = −L_k x̂, x⁺ = A x + B u + Q^{1/2} z,
/// x̂⁻ = A x̂ + B u, P⁻ = A P Aᵀ + Q, the sensor with the largest expected
/// trace reduction q_i ‖P⁻h‖² / (hᵀP⁻h + 1) (lowest number on ties), then the
/// Kalman update if its report arrives. Returns J.
fn hand_stepped_run(s: &Scenario, q_deliver: &[f64], seed: u64, run: u64) -> f64 {
    let m = &s.model;
    let lqr = s.lqr().expect("lqr");
    let n = m.a.nrows();
    let rows: Vec<DVector<f64>> = m
        .sensors
        .iter()
        .map(|sen| {
            assert_eq!(
                sen.h.nrows(),
                1,
                "this oracle is written for scalar sensors"
            );
            sen.h.row(0).transpose() / sen.r[(0, 0)].sqrt()
        })
        .collect();
    let eig = m.q.clone().symmetric_eigen();
    let q_half = &eig.eigenvectors * DMatrix::from_diagonal(&eig.eigenvalues.map(|v| v.sqrt()));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(run);
    let mut loss_rng = ChaCha8Rng::seed_from_u64(seed ^ LOSS_SALT);
    loss_rng.set_stream(run);
    let (mut x, mut xh, mut p) = (m.x0.clone(), m.x0_hat.clone(), m.p0.clone());
    let mut cost = 0.0;
    for k in 0..m.horizon {
        let u = -&lqr.l[k] * &xh;
        cost += u.dot(&(&m.e * &u));
        let z = DVector::from_fn(n, |_, _| rng.sample::<f64, _>(StandardNormal));
        let v: Vec<f64> = (0..rows.len())
            .map(|_| rng.sample::<f64, _>(StandardNormal))
            .collect();
        x = &m.a * &x + &m.b * &u + &q_half * z;
        xh = &m.a * &xh + &m.b * &u;
        let lost: Vec<bool> = q_deliver
            .iter()
            .map(|&q| loss_rng.random::<f64>() >= q)
            .collect();
        let pm = &m.a * &p * m.a.transpose() + &m.q;
        let score = |i: usize| {
            let ph = &pm * &rows[i];
            q_deliver[i] * ph.norm_squared() / (rows[i].dot(&ph) + 1.0)
        };
        let mut best = 0;
        for i in 1..rows.len() {
            if score(i) > score(best) {
                best = i;
            }
        }
        p = pm.clone();
        if !lost[best] {
            let h = &rows[best];
            let ph = &pm * h;
            let gain = &ph / (h.dot(&ph) + 1.0);
            let y = h.dot(&x) + v[best];
            xh += &gain * (y - h.dot(&xh));
            let i_kh = DMatrix::identity(n, n) - &gain * h.transpose();
            p = &i_kh * &pm * i_kh.transpose() + &gain * gain.transpose();
        }
        cost += x.dot(&(&m.d * &x));
    }
    cost
}

#[test]
fn realised_replanning_equals_a_hand_stepped_loop_at_half_loss() {
    let s = scenario(
        &[
            ("horizon = 40", "horizon = 15"),
            (
                "baseline = \"round-robin\"",
                "baseline = \"round-robin\"\nloss_planning = \"realised\"",
            ),
        ],
        "\n[[events]]\nkind = \"packet_loss\"\np = 0.5\n",
    );
    let problem = s.problem().expect("problem");
    let lqr = s.lqr().expect("lqr");
    let greedy = schedule::from_name("greedy", &SchedulerOptions::default()).expect("greedy");
    let open_loop = greedy.schedule(&problem).expect("plan").slots;
    let cfg = SimConfig {
        runs: 40,
        seed: 9,
        keep_example: false,
        keep_bands: false,
    };
    let mc = monte_carlo_replanned(&problem, &lqr, &open_loop, &cfg, greedy.as_ref())
        .expect("greedy re-plans");
    let fixed = monte_carlo(&problem, &lqr, &open_loop, &cfg);
    let deliver = [0.5, 0.5, 0.5];
    let mut replans_differ = false;
    for (r, &j) in mc.costs.iter().enumerate() {
        let hand = hand_stepped_run(&s, &deliver, cfg.seed, r as u64);
        assert!(
            (j - hand).abs() <= 1e-9 * hand,
            "run {r}: simulator J = {j}, hand-stepped J = {hand}"
        );
        replans_differ |= (j - fixed.costs[r]).abs() > 1e-9 * j;
    }
    // The oracle must see re-planning at work: with half the reports lost the
    // realised covariance departs from the plan, and so do the costs.
    assert!(replans_differ, "re-planning never changed a run");
}
