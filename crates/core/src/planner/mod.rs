//! The sliding-window SQP planner (paper Sec. III-B, Algorithm 1).
//!
//! At each step it solves the window problem of Eq. 16–17 (see the README for
//! the exact objective) by sequential quadratic programming with a
//! Gauss-Newton Hessian:
//!
//! 1. evaluate kinematics at every node; linearize costs (gradient, `2JᵀJ`)
//!    and constraints (Eq. 19) on patterns fixed at setup;
//! 2. stop when the KKT conditions hold (stationarity, feasibility,
//!    complementarity), or at the iteration cap / wall-clock budget;
//! 3. solve the QP for the step `δ` with the backend;
//! 4. accept or reject the step on the exact-penalty merit
//!    `J + ρσ + Σ ν_t·violation_t` with a Levenberg-Marquardt trust region
//!    (the damping grows after a rejected step, shrinks after a good one).
//!
//! The problem — cost and constraint terms — comes from the caller through
//! [`Planner::builder`] (the paper's set: `terms::paper`).
//!
//! Everything is allocated in [`PlannerBuilder::build`] and at the first call of
//! [`Planner::plan`] (which sets up the QP backend); later calls do not
//! allocate in sinew's own code.

/// An [`Eval`] of `$traj`/`$slack` borrowing the planner's fields one by
/// one (so the terms can be borrowed mutably beside it).
macro_rules! eval {
    ($s:ident, $traj:expr, $slack:expr) => {
        Eval {
            model: &$s.model,
            layout: $s.layout,
            window: &$s.window,
            traj: $traj,
            slack: $slack,
            tips: &$s.tips,
            tip_poses: &$s.poses,
            jacs: &$s.jacs,
            tip_hessians: &$s.tip_hess,
        }
    };
}

mod assembly;
mod builder;
mod kkt;
mod report;
mod settings;
mod step;
#[cfg(test)]
mod tests;

pub use builder::PlannerBuilder;
pub use report::{Kkt, MaxViolation, PlanReport, PlanStatus, QpFailureCause, TermViolation};
pub use settings::{
    HessianMode, PlannerError, PlannerSettings, WarmStart, MAX_ITERATIONS, MAX_QP_ITERATIONS,
    MAX_TIME_BUDGET,
};

use crate::linalg as convexify;

use crate::model::{KinematicModel, Pose};
use crate::qp::{Cone, Pattern, QpProblem, QpSolver};
use crate::terms::{ConstraintKind, ConstraintTerm, CostTerm, Violation};
use crate::window::{Eval, Layout, Window, WindowError};
use crate::Jacobian6;
use nalgebra::Vector3;
use std::time::Duration;

/// One of the planner's two trajectory buffers (`traj`: the iterate,
/// `trial`: the line search's trial point).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Buffer {
    Traj,
    Trial,
}

impl Buffer {
    /// The same point after `traj` and `trial` are swapped.
    fn swapped(self) -> Self {
        match self {
            Buffer::Traj => Buffer::Trial,
            Buffer::Trial => Buffer::Traj,
        }
    }
}

/// Largest horizon `T_w` a planner accepts [nodes]: every buffer is sized
/// by it at setup, and a mistaken huge value must be an error, not an
/// allocation failure that aborts the host process (C and Python embed
/// the planner). 10 000 nodes at 30 Hz is 5.5 minutes of look-ahead.
pub const MAX_HORIZON: usize = 10_000;

/// Largest `T_w·n²` a planner accepts (`n` configuration coordinates): the
/// node blocks of the Hessian and the tip Hessians grow with it (about
/// 100 MB at this bound), so a high-DOF robot gets a shorter largest
/// horizon (n = 128: 244 steps; the paper's n = 6: [`MAX_HORIZON`]).
pub const MAX_HORIZON_BLOCKS: usize = 4_000_000;

