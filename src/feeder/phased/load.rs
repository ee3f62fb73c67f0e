//! Load elements and their voltage dependence, OpenDSS's models 1, 2, 4
//! and 5 as exponential loads
//!
//! ```text
//! S(V) = P₀ (|V|/V₀)^a + j Q₀ (|V|/V₀)^b
//! ```
//!
//! with `(a, b)` = (0, 0) for constant power (model 1), (2, 2) for constant
//! impedance (2), (1, 1) for constant current magnitude (5: the current
//! keeps `|S₀|/V₀` and follows the voltage's angle) and the CVR exponents
//! (model 4, 1 and 2 by default) — inside `vmin ≤ |V|/V₀ ≤ vmax`. Outside
//! it a model other than 2 follows OpenDSS (its load model since 2014, the
//! constant-current variant since 2018): above `vmax` the constant
//! impedance `Y₀/vmax²` (`Y₀/vmax` for constant current), below `vlow` the
//! nominal impedance `Y₀ = S₀*/V₀²`, and between `vlow` and `vmin` a
//! current whose magnitude is linear in `|V|` from `Y₀ vlow V₀` to the
//! in-band current at `vmin` (`Y₀ V₀ / vmin`, or `Y₀ V₀` for constant
//! current) — so a load never asks for more current than its impedance
//! would as the voltage collapses.

use super::C;

/// A load's voltage model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadModel {
    /// OpenDSS's model number (1, 2, 4 or 5), kept for reports.
    pub number: u8,
    /// Exponents of P and Q in `|V|/V₀`.
    pub p_exp: f64,
    pub q_exp: f64,
    pub vmin: f64,
    pub vmax: f64,
    pub vlow: f64,
}

impl LoadModel {
    /// OpenDSS model `number` with its limits (`cvr` = (CVRwatts, CVRvars)
    /// for model 4).
    pub fn opendss(number: u8, cvr: (f64, f64), vmin: f64, vmax: f64, vlow: f64) -> LoadModel {
        let (p_exp, q_exp) = match number {
            1 => (0.0, 0.0),
            2 => (2.0, 2.0),
            4 => cvr,
            5 => (1.0, 1.0),
            _ => unreachable!("the reader refuses other models"),
        };
        LoadModel {
            number,
            p_exp,
            q_exp,
            vmin,
            vmax,
            vlow,
        }
    }
}

/// One element of a load: between node `a` and node `b` (ground when
/// `None`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadElement {
    pub a: usize,
    pub b: Option<usize>,
    /// Power drawn at `v0` (W + j var), before any multiplier.
    pub s0: C,
    /// The element's rated voltage (volts across it).
    pub v0: f64,
}

impl LoadElement {
    /// The nominal admittance `Y₀ = S₀* / V₀²` (times `scale`).
    pub fn y0(&self, scale: f64) -> C {
        self.s0.conj() * (scale / (self.v0 * self.v0))
    }

    /// The current the element draws (from `a` to `b`) at voltage `v`
    /// across it, with its power scaled by `scale`.
    pub fn current(&self, model: &LoadModel, v: C, scale: f64) -> C {
        self.current_pq(model, v, scale, scale)
    }

    /// [`LoadElement::current`] with the active and the reactive power
    /// scaled apart (`P₀·sp + j Q₀·sq`): the load walk moves them
    /// independently. The current is linear in `(sp, sq)` in every piece of
    /// the model (which piece applies depends on `|V|` only), so
    /// `current_pq(v, 1, 0)` and `current_pq(v, 0, 1)` are its derivatives.
    pub fn current_pq(&self, model: &LoadModel, v: C, sp: f64, sq: f64) -> C {
        let vm = v.norm();
        let y0 = C::new(self.s0.re * sp, -self.s0.im * sq) / (self.v0 * self.v0);
        let r = vm / self.v0;
        let constant_current = model.number == 5;
        if model.number == 2 || r <= model.vlow {
            return y0 * v;
        }
        if r <= model.vmin {
            // |I| linear in |V| between (vlow, Y₀ vlow V₀) and (vmin, I(vmin)),
            // at the angle of Y₀ V.
            let at_vmin = if constant_current {
                1.0
            } else {
                1.0 / model.vmin
            };
            let k =
                model.vlow + (at_vmin - model.vlow) * (r - model.vlow) / (model.vmin - model.vlow);
            return y0 * (k / r) * v;
        }
        if r > model.vmax {
            let d = if constant_current {
                model.vmax
            } else {
                model.vmax * model.vmax
            };
            return y0 / d * v;
        }
        let s = C::new(
            self.s0.re * sp * r.powf(model.p_exp),
            self.s0.im * sq * r.powf(model.q_exp),
        );
        (s / v).conj()
    }

