//! # sinew-sim
//!
//! Closed-loop simulation of the whole system (paper Sec. IV): a synthetic
//! hand ([`hand`], rendered by [`synth`]) → camera (tip-mounted or fixed) →
//! landmark frames → the same palm and estimator code as live input
//! (`sinew-vision`) → forecast → SQP planner → a simulated robot ([`plant`])
//! → the camera's new pose.
//!
//! - [`closed_loop`]: [`run_loop`](closed_loop::run_loop), the loop over any
//!   [`FrameSource`](sinew_io::ports::FrameSource),
//!   [`CommandSink`](sinew_io::ports::CommandSink) and estimator;
//! - [`scenarios`]: the `[[scenario]]` runner (start poses, synthetic parts);
//! - [`metrics`]: Table I statistics of a target signal.
//!
//! Depends on every other library crate; nothing depends on it but the CLI.
#![warn(missing_docs)]
// `!(x > 0.0)` is how validation rejects NaN together with the bad range.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod closed_loop;
pub mod cpu_time;
pub mod hand;
pub mod metrics;
pub mod plant;
pub mod scenarios;
pub mod synth;

pub use closed_loop::{
    run_loop, run_loop_observed, run_loop_with, Accumulator, GroundTruth, LoopHooks, LoopObserver,
    LoopSettings, NoObserver, ScenarioResult, StatusCounts, StepLog, StepSink, StepView,
};
pub use scenarios::{
    configured_planner, noise_seed, run, run_observed, run_with, run_with_sink, scenario_camera,
    simulation_planner, simulation_planner_for, SimError,
};