/// The sliding-window SQP planner, generic over the robot model and the QP
/// backend. Cost and constraint terms are trait objects, so users can add
/// their own ([`Planner::with_terms`]).
pub struct Planner<M: KinematicModel, S: QpSolver> {
    model: M,
    solver: S,
    settings: PlannerSettings,
    layout: Layout,
    conic: bool,
    costs: Vec<Box<dyn CostTerm<M>>>,
    constraints: Vec<Box<dyn ConstraintTerm<M>>>,
    // Hessian: per-cost slot ranges, then one regularization slot per variable.
    hess_range: Vec<(usize, usize)>,
    /// Per-constraint slot ranges of Lagrangian-curvature entries.
    con_hess_range: Vec<(usize, usize)>,
    /// First regularization slot.
    reg_start: usize,
    hess: Vec<f64>,
    p_slot: Vec<usize>,
    // Constraints: per-term slot and row ranges.
    a_range: Vec<(usize, usize)>,
    row_range: Vec<(usize, usize)>,
    /// Row ranges `(start, end, rows per node)` of the terms whose rows are
    /// node-major over the free nodes: their multipliers shift with the
    /// trajectory on a warm start.
    node_rows: Vec<(usize, usize, usize)>,
    kinds: Vec<ConstraintKind>,
    /// Merit penalty per constraint term.
    nu: Vec<f64>,
    /// Each constraint term's violation sum (beyond the dead zone) at the
    /// point of the last [`objective_and_violation`](Self::objective_and_violation),
    /// unweighted: the merit is repriced when ν changes without evaluating
    /// the terms again.
    viol_sum: Vec<f64>,
    /// Each cost term's value and each constraint term's largest violation
    /// at that same point, and which buffer the point is in (`traj` or
    /// `trial`, swapped with them; `None` once it is overwritten) and its
    /// slack: the report of a plan the line search evaluated last reuses
    /// them (see `finish`).
    cost_val: Vec<f64>,
    viol_max: Vec<f64>,
    evaluated: Option<Buffer>,
    evaluated_slack: f64,
    /// Present Levenberg damping μ.
    mu: f64,
    /// Mean Gauss-Newton Hessian diagonal (scale for μ).
    hscale: f64,
    hd: Vec<f64>,
    a_vals: Vec<f64>,
    a_slot: Vec<usize>,
    qp: QpProblem,
    set_up: bool,
    // Iterates (nodes −1 … T).
    window: Window,
    traj: Vec<f64>,
    trial: Vec<f64>,
    best: Vec<f64>,
    prev: Vec<f64>,
    /// The previous window's targets (the warm start follows their change).
    old_targets: Vec<Vector3<f64>>,
    /// The previous window's `dt` and terminal tolerance (a warm start's
    /// forecast is consistent only if they are unchanged).
    old_dt: f64,
    old_terminal_tolerance: f64,
    /// The present step's warm start after the shift and the targets'
    /// follow-up, before a predicted correction (`add_predicted_correction`).
    warm_guess: Vec<f64>,
    /// The model's rate limit of each coordinate [unit of q per second]:
    /// the warm start's follow-up moves a node by at most `WARM_RATE_STEPS`
    /// control steps' worth.
    rate_limit: Vec<f64>,
    /// The corrections (solution − `warm_guess`) of the last two
    /// consistent warm steps, and how many of them are usable (0 … 2).
    warm_corr: Vec<f64>,
    warm_corr_prev: Vec<f64>,
    warm_corrections: u8,
    /// The present step is a warm start whose forecast is consistent.
    warm_consistent: bool,
    /// The QP tolerance the backend solves to now (the setup's, or the
    /// global phase's; NaN: the backend's own default).
    qp_tol_now: f64,
    has_prev: bool,
    slack: f64,
    x: Vec<f64>,
    z: Vec<f64>,
    z_prev: Vec<f64>,
    /// `z` holds usable multipliers of the last plan (for a warm start).
    z_valid: bool,
    x_zero: Vec<f64>,
    grad: Vec<f64>,
    tips: Vec<Vector3<f64>>,
    /// Tip poses of nodes 0 … T (world ← tip), with `tips`.
    poses: Vec<Pose>,
    jacs: Vec<Jacobian6>,
    /// Tip position Hessians (exact-Hessian mode; empty otherwise).
    tip_hess: Vec<f64>,
    /// Node-local Hessian blocks of the terms that give them (exact mode).
    blocks: crate::terms::NodeBlocks,
    /// Per cost / constraint term: whether its Hessian went into `blocks`.
    /// The Gauss-Newton Hessian entries of the first iteration (see
    /// `plan`), as long as `hess`.
    hess_gn: Vec<f64>,
    cost_in_blocks: Vec<bool>,
    con_in_blocks: Vec<bool>,
    /// First slot of the node blocks' pattern (upper triangles, nodes 1 … T).
    block_start: usize,
    /// Per row, the range in `aug` of (P slot, A entry, A entry) products
    /// that add `c·aᵣaᵣᵀ` for an active linear row (exact mode).
    aug_ptr: Vec<usize>,
    aug: Vec<(usize, usize, usize)>,
    /// Per row, the range in `aug_ent` of its (A entry, column) pairs (rows
    /// that are augmented).
    aug_ent_ptr: Vec<usize>,
    aug_ent: Vec<(usize, usize)>,
    /// The weight `c` each row was augmented with at the last assembly
    /// (0: not augmented).
    aug_c: Vec<f64>,
    /// Whether this iteration uses the exact Hessian (exact mode, once the
    /// iterate is in the local phase).
    exact_now: bool,
    /// The backend's multipliers are accurate (the exact Hessian may use them).
    accurate_multipliers: bool,
    /// Inertia test of the exact Hessian.
    chol: convexify::BandCholesky,
    /// Largest shift added by the inertia correction at the last assembly.
    shift: f64,
    /// Inertia-correction shift per free node, and per variable.
    node_shift: Vec<f64>,
    diag_shift: Vec<f64>,
    /// Change of each node block (`n × n`, nodes 1 … T) by the eigenvalue
    /// modification at the last assembly, and its work buffer.
    block_delta: Vec<f64>,
    block_work: Vec<f64>,
    block_modified: bool,
    report: PlanReport,
}

