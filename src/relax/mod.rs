//! The relaxed convex schedule: the whole-horizon schedule relaxed to a
//! convex problem whose optimum is a certified lower bound on every
//! schedule's cost, and the tools that turn its weights into a sequence.
//!
//! - [`spec`]: the shared types — what is relaxed, the settings, the result;
//! - [`solvers`]: the backends behind one [`solvers::solve`], one file each —
//!   [`solvers::sdp`] (the SDP in Clarabel's conic form, with the formulation
//!   and the lower-bound proof) and [`solvers::first_order`] (the same
//!   relaxation minimised over the weights alone, for large `n`);
//! - [`certify`]: a safe lower bound from a solver's dual;
//! - [`tail`]: the relaxation of a tail of the horizon, for the branch and
//!   bound's node bounds;
//! - [`rounding`] and [`polish`]: relaxed weights to a sequence, and exact-cost
//!   local search on it;
//! - [`svec`]: Clarabel's packed-triangle convention;
//! - [`lapack`]: the pure-Rust BLAS/LAPACK symbols Clarabel's PSD cone calls.
//!
//! The schedulers that combine these live in the schedule stage
//! (`relaxed`, and `optimal` for the bounds); nothing here names them.

pub mod certify;
mod error;
pub mod lapack;
pub mod polish;
pub mod rounding;
pub mod solvers;
pub mod spec;
pub mod svec;
pub mod tail;

pub use error::RelaxError;
