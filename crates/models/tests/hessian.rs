//! Second derivatives of the tip position (`tip_position_hessian`,
//! `tip_position_jacobian_hessian`) and of points fixed in the tip frame
//! (`tip_point_hessian`, a rigid tool's tip) against differences of the
//! analytic Jacobian, closed forms at the straight pose, and the first-order
//! API.
//!
//! Reference: `H[:, a, b]` is compared with Richardson-extrapolated central
//! differences of column `a` of the analytic position Jacobian (rows 0–2 of
//! `tip_pose_jacobian`) along `q_b`, steps `h` and `h/2` with `h = 1e-3`:
//! truncation error O(h⁴) ≈ 1e-12 and rounding ≈ 1e-16·|J|/h ≈ 1e-13 for
//! robots of at most 1.2 m. The tolerance is [`FD_TOL`] absolute, in m/rad²
//! ([`PAPER_FD_TOL`] for the paper convention, whose higher derivatives grow
//! like inverse powers of φ); Hessian entries are O(0.01–1), so a missing or wrong term of
//! size above 1e-10 fails. Observed worst over 2000 proptest cases: 1.1e-12
//! (torsion-free), 6.3e-11 (paper convention, |θ components| ≥ 0.2).

use nalgebra::{Isometry3, Matrix3, Vector3};
use proptest::prelude::*;
use sinew_core::{Jacobian6, KinematicModel, ModelError};
use sinew_models::{evenly_spaced, Convention, RigidTool, RobotSpec, SegmentSpec, TendonPccRobot};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::f64::consts::FRAC_PI_4;

/// Counts heap allocations per thread, to check that the second-order
/// evaluation allocates nothing.
struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

/// Hessian against Richardson differences of the analytic Jacobian [m/rad²].
const FD_TOL: f64 = 1e-10;
/// The same for the paper convention away from the straight pose.
const PAPER_FD_TOL: f64 = 1e-9;
/// Jacobian of the one-pass variant against `tip_pose_jacobian` [m/rad],
/// times `max(1, largest angular-velocity entry)`: `tip_pose_jacobian` forms
/// `v = R∂p − ω×o + ω×p_tip`, which rounds at `ε·|ω|·|p_tip|`; `|ω| ≤ ~1` in
/// the torsion-free convention but grows like `1/φ` for the paper convention
/// near the straight pose.
const JAC_TOL: f64 = 1e-14;
/// Position against `tip_pose` [m].
const POS_TOL: f64 = 1e-15;
/// Closed forms at the straight pose [m/rad²].
const STRAIGHT_TOL: f64 = 1e-15;

fn segment(length: f64) -> SegmentSpec {
    SegmentSpec {
        length,
        tendons: evenly_spaced(4, 0.01, FRAC_PI_4),
        kappa_max: 50.0,
        tendon_travel: 0.05,
        max_bending_rate: 2.0,
    }
}

fn robot(lengths: &[f64], convention: Convention, base: Isometry3<f64>) -> TendonPccRobot {
    TendonPccRobot::new(RobotSpec {
        segments: lengths.iter().map(|&l| segment(l)).collect(),
        base,
        convention,
    })
    .unwrap()
}

fn some_base() -> Isometry3<f64> {
    Isometry3::new(Vector3::new(0.4, -1.2, 2.5), Vector3::new(0.9, -2.1, 0.6))
}

/// Hessian from `tip_position_hessian`, buffer pre-filled with NaN so that an
/// entry left unwritten shows.
fn hessian(r: &TendonPccRobot, q: &[f64]) -> (Vector3<f64>, Vec<f64>) {
    let n = r.dof();
    let mut h = vec![f64::NAN; 3 * n * n];
    let p = r.tip_position_hessian(q, &mut h).unwrap();
    assert!(h.iter().all(|v| v.is_finite()), "unwritten entry at {q:?}");
    (p, h)
}

