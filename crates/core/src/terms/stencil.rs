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

    /// Residual scale and weight of coordinate c: J = Σ weight·(scale·Σ coef q)².
    fn scale_weight<M: ?Sized>(&self, e: &Eval<M>, c: usize) -> (f64, f64) {
        match self {
            Stencil::Smooth { accel } => (1.0 / (e.window.dt * e.window.dt), accel[c]),
            Stencil::Continuity { lambda_vel, vel } => (1.0, lambda_vel * vel[c]),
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
        let mut sum = 0.0;
        for i in 0..e.layout.horizon as isize {
            for c in 0..e.layout.n {
                let (scale, w) = self.scale_weight(e, c);
                let r: f64 = coefs
                    .iter()
                    .enumerate()
                    .map(|(k, a)| a * e.node(i + first + k as isize)[c])
                    .sum::<f64>()
                    * scale;
                sum += w * r * r;
            }
        }
        sum
    }

    fn linearize(&mut self, e: &Eval<M>, grad: &mut [f64], hess: &mut [f64]) {
        let (first, coefs) = self.coefs();
        let l = e.layout;
        let mut k = 0;
        for i in 0..l.horizon as isize {
            for c in 0..l.n {
                let (scale, w) = self.scale_weight(e, c);
                let r: f64 = coefs
                    .iter()
                    .enumerate()
                    .map(|(j, a)| a * e.node(i + first + j as isize)[c])
                    .sum::<f64>()
                    * scale;
                for a in 0..coefs.len() {
                    let na = i + first + a as isize;
                    if let Some(va) = l.var(na, c) {
                        grad[va] += 2.0 * w * r * coefs[a] * scale;
                    }
                    for b in a..coefs.len() {
                        if l.var(na, c).is_some() && l.var(i + first + b as isize, c).is_some() {
                            hess[k] = 2.0 * w * coefs[a] * coefs[b] * scale * scale;
                            k += 1;
                        }
                    }
                }
            }
        }
    }
}
