//! Smoothness and continuity (Eq. 16): linear finite-difference stencils.

use super::CostTerm;
use crate::model::KinematicModel;
use crate::window::{Eval, Layout};

/// The linear finite-difference terms of Eq. 16: acceleration smoothness
/// `Σ_{i=0}^{T−1} ‖(q_{i+1} − 2q_i + q_{i−1})/dt²‖²_{W_a}` and velocity
/// continuity `λ2 Σ_{i=0}^{T−1} ‖q_{i+1} − q_i‖²_{W_v}`.
#[derive(Debug, Clone, PartialEq)]
pub enum Stencil {
    /// Acceleration smoothness (`smooth`) with `W_a` (one entry per
    /// coordinate).
    Smooth {
        /// `W_a` diagonal [1/(rad/s²)²].
        accel: Vec<f64>,
    },
    /// Velocity continuity (`cont`) with `λ2` and `W_v`.
    Continuity {
        /// `λ2`.
        lambda_vel: f64,
        /// `W_v` diagonal [1/rad²].
        vel: Vec<f64>,
    },
}

impl Stencil {
    /// (first node offset relative to i, coefficients) of residual i.
    fn coefs(&self) -> (isize, &'static [f64]) {
        match self {
            Stencil::Smooth { .. } => (-1, &[1.0, -2.0, 1.0]),
            Stencil::Continuity { .. } => (0, &[-1.0, 1.0]),
        }
    }

    /// Residual scale: J = Σ weight·(scale·Σ coef q)².
    fn scale<M: ?Sized>(&self, e: &Eval<M>) -> f64 {
        match self {
            Stencil::Smooth { .. } => 1.0 / (e.window.dt * e.window.dt),
            Stencil::Continuity { .. } => 1.0,
        }
    }

    /// Weight of coordinate `c` (see [`scale`](Self::scale)).
    #[inline]
    fn weight(&self, c: usize) -> f64 {
        match self {
            Stencil::Smooth { accel } => accel[c],
            Stencil::Continuity { lambda_vel, vel } => lambda_vel * vel[c],
        }
    }
}

impl<M: KinematicModel + ?Sized> CostTerm<M> for Stencil {
    fn name(&self) -> &'static str {
        match self {
            Stencil::Smooth { .. } => "smooth",
            Stencil::Continuity { .. } => "cont",
        }
    }

    fn hessian_pattern(&self, l: &Layout, out: &mut Vec<(usize, usize)>) {
        let (first, coefs) = self.coefs();
        for i in 0..l.horizon as isize {
            for c in 0..l.n {
                for a in 0..coefs.len() {
                    for b in a..coefs.len() {
                        if let (Some(va), Some(vb)) = (
                            l.var(i + first + a as isize, c),
                            l.var(i + first + b as isize, c),
                        ) {
                            out.push((va.min(vb), va.max(vb)));
                        }
                    }
                }
            }
        }
    }

    fn value(&mut self, e: &Eval<M>) -> f64 {
        let (first, coefs) = self.coefs();
        let (n, traj) = (e.layout.n, e.traj);
        let scale = self.scale(e);
        let mut sum = 0.0;
        for i in 0..e.layout.horizon as isize {
            let s0 = e.layout.store(i + first);
            let nodes = &traj[s0..s0 + coefs.len() * n];
            for c in 0..n {
                let r: f64 = coefs
                    .iter()
                    .enumerate()
                    .map(|(k, a)| a * nodes[k * n + c])
                    .sum::<f64>()
                    * scale;
                sum += self.weight(c) * r * r;
            }
        }
        sum
    }

    fn linearize(&mut self, e: &Eval<M>, grad: &mut [f64], hess: &mut [f64]) {
        let (first, coefs) = self.coefs();
        let l = e.layout;
        let (n, len) = (l.n, coefs.len());
        let traj = e.traj;
        let scale = self.scale(e);
        // Products of the coefficients over the pattern's pairs (a, b ≥ a),
        // for a residual whose nodes are all free.
        let mut pair = [0.0; 6];
        let mut np = 0;
        for a in 0..len {
            for b in a..len {
                pair[np] = coefs[a] * coefs[b];
                np += 1;
            }
        }
        let mut k = 0;
        for i in 0..l.horizon as isize {
            // The residual's nodes: their offsets in `traj` and, if free,
            // their first variable (the pattern's order: a, then b ≥ a).
            let mut at = [0usize; 3];
            let mut var = [None; 3];
            for a in 0..len {
                let node = i + first + a as isize;
                at[a] = l.store(node);
                var[a] = l.var(node, 0);
            }
            let all_free = var[..len].iter().all(Option::is_some);
            for c in 0..n {
                let w = self.weight(c);
                let mut r = 0.0;
                for a in 0..len {
                    r += coefs[a] * traj[at[a] + c];
                }
                r *= scale;
                let g = 2.0 * w * r * scale;
                let h = 2.0 * w * scale * scale;
                if all_free {
                    for a in 0..len {
                        grad[var[a].unwrap_or(0) + c] += g * coefs[a];
                    }
                    for (dst, p) in hess[k..k + np].iter_mut().zip(&pair[..np]) {
                        *dst = h * p;
                    }
                    k += np;
                    continue;
                }
                for a in 0..len {
                    if let Some(va) = var[a] {
                        grad[va + c] += g * coefs[a];
                        for b in a..len {
                            if var[b].is_some() {
                                hess[k] = h * coefs[a] * coefs[b];
                                k += 1;
                            }
                        }
                    }
                }
            }
        }
    }
}
