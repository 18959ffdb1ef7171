//! Exact second derivatives of the tip position of a [`TendonPccRobot`].
//!
//! The tip position is `f(q) = o + R₀(p₁ + R₁(p₂ + R₂(p₃ + …)))`, where `(o, R₀)`
//! is the base pose and segment `s` contributes `(R_s, p_s)`, functions of its
//! own bending vector `θ_s = (q[2s], q[2s+1])` only. So its Hessian has two
//! kinds of blocks:
//!
//! - within segment `s` (`k, l ∈ {x, y}`):
//!   `∂²f/∂θ_k∂θ_l = W_s (∂²p_s/∂θ_k∂θ_l + ∂²R_s/∂θ_k∂θ_l · d_s)`, with `W_s`
//!   the world ← segment-base rotation and `d_s` the tip position in the
//!   segment's tip frame;
//! - between segments `s < t`: `∂²f/∂θ_{s,k}∂θ_{t,l} = ω_{s,k} × v_{t,l}`, the
//!   world-frame angular-velocity column of `(s, k)` crossed with the
//!   linear-velocity column of `(t, l)` (because `∂R_s/∂θ_k = [ω_k]× R_s` and
//!   the part downstream of `R_s` does not depend on `θ_s`).
//!
//! The segment's second derivatives are analytic: with `W = [ω]×`,
//! `ω = (−θy, θx, 0)`, `s = φ² = |θ|²`, `R = I + a(s) W + b(s) W²` and
//! `p = L·(θx b(s), θy b(s), a(s))`, where `a = sin φ/φ`, `b = (1 − cos φ)/φ²`
//! are entire functions of `s`. Their first and second derivatives in `s` are
//! evaluated by series below `s = 1` and by closed forms above, so the result
//! is exact (to rounding) at and near the straight pose.
//!
//! **Paper convention** ([`Convention::PaperEq10`]): `R = R_tf · Rz(β)` with
//! `β = atan2(θy, θx)`; the product rule adds the derivatives of `Rz(β)`
//! (`∂β/∂θ = (−θy, θx)/φ²`, `∂²β/∂θ² = [[2θxθy, θy²−θx²], [θy²−θx², −2θxθy]]/φ⁴`).
//! They grow like `1/φ` and `1/φ²` near the straight pose, where the
//! orientation is discontinuous. Exactly at `θ_s = 0` (β taken as 0) this
//! module does what [`tip_pose_jacobian`](sinew_core::KinematicModel::tip_pose_jacobian)
//! does: it uses the torsion-free derivatives of that segment (the `Rz(β)`
//! terms are dropped).
//!
//! The evaluation is one forward recursion over the segments (base to tip)
//! that unwinds from the tip: on the way down it accumulates `W_s` and the
//! segment origins, on the way back (when the tip is known) it writes the
//! Jacobian columns, the within-segment blocks and, through a linked list of
//! the upstream segments' `ω` kept in the callers' stack frames, the mixed
//! blocks. Nothing is allocated. The stack grows with the segment count: up
//! to ~2.5 KB per segment in a debug build (measured), so a 2 MB thread stack
//! holds several hundred segments; the Hessian of such a robot (3·n² values)
//! is the larger cost long before that.

use crate::pcc::{norm2, skew, ArcFunctions, Convention};
use crate::robot::{SegmentSpec, TendonPccRobot};
use nalgebra::{Matrix3, Vector3};
use sinew_core::model::{check_len, KinematicModel, ModelError};

/// Below this value of `s = φ²` the series are used (same switch as `pcc`).
const SERIES_LIMIT: f64 = 1.0;
/// Terms of the second-derivative series: for s < 1 the first dropped term,
/// `k(k−1)s^{k−2}/(2k+m)!` at k = 14, is below 1e-27.
const SERIES_TERMS: usize = 13;

/// `(−1)^k / (2k + m)!` for `k = 0 … SERIES_TERMS` and m = 1, 2 (compile time).
const COEF2: [[f64; SERIES_TERMS + 1]; 2] = [
    crate::pcc::series_coefficients(1),
    crate::pcc::series_coefficients(2),
];

/// `d²/ds² Σ_k (−s)^k / (2k + m)!  =  Σ_{k≥2} k(k−1)(−1)^k s^{k−2} / (2k+m)!`
/// (k ≤ SERIES_TERMS), by Horner.
fn series_d2s(s: f64, m: u32) -> f64 {
    let c = &COEF2[m as usize - 1];
    let mut acc = (SERIES_TERMS * (SERIES_TERMS - 1)) as f64 * c[SERIES_TERMS];
    for k in (2..SERIES_TERMS).rev() {
        acc = acc * s + (k * (k - 1)) as f64 * c[k];
    }
    acc
}

