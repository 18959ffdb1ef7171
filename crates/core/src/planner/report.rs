//! What a planning step reports: status (with causes), KKT residuals,
//! violations by term, timing.

use crate::terms::ConstraintKind;
use std::time::Duration;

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
    /// `max(1, ‖∇J‖∞)` (without the slack's ρ), the scale of the
    /// stationarity tolerance.
    pub scale: f64,
    /// `max(|J|, 1e-2)`, the scale of the complementarity tolerance (the
    /// duality gap bounds the objective's error).
    pub gap_scale: f64,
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
    /// QPs of this step that the backend stopped short of its tolerances
    /// (`max-iterations`, `almost-solved`) but whose iterates were usable,
    /// so the SQP went on with them (the line search and the KKT test
    /// guard it; first-order backends stop at their cap routinely),
    /// whether or not the line search then accepted their step.
    pub inexact_qps: u32,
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
    /// KKT residuals of the returned plan, at its own linearization with
    /// the multipliers the step returns; `None` where they were not
    /// evaluated so: a real-time iteration that ends after a QP (its plan
    /// is that QP's step, not linearized again; the next step's first KKT
    /// test is at the shifted plan), any step that ends after a QP without
    /// linearizing again (a QP failure, a rejected last step), a plan kept
    /// from an earlier iterate (`kept_previous`), a step that failed before
    /// any multipliers existed.
    pub kkt: Option<Kkt>,
    /// Wall-clock time of the step.
    pub solve_time: Duration,
    /// The returned plan is the last feasible one, not the last iterate.
    pub kept_previous: bool,
    /// The relative KKT stationarity `‖∇L‖∞ / scale` at the start of every
    /// SQP iteration after the first (the convergence history; capacity
    /// reserved at setup, so recording it does not allocate).
    pub stationarity_history: Vec<f64>,
}

impl PlanReport {
    /// Largest violation of the constraint term `name`, if present.
    pub fn violation(&self, name: &str) -> Option<f64> {
        self.violations
            .iter()
            .find(|v| v.name == name)
            .map(|v| v.max)
    }

    /// The first number of the report that is not finite, by its name as
    /// `sinew plan --json` prints it (`objective`, `max_violation.travel`,
    /// `objective_terms.align`, …); `None` when every one is finite. A
    /// caller never shows a plan with such a number as a result.
    pub fn first_non_finite(&self) -> Option<(String, f64)> {
        let mv = &self.max_violation;
        let fixed = [
            ("objective", self.objective),
            ("terminal_error", self.terminal_error),
            ("terminal_slack", self.terminal_slack),
            ("max_violation.curvature", mv.curvature),
            ("max_violation.travel", mv.travel),
            ("max_violation.rate", mv.rate),
        ];
        let kkt = self.kkt.map(|k| {
            [
                ("kkt.stationarity", k.stationarity),
                ("kkt.feasibility", k.feasibility),
                ("kkt.complementarity", k.complementarity),
            ]
        });
        let mut fixed = fixed.iter().chain(kkt.iter().flatten());
        if let Some((k, v)) = fixed.find(|(_, v)| !v.is_finite()) {
            return Some((k.to_string(), *v));
        }
        if let Some((k, v)) = self.objective_terms.iter().find(|(_, v)| !v.is_finite()) {
            return Some((format!("objective_terms.{k}"), *v));
        }
        self.violations
            .iter()
            .find(|v| !v.max.is_finite())
            .map(|v| (format!("violations.{}", v.name), v.max))
    }

    /// Value of the cost term `name`, if present.
    pub fn term(&self, name: &str) -> Option<f64> {
        self.objective_terms
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }
}
