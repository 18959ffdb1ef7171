//! Target estimation (paper Sec. III-A, Eq. 13): the [`Estimator`] trait and
//! an error-state extended Kalman filter on position, velocity, orientation
//! and angular velocity ([`PoseEkf`]). (The multi-hand tracker built on
//! any [`Estimator`] is in `sinew-vision`.)
//!
//! Frames: positions and orientations are in the **world** frame [m];
//! angular velocity is in the target's own (body) frame [rad/s]; times in s.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

/// One measurement of the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetMeasurement {
    /// Time [s].
    pub t: f64,
    /// Position, world frame [m].
    pub position: Vector3<f64>,
    /// Covariance of `position` [m²].
    pub position_cov: Matrix3<f64>,
    /// Orientation world ← target, when measured.
    pub orientation: Option<UnitQuaternion<f64>>,
}

/// The filtered target state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetState {
    /// Time of the state [s].
    pub t: f64,
    /// Position [m, world].
    pub position: Vector3<f64>,
    /// Velocity [m/s, world].
    pub velocity: Vector3<f64>,
    /// Orientation world ← target.
    pub orientation: UnitQuaternion<f64>,
    /// Angular velocity [rad/s, body frame].
    pub angular_velocity: Vector3<f64>,
    /// Error-state covariance (δp, δv, δθ, δω), 12 × 12.
    pub covariance: SMatrix<f64, 12, 12>,
}

/// What an update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdateOutcome {
    /// First measurement (or after a long loss): the state was set from it.
    Initialized,
    /// Accepted; `d2` is the squared Mahalanobis distance of the innovation.
    Accepted {
        /// Normalized innovation squared.
        d2: f64,
    },
    /// Rejected by the gate (an outlier); the state is unchanged.
    Rejected {
        /// Normalized innovation squared.
        d2: f64,
    },
    /// The measurement was older than the state, or not finite: ignored.
    Ignored,
}

/// A recursive estimator of a moving target.
pub trait Estimator {
    /// Propagate the state to time `t` (no-op when `t` is not later).
    fn predict(&mut self, t: f64);
    /// Predict to the measurement's time, then correct with it (or reject it).
    fn update(&mut self, m: &TargetMeasurement) -> UpdateOutcome;
    /// The present state, once initialized.
    fn state(&self) -> Option<&TargetState>;
    /// Position and its covariance extrapolated to time `t` ≥ state time
    /// (the forecast of Eq. 14), without changing the state.
    fn forecast(&self, t: f64) -> Option<(Vector3<f64>, Matrix3<f64>)>;
    /// Squared Mahalanobis distance of the measurement's position from the
    /// predicted position at its time (for data association), once
    /// initialized.
    fn position_distance(&self, m: &TargetMeasurement) -> Option<f64>;
    /// Whether the state has been confirmed by enough consistent
    /// measurements to be acted on (a freshly initialized state may come from
    /// an outlier). By default: once initialized.
    fn confirmed(&self) -> bool {
        self.state().is_some()
    }
    /// How far [m per m/s] the motion model carries the present velocity in
    /// `h` seconds (the forecast moves by `velocity · velocity_reach(h)`). By
    /// default `h`: constant velocity.
    fn velocity_reach(&self, h: f64) -> f64 {
        h
    }
    /// Accepted measurements taken back since the start (a later one
    /// showed them to be outliers, see [`PoseEkf::retractions`]). By
    /// default 0: the estimator never takes one back.
    fn retractions(&self) -> u64 {
        0
    }
    /// Forget everything.
    fn reset(&mut self);
}

/// Settings of [`PoseEkf`]. All noise figures are standard deviations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfSettings {
    /// Density `q` of the white noise driving the velocity [m/s²/√Hz]: the
    /// constant-velocity model's white acceleration, or the
    /// Ornstein–Uhlenbeck velocity's noise (see `velocity_time_constant`).
    pub accel_noise: f64,
    /// Correlation time `τ` of the target's velocity [s]. Finite: the
    /// velocity is an Ornstein–Uhlenbeck process, `dv = −v/τ dt + q dW`
    /// (Singer's manoeuvring-target model; the position is its integral):
    /// a hand's velocity does not persist, it turns and reverses, so a
    /// forecast `h` ahead moves the target by `v·τ(1 − e^{−h/τ})` (never
    /// more than `v·τ`) instead of `v·h`, and the velocity estimate, which
    /// carries the depth noise of the hand-width measurement, is
    /// extrapolated less far. `f64::INFINITY` (the default): the
    /// constant-velocity model (`v·h`, white acceleration `q`).
    pub velocity_time_constant: f64,
    /// White angular-acceleration noise density [rad/s²/√Hz].
    pub angular_accel_noise: f64,
    /// Orientation measurement noise [rad].
    pub orientation_noise: f64,
    /// Initial velocity uncertainty [m/s].
    pub initial_velocity_std: f64,
    /// Gate: innovations with Mahalanobis d² above the chi-square quantile of
    /// this probability are rejected.
    pub gate_probability: f64,
    /// After this long without an accepted measurement the next one
    /// re-initializes the filter [s].
    pub reinit_after: f64,
    /// This many rejections in a row also re-initialize (a real jump, not an outlier).
    pub max_consecutive_rejections: u32,
    /// Fastest target a measurement may imply [m/s]: an update that would
    /// leave the velocity above this is a jump no hand makes, and is rejected.
    pub max_speed: f64,
    /// A (re)initialized state is tentative until this many measurements
    /// after it were accepted and the last of their innovations (up to
    /// [`NIS_WINDOW`]) are consistent with the filter's covariance: the sum
    /// of their squared Mahalanobis distances (normalized innovation
    /// squared, NIS) is within the chi-square quantile of `gate_probability`
    /// for 3 degrees of freedom each. While tentative, a measurement that
    /// fails the gate or the speed limit re-initializes it (the first
    /// measurement may have been the outlier), and [`Estimator::confirmed`]
    /// is `false`. Once confirmed, a state stays confirmed until it is
    /// re-initialized.
    pub confirm_after: u32,
    /// Time constant [s] over which the filter learns how far the target
    /// moves along the direction its measurements are worst at (a camera's
    /// line of sight, whose depth comes from the noisy hand width); finite
    /// and positive: on; `f64::INFINITY` (the default): off, isotropic
    /// process noise. On, the velocity noise density becomes
    /// `accel_noise²·A` instead of `accel_noise²·I`, `A = I − c·d dᵀ` with `d`
    /// that direction and `c = (1 − a)(1 − r₂/r₁)`: `a` the variance of the
    /// measured positions along `d` less their noise, over this time (an
    /// exponential average of the accepted measurements), divided by
    /// [`motion_shape_scale`](Self::motion_shape_scale)² and clipped to
    /// [[`motion_shape_floor`](Self::motion_shape_floor), 1]; `r₂/r₁` how much
    /// better the next direction is measured (0 for a camera, 1 when the
    /// noise is isotropic: then nothing changes). A hand moving across the
    /// view at one depth is then averaged over longer along the depth, and
    /// the depth noise reaches the estimate less; the well-measured
    /// directions keep the full noise (lowering it there gains nothing, and
    /// a turn would fail the gate). Until the statistics span this time,
    /// `A = I`. The price: a hand that starts moving along `d` after
    /// resting at one depth is followed with more lag at first.
    pub motion_shape_time: f64,
    /// Smallest `a` (0 < floor ≤ 1; see
    /// [`motion_shape_time`](Self::motion_shape_time)): a direction the
    /// target has not moved along keeps `accel_noise·√floor` of noise
    /// density, so a motion that starts along it is still followed.
    pub motion_shape_floor: f64,
    /// Spread [m] (standard deviation of the target's positions along the
    /// measurements' worst direction over
    /// [`motion_shape_time`](Self::motion_shape_time)) from which that
    /// direction keeps the full noise density: the spread of motion
    /// `accel_noise` is tuned for.
    pub motion_shape_scale: f64,
}

impl Default for EkfSettings {
    fn default() -> Self {
        EkfSettings {
            accel_noise: 0.3,
            velocity_time_constant: f64::INFINITY,
            angular_accel_noise: 3.0,
            orientation_noise: 0.15,
            initial_velocity_std: 0.5,
            gate_probability: 0.999,
            reinit_after: 1.0,
            max_consecutive_rejections: 8,
            max_speed: 2.0,
            confirm_after: 6,
            motion_shape_time: f64::INFINITY,
            motion_shape_floor: 0.02,
            motion_shape_scale: 0.02,
        }
    }
}

