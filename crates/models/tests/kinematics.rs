//! Kinematics of tendon-driven PCC robots against an external fixture, closed
//! forms, and finite differences.

use nalgebra::{Matrix4, Vector3};
use proptest::prelude::*;
use sinew_core::{Jacobian6, KinematicModel};
use sinew_models::{evenly_spaced, Convention, RobotSpec, SegmentSpec, Tendon, TendonPccRobot};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

fn segment(length: f64, tendons: Vec<Tendon>) -> SegmentSpec {
    SegmentSpec {
        length,
        tendons,
        kappa_max: 50.0,
        tendon_travel: 0.05,
        max_bending_rate: 2.0,
    }
}

fn robot(lengths: &[f64], convention: Convention) -> TendonPccRobot {
    TendonPccRobot::new(RobotSpec {
        segments: lengths
            .iter()
            .map(|&l| segment(l, evenly_spaced(4, 0.01, FRAC_PI_4)))
            .collect(),
        base: nalgebra::Isometry3::identity(),
        convention,
    })
    .unwrap()
}

#[derive(serde::Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}
#[derive(serde::Deserialize)]
struct Case {
    segments: Vec<FixSeg>,
    tip_pose: [[f64; 4]; 4],
}
#[derive(serde::Deserialize)]
struct FixSeg {
    kappa: f64,
    phi: f64,
    length: f64,
}

#[test]
fn matches_crvistoolkit_fixture() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/data/pcc_crvistoolkit_2seg.json"
    ))
    .expect("fixture");
    let fixture: Fixture = serde_json::from_str(&text).unwrap();
    assert_eq!(fixture.cases.len(), 19);
    let mut worst = 0.0_f64;
    for (i, case) in fixture.cases.iter().enumerate() {
        let lengths: Vec<f64> = case.segments.iter().map(|s| s.length).collect();
        let r = robot(&lengths, Convention::TorsionFree);
        // kappa may be negative and phi outside ±π: θ = κL(cos φ, sin φ) covers both.
        let q: Vec<f64> = case
            .segments
            .iter()
            .flat_map(|s| {
                [
                    s.kappa * s.length * s.phi.cos(),
                    s.kappa * s.length * s.phi.sin(),
                ]
            })
            .collect();
        let t = r.tip_pose(&q).unwrap().to_homogeneous();
        let expected = Matrix4::from_fn(|a, b| case.tip_pose[a][b]);
        let err = (t - expected).abs().max();
        worst = worst.max(err);
        assert!(err < 1e-9, "case {i}: error {err:e}\n{t}\n{expected}");
    }
    eprintln!("worst fixture error {worst:e}");
}

#[test]
fn straight_pose_is_a_line() {
    let r = robot(&[0.2, 0.2, 0.2], Convention::TorsionFree);
    let t = r.tip_pose(&[0.0; 6]).unwrap();
    assert!((t.translation.vector - Vector3::new(0.0, 0.0, 0.6)).norm() < 1e-15);
    assert!(t.rotation.angle() < 1e-15);
}

#[test]
fn quarter_circle_bend() {
    let l = 0.2;
    let phi = FRAC_PI_2;
    for beta in [0.0, 0.3, -2.0] {
        let r = robot(&[l], Convention::TorsionFree);
        let t = r
            .tip_pose(&[phi * f64::cos(beta), phi * f64::sin(beta)])
            .unwrap();
        let planar = Vector3::new(l * (1.0 - phi.cos()) / phi, 0.0, l * phi.sin() / phi);
        let expected = Vector3::new(
            planar.x * f64::cos(beta),
            planar.x * f64::sin(beta),
            planar.z,
        );
        assert!(
            (t.translation.vector - expected).norm() < 1e-15,
            "beta {beta}"
        );
        // The tip tangent (z axis) is horizontal after a 90° bend.
        let tangent = t.rotation * Vector3::z();
        assert!(tangent.z.abs() < 1e-15);
    }
}

