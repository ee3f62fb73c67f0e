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

/// A validated radial feeder in per unit on `base_mva`. Bus index 0 is the
/// slack (substation) bus; the other buses follow in ascending bus-number
/// order, whatever order the data lists them in. Every per-branch vector is
/// indexed by the branch's *child* bus (the end away from the substation;
/// entry 0 is unused).
#[derive(Debug, Clone)]
pub struct Feeder {
    pub base_kv: f64,
    pub base_mva: f64,
    /// Bus numbers as in the data: the slack first, then ascending.
    pub bus_ids: Vec<usize>,
    /// Voltage magnitude held at the slack bus (p.u.; MATPOWER: the
    /// generator's `VG`).
    pub slack_voltage: f64,
    /// Loads (consumption) in per unit on `base_mva`.
    pub p_load_pu: Vec<f64>,
    pub q_load_pu: Vec<f64>,
    /// Shunt admittance to ground per bus, p.u.: `g` consumes `g|V|²`, `b`
    /// injects `b|V|²` (a capacitor has `b > 0`).
    pub g_shunt_pu: Vec<f64>,
    pub b_shunt_pu: Vec<f64>,
    /// Parent bus index towards the substation; `None` for the slack bus.
    pub parent: Vec<Option<usize>>,
    /// Impedance of the branch to the parent, per unit (0 for the slack bus).
    pub r_pu: Vec<f64>,
    pub x_pu: Vec<f64>,
    /// Total line-charging susceptance of the branch to the parent (p.u.),
    /// half at each end.
    pub b_charging_pu: Vec<f64>,
    /// Off-nominal turns ratio of the branch to the parent (1: none), and
    /// whether the tap sits at the parent end (MATPOWER puts it at `F_BUS`).
    pub tap_ratio: Vec<f64>,
    pub tap_at_parent: Vec<bool>,
    /// Line of each bus's and each branch-to-parent's row in the data file.
    pub bus_line: Vec<usize>,
    pub branch_line: Vec<usize>,
    /// Breadth-first order from the slack bus (parents before children).
    pub order: Vec<usize>,
    /// Number of branches from the slack bus.
    pub depth: Vec<usize>,
    /// Out-of-service branches in the data (open switches), not in the tree.
    pub open_branches: usize,
}

/// A bus as the tree builder takes it, per unit.
pub(super) struct BusIn {
    pub number: usize,
    pub p: f64,
    pub q: f64,
    pub g_shunt: f64,
    pub b_shunt: f64,
    pub line: usize,
}

/// A branch as the tree builder takes it, per unit.
pub(super) struct BranchIn {
    pub from: usize,
    pub to: usize,
    pub r: f64,
    pub x: f64,
    pub b: f64,
    /// Turns ratio at the `from` end (1: none).
    pub ratio: f64,
    pub in_service: bool,
    pub line: usize,
}

/// How the tree builder names the data in its messages.
pub(super) struct Labels<'a> {
    pub bus_file: &'a str,
    pub branch_file: &'a str,
    /// The table the buses come from, as a reader would say it
    /// (`buses.csv`, `mpc.bus`).
    pub bus_table: &'a str,
    /// What to do about a loop ("set in_service = 0 on one branch of the loop").
    pub open_hint: &'a str,
    /// CSV messages keep their historical form (`network: …`).
    pub csv: bool,
}

impl Labels<'_> {
    fn at(&self, file: &str, line: usize, message: String) -> FeederError {
        if self.csv {
            FeederError::Topology(format!("{file}:{line}: {message}"))
        } else {
            FeederError::Row {
                file: file.to_string(),
                line,
                message,
            }
        }
    }
}