/// Tip position Hessians of nodes 1 … T into `out` (`3·n·n` per node 0 … T;
/// node 0 is fixed and left as it is).
pub(super) fn tip_hessians<M: KinematicModel>(
    model: &M,
    l: Layout,
    traj: &[f64],
    out: &mut [f64],
) -> Result<(), (usize, crate::model::ModelError)> {
    let k = 3 * l.n * l.n;
    for i in 1..=l.horizon {
        let s = l.store(i as isize);
        model
            .tip_position_hessian(&traj[s..s + l.n], &mut out[i * k..(i + 1) * k])
            .map_err(|e| (i, e))?;
    }
    Ok(())
}

/// Copy `src` into `dst` without allocating when the sizes agree.
fn copy_window(dst: &mut Window, src: &Window) {
    fn copy<T: Copy>(d: &mut Vec<T>, s: &[T]) {
        if d.len() == s.len() {
            d.copy_from_slice(s);
        } else {
            d.clear();
            d.extend_from_slice(s);
        }
    }
    dst.dt = src.dt;
    copy(&mut dst.q_prev, &src.q_prev);
    copy(&mut dst.q_current, &src.q_current);
    copy(&mut dst.targets, &src.targets);
    dst.terminal_tolerance = src.terminal_tolerance;
}