/// Rows 0–2 of `tip_pose_jacobian`, 3×n row-major.
fn position_jacobian(r: &TendonPccRobot, q: &[f64]) -> Vec<f64> {
    let n = r.dof();
    let mut jac = Jacobian6::zeros(n);
    r.tip_pose_jacobian(q, &mut jac).unwrap();
    let mut out = vec![0.0; 3 * n];
    for d in 0..3 {
        for a in 0..n {
            out[d * n + a] = jac[(d, a)];
        }
    }
    out
}

/// Richardson-extrapolated central differences of the analytic Jacobian,
/// laid out like the Hessian. Only the columns `b` in `dirs` are filled.
fn differenced_hessian(r: &TendonPccRobot, q: &[f64], dirs: &[usize]) -> Vec<f64> {
    let n = r.dof();
    let step = |b: usize, h: f64| {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[b] += h;
        qm[b] -= h;
        let (jp, jm) = (position_jacobian(r, &qp), position_jacobian(r, &qm));
        jp.iter()
            .zip(&jm)
            .map(|(p, m)| (p - m) / (2.0 * h))
            .collect::<Vec<_>>()
    };
    let h = 1e-3;
    let mut out = vec![f64::NAN; 3 * n * n];
    for &b in dirs {
        let (d1, d2) = (step(b, h), step(b, 0.5 * h));
        for d in 0..3 {
            for a in 0..n {
                let i = d * n + a;
                out[(d * n + a) * n + b] = (4.0 * d2[i] - d1[i]) / 3.0;
            }
        }
    }
    out
}

/// Richardson differences (as [`differenced_hessian`], every column) of the
/// analytic Jacobian of the point fixed at `offset` in the tip frame of
/// `model`: `v + ω × (R·offset)` from `tip_pose_jacobian`.
fn differenced_point_hessian<M: KinematicModel>(
    model: &M,
    q: &[f64],
    offset: &Vector3<f64>,
) -> Vec<f64> {
    let n = model.dof();
    let point_jac = |q: &[f64]| {
        let mut jac = Jacobian6::zeros(n);
        let pose = model.tip_pose_jacobian(q, &mut jac).unwrap();
        let arm = pose.rotation * offset;
        let mut out = vec![0.0; 3 * n];
        for a in 0..n {
            let v = Vector3::new(jac[(0, a)], jac[(1, a)], jac[(2, a)]);
            let w = Vector3::new(jac[(3, a)], jac[(4, a)], jac[(5, a)]);
            let c = v + w.cross(&arm);
            for d in 0..3 {
                out[d * n + a] = c[d];
            }
        }
        out
    };
    let step = |b: usize, h: f64| {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[b] += h;
        qm[b] -= h;
        let (jp, jm) = (point_jac(&qp), point_jac(&qm));
        jp.iter()
            .zip(&jm)
            .map(|(p, m)| (p - m) / (2.0 * h))
            .collect::<Vec<_>>()
    };
    let h = 1e-3;
    let mut out = vec![f64::NAN; 3 * n * n];
    for b in 0..n {
        let (d1, d2) = (step(b, h), step(b, 0.5 * h));
        for i in 0..3 * n {
            let (d, a) = (i / n, i % n);
            out[(d * n + a) * n + b] = (4.0 * d2[i] - d1[i]) / 3.0;
        }
    }
    out
}

/// `hess` (every entry written, symmetric) against `fd` within `tol`;
/// returns the largest error.
fn check_point(hess: &[f64], fd: &[f64], n: usize, tol: f64, what: &str) -> f64 {
    let mut worst = 0.0_f64;
    for d in 0..3 {
        for a in 0..n {
            for b in 0..n {
                let i = (d * n + a) * n + b;
                assert!(hess[i].is_finite(), "{what}: entry {i} unwritten");
                assert_eq!(hess[i], hess[(d * n + b) * n + a], "{what}: symmetry");
                let err = (hess[i] - fd[i]).abs();
                worst = worst.max(err);
                assert!(
                    err <= tol,
                    "{what}: H[{d}][{a}][{b}] {} vs {} ({err:e})",
                    hess[i],
                    fd[i]
                );
            }
        }
    }
    worst
}

