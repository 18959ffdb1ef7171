//! Kinematics of one piecewise-constant-curvature (PCC) segment in the
//! singularity-free bending-vector parametrization.
//!
//! Configuration of a segment: the bending vector `θ = (θx, θy) = L·(κx, κy)`
//! [rad]. Bending angle `φ = |θ| = κL`, bending-plane angle `β = atan2(θy, θx)`.
//!
//! Torsion-free transform (default), `T = Rz(β)·[Ry(φ), p]·Rz(−β)`: the rotation
//! is the rotation vector `ω = (−θy, θx, 0)` and
//! `p = L·(θx·b(φ²), θy·b(φ²), a(φ²))` with `a = sin φ/φ`, `b = (1 − cos φ)/φ²`.
//! Both are entire functions of `s = φ²`, evaluated by series for small `s`, so
//! values and derivatives are smooth through the straight pose.
//!
//! Paper convention (Eq. 10 literally): `T = Rz(β)·[Ry(φ), p]`, i.e. the
//! torsion-free rotation followed by `Rz(β)`. Its orientation is not continuous
//! at the straight pose (β is undefined there; sinew takes β = 0).

use nalgebra::{Matrix3, Vector3};

/// Kinematic convention of a segment transform.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Convention {
    /// `T = Rz(β)·[Ry(κL), p]·Rz(−β)`: spacer disks do not twist (default).
    #[default]
    TorsionFree,
    /// The paper's Eq. 10 literally: `T = Rz(β)·[Ry(κL), p]` (the frame twists
    /// by β at each segment; orientation discontinuous at the straight pose).
    PaperEq10,
}

/// Below this value of `s = φ²` the series are used (they converge fast there).
const SERIES_LIMIT: f64 = 1.0;
/// Terms kept in each series: the first dropped term is below 1e-20 for s < 1.
const SERIES_TERMS: usize = 12;

/// `COEF[m − 1][k] = (−1)^k / (2k + m)!` for `k = 0 … SERIES_TERMS` (one more
/// than the value series use, for the derivatives), computed at compile time:
/// the series are then Horner polynomials without divisions.
const COEF: [[f64; SERIES_TERMS + 1]; 3] = [
    series_coefficients(1),
    series_coefficients(2),
    series_coefficients(3),
];

/// `[(−1)^k / (2k + m)!; k = 0 … N−1]` (for the series of this module and of
/// `second_order`).
pub(crate) const fn series_coefficients<const N: usize>(m: u32) -> [f64; N] {
    let mut out = [0.0; N];
    let mut fact = 1.0; // (2k + m)!
    let mut i = 2;
    while i <= m {
        fact *= i as f64;
        i += 1;
    }
    let mut sign = 1.0;
    let mut k = 0;
    while k < N {
        out[k] = sign / fact;
        let kk = (2 * k) as f64 + m as f64;
        fact *= (kk + 1.0) * (kk + 2.0);
        sign = -sign;
        k += 1;
    }
    out
}

/// Evaluate `Σ_{k<SERIES_TERMS} (−s)^k / (2k + m)!` (m = 1: a, m = 2: b,
/// m = 3: c), by Horner.
fn series(s: f64, m: u32) -> f64 {
    let c = &COEF[m as usize - 1];
    let mut acc = c[SERIES_TERMS - 1];
    for k in (0..SERIES_TERMS - 1).rev() {
        acc = acc * s + c[k];
    }
    acc
}

/// Derivative with respect to `s` of [`series`]:
/// `Σ_{k=1}^{SERIES_TERMS} k (−1)^k s^{k−1}/(2k+m)!`, by Horner.
fn series_ds(s: f64, m: u32) -> f64 {
    let c = &COEF[m as usize - 1];
    let mut acc = SERIES_TERMS as f64 * c[SERIES_TERMS];
    for k in (1..SERIES_TERMS).rev() {
        acc = acc * s + k as f64 * c[k];
    }
    acc
}

