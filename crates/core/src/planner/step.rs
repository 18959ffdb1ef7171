//! One planning step: the SQP loop, step acceptance, and the report.

use super::*;
use crate::terms::ConstraintKind;
use std::time::Instant;

/// Largest tip move [m] of the warm start's correction of each node.
const WARM_TIP_CAP: f64 = 0.02;
/// Largest move [m] of a shifted node's target since the previous window
/// for which the forecast counts as consistent (see
/// `add_predicted_correction`).
const WARM_CONSISTENT: f64 = 1e-5;
/// Largest move of a node by the warm start's follow-up of its target, in
/// control steps at the rate limits (per coordinate, the move scaled as a
/// whole; see `warm_follow_targets`).
pub(super) const WARM_RATE_STEPS: f64 = 2.0;
/// Largest difference of `q_current` (and `q_prev`) from the previous
/// plan's nodes 1 (and 0), per coordinate [rad for PCC bending vectors],
/// for which the start counts as the one planned.
const WARM_CONSISTENT_Q: f64 = 1e-6;

/// A stall at the QP's floor is looked for once the relative stationarity
/// is within this factor of `tol_stationarity`.
const QP_STALL_NEAR: f64 = 1e3;
/// After a stall the QP tolerance of the step's later iterations is this
/// fraction of the configured one (once: a backend's fallbacks scale with
/// its tolerance, and 1e-14 is beyond double precision on a badly
/// conditioned window) …
const QP_STALL_TIGHTEN: f64 = 1e-2;
/// … and never below this.
const QP_TOLERANCE_FLOOR: f64 = 1e-13;

