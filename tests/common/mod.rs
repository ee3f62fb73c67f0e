//! Shared helpers for the integration tests: random small problems from a
//! seeded RNG and the paper scenario.
#![allow(dead_code)]

pub mod balanced;
pub mod grid;
pub mod kalman;

use gridpoll::model::problem::{Problem, Selection};
use gridpoll::model::{Model, Objective, Sensor};
use gridpoll::scenario::Scenario;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn paper() -> Scenario {
    Scenario::load(&root().join("scenarios/paper.toml")).expect("paper scenario is valid")
}

fn rand_mat(rng: &mut ChaCha8Rng, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| scale * (rng.random::<f64>() * 2.0 - 1.0))
}

fn rand_pd(rng: &mut ChaCha8Rng, n: usize, floor: f64) -> DMatrix<f64> {
    let g = rand_mat(rng, n, n, 1.0);
    &g * g.transpose() * 0.5 + DMatrix::identity(n, n) * floor
}

/// A random model with `n` states, `sensors` sensors (1–2 rows each, coupled
/// noise), horizon `k`.
pub fn random_model(seed: u64, n: usize, sensors: usize, k: usize) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let a = rand_mat(&mut rng, n, n, 1.1);
    let b = rand_mat(&mut rng, n, 2, 1.0);
    let q = rand_pd(&mut rng, n, 0.05);
    let p0 = rand_pd(&mut rng, n, 0.2);
    let list = (0..sensors)
        .map(|i| {
            let m = 1 + (rng.random::<u32>() % 2) as usize;
            let h = rand_mat(&mut rng, m, n, 1.0);
            let r = rand_pd(&mut rng, m, 0.05);
            Sensor::new(format!("S{}", i + 1), h, r).expect("PD by construction")
        })
        .collect();
    Model {
        a,
        b,
        q,
        d: DMatrix::identity(n, n),
        e: DMatrix::identity(2, 2),
        sensors: list,
        x0: DVector::from_element(n, 1.0),
        x0_hat: DVector::zeros(n),
        p0,
        horizon: k,
    }
}

pub fn random_problem(seed: u64, n: usize, sensors: usize, k: usize) -> Problem {
    let model = random_model(seed, n, sensors, k);
    let order = (0..sensors).collect();
    Problem::new(model, Objective::Trace, 1, order, None).expect("one sensor per slot")
}

/// A random problem from [`random_model`] with a chosen objective, sensors
/// per slot and availability (`None`: all available).
pub fn random_problem_with(
    seed: u64,
    n: usize,
    sensors: usize,
    k: usize,
    objective: Objective,
    slots_per_step: usize,
    available: Option<Vec<Vec<bool>>>,
) -> Problem {
    let model = random_model(seed, n, sensors, k);
    let order = (0..sensors).collect();
    Problem::new(model, objective, slots_per_step, order, available).expect("valid problem")
}

/// A random `n × n` positive semidefinite matrix of rank `rank` (≤ n).
pub fn random_psd_of_rank(seed: u64, n: usize, rank: usize) -> DMatrix<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let g = rand_mat(&mut rng, n, rank, 1.0);
    &g * g.transpose()
}

/// Like [`random_model`] but with `A = a·I + c·G/σ_max(G)` for a random `G`,
/// so `‖A‖₂ ≤ a + c` (the paper's growth rates are 1.02–1.05): long horizons
/// stay well scaled, as benchmarks at `K = 40` need.
pub fn random_model_scaled(seed: u64, n: usize, sensors: usize, k: usize, a: f64, c: f64) -> Model {
    let mut model = random_model(seed, n, sensors, k);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let g = rand_mat(&mut rng, n, n, 1.0);
    let smax = g
        .singular_values()
        .iter()
        .copied()
        .fold(0.0f64, f64::max)
        .max(f64::MIN_POSITIVE);
    model.a = DMatrix::identity(n, n) * a + g * (c / smax);
    model
}

/// A trace-objective problem on [`random_model_scaled`] with `a = 0.95`,
/// `c = 0.08` (`‖A‖ ≤ 1.03`), one sensor per slot.
pub fn random_problem_scaled(seed: u64, n: usize, sensors: usize, k: usize) -> Problem {
    let model = random_model_scaled(seed, n, sensors, k, 0.95, 0.08);
    let order = (0..sensors).collect();
    Problem::new(model, Objective::Trace, 1, order, None).expect("one sensor per slot")
}

