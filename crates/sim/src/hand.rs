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
    /// Frames on their way: arrival time, frame, its fate, whether it
    /// shows the second hand.
    queue: VecDeque<(f64, Frame, FrameFate, bool)>,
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

    /// Occlusion bursts `(start, length)` [s]: frames captured then do not
    /// show the followed (first) hand; a second hand in view stays in them
    /// (counted in [`FrameSource::scene_frames`], and as dropped when no
    /// hand is left in the frame).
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
            let (mut frame, mut fate) = self.camera.frame(t, &cam_palm, Some(q.to_vec()));
            if self.occlusions.iter().any(inside) {
                // (Rendered and then hidden: the camera's noise stream runs
                // on, so the frames after a burst are those without it.)
                frame.hands.clear();
                fate = FrameFate::Occluded;
            }
            // The second hand is in a frame the detector processed: not in
            // one it dropped (or whose first hand was behind the camera),
            // but in an occluded one (the burst hides the first hand only;
            // a frame the detector dropped during a burst counts as
            // occluded and shows the second hand).
            let mut second = false;
            if let Some(h) = self.second.filter(|h| inside(&(h.start, h.length))) {
                if fate != FrameFate::Dropped {
                    let palm = Isometry3::from_parts(
                        Translation3::from(h.position + h.velocity * (t - h.start)),
                        self.path.rotation,
                    );
                    let cam_second = world_from_camera.inverse() * palm;
                    if let Some(hand) = self.camera.extra_hand(&cam_second, h.right) {
                        frame.hands.push(hand);
                        second = true;
                    }
                }
            }
            self.queue
                .push_back((t + self.latency, frame, fate, second));
        }
        // (Counted as frames arrive, as a recording of the run sees them.)
        while self
            .queue
            .front()
            .is_some_and(|(arrival, _, _, _)| *arrival <= t + 1e-9)
        {
            if let Some((_, f, fate, second)) = self.queue.pop_front() {
                self.second_frames += second as usize;
                // (A frame without a detection is dropped, as a recording
                // sees it: one that shows only the second hand is not.)
                self.dropped += f.hands.is_empty() as usize;
                match fate {
                    FrameFate::Dropped | FrameFate::Detected => {}
                    FrameFate::Outlier => self.outliers += 1,
                    FrameFate::OutOfView { centre_outside } => {
                        self.out_of_view += 1;
                        self.centre_outside += centre_outside as usize;
                    }
                    FrameFate::Occluded => self.occluded += 1,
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

    /// A second hand and an occlusion burst change nothing else: the first
    /// hand's landmarks are the same frame for frame with or without the
    /// second hand (its noise has its own stream), the second hand is in
    /// the frames of its interval (also in the occluded ones), and the
    /// burst's frames lack only the first hand.
    #[test]
    fn a_second_hand_and_a_burst_leave_the_first_hands_frames_alone() {
        use crate::synth::SyntheticCamera;
        use sinew_io::scenario::{NoiseModel, ScenarioCamera};
        // The paper example's camera and circle-yz's world pose.
        let cfg = sinew_io::Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../examples/paper.toml"
        )))
        .unwrap();
        let intr = cfg.camera.unwrap().intrinsics;
        let sc = cfg
            .scenarios
            .iter()
            .find(|s| s.name == "circle-yz")
            .unwrap();
        let ScenarioCamera::World(camera) = sc.camera else {
            panic!("circle-yz has a world camera")
        };
        let centre = Vector3::new(0.25, 0.0, 0.4);
        let palm = PalmPath {
            motion: Motion::Path(Waypoints::new(vec![centre; 2], vec![0.0, 1.0], false).unwrap()),
            origin: Vector3::zeros(),
            axis: camera.rotation * Vector3::z(),
            rotation: camera.rotation
                * UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
            turn: None,
        };
        let noise = NoiseModel {
            drop_probability: 0.0,
            ..NoiseModel::default()
        };
        let hand = |second: Option<SecondHand>, bursts: &[(f64, f64)]| {
            let cam = SyntheticCamera::new(intr.clone(), noise, 0.08, 7);
            let mut h = SyntheticHand::new(palm.clone(), cam, 0.0)
                .with_second_hand(second)
                .with_occlusions(bursts);
            let mut frames = Vec::new();
            for k in 0..30 {
                h.poll(k as f64 / 30.0, &camera, &[0.0; 6], &mut frames);
            }
            (frames, h.scene_frames().unwrap())
        };
        let second = SecondHand {
            start: 0.3,
            length: 0.4,
            position: centre + Vector3::new(0.0, 0.12, -0.1),
            velocity: Vector3::zeros(),
            right: true,
        };
        let (alone, _) = hand(None, &[]);
        let (with, (_, seen)) = hand(Some(second), &[]);
        let (hidden, (occluded, seen_hidden)) = hand(Some(second), &[(0.5, 0.1)]);
        assert_eq!(seen, 12);
        assert_eq!((occluded, seen_hidden), (3, 12));
        for (k, ((a, b), c)) in alone.iter().zip(&with).zip(&hidden).enumerate() {
            let t = k as f64 / 30.0;
            let in_second = (0.3..0.7).contains(&(t + 1e-9));
            let in_burst = (0.5..0.6).contains(&(t + 1e-9));
            assert_eq!(
                b.hands.len(),
                a.hands.len() + in_second as usize,
                "frame {k}"
            );
            if !a.hands.is_empty() {
                assert_eq!(a.hands[0].landmarks, b.hands[0].landmarks, "frame {k}");
            }
            if in_burst {
                assert_eq!(c.hands.len(), 1, "frame {k}: only the second hand");
                assert_eq!(c.hands[0].landmarks, b.hands[1].landmarks, "frame {k}");
            } else {
                assert_eq!(c.hands, b.hands, "frame {k}");
            }
        }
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
