//! Write a synthetic MediaPipe landmark stream (JSON lines) of a palm moving
//! on a circle in the world yz-plane, seen by a world-fixed camera, and the
//! matching configuration file. This is how `tests/data/circle_yz.*` were
//! made:
//!
//! `cargo run --example synth_landmarks -- tests/data/circle_yz`
//!
//! Circle: centre (0.30, 0.00, 0.35) m, radius 0.08 m, period 6 s, 12 s at
//! 30 fps. Camera at (0.90, −0.10, 0.25) m looking along −x (image right =
//! +y, image down = −z), 1080p, f = 1400 px. Noise (seed 2026): 3 px landmark
//! noise (MediaPipe's jitter at 1080p is a few pixels), 4 % hand-size jitter,
//! 2 % dropped frames, 1 % depth outliers (hand size off by 1.3–1.6×).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use sinew::io::landmarks::frame_json;
use sinew::io::scenario::NoiseModel;
use sinew::sim::synth::{Circle, SyntheticCamera};
use sinew::vision::camera::Intrinsics;
use std::io::Write;

fn main() -> std::io::Result<()> {
    let stem = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "circle_yz".into());
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        Vector3::y(),
        -Vector3::z(),
        -Vector3::x(),
    ]));
    let world_cam = Isometry3::from_parts(
        Translation3::new(0.90, -0.10, 0.25),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    let (roll, pitch, yaw) = world_cam.rotation.euler_angles();
    let intr = Intrinsics {
        width: 1920,
        height: 1080,
        fx: 1400.0,
        fy: 1400.0,
        cx: 960.0,
        cy: 540.0,
        distortion: [0.0; 5],
    };
    let circle = Circle {
        centre: Vector3::new(0.30, 0.0, 0.35),
        radius: 0.08,
        period: 6.0,
        u: Vector3::y(),
        v: Vector3::z(),
    };
    let noise = NoiseModel {
        pixel_std: 3.0,
        width_jitter: 0.04,
        ..NoiseModel::default()
    };
    let mut cam = SyntheticCamera::new(intr.clone(), noise, 0.08, 2026);
    // Palm facing the camera, fingers up.
    let cam_palm_rot = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let mut out = std::fs::File::create(format!("{stem}.jsonl"))?;
    let inv = world_cam.inverse();
    for k in 0..360 {
        let t = k as f64 / 30.0;
        let p_cam = inv.transform_point(&circle.at(t).into()).coords;
        let pose = Isometry3::from_parts(Translation3::from(p_cam), cam_palm_rot);
        let (frame, _) = cam.frame(t, &pose, None);
        writeln!(out, "{}", frame_json(&frame))?;
    }
    let robot =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/paper.toml"))?;
    let robot_part = robot
        .split("\n# Eye-in-hand camera")
        .next()
        .unwrap_or(&robot);
    let toml = format!(
        "# Synthetic circle fixture (examples/synth_landmarks.rs): the paper's robot\n# with a world-fixed camera at (0.90, -0.10, 0.25) m looking along -x.\n{robot_part}\n[camera]\nmount = \"world\"\nposition = [0.90, -0.10, 0.25]\nrpy = [{roll:.17}, {pitch:.17}, {yaw:.17}]\nwidth = 1920\nheight = 1080\nfx = 1400.0\nfy = 1400.0\ncx = 960.0\ncy = 540.0\n\n[vision]\nnominal_hand_width = 0.08\npixel_noise = 3.0\nhand_width_noise = 0.04\n\n[estimator]\naccel_noise = 0.3\ngate_probability = 0.999\n"
    );
    std::fs::write(format!("{stem}.toml"), toml)?;
    println!("wrote {stem}.jsonl (360 frames) and {stem}.toml");
    Ok(())
}
