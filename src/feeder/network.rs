//! The radial tree of a feeder and its LinDistFlow voltage sensitivities
//! `R`, `X` (see the derivation in the module documentation of `feeder`).

use std::collections::VecDeque;
use std::path::Path;

use nalgebra::{DMatrix, DVector};

use super::csv::{parse_buses, parse_lines, BranchRecord, BusRecord};
use super::{FeederError, Result, SLACK_BUS};

// ---------------------------------------------------------------------------
// The radial tree
// ---------------------------------------------------------------------------

/// A validated radial feeder in per unit. Buses are indexed `0..n_buses()` in
/// ascending bus-number order, so index 0 is the slack bus 1.
#[derive(Debug, Clone)]
pub struct Feeder {
    pub base_kv: f64,
    pub base_mva: f64,
    /// Bus numbers as in the data, ascending.
    pub bus_ids: Vec<usize>,
    /// Loads (consumption) in per unit on `base_mva`.
    pub p_load_pu: Vec<f64>,
    pub q_load_pu: Vec<f64>,
    /// Parent bus index towards the substation; `None` for the slack bus.
    pub parent: Vec<Option<usize>>,
    /// Impedance of the branch to the parent, per unit (0 for the slack bus).
    pub r_pu: Vec<f64>,
    pub x_pu: Vec<f64>,
    /// Breadth-first order from the slack bus (parents before children).
    pub order: Vec<usize>,
    /// Number of branches from the slack bus.
    pub depth: Vec<usize>,
    /// Out-of-service branches in the data (tie switches), not in the tree.
    pub open_branches: usize,
}

impl Feeder {
    /// Builds the tree from the in-service branches and checks that it is a
    /// spanning tree rooted at bus 1: every branch names known buses, no
    /// self-loops, no cycles, every bus reached.
    pub fn new(
        buses: &[BusRecord],
        branches: &[BranchRecord],
        base_kv: f64,
        base_mva: f64,
        bus_file: &str,
        line_file: &str,
    ) -> Result<Feeder> {
        if !(base_kv > 0.0 && base_mva > 0.0 && base_kv.is_finite() && base_mva.is_finite()) {
            return Err(FeederError::Options(format!(
                "base voltage and power must be positive (got {base_kv} kV, {base_mva} MVA)"
            )));
        }
        let mut sorted: Vec<&BusRecord> = buses.iter().collect();
        sorted.sort_by_key(|b| b.bus);
        for w in sorted.windows(2) {
            if w[0].bus == w[1].bus {
                return Err(FeederError::Row {
                    file: bus_file.to_string(),
                    line: w[1].line.max(w[0].line),
                    message: format!(
                        "bus {} listed twice (lines {} and {})",
                        w[1].bus,
                        w[0].line.min(w[1].line),
                        w[0].line.max(w[1].line)
                    ),
                });
            }
        }
        if sorted.first().map(|b| b.bus) != Some(SLACK_BUS) {
            return Err(FeederError::Topology(format!(
                "{bus_file}: the slack bus {SLACK_BUS} (substation) is not listed"
            )));
        }
        let n = sorted.len();
        let bus_ids: Vec<usize> = sorted.iter().map(|b| b.bus).collect();
        let index_of = |bus: usize| bus_ids.binary_search(&bus).ok();

        // Adjacency over in-service branches, remembering the branch id so
        // that parallel branches are seen as the 2-cycle they are.
        let mut adj: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
        let mut ends = Vec::new();
        for br in branches {
            let (Some(a), Some(b)) = (index_of(br.from), index_of(br.to)) else {
                let missing = if index_of(br.from).is_none() {
                    br.from
                } else {
                    br.to
                };
                return Err(FeederError::Topology(format!(
                    "{line_file}:{}: branch {}-{} refers to bus {missing}, which is not in {bus_file}",
                    br.line, br.from, br.to
                )));
            };
            if a == b {
                return Err(FeederError::Topology(format!(
                    "{line_file}:{}: branch {}-{} connects a bus to itself",
                    br.line, br.from, br.to
                )));
            }
            if br.in_service {
                let id = ends.len();
                ends.push(br);
                adj[a].push((b, id));
                adj[b].push((a, id));
            }
        }

        let z_base = base_kv * base_kv / base_mva;
        let mut parent = vec![None; n];
        let mut parent_edge: Vec<Option<usize>> = vec![None; n];
        let mut depth = vec![0usize; n];
        let mut seen = vec![false; n];
        let mut r_pu = vec![0.0; n];
        let mut x_pu = vec![0.0; n];
        let mut order = Vec::with_capacity(n);
        let mut queue = VecDeque::from([0usize]);
        seen[0] = true;
        while let Some(u) = queue.pop_front() {
            order.push(u);
            for &(v, id) in &adj[u] {
                if parent_edge[u] == Some(id) {
                    continue;
                }
                if seen[v] {
                    let br = ends[id];
                    let loop_buses = cycle_through(&parent, u, v)
                        .into_iter()
                        .map(|k| bus_ids[k].to_string())
                        .collect::<Vec<_>>()
                        .join("-");
                    return Err(FeederError::Topology(format!(
                        "{line_file}:{}: in-service branches form a cycle {loop_buses} (found at branch {}-{}); \
                         a radial feeder needs exactly one path from bus {SLACK_BUS} to every bus: \
                         set in_service = 0 on one branch of the loop",
                        br.line, br.from, br.to
                    )));
                }
                seen[v] = true;
                parent[v] = Some(u);
                parent_edge[v] = Some(id);
                depth[v] = depth[u] + 1;
                r_pu[v] = ends[id].r_ohm / z_base;
                x_pu[v] = ends[id].x_ohm / z_base;
                queue.push_back(v);
            }
        }
        let unreached: Vec<String> = (0..n)
            .filter(|&k| !seen[k])
            .map(|k| bus_ids[k].to_string())
            .collect();
        if !unreached.is_empty() {
            return Err(FeederError::Topology(format!(
                "bus(es) {} not reachable from slack bus {SLACK_BUS} through in-service branches",
                unreached.join(", ")
            )));
        }
        Ok(Feeder {
            base_kv,
            base_mva,
            p_load_pu: sorted.iter().map(|b| b.p_kw / 1000.0 / base_mva).collect(),
            q_load_pu: sorted
                .iter()
                .map(|b| b.q_kvar / 1000.0 / base_mva)
                .collect(),
            bus_ids,
            parent,
            r_pu,
            x_pu,
            order,
            depth,
            open_branches: branches.iter().filter(|b| !b.in_service).count(),
        })
    }