/// Measurements [`PoseEkf`] takes back in a row at most (see
/// [`PoseEkf::retractions`]).
pub const MAX_RETRACTIONS_IN_A_ROW: u8 = 2;

/// Innovations a tentative state's consistency test looks back over at most
/// (see [`EkfSettings::confirm_after`]).
pub const NIS_WINDOW: usize = 16;

/// Quantile of the chi-square distribution with `dof` degrees of freedom:
/// the `x` with `P(χ² ≤ x) = p` (bisection on the regularized incomplete
/// gamma function; relative accuracy 1e-10).
pub fn chi_square_quantile(dof: usize, p: f64) -> f64 {
    let k = dof.max(1) as f64;
    let p = p.clamp(1e-12, 1.0 - 1e-12);
    let (mut lo, mut hi) = (0.0, k + 10.0 * (2.0 * k).sqrt() + 50.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi_square_cdf(dof, mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-10 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// `P(χ²_dof ≤ x)`.
pub fn chi_square_cdf(dof: usize, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    gamma_p(0.5 * dof.max(1) as f64, 0.5 * x)
}

/// Regularized lower incomplete gamma `P(a, x)` (series for x < a + 1,
/// continued fraction otherwise; Numerical Recipes §6.2).
fn gamma_p(a: f64, x: f64) -> f64 {
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let (mut ap, mut sum, mut del) = (a, 1.0 / a, 1.0 / a);
        for _ in 0..500 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        sum * (-x + a * x.ln() - gln).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..500 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        1.0 - (-x + a * x.ln() - gln).exp() * h
    }
}

/// `ln Γ(x)` for x > 0 (Lanczos, g = 7, 9 terms; ~1e-15).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.5203681218851,
        -1259.1392167224028,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507343278686905,
        -0.13857109526572012,
        9.984_369_578_019_572e-6,
        1.5056327351493116e-7,
    ];
    if x < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Standard normal quantile (Acklam's rational approximation, |ε| < 1.2e-9).
pub fn normal_quantile(p: f64) -> f64 {
    let p = p.clamp(1e-300, 1.0 - 1e-16);
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383_577_518_672_69e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let lo = 0.02425;
    if p < lo {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - lo {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

type M12 = SMatrix<f64, 12, 12>;

/// Error-state EKF with a constant-velocity (or, with a finite
/// [`EkfSettings::velocity_time_constant`], Ornstein–Uhlenbeck velocity),
/// constant-angular-velocity model.
///
/// Nominal state `(p, v, q, ω)`; error state `(δp, δv, δθ, δω)` with the
/// orientation error a body-frame rotation vector, `q_true = q ⊗ Exp(δθ)`.
/// Position measurements `y = p + noise`; orientation measurements
/// `Log(q⁻¹ ⊗ q_meas) = δθ + noise`.
#[derive(Debug, Clone)]
pub struct PoseEkf {
    settings: EkfSettings,
    state: Option<TargetState>,
    /// Time of the last accepted measurement.
    last_accepted: f64,
    consecutive_rejections: u32,
    /// Measurements accepted since the last (re)initialization.
    accepted_since_init: u32,
    /// Latched once the state was confirmed (until the next (re)initialization).
    confirmed: bool,
    /// Squared Mahalanobis distances of the last accepted innovations since
    /// the last (re)initialization (a ring whose newest entry is before
    /// `nis_next`; `accepted_since_init` of its entries are filled).
    nis: [f64; NIS_WINDOW],
    nis_next: usize,
    /// `nis_quantile[w]`: chi-square quantile of `gate_probability` for `3w`
    /// degrees of freedom.
    nis_quantile: [f64; NIS_WINDOW + 1],
    gate3: f64,
    /// The spread of the accepted measurements since the last
    /// (re)initialization (see [`EkfSettings::motion_shape_time`]).
    spread: Spread,
    /// The process-noise shape `A` learned from `spread` (identity when off).
    shape: Matrix3<f64>,
    /// The filter as it was before the last accepted measurement and that
    /// measurement's squared Mahalanobis distance, while no measurement has
    /// been processed since (see [`PoseEkf::retractions`]).
    before_last: Option<(Snapshot, f64)>,
    /// Accepted measurements taken back (see [`PoseEkf::retractions`]).
    retractions: u64,
    /// Of them, those taken back in a row, back to the same snapshot.
    chain: u8,
}

/// What an accepted measurement changes in a [`PoseEkf`] (everything but
/// its settings and the rejection count), to be taken back.
#[derive(Debug, Clone, Copy)]
struct Snapshot {
    state: Option<TargetState>,
    last_accepted: f64,
    accepted_since_init: u32,
    confirmed: bool,
    nis: [f64; NIS_WINDOW],
    nis_next: usize,
    spread: Spread,
    shape: Matrix3<f64>,
}

/// Exponentially weighted statistics of the accepted position measurements
/// (weights `1/n` while fewer than `T/dt` are in, then `1 − e^{−dt/T}`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Spread {
    /// Mean position [m].
    mean: Vector3<f64>,
    /// Covariance of the measured positions about `mean` [m²].
    cov: Matrix3<f64>,
    /// Mean measurement covariance [m²].
    noise: Matrix3<f64>,
    /// Mean of the measurement covariances each divided by its trace.
    sight: Matrix3<f64>,
    /// Measurements in.
    count: u32,
    /// Time they span [s].
    age: f64,
}

impl Spread {
    /// Statistics of the one measurement `m`.
    fn new(m: &TargetMeasurement) -> Self {
        let r = (m.position_cov + m.position_cov.transpose()) * 0.5;
        let tr = r.trace();
        Spread {
            mean: m.position,
            cov: Matrix3::zeros(),
            noise: r,
            sight: if tr > 0.0 && tr.is_finite() {
                r / tr
            } else {
                Matrix3::identity() / 3.0
            },
            count: 1,
            age: 0.0,
        }
    }

    /// The process-noise shape `A` (see [`EkfSettings::motion_shape_time`]):
    /// `I − c·d dᵀ`, with `d` the measurements' worst direction (a camera's
    /// mean line of sight: averaged, so that it does not swing with the
    /// target's place in the image), and `c = (1 − a)(1 − r₂/r₁)`: `a` the
    /// target's spread variance along `d` (the measured positions' variance
    /// less the measurement noise) over `scale²`, clipped to [`floor`, 1],
    /// and `r₂/r₁` how much better than `d` the next direction is measured.
    /// Identity until the statistics span `t_shape`.
    fn shape(&self, t_shape: f64, floor: f64, scale: f64) -> Matrix3<f64> {
        if !(self.age >= t_shape) {
            return Matrix3::identity();
        }
        let sight = nalgebra::SymmetricEigen::new(self.sight);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&i, &j| sight.eigenvalues[j].total_cmp(&sight.eigenvalues[i]));
        let (worst, next_worst) = (sight.eigenvalues[order[0]], sight.eigenvalues[order[1]]);
        let d = sight.eigenvectors.column(order[0]).into_owned();
        let motion = self.cov - self.noise;
        let top = scale * scale;
        if !(worst > 0.0 && top > 0.0 && top.is_finite() && motion.iter().all(|v| v.is_finite())) {
            return Matrix3::identity();
        }
        let floor = floor.clamp(f64::MIN_POSITIVE, 1.0);
        let along = ((d.transpose() * motion * d)[(0, 0)] / top).clamp(floor, 1.0);
        let cut = (1.0 - along) * (1.0 - (next_worst / worst).clamp(0.0, 1.0));
        Matrix3::identity() - d * d.transpose() * cut
    }
}

impl PoseEkf {
    /// A filter with the given settings (not yet initialized).
    pub fn new(settings: EkfSettings) -> Self {
        PoseEkf {
            gate3: chi_square_quantile(3, settings.gate_probability),
            settings,
            state: None,
            last_accepted: f64::NEG_INFINITY,
            consecutive_rejections: 0,
            accepted_since_init: 0,
            confirmed: false,
            nis: [0.0; NIS_WINDOW],
            nis_next: 0,
            nis_quantile: std::array::from_fn(|w| {
                chi_square_quantile((3 * w).max(1), settings.gate_probability)
            }),
            spread: Spread::new(&TargetMeasurement {
                t: 0.0,
                position: Vector3::zeros(),
                position_cov: Matrix3::identity(),
                orientation: None,
            }),
            shape: Matrix3::identity(),
            before_last: None,
            retractions: 0,
            chain: 0,
        }
    }

    /// How many accepted measurements were taken back: a measurement that
    /// fails the gate or the speed limit, but that the filter as it was
    /// before the last accepted one accepts, and with a smaller Mahalanobis
    /// distance than that last one had, shows that last one to be the
    /// outlier (a depth jump inside the gate, after a dropped frame, say).
    /// The filter then returns to its state before it and takes the new
    /// one instead: otherwise the outlier's velocity kick carries the state
    /// away and every later measurement of the hand fails the gate, until
    /// the track is lost (seen: `fast.toml`, seed 18, eight-direction-fast,
    /// a 6 cm depth outlier at 20 s, five measurements rejected after it,
    /// the target 22 cm from the palm). Only the next measurement can take
    /// one back, not from a state older than `reinit_after`, and at most
    /// [`MAX_RETRACTIONS_IN_A_ROW`] in a row (back to the same state: a
    /// depth outlier and a noisy frame the other way, `fast.toml` seed 2;
    /// a longer chain would rest on that state alone).
    pub fn retractions(&self) -> u64 {
        self.retractions
    }

    fn snapshot(&self) -> Snapshot {
        Snapshot {
            state: self.state,
            last_accepted: self.last_accepted,
            accepted_since_init: self.accepted_since_init,
            confirmed: self.confirmed,
            nis: self.nis,
            nis_next: self.nis_next,
            spread: self.spread,
            shape: self.shape,
        }
    }

    fn restore(&mut self, s: &Snapshot) {
        self.state = s.state;
        self.last_accepted = s.last_accepted;
        self.accepted_since_init = s.accepted_since_init;
        self.confirmed = s.confirmed;
        self.nis = s.nis;
        self.nis_next = s.nis_next;
        self.spread = s.spread;
        self.shape = s.shape;
    }

    /// Whether the motion shape is learned (see [`EkfSettings::motion_shape_time`]).
    fn shape_learned(&self) -> bool {
        let t = self.settings.motion_shape_time;
        t > 0.0 && t.is_finite()
    }

    /// The process-noise shape `A` in use (world frame; identity unless
    /// [`EkfSettings::motion_shape_time`] is on): the velocity noise
    /// density is `accel_noise²·A`.
    pub fn motion_shape(&self) -> &Matrix3<f64> {
        &self.shape
    }

    /// Fold an accepted measurement, `dt` seconds after the last one, into
    /// the spread of the measured positions and re-derive the shape.
    fn learn_shape(&mut self, dt: f64, m: &TargetMeasurement) {
        if !self.shape_learned() {
            return;
        }
        let t_shape = self.settings.motion_shape_time;
        let dt = dt.max(0.0);
        let r = (m.position_cov + m.position_cov.transpose()) * 0.5;
        let tr = r.trace();
        // The mean over the measurements since the (re)initialization,
        // exponential with time constant T once it spans more.
        let w = (-(-dt / t_shape).exp_m1()).max(1.0 / (self.spread.count as f64 + 1.0));
        let sp = &self.spread;
        let dy = m.position - sp.mean;
        let mean = sp.mean + dy * w;
        let cov = (sp.cov + dy * dy.transpose() * w) * (1.0 - w);
        let noise = sp.noise * (1.0 - w) + r * w;
        let sight = sp.sight * (1.0 - w) + r * (w / tr);
        if !(tr > 0.0
            && mean.iter().all(|v| v.is_finite())
            && cov
                .iter()
                .chain(noise.iter())
                .chain(sight.iter())
                .all(|v| v.is_finite()))
        {
            return;
        }
        self.spread = Spread {
            mean,
            cov,
            noise,
            sight,
            count: sp.count.saturating_add(1),
            age: sp.age + dt,
        };
        self.shape = self.spread.shape(
            t_shape,
            self.settings.motion_shape_floor,
            self.settings.motion_shape_scale,
        );
    }

    /// Settings.
    pub fn settings(&self) -> &EkfSettings {
        &self.settings
    }

    /// Gate threshold on the squared Mahalanobis distance of a position
    /// (or orientation) innovation (3 degrees of freedom).
    pub fn gate(&self) -> f64 {
        self.gate3
    }

    fn initialize(&mut self, m: &TargetMeasurement) {
        let mut p = M12::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&m.position_cov);
        let sv = self.settings.initial_velocity_std.powi(2);
        let so = self.settings.orientation_noise.powi(2);
        for i in 0..3 {
            p[(3 + i, 3 + i)] = sv;
            p[(6 + i, 6 + i)] = if m.orientation.is_some() {
                so
            } else {
                std::f64::consts::PI.powi(2)
            };
            p[(9 + i, 9 + i)] = 1.0;
        }
        self.state = Some(TargetState {
            t: m.t,
            position: m.position,
            velocity: Vector3::zeros(),
            orientation: m.orientation.unwrap_or_else(UnitQuaternion::identity),
            angular_velocity: Vector3::zeros(),
            covariance: p,
        });
        self.last_accepted = m.t;
        self.consecutive_rejections = 0;
        self.accepted_since_init = 0;
        self.confirmed = self.settings.confirm_after == 0;
        self.nis_next = 0;
        self.spread = Spread::new(m);
        self.shape = Matrix3::identity();
        self.before_last = None;
    }

    /// Whether the state is still tentative (see [`EkfSettings::confirm_after`]).
    pub fn tentative(&self) -> bool {
        !self.confirmed
    }

    /// Record an accepted innovation's `d2` and confirm the state once
    /// enough consistent measurements are in.
    fn note_accepted(&mut self, d2: f64) {
        self.accepted_since_init = self.accepted_since_init.saturating_add(1);
        self.nis[self.nis_next] = d2;
        self.nis_next = (self.nis_next + 1) % NIS_WINDOW;
        if !self.confirmed && self.accepted_since_init >= self.settings.confirm_after {
            // The last `w` innovations, `w = min(confirm_after, NIS_WINDOW)`.
            let w = (self.settings.confirm_after as usize).min(NIS_WINDOW);
            let sum: f64 = (1..=w)
                .map(|k| self.nis[(self.nis_next + NIS_WINDOW - k) % NIS_WINDOW])
                .sum();
            self.confirmed = w == 0 || sum <= self.nis_quantile[w];
        }
    }

    /// Predict to `m.t` and update with `m` if it passes the gate and the
    /// speed limit: whether it did and its squared Mahalanobis distance
    /// (`None`: not testable, the state unchanged but predicted).
    fn gated_update(&mut self, m: &TargetMeasurement) -> Option<(bool, f64)> {
        self.predict(m.t);
        let so2 = self.settings.orientation_noise.powi(2);
        let s = self.state.as_mut()?;
        let rp = m.position - s.position;
        // Gate on the position innovation (3 dof): depth jumps are the
        // outliers that matter. The orientation joins the update only when
        // its own innovation passes its gate.
        let sp = s.covariance.fixed_view::<3, 3>(0, 0) + m.position_cov;
        let sp_inv = sp.try_inverse()?;
        let d2 = (rp.transpose() * sp_inv * rp)[(0, 0)];
        let mut accepted = d2 <= self.gate3;
        let orientation = m.orientation.and_then(|qm| {
            let rq = (s.orientation.inverse() * qm).scaled_axis();
            let so = s.covariance.fixed_view::<3, 3>(6, 6) + Matrix3::identity() * so2;
            let d2q = so
                .try_inverse()
                .map(|inv| (rq.transpose() * inv * rq)[(0, 0)])?;
            (d2q <= self.gate3).then_some(rq)
        });
        if accepted {
            let (dx, cov) = if let Some(rq) = orientation {
                let mut r = SVector::<f64, 6>::zeros();
                r.fixed_rows_mut::<3>(0).copy_from(&rp);
                r.fixed_rows_mut::<3>(3).copy_from(&rq);
                let mut h = SMatrix::<f64, 6, 12>::zeros();
                for i in 0..3 {
                    h[(i, i)] = 1.0;
                    h[(3 + i, 6 + i)] = 1.0;
                }
                let mut rr = SMatrix::<f64, 6, 6>::zeros();
                rr.fixed_view_mut::<3, 3>(0, 0).copy_from(&m.position_cov);
                for i in 0..3 {
                    rr[(3 + i, 3 + i)] = so2;
                }
                let ph = s.covariance * h.transpose();
                let sinv = (h * ph + rr).try_inverse()?;
                let k = ph * sinv;
                let dx = k * r;
                let ikh = M12::identity() - k * h;
                let cov = ikh * s.covariance * ikh.transpose() + k * rr * k.transpose();
                (dx, cov)
            } else {
                let ph = s.covariance.fixed_columns::<3>(0).into_owned();
                let k = ph * sp_inv;
                let dx = k * rp;
                let mut h = SMatrix::<f64, 3, 12>::zeros();
                for i in 0..3 {
                    h[(i, i)] = 1.0;
                }
                let ikh = M12::identity() - k * h;
                let cov = ikh * s.covariance * ikh.transpose() + k * m.position_cov * k.transpose();
                (dx, cov)
            };
            // A jump no hand makes: the corrected velocity would exceed max_speed.
            if (s.velocity + dx.fixed_rows::<3>(3)).norm() > self.settings.max_speed {
                accepted = false;
            } else {
                s.covariance = cov;
                apply(s, &dx);
            }
        }
        Some((accepted, d2))
    }

    /// The bookkeeping of an accepted measurement `m` (innovation `d2`),
    /// `before`: the filter before it.
    fn note_update(&mut self, before: &Snapshot, m: &TargetMeasurement, d2: f64) {
        self.learn_shape(m.t - self.last_accepted, m);
        self.last_accepted = m.t;
        self.consecutive_rejections = 0;
        self.note_accepted(d2);
        self.before_last = Some((*before, d2));
        self.chain = 0;
    }

    /// Squared Mahalanobis distance of a measurement's position innovation at
    /// its time (predicting a copy), or `None` before initialization.
    pub fn position_distance(&self, m: &TargetMeasurement) -> Option<f64> {
        let mut copy = self.clone();
        copy.predict(m.t);
        let s = copy.state?;
        let r = m.position - s.position;
        let cov = s.covariance.fixed_view::<3, 3>(0, 0) + m.position_cov;
        cov.try_inverse()
            .map(|inv| (r.transpose() * inv * r)[(0, 0)])
    }
}

/// The translational motion model over `h` seconds, per axis: the mean
/// moves as `p ← p + reach·v`, `v ← decay·v`, and the process noise adds
/// `q²·[[pp, pv], [pv, vv]]` to the (position, velocity) covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityModel {
    /// Distance factor of the velocity [s]: `h` (constant velocity) or
    /// `τ(1 − e^{−h/τ})`.
    pub reach: f64,
    /// Velocity factor: 1 or `e^{−h/τ}`.
    pub decay: f64,
    /// Process-noise factors [s³, s², s]: `h³/3, h²/2, h` (constant
    /// velocity) or the integrals of the Ornstein–Uhlenbeck kernel,
    /// `τ³(x − 2(1 − e^{−x}) + (1 − e^{−2x})/2)`, `τ²(1 − e^{−x})²/2`,
    /// `τ(1 − e^{−2x})/2` with `x = h/τ`.
    pub pp: f64,
    /// See `pp`.
    pub pv: f64,
    /// See `pp`.
    pub vv: f64,
}

impl VelocityModel {
    /// The model over `h ≥ 0` seconds with velocity correlation time `tau`
    /// [s] (`f64::INFINITY`: constant velocity). Accurate to rounding for
    /// every `h/τ` and finite for every finite `h` and `τ` (up to
    /// `f64::MAX`): below `x = h/τ = 0.5` the position term
    /// `τ³(x − 2(1 − e^{−x}) + (1 − e^{−2x})/2)`, which cancels to `h³/3`,
    /// is summed as `h³ Σ_{k≥3} (−1)^{k+1}(2^{k−1} − 2) x^{k−3}/k!` (no `τ³`
    /// to overflow), and `pv = reach²/2`.
    /// (A `tau` that is not a positive number is taken as ∞.)
    pub fn new(h: f64, tau: f64) -> Self {
        // (Below h/τ = 1e-17 the model's corrections to constant velocity,
        // of relative size h/τ, are below rounding.)
        if !(tau > 0.0 && tau.is_finite()) || h / tau < 1e-17 {
            return VelocityModel {
                reach: h,
                decay: 1.0,
                pp: h * h * h / 3.0,
                pv: h * h / 2.0,
                vv: h,
            };
        }
        let x = h / tau;
        if x > 50.0 {
            // e^{−x} < 2e-22: the asymptotes, exact to rounding (and free of
            // 0·∞ when τ is tiny and h/τ overflows).
            return VelocityModel {
                reach: tau,
                decay: (-x).exp(),
                pp: tau * tau * h - 1.5 * tau * tau * tau,
                pv: 0.5 * tau * tau,
                vv: 0.5 * tau,
            };
        }
        let one_minus_a = -(-x).exp_m1(); // 1 − e^{−x}
        let one_minus_a2 = -(-2.0 * x).exp_m1(); // 1 − e^{−2x}
        let reach = tau * one_minus_a;
        let pp = if x < 0.5 {
            // h³ Σ_{k=3…24} (−1)^{k+1}(2^{k−1} − 2) x^{k−3}/k!: the last term
            // is below 1e-22 of the first.
            let (mut sum, mut term, mut pow2) = (0.0, 1.0 / 6.0, 4.0_f64);
            for k in 3..=24 {
                let sign = if k % 2 == 1 { 1.0 } else { -1.0 };
                sum += sign * (pow2 - 2.0) * term; // term = x^{k−3}/k!
                term *= x / (k + 1) as f64;
                pow2 *= 2.0; // 2^{k}
            }
            h * h * h * sum
        } else {
            tau * tau * tau * (x - 2.0 * one_minus_a + 0.5 * one_minus_a2)
        };
        VelocityModel {
            reach,
            decay: (-x).exp(),
            pp,
            pv: 0.5 * reach * reach,
            vv: 0.5 * tau * one_minus_a2,
        }
    }
}

/// Transition and process noise of the error state over `dt` (`vm`: the
/// translational model over `dt`, see [`VelocityModel`]).
/// The velocity noise density is `sa²·shape` (`shape`: see
/// [`EkfSettings::motion_shape_time`]).
fn transition(
    omega: &Vector3<f64>,
    dt: f64,
    sa: f64,
    sw: f64,
    vm: &VelocityModel,
    shape: &Matrix3<f64>,
) -> (M12, M12) {
    let mut f = M12::identity();
    let rot = UnitQuaternion::from_scaled_axis(omega * dt)
        .to_rotation_matrix()
        .into_inner();
    for i in 0..3 {
        f[(i, 3 + i)] = vm.reach;
        f[(3 + i, 3 + i)] = vm.decay;
        f[(6 + i, 9 + i)] = dt;
    }
    f.fixed_view_mut::<3, 3>(6, 6).copy_from(&rot.transpose());
    let mut q = M12::zeros();
    let (d3, d2, d1) = (dt * dt * dt / 3.0, dt * dt / 2.0, dt);
    let a = shape * (sa * sa);
    q.fixed_view_mut::<3, 3>(0, 0).copy_from(&(a * vm.pp));
    q.fixed_view_mut::<3, 3>(0, 3).copy_from(&(a * vm.pv));
    q.fixed_view_mut::<3, 3>(3, 0).copy_from(&(a * vm.pv));
    q.fixed_view_mut::<3, 3>(3, 3).copy_from(&(a * vm.vv));
    for i in 0..3 {
        let w = sw * sw;
        q[(6 + i, 6 + i)] = w * d3;
        q[(6 + i, 9 + i)] = w * d2;
        q[(9 + i, 6 + i)] = w * d2;
        q[(9 + i, 9 + i)] = w * d1;
    }
    (f, q)
}

impl Estimator for PoseEkf {
    fn position_distance(&self, m: &TargetMeasurement) -> Option<f64> {
        PoseEkf::position_distance(self, m)
    }
    fn retractions(&self) -> u64 {
        PoseEkf::retractions(self)
    }
    fn predict(&mut self, t: f64) {
        let (sa, sw) = (self.settings.accel_noise, self.settings.angular_accel_noise);
        if let Some(s) = &mut self.state {
            let dt = t - s.t;
            if !(dt > 0.0 && dt.is_finite()) {
                return;
            }
            let vm = VelocityModel::new(dt, self.settings.velocity_time_constant);
            let (f, q) = transition(&s.angular_velocity, dt, sa, sw, &vm, &self.shape);
            s.position += s.velocity * vm.reach;
            s.velocity *= vm.decay;
            s.orientation *= UnitQuaternion::from_scaled_axis(s.angular_velocity * dt);
            s.covariance = f * s.covariance * f.transpose() + q;
            s.t = t;
        }
    }

    fn update(&mut self, m: &TargetMeasurement) -> UpdateOutcome {
        if !(m.t.is_finite()
            && m.position.iter().all(|v| v.is_finite())
            && m.position_cov.iter().all(|v| v.is_finite()))
        {
            return UpdateOutcome::Ignored;
        }
        let stale = self.state.as_ref().is_some_and(|s| m.t < s.t);
        if stale {
            return UpdateOutcome::Ignored;
        }
        if self.state.is_none()
            || m.t - self.last_accepted > self.settings.reinit_after
            || self.consecutive_rejections >= self.settings.max_consecutive_rejections
        {
            self.initialize(m);
            return UpdateOutcome::Initialized;
        }
        let before = self.snapshot();
        let taken_back = self.before_last.take();
        let Some((accepted, d2)) = self.gated_update(m) else {
            self.before_last = taken_back;
            return UpdateOutcome::Ignored;
        };
        if !accepted && !self.tentative() {
            // (See `retractions`; not from a state that `reinit_after`
            // would re-initialize.)
            if let Some((b, d2_last)) =
                taken_back.filter(|(b, _)| m.t - b.last_accepted <= self.settings.reinit_after)
            {
                let rejected = self.snapshot();
                self.restore(&b);
                match self.gated_update(m) {
                    Some((true, d2b)) if d2b < d2_last => {
                        self.retractions += 1;
                        let chain = self.chain.saturating_add(1);
                        self.note_update(&b, m, d2b);
                        // Two outliers in a row (a depth outlier and a
                        // noisy frame the other way, fast.toml seed 2) are
                        // taken back one after the other; a longer chain
                        // would rest on `b` alone, older and less certain
                        // each time, dropping every measurement in between
                        // (the state then jumps with each one).
                        self.chain = chain;
                        self.before_last = (chain < MAX_RETRACTIONS_IN_A_ROW).then_some((b, d2b));
                        return UpdateOutcome::Accepted { d2: d2b };
                    }
                    _ => self.restore(&rejected),
                }
            }
        }
        if !accepted && self.tentative() {
            // The state rests on too few measurements to outvote this one.
            self.initialize(m);
            return UpdateOutcome::Initialized;
        }
        if accepted {
            self.note_update(&before, m, d2);
            UpdateOutcome::Accepted { d2 }
        } else {
            self.consecutive_rejections += 1;
            UpdateOutcome::Rejected { d2 }
        }
    }

    fn state(&self) -> Option<&TargetState> {
        self.state.as_ref()
    }

    fn forecast(&self, t: f64) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let s = self.state.as_ref()?;
        let dt = (t - s.t).max(0.0);
        let vm = VelocityModel::new(dt, self.settings.velocity_time_constant);
        let (f, q) = transition(
            &s.angular_velocity,
            dt,
            self.settings.accel_noise,
            self.settings.angular_accel_noise,
            &vm,
            &self.shape,
        );
        let p = f * s.covariance * f.transpose() + q;
        Some((
            s.position + s.velocity * vm.reach,
            p.fixed_view::<3, 3>(0, 0).into_owned(),
        ))
    }

    fn confirmed(&self) -> bool {
        self.state.is_some() && !self.tentative()
    }

    fn velocity_reach(&self, h: f64) -> f64 {
        VelocityModel::new(h.max(0.0), self.settings.velocity_time_constant).reach
    }

    fn reset(&mut self) {
        self.state = None;
        self.last_accepted = f64::NEG_INFINITY;
        self.consecutive_rejections = 0;
        self.accepted_since_init = 0;
        self.confirmed = false;
        self.nis_next = 0;
        self.shape = Matrix3::identity();
        self.before_last = None;
    }
}

