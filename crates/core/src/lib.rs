//! # sinew-core
//!
//! The abstractions every other sinew crate builds on. This crate knows nothing
//! of concrete robot models, QP solvers or IO:
//!
//! - [`model`]: the [`KinematicModel`](model::KinematicModel) trait (tip pose,
//!   Jacobian, backbone, curvature, limits).
#![warn(missing_docs)]
// Index loops mirror the maths (rows, columns, nodes) in the numeric code.
#![allow(clippy::needless_range_loop)]

pub mod estimator;
pub mod model;

pub use model::{CurvatureStructure, Jacobian6, KinematicModel, ModelError, Pose};
pub mod planner;
pub mod qp;
pub mod terms;
pub mod window;