    /// Reads `buses.csv` and `lines.csv` from `data_dir` and builds the tree.
    pub fn load(data_dir: &Path, base_kv: f64, base_mva: f64) -> Result<Feeder> {
        let read = |name: &str| {
            let path = data_dir.join(name);
            std::fs::read_to_string(&path).map_err(|err| FeederError::Io { path, err })
        };
        let bus_path = data_dir.join("buses.csv");
        let line_path = data_dir.join("lines.csv");
        let bus_label = bus_path.display().to_string();
        let line_label = line_path.display().to_string();
        let buses = parse_buses(&read("buses.csv")?, &bus_label)?;
        let lines = parse_lines(&read("lines.csv")?, &line_label)?;
        Feeder::new(&buses, &lines, base_kv, base_mva, &bus_label, &line_label)
    }

    pub fn n_buses(&self) -> usize {
        self.bus_ids.len()
    }

    /// Ohms per unit impedance.
    pub fn z_base(&self) -> f64 {
        self.base_kv * self.base_kv / self.base_mva
    }

    /// Index of a bus number, if the feeder has it.
    pub fn index_of(&self, bus: usize) -> Option<usize> {
        self.bus_ids.binary_search(&bus).ok()
    }

    /// Lowest common ancestor of two bus indices.
    fn lca(&self, mut i: usize, mut j: usize) -> usize {
        while self.depth[i] > self.depth[j] {
            i = self.parent[i].unwrap_or(0);
        }
        while self.depth[j] > self.depth[i] {
            j = self.parent[j].unwrap_or(0);
        }
        while i != j {
            i = self.parent[i].unwrap_or(0);
            j = self.parent[j].unwrap_or(0);
        }
        i
    }

