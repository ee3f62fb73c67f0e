//! The balanced single-phase (positive-sequence) equivalent of a
//! [`PhasedNetwork`], and its text as a MATPOWER format-2 case, so a
//! three-phase feeder can be studied through the single-phase path.
//!
//! **Buses.** One bus per bus of the network's tree, in its order (the
//! source first), except *open-point stubs*: a leaf reached only through a
//! switch, with no load and no shunt on it — OpenDSS scripts model a
//! normally open switch as a closed switch to such a bus "to see the open
//! point's voltage" (IEEE 123's `300_OPEN`, `94_OPEN`); no current flows
//! there and its voltage is its parent's, so it adds nothing but a bus the
//! single-phase model would treat as a lateral's end. A bus no element
//! connects (an open line's far end) is not in the tree in the first place.
//! Each bus keeps its base voltage (`Bus::kv_base`, line to line).
//!
//! **The rule.** The equivalent runs every branch at the balanced
//! positive-sequence voltages of its buses' bases and carries each bus's
//! total power spread evenly over three phases. Powers are therefore
//! totals: a bus load is the sum over its elements of the nominal `P + jQ`
//! (wye and delta alike: a delta element's power is what it draws), a
//! shunt is the complex power its primitive admittance draws at balanced
//! base voltages (a capacitor bank's total kvar, rescaled from its rated to
//! the bus's base voltage), and so is a line's charging.
//!
//! **Lines and switches** keep the positive-sequence series impedance,
//! recovered from the primitive admittance (`Z = (−Y₁₂)⁻¹`, exactly what
//! the importer inverted, so lines and the network cannot disagree): for a
//! branch on `k` phases with balanced phasors `a_i` on them,
//! `z = (3/k²) Σᵢⱼ conj(aᵢ) Z_ij a_j`. For three phases this is the mean
//! self minus the mean mutual impedance, the usual `z₁` (exact for a
//! transposed line). For a one- or two-phase lateral the factor `3/k²`
//! makes the equivalent's drop and losses those of the lateral carrying
//! its own load balanced over its phases: the equivalent carries `k/3` of
//! the lateral's phase current on every phase, so a single-phase lateral is
//! `3 z_aa` (its self impedance, which includes the neutral's return, three
//! times), a two-phase one `(3/4)(z_aa + z_bb − z_ab)`.
//!
//! **Transformers and regulators** are reduced by projecting their
//! primitive admittance on the balanced base voltages of their two buses:
//! the 2×2 per-unit admittance `y_pq = Σ conj(e_i) Y_ij e_j / S_base` (`e`
//! the base phasors of the conductors, 0 for ground), which is exactly the
//! per-unit series admittance on the system base behind an ideal ratio
//! (`y_pp = y/τ²`, `y_cc = y`, `y_pc = −y e^{jθ}/τ`), whatever winding
//! carries the tap and however the windings are connected. The phase shift
//! `θ` of a delta–wye bank is dropped (a uniform shift of a subtree moves
//! no magnitude and no power); what is left over (the magnetising branch,
//! the anti-float shunts) goes to the buses' shunts. Single-phase units in
//! parallel between two buses (a bank of regulators, one per phase) are
//! one branch: their admittances add, so three units are the bank's
//! three-phase impedance and one or two units on a lateral are `3/k` times
//! a unit's, as for lines; the tap is the mean of the units' voltage ratios
//! (a regulator's tap on the child side is a ratio `1/t` at the parent in
//! MATPOWER's convention, and the mean is taken of `t`).
//!
//! **The source** is the slack at its open-circuit voltage in per unit of
//! its bus's base (the mean over its phases); its Thevenin impedance is
//! left out (MATPOWER's slack is ideal; IEEE 123's is 0.1 mΩ).

use super::{BranchKind, PhasedNetwork, C};
use std::fmt::Write as _;

/// A bus of the equivalent.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceBus {
    /// The bus's name in the three-phase network.
    pub name: String,
    /// Its index in the three-phase network.
    pub network_bus: usize,
    /// Line-to-line base voltage, kV.
    pub kv_base: f64,
    /// Parent bus (index into the equivalent's buses); `None` for the slack.
    pub parent: Option<usize>,
    /// Nominal load, MW and MVAr (consumption), summed over phases.
    pub p_mw: f64,
    pub q_mvar: f64,
    /// Shunt at 1 p.u.: MW consumed and MVAr injected (MATPOWER's `GS`,
    /// `BS`).
    pub gs_mw: f64,
    pub bs_mvar: f64,
}