impl<M: KinematicModel, S: QpSolver> Planner<M, S> {
    /// Plan one step. Returns an error only for an invalid window; numerical
    /// outcomes are in the report's status.
    pub fn plan(&mut self, window: &Window) -> Result<&PlanReport, WindowError> {
        let start = Instant::now();
        self.report.stationarity_history.clear();
        self.evaluated = None;
        self.load_window(window)?;
        let l = self.layout;
        let n = l.n;
        // First iterate.
        self.traj[..n].copy_from_slice(&self.window.q_prev);
        self.traj[n..2 * n].copy_from_slice(&self.window.q_current);
        // Multipliers of the previous plan, shifted with it (warm steps).
        let mut warm_z = false;
        if self.settings.warm_start == WarmStart::Shift && self.has_prev {
            let t = l.horizon as isize;
            // New node j ← previous node j + 1 (j = 1 … T−1); node T
            // extrapolated, every node then following its target's change
            // (`warm_follow_targets`).
            self.traj[l.store(1)..l.store(t)]
                .copy_from_slice(&self.prev[l.store(2)..l.store(t + 1)]);
            let moved = self.warm_follow_targets();
            self.warm_guess.copy_from_slice(&self.traj);
            // Consistent: the forecast and the start (q_prev, q_current)
            // are those the previous plan predicted.
            let (s0, s1) = (l.store(0), l.store(1));
            let as_planned = |q: &[f64], planned: &[f64]| {
                q.iter()
                    .zip(planned)
                    .all(|(a, b)| (a - b).abs() <= WARM_CONSISTENT_Q)
            };
            self.warm_consistent = moved <= WARM_CONSISTENT
                && self.window.dt == self.old_dt
                && self.window.terminal_tolerance == self.old_terminal_tolerance
                && as_planned(&self.window.q_current, &self.prev[s1..s1 + n])
                && as_planned(&self.window.q_prev, &self.prev[s0..s0 + n]);
            if self.warm_consistent && self.warm_corrections > 0 {
                self.add_predicted_correction();
            }
            if self.z_valid {
                // Node-major rows move with their node (node T keeps the
                // previous node T's); the other rows keep theirs.
                for &(r0, r1, k) in &self.node_rows {
                    self.z.copy_within(r0 + k..r1, r0);
                }
                self.z_prev.copy_from_slice(&self.z);
                warm_z = true;
            } else {
                self.z_prev.fill(0.0);
            }
        } else {
            self.warm_consistent = false;
            for j in 1..=l.horizon as isize {
                let s = l.store(j);
                self.traj[s..s + n].copy_from_slice(&self.window.q_current);
            }
            self.z_prev.fill(0.0);
        }
        self.slack = 0.0;
        self.best.copy_from_slice(&self.traj);
        let mut best_slack = 0.0;
        let mut best_feasible = false;
        let max_iter = self
            .settings
            .rti_iterations
            .unwrap_or(self.settings.max_iter);
        let rho = self.settings.terminal_penalty;
        self.nu.fill(0.0);
        self.mu = self.settings.regularization;
        // Multipliers for the KKT test and the Lagrangian's curvature: the
        // shifted previous ones on a warm step, then each QP's.
        let mut have_z = warm_z;
        let mut exact_phase = false;
        let status;
        let mut iterations = 0;
        let mut qp_iterations = 0;
        let mut inexact_qps = 0;
        // The KKT residuals of the present iterate, once evaluated there
        // (`None` after the iterate moves, until its next linearization).
        let mut kkt: Option<Kkt> = None;
        // Whether `tips`/`poses` (and `jacs`) hold the present iterate's.
        let (mut tips_current, mut jacs_current) = (false, false);
        let rti = self.settings.rti_iterations.is_some();
        // The relative stationarity of the last KKT test, and the factor on
        // the QP tolerance of this step's exact iterations (see
        // `QP_STALL_TIGHTEN`).
        let mut last_rel: Option<f64> = None;
        let mut qp_tighten = 1.0;
        // Whether the last iteration was a full Newton step: the exact
        // Hessian, neither shifted nor clipped, and the whole QP step taken.
        let mut last_newton = false;
        loop {
            // The last pass of a real-time iteration: the plan is the last
            // QP's step; it is not linearized again only to report its KKT
            // residuals (the next step's first linearization is at the
            // shifted plan). Its Jacobians are kept for the next warm start
            // (the line search's last trial evaluated them).
            if rti && iterations >= max_iter && iterations > 0 {
                if !jacs_current {
                    if let Err((node, error)) = self.kinematics(false, true) {
                        status = PlanStatus::ModelFailure { node, error };
                        tips_current = false;
                        break;
                    }
                    tips_current = true;
                }
                status = PlanStatus::IterationLimit;
                break;
            }
            // 1. Linearize at the present iterate.
            if let Err((node, error)) = self.kinematics(false, true) {
                status = PlanStatus::ModelFailure { node, error };
                tips_current = false;
                break;
            }
            tips_current = true;
            if iterations == 0 {
                self.slack = self.elastic_slack();
            }
            if let Err((node, error)) = self.linearize(rho, have_z) {
                status = PlanStatus::ModelFailure { node, error };
                break;
            }
            let feasible = self.feasible_rows();
            if feasible {
                self.best.copy_from_slice(&self.traj);
                best_slack = self.slack;
                best_feasible = true;
            }
            // 2. KKT test with the last multipliers.
            let (j0, _) = self.objective_and_violation(false, self.slack);
            if have_z {
                let kkt = *kkt.insert(self.kkt(j0));
                let rel = kkt.stationarity / kkt.scale;
                if self.report.stationarity_history.len()
                    < self.report.stationarity_history.capacity()
                {
                    self.report.stationarity_history.push(rel);
                }
                // A QP solved to its tolerance leaves a floor under the
                // stationarity its multipliers can show: near the NLP's
                // tolerance, a full Newton step (which converges
                // quadratically there) that did not halve the stationarity
                // has met that floor, and the next QPs are solved more
                // tightly (seen: 100 iterations at 1.4e-8 against 1e-8,
                // fast.toml seed 2, eight-direction-fast). (Gauss-Newton, a
                // corrected Hessian or a shortened step converge linearly:
                // no floor can be told from their rate.)
                if !rti
                    && last_newton
                    && rel <= QP_STALL_NEAR * self.settings.tol_stationarity
                    && last_rel.is_some_and(|prev| rel > 0.5 * prev)
                {
                    qp_tighten = QP_STALL_TIGHTEN;
                }
                last_rel = Some(rel);
                let s = &self.settings;
                if kkt.stationarity <= s.tol_stationarity * kkt.scale
                    && kkt.feasibility <= s.tol_feasibility
                    && kkt.complementarity <= s.tol_complementarity * kkt.gap_scale
                {
                    status = if self.slack > s.tol_feasibility {
                        PlanStatus::TerminalRelaxed
                    } else {
                        PlanStatus::Converged
                    };
                    break;
                }
            }
            if iterations >= max_iter {
                status = PlanStatus::IterationLimit;
                break;
            }
            // Exact mode: on a warm step the exact Hessian from the first
            // iteration (the shifted plan and multipliers are close to the
            // new optimum, where it converges quadratically); from a cold
            // start Gauss-Newton steps in the global phase (robust, cheap,
            // PSD) until the relative stationarity is below 1e-3, and from
            // the fifth iteration on in any case, as Gauss-Newton stalls
            // where residuals stay large. Once exact, it stays exact.
            if !exact_phase
                && self.settings.hessian_mode() == HessianMode::Exact
                && self.accurate_multipliers
                && have_z
            {
                exact_phase = (iterations == 0 && warm_z)
                    || (iterations >= 1 && kkt.is_some_and(|k| k.stationarity <= 1e-3 * k.scale))
                    || iterations >= 4;
            }
            self.exact_now = exact_phase;
            // The first iteration of a warm step tries the exact Hessian but
            // falls back to Gauss-Newton if it is not convex (below): keep
            // the Gauss-Newton entries.
            let first_exact = iterations == 0 && self.exact_now;
            if first_exact {
                self.hess_gn.copy_from_slice(&self.hess);
            }
            if self.exact_now {
                if let Err((node, error)) = self.exact_blocks(have_z) {
                    status = PlanStatus::ModelFailure { node, error };
                    break;
                }
            }
            if let Some(budget) = self.settings.time_budget {
                if start.elapsed() >= budget {
                    status = PlanStatus::TimeLimit;
                    break;
                }
            }
            // 3. QP.
            if !self.assemble_hessian(!first_exact) {
                // The first iteration of a warm step tried the exact Hessian
                // (see above), but it needs an inertia correction (a shift
                // or clipped node blocks) here: the shifted plan is not yet
                // where Newton steps work, so this step starts the
                // Gauss-Newton phase of a cold start (the correction itself
                // is not searched for, and the Gauss-Newton entries of this
                // linearization are restored, not evaluated again).
                exact_phase = false;
                self.exact_now = false;
                self.hess.copy_from_slice(&self.hess_gn);
                self.assemble_hessian(true);
            }
            if !self.set_up {
                if self
                    .solver
                    .setup(&self.qp, &self.settings.qp_settings())
                    .is_err()
                {
                    status = PlanStatus::QpFailure {
                        cause: QpFailureCause::Setup,
                    };
                    // (No KKT figures for a QP failure: those evaluated
                    // above were of the previous multipliers.)
                    kkt = None;
                    break;
                }
                self.set_up = true;
                self.qp_tol_now = self.settings.qp_settings().tolerance.unwrap_or(f64::NAN);
            }
            let warm = if self.solver.capabilities().warm_start && (have_z || self.has_prev) {
                if have_z {
                    self.z_prev.copy_from_slice(&self.z);
                }
                Some((&self.x_zero[..], &self.z_prev[..]))
            } else {
                None
            };
            // The global phase's looser QP tolerance (see
            // `PlannerSettings::global_qp_tolerance`), and the tighter one
            // after a stall at the QP's floor (above).
            if let Some(base) = self.settings.qp_settings().tolerance {
                let global = match self.settings.hessian_mode() {
                    HessianMode::Exact if !self.exact_now => self.settings.global_qp_tolerance,
                    _ => None,
                };
                let want = match global {
                    Some(g) => g.max(base),
                    None => (base * qp_tighten).max(QP_TOLERANCE_FLOOR.min(base)),
                };
                if want != self.qp_tol_now && self.solver.set_tolerance(want) {
                    self.qp_tol_now = want;
                }
            }
            let info = match self.solver.solve(&self.qp, warm, &mut self.x, &mut self.z) {
                Ok(info) => info,
                Err(_) => {
                    status = PlanStatus::QpFailure {
                        cause: QpFailureCause::Solve,
                    };
                    kkt = None;
                    break;
                }
            };
            iterations += 1;
            qp_iterations += info.iterations;
            // (The KKT figures were of the multipliers this QP replaced.)
            kkt = None;
            inexact_qps +=
                u32::from(info.status.is_usable() && info.status != crate::qp::QpStatus::Solved);
            if !info.status.is_usable() {
                status = PlanStatus::QpFailure {
                    cause: QpFailureCause::Status(info.status),
                };
                break;
            }
            if self.x.iter().any(|v| !v.is_finite()) {
                status = PlanStatus::QpFailure {
                    cause: QpFailureCause::NonFinite,
                };
                break;
            }
            self.correct_augmented_multipliers();
            have_z = true;
            // 4. Step acceptance (Levenberg-Marquardt trust region) on the
            //    exact-penalty merit φ = J + ρσ + Σ_t ν_t·viol_t.
            for (t, &(r0, r1)) in self.row_range.iter().enumerate() {
                let zmax = self.z[r0..r1].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
                // Powell's update: large enough for this QP's multipliers,
                // and decaying after a spike (a degenerate QP's multipliers
                // must not price every later step).
                let need = 1.1 * zmax + 1e-6;
                self.nu[t] = need.max(0.5 * (self.nu[t] + need));
            }
            let dslack = self.x[l.slack()];
            // The iterate's violations priced at the new ν (`viol_sum`
            // still holds the iterate's: the KKT test above evaluated it
            // last). Until 2026-12-20 this was skipped whenever the old
            // price was 0 — always on the first iteration of a step, whose
            // ν starts at 0 — so the merit saw no violation at an
            // infeasible start, rejected the steps that repaired it, and a
            // real-time iteration returned its infeasible warm start:
            // seen as a plan 50 rad/s over its rate limits for a second,
            // the tip drifting 16 cm from the target in joint-space
            // extrapolation (paper.toml, seed 2, circle-yz, with another
            // warm-start cap than the one below).
            let v0 = self.priced_violation();
            let phi0 = j0 + rho * self.slack + v0;
            // Predicted reduction of the QP model (its constraints hold, so
            // the linearized violation is zero after the step).
            self.hd.fill(0.0);
            self.qp.p.sym_upper_mul_add(&self.x, &mut self.hd);
            let dd: f64 = self.x.iter().map(|v| v * v).sum();
            // The model's own curvature: P less the LM damping μ, the
            // eigenvalue clipping of the node blocks, the inertia shift τ and
            // the slack's damping.
            let dsd: f64 = self
                .x
                .iter()
                .zip(&self.diag_shift)
                .map(|(d, t)| t * d * d)
                .sum();
            let mut dbd = 0.0;
            if self.block_modified {
                let nn = n * n;
                for j in 1..=l.horizon as isize {
                    let v = l.var(j, 0).unwrap();
                    let d = &self.block_delta[(j as usize - 1) * nn..j as usize * nn];
                    for r in 0..n {
                        for c in 0..n {
                            dbd += self.x[v + r] * d[r * n + c] * self.x[v + c];
                        }
                    }
                }
            }
            let dhd: f64 = self.x.iter().zip(&self.hd).map(|(a, b)| a * b).sum::<f64>()
                - self.mu * dd
                - dsd
                - dbd
                - (self.settings.terminal_penalty - self.mu) * dslack * dslack;
            let gd: f64 = self.grad.iter().zip(&self.x).map(|(g, d)| g * d).sum();
            let predicted = -(gd + 0.5 * dhd) + v0;
            // Backtracking line search on φ along the QP step (Armijo on the
            // model's predicted reduction), then the damping update: μ falls
            // ten-fold after a full step the model predicted well, rises
            // after a shortened one, and a step no length of which lowers φ
            // is rejected (μ raised, the QP solved again).
            // The most φ's model may rise by for restoring dead-zone-level
            // violations (every row at `tol_feasibility`, priced at ρ or ν).
            let restoration = (rho + self.nu.iter().sum::<f64>())
                * self.settings.tol_feasibility
                * self.qp.b.len() as f64;
            let mut alpha = 1.0;
            let mut accepted = None;
            // The last QP of a real-time iteration: the trial's Jacobians
            // are the plan's (see the loop's top).
            let last_rti = rti && iterations >= max_iter;
            let mut trial_ok = false;
            for _ in 0..if self.settings.globalization { 12 } else { 1 } {
                for jn in 1..=l.horizon as isize {
                    let s = l.store(jn);
                    let v = l.var(jn, 0).unwrap();
                    for c in 0..n {
                        self.trial[s + c] = self.traj[s + c] + alpha * self.x[v + c];
                    }
                }
                self.trial[..2 * n].copy_from_slice(&self.traj[..2 * n]);
                if self.evaluated == Some(Buffer::Trial) {
                    self.evaluated = None;
                }
                // A second-order correction for the curvature limits: the
                // trial point moves (by a second-order amount) back onto
                // the model's curvature limits, so the linearized norms'
                // own curvature is not charged by the merit (which would
                // stall Newton steps at an active limit).
                for jn in 1..=l.horizon as isize {
                    let s = l.store(jn);
                    self.model
                        .project_to_curvature_limits(&mut self.trial[s..s + n]);
                }
                let ok = self.kinematics(true, last_rti).is_ok();
                trial_ok = ok;
                // The trial slack is the QP's (σ + α·δσ), not the elastic
                // one: a terminal violation of the trial point is priced in
                // the merit at ν ≈ 1.1·|z_terminal| like any constraint's,
                // not at ρ — pricing it at ρ = 1e4 rejects good Newton steps
                // whose second-order error leaves the ball (Maratos effect).
                let slack = (self.slack + alpha * dslack).max(0.0);
                if !self.settings.globalization {
                    accepted = Some(slack);
                    break;
                }
                let (j1, v1) = if ok {
                    self.objective_and_violation(true, slack)
                } else {
                    (f64::INFINITY, 0.0)
                };
                let actual = phi0 - (j1 + rho * slack + v1);
                // Below the rounding noise of φ the test means nothing:
                // accept a step that does not increase φ beyond it, or
                // beyond what the model itself predicts for restoring
                // violations inside φ's dead zone (rows violated by less
                // than `tol_feasibility` count 0 in φ, yet the QP pays
                // ρ·δσ or ν·δ to meet them: a full step then "increases" φ
                // by that price, and halving it until the increase is
                // below the noise crept at 1/128 of a step per iteration).
                let noise = 1e-10 * (1.0 + phi0.abs());
                let good = if predicted > noise {
                    actual >= 1e-4 * alpha * predicted
                } else {
                    actual >= alpha * predicted.max(-restoration).min(0.0) - noise
                };
                if good {
                    let ratio = if predicted > noise {
                        actual / predicted
                    } else {
                        1.0
                    };
                    if alpha == 1.0 && ratio > 0.5 {
                        self.mu = (self.mu / 10.0).max(self.settings.regularization);
                    } else if alpha < 1.0 {
                        self.mu = (self.mu * 2.0).max(self.settings.regularization);
                    }
                    accepted = Some(slack);
                    break;
                }
                alpha *= 0.5;
            }
            // (The last trial evaluated is the accepted one: the tips are
            // the new iterate's if its kinematics succeeded.)
            match accepted {
                Some(slack) => {
                    last_newton =
                        alpha == 1.0 && self.exact_now && self.shift == 0.0 && !self.block_modified;
                    std::mem::swap(&mut self.traj, &mut self.trial);
                    self.evaluated = self.evaluated.map(Buffer::swapped);
                    self.slack = slack;
                    tips_current = trial_ok;
                    jacs_current = trial_ok && last_rti;
                }
                None => {
                    last_newton = false;
                    tips_current = false;
                    jacs_current = false;
                    self.mu = (self.mu * 10.0)
                        .max(1e-4 * self.hscale)
                        .min(1e12 * self.hscale);
                }
            }
        }
        let mut kept_previous = false;
        if matches!(
            status,
            PlanStatus::QpFailure { .. } | PlanStatus::ModelFailure { .. } | PlanStatus::TimeLimit
        ) && !self.feasible_now()
            && best_feasible
        {
            self.traj.copy_from_slice(&self.best);
            self.evaluated = None;
            self.slack = best_slack;
            kept_previous = true;
            kkt = None;
            tips_current = false;
        } else if matches!(
            status,
            PlanStatus::QpFailure { .. } | PlanStatus::ModelFailure { .. } | PlanStatus::TimeLimit
        ) {
            // (`feasible_now` evaluated the present iterate's tips.)
            tips_current = true;
        }
        // The last multipliers warm-start the next step only if they are a
        // QP's (or the shifted ones that passed the KKT test) and finite.
        self.z_valid = (iterations > 0 || have_z)
            && !matches!(
                status,
                PlanStatus::QpFailure { .. } | PlanStatus::ModelFailure { .. }
            )
            && self.z.iter().all(|v| v.is_finite());
        // The returned plan's tips, and its Jacobians for the next warm
        // start, where the last kinematics were not its own. (A failure
        // here leaves the last evaluated tips; the status says what went
        // wrong.)
        if !tips_current {
            let _ = self.kinematics(false, true);
        }
        self.report.inexact_qps = inexact_qps;
        self.finish(status, iterations, qp_iterations, kkt, kept_previous, start);
        Ok(&self.report)
    }

