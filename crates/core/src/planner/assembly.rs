//! Assembly of the QP at the present iterate: gradient, Hessian, constraint
//! rows, on the patterns fixed at setup.

use super::*;

/// Times the augmentation of the active rows is raised tenfold (from
/// 1e-3 of the mean diagonal, so up to 1e3 of it) when the exact Hessian
/// does not factor, before a diagonal shift is added (see
/// `assemble_hessian`). (3 until 2026-12-21, up to 1 × the mean diagonal:
/// too little for windows whose terminal ball is relaxed at a fast hand,
/// where the terminal multiplier ρ = 1e4 weighs the tip's curvature; their
/// node blocks were then clipped, which made the Newton steps inexact and
/// the local convergence linear, a 0.37 ratio per iteration over a dozen
/// iterations. `examples/fast.toml`, seeds 1 and 2: 25 steps at the
/// 30-iteration cap with 3, 13 with 6 (and `AUG_KEPT_WITH_SHIFTS`); 6 keeps
/// the augmented P within 1e3 of the Hessian's own scale.)
const AUG_ESCALATIONS: usize = 6;
/// The augmentation left on the active rows, as a multiple of the mean
/// diagonal, when the largest does not make P factor and the diagonal
/// shifts take over (the cap of 3 escalations before 2026-12-21).
const AUG_KEPT_WITH_SHIFTS: f64 = 1.0;
/// A node shift above this multiple of the mean diagonal switches the
/// inertia correction to eigenvalue clipping of the node blocks (see
/// `assemble_hessian`).
const BLOCK_MODIFY_SHIFT: f64 = 1.0;

impl<M: KinematicModel, S: QpSolver> Planner<M, S> {
    /// Linearize every term at `traj`; write q (= gradient), A and b; in
    /// exact-Hessian mode the node-block slots are zeroed (a Gauss-Newton
    /// iteration unless `exact_blocks` fills them).
    pub(super) fn linearize(
        &mut self,
        rho: f64,
        with_curvature: bool,
    ) -> Result<(), (usize, crate::model::ModelError)> {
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
        if self.settings.hessian_mode() == HessianMode::Exact {
            // A Gauss-Newton iteration unless `exact_blocks` follows.
            let (s, t) = (self.block_start, self.reg_start);
            self.hess[s..t].fill(0.0);
        }
        Ok(())
    }

    /// After [`linearize`](Self::linearize) at the same iterate: the exact
    /// Hessian's node blocks (tip Hessians, then every term's node-local
    /// curvature; `with_curvature`: the constraints' with the present
    /// multipliers).
    pub(super) fn exact_blocks(
        &mut self,
        with_curvature: bool,
    ) -> Result<(), (usize, crate::model::ModelError)> {
        tip_hessians(&self.model, self.layout, &self.traj, &mut self.tip_hess)?;
        self.node_blocks(with_curvature);
        Ok(())
    }

    /// The exact node-local Hessian blocks of the terms that give them
    /// (their pattern entries zeroed), written into the node-block slots.
    /// (Convexity is restored for the whole Hessian in `assemble_hessian`.)
    fn node_blocks(&mut self, with_curvature: bool) {
        let e = eval!(self, &self.traj, self.slack);
        self.blocks.clear();
        for (k, (c, &(s, t))) in self.costs.iter_mut().zip(&self.hess_range).enumerate() {
            self.cost_in_blocks[k] = c.node_hessian(&e, &mut self.blocks);
            if self.cost_in_blocks[k] {
                self.hess[s..t].fill(0.0);
            }
        }
        if with_curvature {
            for (k, ((c, &(s, t)), &(r0, r1))) in self
                .constraints
                .iter_mut()
                .zip(&self.con_hess_range)
                .zip(&self.row_range)
                .enumerate()
            {
                self.con_in_blocks[k] =
                    c.node_hessian(&e, self.conic, &self.z[r0..r1], &mut self.blocks);
                if self.con_in_blocks[k] {
                    self.hess[s..t].fill(0.0);
                }
            }
        }
        let n = self.layout.n;
        let mut k = self.block_start;
        for j in 1..=self.layout.horizon {
            let b = self.blocks.block(j);
            for col in 0..n {
                for row in 0..=col {
                    self.hess[k] = b[row * n + col];
                    k += 1;
                }
            }
        }
    }

