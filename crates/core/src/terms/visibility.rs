//! Keep the hand in a tip camera's view (a cost for eye-in-hand robots).

use super::{node_block, CostTerm, NodeBlocks};
use crate::model::{Jacobian6, KinematicModel, Pose};
use crate::window::{Eval, Layout};
use nalgebra::{Isometry3, Matrix3, Vector3};
use std::sync::{Arc, Mutex};

/// Step of the forward differences in `node_hessian`, relative to `1 + |q_c|`.
const FD_STEP: f64 = 1e-7;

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
/// zero only when the camera faces it. [`linearize`](CostTerm::linearize)
/// writes the Gauss-Newton Hessian; for the exact-Hessian planner
/// [`node_hessian`](CostTerm::node_hessian) gives the full one (with the
/// residual curvature) by forward differences of the analytic node gradient
/// (step `1e-7·(1 + |q_c|)` rad: relative error about 1e-7, so the SQP's
/// convergence stays fast; n + 1 pose-Jacobian evaluations per node, no
/// allocation after the first call): the model's trait has no second
/// derivatives of the tip orientation, which the direction to the hand
/// depends on.
#[derive(Debug, Clone)]
pub struct Visibility {
    weight: f64,
    tip_from_camera: Isometry3<f64>,
    offset: LookOffset,
    /// ∂r/∂q of one node, 3 × n, column-major (grown once).
    cols: Vec<Vector3<f64>>,
    /// Work of `node_hessian` (grown once): a perturbed node, its Jacobian,
    /// and the node gradients at `q ± h e_c`.
    q_work: Vec<f64>,
    jac_work: Option<Jacobian6>,
    g_plus: Vec<f64>,
    g_minus: Vec<f64>,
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
            q_work: Vec::new(),
            jac_work: None,
            g_plus: Vec::new(),
            g_minus: Vec::new(),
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
        let tip = e.model.tip_pose(e.node(j as isize)).ok()?;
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
    /// Gradient `2 Σ r·∂r/∂q` of one node's term at configuration `q`
    /// looking at `point`, into `g` (zero where the direction is
    /// degenerate; `jac` is work); false if the model fails at `q`.
    fn node_gradient<M: KinematicModel + ?Sized>(
        &mut self,
        model: &M,
        q: &[f64],
        point: Vector3<f64>,
        jac: &mut Jacobian6,
        g: &mut [f64],
    ) -> bool {
        let Ok(tip) = model.tip_pose_jacobian(q, jac) else {
            return false;
        };
        g.fill(0.0);
        if let Some((r, m, a)) = self.residual_at(&tip, point) {
            residual_columns(&mut self.cols, &m, &a, jac);
            for (gc, col) in g.iter_mut().zip(&self.cols) {
                *gc = 2.0 * r.dot(col);
            }
        }
        true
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
        let l = e.layout;
        let n = l.n;
        if self.cols.len() != n {
            self.cols.resize(n, Vector3::zeros());
        }
        if self.q_work.len() != n {
            self.q_work.resize(n, 0.0);
            self.g_plus.resize(n, 0.0);
            self.g_minus.resize(n, 0.0);
        }
        if self.acc.len() != n * n * l.horizon {
            self.acc.resize(n * n * l.horizon, 0.0);
        }
        let off = self.offset.get();
        let (mut q, mut gp, mut gm, mut acc) = (
            std::mem::take(&mut self.q_work),
            std::mem::take(&mut self.g_plus),
            std::mem::take(&mut self.g_minus),
            std::mem::take(&mut self.acc),
        );
        let mut jac = match self.jac_work.take() {
            Some(j) if j.ncols() == n => j,
            _ => Jacobian6::zeros(n),
        };
        acc.fill(0.0);
        let mut ok = true;
        'nodes: for j in 1..=l.horizon {
            let Some(target) = e.window.targets.get(j) else {
                ok = false;
                break;
            };
            let point = target + off;
            q.copy_from_slice(e.node(j as isize));
            let b = &mut acc[(j - 1) * n * n..j * n * n];
            if !self.node_gradient(e.model, &q, point, &mut jac, &mut gm) {
                ok = false;
                break;
            }
            for c in 0..n {
                let q0 = q[c];
                let h = FD_STEP * (1.0 + q0.abs());
                q[c] = q0 + h;
                let up = self.node_gradient(e.model, &q, point, &mut jac, &mut gp);
                q[c] = q0;
                if !up {
                    ok = false;
                    break 'nodes;
                }
                // Column c, symmetrized as it is added: ½(H + Hᵀ).
                for r in 0..n {
                    let v = 0.5 * (gp[r] - gm[r]) / h;
                    b[r * n + c] += v;
                    b[c * n + r] += v;
                }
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
        (self.q_work, self.g_plus, self.g_minus, self.acc) = (q, gp, gm, acc);
        self.jac_work = Some(jac);
        ok
    }
}