#[test]
fn paper_convention_matches_eq10_literally() {
    let (l, kappa, beta) = (0.2_f64, 4.0_f64, 0.7_f64);
    let phi = kappa * l;
    let r = robot(&[l], Convention::PaperEq10);
    let t = r
        .tip_pose(&[phi * beta.cos(), phi * beta.sin()])
        .unwrap()
        .to_homogeneous();
    let (cb, sb, cp, sp) = (beta.cos(), beta.sin(), phi.cos(), phi.sin());
    #[rustfmt::skip]
    let eq10 = Matrix4::new(
        cb * cp, -sb, cb * sp, cb * (1.0 - cp) / kappa,
        sb * cp,  cb, sb * sp, sb * (1.0 - cp) / kappa,
        -sp,     0.0, cp,      sp / kappa,
        0.0,     0.0, 0.0,     1.0);
    assert!((t - eq10).abs().max() < 1e-14, "{t}\n{eq10}");
}

#[test]
fn base_pose_is_applied() {
    let mut spec = RobotSpec {
        segments: vec![segment(0.2, evenly_spaced(4, 0.01, FRAC_PI_4))],
        base: nalgebra::Isometry3::identity(),
        convention: Convention::TorsionFree,
    };
    spec.base = nalgebra::Isometry3::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(PI, 0.0, 0.0));
    let r = TendonPccRobot::new(spec).unwrap();
    let t = r.tip_pose(&[0.0, 0.0]).unwrap();
    assert!((t.translation.vector - Vector3::new(1.0, 2.0, 2.8)).norm() < 1e-14);
}

fn layout(count: usize, seed: u64) -> Vec<Tendon> {
    // Uneven angles and radii, deterministic from the seed.
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..count)
        .map(|j| Tendon {
            angle: (j as f64 + 0.4 * (next() - 0.5)) * std::f64::consts::TAU / count as f64,
            radius: 0.006 + 0.008 * next(),
        })
        .collect()
}

proptest! {
    #[test]
    fn tendon_round_trip(count in 3usize..=8, seed in any::<u64>(),
                         q in proptest::collection::vec(-1.5f64..1.5, 6)) {
        let segments = (0..3).map(|s| segment(0.15 + 0.05 * s as f64, layout(count, seed.wrapping_add(s)))).collect();
        let r = TendonPccRobot::new(RobotSpec { segments, base: nalgebra::Isometry3::identity(), convention: Convention::TorsionFree }).unwrap();
        let lengths = r.tendon_lengths(&q).unwrap();
        let back = r.configuration_from_tendon_lengths(&lengths).unwrap();
        for (a, b) in q.iter().zip(&back) {
            prop_assert!((a - b).abs() < 1e-10, "{q:?} -> {back:?}");
        }
    }

    #[test]
    fn axial_length_change_is_ignored(q in proptest::collection::vec(-1.0f64..1.0, 2), axial in -0.01f64..0.01) {
        let r = robot(&[0.2], Convention::TorsionFree);
        let mut lengths = r.tendon_lengths(&q).unwrap();
        lengths[0].iter_mut().for_each(|l| *l += axial);
        let back = r.configuration_from_tendon_lengths(&lengths).unwrap();
        prop_assert!((back[0] - q[0]).abs() < 1e-10 && (back[1] - q[1]).abs() < 1e-10);
    }

    #[test]
    fn jacobian_matches_central_differences(q in proptest::collection::vec(-2.0f64..2.0, 6), scale in prop_oneof![Just(1.0), Just(1e-9), Just(0.0), 0.0f64..1.0]) {
        let q: Vec<f64> = q.iter().map(|v| v * scale).collect();
        check_jacobian(&robot(&[0.2, 0.15, 0.1], Convention::TorsionFree), &q, 1e-7);
    }

    #[test]
    fn paper_convention_jacobian_away_from_straight(q in proptest::collection::vec(0.2f64..2.0, 6)) {
        check_jacobian(&robot(&[0.2, 0.15, 0.1], Convention::PaperEq10), &q, 1e-6);
    }
}