/// The functions of `s = φ²` a segment's second derivatives need.
#[derive(Debug, Clone, Copy)]
struct Arc2 {
    first: ArcFunctions,
    /// `d²a/ds²`.
    dda: f64,
    /// `d²b/ds²`.
    ddb: f64,
}

impl Arc2 {
    fn new(s: f64) -> Self {
        let first = ArcFunctions::new(s);
        let (dda, ddb) = if s < SERIES_LIMIT {
            (series_d2s(s, 1), series_d2s(s, 2))
        } else {
            // a' = (cos φ − a)/(2s), b' = (a/2 − b)/s, differentiated once more.
            (
                -(first.a + 6.0 * first.da) / (4.0 * s),
                (0.5 * first.da - 2.0 * first.db) / s,
            )
        };
        Arc2 { first, dda, ddb }
    }
}

/// Index pairs `(k, l)` of the three distinct second derivatives.
const PAIRS: [(usize, usize); 3] = [(0, 0), (0, 1), (1, 1)];

/// Transform of one segment with first and second derivatives with respect to
/// its bending vector, all in the segment's base frame.
#[derive(Debug, Clone, Copy)]
struct SegmentJet2 {
    /// Rotation base ← tip.
    rotation: Matrix3<f64>,
    /// Tip position [m].
    position: Vector3<f64>,
    /// `∂p/∂θ_k`.
    dposition: [Vector3<f64>; 2],
    /// `ω_k` with `∂R/∂θ_k = [ω_k]× R`.
    domega: [Vector3<f64>; 2],
    /// `∂²p/∂θ_k∂θ_l` for the pairs of [`PAIRS`].
    ddposition: [Vector3<f64>; 3],
    /// `∂²R/∂θ_k∂θ_l` for the pairs of [`PAIRS`].
    ddrotation: [Matrix3<f64>; 3],
}

fn segment_jet2(theta: [f64; 2], length: f64, convention: Convention) -> SegmentJet2 {
    let [tx, ty] = theta;
    let t = [tx, ty];
    let s = tx * tx + ty * ty;
    let arc = Arc2::new(s);
    let f = arc.first;
    let w = skew(&Vector3::new(-ty, tx, 0.0));
    let w2 = w * w;
    // Value and first derivatives written as in `pcc::segment_jet`, so that the
    // Jacobian agrees with `tip_pose_jacobian` to rounding.
    let mut rotation = Matrix3::identity() + w * f.a + w2 * f.b;
    let jl = Matrix3::identity() + w * f.b + w2 * f.c;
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
    let position = Vector3::new(tx * f.b, ty * f.b, f.a) * length;

    // E_k = ∂W/∂θ_k: ∂ω/∂θx = e_y, ∂ω/∂θy = −e_x.
    let e = [
        skew(&Vector3::new(0.0, 1.0, 0.0)),
        skew(&Vector3::new(-1.0, 0.0, 0.0)),
    ];
    // {E_k, W} = E_k W + W E_k, ∂W²/∂θ_k.
    let ew = [e[0] * w + w * e[0], e[1] * w + w * e[1]];
    let mut ddrotation = [Matrix3::zeros(); 3];
    let mut ddposition = [Vector3::zeros(); 3];
    for (i, &(k, l)) in PAIRS.iter().enumerate() {
        let delta = if k == l { 1.0 } else { 0.0 };
        let tt4 = 4.0 * t[k] * t[l];
        // ∂²s/∂θ_k∂θ_l = 2δ_kl, ∂s/∂θ_k = 2θ_k.
        let d2a = tt4 * arc.dda + 2.0 * delta * f.da;
        let d2b = tt4 * arc.ddb + 2.0 * delta * f.db;
        ddrotation[i] = w * d2a
            + (e[l] * t[k] + e[k] * t[l]) * (2.0 * f.da)
            + w2 * d2b
            + (ew[l] * t[k] + ew[k] * t[l]) * (2.0 * f.db)
            + (e[k] * e[l] + e[l] * e[k]) * f.b;
        // p = L(θx b, θy b, a):
        // ∂²(θ_j b) = δ_jk ∂_l b + δ_jl ∂_k b + θ_j ∂²b, ∂_k b = 2θ_k b'.
        let mut dd = Vector3::new(tx * d2b, ty * d2b, d2a);
        dd[k] += 2.0 * t[l] * f.db;
        dd[l] += 2.0 * t[k] * f.db;
        ddposition[i] = dd * length;
    }

    if convention == Convention::PaperEq10 && s > 0.0 {
        // R = A·B with A the torsion-free rotation and B = Rz(β):
        // ∂²R = ∂²A·B + ∂_k A·∂_l B + ∂_l A·∂_k B + A·∂²B, with
        // ∂_k B = B Z ∂_kβ and ∂²B = B (Z² ∂_kβ ∂_lβ + Z ∂²β), Z = [e_z]×.
        let a = rotation;
        let da = [
            w * (2.0 * tx * f.da) + e[0] * f.a + w2 * (2.0 * tx * f.db) + ew[0] * f.b,
            w * (2.0 * ty * f.da) + e[1] * f.a + w2 * (2.0 * ty * f.db) + ew[1] * f.b,
        ];
        let phi = norm2(tx, ty); // as `pcc::twist`
        let (cb, sb) = (tx / phi, ty / phi);
        let b = Matrix3::new(cb, -sb, 0.0, sb, cb, 0.0, 0.0, 0.0, 1.0);
        let z = skew(&Vector3::new(0.0, 0.0, 1.0));
        let bz = b * z;
        let bzz = bz * z;
        let dbeta = [-ty / s, tx / s];
        let s2 = s * s;
        let ddbeta = [
            2.0 * tx * ty / s2,
            (ty * ty - tx * tx) / s2,
            -2.0 * tx * ty / s2,
        ];
        let db = [bz * dbeta[0], bz * dbeta[1]];
        for (i, &(k, l)) in PAIRS.iter().enumerate() {
            let ddb = bzz * (dbeta[k] * dbeta[l]) + bz * ddbeta[i];
            ddrotation[i] = ddrotation[i] * b + da[k] * db[l] + da[l] * db[k] + a * ddb;
        }
        // First order as in `pcc::segment_jet`.
        let axis = a.column(2).into_owned();
        domega[0] += axis * dbeta[0];
        domega[1] += axis * dbeta[1];
        rotation *= b;
    }
    SegmentJet2 {
        rotation,
        position,
        dposition,
        domega,
        ddposition,
        ddrotation,
    }
}

