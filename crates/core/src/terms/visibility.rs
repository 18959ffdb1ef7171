//! Keep the hand in a tip camera's view (a cost for eye-in-hand robots).

use super::{node_block, CostTerm, NodeBlocks};
use crate::model::{Jacobian6, KinematicModel, Pose};
use crate::window::{Eval, Layout};
use nalgebra::{Isometry3, Matrix3, Vector3};
use std::sync::{Arc, Mutex};

/// Where the camera should look, relative to the window's targets: the
/// point looked at by node `j` is `targets[j] + offset` [m, world]. Shared
/// between the [`Visibility`] term inside a planner and the loop that
/// knows the offset (the tip may be told to stay a stand-off away from the
/// hand, which the camera should still face). The loop can also pause the
/// term ([`pause`](Self::pause)): when no hand is followed the targets are
/// the tip itself, there is nothing to look at, and facing `tip + offset`
/// would turn the camera, move the tip and with it the target, a drift with
/// no hand at all.
#[derive(Debug, Clone, Default)]
pub struct LookOffset(Arc<Mutex<Look>>);

#[derive(Debug, Clone, Copy, Default)]
struct Look {
    offset: Vector3<f64>,
    paused: bool,
}

/// Two handles are equal when they share one offset.
impl PartialEq for LookOffset {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl LookOffset {
    /// Set the offset [m, world] (and resume the term if paused).
    pub fn set(&self, offset: Vector3<f64>) {
        if let Ok(mut g) = self.0.lock() {
            *g = Look {
                offset,
                paused: false,
            };
        }
    }
    /// The offset [m, world] (zero if it could not be read).
    pub fn get(&self) -> Vector3<f64> {
        self.0
            .lock()
            .map(|g| g.offset)
            .unwrap_or_else(|_| Vector3::zeros())
    }
    /// Pause (`true`) or resume (`false`) the [`Visibility`] term: paused it
    /// costs nothing and adds nothing to the gradient or Hessian.
    pub fn pause(&self, paused: bool) {
        if let Ok(mut g) = self.0.lock() {
            g.paused = paused;
        }
    }
    /// Whether the term is paused (also when the offset cannot be read).
    pub fn paused(&self) -> bool {
        self.active().is_none()
    }
    /// The offset [m, world] while the term is active; `None` when paused or
    /// unreadable (one read for the term's evaluations).
    fn active(&self) -> Option<Vector3<f64>> {
        self.0.lock().ok().filter(|g| !g.paused).map(|g| g.offset)
    }
}

/// `w Σ_{j=1}^{T} ‖u_j − e_z‖²` (`visibility`): `u_j` is the unit direction
/// from the tip camera to the point looked at (`targets[j] + offset`), in
/// the camera frame, and `e_z` the optical axis; the term is
/// `2w(1 − cos α_j)` with `α_j` the angle between the axis and the hand,
/// zero only when the camera faces it. [`linearize`](CostTerm::linearize)
/// writes the Gauss-Newton Hessian; for the exact-Hessian planner
/// [`node_hessian`](CostTerm::node_hessian) gives the full one (with the
/// residual curvature), analytically: the term is `c(b) = 2w(1 − b_z/|b|)`
/// of the hand's position `b = R_camᵀ(P − p_cam)` in the camera frame, so
/// `∇²c = Bᵀ ∇²_b c B + Σ_k ∂c/∂b_k ∇²b_k` with `B = ∂b/∂q = −R_camᵀ v^a`
/// (`v^a_i = v_i + ω_i × (P − p_tip)`, the velocity of the tip-fixed point
/// at the hand) and `∇²b_ij = R_camᵀ(ω_i × v^a_j + ω_j × v^a_i − H^a_ij)`,
/// where `H^a` is the Hessian of that tip-fixed point
/// ([`KinematicModel::tip_point_hessian`]). One pose and one point Hessian
/// per node; no allocation after the first call.
#[derive(Debug, Clone)]
pub struct Visibility {
    weight: f64,
    tip_from_camera: Isometry3<f64>,
    offset: LookOffset,
    /// ∂r/∂q of one node, 3 × n, column-major (grown once).
    cols: Vec<Vector3<f64>>,
    /// Work of `node_hessian` (grown once): the velocities `v^a_i` and the
    /// angular velocities `ω_i` of one node, the point Hessian (`3·n·n`).
    va: Vec<Vector3<f64>>,
    omega: Vec<Vector3<f64>>,
    point_hess: Vec<f64>,
    /// The node blocks before they are added (`T·n²`; all or nothing).
    acc: Vec<f64>,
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
            va: Vec::new(),
            omega: Vec::new(),
            point_hess: Vec::new(),
            acc: Vec::new(),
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
        let tip = e.tip_pose(j).ok()?;
        self.residual_at(&tip, e.window.targets.get(j)? + offset)
    }

