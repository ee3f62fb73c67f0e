//! A feeder scenario's network as the recording draws it: the mapping from
//! [`FeederInfo`] (bus numbers, tree, DER and meter buses) to the recorder's
//! plain [`FeederLayout`] (bus indices), kept here so that the recorder
//! depends on no feeder type; and the plant's reading of the states as bus
//! voltages ([`VoltageBand`]).

use super::{FeederLayout, VoltageBand};
use crate::feeder::opendss::PhasedInfo;
use crate::feeder::FeederInfo;
use crate::sim::truth::Plant;

impl FeederInfo {
    /// The layout of the recording's Feeder tab. Bus index 0 is the slack
    /// (no state); the state of the bus at index `b ≥ 1` is `b − 1`, as in
    /// the model (states in bus order after the slack).
    pub fn recording_layout(&self) -> FeederLayout {
        let f = &self.feeder;
        let index = |bus: usize| {
            f.bus_ids
                .iter()
                .position(|&b| b == bus)
                .expect("DER and meter buses were resolved against the feeder when it was imported")
        };
        FeederLayout {
            bus_names: f.bus_ids.iter().map(|b| b.to_string()).collect(),
            parent: f.parent.clone(),
            state_of_bus: (0..f.bus_ids.len()).map(|b| b.checked_sub(1)).collect(),
            der_buses: self.der_buses().iter().map(|&b| index(b)).collect(),
            meter_buses: self.meter_buses().into_iter().map(index).collect(),
            state_unit: format!("{} p.u.", self.spec.voltage_unit_pu),
            band: None,
            positions: None,
        }
    }
}

impl PhasedInfo {
    /// The layout of a three-phase feeder's Feeder tab: one vertex per
    /// node (`bus.phase`), so every phase is drawn and coloured apart, a
    /// node hanging from the same phase of its bus's parent (or the
    /// parent's first phase where that phase is absent: a delta winding's
    /// other side), and one vertex for the source bus as the root. Vertex
    /// `v ≥ 1` holds state `v − 1`.
    pub fn recording_layout(&self) -> FeederLayout {
        let net = self.network();
        let mut vertex = vec![0usize; net.nodes.len()];
        for (i, &k) in self.state_nodes.iter().enumerate() {
            vertex[k] = i + 1;
        }
        let parent_of = |k: usize| -> usize {
            let node = net.nodes[k];
            let Some(pb) = net.buses[node.bus].parent else {
                return 0;
            };
            if pb == net.source.bus {
                return 0;
            }
            let bus = &net.buses[pb];
            let at = bus
                .phases
                .iter()
                .position(|&p| p == node.phase)
                .unwrap_or(0);
            vertex[bus.first_node + at]
        };
        let mut bus_names = vec![net.buses[net.source.bus].name.clone()];
        bus_names.extend(self.labels.iter().cloned());
        let mut parent = vec![None];
        parent.extend(self.state_nodes.iter().map(|&k| Some(parent_of(k))));
        let mut state_of_bus = vec![None];
        state_of_bus.extend((0..self.state_nodes.len()).map(Some));
        FeederLayout {
            bus_names,
            parent,
            state_of_bus,
            der_buses: self.spec.der_nodes.iter().map(|&k| vertex[k]).collect(),
            meter_buses: self.spec.meters.iter().map(|m| vertex[m.0]).collect(),
            state_unit: format!("{} p.u.", self.spec.voltage_unit_pu),
            band: None,
            positions: self.coordinate_positions(),
        }
    }

