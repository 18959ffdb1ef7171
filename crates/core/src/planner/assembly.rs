//! Assembly of the QP at the present iterate: gradient, Hessian, constraint
//! rows, on the patterns fixed at setup.

use super::*;

impl<M: KinematicModel, S: QpSolver> Planner<M, S> {
    /// Linearize every term at `traj`; write q (= gradient), A and b.
    pub(super) fn linearize(&mut self, rho: f64, with_curvature: bool) {
        let e = eval!(self, &self.traj, self.slack);
        self.grad.fill(0.0);
        for (c, &(s, t)) in self.costs.iter_mut().zip(&self.hess_range) {
            c.linearize(&e, &mut self.grad, &mut self.hess[s..t]);
        }
        self.grad[self.layout.slack()] += rho;
        for ((c, &(s, t)), &(r0, r1)) in self
            .constraints
            .iter_mut()
            .zip(&self.a_range)
            .zip(&self.row_range)
        {
            c.linearize(
                &e,
                self.conic,
                &mut self.a_vals[s..t],
                &mut self.qp.b[r0..r1],
            );
        }
        // Constraint curvature of the Lagrangian with the last multipliers.
        for ((c, &(s, t)), &(r0, r1)) in self
            .constraints
            .iter_mut()
            .zip(&self.con_hess_range)
            .zip(&self.row_range)
        {
            if with_curvature {
                c.add_hessian(&e, self.conic, &self.z[r0..r1], &mut self.hess[s..t]);
            } else {
                self.hess[s..t].fill(0.0);
            }
        }
        // σ + δσ ≥ 0.
        let last = self.a_vals.len() - 1;
        self.a_vals[last] = -1.0;
        let m = self.qp.b.len();
        self.qp.b[m - 1] = self.slack;
        self.qp.q.copy_from_slice(&self.grad);
        let a = &mut self.qp.a.nzval;
        a.fill(0.0);
        for (k, v) in self.a_vals.iter().enumerate() {
            a[self.a_slot[k]] += v;
        }
    }

    pub(super) fn assemble_hessian(&mut self) {
        let p = &mut self.qp.p.nzval;
        p.fill(0.0);
        let reg_start = self.reg_start;
        for k in 0..reg_start {
            p[self.p_slot[k]] += self.hess[k];
        }
        let mut diag = 0.0;
        for k in reg_start..self.p_slot.len() {
            diag += p[self.p_slot[k]];
            p[self.p_slot[k]] += self.mu;
        }
        self.hscale = (diag / (self.p_slot.len() - reg_start).max(1) as f64).max(1e-12);
        // The slack enters the cost linearly; damping its step by ρ keeps
        // first-order backends (ADMM) well conditioned. Damping changes steps,
        // not the converged point (δ = 0 there).
        let last = self.p_slot[self.p_slot.len() - 1];
        p[last] += self.settings.terminal_penalty;
    }
}
