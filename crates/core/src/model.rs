//! The robot-model abstraction: kinematics over a configuration vector `q ∈ Rⁿ`.
//!
//! Frames: every pose is the transform from the model's frame to the **world**
//! frame (right-handed, metres). The robot base frame has `z` along the
//! undeformed backbone; the base pose places it in the world.
//!
//! The trait is written so that a model of another kind (Cosserat rod,
//! variable-length segments, …) fits behind it without changing callers: it asks
//! only for tip pose, Jacobian, backbone samples, per-segment curvature with its
//! gradient, and limits. **No method has a default**: a model (or a wrapper
//! forwarding to one) states every limit it has, or explicitly that it has
//! none (`f64::INFINITY`, zero actuators), so no limit can be dropped silently. All methods write into caller-owned buffers so that a
//! planner can evaluate a model in its hot loop without allocating.

use nalgebra::{Dyn, Isometry3, OMatrix, Vector3, U6};
use thiserror::Error;

/// A rigid transform (rotation + translation, metres).
pub type Pose = Isometry3<f64>;

/// The 6×n geometric Jacobian of the tip in the world frame: rows 0–2 are the
/// linear velocity of the tip point [m per unit of q], rows 3–5 the angular
/// velocity [rad per unit of q], both expressed in world coordinates.
pub type Jacobian6 = OMatrix<f64, U6, Dyn>;

/// Misuse of a model by a caller (wrong buffer sizes, bad indices).
///
/// These are status values, cheap to copy, never allocated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ModelError {
    /// A configuration or buffer had the wrong length.
    #[error("dimension mismatch: expected {expected}, got {got}")]
    Dimension {
        /// Length the model needs.
        expected: usize,
        /// Length it was given.
        got: usize,
    },
    /// A segment index out of range.
    #[error("segment index {index} out of range (model has {count} segments)")]
    Segment {
        /// The index asked for.
        index: usize,
        /// Number of segments.
        count: usize,
    },
}

/// How a segment's curvature depends on the configuration.
///
/// A planner uses this to pick the exact form of the constraint `κ(q) ≤ κmax`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CurvatureStructure {
    /// `κ(q) = scale · ‖q[offset .. offset + len]‖₂`: the limit is one exact
    /// second-order cone in `q` (the bending-vector parametrization of PCC).
    ScaledNorm {
        /// First configuration index of the block.
        offset: usize,
        /// Block length.
        len: usize,
        /// Factor turning the norm into a curvature [1/m per unit of q].
        scale: f64,
    },
    /// A general smooth function: use [`KinematicModel::curvature`] and
    /// [`KinematicModel::curvature_gradient`] and linearize.
    General,
}

/// Kinematics of a continuum robot over a configuration vector `q ∈ Rⁿ`.
pub trait KinematicModel {
    /// Number of configuration coordinates `n`.
    fn dof(&self) -> usize;

    /// Number of segments (curvature constraints per node).
    fn segment_count(&self) -> usize;

    /// Total backbone length [m] (used to express errors relative to size).
    fn backbone_length(&self) -> f64;

    /// Tip pose in the world frame.
    fn tip_pose(&self, q: &[f64]) -> Result<Pose, ModelError>;

    /// Tip pose and its 6×n world-frame geometric Jacobian, written into `jac`
    /// (which must have `dof()` columns).
    fn tip_pose_jacobian(&self, q: &[f64], jac: &mut Jacobian6) -> Result<Pose, ModelError>;

    /// Second derivatives of the tip position [m per unit of q²]: writes
    /// `hess[(d·n + a)·n + b] = ∂²p_d/∂q_a∂q_b` (length `3·n·n`, full and
    /// symmetric, world axis `d`), returns the tip position [m, world]. The
    /// Newton-type planner uses it for the curvature of the tip-dependent
    /// terms; a model that cannot give it exactly may difference its
    /// analytic Jacobian (and says so).
    fn tip_position_hessian(&self, q: &[f64], hess: &mut [f64])
        -> Result<Vector3<f64>, ModelError>;

    /// Second derivatives of the point fixed at `offset` [m, tip frame],
    /// world position `p_tip + R_tip·offset`: `hess` as in
    /// [`tip_position_hessian`](Self::tip_position_hessian) (which is this
    /// at `offset = 0`), returns the point [m, world]. It carries the
    /// orientation's second derivatives (`∂²R_tip·offset`), which terms that
    /// depend on the tip's orientation need (the camera's view of the hand:
    /// `Visibility`).
    fn tip_point_hessian(
        &self,
        q: &[f64],
        offset: &Vector3<f64>,
        hess: &mut [f64],
    ) -> Result<Vector3<f64>, ModelError>;

    /// Poses along the backbone, base first, tip last: `samples_per_segment`
    /// (≥ 1) evenly spaced arc-length samples per segment after the base, so
    /// `out` holds `1 + segment_count · samples_per_segment` poses. `out` is
    /// cleared first; reuse it to avoid allocating.
    fn backbone_poses(
        &self,
        q: &[f64],
        samples_per_segment: usize,
        out: &mut Vec<Pose>,
    ) -> Result<(), ModelError>;

    /// Curvature magnitude κ ≥ 0 of `segment` [1/m].
    fn curvature(&self, q: &[f64], segment: usize) -> Result<f64, ModelError>;

    /// Gradient of [`curvature`](Self::curvature) with respect to `q`, written
    /// into `grad` (length `dof()`). Where κ is not differentiable (κ = 0 for a
    /// norm) a subgradient (zero) is returned.
    fn curvature_gradient(
        &self,
        q: &[f64],
        segment: usize,
        grad: &mut [f64],
    ) -> Result<(), ModelError>;

