//! Palm geometry, EKF consistency, gating and landmark-stream robustness.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sinew_core::estimator::{
    chi_square_quantile, EkfSettings, Estimator, PoseEkf, TargetMeasurement, UpdateOutcome,
};
use sinew_core::KinematicModel;
use sinew_io::landmarks::{Hand, LandmarkReader};
use sinew_io::scenario::NoiseModel;
use sinew_io::{CameraConfig, CameraMount, Config, Intrinsics};
use sinew_sim::synth::{render, SyntheticCamera};
use sinew_vision::camera::{camera_pose, palm_from_landmarks, to_world, VisionSettings};
use std::path::Path;

fn intrinsics(distortion: [f64; 5]) -> Intrinsics {
    Intrinsics {
        width: 1920,
        height: 1080,
        fx: 1400.0,
        fy: 1390.0,
        cx: 955.0,
        cy: 545.0,
        distortion,
    }
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn random_palm(rng: &mut ChaCha8Rng, depth: f64) -> Isometry3<f64> {
    // Palm roughly facing the camera (its normal against the optical axis),
    // tilted up to ±35° and rotated in-plane at random.
    let face = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let tilt = UnitQuaternion::from_euler_angles(
        0.6 * (rng.random::<f64>() - 0.5) * 2.0,
        0.6 * (rng.random::<f64>() - 0.5) * 2.0,
        std::f64::consts::PI * (rng.random::<f64>() - 0.5) * 2.0,
    );
    let p = Vector3::new(
        0.15 * (rng.random::<f64>() - 0.5),
        0.1 * (rng.random::<f64>() - 0.5),
        depth,
    );
    Isometry3::from_parts(Translation3::from(p), face * tilt)
}

#[test]
fn palm_pose_is_recovered_from_noise_free_landmarks_world_camera() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for distortion in [[0.0; 5], [-0.12, 0.05, 0.001, -0.0005, 0.0]] {
        let intr = intrinsics(distortion);
        let vs = VisionSettings::default();
        for _ in 0..200 {
            let cam_palm = random_palm(&mut rng, 0.5);
            let lm = render(&intr, &cam_palm, vs.nominal_hand_width).unwrap();
            let hand = Hand {
                right: true,
                score: 1.0,
                landmarks: lm,
                world_landmarks: None,
            };
            let obs = palm_from_landmarks(&hand, &intr, &vs).unwrap();
            let err = (obs.position - cam_palm.translation.vector).norm();
            assert!(err < 1e-3, "position error {err} m");
            let ang = obs.orientation.angle_to(&cam_palm.rotation);
            assert!(ang < 1e-3_f64.max(0.02), "orientation error {ang} rad");
        }
    }
}

#[test]
fn palm_position_is_recovered_through_a_tip_mounted_camera() {
    let cfg = Config::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/paper.toml"
    )))
    .unwrap();
    let camera = cfg.camera.clone().unwrap();
    assert_eq!(camera.mount, CameraMount::Tip);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..50 {
        let q: Vec<f64> = (0..6).map(|_| 0.8 * (rng.random::<f64>() - 0.5)).collect();
        let world_cam = camera_pose(&camera, &cfg.robot, &q).unwrap();
        let cam_palm = random_palm(&mut rng, 0.5);
        let world_palm = world_cam * cam_palm;
        let lm = render(&camera.intrinsics, &cam_palm, cfg.vision.nominal_hand_width).unwrap();
        let hand = Hand {
            right: false,
            score: 1.0,
            landmarks: lm,
            world_landmarks: None,
        };
        let obs = palm_from_landmarks(&hand, &camera.intrinsics, &cfg.vision).unwrap();
        let m = to_world(&obs, &world_cam, 0.0);
        let err = (m.position - world_palm.translation.vector).norm();
        assert!(err < 1e-3, "world position error {err} m at q {q:?}");
        // The tip camera moves with the robot: the same image gives another
        // world point at another configuration.
        let other = camera_pose(&camera, &cfg.robot, &[0.0; 6]).unwrap();
        assert!(
            (to_world(&obs, &other, 0.0).position - m.position).norm() > 1e-3
                || q.iter().all(|v| v.abs() < 1e-3)
        );
    }
    // A world-fixed camera ignores the configuration.
    let fixed = CameraConfig {
        mount: CameraMount::World,
        ..camera
    };
    assert_eq!(
        camera_pose(&fixed, &cfg.robot, &[0.3; 6]),
        camera_pose(&fixed, &cfg.robot, &[0.0; 6])
    );
    let _ = cfg.robot.dof();
}

