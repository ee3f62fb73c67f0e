//! The heap a Monte Carlo with bands needs does not grow with the number of
//! runs beyond the cost of each run (8 bytes): a counting global allocator
//! records the peak of live heap bytes. Its own binary with a single test, so
//! nothing else allocates while it measures. (Wall-clock memory of the CLI,
//! `/usr/bin/time -v`, is measured for the README, not asserted.)

mod common;

use gridpoll::schedule::{self, SchedulerOptions};
use gridpoll::sim::closed_loop::{self, SimConfig, BAND_RUNS};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Peak;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn grow(bytes: usize) {
    let now = LIVE.fetch_add(bytes, Ordering::SeqCst) + bytes;
    PEAK.fetch_max(now, Ordering::SeqCst);
}

// SAFETY: every call is forwarded unchanged to the system allocator; the
// counters are atomics, which never allocate.
unsafe impl GlobalAlloc for Peak {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grow(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        grow(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        grow(new_size);
        LIVE.fetch_sub(layout.size(), Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::SeqCst);
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Peak = Peak;

#[test]
fn peak_heap_grows_by_the_costs_only() {
    let s = common::paper();
    let problem = s.problem().unwrap();
    let lqr = s.lqr().unwrap();
    let slots = schedule::from_name("greedy", &SchedulerOptions::default())
        .unwrap()
        .schedule(&problem)
        .unwrap()
        .slots;
    let peak_of = |runs: usize| {
        let cfg = SimConfig {
            runs,
            seed: 3,
            keep_example: true,
            keep_bands: true,
        };
        let base = LIVE.load(Ordering::SeqCst);
        PEAK.store(base, Ordering::SeqCst);
        let r = closed_loop::monte_carlo(&problem, &lqr, &slots, &cfg);
        assert_eq!(r.bands.as_ref().unwrap().runs, BAND_RUNS);
        let peak = PEAK.load(Ordering::SeqCst) - base;
        drop(r);
        peak
    };
    peak_of(BAND_RUNS); // warm up the thread pool and lazy statics
    let (small, large) = (2 * BAND_RUNS, 8 * BAND_RUNS);
    let (p_small, p_large) = (peak_of(small), peak_of(large));
    let per_run = (p_large as f64 - p_small as f64) / (large - small) as f64;
    // 8 bytes of cost per run; keeping every episode (K = 40, n = 3) would
    // add about 3 kB per run.
    assert!(
        per_run < 16.0,
        "peak heap {p_small} B at {small} runs, {p_large} B at {large}: {per_run:.1} B per run"
    );
}
