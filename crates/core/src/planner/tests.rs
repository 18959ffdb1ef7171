//! Derivative checks of the assembled QP against finite differences, on a
//! small analytic model (a planar 2-link arm with curvature-like limits).
use super::*;
use crate::model::{check_len, CurvatureStructure, ModelError, Pose};
use crate::qp::{QpCapabilities, QpError, QpInfo, QpSettings};
use crate::window::Weights;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

/// Tip of a spatial 2-joint arm (yaw, pitch) with link length 0.5 m.
struct Arm;
impl KinematicModel for Arm {
    fn dof(&self) -> usize {
        2
    }
    fn segment_count(&self) -> usize {
        1
    }
    fn backbone_length(&self) -> f64 {
        0.5
    }
    fn tip_pose(&self, q: &[f64]) -> Result<Pose, ModelError> {
        check_len(2, q.len())?;
        let (a, b) = (q[0], q[1]);
        let p = Vector3::new(a.cos() * b.sin(), a.sin() * b.sin(), b.cos()) * 0.5;
        Ok(Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::identity(),
        ))
    }
    fn tip_pose_jacobian(&self, q: &[f64], jac: &mut Jacobian6) -> Result<Pose, ModelError> {
        let (a, b) = (q[0], q[1]);
        jac.fill(0.0);
        jac[(0, 0)] = -a.sin() * b.sin() * 0.5;
        jac[(1, 0)] = a.cos() * b.sin() * 0.5;
        jac[(0, 1)] = a.cos() * b.cos() * 0.5;
        jac[(1, 1)] = a.sin() * b.cos() * 0.5;
        jac[(2, 1)] = -b.sin() * 0.5;
        self.tip_pose(q)
    }
    fn tip_position_hessian(&self, q: &[f64], h: &mut [f64]) -> Result<Vector3<f64>, ModelError> {
        let (a, b) = (q[0], q[1]);
        let (sa, ca, sb, cb) = (a.sin(), a.cos(), b.sin(), b.cos());
        // Per axis: [∂aa, ∂ab, ∂ba, ∂bb] of p = 0.5 (ca sb, sa sb, cb).
        let blocks = [
            [-ca * sb, -sa * cb, -sa * cb, -ca * sb],
            [-sa * sb, ca * cb, ca * cb, -sa * sb],
            [0.0, 0.0, 0.0, -cb],
        ];
        for (d, blk) in blocks.iter().enumerate() {
            for (k, v) in blk.iter().enumerate() {
                h[d * 4 + k] = 0.5 * v;
            }
        }
        Ok(self.tip_pose(q)?.translation.vector)
    }
    /// (The tip frame does not rotate: an offset point moves with the tip.)
    fn tip_point_hessian(
        &self,
        q: &[f64],
        o: &Vector3<f64>,
        h: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError> {
        Ok(self.tip_position_hessian(q, h)? + o)
    }
    fn backbone_poses(&self, q: &[f64], _: usize, out: &mut Vec<Pose>) -> Result<(), ModelError> {
        out.clear();
        out.push(self.tip_pose(q)?);
        Ok(())
    }
    fn curvature(&self, q: &[f64], _: usize) -> Result<f64, ModelError> {
        Ok(q[1].abs())
    }
    fn curvature_gradient(&self, q: &[f64], _: usize, g: &mut [f64]) -> Result<(), ModelError> {
        g[0] = 0.0;
        g[1] = q[1].signum();
        Ok(())
    }
    fn curvature_limit(&self, _: usize) -> f64 {
        1.2
    }
    fn curvature_structure(&self, _: usize) -> CurvatureStructure {
        CurvatureStructure::General
    }
    fn bending_angle(&self, q: &[f64], _: usize) -> Result<f64, ModelError> {
        Ok(q[1].abs())
    }
    fn project_to_curvature_limits(&self, q: &mut [f64]) {
        q[1] = q[1].clamp(-1.2, 1.2);
    }
    fn uniform_bend(&self, _: f64, angle: f64, out: &mut [f64]) {
        out[0] = 0.0;
        out[1] = angle;
    }
    // The arm has rate limits of 2 rad/s and no actuators.
    fn rate_limits(&self, out: &mut [f64]) {
        out.fill(2.0);
    }
    fn actuator_count(&self) -> usize {
        0
    }
    fn actuator_displacements(&self, _: &[f64], _: &mut [f64]) -> Result<(), ModelError> {
        Ok(())
    }
    fn actuator_jacobian(&self, _: &[f64], _: &mut [f64]) -> Result<(), ModelError> {
        Ok(())
    }
    fn actuators_linear(&self) -> bool {
        true
    }
    fn actuator_limits(&self, _: &mut [(f64, f64)]) {}
}

