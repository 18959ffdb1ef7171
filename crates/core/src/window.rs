//! The data of one planning step (one sliding window), the paper's cost
//! weights, and the layout of the decision variables.
//!
//! Node indices are relative to the present step `k`: node `−1` is the
//! previous configuration `q_{k−1}`, node `0` the present one `q_k` (both
//! fixed), nodes `1 … T` (T = T_w, the horizon) are free. Targets are given
//! for nodes `0 … T` at times `t_k + i·dt`.

use crate::model::{KinematicModel, Pose};
use crate::Jacobian6;
use nalgebra::Vector3;
use thiserror::Error;

/// Cost weights of Eq. 16. Diagonal weight matrices are stored as vectors.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// `W_a` diagonal, one entry per configuration coordinate [1/(rad/s²)²].
    pub accel: Vec<f64>,
    /// `W_p` diagonal, per world axis [1/m²].
    pub align: [f64; 3],
    /// `W_v` diagonal, per configuration coordinate [1/rad²].
    pub vel: Vec<f64>,
    /// `λ1`, weight of the alignment term.
    pub lambda_align: f64,
    /// `λ2`, weight of the continuity term.
    pub lambda_vel: f64,
}

impl Weights {
    /// The same weight on every coordinate (`accel`, `vel`) and axis
    /// (`align`) for a model with `n` coordinates.
    pub fn uniform(
        n: usize,
        accel: f64,
        align: f64,
        vel: f64,
        lambda_align: f64,
        lambda_vel: f64,
    ) -> Self {
        Weights {
            accel: vec![accel; n],
            align: [align; 3],
            vel: vec![vel; n],
            lambda_align,
            lambda_vel,
        }
    }
}

impl Weights {
    /// Check every weight for a model with `dof` coordinates (field names as
    /// in WINDOW.json: `weights.accel`, …).
    pub fn validate(&self, dof: usize) -> Result<(), WindowError> {
        let w = self;
        for (name, v) in [("weights.accel", &w.accel), ("weights.vel", &w.vel)] {
            if v.len() != dof {
                return Err(bad(name, format!("needs {dof} values, got {}", v.len())));
            }
            nonneg(name, v)?;
        }
        nonneg("weights.align", &w.align)?;
        nonneg("weights.lambda_align", &[w.lambda_align])?;
        nonneg("weights.lambda_vel", &[w.lambda_vel])?;
        for (name, v) in [
            ("weights.accel", &w.accel[..]),
            ("weights.vel", &w.vel[..]),
            ("weights.align", &w.align[..]),
            ("weights.lambda_align", &[w.lambda_align][..]),
            ("weights.lambda_vel", &[w.lambda_vel][..]),
        ] {
            if let Some(i) = v.iter().position(|x| *x > MAX_WEIGHT) {
                return Err(bad(
                    format!("{name}[{i}]"),
                    format!("must be at most {MAX_WEIGHT:e}, got {:?}", v[i]),
                ));
            }
        }
        Ok(())
    }
}

/// One planning window: the state, the targets and the time step (the cost
/// weights belong to the cost terms, see `terms::paper`).
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    /// Time between nodes [s], > 0.
    pub dt: f64,
    /// Previous configuration `q_{k−1}` [rad].
    pub q_prev: Vec<f64>,
    /// Present configuration `q_k` [rad].
    pub q_current: Vec<f64>,
    /// Targets `p(t_k) … p(t_{k+T})` in the world frame [m]; `T + 1` points.
    pub targets: Vec<Vector3<f64>>,
    /// `ε_terminal` [m], ≥ 0.
    pub terminal_tolerance: f64,
}

/// Why a window is unusable; `field` names the offending field.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("`{field}`: {reason}")]
pub struct WindowError {
    /// Field name as in WINDOW.json (`dt`, `targets[3]`, `weights.accel`, …).
    pub field: String,
    /// Why.
    pub reason: String,
}

fn bad(field: impl Into<String>, reason: impl Into<String>) -> WindowError {
    WindowError {
        field: field.into(),
        reason: reason.into(),
    }
}

fn finite(field: &str, v: &[f64]) -> Result<(), WindowError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(bad(
            format!("{field}[{i}]"),
            format!("must be finite, got {}", v[i]),
        )),
        None => Ok(()),
    }
}

fn nonneg(field: &str, v: &[f64]) -> Result<(), WindowError> {
    finite(field, v)?;
    match v.iter().position(|x| *x < 0.0) {
        Some(i) => Err(bad(
            format!("{field}[{i}]"),
            format!("must be ≥ 0, got {}", v[i]),
        )),
        None => Ok(()),
    }
}

/// Largest accepted cost weight (any entry of [`Weights`]): the objective
/// stays finite for every accepted window.
pub const MAX_WEIGHT: f64 = 1e12;
/// Smallest accepted node spacing `dt` [s] (a 10 kHz loop).
pub const MIN_DT: f64 = 1e-4;
/// Largest accepted node spacing `dt` [s].
pub const MAX_DT: f64 = 10.0;
/// Largest accepted magnitude of a configuration coordinate [rad] (far
/// beyond any bending limit; bounds keep every derived number finite).
pub const MAX_CONFIGURATION: f64 = 100.0;
/// Largest accepted distance of a target from the world origin [m].
pub const MAX_TARGET_DISTANCE: f64 = 1e3;

impl Window {
    /// The horizon `T = targets.len() − 1`.
    pub fn horizon(&self) -> usize {
        self.targets.len().saturating_sub(1)
    }