/// A random *decoupled* problem like the paper's: diagonal `A`, `Q`, `P0`,
/// sensor `i` watching state `i`, so covariances stay diagonal and many
/// nodes of the schedule tree nearly tie (hard on dominance rules).
pub fn random_diagonal_problem(seed: u64, n: usize, k: usize) -> Problem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
    let a = DMatrix::from_fn(
        n,
        n,
        |i, j| if i == j { d(&mut rng, 0.9, 1.1) } else { 0.0 },
    );
    let q = DMatrix::from_fn(
        n,
        n,
        |i, j| if i == j { d(&mut rng, 0.1, 1.0) } else { 0.0 },
    );
    let p0 = DMatrix::from_fn(
        n,
        n,
        |i, j| if i == j { d(&mut rng, 1.0, 5.0) } else { 0.0 },
    );
    let sensors = (0..n)
        .map(|i| {
            let h = DMatrix::from_fn(1, n, |_, j| if j == i { 1.0 } else { 0.0 });
            let r = DMatrix::from_element(1, 1, d(&mut rng, 0.1, 3.0));
            Sensor::new(format!("S{}", i + 1), h, r).expect("PD by construction")
        })
        .collect();
    let model = Model {
        a,
        b: DMatrix::identity(n, n),
        q,
        d: DMatrix::identity(n, n),
        e: DMatrix::identity(n, n),
        sensors,
        x0: DVector::from_element(n, 1.0),
        x0_hat: DVector::zeros(n),
        p0,
        horizon: k,
    };
    Problem::new(model, Objective::Trace, 1, (0..n).collect(), None).expect("one sensor per slot")
}

/// All schedules' minimum, by enumeration here (not the brute-force
/// scheduler, so the reference shares no code with the schedulers).
pub fn enumerated_optimum(problem: &Problem) -> f64 {
    fn rec(p: &Problem, k: usize, cur: &mut Vec<Selection>, best: &mut f64) {
        if k == p.horizon() {
            *best = best.min(p.cost_of(cur));
            return;
        }
        for c in p.choices(k) {
            cur.push(c.clone());
            rec(p, k + 1, cur, best);
            cur.pop();
        }
    }
    let mut best = f64::INFINITY;
    rec(problem, 0, &mut Vec::new(), &mut best);
    best
}

/// The objectives the certificate tests run on random problems.
#[derive(Clone, Copy, Debug)]
pub enum Obj {
    Trace,
    /// A random rank-one weight.
    Weighted,
    /// lqg with `x̂0 ≠ x0` and a random `P0`.
    Lqg,
    /// lqg with `P0 = (x0 − x̂0)(x0 − x̂0)ᵀ`, the prior consistent with `Δx0`.
    LqgConsistent,
}

/// The objective `obj` on `model` over `k` slots (seeded like
/// [`random_model`]); for [`Obj::LqgConsistent`] it first sets `model.p0`
/// to the prior consistent with `Δx0`.
pub fn objective(obj: Obj, model: &mut Model, seed: u64, k: usize) -> Objective {
    if matches!(obj, Obj::LqgConsistent) {
        let e = &model.x0 - &model.x0_hat;
        model.p0 = &e * e.transpose();
    }
    match obj {
        Obj::Trace => Objective::Trace,
        Obj::Weighted => Objective::Weighted(random_psd_of_rank(seed, model.a.nrows(), 1)),
        Obj::Lqg | Obj::LqgConsistent => lqg_objective(model, k),
    }
}

/// The lqg objective of `model` over `k` slots, from its finite-horizon LQR.
pub fn lqg_objective(model: &Model, k: usize) -> Objective {
    let lqr = gridpoll::model::lqr::finite_horizon(&model.a, &model.b, &model.d, &model.e, k)
        .expect("finite horizon LQR");
    Objective::Lqg(gridpoll::model::lqr::lqg_weights(model, &lqr))
}

/// An availability timeline where sensor `slot mod sensors` is down in
/// every even slot: every slot keeps at least `sensors − 1` sensors.
pub fn alternating_outages(k: usize, sensors: usize) -> Vec<Vec<bool>> {
    (0..k)
        .map(|j| {
            (0..sensors)
                .map(|i| j % 2 == 1 || i != j % sensors)
                .collect()
        })
        .collect()
}
