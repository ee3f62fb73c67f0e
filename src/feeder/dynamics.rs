//! The discrete-time model handed to gridpoll: `A`, `B`, `Q`, `x0`, `P0`,
//! `D`, `E` and the meters, from a feeder's sensitivities and options.

use nalgebra::{Cholesky, DMatrix, DVector, SymmetricEigen};

use super::network::Feeder;
use super::{FeederError, Result};

// ---------------------------------------------------------------------------
// The gridpoll model
// ---------------------------------------------------------------------------

/// One sensor: a voltage-magnitude meter at a bus.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSpec {
    pub bus: usize,
    /// Standard deviation of the measurement noise, per unit voltage.
    pub noise_std_pu: f64,
}

/// Every modelling knob, with defaults matching the documented scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct FeederOptions {
    pub base_kv: f64,
    pub base_mva: f64,
    /// Buses with a reactive-power DER (one input each). Default 12, 18, 22,
    /// 25, 30, 33: the ends of all four branches of the feeder (18, 22, 25,
    /// 33), where the voltage is lowest and `X_jj` largest, plus the middle of
    /// the long trunk (12) and bus 30 with the feeder's largest reactive load
    /// (600 kvar, the classic capacitor location).
    pub der_buses: Vec<usize>,
    /// MVAr of one input unit (default 0.1 MVAr = 0.01 p.u.).
    pub der_step_mvar: f64,
    /// Default: eight meters. Feeder monitors (0.1 % noise) at the trunk
    /// buses 6 (junction of the 26–33 lateral), 9 and 14; inverter/AMI-grade
    /// meters (0.5 %) at the lateral ends 18, 22, 25, 33 and mid-lateral 29.
    /// The noisy meters sit where the unstable mode lives, so the scheduler
    /// has a real trade-off (the seed paper's noisy sensor 3 plays this role).
    pub sensors: Vec<SensorSpec>,
    /// Per-unit voltage of one state unit (default 0.01: state in % of
    /// nominal), for numerical scaling.
    pub voltage_unit_pu: f64,
    /// `a` in `A = a·I + c·X/λ_max(X)` (default 0.99: load changes mostly
    /// persist from one step to the next, with 1 % reversion per step).
    pub a_self: f64,
    /// `c` in `A = a·I + c·X/λ_max(X)` (default 0.04, so that the spectral
    /// radius is `a + c` = 1.03).
    pub a_coupling: f64,
    /// Per-step standard deviation of each bus's P and Q, as a fraction of
    /// that bus's load, independent across buses and between P and Q
    /// (default 0.05).
    pub load_fluctuation: f64,
    /// Standard deviation (p.u.) of an independent per-bus noise added to
    /// `Q` (unmodelled dynamics) so that `Q` is positive definite
    /// (default 1e-4 p.u. = 0.01 %).
    pub noise_floor_std_pu: f64,
    /// Uniform load step (fraction of every bus load) that creates `x0`
    /// (default 0.2). `P0 = x0 x0ᵀ + (per-bus independent steps of the same
    /// relative size) + floor`: a common-mode step of unknown size (one
    /// standard deviation = `x0`) plus per-bus scatter.
    pub load_step: f64,
    /// `D = deviation_weight · I` (default 1 per (state unit)²).
    pub deviation_weight: f64,
    /// `E = der_cost · I` (default 5 per (DER step)², the seed paper's E).
    pub der_cost: f64,
    pub horizon: usize,
    pub window: usize,
    pub slots_per_step: usize,
    pub runs: usize,
    pub seed: u64,
}

impl Default for FeederOptions {
    fn default() -> Self {
        let s = |bus, noise_std_pu| SensorSpec { bus, noise_std_pu };
        FeederOptions {
            base_kv: 12.66,
            base_mva: 10.0,
            der_buses: vec![12, 18, 22, 25, 30, 33],
            der_step_mvar: 0.1,
            sensors: vec![
                s(6, 0.001),
                s(9, 0.001),
                s(14, 0.001),
                s(18, 0.005),
                s(22, 0.005),
                s(25, 0.005),
                s(29, 0.005),
                s(33, 0.005),
            ],
            voltage_unit_pu: 0.01,
            a_self: 0.99,
            a_coupling: 0.04,
            load_fluctuation: 0.05,
            noise_floor_std_pu: 1e-4,
            load_step: 0.2,
            deviation_weight: 1.0,
            der_cost: 5.0,
            horizon: 40,
            window: 3,
            slots_per_step: 1,
            runs: 200,
            seed: 1,
        }
    }
}

