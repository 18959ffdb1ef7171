//! WINDOW.json: one planning window for `sinew plan` (see the README for the
//! schema). Syntax errors name the line and column; invalid values name the
//! field.

use nalgebra::Vector3;
use serde::Deserialize;
use sinew_core::planner::{HessianMode, PlannerSettings, WarmStart};
use sinew_core::terms::TipHalfSpace;
use sinew_core::window::{Weights, Window};
use std::path::{Path, PathBuf};
use std::time::Duration;
use thiserror::Error;

/// A window file that could not be used.
#[derive(Debug, Error)]
pub enum WindowFileError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not valid JSON, an unknown or missing field, or a wrong type.
    #[error("{file}:{line}:{column}: {reason}")]
    Syntax {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What the parser said.
        reason: String,
    },
    /// A value is unacceptable.
    #[error("{file}:{line}: `{field}`: {reason}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// 1-based line of the field's key in the file (of the nearest
        /// enclosing key present, 1 when none is).
        line: usize,
        /// The field, e.g. `dt`, `targets[3]`, `weights.accel`.
        field: String,
        /// Why.
        reason: String,
    },
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Diagonal {
    Scalar(f64),
    Diagonal(Vec<f64>),
}

impl Diagonal {
    fn expand(&self, n: usize) -> Vec<f64> {
        match self {
            Diagonal::Scalar(v) => vec![*v; n],
            Diagonal::Diagonal(v) => v.clone(),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWeights {
    accel: Diagonal,
    align: Diagonal,
    vel: Diagonal,
    lambda_align: f64,
    lambda_vel: f64,
}

/// Solver options a window file may carry (all optional).
#[derive(Deserialize, Default, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SolverOptions {
    /// QP backend name (`clarabel`, `banded`, `osqp`).
    pub backend: Option<String>,
    /// SQP iteration cap.
    pub max_iter: Option<usize>,
    /// Real-time-iteration mode: SQP iterations per step.
    pub rti_iterations: Option<usize>,
    /// Wall-clock budget of the step [ms].
    pub time_budget_ms: Option<f64>,
    /// Stationarity tolerance (relative).
    pub tol_stationarity: Option<f64>,
    /// Feasibility tolerance.
    pub tol_feasibility: Option<f64>,
    /// L1 penalty ρ on the terminal slack.
    pub terminal_penalty: Option<f64>,
    /// QP backend iteration cap.
    pub qp_max_iter: Option<u32>,
    /// QP backend tolerance (in both modes and every phase; without it
    /// real-time iteration solves its QPs to
    /// `PlannerSettings::rti_qp_tolerance`, and the exact-Hessian SQP's
    /// global phase to `PlannerSettings::global_qp_tolerance`).
    pub qp_tolerance: Option<f64>,
    /// QP Hessian: `exact` (default) or `gauss-newton`; when set, also in
    /// real-time-iteration mode (without it real-time iteration uses
    /// `PlannerSettings::rti_hessian`, Gauss-Newton).
    pub hessian: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWindow {
    dt: f64,
    q_prev: Vec<f64>,
    q_current: Vec<f64>,
    targets: Vec<[f64; 3]>,
    weights: RawWeights,
    terminal_tolerance: f64,
    #[serde(default)]
    solver: SolverOptions,
    #[serde(default)]
    tip_halfspaces: Vec<RawHalfSpace>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHalfSpace {
    name: String,
    point: [f64; 3],
    normal: [f64; 3],
}

/// A parsed window file: the window and its solver options.
#[derive(Debug, Clone)]
pub struct WindowFile {
    /// The window (validated for the robot's `dof`).
    pub window: Window,
    /// The cost weights of Eq. 16 (validated).
    pub weights: Weights,
    /// Extra constraints: the tip stays in these half-spaces
    /// (`tip_halfspaces`, each reported by its name).
    pub tip_halfspaces: Vec<TipHalfSpace>,
    /// Solver options from the file.
    pub solver: SolverOptions,
}

impl SolverOptions {
    /// Apply the options to default planner settings; `field` errors name
    /// the offending option.
    pub fn settings(&self) -> Result<PlannerSettings, (String, String)> {
        // One window, offline: a cold start may need many SQP iterations.
        let mut s = PlannerSettings::default()
            .with_warm_start(WarmStart::Cold)
            .with_max_iter(200);
        if let Some(v) = self.max_iter {
            s.max_iter = v;
        }
        s.rti_iterations = self.rti_iterations;
        if let Some(ms) = self.time_budget_ms {
            let max_ms = sinew_core::planner::MAX_TIME_BUDGET.as_secs_f64() * 1e3;
            if !(ms.is_finite() && ms > 0.0 && ms <= max_ms) {
                return Err((
                    "solver.time_budget_ms".into(),
                    format!("must be a number in (0, {max_ms}] ms, got {ms:?}"),
                ));
            }
            s.time_budget = Some(Duration::from_secs_f64(ms * 1e-3));
        }
        if let Some(v) = self.tol_stationarity {
            s.tol_stationarity = v;
        }
        if let Some(v) = self.tol_feasibility {
            s.tol_feasibility = v;
        }
        if let Some(v) = self.terminal_penalty {
            s.terminal_penalty = v;
        }
        // An explicit Hessian holds in real-time-iteration mode too.
        match self.hessian.as_deref().map(hessian_mode) {
            None => s.hessian = HessianMode::Exact,
            Some(Ok(h)) => (s.hessian, s.rti_hessian) = (h, None),
            Some(Err(reason)) => return Err(("solver.hessian".into(), reason)),
        }
        if self.qp_max_iter.is_some() {
            s.qp.max_iter = self.qp_max_iter;
        }
        if self.qp_tolerance.is_some() {
            // An explicit tolerance holds in real-time-iteration mode and
            // in the exact-Hessian SQP's global phase too.
            s.qp.tolerance = self.qp_tolerance;
            s.rti_qp_tolerance = None;
            s.global_qp_tolerance = None;
        }
        s.validate().map_err(|e| match e {
            sinew_core::planner::PlannerError::Settings { field, reason } => {
                (format!("solver.{field}"), reason)
            }
            other => ("solver".into(), other.to_string()),
        })?;
        Ok(s)
    }
}

/// 1-based line of the JSON key of `field` (`solver.time_budget_ms`,
/// `targets[3]`): the innermost named component found after its parents,
/// else 1.
fn key_line(text: &str, field: &str) -> usize {
    let mut from = 0;
    for name in field.split('.') {
        let name = name.split('[').next().unwrap_or_default();
        let quoted = format!("\"{name}\"");
        match text[from..].find(&quoted) {
            Some(i) => from += i,
            None => break,
        }
    }
    text[..from].bytes().filter(|&b| b == b'\n').count() + 1
}

impl WindowFile {
    /// Parse window JSON for a robot with `dof` configuration coordinates.
    pub fn from_str(text: &str, file: &Path, dof: usize) -> Result<WindowFile, WindowFileError> {
        let raw: RawWindow = serde_json::from_str(text).map_err(|e| WindowFileError::Syntax {
            file: file.to_path_buf(),
            line: e.line(),
            column: e.column(),
            reason: e
                .to_string()
                .split(" at line")
                .next()
                .unwrap_or_default()
                .to_string(),
        })?;
        let invalid = |field: String, reason: String| WindowFileError::Invalid {
            file: file.to_path_buf(),
            line: key_line(text, &field),
            field,
            reason,
        };
        let align = raw.weights.align.expand(3);
        if align.len() != 3 {
            return Err(invalid(
                "weights.align".into(),
                format!(
                    "needs 3 values (x, y, z) or one number, got {}",
                    align.len()
                ),
            ));
        }
        let window = Window {
            dt: raw.dt,
            q_prev: raw.q_prev,
            q_current: raw.q_current,
            targets: raw
                .targets
                .iter()
                .map(|p| Vector3::new(p[0], p[1], p[2]))
                .collect(),
            terminal_tolerance: raw.terminal_tolerance,
        };
        let weights = Weights {
            accel: raw.weights.accel.expand(dof),
            align: [align[0], align[1], align[2]],
            vel: raw.weights.vel.expand(dof),
            lambda_align: raw.weights.lambda_align,
            lambda_vel: raw.weights.lambda_vel,
        };
        window
            .validate(dof)
            .map_err(|e| invalid(e.field, e.reason))?;
        weights
            .validate(dof)
            .map_err(|e| invalid(e.field, e.reason))?;
        let mut tip_halfspaces = Vec::with_capacity(raw.tip_halfspaces.len());
        for (i, h) in raw.tip_halfspaces.iter().enumerate() {
            let v = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
            let reserved = ["curvature", "terminal", "travel", "rate"];
            if h.name.is_empty()
                || reserved.contains(&h.name.as_str())
                || raw.tip_halfspaces[..i].iter().any(|o| o.name == h.name)
            {
                return Err(invalid(
                    format!("tip_halfspaces[{i}].name"),
                    format!(
                        "must be a non-empty name not used by another constraint ({reserved:?} are taken), got {:?}",
                        h.name
                    ),
                ));
            }
            let term =
                TipHalfSpace::new(h.name.clone(), v(h.point), v(h.normal)).ok_or_else(|| {
                    invalid(
                        format!("tip_halfspaces[{i}]"),
                        "point and normal must be finite and the normal non-zero".into(),
                    )
                })?;
            tip_halfspaces.push(term);
        }
        raw.solver.settings().map_err(|(f, r)| invalid(f, r))?;
        Ok(WindowFile {
            window,
            weights,
            tip_halfspaces,
            solver: raw.solver,
        })
    }

    /// Read and parse a window file.
    pub fn load(path: &Path, dof: usize) -> Result<WindowFile, WindowFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| WindowFileError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        WindowFile::from_str(&text, path, dof)
    }
}

/// A QP Hessian by its name in WINDOW.json and TOML (`exact`,
/// `gauss-newton`), or the reason it is not one.
pub(crate) fn hessian_mode(name: &str) -> Result<HessianMode, String> {
    match name {
        "exact" => Ok(HessianMode::Exact),
        "gauss-newton" => Ok(HessianMode::GaussNewton),
        other => Err(format!(
            "must be \"exact\" or \"gauss-newton\", got {other:?}"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::SolverOptions;

    #[test]
    fn an_explicit_hessian_holds_in_rti_mode() {
        use sinew_core::planner::HessianMode;
        let mode = |rti_iterations, hessian: Option<&str>| {
            SolverOptions {
                rti_iterations,
                hessian: hessian.map(String::from),
                ..SolverOptions::default()
            }
            .settings()
            .unwrap()
            .hessian_mode()
        };
        // Defaults: exact when converging, Gauss-Newton in real time.
        assert_eq!(mode(None, None), HessianMode::Exact);
        assert_eq!(mode(Some(1), None), HessianMode::GaussNewton);
        // What the user sets holds in both.
        for rti in [None, Some(1)] {
            assert_eq!(mode(rti, Some("exact")), HessianMode::Exact);
            assert_eq!(mode(rti, Some("gauss-newton")), HessianMode::GaussNewton);
        }
    }

    #[test]
    fn an_explicit_qp_tolerance_holds_in_rti_mode() {
        let rti = SolverOptions {
            rti_iterations: Some(1),
            ..SolverOptions::default()
        };
        // Real-time iteration alone: its own loose QP tolerance.
        assert_eq!(rti.settings().unwrap().qp_settings().tolerance, Some(1e-6));
        // Converged mode: the planner's accurate default.
        let converged = SolverOptions::default();
        assert_eq!(
            converged.settings().unwrap().qp_settings().tolerance,
            Some(1e-10)
        );
        // A tolerance the user sets is the one the backend gets, in both.
        for rti_iterations in [None, Some(1)] {
            let o = SolverOptions {
                rti_iterations,
                qp_tolerance: Some(1e-8),
                ..SolverOptions::default()
            };
            assert_eq!(o.settings().unwrap().qp_settings().tolerance, Some(1e-8));
            // ... and in the exact-Hessian SQP's global phase.
            assert_eq!(o.settings().unwrap().global_qp_tolerance, None);
        }
        assert_eq!(
            converged.settings().unwrap().global_qp_tolerance,
            Some(1e-6)
        );
    }
}
