//! One scheduler's trace (covariances, selection timeline, episode, Monte Carlo bands) and the
//! relaxation's weights and bound.

use super::*;

// ---------------------------------------------------------------------------
// Schedulers and relaxation

impl Recorder {
    /// Logs one scheduler under `<name>/…` (see the table in the module doc).
    pub fn log_scheduler(&mut self, trace: &SchedulerTrace<'_>) -> Result<(), RecordError> {
        let n_sensors = self.sensor_names.len();
        let (k_len, n, m) = validate_scheduler(trace, n_sensors, &self.schedulers)?;
        let s = trace.name.as_str();
        let idx = self.schedulers.len();

        self.begin()?;
        let feeder_scale = n > FEEDER_SCALE;
        let labels: Vec<String> = (0..n).map(|i| self.state_label(i)).collect();
        let named = |suffix: &str| -> Vec<String> {
            labels.iter().map(|l| format!("{l}{suffix}")).collect()
        };
        let colors = |alpha: u8| -> Vec<rerun::Color> {
            (0..n).map(|i| rgba(state_color(i), alpha)).collect()
        };

        // Covariance.
        self.styled_line(
            &format!("{s}/covariance/trace"),
            &format!("{s}: trace P"),
            rgb(scheduler_color(idx)),
            2.0,
            steps(1, k_len),
            trace.trace_p.clone(),
        )?;
        let cumsum: Vec<f64> = trace
            .trace_p
            .iter()
            .scan(0.0, |acc, v| {
                *acc += v;
                Some(*acc)
            })
            .collect();
        let sum_trace = cumsum.last().copied().unwrap_or(0.0);
        self.styled_line(
            &format!("{s}/covariance/trace_sum"),
            &format!("{s}: Σ trace P"),
            rgb(scheduler_color(idx)),
            2.0,
            steps(1, k_len),
            cumsum,
        )?;
        let var: Vec<Vec<f64>> = trace
            .covariances
            .iter()
            .map(|p| (0..n).map(|i| p[i * n + i]).collect())
            .collect();
        let mean_var: Vec<f64> = (0..n)
            .map(|i| var.iter().map(|v| v[i]).sum::<f64>() / k_len as f64)
            .collect();
        let var_worst = feeder_scale.then(|| worst(&mean_var, WORST_BUSES));
        self.family(
            &format!("{s}/covariance/variance"),
            named("").iter().map(|l| format!("var {l}")).collect(),
            colors(255),
            1.5,
            var_worst.as_deref(),
            1,
            var.iter().map(Vec::as_slice),
        )?;
        // The matrices in one chunk (a row per logged slot): a row logged
        // slot by slot costs the SDK far more than its bytes, which at long
        // horizons made a recording take minutes and gigabytes.
        let stride = matrix_stride(n, k_len);
        let logged: Vec<(usize, &Vec<f64>)> = trace
            .covariances
            .iter()
            .enumerate()
            .step_by(stride)
            .collect();
        let tensors = logged.iter().map(|(_, p)| {
            // Input is column-major; the tensor is row-major. f32 halves the
            // matrices, and a colour map shows no more; the exact P_k(i,i)
            // are the variance family and the JSON.
            let row_major: Vec<f32> = (0..n * n).map(|r| p[(r % n) * n + r / n] as f32).collect();
            rerun::TensorData::new(
                vec![n as u64, n as u64],
                rerun::TensorBuffer::F32(row_major.into()),
            )
            .with_dim_names(["row", "col"])
        });
        let cols = rerun::Tensor::update_fields()
            .with_many_data(tensors)
            .columns_of_unit_batches()
            .map_err(|e| self.err(e))?;
        let at: Vec<i64> = logged.iter().map(|(k, _)| (k + 1) as i64).collect();
        self.rec()
            .send_columns(
                format!("{s}/covariance/matrix"),
                [rerun::TimeColumn::new_sequence(TIMELINE, at)],
                cols,
            )
            .map_err(|e| self.err(e))?;
        if feeder_scale {
            // The first slots' variances (the prior's) are orders above the
            // rest: a range to their maximum leaves every later slot one dark
            // colour, so the colours stop at the 95th percentile.
            let mut all: Vec<f64> = var
                .iter()
                .flatten()
                .copied()
                .filter(|v| v.is_finite())
                .collect();
            all.sort_by(f64::total_cmp);
            let range = all.first().map(|&lo| (lo, all[(all.len() - 1) * 95 / 100]));
            self.heatmap(&format!("{s}/heatmap/variance"), &var, n, range)?;
        }

        // Selection: lane (StateChange), scatter per sensor, text log,
        // allocation — a reference row has no plan of the channel to show.
        if !trace.reference {
            self.log_selection(s, &trace.sequence)?;
        }

        let mut slots = vec![0usize; n_sensors];
        for set in &trace.sequence {
            for &i in set {
                slots[i] += 1;
            }
        }

        // Example episode.
        let mut final_cost = None;
        if let Some(ep) = &trace.example {
            let peak: Vec<f64> = (0..n)
                .map(|i| ep.state.iter().fold(0.0f64, |m, x| m.max(x[i].abs())))
                .collect();
            let v_worst = feeder_scale.then(|| worst(&peak, WORST_BUSES));
            let shown = v_worst.as_deref();
            self.family(
                &format!("{s}/state"),
                named(" true"),
                colors(255),
                2.5,
                shown,
                0,
                ep.state.iter().map(Vec::as_slice),
            )?;
            self.family(
                &format!("{s}/estimate"),
                named(" estimate"),
                colors(170),
                1.0,
                shown,
                0,
                ep.estimate.iter().map(Vec::as_slice),
            )?;
            for (side, sign) in [("upper", 1.0), ("lower", -1.0)] {
                let rows: Vec<Vec<f64>> = ep.estimate[1..]
                    .iter()
                    .zip(&var)
                    .map(|(x, v)| {
                        (0..n)
                            .map(|i| x[i] + sign * 2.0 * v[i].max(0.0).sqrt())
                            .collect()
                    })
                    .collect();
                self.family(
                    &format!("{s}/estimate/{side}"),
                    named(" ±2σ"),
                    colors(80),
                    0.75,
                    shown,
                    1,
                    rows.iter().map(Vec::as_slice),
                )?;
            }
            if feeder_scale {
                let scale = peak.iter().fold(0.0f64, |m, v| m.max(*v));
                self.heatmap(
                    &format!("{s}/heatmap/voltage"),
                    &ep.state,
                    n,
                    Some((-scale, scale)),
                )?;
            }
            if m > 0 {
                self.family(
                    &format!("{s}/control"),
                    (1..=m).map(|j| format!("u{j}")).collect(),
                    (0..m).map(|j| rgb(state_color(j))).collect(),
                    1.5,
                    None,
                    0,
                    ep.control.iter().map(Vec::as_slice),
                )?;
            }
            self.styled_line(
                &format!("{s}/cost/cumulative"),
                &format!("{s}: cumulative cost"),
                rgb(scheduler_color(idx)),
                2.0,
                steps(1, k_len),
                ep.cumulative_cost.clone(),
            )?;
            final_cost = ep.cumulative_cost.last().copied();
        }

        // Monte Carlo bands.
        let mut mc_final = None;
        if let Some(b) = &trace.bands {
            let c = scheduler_color(idx);
            for (stat, vals, alpha, width) in [
                ("mean", &b.cost_mean, 255, 2.0),
                ("p05", &b.cost_p05, 120, 1.0),
                ("p95", &b.cost_p95, 120, 1.0),
            ] {
                self.styled_line(
                    &format!("{s}/mc/cost/{stat}"),
                    &format!("{s}: cost {stat}, first {} runs", b.runs),
                    rgba(c, alpha),
                    width,
                    steps(1, k_len),
                    vals.clone(),
                )?;
            }
            let spread: Vec<f64> = (0..n)
                .map(|i| {
                    b.state_p05
                        .iter()
                        .zip(&b.state_p95)
                        .fold(0.0f64, |m, (lo, hi)| m.max(lo[i].abs()).max(hi[i].abs()))
                })
                .collect();
            let mc_worst = feeder_scale.then(|| worst(&spread, WORST_BUSES));
            for (stat, rows, alpha, width) in [
                ("mean", &b.state_mean, 255, 2.0),
                ("p05", &b.state_p05, 110, 1.0),
                ("p95", &b.state_p95, 110, 1.0),
            ] {
                self.family(
                    &format!("{s}/mc/state/{stat}"),
                    named(&format!(" {stat}, first {} runs", b.runs)),
                    colors(alpha),
                    width,
                    mc_worst.as_deref(),
                    0,
                    rows.iter().map(Vec::as_slice),
                )?;
            }
            if let (Some(&mean), Some(&lo), Some(&hi)) =
                (b.cost_mean.last(), b.cost_p05.last(), b.cost_p95.last())
            {
                mc_final = Some((b.runs, mean, lo, hi));
            }
        }

        self.schedulers.push(SchedulerSummary {
            name: s.to_owned(),
            horizon: k_len,
            n_state: n,
            n_control: m,
            has_example: trace.example.is_some(),
            has_bands: trace.bands.is_some(),
            sum_trace,
            slots,
            final_cost,
            mc_final,
            reference: trace.reference,
        });
        Ok(())
    }

