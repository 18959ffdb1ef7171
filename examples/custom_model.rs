//! Adding your own robot model: anything implementing `KinematicModel` can
//! be planned for. Here: the paper's PCC robot carrying a rigid tool of
//! length 5 cm along its tip axis (the planner then steers the tool tip).
//!
//! `cargo run --release --example custom_model`

use nalgebra::Vector3;
use sinew::core::model::{CurvatureStructure, Jacobian6, KinematicModel, ModelError, Pose};
use sinew::core::planner::{Planner, PlannerSettings};
use sinew::core::window::{Weights, Window};
use sinew::io::Config;
use sinew::models::TendonPccRobot;
use sinew::solvers::ClarabelQp;
use std::path::Path;

/// A PCC robot with a rigid tool: tool tip = tip · (0, 0, tool) in the tip frame.
struct WithTool {
    robot: TendonPccRobot,
    tool: f64,
}

impl WithTool {
    fn offset(&self, tip: &Pose) -> Pose {
        tip * nalgebra::Translation3::new(0.0, 0.0, self.tool)
    }
}

impl KinematicModel for WithTool {
    fn dof(&self) -> usize {
        self.robot.dof()
    }
    fn segment_count(&self) -> usize {
        self.robot.segment_count()
    }
    fn backbone_length(&self) -> f64 {
        self.robot.backbone_length() + self.tool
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
        true
    }
    fn actuator_limits(&self, out: &mut [(f64, f64)]) {
        self.robot.actuator_limits(out)
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = Config::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/paper.toml"
    )))?;
    let model = WithTool {
        robot: cfg.robot,
        tool: 0.05,
    };
    // Check the Jacobian against central differences before trusting it.
    let q = [0.4, -0.2, 0.3, 0.5, -0.6, 0.1];
    let mut jac = Jacobian6::zeros(6);
    model.tip_pose_jacobian(&q, &mut jac)?;
    for k in 0..6 {
        let (mut a, mut b) = (q, q);
        a[k] += 1e-6;
        b[k] -= 1e-6;
        let fd = (model.tip_pose(&a)?.translation.vector - model.tip_pose(&b)?.translation.vector)
            / 2e-6;
        assert!(
            (fd - jac.fixed_view::<3, 1>(0, k)).norm() < 1e-7,
            "column {k}"
        );
    }
    // Plan the tool tip to a point 3 cm away.
    let p0 = model.tip_pose(&q)?.translation.vector;
    let goal = p0 + Vector3::new(0.02, 0.02, -0.01);
    let horizon = 15;
    let window = Window {
        dt: 0.05,
        q_prev: q.to_vec(),
        q_current: q.to_vec(),
        targets: vec![goal; horizon + 1],
        weights: Weights::uniform(6, 1e-4, 1.0, 1.0, 1e3, 0.1),
        terminal_tolerance: 0.001,
    };
    let mut planner = Planner::new(
        model,
        ClarabelQp::new(),
        horizon,
        PlannerSettings::default(),
    )?;
    let report = planner.plan(&window)?.clone();
    let reached = planner
        .model()
        .tip_pose(planner.node(horizon))?
        .translation
        .vector;
    println!(
        "tool tip planned to within {:.2} mm of the goal ({}, {} SQP iterations)",
        (reached - goal).norm() * 1e3,
        report.status.as_str(),
        report.iterations
    );
    assert!((reached - goal).norm() <= 0.001 + 1e-6);
    Ok(())
}
