//! Argument decoding shared by the Fortran-ABI entry points.
//!
//! Every routine here is called the Fortran way (`blas-sys`/`lapack-sys`):
//! all arguments arrive as raw pointers and the callee trusts the caller for
//! sizes.  This file is the one audited place where those pointers become Rust
//! values and bounded slices, and where panics are stopped before they can
//! unwind into a foreign frame (which would abort the process).

use std::ffi::{c_char, c_int};
use std::io::Write;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// `info` stored when a Rust panic was caught inside a LAPACK routine.
///
/// LAPACK gives negative values the meaning "argument −i was illegal" and
/// positive values routine-specific numerical meanings; `i32::MIN` collides
/// with neither, so a caller can tell "bug in this module" apart.
pub const INTERNAL_ERROR: i32 = i32::MIN;

/// LAPACK's `LSAME`: option characters are case-insensitive.
///
/// # Safety
/// `p` must be null or point to a readable `c_char`.
pub(super) unsafe fn read_char(p: *const c_char) -> Option<u8> {
    // SAFETY: non-null pointers are readable by the caller's contract.
    (!p.is_null()).then(|| unsafe { *p as u8 }.to_ascii_uppercase())
}

/// # Safety
/// `p` must be null or point to a readable `c_int`.
pub(super) unsafe fn read_int(p: *const c_int) -> Option<i32> {
    // SAFETY: as for `read_char`; `is_aligned` rules out a torn read.
    (!p.is_null() && p.is_aligned()).then(|| unsafe { *p })
}

/// # Safety
/// `p` must be null or point to a readable `f64`.
pub(super) unsafe fn read_f64(p: *const f64) -> Option<f64> {
    // SAFETY: as for `read_int`.
    (!p.is_null() && p.is_aligned()).then(|| unsafe { *p })
}

/// Number of elements a column-major `rows × cols` matrix with leading
/// dimension `ld` spans; `None` only if that count overflows `usize`.
pub(super) fn span(rows: usize, cols: usize, ld: usize) -> Option<usize> {
    if rows == 0 || cols == 0 {
        return Some(0);
    }
    (cols - 1).checked_mul(ld)?.checked_add(rows)
}

/// Borrows `len` elements at `p`.  Zero-length requests never touch `p`,
/// because Fortran callers may pass null or dangling pointers for empty
/// arrays, which `slice::from_raw_parts` does not accept.
///
/// # Safety
/// If `len > 0` and `p` is non-null and aligned, `p` must be valid for
/// reads of `len` elements for `'a`, with no concurrent writer.
pub(super) unsafe fn slice<'a, T>(p: *const T, len: usize) -> Option<&'a [T]> {
    if len == 0 {
        Some(&[])
    } else if p.is_null() || !p.is_aligned() {
        None
    } else {
        // SAFETY: forwarded to the caller (see above).
        Some(unsafe { std::slice::from_raw_parts(p, len) })
    }
}

/// Mutable counterpart of [`slice`].
///
/// # Safety
/// As for [`slice`], plus the region must not be aliased for `'a`.
pub(super) unsafe fn slice_mut<'a, T>(p: *mut T, len: usize) -> Option<&'a mut [T]> {
    if len == 0 {
        Some(&mut [])
    } else if p.is_null() || !p.is_aligned() {
        None
    } else {
        // SAFETY: forwarded to the caller (see above).
        Some(unsafe { std::slice::from_raw_parts_mut(p, len) })
    }
}

/// Converts a dimension already checked to be non-negative.
pub(super) fn to_usize(v: i32) -> usize {
    usize::try_from(v).unwrap_or(0)
}

/// Writes a workspace size into `work[0]` the way LAPACK does (as a float).
///
/// # Safety
/// `work` must be null or valid for writing one `f64`.
pub(super) unsafe fn store_work_size(work: *mut f64, size: i64) {
    // SAFETY: forwarded to the caller.
    if let Some(w) = unsafe { slice_mut(work, 1) } {
        w[0] = size as f64;
    }
}

/// Runs a LAPACK body and stores its status in `*info`: `Ok` is 0, `Err`
/// carries LAPACK's code, and a caught panic becomes [`INTERNAL_ERROR`].
///
/// # Safety
/// `info` must be null or valid for writing one `c_int`.
pub(super) unsafe fn lapack_guard(info: *mut c_int, body: impl FnOnce() -> Result<(), i32>) {
    let code = match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => 0,
        Ok(Err(code)) => code,
        Err(_) => INTERNAL_ERROR,
    };
    // SAFETY: forwarded to the caller; without an `info` there is nowhere to report.
    if let Some(out) = unsafe { slice_mut(info, 1) } {
        out[0] = code;
    }
}

/// Runs a BLAS body.  BLAS has no status argument, so an illegal argument is
/// reported the way reference BLAS/OpenBLAS `XERBLA` does (a line on stderr)
/// and the call returns without touching its output; we do not stop the
/// process as reference XERBLA would.
pub(super) fn blas_guard(name: &str, body: impl FnOnce() -> Result<(), i32>) {
    let message = match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => return,
        Ok(Err(arg)) => {
            format!(" ** On entry to {name:<6} parameter number {arg:2} had an illegal value")
        }
        Err(_) => format!(" ** {name}: internal error (panic caught), output undefined"),
    };
    // A failed write to stderr must not become a panic across the FFI boundary.
    let _ = writeln!(std::io::stderr(), "{message}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn span_counts_touched_elements() {
        assert_eq!(span(0, 5, 3), Some(0));
        assert_eq!(span(3, 0, 3), Some(0));
        assert_eq!(span(3, 4, 5), Some(18)); // 3 full columns of 5, then 3
        assert_eq!(span(1, 2, usize::MAX), None);
    }

    #[test]
    fn scalar_readers_handle_case_and_null() {
        let (c, i, x) = (b'u' as c_char, 7, 2.5);
        // SAFETY: valid or null pointers only.
        unsafe {
            assert_eq!(read_char(&c), Some(b'U'));
            assert_eq!(read_char(std::ptr::null()), None);
            assert_eq!(read_int(&i), Some(7));
            assert_eq!(read_int(std::ptr::null()), None);
            assert_eq!(read_f64(&x), Some(2.5));
            assert!(slice::<f64>(std::ptr::null(), 0).is_some_and(|s| s.is_empty()));
            assert!(slice::<f64>(std::ptr::null(), 3).is_none());
        }
    }

    #[test]
    fn panics_become_status_codes_not_unwinds() {
        let mut info = 0;
        // SAFETY: `info` is a valid c_int.
        unsafe { lapack_guard(&mut info, || panic!("deliberate test panic")) };
        assert_eq!(info, INTERNAL_ERROR);
        // SAFETY: a null `info` is accepted (nothing to report into).
        unsafe { lapack_guard(std::ptr::null_mut(), || Err(-3)) };
        blas_guard("DTEST", || panic!("deliberate test panic"));
    }

    #[test]
    fn null_arrays_are_illegal_arguments() {
        let (u, n, lda) = (b'L' as c_char, 2, 2);
        let mut info = 0;
        // SAFETY: the null A is detected before any dereference.
        unsafe { super::super::dpotrf_(&u, &n, std::ptr::null_mut(), &lda, &mut info) };
        assert_eq!(info, -3);
        // A null dimension pointer is reported as that argument.
        // SAFETY: as above.
        unsafe {
            super::super::dpotrf_(&u, std::ptr::null(), std::ptr::null_mut(), &lda, &mut info)
        };
        assert_eq!(info, -2);
    }
}
