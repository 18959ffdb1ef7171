//! Curvature limits (Eq. 17).

use super::{ConstraintKind, ConstraintTerm, Violation};
use crate::model::{CurvatureStructure, KinematicModel};
use crate::qp::Cone;
use crate::window::{Eval, Layout};

/// Sides of the polygon that bounds a linearized curvature disk (QP-only
/// backends): the circumscribed axis-aligned square, so it never cuts off
/// feasible points; each side is a bound on one coordinate.
const POLYGON: usize = 4;

/// Curvature limits `κ_s(q_j) ≤ κmax_s` at every free node and segment.
///
/// With a conic backend and the bending-vector structure this is the exact
/// cone `‖θ_s‖ ≤ κmax_s·L_s`. Otherwise the norm is linearized at the present
/// point (`θ̂ᵀ(θ + δ) ≤ κmax L`, exact at a converged point) and the
/// circumscribed square bounds the step.
#[derive(Debug, Clone)]
pub struct CurvatureLimit {
    segments: Vec<(CurvatureStructure, f64)>,
    grad: Vec<f64>,
}

impl CurvatureLimit {
    /// From the model's segments.
    pub fn new<M: KinematicModel + ?Sized>(model: &M) -> Self {
        CurvatureLimit {
            segments: (0..model.segment_count())
                .map(|s| (model.curvature_structure(s), model.curvature_limit(s)))
                .collect(),
            grad: vec![0.0; model.dof()],
        }
    }

