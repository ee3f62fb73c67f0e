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
    /// λ_max of the per-unit reactance sensitivity matrix `X` (stylised
    /// dynamics only).
    pub x_lambda_max: Option<f64>,
    /// The LinDistFlow sensitivities the model was built from (p.u.).
    pub r_sens: DMatrix<f64>,
    pub x_sens: DMatrix<f64>,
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

/// `a` of the default stylised dynamics ([`Dynamics::default_stylised`]).
pub const DEFAULT_A_SELF: f64 = 0.99;
/// `c` of the default stylised dynamics.
pub const DEFAULT_A_COUPLING: f64 = 0.04;
/// Per-step load fluctuation of the default stylised dynamics.
pub const DEFAULT_LOAD_FLUCTUATION: f64 = 0.05;

/// How the state evolves from slot to slot (`papers/feeder-model.md`
/// derives both).
#[derive(Debug, Clone, PartialEq)]
pub enum Dynamics {
    /// `A = a·I + c·X/λ_max(X)`: the stylised linearisation of
    /// `scenarios/ieee33.toml`; `Q` from independent per-step fluctuations of
    /// each bus load by `load_fluctuation` of itself.
    Stylised {
        a_self: f64,
        a_coupling: f64,
        load_fluctuation: f64,
    },
    /// Bus loads follow `δp_{k+1} = ρ δp_k + ε_k` (a random walk for
    /// `ρ = 1`) with `ε` independent across buses, standard deviation `step`
    /// × the bus's own load (P and Q separately). The state, the
    /// voltage-magnitude deviation `−(R δp + X δq)` plus the DERs' effect,
    /// then has `A = ρI` and `Q = R Σp Rᵀ + X Σq Xᵀ`.
    LoadWalk { rho: f64, step: f64 },
}

impl Dynamics {
    /// The stylised dynamics of `scenarios/ieee33.toml`: `a = 0.99` (load
    /// changes mostly persist from one step to the next, with 1 % reversion
    /// per step), `c = 0.04` (so that the spectral radius `a + c` is 1.03,
    /// inside the seed paper's 1.02–1.05), per-step load fluctuations of 5 %.
    pub fn default_stylised() -> Self {
        Dynamics::Stylised {
            a_self: DEFAULT_A_SELF,
            a_coupling: DEFAULT_A_COUPLING,
            load_fluctuation: DEFAULT_LOAD_FLUCTUATION,
        }
    }

    /// Short name (`stylised`, `load-walk`), as the CLI and scenarios spell it.
    pub fn name(&self) -> &'static str {
        match self {
            Dynamics::Stylised { .. } => "stylised",
            Dynamics::LoadWalk { .. } => "load-walk",
        }
    }
}

/// Everything the model needs besides the feeder.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSpec {
    pub dynamics: Dynamics,
    /// Buses with a reactive-power DER (one input each).
    pub der_buses: Vec<usize>,
    /// MVAr of one input unit.
    pub der_step_mvar: f64,
    /// The meters, in sensor order.
    pub sensors: Vec<SensorSpec>,
    /// Per-unit voltage of one state unit.
    pub voltage_unit_pu: f64,
    /// Independent per-bus process-noise floor (p.u. standard deviation).
    pub noise_floor_std_pu: f64,
    /// Uniform load step (fraction of every bus load) creating `x0`.
    pub load_step: f64,
    /// `D = deviation_weight · I`.
    pub deviation_weight: f64,
    /// `E = der_cost · I`.
    pub der_cost: f64,
}

