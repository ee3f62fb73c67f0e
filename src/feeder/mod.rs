//! A real feeder for gridpoll: the IEEE 33-bus radial distribution feeder
//! (Baran & Wu, 1989) turned into a gridpoll scenario.
//!
//! This module owns everything between the published feeder data (two CSV
//! files) and the scenario TOML text: parsing and validating the data,
//! building the radial tree, the LinDistFlow voltage sensitivities, a
//! reference AC power flow, and the discrete-time linear model
//! `Δx_k = A Δx_{k-1} + B u_{k-1} + w`, `y_i = H_i Δx + v_i` of the seed paper
//! (Mao & Li), with every modelling choice documented in the generated file.
//!
//! # Derivation (LinDistFlow)
//!
//! On a radial feeder, for the branch `e = (i → j)` carrying sending-end flow
//! `P_e + jQ_e`, the DistFlow equations in squared magnitudes `v = |V|²` are
//!
//! ```text
//! v_j = v_i − 2 (r_e P_e + x_e Q_e) + (r_e² + x_e²) (P_e² + Q_e²) / v_i
//! ```
//!
//! LinDistFlow drops the last (loss) term, so `P_e` is just the sum of the
//! loads `p_k` downstream of `e`. Summing along the path from the substation
//! (bus 1, `v_0 = 1`) to bus `i`, a load at `k` contributes through exactly the
//! branches on both paths 0→i and 0→k, hence
//!
//! ```text
//! v_i = v_0 − 2 Σ_k (R_ik p_k + X_ik q_k),   R_ik = Σ_{e ∈ path(i) ∩ path(k)} r_e
//! ```
//!
//! (`X_ik` likewise with `x_e`; `p`, `q` are consumptions in per unit,
//! `Z_base = kV² / MVA` = 12.66² / 10 Ω.) `R` and `X` are symmetric and
//! positive definite (`X = Mᵀ diag(x) M`, `M` the branch-to-bus path incidence).
//!
//! **Which quantity the model uses.** The sensors measure magnitudes, so the
//! gridpoll state is the *magnitude* deviation `Δ|V|`. From
//! `∂|V_i|/∂q_k = (1 / 2|V_i|) ∂v_i/∂q_k = −X_ik / |V_i|` and the first-order
//! choice `|V| ≈ 1`, the sensitivities used throughout are
//!
//! ```text
//! ∂|V_i|/∂q_k^inj = X_ik,   ∂|V_i|/∂p_k^inj = R_ik    (p.u. voltage per p.u. power)
//! ```
//!
//! which is exactly the small-signal derivative of the AC power flow at the
//! unloaded flat-voltage point (the tests check this by finite differences of
//! a Newton power flow). The base-case *profile*, on the other hand, is
//! reported from the squared model, `|V_i| = sqrt(v_i)`, because that is what
//! LinDistFlow actually predicts; the first-order magnitude profile
//! `1 − Σ_k (R_ik p_k + X_ik q_k)` is reported alongside it.
//!
//! # Dynamic model
//!
//! LinDistFlow is static; the seed paper's `A` is a stylised discrete-time
//! linearisation. The choice made here is
//! `A = a·I + c·X / λ_max(X)`: a local, damped term `a < 1` plus network
//! positive feedback through the reactance sensitivities (a deviation at `k`
//! changes the draw of voltage-sensitive load at `k`, which moves every bus
//! sharing a path with `k` in proportion to `X_ik`). `A` is symmetric, so its
//! spectral radius is exactly `a + c` (defaults 0.99 + 0.04 = 1.03, inside
//! the paper's 1.02–1.05); only the two modes concentrated at the far ends
//! of the trunk and of the 26–33 lateral are unstable. See [`FeederOptions`]
//! for `B`, `Q`, `x0`, `P0`, `D`, `E` and the sensors, and
//! `papers/ieee33-model.md` in gridpoll.
//!
//! # Units in the scenario
//!
//! The state unit is [`FeederOptions::voltage_unit_pu`] (default 0.01 p.u.,
//! i.e. the state is in percent of nominal voltage) so that covariances are of
//! order 0.01–1 rather than 1e-8, which keeps the SDP relaxations and the
//! Riccati recursions well scaled. One input unit is one DER step of
//! [`FeederOptions::der_step_mvar`].

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Cholesky, Complex, DMatrix, DVector, SymmetricEigen};

/// Everything that can go wrong between the CSV files and the scenario text.
#[derive(Debug, thiserror::Error)]
pub enum FeederError {
    /// A data file could not be read.
    #[error("{}: cannot read: {err}", path.display())]
    Io { path: PathBuf, err: std::io::Error },
    /// A bad field in a CSV file, located by file, line and column name.
    #[error("{file}:{line}: column {column}: {message}")]
    Field {
        file: String,
        line: usize,
        column: String,
        message: String,
    },
    /// A bad CSV row as a whole (e.g. wrong number of fields).
    #[error("{file}:{line}: {message}")]
    Row {
        file: String,
        line: usize,
        message: String,
    },
    /// The in-service branches do not form a tree rooted at the slack bus, or
    /// a branch refers to an unknown bus.
    #[error("network: {0}")]
    Topology(String),
    /// An option is inconsistent with the feeder (unknown bus, bad noise...).
    #[error("options: {0}")]
    Options(String),
    /// A numerical step failed (power flow did not converge, matrix not PD).
    #[error("numerics: {0}")]
    Numeric(String),
}

type Result<T> = std::result::Result<T, FeederError>;

/// Number of the substation (slack) bus; the data set and the derivation
/// both root the tree there.
pub const SLACK_BUS: usize = 1;

/// One row of `buses.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct BusRecord {
    pub bus: usize,
    pub p_kw: f64,
    pub q_kvar: f64,
    /// 1-based line in the file, kept for error messages.
    pub line: usize,
}

/// One row of `lines.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchRecord {
    pub from: usize,
    pub to: usize,
    pub r_ohm: f64,
    pub x_ohm: f64,
    pub in_service: bool,
    /// 1-based line in the file, kept for error messages.
    pub line: usize,
}

// ---------------------------------------------------------------------------
// CSV parsing
// ---------------------------------------------------------------------------

/// A header-addressed CSV table: columns are found by name, so column order
/// and extra columns in the file do not matter.
struct Table<'a> {
    file: &'a str,
    columns: Vec<usize>,
    rows: Vec<(usize, Vec<&'a str>)>,
}

