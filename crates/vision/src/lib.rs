//! # sinew-vision
//!
//! Perception for sinew: from MediaPipe hand landmarks to a filtered 3-D
//! target in the robot's world frame.
//!
//! - [`frame`]: one camera frame (hands, 21 landmarks each);
//! - [`camera`]: camera model (pinhole + distortion, mount), palm centre,
//!   depth from hand width and palm orientation (Eq. 11), the transform into
//!   the world frame for a tip-mounted or fixed camera (Eq. 12);
//! - [`tracker`]: several hands, one [`Estimator`](sinew_core::estimator::Estimator) each;
//! - [`intent`]: the pipeline frame → measurement → tracker → followed target;
//! - [`approach`]: a bounded approach to a hand followed again (after a
//!   hold or a confirmation), so the target never jumps;
//! - [`noise`]: an online estimate of the landmark noise, which widens the
//!   measurement covariance when the camera is noisier than configured.
//!
//! Depends only on `sinew-core` (the estimator and model traits); file
//! formats are in `sinew-io`.
#![warn(missing_docs)]
// `!(x > 0.0)` is how validation rejects NaN together with the bad range.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod approach;
pub mod camera;
pub mod frame;
pub mod intent;
pub mod noise;
pub mod tracker;

pub use approach::Approach;
pub use camera::{CameraConfig, CameraMount, Intrinsics, VisionSettings};
pub use frame::{Frame, Hand, LANDMARKS};
pub use intent::IntentPipeline;
pub use tracker::{HandMeasurement, Track, Tracker};