/// Builds the tree from the in-service branches and checks that it is a
/// spanning tree rooted at `slack`: every branch names known buses, no
/// self-loops, no cycles (parallel branches are one), every bus reached.
pub(super) fn build_tree(
    buses: &[BusIn],
    branches: &[BranchIn],
    slack: usize,
    slack_voltage: f64,
    base_kv: f64,
    base_mva: f64,
    labels: &Labels,
) -> Result<Feeder> {
    let mut sorted: Vec<&BusIn> = buses.iter().collect();
    sorted.sort_by_key(|b| b.number);
    for w in sorted.windows(2) {
        if w[0].number == w[1].number {
            return Err(FeederError::Row {
                file: labels.bus_file.to_string(),
                line: w[1].line.max(w[0].line),
                message: format!(
                    "bus {} listed twice (lines {} and {})",
                    w[1].number,
                    w[0].line.min(w[1].line),
                    w[0].line.max(w[1].line)
                ),
            });
        }
    }
    let Some(slack_pos) = sorted.iter().position(|b| b.number == slack) else {
        return Err(FeederError::Topology(format!(
            "{}: the slack bus {slack} (substation) is not listed",
            labels.bus_file
        )));
    };
    // Index 0 is the slack; the rest keep ascending bus numbers.
    let slack_bus = sorted.remove(slack_pos);
    sorted.insert(0, slack_bus);
    let n = sorted.len();
    let bus_ids: Vec<usize> = sorted.iter().map(|b| b.number).collect();
    let index_of = |bus: usize| index_in(&bus_ids, bus);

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
            return Err(labels.at(
                labels.branch_file,
                br.line,
                format!(
                    "branch {}-{} refers to bus {missing}, which is not in {}",
                    br.from, br.to, labels.bus_table
                ),
            ));
        };
        if a == b {
            return Err(labels.at(
                labels.branch_file,
                br.line,
                format!("branch {}-{} connects a bus to itself", br.from, br.to),
            ));
        }
        if br.in_service {
            let id = ends.len();
            ends.push((br, a));
            adj[a].push((b, id));
            adj[b].push((a, id));
        }
    }

    let mut parent = vec![None; n];
    let mut parent_edge: Vec<Option<usize>> = vec![None; n];
    let mut depth = vec![0usize; n];
    let mut seen = vec![false; n];
    let mut r_pu = vec![0.0; n];
    let mut x_pu = vec![0.0; n];
    let mut b_charging_pu = vec![0.0; n];
    let mut tap_ratio = vec![1.0; n];
    let mut tap_at_parent = vec![true; n];
    let mut branch_line = vec![0; n];
    let mut order = Vec::with_capacity(n);
    let mut queue = VecDeque::from([0usize]);
    seen[0] = true;
    while let Some(u) = queue.pop_front() {
        order.push(u);
        for &(v, id) in &adj[u] {
            if parent_edge[u] == Some(id) {
                continue;
            }
            let (br, from_idx) = ends[id];
            if seen[v] {
                let loop_buses = cycle_through(&parent, u, v)
                    .into_iter()
                    .map(|k| bus_ids[k].to_string())
                    .collect::<Vec<_>>()
                    .join("-");
                return Err(labels.at(
                    labels.branch_file,
                    br.line,
                    format!(
                        "in-service branches form a cycle {loop_buses} (found at branch {}-{}); \
                         a radial feeder needs exactly one path from bus {slack} to every bus: {}",
                        br.from, br.to, labels.open_hint
                    ),
                ));
            }
            seen[v] = true;
            parent[v] = Some(u);
            parent_edge[v] = Some(id);
            depth[v] = depth[u] + 1;
            r_pu[v] = br.r;
            x_pu[v] = br.x;
            b_charging_pu[v] = br.b;
            tap_ratio[v] = br.ratio;
            tap_at_parent[v] = from_idx == u;
            branch_line[v] = br.line;
            queue.push_back(v);
        }
    }
    let unreached: Vec<usize> = (0..n).filter(|&k| !seen[k]).collect();
    if let Some(&first) = unreached.first() {
        let list = unreached
            .iter()
            .map(|&k| bus_ids[k].to_string())
            .collect::<Vec<_>>()
            .join(", ");
        let message = format!(
            "bus(es) {list} not reachable from slack bus {slack} through in-service branches"
        );
        return Err(if labels.csv {
            FeederError::Topology(message)
        } else {
            FeederError::Row {
                file: labels.bus_file.to_string(),
                line: sorted[first].line,
                message: format!(
                    "{message}; close a switch to connect them (BR_STATUS = 1) or remove them"
                ),
            }
        });
    }
    Ok(Feeder {
        base_kv,
        base_mva,
        slack_voltage,
        p_load_pu: sorted.iter().map(|b| b.p).collect(),
        q_load_pu: sorted.iter().map(|b| b.q).collect(),
        g_shunt_pu: sorted.iter().map(|b| b.g_shunt).collect(),
        b_shunt_pu: sorted.iter().map(|b| b.b_shunt).collect(),
        bus_line: sorted.iter().map(|b| b.line).collect(),
        bus_ids,
        parent,
        r_pu,
        x_pu,
        b_charging_pu,
        tap_ratio,
        tap_at_parent,
        branch_line,
        order,
        depth,
        open_branches: branches.iter().filter(|b| !b.in_service).count(),
    })
}

/// Index of `bus` in `bus_ids` (slack first, the rest ascending).
fn index_in(bus_ids: &[usize], bus: usize) -> Option<usize> {
    if bus_ids.first() == Some(&bus) {
        return Some(0);
    }
    bus_ids.get(1..)?.binary_search(&bus).ok().map(|k| k + 1)
}