/// A sensor in model units.
#[derive(Debug, Clone)]
pub struct Sensor {
    pub name: String,
    pub bus: usize,
    pub noise_std_pu: f64,
    pub h: DMatrix<f64>,
    pub r: DMatrix<f64>,
}

/// The discrete-time model handed to gridpoll, in scenario units (state in
/// `voltage_unit_pu`, input in DER steps).
#[derive(Debug, Clone)]
pub struct LinearModel {
    /// Bus of each state (row/column order).
    pub state_buses: Vec<usize>,
    /// Bus of each input.
    pub der_buses: Vec<usize>,
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub x0: DVector<f64>,
    pub x0_hat: DVector<f64>,
    pub p0: DMatrix<f64>,
    pub d: DMatrix<f64>,
    pub e: DMatrix<f64>,
    pub sensors: Vec<Sensor>,
    /// Eigenvalues of the symmetric `A`, ascending.
    pub a_eigenvalues: Vec<f64>,
    /// λ_max of the per-unit reactance sensitivity matrix `X`.
    pub x_lambda_max: f64,
}

impl LinearModel {
    pub fn spectral_radius(&self) -> f64 {
        self.a_eigenvalues
            .iter()
            .fold(0.0, |m: f64, l| m.max(l.abs()))
    }

    pub fn unstable_modes(&self) -> usize {
        self.a_eigenvalues.iter().filter(|l| l.abs() >= 1.0).count()
    }
}

fn check_bus(feeder: &Feeder, bus: usize, what: &str) -> Result<usize> {
    match feeder.index_of(bus) {
        None => Err(FeederError::Options(format!(
            "{what} bus {bus} is not a bus of the feeder"
        ))),
        Some(0) => Err(FeederError::Options(format!(
            "{what} bus {bus} is the slack bus, whose voltage is fixed"
        ))),
        Some(k) => Ok(k - 1),
    }
}

fn positive(v: f64, what: &str) -> Result<()> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(FeederError::Options(format!(
            "{what} must be positive and finite (got {v})"
        )))
    }
}

fn non_negative(v: f64, what: &str) -> Result<()> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(FeederError::Options(format!(
            "{what} must be non-negative and finite (got {v})"
        )))
    }
}

/// `S Σ Sᵀ` for diagonal `Σ = diag(sd²)`.
fn congruence(s: &DMatrix<f64>, sd: &DVector<f64>) -> DMatrix<f64> {
    let mut scaled = s.clone();
    for (j, mut col) in scaled.column_iter_mut().enumerate() {
        col *= sd[j];
    }
    &scaled * scaled.transpose()
}

