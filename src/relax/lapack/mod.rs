//! Pure-Rust BLAS/LAPACK routines for Clarabel's PSD cones.
//!
//! Clarabel's `sdp` feature calls BLAS/LAPACK through the `blas`/`lapack`
//! crates, which only declare Fortran symbols and expect some provider to
//! define them.  The project links no system BLAS/LAPACK by default, so this
//! module defines, with the Fortran ABI and the exact `blas-sys`/`lapack-sys`
//! signatures, the eight symbols that Clarabel's SDP code actually pulls in:
//!
//! | symbol      | file        | backing                                   |
//! |-------------|-------------|-------------------------------------------|
//! | `dgemm_`    | `blas3.rs`  | nalgebra `gemm` (matrixmultiply kernels)  |
//! | `dsyrk_`    | `blas3.rs`  | blocked, triangle-only, on nalgebra `gemm`|
//! | `dsyr2k_`   | `blas3.rs`  | blocked, triangle-only, on nalgebra `gemm`|
//! | `dpotrf_`   | `chol.rs`   | hand-written unblocked Cholesky           |
//! | `dpotrs_`   | `chol.rs`   | hand-written triangular solves            |
//! | `dsyevr_`   | `eig.rs`    | nalgebra `SymmetricEigen`                 |
//! | `dgesdd_`   | `svd.rs`    | nalgebra `SVD` (+ orthonormal completion) |
//! | `dgesvd_`   | `svd.rs`    | nalgebra `SVD` (+ orthonormal completion) |
//!
//! Argument checking, `info` codes, workspace queries and the "not
//! referenced" rules follow reference BLAS/LAPACK; each file documents its
//! deviations.  Nothing here panics across the FFI boundary: pointer decoding
//! lives in `ffi.rs`, and every entry point runs under `catch_unwind`.
//!
//! Everything is compiled out under the `openblas` feature, where the system
//! OpenBLAS provides the same symbols; [`ensure_linked`] stays available (as
//! a no-op) so callers need no `cfg` of their own.

#[cfg(not(feature = "openblas"))]
mod blas3;
#[cfg(not(feature = "openblas"))]
mod chol;
#[cfg(not(feature = "openblas"))]
mod eig;
#[cfg(not(feature = "openblas"))]
mod ffi;
#[cfg(not(feature = "openblas"))]
mod svd;
#[cfg(all(test, not(feature = "openblas")))]
mod testkit;

#[cfg(not(feature = "openblas"))]
pub use blas3::{dgemm_, dsyr2k_, dsyrk_};
#[cfg(not(feature = "openblas"))]
pub use chol::{dpotrf_, dpotrs_};
#[cfg(not(feature = "openblas"))]
pub use eig::INFO_NO_CONVERGENCE as DSYEVR_INFO_NO_CONVERGENCE;
#[cfg(not(feature = "openblas"))]
pub use eig::{dsyevr_, INFO_NOT_FINITE as DSYEVR_INFO_NOT_FINITE};
#[cfg(not(feature = "openblas"))]
pub use ffi::INTERNAL_ERROR;
#[cfg(not(feature = "openblas"))]
pub use svd::{dgesdd_, dgesvd_};

/// Guarantees that the eight Fortran symbols are part of the final link.
///
/// Clarabel's rlib refers to `dgemm_` & co. but nothing in Rust's crate
/// graph tells the linker that this crate provides them.  rustc's synthetic
/// `symbols.o` does list every `#[no_mangle]` symbol of the crates on the
/// link line (so link order is not an issue, with GNU ld or lld) — but a
/// crate is on the link line only if the final binary or test references
/// it.  A test, bench or binary that uses Clarabel's SDP directly must
/// therefore call this; the relaxation code should too, before each
/// solve (it costs one `black_box`).  Under the `openblas` feature it does nothing.
#[inline(never)]
pub fn ensure_linked() {
    #[cfg(not(feature = "openblas"))]
    {
        let table: [*const (); 8] = [
            dgemm_ as *const (),
            dsyrk_ as *const (),
            dsyr2k_ as *const (),
            dpotrf_ as *const (),
            dpotrs_ as *const (),
            dsyevr_ as *const (),
            dgesdd_ as *const (),
            dgesvd_ as *const (),
        ];
        std::hint::black_box(table);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn ensure_linked_is_callable_in_every_configuration() {
        super::ensure_linked();
    }
}
