//! Embedding the planner in your own control loop.
//!
//! Loads the paper's robot, builds a planner once (everything is allocated
//! here), then runs a 30 Hz loop: read the robot's configuration, fill the
//! window in place with your targets, plan, send node 1 as the command.
//!
//! `cargo run --release --example embed_planner`

use nalgebra::Vector3;
use sinew::core::planner::{PlanStatus, Planner};
use sinew::core::terms;
use sinew::core::window::{Weights, Window};
use sinew::core::KinematicModel;
use sinew::io::Config;
use sinew::solvers::BandedIpm;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = Config::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/paper.toml"
    )))?;
    let robot = cfg.robot;
    let (n, horizon, dt) = (robot.dof(), 10, 1.0 / 30.0);
    let mut q = vec![0.5, 0.0, 0.5, 0.0, 0.5, 0.0];
    let start = robot.tip_pose(&q)?.translation.vector;
    // Setup: the planner and one window, reused every step.
    let weights = Weights::uniform(n, 1e-7, 1.0, 1.0, 1e3, 0.1);
    let mut planner = Planner::builder(robot.clone(), BandedIpm::new())
        .horizon(horizon)
        .terms(terms::paper(&robot, &weights)?)
        .build()?;
    let mut window = Window {
        dt,
        q_prev: q.clone(),
        q_current: q.clone(),
        targets: vec![start; horizon + 1],
        terminal_tolerance: 0.03,
    };
    let target =
        |t: f64| start + Vector3::new(0.0, 0.05 * (t * 1.5).sin(), 0.03 * (t * 1.5).cos() - 0.03);
    let (mut worst, mut slowest) = (0.0_f64, 0.0_f64);
    for k in 0..90 {
        let t = k as f64 * dt;
        // 1. The robot's state (here: it does what it was told).
        window.q_prev.copy_from_slice(&window.q_current);
        window.q_current.copy_from_slice(&q);
        // 2. Your targets for the window's nodes.
        for (i, p) in window.targets.iter_mut().enumerate() {
            *p = target(t + i as f64 * dt);
        }
        // 3. Plan; a status, never a panic.
        let report = planner.plan(&window)?;
        slowest = slowest.max(report.solve_time.as_secs_f64());
        if matches!(report.status, PlanStatus::QpFailure { .. }) {
            eprintln!("step {k}: QP failure, keeping the last feasible plan");
        }
        // 4. Send node 1 (one period ahead) to the actuators.
        q.copy_from_slice(planner.node(1));
        let e = (robot.tip_pose(&q)?.translation.vector - target(t + dt)).norm();
        if k > 10 {
            worst = worst.max(e);
        }
    }
    println!(
        "90 steps at 30 Hz: worst tip error {:.2} mm, slowest step {:.0} µs",
        worst * 1e3,
        slowest * 1e6
    );
    assert!(worst < 0.005, "tracking error {worst} m");
    Ok(())
}