fn apply(s: &mut TargetState, dx: &SVector<f64, 12>) {
    s.position += dx.fixed_rows::<3>(0);
    s.velocity += dx.fixed_rows::<3>(3);
    s.orientation *= UnitQuaternion::from_scaled_axis(dx.fixed_rows::<3>(6).into_owned());
    s.angular_velocity += dx.fixed_rows::<3>(9);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi_square_quantiles() {
        // Tables: χ²₃(0.95) = 7.8147, χ²₃(0.999) = 16.2662, χ²₆(0.999) = 22.4577,
        // χ²₃₀₀(0.025) = 253.9122.
        assert!((chi_square_quantile(3, 0.95) - 7.8147).abs() < 1e-3);
        assert!((chi_square_quantile(3, 0.999) - 16.2662).abs() < 1e-3);
        assert!((chi_square_quantile(6, 0.999) - 22.4577).abs() < 1e-3);
        assert!((chi_square_quantile(300, 0.025) - 253.9122).abs() < 1e-2);
        assert!((normal_quantile(0.975) - 1.959964).abs() < 1e-6);
    }

    #[test]
    fn constant_velocity_target_is_learned_and_forecast() {
        let mut f = PoseEkf::new(EkfSettings::default());
        let v = Vector3::new(0.1, -0.05, 0.02);
        for k in 0..60 {
            let t = k as f64 / 30.0;
            let m = TargetMeasurement {
                t,
                position: v * t,
                position_cov: Matrix3::identity() * 1e-6,
                orientation: None,
            };
            f.update(&m);
        }
        let s = f.state().unwrap();
        assert!((s.velocity - v).norm() < 1e-3, "{:?}", s.velocity);
        let (p, cov) = f.forecast(s.t + 0.5).unwrap();
        assert!((p - v * (s.t + 0.5)).norm() < 1e-3);
        assert!(cov[(0, 0)] > s.covariance[(0, 0)]);
    }

    #[test]
    fn orientation_and_angular_velocity_are_tracked() {
        let mut f = PoseEkf::new(EkfSettings {
            orientation_noise: 0.01,
            ..EkfSettings::default()
        });
        let w = Vector3::new(0.0, 0.0, 0.8); // rad/s about body z
        for k in 0..90 {
            let t = k as f64 / 30.0;
            let q = UnitQuaternion::from_scaled_axis(w * t);
            let m = TargetMeasurement {
                t,
                position: Vector3::zeros(),
                position_cov: Matrix3::identity() * 1e-6,
                orientation: Some(q),
            };
            f.update(&m);
        }
        let s = f.state().unwrap();
        assert!(
            (s.angular_velocity - w).norm() < 0.02,
            "{:?}",
            s.angular_velocity
        );
        assert!(
            s.orientation
                .angle_to(&UnitQuaternion::from_scaled_axis(w * s.t))
                < 0.01
        );
    }

    fn meas(t: f64, p: Vector3<f64>, sigma: f64) -> TargetMeasurement {
        TargetMeasurement {
            t,
            position: p,
            position_cov: Matrix3::identity() * sigma * sigma,
            orientation: None,
        }
    }

    /// A track started on an outlier is re-initialized by the next
    /// consistent measurement instead of being dragged (and its velocity
    /// corrupted) towards it, and is not confirmed before `confirm_after`
    /// accepted measurements.
    #[test]
    fn an_outlying_first_measurement_does_not_start_a_runaway() {
        let mut f = PoseEkf::new(EkfSettings::default());
        let truth = Vector3::new(0.0, 0.44, 0.24);
        let outlier = truth + Vector3::new(0.0, 0.10, -0.06);
        assert_eq!(
            f.update(&meas(0.0, outlier, 0.01)),
            UpdateOutcome::Initialized
        );
        assert!(!f.confirmed());
        // The true hand, 12 cm away one frame later: 3.5 m/s, not a hand.
        assert_eq!(
            f.update(&meas(1.0 / 30.0, truth, 0.01)),
            UpdateOutcome::Initialized
        );
        let n = EkfSettings::default().confirm_after as usize;
        for k in 2..1 + n {
            assert!(!f.confirmed(), "confirmed after {} frames", k - 1);
            let o = f.update(&meas(k as f64 / 30.0, truth, 0.01));
            assert!(matches!(o, UpdateOutcome::Accepted { .. }), "{o:?}");
        }
        let o = f.update(&meas((1 + n) as f64 / 30.0, truth, 0.01));
        assert!(matches!(o, UpdateOutcome::Accepted { .. }), "{o:?}");
        assert!(f.confirmed());
        let s = f.state().unwrap();
        assert!((s.position - truth).norm() < 0.01, "{}", s.position);
        assert!(s.velocity.norm() < 0.3, "{}", s.velocity);
    }

    /// A confirmed track rejects a measurement whose update would imply a
    /// speed above `max_speed`, even when the gate would pass it.
    #[test]
    fn a_jump_no_hand_makes_is_rejected_by_a_confirmed_track() {
        let mut f = PoseEkf::new(EkfSettings {
            gate_probability: 1.0 - 1e-12,
            max_speed: 0.3,
            confirm_after: 3,
            ..EkfSettings::default()
        });
        for k in 0..5 {
            f.update(&meas(k as f64 / 30.0, Vector3::zeros(), 0.02));
        }
        assert!(f.confirmed());
        let jump = meas(5.0 / 30.0, Vector3::new(0.0, 0.0, 0.10), 0.02);
        // Without the speed limit the gate passes it, and the velocity jumps.
        let mut free = f.clone();
        free.settings.max_speed = f64::INFINITY;
        assert!(matches!(free.update(&jump), UpdateOutcome::Accepted { .. }));
        let vfree = free.state().unwrap().velocity.norm();
        assert!(vfree > f.settings.max_speed, "{vfree}");
        assert!(
            matches!(f.update(&jump), UpdateOutcome::Rejected { .. }),
            "a 0.1 m jump in one frame was accepted"
        );
        assert!(f.state().unwrap().velocity.norm() < 0.3);
    }

    /// An outlier inside the gate after a dropped frame kicks the velocity
    /// of a fast filter so far that the hand's next measurements fail the
    /// gate (the lock-out of `fast.toml` seed 18, eight-direction-fast: five
    /// rejected, the target carried 22 cm from the palm). The next
    /// measurement, which the filter as it was before the outlier accepts,
    /// takes the outlier back: for every depth outlier the gate passes, the
    /// hand's later measurements (one σ off the other way) are all accepted
    /// and the state ends on them. (Before, a 57 mm outlier locked out all
    /// six.)
    #[test]
    fn an_outlier_inside_the_gate_is_taken_back_by_the_next_measurement() {
        // A hand 0.3 m in front of a camera looking along x, moving along its
        // line of sight at 0.2 m/s: depth (x) measured to σ 1 cm (3 % of
        // the hand width), across the view to 1 mm.
        let v = Vector3::new(0.2, 0.0, 0.0);
        let truth = |k: usize| v * (k as f64 / 30.0);
        let along = |t: f64, p: Vector3<f64>, depth: f64| TargetMeasurement {
            t,
            position: p,
            position_cov: Matrix3::from_diagonal(&Vector3::new(depth * depth, 1e-6, 1e-6)),
            orientation: None,
        };
        let back = |mm: i32| -Vector3::x() * 0.01 * f64::from(mm.signum());
        let run = |mm: i32, f: &mut PoseEkf| -> Option<usize> {
            for k in 0..30 {
                f.update(&along(k as f64 / 30.0, truth(k), 0.01));
            }
            assert!(f.confirmed());
            // Frame 30 dropped; frame 31 an outlier `mm` along the depth (a
            // larger-looking hand: nearer, its depth better measured).
            let out = truth(31) + Vector3::x() * (mm as f64 * 1e-3);
            let o = f.update(&along(31.0 / 30.0, out, 0.0075));
            if !matches!(o, UpdateOutcome::Accepted { .. }) {
                return None;
            }
            // The hand's next measurements, one σ off the other way.
            let mut rejected = 0;
            for k in 32..38 {
                let o = f.update(&along(k as f64 / 30.0, truth(k) + back(mm), 0.01));
                rejected += matches!(o, UpdateOutcome::Rejected { .. }) as usize;
            }
            Some(rejected)
        };
        let (mut inside, mut taken) = (0, 0);
        for mm in (-80..=80).filter(|mm: &i32| mm.abs() >= 5) {
            let mut f = PoseEkf::new(EkfSettings::default());
            let Some(rejected) = run(mm, &mut f) else {
                continue;
            };
            inside += 1;
            taken += f.retractions();
            let s = f.state().unwrap();
            assert!(
                rejected == 0,
                "{mm} mm: {rejected} of 6 rejected after the outlier"
            );
            let to = (s.position - truth(37) - back(mm)).norm();
            assert!(to < 0.01, "{mm} mm: the state {to} m from the measurements");
        }
        assert!(inside >= 10, "only {inside} outliers inside the gate");
        assert!(taken > 0, "no outlier was taken back");
    }

    /// At most two measurements taken back in a row: a hand at rest whose lateral
    /// measurements (σ 1 mm) then alternate ±6 mm. A retraction used to keep
    /// its old snapshot, so every later measurement that failed the gate
    /// was tested against that snapshot, predicted further each time: seven
    /// were taken back in a row and the state jumped 12 mm every frame
    /// (found by review).
    #[test]
    fn retractions_do_not_chain_onto_an_old_state() {
        let cov = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-6, 1e-6));
        let at = |k: usize, y: f64| TargetMeasurement {
            t: k as f64 / 30.0,
            position: Vector3::new(0.3, y, 0.0),
            position_cov: cov,
            orientation: None,
        };
        let mut f = PoseEkf::new(EkfSettings::default());
        for k in 0..30 {
            f.update(&at(k, 0.0));
        }
        assert!(f.confirmed());
        let (mut last, mut in_a_row, mut longest) = (0, 0, 0);
        let mut jumps = 0;
        let mut y_prev = f.state().unwrap().position.y;
        for j in 0..14 {
            f.update(&at(30 + j, if j % 2 == 0 { 0.006 } else { -0.006 }));
            in_a_row = if f.retractions() > last {
                in_a_row + 1
            } else {
                0
            };
            longest = longest.max(in_a_row);
            last = f.retractions();
            let y = f.state().unwrap().position.y;
            jumps += ((y - y_prev).abs() > 0.008) as usize;
            y_prev = y;
        }
        assert!(
            longest <= MAX_RETRACTIONS_IN_A_ROW as usize,
            "{longest} measurements taken back in a row"
        );
        assert!(
            jumps <= 2,
            "the state jumped more than 8 mm in {jumps} frames"
        );
    }

    /// A young track whose innovations are inconsistent with its covariance
    /// (each passes the gate, their sum does not pass the chi-square test)
    /// is not confirmed after `confirm_after` accepted measurements (as it
    /// was before the NIS test: seed 9's runaway with 30 % outliers), and is
    /// once consistent measurements follow.
    #[test]
    fn a_track_with_inconsistent_innovations_is_not_confirmed() {
        let mut f = PoseEkf::new(EkfSettings::default());
        let n = EkfSettings::default().confirm_after as usize;
        // Scattered ±2.6 cm about the hand, stated σ 1 cm.
        for k in 0..=n {
            let x = if k % 2 == 0 { 0.026 } else { -0.026 };
            let o = f.update(&meas(k as f64 / 30.0, Vector3::new(x, 0.0, 0.0), 0.01));
            assert!(
                k == 0 || matches!(o, UpdateOutcome::Accepted { .. }),
                "{k}: {o:?}"
            );
        }
        assert!(!f.confirmed(), "confirmed on inconsistent innovations");
        let mut confirmed_at = None;
        for k in n + 1..n + 1 + 2 * n {
            f.update(&meas(k as f64 / 30.0, Vector3::zeros(), 0.01));
            if f.confirmed() {
                confirmed_at = Some(k);
                break;
            }
        }
        assert!(
            confirmed_at.is_some(),
            "never confirmed on consistent measurements"
        );
        let s = f.state().unwrap();
        assert!(s.position.norm() < 0.01, "{}", s.position);
    }
}

