//! Keep the hand in a tip camera's view (a cost for eye-in-hand robots).

use super::{node_block, CostTerm};
use crate::model::KinematicModel;
use crate::window::{Eval, Layout};
use nalgebra::{Isometry3, Matrix3, Vector3};
use std::sync::{Arc, Mutex};

/// Where the camera should look, relative to the window's targets: the
/// point looked at by node `j` is `targets[j] + offset` [m, world]. Shared
/// between the [`Visibility`] term inside a planner and the loop that
/// knows the offset (the tip may be told to stay a stand-off away from the
/// hand, which the camera should still face).
#[derive(Debug, Clone, Default)]
pub struct LookOffset(Arc<Mutex<Vector3<f64>>>);

/// Two handles are equal when they share one offset.
impl PartialEq for LookOffset {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl LookOffset {
    /// Set the offset [m, world].
    pub fn set(&self, offset: Vector3<f64>) {
        if let Ok(mut g) = self.0.lock() {
            *g = offset;
        }
    }
    /// The offset [m, world] (zero if it could not be read).
    pub fn get(&self) -> Vector3<f64> {
        self.0
            .lock()
            .map(|g| *g)
            .unwrap_or_else(|_| Vector3::zeros())
    }
}

/// `w Σ_{j=1}^{T} ‖u_j − e_z‖²` (`visibility`): `u_j` is the unit direction
/// from the tip camera to the point looked at (`targets[j] + offset`), in
/// the camera frame, and `e_z` the optical axis; the term is
/// `2w(1 − cos α_j)` with `α_j` the angle between the axis and the hand,
/// zero only when the camera faces it. Gauss-Newton Hessian (its
/// residual curvature is left out, so with this term on, the
/// exact-Hessian SQP converges linearly where the term is active).
#[derive(Debug, Clone)]
pub struct Visibility {
    weight: f64,
    tip_from_camera: Isometry3<f64>,
    offset: LookOffset,
    /// ∂r/∂q of one node, 3 × n, column-major (grown once).
    cols: Vec<Vector3<f64>>,
}

impl Visibility {
    /// The term with weight `weight` (> 0, finite; `None` otherwise) for a
    /// camera at `tip_from_camera` (its z axis the optical axis), looking at
    /// the targets plus `offset`.
    pub fn new(weight: f64, tip_from_camera: Isometry3<f64>, offset: LookOffset) -> Option<Self> {
        (weight > 0.0 && weight.is_finite()).then(|| Visibility {
            weight,
            tip_from_camera,
            offset,
            cols: Vec::new(),
        })
    }

    /// Residual `√w (u − e_z)` of node `j`, and the pieces of its Jacobian:
    /// `∂r = M (J_v + J_ω × a)` with `M` (3 × 3) and the lever `a = P − p_tip`.
    fn residual<M: KinematicModel + ?Sized>(
        &self,
        e: &Eval<M>,
        j: usize,
        offset: &Vector3<f64>,
    ) -> Option<(Vector3<f64>, Matrix3<f64>, Vector3<f64>)> {
        let tip = e.model.tip_pose(e.node(j as isize)).ok()?;
        let cam = tip * self.tip_from_camera;
        let point = e.window.targets.get(j)? + offset;
        let d = point - cam.translation.vector;
        let b = cam.rotation.inverse() * d;
        let nb = b.norm();
        if !(nb > 1e-9) || !nb.is_finite() {
            return None;
        }
        let u = b / nb;
        let s = self.weight.sqrt();
        let r = (u - Vector3::z()) * s;
        // ∂b = −R_camᵀ (J_v + J_ω × (P − p_tip)); ∂u = (I − uuᵀ) ∂b / |b|.
        let m = (Matrix3::identity() - u * u.transpose())
            * cam.rotation.to_rotation_matrix().matrix().transpose()
            * (-s / nb);
        Some((r, m, point - tip.translation.vector))
    }
}

impl<M: KinematicModel + ?Sized> CostTerm<M> for Visibility {
    fn name(&self) -> &'static str {
        "visibility"
    }

    fn hessian_pattern(&self, l: &Layout, out: &mut Vec<(usize, usize)>) {
        for j in 1..=l.horizon as isize {
            node_block(l, j, out);
        }
    }

    fn value(&mut self, e: &Eval<M>) -> f64 {
        let off = self.offset.get();
        (1..=e.layout.horizon)
            .map(|j| {
                self.residual(e, j, &off)
                    .map_or(0.0, |(r, _, _)| r.norm_squared())
            })
            .sum()
    }

    fn linearize(&mut self, e: &Eval<M>, grad: &mut [f64], hess: &mut [f64]) {
        let l = e.layout;
        let off = self.offset.get();
        if self.cols.len() != l.n {
            self.cols.resize(l.n, Vector3::zeros());
        }
        let mut k = 0;
        for j in 1..=l.horizon {
            let Some((r, m, a)) = self.residual(e, j, &off) else {
                // (A degenerate node contributes nothing; keep the pattern.)
                let len = l.n * (l.n + 1) / 2;
                hess[k..k + len].fill(0.0);
                k += len;
                continue;
            };
            let jac = &e.jacs[j];
            for (c, col) in self.cols.iter_mut().enumerate() {
                let jv = Vector3::new(jac[(0, c)], jac[(1, c)], jac[(2, c)]);
                let jw = Vector3::new(jac[(3, c)], jac[(4, c)], jac[(5, c)]);
                *col = m * (jv + jw.cross(&a));
            }
            for bcol in 0..l.n {
                let vb = l.var(j as isize, bcol).unwrap();
                grad[vb] += 2.0 * r.dot(&self.cols[bcol]);
                for acol in 0..=bcol {
                    hess[k] = 2.0 * self.cols[acol].dot(&self.cols[bcol]);
                    k += 1;
                }
            }
        }
    }
}
