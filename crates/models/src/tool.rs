//! A rigid tool on the tip of any model: the planned point is the tool tip,
//! `tool_tip = tip · (0, 0, length)` in the tip frame (a gripper, a camera
//! boom, a needle). Every limit is the carrying model's.

use nalgebra::{Translation3, Vector3};
use sinew_core::model::{CurvatureStructure, Jacobian6, KinematicModel, ModelError, Pose};

/// A model `M` carrying a rigid tool of `length` [m] along its tip `z` axis.
#[derive(Debug, Clone)]
pub struct RigidTool<M> {
    /// The carrying robot.
    pub robot: M,
    /// Tool length along the tip frame's `z` axis [m].
    pub length: f64,
}

impl<M: KinematicModel> RigidTool<M> {
    /// A tool of `length` [m] on `robot`.
    pub fn new(robot: M, length: f64) -> Self {
        RigidTool { robot, length }
    }

    fn offset(&self, tip: &Pose) -> Pose {
        tip * Translation3::new(0.0, 0.0, self.length)
    }
}

impl<M: KinematicModel> KinematicModel for RigidTool<M> {
    fn dof(&self) -> usize {
        self.robot.dof()
    }
    fn segment_count(&self) -> usize {
        self.robot.segment_count()
    }
    fn backbone_length(&self) -> f64 {
        self.robot.backbone_length() + self.length
    }
    fn tip_pose(&self, q: &[f64]) -> Result<Pose, ModelError> {
        Ok(self.offset(&self.robot.tip_pose(q)?))
    }
    fn tip_pose_jacobian(&self, q: &[f64], jac: &mut Jacobian6) -> Result<Pose, ModelError> {
        let tip = self.robot.tip_pose_jacobian(q, jac)?;
        let tool = self.offset(&tip);
        // v_tool = v_tip + ω × (p_tool − p_tip).
        let arm = tool.translation.vector - tip.translation.vector;
        for mut c in jac.column_iter_mut() {
            let w = Vector3::new(c[3], c[4], c[5]);
            let add = w.cross(&arm);
            c[0] += add.x;
            c[1] += add.y;
            c[2] += add.z;
        }
        Ok(tool)
    }
    /// The carrying robot's exact position Hessian plus the tool arm's
    /// `∂²(R·t)`, the latter by central differences (step 1e-6) of the
    /// analytic angular Jacobian: `∂(R t)/∂q_a = ω_a × (R t)`, so
    /// `∂²(R t)/∂q_a∂q_b = ∂ω_a/∂q_b × (R t) + ω_a × (ω_b × R t)`, with only
    /// `∂ω_a/∂q_b` differenced (accurate to ~1e-9). Allocates its scratch
    /// Jacobians (this kind is not on a real-time path).
    fn tip_position_hessian(
        &self,
        q: &[f64],
        hess: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError> {
        let n = self.dof();
        sinew_core::model::check_len(3 * n * n, hess.len())?;
        self.robot.tip_position_hessian(q, hess)?;
        let mut jac = Jacobian6::zeros(n);
        let tip = self.robot.tip_pose_jacobian(q, &mut jac)?;
        let tool = self.offset(&tip);
        let arm = tool.translation.vector - tip.translation.vector;
        let (mut jp, mut jm) = (Jacobian6::zeros(n), Jacobian6::zeros(n));
        let mut qq = q.to_vec();
        let h = 1e-6;
        let w = |j: &Jacobian6, a: usize| Vector3::new(j[(3, a)], j[(4, a)], j[(5, a)]);
        for b in 0..n {
            qq[b] = q[b] + h;
            self.robot.tip_pose_jacobian(&qq, &mut jp)?;
            qq[b] = q[b] - h;
            self.robot.tip_pose_jacobian(&qq, &mut jm)?;
            qq[b] = q[b];
            for a in 0..n {
                let dw = (w(&jp, a) - w(&jm, a)) / (2.0 * h);
                let v = dw.cross(&arm) + w(&jac, a).cross(&w(&jac, b).cross(&arm));
                for d in 0..3 {
                    hess[(d * n + a) * n + b] += v[d];
                }
            }
        }
        // Symmetrize (the differenced part is symmetric only to rounding).
        for d in 0..3 {
            for a in 0..n {
                for b in 0..a {
                    let m = 0.5 * (hess[(d * n + a) * n + b] + hess[(d * n + b) * n + a]);
                    hess[(d * n + a) * n + b] = m;
                    hess[(d * n + b) * n + a] = m;
                }
            }
        }
        Ok(tool.translation.vector)
    }

    /// The carrying robot's backbone, then the tool tip.
    fn backbone_poses(
        &self,
        q: &[f64],
        samples: usize,
        out: &mut Vec<Pose>,
    ) -> Result<(), ModelError> {
        self.robot.backbone_poses(q, samples, out)?;
        let tip = *out.last().unwrap_or(&Pose::identity());
        out.push(self.offset(&tip));
        Ok(())
    }
    fn curvature(&self, q: &[f64], s: usize) -> Result<f64, ModelError> {
        self.robot.curvature(q, s)
    }
    fn curvature_gradient(&self, q: &[f64], s: usize, g: &mut [f64]) -> Result<(), ModelError> {
        self.robot.curvature_gradient(q, s, g)
    }
    fn curvature_limit(&self, s: usize) -> f64 {
        self.robot.curvature_limit(s)
    }
    fn curvature_structure(&self, s: usize) -> CurvatureStructure {
        self.robot.curvature_structure(s)
    }
    fn bending_angle(&self, q: &[f64], s: usize) -> Result<f64, ModelError> {
        self.robot.bending_angle(q, s)
    }
    fn project_to_curvature_limits(&self, q: &mut [f64]) {
        self.robot.project_to_curvature_limits(q)
    }
    fn uniform_bend(&self, azimuth: f64, angle: f64, out: &mut [f64]) {
        self.robot.uniform_bend(azimuth, angle, out)
    }
    fn rate_limits(&self, out: &mut [f64]) {
        self.robot.rate_limits(out)
    }
    fn actuator_count(&self) -> usize {
        self.robot.actuator_count()
    }
    fn actuator_displacements(&self, q: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
        self.robot.actuator_displacements(q, out)
    }
    fn actuator_jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
        self.robot.actuator_jacobian(q, out)
    }
    fn actuators_linear(&self) -> bool {
        self.robot.actuators_linear()
    }
    fn actuator_limits(&self, out: &mut [(f64, f64)]) {
        self.robot.actuator_limits(out)
    }
}
