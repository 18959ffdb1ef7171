//! # sinew-io
//!
//! File formats and adapters — everything that touches the outside world:
//!
//! - [`config`]: the robot/camera/vision/estimator/simulation TOML, with
//!   `file:line:column` errors ([`locate`]); [`scenario`]: its `[simulation]`
//!   and `[[scenario]]` sections, [`waypoints`]: waypoint paths and their
//!   CSV;
//! - [`window`]: planning windows (WINDOW.json);
//! - [`landmarks`]: MediaPipe landmark streams (JSON lines);
//! - [`ports`]: the closed loop's [`FrameSource`](ports::FrameSource) and
//!   [`CommandSink`](ports::CommandSink) with file/stream adapters;
//! - [`live`]: live camera sources (UDP, stdin, file replay) with
//!   capture-time latency compensation and a frame-age limit;
//! - [`plot`]: SVG figures.
//!
//! Depends on `sinew-core`, `sinew-models` (robot kinds) and `sinew-vision`
//! (camera types); nothing here runs the closed loop (`sinew-sim`).
#![warn(missing_docs)]
// `!(x > 0.0)` is how validation rejects NaN together with the bad range.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Plot closures take their series and styles as tuples.
#![allow(clippy::type_complexity)]

pub mod config;
pub mod landmarks;
pub mod live;
pub mod locate;
pub mod plot;
pub mod ports;
pub mod scenario;
pub mod waypoints;
pub mod window;

pub use config::{Config, ConfigError};
pub use ports::{CommandSink, FrameSource};
pub use sinew_vision::camera::{CameraConfig, CameraMount, Intrinsics};
pub use window::{SolverOptions, WindowFile, WindowFileError};
