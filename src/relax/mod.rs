//! The relaxed convex schedule: an SDP relaxation of the whole-horizon
//! schedule solved with Clarabel, and the pure-Rust BLAS/LAPACK routines
//! Clarabel's PSD cone links against (`lapack/`).

pub mod lapack;