    /// Check every field for a model with `dof` coordinates.
    pub fn validate(&self, dof: usize) -> Result<(), WindowError> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(bad(
                "dt",
                format!("must be a finite number > 0 [s], got {}", self.dt),
            ));
        }
        if !(MIN_DT..=MAX_DT).contains(&self.dt) {
            return Err(bad(
                "dt",
                format!(
                    "must lie in [{MIN_DT}, {MAX_DT}] s (a control rate of 0.1 Hz to 10 kHz), got {:?}",
                    self.dt
                ),
            ));
        }
        for (name, q) in [("q_prev", &self.q_prev), ("q_current", &self.q_current)] {
            if q.len() != dof {
                return Err(bad(
                    name,
                    format!(
                        "needs {dof} values (the robot's configuration), got {}",
                        q.len()
                    ),
                ));
            }
            finite(name, q)?;
            if let Some(i) = q.iter().position(|v| v.abs() > MAX_CONFIGURATION) {
                return Err(bad(
                    format!("{name}[{i}]"),
                    format!(
                        "must lie in [-{MAX_CONFIGURATION}, {MAX_CONFIGURATION}] rad, got {:?}",
                        q[i]
                    ),
                ));
            }
        }
        if self.targets.len() < 2 {
            return Err(bad(
                "targets",
                format!(
                    "needs T_w + 1 ≥ 2 points (T_w ≥ 1), got {}",
                    self.targets.len()
                ),
            ));
        }
        // (No formatting unless there is an error: validation runs every step.)
        if let Some(i) = self
            .targets
            .iter()
            .position(|p| p.iter().any(|v| !v.is_finite()))
        {
            finite(&format!("targets[{i}]"), self.targets[i].as_slice())?;
        }
        if let Some(i) = self
            .targets
            .iter()
            .position(|p| p.norm() > MAX_TARGET_DISTANCE)
        {
            return Err(bad(
                format!("targets[{i}]"),
                format!(
                    "must lie within {MAX_TARGET_DISTANCE} m of the world origin, got {:?}",
                    self.targets[i].as_slice()
                ),
            ));
        }
        if !(self.terminal_tolerance.is_finite()
            && (0.0..=MAX_TARGET_DISTANCE).contains(&self.terminal_tolerance))
        {
            return Err(bad(
                "terminal_tolerance",
                format!(
                    "must be a number in [0, {MAX_TARGET_DISTANCE}] [m], got {}",
                    self.terminal_tolerance
                ),
            ));
        }
        Ok(())
    }
}

/// Layout of the QP variables: `δq` of free nodes `1 … T` (n each, node
/// major), then the terminal slack.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Configuration coordinates per node.
    pub n: usize,
    /// Horizon T (number of free nodes).
    pub horizon: usize,
}

impl Layout {
    /// Number of QP variables.
    pub fn nvar(&self) -> usize {
        self.horizon * self.n + 1
    }

    /// Index of the terminal slack.
    pub fn slack(&self) -> usize {
        self.horizon * self.n
    }

    /// Variable of coordinate `c` of node `i`, or `None` for fixed nodes (i ≤ 0).
    #[inline]
    pub fn var(&self, node: isize, c: usize) -> Option<usize> {
        (node >= 1).then(|| (node as usize - 1) * self.n + c)
    }

    /// Offset of node `i` (−1 … T) in a trajectory buffer.
    #[inline]
    pub fn store(&self, node: isize) -> usize {
        (node + 1) as usize * self.n
    }

    /// Length of a trajectory buffer (nodes −1 … T).
    pub fn traj_len(&self) -> usize {
        (self.horizon + 2) * self.n
    }
}

/// Everything a cost or constraint term sees when it is evaluated.
pub struct Eval<'a, M: ?Sized> {
    /// The robot model.
    pub model: &'a M,
    /// Variable layout.
    pub layout: Layout,
    /// The window.
    pub window: &'a Window,
    /// Nodes −1 … T, `n` values each.
    pub traj: &'a [f64],
    /// Terminal slack [m].
    pub slack: f64,
    /// Tip positions of nodes 0 … T [m, world].
    pub tips: &'a [Vector3<f64>],
    /// Tip poses (world ← tip) of nodes 0 … T, as `tips`; may be empty
    /// (then a term that needs them evaluates the model).
    pub tip_poses: &'a [Pose],
    /// Tip Jacobians of nodes 0 … T (valid when linearizing).
    pub jacs: &'a [Jacobian6],
    /// Tip position Hessians of nodes 0 … T, `3·n·n` each (layout of
    /// [`KinematicModel::tip_position_hessian`]); empty unless the planner
    /// uses exact second derivatives.
    pub tip_hessians: &'a [f64],
}

impl<M: KinematicModel + ?Sized> Eval<'_, M> {
    /// Configuration of node `i` (−1 … T).
    #[inline]
    pub fn node(&self, i: isize) -> &[f64] {
        let s = self.layout.store(i);
        &self.traj[s..s + self.layout.n]
    }

    /// Hessian of the tip position of node `i` (`3·n·n`, see
    /// [`tip_hessians`](Self::tip_hessians)), if evaluated.
    #[inline]
    pub fn tip_hessian(&self, i: usize) -> Option<&[f64]> {
        let k = 3 * self.layout.n * self.layout.n;
        self.tip_hessians.get(i * k..(i + 1) * k)
    }

    /// Tip pose (world ← tip) of node `i` (0 … T): the evaluated one
    /// ([`tip_poses`](Self::tip_poses)), else the model's.
    #[inline]
    pub fn tip_pose(&self, i: usize) -> Result<Pose, crate::model::ModelError> {
        match self.tip_poses.get(i) {
            Some(p) => Ok(*p),
            None => self.model.tip_pose(self.node(i as isize)),
        }
    }

    /// Tip error `f_FK(q_i) − p(t_i)` of node `i` (0 … T) [m].
    #[inline]
    pub fn tip_error(&self, i: usize) -> Vector3<f64> {
        self.tips[i] - self.window.targets[i]
    }
}
