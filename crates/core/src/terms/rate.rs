//! Rate limits of the configuration.

use super::{ConstraintKind, ConstraintTerm, Violation};
use crate::model::KinematicModel;
use crate::qp::Cone;
use crate::window::{Eval, Layout};

/// Rate limits `|q_{i+1,c} − q_{i,c}| ≤ q̇max_c·dt` for `i = 0 … T−1`.
#[derive(Debug, Clone)]
pub struct RateLimit {
    /// (coordinate, limit [unit/s]) for the coordinates that have a finite limit.
    limits: Vec<(usize, f64)>,
}

impl RateLimit {
    /// From the model's rate limits.
    pub fn new<M: KinematicModel + ?Sized>(model: &M) -> Self {
        let mut r = vec![0.0; model.dof()];
        model.rate_limits(&mut r);
        RateLimit {
            limits: r
                .into_iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .collect(),
        }
    }
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for RateLimit {
    fn name(&self) -> &'static str {
        "rate"
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Rate
    }
    fn cones(&self, l: &Layout, _: bool, out: &mut Vec<Cone>) {
        out.push(Cone::Nonnegative(2 * l.horizon * self.limits.len()));
    }
    fn rows_per_node(&self, _: &Layout, _: bool) -> Option<usize> {
        Some(2 * self.limits.len())
    }
    fn jacobian_pattern(&self, l: &Layout, _: bool, out: &mut Vec<(usize, usize)>) {
        let mut row = 0;
        for i in 0..l.horizon as isize {
            for &(c, _) in &self.limits {
                for _sign in 0..2 {
                    out.push((row, l.var(i + 1, c).unwrap()));
                    if let Some(v) = l.var(i, c) {
                        out.push((row, v));
                    }
                    row += 1;
                }
            }
        }
    }
    fn linearize(&mut self, e: &Eval<M>, _: bool, a: &mut [f64], b: &mut [f64]) {
        let (mut k, mut row) = (0, 0);
        for i in 0..e.layout.horizon as isize {
            for &(c, rate) in &self.limits {
                let dq = e.node(i + 1)[c] - e.node(i)[c];
                let lim = rate * e.window.dt;
                for sign in [1.0, -1.0] {
                    // sign·(δ_{i+1} − δ_i) ≤ lim − sign·dq
                    a[k] = sign;
                    k += 1;
                    if i >= 1 {
                        a[k] = -sign;
                        k += 1;
                    }
                    b[row] = lim - sign * dq;
                    row += 1;
                }
            }
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        for i in 0..e.layout.horizon as isize {
            for &(c, rate) in &self.limits {
                v.add((e.node(i + 1)[c] - e.node(i)[c]).abs() / e.window.dt - rate);
            }
        }
    }
}
