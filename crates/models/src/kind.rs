//! The robot kinds a configuration file can name (`[robot] kind = "…"`):
//! **the one place a new model kind is added**. A kind is a variant of
//! [`Robot`]; the TOML reader (`sinew-io`) maps the `kind` key to it, and
//! every command and the simulator take a [`Robot`], so a new variant is
//! reachable from TOML and from every CLI command once it is listed here and
//! in the reader's `robot()` function.

use crate::robot::{RobotSpec, SegmentSpec, TendonPccRobot};
use crate::tool::RigidTool;
use nalgebra::Vector3;
use sinew_core::model::{CurvatureStructure, Jacobian6, KinematicModel, ModelError, Pose};

/// A robot of one of the registered kinds.
#[derive(Debug, Clone)]
pub enum Robot {
    /// `kind = "tendon-pcc"` (the default): [`TendonPccRobot`].
    TendonPcc(TendonPccRobot),
    /// `kind = "tendon-pcc-tool"`: a tendon-driven PCC robot carrying a rigid
    /// tool of `tool_length` [m] along its tip axis; the tool tip is planned.
    TendonPccTool(RigidTool<TendonPccRobot>),
}

impl Robot {
    /// The kinds, as written in TOML.
    pub const KINDS: [&'static str; 2] = ["tendon-pcc", "tendon-pcc-tool"];

    /// This robot's kind, as written in TOML.
    pub fn kind(&self) -> &'static str {
        match self {
            Robot::TendonPcc(_) => Self::KINDS[0],
            Robot::TendonPccTool(_) => Self::KINDS[1],
        }
    }

    /// The tendon-driven PCC robot underneath (tendon lengths, segment
    /// specifications, bending planes).
    pub fn pcc(&self) -> &TendonPccRobot {
        match self {
            Robot::TendonPcc(r) => r,
            Robot::TendonPccTool(t) => &t.robot,
        }
    }

    /// A copy whose segment lengths and tendon radii are scaled by `1 + f`
    /// (a mismatched plant for simulation); the robot itself if the scaled
    /// one would be invalid.
    pub fn scaled(&self, f: f64) -> Robot {
        let pcc = scaled_pcc(self.pcc(), f);
        match self {
            Robot::TendonPcc(_) => Robot::TendonPcc(pcc),
            Robot::TendonPccTool(t) => Robot::TendonPccTool(RigidTool::new(pcc, t.length)),
        }
    }
}

impl From<TendonPccRobot> for Robot {
    fn from(r: TendonPccRobot) -> Self {
        Robot::TendonPcc(r)
    }
}

fn scaled_pcc(robot: &TendonPccRobot, f: f64) -> TendonPccRobot {
    let segments: Vec<SegmentSpec> = robot
        .segment_specs()
        .map(|s| {
            let mut s = s.clone();
            s.length *= 1.0 + f;
            s.tendons.iter_mut().for_each(|t| t.radius *= 1.0 + f);
            s
        })
        .collect();
    TendonPccRobot::new(RobotSpec {
        segments,
        base: *robot.base(),
        convention: robot.convention(),
    })
    .unwrap_or_else(|_| robot.clone())
}

macro_rules! each {
    ($self:ident, $r:ident => $e:expr) => {
        match $self {
            Robot::TendonPcc($r) => $e,
            Robot::TendonPccTool($r) => $e,
        }
    };
}

impl KinematicModel for Robot {
    fn dof(&self) -> usize {
        each!(self, r => r.dof())
    }
    fn segment_count(&self) -> usize {
        each!(self, r => r.segment_count())
    }
    fn backbone_length(&self) -> f64 {
        each!(self, r => r.backbone_length())
    }
    fn tip_pose(&self, q: &[f64]) -> Result<Pose, ModelError> {
        each!(self, r => r.tip_pose(q))
    }
    fn tip_pose_jacobian(&self, q: &[f64], jac: &mut Jacobian6) -> Result<Pose, ModelError> {
        each!(self, r => r.tip_pose_jacobian(q, jac))
    }
    fn tip_position_hessian(&self, q: &[f64], h: &mut [f64]) -> Result<Vector3<f64>, ModelError> {
        each!(self, r => r.tip_position_hessian(q, h))
    }
    fn tip_point_hessian(
        &self,
        q: &[f64],
        o: &Vector3<f64>,
        h: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError> {
        each!(self, r => r.tip_point_hessian(q, o, h))
    }
    fn backbone_poses(&self, q: &[f64], k: usize, out: &mut Vec<Pose>) -> Result<(), ModelError> {
        each!(self, r => r.backbone_poses(q, k, out))
    }
    fn curvature(&self, q: &[f64], s: usize) -> Result<f64, ModelError> {
        each!(self, r => r.curvature(q, s))
    }
    fn curvature_gradient(&self, q: &[f64], s: usize, g: &mut [f64]) -> Result<(), ModelError> {
        each!(self, r => r.curvature_gradient(q, s, g))
    }
    fn curvature_limit(&self, s: usize) -> f64 {
        each!(self, r => r.curvature_limit(s))
    }
    fn curvature_structure(&self, s: usize) -> CurvatureStructure {
        each!(self, r => r.curvature_structure(s))
    }
    fn bending_angle(&self, q: &[f64], s: usize) -> Result<f64, ModelError> {
        each!(self, r => r.bending_angle(q, s))
    }
    fn project_to_curvature_limits(&self, q: &mut [f64]) {
        each!(self, r => r.project_to_curvature_limits(q))
    }
    fn uniform_bend(&self, azimuth: f64, angle: f64, out: &mut [f64]) {
        each!(self, r => r.uniform_bend(azimuth, angle, out))
    }
    fn rate_limits(&self, out: &mut [f64]) {
        each!(self, r => r.rate_limits(out))
    }
    fn actuator_count(&self) -> usize {
        each!(self, r => r.actuator_count())
    }
    fn actuator_displacements(&self, q: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
        each!(self, r => r.actuator_displacements(q, out))
    }
    fn actuator_jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
        each!(self, r => r.actuator_jacobian(q, out))
    }
    fn actuators_linear(&self) -> bool {
        each!(self, r => r.actuators_linear())
    }
    fn actuator_limits(&self, out: &mut [(f64, f64)]) {
        each!(self, r => r.actuator_limits(out))
    }
}