/// The scalar functions of `s = φ²` that PCC kinematics needs, with their
/// derivatives with respect to `s`.
#[derive(Debug, Clone, Copy)]
pub struct ArcFunctions {
    /// `a = sin φ / φ`.
    pub a: f64,
    /// `b = (1 − cos φ) / φ²`.
    pub b: f64,
    /// `c = (φ − sin φ) / φ³`.
    pub c: f64,
    /// `da/ds`.
    pub da: f64,
    /// `db/ds`.
    pub db: f64,
}

impl ArcFunctions {
    /// Evaluate at `s = φ² ≥ 0`.
    pub fn new(s: f64) -> Self {
        if s < SERIES_LIMIT {
            ArcFunctions {
                a: series(s, 1),
                b: series(s, 2),
                c: series(s, 3),
                da: series_ds(s, 1),
                db: series_ds(s, 2),
            }
        } else {
            let phi = s.sqrt();
            // One sin_cos of φ/2 gives all three (sin φ = 2 sin·cos of the
            // half angle, 1 − cos φ = 2 sin² of it, free of cancellation).
            let (half, half_cos) = (0.5 * phi).sin_cos();
            let sin = 2.0 * half * half_cos;
            let cos = 1.0 - 2.0 * half * half;
            let a = sin / phi;
            let b = 2.0 * half * half / s;
            ArcFunctions {
                a,
                b,
                c: (1.0 - a) / s,
                da: (cos - a) / (2.0 * s),
                db: (0.5 * a - b) / s,
            }
        }
    }
}

/// Skew-symmetric matrix `[v]×`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Pose of a segment's tip relative to its base, with first derivatives.
#[derive(Debug, Clone, Copy)]
pub struct SegmentJet {
    /// Rotation base ← tip.
    pub rotation: Matrix3<f64>,
    /// Tip position in the base frame [m].
    pub position: Vector3<f64>,
    /// `∂p/∂θx`, `∂p/∂θy` [m/rad], in the segment's base frame.
    pub dposition: [Vector3<f64>; 2],
    /// Angular velocities `ω_k` with `∂R/∂θ_k = [ω_k]× R` [rad/rad], in the
    /// segment's base frame.
    pub domega: [Vector3<f64>; 2],
}

/// Transform of one segment (no derivatives): `(R, p)` base ← tip.
pub fn segment_transform(
    theta: [f64; 2],
    length: f64,
    convention: Convention,
) -> (Matrix3<f64>, Vector3<f64>) {
    let [tx, ty] = theta;
    let s = tx * tx + ty * ty;
    let f = ArcFunctions::new(s);
    let w = skew(&Vector3::new(-ty, tx, 0.0));
    let mut r = Matrix3::identity() + w * f.a + w * w * f.b;
    if convention == Convention::PaperEq10 {
        r *= twist(tx, ty);
    }
    let p = Vector3::new(tx * f.b, ty * f.b, f.a) * length;
    (r, p)
}

/// `√(a² + b²)`: the plain formula where `a² + b²` is a normal finite
/// number (within an ulp of `hypot`, at a fraction of its cost: the
/// kinematics call it per segment and node), `f64::hypot` where it would
/// underflow or overflow.
#[inline]
pub fn norm2(a: f64, b: f64) -> f64 {
    let s = a * a + b * b;
    if (f64::MIN_POSITIVE..f64::MAX).contains(&s) {
        s.sqrt()
    } else {
        a.hypot(b)
    }
}

/// `Rz(β)` for β = atan2(θy, θx), identity at the straight pose.
fn twist(tx: f64, ty: f64) -> Matrix3<f64> {
    let phi = norm2(tx, ty);
    if phi == 0.0 {
        return Matrix3::identity();
    }
    let (cb, sb) = (tx / phi, ty / phi);
    Matrix3::new(cb, -sb, 0.0, sb, cb, 0.0, 0.0, 0.0, 1.0)
}

