//! `StageIpm::solve` allocates nothing after `setup`, shown with a counting
//! global allocator on the recorded planner QPs (cold and warm). Its own
//! test binary: the allocator is global.

#[path = "common/fixtures.rs"]
mod fixtures;

use sinew_core::qp::{Cone, CscMatrix, QpProblem, QpSettings, QpSolver, QpStatus, StageStructure};
use sinew_solvers::StageIpm;
use std::sync::atomic::Ordering;

#[path = "common/counting.rs"]
mod counting;
use counting::ALLOCS;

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
    // The infeasibility paths: x₀ ≤ −1 and x₀ ≥ 1 (2 stages of 1, P = I),
    // and an unbounded one (q pushes x₁, which nothing bounds).
    let p = QpProblem {
        p: CscMatrix {
            nrows: 2,
            ncols: 2,
            colptr: vec![0, 1, 2],
            rowval: vec![0, 1],
            nzval: vec![1.0, 1.0],
        },
        q: vec![0.0, 0.0],
        a: CscMatrix {
            nrows: 2,
            ncols: 2,
            colptr: vec![0, 2, 2],
            rowval: vec![0, 1],
            nzval: vec![1.0, -1.0],
        },
        b: vec![-1.0, -1.0],
        cones: vec![Cone::Nonnegative(2)],
        stages: Some(StageStructure {
            stages: 2,
            nx: 1,
            globals: 0,
            reach: 1,
        }),
    };
    let mut s = StageIpm::new();
    s.setup(&p, &QpSettings::default()).unwrap();
    let (mut x, mut z) = (vec![0.0; 2], vec![0.0; 2]);
    let mut unbounded = p.clone();
    unbounded.p.nzval[1] = 0.0;
    unbounded.q[1] = 1.0;
    unbounded.b = vec![1.0, 1.0];
    let before = ALLOCS.load(Ordering::Relaxed);
    let pinf = s.solve(&p, None, &mut x, &mut z).unwrap();
    let dinf = s.solve(&unbounded, None, &mut x, &mut z).unwrap();
    let after = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(pinf.status, QpStatus::PrimalInfeasible);
    assert_eq!(dinf.status, QpStatus::DualInfeasible);
    assert_eq!(after - before, 0, "infeasible solves allocated");
}