    /// Warm start after the shift: node T ← the previous plan's last step
    /// extrapolated once more (constant rate); then every node's tip step
    /// is matched to its target's change since the previous window (new
    /// target j − old target j + 1, or T for node T, less the
    /// extrapolation's own tip move) by a damped least-squares correction
    /// with the previous plan's Jacobian of the node it came from (the tip
    /// move capped at [`WARM_TIP_CAP`]: a guess only; a jumping target is
    /// the SQP's to follow; each node moved by at most `WARM_RATE_STEPS`
    /// control steps at its rate limits), and moved back onto the curvature
    /// limits. A
    /// forecast that moved (a new measurement, the depth noise of a hand
    /// width) thus moves the whole shifted plan with it, not only its end.
    /// (After a step that kept its best feasible iterate, the Jacobians are
    /// those of its last linearization: a guess only, like the rest.)
    /// Returns the largest move of a shifted node's (1 … T−1) target [m].
    pub(super) fn warm_follow_targets(&mut self) -> f64 {
        let mut moved = 0.0_f64;
        let l = self.layout;
        let (n, t) = (l.n, l.horizon as isize);
        let (last, before) = (l.store(t), l.store(t - 1));
        for c in 0..n {
            self.traj[last + c] = 2.0 * self.prev[last + c] - self.prev[before + c];
        }
        for j in 1..=t {
            let s = l.store(j);
            let src = (j + 1).min(t) as usize;
            let jac = &self.jacs[src];
            let mut want = self.window.targets[j as usize] - self.old_targets[src];
            if j == t {
                for d in 0..3 {
                    for c in 0..n {
                        want[d] -= jac[(d, c)] * (self.traj[last + c] - self.prev[last + c]);
                    }
                }
            }
            let len = want.norm();
            if j < t {
                moved = moved.max(len);
            }
            if len > WARM_TIP_CAP {
                want *= WARM_TIP_CAP / len;
            }
            let mut jjt = nalgebra::Matrix3::<f64>::identity() * 1e-6;
            for a in 0..3 {
                for b in 0..3 {
                    jjt[(a, b)] += (0..n).map(|c| jac[(a, c)] * jac[(b, c)]).sum::<f64>();
                }
            }
            if let Some(y) = jjt.try_inverse().map(|m| m * want) {
                // The node moves by at most `WARM_RATE_STEPS` control steps
                // at its rate limits (the move scaled as a whole): near a
                // singular Jacobian the least-squares move of a 2 cm tip
                // step is a joint jump (seen: 0.99 rad at node 18 of a
                // tilted-circle window, examples/scenes.toml seed 2, which
                // a real-time iteration's one QP then had to undo).
                let mut scale: f64 = 1.0;
                for c in 0..n {
                    let d = jac[(0, c)] * y.x + jac[(1, c)] * y.y + jac[(2, c)] * y.z;
                    let cap = WARM_RATE_STEPS * self.rate_limit[c] * self.window.dt;
                    if d.abs() * scale > cap {
                        scale = cap / d.abs();
                    }
                }
                if y.iter().all(|v| v.is_finite()) && scale.is_finite() {
                    for c in 0..n {
                        self.traj[s + c] +=
                            scale * (jac[(0, c)] * y.x + jac[(1, c)] * y.y + jac[(2, c)] * y.z);
                    }
                }
            }
            self.model
                .project_to_curvature_limits(&mut self.traj[s..s + n]);
        }
        moved
    }

