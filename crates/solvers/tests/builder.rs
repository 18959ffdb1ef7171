//! The planner builder with a constraint term defined here, by a user: the
//! tip must stay above a horizontal plane. Its violation appears by name.

mod common;

use common::*;
use nalgebra::Vector3;
use sinew_core::model::KinematicModel;
use sinew_core::planner::{Planner, PlannerSettings};
use sinew_core::qp::Cone;
use sinew_core::terms::{self, ConstraintKind, ConstraintTerm, NodeBlocks, Violation};
use sinew_core::window::{Eval, Layout};
use sinew_models::TendonPccRobot;
use sinew_solvers::{ClarabelQp, StageIpm};

/// `z_tip(q_j) ≥ height` at every free node.
struct AbovePlane {
    height: f64,
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for AbovePlane {
    fn name(&self) -> &str {
        "above-plane"
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Other
    }
    fn cones(&self, l: &Layout, _: bool, out: &mut Vec<Cone>) {
        out.push(Cone::Nonnegative(l.horizon));
    }
    fn jacobian_pattern(&self, l: &Layout, _: bool, out: &mut Vec<(usize, usize)>) {
        for j in 1..=l.horizon {
            out.extend((0..l.n).map(|c| (j - 1, l.var(j as isize, c).unwrap())));
        }
    }
    fn linearize(&mut self, e: &Eval<M>, _: bool, a: &mut [f64], b: &mut [f64]) {
        let mut k = 0;
        for j in 1..=e.layout.horizon {
            for c in 0..e.layout.n {
                a[k] = -e.jacs[j][(2, c)];
                k += 1;
            }
            b[j - 1] = e.tips[j].z - self.height;
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        for j in 1..=e.layout.horizon {
            v.add(self.height - e.tips[j].z);
        }
    }
    /// The rows `s_j = z_tip(q_j) − h` curve with the tip: `−z_j ∇²p_z`
    /// (lets the exact-Hessian planner converge quadratically).
    fn node_hessian(&mut self, e: &Eval<M>, _: bool, z: &[f64], blocks: &mut NodeBlocks) -> bool {
        for j in 1..=e.layout.horizon {
            let Some(h) = e.tip_hessian(j) else {
                return false;
            };
            blocks.add_tip_curvature(j, [0.0, 0.0, -z[j - 1]], h);
        }
        true
    }
}

#[test]
fn a_user_constraint_is_enforced_and_reported_by_name() {
    let robot = paper_robot();
    let q0 = [0.4, 0.1, 0.3, -0.2, 0.2, 0.1];
    let p0 = robot.tip_pose(&q0).unwrap().translation.vector;
    let horizon = 10;
    // Targets 3 cm below the start tip; the plane 1 cm below it.
    let w = fixed_target_window(&q0, horizon, 0.05, p0 - Vector3::new(0.0, 0.0, 0.03));
    let mut w = w;
    w.terminal_tolerance = 0.05;
    let height = p0.z - 0.01;
    let build = |with_plane: bool| {
        let b = Planner::builder(robot.clone(), StageIpm::new())
            .horizon(horizon)
            .settings(PlannerSettings::default())
            .terms(terms::paper(&robot, &weights(6)).unwrap());
        if with_plane {
            b.constraint(Box::new(AbovePlane { height })).build()
        } else {
            b.build()
        }
        .unwrap()
    };
    let mut free = build(false);
    let rf = free.plan(&w).unwrap().clone();
    assert!(rf.violation("above-plane").is_none());
    assert!(
        free.model()
            .tip_pose(free.node(horizon))
            .unwrap()
            .translation
            .vector
            .z
            < height - 0.005,
        "without the plane the tip goes below it"
    );
    let mut planner = build(true);
    let r = planner.plan(&w).unwrap().clone();
    let v = r.violation("above-plane").expect("reported by name");
    assert!(v <= 1e-7, "violation {v}");
    for j in 1..=horizon {
        let z = planner
            .model()
            .tip_pose(planner.node(j))
            .unwrap()
            .translation
            .vector
            .z;
        assert!(z >= height - 1e-7, "node {j}: z {z} below {height}");
    }
    // The plane binds at the end: the tip rests on it.
    let zt = planner
        .model()
        .tip_pose(planner.node(horizon))
        .unwrap()
        .translation
        .vector
        .z;
    assert!((zt - height).abs() < 1e-4, "tip at {zt}, plane at {height}");
    // A usable plan: not a failure status, stationary to 1e-4 relative.
    // (With the plane active at many nodes the exact-Hessian SQP stalls
    // near 1e-5 and reports `iteration-limit`, truthfully; see the notes.)
    assert!(
        matches!(
            r.status.as_str(),
            "converged" | "terminal-relaxed" | "iteration-limit"
        ) && r.kkt.is_some_and(|k| k.stationarity <= 1e-4 * k.scale),
        "{:?} after {} iterations, {:?}",
        r.status,
        r.iterations,
        r.kkt
    );
    // The same with the independent reference backend (Clarabel).
    let mut banded = Planner::builder(robot.clone(), ClarabelQp::new())
        .horizon(horizon)
        .terms(terms::paper(&robot, &weights(6)).unwrap())
        .constraint(Box::new(AbovePlane { height }))
        .build()
        .unwrap();
    let rb = banded.plan(&w).unwrap().clone();
    assert!(rb.violation("above-plane").unwrap() <= 1e-7);
    assert!((rb.objective - r.objective).abs() <= 1e-4 * r.objective.abs());
    let _: &TendonPccRobot = planner.model();
}

#[test]
fn two_terminal_terms_are_rejected() {
    let robot = paper_robot();
    let r = Planner::builder(robot.clone(), ClarabelQp::new())
        .horizon(5)
        .terms(terms::paper(&robot, &weights(6)).unwrap())
        .constraint(Box::new(terms::Terminal))
        .build();
    assert!(r.is_err());
    // Weights for a 4-coordinate robot do not fit the 6-coordinate one.
    let err = terms::paper(&robot, &weights(4)).err().expect("rejected");
    assert_eq!(err.field, "weights.accel");
}