fn read_table<'a>(text: &'a str, file: &'a str, required: &[&str]) -> Result<Table<'a>> {
    let mut header: Option<(usize, Vec<String>)> = None;
    let mut rows = Vec::new();
    for (idx, raw) in text.lines().enumerate() {
        let line_no = idx + 1;
        let line = raw.trim_start_matches('\u{feff}').trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        match &header {
            None => {
                let names: Vec<String> = fields.iter().map(|f| f.to_ascii_lowercase()).collect();
                for (i, n) in names.iter().enumerate() {
                    if names[..i].contains(n) {
                        return Err(FeederError::Field {
                            file: file.to_string(),
                            line: line_no,
                            column: n.clone(),
                            message: "appears twice in the header".into(),
                        });
                    }
                }
                header = Some((line_no, names));
            }
            Some((_, names)) => {
                if fields.len() != names.len() {
                    return Err(FeederError::Row {
                        file: file.to_string(),
                        line: line_no,
                        message: format!(
                            "expected {} comma-separated fields (as in the header), found {}",
                            names.len(),
                            fields.len()
                        ),
                    });
                }
                rows.push((line_no, fields));
            }
        }
    }
    let Some((header_line, names)) = header else {
        return Err(FeederError::Row {
            file: file.to_string(),
            line: 1,
            message: format!("no header line; expected columns {}", required.join(",")),
        });
    };
    let mut columns = Vec::with_capacity(required.len());
    for want in required {
        match names.iter().position(|n| n == want) {
            Some(c) => columns.push(c),
            None => {
                return Err(FeederError::Field {
                    file: file.to_string(),
                    line: header_line,
                    column: (*want).to_string(),
                    message: format!("missing from the header (found: {})", names.join(",")),
                })
            }
        }
    }
    Ok(Table {
        file,
        columns,
        rows,
    })
}

impl Table<'_> {
    fn field_err(&self, line: usize, column: &str, message: String) -> FeederError {
        FeederError::Field {
            file: self.file.to_string(),
            line,
            column: column.to_string(),
            message,
        }
    }

    fn bus(&self, line: usize, fields: &[&str], k: usize, column: &str) -> Result<usize> {
        let s = fields[self.columns[k]];
        match s.parse::<usize>() {
            Ok(b) if b >= 1 => Ok(b),
            _ => Err(self.field_err(
                line,
                column,
                format!("`{s}` is not a bus number (a positive integer)"),
            )),
        }
    }

    fn number(&self, line: usize, fields: &[&str], k: usize, column: &str) -> Result<f64> {
        let s = fields[self.columns[k]];
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.field_err(line, column, format!("`{s}` is not finite"))),
            Err(_) => Err(self.field_err(line, column, format!("`{s}` is not a number"))),
        }
    }
}

/// Parses `buses.csv` text (columns `bus,p_kw,q_kvar`, found by header name).
/// `file` is only used to label errors.
pub fn parse_buses(text: &str, file: &str) -> Result<Vec<BusRecord>> {
    const COLS: [&str; 3] = ["bus", "p_kw", "q_kvar"];
    let t = read_table(text, file, &COLS)?;
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, f) in &t.rows {
        out.push(BusRecord {
            bus: t.bus(*line, f, 0, COLS[0])?,
            p_kw: t.number(*line, f, 1, COLS[1])?,
            q_kvar: t.number(*line, f, 2, COLS[2])?,
            line: *line,
        });
    }
    Ok(out)
}

