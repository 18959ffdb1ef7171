//! Synthetic hands: MediaPipe-style landmark frames rendered from a known
//! palm pose through a camera, with a seeded, configurable noise model.
//! Used by the tests and by the closed-loop simulation.

use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sinew_io::scenario::NoiseModel;
use sinew_vision::camera::{Intrinsics, PALM};
use sinew_vision::frame::{Frame, Hand, LANDMARKS};

/// A right hand in its palm frame [m] (x towards the index knuckle, y towards
/// the fingers), scaled so the index–little knuckle distance is `width` and
/// shifted so the palm centre (mean of 0, 5, 9, 13, 17) is the origin.
pub fn hand_model(width: f64) -> [Vector3<f64>; LANDMARKS] {
    let raw: [[f64; 2]; LANDMARKS] = [
        [0.0, 0.0],
        [0.025, 0.02],
        [0.045, 0.035],
        [0.06, 0.05],
        [0.07, 0.065],
        [0.04, 0.09],
        [0.042, 0.125],
        [0.043, 0.15],
        [0.044, 0.17],
        [0.0133, 0.095],
        [0.014, 0.135],
        [0.014, 0.163],
        [0.014, 0.185],
        [-0.0133, 0.092],
        [-0.014, 0.13],
        [-0.015, 0.155],
        [-0.016, 0.175],
        [-0.04, 0.085],
        [-0.042, 0.115],
        [-0.044, 0.135],
        [-0.046, 0.15],
    ];
    let mut pts = raw.map(|[x, y]| Vector3::new(x, y, 0.0));
    let scale = width / (pts[5] - pts[17]).norm();
    let centre = PALM.iter().map(|&i| pts[i]).sum::<Vector3<f64>>() / PALM.len() as f64;
    for p in pts.iter_mut() {
        *p = (*p - centre) * scale;
    }
    pts
}

/// Render a hand at pose camera ← palm: image landmarks as MediaPipe gives
/// them (x, y normalized by the image size; z relative to the wrist, scaled
/// like x). `None` when any point is behind the camera.
pub fn render(
    intr: &Intrinsics,
    camera_from_palm: &Isometry3<f64>,
    width: f64,
) -> Option<[[f64; 3]; LANDMARKS]> {
    render_hand(intr, camera_from_palm, width, true)
}

/// [`render`] for a right hand (`right`) or a left one (the right hand's
/// model mirrored across the palm's y axis).
pub fn render_hand(
    intr: &Intrinsics,
    camera_from_palm: &Isometry3<f64>,
    width: f64,
    right: bool,
) -> Option<[[f64; 3]; LANDMARKS]> {
    let mut model = hand_model(width);
    if !right {
        model.iter_mut().for_each(|p| p.x = -p.x);
    }
    let pts = model.map(|p| camera_from_palm.transform_point(&p.into()).coords);
    let z0 = pts[0].z;
    let mut out = [[0.0; 3]; LANDMARKS];
    for (o, p) in out.iter_mut().zip(&pts) {
        let (u, v) = intr.project(p)?;
        *o = [
            u / intr.width as f64,
            v / intr.height as f64,
            (p.z - z0) / z0 * intr.fx / intr.width as f64,
        ];
    }
    Some(out)
}

/// What the noise did to one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFate {
    /// Normal noisy detection.
    Detected,
    /// Dropped (no hand in the frame).
    Dropped,
    /// An outlier was injected.
    Outlier,
    /// The hand was not in view (see [`visible`]): no detection.
    OutOfView {
        /// The palm centre itself was outside the image.
        centre_outside: bool,
    },
    /// The scenario hid the hand (an occlusion burst): no detection.
    Occluded,
}

/// Fewest pixels between the index and little-finger knuckles for a
/// detection (MediaPipe's palm detector misses smaller hands).
pub const MIN_HAND_WIDTH_PX: f64 = 15.0;
/// Largest angle between the palm's normal and the line of sight for a
/// detection [rad] (75°: a palm seen edge-on is not detected).
pub const MAX_PALM_OBLIQUITY: f64 = 75.0 * std::f64::consts::PI / 180.0;
/// Nearest palm depth for a detection [m] (closer, the hand fills the image).
pub const MIN_PALM_DEPTH: f64 = 0.08;

/// The synthetic camera's detection model: whether a hand at
/// `camera_from_palm` whose landmarks render to `lm` (normalized image
/// coordinates) is detected. `Err(centre_outside)` when not: the palm centre
/// is outside the image, or more than one of the five palm landmarks is (the
/// palm detector needs most of the palm; fingers may be cut off),
/// the hand is smaller than [`MIN_HAND_WIDTH_PX`], seen more obliquely than
/// [`MAX_PALM_OBLIQUITY`] or nearer than [`MIN_PALM_DEPTH`].
pub fn visible(
    intr: &Intrinsics,
    camera_from_palm: &Isometry3<f64>,
    lm: &[[f64; 3]; LANDMARKS],
) -> Result<(), bool> {
    let inside = |p: &[f64; 3]| (0.0..=1.0).contains(&p[0]) && (0.0..=1.0).contains(&p[1]);
    let (mut cu, mut cv) = (0.0, 0.0);
    for &i in &PALM {
        cu += lm[i][0] / PALM.len() as f64;
        cv += lm[i][1] / PALM.len() as f64;
    }
    if !inside(&[cu, cv, 0.0]) {
        return Err(true);
    }
    if PALM.iter().filter(|&&i| !inside(&lm[i])).count() > 1 {
        return Err(false);
    }
    let (w, h) = (intr.width as f64, intr.height as f64);
    let width_px = ((lm[5][0] - lm[17][0]) * w).hypot((lm[5][1] - lm[17][1]) * h);
    let centre = camera_from_palm.translation.vector;
    let normal = camera_from_palm.rotation * nalgebra::Vector3::z();
    let cos = normal.dot(&centre).abs() / centre.norm().max(1e-12);
    if width_px < MIN_HAND_WIDTH_PX || cos < MAX_PALM_OBLIQUITY.cos() || centre.z < MIN_PALM_DEPTH {
        return Err(false);
    }
    Ok(())
}

