//! # sinew-solvers
//!
//! QP backends for the sinew planner, each behind
//! [`sinew_core::qp::QpSolver`]:
//!
//! | backend | cones | warm start | notes |
//! | --- | --- | --- | --- |
//! | [`ClarabelQp`] (default) | zero, nonnegative, second-order (exact curvature) | no | pure Rust interior point |
//! | [`BandedIpm`] | nonnegative (norms linearized) | yes (previous multipliers) | sinew's own banded interior point, for node-ordered problems |
//! | [`StageIpm`] | zero, nonnegative (norms linearized) | yes | stage-structured interior point: needs [`QpProblem::stages`](sinew_core::qp::QpProblem::stages) |
//! | `OsqpQp` (feature `osqp`) | zero, nonnegative | yes | ADMM (C library), polished |
#![warn(missing_docs)]
// Index loops mirror the maths (band rows and columns) in the factorizations.
#![allow(clippy::needless_range_loop)]

pub mod banded;
pub mod clarabel;
#[cfg(feature = "osqp")]
pub mod osqp;
pub mod stage;

pub use crate::banded::BandedIpm;
pub use crate::clarabel::ClarabelQp;
#[cfg(feature = "osqp")]
pub use crate::osqp::OsqpQp;
pub use crate::stage::StageIpm;

/// The shifts that move a cold start's slacks and multipliers into the
/// interior (CVXOPT's rule), from the smallest and largest of the slacks
/// `s = b − Ax`: `(shift_s, shift_z)` with `s + shift_s > 0` and
/// `−s + shift_z > 0` on every inequality row. Shared by the interior points.
pub(crate) fn interior_shifts(smin: f64, smax: f64) -> (f64, f64) {
    let shift_s = if smin < 0.0 {
        1.0 - smin
    } else if smin < 1e-8 {
        1.0
    } else {
        0.0
    };
    let shift_z = if smax > 0.0 { 1.0 + smax } else { 1.0 };
    (shift_s, shift_z)
}

/// The backends compiled into this build, by name.
pub fn available() -> &'static [&'static str] {
    if cfg!(feature = "osqp") {
        &["clarabel", "banded", "stage", "osqp"]
    } else {
        &["clarabel", "banded", "stage"]
    }
}

/// A backend by name (`clarabel`, `banded`, `stage`, `osqp`), boxed.
pub fn by_name(name: &str) -> Option<Box<dyn sinew_core::qp::QpSolver>> {
    match name {
        "clarabel" => Some(Box::new(ClarabelQp::new())),
        "banded" => Some(Box::new(BandedIpm::new())),
        "stage" => Some(Box::new(StageIpm::new())),
        #[cfg(feature = "osqp")]
        "osqp" => Some(Box::new(OsqpQp::new())),
        _ => None,
    }
}