/// Largest |H − differences| over the columns in `dirs`; panics above `tol`.
fn check_against_differences(r: &TendonPccRobot, q: &[f64], dirs: &[usize], tol: f64) -> f64 {
    let n = r.dof();
    let (_, h) = hessian(r, q);
    let fd = differenced_hessian(r, q, dirs);
    let mut worst = 0.0_f64;
    for d in 0..3 {
        for a in 0..n {
            for &b in dirs {
                let i = (d * n + a) * n + b;
                let err = (h[i] - fd[i]).abs();
                worst = worst.max(err);
                assert!(
                    err <= tol,
                    "H[{d}][{a}][{b}] at {q:?}: {} vs differences {} (error {err:e})",
                    h[i],
                    fd[i]
                );
            }
        }
    }
    worst
}

fn all_dirs(r: &TendonPccRobot) -> Vec<usize> {
    (0..r.dof()).collect()
}

/// Checks of the first-order outputs, symmetry and the one-pass variant.
fn check_consistency(r: &TendonPccRobot, q: &[f64]) {
    let n = r.dof();
    let (p, h) = hessian(r, q);
    let tip = r.tip_pose(q).unwrap().translation.vector;
    assert!((p - tip).amax() <= POS_TOL, "position {p} vs {tip}");
    let mut jac = vec![f64::NAN; 3 * n];
    let mut h2 = vec![f64::NAN; 3 * n * n];
    let p2 = r
        .tip_position_jacobian_hessian(q, &mut jac, &mut h2)
        .unwrap();
    assert_eq!(p, p2);
    assert_eq!(h, h2, "the two variants give the same Hessian");
    let reference = position_jacobian(r, q);
    let mut full = Jacobian6::zeros(n);
    r.tip_pose_jacobian(q, &mut full).unwrap();
    let omega = full.fixed_rows::<3>(3).amax();
    let tol = JAC_TOL * omega.max(1.0);
    for (i, (a, b)) in jac.iter().zip(&reference).enumerate() {
        assert!((a - b).abs() <= tol, "J entry {i}: {a} vs {b} at {q:?}");
    }
    for d in 0..3 {
        for a in 0..n {
            for b in 0..n {
                assert_eq!(h[(d * n + a) * n + b], h[(d * n + b) * n + a], "symmetry");
            }
        }
    }
}

/// Closed form at the straight pose (all θ = 0) in the base frame: with `D_s`
/// the backbone length after segment `s`, `∂²z/∂θ_{s,k}² = −(L_s/3 + D_s)`,
/// `∂²z/∂θ_{s,k}∂θ_{t,k} = −(L_t/2 + D_t)` for `s < t`, all else 0.
fn straight_closed_form(lengths: &[f64], base: &Isometry3<f64>) -> Vec<f64> {
    let n = 2 * lengths.len();
    let after = |s: usize| lengths[s + 1..].iter().sum::<f64>();
    let mut local = vec![Vector3::zeros(); n * n];
    for s in 0..lengths.len() {
        for t in s..lengths.len() {
            let z = if s == t {
                -(lengths[s] / 3.0 + after(s))
            } else {
                -(lengths[t] / 2.0 + after(t))
            };
            for k in 0..2 {
                local[(2 * s + k) * n + 2 * t + k] = Vector3::new(0.0, 0.0, z);
                local[(2 * t + k) * n + 2 * s + k] = Vector3::new(0.0, 0.0, z);
            }
        }
    }
    let rot: Matrix3<f64> = base.rotation.to_rotation_matrix().into_inner();
    let mut out = vec![0.0; 3 * n * n];
    for (ab, v) in local.iter().enumerate() {
        let w = rot * v;
        for d in 0..3 {
            out[d * n * n + ab] = w[d];
        }
    }
    out
}

