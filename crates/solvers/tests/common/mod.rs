//! Shared fixtures for the planner tests: the paper's robot and windows.
#![allow(dead_code)]

pub mod window_lines;

use nalgebra::Vector3;
use sinew_core::window::{Weights, Window};
use sinew_core::KinematicModel;
use sinew_models::TendonPccRobot;

pub fn paper_robot() -> TendonPccRobot {
    TendonPccRobot::paper()
}

pub fn weights(n: usize) -> Weights {
    Weights::uniform(n, 1e-3, 1.0, 1.0, 1e3, 1e-1)
}

/// A window whose targets move from the tip at `q0` along `velocity` [m/s].
pub fn moving_window(
    robot: &TendonPccRobot,
    q0: &[f64],
    horizon: usize,
    dt: f64,
    velocity: Vector3<f64>,
) -> Window {
    let p0 = robot.tip_pose(q0).unwrap().translation.vector;
    Window {
        dt,
        q_prev: q0.to_vec(),
        q_current: q0.to_vec(),
        targets: (0..=horizon)
            .map(|i| p0 + velocity * (i as f64 * dt))
            .collect(),
        terminal_tolerance: 0.005,
    }
}

/// A window whose every target is `p`.
pub fn fixed_target_window(q0: &[f64], horizon: usize, dt: f64, p: Vector3<f64>) -> Window {
    Window {
        dt,
        q_prev: q0.to_vec(),
        q_current: q0.to_vec(),
        targets: vec![p; horizon + 1],
        terminal_tolerance: 0.005,
    }
}
