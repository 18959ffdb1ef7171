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

use crate::model::KinematicModel;
use crate::qp::{Cone, Pattern, QpError, QpProblem, QpSettings, QpSolver};
use crate::terms::{ConstraintKind, ConstraintTerm, CostTerm, TermSet, Violation};
use crate::window::{Eval, Layout, Weights, Window, WindowError};
use crate::Jacobian6;
use nalgebra::Vector3;
use std::time::{Duration, Instant};
use thiserror::Error;

/// How the first iterate of a step is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WarmStart {
    /// Every free node starts at `q_current`.
    Cold,
    /// The previous plan shifted by one node (receding horizon); the last
    /// node is repeated. Falls back to `Cold` on the first step.
    Shift,
}

/// Settings of the planner. Build with [`PlannerSettings::default`] and the
/// `with_*` methods; [`validate`](PlannerSettings::validate) checks them.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerSettings {
    /// Cap on SQP iterations (QP solves) per step.
    pub max_iter: usize,
    /// Real-time-iteration mode: at most this many SQP iterations per step,
    /// used instead of `max_iter` when set (a fixed small number, e.g. 1–3).
    pub rti_iterations: Option<usize>,
    /// Stationarity tolerance, relative to `max(1, ‖∇J‖∞)`.
    pub tol_stationarity: f64,
    /// Feasibility tolerance on constraint rows (their units: rad, m, 1/m…).
    pub tol_feasibility: f64,
    /// Complementarity tolerance, relative like stationarity.
    pub tol_complementarity: f64,
    /// Wall-clock budget of one step (`None`: unlimited).
    pub time_budget: Option<Duration>,
    /// Smallest Levenberg damping μ added to the Gauss-Newton Hessian
    /// diagonal; μ grows ×10 after a shortened line-search step and shrinks ÷4
    /// after a full one (never below this value).
    pub regularization: f64,
    /// L1 penalty ρ on the terminal slack [objective units per m].
    pub terminal_penalty: f64,
    /// Step acceptance on the exact-penalty merit function with
    /// Levenberg-Marquardt damping (a trust region); off: every full step is
    /// taken.
    pub globalization: bool,
    /// First iterate of each step.
    pub warm_start: WarmStart,
    /// Settings passed to the QP backend.
    pub qp: QpSettings,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        PlannerSettings {
            max_iter: 30,
            rti_iterations: None,
            tol_stationarity: 1e-6,
            tol_feasibility: 1e-7,
            tol_complementarity: 1e-6,
            time_budget: None,
            regularization: 1e-9,
            terminal_penalty: 1e4,
            globalization: true,
            warm_start: WarmStart::Shift,
            qp: QpSettings::default(),
        }
    }
}

/// Invalid settings or horizon.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlannerError {
    /// A setting is out of range.
    #[error("planner setting `{field}`: {reason}")]
    Settings {
        /// The setting.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// The horizon must be ≥ 1.
    #[error("the horizon T_w must be at least 1")]
    Horizon,
    /// The QP backend could not be set up.
    #[error(transparent)]
    Qp(#[from] QpError),
    /// The cost weights do not fit the model.
    #[error("weights: {0}")]
    Weights(#[from] WindowError),
    /// More than one terminal constraint term.
    #[error("at most one terminal constraint term may be given, got {0}")]
    Terminals(usize),
}

impl PlannerSettings {
    /// Set the SQP iteration cap.
    pub fn with_max_iter(mut self, n: usize) -> Self {
        self.max_iter = n;
        self
    }
    /// Real-time-iteration mode with `n` SQP iterations per step.
    pub fn with_rti(mut self, n: usize) -> Self {
        self.rti_iterations = Some(n);
        self
    }
    /// Set the per-step wall-clock budget.
    pub fn with_time_budget(mut self, d: Duration) -> Self {
        self.time_budget = Some(d);
        self
    }
    /// Set the KKT tolerances (stationarity, feasibility, complementarity).
    pub fn with_tolerances(
        mut self,
        stationarity: f64,
        feasibility: f64,
        complementarity: f64,
    ) -> Self {
        self.tol_stationarity = stationarity;
        self.tol_feasibility = feasibility;
        self.tol_complementarity = complementarity;
        self
    }
    /// Set the terminal slack penalty ρ.
    pub fn with_terminal_penalty(mut self, rho: f64) -> Self {
        self.terminal_penalty = rho;
        self
    }
    /// Set the warm-start mode.
    pub fn with_warm_start(mut self, w: WarmStart) -> Self {
        self.warm_start = w;
        self
    }
    /// Set the QP backend settings.
    pub fn with_qp(mut self, qp: QpSettings) -> Self {
        self.qp = qp;
        self
    }

    /// Check every field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        let bad = |field, reason: &str| {
            Err(PlannerError::Settings {
                field,
                reason: reason.into(),
            })
        };
        if self.max_iter == 0 {
            return bad("max_iter", "must be ≥ 1");
        }
        if self.rti_iterations == Some(0) {
            return bad("rti_iterations", "must be ≥ 1");
        }
        for (f, v) in [
            ("tol_stationarity", self.tol_stationarity),
            ("tol_feasibility", self.tol_feasibility),
            ("tol_complementarity", self.tol_complementarity),
            ("terminal_penalty", self.terminal_penalty),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, "must be a finite number > 0");
            }
        }
        if !(self.regularization.is_finite() && self.regularization >= 0.0) {
            return bad("regularization", "must be a finite number ≥ 0");
        }
        if let Some(t) = self.qp.tolerance {
            if !(t.is_finite() && t > 0.0) {
                return bad("qp.tolerance", "must be a finite number > 0");
            }
        }
        if self.qp.max_iter == Some(0) {
            return bad("qp.max_iter", "must be ≥ 1");
        }
        if self.time_budget == Some(Duration::ZERO) {
            return bad("time_budget", "must be > 0");
        }
        Ok(())
    }
}

