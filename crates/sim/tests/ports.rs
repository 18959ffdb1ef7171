//! The closed loop with a frame source and a command sink defined here (not
//! the simulator's): a fixed camera watching a still hand, and an ideal
//! actuator that records every command.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sinew_core::planner::{Planner, PlannerSettings, WarmStart};
use sinew_core::window::Weights;
use sinew_core::KinematicModel;
use sinew_io::landmarks::{Frame, Hand};
use sinew_io::ports::{CommandSink, FrameSource};
use sinew_models::TendonPccRobot;
use sinew_sim::closed_loop::{run_loop, Accumulator, LoopSettings};
use sinew_sim::synth::render;
use sinew_solvers::BandedIpm;
use sinew_vision::camera::{CameraConfig, CameraMount, Intrinsics, VisionSettings};
use sinew_vision::intent::IntentPipeline;

/// A still hand at `palm` (world) seen by a fixed camera, one frame per poll.
struct StillHand {
    camera: Isometry3<f64>,
    palm: Isometry3<f64>,
    intrinsics: Intrinsics,
    polls: usize,
}

impl FrameSource for StillHand {
    fn poll(&mut self, t: f64, _: &Isometry3<f64>, _: &[f64], out: &mut Vec<Frame>) {
        self.polls += 1;
        let cam_palm = self.camera.inverse() * self.palm;
        let landmarks = render(&self.intrinsics, &cam_palm, 0.08).expect("in view");
        out.push(Frame {
            t,
            width: self.intrinsics.width,
            height: self.intrinsics.height,
            hands: vec![Hand {
                right: true,
                score: 0.95,
                landmarks,
                world_landmarks: None,
            }],
            q: None,
        });
    }
    fn dropped(&self) -> usize {
        0
    }
}

/// Applies every command at once and records it.
struct Recorder {
    q: Vec<f64>,
    commands: Vec<Vec<f64>>,
}

impl CommandSink for Recorder {
    fn apply(&mut self, u: &[f64], _: f64) {
        self.commands.push(u.to_vec());
        self.q.copy_from_slice(u);
    }
    fn state(&self) -> &[f64] {
        &self.q
    }
}

#[test]
fn the_loop_runs_with_parts_defined_by_the_caller() {
    let robot = TendonPccRobot::paper();
    let intrinsics = Intrinsics {
        width: 1920,
        height: 1080,
        fx: 1400.0,
        fy: 1400.0,
        cx: 960.0,
        cy: 540.0,
        distortion: [0.0; 5],
    };
    // Camera at (0.9, 0, 0.4) looking along −x; the palm faces it.
    let camera = Isometry3::from_parts(
        Translation3::new(0.9, 0.0, 0.4),
        UnitQuaternion::from_euler_angles(
            -std::f64::consts::FRAC_PI_2,
            0.0,
            std::f64::consts::FRAC_PI_2,
        ),
    );
    let target = Vector3::new(0.25, 0.05, 0.45);
    let palm = Isometry3::from_parts(
        Translation3::from(target),
        camera.rotation * UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    );
    let config = CameraConfig {
        mount: CameraMount::World,
        pose: camera,
        intrinsics: intrinsics.clone(),
    };
    let mut source = StillHand {
        camera,
        palm,
        intrinsics,
        polls: 0,
    };
    let q0 = vec![0.3, 0.0, 0.3, 0.0, 0.3, 0.0];
    let mut sink = Recorder {
        q: q0.clone(),
        commands: Vec::new(),
    };
    let weights = Weights::uniform(6, 1e-7, 1.0, 1.0, 1e3, 0.1);
    let mut planner = Planner::paper(
        robot.clone(),
        BandedIpm::new(),
        10,
        PlannerSettings::default().with_warm_start(WarmStart::Shift),
        &weights,
    )
    .unwrap();
    let mut pipeline = IntentPipeline::new(
        config,
        VisionSettings::default(),
        sinew_core::estimator::EkfSettings::default(),
    );
    let settings = LoopSettings {
        dt: 1.0 / 30.0,
        actuator_lag: 0.0,
        warmup: 0.0,
        deadline: 1.0,
        terminal_tolerance: 0.03,
        terminal_sigma: 0.0,
        target_offset: Vector3::zeros(),
        time_offset: 0.0,
        look: None,
    };
    let mut acc = Accumulator::default();
    let steps = 90;
    let mut ticks = 0;
    run_loop(
        &settings,
        &mut planner,
        &mut pipeline,
        &mut source,
        &mut sink,
        None,
        steps,
        &mut acc,
        &mut || ticks += 1,
    );
    assert_eq!(source.polls, steps);
    assert_eq!(sink.commands.len(), steps);
    assert_eq!(ticks, steps);
    let result = acc.finish("still hand", robot.backbone_length());
    assert_eq!(result.steps, steps);
    assert_eq!(result.violations, 0);
    // No ground truth: the true error is missing, not zero.
    assert!(result.true_error_cm.is_none());
    // The tip reaches the (noise-free) palm and stays there.
    let tip = robot.tip_pose(&sink.q).unwrap().translation.vector;
    assert!(
        (tip - target).norm() < 0.005,
        "tip {tip:?} vs palm {target:?}"
    );
    // Every command within the curvature limits and the rate limits.
    let mut prev = q0;
    for u in &sink.commands {
        for s in 0..3 {
            assert!(robot.curvature(u, s).unwrap() <= 7.5 + 1e-9);
        }
        for (a, b) in u.iter().zip(&prev) {
            assert!(
                (a - b).abs() <= 1.5 / 30.0 + 1e-6,
                "command jump {}",
                (a - b).abs()
            );
        }
        prev = u.clone();
    }
}
