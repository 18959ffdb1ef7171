//! # sinew-core
//!
//! The abstractions every other sinew crate builds on. This crate knows nothing
//! of concrete robot models, QP solvers or IO:
//!
//! - [`model`]: the [`KinematicModel`](model::KinematicModel) trait (tip pose,
//!   Jacobian, backbone, curvature, limits; no method has a default);
//! - [`estimator`]: the [`Estimator`](estimator::Estimator) trait and the
//!   paper's pose EKF;
//! - [`window`], [`terms`]: one planning window, and the cost and constraint
//!   terms of a problem (`terms::paper`: Eq. 16–17 plus the robot's limits);
//! - [`qp`]: QPs on fixed patterns and the [`QpSolver`](qp::QpSolver) trait;
//! - [`planner`]: the SQP driver and its builder.
//!
//! ## The paper's equations in code
//!
//! | Eq. | what | where |
//! | --- | --- | --- |
//! | 1 | tendon angles `α_j = π/4 + (j−1)π/2` | `sinew_models::tendon::evenly_spaced` (any count and offset) |
//! | 2–3 | tendon length change ↔ curvature, one segment | `sinew_models::tendon::length_change` |
//! | 4 | length changes summed over a routed tendon | `TendonPccRobot::actuator_displacements`, `tendon_lengths` |
//! | 5–7 | lengths → κ, β (four symmetric tendons) | `TendonPccRobot::configuration_from_tendon_lengths`: least squares for any layout, axial part removed |
//! | 8–9 | κ, β, φ = κL of a segment | bending vector `θ = L(κx, κy)`: `κ = ‖θ‖/L`, `β = atan2(θy, θx)` (`curvature_and_plane`); no singularity at straight |
//! | 10 | segment transform | `sinew_models::pcc::segment_transform`; torsion-free `Rz(β)[Ry(φ),p]Rz(−β)` by default, the literal Eq. 10 as `Convention::PaperEq10` (its orientation jumps at straight) |
//! | 11 | palm centre and depth from hand width | `sinew_vision::camera::palm_from_landmarks` (MediaPipe's z used, so tilted hands work) |
//! | 12 | camera → world (tip-mounted camera) | `sinew_vision::camera::{camera_pose, to_world}` |
//! | 13 | EKF on position, velocity, orientation, angular velocity | [`estimator::PoseEkf`] (error-state, χ² gating, irregular steps) |
//! | 14 | forecast over the window | [`Estimator::forecast`](estimator::Estimator::forecast) |
//! | 15 | decision variables `q_0 … q_T` | [`window::Layout`]: nodes 1 … T free (node 0 = `q_k`, node −1 = `q_{k−1}` fixed) plus the terminal slack |
//! | 16 | smoothness, alignment, continuity costs | [`terms::Stencil`], [`terms::Alignment`] (exact definition in the README) |
//! | 17 | curvature and terminal constraints | [`terms::CurvatureLimit`] (an exact SOC with a conic backend in Gauss-Newton mode, else its tangent), [`terms::Terminal`] relaxed by an L1-penalized slack (unreachable targets stay solvable); plus tendon travel and rate limits the paper omits |
//! | 18 | SQP iteration | [`planner::Planner::plan`]: trust region on an exact-penalty merit, KKT stopping test, RTI mode |
//! | 19 | linearized constraints | `ConstraintTerm::linearize` of each term |
//!
//! Departures: Gauss-Newton plus the constraints' multiplier-weighted
//! curvature instead of plain Gauss-Newton; the slack-relaxed terminal
//! constraint; the torsion-free segment transform by default.
#![warn(missing_docs)]
// Index loops mirror the maths (rows, columns, nodes) in the numeric code.
#![allow(clippy::needless_range_loop)]
// `!(x > 0.0)` is how validation and pivot tests reject NaN with the bad range.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod estimator;
mod linalg;
pub mod model;

pub use model::{CurvatureStructure, Jacobian6, KinematicModel, ModelError, Pose};
pub mod planner;
pub mod qp;
pub mod terms;
pub mod window;
