//! The OSQP backend (ADMM, C library; feature `osqp`). QP only: the planner
//! linearizes second-order cones for it. Warm started with the previous
//! step's multipliers; polishing on for accurate active sets.
//!
//! Setup copies the problem into OSQP's workspace and factors its KKT
//! matrix. Each solve passes the new values (borrowed, no copy on our side);
//! OSQP updates its matrices in place and refactors.

use osqp::{CscMatrix as OsqpCsc, Problem, Settings, Status};
use sinew_core::qp::{
    Cone, CscMatrix, QpCapabilities, QpError, QpInfo, QpProblem, QpSettings, QpSolver, QpStatus,
};
use std::borrow::Cow;

/// OSQP's "infinity".
const INF: f64 = 1e30;

/// OSQP behind [`QpSolver`].
#[derive(Default)]
pub struct OsqpQp {
    problem: Option<Problem>,
    l: Vec<f64>,
    u: Vec<f64>,
    /// Per row: true when it is an equality (zero cone).
    zero: Vec<bool>,
    dims: (usize, usize),
}

impl OsqpQp {
    /// A backend; [`QpSolver::setup`] creates the workspace.
    pub fn new() -> Self {
        Self::default()
    }

    fn bounds(&mut self, b: &[f64]) {
        for (i, &bi) in b.iter().enumerate() {
            self.u[i] = bi;
            self.l[i] = if self.zero[i] { bi } else { -INF };
        }
    }
}

fn csc(m: &CscMatrix) -> OsqpCsc<'_> {
    OsqpCsc {
        nrows: m.nrows,
        ncols: m.ncols,
        indptr: Cow::Borrowed(&m.colptr),
        indices: Cow::Borrowed(&m.rowval),
        data: Cow::Borrowed(&m.nzval),
    }
}

impl QpSolver for OsqpQp {
    fn capabilities(&self) -> QpCapabilities {
        QpCapabilities {
            second_order_cones: false,
            warm_start: true,
            accurate_multipliers: false,
        }
    }

    fn name(&self) -> &'static str {
        "osqp"
    }

    fn setup(&mut self, p: &QpProblem, s: &QpSettings) -> Result<(), QpError> {
        let m = p.m();
        self.zero = Vec::with_capacity(m);
        for c in &p.cones {
            match *c {
                Cone::Zero(d) => self.zero.extend(std::iter::repeat_n(true, d)),
                Cone::Nonnegative(d) => self.zero.extend(std::iter::repeat_n(false, d)),
                Cone::SecondOrder(_) => return Err(QpError::UnsupportedCone(*c)),
            }
        }
        self.l = vec![0.0; m];
        self.u = vec![0.0; m];
        self.bounds(&p.b);
        let settings = Settings::default()
            .verbose(false)
            // ADMM reaches ~1e-6 at best on these problems: a tighter
            // request (the planner asks its interior-point backends for
            // 1e-10) is clamped rather than run to the iteration cap.
            .eps_abs(s.tolerance.unwrap_or(1e-5).max(1e-6))
            .eps_rel(s.tolerance.unwrap_or(1e-5).max(1e-6))
            .max_iter(s.max_iter.unwrap_or(10_000))
            .polish(true)
            .warm_start(true)
            .time_limit(s.time_limit);
        let problem = Problem::new(csc(&p.p), &p.q, csc(&p.a), &self.l, &self.u, &settings)
            .map_err(|e| QpError::Setup(format!("{e:?}")))?;
        self.problem = Some(problem);
        self.dims = (p.n(), m);
        Ok(())
    }

    fn solve(
        &mut self,
        p: &QpProblem,
        warm: Option<(&[f64], &[f64])>,
        x: &mut [f64],
        z: &mut [f64],
    ) -> Result<QpInfo, QpError> {
        if self.problem.is_none()
            || self.dims != (p.n(), p.m())
            || x.len() != p.n()
            || z.len() != p.m()
        {
            return Err(QpError::NotSetUp);
        }
        self.bounds(&p.b);
        let prob = self.problem.as_mut().ok_or(QpError::NotSetUp)?;
        prob.update_P_A(csc(&p.p), csc(&p.a));
        prob.update_lin_cost(&p.q);
        prob.update_bounds(&self.l, &self.u);
        if let Some((wx, wz)) = warm {
            prob.warm_start(wx, wz);
        }
        let result = prob.solve();
        let iterations = result.iter();
        let status = match &result {
            Status::Solved(_) => QpStatus::Solved,
            Status::SolvedInaccurate(_) => QpStatus::AlmostSolved,
            Status::MaxIterationsReached(_) => QpStatus::MaxIterations,
            Status::TimeLimitReached(_) => QpStatus::TimeLimit,
            Status::PrimalInfeasible(_) | Status::PrimalInfeasibleInaccurate(_) => {
                QpStatus::PrimalInfeasible
            }
            Status::DualInfeasible(_) | Status::DualInfeasibleInaccurate(_) => {
                QpStatus::DualInfeasible
            }
            _ => QpStatus::NumericalError,
        };
        if let Some(sol) = result.solution() {
            x.copy_from_slice(sol.x());
            z.copy_from_slice(sol.y());
        }
        Ok(QpInfo { status, iterations })
    }
}