/// Builds the gridpoll model from the feeder (see [`FeederOptions`] and the
/// module documentation for each choice).
pub fn build_model(feeder: &Feeder, opts: &FeederOptions) -> Result<LinearModel> {
    if opts.der_buses.is_empty() {
        return Err(FeederError::Options(
            "at least one DER bus is needed".into(),
        ));
    }
    if opts.sensors.is_empty() {
        return Err(FeederError::Options("at least one sensor is needed".into()));
    }
    positive(opts.der_step_mvar, "der_step_mvar")?;
    positive(opts.voltage_unit_pu, "voltage_unit_pu")?;
    positive(opts.noise_floor_std_pu, "noise_floor_std_pu")?;
    positive(opts.deviation_weight, "deviation_weight")?;
    positive(opts.der_cost, "der_cost")?;
    non_negative(opts.load_fluctuation, "load_fluctuation")?;
    non_negative(opts.load_step, "load_step")?;
    if !(opts.a_self.is_finite() && opts.a_coupling.is_finite()) {
        return Err(FeederError::Options(
            "a_self and a_coupling must be finite".into(),
        ));
    }
    for (v, what) in [
        (opts.horizon, "horizon"),
        (opts.window, "window"),
        (opts.slots_per_step, "slots_per_step"),
        (opts.runs, "runs"),
    ] {
        if v == 0 {
            return Err(FeederError::Options(format!("{what} must be at least 1")));
        }
    }
    if opts.slots_per_step > opts.sensors.len() {
        return Err(FeederError::Options(format!(
            "slots_per_step = {} exceeds the {} sensors",
            opts.slots_per_step,
            opts.sensors.len()
        )));
    }
    let mut der_idx = Vec::new();
    for &b in &opts.der_buses {
        let k = check_bus(feeder, b, "DER")?;
        if der_idx.contains(&k) {
            return Err(FeederError::Options(format!("DER bus {b} listed twice")));
        }
        der_idx.push(k);
    }
    let mut sensor_idx = Vec::new();
    for s in &opts.sensors {
        let k = check_bus(feeder, s.bus, "sensor")?;
        if sensor_idx.contains(&k) {
            return Err(FeederError::Options(format!(
                "sensor bus {} listed twice",
                s.bus
            )));
        }
        positive(
            s.noise_std_pu,
            &format!("noise of the sensor at bus {}", s.bus),
        )?;
        sensor_idx.push(k);
    }

    let sens = feeder.sensitivities();
    let n = sens.buses.len();
    let unit = 1.0 / opts.voltage_unit_pu;

    let x_eig = SymmetricEigen::new(sens.x.clone());
    let x_lambda_max = x_eig.eigenvalues.max();
    if x_lambda_max.is_nan() || x_lambda_max <= 0.0 {
        return Err(FeederError::Numeric(
            "the reactance sensitivity matrix has no positive eigenvalue (all reactances zero?)"
                .into(),
        ));
    }
    let a = DMatrix::identity(n, n) * opts.a_self + &sens.x * (opts.a_coupling / x_lambda_max);
    let mut a_eigenvalues: Vec<f64> = SymmetricEigen::new(a.clone())
        .eigenvalues
        .iter()
        .copied()
        .collect();
    a_eigenvalues.sort_by(f64::total_cmp);

    let step_pu = opts.der_step_mvar / opts.base_mva;
    let mut b = DMatrix::zeros(n, der_idx.len());
    for (c, &k) in der_idx.iter().enumerate() {
        b.set_column(c, &(sens.x.column(k) * (step_pu * unit)));
    }

    let (p, q) = feeder.loads(1.0);
    let floor = (opts.noise_floor_std_pu * unit).powi(2);
    let load_cov =
        |frac: f64| congruence(&sens.r, &(&p * frac)) + congruence(&sens.x, &(&q * frac));
    let mut qm = load_cov(opts.load_fluctuation) * (unit * unit);
    for i in 0..n {
        qm[(i, i)] += floor;
    }
    let x0 = -(&sens.r * &p + &sens.x * &q) * (opts.load_step * unit);
    let mut p0 = load_cov(opts.load_step) * (unit * unit) + &x0 * x0.transpose();
    for i in 0..n {
        p0[(i, i)] += floor;
    }
    // Symmetrise against rounding so downstream Cholesky sees exact symmetry.
    let qm = (&qm + qm.transpose()) * 0.5;
    let p0 = (&p0 + p0.transpose()) * 0.5;
    for (m, what) in [(&qm, "Q"), (&p0, "P0")] {
        if Cholesky::new(m.clone()).is_none() {
            return Err(FeederError::Numeric(format!(
                "{what} is not positive definite"
            )));
        }
    }

    let sensors = opts
        .sensors
        .iter()
        .zip(&sensor_idx)
        .map(|(s, &k)| {
            let mut h = DMatrix::zeros(1, n);
            h[(0, k)] = 1.0;
            Sensor {
                name: format!("V{}", s.bus),
                bus: s.bus,
                noise_std_pu: s.noise_std_pu,
                h,
                r: DMatrix::from_element(1, 1, (s.noise_std_pu * unit).powi(2)),
            }
        })
        .collect();

    Ok(LinearModel {
        state_buses: sens.buses.clone(),
        der_buses: opts.der_buses.clone(),
        a,
        b,
        q: qm,
        x0,
        x0_hat: DVector::zeros(n),
        p0,
        d: DMatrix::identity(n, n) * opts.deviation_weight,
        e: DMatrix::identity(der_idx.len(), der_idx.len()) * opts.der_cost,
        sensors,
        a_eigenvalues,
        x_lambda_max,
    })
}