    fn rows(structure: &CurvatureStructure, conic: bool) -> usize {
        match *structure {
            CurvatureStructure::ScaledNorm { len, .. } if conic => 1 + len,
            CurvatureStructure::ScaledNorm { len: 2, .. } => 1 + POLYGON,
            CurvatureStructure::ScaledNorm { len, .. } => 1 + 2 * len,
            CurvatureStructure::General => 1,
        }
    }
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for CurvatureLimit {
    fn name(&self) -> &'static str {
        "curvature"
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Curvature
    }
    fn rows_per_node(&self, _: &Layout, conic: bool) -> Option<usize> {
        Some(
            self.segments
                .iter()
                .map(|(s, _)| Self::rows(s, conic))
                .sum(),
        )
    }
    fn cones(&self, l: &Layout, conic: bool, out: &mut Vec<Cone>) {
        for _ in 0..l.horizon {
            for (s, _) in &self.segments {
                let rows = Self::rows(s, conic);
                out.push(match s {
                    CurvatureStructure::ScaledNorm { .. } if conic => Cone::SecondOrder(rows),
                    _ => Cone::Nonnegative(rows),
                });
            }
        }
    }
    fn jacobian_pattern(&self, l: &Layout, conic: bool, out: &mut Vec<(usize, usize)>) {
        let mut row = 0;
        for j in 1..=l.horizon as isize {
            for (s, _) in &self.segments {
                match *s {
                    CurvatureStructure::ScaledNorm { offset, len, .. } if conic => {
                        out.extend((0..len).map(|k| (row + 1 + k, l.var(j, offset + k).unwrap())));
                    }
                    CurvatureStructure::ScaledNorm { offset, len: 2, .. } => {
                        // Tangent row on both coordinates; the square's sides
                        // are bounds, one coordinate each.
                        out.extend((0..2).map(|k| (row, l.var(j, offset + k).unwrap())));
                        for p in 0..POLYGON {
                            out.push((row + 1 + p, l.var(j, offset + p % 2).unwrap()));
                        }
                    }
                    CurvatureStructure::ScaledNorm { offset, len, .. } => {
                        let rows = Self::rows(s, conic);
                        for r in 0..rows {
                            out.extend((0..len).map(|k| (row + r, l.var(j, offset + k).unwrap())));
                        }
                    }
                    CurvatureStructure::General => {
                        out.extend((0..l.n).map(|c| (row, l.var(j, c).unwrap())))
                    }
                }
                row += Self::rows(s, conic);
            }
        }
    }
    fn linearize(&mut self, e: &Eval<M>, conic: bool, a: &mut [f64], b: &mut [f64]) {
        let (mut k, mut row) = (0, 0);
        for j in 1..=e.layout.horizon as isize {
            let q = e.node(j);
            for (seg, &(s, kmax)) in self.segments.iter().enumerate() {
                match s {
                    CurvatureStructure::ScaledNorm { offset, len, scale } => {
                        let radius = kmax / scale;
                        let blk = &q[offset..offset + len];
                        if conic {
                            // s = (R, θ + δ) ∈ SOC:  A = [0; −I], b = (R, θ).
                            b[row] = radius;
                            for (i, t) in blk.iter().enumerate() {
                                a[k] = -1.0;
                                k += 1;
                                b[row + 1 + i] = *t;
                            }
                        } else {
                            // Tangent row: θ̂ᵀ δ ≤ R − ‖θ‖ (an empty row at θ = 0,
                            // where the polygon alone bounds the step).
                            let norm = blk.iter().map(|t| t * t).sum::<f64>().sqrt();
                            for i in 0..len {
                                a[k] = if norm > 0.0 { blk[i] / norm } else { 0.0 };
                                k += 1;
                            }
                            b[row] = radius - norm;
                            // Outer polygon (len 2) or box: uᵀδ ≤ R − uᵀθ.
                            let mut r = row + 1;
                            if len == 2 {
                                // Sides x ≤ R, y ≤ R, −x ≤ R, −y ≤ R.
                                for p in 0..POLYGON {
                                    let sign = if p < 2 { 1.0 } else { -1.0 };
                                    a[k] = sign;
                                    k += 1;
                                    b[r] = radius - sign * blk[p % 2];
                                    r += 1;
                                }
                            } else {
                                for i in 0..len {
                                    for sign in [1.0, -1.0] {
                                        for m in 0..len {
                                            a[k] = if m == i { sign } else { 0.0 };
                                            k += 1;
                                        }
                                        b[r] = radius - sign * blk[i];
                                        r += 1;
                                    }
                                }
                            }
                        }
                    }
                    CurvatureStructure::General => {
                        let kappa = e.model.curvature(q, seg).unwrap_or(f64::NAN);
                        if e.model.curvature_gradient(q, seg, &mut self.grad).is_err() {
                            self.grad.fill(0.0);
                        }
                        for c in 0..e.layout.n {
                            a[k] = self.grad[c];
                            k += 1;
                        }
                        b[row] = kmax - kappa;
                    }
                }
                row += Self::rows(&s, conic);
            }
        }
    }
    fn hessian_pattern(&self, l: &Layout, conic: bool, out: &mut Vec<(usize, usize)>) {
        if conic {
            return;
        }
        for j in 1..=l.horizon as isize {
            for (s, _) in &self.segments {
                if let CurvatureStructure::ScaledNorm { offset, len, .. } = *s {
                    for b in 0..len {
                        for a in 0..=b {
                            out.push((
                                l.var(j, offset + a).unwrap(),
                                l.var(j, offset + b).unwrap(),
                            ));
                        }
                    }
                }
            }
        }
    }
    /// Linearized norm (every backend in the exact-Hessian mode): `λ ∇²‖θ‖ =
    /// (λ/‖θ‖)(I − θ̂θ̂ᵀ)`, the curvature of the limit in the Lagrangian's
    /// Hessian, so the SQP converges quadratically with an active limit. λ
    /// is the limit's multiplier: the tangent row's plus the radial part of
    /// the square's (or box's) sides' (see [`radial_multiplier`]).
    fn add_hessian(&mut self, e: &Eval<M>, conic: bool, z: &[f64], hess: &mut [f64]) {
        if conic {
            return;
        }
        let (mut k, mut row) = (0, 0);
        for j in 1..=e.layout.horizon as isize {
            let q = e.node(j);
            for (s, _) in &self.segments {
                if let CurvatureStructure::ScaledNorm { offset, len, .. } = *s {
                    let blk = &q[offset..offset + len];
                    let norm = blk.iter().map(|t| t * t).sum::<f64>().sqrt();
                    let w = if norm > 1e-9 {
                        radial_multiplier(&z[row..row + Self::rows(s, conic)], blk, norm) / norm
                    } else {
                        0.0
                    };
                    for b in 0..len {
                        for a in 0..=b {
                            let delta = if a == b { 1.0 } else { 0.0 };
                            hess[k] = if norm > 1e-9 {
                                w * (delta - blk[a] * blk[b] / (norm * norm))
                            } else {
                                0.0
                            };
                            k += 1;
                        }
                    }
                }
                row += Self::rows(s, conic);
            }
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        for j in 1..=e.layout.horizon as isize {
            for (seg, &(_, kmax)) in self.segments.iter().enumerate() {
                v.add(e.model.curvature(e.node(j), seg).unwrap_or(f64::INFINITY) - kmax);
            }
        }
    }
}

/// The multiplier of the norm limit `‖θ‖ ≤ R` from the QP's rows of one
/// segment (`z`: the tangent row, then the sides of the square, `len = 2`,
/// or of the box, `2·len` rows): the tangent row's plus each side's times
/// the radial component `max(0, uᵀθ̂)` of its normal `u`. Where the disk
/// touches a side (θ = ±R·e_c), the side and the tangent row are the same
/// constraint and the QP may put the multiplier on either; only their sum
/// is the limit's multiplier, and with the tangent row's alone the limit's
/// curvature went missing from the Hessian whenever the side took it (a
/// T_w = 30 closed-loop window then crept at the iteration cap along the
/// bending plane's rotation at the last node).
fn radial_multiplier(z: &[f64], theta: &[f64], norm: f64) -> f64 {
    let len = theta.len();
    let mut lam = z[0].max(0.0);
    for (p, zp) in z[1..].iter().enumerate() {
        let (c, sign) = if len == 2 {
            (p % 2, if p < 2 { 1.0 } else { -1.0 })
        } else {
            (p / 2, if p % 2 == 0 { 1.0 } else { -1.0 })
        };
        lam += zp.max(0.0) * (sign * theta[c] / norm).max(0.0);
    }
    lam
}

#[cfg(test)]
mod tests {
    use super::radial_multiplier;

