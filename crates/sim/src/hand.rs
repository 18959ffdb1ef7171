//! The synthetic hand of a scenario: the true palm path and a
//! [`FrameSource`] that renders it through a noisy synthetic camera.

use crate::synth::{FrameFate, SyntheticCamera};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sinew_io::landmarks::Frame;
use sinew_io::ports::FrameSource;
use sinew_io::scenario::Motion;
use std::collections::VecDeque;

/// A scenario's true palm motion.
#[derive(Debug, Clone)]
pub struct PalmPath {
    /// The motion (from the scenario).
    pub motion: Motion,
    /// Origin of a depth stroke (the camera centre at the start) [m, world].
    pub origin: Vector3<f64>,
    /// The camera's viewing axis at the start [world].
    pub axis: Vector3<f64>,
    /// Palm orientation (world ← palm).
    pub rotation: UnitQuaternion<f64>,
}

impl PalmPath {
    /// Palm centre at time `t` [m, world].
    pub fn position(&self, t: f64) -> Vector3<f64> {
        match &self.motion {
            Motion::Depth {
                distance,
                amplitude,
                period,
                ..
            } => {
                self.origin
                    + self.axis
                        * (distance + amplitude * (std::f64::consts::TAU * t / period).sin())
            }
            Motion::Circle {
                plane,
                centre,
                radius,
                speed,
            } => {
                let (u, v) = plane.axes();
                let a = speed / radius * t;
                centre + (u * a.cos() + v * a.sin()) * *radius
            }
            Motion::Figure8 {
                plane,
                centre,
                size,
                speed,
            } => {
                let (u, v) = plane.axes();
                let w = speed / (size * std::f64::consts::SQRT_2);
                centre + (u * (w * t).sin() + v * (0.5 * (2.0 * w * t).sin())) * *size
            }
        }
    }

    /// Palm pose (world ← palm): facing the camera's start pose, fingers up.
    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.position(t)), self.rotation)
    }
}

/// Synthetic landmark frames of a palm path, with noise and latency.
pub struct SyntheticHand {
    path: PalmPath,
    camera: SyntheticCamera,
    latency: f64,
    queue: VecDeque<(f64, Frame, FrameFate)>,
    stall: Option<(f64, f64)>,
    dropped: usize,
    /// Frames with the hand out of view (not detected).
    out_of_view: usize,
    /// Of those, frames with the palm centre outside the image.
    centre_outside: usize,
    /// Frames that carried an injected outlier.
    pub outliers: usize,
}

impl SyntheticHand {
    /// Frames of `path` seen by `camera`, arriving `latency` [s] late.
    pub fn new(path: PalmPath, camera: SyntheticCamera, latency: f64) -> Self {
        SyntheticHand {
            path,
            camera,
            latency,
            queue: VecDeque::new(),
            stall: None,
            dropped: 0,
            outliers: 0,
            out_of_view: 0,
            centre_outside: 0,
        }
    }

    /// A stalled camera: no frame is captured from `start` for `length`
    /// [s] (frames already on their way still arrive).
    pub fn with_stall(mut self, stall: Option<(f64, f64)>) -> Self {
        self.stall = stall;
        self
    }

    /// The true palm path.
    pub fn path(&self) -> &PalmPath {
        &self.path
    }
}

impl FrameSource for SyntheticHand {
    fn poll(
        &mut self,
        t: f64,
        world_from_camera: &Isometry3<f64>,
        q: &[f64],
        out: &mut Vec<Frame>,
    ) {
        let stalled = self
            .stall
            .is_some_and(|(start, length)| t >= start && t < start + length);
        if !stalled {
            let cam_palm = world_from_camera.inverse() * self.path.pose(t);
            let (frame, fate) = self.camera.frame(t, &cam_palm, Some(q.to_vec()));
            self.queue.push_back((t + self.latency, frame, fate));
        }
        // (Counted as frames arrive, as a recording of the run sees them.)
        while self
            .queue
            .front()
            .is_some_and(|(arrival, _, _)| *arrival <= t + 1e-9)
        {
            if let Some((_, f, fate)) = self.queue.pop_front() {
                match fate {
                    FrameFate::Dropped => self.dropped += 1,
                    FrameFate::Outlier => self.outliers += 1,
                    FrameFate::OutOfView { centre_outside } => {
                        // (A frame without a detection, as a recording sees it.)
                        self.dropped += 1;
                        self.out_of_view += 1;
                        self.centre_outside += centre_outside as usize;
                    }
                    FrameFate::Detected => {}
                }
                out.push(f);
            }
        }
    }

    fn dropped(&self) -> usize {
        self.dropped
    }

    fn out_of_view(&self) -> Option<(usize, usize)> {
        Some((self.out_of_view, self.centre_outside))
    }
}
