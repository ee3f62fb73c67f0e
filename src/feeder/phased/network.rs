//! [`PhasedNetwork`]: buses, `bus.phase` nodes, branches, shunts, loads and
//! the source, built by a [`Builder`] that checks the network is a tree
//! rooted at the source, indexes the nodes and factors the admittance
//! matrix once.

use super::factor::TreeLu;
use super::load::{LoadElement, LoadModel};
use super::C;
use std::collections::HashMap;

/// A bus: its name, phases, where its nodes start, its base voltage and
/// its parent in the tree (`None` for the source bus).
#[derive(Debug, Clone, PartialEq)]
pub struct Bus {
    pub name: String,
    /// Phases present, ascending (1, 2, 3).
    pub phases: Vec<u8>,
    /// Index of its first node; its nodes are `first_node..first_node + phases.len()`.
    pub first_node: usize,
    /// Line-to-line base voltage, kV (a node's per-unit base is
    /// `kv_base / √3`).
    pub kv_base: f64,
    pub parent: Option<usize>,
}

/// A node: `bus.phase`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Node {
    pub bus: usize,
    pub phase: u8,
}

/// What a branch is, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BranchKind {
    Line,
    Switch,
    Transformer,
    /// A transformer a voltage regulator controls (its tap held fixed).
    Regulator,
}

/// A two-bus element: its primitive admittance over its conductors, each
/// conductor a node or ground (`None`).
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    /// `Class.name`.
    pub name: String,
    pub kind: BranchKind,
    /// The two buses (the same twice for an element with one open end).
    pub buses: (usize, usize),
    pub terms: Vec<Option<usize>>,
    /// `terms.len()²`, row-major.
    pub y: Vec<C>,
}

/// A constant admittance at one bus (a capacitor bank).
#[derive(Debug, Clone, PartialEq)]
pub struct Shunt {
    pub name: String,
    pub bus: usize,
    pub terms: Vec<Option<usize>>,
    pub y: Vec<C>,
}

/// A load: its elements share a model.
#[derive(Debug, Clone, PartialEq)]
pub struct Load {
    /// `Load.name`.
    pub name: String,
    pub bus: usize,
    pub delta: bool,
    pub model: LoadModel,
    pub elements: Vec<LoadElement>,
}

/// The Thevenin source at the root bus.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    pub bus: usize,
    /// The nodes of phases 1, 2, 3.
    pub nodes: [usize; 3],
    /// 3×3 admittance (S).
    pub y: Vec<C>,
    /// Open-circuit phase voltages (V).
    pub e: [C; 3],
}

/// Why a network cannot be built; every variant names the element at fault
/// (`Class.name`) so the reader can give its file and line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NetworkError {
    #[error("{element} closes a loop: buses {a} and {b} are already connected (gridpoll models radial feeders)")]
    Loop {
        element: String,
        a: String,
        b: String,
    },
    #[error("{element} is on bus {bus}, which no line or transformer connects to the source")]
    Island { element: String, bus: String },
    #[error("{element} uses node {bus}.{phase}, which no line or transformer reaches (a phase the feeder does not have there)")]
    Floating {
        element: String,
        bus: String,
        phase: u8,
    },
    #[error("{element}: {message}")]
    Element { element: String, message: String },
    #[error("the admittance matrix is singular at bus {bus}: its nodes have no admittance path to the source")]
    Singular { bus: String },
}

/// A conductor while building: a bus (by builder index) and a node number
/// (0 is ground).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Conductor {
    pub bus: usize,
    pub node: u32,
}

struct PendingBranch {
    name: String,
    kind: BranchKind,
    conductors: Vec<Conductor>,
    y: Vec<C>,
}

struct PendingShunt {
    name: String,
    conductors: Vec<Conductor>,
    y: Vec<C>,
}

struct PendingLoad {
    name: String,
    bus: usize,
    delta: bool,
    model: LoadModel,
    /// (a, b, s0, v0): conductors of each element.
    elements: Vec<(Conductor, Conductor, C, f64)>,
}

