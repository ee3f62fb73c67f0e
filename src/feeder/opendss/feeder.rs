//! A script read, imported and solved at its nominal loads: what
//! `gridpoll feeder --opendss` and `gridpoll check` report, and
//! [`PhasedInfo`], what a scenario keeps of it beside its model.

use super::{network, read_script, DssCircuit, DssError, Imported};
use crate::feeder::phased::{Operating, PfOutcome, PfSettings, Totals, C};
use std::path::Path;

/// A three-phase feeder and its nominal power flow.
#[derive(Debug, Clone)]
pub struct ThreePhaseFeeder {
    pub circuit: DssCircuit,
    pub imported: Imported,
    /// Node voltages of the nominal power flow (V).
    pub voltages: Vec<C>,
    pub outcome: PfOutcome,
    pub totals: Totals,
}

impl ThreePhaseFeeder {
    /// Solves an imported circuit at its nominal loads.
    pub fn solve(circuit: DssCircuit, imported: Imported) -> Result<ThreePhaseFeeder, DssError> {
        let op = Operating::default();
        let mut v = Vec::new();
        let outcome = imported
            .network
            .solve(&op, &mut v, &PfSettings::default())
            .map_err(|e| DssError {
                file: circuit.files.first().cloned().unwrap_or_default(),
                line: 1,
                message: format!("power flow: {e}"),
            })?;
        let totals = imported.network.totals(&op, &v);
        Ok(ThreePhaseFeeder {
            circuit,
            imported,
            voltages: v,
            outcome,
            totals,
        })
    }
}

impl ThreePhaseFeeder {
    /// Each network bus's position as the script's `BusCoords` give it (a
    /// bus named twice: the later), `None` where they leave it out.
    pub fn bus_xy(&self) -> Vec<Option<[f64; 2]>> {
        let given: std::collections::HashMap<&str, [f64; 2]> = self
            .circuit
            .bus_coords
            .iter()
            .map(|c| (c.bus.as_str(), c.xy))
            .collect();
        self.imported
            .network
            .buses
            .iter()
            .map(|b| given.get(b.name.to_ascii_lowercase().as_str()).copied())
            .collect()
    }
}

/// What a scenario on a three-phase feeder keeps of its network beside the
/// model: the solved feeder, the model's choices and states, the DERs'
/// limits and the voltage the controller regulates toward.
#[derive(Debug, Clone)]
pub struct PhasedInfo {
    /// The script, as resolved from the scenario.
    pub path: std::path::PathBuf,
    pub feeder: ThreePhaseFeeder,
    pub spec: crate::feeder::phased::PhasedSpec,
    /// Node of every state and its label (`bus.phase`), state order.
    pub state_nodes: Vec<usize>,
    pub labels: Vec<String>,
    /// `|V|` of every state at the nominal loads, p.u.
    pub v_op: Vec<f64>,
    /// Reactive capability `(q_min, q_max)` of every DER, MVAr of
    /// injection, input order.
    pub der_q_limits_mvar: Vec<(f64, f64)>,
    /// Whether the DER nodes came from the default rule.
    pub default_ders: bool,
    pub v_ref: crate::feeder::VoltageTarget,
    /// Hours per slot for the reactive energy (a day's own, with one).
    pub slot_hours: f64,
    /// The scenario's day (`[feeder] profile`), if it has one, and its
    /// known offset per slot and state (p.u., `slots × states`).
    pub day: Option<crate::feeder::phased::PhasedDay>,
    pub day_offsets_pu: Vec<Vec<f64>>,
}

impl PhasedInfo {
    /// The network.
    pub fn network(&self) -> &crate::feeder::phased::PhasedNetwork {
        &self.feeder.imported.network
    }

    /// Label of every DER's node, input order.
    pub fn der_labels(&self) -> Vec<String> {
        let net = self.network();
        self.spec.der_nodes.iter().map(|&k| net.label(k)).collect()
    }
}

/// Reads, imports and solves the script at `path`.
pub fn load_feeder(path: &Path) -> Result<ThreePhaseFeeder, DssError> {
    let circuit = read_script(path)?;
    let imported = network(&circuit)?;
    ThreePhaseFeeder::solve(circuit, imported)
}

/// The scenario `gridpoll feeder --opendss --out` writes: its name,
/// horizon and a `[feeder]` naming the script (relative to the scenario).
pub fn scenario_toml(name: &str, script: &str, horizon: usize) -> String {
    let q = |s: &str| serde_json::Value::from(s).to_string();
    format!(
        "# A three-phase feeder read from an OpenDSS script (gridpoll feeder --opendss).\n\
         # The model is the unbalanced power flow's linearisation at the nominal loads: one\n\
         # state per node off the source bus, the load walk per load element. Defaults:\n\
         # DERs on every phase of the six largest loads (der_nodes = [\"675.1\", \"692\"] names\n\
         # nodes or buses), meters at the laterals' ends ([[feeder.meters]] buses = [...]).\n\
         name = {}\n\
         description = {}\n\
         horizon = {horizon}\n\
         \n\
         [feeder]\n\
         opendss = {}\n",
        q(name),
        q(&format!("three-phase feeder {name} from {script}")),
        q(script)
    )
}