/// World-frame angular-velocity columns of one upstream segment, linked to
/// the segments above it (the list lives in the recursion's stack frames).
struct Upstream<'a> {
    /// `ω` of the segment's two coordinates, world frame.
    omega: [Vector3<f64>; 2],
    /// Index in `q` of the segment's first coordinate.
    col: usize,
    parent: Option<&'a Upstream<'a>>,
}

/// Where the results go.
struct Sink<'o> {
    n: usize,
    /// The differentiated point in the last segment's tip frame [m] (zero:
    /// the tip).
    offset: Vector3<f64>,
    /// 3×n row-major position Jacobian, if asked for.
    jac: Option<&'o mut [f64]>,
    /// 3×n×n Hessian, `hess[(d·n + a)·n + b]`.
    hess: &'o mut [f64],
}

impl Sink<'_> {
    fn hessian(&mut self, a: usize, b: usize, v: &Vector3<f64>) {
        let n = self.n;
        for d in 0..3 {
            self.hess[(d * n + a) * n + b] = v[d];
            self.hess[(d * n + b) * n + a] = v[d];
        }
    }
}

/// Segment `col / 2` with world ← segment-base rotation `rot` and origin
/// `origin`; `rest` are the segments after it. Returns the world position
/// of the differentiated point (the tip plus the tip-frame offset).
#[allow(clippy::too_many_arguments)]
fn descend<'s, I>(
    convention: Convention,
    q: &[f64],
    spec: &SegmentSpec,
    mut rest: I,
    col: usize,
    rot: &Matrix3<f64>,
    origin: &Vector3<f64>,
    upstream: Option<&Upstream<'_>>,
    sink: &mut Sink<'_>,
) -> Vector3<f64>
where
    I: Iterator<Item = &'s SegmentSpec>,
{
    let jet = segment_jet2([q[col], q[col + 1]], spec.length, convention);
    let next_origin = origin + rot * jet.position;
    let next_rot = rot * jet.rotation;
    let here = Upstream {
        omega: [rot * jet.domega[0], rot * jet.domega[1]],
        col,
        parent: upstream,
    };
    let tip = match rest.next() {
        Some(next) => descend(
            convention,
            q,
            next,
            rest,
            col + 2,
            &next_rot,
            &next_origin,
            Some(&here),
            sink,
        ),
        None => next_origin + next_rot * sink.offset,
    };
    write_columns(&jet, rot, &next_rot, &next_origin, &here, &tip, sink);
    tip
}