/// Builds the gridpoll model of `feeder` under `spec`: state = `Δ|V|` at the
/// non-slack buses (`bus_ids[1..]` order) in units of `voltage_unit_pu`,
/// inputs = reactive power of the DERs in steps of `der_step_mvar`.
pub fn build_feeder_model(feeder: &Feeder, spec: &ModelSpec) -> Result<LinearModel> {
    if spec.der_buses.is_empty() {
        return Err(FeederError::Options(
            "at least one DER bus is needed".into(),
        ));
    }
    if spec.sensors.is_empty() {
        return Err(FeederError::Options("at least one sensor is needed".into()));
    }
    positive(spec.der_step_mvar, "der_step_mvar")?;
    positive(spec.voltage_unit_pu, "voltage_unit_pu")?;
    positive(spec.noise_floor_std_pu, "noise_floor_std_pu")?;
    positive(spec.deviation_weight, "deviation_weight")?;
    positive(spec.der_cost, "der_cost")?;
    match spec.dynamics {
        Dynamics::Stylised {
            a_self,
            a_coupling,
            load_fluctuation,
        } => {
            non_negative(load_fluctuation, "load_fluctuation")?;
            non_negative(spec.load_step, "load_step")?;
            if !(a_self.is_finite() && a_coupling.is_finite()) {
                return Err(FeederError::Options(
                    "a_self and a_coupling must be finite".into(),
                ));
            }
        }
        Dynamics::LoadWalk { rho, step } => {
            non_negative(step, "walk_step")?;
            non_negative(spec.load_step, "load_step")?;
            if !(rho > 0.0 && rho <= 1.0) {
                return Err(FeederError::Options(format!(
                    "rho must be in (0, 1] (1: a random walk; got {rho})"
                )));
            }
        }
    }
    let mut der_idx = Vec::new();
    for &b in &spec.der_buses {
        let k = check_bus(feeder, b, "DER")?;
        if der_idx.contains(&k) {
            return Err(FeederError::Options(format!("DER bus {b} listed twice")));
        }
        der_idx.push(k);
    }
    let mut sensor_idx = Vec::new();
    let mut metered = vec![false; feeder.n_buses()];
    for s in &spec.sensors {
        let k = check_bus(feeder, s.bus, "sensor")?;
        if metered[k] {
            return Err(FeederError::Options(format!(
                "sensor bus {} listed twice",
                s.bus
            )));
        }
        metered[k] = true;
        positive(
            s.noise_std_pu,
            &format!("noise of the sensor at bus {}", s.bus),
        )?;
        sensor_idx.push(k);
    }

    let sens = feeder.sensitivities();
    let n = sens.buses.len();
    let unit = 1.0 / spec.voltage_unit_pu;

    let (a, a_eigenvalues, x_lambda_max, fluctuation) = match spec.dynamics {
        Dynamics::Stylised {
            a_self,
            a_coupling,
            load_fluctuation,
        } => {
            let x_eig = SymmetricEigen::new(sens.x.clone());
            let x_lambda_max = x_eig.eigenvalues.max();
            if x_lambda_max.is_nan() || x_lambda_max <= 0.0 {
                return Err(FeederError::Numeric(
                    "the reactance sensitivity matrix has no positive eigenvalue (all reactances zero?)"
                        .into(),
                ));
            }
            let a = DMatrix::identity(n, n) * a_self + &sens.x * (a_coupling / x_lambda_max);
            let mut a_eigenvalues: Vec<f64> = SymmetricEigen::new(a.clone())
                .eigenvalues
                .iter()
                .copied()
                .collect();
            a_eigenvalues.sort_by(f64::total_cmp);
            (a, a_eigenvalues, Some(x_lambda_max), load_fluctuation)
        }
        Dynamics::LoadWalk { rho, step } => {
            (DMatrix::identity(n, n) * rho, vec![rho; n], None, step)
        }
    };

    let step_pu = spec.der_step_mvar / feeder.base_mva;
    let mut b = DMatrix::zeros(n, der_idx.len());
    for (c, &k) in der_idx.iter().enumerate() {
        b.set_column(c, &(sens.x.column(k) * (step_pu * unit)));
    }

    let (p, q) = feeder.loads(1.0);
    let floor = (spec.noise_floor_std_pu * unit).powi(2);
    let load_cov =
        |frac: f64| congruence(&sens.r, &(&p * frac)) + congruence(&sens.x, &(&q * frac));
    let mut qm = load_cov(fluctuation) * (unit * unit);
    for i in 0..n {
        qm[(i, i)] += floor;
    }
    let x0 = -(&sens.r * &p + &sens.x * &q) * (spec.load_step * unit);
    let mut p0 = load_cov(spec.load_step) * (unit * unit) + &x0 * x0.transpose();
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

    let sensors = spec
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
        der_buses: spec.der_buses.clone(),
        a,
        b,
        q: qm,
        x0,
        x0_hat: DVector::zeros(n),
        p0,
        d: DMatrix::identity(n, n) * spec.deviation_weight,
        e: DMatrix::identity(der_idx.len(), der_idx.len()) * spec.der_cost,
        sensors,
        a_eigenvalues,
        x_lambda_max,
        r_sens: sens.r,
        x_sens: sens.x,
    })
}

