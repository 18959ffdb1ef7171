//! # sinew-solvers
//!
//! QP backends for the sinew planner, each behind
//! [`sinew_core::qp::QpSolver`]:
//!
//! | backend | cones | warm start | notes |
//! | --- | --- | --- | --- |
//! | [`ClarabelQp`] (default) | zero, nonnegative, second-order (exact curvature) | no | pure Rust interior point |
//! | [`BandedIpm`] | nonnegative (norms linearized) | yes (previous multipliers) | sinew's own banded interior point, for node-ordered problems |
//! | `OsqpQp` (feature `osqp`) | zero, nonnegative | yes | ADMM (C library), polished |
#![warn(missing_docs)]
// Index loops mirror the maths (band rows and columns) in the factorizations.
#![allow(clippy::needless_range_loop)]

pub mod banded;
pub mod clarabel;
#[cfg(feature = "osqp")]
pub mod osqp;

pub use crate::banded::BandedIpm;
pub use crate::clarabel::ClarabelQp;
#[cfg(feature = "osqp")]
pub use crate::osqp::OsqpQp;

/// The backends compiled into this build, by name.
pub fn available() -> &'static [&'static str] {
    if cfg!(feature = "osqp") {
        &["clarabel", "banded", "osqp"]
    } else {
        &["clarabel", "banded"]
    }
}

/// A backend by name (`clarabel`, `osqp`), boxed.
pub fn by_name(name: &str) -> Option<Box<dyn sinew_core::qp::QpSolver>> {
    match name {
        "clarabel" => Some(Box::new(ClarabelQp::new())),
        "banded" => Some(Box::new(BandedIpm::new())),
        #[cfg(feature = "osqp")]
        "osqp" => Some(Box::new(OsqpQp::new())),
        _ => None,
    }
}