/// Monte-Carlo NEES of the position estimate on a white-acceleration truth
/// (the filter's own process model) with the filter's measurement noise.
#[test]
fn ekf_is_consistent_and_beats_the_raw_measurements() {
    let settings = EkfSettings {
        accel_noise: 0.5,
        // (This truth's velocity random-walks past any hand's speed.)
        max_speed: f64::INFINITY,
        ..EkfSettings::default()
    };
    let (runs, steps, dt): (usize, usize, f64) = (50, 200, 1.0 / 30.0);
    let sigma = Vector3::new(0.003, 0.003, 0.02); // m, depth noisier
    let cov = Matrix3::from_diagonal(&sigma.component_mul(&sigma));
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut nees, mut count) = (0.0, 0usize);
    let (mut raw_sq, mut filt_sq) = (0.0, 0.0);
    for _ in 0..runs {
        let mut f = PoseEkf::new(EkfSettings {
            gate_probability: 1.0 - 1e-12,
            ..settings
        });
        let (mut p, mut v) = (Vector3::new(0.3, 0.0, 0.5), Vector3::new(0.05, -0.02, 0.0));
        for k in 0..steps {
            // Exact discretization of white acceleration over dt.
            let (a, b) = (gauss(&mut rng), gauss(&mut rng));
            for i in 0..3 {
                let (a, b) = if i == 0 {
                    (a, b)
                } else {
                    (gauss(&mut rng), gauss(&mut rng))
                };
                let s = settings.accel_noise;
                let dv = s * dt.sqrt() * a;
                let dp = s * dt.powf(1.5) * (0.5 * a + b / (2.0 * 3f64.sqrt()));
                p[i] += v[i] * dt + dp;
                v[i] += dv;
            }
            let t = k as f64 * dt;
            let y = p + Vector3::new(
                sigma.x * gauss(&mut rng),
                sigma.y * gauss(&mut rng),
                sigma.z * gauss(&mut rng),
            );
            let m = TargetMeasurement {
                t,
                position: y,
                position_cov: cov,
                orientation: None,
            };
            f.update(&m);
            if k >= 20 {
                let s = f.state().unwrap();
                let e = s.position - p;
                let pc = s.covariance.fixed_view::<3, 3>(0, 0).into_owned();
                nees += (e.transpose() * pc.try_inverse().unwrap() * e)[(0, 0)];
                count += 1;
                raw_sq += (y - p).norm_squared();
                filt_sq += e.norm_squared();
            }
        }
    }
    let mean = nees / count as f64;
    let dof = 3 * count;
    // 95 % band of the mean NEES (N·K samples of a 3-dof chi-square).
    let (lo, hi) = (
        chi_square_quantile(dof, 0.025) / count as f64,
        chi_square_quantile(dof, 0.975) / count as f64,
    );
    eprintln!(
        "mean NEES {mean:.3} in [{lo:.3}, {hi:.3}]; rms raw {:.4} m, filtered {:.4} m",
        (raw_sq / count as f64).sqrt(),
        (filt_sq / count as f64).sqrt()
    );
    assert!(
        mean >= lo && mean <= hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
    assert!(filt_sq < 0.5 * raw_sq);
}

