//! # sinew
//!
//! Real-time trajectory optimization for tendon-driven continuum robots.
//! This facade re-exports the workspace crates:
//!
//! - [`core`]: traits (kinematic model, …) and, later, the SQP driver and EKF;
//! - [`models`]: tendon-driven PCC robots;
//! - [`solvers`]: QP backends;
//! - [`io`]: configuration, camera, hardware, logs and plots.
#![warn(missing_docs)]

pub use sinew_core as core;
pub use sinew_io as io;
pub use sinew_models as models;
pub use sinew_solvers as solvers;

pub mod sim;
