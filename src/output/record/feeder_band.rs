//! What utilities count, drawn on the Feeder tab below the network, slot by
//! slot of every scheduler's example episode (the run the network views
//! colour): the lowest and the highest bus voltage against ANSI C84.1
//! Range A, how many buses lie outside the band, and the reactive energy the
//! DERs have used so far. Over a day these are the curves that show noon's
//! over-voltage, a cloud's dip and what each schedule let through; the
//! comparison's JSON counts the same over all runs.
//!
//! The recorder gets the voltages' operating point and units as plain
//! numbers ([`VoltageBand`]), so it still depends on no feeder or
//! simulation type.
//!
//! | entity path | archetype | steps | content |
//! |---|---|---|---|
//! | `feeder/range_a` | Scalars, 2 instances | 1..K | the band's lower and upper limit, p.u. |
//! | `feeder/<s>/extremes` | Scalars, 2 instances | 1..K | the lowest and the highest bus voltage, p.u. |
//! | `feeder/<s>/outside` | Scalars | 1..K | buses outside the band |
//! | `feeder/<s>/reactive` | Scalars | 1..K | reactive energy used up to slot k, `Σ_{l≤k} Σ_j \|c_j,l\|` × MVArh of a step-slot (a day only) |

use super::*;

/// How the Feeder tab reads a state as bus voltages, and the band it counts.
#[derive(Debug, Clone, PartialEq)]
pub struct VoltageBand {
    /// Operating-point voltage of every state's bus, p.u.: the bus of state
    /// `i` is at `v_op_pu[i] + unit_pu · x_i`.
    pub v_op_pu: Vec<f64>,
    /// Per-unit voltage of one state unit.
    pub unit_pu: f64,
    /// The band `(lower, upper)`, p.u.
    pub range_pu: (f64, f64),
    /// MVArh of one DER step held for one slot; `None` when a slot has no
    /// duration (no day), and the energy is not drawn.
    pub step_mvarh: Option<f64>,
}

/// One slot's reading of a state: the extreme bus voltages and how many
/// buses lie outside the band.
pub(super) fn slot_reading(band: &VoltageBand, x: &[f64]) -> (f64, f64, usize) {
    let (lo, hi) = band.range_pu;
    let mut out = (f64::INFINITY, f64::NEG_INFINITY, 0);
    for (v0, xi) in band.v_op_pu.iter().zip(x) {
        let v = v0 + band.unit_pu * xi;
        out.0 = out.0.min(v);
        out.1 = out.1.max(v);
        if !(lo..=hi).contains(&v) {
            out.2 += 1;
        }
    }
    out
}

impl Recorder {
    /// Logs the band's curves for `series` (checked by the caller: K + 1
    /// states, K set-points or none). Returns whether the energy was drawn,
    /// which needs a slot duration and every series' set-points.
    pub(super) fn log_feeder_band(
        &self,
        band: &VoltageBand,
        series: &[FeederSeries<'_>],
    ) -> Result<bool, RecordError> {
        let k_len = series.first().map_or(0, |s| s.sequence.len());
        let (lo, hi) = band.range_pu;
        let grey = rerun::Color::from_rgb(170, 170, 170);
        let limits = vec![[lo, hi]; k_len];
        self.family(
            "feeder/range_a",
            vec![format!("Range A low {lo}"), format!("Range A high {hi}")],
            vec![grey, grey],
            1.5,
            None,
            1,
            limits.iter().map(|r| &r[..]),
        )?;
        let energy = band.step_mvarh.filter(|_| {
            series
                .iter()
                .all(|s| s.setpoint.len() == s.sequence.len() && !s.setpoint.is_empty())
        });
        for s in series {
            let color = rgb(scheduler_color(
                self.schedulers
                    .iter()
                    .position(|x| x.name == s.name)
                    .unwrap_or(0),
            ));
            let readings: Vec<(f64, f64, usize)> =
                s.state[1..].iter().map(|x| slot_reading(band, x)).collect();
            let extremes: Vec<[f64; 2]> = readings.iter().map(|r| [r.0, r.1]).collect();
            self.family(
                &format!("feeder/{}/extremes", s.name),
                vec![
                    format!("{}: lowest bus", s.name),
                    format!("{}: highest bus", s.name),
                ],
                vec![color, color],
                2.0,
                None,
                1,
                extremes.iter().map(|r| &r[..]),
            )?;
            self.styled_line(
                &format!("feeder/{}/outside", s.name),
                &format!("{}: buses outside", s.name),
                color,
                2.0,
                steps(1, k_len),
                readings.iter().map(|r| r.2 as f64).collect(),
            )?;
            if let Some(mvarh) = energy {
                let mut used = 0.0;
                let cumulative: Vec<f64> = s
                    .setpoint
                    .iter()
                    .map(|c| {
                        used += c.iter().map(|cj| cj.abs()).sum::<f64>() * mvarh;
                        used
                    })
                    .collect();
                self.styled_line(
                    &format!("feeder/{}/reactive", s.name),
                    &format!("{}: reactive MVArh", s.name),
                    color,
                    2.0,
                    steps(1, k_len),
                    cumulative,
                )?;
            }
        }
        Ok(energy.is_some())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reading_counts_the_buses_outside_inclusive_limits() {
        let band = VoltageBand {
            v_op_pu: vec![1.05, 1.0, 0.96, 1.0],
            unit_pu: 0.01,
            range_pu: (0.95, 1.05),
            step_mvarh: None,
        };
        // 1.05 exactly is inside; 0.94 and 1.06 are out.
        let (lo, hi, out) = slot_reading(&band, &[0.0, -6.0, 0.0, 6.0]);
        assert!((lo - 0.94).abs() < 1e-12 && (hi - 1.06).abs() < 1e-12);
        assert_eq!(out, 2);
    }
}
