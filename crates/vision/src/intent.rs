//! The intent pipeline: landmark frames → palm measurement in the world
//! frame → multi-hand tracker (one EKF per hand) → the followed target.

use crate::camera::{camera_pose, palm_from_landmarks, to_world, CameraConfig, VisionSettings};
use crate::frame::Frame;
use crate::noise::PixelNoiseEstimator;
use crate::tracker::{HandMeasurement, Tracker};
use nalgebra::Vector3;
use sinew_core::estimator::{EkfSettings, Estimator, PoseEkf, TargetState, UpdateOutcome};
use sinew_core::KinematicModel;

/// Frames after which a stream without a landmark-noise estimate is
/// followed with the configured `pixel_noise` (one second at 30 Hz).
pub const MAX_CALIBRATION_FRAMES: usize = 30;

/// What one frame gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameResult {
    /// Time [s].
    pub t: f64,
    /// Raw measured position of the followed hand this frame (before one is
    /// confirmed: of the hand being confirmed) [m, world].
    pub raw: Option<Vector3<f64>>,
    /// Whether that measurement was rejected by the gate.
    pub rejected: bool,
    /// Filtered state of the followed hand after this frame.
    pub filtered: Option<TargetState>,
}

/// Counters over a stream.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IntentCounts {
    /// Frames processed.
    pub frames: usize,
    /// Frames without any hand.
    pub empty_frames: usize,
    /// Measurements rejected by a gate.
    pub rejected: usize,
    /// Accepted measurements a later one showed to be outliers, taken back
    /// by the filter ([`sinew_core::estimator::PoseEkf::retractions`]).
    pub retracted: usize,
    /// Hands that gave no measurement (zero width, degenerate palm, camera pose unknown).
    pub unusable_hands: usize,
    /// Hands measured with a depth standard deviation above `[vision]
    /// max_depth_std` or `max_relative_depth_std` (heavy landmark noise,
    /// or too far), not followed.
    pub uncertain_hands: usize,
    /// Hands measured before the landmark noise was estimated (the first
    /// [`crate::noise::MIN_PAIRS`] frame pairs of a stream), with the
    /// configured `pixel_noise`; nothing is followed until then.
    pub calibrating_hands: usize,
}

/// Landmarks → filtered target, for one camera, with one estimator `E` per
/// hand (the paper's EKF, [`PoseEkf`], by default).
pub struct IntentPipeline<E: Estimator + Clone = PoseEkf> {
    camera: CameraConfig,
    vision: VisionSettings,
    /// The multi-hand tracker.
    pub tracker: Tracker<E>,
    /// Counters.
    pub counts: IntentCounts,
    hands: Vec<HandMeasurement>,
    raw: Vec<Vector3<f64>>,
    outcomes: Vec<(u32, UpdateOutcome)>,
    noise: PixelNoiseEstimator,
    /// The landmark noise has been estimated (or could not be, see
    /// [`MAX_CALIBRATION_FRAMES`]).
    calibrated: bool,
    /// The latest frame with measured hands had none certain enough.
    uncertain: bool,
}

impl IntentPipeline<PoseEkf> {
    /// A pipeline with the paper's EKF ([`PoseEkf`] with `estimator`
    /// settings; tracks dropped after `estimator.reinit_after`).
    pub fn new(camera: CameraConfig, vision: VisionSettings, estimator: EkfSettings) -> Self {
        Self::with_estimator(
            camera,
            vision,
            PoseEkf::new(estimator),
            estimator.reinit_after,
        )
    }
}

impl<E: Estimator + Clone> IntentPipeline<E> {
    /// A pipeline whose tracks each run a clone of `prototype`; a track not
    /// seen for `track_timeout` seconds is dropped.
    pub fn with_estimator(
        camera: CameraConfig,
        vision: VisionSettings,
        prototype: E,
        track_timeout: f64,
    ) -> Self {
        IntentPipeline {
            camera,
            vision,
            tracker: Tracker::new(prototype, track_timeout, 4),
            counts: IntentCounts::default(),
            hands: Vec::with_capacity(4),
            raw: Vec::with_capacity(4),
            outcomes: Vec::with_capacity(4),
            noise: PixelNoiseEstimator::default(),
            calibrated: false,
            uncertain: false,
        }
    }

    /// The hand to follow: the tracker's followed track
    /// ([`Tracker::followed`]), once the landmark noise is estimated and
    /// unless the latest measured hands were all too uncertain
    /// ([`VisionSettings::max_depth_std`]); `None`: hold.
    pub fn followed(&self) -> Option<&crate::tracker::Track<E>> {
        if !self.calibrated || self.uncertain {
            return None;
        }
        self.tracker.followed()
    }

