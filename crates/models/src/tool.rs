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
    /// The carrying robot's Hessian of the tool tip, a point fixed in its
    /// tip frame (exact when the robot's
    /// [`tip_point_hessian`](KinematicModel::tip_point_hessian) is).
    fn tip_position_hessian(
        &self,
        q: &[f64],
        hess: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError> {
        self.robot
            .tip_point_hessian(q, &Vector3::new(0.0, 0.0, self.length), hess)
    }

    /// The carrying robot's, the offset taken from its own tip (the tool
    /// frame is the tip frame moved along z).
    fn tip_point_hessian(
        &self,
        q: &[f64],
        offset: &Vector3<f64>,
        hess: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError> {
        self.robot
            .tip_point_hessian(q, &(offset + Vector3::new(0.0, 0.0, self.length)), hess)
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
