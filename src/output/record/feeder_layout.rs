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
        }
    }
}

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