    /// The real Jacobian of [`LoadElement::current_pq`] in the voltage
    /// across the element: `[[∂Re i/∂Re v, ∂Re i/∂Im v], [∂Im i/∂Re v,
    /// ∂Im i/∂Im v]]`. A constant-power current `(S/v)*` is not analytic in
    /// `v` (it depends on `v*`), so the linearisation needs both columns.
    pub fn voltage_jacobian(&self, model: &LoadModel, v: C, sp: f64, sq: f64) -> [[f64; 2]; 2] {
        let vm = v.norm();
        let y0 = C::new(self.s0.re * sp, -self.s0.im * sq) / (self.v0 * self.v0);
        let r = vm / self.v0;
        // ∂r/∂Re v and ∂r/∂Im v.
        let dr = [v.re / (vm * self.v0), v.im / (vm * self.v0)];
        let linear = |c: C| [[c.re, -c.im], [c.im, c.re]];
        let constant_current = model.number == 5;
        if model.number == 2 || r <= model.vlow {
            return linear(y0);
        }
        if r <= model.vmin {
            // i = y0 g(r) v, g = k(r)/r with k linear in r.
            let at_vmin = if constant_current {
                1.0
            } else {
                1.0 / model.vmin
            };
            let slope = (at_vmin - model.vlow) / (model.vmin - model.vlow);
            let k = model.vlow + slope * (r - model.vlow);
            let g = k / r;
            let dg = (slope * r - k) / (r * r);
            let mut j = linear(y0 * g);
            let w = y0 * v * dg;
            for (c, d) in dr.iter().enumerate() {
                j[0][c] += w.re * d;
                j[1][c] += w.im * d;
            }
            return j;
        }
        if r > model.vmax {
            let d = if constant_current {
                model.vmax
            } else {
                model.vmax * model.vmax
            };
            return linear(y0 / d);
        }
        // i = S(r)* / v*, S(r) = P₀ sp r^a + j Q₀ sq r^b.
        let (a, b) = (model.p_exp, model.q_exp);
        let s = C::new(self.s0.re * sp * r.powf(a), self.s0.im * sq * r.powf(b));
        let ds = C::new(
            self.s0.re * sp * a * r.powf(a - 1.0),
            self.s0.im * sq * b * r.powf(b - 1.0),
        );
        let w = v.conj();
        let w2 = w * w;
        // ∂/∂Re v: dv = 1, dv* = 1; ∂/∂Im v: dv = j, dv* = −j.
        let col0 = ds.conj() * dr[0] / w - s.conj() / w2;
        let col1 = ds.conj() * dr[1] / w + C::new(0.0, 1.0) * s.conj() / w2;
        [[col0.re, col1.re], [col0.im, col1.im]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Oracle: central finite differences of `current_pq` in the real and
    /// imaginary parts of the voltage, in every piece of every model (in
    /// band, between vlow and vmin, above vmax, below vlow), and the
    /// linearity of the current in its two power multipliers.
    #[test]
    fn the_voltage_jacobian_is_the_derivative_of_the_current() {
        let e = LoadElement {
            a: 0,
            b: None,
            s0: C::new(1000.0, 500.0),
            v0: 2400.0,
        };
        for number in [1u8, 2, 4, 5] {
            let model = LoadModel::opendss(number, (0.8, 2.5), 0.95, 1.05, 0.5);
            for pu in [1.0, 0.97, 0.7, 1.2, 0.3] {
                let v = C::from_polar(2400.0 * pu, -0.4);
                let (sp, sq) = (0.7, 1.3);
                let j = e.voltage_jacobian(&model, v, sp, sq);
                let h = 1e-4;
                for (c, dv) in [C::new(h, 0.0), C::new(0.0, h)].into_iter().enumerate() {
                    let d = (e.current_pq(&model, v + dv, sp, sq)
                        - e.current_pq(&model, v - dv, sp, sq))
                        / (2.0 * h);
                    let scale = e.current_pq(&model, v, sp, sq).norm() / v.norm();
                    assert!(
                        (d.re - j[0][c]).abs() < 1e-7 * scale
                            && (d.im - j[1][c]).abs() < 1e-7 * scale,
                        "model {number} at {pu} pu, column {c}: {d} vs {:?}",
                        j
                    );
                }
                let i = e.current_pq(&model, v, sp, sq);
                let parts =
                    e.current_pq(&model, v, 1.0, 0.0) * sp + e.current_pq(&model, v, 0.0, 1.0) * sq;
                assert!((i - parts).norm() < 1e-12 * i.norm());
            }
        }
    }

    /// Oracle: the closed forms of each model — constant power draws S₀ at
    /// any voltage in band, constant current |S₀|/V₀, constant impedance
    /// S₀|V/V₀|², CVR P₀|V/V₀| + jQ₀|V/V₀|².
    #[test]
    fn each_model_has_its_voltage_dependence() {
        let e = LoadElement {
            a: 0,
            b: None,
            s0: C::new(1000.0, 500.0),
            v0: 2400.0,
        };
        let v = C::from_polar(2400.0 * 0.97, 0.3);
        let power = |m: u8| {
            let model = LoadModel::opendss(m, (1.0, 2.0), 0.95, 1.05, 0.5);
            v * e.current(&model, v, 1.0).conj()
        };
        let close = |a: C, b: C| (a - b).norm() < 1e-9 * b.norm();
        assert!(close(power(1), C::new(1000.0, 500.0)));
        assert!(close(power(2), C::new(1000.0, 500.0) * 0.97 * 0.97));
        assert!(close(power(5), C::new(1000.0, 500.0) * 0.97));
        assert!(close(power(4), C::new(1000.0 * 0.97, 500.0 * 0.97 * 0.97)));
        // Between vlow and vmin the current magnitude is linear in |V|: at
        // 0.9 pu, k = 0.5 + (1/0.95 − 0.5)(0.9 − 0.5)/(0.95 − 0.5) per unit of
        // |Y0| V0, so S = S0 · 0.9 · k.
        let low = C::from_polar(2400.0 * 0.9, 0.0);
        let model = LoadModel::opendss(1, (1.0, 2.0), 0.95, 1.05, 0.5);
        let s = low * e.current(&model, low, 1.0).conj();
        let k = 0.5 + (1.0 / 0.95 - 0.5) * 0.4 / 0.45;
        assert!(close(s, C::new(1000.0, 500.0) * (0.9 * k)));
        // At vmin the two pieces meet: S0 (constant power), S0·vmin (constant current).
        let at = C::from_polar(2400.0 * 0.95, 0.0);
        let s = at * e.current(&model, at, 1.0).conj();
        assert!(close(s, C::new(1000.0, 500.0)));
        let m5 = LoadModel::opendss(5, (1.0, 2.0), 0.95, 1.05, 0.5);
        let s = at * e.current(&m5, at, 1.0).conj();
        assert!(close(s, C::new(1000.0, 500.0) * 0.95));
        // Above vmax: the impedances Y0/vmax² and Y0/vmax.
        let hi = C::from_polar(2400.0 * 1.1, 0.0);
        let s = hi * e.current(&model, hi, 1.0).conj();
        assert!(close(
            s,
            C::new(1000.0, 500.0) * (1.1 * 1.1 / (1.05 * 1.05))
        ));
        let s = hi * e.current(&m5, hi, 1.0).conj();
        assert!(close(s, C::new(1000.0, 500.0) * (1.1 * 1.1 / 1.05)));
        // The multiplier scales the power.
        let s2 = v * e.current(&model, v, 2.0).conj();
        assert!(close(s2, C::new(2000.0, 1000.0)));
    }
}
