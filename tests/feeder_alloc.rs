//! The AC power flow the closed loop will solve every slot allocates
//! nothing per solve (warm or cold, converged or not), counted by a wrapping
//! global allocator; counts are per thread, so parallel tests do not disturb
//! them.

mod common;

use gridpoll::feeder::{feeder_from_case, read_case, AcPowerFlow};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn bump() {
    // try_with: the allocator may run while a thread's locals are torn down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every call is forwarded unchanged to the system allocator; the
// counter is a const-initialised thread local, which itself never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn counted<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = ALLOCATIONS.with(Cell::get);
    let r = f();
    (r, ALLOCATIONS.with(Cell::get) - before)
}

#[test]
fn ac_power_flow_solves_allocate_nothing() {
    let case = read_case(&common::root().join("scenarios/data/matpower/case141.m")).unwrap();
    let (f, _) = feeder_from_case(&case).unwrap();
    let mut pf = AcPowerFlow::new(&f);
    let p2: Vec<f64> = f.p_load_pu.iter().map(|p| p * 1.02).collect();
    let q2: Vec<f64> = f.q_load_pu.iter().map(|q| q * 1.02).collect();
    let huge: Vec<f64> = f.p_load_pu.iter().map(|p| p * 50.0).collect();
    let mut mags = vec![0.0; f.n_buses()];
    let (reports, allocs) = counted(|| {
        let cold = pf.solve(&f.p_load_pu, &f.q_load_pu);
        let warm = pf.solve(&p2, &q2);
        pf.magnitudes_into(&mut mags);
        pf.flat_start();
        let failed = pf.solve(&huge, &q2);
        (cold, warm, failed)
    });
    assert!(reports.0.converged && reports.1.converged && !reports.2.converged);
    assert!(reports.0.sweeps > 0 && reports.1.sweeps > 0 && reports.2.sweeps > 0);
    assert_eq!(allocs, 0, "allocations in three solves");
    assert!(mags.iter().all(|v| *v > 0.9 && *v <= 1.0));
}
