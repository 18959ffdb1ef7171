//! `StageIpm::solve` allocates nothing after `setup`, shown with a counting
//! global allocator on the recorded planner QPs (cold and warm). Its own
//! test binary: the allocator is global.

#[path = "common/fixtures.rs"]
mod fixtures;

use sinew_core::qp::{QpSettings, QpSolver, QpStatus};
use sinew_solvers::StageIpm;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn solve_does_not_allocate() {
    // One test function: the counter is global.
    for f in fixtures::all() {
        let p = &f.problem;
        let mut s = StageIpm::new();
        s.setup(p, &QpSettings::default()).unwrap();
        let (mut x, mut z) = (vec![0.0; p.n()], vec![0.0; p.m()]);
        let warm = f.warm.as_ref().map(|(x, z)| (&x[..], &z[..]));
        let before = ALLOCS.load(Ordering::Relaxed);
        let cold = s.solve(p, None, &mut x, &mut z).unwrap();
        let warm = s.solve(p, warm, &mut x, &mut z).unwrap();
        let after = ALLOCS.load(Ordering::Relaxed);
        assert_eq!(cold.status, QpStatus::Solved);
        assert_eq!(warm.status, QpStatus::Solved);
        assert_eq!(
            after - before,
            0,
            "{}: solve allocated {} times",
            f.name,
            after - before
        );
    }
}