/// A standard normal sample (Box–Muller).
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A seeded source of noisy landmark frames.
pub struct SyntheticCamera {
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Noise.
    pub noise: NoiseModel,
    /// True hand width [m].
    pub hand_width: f64,
    rng: ChaCha8Rng,
    /// The noise of extra hands ([`extra_hand`](Self::extra_hand)): its own
    /// stream, so the first hand's noise is the same with or without them.
    extra_rng: ChaCha8Rng,
}

impl SyntheticCamera {
    /// A camera with a seed.
    pub fn new(intrinsics: Intrinsics, noise: NoiseModel, hand_width: f64, seed: u64) -> Self {
        SyntheticCamera {
            intrinsics,
            noise,
            hand_width,
            rng: ChaCha8Rng::seed_from_u64(seed),
            extra_rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5ec0_0da4_d5a5_a001),
        }
    }

    fn gauss(&mut self) -> f64 {
        gauss(&mut self.rng)
    }

    /// One frame at time `t` of a hand at `camera_from_palm`.
    pub fn frame(
        &mut self,
        t: f64,
        camera_from_palm: &Isometry3<f64>,
        q: Option<Vec<f64>>,
    ) -> (Frame, FrameFate) {
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        let mut frame = Frame {
            t,
            width: w,
            height: h,
            hands: Vec::new(),
            q,
        };
        if self.rng.random::<f64>() < self.noise.drop_probability {
            return (frame, FrameFate::Dropped);
        }
        let mut fate = FrameFate::Detected;
        let mut scale = 1.0 + self.noise.width_jitter * self.gauss();
        if self.rng.random::<f64>() < self.noise.outlier_probability {
            let (lo, hi) = self.noise.outlier_scale;
            let f = lo + (hi - lo) * self.rng.random::<f64>();
            scale *= if self.rng.random::<bool>() {
                f
            } else {
                1.0 / f
            };
            fate = FrameFate::Outlier;
        }
        match noisy_hand(
            &self.intrinsics,
            self.noise.pixel_std,
            self.hand_width * scale.max(0.2),
            &mut self.rng,
            camera_from_palm,
            true,
        ) {
            Ok(hand) => frame.hands.push(hand),
            Err(f) => return (frame, f),
        }
        (frame, fate)
    }

    /// Another hand in the same frame (a second person's, say) at
    /// `camera_from_palm`: its own size jitter and landmark noise, from its
    /// own random stream, no drop or outlier; `None` when it is not in view.
    pub fn extra_hand(&mut self, camera_from_palm: &Isometry3<f64>, right: bool) -> Option<Hand> {
        let scale = 1.0 + self.noise.width_jitter * gauss(&mut self.extra_rng);
        noisy_hand(
            &self.intrinsics,
            self.noise.pixel_std,
            self.hand_width * scale.max(0.2),
            &mut self.extra_rng,
            camera_from_palm,
            right,
        )
        .ok()
    }
}

/// A hand of apparent knuckle width `width` [m] at `camera_from_palm`
/// (a size-jittered hand: same rays, scaled model) with `pixel_std` [px]
/// landmark noise drawn from `rng`; why it is not detected otherwise.
fn noisy_hand(
    intr: &Intrinsics,
    pixel_std: f64,
    width: f64,
    rng: &mut ChaCha8Rng,
    camera_from_palm: &Isometry3<f64>,
    right: bool,
) -> Result<Hand, FrameFate> {
    let (w, h) = (intr.width as f64, intr.height as f64);
    let Some(mut lm) = render_hand(intr, camera_from_palm, width, right) else {
        return Err(FrameFate::Dropped);
    };
    if let Err(centre_outside) = visible(intr, camera_from_palm, &lm) {
        return Err(FrameFate::OutOfView { centre_outside });
    }
    for p in lm.iter_mut() {
        p[0] += pixel_std * gauss(rng) / w;
        p[1] += pixel_std * gauss(rng) / h;
    }
    Ok(Hand {
        right,
        score: 0.95,
        landmarks: lm,
        world_landmarks: None,
    })
}

/// A palm moving on a circle: centre [m, world], radius [m], period [s],
/// and the plane spanned by the world unit vectors `u`, `v`
/// (`p(t) = c + r(cos ωt·u + sin ωt·v)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre [m].
    pub centre: Vector3<f64>,
    /// Radius [m].
    pub radius: f64,
    /// Period [s].
    pub period: f64,
    /// First in-plane direction.
    pub u: Vector3<f64>,
    /// Second in-plane direction.
    pub v: Vector3<f64>,
}

impl Circle {
    /// Position at time `t`.
    pub fn at(&self, t: f64) -> Vector3<f64> {
        let a = std::f64::consts::TAU * t / self.period;
        self.centre + (self.u * a.cos() + self.v * a.sin()) * self.radius
    }
}