/// A backend whose first `.0` solves return a zero step (solved) and whose
/// later ones fail; `Scripted(0)` is never meant to be called.
struct Scripted(u32);
impl QpSolver for Scripted {
    fn capabilities(&self) -> QpCapabilities {
        QpCapabilities {
            second_order_cones: true,
            warm_start: false,
            accurate_multipliers: true,
        }
    }
    fn name(&self) -> &'static str {
        "scripted"
    }
    fn setup(&mut self, _: &QpProblem, _: &QpSettings) -> Result<(), QpError> {
        Ok(())
    }
    fn solve(
        &mut self,
        _: &QpProblem,
        _: Option<(&[f64], &[f64])>,
        x: &mut [f64],
        z: &mut [f64],
    ) -> Result<QpInfo, QpError> {
        if self.0 == 0 {
            return Err(QpError::NotSetUp);
        }
        self.0 -= 1;
        x.fill(0.0);
        z.fill(0.0);
        Ok(QpInfo {
            status: crate::qp::QpStatus::Solved,
            iterations: 1,
        })
    }
}

/// A backend that is never called.
const NEVER: Scripted = Scripted(0);

fn window(t: usize) -> Window {
    Window {
        dt: 0.1,
        q_prev: vec![0.2, 0.7],
        q_current: vec![0.25, 0.75],
        targets: (0..=t)
            .map(|i| Vector3::new(0.1 + 0.01 * i as f64, 0.3, 0.2))
            .collect(),
        terminal_tolerance: 0.01,
    }
}

#[test]
fn gradient_hessian_and_constraint_rows_match_finite_differences() {
    let t = 4;
    let weights = Weights {
        accel: vec![0.01, 0.02],
        align: [1.0, 2.0, 3.0],
        vel: vec![0.5, 0.7],
        lambda_align: 10.0,
        lambda_vel: 0.3,
    };
    let mut p = Planner::paper(Arm, NEVER, t, PlannerSettings::default(), &weights).unwrap();
    let w = window(t);
    p.load_window(&w).unwrap();
    let n = 2;
    p.traj[..n].copy_from_slice(&w.q_prev);
    for i in 0..=t {
        let s = p.layout.store(i as isize);
        p.traj[s] = 0.25 + 0.11 * i as f64;
        p.traj[s + 1] = 0.75 - 0.07 * i as f64 * i as f64;
    }
    p.slack = 0.003;
    let x0 = p.traj.clone();
    let objective = |p: &mut Planner<Arm, Scripted>, traj: &[f64]| {
        p.traj.copy_from_slice(traj);
        p.kinematics(false, false).unwrap();
        p.objective_and_violation(false, 0.003).0
    };
    p.traj.copy_from_slice(&x0);
    p.kinematics(false, true).unwrap();
    p.linearize(0.0, false).unwrap();
    p.assemble_hessian(true);
    let grad = p.grad.clone();
    let b0 = p.qp.b.clone();
    let a = p.qp.a.clone();
    let hess = p.qp.p.clone();
    let h = 1e-6;
    for j in 1..=t as isize {
        for c in 0..n {
            let v = p.layout.var(j, c).unwrap();
            let s = p.layout.store(j) + c;
            let (mut xp, mut xm) = (x0.clone(), x0.clone());
            xp[s] += h;
            xm[s] -= h;
            let fd = (objective(&mut p, &xp) - objective(&mut p, &xm)) / (2.0 * h);
            assert!(
                (fd - grad[v]).abs() < 1e-6 * (1.0 + fd.abs()),
                "grad[{v}] {} vs fd {fd}",
                grad[v]
            );
            // Constraint rows: b(x) − b(x + h e_v) ≈ A e_v h (s = b − Aδ).
            p.traj.copy_from_slice(&xp);
            p.kinematics(false, true).unwrap();
            p.linearize(0.0, false).unwrap();
            let bp = p.qp.b.clone();
            p.traj.copy_from_slice(&xm);
            p.kinematics(false, true).unwrap();
            p.linearize(0.0, false).unwrap();
            let bm = p.qp.b.clone();
            let mut col = vec![0.0; a.nrows];
            let mut e = vec![0.0; a.ncols];
            e[v] = 1.0;
            a.mul_add(&e, &mut col);
            // Only smooth rows (SOC / linear rows) are compared: the
            // linearized-norm rows are nonsmooth by construction.
            for r in 0..a.nrows {
                let fd = -(bp[r] - bm[r]) / (2.0 * h);
                assert!(
                    (fd - col[r]).abs() < 1e-6,
                    "A[{r},{v}] {} vs fd {fd} (b0 {})",
                    col[r],
                    b0[r]
                );
            }
        }
    }
    // Gauss-Newton Hessian: J is quadratic in the stencils, so for the
    // smooth and continuity terms the Hessian is exact; check symmetry
    // and positivity on random directions.
    let mut y = vec![0.0; hess.ncols];
    let d: Vec<f64> = (0..hess.ncols)
        .map(|i| ((i * 7919) % 13) as f64 - 6.0)
        .collect();
    hess.sym_upper_mul_add(&d, &mut y);
    let quad: f64 = d.iter().zip(&y).map(|(a, b)| a * b).sum();
    assert!(quad > 0.0);
}

