//! Tip alignment (Eq. 16).

use super::{node_block, CostTerm, NodeBlocks};
use crate::model::KinematicModel;
use crate::window::{Eval, Layout};

/// Tip alignment `λ1 Σ_{i=0}^{T} ‖f_FK(q_i) − p(t_i)‖²_{W_p}` (`align`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Alignment {
    /// `W_p` diagonal, per world axis [1/m²].
    pub align: [f64; 3],
    /// `λ1`.
    pub lambda_align: f64,
}

impl<M: KinematicModel + ?Sized> CostTerm<M> for Alignment {
    fn name(&self) -> &'static str {
        "align"
    }

    fn hessian_pattern(&self, l: &Layout, out: &mut Vec<(usize, usize)>) {
        for j in 1..=l.horizon as isize {
            node_block(l, j, out);
        }
    }

    fn value(&mut self, e: &Eval<M>) -> f64 {
        let w = *self;
        (0..=e.layout.horizon)
            .map(|i| {
                let d = e.tip_error(i);
                w.lambda_align
                    * (w.align[0] * d.x * d.x + w.align[1] * d.y * d.y + w.align[2] * d.z * d.z)
            })
            .sum()
    }

    fn linearize(&mut self, e: &Eval<M>, grad: &mut [f64], hess: &mut [f64]) {
        let l = e.layout;
        let w = *self;
        let wd = [
            w.lambda_align * w.align[0],
            w.lambda_align * w.align[1],
            w.lambda_align * w.align[2],
        ];
        let mut k = 0;
        for j in 1..=l.horizon {
            let d = e.tip_error(j);
            let jac = &e.jacs[j];
            for b in 0..l.n {
                let vb = l.var(j as isize, b).unwrap();
                grad[vb] += 2.0
                    * (wd[0] * d.x * jac[(0, b)]
                        + wd[1] * d.y * jac[(1, b)]
                        + wd[2] * d.z * jac[(2, b)]);
                for a in 0..=b {
                    hess[k] = 2.0
                        * (wd[0] * jac[(0, a)] * jac[(0, b)]
                            + wd[1] * jac[(1, a)] * jac[(1, b)]
                            + wd[2] * jac[(2, a)] * jac[(2, b)]);
                    k += 1;
                }
            }
        }
    }

    /// `2 Σ_d w_d (J_dᵀJ_d + e_d ∇²p_d)` at every free node.
    fn node_hessian(&mut self, e: &Eval<M>, blocks: &mut NodeBlocks) -> bool {
        let l = e.layout;
        let w = *self;
        let wd = [
            w.lambda_align * w.align[0],
            w.lambda_align * w.align[1],
            w.lambda_align * w.align[2],
        ];
        for j in 1..=l.horizon {
            let Some(h) = e.tip_hessian(j) else {
                return false;
            };
            let d = e.tip_error(j);
            blocks.add_tip_curvature(
                j,
                [2.0 * wd[0] * d.x, 2.0 * wd[1] * d.y, 2.0 * wd[2] * d.z],
                h,
            );
            let jac = &e.jacs[j];
            let n = l.n;
            let b = blocks.block_mut(j);
            for r in 0..n {
                for c in 0..n {
                    b[r * n + c] += 2.0
                        * (wd[0] * jac[(0, r)] * jac[(0, c)]
                            + wd[1] * jac[(1, r)] * jac[(1, c)]
                            + wd[2] * jac[(2, r)] * jac[(2, c)]);
                }
            }
        }
        true
    }
}
