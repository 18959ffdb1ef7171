//! # sinew-io
//!
//! Everything that touches the outside world: the TOML configuration
//! ([`config`]), planning windows ([`window`]), and (in later issues) camera input, hardware output, logs and
//! plots ([`plot`]).
#![warn(missing_docs)]

pub mod camera;
pub mod config;
pub mod intent;
pub mod landmarks;
pub mod metrics;
pub mod plot;
pub mod scenario;
pub mod synth;
pub mod window;

pub use config::{CameraConfig, CameraMount, Config, ConfigError, Intrinsics};
pub use window::{SolverOptions, WindowFile, WindowFileError};
