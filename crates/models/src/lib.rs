//! # sinew-models
//!
//! Robot models for sinew. [`TendonPccRobot`] is a tendon-driven,
//! multi-segment piecewise-constant-curvature robot with any number (≥ 3) of
//! tendons per segment, each at its own angle and radius; [`RigidTool`]
//! puts a rigid tool on any model's tip; [`Robot`] lists the kinds a TOML
//! file can name.
//!
//! ## Conventions
//! - SI units: metres, radians, seconds.
//! - World frame right-handed; the robot base frame has `z` along the
//!   undeformed backbone and is placed in the world by the base pose.
//! - Configuration `q = [θx₁, θy₁, θx₂, θy₂, …]`: per segment the bending vector
//!   `θ = L·(κx, κy)` [rad] in that segment's base frame; `κ = |θ|/L`,
//!   `β = atan2(θy, θx)`.
//! - Segment transform (default torsion-free): `T = Rz(β)·[Ry(κL), p]·Rz(−β)`,
//!   `p = (cos β (1 − cos κL)/κ, sin β (1 − cos κL)/κ, sin κL/κ)`; tip pose =
//!   base · T₁ · T₂ · …. The paper's literal Eq. 10 (no trailing `Rz(−β)`) is
//!   [`Convention::PaperEq10`].
//! - Tendon `j` of segment `s` sits at angle `α` (from x towards y in the
//!   segment frame) and radius `r`; it runs through segments `0..=s` and its
//!   length change is `Δl = −r Σ_{m≤s} (θx_m cos α + θy_m sin α)`.
#![warn(missing_docs)]
// `!(x > 0.0)` is how validation rejects NaN together with the bad range.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod kind;
pub mod pcc;
pub mod robot;
pub mod second_order;
pub mod tendon;
pub mod tool;
pub mod workspace;

pub use kind::Robot;
pub use pcc::Convention;
pub use robot::{RobotSpec, SegmentSpec, SpecError, TendonPccRobot};
pub use tendon::{evenly_spaced, Tendon};
pub use tool::RigidTool;
pub use workspace::sample_workspace;