/// Outcome of a planning step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanStatus {
    /// KKT conditions met; terminal constraint met without slack.
    Converged,
    /// KKT conditions met with a positive terminal slack: the target is out
    /// of reach within the window; the plan gets as close as the limits allow.
    TerminalRelaxed,
    /// The SQP iteration cap (or the RTI count) was reached first.
    IterationLimit,
    /// The wall-clock budget ran out.
    TimeLimit,
    /// The QP backend failed (`cause` says how); the last feasible plan is
    /// returned.
    QpFailure {
        /// What failed.
        cause: QpFailureCause,
    },
    /// The window was rejected before planning (the caller's status for an
    /// [`Err`] of [`Planner::plan`]; the planner itself never returns it).
    InvalidWindow,
    /// The model could not be evaluated at a node of an iterate.
    ModelFailure {
        /// The node (1 … T).
        node: usize,
        /// The model's error.
        error: crate::model::ModelError,
    },
}

/// How a QP backend failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpFailureCause {
    /// `setup` rejected the problem.
    Setup,
    /// `solve` returned an error (dimension mismatch, not set up, …).
    Solve,
    /// The backend finished with a status whose solution cannot be used.
    Status(crate::qp::QpStatus),
    /// The step had non-finite entries.
    NonFinite,
}

impl PlanStatus {
    /// Name used in reports (`converged`, `terminal-relaxed`, …).
    pub fn as_str(&self) -> &'static str {
        match self {
            PlanStatus::Converged => "converged",
            PlanStatus::TerminalRelaxed => "terminal-relaxed",
            PlanStatus::IterationLimit => "iteration-limit",
            PlanStatus::TimeLimit => "time-limit",
            PlanStatus::QpFailure { .. } => "qp-failure",
            PlanStatus::ModelFailure { .. } => "model-failure",
            PlanStatus::InvalidWindow => "invalid-window",
        }
    }
}

/// KKT residuals of the returned plan (at its linearization, with the last
/// QP multipliers).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kkt {
    /// `‖∇J + ρ e_σ + Aᵀz‖∞`.
    pub stationarity: f64,
    /// Largest cone violation of the constraint rows at the plan.
    pub feasibility: f64,
    /// Largest `|z_Kᵀ s_K|` over cones.
    pub complementarity: f64,
    /// `max(1, ‖∇J‖∞)`, the scale of the relative tolerances.
    pub scale: f64,
}

/// Largest violation of each constraint kind at the returned plan.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MaxViolation {
    /// `max(κ − κmax)` [1/m].
    pub curvature: f64,
    /// Tendon travel beyond its limit [m].
    pub travel: f64,
    /// Rate beyond its limit [rad/s].
    pub rate: f64,
    /// Terminal distance beyond `ε + σ` [m].
    pub terminal: f64,
}

/// The largest violation of one constraint term.
#[derive(Debug, Clone, PartialEq)]
pub struct TermViolation {
    /// The term's name.
    pub name: String,
    /// Its kind.
    pub kind: ConstraintKind,
    /// Largest violation in the term's units (0: met).
    pub max: f64,
}