    /// On a warm start whose forecast is consistent with the previous one
    /// (every shifted node's target moved by at most [`WARM_CONSISTENT`]
    /// since the previous window), add the correction the SQP is predicted
    /// to make: the last consistent step's correction `c_k` (its solution
    /// less its warm start, node by node), linearly extrapolated,
    /// `2c_k − c_{k−1}`, when the step before was consistent too. Why: with
    /// the targets known ahead (a planned path, a forecast between two
    /// measurements), the warm start's error is structural: the window's
    /// new last node pulls the plan along the whole window through the
    /// smoothness terms (most along the redundant directions, held only by
    /// the small smoothness weights), and it changes slowly from step to
    /// step. Measured (`step_timing`, the bench's circle, T_w = 20): 2.7 →
    /// 1.5 SQP iterations per converged step. A forecast that moved (a new
    /// measurement) makes the last correction mostly a response to that
    /// move, which does not repeat: then nothing is added (applied there,
    /// it cost 10–14 % more SQP iterations on replayed closed-loop windows).
    /// Each node is moved back onto the curvature limits.
    fn add_predicted_correction(&mut self) {
        let l = self.layout;
        let n = l.n;
        let eta = if self.warm_corrections >= 2 { 1.0 } else { 0.0 };
        for j in 1..=l.horizon as isize {
            let s = l.store(j);
            for c in s..s + n {
                let ck = self.warm_corr[c];
                self.traj[c] += ck + eta * (ck - self.warm_corr_prev[c]);
            }
            self.model
                .project_to_curvature_limits(&mut self.traj[s..s + n]);
        }
    }