// ---------------------------------------------------------------------------
// Defaults for imported feeders: DER sites and meters
// ---------------------------------------------------------------------------

/// The default DER sites of an imported feeder: the `count` non-slack buses
/// with the largest apparent load `|P + jQ|` (consumption or, for a negative
/// load, net generation: where an inverter or a large customer already is),
/// ties to the lower bus number; in ascending bus order.
pub fn default_der_buses(feeder: &Feeder, count: usize) -> Vec<usize> {
    let mut ranked: Vec<(f64, usize)> = (1..feeder.n_buses())
        .map(|k| {
            (
                feeder.p_load_pu[k].hypot(feeder.q_load_pu[k]),
                feeder.bus_ids[k],
            )
        })
        .collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut out: Vec<usize> = ranked.iter().take(count).map(|r| r.1).collect();
    out.sort_unstable();
    out
}

/// Which buses a class of meters covers.
#[derive(Debug, Clone, PartialEq)]
pub enum MeterSet {
    /// These buses, in this order.
    Buses(Vec<usize>),
    /// Every non-slack bus not metered by an earlier class, ascending.
    All,
    /// Every lateral end (leaf of the tree) not metered by an earlier class.
    Leaves,
}

/// A class of meters sharing one noise level (a feeder monitor, an AMI meter).
#[derive(Debug, Clone, PartialEq)]
pub struct MeterClass {
    /// Label (for comments and messages).
    pub name: String,
    /// Noise standard deviation, p.u. voltage.
    pub std_pu: f64,
    pub buses: MeterSet,
}

/// The meters of the classes, in class order: a bus named explicitly by two
/// classes is an error; `all` and `leaves` take what earlier classes left.
pub fn resolve_meters(feeder: &Feeder, classes: &[MeterClass]) -> Result<Vec<SensorSpec>> {
    let mut out: Vec<SensorSpec> = Vec::new();
    let mut metered = vec![false; feeder.n_buses()];
    for class in classes {
        positive(
            class.std_pu,
            &format!("noise of the meter class {}", class.name),
        )?;
        let buses: Vec<usize> = match &class.buses {
            MeterSet::Buses(list) => list.clone(),
            // `metered` is indexed by state (bus index − 1), as check_bus returns.
            MeterSet::All => (1..feeder.n_buses())
                .filter(|&k| !metered[k - 1])
                .map(|k| feeder.bus_ids[k])
                .collect(),
            MeterSet::Leaves => feeder
                .leaves()
                .into_iter()
                .filter(|b| feeder.index_of(*b).is_some_and(|k| !metered[k - 1]))
                .collect(),
        };
        for bus in buses {
            let k = check_bus(feeder, bus, "sensor")?;
            if metered[k] {
                return Err(FeederError::Options(format!(
                    "sensor bus {bus} listed twice"
                )));
            }
            metered[k] = true;
            out.push(SensorSpec {
                bus,
                noise_std_pu: class.std_pu,
            });
        }
    }
    Ok(out)
}