/// Collects buses and elements, then [`Builder::finish`]es the network.
pub struct Builder {
    name: String,
    bus_names: Vec<String>,
    bus_index: HashMap<String, usize>,
    branches: Vec<PendingBranch>,
    shunts: Vec<PendingShunt>,
    loads: Vec<PendingLoad>,
    source: Option<PendingSource>,
}

/// The source while building: bus, phase nodes, admittance, voltages.
type PendingSource = (usize, [u32; 3], Vec<C>, [C; 3]);

impl Builder {
    pub fn new(name: &str) -> Builder {
        Builder {
            name: name.to_string(),
            bus_names: Vec::new(),
            bus_index: HashMap::new(),
            branches: Vec::new(),
            shunts: Vec::new(),
            loads: Vec::new(),
            source: None,
        }
    }

    /// The builder's index of bus `name` (created on first use).
    pub fn bus(&mut self, name: &str) -> usize {
        if let Some(&i) = self.bus_index.get(name) {
            return i;
        }
        let i = self.bus_names.len();
        self.bus_names.push(name.to_string());
        self.bus_index.insert(name.to_string(), i);
        i
    }

    /// A branch over `conductors` with primitive matrix `y`; its conductors
    /// span one or two buses.
    pub fn branch(&mut self, name: &str, kind: BranchKind, conductors: Vec<Conductor>, y: Vec<C>) {
        debug_assert_eq!(y.len(), conductors.len() * conductors.len());
        self.branches.push(PendingBranch {
            name: name.to_string(),
            kind,
            conductors,
            y,
        });
    }

    /// A constant admittance over conductors of one bus.
    pub fn shunt(&mut self, name: &str, conductors: Vec<Conductor>, y: Vec<C>) {
        self.shunts.push(PendingShunt {
            name: name.to_string(),
            conductors,
            y,
        });
    }

    /// A load of elements `(a, b, s0, v0)`: from conductor `a` to `b`,
    /// drawing `s0` (W + j var) at `v0` volts across it.
    pub fn load(
        &mut self,
        name: &str,
        bus: usize,
        delta: bool,
        model: LoadModel,
        elements: Vec<(Conductor, Conductor, C, f64)>,
    ) {
        self.loads.push(PendingLoad {
            name: name.to_string(),
            bus,
            delta,
            model,
            elements,
        });
    }

    /// The Thevenin source on `bus`'s nodes `nodes`.
    pub fn source(&mut self, bus: usize, nodes: [u32; 3], y: Vec<C>, e: [C; 3]) {
        self.source = Some((bus, nodes, y, e));
    }