#[test]
fn gating_rejects_outliers_and_keeps_clean_frames() {
    // A long run of a hand moving on a circle, seen by a world camera with
    // the default noise model; depth outliers injected at 2 %.
    let intr = intrinsics([0.0; 5]);
    let noise = NoiseModel {
        outlier_probability: 0.02,
        drop_probability: 0.0,
        ..NoiseModel::default()
    };
    let mut cam = SyntheticCamera::new(intr.clone(), noise, 0.08, 5);
    let vs = VisionSettings::default();
    let mut f = PoseEkf::new(EkfSettings::default());
    let face = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let (mut outliers, mut outliers_rejected, mut clean, mut clean_rejected) = (0, 0, 0, 0);
    for k in 0..6000 {
        let t = k as f64 / 30.0;
        let a = std::f64::consts::TAU * t / 6.0;
        let pose =
            Isometry3::from_parts(Translation3::new(0.08 * a.cos(), 0.08 * a.sin(), 0.5), face);
        let (frame, fate) = cam.frame(t, &pose, None);
        let Some(h) = frame.hands.first() else {
            continue;
        };
        let obs = palm_from_landmarks(h, &intr, &vs).unwrap();
        let out = f.update(&to_world(&obs, &Isometry3::identity(), t));
        let rejected = matches!(out, UpdateOutcome::Rejected { .. });
        if std::env::var_os("GATE_DEBUG").is_some() && fate == sinew_sim::synth::FrameFate::Outlier
        {
            eprintln!("outlier {out:?} z {:.3}", obs.position.z);
        }
        if k < 30 {
            continue; // converge first
        }
        match fate {
            sinew_sim::synth::FrameFate::Outlier => {
                outliers += 1;
                outliers_rejected += rejected as usize;
            }
            _ => {
                clean += 1;
                clean_rejected += rejected as usize;
            }
        }
    }
    let clean_rate = clean_rejected as f64 / clean as f64;
    eprintln!("outliers rejected {outliers_rejected}/{outliers}; clean frames rejected {clean_rejected}/{clean} ({:.3} %)", 100.0 * clean_rate);
    assert!(outliers > 50);
    assert!(outliers_rejected as f64 >= 0.95 * outliers as f64);
    assert!(clean_rate <= 0.005, "clean rejection rate {clean_rate}");
}

#[test]
fn malformed_lines_are_skipped_counted_and_reported() {
    let good = |t: f64| {
        let lm = vec![[0.5, 0.5, 0.0]; 21];
        serde_json::json!({"t": t, "width": 1920, "height": 1080, "hands": [{"handedness": "Right", "score": 0.9, "landmarks": lm}]}).to_string()
    };
    let lines = [
        good(0.0),
        "{not json".to_string(),
        serde_json::json!({"t": 0.1, "width": 1920, "height": 1080, "hands": [{"handedness": "Right", "score": 0.9, "landmarks": vec![[0.5, 0.5, 0.0]; 20]}]}).to_string(),
        good(0.2).replace("0.5,0.5", "NaN,0.5"),
        serde_json::json!({"t": 0.3, "width": 0, "height": 1080}).to_string(),
        good(-0.1),
        serde_json::json!({"t": 0.4, "width": 1920, "height": 1080, "hands": [{"handedness": "Middle", "score": 0.9, "landmarks": vec![[0.5, 0.5, 0.0]; 21]}]}).to_string(),
        serde_json::json!({"t": 0.45, "width": 1920, "height": 1080, "hands": [{"handedness": "Left", "score": 1.5, "landmarks": vec![[0.5, 0.5, 0.0]; 21]}]}).to_string(),
        "".to_string(),
        serde_json::json!({"t": 0.5, "width": 1920, "height": 1080, "hands": []}).to_string(),
        good(0.6),
    ];
    let text = lines.join("\n");
    let mut reader = LandmarkReader::new(text.as_bytes());
    let frames: Vec<_> = reader.by_ref().collect();
    assert_eq!(
        frames.iter().map(|f| f.t).collect::<Vec<_>>(),
        vec![0.0, 0.5, 0.6]
    );
    assert!(frames[1].hands.is_empty());
    let skipped: Vec<(usize, &str)> = reader
        .skipped
        .iter()
        .map(|s| (s.line, s.reason.as_str()))
        .collect();
    let expect = [
        (2, "bad JSON"),
        (3, "needs 21 points"),
        (4, "bad JSON"),
        (5, "positive pixel count"),
        (6, "does not increase"),
        (7, "handedness"),
        (8, "score"),
    ];
    assert_eq!(skipped.len(), expect.len(), "{skipped:?}");
    for ((line, reason), (el, er)) in skipped.iter().zip(expect) {
        assert_eq!(*line, el);
        assert!(reason.contains(er), "line {line}: {reason:?} lacks {er:?}");
    }
}