/// A branch of the equivalent, from a bus's parent to the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceBranch {
    /// Parent and child (indices into the equivalent's buses).
    pub from: usize,
    pub to: usize,
    /// Series impedance and total charging, per unit on `base_mva`.
    pub r: f64,
    pub x: f64,
    pub b: f64,
    /// Turns ratio at the parent end (MATPOWER's `TAP`, 1 nominal).
    pub ratio: f64,
    /// The phase shift dropped (degrees; 0 unless a delta–wye bank).
    pub shift_deg: f64,
    pub kind: BranchKind,
    /// The three-phase elements it stands for (`Class.name`).
    pub elements: Vec<String>,
}

/// The balanced single-phase equivalent of a three-phase network.
#[derive(Debug, Clone, PartialEq)]
pub struct PositiveSequence {
    /// The circuit's name.
    pub name: String,
    pub base_mva: f64,
    /// Tree order, the slack first.
    pub buses: Vec<SequenceBus>,
    /// One per bus but the slack, in the child's order.
    pub branches: Vec<SequenceBranch>,
    /// The slack's voltage, p.u.
    pub slack_pu: f64,
    /// Open-point stubs left out (names).
    pub stubs: Vec<String>,
    /// The equivalent's bus index of every network bus (`None` for stubs).
    pub index: Vec<Option<usize>>,
}

impl PositiveSequence {
    /// Absorbs every off-nominal ratio into the voltage bases: an ideal
    /// transformer `V_child = t V_parent` is a change of base, so each
    /// bus's base is scaled by the product `s` of the boosts on its path,
    /// every ratio becomes 1, the series impedances and charging are
    /// re-expressed on the scaled bases (`z / s²`, `b s²`) and the bus shunts
    /// at 1 p.u. of them (`× s²`); loads are powers and stay. The network is
    /// the same one, exactly, in a per-unit system where a reader that
    /// takes nominal ratios only can solve it. Returns `s` per bus: a
    /// voltage of `v` p.u. of the nominal base is `v / s` p.u. of the scaled
    /// one (so a target of 1.0 p.u. nominal is `1/s`).
    pub fn fold_ratios(&mut self) -> Vec<f64> {
        let mut scale = vec![1.0; self.buses.len()];
        // Buses are in tree order: a parent's scale is known before its
        // children's.
        let mut branch_of = vec![None; self.buses.len()];
        for (i, b) in self.branches.iter().enumerate() {
            branch_of[b.to] = Some(i);
        }
        for k in 0..self.buses.len() {
            if let (Some(p), Some(i)) = (self.buses[k].parent, branch_of[k]) {
                scale[k] = scale[p] / self.branches[i].ratio;
            }
        }
        for b in &mut self.branches {
            let s2 = scale[b.to] * scale[b.to];
            b.r /= s2;
            b.x /= s2;
            b.b *= s2;
            b.ratio = 1.0;
        }
        for (k, b) in self.buses.iter_mut().enumerate() {
            let s2 = scale[k] * scale[k];
            b.gs_mw *= s2;
            b.bs_mvar *= s2;
            b.kv_base *= scale[k];
        }
        scale
    }

    /// Total nominal load, MW and MVAr.
    pub fn total_load(&self) -> (f64, f64) {
        self.buses
            .iter()
            .fold((0.0, 0.0), |(p, q), b| (p + b.p_mw, q + b.q_mvar))
    }
}

/// The balanced phasor of phase `p` (1, 2, 3): `e^{−j 120° (p − 1)}`.
fn phasor(p: u8) -> C {
    C::from_polar(1.0, -2.0 * std::f64::consts::PI / 3.0 * (p as f64 - 1.0))
}

/// `Σ conj(e_i) Y_ij e_j` over rows `rows` and columns `cols` of an
/// `m × m` matrix, `e` the conductors' base phasors.
fn project(y: &[C], e: &[C], rows: &[usize], cols: &[usize]) -> C {
    let m = e.len();
    let mut s = C::new(0.0, 0.0);
    for &i in rows {
        for &j in cols {
            s += e[i].conj() * y[i * m + j] * e[j];
        }
    }
    s
}

/// One element's share of a branch of the equivalent, per unit: series
/// admittance, the parent-side voltage ratio `t` (`V_child = t V_parent`
/// at no load), shunts at the parent and child ends, the phase shift.
struct Piece {
    y_series: C,
    boost: f64,
    shunt_parent: C,
    shunt_child: C,
    shift_deg: f64,
}