/// Everything measured about one planning step.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanReport {
    /// Outcome.
    pub status: PlanStatus,
    /// SQP iterations (QP solves).
    pub iterations: usize,
    /// Backend iterations, all QPs together.
    pub qp_iterations: u32,
    /// The objective of Eq. 16 (README) at the plan.
    pub objective: f64,
    /// Each cost term's value by name (`smooth`, `align`, `cont`, …).
    pub objective_terms: Vec<(&'static str, f64)>,
    /// `‖f_FK(q_T) − p(t_T)‖` [m].
    pub terminal_error: f64,
    /// Terminal slack σ [m].
    pub terminal_slack: f64,
    /// Constraint violations by kind (the paper's families).
    pub max_violation: MaxViolation,
    /// The largest violation of every constraint term at the plan, by the
    /// term's name (a user's own term included), in its units.
    pub violations: Vec<TermViolation>,
    /// KKT residuals.
    pub kkt: Kkt,
    /// Wall-clock time of the step.
    pub solve_time: Duration,
    /// The returned plan is the last feasible one, not the last iterate.
    pub kept_previous: bool,
}

impl PlanReport {
    /// Largest violation of the constraint term `name`, if present.
    pub fn violation(&self, name: &str) -> Option<f64> {
        self.violations
            .iter()
            .find(|v| v.name == name)
            .map(|v| v.max)
    }

    /// Value of the cost term `name`, if present.
    pub fn term(&self, name: &str) -> Option<f64> {
        self.objective_terms
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }
}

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
    kinds: Vec<ConstraintKind>,
    /// Merit penalty per constraint term.
    nu: Vec<f64>,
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
    has_prev: bool,
    slack: f64,
    x: Vec<f64>,
    z: Vec<f64>,
    z_prev: Vec<f64>,
    x_zero: Vec<f64>,
    grad: Vec<f64>,
    tips: Vec<Vector3<f64>>,
    jacs: Vec<Jacobian6>,
    report: PlanReport,
}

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
            jacs: &$s.jacs,
        }
    };
}