    /// After a QP with augmented rows: the QP's stationarity
    /// `P δ + q + Aᵀz = 0` holds with `P = H + Σ c_r a_r a_rᵀ`; with the
    /// model's own Hessian `H` it holds for `z_r + c_r·a_rᵀδ`, the
    /// multipliers of the Newton step (`a_rᵀδ` is the linearized residual,
    /// so without this the measured stationarity is only first order).
    pub(super) fn correct_augmented_multipliers(&mut self) {
        if !self.exact_now {
            return;
        }
        let av = &self.qp.a.nzval;
        for (r, w) in self.aug_ent_ptr.windows(2).enumerate() {
            let c = self.aug_c[r];
            if c > 0.0 {
                let ad: f64 = self.aug_ent[w[0]..w[1]]
                    .iter()
                    .map(|&(k, col)| av[k] * self.x[col])
                    .sum();
                self.z[r] = (self.z[r] + c * ad).max(0.0);
            }
        }
    }

    /// Add `c·aᵣaᵣᵀ` for every active linear row (a positive multiplier and,
    /// at this linearization, a slack within 1e-6 of the bound; only rows
    /// whose every pair has a P slot; see `assemble_hessian`); `aug_c` adds
    /// up `c` per row for `correct_augmented_multipliers`. (The exact
    /// Hessian is only used with linearized cones: see `Planner::new`.)
    /// Returns the number of rows augmented.
    fn augment_active_rows(&mut self, c: f64, zmax: f64) -> usize {
        let p = &mut self.qp.p.nzval;
        let av = &self.qp.a.nzval;
        let mut rows = 0;
        // Active: a positive multiplier and (at this linearization) a
        // slack within 1e-6 of the bound.
        for (r, w) in self.aug_ptr.windows(2).enumerate() {
            if w[0] < w[1] && self.z[r] > 1e-9 * zmax.max(1e-300) && self.qp.b[r] <= 1e-6 {
                self.aug_c[r] += c;
                rows += 1;
                for &(slot, ki, kj) in &self.aug[w[0]..w[1]] {
                    let v = c * av[ki] * av[kj];
                    p[slot] += v;
                }
            }
        }
        rows
    }

    /// Replace the block of free node `j` (1 … T) of the exact Hessian, if
    /// indefinite, by the nearest positive-semidefinite one (negative
    /// eigenvalues clipped to zero), adding the change to P; `block_delta`
    /// keeps it for the model's predicted reduction (the caller clears it
    /// first; each node is modified at most once per assembly, and it is
    /// read only while `block_modified`). Returns whether it changed.
    fn modify_node_block(&mut self, j: usize) -> bool {
        let n = self.layout.n;
        let nn = n * n;
        let tri = n * (n + 1) / 2;
        let b = self.blocks.block(j);
        let (a, work) = self.block_work.split_at_mut(nn);
        a.copy_from_slice(b);
        if !crate::linalg::clip_eigenvalues(a, n, 0.0, work) {
            return false;
        }
        self.block_modified = true;
        let d = &mut self.block_delta[(j - 1) * nn..j * nn];
        let mut k = self.block_start + (j - 1) * tri;
        for col in 0..n {
            for row in 0..=col {
                self.qp.p.nzval[self.p_slot[k]] += a[row * n + col] - b[row * n + col];
                k += 1;
            }
        }
        for (o, (x, y)) in d.iter_mut().zip(a.iter().zip(b)) {
            *o = x - y;
        }
        true
    }

