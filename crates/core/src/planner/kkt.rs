//! The KKT test of the present iterate.

use super::*;

impl<M: KinematicModel, S: QpSolver> Planner<M, S> {
    /// KKT residuals at the present linearization with multipliers `z`;
    /// `objective` is `J` at the present iterate (the complementarity scale).
    pub(super) fn kkt(&mut self, objective: f64) -> Kkt {
        // stationarity: ∇J + ρe_σ + Aᵀz (grad already holds ρ).
        self.x.copy_from_slice(&self.grad);
        self.qp.a.mul_transpose_add(&self.z, &mut self.x);
        let stationarity = crate::qp::max_of(&self.x, f64::abs);
        let (mut feasibility, mut complementarity) = (0.0_f64, 0.0_f64);
        let mut row = 0;
        for cone in &self.qp.cones {
            let d = cone.dim();
            let s = &self.qp.b[row..row + d];
            let z = &self.z[row..row + d];
            feasibility = feasibility.max(cone.violation(s));
            match cone {
                // The duality gap Σ|sᵢzᵢ| (per cone): what an inexact
                // active set can cost in the objective.
                // (Four lanes: one running sum is latency-bound.)
                Cone::Nonnegative(_) | Cone::Zero(_) => {
                    let mut acc = [0.0; 4];
                    let (sc, zc) = (s.chunks_exact(4), z.chunks_exact(4));
                    let (sr, zr) = (sc.remainder(), zc.remainder());
                    for (a, b) in sc.zip(zc) {
                        for k in 0..4 {
                            acc[k] += (a[k] * b[k]).abs();
                        }
                    }
                    complementarity += (acc[0] + acc[1]) + (acc[2] + acc[3]);
                    for (a, b) in sr.iter().zip(zr) {
                        complementarity += (a * b).abs();
                    }
                }
                Cone::SecondOrder(_) => {
                    let dot: f64 = s.iter().zip(z).map(|(a, b)| a * b).sum();
                    complementarity += dot.abs();
                }
            }
            row += d;
        }
        self.x.fill(0.0);
        // The scale is the objective's own gradient ∇J (the slack's entry
        // holds ρ, the penalty, which is not part of J).
        let slack = self.layout.slack();
        let scale = self.grad[..slack]
            .iter()
            .fold(1.0_f64, |m, v| m.max(v.abs()));
        Kkt {
            stationarity,
            feasibility,
            complementarity,
            scale,
            gap_scale: objective.abs().max(1e-2),
        }
    }
}