fn base_strategy() -> impl Strategy<Value = Isometry3<f64>> {
    (
        proptest::array::uniform3(-1.0f64..1.0),
        proptest::array::uniform3(-2.0f64..2.0),
        proptest::bool::ANY,
    )
        .prop_map(|(t, r, identity)| {
            if identity {
                Isometry3::identity()
            } else {
                Isometry3::new(Vector3::from(t), Vector3::from(r))
            }
        })
}

/// Per-segment scale of the bending vector: bent, near straight, straight.
fn scale_strategy() -> impl Strategy<Value = f64> {
    prop_oneof![Just(1.0), Just(1e-6), Just(1e-9), Just(0.0), 0.0f64..1.0,]
}

/// A robot of 1–4 segments and a configuration with every bending-vector
/// component at least 0.2 rad away from 0 (the paper convention's
/// derivatives of β grow like 1/φ^k near the straight pose).
fn bent_case_strategy() -> impl Strategy<Value = (Vec<f64>, Vec<f64>, Isometry3<f64>)> {
    (
        proptest::collection::vec(0.05f64..0.3, 1..=4),
        proptest::collection::vec(0.2f64..2.0, 8),
        proptest::collection::vec(proptest::bool::ANY, 8),
        base_strategy(),
    )
        .prop_map(|(lengths, mags, signs, base)| {
            let q = (0..2 * lengths.len())
                .map(|i| if signs[i] { mags[i] } else { -mags[i] })
                .collect();
            (lengths, q, base)
        })
}

/// A robot of 1–4 segments of uneven lengths and a configuration.
fn case_strategy() -> impl Strategy<Value = (Vec<f64>, Vec<f64>, Isometry3<f64>)> {
    (1usize..=4)
        .prop_flat_map(|segs| {
            (
                proptest::collection::vec(0.05f64..0.3, segs),
                proptest::collection::vec(-2.0f64..2.0, 2 * segs),
                proptest::collection::vec(scale_strategy(), segs),
                base_strategy(),
            )
        })
        .prop_map(|(lengths, q, scales, base)| {
            let q = q
                .iter()
                .enumerate()
                .map(|(i, v)| v * scales[i / 2])
                .collect();
            (lengths, q, base)
        })
}

proptest! {
    #[test]
    fn hessian_matches_differences_of_the_jacobian((lengths, q, base) in case_strategy()) {
        let r = robot(&lengths, Convention::TorsionFree, base);
        check_against_differences(&r, &q, &all_dirs(&r), FD_TOL);
    }

    #[test]
    fn consistent_with_the_first_order_api((lengths, q, base) in case_strategy()) {
        check_consistency(&robot(&lengths, Convention::TorsionFree, base), &q);
        check_consistency(&robot(&lengths, Convention::PaperEq10, base), &q);
    }

    /// A point fixed in the tip frame (up to 0.3 m away, as a camera or a
    /// hand seen from it) and a rigid tool's tip: the same tolerance as the
    /// tip's (the lever adds `∂²R·offset`, which the pass writes exactly);
    /// at offset 0 the tip's Hessian, bit for bit.
    #[test]
    fn point_hessian_matches_differences_of_its_jacobian(
        (lengths, q, base) in case_strategy(),
        offset in proptest::array::uniform3(-0.3f64..0.3),
        tool in 0.0f64..0.2,
    ) {
        let r = robot(&lengths, Convention::TorsionFree, base);
        let n = r.dof();
        let offset = Vector3::from(offset);
        let mut h = vec![f64::NAN; 3 * n * n];
        let p = r.tip_point_hessian(&q, &offset, &mut h).unwrap();
        let pose = r.tip_pose(&q).unwrap();
        prop_assert!((nalgebra::Point3::from(p) - pose * nalgebra::Point3::from(offset)).amax() <= 1e-15);
        let fd = differenced_point_hessian(&r, &q, &offset);
        check_point(&h, &fd, n, FD_TOL, "point");
        let mut h0 = vec![f64::NAN; 3 * n * n];
        r.tip_point_hessian(&q, &Vector3::zeros(), &mut h0).unwrap();
        prop_assert_eq!(&h0, &hessian(&r, &q).1);
        // A tool of length `tool`: its tip is the point (0, 0, tool).
        let t = RigidTool::new(r.clone(), tool);
        let mut ht = vec![f64::NAN; 3 * n * n];
        t.tip_position_hessian(&q, &mut ht).unwrap();
        let fd = differenced_point_hessian(&t, &q, &Vector3::zeros());
        check_point(&ht, &fd, n, FD_TOL, "tool tip");
    }

    /// The same in the paper convention, away from the straight pose (as
    /// `paper_convention_away_from_straight`).
    #[test]
    fn point_hessian_in_the_paper_convention(
        (lengths, q, base) in bent_case_strategy(),
        offset in proptest::array::uniform3(-0.3f64..0.3),
    ) {
        let r = robot(&lengths, Convention::PaperEq10, base);
        let n = r.dof();
        let offset = Vector3::from(offset);
        let mut h = vec![f64::NAN; 3 * n * n];
        r.tip_point_hessian(&q, &offset, &mut h).unwrap();
        let fd = differenced_point_hessian(&r, &q, &offset);
        check_point(&h, &fd, n, PAPER_FD_TOL, "point, paper convention");
    }

    #[test]
    fn paper_convention_away_from_straight((lengths, q, base) in bent_case_strategy()) {
        let r = robot(&lengths, Convention::PaperEq10, base);
        // Derivatives of β scale like 1/φ^k (here φ ≥ 0.28), which makes the
        // difference quotients less accurate, not the entries large.
        check_against_differences(&r, &q, &all_dirs(&r), PAPER_FD_TOL);
    }
}