    /// Exact feasibility of the present iterate (curvature, travel, rate).
    pub(super) fn feasible_now(&mut self) -> bool {
        if self.kinematics(false, false).is_err() {
            return false;
        }
        let e = eval!(self, &self.traj, self.slack);
        let tol = self.settings.tol_feasibility;
        self.constraints.iter_mut().all(|c| {
            let mut v = Violation::default();
            c.violation(&e, &mut v);
            c.kind() == ConstraintKind::Terminal || v.max <= tol
        })
    }

    /// Whether the linearized rows (except the terminal's) hold at δ = 0.
    pub(super) fn feasible_rows(&self) -> bool {
        let tol = self.settings.tol_feasibility;
        let mut row = 0;
        let mut term = 0;
        for cone in &self.qp.cones {
            while term < self.row_range.len() && row >= self.row_range[term].1 {
                term += 1;
            }
            if term == self.row_range.len() {
                break;
            }
            let d = cone.dim();
            if self.kinds[term] != ConstraintKind::Terminal
                && cone.violation(&self.qp.b[row..row + d]) > tol
            {
                return false;
            }
            row += d;
        }
        true
    }

    /// The report of the plan in `traj`, whose tips must be evaluated.
    pub(super) fn finish(
        &mut self,
        status: PlanStatus,
        iterations: usize,
        qp_iterations: u32,
        kkt: Option<Kkt>,
        kept_previous: bool,
        start: Instant,
    ) {
        let l = self.layout;
        let e = eval!(self, &self.traj, self.slack);
        let r = &mut self.report;
        // The values of the last objective evaluation where it was of this
        // plan (the line search's accepted trial, or the iterate the KKT
        // test took): the same numbers, not evaluated twice.
        let reuse = self.evaluated == Some(Buffer::Traj) && self.evaluated_slack == self.slack;
        r.objective_terms.clear();
        r.objective = 0.0;
        for (c, &cached) in self.costs.iter_mut().zip(&self.cost_val) {
            let v = if reuse { cached } else { c.value(&e) };
            r.objective += v;
            r.objective_terms.push((c.name(), v));
        }
        let mut mv = MaxViolation::default();
        for ((c, tv), &cached) in self
            .constraints
            .iter_mut()
            .zip(r.violations.iter_mut())
            .zip(&self.viol_max)
        {
            let mut v = Violation::default();
            if reuse {
                v.max = cached;
            } else {
                c.violation(&e, &mut v);
            }
            c.redundant_violation(&e, &mut v);
            let v = v.max;
            tv.max = v;
            match c.kind() {
                ConstraintKind::Curvature => mv.curvature = mv.curvature.max(v),
                ConstraintKind::Travel => mv.travel = mv.travel.max(v),
                ConstraintKind::Rate => mv.rate = mv.rate.max(v),
                ConstraintKind::Terminal => mv.terminal = mv.terminal.max(v),
                ConstraintKind::Other => {}
            }
        }
        r.status = status;
        r.iterations = iterations;
        r.qp_iterations = qp_iterations;
        r.terminal_error = e.tip_error(l.horizon).norm();
        r.terminal_slack = self.slack;
        r.max_violation = mv;
        r.kkt = kkt;
        r.kept_previous = kept_previous;
        // The correction this step's SQP made to its warm start, kept for
        // the next consistent warm start (see `add_predicted_correction`).
        if self.warm_consistent
            && matches!(status, PlanStatus::Converged | PlanStatus::TerminalRelaxed)
        {
            std::mem::swap(&mut self.warm_corr, &mut self.warm_corr_prev);
            for ((c, x), g) in self
                .warm_corr
                .iter_mut()
                .zip(&self.traj)
                .zip(&self.warm_guess)
            {
                *c = x - g;
            }
            self.warm_corrections = (self.warm_corrections + 1).min(2);
        } else {
            self.warm_corrections = 0;
        }
        self.prev.copy_from_slice(&self.traj);
        // The targets this plan was made for (the next warm start follows
        // their change; `self.window` may be overwritten in between, e.g. by
        // `evaluate_objective`).
        self.old_targets.copy_from_slice(&self.window.targets);
        self.old_dt = self.window.dt;
        self.old_terminal_tolerance = self.window.terminal_tolerance;
        self.has_prev = true;
        self.z_prev.copy_from_slice(&self.z);
        r.solve_time = start.elapsed();
    }
}