    /// Largest admissible curvature of `segment` [1/m].
    fn curvature_limit(&self, segment: usize) -> f64;

    /// The structure of the curvature of `segment` (exact cone or general).
    fn curvature_structure(&self, segment: usize) -> CurvatureStructure;

    /// Bending angle of `segment` [rad] (κ·L for a constant-curvature
    /// segment): the angle its tip frame turns by relative to its base.
    fn bending_angle(&self, q: &[f64], segment: usize) -> Result<f64, ModelError>;

    /// Move `q` (in place) onto the nearest configuration within every
    /// segment's curvature limit, leaving configurations already inside
    /// unchanged (used to keep commands feasible).
    fn project_to_curvature_limits(&self, q: &mut [f64]);

    /// The configuration that bends every segment by `angle` [rad] towards
    /// the azimuth `azimuth` [rad] (about its base `z` axis, from `x`),
    /// written into `out` (length `dof()`): start poses of scenarios and
    /// initial guesses.
    fn uniform_bend(&self, azimuth: f64, angle: f64, out: &mut [f64]);

    /// Largest admissible rate of each configuration coordinate [unit of q per
    /// second], written into `out` (length `dof()`); `f64::INFINITY` = none.
    fn rate_limits(&self, out: &mut [f64]);

    /// Number of actuators (tendons, …) whose travel is limited (0 for a
    /// model without actuators: say so explicitly).
    fn actuator_count(&self) -> usize;

    /// Actuator displacements from the straight pose [m], written into `out`
    /// (length `actuator_count()`).
    fn actuator_displacements(&self, q: &[f64], out: &mut [f64]) -> Result<(), ModelError>;

    /// Jacobian of the actuator displacements, row-major
    /// `actuator_count() × dof()` [m per unit of q].
    fn actuator_jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), ModelError>;

    /// Whether the actuator displacements are linear in `q` (constant
    /// Jacobian). Planners use it to drop duplicate limit rows.
    fn actuators_linear(&self) -> bool;

    /// Travel limits `(min, max)` of each actuator displacement [m].
    fn actuator_limits(&self, out: &mut [(f64, f64)]);
}

/// Forwarding through references and boxes, so `&M`, `Box<M>` and
/// `Box<dyn KinematicModel>` are models too (every method forwarded: none
/// can fall back to a default).
macro_rules! forward_model {
    ($($ty:ty),*) => {$(
        impl<T: KinematicModel + ?Sized> KinematicModel for $ty {
            fn dof(&self) -> usize { (**self).dof() }
            fn segment_count(&self) -> usize { (**self).segment_count() }
            fn backbone_length(&self) -> f64 { (**self).backbone_length() }
            fn tip_pose(&self, q: &[f64]) -> Result<Pose, ModelError> { (**self).tip_pose(q) }
            fn tip_pose_jacobian(&self, q: &[f64], jac: &mut Jacobian6) -> Result<Pose, ModelError> {
                (**self).tip_pose_jacobian(q, jac)
            }
            fn tip_position_hessian(&self, q: &[f64], h: &mut [f64]) -> Result<Vector3<f64>, ModelError> {
                (**self).tip_position_hessian(q, h)
            }
            fn tip_point_hessian(&self, q: &[f64], o: &Vector3<f64>, h: &mut [f64]) -> Result<Vector3<f64>, ModelError> {
                (**self).tip_point_hessian(q, o, h)
            }
            fn backbone_poses(&self, q: &[f64], k: usize, out: &mut Vec<Pose>) -> Result<(), ModelError> {
                (**self).backbone_poses(q, k, out)
            }
            fn curvature(&self, q: &[f64], s: usize) -> Result<f64, ModelError> { (**self).curvature(q, s) }
            fn curvature_gradient(&self, q: &[f64], s: usize, g: &mut [f64]) -> Result<(), ModelError> {
                (**self).curvature_gradient(q, s, g)
            }
            fn curvature_limit(&self, s: usize) -> f64 { (**self).curvature_limit(s) }
            fn curvature_structure(&self, s: usize) -> CurvatureStructure { (**self).curvature_structure(s) }
            fn bending_angle(&self, q: &[f64], s: usize) -> Result<f64, ModelError> { (**self).bending_angle(q, s) }
            fn project_to_curvature_limits(&self, q: &mut [f64]) { (**self).project_to_curvature_limits(q) }
            fn uniform_bend(&self, azimuth: f64, angle: f64, out: &mut [f64]) { (**self).uniform_bend(azimuth, angle, out) }
            fn rate_limits(&self, out: &mut [f64]) { (**self).rate_limits(out) }
            fn actuator_count(&self) -> usize { (**self).actuator_count() }
            fn actuator_displacements(&self, q: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
                (**self).actuator_displacements(q, out)
            }
            fn actuator_jacobian(&self, q: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
                (**self).actuator_jacobian(q, out)
            }
            fn actuators_linear(&self) -> bool { (**self).actuators_linear() }
            fn actuator_limits(&self, out: &mut [(f64, f64)]) { (**self).actuator_limits(out) }
        }
    )*};
}

forward_model!(&T, Box<T>);

/// Check that a slice has the length a model expects.
pub fn check_len(expected: usize, got: usize) -> Result<(), ModelError> {
    if expected == got {
        Ok(())
    } else {
        Err(ModelError::Dimension { expected, got })
    }
}
