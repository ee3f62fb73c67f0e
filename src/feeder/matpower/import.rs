//! A parsed MATPOWER [`Case`] turned into a radial [`Feeder`]: the reference
//! bus and its generator become the substation, the in-service branches the
//! tree, loads and shunts per unit on `baseMVA`.
//!
//! What the linear model cannot represent is refused with the file, the line
//! and what to do, never approximated: a second reference bus or an
//! in-service generator anywhere but the substation (the model has one
//! source), a meshed network (it is radial), a phase shifter or an
//! off-nominal tap (LinDistFlow assumes nominal ratios), negative or zero
//! impedances. What MATPOWER itself ignores is ignored and reported in
//! [`ImportNotes`]: isolated buses, out-of-service generators and branches
//! (open switches), PV buses without a generator (MATPOWER treats them as PQ).

use super::{BusType, Case};
use crate::feeder::network::{build_tree, BranchIn, BusIn, Feeder, Labels};
use crate::feeder::{FeederError, Result};

/// What the import did beyond the plain tables.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImportNotes {
    /// Branches with `BR_STATUS = 0` (open switches), not in the tree.
    pub open_switches: Vec<(usize, usize)>,
    /// Buses of type 4 (isolated), dropped as MATPOWER does.
    pub isolated_dropped: Vec<usize>,
    /// PV buses without an in-service generator, treated as PQ.
    pub pv_as_pq: Vec<usize>,
    /// Generators with `GEN_STATUS = 0`, ignored.
    pub inactive_gens: usize,
    /// Line of the slack bus's generator row (its `VG` is the slack voltage).
    pub slack_gen_line: usize,
}

/// The radial feeder of a MATPOWER case, or the first thing in it the model
/// cannot represent.
pub fn feeder_from_case(case: &Case) -> Result<(Feeder, ImportNotes)> {
    let file = case.file.as_str();
    let at = |line: usize, message: String| FeederError::Row {
        file: file.to_string(),
        line,
        message,
    };
    let mut notes = ImportNotes::default();

    // The substation: exactly one reference bus.
    let mut refs = case.buses.iter().filter(|b| b.kind == BusType::Ref);
    let Some(slack) = refs.next() else {
        let line = case.buses.first().map_or(1, |b| b.line);
        return Err(at(
            line,
            "mpc.bus has no reference bus (BUS_TYPE = 3); mark the substation bus with type 3"
                .into(),
        ));
    };
    if let Some(second) = refs.next() {
        return Err(at(
            second.line,
            format!(
                "bus {} is a second reference bus (BUS_TYPE = 3; bus {} at line {} is the \
                 first): gridpoll models one substation; make it a load bus (type 1)",
                second.number, slack.number, slack.line
            ),
        ));
    }

    // One source: the substation's generator.
    let mut slack_gen = None;
    for g in &case.gens {
        if !g.in_service {
            notes.inactive_gens += 1;
            continue;
        }
        if g.bus != slack.number || slack_gen.is_some() {
            return Err(at(
                g.line,
                format!(
                    "a second in-service generator (at bus {}): gridpoll models the substation \
                     (bus {}) as the only source; set its GEN_STATUS to 0, or enter its output \
                     as a negative load (PD, QD) at its bus",
                    g.bus, slack.number
                ),
            ));
        }
        slack_gen = Some(g);
    }
    let Some(gen) = slack_gen else {
        return Err(at(
            slack.line,
            format!(
                "no in-service generator at the reference bus {}: gridpoll takes the slack \
                 voltage from its VG; add a row to mpc.gen for bus {}",
                slack.number, slack.number
            ),
        ));
    };
    if !(gen.vg > 0.5 && gen.vg < 1.5) {
        return Err(at(
            gen.line,
            format!(
                "VG = {} of the substation generator is not a voltage set-point in p.u. \
                 (expected about 1)",
                gen.vg
            ),
        ));
    }
    notes.slack_gen_line = gen.line;

    let base = case.base_mva;
    let mut buses = Vec::with_capacity(case.buses.len());
    let mut isolated = Vec::new();
    for b in &case.buses {
        match b.kind {
            BusType::Isolated => {
                isolated.push(b);
                continue;
            }
            BusType::Pv => notes.pv_as_pq.push(b.number),
            _ => {}
        }
        buses.push(BusIn {
            number: b.number,
            p: b.pd / base,
            q: b.qd / base,
            g_shunt: b.gs / base,
            b_shunt: b.bs / base,
            line: b.line,
        });
    }
    notes.isolated_dropped = isolated.iter().map(|b| b.number).collect();

    let mut branches = Vec::with_capacity(case.branches.len());
    for br in &case.branches {
        if let Some(iso) = isolated
            .iter()
            .find(|b| br.in_service && (b.number == br.from || b.number == br.to))
        {
            return Err(at(
                br.line,
                format!(
                    "in-service branch {}-{} connects bus {}, which is isolated (BUS_TYPE = 4, \
                     line {}); set the branch's BR_STATUS to 0 or the bus's type to 1",
                    br.from, br.to, iso.number, iso.line
                ),
            ));
        }
        if !br.in_service {
            notes.open_switches.push((br.from, br.to));
            if isolated
                .iter()
                .any(|b| b.number == br.from || b.number == br.to)
            {
                continue;
            }
        } else {
            if br.r < 0.0 || br.x < 0.0 {
                return Err(at(
                    br.line,
                    format!(
                        "branch {}-{} has a negative impedance (r = {}, x = {}): series \
                         compensation is not modelled",
                        br.from, br.to, br.r, br.x
                    ),
                ));
            }
            if br.r == 0.0 && br.x == 0.0 {
                return Err(at(
                    br.line,
                    format!(
                        "branch {}-{} has zero impedance (a closed switch): gridpoll needs r or \
                         x > 0; merge its two buses",
                        br.from, br.to
                    ),
                ));
            }
            if br.angle != 0.0 {
                return Err(at(
                    br.line,
                    format!(
                        "branch {}-{} is a phase shifter (SHIFT = {}°), which is not \
                         modelled; set SHIFT to 0",
                        br.from, br.to, br.angle
                    ),
                ));
            }
            if br.ratio != 1.0 {
                return Err(at(
                    br.line,
                    format!(
                        "branch {}-{} has an off-nominal turns ratio (TAP = {}): the LinDistFlow \
                         sensitivities assume nominal ratios; set TAP to 0 or 1",
                        br.from, br.to, br.ratio
                    ),
                ));
            }
        }
        branches.push(BranchIn {
            from: br.from,
            to: br.to,
            r: br.r,
            x: br.x,
            b: br.b,
            ratio: br.ratio,
            in_service: br.in_service,
            line: br.line,
        });
    }
    let labels = Labels {
        bus_file: file,
        branch_file: file,
        bus_table: "mpc.bus",
        open_hint: "set BR_STATUS (column 11) to 0 on one branch of the loop, as the case's \
                    open switches have",
        csv: false,
    };
    let feeder = build_tree(
        &buses,
        &branches,
        slack.number,
        gen.vg,
        slack.base_kv,
        base,
        &labels,
    )?;
    Ok((feeder, notes))
}