impl Feeder {
    /// Builds the tree from CSV records (bus 1 is the slack at 1 p.u.;
    /// loads in kW/kvar, impedances in ohms on `base_kv`, `base_mva`).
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
        let z_base = base_kv * base_kv / base_mva;
        let bus_in: Vec<BusIn> = buses
            .iter()
            .map(|b| BusIn {
                number: b.bus,
                p: b.p_kw / 1000.0 / base_mva,
                q: b.q_kvar / 1000.0 / base_mva,
                g_shunt: 0.0,
                b_shunt: 0.0,
                line: b.line,
            })
            .collect();
        let branch_in: Vec<BranchIn> = branches
            .iter()
            .map(|br| BranchIn {
                from: br.from,
                to: br.to,
                r: br.r_ohm / z_base,
                x: br.x_ohm / z_base,
                b: 0.0,
                ratio: 1.0,
                in_service: br.in_service,
                line: br.line,
            })
            .collect();
        let labels = Labels {
            bus_file,
            branch_file: line_file,
            bus_table: bus_file,
            open_hint: "set in_service = 0 on one branch of the loop",
            csv: true,
        };
        build_tree(
            &bus_in, &branch_in, SLACK_BUS, 1.0, base_kv, base_mva, &labels,
        )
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
        index_in(&self.bus_ids, bus)
    }

    /// Bus numbers of the tree's leaves (lateral ends), ascending.
    pub fn leaves(&self) -> Vec<usize> {
        let mut has_child = vec![false; self.n_buses()];
        for p in self.parent.iter().flatten() {
            has_child[*p] = true;
        }
        (1..self.n_buses())
            .filter(|&k| !has_child[k])
            .map(|k| self.bus_ids[k])
            .collect()
    }

    /// Parent bus number of every non-slack bus, in state order
    /// (`bus_ids[1..]`): the tree as a user reads it.
    pub fn parent_buses(&self) -> Vec<usize> {
        (1..self.n_buses())
            .map(|k| self.bus_ids[self.parent[k].expect("non-slack buses have a parent")])
            .collect()
    }

    /// Fixed injections that stand for the shunts and the line charging at
    /// the slack voltage, per bus: `(p consumed, q injected)` p.u. LinDistFlow
    /// treats them as constant power, which is their first-order effect.
    pub fn shunt_injections(&self) -> (Vec<f64>, Vec<f64>) {
        let v2 = self.slack_voltage * self.slack_voltage;
        let mut p = vec![0.0; self.n_buses()];
        let mut q = vec![0.0; self.n_buses()];
        for k in 0..self.n_buses() {
            p[k] += self.g_shunt_pu[k] * v2;
            q[k] += self.b_shunt_pu[k] * v2;
            if let Some(par) = self.parent[k] {
                let half = 0.5 * self.b_charging_pu[k] * v2;
                q[k] += half;
                q[par] += half;
            }
        }
        (p, q)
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
    /// `load_scale`, the slack at [`Feeder::slack_voltage`]; shunts and line
    /// charging enter as the fixed injections of [`Feeder::shunt_injections`].
    pub fn lindistflow_profile(&self, load_scale: f64) -> Result<LinearProfile> {
        let s = self.sensitivities();
        let (mut p, mut q) = self.loads(load_scale);
        if self.has_shunts() {
            let (ps, qs) = self.shunt_injections();
            for k in 0..p.len() {
                p[k] += ps[k + 1];
                q[k] -= qs[k + 1];
            }
        }
        let drop = &s.r * p + &s.x * q;
        let v0 = self.slack_voltage;
        let mut v_squared = vec![v0 * v0];
        let mut v_first_order = vec![v0];
        for (k, d) in drop.iter().enumerate() {
            let v = v0 * v0 - 2.0 * d;
            if v <= 0.0 {
                return Err(FeederError::Numeric(format!(
                    "LinDistFlow gives a non-positive squared voltage at bus {} (load scale {load_scale})",
                    self.bus_ids[k + 1]
                )));
            }
            v_squared.push(v);
            v_first_order.push(v0 - d);
        }
        Ok(LinearProfile {
            buses: self.bus_ids.clone(),
            v_magnitude: v_squared.iter().map(|v| v.sqrt()).collect(),
            v_squared,
            v_first_order,
        })
    }
}

impl Feeder {
    /// Whether any shunt or line charging is present.
    pub fn has_shunts(&self) -> bool {
        self.g_shunt_pu
            .iter()
            .chain(&self.b_shunt_pu)
            .chain(&self.b_charging_pu)
            .any(|v| *v != 0.0)
    }

    /// Whether any branch of the tree has an off-nominal turns ratio.
    pub fn has_taps(&self) -> bool {
        self.tap_ratio.iter().any(|t| *t != 1.0)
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
