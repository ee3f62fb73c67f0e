//! The simulation stage: what a schedule does in the closed loop.
//!
//! - [`closed_loop`]: seeded Monte Carlo of the paper's loop (Kalman filter +
//!   LQR on the estimate) with common random numbers;
//! - [`day`]: a day's known voltage offset as the model's known input (drift
//!   and LQR feedforward), and the utility counts over the day;
//! - [`expected`]: the exact expected cost of a fixed schedule by moment
//!   propagation;
//! - [`truth`]: what the plant is (the linear model, or the feeder's AC power
//!   flow) and the DER limits;
//! - [`stats`]: means, confidence intervals and paired gains;
//! - [`experiment`]: plan, evaluate, simulate and compare schedulers side by
//!   side, the one entry point the CLI, the studies and the tests share.

pub mod closed_loop;
pub mod day;
pub mod expected;
pub mod experiment;
pub mod stats;
pub mod truth;
