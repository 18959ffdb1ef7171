//! A half-space the tip must stay in (a user-style constraint).

use super::{ConstraintKind, ConstraintTerm, NodeBlocks, Violation};
use crate::model::KinematicModel;
use crate::qp::Cone;
use crate::window::{Eval, Layout};
use nalgebra::Vector3;

/// The tip stays on one side of a plane at every free node:
/// `n̂ · (f_FK(q_j) − point) ≥ 0` for `j = 1 … T` (a table, a wall, the
/// person's side of the workspace), linearized with the tip Jacobian.
#[derive(Debug, Clone, PartialEq)]
pub struct TipHalfSpace {
    name: String,
    point: Vector3<f64>,
    normal: Vector3<f64>,
}

impl TipHalfSpace {
    /// The half-space `{p : normal · (p − point) ≥ 0}` [m, world]; `None` if
    /// `normal` is zero or not finite. `name` appears in reports.
    pub fn new(name: impl Into<String>, point: Vector3<f64>, normal: Vector3<f64>) -> Option<Self> {
        let normal = normal.try_normalize(1e-12)?;
        (point.iter().chain(normal.iter()).all(|v| v.is_finite())).then(|| TipHalfSpace {
            name: name.into(),
            point,
            normal,
        })
    }

    /// Signed distance of `p` from the plane (positive: inside) [m].
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(&(p - self.point))
    }
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for TipHalfSpace {
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Other
    }
    fn cones(&self, l: &Layout, _: bool, out: &mut Vec<Cone>) {
        out.push(Cone::Nonnegative(l.horizon));
    }
    fn rows_per_node(&self, _: &Layout, _: bool) -> Option<usize> {
        Some(1)
    }
    fn jacobian_pattern(&self, l: &Layout, _: bool, out: &mut Vec<(usize, usize)>) {
        for j in 1..=l.horizon {
            out.extend((0..l.n).map(|c| (j - 1, l.var(j as isize, c).unwrap())));
        }
    }
    fn linearize(&mut self, e: &Eval<M>, _: bool, a: &mut [f64], b: &mut [f64]) {
        // s = d(q) + n̂ᵀJ δ ≥ 0  ⇔  (−n̂ᵀJ) δ + s = d(q).
        let mut k = 0;
        for j in 1..=e.layout.horizon {
            let jac = &e.jacs[j];
            for c in 0..e.layout.n {
                a[k] = -(self.normal.x * jac[(0, c)]
                    + self.normal.y * jac[(1, c)]
                    + self.normal.z * jac[(2, c)]);
                k += 1;
            }
            b[j - 1] = self.distance(&e.tips[j]);
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        for j in 1..=e.layout.horizon {
            v.add(-self.distance(&e.tips[j]));
        }
    }
    /// `−z_j n̂·∇²p(q_j)` at every free node.
    fn node_hessian(&mut self, e: &Eval<M>, _: bool, z: &[f64], blocks: &mut NodeBlocks) -> bool {
        for j in 1..=e.layout.horizon {
            let Some(h) = e.tip_hessian(j) else {
                return false;
            };
            let zj = z[j - 1];
            blocks.add_tip_curvature(
                j,
                [
                    -zj * self.normal.x,
                    -zj * self.normal.y,
                    -zj * self.normal.z,
                ],
                h,
            );
        }
        true
    }
}