    pub(super) fn log_selection(
        &self,
        s: &str,
        sequence: &[Vec<usize>],
    ) -> Result<(), RecordError> {
        let n_sensors = self.sensor_names.len();
        let k_len = sequence.len();
        let labels: Vec<String> = sequence
            .iter()
            .map(|set| {
                if set.is_empty() {
                    "none".to_owned()
                } else {
                    set.iter()
                        .map(|&i| self.sensor_label(i))
                        .collect::<Vec<_>>()
                        .join("+")
                }
            })
            .collect();

        // The lane: one colour per sensor, as everywhere else.
        let names: Vec<String> = (0..n_sensors).map(|i| self.sensor_label(i)).collect();
        self.rec()
            .log_static(
                format!("{s}/selection"),
                &rerun::StateConfiguration::new()
                    .with_values(names.clone())
                    .with_colors((0..n_sensors).map(|i| rgb(sensor_color(i)))),
            )
            .map_err(|e| self.err(e))?;
        let cols = rerun::StateChange::new()
            .with_state(labels.clone())
            .columns_of_unit_batches()
            .map_err(|e| self.err(e))?;
        self.rec()
            .send_columns(
                format!("{s}/selection"),
                [rerun::TimeColumn::new_sequence(TIMELINE, steps(1, k_len))],
                cols,
            )
            .map_err(|e| self.err(e))?;

        // Scatter: sensor i at height i where it reports, NaN (no point) elsewhere.
        let path = format!("{s}/selection/sensors");
        self.rec()
            .log_static(
                path.as_str(),
                &rerun::SeriesPoints::new()
                    .with_names(names.iter().map(String::as_str))
                    .with_colors((0..n_sensors).map(|i| rgb(sensor_color(i))))
                    .with_marker_sizes(vec![4.0; n_sensors]),
            )
            .map_err(|e| self.err(e))?;
        let heights: Vec<Vec<f64>> = sequence
            .iter()
            .map(|set| {
                (0..n_sensors)
                    .map(|i| {
                        if set.contains(&i) {
                            (i + 1) as f64
                        } else {
                            f64::NAN
                        }
                    })
                    .collect()
            })
            .collect();
        if n_sensors > 0 {
            self.family_values(&path, n_sensors, 1, heights.iter().map(Vec::as_slice))?;
        }

        // Text log and growing allocation bars, each entity in one chunk per
        // kind of row (a row logged slot by slot costs the SDK far more than
        // its bytes).
        let mut counts = vec![0i64; n_sensors];
        let mut so_far: Vec<Vec<i64>> = Vec::with_capacity(k_len);
        for set in sequence {
            for &i in set {
                counts[i] += 1;
            }
            so_far.push(counts.clone());
        }
        // A line reported by one sensor takes its colour; the others none.
        let (single, several): (Vec<usize>, Vec<usize>) =
            (0..k_len).partition(|&k| sequence[k].len() == 1);
        let line = |k: &usize| format!("slot {}: {} reports", k + 1, labels[*k]);
        let at = |ks: &[usize]| ks.iter().map(|k| (k + 1) as i64).collect::<Vec<_>>();
        let log_path = format!("{s}/selection/log");
        if !single.is_empty() {
            let cols = rerun::TextLog::update_fields()
                .with_many_text(single.iter().map(line))
                .with_many_color(single.iter().map(|&k| rgb(sensor_color(sequence[k][0]))))
                .columns_of_unit_batches()
                .map_err(|e| self.err(e))?;
            self.rec()
                .send_columns(
                    log_path.as_str(),
                    [rerun::TimeColumn::new_sequence(TIMELINE, at(&single))],
                    cols,
                )
                .map_err(|e| self.err(e))?;
        }
        if !several.is_empty() {
            let cols = rerun::TextLog::update_fields()
                .with_many_text(several.iter().map(line))
                .columns_of_unit_batches()
                .map_err(|e| self.err(e))?;
            self.rec()
                .send_columns(
                    log_path.as_str(),
                    [rerun::TimeColumn::new_sequence(TIMELINE, at(&several))],
                    cols,
                )
                .map_err(|e| self.err(e))?;
        }
        // Bars are drawn from their abscissa rightwards: shift by half a
        // width so that bar i is centred on sensor number i. Where the bars
        // stand and how wide they are is the same in every slot (static);
        // their heights move.
        let left: Vec<f64> = (1..=n_sensors)
            .map(|i| i as f64 - BAR_WIDTH / 2.0)
            .collect();
        let bars = |path: String,
                    left: &[f64],
                    color: Option<rerun::Color>,
                    heights: &mut dyn Iterator<Item = Vec<i64>>|
         -> Result<(), RecordError> {
            let mut fixed = rerun::BarChart::update_fields()
                .with_abscissa(left)
                .with_widths([BAR_WIDTH as f32]);
            if let Some(c) = color {
                fixed = fixed.with_color(c);
            }
            self.rec()
                .log_static(path.as_str(), &fixed)
                .map_err(|e| self.err(e))?;
            let cols = rerun::BarChart::update_fields()
                .with_many_values(heights.map(|h| {
                    rerun::TensorData::new(vec![h.len() as u64], rerun::TensorBuffer::I64(h.into()))
                }))
                .columns_of_unit_batches()
                .map_err(|e| self.err(e))?;
            self.rec()
                .send_columns(
                    path.as_str(),
                    [rerun::TimeColumn::new_sequence(TIMELINE, steps(1, k_len))],
                    cols,
                )
                .map_err(|e| self.err(e))
        };
        bars(
            format!("{s}/allocation"),
            &left,
            None,
            &mut so_far.iter().cloned(),
        )?;
        // A few sensors get one chart each as well, so each bar carries its
        // sensor's colour; past the palette's size colours would repeat anyway.
        let coloured = if n_sensors <= SENSOR_PALETTE.len() {
            n_sensors
        } else {
            0
        };
        for i in 0..coloured {
            bars(
                format!("{s}/allocation/S{}", i + 1),
                &left[i..=i],
                Some(rgb(sensor_color(i))),
                &mut so_far.iter().map(|c| vec![c[i]]),
            )?;
        }
        let total: i64 = counts.iter().sum::<i64>().max(1);
        let mut table = format!("### {s}: slots per sensor (K = {k_len})\n\n| sensor | slots | share |\n|---|---:|---:|\n");
        for (i, c) in counts.iter().enumerate() {
            table.push_str(&format!(
                "| {} | {c} | {:.0} % |\n",
                self.sensor_label(i),
                100.0 * *c as f64 / total as f64
            ));
        }
        self.text_static(&format!("{s}/allocation/table"), &table, true)
    }