    /// The network: the tree from the source (refusing loops and islands),
    /// nodes indexed, every element's conductors mapped to nodes, the
    /// admittance matrix factored; base voltages from `voltage_bases_kv`
    /// by a no-load power flow (see [`PhasedNetwork::set_voltage_bases`]).
    pub fn finish(self, voltage_bases_kv: &[f64]) -> Result<PhasedNetwork, NetworkError> {
        let Builder {
            name,
            bus_names,
            branches,
            shunts,
            loads,
            source,
            ..
        } = self;
        let (src_bus, src_nodes, src_y, src_e) =
            source.expect("the reader always defines the circuit's source");
        let nb = bus_names.len();
        // Adjacency between distinct buses through branches; in definition
        // order, the first branch joining two buses already connected
        // closes a loop (another branch between the same two buses is in
        // parallel, not a loop).
        let mut adj: Vec<Vec<(usize, usize)>> = vec![Vec::new(); nb];
        let mut set: Vec<usize> = (0..nb).collect();
        fn root(set: &mut [usize], mut a: usize) -> usize {
            while set[a] != a {
                set[a] = set[set[a]];
                a = set[a];
            }
            a
        }
        let mut pairs: std::collections::HashSet<(usize, usize)> = Default::default();
        for (k, br) in branches.iter().enumerate() {
            let mut bs: Vec<usize> = br.conductors.iter().map(|c| c.bus).collect();
            bs.sort_unstable();
            bs.dedup();
            if bs.len() > 2 {
                return Err(NetworkError::Element {
                    element: br.name.clone(),
                    message: "connects more than two buses".into(),
                });
            }
            if bs.len() == 2 {
                let (ra, rb) = (root(&mut set, bs[0]), root(&mut set, bs[1]));
                if ra == rb && !pairs.contains(&(bs[0], bs[1])) {
                    return Err(NetworkError::Loop {
                        element: br.name.clone(),
                        a: bus_names[bs[0]].clone(),
                        b: bus_names[bs[1]].clone(),
                    });
                }
                set[ra] = rb;
                pairs.insert((bs[0], bs[1]));
                adj[bs[0]].push((bs[1], k));
                adj[bs[1]].push((bs[0], k));
            }
        }
        // Breadth-first from the source (a tree: loops were refused above).
        let mut parent: Vec<Option<usize>> = vec![None; nb];
        let mut seen = vec![false; nb];
        let mut order = vec![src_bus];
        seen[src_bus] = true;
        let mut head = 0;
        while head < order.len() {
            let b = order[head];
            head += 1;
            for &(o, _) in &adj[b] {
                if !seen[o] {
                    seen[o] = true;
                    parent[o] = Some(b);
                    order.push(o);
                }
            }
        }
        // Every element must sit on the tree.
        let mut users: Vec<(usize, &str)> = Vec::new();
        for br in &branches {
            users.extend(br.conductors.iter().map(|c| (c.bus, br.name.as_str())));
        }
        for s in &shunts {
            users.extend(s.conductors.iter().map(|c| (c.bus, s.name.as_str())));
        }
        for l in &loads {
            users.push((l.bus, l.name.as_str()));
        }
        for &(b, who) in &users {
            if !seen[b] {
                return Err(NetworkError::Island {
                    element: who.to_string(),
                    bus: bus_names[b].clone(),
                });
            }
        }
        // Phases per bus: those a branch or the source reaches.
        let mut phases: Vec<Vec<u8>> = vec![Vec::new(); nb];
        let add = |bus: usize, node: u32, phases: &mut Vec<Vec<u8>>| {
            if node > 0 && !phases[bus].contains(&(node as u8)) {
                phases[bus].push(node as u8);
            }
        };
        for br in &branches {
            for c in &br.conductors {
                add(c.bus, c.node, &mut phases);
            }
        }
        for &n in &src_nodes {
            add(src_bus, n, &mut phases);
        }
        // Buses in tree order; nodes bus by bus.
        let mut new_index = vec![usize::MAX; nb];
        for (i, &b) in order.iter().enumerate() {
            new_index[b] = i;
        }
        let mut buses = Vec::with_capacity(order.len());
        let mut nodes = Vec::new();
        for &b in &order {
            let mut ph = phases[b].clone();
            ph.sort_unstable();
            let first = nodes.len();
            for &p in &ph {
                nodes.push(Node {
                    bus: new_index[b],
                    phase: p,
                });
            }
            buses.push(Bus {
                name: bus_names[b].clone(),
                phases: ph,
                first_node: first,
                kv_base: 0.0,
                parent: parent[b].map(|p| new_index[p]),
            });
        }
        let node_of = |c: Conductor, who: &str| -> Result<Option<usize>, NetworkError> {
            if c.node == 0 {
                return Ok(None);
            }
            let bus = &buses[new_index[c.bus]];
            match bus.phases.iter().position(|&p| p as u32 == c.node) {
                Some(k) => Ok(Some(bus.first_node + k)),
                None => Err(NetworkError::Floating {
                    element: who.to_string(),
                    bus: bus.name.clone(),
                    phase: c.node as u8,
                }),
            }
        };
        let mut out_branches = Vec::with_capacity(branches.len());
        for br in branches {
            let terms = br
                .conductors
                .iter()
                .map(|&c| node_of(c, &br.name))
                .collect::<Result<Vec<_>, _>>()?;
            let b0 = new_index[br.conductors[0].bus];
            let b1 = br
                .conductors
                .iter()
                .map(|c| new_index[c.bus])
                .find(|&b| b != b0)
                .unwrap_or(b0);
            out_branches.push(Branch {
                name: br.name,
                kind: br.kind,
                buses: (b0, b1),
                terms,
                y: br.y,
            });
        }
        let mut out_shunts = Vec::with_capacity(shunts.len());
        for s in shunts {
            let terms = s
                .conductors
                .iter()
                .map(|&c| node_of(c, &s.name))
                .collect::<Result<Vec<_>, _>>()?;
            out_shunts.push(Shunt {
                name: s.name,
                bus: new_index[s.conductors[0].bus],
                terms,
                y: s.y,
            });
        }
        let mut out_loads = Vec::with_capacity(loads.len());
        for l in loads {
            let mut elements = Vec::with_capacity(l.elements.len());
            for (a, b, s0, v0) in l.elements {
                let Some(na) = node_of(a, &l.name)? else {
                    return Err(NetworkError::Element {
                        element: l.name.clone(),
                        message: "an element of the load has both ends on ground".into(),
                    });
                };
                elements.push(LoadElement {
                    a: na,
                    b: node_of(b, &l.name)?,
                    s0,
                    v0,
                });
            }
            out_loads.push(Load {
                name: l.name,
                bus: new_index[l.bus],
                delta: l.delta,
                model: l.model,
                elements,
            });
        }
        let src_terms: Vec<usize> = src_nodes
            .iter()
            .map(|&n| {
                node_of(
                    Conductor {
                        bus: src_bus,
                        node: n,
                    },
                    "Vsource.source",
                )
                .map(|o| o.expect("the reader refuses a grounded source phase"))
            })
            .collect::<Result<_, _>>()?;
        let source = Source {
            bus: new_index[src_bus],
            nodes: [src_terms[0], src_terms[1], src_terms[2]],
            y: src_y,
            e: src_e,
        };
        let mut net = PhasedNetwork {
            name,
            buses,
            nodes,
            branches: out_branches,
            shunts: out_shunts,
            loads: out_loads,
            source,
            lu: TreeLu::empty(),
            norton: Vec::new(),
            v_base: Vec::new(),
        };
        net.lu = TreeLu::factor(
            net.buses.iter().map(|b| b.first_node).collect(),
            net.buses.iter().map(|b| b.phases.len()).collect(),
            net.buses.iter().map(|b| b.parent).collect(),
            &net.nodes.iter().map(|n| n.bus).collect::<Vec<_>>(),
            net.y_entries(1.0),
        )
        .map_err(|bus| NetworkError::Singular {
            bus: net.buses[bus].name.clone(),
        })?;
        net.norton = net.norton_currents();
        net.set_voltage_bases(voltage_bases_kv)?;
        Ok(net)
    }
}