    /// The camera.
    pub fn camera(&self) -> &CameraConfig {
        &self.camera
    }

    /// The palm measurement and forecast settings (as configured).
    pub fn vision(&self) -> &VisionSettings {
        &self.vision
    }

    /// The landmark noise the measurement covariance uses now [px]: the
    /// configured `pixel_noise`, or the online estimate from the stream
    /// (see [`crate::noise`]) when that is larger.
    pub fn effective_pixel_noise(&mut self) -> f64 {
        let est = self.noise.sigma().unwrap_or(0.0);
        self.vision.pixel_noise.max(est)
    }

    /// Process a frame as it is captured ([`process_at`](Self::process_at)
    /// with `now = frame.t`: no latency).
    pub fn process<M: KinematicModel>(
        &mut self,
        frame: &Frame,
        robot: &M,
        q: &[f64],
    ) -> FrameResult {
        self.process_at(frame, frame.t, robot, q)
    }

    /// Process a frame captured at `frame.t` that arrived at `now` [s]. `q`
    /// is the robot configuration at the frame's time (used for a
    /// tip-mounted camera; a frame's own `q` takes precedence).
    pub fn process_at<M: KinematicModel>(
        &mut self,
        frame: &Frame,
        now: f64,
        robot: &M,
        q: &[f64],
    ) -> FrameResult {
        self.counts.frames += 1;
        if frame.hands.is_empty() {
            self.counts.empty_frames += 1;
        }
        let q = frame
            .q
            .as_deref()
            .filter(|fq| fq.len() == robot.dof())
            .unwrap_or(q);
        let pose = camera_pose(&self.camera, robot, q);
        let single = match frame.hands.as_slice() {
            [h] => Some(h),
            _ => None,
        };
        self.noise.push(
            frame.t,
            single,
            self.camera.intrinsics.width,
            self.camera.intrinsics.height,
        );
        // Until the landmark noise is known, no hand is followed (see
        // `followed`): whether its measurement is certain enough cannot be
        // told yet.
        // (A stream that never shows one hand alone cannot be calibrated:
        // after `MAX_CALIBRATION_FRAMES` the configured noise is used.)
        // (One median of the noise buffer per frame.)
        let sigma = self.noise.sigma();
        let calibrated = sigma.is_some() || self.counts.frames > MAX_CALIBRATION_FRAMES;
        let vision = VisionSettings {
            pixel_noise: self.vision.pixel_noise.max(sigma.unwrap_or(0.0)),
            ..self.vision
        };
        self.hands.clear();
        self.raw.clear();
        let mut uncertain = 0;
        for h in &frame.hands {
            match (
                pose,
                palm_from_landmarks(h, &self.camera.intrinsics, &vision),
            ) {
                (Some(_), Ok(obs)) if calibrated && !obs.certain_enough(&self.vision) => {
                    self.counts.uncertain_hands += 1;
                    uncertain += 1;
                }
                (Some(world_from_camera), Ok(obs)) => {
                    self.counts.calibrating_hands += !calibrated as usize;
                    let m = to_world(&obs, &world_from_camera, frame.t);
                    self.raw.push(m.position);
                    self.hands.push(HandMeasurement {
                        measurement: m,
                        right: h.right,
                        score: h.score,
                    });
                }
                _ => self.counts.unusable_hands += 1,
            }
        }
        self.calibrated = calibrated;
        // A frame whose every measured hand was too uncertain stops the
        // following until a certain one arrives.
        if uncertain > 0 || !self.hands.is_empty() {
            self.uncertain = self.hands.is_empty();
        }
        self.tracker
            .frame_at(frame.t, now, &self.hands, &mut self.outcomes);
        self.counts.retracted = usize::try_from(self.tracker.retractions).unwrap_or(usize::MAX);
        self.counts.rejected += self
            .outcomes
            .iter()
            .filter(|(_, o)| matches!(o, UpdateOutcome::Rejected { .. }))
            .count();
        let followed = self.followed();
        let (mut raw, mut rejected) = (None, false);
        // (The raw measurement of the hand being confirmed, too.)
        if let Some(tr) = self.tracker.leading() {
            if let Some(k) = self.outcomes.iter().position(|(id, _)| *id == tr.id) {
                raw = self.raw.get(k).copied();
                rejected = matches!(self.outcomes[k].1, UpdateOutcome::Rejected { .. });
            }
        }
        FrameResult {
            t: frame.t,
            raw,
            rejected,
            filtered: followed.and_then(|tr| tr.filter.state().copied()),
        }
    }
}
