//! Bounded approach to a hand that is followed again.
//!
//! When the robot starts following a hand (a new track confirmed, or a
//! followed hand measured again after a hold), the hand is usually not
//! where the tip is: it moved while the camera stalled, or while the track
//! was being confirmed. Handing the planner the hand's forecast at once
//! makes it close that gap as fast as the robot's limits allow, a jump in
//! the command (a 17 cm gap closed in 0.2 s, 0.85 m/s, after a 2 s camera
//! stall). [`Approach`] instead offsets the forecast by the gap at the
//! moment following began, and shrinks that offset at `acquire_speed`: the
//! target moves with the hand plus at most `acquire_speed` toward it, and
//! after `gap / acquire_speed` seconds it is the hand's forecast itself.

use nalgebra::Vector3;

/// State of the bounded approach; allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// Speed at which the gap closes [m/s].
    speed: f64,
    /// Whether the next followed step starts an approach (after a hold, or
    /// at the start).
    armed: bool,
    /// The remaining gap, target forecast − reference, at this step [m].
    gap: Vector3<f64>,
}

impl Approach {
    /// An approach that closes gaps at `speed` [m/s] (`> 0`; a non-positive
    /// or non-finite speed closes every gap at once).
    pub fn new(speed: f64) -> Self {
        Approach {
            speed,
            armed: true,
            gap: Vector3::zeros(),
        }
    }

    /// Whether a gap is still being closed.
    pub fn active(&self) -> bool {
        self.gap != Vector3::zeros()
    }

    /// Forget any approach; the next followed step starts a new one.
    pub fn reset(&mut self) {
        self.armed = true;
        self.gap = Vector3::zeros();
    }

    /// Shape one step's window targets (node `i` at `i·dt` s from now,
    /// planner frame [m]) in place and return whether the robot is
    /// approaching (the gap is not closed at node 0).
    ///
    /// `following`: a hand is followed and measured (not holding); `tip`:
    /// the tip now, in the targets' frame. While not following, the
    /// targets are left alone and the next followed step starts an
    /// approach from wherever the tip is then.
    pub fn shape(
        &mut self,
        following: bool,
        tip: &Vector3<f64>,
        targets: &mut [Vector3<f64>],
        dt: f64,
    ) -> bool {
        if !following {
            self.reset();
            return false;
        }
        let Some(first) = targets.first() else {
            return false;
        };
        if self.armed {
            self.armed = false;
            let g = first - tip;
            self.gap = if g.iter().all(|v| v.is_finite()) && g.norm() > CLOSED {
                g
            } else {
                Vector3::zeros()
            };
        }
        if !self.active() {
            return false;
        }
        // (`shrink` closes every gap at once for a non-positive or
        // non-finite speed.)
        for (i, tg) in targets.iter_mut().enumerate() {
            *tg -= shrink(&self.gap, self.speed, i as f64 * dt);
        }
        self.gap = if dt > 0.0 {
            shrink(&self.gap, self.speed, dt)
        } else {
            Vector3::zeros()
        };
        true
    }
}

/// The last part of an approach slows down with this time constant [s], so
/// the target's speed relative to the hand goes to zero smoothly (a robot
/// lags a target that stops approaching abruptly).
pub const TAIL: f64 = 0.05;
/// A gap shorter than this is closed [m].
pub const CLOSED: f64 = 1e-3;

/// The gap `g` after `tau` seconds of closing at `speed`: at `speed` while
/// longer than `speed·TAIL`, then decaying with time constant [`TAIL`];
/// zero once shorter than [`CLOSED`].
fn shrink(g: &Vector3<f64>, speed: f64, tau: f64) -> Vector3<f64> {
    let n = g.norm();
    if !(n > CLOSED) || !(speed > 0.0) || !speed.is_finite() {
        return Vector3::zeros();
    }
    let knee = speed * TAIL;
    let linear_time = (n - knee).max(0.0) / speed;
    let left = if tau <= linear_time {
        n - speed * tau
    } else {
        n.min(knee) * (-(tau - linear_time) / TAIL).exp()
    };
    if left < CLOSED {
        Vector3::zeros()
    } else {
        g * (left / n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gap_closes_at_the_speed_and_then_the_targets_are_the_forecast() {
        let dt = 0.1;
        let mut a = Approach::new(0.5);
        let tip = Vector3::zeros();
        // The hand is 0.2 m away and still: 0.35 s at 0.5 m/s to the last
        // 2.5 cm (0.5 m/s · TAIL), then 0.16 s of slowing down to 1 mm.
        let hand = Vector3::new(0.2, 0.0, 0.0);
        let mut ref_prev: Option<Vector3<f64>> = None;
        let mut approaching_steps = 0;
        for k in 0..10 {
            let mut tg = [hand; 4];
            let approaching = a.shape(true, &tip, &mut tg, dt);
            approaching_steps += approaching as usize;
            // Node 0 moves at most speed·dt per step, and nodes ahead at
            // most speed·dt per node.
            if let Some(p) = ref_prev {
                assert!((tg[0] - p).norm() <= 0.5 * dt + 1e-12, "step {k}");
            }
            for w in tg.windows(2) {
                assert!((w[1] - w[0]).norm() <= 0.5 * dt + 1e-12);
            }
            ref_prev = Some(tg[0]);
            if k == 0 {
                assert_eq!(tg[0], tip, "the approach starts at the tip");
            }
            if k >= 6 {
                assert_eq!(tg, [hand; 4], "step {k}: gap closed");
            }
        }
        assert_eq!(approaching_steps, 6);
    }

    #[test]
    fn a_moving_hand_is_followed_with_its_motion_during_the_approach() {
        let (dt, v) = (0.05, Vector3::new(0.0, 0.3, 0.0));
        let mut a = Approach::new(0.3);
        let start = Vector3::new(0.1, 0.0, 0.0);
        let tip = Vector3::zeros();
        let mut prev = None;
        for k in 0..20 {
            let hand = start + v * (k as f64 * dt);
            let mut tg = [hand, hand + v * dt];
            a.shape(true, &tip, &mut tg, dt);
            if let Some(p) = prev {
                // The reference moves with the hand (0.3 m/s) plus at most
                // 0.3 m/s toward it.
                let step: Vector3<f64> = tg[0] - p;
                assert!(step.norm() <= (0.3 + 0.3) * dt + 1e-12, "step {k}");
            }
            prev = Some(tg[0]);
            // 0.28 s at 0.3 m/s, then 0.14 s of slowing down.
            if k as f64 * dt >= 0.45 {
                assert!((tg[0] - hand).norm() < 1e-12, "step {k}: caught up");
            }
        }
    }

    #[test]
    fn a_hold_rearms_the_approach() {
        let mut a = Approach::new(1.0);
        let tip = Vector3::zeros();
        let mut tg = [Vector3::new(0.002, 0.0, 0.0); 2];
        assert!(a.shape(true, &tip, &mut tg, 0.1));
        let mut tg = [Vector3::new(0.002, 0.0, 0.0); 2];
        assert!(!a.shape(true, &tip, &mut tg, 0.1), "closed within a step");
        // Hold: targets untouched.
        let mut tg = [Vector3::new(0.5, 0.0, 0.0); 2];
        assert!(!a.shape(false, &tip, &mut tg, 0.1));
        assert_eq!(tg[0], Vector3::new(0.5, 0.0, 0.0));
        // Followed again: a new approach from the tip.
        let mut tg = [Vector3::new(0.5, 0.0, 0.0); 2];
        assert!(a.shape(true, &tip, &mut tg, 0.1));
        assert_eq!(tg[0], tip);
        assert!((tg[1] - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12);
    }
}
