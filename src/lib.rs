//! gridpoll: sensor scheduling for voltage regulation, after Mao & Li
//! ("Nobody But You: Sensor Selection for Voltage Regulation in Smart Grid").
//!
//! The loop in five lines:
//! 1. [`scenario`] reads a TOML file into a validated [`model::Model`];
//! 2. [`problem::Problem`] adds the channel (sensors per slot, availability) and the objective;
//! 3. a [`schedule::Scheduler`] picks the sensors of every slot from covariances alone (Eq. trace);
//! 4. [`simulate`] runs the closed loop — Kalman filter ([`kalman`]) + LQR ([`lqr`]) — in Monte Carlo;
//! 5. [`report`] (tables, JSON, CSV) and [`record`] (Rerun) show the result.

pub mod cli;
pub mod events;
pub mod expected;
pub mod experiment;
pub mod feeder;
pub mod interrupt;
pub mod kalman;
pub mod lqr;
pub mod model;
pub mod output;
pub mod plot;
pub mod problem;
pub mod record;
pub mod relax;
pub mod report;
pub mod reproduce;
pub mod scenario;
pub mod schedule;
pub mod simulate;
pub mod stats;
pub mod study;
pub mod sweep;
pub mod truth;