/// Reduces `net` to its balanced single-phase equivalent on `base_mva`;
/// an error names the element that has no single-phase form.
pub fn positive_sequence(net: &PhasedNetwork, base_mva: f64) -> Result<PositiveSequence, String> {
    if !(base_mva > 0.0 && base_mva.is_finite()) {
        return Err(format!("base MVA must be positive and finite ({base_mva})"));
    }
    let s_base = base_mva * 1e6;
    let nb = net.buses.len();
    let v_base: Vec<f64> = net
        .buses
        .iter()
        .map(|b| b.kv_base * 1000.0 / 3f64.sqrt())
        .collect();
    // The base phasor of a conductor: its phase at its bus's base voltage.
    let base_phasor = |t: &Option<usize>| -> C {
        t.map_or(C::new(0.0, 0.0), |k| {
            let n = net.nodes[k];
            phasor(n.phase) * v_base[n.bus]
        })
    };
    let bus_of = |t: &Option<usize>| t.map(|k| net.nodes[k].bus);

    // Open-point stubs: leaves reached only by a switch, with nothing on them.
    let mut children = vec![0usize; nb];
    for b in &net.buses {
        if let Some(p) = b.parent {
            children[p] += 1;
        }
    }
    let mut touching: Vec<Vec<usize>> = vec![Vec::new(); nb];
    for (k, br) in net.branches.iter().enumerate() {
        touching[br.buses.0].push(k);
        if br.buses.1 != br.buses.0 {
            touching[br.buses.1].push(k);
        }
    }
    let mut loaded = vec![false; nb];
    for l in &net.loads {
        loaded[l.bus] = true;
    }
    for s in &net.shunts {
        loaded[s.bus] = true;
    }
    let stub: Vec<bool> = (0..nb)
        .map(|b| {
            b != net.source.bus
                && children[b] == 0
                && !loaded[b]
                && !touching[b].is_empty()
                && touching[b]
                    .iter()
                    .all(|&k| net.branches[k].kind == BranchKind::Switch)
        })
        .collect();
    let mut index = vec![None; nb];
    let mut buses = Vec::new();
    for (b, bus) in net.buses.iter().enumerate() {
        if stub[b] {
            continue;
        }
        index[b] = Some(buses.len());
        buses.push(SequenceBus {
            name: bus.name.clone(),
            network_bus: b,
            kv_base: bus.kv_base,
            parent: bus
                .parent
                .map(|p| index[p].expect("a parent is never a stub")),
            p_mw: 0.0,
            q_mvar: 0.0,
            gs_mw: 0.0,
            bs_mvar: 0.0,
        });
    }

    // Every element's piece, grouped by the child bus of its branch.
    let mut pieces: Vec<Vec<(Piece, String, BranchKind)>> = (0..nb).map(|_| Vec::new()).collect();
    let mut shunt_at = vec![C::new(0.0, 0.0); nb];
    for br in &net.branches {
        let (b0, b1) = br.buses;
        if stub[b0] || stub[b1] {
            continue;
        }
        let e: Vec<C> = br.terms.iter().map(base_phasor).collect();
        let m = br.terms.len();
        if b0 == b1 {
            // Both ends on one bus: a shunt.
            let all: Vec<usize> = (0..m).collect();
            shunt_at[b0] += project(&br.y, &e, &all, &all) / s_base;
            continue;
        }
        let child = if net.buses[b1].parent == Some(b0) {
            b1
        } else if net.buses[b0].parent == Some(b1) {
            b0
        } else {
            return Err(format!(
                "{}: joins buses {} and {}, neither the other's parent",
                br.name, net.buses[b0].name, net.buses[b1].name
            ));
        };
        let parent = if child == b1 { b0 } else { b1 };
        // Conductors on each bus; ground ones carry no base voltage.
        let on = |bus: usize| -> Vec<usize> {
            (0..m)
                .filter(|&i| bus_of(&br.terms[i]) == Some(bus))
                .collect()
        };
        let (pc, cc) = (on(parent), on(child));
        let piece = match br.kind {
            BranchKind::Line | BranchKind::Switch => {
                line_piece(net, br, &e, &pc, &cc, parent, child, s_base)?
            }
            BranchKind::Transformer | BranchKind::Regulator => {
                transformer_piece(br, &e, &pc, &cc, s_base)?
            }
        };
        pieces[child].push((piece, br.name.clone(), br.kind));
    }

    let mut branches = Vec::new();
    for (b, bus) in net.buses.iter().enumerate() {
        let (Some(parent), Some(to)) = (bus.parent, index[b]) else {
            continue;
        };
        let group = &pieces[b];
        if group.is_empty() {
            return Err(format!(
                "bus {}: no element joins it to its parent",
                bus.name
            ));
        }
        let lines = group
            .iter()
            .filter(|(_, _, k)| matches!(k, BranchKind::Line | BranchKind::Switch))
            .count();
        if lines != 0 && lines != group.len() {
            return Err(format!(
                "bus {}: a line and a transformer in parallel ({}) have no single branch form",
                bus.name,
                group
                    .iter()
                    .map(|(_, n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        let y: C = group.iter().map(|(p, _, _)| p.y_series).sum();
        let boost = group.iter().map(|(p, _, _)| p.boost).sum::<f64>() / group.len() as f64;
        let mut sh_p: C = group.iter().map(|(p, _, _)| p.shunt_parent).sum();
        let mut sh_c: C = group.iter().map(|(p, _, _)| p.shunt_child).sum();
        let shift_deg = group.iter().map(|(p, _, _)| p.shift_deg).sum::<f64>() / group.len() as f64;
        // A line's charging is the branch's `b`, half at each end; anything
        // else left at an end (conductance, an asymmetry) is a bus shunt.
        let b_total = if lines > 0 {
            let b = sh_p.im + sh_c.im;
            sh_p -= C::new(0.0, b / 2.0);
            sh_c -= C::new(0.0, b / 2.0);
            b
        } else {
            0.0
        };
        shunt_at[parent] += sh_p;
        shunt_at[b] += sh_c;
        let z = C::new(1.0, 0.0) / y;
        let kind = if group.iter().any(|(_, _, k)| *k == BranchKind::Regulator) {
            BranchKind::Regulator
        } else {
            group[0].2
        };
        branches.push(SequenceBranch {
            from: index[parent].expect("a parent is never a stub"),
            to,
            r: z.re,
            x: z.im,
            b: b_total,
            ratio: 1.0 / boost,
            shift_deg,
            kind,
            elements: group.iter().map(|(_, n, _)| n.clone()).collect(),
        });
    }

    for s in &net.shunts {
        let e: Vec<C> = s.terms.iter().map(base_phasor).collect();
        let all: Vec<usize> = (0..s.terms.len()).collect();
        shunt_at[s.bus] += project(&s.y, &e, &all, &all) / s_base;
    }
    for (b, y) in shunt_at.iter().enumerate() {
        if let Some(k) = index[b] {
            // A current `y v` drawn: MATPOWER's Gs + jBs is `y` in MW/MVAr.
            buses[k].gs_mw += y.re * base_mva;
            buses[k].bs_mvar += y.im * base_mva;
        }
    }
    for l in &net.loads {
        let k = index[l.bus].expect("a loaded bus is never a stub");
        for e in &l.elements {
            buses[k].p_mw += e.s0.re / 1e6;
            buses[k].q_mvar += e.s0.im / 1e6;
        }
    }
    let src = &net.source;
    let base_src = v_base[src.bus];
    let slack_pu = src.e.iter().map(|e| e.norm()).sum::<f64>() / 3.0 / base_src;
    Ok(PositiveSequence {
        name: net.name.clone(),
        base_mva,
        buses,
        branches,
        slack_pu,
        stubs: (0..nb)
            .filter(|&b| stub[b])
            .map(|b| net.buses[b].name.clone())
            .collect(),
        index,
    })
}

/// A line or switch: its series impedance by the drop rule of the module
/// documentation, its charging as the power its shunt part draws.
#[allow(clippy::too_many_arguments)]
fn line_piece(
    net: &PhasedNetwork,
    br: &super::Branch,
    e: &[C],
    pc: &[usize],
    cc: &[usize],
    parent: usize,
    child: usize,
    s_base: f64,
) -> Result<Piece, String> {
    let m = br.terms.len();
    let n = m / 2;
    if !m.is_multiple_of(2) || pc.len() != n || cc.len() != n {
        return Err(format!(
            "{}: a line must have its phases on both buses and none on ground",
            br.name
        ));
    }
    let (kv_p, kv_c) = (net.buses[parent].kv_base, net.buses[child].kv_base);
    if (kv_p - kv_c).abs() > 1e-9 * kv_p {
        return Err(format!(
            "{}: joins buses of different base voltages ({kv_p} and {kv_c} kV)",
            br.name
        ));
    }
    // Terminal 1's conductors are the first n; −Y₁₂ is the series admittance.
    let ys: Vec<C> = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .map(|(i, j)| -br.y[i * m + n + j])
        .collect();
    let z = super::invert_matrix(&ys, n)
        .ok_or_else(|| format!("{}: its series admittance is singular", br.name))?;
    let a: Vec<C> = (0..n)
        .map(|i| phasor(net.nodes[br.terms[i].expect("a line conductor is a node")].phase))
        .collect();
    let mut zeq = C::new(0.0, 0.0);
    for i in 0..n {
        for j in 0..n {
            zeq += a[i].conj() * z[i * n + j] * a[j];
        }
    }
    let k = n as f64;
    let zeq = zeq * (3.0 / (k * k));
    let z_base = kv_p * kv_p / (s_base / 1e6);
    let y_series = C::new(1.0, 0.0) / (zeq / z_base);
    // The shunt part at each terminal: its own block plus the coupling block.
    let end_shunt = |own: &[usize], other: &[usize]| {
        (project(&br.y, e, own, own) + project(&br.y, e, own, other)) / s_base
    };
    Ok(Piece {
        y_series,
        boost: 1.0,
        shunt_parent: end_shunt(pc, cc),
        shunt_child: end_shunt(cc, pc),
        shift_deg: 0.0,
    })
}

/// A transformer or regulator: the projection on balanced base voltages,
/// split into the ideal ratio at the parent, the series admittance and the
/// shunts left at the ends.
fn transformer_piece(
    br: &super::Branch,
    e: &[C],
    pc: &[usize],
    cc: &[usize],
    s_base: f64,
) -> Result<Piece, String> {
    let ypp = project(&br.y, e, pc, pc) / s_base;
    let ycc = project(&br.y, e, cc, cc) / s_base;
    let ypc = project(&br.y, e, pc, cc) / s_base;
    let ycp = project(&br.y, e, cc, pc) / s_base;
    if !(ypp.norm() > 0.0 && ycc.norm() > 0.0 && ypc.norm() > 0.0) {
        return Err(format!(
            "{}: carries nothing between its buses at balanced voltages",
            br.name
        ));
    }
    // y_pp = y/τ² and y_cc = y but for the no-load and anti-float shunts
    // (parts per million of the rating against a leakage of a few percent),
    // so their ratio is τ² to that order; the shunts then go to the buses.
    let tau = (ycc.norm() / ypp.norm()).sqrt();
    let theta = ((-ypc).arg() - (-ycp).arg()) / 2.0;
    let y_series = -ypc * tau * C::from_polar(1.0, -theta);
    Ok(Piece {
        y_series,
        boost: 1.0 / tau,
        shunt_parent: ypp - y_series / (tau * tau),
        shunt_child: ycc - y_series,
        shift_deg: theta.to_degrees(),
    })
}

/// How the equivalent's turns ratios go into the `TAP` column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TapColumn {
    /// The ratios themselves: the faithful MATPOWER case.
    Ratio,
    /// 1 on every branch, each off-nominal ratio listed in a comment: the
    /// form gridpoll's MATPOWER reader accepts (its LinDistFlow model
    /// assumes nominal ratios).
    Nominal,
}

/// A MATPOWER function name from `stem`: letters, digits and `_`, starting
/// with a letter.
pub fn matpower_name(stem: &str) -> String {
    let mut s: String = stem
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic()) {
        s.insert_str(0, "case_");
    }
    s
}

/// The equivalent as MATPOWER format-2 text: `function mpc = NAME`, the
/// `notes` as comment lines, a comment line per bus naming its three-phase
/// bus, then `baseMVA`, `bus`, `gen` (the slack's source) and `branch`.
/// Buses are numbered 1..n in tree order; numbers are written in Rust's
/// shortest round-trip form, so the file holds the equivalent exactly.
pub fn matpower_text(
    ps: &PositiveSequence,
    name: &str,
    notes: &[String],
    taps: TapColumn,
) -> String {
    let mut t = String::new();
    let w = &mut t;
    let _ = writeln!(w, "function mpc = {name}");
    let _ = writeln!(
        w,
        "%{}  Balanced single-phase (positive-sequence) equivalent of the three-phase feeder {}.",
        name.to_uppercase(),
        ps.name
    );
    for n in notes {
        let _ = writeln!(w, "%   {n}");
    }
    let _ = writeln!(w, "%");
    let _ = writeln!(
        w,
        "%   Buses, numbered in the three-phase network's tree order (the source first):"
    );
    for (k, b) in ps.buses.iter().enumerate() {
        let _ = writeln!(w, "%   bus {} = OpenDSS bus {}", k + 1, b.name);
    }
    if !ps.stubs.is_empty() {
        let _ = writeln!(
            w,
            "%   Left out, as open-point stubs (a switch to a bus with nothing on it): {}",
            ps.stubs.join(", ")
        );
    }
    let off: Vec<&SequenceBranch> = ps
        .branches
        .iter()
        .filter(|b| b.ratio != 1.0 || b.shift_deg.abs() > 1e-9)
        .collect();
    if !off.is_empty() {
        let _ = writeln!(w, "%");
        let _ = writeln!(
            w,
            "%   Turns ratios (TAP at the parent end; a regulator's tap t is TAP = 1/t):"
        );
        for b in off {
            let written = match taps {
                TapColumn::Ratio => "written",
                TapColumn::Nominal => "written as 1 (gridpoll's reader takes nominal ratios only)",
            };
            let _ = writeln!(
                w,
                "%   branch {}-{} ({}): TAP {} (t = {}), {written}; phase shift {:.6} deg dropped",
                b.from + 1,
                b.to + 1,
                b.elements.join(" "),
                b.ratio,
                1.0 / b.ratio,
                b.shift_deg
            );
        }
    }
    let _ = writeln!(w);
    let _ = writeln!(w, "%% MATPOWER Case Format : Version 2");
    let _ = writeln!(w, "mpc.version = '2';");
    let _ = writeln!(w);
    let _ = writeln!(w, "%% system MVA base");
    let _ = writeln!(w, "mpc.baseMVA = {};", ps.base_mva);
    let _ = writeln!(w);
    let _ = writeln!(w, "%% bus data");
    let _ = writeln!(
        w,
        "%\tbus_i\ttype\tPd\tQd\tGs\tBs\tarea\tVm\tVa\tbaseKV\tzone\tVmax\tVmin"
    );
    let _ = writeln!(w, "mpc.bus = [");
    for (k, b) in ps.buses.iter().enumerate() {
        let kind = if b.parent.is_none() { 3 } else { 1 };
        let vm = if b.parent.is_none() { ps.slack_pu } else { 1.0 };
        let _ = writeln!(
            w,
            "\t{}\t{kind}\t{}\t{}\t{}\t{}\t1\t{vm}\t0\t{}\t1\t1.1\t0.9;",
            k + 1,
            b.p_mw,
            b.q_mvar,
            b.gs_mw,
            b.bs_mvar,
            b.kv_base
        );
    }
    let _ = writeln!(w, "];");
    let _ = writeln!(w);
    let _ = writeln!(w, "%% generator data");
    let _ = writeln!(
        w,
        "%\tbus\tPg\tQg\tQmax\tQmin\tVg\tmBase\tstatus\tPmax\tPmin"
    );
    let _ = writeln!(w, "mpc.gen = [");
    let slack = ps
        .buses
        .iter()
        .position(|b| b.parent.is_none())
        .unwrap_or(0);
    let _ = writeln!(
        w,
        "\t{}\t0\t0\t{big}\t-{big}\t{}\t{}\t1\t{big}\t0;",
        slack + 1,
        ps.slack_pu,
        ps.base_mva,
        big = 10.0 * ps.base_mva
    );
    let _ = writeln!(w, "];");
    let _ = writeln!(w);
    let _ = writeln!(w, "%% branch data");
    let _ = writeln!(
        w,
        "%\tfbus\ttbus\tr\tx\tb\trateA\trateB\trateC\tratio\tangle\tstatus\tangmin\tangmax"
    );
    let _ = writeln!(w, "mpc.branch = [");
    for b in &ps.branches {
        let ratio = match taps {
            TapColumn::Ratio => b.ratio,
            TapColumn::Nominal => 0.0,
        };
        let _ = writeln!(
            w,
            "\t{}\t{}\t{}\t{}\t{}\t0\t0\t0\t{ratio}\t0\t1\t-360\t360;",
            b.from + 1,
            b.to + 1,
            b.r,
            b.x,
            b.b
        );
    }
    let _ = writeln!(w, "];");
    t
}
