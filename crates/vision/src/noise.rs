//! Online estimate of the landmark noise [px] from the stream itself, so a
//! camera noisier than `[vision] pixel_noise` (bad light, motion blur, a
//! worse detector) widens the measurement covariance instead of making the
//! gate reject a good hand as an outlier.
//!
//! The estimate uses the palm's five landmarks (0, 5, 9, 13, 17), which
//! stay rigid while the fingers move: between two consecutive frames of one
//! hand, the palm's image points are related by a 2-D affine map up to
//! noise (a rigid palm under weak perspective; the change of perspective
//! between frames 1/30 s apart is far below a pixel). The residual of the
//! least-squares affine fit has 10 − 6 = 4 degrees of freedom and carries
//! the noise of both frames, so `SSR / 8` estimates σ². A depth jump (a
//! mis-measured hand size) is a scale, which the affine map absorbs: it
//! does not inflate the estimate. The figure reported is the median of the
//! last [`WINDOW`] frame pairs, corrected for the median of χ²₄/4.
//!
//! Fixed-size buffers only: no allocation per frame.

use crate::camera::PALM;
use crate::frame::Hand;
use nalgebra::{Matrix3, Vector3};

/// Frame pairs in the running median.
pub const WINDOW: usize = 32;
/// Fewest pairs before an estimate is given.
pub const MIN_PAIRS: usize = 8;
/// Median of χ²₄ divided by 4.
const CHI2_4_MEDIAN_OVER_4: f64 = 3.356_694 / 4.0;
/// Frames further apart than this [s] are not paired.
const MAX_GAP: f64 = 0.1;

/// Running landmark-noise estimate of one camera.
#[derive(Debug, Clone)]
pub struct PixelNoiseEstimator {
    prev: Option<(f64, [[f64; 2]; 5])>,
    ring: [f64; WINDOW],
    len: usize,
    next: usize,
    scratch: [f64; WINDOW],
}

impl Default for PixelNoiseEstimator {
    fn default() -> Self {
        PixelNoiseEstimator {
            prev: None,
            ring: [0.0; WINDOW],
            len: 0,
            next: 0,
            scratch: [0.0; WINDOW],
        }
    }
}

impl PixelNoiseEstimator {
    /// Feed a frame captured at `t` [s]: `hand` its only hand (`None` when the
    /// frame has none or several: the pairing is broken). `width`, `height`:
    /// image size [px].
    pub fn push(&mut self, t: f64, hand: Option<&Hand>, width: u32, height: u32) {
        let Some(hand) = hand else {
            self.prev = None;
            return;
        };
        let mut pts = [[0.0; 2]; 5];
        for (p, &i) in pts.iter_mut().zip(&PALM) {
            let [x, y, _] = hand.landmarks[i];
            *p = [x * width as f64, y * height as f64];
        }
        if !pts.iter().flatten().all(|v| v.is_finite()) || !t.is_finite() {
            self.prev = None;
            return;
        }
        if let Some((t0, prev)) = self.prev {
            let dt = t - t0;
            if dt > 0.0 && dt <= MAX_GAP {
                if let Some(ssr) = affine_residual(&prev, &pts) {
                    self.ring[self.next] = ssr / 8.0;
                    self.next = (self.next + 1) % WINDOW;
                    self.len = (self.len + 1).min(WINDOW);
                }
            }
        }
        self.prev = Some((t, pts));
    }

    /// The landmark noise standard deviation [px], once [`MIN_PAIRS`] frame
    /// pairs were seen.
    pub fn sigma(&mut self) -> Option<f64> {
        if self.len < MIN_PAIRS {
            return None;
        }
        let s = &mut self.scratch[..self.len];
        s.copy_from_slice(&self.ring[..self.len]);
        s.sort_unstable_by(f64::total_cmp);
        let mid = self.len / 2;
        let median = if self.len % 2 == 1 {
            s[mid]
        } else {
            0.5 * (s[mid - 1] + s[mid])
        };
        let v = (median / CHI2_4_MEDIAN_OVER_4).sqrt();
        v.is_finite().then_some(v)
    }

    /// Forget everything.
    pub fn reset(&mut self) {
        *self = PixelNoiseEstimator::default();
    }
}