#[test]
fn paper_robot_at_and_near_straight() {
    let r = TendonPccRobot::paper();
    let lengths = [0.2, 0.2, 0.2];
    let dirs = all_dirs(&r);
    let mut worst = 0.0_f64;
    for scale in [0.0, 1e-12, 1e-9, 1e-6, 1e-3, 0.3, 1.0] {
        let q: Vec<f64> = [0.7, -0.4, -1.1, 0.9, 0.2, 1.3]
            .iter()
            .map(|v| v * scale)
            .collect();
        worst = worst.max(check_against_differences(&r, &q, &dirs, FD_TOL));
        check_consistency(&r, &q);
    }
    eprintln!("paper robot: worst |H − differences| {worst:e}");
    // Exactly straight: the closed form.
    let (p, h) = hessian(&r, &[0.0; 6]);
    assert!((p - Vector3::new(0.0, 0.0, 0.6)).amax() < 1e-15);
    let expected = straight_closed_form(&lengths, &Isometry3::identity());
    for (i, (a, b)) in h.iter().zip(&expected).enumerate() {
        assert!((a - b).abs() <= STRAIGHT_TOL, "entry {i}: {a} vs {b}");
    }
}

#[test]
fn straight_pose_closed_form_with_base_and_uneven_segments() {
    let lengths = [0.3, 0.07, 0.21, 0.12];
    for conv in [Convention::TorsionFree, Convention::PaperEq10] {
        let r = robot(&lengths, conv, some_base());
        let (_, h) = hessian(&r, &[0.0; 8]);
        let expected = straight_closed_form(&lengths, &some_base());
        for (i, (a, b)) in h.iter().zip(&expected).enumerate() {
            assert!(
                (a - b).abs() <= STRAIGHT_TOL,
                "{conv:?} entry {i}: {a} vs {b}"
            );
        }
    }
}

#[test]
fn near_straight_is_continuous_with_straight() {
    // The series make the Hessian exact near φ = 0: it moves by O(|θ|) only.
    let lengths = [0.3, 0.07, 0.21, 0.12];
    let r = robot(&lengths, Convention::TorsionFree, some_base());
    let (_, h0) = hessian(&r, &[0.0; 8]);
    for scale in [1e-12, 1e-9, 1e-6] {
        let q: Vec<f64> = [0.7, -0.4, -1.1, 0.9, 0.2, 1.3, -0.5, 0.1]
            .iter()
            .map(|v| v * scale)
            .collect();
        let (_, h) = hessian(&r, &q);
        let moved = h
            .iter()
            .zip(&h0)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // Observed: 0.43·scale.
        assert!(
            moved <= 2.0 * scale + 1e-15,
            "scale {scale}: moved {moved:e}"
        );
        check_against_differences(&r, &q, &all_dirs(&r), FD_TOL);
    }
}

