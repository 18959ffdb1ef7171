//! # sinew
//!
//! Real-time trajectory optimization for tendon-driven continuum robots.
//! This facade re-exports the workspace crates:
//!
//! - [`core`]: traits (kinematic model, estimator, cost and constraint
//!   terms, QP solver), the SQP planner and the EKF;
//! - [`models`]: robot models (tendon-driven PCC, rigid tool) and the kinds
//!   a TOML file can name;
//! - [`solvers`]: QP backends;
//! - [`vision`]: camera geometry, palm target, multi-hand tracking;
//! - [`io`]: file formats (configuration, windows, landmark streams), the
//!   closed loop's ports, plots;
//! - [`sim`]: the closed loop and the simulator;
//! - [`hardware`]: tendon motors (Dynamixel Protocol 2.0, a virtual chain)
//!   and the safety supervisor of a live run.
//! - [`record`]: MCAP recordings of the loop (Foxglove schemas), replay.
#![warn(missing_docs)]

pub use sinew_core as core;
pub use sinew_hardware as hardware;
pub use sinew_io as io;
pub use sinew_models as models;
pub use sinew_record as record;
pub use sinew_sim as sim;
pub use sinew_solvers as solvers;
pub use sinew_vision as vision;
