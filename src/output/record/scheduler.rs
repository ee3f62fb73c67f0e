//! One scheduler's trace (covariances, selection timeline, episode, Monte Carlo bands) and the
//! relaxation's weights and bound.

use super::*;

// ---------------------------------------------------------------------------
// Schedulers and relaxation

impl Recorder {
    /// Logs one scheduler under `<name>/…` (see the table in the module doc).
    pub fn log_scheduler(&mut self, trace: &SchedulerTrace) -> Result<(), RecordError> {
        let n_sensors = self.sensor_names.len();
        let (k_len, n, m) = validate_scheduler(trace, n_sensors, &self.schedulers)?;
        let s = trace.name.as_str();
        let idx = self.schedulers.len();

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
        for i in 0..n {
            let var: Vec<f64> = trace.covariances.iter().map(|p| p[i * n + i]).collect();
            self.styled_line(
                &format!("{s}/covariance/var{}", i + 1),
                &format!("var v{}", i + 1),
                rgb(state_color(i)),
                1.5,
                steps(1, k_len),
                var,
            )?;
        }
        for (k, p) in trace.covariances.iter().enumerate() {
            // Input is column-major; the tensor is row-major. f32 halves the
            // recording's largest item (n² per slot: 30 of 46 MB at n = 140),
            // and a colour map shows no more; the exact P_k(i,i) are the
            // `var{i}` series and the JSON.
            let row_major: Vec<f32> = (0..n * n).map(|r| p[(r % n) * n + r / n] as f32).collect();
            let data = rerun::TensorData::new(
                vec![n as u64, n as u64],
                rerun::TensorBuffer::F32(row_major.into()),
            )
            .with_dim_names(["row", "col"]);
            self.rec().set_time_sequence(TIMELINE, (k + 1) as i64);
            self.rec()
                .log(format!("{s}/covariance/matrix"), &rerun::Tensor::new(data))
                .map_err(|e| self.err(e))?;
        }

        // Selection: lane (StateChange), scatter per sensor, text log, allocation.
        self.log_selection(s, &trace.sequence)?;

        let mut slots = vec![0usize; n_sensors];
        for set in &trace.sequence {
            for &i in set {
                slots[i] += 1;
            }
        }

        // Example episode.
        let mut final_cost = None;
        if let Some(ep) = &trace.example {
            for i in 0..n {
                let c = state_color(i);
                self.styled_line(
                    &format!("{s}/state/v{}", i + 1),
                    &format!("v{} true", i + 1),
                    rgb(c),
                    2.5,
                    steps(0, k_len + 1),
                    ep.state.iter().map(|x| x[i]).collect(),
                )?;
                self.styled_line(
                    &format!("{s}/estimate/v{}", i + 1),
                    &format!("v{} estimate", i + 1),
                    rgba(c, 170),
                    1.0,
                    steps(0, k_len + 1),
                    ep.estimate.iter().map(|x| x[i]).collect(),
                )?;
                let sigma2: Vec<f64> = trace
                    .covariances
                    .iter()
                    .map(|p| 2.0 * p[i * n + i].max(0.0).sqrt())
                    .collect();
                for (side, sign) in [("upper", 1.0), ("lower", -1.0)] {
                    let vals = ep.estimate[1..]
                        .iter()
                        .zip(&sigma2)
                        .map(|(x, w)| x[i] + sign * w)
                        .collect();
                    self.styled_line(
                        &format!("{s}/estimate/v{}/{side}", i + 1),
                        &format!("v{} ±2σ", i + 1),
                        rgba(c, 80),
                        0.75,
                        steps(1, k_len),
                        vals,
                    )?;
                }
            }
            for j in 0..m {
                self.styled_line(
                    &format!("{s}/control/u{}", j + 1),
                    &format!("u{}", j + 1),
                    rgb(state_color(j)),
                    1.5,
                    steps(0, k_len),
                    ep.control.iter().map(|u| u[j]).collect(),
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
            for i in 0..n {
                let c = state_color(i);
                for (stat, rows, alpha, width) in [
                    ("mean", &b.state_mean, 255, 2.0),
                    ("p05", &b.state_p05, 110, 1.0),
                    ("p95", &b.state_p95, 110, 1.0),
                ] {
                    self.styled_line(
                        &format!("{s}/mc/state/v{}/{stat}", i + 1),
                        &format!("v{} {stat}, first {} runs", i + 1, b.runs),
                        rgba(c, alpha),
                        width,
                        steps(0, k_len + 1),
                        rows.iter().map(|x| x[i]).collect(),
                    )?;
                }
            }
            if let (Some(&mean), Some(&lo), Some(&hi)) =
                (b.cost_mean.last(), b.cost_p05.last(), b.cost_p95.last())
            {
                mc_final = Some((b.runs, mean, lo, hi));
            }
        }

        self.schedulers.push(SchedulerSummary {
            name: s.to_owned(),
            n_state: n,
            n_control: m,
            has_example: trace.example.is_some(),
            has_bands: trace.bands.is_some(),
            sum_trace,
            slots,
            final_cost,
            mc_final,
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

        // Scatter: sensor i at height i, only where it reports.
        for (i, name) in names.iter().enumerate() {
            let ks: Vec<i64> = sequence
                .iter()
                .enumerate()
                .filter(|(_, set)| set.contains(&i))
                .map(|(k, _)| (k + 1) as i64)
                .collect();
            let path = format!("{s}/selection/S{}", i + 1);
            self.rec()
                .log_static(
                    path.as_str(),
                    &rerun::SeriesPoints::new()
                        .with_names([name.as_str()])
                        .with_colors([rgb(sensor_color(i))])
                        .with_marker_sizes([4.0]),
                )
                .map_err(|e| self.err(e))?;
            let heights = vec![(i + 1) as f64; ks.len()];
            if !ks.is_empty() {
                self.series(&path, ks, heights)?;
            }
        }

        // Text log and growing allocation bars.
        let mut counts = vec![0i64; n_sensors];
        for (k, set) in sequence.iter().enumerate() {
            for &i in set {
                counts[i] += 1;
            }
            self.rec().set_time_sequence(TIMELINE, (k + 1) as i64);
            let who = &labels[k];
            let mut line = rerun::TextLog::new(format!("slot {}: {who} reports", k + 1));
            if let [only] = set.as_slice() {
                line = line.with_color(rgb(sensor_color(*only)));
            }
            self.rec()
                .log(format!("{s}/selection/log"), &line)
                .map_err(|e| self.err(e))?;
            // Bars are drawn from their abscissa rightwards: shift by half a
            // width so that bar i is centred on sensor number i.
            let left: Vec<f64> = (1..=n_sensors)
                .map(|i| i as f64 - BAR_WIDTH / 2.0)
                .collect();
            self.rec()
                .log(
                    format!("{s}/allocation"),
                    &rerun::BarChart::new(counts.as_slice())
                        .with_abscissa(left.as_slice())
                        .with_widths([BAR_WIDTH as f32]),
                )
                .map_err(|e| self.err(e))?;
            // One chart per sensor as well, so each bar carries its sensor's colour.
            for (i, c) in counts.iter().enumerate() {
                self.rec()
                    .log(
                        format!("{s}/allocation/S{}", i + 1),
                        &rerun::BarChart::new([*c].as_slice())
                            .with_abscissa([left[i]].as_slice())
                            .with_widths([BAR_WIDTH as f32])
                            .with_color(rgb(sensor_color(i))),
                    )
                    .map_err(|e| self.err(e))?;
            }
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
        for (i, row) in relax.weights.iter().enumerate() {
            self.styled_line(
                &format!("relaxed/weights/S{}", i + 1),
                &self.sensor_label(i),
                rgb(sensor_color(i)),
                2.0,
                steps(1, k_len),
                row.clone(),
            )?;
        }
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