/// Sum of squared residuals [px²] of the least-squares affine map `a → b`
/// of five image points; `None` for a degenerate (collinear) `a`.
fn affine_residual(a: &[[f64; 2]; 5], b: &[[f64; 2]; 5]) -> Option<f64> {
    let mean = |p: &[[f64; 2]; 5], k: usize| p.iter().map(|q| q[k]).sum::<f64>() / 5.0;
    let (ax, ay) = (mean(a, 0), mean(a, 1));
    let mut m = Matrix3::zeros();
    let (mut rx, mut ry) = (Vector3::zeros(), Vector3::zeros());
    for (p, q) in a.iter().zip(b) {
        let u = Vector3::new(p[0] - ax, p[1] - ay, 1.0);
        m += u * u.transpose();
        rx += u * q[0];
        ry += u * q[1];
    }
    let inv = m.try_inverse()?;
    let (cx, cy) = (inv * rx, inv * ry);
    let mut ssr = 0.0;
    for (p, q) in a.iter().zip(b) {
        let u = Vector3::new(p[0] - ax, p[1] - ay, 1.0);
        ssr += (u.dot(&cx) - q[0]).powi(2) + (u.dot(&cy) - q[1]).powi(2);
    }
    ssr.is_finite().then_some(ssr)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::LANDMARKS;

    /// A moving, turning, breathing palm with noise σ: the estimate finds σ.
    #[test]
    fn the_estimate_finds_the_landmark_noise() {
        // Deterministic pseudo-normal noise (sum of uniforms, variance 1).
        let mut state = 12345u64;
        let mut gauss = || {
            let mut s = 0.0;
            for _ in 0..12 {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                s += (state >> 11) as f64 / (1u64 << 53) as f64;
            }
            s - 6.0
        };
        let palm = [
            [0.0, 0.0],
            [40.0, 90.0],
            [13.0, 95.0],
            [-13.0, 92.0],
            [-40.0, 85.0],
        ];
        for sigma in [0.5, 2.0, 20.0] {
            let mut est = PixelNoiseEstimator::default();
            for k in 0..200 {
                let t = k as f64 / 30.0;
                let (angle, scale) = (0.3 * t, 1.5 + 0.2 * (3.0 * t).sin());
                let (c, s) = (angle.cos(), angle.sin());
                let mut hand = Hand {
                    right: true,
                    score: 0.9,
                    landmarks: [[0.0; 3]; LANDMARKS],
                    world_landmarks: None,
                };
                for (&i, p) in PALM.iter().zip(&palm) {
                    let x = 900.0 + 50.0 * t + scale * (c * p[0] - s * p[1]) + sigma * gauss();
                    let y = 500.0 + scale * (s * p[0] + c * p[1]) + sigma * gauss();
                    hand.landmarks[i] = [x / 1920.0, y / 1080.0, 0.0];
                }
                est.push(t, Some(&hand), 1920, 1080);
            }
            let got = est.sigma().unwrap();
            assert!(
                (got / sigma - 1.0).abs() < 0.3,
                "σ = {sigma}: estimated {got}"
            );
        }
    }

    #[test]
    fn no_estimate_before_enough_pairs_and_gaps_break_pairs() {
        let mut est = PixelNoiseEstimator::default();
        let mut hand = Hand {
            right: true,
            score: 0.9,
            landmarks: [[0.5, 0.5, 0.0]; LANDMARKS],
            world_landmarks: None,
        };
        for (k, &i) in PALM.iter().enumerate() {
            hand.landmarks[i] = [0.4 + 0.01 * k as f64, 0.5 + 0.013 * (k * k) as f64, 0.0];
        }
        for k in 0..20 {
            // One second apart: never paired.
            est.push(k as f64, Some(&hand), 1920, 1080);
        }
        assert_eq!(est.sigma(), None);
        // A frame without a single hand breaks the pairing too.
        for k in 0..20 {
            let t = k as f64 / 30.0;
            est.push(t, Some(&hand), 1920, 1080);
            est.push(t + 0.01, None, 1920, 1080);
        }
        assert_eq!(est.sigma(), None);
        for k in 0..20 {
            est.push(1.0 + k as f64 / 30.0, Some(&hand), 1920, 1080);
        }
        // Noise-free and consecutive: an estimate of (nearly) zero.
        assert!(est.sigma().unwrap() < 1e-6);
    }
}