#[cfg(test)]
mod velocity_model_tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};
    use proptest::prelude::*;

    /// `∫₀^h g(s) g(s)ᵀ ds`, `g(s) = (τ(1 − e^{−s/τ}), e^{−s/τ})` (the
    /// response at `h` to a unit velocity impulse at `h − s`), by composite
    /// Gauss–Legendre quadrature (5 points on each of 2000 panels).
    fn quadrature(h: f64, tau: f64) -> Matrix2<f64> {
        let nodes = [
            (0.0, 128.0 / 225.0),
            (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
            (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
            (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
            (0.906_179_845_938_664, 0.236_926_885_056_189_1),
        ];
        let panels = 2000;
        let w = h / panels as f64;
        let mut m = Matrix2::zeros();
        for k in 0..panels {
            let mid = (k as f64 + 0.5) * w;
            for (x, wt) in nodes {
                let s = mid + 0.5 * w * x;
                let g = Vector2::new(-tau * (-s / tau).exp_m1(), (-s / tau).exp());
                m += g * g.transpose() * (0.5 * w * wt);
            }
        }
        m
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
    }

    #[test]
    fn process_noise_is_the_integral_of_the_kernel() {
        // h/τ from 1e-6 (series) through 0.5 (the switch) to 60 (asymptotes).
        for (h, tau) in [
            (1.0 / 30.0, 3.3e4),
            (1.0 / 30.0, 1.0),
            (0.3, 1.0),
            (0.5, 1.0),
            (0.5000001, 1.0),
            (0.7, 0.35),
            (2.0, 0.5),
            (3.0, 0.05),
        ] {
            let vm = VelocityModel::new(h, tau);
            let q = quadrature(h, tau);
            for (got, want, what) in [
                (vm.pp, q[(0, 0)], "pp"),
                (vm.pv, q[(0, 1)], "pv"),
                (vm.vv, q[(1, 1)], "vv"),
            ] {
                assert!(
                    rel(got, want) < 1e-11,
                    "h {h} τ {tau} {what}: {got:e} vs {want:e}"
                );
            }
            assert!(rel(vm.reach, -tau * (-h / tau).exp_m1()) < 1e-15);
            assert!(rel(vm.decay, (-h / tau).exp()) < 1e-15);
        }
    }

    #[test]
    fn a_long_correlation_time_is_the_constant_velocity_model() {
        let h = 0.04;
        let cv = VelocityModel::new(h, f64::INFINITY);
        assert_eq!(
            (cv.reach, cv.decay, cv.pp, cv.pv, cv.vv),
            (h, 1.0, h * h * h / 3.0, h * h / 2.0, h)
        );
        let ou = VelocityModel::new(h, 1e9);
        for (a, b) in [
            (ou.reach, cv.reach),
            (ou.pp, cv.pp),
            (ou.pv, cv.pv),
            (ou.vv, cv.vv),
        ] {
            assert!(rel(a, b) < 1e-9, "{a:e} vs {b:e}");
        }
        // Not a positive number: constant velocity too.
        for tau in [0.0, -1.0, f64::NAN] {
            assert_eq!(VelocityModel::new(h, tau), cv);
        }
    }

    #[test]
    fn the_series_and_the_closed_form_meet_at_the_switch() {
        for tau in [0.01, 1.0, 100.0] {
            let (a, b) = (
                VelocityModel::new(0.5 * tau * (1.0 - 1e-15), tau),
                VelocityModel::new(0.5 * tau, tau),
            );
            assert!(rel(a.pp, b.pp) < 1e-13, "τ {tau}: {:e} vs {:e}", a.pp, b.pp);
            let (a, b) = (
                VelocityModel::new(50.0 * tau, tau),
                VelocityModel::new(50.0 * tau * (1.0 + 1e-15), tau),
            );
            assert!(rel(a.pp, b.pp) < 1e-13 && rel(a.vv, b.vv) < 1e-13);
        }
        // A τ so small that h/τ overflows: finite, no 0·∞.
        let vm = VelocityModel::new(1.0, 1e-320);
        assert!([vm.reach, vm.decay, vm.pp, vm.pv, vm.vv]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0));
        // A τ so large that τ³ overflows: finite, the constant-velocity
        // model to rounding, also at h = 0.
        for tau in [1e103, 1e200, f64::MAX] {
            for h in [0.0, 1.0 / 30.0, 2.0] {
                let (vm, cv) = (
                    VelocityModel::new(h, tau),
                    VelocityModel::new(h, f64::INFINITY),
                );
                for (a, b) in [
                    (vm.reach, cv.reach),
                    (vm.decay, cv.decay),
                    (vm.pp, cv.pp),
                    (vm.pv, cv.pv),
                    (vm.vv, cv.vv),
                ] {
                    assert!(
                        a.is_finite() && (a - b).abs() <= 1e-15 * b.abs(),
                        "τ {tau:e} h {h}: {a:e} vs {b:e}"
                    );
                }
            }
        }
    }

    fn propagate(
        vm: &VelocityModel,
        x: Vector2<f64>,
        p: Matrix2<f64>,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        let f = Matrix2::new(1.0, vm.reach, 0.0, vm.decay);
        let q = Matrix2::new(vm.pp, vm.pv, vm.pv, vm.vv);
        (f * x, f * p * f.transpose() + q)
    }

    proptest! {
        /// The model is the exact discretization of a linear SDE, so
        /// predicting over h₁ then h₂ is predicting over h₁ + h₂ (mean and
        /// covariance), and the covariance it adds is positive semidefinite.
        #[test]
        fn predicting_in_two_steps_is_predicting_in_one(
            h1 in 1e-4f64..2.0,
            h2 in 1e-4f64..2.0,
            tau in prop_oneof![Just(f64::INFINITY), 0.02f64..50.0],
            p0 in 0.0f64..1.0,
            v0 in -2.0f64..2.0,
            spp in 1e-6f64..1e-2,
            svv in 1e-6f64..1.0,
            corr in -0.9f64..0.9,
        ) {
            let x = Vector2::new(p0, v0);
            let p = Matrix2::new(spp, corr * (spp * svv).sqrt(), corr * (spp * svv).sqrt(), svv);
            let (x1, p1) = propagate(&VelocityModel::new(h1, tau), x, p);
            let (x2, p2) = propagate(&VelocityModel::new(h2, tau), x1, p1);
            let (xd, pd) = propagate(&VelocityModel::new(h1 + h2, tau), x, p);
            prop_assert!((x2 - xd).abs().max() <= 1e-12 * (1.0 + xd.abs().max()));
            prop_assert!((p2 - pd).abs().max() <= 1e-11 * pd.abs().max(), "{p2} vs {pd}");
            let vm = VelocityModel::new(h1, tau);
            prop_assert!(vm.pp >= 0.0 && vm.vv >= 0.0);
            prop_assert!(vm.pp * vm.vv - vm.pv * vm.pv >= -1e-12 * vm.pp * vm.vv);
        }
    }

    /// `predict` moves the state's mean and covariance by the model:
    /// `p += reach·v`, `v ·= decay`, `P ← F P Fᵀ + q² Q` on each axis's
    /// (position, velocity) block.
    #[test]
    fn predict_follows_the_velocity_model() {
        let (tau, q) = (0.8, 0.06);
        let mut f = PoseEkf::new(EkfSettings {
            accel_noise: q,
            velocity_time_constant: tau,
            ..EkfSettings::default()
        });
        let cov = Matrix3::identity() * 1e-4;
        for (k, v) in [(0, 0.0), (1, 0.01), (2, 0.03)] {
            f.update(&TargetMeasurement {
                t: k as f64 / 30.0,
                position: Vector3::new(0.1 + v, 0.0, 0.5 - v),
                position_cov: cov,
                orientation: None,
            });
        }
        let s0 = *f.state().unwrap();
        assert!(s0.velocity.norm() > 0.1, "{}", s0.velocity);
        let h = 0.27;
        f.predict(s0.t + h);
        let s1 = *f.state().unwrap();
        let vm = VelocityModel::new(h, tau);
        assert!((s1.position - (s0.position + s0.velocity * vm.reach)).norm() < 1e-15);
        assert!((s1.velocity - s0.velocity * vm.decay).norm() < 1e-15);
        let fm = Matrix2::new(1.0, vm.reach, 0.0, vm.decay);
        let qm = Matrix2::new(vm.pp, vm.pv, vm.pv, vm.vv) * (q * q);
        for i in 0..3 {
            let block = |c: &SMatrix<f64, 12, 12>| {
                Matrix2::new(c[(i, i)], c[(i, 3 + i)], c[(3 + i, i)], c[(3 + i, 3 + i)])
            };
            let want = fm * block(&s0.covariance) * fm.transpose() + qm;
            assert!(
                (block(&s1.covariance) - want).abs().max() < 1e-15,
                "axis {i}"
            );
        }
    }

    #[test]
    fn the_forecast_carries_the_velocity_at_most_tau_far() {
        let tau = 0.8;
        let mut f = PoseEkf::new(EkfSettings {
            velocity_time_constant: tau,
            ..EkfSettings::default()
        });
        let v = Vector3::new(0.2, -0.1, 0.05);
        let cov = Matrix3::identity() * 1e-8;
        for k in 0..120 {
            let t = k as f64 / 30.0;
            f.update(&TargetMeasurement {
                t,
                position: Vector3::new(0.1, 0.0, 0.5) + v * t,
                position_cov: cov,
                orientation: None,
            });
        }
        let s = *f.state().unwrap();
        for h in [0.1, 0.5, 2.0, 100.0] {
            let (p, _) = f.forecast(s.t + h).unwrap();
            let want = s.position + s.velocity * tau * (1.0 - (-h / tau).exp());
            assert!((p - want).norm() < 1e-12, "h {h}: {p} vs {want}");
            assert!((p - s.position).norm() <= s.velocity.norm() * tau + 1e-12);
            assert!((f.velocity_reach(h) - tau * (1.0 - (-h / tau).exp())).abs() < 1e-15);
        }
        // The constant-velocity filter's reach is the time itself.
        assert_eq!(
            PoseEkf::new(EkfSettings::default()).velocity_reach(0.7),
            0.7
        );
    }

    /// Standard normal draws from a seeded SplitMix64 (Box–Muller).
    struct Normal(u64);
    impl Normal {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn next(&mut self) -> f64 {
            let u1 = self.uniform().max(1e-300);
            let u2 = self.uniform();
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        }
    }

    /// paper.toml's target filter, with the motion shape learned or not.
    fn hand_filter(shape: bool) -> PoseEkf {
        PoseEkf::new(EkfSettings {
            accel_noise: 0.06,
            velocity_time_constant: 1.0,
            initial_velocity_std: 0.05,
            motion_shape_time: if shape { 1.5 } else { f64::INFINITY },
            motion_shape_floor: 0.02,
            motion_shape_scale: 0.02,
            ..EkfSettings::default()
        })
    }

    /// Run `path` (position at t) at 30 Hz for `secs` through both filters
    /// with the same noise of covariance `r`; RMS error after 2 s, per world
    /// axis, of the off and on filters, and the on filter.
    fn run_both(
        path: impl Fn(f64) -> Vector3<f64>,
        r: Matrix3<f64>,
        secs: f64,
        seed: u64,
    ) -> ([f64; 3], [f64; 3], PoseEkf) {
        let (mut off, mut on) = (hand_filter(false), hand_filter(true));
        let l = r.cholesky().unwrap().l();
        let mut rng = Normal(seed);
        let (mut e_off, mut e_on, mut n) = ([0.0; 3], [0.0; 3], 0.0);
        for k in 0..(secs * 30.0) as usize {
            let t = k as f64 / 30.0;
            let noise = l * Vector3::new(rng.next(), rng.next(), rng.next());
            let m = TargetMeasurement {
                t,
                position: path(t) + noise,
                position_cov: r,
                orientation: None,
            };
            off.update(&m);
            on.update(&m);
            if t >= 2.0 {
                let (a, b) = (
                    off.state().unwrap().position - path(t),
                    on.state().unwrap().position - path(t),
                );
                for i in 0..3 {
                    e_off[i] += a[i] * a[i];
                    e_on[i] += b[i] * b[i];
                }
                n += 1.0;
            }
        }
        (
            e_off.map(|v| (v / n).sqrt()),
            e_on.map(|v| (v / n).sqrt()),
            on,
        )
    }

    /// A camera on the world x axis: depth σ 2 cm, lateral σ 0.5 mm.
    fn camera_noise() -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(
            0.02f64.powi(2),
            5e-4f64.powi(2),
            5e-4f64.powi(2),
        ))
    }

    #[test]
    fn a_hand_moving_across_the_view_is_averaged_longer_in_depth() {
        // circle-yz of paper.toml: 0.15 m/s on a 0.08 m circle at one depth.
        let w = 0.15 / 0.08;
        let circle = |t: f64| Vector3::new(0.25, 0.08 * (w * t).cos(), 0.4 + 0.08 * (w * t).sin());
        let (mut off, mut on) = ([0.0; 3], [0.0; 3]);
        for seed in 1..=8 {
            let (a, b, f) = run_both(circle, camera_noise(), 8.0, seed);
            for i in 0..3 {
                off[i] += a[i] / 8.0;
                on[i] += b[i] / 8.0;
            }
            // Depth keeps a fraction of the noise density (its spread
            // estimate is itself noisy: 45 frames' worth of 2 cm noise); the
            // image axes all of it.
            let a = f.motion_shape();
            assert!(a[(0, 0)] < 0.5, "{a}");
            assert!(
                (a[(1, 1)] - 1.0).abs() < 1e-12 && (a[(2, 2)] - 1.0).abs() < 1e-12,
                "{a}"
            );
        }
        assert!(on[0] < 0.7 * off[0], "depth RMS on {on:?} off {off:?}");
        for i in 1..3 {
            assert!(on[i] < 1.05 * off[i], "lateral RMS on {on:?} off {off:?}");
        }
    }

    #[test]
    fn a_hand_moving_along_the_line_of_sight_keeps_the_full_noise() {
        // eight-direction: ±4 cm along the depth axis in 3 s (spread 2.8 cm).
        let w = std::f64::consts::TAU / 3.0;
        let stroke = |t: f64| Vector3::new(0.25 + 0.04 * (w * t).sin(), 0.0, 0.4);
        let (mut off, mut on) = (0.0, 0.0);
        for seed in 1..=8 {
            let (a, b, f) = run_both(stroke, camera_noise(), 6.0, seed);
            off += a[0];
            on += b[0];
            assert!((f.motion_shape() - Matrix3::identity()).abs().max() < 0.2);
        }
        assert!(on < 1.03 * off, "depth RMS on {on} off {off}");
    }

    #[test]
    fn isotropic_noise_leaves_the_filter_unchanged() {
        let circle =
            |t: f64| Vector3::new(0.25, 0.08 * (2.0 * t).cos(), 0.4 + 0.08 * (2.0 * t).sin());
        let (mut off, mut on) = (hand_filter(false), hand_filter(true));
        let mut rng = Normal(7);
        for k in 0..240 {
            let t = k as f64 / 30.0;
            let m = TargetMeasurement {
                t,
                position: circle(t) + Vector3::new(rng.next(), rng.next(), rng.next()) * 0.01,
                position_cov: Matrix3::identity() * 1e-4,
                orientation: None,
            };
            assert_eq!(off.update(&m), on.update(&m));
            assert_eq!(off.state(), on.state(), "t {t}");
        }
        assert_eq!(on.motion_shape(), &Matrix3::identity());
    }

    #[test]
    fn a_new_track_starts_with_the_full_noise() {
        let w = 0.15 / 0.08;
        let circle = |t: f64| Vector3::new(0.25, 0.08 * (w * t).cos(), 0.4 + 0.08 * (w * t).sin());
        let (_, _, mut f) = run_both(circle, camera_noise(), 4.0, 3);
        assert!(f.motion_shape()[(0, 0)] < 0.1);
        // After a loss longer than `reinit_after` the next measurement
        // starts a new track, which knows nothing of the old motion.
        let m = TargetMeasurement {
            t: 10.0,
            position: circle(10.0),
            position_cov: camera_noise(),
            orientation: None,
        };
        assert_eq!(f.update(&m), UpdateOutcome::Initialized);
        assert_eq!(f.motion_shape(), &Matrix3::identity());
        f.reset();
        assert_eq!(f.motion_shape(), &Matrix3::identity());
    }

    proptest::proptest! {
        #[test]
        fn the_motion_shape_stays_between_the_floor_and_one(
            seed in 0u64..1_000_000,
            floor in 0.001f64..1.0,
            depth_std in 1e-4f64..0.2,
            axis in proptest::array::uniform3(-1.0f64..1.0),
        ) {
            let mut f = PoseEkf::new(EkfSettings {
                motion_shape_time: 0.5,
                motion_shape_floor: floor,
                motion_shape_scale: 0.02,
                ..EkfSettings::default()
            });
            let d = Vector3::from(axis).try_normalize(1e-3).unwrap_or_else(Vector3::x);
            let r = d * d.transpose() * depth_std.powi(2) + Matrix3::identity() * 1e-8;
            let mut rng = Normal(seed);
            let mut t = 0.0;
            for _ in 0..120 {
                t += 0.005 + 0.05 * rng.uniform();
                let p = Vector3::new(rng.next(), rng.next(), rng.next()) * 0.05;
                f.update(&TargetMeasurement { t, position: p, position_cov: r, orientation: None });
                let a = *f.motion_shape();
                proptest::prop_assert!((a - a.transpose()).abs().max() < 1e-12);
                let e = nalgebra::SymmetricEigen::new(a).eigenvalues;
                proptest::prop_assert!(e.min() >= floor.min(1.0) - 1e-9 && e.max() <= 1.0 + 1e-9, "{e}");
                proptest::prop_assert!(f.state().unwrap().covariance.iter().all(|v| v.is_finite()));
            }
        }
    }
}
