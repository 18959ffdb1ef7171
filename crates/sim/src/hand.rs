//! The synthetic hand of a scenario: the true palm path and a
//! [`FrameSource`] that renders it through a noisy synthetic camera.

use crate::synth::{FrameFate, SyntheticCamera};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sinew_io::landmarks::Frame;
use sinew_io::ports::FrameSource;
use sinew_io::scenario::{Motion, PalmRotation, SecondHand};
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
    /// Palm orientation at the start (world ← palm).
    pub rotation: UnitQuaternion<f64>,
    /// The palm turning back and forth about a world axis (`None`: it
    /// keeps its start orientation).
    pub turn: Option<PalmRotation>,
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
            Motion::Path(w) => w.position(t),
        }
    }

    /// Palm orientation at time `t` (world ← palm): the start orientation
    /// (facing the camera's start pose, fingers up), turned by
    /// `amplitude·sin(2πt/period)` about the turn's world axis.
    pub fn orientation(&self, t: f64) -> UnitQuaternion<f64> {
        match &self.turn {
            None => self.rotation,
            Some(r) => {
                let angle = r.amplitude * (std::f64::consts::TAU * t / r.period).sin();
                UnitQuaternion::from_axis_angle(&r.axis, angle) * self.rotation
            }
        }
    }

    /// Palm pose (world ← palm) at time `t`.
    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.position(t)), self.orientation(t))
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
    /// Occlusion bursts `(start, length)` [s].
    occlusions: Vec<(f64, f64)>,
    /// Frames the scenario hid the hand in.
    occluded: usize,
    /// A second hand entering the view.
    second: Option<SecondHand>,
    /// Frames that showed the second hand.
    second_frames: usize,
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
            occlusions: Vec::new(),
            occluded: 0,
            second: None,
            second_frames: 0,
        }
    }

    /// Occlusion bursts `(start, length)` [s]: frames captured then show no
    /// hand (counted in [`FrameSource::scene_frames`] and as dropped).
    pub fn with_occlusions(mut self, occlusions: &[(f64, f64)]) -> Self {
        self.occlusions = occlusions.to_vec();
        self
    }

    /// A second hand in view during its interval, facing the camera like
    /// the first at the start, moving at its constant velocity.
    pub fn with_second_hand(mut self, second: Option<SecondHand>) -> Self {
        self.second = second;
        self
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
            let inside = |&(start, length): &(f64, f64)| t >= start && t < start + length;
            let cam_palm = world_from_camera.inverse() * self.path.pose(t);
            let (mut frame, fate) = if self.occlusions.iter().any(inside) {
                let (width, height) = (self.camera.intrinsics.width, self.camera.intrinsics.height);
                let frame = Frame {
                    t,
                    width,
                    height,
                    hands: Vec::new(),
                    q: Some(q.to_vec()),
                };
                (frame, FrameFate::Occluded)
            } else {
                self.camera.frame(t, &cam_palm, Some(q.to_vec()))
            };
            // (A frame the detector dropped has no hand at all.)
            if let Some(h) = self.second.filter(|h| inside(&(h.start, h.length))) {
                if fate != FrameFate::Dropped {
                    let palm = Isometry3::from_parts(
                        Translation3::from(h.position + h.velocity * (t - h.start)),
                        self.path.rotation,
                    );
                    let cam_second = world_from_camera.inverse() * palm;
                    if let Some(hand) = self.camera.extra_hand(&cam_second, h.right) {
                        frame.hands.push(hand);
                        self.second_frames += 1;
                    }
                }
            }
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
                    FrameFate::Occluded => {
                        self.dropped += 1;
                        self.occluded += 1;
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

    fn scene_frames(&self) -> Option<(usize, usize)> {
        Some((self.occluded, self.second_frames))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_io::scenario::Plane;
    use sinew_io::waypoints::Waypoints;

    fn path(motion: Motion, turn: Option<PalmRotation>) -> PalmPath {
        PalmPath {
            motion,
            origin: Vector3::zeros(),
            axis: Vector3::x(),
            rotation: UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1),
            turn,
        }
    }

    #[test]
    fn a_circle_in_a_tilted_plane_stays_in_it() {
        let (u, v) = (Vector3::y(), Vector3::new(0.5, 0.0, 0.75f64.sqrt()));
        let centre = Vector3::new(0.25, 0.0, 0.4);
        let p = path(
            Motion::Circle {
                plane: Plane::Axes(u, v),
                centre,
                radius: 0.08,
                speed: 0.15,
            },
            None,
        );
        let normal = u.cross(&v);
        let mut reach_x = 0.0_f64;
        for k in 0..100 {
            let d = p.position(0.05 * k as f64) - centre;
            assert!(d.dot(&normal).abs() < 1e-15);
            assert!((d.norm() - 0.08).abs() < 1e-15);
            reach_x = reach_x.max(d.x);
        }
        // Out of the yz-plane: towards the camera on +x.
        assert!(reach_x > 0.039, "{reach_x}");
    }

    #[test]
    fn a_waypoint_path_is_the_palm_path() {
        let pts = vec![
            Vector3::new(0.2, 0.0, 0.4),
            Vector3::new(0.2, 0.1, 0.4),
            Vector3::new(0.25, 0.1, 0.45),
        ];
        let w = Waypoints::new(pts.clone(), vec![0.0, 1.0, 2.5], false).unwrap();
        let p = path(Motion::Path(w), None);
        for (q, t) in pts.iter().zip([0.0, 1.0, 2.5]) {
            assert!((p.position(t) - q).norm() < 1e-15);
        }
        assert!(
            (p.position(9.0) - pts[2]).norm() < 1e-15,
            "holds at the end"
        );
    }

    #[test]
    fn a_turning_palm_turns_by_its_amplitude_about_its_axis() {
        let turn = PalmRotation {
            axis: nalgebra::Unit::new_normalize(Vector3::z()),
            amplitude: 0.6,
            period: 2.0,
        };
        let still = path(
            Motion::Path(Waypoints::new(vec![Vector3::zeros(); 2], vec![0.0, 1.0], false).unwrap()),
            None,
        );
        let p = PalmPath {
            turn: Some(turn),
            ..still.clone()
        };
        assert!(p.orientation(0.0).angle_to(&still.rotation) < 1e-15);
        assert!(p.orientation(1.0).angle_to(&still.rotation) < 1e-12);
        // A quarter period: the full amplitude, about the world z axis.
        let d = p.orientation(0.5) * still.rotation.inverse();
        assert!((d.angle() - 0.6).abs() < 1e-12);
        assert!((d.axis().unwrap().into_inner() - Vector3::z()).norm() < 1e-12);
        assert_eq!(still.orientation(0.5), still.rotation);
    }
}