/// Parses `lines.csv` text (columns `from,to,r_ohm,x_ohm,in_service`).
/// Impedances must be non-negative; `in_service` is 0 or 1.
pub fn parse_lines(text: &str, file: &str) -> Result<Vec<BranchRecord>> {
    const COLS: [&str; 5] = ["from", "to", "r_ohm", "x_ohm", "in_service"];
    let t = read_table(text, file, &COLS)?;
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, f) in &t.rows {
        let r_ohm = t.number(*line, f, 2, COLS[2])?;
        let x_ohm = t.number(*line, f, 3, COLS[3])?;
        for (v, c) in [(r_ohm, COLS[2]), (x_ohm, COLS[3])] {
            if v < 0.0 {
                return Err(t.field_err(*line, c, format!("{v} is negative")));
            }
        }
        let s = f[t.columns[4]];
        let in_service = match s {
            "1" => true,
            "0" => false,
            _ => {
                return Err(t.field_err(*line, COLS[4], format!("`{s}` is not 0 or 1")));
            }
        };
        out.push(BranchRecord {
            from: t.bus(*line, f, 0, COLS[0])?,
            to: t.bus(*line, f, 1, COLS[1])?,
            r_ohm,
            x_ohm,
            in_service,
            line: *line,
        });
    }
    Ok(out)
}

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
    fn loads(&self, scale: f64) -> (DVector<f64>, DVector<f64>) {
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

// ---------------------------------------------------------------------------
// Scenario text
// ---------------------------------------------------------------------------

/// Seven significant digits keep the file readable while staying far below
/// every modelled uncertainty; exact zeros stay exact.
fn num(v: f64) -> String {
    if v == 0.0 {
        "0.0".into()
    } else {
        format!("{v:.6e}")
    }
}

fn vector_line(v: impl Iterator<Item = f64>) -> String {
    let items: Vec<String> = v.map(num).collect();
    format!("[{}]", items.join(", "))
}

/// Writes `key = [ rows ]`, one row per line, labelling each row with its bus.
fn matrix(out: &mut String, key: &str, m: &DMatrix<f64>, row_label: &dyn Fn(usize) -> String) {
    let _ = writeln!(out, "{key} = [");
    for i in 0..m.nrows() {
        let _ = writeln!(
            out,
            "  {},  # {}",
            vector_line(m.row(i).iter().copied()),
            row_label(i)
        );
    }
    let _ = writeln!(out, "]");
}

fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// Renders the scenario TOML for `model`, with comments giving the source,
/// derivation and every choice (`opts` must be the options `model` was built
/// with; the feeder supplies the reference figures quoted in the comments).
pub fn scenario_toml(feeder: &Feeder, model: &LinearModel, opts: &FeederOptions) -> Result<String> {
    let n = model.state_buses.len();
    let m = model.der_buses.len();
    let lin = feeder.lindistflow_profile(1.0)?;
    let (lin_bus, lin_min) = min_voltage(&lin.buses, &lin.v_magnitude);
    let (fo_bus, fo_min) = min_voltage(&lin.buses, &lin.v_first_order);
    let ac = feeder.ac_profile(1.0)?;
    let (ac_bus, ac_min) = min_voltage(&feeder.bus_ids, &ac);
    let p_total: f64 = feeder.p_load_pu.iter().sum::<f64>() * feeder.base_mva * 1000.0;
    let q_total: f64 = feeder.q_load_pu.iter().sum::<f64>() * feeder.base_mva * 1000.0;
    let unit_pct = opts.voltage_unit_pu * 100.0;
    let q_diag: Vec<f64> = model.q.diagonal().iter().copied().collect();
    let q_min = q_diag.iter().copied().fold(f64::INFINITY, f64::min);
    let q_max = q_diag.iter().copied().fold(0.0, f64::max);
    let x0_min = model.x0.min();
    let x0_bus = model.state_buses[model.x0.imin()];
    let defaults = FeederOptions::default();
    let bus_of = |i: usize| format!("bus {}", model.state_buses[i]);
    let der_list = model
        .der_buses
        .iter()
        .map(|b| b.to_string())
        .collect::<Vec<_>>()
        .join(", ");

    let mut o = String::new();
    let w = &mut o;
    let _ = writeln!(
        w,
        "# gridpoll scenario: IEEE 33-bus radial distribution feeder."
    );
    let _ = writeln!(w, "# Generated by gridpoll's feeder module (src/feeder.rs); edit the options there, not this file.");
    let _ = writeln!(w, "#");
    let _ = writeln!(w, "# Source: M. E. Baran and F. F. Wu, \"Network reconfiguration in distribution systems for loss");
    let _ = writeln!(w, "# reduction and load balancing\", IEEE Trans. Power Delivery 4(2):1401-1407, 1989, as tabulated in");
    let _ = writeln!(w, "# MATPOWER case33bw; data in scenarios/data/ieee33-baran-wu/ (buses.csv, lines.csv, README.md).");
    let _ = writeln!(w, "# {} buses, {} in-service branches forming the radial tree, {} open tie switches (ignored);", feeder.n_buses(), feeder.n_buses() - 1, feeder.open_branches);
    let _ = writeln!(w, "# total load {p_total:.0} kW + {q_total:.0} kvar.");
    let _ = writeln!(
        w,
        "# Base {} kV, {} MVA, Z_base = {}^2/{} = {:.4} ohm.",
        feeder.base_kv,
        feeder.base_mva,
        feeder.base_kv,
        feeder.base_mva,
        feeder.z_base()
    );
    let _ = writeln!(w, "#");
    let _ = writeln!(w, "# Derivation (LinDistFlow). Dropping the loss terms of DistFlow, squared magnitudes v = |V|^2 obey");
    let _ = writeln!(w, "#   v_i = v_0 - 2 sum_j (R_ij p_j + X_ij q_j),");
    let _ = writeln!(w, "# R_ij / X_ij = resistance / reactance of the common part of the paths substation->i and substation->j,");
    let _ = writeln!(w, "# p_j, q_j = consumption in p.u. Sensors measure magnitudes, so the state is the magnitude deviation and");
    let _ = writeln!(w, "# d|V_i|/dq_j = -X_ij/|V_i| is taken at |V| = 1: d|V_i|/dq_j(injected) = X_ij, d|V_i|/dp_j(injected) = R_ij.");
    let _ = writeln!(w, "# Base case, published loads, substation at 1.0 p.u.:");
    let _ = writeln!(
        w,
        "#   LinDistFlow sqrt(v):            min |V| = {lin_min:.4} p.u. at bus {lin_bus}"
    );
    let _ = writeln!(
        w,
        "#   first-order 1 - sum(Rp + Xq):   min |V| = {fo_min:.4} p.u. at bus {fo_bus}"
    );
    let _ = writeln!(w, "#   full AC power flow (sweep):     min |V| = {ac_min:.4} p.u. at bus {ac_bus}  (published: about 0.913 at bus 18)");
    let _ = writeln!(w, "# LinDistFlow ignores the losses, so it is optimistic by about {:.1} % of nominal at the far end.", (lin_min - ac_min) * 100.0);
    let _ = writeln!(w, "#");
    let _ = writeln!(w, "# Units. State k = deviation of |V| at the k-th non-slack bus (buses 2..33 in order, n = {n}) from its");
    let _ = writeln!(w, "# operating point, in units of {} p.u. = {unit_pct} % of nominal. Input j = reactive power injected", opts.voltage_unit_pu);
    let _ = writeln!(w, "# by the DER at bus number der_buses[j], in steps of {} MVAr = {} p.u. One time step = one polling", opts.der_step_mvar, opts.der_step_mvar / opts.base_mva);
    let _ = writeln!(w, "# slot of the control loop (the model is quasi-static; the step length is not tied to a physical time).");
    let _ = writeln!(w);
    let _ = writeln!(w, "name = \"ieee33\"");
    let _ = writeln!(w, "description = {}", toml_string(&format!(
        "IEEE 33-bus feeder (Baran & Wu 1989), LinDistFlow sensitivities: {n} bus-voltage deviations (in {unit_pct} % of nominal), \
         {m} reactive-power DERs at buses {der_list}, {} voltage meters; A = {}*I + {}*X/lambda_max(X), spectral radius {:.4}.",
        model.sensors.len(), opts.a_self, opts.a_coupling, model.spectral_radius()
    )));
    let _ = writeln!(w, "horizon = {}", opts.horizon);
    let _ = writeln!(w);
    let _ = writeln!(w, "[model]");
    let _ = writeln!(w, "# A = a*I + c*X/lambda_max(X), a = {}, c = {}, X = the p.u. reactance sensitivity matrix (header),", opts.a_self, opts.a_coupling);
    let _ = writeln!(w, "# lambda_max(X) = {:.4} p.u. Reading: a deviation at bus j changes the draw of voltage-sensitive load", model.x_lambda_max);
    let _ = writeln!(w, "# there, which moves every bus sharing a path with j in proportion to X_ij (network positive feedback,");
    let _ = writeln!(w, "# strongest along the same lateral); a just below 1 says load-driven deviations mostly persist from one");
    let _ = writeln!(
        w,
        "# step to the next, with slight local reversion. A stylised choice, as in the seed paper:"
    );
    let _ = writeln!(w, "# LinDistFlow itself is static. A is symmetric and coupled, eigenvalues in [{:.4}, {:.4}]; spectral", model.a_eigenvalues.first().copied().unwrap_or(0.0), model.spectral_radius());
    let _ = writeln!(w, "# radius {:.4} (= a + c when a, c >= 0); {} of the {n} modes are unstable (|lambda| >= 1), so", model.spectral_radius(), model.unstable_modes());
    let _ = writeln!(
        w,
        "# unregulated deviations grow (cf. the seed paper's 1.02-1.05)."
    );
    if opts.a_self == defaults.a_self && opts.a_coupling == defaults.a_coupling {
        let _ = writeln!(w, "# The growing modes: the whole feeder sagging together (1.03; largest at the trunk end 13-18, about half");
        let _ = writeln!(
            w,
            "# that on 28-33) and the trunk end swinging against the 26-33 lateral (1.0038)."
        );
    }
    matrix(w, "A", &model.a, &bus_of);
    let _ = writeln!(w, "# B[:, j] = X[:, DER bus j] * {} p.u. per step / {} p.u. per state unit: the voltage rise at every", opts.der_step_mvar / opts.base_mva, opts.voltage_unit_pu);
    let _ = writeln!(
        w,
        "# bus per {} MVAr step of DER j. Columns = DER buses [{der_list}].",
        opts.der_step_mvar
    );
    if opts.der_buses == defaults.der_buses {
        let _ = writeln!(w, "# DERs at the ends of all four branches (18, 22, 25, 33), where the voltage is lowest and X_jj largest,");
        let _ = writeln!(w, "# mid-trunk (12), and bus 30 (the largest reactive load, 600 kvar, the classic capacitor site).");
    }
    matrix(w, "B", &model.b, &bus_of);
    let _ = writeln!(w, "# Q = R Sp R^T + X Sq X^T + s^2 I (state units): load fluctuation per step with independent standard");
    let _ = writeln!(w, "# deviation {} x each bus's P and (separately) Q, mapped through the sensitivities; plus an independent", opts.load_fluctuation);
    let _ = writeln!(w, "# floor s = {} p.u. per bus (unmodelled dynamics) that makes Q positive definite. diag(Q) in", opts.noise_floor_std_pu);
    let _ = writeln!(
        w,
        "# [{q_min:.3e}, {q_max:.3e}] (std {:.3} .. {:.3} % of nominal).",
        q_min.sqrt() * unit_pct,
        q_max.sqrt() * unit_pct
    );
    matrix(w, "Q", &model.q, &bus_of);
    let _ = writeln!(w, "# x0 = -(R p + X q) * {} (state units): a uniform {} % load step on every bus; largest deviation", opts.load_step, opts.load_step * 100.0);
    let _ = writeln!(
        w,
        "# {x0_min:.4} units at bus {x0_bus}. Order: buses 2..33."
    );
    let _ = writeln!(w, "x0 = {}", vector_line(model.x0.iter().copied()));
    let _ = writeln!(w, "# The controller has not seen the step yet.");
    let _ = writeln!(w, "x0_hat = {}", vector_line(model.x0_hat.iter().copied()));
    let _ = writeln!(w, "# P0 = x0 x0^T + R diag(({b} p)^2) R^T + X diag(({b} q)^2) X^T + s^2 I: a common-mode load step of", b = opts.load_step);
    let _ = writeln!(w, "# unknown size (one standard deviation = x0), plus each bus load stepping independently by about");
    let _ = writeln!(
        w,
        "# {} % of itself, plus the same floor as Q.",
        opts.load_step * 100.0
    );
    matrix(w, "P0", &model.p0, &bus_of);
    let _ = writeln!(w);
    let _ = writeln!(w, "[cost]");
    let _ = writeln!(
        w,
        "# D = {} * I: every bus voltage deviation weighs the same, per (state unit)^2.",
        opts.deviation_weight
    );
    matrix(w, "D", &model.d, &bus_of);
    let _ = writeln!(w, "# E = {} * I per (DER step)^2, the seed paper's DER cost; rows = DERs at buses [{der_list}].", opts.der_cost);
    matrix(w, "E", &model.e, &|j| {
        format!("DER at bus {}", model.der_buses[j])
    });
    let _ = writeln!(w);
    let _ = writeln!(
        w,
        "# Sensors: |V| meters, H_i = e_bus^T, R_i = (noise std / {} p.u.)^2.",
        opts.voltage_unit_pu
    );
    if opts.sensors == defaults.sensors {
        let _ = writeln!(w, "# Feeder monitors (0.1 %) on the trunk (6, 9, 14); inverter/AMI-grade meters (0.5 %) at the lateral ends");
        let _ = writeln!(w, "# (18, 22, 25, 33) and mid-lateral 29, where the unstable modes live: the scheduler must trade");
        let _ = writeln!(w, "# accuracy against where the information is.");
    }
    for (i, s) in model.sensors.iter().enumerate() {
        let _ = writeln!(w);
        let _ = writeln!(
            w,
            "[[sensors]]  # sensor {}: bus {}, noise std {} p.u. = {} % of nominal",
            i + 1,
            s.bus,
            s.noise_std_pu,
            s.noise_std_pu * 100.0
        );
        let _ = writeln!(w, "name = {}", toml_string(&s.name));
        let row: Vec<String> =
            s.h.row(0)
                .iter()
                .map(|v| if *v == 1.0 { "1".into() } else { "0".into() })
                .collect();
        let _ = writeln!(w, "H = [[{}]]", row.join(", "));
        let _ = writeln!(w, "R = [[{}]]", num(s.r[(0, 0)]));
    }
    let order: Vec<String> = (1..=model.sensors.len()).map(|k| k.to_string()).collect();
    let _ = writeln!(w);
    let _ = writeln!(w, "[schedule]");
    let _ = writeln!(w, "objective = \"trace\"");
    let _ = writeln!(w, "# Poll the sensors in the order listed above.");
    let _ = writeln!(w, "round_robin_order = [{}]", order.join(", "));
    let _ = writeln!(w, "window = {}", opts.window);
    let _ = writeln!(w, "slots_per_step = {}", opts.slots_per_step);
    let _ = writeln!(w, "compare = [\"round-robin\", \"greedy\", \"sliding\"]");
    let _ = writeln!(w, "baseline = \"round-robin\"");
    let _ = writeln!(w);
    let _ = writeln!(w, "[simulation]");
    let _ = writeln!(w, "runs = {}", opts.runs);
    let _ = writeln!(w, "seed = {}", opts.seed);
    Ok(o)
}

/// Loads the feeder from `data_dir` (`buses.csv`, `lines.csv`), builds the
/// model with `opts` and renders the scenario TOML.
pub fn ieee33_scenario(data_dir: &Path, opts: &FeederOptions) -> Result<String> {
    let feeder = Feeder::load(data_dir, opts.base_kv, opts.base_mva)?;
    let model = build_model(&feeder, opts)?;
    scenario_toml(&feeder, &model, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The data set as shipped with gridpoll (`scenarios/data/ieee33-baran-wu`).
    fn data_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/data/ieee33-baran-wu")
    }

    fn ieee33() -> Feeder {
        Feeder::load(&data_dir(), 12.66, 10.0).expect("IEEE 33 data loads")
    }

    fn csv_feeder(buses: &str, lines: &str) -> Result<Feeder> {
        let b = parse_buses(buses, "buses.csv")?;
        let l = parse_lines(lines, "lines.csv")?;
        Feeder::new(&b, &l, 12.66, 10.0, "buses.csv", "lines.csv")
    }

    // ----- an independent AC power flow: Newton on the bus admittance matrix

    /// Newton–Raphson power flow in rectangular coordinates, written from the
    /// nodal equations S_i = V_i conj((Y V)_i) only (no tree, no sweep), with
    /// a finite-difference Jacobian. Bus 0 is the slack at 1∠0; loads are
    /// consumption in p.u.; branches are (from, to, r, x) in p.u.
    fn newton_pf(
        n: usize,
        branches: &[(usize, usize, f64, f64)],
        p: &[f64],
        q: &[f64],
    ) -> Vec<Complex<f64>> {
        let mut y = vec![vec![Complex::new(0.0, 0.0); n]; n];
        for &(a, b, r, x) in branches {
            let g = Complex::new(1.0, 0.0) / Complex::new(r, x);
            y[a][a] += g;
            y[b][b] += g;
            y[a][b] -= g;
            y[b][a] -= g;
        }
        let volts = |z: &DVector<f64>| {
            let mut v = vec![Complex::new(1.0, 0.0)];
            for k in 1..n {
                v.push(Complex::new(z[2 * (k - 1)], z[2 * (k - 1) + 1]));
            }
            v
        };
        let residual = |z: &DVector<f64>| {
            let v = volts(z);
            let mut f = DVector::zeros(2 * (n - 1));
            for i in 1..n {
                let mut cur = Complex::new(0.0, 0.0);
                for j in 0..n {
                    cur += y[i][j] * v[j];
                }
                let s_inj = v[i] * cur.conj();
                f[2 * (i - 1)] = s_inj.re + p[i];
                f[2 * (i - 1) + 1] = s_inj.im + q[i];
            }
            f
        };
        let mut z = DVector::from_fn(2 * (n - 1), |k, _| if k % 2 == 0 { 1.0 } else { 0.0 });
        for _ in 0..50 {
            let f = residual(&z);
            if f.amax() < 1e-14 {
                break;
            }
            let h = 1e-7;
            let mut jac = DMatrix::zeros(f.len(), f.len());
            for c in 0..f.len() {
                let mut zp = z.clone();
                let mut zm = z.clone();
                zp[c] += h;
                zm[c] -= h;
                jac.set_column(c, &((residual(&zp) - residual(&zm)) / (2.0 * h)));
            }
            let step = jac.lu().solve(&f).expect("Newton Jacobian is regular");
            z -= step;
        }
        assert!(residual(&z).amax() < 1e-12, "Newton converged");
        volts(&z)
    }

    // A 3-bus line 1–2–3 worked by hand in per unit.
    const R1: f64 = 0.01;
    const X1: f64 = 0.03;
    const R2: f64 = 0.02;
    const X2: f64 = 0.05;

    fn three_bus_line(p2: f64, q2: f64, p3: f64, q3: f64) -> Feeder {
        let zb = 12.66 * 12.66 / 10.0;
        let buses = format!(
            "bus,p_kw,q_kvar\n1,0,0\n2,{},{}\n3,{},{}\n",
            p2 * 1e4,
            q2 * 1e4,
            p3 * 1e4,
            q3 * 1e4
        );
        let lines = format!(
            "from,to,r_ohm,x_ohm,in_service\n1,2,{},{},1\n3,2,{},{},1\n",
            R1 * zb,
            X1 * zb,
            R2 * zb,
            X2 * zb
        );
        csv_feeder(&buses, &lines).expect("3-bus line is a tree")
    }

    #[test]
    fn three_bus_sensitivities_by_hand() {
        let f = three_bus_line(0.0, 0.0, 0.0, 0.0);
        let s = f.sensitivities();
        assert_eq!(s.buses, vec![2, 3]);
        // Paths: 1→2 = {b12}, 1→3 = {b12, b23}; common paths by hand.
        let x_hand = [[X1, X1], [X1, X1 + X2]];
        let r_hand = [[R1, R1], [R1, R1 + R2]];
        for i in 0..2 {
            for j in 0..2 {
                assert!((s.x[(i, j)] - x_hand[i][j]).abs() < 1e-12, "X[{i}][{j}]");
                assert!((s.r[(i, j)] - r_hand[i][j]).abs() < 1e-12, "R[{i}][{j}]");
            }
        }
    }

    #[test]
    fn branched_four_bus_common_path_by_hand() {
        // 1–2, 2–3, 2–4: buses 3 and 4 share only branch 1–2.
        let f = csv_feeder(
            "bus,p_kw,q_kvar\n1,0,0\n2,0,0\n3,0,0\n4,0,0\n",
            "from,to,r_ohm,x_ohm,in_service\n1,2,1.0,2.0,1\n2,3,3.0,5.0,1\n4,2,7.0,11.0,1\n",
        )
        .expect("tree");
        let zb = f.z_base();
        let s = f.sensitivities();
        let x_hand = [[2.0, 2.0, 2.0], [2.0, 7.0, 2.0], [2.0, 2.0, 13.0]];
        let r_hand = [[1.0, 1.0, 1.0], [1.0, 4.0, 1.0], [1.0, 1.0, 8.0]];
        for i in 0..3 {
            for j in 0..3 {
                assert!((s.x[(i, j)] * zb - x_hand[i][j]).abs() < 1e-9);
                assert!((s.r[(i, j)] * zb - r_hand[i][j]).abs() < 1e-9);
            }
        }
    }

    /// Central differences of the Newton solution with respect to injected
    /// power at bus j (index 1 or 2), for the 3-bus line at a given load.
    fn newton_derivatives(p: [f64; 3], q: [f64; 3]) -> ([[f64; 2]; 2], [[f64; 2]; 2]) {
        let br = [(0, 1, R1, X1), (1, 2, R2, X2)];
        let h = 1e-5;
        let mag = |p: &[f64], q: &[f64]| -> Vec<f64> {
            newton_pf(3, &br, p, q).iter().map(|v| v.norm()).collect()
        };
        let mut dq = [[0.0; 2]; 2];
        let mut dp = [[0.0; 2]; 2];
        for j in 0..2 {
            let (mut qp, mut qm) = (q, q);
            qp[j + 1] -= h; // injection +h = consumption −h
            qm[j + 1] += h;
            let (mut pp, mut pm) = (p, p);
            pp[j + 1] -= h;
            pm[j + 1] += h;
            let (vqp, vqm) = (mag(&p, &qp), mag(&p, &qm));
            let (vpp, vpm) = (mag(&pp, &q), mag(&pm, &q));
            for i in 0..2 {
                dq[i][j] = (vqp[i + 1] - vqm[i + 1]) / (2.0 * h);
                dp[i][j] = (vpp[i + 1] - vpm[i + 1]) / (2.0 * h);
            }
        }
        (dp, dq)
    }

    #[test]
    fn sensitivities_are_the_ac_derivative_at_the_unloaded_point() {
        let f = three_bus_line(0.0, 0.0, 0.0, 0.0);
        let s = f.sensitivities();
        let (dp, dq) = newton_derivatives([0.0; 3], [0.0; 3]);
        for i in 0..2 {
            for j in 0..2 {
                assert!(
                    (dq[i][j] - s.x[(i, j)]).abs() < 1e-7,
                    "dV{i}/dq{j}: {} vs {}",
                    dq[i][j],
                    s.x[(i, j)]
                );
                assert!(
                    (dp[i][j] - s.r[(i, j)]).abs() < 1e-7,
                    "dV{i}/dp{j}: {} vs {}",
                    dp[i][j],
                    s.r[(i, j)]
                );
            }
        }
    }

    #[test]
    fn sensitivities_are_first_order_accurate_at_a_loaded_point() {
        // Away from the unloaded point the exact derivative picks up terms
        // proportional to the loading (losses, angle, 1/|V|). So (a) at a
        // point with |V_3| ≈ 0.98 the mismatch is a few percent of the
        // sensitivity scale, and (b) halving the load halves the mismatch.
        let br = [(0, 1, R1, X1), (1, 2, R2, X2)];
        let f = three_bus_line(0.0, 0.0, 0.0, 0.0);
        let s = f.sensitivities();
        let scale = s.x.amax();
        let mismatch = |load: f64| {
            let (p, q) = ([0.0, 0.2 * load, 0.2 * load], [0.0, 0.1 * load, 0.1 * load]);
            let (dp, dq) = newton_derivatives(p, q);
            let mut worst: f64 = 0.0;
            for i in 0..2 {
                for j in 0..2 {
                    worst = worst
                        .max((dq[i][j] - s.x[(i, j)]).abs())
                        .max((dp[i][j] - s.r[(i, j)]).abs());
                }
            }
            let v3 = newton_pf(3, &br, &p, &q)[2].norm();
            (worst / scale, v3)
        };
        let (full, v3) = mismatch(1.0);
        assert!(v3 < 0.985 && v3 > 0.95, "operating point |V3| = {v3}");
        assert!(full < 0.05, "mismatch {full} of the sensitivity scale");
        let (half, _) = mismatch(0.5);
        let ratio = full / half;
        assert!(
            ratio > 1.7 && ratio < 2.3,
            "mismatch is first order in the load: ratio {ratio}"
        );
    }

    #[test]
    fn sweep_matches_newton() {
        let (p, q) = ([0.0, 0.3, 0.2], [0.0, 0.1, 0.15]);
        let f = three_bus_line(p[1], q[1], p[2], q[2]);
        let sweep = f
            .ac_power_flow(&f.p_load_pu, &f.q_load_pu)
            .expect("sweep converges");
        let newton = newton_pf(3, &[(0, 1, R1, X1), (1, 2, R2, X2)], &p, &q);
        for k in 0..3 {
            assert!((sweep[k] - newton[k]).norm() < 1e-10, "bus {}", k + 1);
        }
    }

    #[test]
    fn ieee33_sweep_matches_newton() {
        let f = ieee33();
        let branches: Vec<(usize, usize, f64, f64)> = (1..f.n_buses())
            .filter_map(|k| f.parent[k].map(|p| (p, k, f.r_pu[k], f.x_pu[k])))
            .collect();
        let newton = newton_pf(f.n_buses(), &branches, &f.p_load_pu, &f.q_load_pu);
        let sweep = f
            .ac_power_flow(&f.p_load_pu, &f.q_load_pu)
            .expect("sweep converges");
        for k in 0..f.n_buses() {
            assert!((sweep[k] - newton[k]).norm() < 1e-9, "bus {}", f.bus_ids[k]);
        }
    }

    #[test]
    fn lindistflow_error_is_second_order_in_load() {
        // Dropping the losses is a second-order approximation: halving the
        // load should quarter the profile error against the exact AC flow.
        let f = ieee33();
        let err = |scale: f64| {
            let lin = f.lindistflow_profile(scale).expect("profile");
            let ac = f.ac_profile(scale).expect("ac");
            lin.v_magnitude
                .iter()
                .zip(&ac)
                .fold(0.0, |m: f64, (a, b)| m.max((a - b).abs()))
        };
        let ratio = err(0.2) / err(0.1);
        assert!(ratio > 3.5 && ratio < 4.5, "error ratio {ratio}");
    }

    #[test]
    fn x_is_path_incidence_congruence() {
        // X = Mᵀ diag(x) M with M[e][k] = 1 iff branch e lies on the path to
        // bus k; built by walking parents, independently of the LCA code.
        let f = ieee33();
        let n = f.n_buses();
        let mut m = DMatrix::zeros(n - 1, n - 1);
        for k in 1..n {
            let mut c = k;
            while f.parent[c].is_some() {
                m[(c - 1, k - 1)] = 1.0;
                c = f.parent[c].unwrap_or(0);
            }
        }
        let xd =
            DMatrix::from_diagonal(&DVector::from_iterator(n - 1, f.x_pu[1..].iter().copied()));
        let x = m.transpose() * xd * &m;
        let s = f.sensitivities();
        assert!((x - &s.x).amax() < 1e-12);
        assert!(
            Cholesky::new(s.x.clone()).is_some(),
            "X is positive definite"
        );
        assert!(
            Cholesky::new(s.r.clone()).is_some(),
            "R is positive definite"
        );
    }

    // ----- the IEEE 33-bus data

    #[test]
    fn ieee33_parses_to_the_published_feeder() {
        let f = ieee33();
        assert_eq!(f.n_buses(), 33);
        let p_kw: f64 = f.p_load_pu.iter().sum::<f64>() * 1e4;
        let q_kvar: f64 = f.q_load_pu.iter().sum::<f64>() * 1e4;
        assert!((p_kw - 3715.0).abs() < 1e-6, "{p_kw}");
        assert!((q_kvar - 2300.0).abs() < 1e-6, "{q_kvar}");
        // Bus 18 is the end of the main trunk, 17 branches from the substation.
        let k18 = f.index_of(18).expect("bus 18");
        assert_eq!(f.depth[k18], 17);
        assert!((f.z_base() - 16.02756).abs() < 1e-5);
    }

    #[test]
    fn ieee33_ac_power_flow_matches_published_minimum() {
        let ac = ieee33().ac_profile(1.0).expect("converges");
        let (bus, v) = min_voltage(&ieee33().bus_ids, &ac);
        assert_eq!(bus, 18);
        assert!((v - 0.9131).abs() < 5e-4, "AC min {v}");
    }

    #[test]
    fn ieee33_lindistflow_minimum_is_at_bus_18_and_optimistic() {
        let f = ieee33();
        let lin = f.lindistflow_profile(1.0).expect("profile");
        let (bus, v) = min_voltage(&lin.buses, &lin.v_magnitude);
        assert_eq!(bus, 18);
        let (ac_bus, ac) = min_voltage(&f.bus_ids, &f.ac_profile(1.0).expect("ac"));
        assert_eq!(ac_bus, 18);
        assert!(v > ac && v < ac + 0.01, "LinDistFlow {v} vs AC {ac}");
        let (fo_bus, fo) = min_voltage(&lin.buses, &lin.v_first_order);
        assert_eq!(fo_bus, 18);
        assert!(fo > v, "first-order magnitude is the more optimistic");
    }

    // ----- validation errors

    const BUSES4: &str = "bus,p_kw,q_kvar\n1,0,0\n2,10,5\n3,10,5\n4,10,5\n";

    #[test]
    fn cycle_is_rejected_with_its_branch() {
        let lines = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,3,1,1,1\n3,4,1,1,1\n4,2,1,1,1\n";
        let err = csv_feeder(BUSES4, lines).expect_err("cycle").to_string();
        assert!(err.contains("cycle"), "{err}");
        assert!(err.contains("lines.csv:"), "{err}");
        // A tie switch left out of service is fine.
        let open = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,3,1,1,1\n3,4,1,1,1\n4,2,1,1,0\n";
        assert!(csv_feeder(BUSES4, open).is_ok());
    }

    #[test]
    fn parallel_branches_are_a_cycle() {
        let lines = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,1,1,1,1\n2,3,1,1,1\n3,4,1,1,1\n";
        let err = csv_feeder(BUSES4, lines).expect_err("2-cycle").to_string();
        assert!(err.contains("cycle"), "{err}");
    }

    #[test]
    fn disconnected_bus_is_named() {
        // 3–4 is an island (only its tie to the rest is open).
        let lines = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n3,4,1,1,1\n2,3,1,1,0\n";
        let err = csv_feeder(BUSES4, lines).expect_err("island").to_string();
        assert!(
            err.contains("3, 4") && err.contains("not reachable"),
            "{err}"
        );
    }

    #[test]
    fn ieee33_with_a_tie_closed_or_a_branch_opened_is_rejected() {
        let dir = data_dir();
        let buses = std::fs::read_to_string(dir.join("buses.csv")).expect("read");
        let lines = std::fs::read_to_string(dir.join("lines.csv")).expect("read");
        let closed = lines.replace("18,33,0.5000,0.5000,0", "18,33,0.5000,0.5000,1");
        assert_ne!(closed, lines);
        let err = csv_feeder(&buses, &closed).expect_err("loop").to_string();
        assert!(
            err.contains("cycle") && err.contains("18") && err.contains("33"),
            "{err}"
        );
        let opened = lines.replace("17,18,0.7320,0.5740,1", "17,18,0.7320,0.5740,0");
        assert_ne!(opened, lines);
        let err = csv_feeder(&buses, &opened).expect_err("island").to_string();
        assert!(err.contains("bus(es) 18 not reachable"), "{err}");
    }

    #[test]
    fn bad_number_names_file_line_and_column() {
        let buses = "bus,p_kw,q_kvar\n1,0,0\n\n2,1O0,5\n";
        let err = parse_buses(buses, "buses.csv")
            .expect_err("bad number")
            .to_string();
        assert!(err.starts_with("buses.csv:4: column p_kw:"), "{err}");
        assert!(err.contains("1O0"), "{err}");
        let inf = parse_buses("bus,p_kw,q_kvar\n1,0,inf\n", "b.csv")
            .expect_err("inf")
            .to_string();
        assert!(inf.starts_with("b.csv:2: column q_kvar:"), "{inf}");
        let neg = parse_lines("from,to,r_ohm,x_ohm,in_service\n1,2,-1,1,1\n", "l.csv")
            .expect_err("neg")
            .to_string();
        assert!(neg.starts_with("l.csv:2: column r_ohm:"), "{neg}");
        let flag = parse_lines("from,to,r_ohm,x_ohm,in_service\n1,2,1,1,yes\n", "l.csv")
            .expect_err("flag")
            .to_string();
        assert!(flag.starts_with("l.csv:2: column in_service:"), "{flag}");
        let bus0 = parse_lines("from,to,r_ohm,x_ohm,in_service\n0,2,1,1,1\n", "l.csv")
            .expect_err("bus 0")
            .to_string();
        assert!(bus0.starts_with("l.csv:2: column from:"), "{bus0}");
    }

    #[test]
    fn header_and_row_shape_errors() {
        let err = parse_buses("bus,p,q_kvar\n1,0,0\n", "b.csv")
            .expect_err("missing column")
            .to_string();
        assert!(err.starts_with("b.csv:1: column p_kw: missing"), "{err}");
        let err = parse_buses("bus,p_kw,q_kvar\n1,0\n", "b.csv")
            .expect_err("short row")
            .to_string();
        assert!(err.starts_with("b.csv:2: expected 3"), "{err}");
        assert!(parse_buses("", "b.csv").is_err());
        // Column order, case, spaces, CRLF and comments do not matter.
        let ok =
            parse_buses("# loads\r\nQ_KVAR, bus ,p_kw\r\n5,2,10\r\n", "b.csv").expect("parses");
        assert_eq!(
            ok,
            vec![BusRecord {
                bus: 2,
                p_kw: 10.0,
                q_kvar: 5.0,
                line: 3
            }]
        );
    }

    #[test]
    fn bus_list_errors() {
        let lines = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,3,1,1,1\n";
        let dup = csv_feeder("bus,p_kw,q_kvar\n1,0,0\n2,0,0\n2,0,0\n3,0,0\n", lines)
            .expect_err("dup")
            .to_string();
        assert!(dup.contains("bus 2 listed twice"), "{dup}");
        let no_slack = csv_feeder("bus,p_kw,q_kvar\n2,0,0\n3,0,0\n", lines)
            .expect_err("slack")
            .to_string();
        assert!(no_slack.contains("slack bus 1"), "{no_slack}");
        let unknown = csv_feeder("bus,p_kw,q_kvar\n1,0,0\n2,0,0\n", lines)
            .expect_err("unknown")
            .to_string();
        assert!(
            unknown.contains("lines.csv:3") && unknown.contains("bus 3"),
            "{unknown}"
        );
        let self_loop = "from,to,r_ohm,x_ohm,in_service\n1,2,1,1,1\n2,2,1,1,0\n";
        let err = csv_feeder("bus,p_kw,q_kvar\n1,0,0\n2,0,0\n", self_loop)
            .expect_err("self loop")
            .to_string();
        assert!(err.contains("itself"), "{err}");
    }

    #[test]
    fn missing_data_dir_is_an_io_error() {
        let err = Feeder::load(Path::new("/nonexistent/feeder"), 12.66, 10.0).expect_err("no dir");
        assert!(matches!(err, FeederError::Io { .. }));
        assert!(err.to_string().contains("buses.csv"));
    }

    // ----- the model

    #[test]
    fn model_is_coupled_and_mildly_unstable() {
        let f = ieee33();
        let opts = FeederOptions::default();
        let m = build_model(&f, &opts).expect("model");
        let n = 32;
        assert_eq!((m.a.nrows(), m.a.ncols()), (n, n));
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|ij| m.a[ij].abs())
            .sum();
        assert!(off > 0.1, "A has substantial off-diagonal mass: {off}");
        // Neighbours along the trunk are coupled more than buses on different
        // laterals (which share only the first branch).
        let (k17, k18, k22) = (17 - 2, 18 - 2, 22 - 2);
        assert!(m.a[(k18, k17)] > 10.0 * m.a[(k18, k22)]);
        // Spectral radius from an independent power iteration.
        let mut v = DVector::from_element(n, 1.0);
        let mut rho = 0.0;
        for _ in 0..2000 {
            let w = &m.a * &v;
            rho = w.norm() / v.norm();
            v = w.normalize();
        }
        assert!(
            (rho - (opts.a_self + opts.a_coupling)).abs() < 1e-6,
            "rho {rho}"
        );
        assert!((m.spectral_radius() - rho).abs() < 1e-6);
        assert!(rho > 1.0 && rho < 1.06);
    }

    #[test]
    fn q_and_p0_are_symmetric_positive_definite() {
        let m = build_model(&ieee33(), &FeederOptions::default()).expect("model");
        for (name, mat) in [("Q", &m.q), ("P0", &m.p0)] {
            assert_eq!(mat, &mat.transpose(), "{name} symmetric");
            assert!(Cholesky::new(mat.clone()).is_some(), "{name} PD");
        }
    }

    #[test]
    fn unstable_modes_are_controllable_and_observable() {
        // PBH: every eigenvector of A with |λ| ≥ 1 must be seen by some DER
        // column and by some sensor, or regulation would be impossible.
        let m = build_model(&ieee33(), &FeederOptions::default()).expect("model");
        let eig = SymmetricEigen::new(m.a.clone());
        let mut unstable = 0;
        for (k, l) in eig.eigenvalues.iter().enumerate() {
            if l.abs() >= 1.0 {
                unstable += 1;
                let v = eig.eigenvectors.column(k);
                assert!(
                    (m.b.transpose() * v).amax() > 1e-3,
                    "mode {l} uncontrollable"
                );
                let seen = m
                    .sensors
                    .iter()
                    .map(|s| (&s.h * v)[0].abs())
                    .fold(0.0, f64::max);
                assert!(seen > 1e-3, "mode {l} unobservable");
            }
        }
        assert_eq!(unstable, m.unstable_modes());
        assert!(unstable >= 1);
    }

    #[test]
    fn physical_signs() {
        let f = ieee33();
        let m = build_model(&f, &FeederOptions::default()).expect("model");
        // A load increase lowers every voltage, most at the trunk end.
        assert!(m.x0.iter().all(|v| *v < 0.0));
        assert_eq!(m.state_buses[m.x0.imin()], 18);
        // Injecting reactive power raises every voltage, most at its own bus.
        assert!(m.b.iter().all(|v| *v > 0.0));
        for (j, bus) in m.der_buses.iter().enumerate() {
            assert_eq!(m.state_buses[m.b.column(j).imax()], *bus);
        }
    }

    #[test]
    fn bad_options_are_rejected() {
        let f = ieee33();
        let with = |g: &dyn Fn(&mut FeederOptions)| {
            let mut o = FeederOptions::default();
            g(&mut o);
            build_model(&f, &o)
        };
        let e = with(&|o| o.der_buses = vec![1])
            .expect_err("slack DER")
            .to_string();
        assert!(e.contains("slack"), "{e}");
        let e = with(&|o| o.sensors[0].bus = 99)
            .expect_err("bus 99")
            .to_string();
        assert!(e.contains("99"), "{e}");
        assert!(with(&|o| o.sensors[0].noise_std_pu = 0.0).is_err());
        assert!(with(&|o| o.der_buses = vec![18, 18]).is_err());
        assert!(with(&|o| o.sensors.clear()).is_err());
        assert!(with(&|o| o.noise_floor_std_pu = f64::NAN).is_err());
        assert!(with(&|o| o.horizon = 0).is_err());
    }

    // ----- the scenario text

    fn parsed_matrix(v: &toml::Value, key: &str) -> DMatrix<f64> {
        let rows = v[key]
            .as_array()
            .unwrap_or_else(|| panic!("{key} is an array"));
        let data: Vec<Vec<f64>> = rows
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap_or_else(|| panic!("{key} row"))
                    .iter()
                    .map(|x| {
                        x.as_float()
                            .or(x.as_integer().map(|i| i as f64))
                            .expect("number")
                    })
                    .collect()
            })
            .collect();
        let ncols = data.first().map_or(0, Vec::len);
        assert!(
            data.iter().all(|r| r.len() == ncols),
            "{key} is rectangular"
        );
        DMatrix::from_fn(data.len(), ncols, |i, j| data[i][j])
    }

    fn close(a: &DMatrix<f64>, b: &DMatrix<f64>) -> bool {
        a.shape() == b.shape()
            && a.iter()
                .zip(b.iter())
                .all(|(x, y)| (x - y).abs() <= 1e-6 * y.abs().max(1e-12))
    }

    #[test]
    fn scenario_toml_parses_with_the_right_dimensions() {
        let opts = FeederOptions::default();
        let text = ieee33_scenario(&data_dir(), &opts).expect("scenario");
        let v: toml::Value = toml::from_str(&text).expect("valid TOML");
        let m = build_model(&ieee33(), &opts).expect("model");
        let (n, nu, ns) = (32, opts.der_buses.len(), opts.sensors.len());
        assert_eq!(v["name"].as_str(), Some("ieee33"));
        assert_eq!(v["horizon"].as_integer(), Some(40));
        let model = &v["model"];
        for (key, shape, ours) in [
            ("A", (n, n), &m.a),
            ("B", (n, nu), &m.b),
            ("Q", (n, n), &m.q),
            ("P0", (n, n), &m.p0),
        ] {
            let got = parsed_matrix(model, key);
            assert_eq!(got.shape(), shape, "{key}");
            assert!(close(&got, ours), "{key} round-trips");
        }
        let x0 = model["x0"].as_array().expect("x0");
        assert_eq!(x0.len(), n);
        assert_eq!(model["x0_hat"].as_array().map(Vec::len), Some(n));
        assert_eq!(parsed_matrix(&v["cost"], "D").shape(), (n, n));
        assert_eq!(parsed_matrix(&v["cost"], "E").shape(), (nu, nu));
        let q = parsed_matrix(model, "Q");
        assert!(
            Cholesky::new((&q + q.transpose()) * 0.5).is_some(),
            "parsed Q is PD"
        );
        let a = parsed_matrix(model, "A");
        assert!(
            a.iter()
                .enumerate()
                .any(|(k, x)| k % (n + 1) != 0 && *x != 0.0),
            "parsed A not diagonal"
        );

        let sensors = v["sensors"].as_array().expect("sensors");
        assert_eq!(sensors.len(), ns);
        for (s, spec) in sensors.iter().zip(&opts.sensors) {
            assert_eq!(s["name"].as_str(), Some(format!("V{}", spec.bus).as_str()));
            let h = parsed_matrix(s, "H");
            assert_eq!(h.shape(), (1, n));
            assert_eq!(h.sum(), 1.0);
            assert_eq!(h[(0, spec.bus - 2)], 1.0, "H picks bus {}", spec.bus);
            let r = parsed_matrix(s, "R");
            let want = (spec.noise_std_pu / opts.voltage_unit_pu).powi(2);
            assert_eq!(r.shape(), (1, 1));
            assert!((r[(0, 0)] - want).abs() < 1e-9 * want);
        }
        let order: Vec<i64> = v["schedule"]["round_robin_order"]
            .as_array()
            .expect("order")
            .iter()
            .filter_map(toml::Value::as_integer)
            .collect();
        assert_eq!(order, (1..=ns as i64).collect::<Vec<_>>());
        assert_eq!(v["schedule"]["objective"].as_str(), Some("trace"));
        assert_eq!(v["schedule"]["window"].as_integer(), Some(3));
        assert_eq!(v["schedule"]["slots_per_step"].as_integer(), Some(1));
        assert_eq!(v["schedule"]["baseline"].as_str(), Some("round-robin"));
        assert_eq!(v["schedule"]["compare"].as_array().map(Vec::len), Some(3));
        assert_eq!(v["simulation"]["runs"].as_integer(), Some(200));
        assert_eq!(v["simulation"]["seed"].as_integer(), Some(1));
    }

    #[test]
    fn scenario_follows_the_options() {
        let opts = FeederOptions {
            der_buses: vec![18, 33],
            sensors: vec![
                SensorSpec {
                    bus: 18,
                    noise_std_pu: 0.002,
                },
                SensorSpec {
                    bus: 25,
                    noise_std_pu: 0.004,
                },
            ],
            horizon: 10,
            ..FeederOptions::default()
        };
        let text = ieee33_scenario(&data_dir(), &opts).expect("scenario");
        let v: toml::Value = toml::from_str(&text).expect("valid TOML");
        assert_eq!(parsed_matrix(&v["model"], "B").shape(), (32, 2));
        assert_eq!(parsed_matrix(&v["cost"], "E").shape(), (2, 2));
        assert_eq!(v["sensors"].as_array().map(Vec::len), Some(2));
        assert_eq!(v["horizon"].as_integer(), Some(10));
    }

    #[test]
    fn scenario_has_exactly_the_gridpoll_keys() {
        // Through gridpoll's own parser and validation (unknown keys are
        // errors there), not a copy of its schema.
        let text = ieee33_scenario(&data_dir(), &FeederOptions::default()).expect("scenario");
        let s = crate::scenario::Scenario::parse("ieee33.toml", &text)
            .expect("a valid gridpoll scenario");
        assert_eq!(s.model.n(), 32);
        assert_eq!(s.model.sensors[0].h.ncols(), 32);
        assert_eq!(s.model.n_sensors(), 8);
        s.problem().expect("plannable");
    }
}