/// Jacobian columns and Hessian blocks of segment `here.col / 2` once the tip
/// is known: its within-segment block and its mixed blocks with every
/// upstream segment. (Kept out of [`descend`] so that the recursive frame
/// stays small.)
#[inline(never)]
fn write_columns(
    jet: &SegmentJet2,
    rot: &Matrix3<f64>,
    next_rot: &Matrix3<f64>,
    next_origin: &Vector3<f64>,
    here: &Upstream<'_>,
    tip: &Vector3<f64>,
    sink: &mut Sink<'_>,
) {
    let col = here.col;
    // Lever arm from this segment's tip frame to the robot tip: world and
    // segment-tip coordinates.
    let arm = tip - next_origin;
    let arm_local = next_rot.transpose() * arm;
    let v = [
        rot * jet.dposition[0] + here.omega[0].cross(&arm),
        rot * jet.dposition[1] + here.omega[1].cross(&arm),
    ];
    if let Some(jac) = sink.jac.as_deref_mut() {
        let n = sink.n;
        for (k, vk) in v.iter().enumerate() {
            for d in 0..3 {
                jac[d * n + col + k] = vk[d];
            }
        }
    }
    for (i, &(k, l)) in PAIRS.iter().enumerate() {
        let h = rot * (jet.ddposition[i] + jet.ddrotation[i] * arm_local);
        sink.hessian(col + k, col + l, &h);
    }
    let mut up = here.parent;
    while let Some(u) = up {
        for (k, wk) in u.omega.iter().enumerate() {
            for (l, vl) in v.iter().enumerate() {
                sink.hessian(u.col + k, col + l, &wk.cross(vl));
            }
        }
        up = u.parent;
    }
}