/// Issue 13: the synthetic camera has a field of view and a detection model.
/// Table: palm pose (camera ← palm) → detected, or why not.
#[test]
fn the_synthetic_camera_detects_only_hands_in_view() {
    use sinew_sim::synth::{visible, FrameFate};
    let intr = intrinsics([0.0; 5]);
    let face = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let at = |x: f64, y: f64, z: f64, rot: UnitQuaternion<f64>| {
        Isometry3::from_parts(Translation3::new(x, y, z), rot)
    };
    let edge_on = face * UnitQuaternion::from_euler_angles(0.0, 1.45, 0.0);
    // (pose, expected: Ok, or Err(centre outside))
    let cases = [
        (at(0.0, 0.0, 0.5, face), Ok(())),
        (at(0.6, 0.0, 0.5, face), Err(true)), // far right: centre outside
        (at(0.0, -0.5, 0.5, face), Err(true)), // above the image
        (at(0.335, 0.0, 0.5, face), Err(false)), // two palm landmarks out
        (at(0.0, 0.0, 0.5, edge_on), Err(false)), // seen edge-on (83°)
        (at(0.0, 0.0, 9.0, face), Err(false)), // 12 px wide: too far
    ];
    for (i, (pose, want)) in cases.iter().enumerate() {
        let lm = render(&intr, pose, 0.08).expect("in front of the camera");
        assert_eq!(visible(&intr, pose, &lm), *want, "case {i}");
        let mut cam = SyntheticCamera::new(
            intr.clone(),
            NoiseModel {
                drop_probability: 0.0,
                outlier_probability: 0.0,
                ..NoiseModel::default()
            },
            0.08,
            1,
        );
        let (frame, fate) = cam.frame(0.0, pose, None);
        match want {
            Ok(()) => assert_eq!(
                (frame.hands.len(), fate),
                (1, FrameFate::Detected),
                "case {i}"
            ),
            Err(c) => {
                assert!(
                    frame.hands.is_empty(),
                    "case {i}: a hand out of view was detected"
                );
                assert_eq!(
                    fate,
                    FrameFate::OutOfView { centre_outside: *c },
                    "case {i}"
                );
            }
        }
    }
}

/// Issue 13: every scenario and run draws its own noise; a scenario draws
/// the same noise alone as with others.
#[test]
fn noise_streams_are_independent_per_scenario() {
    use sinew_sim::noise_seed;
    let names = [
        "circle-yz",
        "circle-xy",
        "vertical-plane",
        "horizontal-plane",
    ];
    let mut seeds: Vec<u64> = names.iter().map(|n| noise_seed(1, n, 0)).collect();
    seeds.push(noise_seed(1, "circle-yz", 1));
    seeds.push(noise_seed(2, "circle-yz", 0));
    let mut unique = seeds.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), seeds.len(), "{seeds:?}");
    assert_eq!(noise_seed(1, "circle-yz", 0), seeds[0], "deterministic");
}