    /// [`residual`](Self::residual) for a tip pose and the point looked at.
    fn residual_at(
        &self,
        tip: &Pose,
        point: Vector3<f64>,
    ) -> Option<(Vector3<f64>, Matrix3<f64>, Vector3<f64>)> {
        let cam = tip * self.tip_from_camera;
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

/// `∂r/∂q_c = M (J_v,c + J_ω,c × a)` for every column `c` of `jac`.
fn residual_columns(
    cols: &mut [Vector3<f64>],
    m: &Matrix3<f64>,
    a: &Vector3<f64>,
    jac: &Jacobian6,
) {
    for (c, col) in cols.iter_mut().enumerate() {
        let jv = Vector3::new(jac[(0, c)], jac[(1, c)], jac[(2, c)]);
        let jw = Vector3::new(jac[(3, c)], jac[(4, c)], jac[(5, c)]);
        *col = m * (jv + jw.cross(a));
    }
}

impl Visibility {
    /// The exact Hessian of node `j`'s term into `out` (`n × n`, row-major,
    /// added to), with the node's tip pose and Jacobian (see the type's
    /// docs).
    /// `None` if the model fails; a degenerate direction (the hand at the
    /// camera) adds nothing, as in the gradient.
    fn node_exact<M: KinematicModel + ?Sized>(
        &mut self,
        model: &M,
        q: &[f64],
        (tip, jac): (Pose, &Jacobian6),
        point: Vector3<f64>,
        out: &mut [f64],
    ) -> Option<()> {
        let n = q.len();
        let cam = tip * self.tip_from_camera;
        let r_cam = cam.rotation.to_rotation_matrix().into_inner();
        let b = r_cam.transpose() * (point - cam.translation.vector);
        let nb = b.norm();
        if !(nb > 1e-9) || !nb.is_finite() {
            return Some(());
        }
        let u = b / nb;
        let w2 = 2.0 * self.weight;
        let ez = Vector3::z();
        // ∇_b c and ∇²_b c of c = 2w(1 − u_z).
        let gb = (ez - u * u.z) * (-w2 / nb);
        let gbb = (ez * u.transpose() + u * ez.transpose() + Matrix3::identity() * u.z
            - u * u.transpose() * (3.0 * u.z))
            * (w2 / (nb * nb));
        // Velocities of the tip-fixed point at the hand, and ∂b/∂q = −R_camᵀ v^a.
        let lever = point - tip.translation.vector;
        for c in 0..n {
            let v = Vector3::new(jac[(0, c)], jac[(1, c)], jac[(2, c)]);
            let om = Vector3::new(jac[(3, c)], jac[(4, c)], jac[(5, c)]);
            self.omega[c] = om;
            self.va[c] = v + om.cross(&lever);
            self.cols[c] = -(r_cam.transpose() * self.va[c]);
        }
        let offset = tip.rotation.inverse() * lever;
        model
            .tip_point_hessian(q, &offset, &mut self.point_hess)
            .ok()?;
        // ∂c/∂b in world axes: Σ_k ∂c/∂b_k ∇²b_k = gwᵀ(ω_i × v^a_j + ω_j × v^a_i − H^a_ij).
        let gw = r_cam * gb;
        let nn = n * n;
        for i in 0..n {
            let gi = gbb * self.cols[i];
            for j in 0..=i {
                let h = &self.point_hess;
                let ha = Vector3::new(h[i * n + j], h[nn + i * n + j], h[2 * nn + i * n + j]);
                let second =
                    self.omega[i].cross(&self.va[j]) + self.omega[j].cross(&self.va[i]) - ha;
                let v = self.cols[j].dot(&gi) + gw.dot(&second);
                out[i * n + j] += v;
                if j != i {
                    out[j * n + i] += v;
                }
            }
        }
        Some(())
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
        let Some(off) = self.offset.active() else {
            return 0.0;
        };
        (1..=e.layout.horizon)
            .map(|j| {
                self.residual(e, j, &off)
                    .map_or(0.0, |(r, _, _)| r.norm_squared())
            })
            .sum()
    }

    fn linearize(&mut self, e: &Eval<M>, grad: &mut [f64], hess: &mut [f64]) {
        let l = e.layout;
        let Some(off) = self.offset.active() else {
            // (Paused: nothing, in the same pattern.)
            let len = l.horizon * l.n * (l.n + 1) / 2;
            hess[..len].fill(0.0);
            return;
        };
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
            residual_columns(&mut self.cols, &m, &a, &e.jacs[j]);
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

    fn node_hessian(&mut self, e: &Eval<M>, blocks: &mut NodeBlocks) -> bool {
        let Some(off) = self.offset.active() else {
            return true;
        };
        let l = e.layout;
        let n = l.n;
        if self.cols.len() != n {
            self.cols.resize(n, Vector3::zeros());
        }
        if self.va.len() != n {
            self.va.resize(n, Vector3::zeros());
            self.omega.resize(n, Vector3::zeros());
        }
        if self.point_hess.len() != 3 * n * n {
            self.point_hess.resize(3 * n * n, 0.0);
        }
        if self.acc.len() != n * n * l.horizon {
            self.acc.resize(n * n * l.horizon, 0.0);
        }
        let mut acc = std::mem::take(&mut self.acc);
        acc.fill(0.0);
        let mut ok = true;
        for j in 1..=l.horizon {
            let (Some(target), Some(jac)) = (e.window.targets.get(j), e.jacs.get(j)) else {
                ok = false;
                break;
            };
            let Ok(tip) = e.tip_pose(j) else {
                ok = false;
                break;
            };
            let b = &mut acc[(j - 1) * n * n..j * n * n];
            if self
                .node_exact(e.model, e.node(j as isize), (tip, jac), target + off, b)
                .is_none()
            {
                ok = false;
                break;
            }
        }
        if ok {
            for j in 1..=l.horizon {
                for (o, v) in blocks
                    .block_mut(j)
                    .iter_mut()
                    .zip(&acc[(j - 1) * n * n..j * n * n])
                {
                    *o += v;
                }
            }
        }
        self.acc = acc;
        ok
    }
}