    /// `P` from the Hessian entries, with the exact Hessian's inertia
    /// correction (below). With `correct` false, an exact Hessian that
    /// needs a correction (a shift or clipped blocks) is left unfinished
    /// and `false` returned (the caller falls back to Gauss-Newton); true
    /// otherwise.
    pub(super) fn assemble_hessian(&mut self, correct: bool) -> bool {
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
        // Exact Hessian: a localized inertia correction. A banded Cholesky
        // of P tests positive definiteness; where it fails, the node owning
        // the failing column gets a shift τ_j (1e-4·scale, then ×10) on its
        // diagonal, until P factors. Near a solution where the Lagrangian
        // Hessian is positive definite no shift is added, which keeps the
        // local convergence quadratic; away from it only the nodes whose
        // curvature is negative are damped.
        // A node shift above BLOCK_MODIFY_SHIFT × the mean diagonal (large
        // residuals, as for a target metres outside the workspace) would
        // reduce the steps to tiny gradient steps: the shifts are then
        // dropped and every node block's negative eigenvalues clipped to
        // zero instead (the nearest PSD block; the shift loop resumes on the
        // convexified P if needed). Unreachable windows 1–10 m away ended at
        // the iteration cap in 7 of 24 cases with shifts alone; 0 with this.
        // (In closed loop, paper.toml seed 1, 99 % of the inertia tests need
        // no shift above 0.1× the mean diagonal.)
        self.shift = 0.0;
        self.diag_shift.fill(0.0);
        self.block_modified = false;
        if self.exact_now {
            // Active linear rows (positive multiplier) add c·aᵣaᵣᵀ: an
            // augmented-Lagrangian term that leaves the QP's step unchanged
            // while the row stays active (its gradient lies along aᵣ, which
            // the multiplier absorbs: `correct_augmented_multipliers`) but
            // makes P positive definite where only the reduced Hessian is.
            // c = 1e-3 of the mean diagonal. (1e-2 converged a cold start
            // with many active rate limits in 8 iterations instead of 30,
            // but stalled the line search of an unreachable window whose
            // curvature limits are active at every node.)
            self.aug_c.fill(0.0);
            let zmax = self.z.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            let augmented = self.augment_active_rows(1e-3 * self.hscale, zmax);
            let n = self.layout.n;
            // Remember where shifts were needed (a third of them) as the
            // first guess, so a step needs few refactorizations.
            // But first without any shift: a remembered shift that is no
            // longer needed would make the Hessian inexact and the local
            // convergence linear.
            for t in self.node_shift.iter_mut() {
                *t = if *t > 1e-6 * self.hscale {
                    *t / 3.0
                } else {
                    0.0
                };
            }
            // Without a shift, then with a stronger augmentation of the
            // active rows (exact: the step is unchanged while the active
            // set holds), before any diagonal shift.
            let mut c_aug = 1e-3 * self.hscale;
            let mut factored = false;
            for escalation in 0..=AUG_ESCALATIONS {
                let pm = &self.qp.p;
                if self
                    .chol
                    .factors(&pm.colptr, &pm.rowval, &pm.nzval, &self.diag_shift)
                    .is_ok()
                {
                    self.node_shift.fill(0.0);
                    factored = true;
                    break;
                }
                // (Without active rows the augmentation leaves P as it is:
                // straight to the shifts.)
                if escalation < AUG_ESCALATIONS && augmented > 0 {
                    self.augment_active_rows(9.0 * c_aug, zmax);
                    c_aug *= 10.0;
                } else {
                    break;
                }
            }
            // (The augmentation is now `c_aug` on every active row.) If even
            // the largest does not make P factor, the shifts below take
            // over: leave them the augmentation of up to the mean diagonal
            // they had before the cap was raised, not 1e3 × it, which would
            // hold back the rows that leave the active set.
            let keep = AUG_KEPT_WITH_SHIFTS * self.hscale;
            if !factored && c_aug > keep {
                self.augment_active_rows(-(c_aug - keep), zmax);
            }
            if !factored && !correct {
                return false;
            }
            for (j, &t) in self.node_shift.iter().enumerate() {
                self.diag_shift[j * n..(j + 1) * n].fill(t);
            }
            let cap = 1e8 * self.hscale;
            // (None when P already factored without a shift.)
            let tries = if factored {
                0
            } else {
                40 * self.layout.horizon
            };
            let mut clipped = false;
            for _ in 0..tries {
                let pm = &self.qp.p;
                match self
                    .chol
                    .factors(&pm.colptr, &pm.rowval, &pm.nzval, &self.diag_shift)
                {
                    Ok(()) => break,
                    Err(col) => {
                        let node = (col / n).min(self.layout.horizon - 1);
                        let old = self.node_shift[node];
                        let t = if old == 0.0 {
                            1e-4 * self.hscale
                        } else {
                            old * 10.0
                        };
                        self.node_shift[node] = t;
                        if t > BLOCK_MODIFY_SHIFT * self.hscale && !clipped {
                            // Negative curvature this strong (large
                            // residuals: a far target) would make shifted
                            // steps crawl: convexify the node blocks
                            // instead and start the shifts again.
                            clipped = true;
                            self.block_delta.fill(0.0);
                            self.node_shift.fill(0.0);
                            self.diag_shift.fill(0.0);
                            for j in 1..=self.layout.horizon {
                                self.modify_node_block(j);
                            }
                            continue;
                        }
                        if t > cap {
                            break;
                        }
                        self.diag_shift[node * n..(node + 1) * n].fill(t);
                    }
                }
            }
            let p = &mut self.qp.p.nzval;
            for (v, &t) in self.diag_shift.iter().enumerate() {
                if t > 0.0 {
                    p[self.p_slot[self.reg_start + v]] += t;
                }
            }
            self.shift = self.node_shift.iter().fold(0.0, |m: f64, v| m.max(*v));
        }
        true
    }
}