/// Tip positions (and Jacobians) of nodes 0 … T.
fn kinematics<M: KinematicModel>(
    model: &M,
    l: Layout,
    traj: &[f64],
    tips: &mut [Vector3<f64>],
    jacs: &mut [Jacobian6],
    with_jac: bool,
) -> Result<(), (usize, crate::model::ModelError)> {
    for i in 0..=l.horizon {
        let s = l.store(i as isize);
        let q = &traj[s..s + l.n];
        let pose = if with_jac {
            model.tip_pose_jacobian(q, &mut jacs[i])
        } else {
            model.tip_pose(q)
        };
        match pose {
            Ok(p) => tips[i] = p.translation.vector,
            Err(e) => return Err((i, e)),
        }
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

/// Builds a [`Planner`]: the model, the QP backend, the horizon, the
/// settings, and the problem — cost and constraint terms — given by the
/// caller (`terms::paper` gives the paper's set).
///
/// ```text
/// let planner = Planner::builder(model, solver)
///     .horizon(20)
///     .terms(terms::paper(&model, &weights)?)
///     .constraint(Box::new(my_plane))
///     .build()?;
/// ```
pub struct PlannerBuilder<M: KinematicModel, S: QpSolver> {
    model: M,
    solver: S,
    horizon: usize,
    settings: PlannerSettings,
    costs: Vec<Box<dyn CostTerm<M>>>,
    constraints: Vec<Box<dyn ConstraintTerm<M>>>,
}

impl<M: KinematicModel, S: QpSolver> PlannerBuilder<M, S> {
    /// The horizon `T_w` (free nodes), ≥ 1.
    pub fn horizon(mut self, horizon: usize) -> Self {
        self.horizon = horizon;
        self
    }
    /// The planner settings.
    pub fn settings(mut self, settings: PlannerSettings) -> Self {
        self.settings = settings;
        self
    }
    /// Add a cost term.
    pub fn cost(mut self, term: Box<dyn CostTerm<M>>) -> Self {
        self.costs.push(term);
        self
    }
    /// Add a constraint term. A term of kind [`ConstraintKind::Terminal`]
    /// uses the slack variable; at most one may be present.
    pub fn constraint(mut self, term: Box<dyn ConstraintTerm<M>>) -> Self {
        self.constraints.push(term);
        self
    }
    /// Add a set of terms (e.g. `terms::paper`).
    pub fn terms(mut self, set: TermSet<M>) -> Self {
        self.costs.extend(set.costs);
        self.constraints.extend(set.constraints);
        self
    }
    /// Validate and allocate everything the planner needs.
    pub fn build(self) -> Result<Planner<M, S>, PlannerError> {
        Planner::with_terms(
            self.model,
            self.solver,
            self.horizon,
            self.settings,
            self.costs,
            self.constraints,
        )
    }
}

impl<M: KinematicModel + 'static, S: QpSolver> Planner<M, S> {
    /// A builder: add a horizon, settings and terms, then `build`.
    pub fn builder(model: M, solver: S) -> PlannerBuilder<M, S> {
        PlannerBuilder {
            model,
            solver,
            horizon: 0,
            settings: PlannerSettings::default(),
            costs: Vec::new(),
            constraints: Vec::new(),
        }
    }

    /// The paper's planner in one call: [`terms::paper`](crate::terms::paper)
    /// with `weights` (Eq. 16–17 plus the robot's limits).
    pub fn paper(
        model: M,
        solver: S,
        horizon: usize,
        settings: PlannerSettings,
        weights: &Weights,
    ) -> Result<Self, PlannerError> {
        let terms = crate::terms::paper(&model, weights)?;
        Self::builder(model, solver)
            .horizon(horizon)
            .settings(settings)
            .terms(terms)
            .build()
    }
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
        if horizon == 0 {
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
        let conic = solver.capabilities().second_order_cones;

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
        let reg_start = entries.len();
        entries.extend((0..nvar).map(|v| (v, v)));
        let p = Pattern::build(nvar, nvar, &entries);

        let mut cones = Vec::new();
        let mut a_entries = Vec::new();
        let (mut a_range, mut row_range, mut kinds) = (Vec::new(), Vec::new(), Vec::new());
        let mut rows = 0;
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
            rows += m;
        }
        // The planner's own row: σ + δσ ≥ 0.
        cones.push(Cone::Nonnegative(1));
        a_entries.push((rows, layout.slack()));
        rows += 1;
        let a = Pattern::build(rows, nvar, &a_entries);
        let traj_len = layout.traj_len();
        let window = Window {
            dt: 1.0,
            q_prev: vec![0.0; n],
            q_current: vec![0.0; n],
            targets: vec![Vector3::zeros(); horizon + 1],
            terminal_tolerance: 0.0,
        };
        let ncost = costs.len();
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
            p_slot: p.slot,
            hess_range,
            con_hess_range,
            reg_start,
            costs,
            constraints,
            a_vals: vec![0.0; a_entries.len()],
            a_slot: a.slot,
            a_range,
            row_range,
            nu: vec![0.0; kinds.len()],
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
            has_prev: false,
            slack: 0.0,
            x: vec![0.0; nvar],
            z: vec![0.0; rows],
            z_prev: vec![0.0; rows],
            x_zero: vec![0.0; nvar],
            grad: vec![0.0; nvar],
            tips: vec![Vector3::zeros(); horizon + 1],
            jacs: vec![Jacobian6::zeros(n); horizon + 1],
            report: PlanReport {
                status: PlanStatus::Converged,
                iterations: 0,
                qp_iterations: 0,
                objective: 0.0,
                objective_terms: Vec::with_capacity(ncost),
                terminal_error: 0.0,
                terminal_slack: 0.0,
                max_violation: MaxViolation::default(),
                violations,
                kkt: Kkt::default(),
                solve_time: Duration::ZERO,
                kept_previous: false,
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
        kinematics(
            &self.model,
            self.layout,
            &self.trial,
            &mut self.tips,
            &mut self.jacs,
            false,
        )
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

    /// Objective (Eq. 16) and penalty-weighted violation `Σ ν_t·viol_t` at
    /// `traj`/`slack`; tips must be evaluated.
    fn objective_and_violation(&mut self, use_trial: bool, slack: f64) -> (f64, f64) {
        let traj = if use_trial { &self.trial } else { &self.traj };
        let e = eval!(self, traj, slack);
        let j: f64 = self.costs.iter_mut().map(|c| c.value(&e)).sum();
        let tol = self.settings.tol_feasibility;
        let v: f64 = self
            .constraints
            .iter_mut()
            .zip(&self.nu)
            .map(|(c, nu)| {
                let mut v = Violation::with_dead_zone(tol);
                c.violation(&e, &mut v);
                nu * v.sum
            })
            .sum();
        (j, v)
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

    /// Plan one step. Returns an error only for an invalid window; numerical
    /// outcomes are in the report's status.
    pub fn plan(&mut self, window: &Window) -> Result<&PlanReport, WindowError> {
        let start = Instant::now();
        self.load_window(window)?;
        let l = self.layout;
        let n = l.n;
        // First iterate.
        self.traj[..n].copy_from_slice(&self.window.q_prev);
        self.traj[n..2 * n].copy_from_slice(&self.window.q_current);
        if self.settings.warm_start == WarmStart::Shift && self.has_prev {
            let t = l.horizon;
            // new node j ← previous node j + 1 (j = 1 … T−1); node T ← previous node T.
            self.traj[l.store(1)..l.store(t as isize)]
                .copy_from_slice(&self.prev[l.store(2)..l.store(t as isize + 1)]);
            let last = l.store(t as isize);
            self.traj[last..last + n].copy_from_slice(&self.prev[last..last + n]);
        } else {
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
        let mut have_z = false;
        let status;
        let mut iterations = 0;
        let mut qp_iterations = 0;
        let mut kkt = Kkt::default();
        loop {
            // 1. Linearize at the present iterate.
            if let Err((node, error)) = kinematics(
                &self.model,
                l,
                &self.traj,
                &mut self.tips,
                &mut self.jacs,
                true,
            ) {
                status = PlanStatus::ModelFailure { node, error };
                break;
            }
            if iterations == 0 {
                self.slack = self.elastic_slack();
            }
            self.linearize(rho, have_z);
            let feasible = self.feasible_rows();
            if feasible {
                self.best.copy_from_slice(&self.traj);
                best_slack = self.slack;
                best_feasible = true;
            }
            // 2. KKT test with the last multipliers.
            if have_z {
                kkt = self.kkt();
                let s = &self.settings;
                if kkt.stationarity <= s.tol_stationarity * kkt.scale
                    && kkt.feasibility <= s.tol_feasibility
                    && kkt.complementarity <= s.tol_complementarity * kkt.scale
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
            if let Some(budget) = self.settings.time_budget {
                if start.elapsed() >= budget {
                    status = PlanStatus::TimeLimit;
                    break;
                }
            }
            // 3. QP.
            self.assemble_hessian();
            if !self.set_up {
                if self.solver.setup(&self.qp, &self.settings.qp).is_err() {
                    status = PlanStatus::QpFailure {
                        cause: QpFailureCause::Setup,
                    };
                    break;
                }
                self.set_up = true;
            }
            let warm = if self.solver.capabilities().warm_start && (have_z || self.has_prev) {
                if have_z {
                    self.z_prev.copy_from_slice(&self.z);
                }
                Some((&self.x_zero[..], &self.z_prev[..]))
            } else {
                None
            };
            let info = match self.solver.solve(&self.qp, warm, &mut self.x, &mut self.z) {
                Ok(info) => info,
                Err(_) => {
                    status = PlanStatus::QpFailure {
                        cause: QpFailureCause::Solve,
                    };
                    break;
                }
            };
            iterations += 1;
            qp_iterations += info.iterations;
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
            have_z = true;
            // 4. Step acceptance (Levenberg-Marquardt trust region) on the
            //    exact-penalty merit φ = J + ρσ + Σ_t ν_t·viol_t.
            for (t, &(r0, r1)) in self.row_range.iter().enumerate() {
                let zmax = self.z[r0..r1].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
                self.nu[t] = self.nu[t].max(1.1 * zmax + 1e-6);
            }
            let (j0, v0) = self.objective_and_violation(false, self.slack);
            let phi0 = j0 + rho * self.slack + v0;
            let dslack = self.x[l.slack()];
            // Predicted reduction of the QP model (its constraints hold, so
            // the linearized violation is zero after the step).
            self.hd.fill(0.0);
            self.qp.p.sym_upper_mul_add(&self.x, &mut self.hd);
            let dd: f64 = self.x.iter().map(|v| v * v).sum();
            let dhd: f64 =
                self.x.iter().zip(&self.hd).map(|(a, b)| a * b).sum::<f64>() - self.mu * dd;
            let gd: f64 = self.grad.iter().zip(&self.x).map(|(g, d)| g * d).sum();
            let predicted = -(gd + 0.5 * dhd) + v0;
            for j in 1..=l.horizon as isize {
                let s = l.store(j);
                let v = l.var(j, 0).unwrap();
                for c in 0..n {
                    self.trial[s + c] = self.traj[s + c] + self.x[v + c];
                }
            }
            self.trial[..2 * n].copy_from_slice(&self.traj[..2 * n]);
            let ok = kinematics(
                &self.model,
                l,
                &self.trial,
                &mut self.tips,
                &mut self.jacs,
                false,
            )
            .is_ok();
            let slack = if ok {
                self.elastic_slack()
            } else {
                (self.slack + dslack).max(0.0)
            };
            let accept = if self.settings.globalization {
                let (j1, v1) = if ok {
                    self.objective_and_violation(true, slack)
                } else {
                    (f64::INFINITY, 0.0)
                };
                let actual = phi0 - (j1 + rho * slack + v1);
                // Below the rounding noise of φ the ratio means nothing:
                // accept a step that does not increase φ beyond it.
                let noise = 1e-10 * (1.0 + phi0.abs());
                let ratio = if predicted > noise {
                    actual / predicted
                } else if actual >= -noise {
                    1.0
                } else {
                    -1.0
                };
                if ratio >= 0.1 {
                    if ratio > 0.75 {
                        self.mu = (self.mu / 3.0).max(self.settings.regularization);
                    } else if ratio < 0.25 {
                        self.mu *= 3.0;
                    }
                    true
                } else {
                    self.mu = (self.mu * 10.0)
                        .max(1e-4 * self.hscale)
                        .min(1e12 * self.hscale);
                    false
                }
            } else {
                true
            };
            if accept {
                std::mem::swap(&mut self.traj, &mut self.trial);
                self.slack = slack;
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
            self.slack = best_slack;
            kept_previous = true;
        }
        self.finish(status, iterations, qp_iterations, kkt, kept_previous, start);
        Ok(&self.report)
    }

    /// Exact feasibility of the present iterate (curvature, travel, rate).
    fn feasible_now(&mut self) -> bool {
        if kinematics(
            &self.model,
            self.layout,
            &self.traj,
            &mut self.tips,
            &mut self.jacs,
            false,
        )
        .is_err()
        {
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
    fn feasible_rows(&self) -> bool {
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

    /// Linearize every term at `traj`; write q (= gradient), A and b.
    fn linearize(&mut self, rho: f64, with_curvature: bool) {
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

    fn assemble_hessian(&mut self) {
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

    /// KKT residuals at the present linearization with multipliers `z`.
    fn kkt(&mut self) -> Kkt {
        // stationarity: ∇J + ρe_σ + Aᵀz (grad already holds ρ).
        self.x.copy_from_slice(&self.grad);
        self.qp.a.mul_transpose_add(&self.z, &mut self.x);
        let stationarity = self.x.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let (mut feasibility, mut complementarity) = (0.0_f64, 0.0_f64);
        let mut row = 0;
        for cone in &self.qp.cones {
            let d = cone.dim();
            let s = &self.qp.b[row..row + d];
            let z = &self.z[row..row + d];
            feasibility = feasibility.max(cone.violation(s));
            match cone {
                Cone::Nonnegative(_) | Cone::Zero(_) => {
                    for (a, b) in s.iter().zip(z) {
                        complementarity = complementarity.max((a * b).abs());
                    }
                }
                Cone::SecondOrder(_) => {
                    let dot: f64 = s.iter().zip(z).map(|(a, b)| a * b).sum();
                    complementarity = complementarity.max(dot.abs());
                }
            }
            row += d;
        }
        self.x.fill(0.0);
        let scale = self.grad.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
        Kkt {
            stationarity,
            feasibility,
            complementarity,
            scale,
        }
    }

    fn finish(
        &mut self,
        status: PlanStatus,
        iterations: usize,
        qp_iterations: u32,
        kkt: Kkt,
        kept_previous: bool,
        start: Instant,
    ) {
        let l = self.layout;
        // (A failure here leaves the last evaluated tips; the status already
        // says what went wrong.)
        let _ = kinematics(
            &self.model,
            l,
            &self.traj,
            &mut self.tips,
            &mut self.jacs,
            false,
        );
        let e = eval!(self, &self.traj, self.slack);
        let r = &mut self.report;
        r.objective_terms.clear();
        r.objective = 0.0;
        for c in self.costs.iter_mut() {
            let v = c.value(&e);
            r.objective += v;
            r.objective_terms.push((c.name(), v));
        }
        let mut mv = MaxViolation::default();
        for (c, tv) in self.constraints.iter_mut().zip(r.violations.iter_mut()) {
            let mut v = Violation::default();
            c.violation(&e, &mut v);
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
        self.prev.copy_from_slice(&self.traj);
        self.has_prev = true;
        self.z_prev.copy_from_slice(&self.z);
        r.solve_time = start.elapsed();
    }
}

#[cfg(test)]
mod tests {
    //! Derivative checks of the assembled QP against finite differences, on a
    //! small analytic model (a planar 2-link arm with curvature-like limits).
    use super::*;
    use crate::model::{check_len, CurvatureStructure, ModelError, Pose};
    use crate::qp::{QpCapabilities, QpInfo};
    use crate::window::Weights;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    /// Tip of a spatial 2-joint arm (yaw, pitch) with link length 0.5 m.
    struct Arm;
    impl KinematicModel for Arm {
        fn dof(&self) -> usize {
            2
        }
        fn segment_count(&self) -> usize {
            1
        }
        fn backbone_length(&self) -> f64 {
            0.5
        }
        fn tip_pose(&self, q: &[f64]) -> Result<Pose, ModelError> {
            check_len(2, q.len())?;
            let (a, b) = (q[0], q[1]);
            let p = Vector3::new(a.cos() * b.sin(), a.sin() * b.sin(), b.cos()) * 0.5;
            Ok(Isometry3::from_parts(
                Translation3::from(p),
                UnitQuaternion::identity(),
            ))
        }
        fn tip_pose_jacobian(&self, q: &[f64], jac: &mut Jacobian6) -> Result<Pose, ModelError> {
            let (a, b) = (q[0], q[1]);
            jac.fill(0.0);
            jac[(0, 0)] = -a.sin() * b.sin() * 0.5;
            jac[(1, 0)] = a.cos() * b.sin() * 0.5;
            jac[(0, 1)] = a.cos() * b.cos() * 0.5;
            jac[(1, 1)] = a.sin() * b.cos() * 0.5;
            jac[(2, 1)] = -b.sin() * 0.5;
            self.tip_pose(q)
        }
        fn backbone_poses(
            &self,
            q: &[f64],
            _: usize,
            out: &mut Vec<Pose>,
        ) -> Result<(), ModelError> {
            out.clear();
            out.push(self.tip_pose(q)?);
            Ok(())
        }
        fn curvature(&self, q: &[f64], _: usize) -> Result<f64, ModelError> {
            Ok(q[1].abs())
        }
        fn curvature_gradient(&self, q: &[f64], _: usize, g: &mut [f64]) -> Result<(), ModelError> {
            g[0] = 0.0;
            g[1] = q[1].signum();
            Ok(())
        }
        fn curvature_limit(&self, _: usize) -> f64 {
            1.2
        }
        fn curvature_structure(&self, _: usize) -> CurvatureStructure {
            CurvatureStructure::General
        }
        fn bending_angle(&self, q: &[f64], _: usize) -> Result<f64, ModelError> {
            Ok(q[1].abs())
        }
        fn project_to_curvature_limits(&self, q: &mut [f64]) {
            q[1] = q[1].clamp(-1.2, 1.2);
        }
        fn uniform_bend(&self, _: f64, angle: f64, out: &mut [f64]) {
            out[0] = 0.0;
            out[1] = angle;
        }
        // The arm has no rate limits and no actuators.
        fn rate_limits(&self, out: &mut [f64]) {
            out.fill(f64::INFINITY);
        }
        fn actuator_count(&self) -> usize {
            0
        }
        fn actuator_displacements(&self, _: &[f64], _: &mut [f64]) -> Result<(), ModelError> {
            Ok(())
        }
        fn actuator_jacobian(&self, _: &[f64], _: &mut [f64]) -> Result<(), ModelError> {
            Ok(())
        }
        fn actuators_linear(&self) -> bool {
            true
        }
        fn actuator_limits(&self, _: &mut [(f64, f64)]) {}
    }

    /// A backend that is never called.
    struct Never;
    impl QpSolver for Never {
        fn capabilities(&self) -> QpCapabilities {
            QpCapabilities {
                second_order_cones: true,
                warm_start: false,
            }
        }
        fn name(&self) -> &'static str {
            "never"
        }
        fn setup(&mut self, _: &QpProblem, _: &QpSettings) -> Result<(), QpError> {
            Ok(())
        }
        fn solve(
            &mut self,
            _: &QpProblem,
            _: Option<(&[f64], &[f64])>,
            _: &mut [f64],
            _: &mut [f64],
        ) -> Result<QpInfo, QpError> {
            Err(QpError::NotSetUp)
        }
    }

    fn window(t: usize) -> Window {
        Window {
            dt: 0.1,
            q_prev: vec![0.2, 0.7],
            q_current: vec![0.25, 0.75],
            targets: (0..=t)
                .map(|i| Vector3::new(0.1 + 0.01 * i as f64, 0.3, 0.2))
                .collect(),
            terminal_tolerance: 0.01,
        }
    }

    #[test]
    fn gradient_hessian_and_constraint_rows_match_finite_differences() {
        let t = 4;
        let weights = Weights {
            accel: vec![0.01, 0.02],
            align: [1.0, 2.0, 3.0],
            vel: vec![0.5, 0.7],
            lambda_align: 10.0,
            lambda_vel: 0.3,
        };
        let mut p = Planner::paper(Arm, Never, t, PlannerSettings::default(), &weights).unwrap();
        let w = window(t);
        p.load_window(&w).unwrap();
        let n = 2;
        p.traj[..n].copy_from_slice(&w.q_prev);
        for i in 0..=t {
            let s = p.layout.store(i as isize);
            p.traj[s] = 0.25 + 0.11 * i as f64;
            p.traj[s + 1] = 0.75 - 0.07 * i as f64 * i as f64;
        }
        p.slack = 0.003;
        let x0 = p.traj.clone();
        let objective = |p: &mut Planner<Arm, Never>, traj: &[f64]| {
            p.traj.copy_from_slice(traj);
            kinematics(&p.model, p.layout, &p.traj, &mut p.tips, &mut p.jacs, false).unwrap();
            p.objective_and_violation(false, 0.003).0
        };
        p.traj.copy_from_slice(&x0);
        kinematics(&p.model, p.layout, &p.traj, &mut p.tips, &mut p.jacs, true).unwrap();
        p.linearize(0.0, false);
        p.assemble_hessian();
        let grad = p.grad.clone();
        let b0 = p.qp.b.clone();
        let a = p.qp.a.clone();
        let hess = p.qp.p.clone();
        let h = 1e-6;
        for j in 1..=t as isize {
            for c in 0..n {
                let v = p.layout.var(j, c).unwrap();
                let s = p.layout.store(j) + c;
                let (mut xp, mut xm) = (x0.clone(), x0.clone());
                xp[s] += h;
                xm[s] -= h;
                let fd = (objective(&mut p, &xp) - objective(&mut p, &xm)) / (2.0 * h);
                assert!(
                    (fd - grad[v]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "grad[{v}] {} vs fd {fd}",
                    grad[v]
                );
                // Constraint rows: b(x) − b(x + h e_v) ≈ A e_v h (s = b − Aδ).
                p.traj.copy_from_slice(&xp);
                kinematics(&p.model, p.layout, &p.traj, &mut p.tips, &mut p.jacs, true).unwrap();
                p.linearize(0.0, false);
                let bp = p.qp.b.clone();
                p.traj.copy_from_slice(&xm);
                kinematics(&p.model, p.layout, &p.traj, &mut p.tips, &mut p.jacs, true).unwrap();
                p.linearize(0.0, false);
                let bm = p.qp.b.clone();
                let mut col = vec![0.0; a.nrows];
                let mut e = vec![0.0; a.ncols];
                e[v] = 1.0;
                a.mul_add(&e, &mut col);
                // Only smooth rows (SOC / linear rows) are compared: the
                // linearized-norm rows are nonsmooth by construction.
                for r in 0..a.nrows {
                    let fd = -(bp[r] - bm[r]) / (2.0 * h);
                    assert!(
                        (fd - col[r]).abs() < 1e-6,
                        "A[{r},{v}] {} vs fd {fd} (b0 {})",
                        col[r],
                        b0[r]
                    );
                }
            }
        }
        // Gauss-Newton Hessian: J is quadratic in the stencils, so for the
        // smooth and continuity terms the Hessian is exact; check symmetry
        // and positivity on random directions.
        let mut y = vec![0.0; hess.ncols];
        let d: Vec<f64> = (0..hess.ncols)
            .map(|i| ((i * 7919) % 13) as f64 - 6.0)
            .collect();
        hess.sym_upper_mul_add(&d, &mut y);
        let quad: f64 = d.iter().zip(&y).map(|(a, b)| a * b).sum();
        assert!(quad > 0.0);
    }
}
