//! The slack-relaxed terminal constraint (Eq. 17).

use super::{node_block, ConstraintKind, ConstraintTerm, NodeBlocks, Violation};
use crate::model::KinematicModel;
use crate::qp::Cone;
use crate::window::{Eval, Layout};
use nalgebra::Vector3;

/// The terminal constraint of Eq. 17 relaxed by a slack `σ`:
/// `‖f_FK(q_T) − p(t_T)‖ ≤ ε_terminal + σ`. The planner owns `σ`: it keeps
/// `σ ≥ 0` and adds `ρ·σ` to the cost (an exact L1 penalty), so `σ = 0`
/// whenever the target is reachable.
#[derive(Debug, Clone, Copy, Default)]
pub struct Terminal;

impl Terminal {
    fn rows(conic: bool) -> usize {
        if conic {
            4
        } else {
            1 + 6
        }
    }
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for Terminal {
    fn name(&self) -> &'static str {
        "terminal"
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Terminal
    }
    fn cones(&self, _: &Layout, conic: bool, out: &mut Vec<Cone>) {
        out.push(if conic {
            Cone::SecondOrder(4)
        } else {
            Cone::Nonnegative(Self::rows(false))
        });
    }
    fn jacobian_pattern(&self, l: &Layout, conic: bool, out: &mut Vec<(usize, usize)>) {
        let t = l.horizon as isize;
        let sl = l.slack();
        if conic {
            out.push((0, sl));
            for d in 0..3 {
                out.extend((0..l.n).map(|c| (1 + d, l.var(t, c).unwrap())));
            }
        } else {
            for r in 0..Self::rows(false) {
                out.extend((0..l.n).map(|c| (r, l.var(t, c).unwrap())));
                out.push((r, sl));
            }
        }
    }
    fn linearize(&mut self, e: &Eval<M>, conic: bool, a: &mut [f64], b: &mut [f64]) {
        let l = e.layout;
        let t = l.horizon;
        let err = e.tip_error(t);
        let jac = &e.jacs[t];
        let eps = e.window.terminal_tolerance + e.slack;
        let mut k = 0;
        if conic {
            // s = (ε + σ + δσ, e + J δ) ∈ SOC.
            a[k] = -1.0;
            k += 1;
            b[0] = eps;
            for d in 0..3 {
                for c in 0..l.n {
                    a[k] = -jac[(d, c)];
                    k += 1;
                }
                b[1 + d] = err[d];
            }
        } else {
            // Rows uᵀ(e + J δ) ≤ ε + σ + δσ for u = ê (tangent) and ±axes (box).
            let norm = err.norm();
            let hat = if norm > 0.0 {
                err / norm
            } else {
                Vector3::zeros()
            };
            let dirs = [
                hat,
                Vector3::x(),
                -Vector3::x(),
                Vector3::y(),
                -Vector3::y(),
                Vector3::z(),
                -Vector3::z(),
            ];
            for (r, u) in dirs.iter().enumerate() {
                for c in 0..l.n {
                    a[k] = u.x * jac[(0, c)] + u.y * jac[(1, c)] + u.z * jac[(2, c)];
                    k += 1;
                }
                a[k] = -1.0;
                k += 1;
                b[r] = eps - u.dot(&err);
            }
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        v.add(e.tip_error(e.layout.horizon).norm() - e.window.terminal_tolerance - e.slack);
    }
    fn hessian_pattern(&self, l: &Layout, _: bool, out: &mut Vec<(usize, usize)>) {
        node_block(l, l.horizon as isize, out);
    }
    /// `λ ∇²‖e‖ ≈ (λ/‖e‖)·Jᵀ(I − êêᵀ)J` (the Gauss-Newton part of the norm's
    /// Hessian), λ the multiplier of the norm constraint.
    fn add_hessian(&mut self, e: &Eval<M>, conic: bool, z: &[f64], hess: &mut [f64]) {
        let l = e.layout;
        let err = e.tip_error(l.horizon);
        let norm = err.norm().max(1e-9);
        let hat = err / norm;
        // Conic: z = (λ, −λ ê…) with λ = z₀; QP-only: the tangent row's multiplier.
        let lambda = z[0].max(0.0) / norm;
        let jac = &e.jacs[l.horizon];
        let _ = conic;
        let mut k = 0;
        for b in 0..l.n {
            let jb = Vector3::new(jac[(0, b)], jac[(1, b)], jac[(2, b)]);
            let pb = jb - hat * hat.dot(&jb);
            for a in 0..=b {
                let ja = Vector3::new(jac[(0, a)], jac[(1, a)], jac[(2, a)]);
                hess[k] = lambda * ja.dot(&pb);
                k += 1;
            }
        }
    }
    /// Exact curvature at node T. Conic rows `s = (ε + σ, e(q_T))`: the
    /// cone is exact in the QP, so only `−Σ_d z_{1+d} ∇²p_d` (the planner's
    /// exact-Hessian mode linearizes every cone, so it asks for this only
    /// through other drivers of the term). QP-only rows
    /// `ε + σ − uᵀe(q_T)` (the tangent row stands for `ε + σ − ‖e‖`):
    /// `z₀ ∇²‖e‖ + Σ_{r≥1} z_r u_rᵀ∇²p`, with
    /// `∇²‖e‖ = Jᵀ(I − êêᵀ)J/‖e‖ + Σ_d ê_d ∇²p_d`.
    fn node_hessian(
        &mut self,
        e: &Eval<M>,
        conic: bool,
        z: &[f64],
        blocks: &mut NodeBlocks,
    ) -> bool {
        let l = e.layout;
        let t = l.horizon;
        let Some(h) = e.tip_hessian(t) else {
            return false;
        };
        if conic {
            blocks.add_contribution(t, false, |b| {
                NodeBlocks::add_tip_curvature_to(b, [-z[1], -z[2], -z[3]], h);
            });
            return true;
        }
        let err = e.tip_error(t);
        let norm = err.norm().max(1e-9);
        let hat = err / norm;
        let dirs = [
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::y(),
            Vector3::z(),
            -Vector3::z(),
        ];
        let mut w = hat * z[0];
        for (u, zr) in dirs.iter().zip(&z[1..]) {
            w += u * *zr;
        }
        let lambda = z[0] / norm;
        let jac = &e.jacs[t];
        let n = l.n;
        // Exact also while the slack is positive (the multiplier then sits
        // at the penalty ρ): σ absorbs the constraint, so the reduced
        // Hessian is the whole q-block and is positive semidefinite at a
        // minimum; the inertia correction handles it away from one.
        // (Clipping this contribution to its positive part made relaxed
        // windows converge linearly.)
        blocks.add_contribution(t, false, |b| {
            NodeBlocks::add_tip_curvature_to(b, [w.x, w.y, w.z], h);
            // λ·Jᵀ(I − êêᵀ)J/‖e‖ is the norm's curvature; the active
            // constraint pins the step along Jᵀê, where we add λ·JᵀêêᵀJ/‖e‖
            // too (an augmented-Lagrangian term: it changes the step only
            // at second order while the ball is active, and keeps the QP
            // convex where the reduced Hessian is). So: λ·JᵀJ/‖e‖.
            let _ = hat;
            for r in 0..n {
                let jr = Vector3::new(jac[(0, r)], jac[(1, r)], jac[(2, r)]);
                for c in 0..n {
                    let jc = Vector3::new(jac[(0, c)], jac[(1, c)], jac[(2, c)]);
                    b[r * n + c] += lambda * jc.dot(&jr);
                }
            }
        });
        true
    }
}