    /// Where the disk touches a side, the side's multiplier is the limit's;
    /// a side facing away from θ adds nothing; between the axes a side
    /// counts with the radial part of its normal.
    #[test]
    fn the_limit_multiplier_includes_the_sides_radial_part() {
        let r = 1.5;
        // len 2: rows tangent, +x, +y, −x, −y.
        let z = [0.2, 0.7, 0.0, 0.0, 0.0];
        assert_eq!(radial_multiplier(&z, &[r, 0.0], r), 0.2 + 0.7);
        assert_eq!(radial_multiplier(&z, &[-r, 0.0], r), 0.2);
        let z = [0.0, 0.0, 0.0, 0.0, 0.4];
        assert_eq!(radial_multiplier(&z, &[0.0, -r], r), 0.4);
        let t = [0.6 * r, 0.8 * r];
        let z = [0.1, 1.0, 1.0, 0.0, 0.0];
        assert!((radial_multiplier(&z, &t, r) - (0.1 + 0.6 + 0.8)).abs() < 1e-15);
        // Negative (interior-point noise) multipliers count as zero.
        assert_eq!(radial_multiplier(&[-1e-12, 0.5], &[r], r), 0.5);
        // len 3 (box): rows tangent, +x, −x, +y, −y, +z, −z.
        let z = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3];
        assert_eq!(radial_multiplier(&z, &[0.0, 0.0, -r], r), 0.3);
        assert_eq!(radial_multiplier(&z, &[0.0, 0.0, r], r), 0.0);
    }
}