    /// Logs the relaxed problem's weights and lower bound under `relaxed/…`.
    pub fn log_relaxation(&mut self, relax: &RelaxTrace) -> Result<(), RecordError> {
        let n_sensors = self.sensor_names.len();
        let name = "relaxed";
        if self.relax.is_some() {
            return Err(invalid(name, "the relaxation was already recorded"));
        }
        if relax.weights.len() != n_sensors {
            return Err(invalid(
                name,
                format!(
                    "weights has {} rows, expected one per sensor ({n_sensors})",
                    relax.weights.len()
                ),
            ));
        }
        let k_len = relax.weights.first().map_or(0, Vec::len);
        if k_len == 0 {
            return Err(invalid(name, "weights has no slots (K = 0)"));
        }
        check_rows(name, "weights", &relax.weights, n_sensors, k_len)?;
        self.begin()?;

        let flat: Vec<f64> = relax.weights.iter().flatten().copied().collect();
        let data = rerun::TensorData::new(
            vec![n_sensors as u64, k_len as u64],
            rerun::TensorBuffer::F64(flat.into()),
        )
        .with_dim_names(["sensor", "slot"]);
        self.rec()
            .log_static(
                "relaxed/weights",
                &rerun::Tensor::new(data)
                    .with_value_range(rerun::components::ValueRange::new(0.0, 1.0)),
            )
            .map_err(|e| self.err(e))?;
        let per_slot: Vec<Vec<f64>> = (0..k_len)
            .map(|k| relax.weights.iter().map(|row| row[k]).collect())
            .collect();
        self.family(
            "relaxed/weights/sensors",
            (0..n_sensors).map(|i| self.sensor_label(i)).collect(),
            (0..n_sensors).map(|i| rgb(sensor_color(i))).collect(),
            2.0,
            None,
            1,
            per_slot.iter().map(Vec::as_slice),
        )?;
        self.styled_line(
            "relaxed/lower_bound",
            "relaxed lower bound on Σ trace P",
            rgb(BOUND_COLOR),
            1.5,
            steps(1, k_len),
            vec![relax.lower_bound; k_len],
        )?;
        self.text_static(
            "relaxed/lower_bound",
            &format!(
                "Relaxed lower bound on Σ_k trace(P_k), k = 1..{k_len}: {}",
                relax.lower_bound
            ),
            false,
        )?;
        self.relax = Some(RelaxSummary {
            lower_bound: relax.lower_bound,
        });
        Ok(())
    }
}