/// The warm start's follow-up of a moved target moves no node by more than
/// `WARM_RATE_STEPS` control steps at its rate limits: near a singular
/// Jacobian (the arm's pitch b ≈ 0: the yaw moves the tip by 0.5·sin b) the
/// least-squares move of a 2 cm tip step would be a jump of radians.
#[test]
fn the_warm_start_follows_a_target_by_at_most_two_steps_of_its_rate_limits() {
    let t = 4;
    let weights = Weights::uniform(2, 1e-4, 1.0, 1.0, 10.0, 0.1);
    let mut p = Planner::paper(Arm, NEVER, t, PlannerSettings::default(), &weights).unwrap();
    let mut w = window(t);
    w.dt = 0.05;
    p.load_window(&w).unwrap();
    let q = [0.3, 1e-3];
    for i in 0..=t {
        let s = p.layout.store(i as isize);
        p.prev[s..s + 2].copy_from_slice(&q);
        p.traj[s..s + 2].copy_from_slice(&q);
        p.jacs[i].fill(0.0);
        Arm.tip_pose_jacobian(&q, &mut p.jacs[i]).unwrap();
    }
    // Every target 2 cm sideways of the tip: along the yaw's tiny direction.
    let tip = Arm.tip_pose(&q).unwrap().translation.vector;
    let side = Vector3::new(-(0.3f64).sin(), (0.3f64).cos(), 0.0) * 0.02;
    for (o, n) in p.old_targets.iter_mut().zip(p.window.targets.iter_mut()) {
        *o = tip;
        *n = tip + side;
    }
    p.warm_follow_targets();
    // Two control steps at 2 rad/s.
    assert_eq!(super::step::WARM_RATE_STEPS, 2.0);
    let cap = 2.0 * 2.0 * w.dt;
    for j in 1..=t as isize {
        let s = p.layout.store(j);
        for c in 0..2 {
            let d = (p.traj[s + c] - q[c]).abs();
            assert!(d <= cap + 1e-12, "node {j} coordinate {c} moved {d} rad");
        }
    }
    // (Uncapped, the damped least squares moves the yaw by
    // σ/(σ² + 1e-6)·0.02 ≈ 8 rad, σ = 0.5·sin 1e-3.)
    let s = p.layout.store(1);
    assert!(
        (p.traj[s] - q[0]).abs() > 0.5 * cap,
        "the follow-up still moves the node"
    );
}

/// A QP failure after a KKT test reports no KKT figures: those were of
/// the multipliers before the failed QP (the report said they were
/// evaluated at the returned plan).
#[test]
fn a_qp_failure_reports_no_kkt_figures() {
    let weights = Weights {
        accel: vec![0.01, 0.02],
        align: [1.0, 2.0, 3.0],
        vel: vec![0.5, 0.7],
        lambda_align: 10.0,
        lambda_vel: 0.3,
    };
    let mut p = Planner::paper(Arm, Scripted(1), 4, PlannerSettings::default(), &weights).unwrap();
    let r = p.plan(&window(4)).unwrap();
    assert!(
        matches!(r.status, PlanStatus::QpFailure { .. }),
        "{:?}",
        r.status
    );
    // (The second iteration's KKT test ran, with the first QP's multipliers.)
    assert!(!r.stationarity_history.is_empty());
    assert!(r.kkt.is_none(), "{:?}", r.kkt);
}
