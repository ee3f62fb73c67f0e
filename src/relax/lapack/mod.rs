//! Pure-Rust BLAS/LAPACK routines for Clarabel's PSD cones.
//!
//! Clarabel's `sdp` feature calls BLAS/LAPACK through the `blas`/`lapack`
//! crates, which only declare Fortran symbols and expect some provider to
//! define them.  The project links no system BLAS/LAPACK by default, so this
//! module defines, with the Fortran ABI and the exact `blas-sys`/`lapack-sys`
//! signatures, the eight symbols that Clarabel's SDP code actually pulls in,
//! as shims: the files decode and check the Fortran arguments and hand the
//! arithmetic to a library — faer where it is as fast or faster at the
//! orders Clarabel calls (2n ≤ 24 for the automatic Clarabel range, 66 at
//! n = 33), nalgebra where faer is slower, by hand only where neither fits
//! (each file's doc gives the measurements, `examples/relax_scaling.rs
//! kernels`):
//!
//! | symbol    | file       | backing                                        |
//! |-----------|------------|------------------------------------------------|
//! | `dgemm_`  | `blas3.rs` | faer `matmul`                                  |
//! | `dsyrk_`  | `blas3.rs` | faer triangular `matmul` (one triangle of C)   |
//! | `dsyr2k_` | `blas3.rs` | faer triangular `matmul`, twice                |
//! | `dpotrf_` | `chol.rs`  | by hand (`dpotf2`): faer's writes the other    |
//! |           |            | triangle, which Clarabel relies on, and is     |
//! |           |            | slower                                         |
//! | `dpotrs_` | `chol.rs`  | faer triangular solves                         |
//! | `dsyevr_` | `eig.rs`   | nalgebra `SymmetricEigen` (faer's 2–4× slower) |
//! | `dgesdd_` | `svd.rs`   | nalgebra `SVD` (faer's slower); faer `svd` for |
//! |           |            | full factors, which nalgebra lacks             |
//! | `dgesvd_` | `svd.rs`   | as `dgesdd_`                                   |
//!
//! Clarabel spends a few per cent of a solve in them (about 50 000 `dgemm`
//! calls of order 13–20 in a 3 s solve at n = N = 10); the time is in its
//! sparse KKT factorisation.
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
    use std::ffi::{c_char, c_int};

    // The symbol Clarabel calls, declared as Clarabel's `blas` crate does and
    // resolved by the linker: this crate's shim by default, OpenBLAS under
    // the `openblas` feature.
    unsafe extern "C" {
        fn dgemm_(
            ta: *const c_char,
            tb: *const c_char,
            m: *const c_int,
            n: *const c_int,
            k: *const c_int,
            alpha: *const f64,
            a: *const f64,
            lda: *const c_int,
            b: *const f64,
            ldb: *const c_int,
            beta: *const f64,
            c: *mut f64,
            ldc: *const c_int,
        );
    }

    #[test]
    fn the_linked_dgemm_computes_in_every_configuration() {
        super::ensure_linked();
        // [[1, 2], [3, 4]] · [[5, 6], [7, 8]] = [[19, 22], [43, 50]], column-major.
        let (a, b) = ([1.0, 3.0, 2.0, 4.0], [5.0, 7.0, 6.0, 8.0]);
        let mut c = [f64::NAN; 4];
        let (n, one, zero, t) = (2, 1.0, 0.0, b'N' as c_char);
        // SAFETY: 2 × 2 column-major arrays with leading dimension 2.
        unsafe {
            dgemm_(
                &t,
                &t,
                &n,
                &n,
                &n,
                &one,
                a.as_ptr(),
                &n,
                b.as_ptr(),
                &n,
                &zero,
                c.as_mut_ptr(),
                &n,
            )
        };
        assert_eq!(c, [19.0, 43.0, 22.0, 50.0]);
    }
}
