//! The planner builder: model, backend, horizon, settings and terms.

use super::{Planner, PlannerError, PlannerSettings};
use crate::model::KinematicModel;
use crate::qp::QpSolver;
use crate::terms::{ConstraintTerm, CostTerm, TermSet};
use crate::window::Weights;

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