/// The phase-aware radial network.
#[derive(Debug, Clone)]
pub struct PhasedNetwork {
    /// The circuit's name.
    pub name: String,
    /// In tree order: the source bus first, every bus after its parent.
    pub buses: Vec<Bus>,
    /// Bus by bus, phases ascending.
    pub nodes: Vec<Node>,
    pub branches: Vec<Branch>,
    pub shunts: Vec<Shunt>,
    pub loads: Vec<Load>,
    pub source: Source,
    /// The factored admittance matrix (loads at their nominal admittance).
    pub(super) lu: TreeLu,
    /// The source's Norton currents at its nodes (`Y_s E`), per node.
    pub(super) norton: Vec<C>,
    /// Per-node line-to-neutral base voltage (V).
    pub(super) v_base: Vec<f64>,
}

impl PhasedNetwork {
    /// The index of node `bus.phase` (bus by name).
    pub fn node(&self, bus: &str, phase: u8) -> Option<usize> {
        let b = self.buses.iter().position(|b| b.name == bus)?;
        let bus = &self.buses[b];
        bus.phases
            .iter()
            .position(|&p| p == phase)
            .map(|k| bus.first_node + k)
    }

    /// A node's label, `bus.phase`.
    pub fn label(&self, node: usize) -> String {
        let n = self.nodes[node];
        format!("{}.{}", self.buses[n.bus].name, n.phase)
    }

