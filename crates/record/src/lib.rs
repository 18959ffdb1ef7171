//! # sinew-record
//!
//! Recording the closed loop as an [MCAP](https://mcap.dev) file that opens
//! in Foxglove with a 3-D panel and plots and no plug-in, and reading such a
//! recording back (for `sinew replay` and `sinew report`).
//!
//! - [`Recorder`] is a [`LoopObserver`](sinew_sim::LoopObserver): give it to
//!   [`run_loop_observed`](sinew_sim::run_loop_observed) (a live run) or
//!   [`run_observed`](sinew_sim::run_observed) (a simulated scenario) and
//!   every step is written, on the channels listed in [`topics`];
//! - [`Recording`] reads a file back into typed records ([`messages`]).
//!
//! Well-known Foxglove schemas (protobuf, with their descriptors in the file)
//! where they fit: `foxglove.SceneUpdate` for the backbone (one line strip
//! per segment), the target and forecast (spheres) and the camera (arrows),
//! `foxglove.FrameTransforms` for world → tip and world → camera,
//! `foxglove.JointStates` for commands and the measured configuration.
//! sinew's own records (landmark frames, raw and filtered target with
//! covariance, forecast, plans with their reports, per-step metrics) are
//! JSON with a JSON Schema each (`jsonschema` encoding), which Foxglove
//! plots as they are. Units SI (m, s, rad), positions in the world frame;
//! log times are the loop's clock in ns plus [`RecorderOptions::time_base_ns`].
#![warn(missing_docs)]

pub mod figures;
pub mod messages;
mod reader;
mod recorder;
pub mod replay;
mod schemas;
pub mod view;

pub use reader::{ReadError, Recording};
pub use recorder::{RecordError, RecordSummary, Recorder, RecorderOptions, SyncRecorder, WhenFull};

/// The channels of a recording: topic, schema name, message encoding.
pub mod topics {
    /// One message per run of the loop ([`RunRecord`](crate::messages::RunRecord)).
    pub const RUN: &str = "/sinew/run";
    /// Every landmark frame as received ([`FrameRecord`](crate::messages::FrameRecord)).
    pub const FRAMES: &str = "/camera/landmarks";
    /// Raw target measurements of the step ([`RawTargetRecord`](crate::messages::RawTargetRecord)).
    pub const TARGET_RAW: &str = "/target/raw";
    /// Filtered target with covariance ([`FilteredTargetRecord`](crate::messages::FilteredTargetRecord)).
    pub const TARGET_FILTERED: &str = "/target/filtered";
    /// The targets over the window ([`ForecastRecord`](crate::messages::ForecastRecord)).
    pub const FORECAST: &str = "/target/forecast";
    /// Every plan (all nodes) with its report ([`PlanRecord`](crate::messages::PlanRecord)).
    pub const PLAN: &str = "/planner/plan";
    /// The per-step metrics and configurations ([`StepRecord`](crate::messages::StepRecord)).
    pub const STEP: &str = "/sinew/step";
    /// Commands sent (`foxglove.JointStates`, one joint per θ component).
    pub const COMMAND: &str = "/robot/command";
    /// Measured configuration after the step (`foxglove.JointStates`).
    pub const MEASURED: &str = "/robot/measured";
    /// The backbone shape (`foxglove.SceneUpdate`, one line strip per segment).
    pub const BACKBONE: &str = "/robot/backbone";
    /// Target, raw measurements and forecast as spheres (`foxglove.SceneUpdate`).
    pub const TARGET_SCENE: &str = "/target/scene";
    /// The camera frame's axes as arrows (`foxglove.SceneUpdate`).
    pub const CAMERA_SCENE: &str = "/camera/axes";
    /// world → tip and world → camera (`foxglove.FrameTransforms`).
    pub const TF: &str = "/tf";

    /// Every topic with its schema name and message encoding.
    pub const ALL: [(&str, &str, &str); 13] = [
        (RUN, "sinew.Run", "json"),
        (FRAMES, "sinew.LandmarkFrame", "json"),
        (TARGET_RAW, "sinew.RawTarget", "json"),
        (TARGET_FILTERED, "sinew.FilteredTarget", "json"),
        (FORECAST, "sinew.Forecast", "json"),
        (PLAN, "sinew.Plan", "json"),
        (STEP, "sinew.Step", "json"),
        (COMMAND, "foxglove.JointStates", "protobuf"),
        (MEASURED, "foxglove.JointStates", "protobuf"),
        (BACKBONE, "foxglove.SceneUpdate", "protobuf"),
        (TARGET_SCENE, "foxglove.SceneUpdate", "protobuf"),
        (CAMERA_SCENE, "foxglove.SceneUpdate", "protobuf"),
        (TF, "foxglove.FrameTransforms", "protobuf"),
    ];
}

/// Name of the MCAP metadata record describing the run (configuration text,
/// command, scenario, solver, seed; see [`messages::RunInfo`]).
pub const METADATA_NAME: &str = "sinew";

/// Log time [ns] of loop time `t` [s] on a base (`t` < 0 clamps to the base).
pub fn nanos(base_ns: u64, t: f64) -> u64 {
    base_ns.saturating_add((t.max(0.0) * 1e9).round() as u64)
}