impl<M: KinematicModel, S: QpSolver> Planner<M, S> {
    fn with_terms(
        model: M,
        solver: S,
        horizon: usize,
        settings: PlannerSettings,
        costs: Vec<Box<dyn CostTerm<M>>>,
        constraints: Vec<Box<dyn ConstraintTerm<M>>>,
    ) -> Result<Self, PlannerError> {
        settings.validate()?;
        let n = model.dof();
        if horizon == 0
            || horizon > MAX_HORIZON
            || horizon.saturating_mul(n.saturating_mul(n)) > MAX_HORIZON_BLOCKS
        {
            return Err(PlannerError::Horizon);
        }
        let terminals = constraints
            .iter()
            .filter(|c| c.kind() == ConstraintKind::Terminal)
            .count();
        if terminals > 1 {
            return Err(PlannerError::Terminals(terminals));
        }
        let n = model.dof();
        let layout = Layout { n, horizon };
        let nvar = layout.nvar();
        let mut rate_limit = vec![f64::INFINITY; n];
        model.rate_limits(&mut rate_limit);
        // Second-order cones stay exact in the QP only with Gauss-Newton
        // Hessians (also those of a backend whose multipliers are too
        // inaccurate for the exact Hessian). With the exact Hessian the QP's P must stay positive
        // semidefinite for the backend, while the Lagrangian's curvature
        // along an active cone's surface comes from the cone itself: P
        // alone can be indefinite there, and convexifying it (shifts,
        // clipped node blocks) makes the Newton steps inexact. Every
        // backend then linearizes the norm (its tangent row, whose
        // curvature `λ/‖θ‖(I − θ̂θ̂ᵀ)` enters P). Clarabel with exact cones
        // ended 2 of the 24 fixture windows in a QP failure after 58–99
        // SQP iterations of linear convergence, and 1 at the iteration
        // cap; linearized, it converges on all 24 to 4e-14 of IPOPT.
        let caps = solver.capabilities();
        let conic = caps.second_order_cones
            && !(settings.hessian_mode() == HessianMode::Exact && caps.accurate_multipliers);
        let accurate_multipliers = solver.capabilities().accurate_multipliers;

        let mut entries = Vec::new();
        let mut hess_range = Vec::new();
        for c in &costs {
            let start = entries.len();
            c.hessian_pattern(&layout, &mut entries);
            hess_range.push((start, entries.len()));
        }
        let mut con_hess_range = Vec::new();
        for c in &constraints {
            let start = entries.len();
            c.hessian_pattern(&layout, conic, &mut entries);
            con_hess_range.push((start, entries.len()));
        }
        // Node blocks of the exact Hessian (nodes 1 … T, upper triangles).
        let block_start = entries.len();
        let exact = settings.hessian_mode() == HessianMode::Exact;
        if exact {
            for j in 1..=horizon as isize {
                crate::terms::node_block(&layout, j, &mut entries);
            }
        }
        let reg_start = entries.len();
        entries.extend((0..nvar).map(|v| (v, v)));
        let p = Pattern::build(nvar, nvar, &entries);

        let mut cones = Vec::new();
        let mut a_entries = Vec::new();
        let (mut a_range, mut row_range, mut kinds) = (Vec::new(), Vec::new(), Vec::new());
        let mut rows = 0;
        let mut node_rows = Vec::new();
        for c in &constraints {
            let start_cone = cones.len();
            c.cones(&layout, conic, &mut cones);
            let m: usize = cones[start_cone..].iter().map(Cone::dim).sum();
            let mut local = Vec::new();
            c.jacobian_pattern(&layout, conic, &mut local);
            let start = a_entries.len();
            a_entries.extend(local.iter().map(|&(r, v)| (rows + r, v)));
            a_range.push((start, a_entries.len()));
            row_range.push((rows, rows + m));
            kinds.push(c.kind());
            if let Some(k) = c.rows_per_node(&layout, conic) {
                if k > 0 && k * horizon == m {
                    node_rows.push((rows, rows + m, k));
                }
            }
            rows += m;
        }
        // The planner's own row: σ + δσ ≥ 0.
        cones.push(Cone::Nonnegative(1));
        a_entries.push((rows, layout.slack()));
        rows += 1;
        let a = Pattern::build(rows, nvar, &a_entries);
        // Augmentation of active rows (exact mode): per linear row, the P
        // slots of the pairs of its entries (upper triangle) that the P
        // pattern has.
        let mut aug_ptr = vec![0usize];
        let mut aug = Vec::new();
        let mut aug_ent_ptr = vec![0usize];
        let mut aug_ent = Vec::new();
        if exact {
            use std::collections::HashMap;
            let mut pslot = HashMap::new();
            for c in 0..nvar {
                for k in p.matrix.colptr[c]..p.matrix.colptr[c + 1] {
                    pslot.insert((p.matrix.rowval[k], c), k);
                }
            }
            let mut by_row: Vec<Vec<(usize, usize)>> = vec![Vec::new(); rows];
            for c in 0..nvar {
                for k in a.matrix.colptr[c]..a.matrix.colptr[c + 1] {
                    by_row[a.matrix.rowval[k]].push((c, k));
                }
            }
            let mut row = 0;
            for cone in &cones {
                for _ in 0..cone.dim() {
                    // Only rows whose every pair has a P slot: then the
                    // term is exactly c·aᵣaᵣᵀ (PSD), and its part of the
                    // QP's stationarity can be moved into the row's
                    // multiplier after the solve (`aug_ent`).
                    let e = &by_row[row];
                    let complete = e.iter().enumerate().all(|(i, &(ci, _))| {
                        e[i..]
                            .iter()
                            .all(|&(cj, _)| pslot.contains_key(&(ci.min(cj), ci.max(cj))))
                    });
                    if matches!(cone, Cone::Nonnegative(_) | Cone::Zero(_)) && complete {
                        for (i, &(ci, ki)) in e.iter().enumerate() {
                            for &(cj, kj) in &e[i..] {
                                aug.push((pslot[&(ci.min(cj), ci.max(cj))], ki, kj));
                            }
                        }
                        aug_ent.extend(e.iter().map(|&(c, k)| (k, c)));
                    }
                    aug_ptr.push(aug.len());
                    aug_ent_ptr.push(aug_ent.len());
                    row += 1;
                }
            }
        }
        let traj_len = layout.traj_len();
        let window = Window {
            dt: 1.0,
            q_prev: vec![0.0; n],
            q_current: vec![0.0; n],
            targets: vec![Vector3::zeros(); horizon + 1],
            terminal_tolerance: 0.0,
        };
        let chol = convexify::BandCholesky::new(nvar, &p.matrix.colptr, &p.matrix.rowval);
        let history = settings.max_iter.max(settings.rti_iterations.unwrap_or(0)) + 2;
        let ncost = costs.len();
        let nconstraints = constraints.len();
        let violations = constraints
            .iter()
            .map(|c| TermViolation {
                name: c.name().to_string(),
                kind: c.kind(),
                max: 0.0,
            })
            .collect();
        Ok(Planner {
            model,
            solver,
            settings,
            layout,
            conic,
            hess: vec![0.0; entries.len()],
            hess_gn: vec![0.0; entries.len()],
            p_slot: p.slot,
            hess_range,
            con_hess_range,
            reg_start,
            costs,
            constraints,
            a_vals: vec![0.0; a_entries.len()],
            a_slot: a.slot,
            aug_ptr,
            aug,
            aug_ent_ptr,
            aug_ent,
            aug_c: vec![0.0; rows],
            a_range,
            row_range,
            node_rows,
            nu: vec![0.0; kinds.len()],
            viol_sum: vec![0.0; kinds.len()],
            cost_val: vec![0.0; ncost],
            viol_max: vec![0.0; kinds.len()],
            evaluated: None,
            evaluated_slack: 0.0,
            mu: 0.0,
            hscale: 1.0,
            hd: vec![0.0; nvar],
            kinds,
            qp: QpProblem {
                p: p.matrix,
                q: vec![0.0; nvar],
                a: a.matrix,
                b: vec![0.0; rows],
                cones,
                stages: Some(crate::qp::StageStructure {
                    stages: horizon,
                    nx: n,
                    globals: 1,
                    reach: 2,
                }),
            },
            set_up: false,
            window,
            traj: vec![0.0; traj_len],
            trial: vec![0.0; traj_len],
            best: vec![0.0; traj_len],
            prev: vec![0.0; traj_len],
            old_targets: vec![Vector3::zeros(); horizon + 1],
            old_dt: f64::NAN,
            old_terminal_tolerance: f64::NAN,
            warm_guess: vec![0.0; traj_len],
            rate_limit,
            warm_corr: vec![0.0; traj_len],
            warm_corr_prev: vec![0.0; traj_len],
            warm_corrections: 0,
            warm_consistent: false,
            qp_tol_now: f64::NAN,
            has_prev: false,
            slack: 0.0,
            x: vec![0.0; nvar],
            z: vec![0.0; rows],
            z_prev: vec![0.0; rows],
            z_valid: false,
            x_zero: vec![0.0; nvar],
            grad: vec![0.0; nvar],
            tips: vec![Vector3::zeros(); horizon + 1],
            poses: vec![Pose::identity(); horizon + 1],
            jacs: vec![Jacobian6::zeros(n); horizon + 1],
            tip_hess: if exact {
                vec![0.0; (horizon + 1) * 3 * n * n]
            } else {
                Vec::new()
            },
            blocks: crate::terms::NodeBlocks::new(n, horizon),
            cost_in_blocks: vec![false; ncost],
            con_in_blocks: vec![false; nconstraints],
            block_start,
            chol,
            exact_now: false,
            accurate_multipliers,
            shift: 0.0,
            node_shift: vec![0.0; horizon],
            diag_shift: vec![0.0; nvar],
            block_delta: vec![0.0; n * n * horizon],
            block_work: vec![0.0; 3 * n * n],
            block_modified: false,
            report: PlanReport {
                status: PlanStatus::Converged,
                iterations: 0,
                qp_iterations: 0,
                inexact_qps: 0,
                objective: 0.0,
                objective_terms: Vec::with_capacity(ncost),
                terminal_error: 0.0,
                terminal_slack: 0.0,
                max_violation: MaxViolation::default(),
                violations,
                kkt: None,
                solve_time: Duration::ZERO,
                kept_previous: false,
                stationarity_history: Vec::with_capacity(history),
            },
        })
    }

