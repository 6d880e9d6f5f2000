//! No heap allocation inside a solve after set-up: a counting global allocator watches
//! converged solves and real-time iterations of both agents' OCPs.

#![allow(clippy::unwrap_used)]
#![allow(unsafe_code)] // a global allocator cannot be written without it

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use dmpc::mpc::{MultirotorOcp, PlatformOcp};
use solver::{AutoDiff, HessianMode, Settings, Solver, Status};

struct Counting;

thread_local! {
    /// Counting is on for this thread only: the test harness's own thread allocates
    /// while a test runs (it books the running tests), which is not the solver's doing.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<R>(f: impl FnOnce() -> R) -> (R, usize) {
    ALLOCATIONS.store(0, Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCATIONS.load(Ordering::SeqCst))
}

// One test function: the counter is global, and tests of one binary run in parallel.
#[test]
fn solves_do_not_allocate_after_set_up() {
    for hessian in [
        HessianMode::GaussNewton,
        HessianMode::Exact,
        HessianMode::Hybrid,
    ] {
        let ocp = MultirotorOcp::default();
        let bounds = ocp.bounds();
        let settings = Settings::default().with_hessian(hessian);
        let mut solver = Solver::new(
            AutoDiff::<_, { dmpc::mpc::multirotor::NZ }>::new(ocp).unwrap(),
            &bounds,
            settings,
        )
        .unwrap();
        let x0 = [0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
        let param = [0.4, -0.3, 1.18, 0.0, 1.0];
        let (status, n) = count(|| solver.solve(&x0, &param).unwrap().status);
        assert_eq!(status, Status::Converged);
        assert_eq!(n, 0, "converged solve ({hessian:?}) allocated {n} times");
        let x1 = [0.01, -0.01, 1.3, 0.1, -0.1, 0.0, 0.0, 0.0];
        let (_, n) = count(|| {
            for _ in 0..10 {
                solver.solve_rti(&x1, &param).unwrap();
            }
        });
        assert_eq!(n, 0, "RTI ({hessian:?}) allocated {n} times");
        let (_, n) = count(|| {
            solver
                .set_global_bounds(&[-1.0, -1.0, 1.0], &[1.0, 1.0, 1.2])
                .unwrap()
        });
        assert_eq!(n, 0, "updating the goal trust region allocated");
    }
    let ocp = PlatformOcp::default();
    let bounds = ocp.bounds();
    // The unicycle's heading carries no cost: Gauss-Newton converges only linearly here,
    // the exact Hessian in 10 iterations.
    let settings = Settings::default().with_hessian(HessianMode::Exact);
    let mut solver = Solver::new(
        AutoDiff::<_, { dmpc::mpc::platform::NZ }>::new(ocp).unwrap(),
        &bounds,
        settings,
    )
    .unwrap();
    let (status, n) = count(|| solver.solve(&[1.0, 1.0, 0.0], &[0.0, 0.0]).unwrap().status);
    assert_eq!(status, Status::Converged);
    assert_eq!(n, 0, "platform solve allocated {n} times");
}
