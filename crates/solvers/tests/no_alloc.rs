//! No heap allocation per planning step after setup, shown with a counting
//! global allocator: the whole step with sinew's `BandedIpm` backend
//! allocates nothing; with Clarabel the count is reported (Clarabel's own
//! internals allocate a few buffers per solve; see the README).

use nalgebra::Vector3;
use sinew_core::planner::{Planner, PlannerSettings};
use sinew_core::qp::QpSolver;
use sinew_core::window::{Weights, Window};
use sinew_models::TendonPccRobot;
use std::sync::atomic::Ordering;

#[path = "common/counting.rs"]
mod counting;
use counting::ALLOCS;

fn robot() -> TendonPccRobot {
    TendonPccRobot::paper()
}

/// Allocations during `steps` receding-horizon steps after a first (setup) step.
fn allocations_per_steps<S: QpSolver>(solver: S, settings: PlannerSettings, steps: usize) -> usize {
    let q0 = [0.6, 0.2, 0.5, -0.3, 0.4, 0.5];
    let horizon = 20;
    let mut w = Window {
        dt: 0.05,
        q_prev: q0.to_vec(),
        q_current: q0.to_vec(),
        targets: vec![Vector3::zeros(); horizon + 1],
        terminal_tolerance: 0.005,
    };
    let centre = Vector3::new(0.25, 0.0, 0.40);
    let mut next = [0.0; 6];
    let weights = Weights::uniform(6, 1e-3, 1.0, 1.0, 1e3, 1e-1);
    let mut p = Planner::paper(robot(), solver, horizon, settings, &weights).unwrap();
    let mut count = 0;
    for k in 0..=steps {
        for (i, t) in w.targets.iter_mut().enumerate() {
            let a = (k + i) as f64 * 0.05;
            *t = centre + Vector3::new(0.0, 0.05 * a.cos(), 0.05 * a.sin());
        }
        let before = ALLOCS.load(Ordering::Relaxed);
        let status = p.plan(&w).map(|r| r.status);
        let after = ALLOCS.load(Ordering::Relaxed);
        assert!(status.is_ok());
        if k > 0 {
            count += after - before;
        }
        next.copy_from_slice(&p.trajectory()[6..12]);
        w.q_prev.copy_from_slice(&w.q_current);
        w.q_current.copy_from_slice(&next);
    }
    count
}

#[test]
fn planning_steps_do_not_allocate() {
    // One test function: the counter is global, so nothing else may run at the same time.
    let banded = allocations_per_steps(
        sinew_solvers::BandedIpm::new(),
        PlannerSettings::default(),
        30,
    );
    assert_eq!(
        banded, 0,
        "sinew's code path with BandedIpm allocated {banded} times in 30 steps"
    );
    let rti = allocations_per_steps(
        sinew_solvers::BandedIpm::new(),
        PlannerSettings::default().with_rti(1),
        30,
    );
    assert_eq!(rti, 0);
    // The default backend, exact-Hessian SQP to its KKT tolerances.
    let stage = allocations_per_steps(
        sinew_solvers::StageIpm::new(),
        PlannerSettings::default(),
        30,
    );
    assert_eq!(
        stage, 0,
        "sinew's code path with StageIpm allocated {stage} times in 30 steps"
    );
    let clarabel = allocations_per_steps(
        sinew_solvers::ClarabelQp::new(),
        PlannerSettings::default(),
        30,
    );
    eprintln!("allocations in 30 steps: banded {banded}, banded RTI {rti}, clarabel {clarabel}");
    #[cfg(feature = "osqp")]
    {
        let osqp =
            allocations_per_steps(sinew_solvers::OsqpQp::new(), PlannerSettings::default(), 30);
        eprintln!("allocations in 30 steps: osqp {osqp}");
    }
}