fn check_jacobian(r: &TendonPccRobot, q: &[f64], tol: f64) {
    let n = r.dof();
    let mut jac = Jacobian6::zeros(n);
    let t0 = r.tip_pose_jacobian(q, &mut jac).unwrap();
    assert!(
        (t0.to_homogeneous() - r.tip_pose(q).unwrap().to_homogeneous())
            .abs()
            .max()
            < 1e-14
    );
    let h = 1e-6;
    for k in 0..n {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[k] += h;
        qm[k] -= h;
        let tp = r.tip_pose(&qp).unwrap();
        let tm = r.tip_pose(&qm).unwrap();
        let dp = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        // Angular velocity from the rotation difference: (Rp Rmᵀ) ≈ exp(2h[ω]×).
        let dr = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
        for i in 0..3 {
            assert!(
                (jac[(i, k)] - dp[i]).abs() < tol,
                "linear ({i},{k}) at {q:?}: {} vs {}",
                jac[(i, k)],
                dp[i]
            );
            assert!(
                (jac[(3 + i, k)] - dr[i]).abs() < tol,
                "angular ({i},{k}) at {q:?}: {} vs {}",
                jac[(3 + i, k)],
                dr[i]
            );
        }
    }
}

#[test]
fn jacobian_exactly_straight_and_tiny() {
    let r = robot(&[0.2, 0.2, 0.2], Convention::TorsionFree);
    check_jacobian(&r, &[0.0; 6], 1e-8);
    check_jacobian(&r, &[1e-9, -1e-9, 0.0, 1e-9, 1e-10, 0.0], 1e-8);
}

#[test]
fn backbone_ends_at_tip() {
    let r = robot(&[0.2, 0.15], Convention::TorsionFree);
    let q = [0.3, -0.8, 1.2, 0.1];
    let mut poses = Vec::new();
    r.backbone_poses(&q, 7, &mut poses).unwrap();
    assert_eq!(poses.len(), 1 + 2 * 7);
    let tip = r.tip_pose(&q).unwrap();
    assert!((poses.last().unwrap().translation.vector - tip.translation.vector).norm() < 1e-15);
    // Consecutive samples are a chord of an arc shorter than the arc length.
    for w in poses.windows(2) {
        let d = (w[1].translation.vector - w[0].translation.vector).norm();
        assert!(d <= 0.2 / 7.0 + 1e-12 && d > 0.0);
    }
}

#[test]
fn curvature_gradient_and_limits() {
    let r = robot(&[0.2, 0.1], Convention::TorsionFree);
    let q = [0.3, 0.4, 0.0, 0.0];
    assert!((r.curvature(&q, 0).unwrap() - 2.5).abs() < 1e-14);
    let mut g = [0.0; 4];
    r.curvature_gradient(&q, 0, &mut g).unwrap();
    assert!((g[0] - 0.3 / 0.5 / 0.2).abs() < 1e-14 && (g[1] - 0.4 / 0.5 / 0.2).abs() < 1e-14);
    r.curvature_gradient(&q, 1, &mut g).unwrap();
    assert_eq!(g, [0.0; 4]);
    assert!(r.curvature(&q, 2).is_err());
    assert!(r.tip_pose(&q[..3]).is_err());
    // Actuator map is the derivative of the displacements.
    let m = r.actuator_count();
    assert_eq!(m, 8);
    let mut a = vec![0.0; m];
    let mut jac = vec![0.0; m * 4];
    r.actuator_displacements(&q, &mut a).unwrap();
    r.actuator_jacobian(&q, &mut jac).unwrap();
    for i in 0..m {
        let lin: f64 = (0..4).map(|k| jac[i * 4 + k] * q[k]).sum();
        assert!((lin - a[i]).abs() < 1e-15);
    }
}
