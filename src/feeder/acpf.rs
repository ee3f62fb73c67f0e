//! The AC power flow of a radial feeder (backward/forward sweep), the
//! reference the linear model is checked against.

use nalgebra::Complex;

use super::network::Feeder;
use super::{FeederError, Result};

impl Feeder {
    /// Exact AC power flow of the radial feeder by backward/forward sweep,
    /// constant-power loads `p_load_pu + j q_load_pu` (consumption, one entry
    /// per bus index, the slack entry ignored), substation at 1∠0 p.u.
    /// Returns the complex bus voltages.
    pub fn ac_power_flow(&self, p_load_pu: &[f64], q_load_pu: &[f64]) -> Result<Vec<Complex<f64>>> {
        let n = self.n_buses();
        if p_load_pu.len() != n || q_load_pu.len() != n {
            return Err(FeederError::Options(format!(
                "power flow needs {n} loads, got {} and {}",
                p_load_pu.len(),
                q_load_pu.len()
            )));
        }
        let mut v = vec![Complex::new(1.0, 0.0); n];
        let mut current = vec![Complex::new(0.0, 0.0); n];
        for _ in 0..200 {
            // Reverse BFS order visits children before parents, so when k is
            // reached its children have already pushed their branch currents.
            for &k in self.order.iter().rev() {
                let s = Complex::new(p_load_pu[k], q_load_pu[k]);
                current[k] += (s / v[k]).conj();
                if let Some(p) = self.parent[k] {
                    let c = current[k];
                    current[p] += c;
                }
            }
            let mut change: f64 = 0.0;
            for &k in &self.order {
                if let Some(p) = self.parent[k] {
                    let z = Complex::new(self.r_pu[k], self.x_pu[k]);
                    let new = v[p] - z * current[k];
                    change = change.max((new - v[k]).norm());
                    v[k] = new;
                }
            }
            current.iter_mut().for_each(|c| *c = Complex::new(0.0, 0.0));
            if !change.is_finite() {
                break;
            }
            if change < 1e-13 {
                return Ok(v);
            }
        }
        Err(FeederError::Numeric(
            "AC power flow (backward/forward sweep) did not converge in 200 sweeps".into(),
        ))
    }

    /// AC voltage magnitudes with all published loads scaled by `load_scale`.
    pub fn ac_profile(&self, load_scale: f64) -> Result<Vec<f64>> {
        let p: Vec<f64> = self.p_load_pu.iter().map(|p| p * load_scale).collect();
        let q: Vec<f64> = self.q_load_pu.iter().map(|q| q * load_scale).collect();
        Ok(self
            .ac_power_flow(&p, &q)?
            .iter()
            .map(|v| v.norm())
            .collect())
    }
}
