//! The output stage: everything a user reads or opens after a run.
//!
//! - [`report`]: JSON objects, tables and CSV of the commands (keys documented
//!   in README), and the plant comparison ([`report::truth`]);
//! - [`plot`]: PNG figures, one file per figure family, fonts embedded;
//! - [`record`]: Rerun recordings and their ready layout;
//! - [`views`]: those inputs built from the simulation's results;
//! - [`atomic`]: output files written whole or not at all.

pub mod atomic;
pub mod plot;
pub mod record;
pub mod report;
pub mod views;
