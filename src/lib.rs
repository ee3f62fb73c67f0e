//! gridpoll: sensor scheduling for voltage regulation, after Mao & Li
//! ("Nobody But You: Sensor Selection for Voltage Regulation in Smart Grid").
//!
//! The loop in five lines, one stage folder each:
//! 1. [`scenario`] reads a TOML file (and [`feeder`] a real network) into a validated [`model::Model`];
//! 2. [`model::problem::Problem`] adds the channel (sensors per slot, availability) and the objective;
//! 3. a [`schedule::Scheduler`] picks the sensors of every slot from covariances alone (Eq. trace),
//!    the relaxed and optimal ones with a certified lower bound from [`relax`];
//! 4. [`sim`] runs the closed loop — Kalman filter ([`model::kalman`]) + LQR ([`model::lqr`]) — in
//!    Monte Carlo on a linear or AC truth, and computes the exact expected cost;
//! 5. [`output`] shows the result (tables, JSON, CSV, PNG figures, Rerun recordings), and [`study`]
//!    composes experiments (scaling study, reproduction, sweeps); [`cli`] is the command line.
//!
//! Imports run one way, from the top of this list to the bottom:
//! `cli → study → output → sim → scenario → schedule → relax → model → feeder → util`.
//! A stage never names a stage above it.

pub mod cli;
pub mod feeder;
pub mod model;
pub mod output;
pub mod relax;
pub mod scenario;
pub mod schedule;
pub mod sim;
pub mod study;
pub mod util;
