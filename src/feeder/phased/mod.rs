//! The three-phase, phase-aware radial network and its unbalanced power
//! flow: the feeder stage's model of an unbalanced feeder, for the
//! OpenDSS reader today and for a closed-loop model on it later.
//!
//! **Nodes.** Every bus has the phases (1, 2, 3 = a, b, c) some element
//! connects to; a node is `bus.phase`, and the nodes of a bus are
//! contiguous, in phase order, the buses in breadth-first order from the
//! source. Ground (OpenDSS's node 0) is not a node: every voltage is to
//! ground.
//!
//! **Elements.** A branch joins two buses through its primitive admittance
//! matrix over its conductors (`I = Y_prim V`): a line is a π section of its
//! 3×3, 2×2 or 1×1 series impedance and shunt capacitance; a transformer or
//! regulator is the two-winding model of OpenDSS (leakage impedance per
//! phase between the windings' coil voltages, each coil on its tapped
//! turns, wye coils to the neutral, delta coils between phases — the
//! 30° shifts follow from the connections). A shunt (capacitor bank) is a
//! constant admittance at one bus. The source is a Thevenin equivalent:
//! three phase voltages behind a 3×3 impedance. A load is one or more
//! elements, each across one phase to ground (wye) or between two phases
//! (delta), drawing a voltage-dependent current (`load.rs`).
//!
//! **The network is radial.** The buses form a tree rooted at the source;
//! a loop or an island is refused on building. The admittance matrix `Y` of
//! branches, shunts, the source and the loads' nominal admittances is
//! factored once, bus block by bus block from the leaves up with no fill
//! (`factor.rs`).
//!
//! **The power flow** (`powerflow.rs`) is OpenDSS's fixed point: with the
//! loads' nominal admittances inside `Y`, each iteration injects the
//! difference between every load's actual current at the present voltages
//! and its nominal-admittance current, and solves `Y V = I`; it converges in
//! a few iterations for the IEEE feeders. A solve takes per-load
//! multipliers and per-node P/Q injections (generation positive) and starts
//! from the voltages it is given (the previous slot's, for a closed loop),
//! so a slot costs a handful of triangular solves.
//!
//! **The model** (`linearise.rs`, `model.rs`): the power flow's exact
//! first-order response at its operating point (a real `2n × 2n` Jacobian,
//! since constant-power currents depend on `V*`), and the closed-loop model
//! built on it — per-node voltage states, per-phase DERs and meters, the
//! load walk per load element.
//!
//! `papers/three-phase.md` derives the element models and compares the
//! IEEE feeders with the published results and with OpenDSS.

mod day;
mod elements;
mod factor;
mod linearise;
mod load;
mod model;
mod network;
mod powerflow;
mod sequence;

pub use day::PhasedDay;
pub use elements::{
    capacitor_yprim, invert as invert_matrix, line_yprim, source_thevenin, transformer_yprim,
    TransformerData, WindingData,
};
pub use linearise::Linearisation;
pub use load::{LoadElement, LoadModel};
pub use model::{
    default_der_nodes, leaf_nodes, resolve_nodes, PhasedModel, PhasedSensor, PhasedSpec,
    FLOATING_PU_PER_KVAR,
};
pub use network::{
    Branch, BranchKind, Builder, Bus, Conductor, Load, NetworkError, Node, PhasedNetwork, Shunt,
    Source,
};
pub use powerflow::{NodeVoltage, Operating, PfOutcome, PfSettings, PowerFlowError, Totals};
pub use sequence::{
    matpower_name, matpower_text, positive_sequence, PositiveSequence, SequenceBranch, SequenceBus,
    TapColumn,
};

/// Complex numbers of the three-phase model (volts, amperes, siemens, VA).
pub type C = nalgebra::Complex<f64>;