    /// LinDistFlow sensitivities over the non-slack buses: `R_ij`, `X_ij` =
    /// resistance / reactance of the common part of the paths from the
    /// substation to `i` and `j` (the path to their lowest common ancestor).
    pub fn sensitivities(&self) -> Sensitivities {
        let n = self.n_buses();
        let mut cum_r = vec![0.0; n];
        let mut cum_x = vec![0.0; n];
        for &k in &self.order {
            if let Some(p) = self.parent[k] {
                cum_r[k] = cum_r[p] + self.r_pu[k];
                cum_x[k] = cum_x[p] + self.x_pu[k];
            }
        }
        let m = n - 1;
        let mut r = DMatrix::zeros(m, m);
        let mut x = DMatrix::zeros(m, m);
        for i in 0..m {
            for j in 0..m {
                let a = self.lca(i + 1, j + 1);
                r[(i, j)] = cum_r[a];
                x[(i, j)] = cum_x[a];
            }
        }
        Sensitivities {
            buses: self.bus_ids[1..].to_vec(),
            r,
            x,
        }
    }

    /// Per-unit loads of the non-slack buses, scaled.
    pub(super) fn loads(&self, scale: f64) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::from_iterator(
                self.n_buses() - 1,
                self.p_load_pu[1..].iter().map(|p| p * scale),
            ),
            DVector::from_iterator(
                self.n_buses() - 1,
                self.q_load_pu[1..].iter().map(|q| q * scale),
            ),
        )
    }

    /// The LinDistFlow voltage profile with all loads multiplied by
    /// `load_scale`, substation at 1 p.u.
    pub fn lindistflow_profile(&self, load_scale: f64) -> Result<LinearProfile> {
        let s = self.sensitivities();
        let (p, q) = self.loads(load_scale);
        let drop = &s.r * p + &s.x * q;
        let mut v_squared = vec![1.0];
        let mut v_first_order = vec![1.0];
        for (k, d) in drop.iter().enumerate() {
            let v = 1.0 - 2.0 * d;
            if v <= 0.0 {
                return Err(FeederError::Numeric(format!(
                    "LinDistFlow gives a non-positive squared voltage at bus {} (load scale {load_scale})",
                    self.bus_ids[k + 1]
                )));
            }
            v_squared.push(v);
            v_first_order.push(1.0 - d);
        }
        Ok(LinearProfile {
            buses: self.bus_ids.clone(),
            v_magnitude: v_squared.iter().map(|v| v.sqrt()).collect(),
            v_squared,
            v_first_order,
        })
    }
}

/// Indices along the loop closed by an extra edge `u`–`v` in the BFS tree.
fn cycle_through(parent: &[Option<usize>], u: usize, v: usize) -> Vec<usize> {
    let up = |mut k: usize| {
        let mut path = vec![k];
        while let Some(p) = parent[k] {
            path.push(p);
            k = p;
        }
        path
    };
    let pu = up(u);
    let pv = up(v);
    let meet = pu
        .iter()
        .position(|k| pv.contains(k))
        .unwrap_or(pu.len() - 1);
    let mut cycle: Vec<usize> = pu[..=meet].to_vec();
    let meet_in_v = pv.iter().position(|k| *k == pu[meet]).unwrap_or(0);
    cycle.extend(pv[..meet_in_v].iter().rev());
    cycle.push(u);
    cycle
}

/// LinDistFlow sensitivities over the non-slack buses (row/column `k` is bus
/// `buses[k]`), per unit: `∂|V_i|/∂p_j^inj ≈ r[(i,j)]`,
/// `∂|V_i|/∂q_j^inj ≈ x[(i,j)]`.
#[derive(Debug, Clone)]
pub struct Sensitivities {
    pub buses: Vec<usize>,
    pub r: DMatrix<f64>,
    pub x: DMatrix<f64>,
}

/// A linear-model voltage profile over all buses (index 0 = slack).
#[derive(Debug, Clone)]
pub struct LinearProfile {
    pub buses: Vec<usize>,
    /// LinDistFlow squared magnitudes `v = |V|²`.
    pub v_squared: Vec<f64>,
    /// `sqrt(v_squared)`: the LinDistFlow magnitude profile.
    pub v_magnitude: Vec<f64>,
    /// First-order magnitude profile `1 − Σ (R p + X q)`.
    pub v_first_order: Vec<f64>,
}

/// (bus number, value) of the smallest entry.
pub fn min_voltage(buses: &[usize], v: &[f64]) -> (usize, f64) {
    let mut best = (buses.first().copied().unwrap_or(0), f64::INFINITY);
    for (b, x) in buses.iter().zip(v) {
        if *x < best.1 {
            best = (*b, *x);
        }
    }
    best
}