impl TendonPccRobot {
    /// Tip position [m, world frame] and its Hessian with respect to `q`.
    ///
    /// `hess` (length `3·n·n`, `n = dof()`) receives the full symmetric
    /// Hessian, `hess[(d·n + a)·n + b] = ∂²p_d / ∂q_a ∂q_b` for world axis
    /// `d ∈ {0, 1, 2}` [m per unit of q²]. Every entry is written. Does not
    /// allocate. See the [module docs](self) for the paper convention at the
    /// straight pose.
    pub fn tip_position_hessian(
        &self,
        q: &[f64],
        hess: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError> {
        self.second_order(q, &Vector3::zeros(), None, hess)
    }

    /// World position [m] and Hessian of the point fixed at `offset` [m, tip
    /// frame] (`p_tip + R_tip·offset`), laid out as in
    /// [`tip_position_hessian`](Self::tip_position_hessian). The same pass:
    /// every block's lever arm and the mixed blocks' velocity columns are
    /// those of the offset point (the formulas in the [module docs](self)
    /// hold for any point fixed downstream of a segment). Does not allocate.
    pub fn tip_point_hessian(
        &self,
        q: &[f64],
        offset: &Vector3<f64>,
        hess: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError> {
        self.second_order(q, offset, None, hess)
    }

    /// Tip position [m, world frame], its 3×n Jacobian and its Hessian in one
    /// pass.
    ///
    /// `jac` (length `3·n`, row-major) receives `jac[d·n + a] = ∂p_d/∂q_a`,
    /// equal to rows 0–2 of
    /// [`tip_pose_jacobian`](sinew_core::KinematicModel::tip_pose_jacobian);
    /// `hess` as in [`tip_position_hessian`](Self::tip_position_hessian).
    /// Does not allocate.
    pub fn tip_position_jacobian_hessian(
        &self,
        q: &[f64],
        jac: &mut [f64],
        hess: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError> {
        self.second_order(q, &Vector3::zeros(), Some(jac), hess)
    }

    fn second_order(
        &self,
        q: &[f64],
        offset: &Vector3<f64>,
        jac: Option<&mut [f64]>,
        hess: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError> {
        let n = self.dof();
        check_len(n, q.len())?;
        if let Some(j) = &jac {
            check_len(3 * n, j.len())?;
        }
        check_len(3 * n * n, hess.len())?;
        let base = self.base();
        let rot = base.rotation.to_rotation_matrix().into_inner();
        let origin = base.translation.vector;
        let mut specs = self.segment_specs();
        let Some(first) = specs.next() else {
            // Unreachable for a validated robot (at least one segment).
            return Ok(origin + rot * offset);
        };
        let mut sink = Sink {
            n,
            offset: *offset,
            jac,
            hess,
        };
        Ok(descend(
            self.convention(),
            q,
            first,
            specs,
            0,
            &rot,
            &origin,
            None,
            &mut sink,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed forms of a'' and b'' (valid for s > 0).
    fn closed(s: f64) -> (f64, f64) {
        let phi = s.sqrt();
        let a = phi.sin() / phi;
        let b = (1.0 - phi.cos()) / s;
        let da = (phi.cos() - a) / (2.0 * s);
        let db = (0.5 * a - b) / s;
        (-(a + 6.0 * da) / (4.0 * s), (0.5 * da - 2.0 * db) / s)
    }

    #[test]
    fn second_derivative_series_match_closed_forms_at_the_switch() {
        for &s in &[0.5, 0.9, 0.999_999, 1.0, 1.000_001, 1.5] {
            let (dda, ddb) = closed(s);
            let (sa, sb) = (series_d2s(s, 1), series_d2s(s, 2));
            assert!((sa - dda).abs() < 1e-14, "a'' at {s}: {sa} vs {dda}");
            assert!((sb - ddb).abs() < 1e-14, "b'' at {s}: {sb} vs {ddb}");
        }
        // Limits at s = 0: a'' = 2/5!, b'' = 2/6!.
        assert!((series_d2s(0.0, 1) - 1.0 / 60.0).abs() < 1e-17);
        assert!((series_d2s(0.0, 2) - 1.0 / 360.0).abs() < 1e-17);
    }

    #[test]
    fn second_derivatives_match_differences_of_first() {
        // d/ds of the first derivatives by central differences (O(h²) ≈ 1e-12).
        for s in [1e-6_f64, 0.3, 0.99, 1.01, 3.0, 9.0] {
            let h = 1e-6 * s.max(1.0);
            let fp = ArcFunctions::new(s + h);
            let fm = ArcFunctions::new((s - h).max(0.0));
            let span = (s + h) - (s - h).max(0.0);
            let arc = Arc2::new(s);
            assert!(
                ((fp.da - fm.da) / span - arc.dda).abs() < 1e-9,
                "a'' at {s}"
            );
            assert!(
                ((fp.db - fm.db) / span - arc.ddb).abs() < 1e-9,
                "b'' at {s}"
            );
        }
    }

    #[test]
    fn segment_jet2_first_order_is_pcc_segment_jet() {
        for conv in [Convention::TorsionFree, Convention::PaperEq10] {
            for theta in [[0.7, -1.9], [0.0, 0.0], [1e-9, 3e-9], [0.3, 0.2]] {
                let j1 = crate::pcc::segment_jet(theta, 0.2, conv);
                let j2 = segment_jet2(theta, 0.2, conv);
                assert_eq!(j1.rotation, j2.rotation);
                assert_eq!(j1.position, j2.position);
                assert_eq!(j1.dposition, j2.dposition);
                assert_eq!(j1.domega, j2.domega);
            }
        }
    }

    #[test]
    fn segment_second_derivatives_match_differences_of_first() {
        // ∂R/∂θ_k = [ω_k]× R and ∂p/∂θ_k from `pcc::segment_jet`, differenced
        // (central, h = 1e-5: error ≈ 1e-10).
        let first = |theta: [f64; 2], conv| {
            let j = crate::pcc::segment_jet(theta, 0.2, conv);
            let dr = [
                skew(&j.domega[0]) * j.rotation,
                skew(&j.domega[1]) * j.rotation,
            ];
            (dr, j.dposition)
        };
        let h = 1e-5;
        let cases = [
            (Convention::TorsionFree, [0.0, 0.0]),
            (Convention::TorsionFree, [1e-7, -2e-7]),
            (Convention::TorsionFree, [0.4, 0.5]),
            (Convention::TorsionFree, [0.7, -1.9]),
            (Convention::TorsionFree, [-2.5, 1.1]),
            (Convention::PaperEq10, [0.4, 0.5]),
            (Convention::PaperEq10, [0.7, -1.9]),
            (Convention::PaperEq10, [-2.5, 1.1]),
        ];
        for (conv, theta) in cases {
            let jet = segment_jet2(theta, 0.2, conv);
            for (i, &(k, l)) in PAIRS.iter().enumerate() {
                let mut tp = theta;
                let mut tm = theta;
                tp[l] += h;
                tm[l] -= h;
                let ((drp, dpp), (drm, dpm)) = (first(tp, conv), first(tm, conv));
                let ddr = (drp[k] - drm[k]) / (2.0 * h);
                let ddp = (dpp[k] - dpm[k]) / (2.0 * h);
                let er = (ddr - jet.ddrotation[i]).amax();
                let ep = (ddp - jet.ddposition[i]).amax();
                assert!(er < 1e-9, "{conv:?} {theta:?} ∂²R[{k}{l}]: error {er:e}");
                assert!(ep < 1e-9, "{conv:?} {theta:?} ∂²p[{k}{l}]: error {ep:e}");
            }
        }
    }
}