#[test]
fn across_the_series_switch() {
    // |θ| = 1 is where the scalar functions switch from series to closed forms.
    let r = robot(&[0.2, 0.15], Convention::TorsionFree, some_base());
    for phi in [1.0 - 1e-12, 1.0, 1.0 + 1e-12] {
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let q = [phi * c, phi * s, -phi * s, phi * c];
        check_against_differences(&r, &q, &all_dirs(&r), FD_TOL);
    }
}

#[test]
fn paper_convention_with_one_segment_exactly_straight() {
    // At θ_s = 0 the paper convention uses the torsion-free derivatives of that
    // segment (as tip_pose_jacobian does). Differences along the other
    // segments' coordinates do not cross the discontinuity and must match,
    // including the mixed blocks with the straight segment.
    let r = robot(&[0.2, 0.15, 0.1], Convention::PaperEq10, some_base());
    let q = [0.6, -0.9, 0.0, 0.0, -1.2, 0.4];
    check_consistency(&r, &q);
    check_against_differences(&r, &q, &[0, 1, 4, 5], PAPER_FD_TOL);
    // All straight: identical to the torsion-free robot.
    let tf = robot(&[0.2, 0.15, 0.1], Convention::TorsionFree, some_base());
    assert_eq!(hessian(&r, &[0.0; 6]), hessian(&tf, &[0.0; 6]));
}

#[test]
fn wrong_buffer_lengths_are_dimension_errors() {
    let r = TendonPccRobot::paper();
    let q = [0.1; 6];
    let mut h = vec![0.0; 108];
    let mut j = vec![0.0; 18];
    let dim = |expected, got| Err(ModelError::Dimension { expected, got });
    assert_eq!(r.tip_position_hessian(&q[..5], &mut h), dim(6, 5));
    assert_eq!(r.tip_position_hessian(&q, &mut h[..107]), dim(108, 107));
    assert_eq!(
        r.tip_position_hessian(&q, &mut vec![0.0; 109]),
        dim(108, 109)
    );
    assert_eq!(
        r.tip_position_jacobian_hessian(&q, &mut j[..17], &mut h),
        dim(18, 17)
    );
    assert_eq!(
        r.tip_position_jacobian_hessian(&q, &mut j, &mut h[..36]),
        dim(108, 36)
    );
    assert_eq!(
        r.tip_position_jacobian_hessian(&[0.0; 7], &mut j, &mut h),
        dim(6, 7)
    );
    assert!(r.tip_position_jacobian_hessian(&q, &mut j, &mut h).is_ok());
}

#[test]
fn evaluation_does_not_allocate() {
    let lengths = [0.3, 0.07, 0.21, 0.12];
    let robots = [
        robot(&lengths, Convention::TorsionFree, some_base()),
        robot(&lengths, Convention::PaperEq10, some_base()),
        TendonPccRobot::paper(),
    ];
    let configs: [&[f64]; 3] = [
        &[0.7, -0.4, -1.1, 0.9, 0.2, 1.3, -0.5, 0.1],
        &[0.0; 8],
        &[1e-9, 0.0, 0.0, 0.0, 2.0, -1.0, 0.0, 1e-7],
    ];
    for r in &robots {
        let n = r.dof();
        let mut jac = vec![0.0; 3 * n];
        let mut hess = vec![0.0; 3 * n * n];
        for q in configs {
            let q = &q[..n];
            let before = allocations();
            r.tip_position_hessian(q, &mut hess).unwrap();
            r.tip_position_jacobian_hessian(q, &mut jac, &mut hess)
                .unwrap();
            assert_eq!(allocations(), before, "allocated at {q:?}");
        }
    }
}
