//! The travel term's violations against every actuator's limits evaluated
//! directly: the rows left out of the QP (as implied by the curvature
//! limits) are counted wherever a node leaves the curvature limits, and
//! skipped only where they provably hold.

use nalgebra::Vector3;
use proptest::prelude::*;
use sinew_core::terms::{ConstraintTerm, TravelLimit, Violation};
use sinew_core::window::{Eval, Layout, Window};
use sinew_core::KinematicModel;
use sinew_models::TendonPccRobot;

const T: usize = 6;

/// Largest bending-vector norm `κmax·L` [rad] of segment `s`.
fn theta_cap(robot: &TendonPccRobot, s: usize) -> f64 {
    let mut q = vec![0.0; robot.dof()];
    q[2 * s] = 1.0;
    // (The curvature of a unit bending vector is 1/L.)
    robot.curvature_limit(s) / robot.curvature(&q, s).unwrap()
}

/// Largest `max(0, d − hi, lo − d)` over every limited actuator and the
/// free nodes 1 … T, from the model's own displacements.
fn direct(robot: &TendonPccRobot, traj: &[f64]) -> f64 {
    let (n, m) = (robot.dof(), robot.actuator_count());
    let mut lim = vec![(f64::NEG_INFINITY, f64::INFINITY); m];
    robot.actuator_limits(&mut lim);
    let mut d = vec![0.0; m];
    let mut worst = 0.0_f64;
    for j in 1..=T {
        let q = &traj[(j + 1) * n..(j + 2) * n];
        robot.actuator_displacements(q, &mut d).unwrap();
        for (&di, &(lo, hi)) in d.iter().zip(&lim) {
            worst = worst.max(di - hi).max(lo - di);
        }
    }
    worst
}

/// The term's figure as a plan's report states it: the QP rows'
/// violation with the redundant rows'.
fn reported(robot: &TendonPccRobot, traj: &[f64]) -> f64 {
    let layout = Layout {
        n: robot.dof(),
        horizon: T,
    };
    let window = Window {
        dt: 0.1,
        q_prev: traj[..robot.dof()].to_vec(),
        q_current: traj[robot.dof()..2 * robot.dof()].to_vec(),
        targets: vec![Vector3::zeros(); T + 1],
        terminal_tolerance: 0.005,
    };
    let e = Eval {
        model: robot,
        layout,
        window: &window,
        traj,
        slack: 0.0,
        tips: &[],
        tip_poses: &[],
        jacs: &[],
        tip_hessians: &[],
    };
    let mut term = TravelLimit::new(robot);
    let mut v = Violation::default();
    term.violation(&e, &mut v);
    term.redundant_violation(&e, &mut v);
    v.max
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    /// Bending vectors up to 3× the curvature limit (so the implied rows
    /// are violated at some nodes), some nodes just inside it.
    #[test]
    fn reported_travel_violation_is_every_actuators(
        dirs in prop::collection::vec(0.0..std::f64::consts::TAU, 3 * (T + 2)),
        mags in prop::collection::vec(prop_oneof![0.0..3.0, 0.999..0.999_999_9], 3 * (T + 2)),
    ) {
        let robot = TendonPccRobot::paper();
        let n = robot.dof();
        let mut traj = vec![0.0; (T + 2) * n];
        for (k, (a, r)) in dirs.iter().zip(&mags).enumerate() {
            let s = k % 3;
            let cap = theta_cap(&robot, s);
            traj[2 * k] = r * cap * a.cos();
            traj[2 * k + 1] = r * cap * a.sin();
        }
        let (want, got) = (direct(&robot, &traj), reported(&robot, &traj));
        prop_assert!((want - got).abs() <= 1e-12 * (1.0 + want.abs()), "direct {want:e}, reported {got:e}");
    }
}

/// Within the curvature limits every actuator holds (the QP rows are the
/// binding ones), and a node outside them shows the implied rows' excess.
#[test]
fn implied_rows_count_outside_the_curvature_limits_only() {
    let robot = TendonPccRobot::paper();
    let n = robot.dof();
    let cap: Vec<f64> = (0..3).map(|s| theta_cap(&robot, s)).collect();
    let mut traj = vec![0.0; (T + 2) * n];
    for j in 0..T + 2 {
        for s in 0..3 {
            traj[j * n + 2 * s] = 0.999_999 * cap[s];
        }
    }
    assert_eq!(direct(&robot, &traj), 0.0);
    assert_eq!(reported(&robot, &traj), 0.0);
    // Node 3 at 2.5× its limit in every segment.
    for s in 0..3 {
        traj[4 * n + 2 * s] = 2.5 * cap[s];
    }
    let want = direct(&robot, &traj);
    assert!(
        want > 1e-3,
        "the excess shows in the displacements: {want:e}"
    );
    assert!((reported(&robot, &traj) - want).abs() <= 1e-12 * want);
}
