//! A robot model of another kind, reached from TOML: `examples/tool.toml`
//! names `kind = "tendon-pcc-tool"`, the paper's PCC robot carrying a rigid
//! 5 cm tool along its tip axis ([`sinew::models::RigidTool`], which wraps
//! any `KinematicModel`); the planner then steers the tool tip. Every command
//! runs on it too (`sinew fk examples/tool.toml --q …`, `sinew plan …`,
//! `sinew simulate examples/tool.toml`).
//!
//! To add a kind of your own: implement `KinematicModel` for your type (every
//! method: none has a default, so no limit is dropped by accident), add a
//! variant to `sinew_models::Robot` (crates/models/src/kind.rs, the one list
//! of kinds) and its arm in the TOML reader's `robot()` function
//! (crates/io/src/config.rs).
//!
//! `cargo run --release --example custom_model`

use nalgebra::Vector3;
use sinew::core::model::{Jacobian6, KinematicModel};
use sinew::core::planner::{Planner, PlannerSettings};
use sinew::core::window::{Weights, Window};
use sinew::io::Config;
use sinew::models::Robot;
use sinew::solvers::ClarabelQp;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = Config::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/tool.toml"
    )))?;
    let Robot::TendonPccTool(tool) = &cfg.robot else {
        return Err("examples/tool.toml should name kind \"tendon-pcc-tool\"".into());
    };
    println!("{} with a {:.3} m tool", cfg.robot_name, tool.length);
    let model = cfg.robot;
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
        terminal_tolerance: 0.001,
    };
    let mut planner = Planner::paper(
        model,
        ClarabelQp::new(),
        horizon,
        PlannerSettings::default(),
        &Weights::uniform(6, 1e-4, 1.0, 1.0, 1e3, 0.1),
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