    /// The robot model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The horizon T_w.
    pub fn horizon(&self) -> usize {
        self.layout.horizon
    }

    /// The settings.
    pub fn settings(&self) -> &PlannerSettings {
        &self.settings
    }

    /// The QP backend's name.
    pub fn solver_name(&self) -> &'static str {
        self.solver.name()
    }

    /// The QP of the last iteration (pattern fixed; values of the last
    /// linearization). Useful for KKT checks and debugging.
    pub fn qp(&self) -> &QpProblem {
        &self.qp
    }

    /// Multipliers of the last QP (`z ∈ K*`, `Px + q + Aᵀz = 0`).
    pub fn multipliers(&self) -> &[f64] {
        &self.z
    }

    /// The last plan's nodes `0 … T` (node 0 = `q_current`), `n` values each.
    pub fn trajectory(&self) -> &[f64] {
        &self.traj[self.layout.n..]
    }

    /// Configuration of node `i` (0 … T) of the last plan.
    pub fn node(&self, i: usize) -> &[f64] {
        let s = self.layout.store(i as isize);
        &self.traj[s..s + self.layout.n]
    }

    /// The last report.
    pub fn report(&self) -> &PlanReport {
        &self.report
    }

    /// Forget the previous plan (the next step starts cold).
    pub fn reset(&mut self) {
        self.has_prev = false;
    }

    /// Evaluate the objective terms of Eq. 16 for a given trajectory of nodes
    /// `0 … T` (`n` values each) and window, without optimizing. Writes
    /// `(name, value)` pairs into `out` and returns the total.
    pub fn evaluate_objective(
        &mut self,
        window: &Window,
        nodes: &[f64],
        out: &mut Vec<(&'static str, f64)>,
    ) -> Result<f64, WindowError> {
        self.load_window(window)?;
        let n = self.layout.n;
        if nodes.len() != (self.layout.horizon + 1) * n {
            return Err(WindowError {
                field: "nodes".into(),
                reason: format!("needs {} values", (self.layout.horizon + 1) * n),
            });
        }
        self.trial[n..].copy_from_slice(nodes);
        self.trial[..n].copy_from_slice(&self.window.q_prev);
        self.kinematics(true, false)
            .map_err(|(node, e)| WindowError {
                field: format!("nodes[{node}]"),
                reason: format!("the model cannot be evaluated: {e}"),
            })?;
        let e = eval!(self, &self.trial, 0.0);
        out.clear();
        let mut total = 0.0;
        for c in self.costs.iter_mut() {
            let v = c.value(&e);
            total += v;
            out.push((c.name(), v));
        }
        Ok(total)
    }

    fn load_window(&mut self, window: &Window) -> Result<(), WindowError> {
        window.validate(self.layout.n)?;
        if window.horizon() != self.layout.horizon {
            return Err(WindowError {
                field: "targets".into(),
                reason: format!(
                    "the planner was built for T_w = {} ({} targets), got {}",
                    self.layout.horizon,
                    self.layout.horizon + 1,
                    window.targets.len()
                ),
            });
        }
        copy_window(&mut self.window, window);
        Ok(())
    }

    /// Tip positions and poses (and, with `with_jac`, Jacobians) of nodes
    /// 0 … T of the iterate (`use_trial`: of the trial point).
    pub(super) fn kinematics(
        &mut self,
        use_trial: bool,
        with_jac: bool,
    ) -> Result<(), (usize, crate::model::ModelError)> {
        let l = self.layout;
        let traj = if use_trial { &self.trial } else { &self.traj };
        for i in 0..=l.horizon {
            let s = l.store(i as isize);
            let q = &traj[s..s + l.n];
            let pose = if with_jac {
                self.model.tip_pose_jacobian(q, &mut self.jacs[i])
            } else {
                self.model.tip_pose(q)
            };
            match pose {
                Ok(p) => {
                    self.tips[i] = p.translation.vector;
                    self.poses[i] = p;
                }
                Err(e) => return Err((i, e)),
            }
        }
        Ok(())
    }

    /// Objective (Eq. 16) and penalty-weighted violation `Σ ν_t·viol_t` at
    /// `traj`/`slack`; tips must be evaluated. Each `viol_t` is kept in
    /// `viol_sum` ([`priced_violation`](Self::priced_violation)).
    fn objective_and_violation(&mut self, use_trial: bool, slack: f64) -> (f64, f64) {
        let traj = if use_trial { &self.trial } else { &self.traj };
        let e = eval!(self, traj, slack);
        let j: f64 = self
            .costs
            .iter_mut()
            .zip(self.cost_val.iter_mut())
            .map(|(c, val)| {
                *val = c.value(&e);
                *val
            })
            .sum();
        let tol = self.settings.tol_feasibility;
        for ((c, sum), max) in self
            .constraints
            .iter_mut()
            .zip(self.viol_sum.iter_mut())
            .zip(self.viol_max.iter_mut())
        {
            let mut v = Violation::with_dead_zone(tol);
            c.violation(&e, &mut v);
            *sum = v.sum;
            *max = v.max;
        }
        self.evaluated = Some(if use_trial {
            Buffer::Trial
        } else {
            Buffer::Traj
        });
        self.evaluated_slack = slack;
        (j, self.priced_violation())
    }

    /// `Σ ν_t·viol_t` of the last [`objective_and_violation`](Self::objective_and_violation)'s
    /// point at the present ν.
    fn priced_violation(&self) -> f64 {
        self.nu
            .iter()
            .zip(&self.viol_sum)
            .map(|(nu, v)| nu * v)
            .sum()
    }

    /// The elastic terminal slack `σ = max(0, ‖f_FK(q_T) − p_T‖ − ε)` of the
    /// trajectory whose tips are evaluated (0 without a terminal term). Using
    /// it after every step keeps the merit exact even when the QP's terminal
    /// row is met only to its tolerance.
    fn elastic_slack(&self) -> f64 {
        if !self.kinds.contains(&ConstraintKind::Terminal) {
            return 0.0;
        }
        let t = self.layout.horizon;
        ((self.tips[t] - self.window.targets[t]).norm() - self.window.terminal_tolerance).max(0.0)
    }
}