    /// Line-to-neutral base voltage of every node (V).
    pub fn base_volts(&self) -> &[f64] {
        &self.v_base
    }

    /// Node counts of phases a, b and c.
    pub fn nodes_per_phase(&self) -> [usize; 3] {
        let mut c = [0; 3];
        for n in &self.nodes {
            c[(n.phase - 1) as usize] += 1;
        }
        c
    }

    fn norton_currents(&self) -> Vec<C> {
        let mut i = vec![C::new(0.0, 0.0); self.nodes.len()];
        let s = &self.source;
        for r in 0..3 {
            let v: C = (0..3).map(|k| s.y[r * 3 + k] * s.e[k]).sum();
            i[s.nodes[r]] += v;
        }
        i
    }

    /// Sets every bus's base voltage: the power flow with no load gives
    /// each bus's voltage (its first node's, times √3), and the base is the
    /// nearest of `list_kv` (line-to-line kV) by ratio — OpenDSS's
    /// `CalcVoltageBases`. With an empty list the no-load voltage itself is
    /// the base.
    pub fn set_voltage_bases(&mut self, list_kv: &[f64]) -> Result<(), NetworkError> {
        // Provisional bases for the convergence test of the no-load flow.
        let src_kv = {
            let e = self.source.e[0].norm();
            e * 3f64.sqrt() / 1000.0
        };
        self.v_base = vec![src_kv * 1000.0 / 3f64.sqrt(); self.nodes.len()];
        let zero = super::Operating::no_load(self);
        let mut v = Vec::new();
        let settings = super::PfSettings {
            tolerance_pu: 1e-9,
            max_iterations: 50,
        };
        // Every load at zero: the nominal admittances in Y are compensated
        // away by the iteration.
        self.solve(&zero, &mut v, &settings)
            .map_err(|e| NetworkError::Element {
                element: "the no-load power flow".into(),
                message: e.to_string(),
            })?;
        let sqrt3 = 3f64.sqrt();
        for b in 0..self.buses.len() {
            let bus = &self.buses[b];
            let kv = v[bus.first_node].norm() * sqrt3 / 1000.0;
            let base = list_kv
                .iter()
                .copied()
                .min_by(|x, y| {
                    let dx = (kv / x).ln().abs();
                    let dy = (kv / y).ln().abs();
                    dx.partial_cmp(&dy).expect("finite kV")
                })
                .unwrap_or(kv);
            self.buses[b].kv_base = base;
        }
        self.v_base = self
            .nodes
            .iter()
            .map(|n| self.buses[n.bus].kv_base * 1000.0 / sqrt3)
            .collect();
        Ok(())
    }

    /// `Y[u][v]` contributions of every constant element (branches,
    /// shunts, the source) plus the loads' nominal admittances at
    /// `load_scale`, as `(u, v, y)` triples (duplicates add).
    pub(super) fn y_entries(&self, load_scale: f64) -> Vec<(usize, usize, C)> {
        let mut out = Vec::new();
        let mut prim = |terms: &[Option<usize>], y: &[C]| {
            let m = terms.len();
            for (i, ti) in terms.iter().enumerate() {
                let Some(u) = ti else { continue };
                for (j, tj) in terms.iter().enumerate() {
                    let Some(v) = tj else { continue };
                    out.push((*u, *v, y[i * m + j]));
                }
            }
        };
        for b in &self.branches {
            prim(&b.terms, &b.y);
        }
        for s in &self.shunts {
            prim(&s.terms, &s.y);
        }
        let src: Vec<Option<usize>> = self.source.nodes.iter().map(|&n| Some(n)).collect();
        prim(&src, &self.source.y);
        for l in &self.loads {
            for e in &l.elements {
                let y = e.y0(load_scale);
                out.push((e.a, e.a, y));
                if let Some(b) = e.b {
                    out.push((b, b, y));
                    out.push((e.a, b, -y));
                    out.push((b, e.a, -y));
                }
            }
        }
        out
    }
}