/// Transform of one segment and its derivatives with respect to `θ`.
pub fn segment_jet(theta: [f64; 2], length: f64, convention: Convention) -> SegmentJet {
    let [tx, ty] = theta;
    let s = tx * tx + ty * ty;
    let f = ArcFunctions::new(s);
    let w = skew(&Vector3::new(-ty, tx, 0.0));
    let w2 = w * w;
    let mut rotation = Matrix3::identity() + w * f.a + w2 * f.b;
    // Left Jacobian of SO(3) at ω: J_l = I + b[ω]× + c[ω]×².
    let jl = Matrix3::identity() + w * f.b + w2 * f.c;
    // ∂ω/∂θx = e_y, ∂ω/∂θy = −e_x.
    let mut domega = [jl.column(1).into_owned(), -jl.column(0).into_owned()];
    let dposition = [
        Vector3::new(
            f.b + 2.0 * tx * tx * f.db,
            2.0 * tx * ty * f.db,
            2.0 * tx * f.da,
        ) * length,
        Vector3::new(
            2.0 * tx * ty * f.db,
            f.b + 2.0 * ty * ty * f.db,
            2.0 * ty * f.da,
        ) * length,
    ];
    if convention == Convention::PaperEq10 && s > 0.0 {
        // R = R_tf·Rz(β): ∂R R^T gains (R_tf e_z)·∂β, ∂β/∂θ = (−θy, θx)/φ².
        let axis = rotation.column(2).into_owned();
        domega[0] += axis * (-ty / s);
        domega[1] += axis * (tx / s);
        rotation *= twist(tx, ty);
    }
    SegmentJet {
        rotation,
        position: Vector3::new(tx * f.b, ty * f.b, f.a) * length,
        dposition,
        domega,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn norm2_is_hypot_to_an_ulp_and_exact_at_the_extremes() {
        for &(a, b) in &[
            (0.3, -0.4),
            (1e-3, 2e-9),
            (7.0, 7.0),
            (-2.5e3, 1e-2),
            (1e-160, 3e-160),
            (1e200, -1e200),
            (f64::MIN_POSITIVE, 0.0),
            (0.0, 0.0),
        ] {
            let (n, h) = (norm2(a, b), f64::hypot(a, b));
            assert!(
                (n - h).abs() <= 2.0 * f64::EPSILON * h,
                "{a}, {b}: {n} vs {h}"
            );
            assert!(h == 0.0 || n > 0.0, "{a}, {b}: {n}");
        }
        assert!(norm2(f64::NAN, 1.0).is_nan());
        assert_eq!(norm2(f64::INFINITY, 1.0), f64::INFINITY);
    }

    #[test]
    fn series_match_closed_forms_at_the_switch() {
        for &s in &[0.5, 0.999_999, 1.0, 1.000_001, 2.0] {
            let phi: f64 = f64::sqrt(s);
            let a = phi.sin() / phi;
            let b = (1.0 - phi.cos()) / s;
            let c = (phi - phi.sin()) / (s * phi);
            let da = (phi.cos() - a) / (2.0 * s);
            let db = (0.5 * a - b) / s;
            let f = ArcFunctions::new(s);
            assert!((f.a - a).abs() < 1e-15, "a at {s}");
            assert!((f.b - b).abs() < 1e-15, "b at {s}");
            assert!((f.c - c).abs() < 1e-14, "c at {s}");
            assert!((f.da - da).abs() < 1e-14, "da at {s}");
            assert!((f.db - db).abs() < 1e-14, "db at {s}");
        }
    }

    #[test]
    fn series_limits_at_zero() {
        let f = ArcFunctions::new(0.0);
        assert_eq!(f.a, 1.0);
        assert_eq!(f.b, 0.5);
        assert!((f.c - 1.0 / 6.0).abs() < 1e-16);
        assert!((f.da + 1.0 / 6.0).abs() < 1e-16);
        assert!((f.db + 1.0 / 24.0).abs() < 1e-16);
    }

    #[test]
    fn rotation_is_orthonormal() {
        for conv in [Convention::TorsionFree, Convention::PaperEq10] {
            let (r, _) = segment_transform([0.7, -1.9], 0.2, conv);
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
            assert!((r.determinant() - 1.0).abs() < 1e-14);
        }
    }
}