    /// Where the Feeder tab draws each vertex of [`Self::recording_layout`]
    /// when the script gave bus coordinates (`BusCoords`) to the buses of at
    /// least half the vertices drawn (nodes, and the source bus): the file's x, y (y up, as OpenDSS plots them),
    /// scaled so the median branch is [`BRANCH_UNITS`] long, the phases of
    /// a bus side by side ([`PHASE_SPACING`] apart, phase 1 on the left) so
    /// every phase shows. A bus the file leaves out sits half a unit right
    /// of its parent (a regulator's far side, typically). `None`: the tree
    /// layout.
    fn coordinate_positions(&self) -> Option<Vec<[f32; 2]>> {
        let net = self.network();
        let mut xy = self.feeder.bus_xy();
        let drawn: Vec<usize> = std::iter::once(net.source.bus)
            .chain(self.state_nodes.iter().map(|&k| net.nodes[k].bus))
            .collect();
        let known = drawn.iter().filter(|&&b| xy[b].is_some()).count();
        if 2 * known < drawn.len() {
            return None;
        }
        // The scale, from the branches whose two ends the file places apart.
        let mut lengths: Vec<f64> = (0..net.buses.len())
            .filter_map(|b| {
                let (a, p) = (xy[b]?, xy[net.buses[b].parent?]?);
                let d = (a[0] - p[0]).hypot(a[1] - p[1]);
                (d > 0.0).then_some(d)
            })
            .collect();
        lengths.sort_by(f64::total_cmp);
        let scale = match lengths.get(lengths.len() / 2) {
            Some(&d) => f64::from(BRANCH_UNITS) / d,
            None => 1.0,
        };
        // Buses the file leaves out, from their parents (a parent before its
        // children after at most depth passes; the root, if missing, at the
        // centre of the others).
        if xy[net.source.bus].is_none() {
            let (sum, n) = xy.iter().flatten().fold(([0.0, 0.0], 0.0), |(s, n), p| {
                ([s[0] + p[0], s[1] + p[1]], n + 1.0)
            });
            xy[net.source.bus] = Some([sum[0] / n, sum[1] / n]);
        }
        let stub = 0.5 / scale;
        loop {
            let mut moved = false;
            for b in 0..net.buses.len() {
                if xy[b].is_none() {
                    if let Some(p) = net.buses[b].parent.and_then(|p| xy[p]) {
                        xy[b] = Some([p[0] + stub, p[1]]);
                        moved = true;
                    }
                }
            }
            if !moved {
                break;
            }
        }
        let bus_xy = |b: usize| xy[b].unwrap_or([0.0, 0.0]);
        let mut pos: Vec<[f64; 2]> = vec![bus_xy(net.source.bus)];
        for &k in &self.state_nodes {
            let node = net.nodes[k];
            let [x, y] = bus_xy(node.bus);
            let offset = (f64::from(node.phase) - 2.0) * f64::from(PHASE_SPACING) / scale;
            pos.push([x + offset, y]);
        }
        let min_x = pos.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
        let max_y = pos.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
        Some(
            pos.iter()
                .map(|p| {
                    [
                        ((p[0] - min_x) * scale) as f32,
                        ((max_y - p[1]) * scale) as f32,
                    ]
                })
                .collect(),
        )
    }
}

/// The median branch's length on a feeder drawn from its bus coordinates,
/// in the units the tree layout spaces buses by: room for three phases.
pub const BRANCH_UNITS: f32 = 3.0;

/// Distance between the phases of one bus on a feeder drawn from its bus
/// coordinates: the dots (radius 0.28) just apart.
pub const PHASE_SPACING: f32 = 0.65;

impl Plant {
    /// How the Feeder tab reads this plant's states as bus voltages and
    /// counts them against ANSI C84.1 Range A, as the utility counts do;
    /// the reactive energy needs a day's slot length. `None` without a feeder.
    pub fn voltage_band(&self) -> Option<VoltageBand> {
        (!self.v_zero.is_empty()).then(|| VoltageBand {
            v_op_pu: self.v_zero.clone(),
            unit_pu: self.voltage_unit_pu,
            range_pu: crate::sim::day::RANGE_A,
            step_mvarh: self.day.as_ref().map(|d| d.step_mvarh),
        })
    }
}