/// Values of the covariance matrices logged per scheduler at most (about 512 KiB as f32):
/// at feeder scale a matrix every slot would be most of the file, and the variance family
/// and heat map already show every P_k(i,i).
const MATRIX_BUDGET: usize = 1 << 17;

/// Every how many slots P_k is logged: every slot while the matrices fit the budget, else
/// as many as fit (at least one: a matrix larger than the budget alone is logged once).
pub(super) fn matrix_stride(n: usize, k_len: usize) -> usize {
    if n <= FEEDER_SCALE {
        return 1;
    }
    let fit = (MATRIX_BUDGET / (n * n)).max(1);
    k_len.div_ceil(fit).clamp(1, k_len.max(1))
}

/// The `count` instances with the largest `score` (ties: the lower index), as a mask.
pub(super) fn worst(score: &[f64], count: usize) -> Vec<bool> {
    let mut order: Vec<usize> = (0..score.len()).collect();
    order.sort_by(|&a, &b| score[b].total_cmp(&score[a]).then(a.cmp(&b)));
    let mut mask = vec![false; score.len()];
    for &i in order.iter().take(count) {
        mask[i] = true;
    }
    mask
}

impl Recorder {
    /// A (bus, slot) heat map of `rows[k][i]`, i < n, static: rows of the tensor are the
    /// states, columns the slots, coloured over `range` (`lo`, `hi`) when given (values
    /// beyond it take the end colours), else over the data.
    fn heatmap(
        &self,
        path: &str,
        rows: &[Vec<f64>],
        n: usize,
        range: Option<(f64, f64)>,
    ) -> Result<(), RecordError> {
        let k = rows.len();
        let data: Vec<f32> = (0..n * k).map(|r| rows[r % k][r / k] as f32).collect();
        let tensor = rerun::TensorData::new(
            vec![n as u64, k as u64],
            rerun::TensorBuffer::F32(data.into()),
        )
        .with_dim_names(["bus", "slot"]);
        let mut t = rerun::Tensor::new(tensor);
        if let Some((lo, hi)) = range.filter(|(lo, hi)| hi > lo) {
            t = t.with_value_range(rerun::components::ValueRange::new(lo, hi));
        }
        self.rec().log_static(path, &t).map_err(|e| self.err(e))
    }
}
