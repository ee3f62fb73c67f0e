//! Heap allocations inside the per-slot loops, counted by a wrapping global
//! allocator: the covariance step of every search (trace and lqg objectives),
//! the filter + controller loop of a Monte Carlo episode, and the sliding
//! window's slides. Counts are per thread, so the test harness running other
//! tests in parallel does not disturb them.

mod common;

use common::{paper, random_model, random_problem};
use gridpoll::model::kalman::CovWorkspace;
use gridpoll::model::lqr;
use gridpoll::model::problem::Problem;
use gridpoll::model::Objective;
use gridpoll::schedule::sliding_window::SlidingWindow;
use gridpoll::schedule::Scheduler;
use gridpoll::sim::closed_loop::{ClosedLoop, FilterPlan};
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

/// Runs `f` and returns its result with the allocations it made on this thread.
fn counted<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = ALLOCATIONS.with(Cell::get);
    let r = f();
    (r, ALLOCATIONS.with(Cell::get) - before)
}

#[test]
fn the_counter_sees_allocations() {
    // Otherwise every zero below would prove nothing.
    let (v, n) = counted(|| vec![1.0f64; 7]);
    assert_eq!(v.len(), 7);
    assert!(n >= 1);
}

/// Steps `problem` over its horizon polling sensors round robin, with
/// preallocated buffers; returns the allocations of the loop alone.
fn horizon_allocations(problem: &Problem) -> (f64, u64) {
    let mut ws = CovWorkspace::new(problem.n());
    let mut p = problem.initial_state();
    let mut out = vec![0.0; p.len()];
    let sels: Vec<Vec<usize>> = (0..problem.horizon())
        .map(|k| problem.choices(k)[k % problem.choices(k).len()].clone())
        .collect();
    counted(|| {
        let mut total = 0.0;
        for (k, sel) in sels.iter().enumerate() {
            total += problem.step(&mut ws, k, &p, sel, &mut out);
            std::mem::swap(&mut p, &mut out);
        }
        total
    })
}

#[test]
fn problem_step_allocates_nothing_for_trace_and_lqg_objectives() {
    let s = paper();
    let trace = s.problem().unwrap();
    let (cost, allocs) = horizon_allocations(&trace);
    assert!(cost > 0.0);
    assert_eq!(allocs, 0, "trace objective, paper");
    // Multi-row sensors with coupled noise, trace objective.
    let (_, allocs) = horizon_allocations(&random_problem(4, 4, 3, 20));
    assert_eq!(allocs, 0, "trace objective, 2-row sensors");
    // The lqg objective carries [P, P̃] and a gain per row.
    let model = random_model(5, 3, 3, 20);
    let l = lqr::finite_horizon(&model.a, &model.b, &model.d, &model.e, 20).unwrap();
    let g = lqr::lqg_weights(&model, &l);
    let lqg = Problem::new(model, Objective::Lqg(g), 1, vec![0, 1, 2], None).unwrap();
    assert_eq!(lqg.state_len(), 18);
    let (cost, allocs) = horizon_allocations(&lqg);
    assert!(cost.is_finite());
    assert_eq!(allocs, 0, "lqg objective");
}

#[test]
fn monte_carlo_episodes_allocate_nothing() {
    // The per-slot loop of the filter and controller, for the fixed-size
    // (paper, n = m = 3) and the run-time dimension kernels (n = 8, m = 2).
    let s = paper();
    let mut cases = vec![(s.problem().unwrap(), s.lqr().unwrap())];
    let model = random_model(9, 8, 3, 15);
    let l = lqr::finite_horizon(&model.a, &model.b, &model.d, &model.e, 15).unwrap();
    cases.push((
        Problem::new(model, Objective::Trace, 1, vec![0, 1, 2], None).unwrap(),
        l,
    ));
    for (problem, l) in &cases {
        let slots: Vec<Vec<usize>> = (0..problem.horizon()).map(|k| vec![k % 3]).collect();
        let plan = FilterPlan::new(problem, &slots);
        let cl = ClosedLoop::new(problem, l, &plan);
        let mut ws = cl.workspace();
        let (costs, allocs) = counted(|| {
            let mut sum = 0.0;
            for run in 0..200 {
                sum += cl.cost(&mut ws, 3, run);
            }
            sum
        });
        assert!(costs.is_finite() && costs > 0.0);
        assert_eq!(allocs, 0, "n = {}", problem.n());
        // And the kernel is the one monte_carlo uses: same cost as its run 0.
        let cfg = gridpoll::sim::closed_loop::SimConfig {
            runs: 2,
            seed: 3,
            keep_example: false,
            keep_bands: false,
        };
        let mc = gridpoll::sim::closed_loop::monte_carlo(problem, l, &slots, &cfg);
        assert_eq!(mc.costs[0].to_bits(), cl.cost(&mut ws, 3, 0).to_bits());
    }
}

#[test]
fn sliding_window_slides_allocate_nothing_per_node() {
    // A schedule run allocates its tree once, then per slide only the
    // committed selection it returns: the count is a few per slot plus a few
    // per level, the same for both windows, whatever the nodes evaluated.
    let problem = paper().problem().unwrap();
    let horizon = problem.horizon() as u64;
    let mut seen = Vec::new();
    for d in [4usize, 7] {
        for sched in [
            SlidingWindow::new(d, u64::MAX).unwrap(),
            SlidingWindow::new(d, u64::MAX).unwrap().plain(),
        ] {
            let (s, allocs) = counted(|| sched.schedule(&problem).unwrap());
            let evals = s.info["covariance_evaluations"].as_u64().unwrap();
            let per_node = allocs as f64 / evals as f64;
            println!("d = {d}: {allocs} allocations for {evals} nodes ({per_node:.2e} per node)");
            assert!(
                allocs <= 2 * horizon + 4 * d as u64 + 40,
                "d = {d}: {allocs} allocations for {evals} nodes"
            );
            seen.push((d, allocs, evals));
        }
    }
    // The d = 7 search evaluates ~30× the nodes of d = 4 but allocates
    // only its extra levels more.
    let (a4, a7) = (seen[1].1, seen[3].1);
    assert!(seen[3].2 > 20 * seen[1].2);
    assert!(a7 <= a4 + 4 * 3, "{a4} vs {a7}");
}
