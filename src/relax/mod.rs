//! The relaxed convex schedule: an SDP relaxation of the whole-horizon
//! schedule solved with Clarabel, and the pure-Rust BLAS/LAPACK routines
//! Clarabel's PSD cone links against (`lapack/`).

pub mod lapack;

// --- relaxed convex schedule (issue 3, branch `relax`) ---
//
// `sdp` builds and solves the relaxation (with Clarabel, or hands it to
// `first_order`, the same relaxation on the weights alone for large n), `certify` turns its dual into a
// safe lower bound, `svec` holds Clarabel's packed-triangle convention,
// `rounding` turns relaxed weights into a sequence and `polish` improves a
// sequence by exact-cost local search. The schedulers using them live in
// `crate::schedule::relaxed`.
pub mod certify;
mod error;
pub mod first_order;
pub mod polish;
pub mod rounding;
pub mod sdp;
pub mod svec;
pub mod tail;

pub use error::RelaxError;
// --- end relaxed convex schedule ---
