//! `[simulation]` and `[[scenario]]` sections: the closed-loop simulation of
//! the paper's experiments (see the README for the schema).

use crate::locate::{ConfigError, Locator};
use crate::waypoints::Waypoints;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::Deserialize;
use sinew_core::planner::{HessianMode, MAX_ITERATIONS as MAX_SQP_ITERATIONS};
use toml::Spanned;

/// Camera noise: configurable, seeded, deterministic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Landmark noise [px] (independent per landmark and axis).
    pub pixel_std: f64,
    /// Frame-to-frame relative jitter of the apparent hand size (depth error).
    pub width_jitter: f64,
    /// Probability that a frame has no detection.
    pub drop_probability: f64,
    /// Probability of an outlier: the apparent hand size off by a factor in
    /// `outlier_scale` (a depth jump, as from a mis-measured hand width).
    pub outlier_probability: f64,
    /// Range of the outlier size factor (below or above 1 at random).
    pub outlier_scale: (f64, f64),
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            pixel_std: 2.0,
            width_jitter: 0.03,
            drop_probability: 0.02,
            outlier_probability: 0.01,
            outlier_scale: (1.3, 1.6),
        }
    }
}

/// Plane of a planar palm motion, spanned by two world axes or by any two
/// orthonormal directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Plane {
    /// y and z (vertical, facing x).
    Yz,
    /// x and y (horizontal).
    Xy,
    /// x and z (vertical, facing y).
    Xz,
    /// Spanned by two orthonormal world directions `(u, v)` (`plane_axes`;
    /// the second is made orthogonal to the first when parsed).
    Axes(Vector3<f64>, Vector3<f64>),
}

impl Plane {
    /// The two in-plane unit vectors.
    pub fn axes(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Plane::Yz => (Vector3::y(), Vector3::z()),
            Plane::Xy => (Vector3::x(), Vector3::y()),
            Plane::Xz => (Vector3::x(), Vector3::z()),
            Plane::Axes(u, v) => (*u, *v),
        }
    }
}

/// What the palm does in a scenario.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// Eight-direction following: the robot bends towards `directions`
    /// azimuths in turn; in each, the palm moves forward and back along the
    /// tip camera's depth axis with `amplitude` [m] and `period` [s].
    Depth {
        /// Number of directions (8 in the paper).
        directions: usize,
        /// Bending angle of each segment towards the direction [rad].
        bend: f64,
        /// Camera-to-palm distance at rest [m].
        distance: f64,
        /// Half stroke along the depth axis [m].
        amplitude: f64,
        /// Period of the stroke [s].
        period: f64,
    },
    /// A circle of `radius` [m] about `centre` [m] in `plane`, at `speed` [m/s].
    Circle {
        /// Plane.
        plane: Plane,
        /// Centre [m, world].
        centre: Vector3<f64>,
        /// Radius [m].
        radius: f64,
        /// Path speed [m/s].
        speed: f64,
    },
    /// A figure eight (Lissajous 1:2) of half-width `size` [m] in `plane`,
    /// with peak speed `speed` [m/s].
    Figure8 {
        /// Plane.
        plane: Plane,
        /// Centre [m, world].
        centre: Vector3<f64>,
        /// Half-width [m].
        size: f64,
        /// Peak path speed [m/s].
        speed: f64,
    },
    /// Through waypoints at given times (`waypoints` with `times` or
    /// `speed`, or a `csv` file of `t,x,y,z`).
    Path(Waypoints),
}

/// A second hand in view for part of a run (`second_hand = { start,
/// length, position, velocity, hand }`): a distractor the tracker must not
/// follow instead of the first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondHand {
    /// Time it enters the view, from the start of each run [s].
    pub start: f64,
    /// How long it stays [s].
    pub length: f64,
    /// Its palm centre when it enters [m, world].
    pub position: Vector3<f64>,
    /// Its velocity [m/s, world] (constant).
    pub velocity: Vector3<f64>,
    /// Right hand (`hand = "right"`, the first hand's handedness) or left.
    pub right: bool,
}

/// A palm turning back and forth (`rotation = { axis, amplitude, period
/// }`): its orientation is the start orientation turned by
/// `amplitude·sin(2πt/period)` about the world `axis`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PalmRotation {
    /// Axis [world].
    pub axis: Unit<Vector3<f64>>,
    /// Amplitude [rad].
    pub amplitude: f64,
    /// Period [s].
    pub period: f64,
}

/// A camera placement for a scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScenarioCamera {
    /// The configured tip-mounted camera.
    Tip,
    /// A world-fixed camera at this pose (world ← camera); intrinsics from `[camera]`.
    World(Isometry3<f64>),
}

/// One scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name (used by `--scenario`).
    pub name: String,
    /// Palm motion.
    pub motion: Motion,
    /// Duration [s] (for `Depth`: per direction).
    pub duration: f64,
    /// Camera.
    pub camera: ScenarioCamera,
    /// The target is the palm moved back by this distance along the approach
    /// axis (the camera's depth axis at the start) [m].
    pub standoff: f64,
    /// Occlusion bursts `(start, length)` [s] from the start of each run:
    /// frames captured then do not show the (first) hand; a second hand in
    /// view is still in them (`occlusions = [[start, length], …]`).
    pub occlusions: Vec<(f64, f64)>,
    /// A second hand entering the view.
    pub second_hand: Option<SecondHand>,
    /// The palm turning back and forth.
    pub rotation: Option<PalmRotation>,
}

/// Smallest accepted control (and camera) rate [Hz].
pub const MIN_CONTROL_RATE: f64 = 0.1;
/// Largest accepted control (and camera) rate [Hz].
pub const MAX_CONTROL_RATE: f64 = 1000.0;
/// Largest accepted scenario duration [s] (per direction for `depth`).
pub const MAX_DURATION: f64 = 1e6;
/// Largest accepted number of control steps of one scenario (all its runs):
/// 10⁸ steps (about five weeks of simulated time at 30 Hz). It bounds the
/// run time; memory does not grow with the step count.
pub const MAX_SCENARIO_STEPS: f64 = 1e8;
/// Largest accepted camera latency [s].
pub const MAX_LATENCY: f64 = 10.0;
/// Largest accepted planning deadline [ms].
pub const MAX_DEADLINE_MS: f64 = 60_000.0;

impl Scenario {
    /// Number of runs (directions of a `depth` scenario, else 1).
    pub fn runs(&self) -> usize {
        match self.motion {
            Motion::Depth { directions, .. } => directions,
            _ => 1,
        }
    }

    /// Control steps of one run at `control_rate` [Hz] with the duration
    /// scaled by `scale` (≤ 1): at least 2.
    pub fn steps_per_run(&self, control_rate: f64, scale: f64) -> usize {
        (self.duration * scale * control_rate).round().max(2.0) as usize
    }

    /// Check that the scenario's step count at `control_rate` stays within
    /// [`MAX_SCENARIO_STEPS`]; the reason otherwise. `check` (through
    /// config validation) and `simulate` both call this.
    pub fn check_steps(&self, control_rate: f64) -> Result<(), String> {
        let steps = (self.duration * control_rate).round().max(2.0) * self.runs() as f64;
        if steps.is_finite() && steps <= MAX_SCENARIO_STEPS {
            Ok(())
        } else {
            Err(format!(
                "duration × control_rate × runs = {steps:.3e} control steps; at most {MAX_SCENARIO_STEPS:.0e} are accepted"
            ))
        }
    }
}

/// Planner weights for the simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimWeights {
    /// `W_a` (all coordinates).
    pub accel: f64,
    /// `W_p` (all axes).
    pub align: f64,
    /// `W_v` (all coordinates).
    pub vel: f64,
    /// λ1.
    pub lambda_align: f64,
    /// λ2.
    pub lambda_vel: f64,
    /// Weight of the visibility cost for a tip camera (0: off): the camera
    /// is kept facing the palm ([`sinew_core::terms::Visibility`]).
    pub visibility: f64,
}

/// The `[simulation]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationConfig {
    /// Control (and camera) rate [Hz]; the planner's node spacing is its inverse.
    pub control_rate: f64,
    /// Planning horizon T_w.
    pub horizon: usize,
    /// QP backend.
    pub solver: String,
    /// SQP iterations per step (real-time iteration); `None`: to convergence.
    pub rti_iterations: Option<usize>,
    /// Cap on SQP iterations of a step that iterates to convergence
    /// (`PlannerSettings::max_iter`; default 30). A step that reaches it
    /// ends `iteration-limit` and is counted.
    pub max_iter: usize,
    /// The QP Hessian (`hessian = "exact" | "gauss-newton"`), in both modes;
    /// `None`: the planner's defaults, exact when converging and
    /// Gauss-Newton in real-time iteration (`PlannerSettings::rti_hessian`).
    pub hessian: Option<HessianMode>,
    /// Planning deadline per step [s] (a miss is counted; the plan is still used).
    pub deadline: f64,
    /// Actuator first-order time constant [s].
    pub actuator_lag: f64,
    /// Plant model mismatch: segment lengths and tendon radii off by this fraction.
    pub model_mismatch: f64,
    /// Time excluded from the error metrics at the start [s].
    pub warmup: f64,
    /// Camera latency [s].
    pub latency: f64,
    /// A stalled camera: no frame arrives from `start` for `length` [s] of
    /// each run (`camera_stall = [start, length]`; `None`: never).
    pub camera_stall: Option<(f64, f64)>,
    /// Camera noise.
    pub noise: NoiseModel,
    /// Planner weights.
    pub weights: SimWeights,
    /// `ε_terminal` [m].
    pub terminal_tolerance: f64,
    /// The terminal ball's radius grows to this many standard deviations of
    /// the forecast at the window's end (the largest principal one of its
    /// position covariance) where that exceeds `terminal_tolerance`
    /// (0: never; `terminal_sigma` in `[simulation]`).
    pub terminal_sigma: f64,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        SimulationConfig {
            control_rate: 30.0,
            horizon: 20,
            solver: "stage".into(),
            rti_iterations: None,
            max_iter: 30,
            hessian: None,
            deadline: 1.0 / 30.0,
            actuator_lag: 0.03,
            model_mismatch: 0.0,
            warmup: 0.5,
            latency: 0.03,
            camera_stall: None,
            noise: NoiseModel::default(),
            weights: SimWeights {
                accel: 1e-4,
                align: 1.0,
                vel: 1.0,
                lambda_align: 1e3,
                lambda_vel: 0.1,
                visibility: 0.0,
            },
            terminal_tolerance: 0.01,
            terminal_sigma: 0.0,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSimulation {
    control_rate: Option<f64>,
    horizon: Option<i64>,
    solver: Option<String>,
    rti_iterations: Option<i64>,
    max_iter: Option<i64>,
    hessian: Option<String>,
    deadline_ms: Option<f64>,
    actuator_lag: Option<f64>,
    model_mismatch: Option<f64>,
    warmup: Option<f64>,
    latency: Option<f64>,
    camera_stall: Option<Vec<f64>>,
    pixel_noise: Option<f64>,
    hand_width_jitter: Option<f64>,
    drop_probability: Option<f64>,
    outlier_probability: Option<f64>,
    weights: Option<RawSimWeights>,
    terminal_tolerance: Option<f64>,
    terminal_sigma: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSimWeights {
    accel: Option<f64>,
    align: Option<f64>,
    vel: Option<f64>,
    lambda_align: Option<f64>,
    lambda_vel: Option<f64>,
    visibility: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScenario {
    name: String,
    kind: String,
    duration: f64,
    camera: Option<String>,
    camera_position: Option<Vec<f64>>,
    camera_rpy: Option<Vec<f64>>,
    standoff: Option<f64>,
    plane: Option<String>,
    centre: Option<Vec<f64>>,
    radius: Option<f64>,
    size: Option<f64>,
    speed: Option<f64>,
    directions: Option<i64>,
    bend: Option<f64>,
    distance: Option<f64>,
    amplitude: Option<f64>,
    period: Option<f64>,
    plane_axes: Option<Vec<Vec<f64>>>,
    waypoints: Option<Vec<Vec<f64>>>,
    times: Option<Vec<f64>>,
    csv: Option<String>,
    repeat: Option<bool>,
    occlusions: Option<Vec<Vec<f64>>>,
    second_hand: Option<RawSecondHand>,
    rotation: Option<RawRotation>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSecondHand {
    start: f64,
    length: f64,
    position: Vec<f64>,
    velocity: Option<Vec<f64>>,
    hand: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRotation {
    axis: Vec<f64>,
    amplitude: f64,
    period: f64,
}

/// The scenario kinds.
const KINDS: &[&str] = &["depth", "circle", "figure8", "path"];

/// An accepted range of a number and how to say it.
type Bound = (f64, f64, &'static str);
const POSITIVE: Bound = (f64::MIN_POSITIVE, 1e9, "a finite number > 0, at most 1e9");
const NONNEG: Bound = (0.0, 1e9, "a finite number ≥ 0, at most 1e9");
const PROBABILITY: Bound = (0.0, 1.0, "a probability in [0, 1]");

/// `v` if present and within `bound`, `default` if absent, else an error at `span`.
fn bounded(
    loc: &Locator,
    span: &std::ops::Range<usize>,
    key: String,
    v: Option<f64>,
    default: f64,
    (lo, hi, what): Bound,
) -> Result<f64, ConfigError> {
    match v {
        None => Ok(default),
        Some(v) if v.is_finite() && v >= lo && v <= hi => Ok(v),
        Some(v) => Err(loc.invalid(span.clone(), key, format!("must be {what}, got {v:?}"))),
    }
}

pub(crate) fn simulation(
    loc: &Locator,
    raw: &Option<Spanned<RawSimulation>>,
) -> Result<SimulationConfig, ConfigError> {
    let mut s = SimulationConfig::default();
    let Some(raw) = raw else { return Ok(s) };
    let span = raw.span();
    let r = raw.get_ref();
    let get = |v: Option<f64>, key: &str, d: f64, bound: Bound| {
        bounded(loc, &span, format!("simulation.{key}"), v, d, bound)
    };
    let nonneg = |v, key, d| get(v, key, d, NONNEG);
    let prob = |v, key, d| get(v, key, d, PROBABILITY);
    s.control_rate = get(
        r.control_rate,
        "control_rate",
        s.control_rate,
        (
            MIN_CONTROL_RATE,
            MAX_CONTROL_RATE,
            "a rate in [0.1, 1000] Hz",
        ),
    )?;
    s.deadline = 1.0 / s.control_rate;
    if let Some(h) = r.horizon {
        s.horizon = usize::try_from(h)
            .ok()
            .filter(|h| (1..=500).contains(h))
            .ok_or_else(|| {
                loc.invalid(
                    span.clone(),
                    "simulation.horizon",
                    format!("must be a whole number from 1 to 500, got {h}"),
                )
            })?;
    }
    if let Some(v) = &r.solver {
        s.solver = v.clone();
    }
    if let Some(n) = r.rti_iterations {
        s.rti_iterations = match usize::try_from(n) {
            Ok(0) => None,
            Ok(n) if n <= MAX_SQP_ITERATIONS => Some(n),
            _ => {
                return Err(loc.invalid(
                    span.clone(),
                    "simulation.rti_iterations",
                    format!(
                        "must be a whole number from 0 (iterate to convergence) to {MAX_SQP_ITERATIONS}, got {n}"
                    ),
                ))
            }
        };
    }
    if let Some(n) = r.max_iter {
        s.max_iter = usize::try_from(n)
            .ok()
            .filter(|n| (1..=MAX_SQP_ITERATIONS).contains(n))
            .ok_or_else(|| {
                loc.invalid(
                    span.clone(),
                    "simulation.max_iter",
                    format!("must be a whole number from 1 to {MAX_SQP_ITERATIONS}, got {n}"),
                )
            })?;
    }
    if let Some(h) = &r.hessian {
        s.hessian = Some(
            crate::window::hessian_mode(h)
                .map_err(|reason| loc.invalid(span.clone(), "simulation.hessian", reason))?,
        );
    }
    s.deadline = get(
        r.deadline_ms,
        "deadline_ms",
        s.deadline * 1e3,
        (
            f64::MIN_POSITIVE,
            MAX_DEADLINE_MS,
            "a time in (0, 60000] ms",
        ),
    )? * 1e-3;
    s.actuator_lag = nonneg(r.actuator_lag, "actuator_lag", s.actuator_lag)?;
    s.model_mismatch = get(
        r.model_mismatch,
        "model_mismatch",
        0.0,
        (-0.5, 0.5, "a fraction in [-0.5, 0.5]"),
    )?;
    s.warmup = nonneg(r.warmup, "warmup", s.warmup)?;
    s.latency = get(
        r.latency,
        "latency",
        s.latency,
        (0.0, MAX_LATENCY, "a time in [0, 10] s"),
    )?;
    if let Some(v) = &r.camera_stall {
        let bad = |why: String| loc.invalid(span.clone(), "simulation.camera_stall", why);
        let [start, length] = v[..] else {
            return Err(bad(format!(
                "must be [start, length] in s, got {} numbers",
                v.len()
            )));
        };
        for (what, x) in [("start", start), ("length", length)] {
            if !(x.is_finite() && (0.0..=MAX_DURATION).contains(&x)) {
                return Err(bad(format!(
                    "{what} must be a time in [0, 1e6] s, got {x:?}"
                )));
            }
        }
        s.camera_stall = Some((start, length));
    }
    s.noise.pixel_std = nonneg(r.pixel_noise, "pixel_noise", s.noise.pixel_std)?;
    s.noise.width_jitter = nonneg(
        r.hand_width_jitter,
        "hand_width_jitter",
        s.noise.width_jitter,
    )?;
    s.noise.drop_probability = prob(
        r.drop_probability,
        "drop_probability",
        s.noise.drop_probability,
    )?;
    s.noise.outlier_probability = prob(
        r.outlier_probability,
        "outlier_probability",
        s.noise.outlier_probability,
    )?;
    s.terminal_tolerance = nonneg(
        r.terminal_tolerance,
        "terminal_tolerance",
        s.terminal_tolerance,
    )?;
    s.terminal_sigma = nonneg(r.terminal_sigma, "terminal_sigma", s.terminal_sigma)?;
    if let Some(w) = &r.weights {
        s.weights.accel = nonneg(w.accel, "weights.accel", s.weights.accel)?;
        s.weights.align = nonneg(w.align, "weights.align", s.weights.align)?;
        s.weights.vel = nonneg(w.vel, "weights.vel", s.weights.vel)?;
        s.weights.lambda_align = nonneg(
            w.lambda_align,
            "weights.lambda_align",
            s.weights.lambda_align,
        )?;
        s.weights.lambda_vel = nonneg(w.lambda_vel, "weights.lambda_vel", s.weights.lambda_vel)?;
        s.weights.visibility = nonneg(w.visibility, "weights.visibility", s.weights.visibility)?;
    }
    Ok(s)
}

fn vec3(
    loc: &Locator,
    span: &std::ops::Range<usize>,
    key: &str,
    v: &Option<Vec<f64>>,
    d: Vector3<f64>,
) -> Result<Vector3<f64>, ConfigError> {
    match v {
        None => Ok(d),
        Some(v) => point(v).map_err(|why| loc.invalid(span.clone(), key, why)),
    }
}

/// The keys of a `[[scenario]]` that only some kinds take: (key, set?,
/// the kinds it applies to).
fn kind_keys(r: &RawScenario) -> [(&'static str, bool, &'static [&'static str]); 15] {
    const MOVING: &[&str] = &["circle", "figure8"];
    const DEPTH: &[&str] = &["depth"];
    const PATH: &[&str] = &["path"];
    [
        ("plane", r.plane.is_some(), MOVING),
        ("plane_axes", r.plane_axes.is_some(), MOVING),
        ("centre", r.centre.is_some(), MOVING),
        ("speed", r.speed.is_some(), &["circle", "figure8", "path"]),
        ("waypoints", r.waypoints.is_some(), PATH),
        ("times", r.times.is_some(), PATH),
        ("csv", r.csv.is_some(), PATH),
        ("repeat", r.repeat.is_some(), PATH),
        ("radius", r.radius.is_some(), &["circle"]),
        ("size", r.size.is_some(), &["figure8"]),
        ("directions", r.directions.is_some(), DEPTH),
        ("bend", r.bend.is_some(), DEPTH),
        ("distance", r.distance.is_some(), DEPTH),
        ("amplitude", r.amplitude.is_some(), DEPTH),
        ("period", r.period.is_some(), DEPTH),
    ]
}

/// Parse the `[[scenario]]` tables. `world_camera`: the `[camera]` pose
/// when it is world-mounted (the camera of a scenario without a `camera`
/// key; otherwise that is the tip camera).
pub(crate) fn scenarios(
    loc: &Locator,
    raw: &[Spanned<RawScenario>],
    control_rate: f64,
    world_camera: Option<Isometry3<f64>>,
) -> Result<Vec<Scenario>, ConfigError> {
    let mut out: Vec<Scenario> = Vec::new();
    for (i, rs) in raw.iter().enumerate() {
        let span = rs.span();
        let r = rs.get_ref();
        let key = |k: &str| format!("scenario[{i}].{k}");
        // A key the kind does not use is a mistake, not something to ignore.
        for (k, set, kinds) in kind_keys(r) {
            if set && !kinds.contains(&r.kind.as_str()) && KINDS.contains(&r.kind.as_str()) {
                return Err(loc.invalid(
                    span.clone(),
                    key(k),
                    format!(
                        "does not apply to a {:?} scenario (only to {})",
                        r.kind,
                        kinds.join(", ")
                    ),
                ));
            }
        }
        let pos = |v: Option<f64>, k: &str, d: f64| bounded(loc, &span, key(k), v, d, POSITIVE);
        if r.name.is_empty() || r.name == "all" || out.iter().any(|s| s.name == r.name) {
            return Err(loc.invalid(
                span.clone(),
                key("name"),
                format!(
                    "must be unique, non-empty and not \"all\", got {:?}",
                    r.name
                ),
            ));
        }
        let duration = bounded(
            loc,
            &span,
            key("duration"),
            Some(r.duration),
            1.0,
            (f64::MIN_POSITIVE, MAX_DURATION, "a time in (0, 1e6] s"),
        )?;
        let plane = match r.plane.as_deref() {
            _ if r.plane_axes.is_some() => {
                if r.plane.is_some() {
                    return Err(loc.invalid(
                        span.clone(),
                        key("plane_axes"),
                        "give `plane` or `plane_axes`, not both",
                    ));
                }
                plane_axes(r.plane_axes.as_deref().unwrap_or_default())
                    .map_err(|why| loc.invalid(span.clone(), key("plane_axes"), why))?
            }
            None | Some("yz") => Plane::Yz,
            Some("xy") => Plane::Xy,
            Some("xz") => Plane::Xz,
            Some(p) => {
                return Err(loc.invalid(
                    span.clone(),
                    key("plane"),
                    format!("unknown plane {p:?}; use \"yz\", \"xy\" or \"xz\""),
                ))
            }
        };
        let centre = vec3(
            loc,
            &span,
            &key("centre"),
            &r.centre,
            Vector3::new(0.25, 0.0, 0.4),
        )?;
        let motion = match r.kind.as_str() {
            "depth" => Motion::Depth {
                directions: match r.directions {
                    None => 8,
                    Some(n) if (1..=64).contains(&n) => n as usize,
                    Some(n) => {
                        return Err(loc.invalid(
                            span.clone(),
                            key("directions"),
                            format!("must be 1 to 64, got {n}"),
                        ))
                    }
                },
                bend: pos(r.bend, "bend", 0.35)?,
                distance: pos(r.distance, "distance", 0.3)?,
                amplitude: pos(r.amplitude, "amplitude", 0.04)?,
                period: pos(r.period, "period", 3.0)?,
            },
            "circle" => Motion::Circle {
                plane,
                centre,
                radius: pos(r.radius, "radius", 0.08)?,
                speed: pos(r.speed, "speed", 0.1)?,
            },
            "figure8" => Motion::Figure8 {
                plane,
                centre,
                size: pos(r.size, "size", 0.06)?,
                speed: pos(r.speed, "speed", 0.1)?,
            },
            "path" => Motion::Path(path(loc, &span, i, r)?),
            k => {
                return Err(loc.invalid(
                    span.clone(),
                    key("kind"),
                    format!(
                        "unknown kind {k:?}; use \"depth\", \"circle\", \"figure8\" or \"path\""
                    ),
                ))
            }
        };
        let camera = match r.camera.as_deref() {
            None if r.camera_position.is_none() && r.camera_rpy.is_none() => match world_camera {
                Some(pose) => ScenarioCamera::World(pose),
                None => ScenarioCamera::Tip,
            },
            Some("tip") if world_camera.is_some() => return Err(loc.invalid(
                span.clone(),
                key("camera"),
                "[camera] is world-mounted (mount = \"world\"); a tip scenario needs a tip camera",
            )),
            Some("tip") if r.camera_position.is_none() && r.camera_rpy.is_none() => {
                ScenarioCamera::Tip
            }
            Some("world") | None => {
                let p = vec3(
                    loc,
                    &span,
                    &key("camera_position"),
                    &r.camera_position,
                    Vector3::new(0.9, 0.0, 0.4),
                )?;
                let rpy = vec3(
                    loc,
                    &span,
                    &key("camera_rpy"),
                    &r.camera_rpy,
                    Vector3::new(
                        -std::f64::consts::FRAC_PI_2,
                        0.0,
                        std::f64::consts::FRAC_PI_2,
                    ),
                )?;
                ScenarioCamera::World(Isometry3::from_parts(
                    Translation3::from(p),
                    UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z),
                ))
            }
            Some("tip") => return Err(loc.invalid(
                span.clone(),
                key(if r.camera_position.is_some() {
                    "camera_position"
                } else {
                    "camera_rpy"
                }),
                "a tip camera takes its pose from [camera]; remove camera_position and camera_rpy",
            )),
            Some(c) => {
                return Err(loc.invalid(
                    span.clone(),
                    key("camera"),
                    format!("unknown camera {c:?}; use \"tip\" or \"world\""),
                ))
            }
        };
        let standoff = bounded(
            loc,
            &span,
            key("standoff"),
            r.standoff,
            0.0,
            (0.0, 2.0, "a distance in [0, 2] m"),
        )?;
        let occlusions = match &r.occlusions {
            None => Vec::new(),
            Some(list) => {
                intervals(list).map_err(|why| loc.invalid(span.clone(), key("occlusions"), why))?
            }
        };
        let second_hand = r
            .second_hand
            .as_ref()
            .map(|h| {
                second_hand(h).map_err(|why| loc.invalid(span.clone(), key("second_hand"), why))
            })
            .transpose()?;
        let rotation = r
            .rotation
            .as_ref()
            .map(|h| rotation(h).map_err(|why| loc.invalid(span.clone(), key("rotation"), why)))
            .transpose()?;
        let scenario = Scenario {
            name: r.name.clone(),
            motion,
            duration,
            camera,
            standoff,
            occlusions,
            second_hand,
            rotation,
        };
        scenario
            .check_steps(control_rate)
            .map_err(|reason| loc.invalid(span.clone(), key("duration"), reason))?;
        out.push(scenario);
    }
    Ok(out)
}

/// `plane_axes = [[u], [v]]`: two directions, the second made orthogonal to
/// the first, both unit.
fn plane_axes(v: &[Vec<f64>]) -> Result<Plane, String> {
    let [u, w] = v else {
        return Err(format!(
            "needs two directions [[ux, uy, uz], [vx, vy, vz]], got {} entries",
            v.len()
        ));
    };
    let (u, w) = (direction(u)?, direction(w)?);
    let w = w - u * u.dot(&w);
    if w.norm() < 1e-6 {
        return Err("the two directions are parallel: they must span a plane".into());
    }
    Ok(Plane::Axes(u, w.normalize()))
}

/// A unit direction from three finite numbers, not all zero.
fn direction(v: &[f64]) -> Result<Vector3<f64>, String> {
    let d = point(v).map_err(|why| format!("a direction {why}"))?;
    if d.norm() < 1e-9 {
        Err(format!("a direction must not be zero, got {v:?}"))
    } else {
        Ok(d.normalize())
    }
}

/// A position [m] (or any 3-vector) from three finite numbers within ±1e3.
fn point(v: &[f64]) -> Result<Vector3<f64>, String> {
    match v {
        [x, y, z] if v.iter().all(|c| c.is_finite() && c.abs() <= 1e3) => {
            Ok(Vector3::new(*x, *y, *z))
        }
        _ => Err(format!("needs 3 finite numbers within ±1e3, got {v:?}")),
    }
}

/// Whether `[start, length]` [s] is an interval of a run: start in
/// [0, 1e6], length in (0, 1e6].
fn valid_interval(start: f64, length: f64) -> bool {
    (0.0..=MAX_DURATION).contains(&start) && length > 0.0 && length <= MAX_DURATION
}

/// Most occlusion bursts of a scenario.
pub const MAX_OCCLUSIONS: usize = 10_000;

/// `[[start, length], …]` [s]: starts in [0, 1e6], lengths in (0, 1e6].
fn intervals(list: &[Vec<f64>]) -> Result<Vec<(f64, f64)>, String> {
    if list.len() > MAX_OCCLUSIONS {
        return Err(format!(
            "at most {MAX_OCCLUSIONS} bursts, got {}",
            list.len()
        ));
    }
    list.iter()
        .enumerate()
        .map(|(k, v)| match v[..] {
            [start, length] if valid_interval(start, length) => Ok((start, length)),
            _ => Err(format!(
                "burst {k} must be [start, length] in s (start in [0, 1e6], length in (0, 1e6]), got {v:?}"
            )),
        })
        .collect()
}

fn second_hand(h: &RawSecondHand) -> Result<SecondHand, String> {
    if !valid_interval(h.start, h.length) {
        return Err(format!(
            "start must be in [0, 1e6] s and length in (0, 1e6] s, got start {:?}, length {:?}",
            h.start, h.length
        ));
    }
    Ok(SecondHand {
        start: h.start,
        length: h.length,
        position: point(&h.position).map_err(|why| format!("position {why}"))?,
        velocity: match &h.velocity {
            None => Vector3::zeros(),
            Some(v) => point(v).map_err(|why| format!("velocity {why}"))?,
        },
        right: match h.hand.as_deref() {
            None | Some("right") => true,
            Some("left") => false,
            Some(o) => return Err(format!("hand must be \"right\" or \"left\", got {o:?}")),
        },
    })
}

fn rotation(r: &RawRotation) -> Result<PalmRotation, String> {
    let axis = Unit::new_normalize(direction(&r.axis).map_err(|e| format!("axis: {e}"))?);
    if !(r.amplitude.is_finite() && (0.0..=std::f64::consts::PI).contains(&r.amplitude)) {
        return Err(format!(
            "amplitude must be an angle in [0, π] rad, got {:?}",
            r.amplitude
        ));
    }
    if !(r.period.is_finite() && r.period >= 1e-3 && r.period <= MAX_DURATION) {
        return Err(format!(
            "period must be a time in [1e-3, 1e6] s, got {:?}",
            r.period
        ));
    }
    Ok(PalmRotation {
        axis,
        amplitude: r.amplitude,
        period: r.period,
    })
}

/// The waypoints of a `kind = "path"` scenario: `waypoints` with `times`
/// or `speed`, or `csv` (relative to the configuration's directory).
fn path(
    loc: &Locator,
    span: &std::ops::Range<usize>,
    i: usize,
    r: &RawScenario,
) -> Result<Waypoints, ConfigError> {
    let key = |k: &str| format!("scenario[{i}].{k}");
    let err = |k: &str, why: String| loc.invalid(span.clone(), key(k), why);
    let repeat = r.repeat.unwrap_or(false);
    match (&r.waypoints, &r.csv) {
        (Some(_), Some(_)) => Err(err("csv", "give `waypoints` or `csv`, not both".into())),
        (None, None) => Err(err(
            "kind",
            "a path needs `waypoints` (with `times` or `speed`) or `csv`".into(),
        )),
        (Some(list), None) => {
            if list.len() > crate::waypoints::MAX_WAYPOINTS {
                return Err(err(
                    "waypoints",
                    format!("at most {} waypoints", crate::waypoints::MAX_WAYPOINTS),
                ));
            }
            let points = list
                .iter()
                .enumerate()
                .map(|(k, v)| point(v).map_err(|why| format!("waypoint {k} {why}")))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|why| err("waypoints", why))?;
            match (&r.times, r.speed) {
                (Some(_), Some(_)) => Err(err("speed", "give `times` or `speed`, not both".into())),
                (None, None) => Err(err(
                    "waypoints",
                    "needs `times` (one per waypoint) or a `speed`".into(),
                )),
                (Some(times), None) => {
                    Waypoints::new(points, times.clone(), repeat).map_err(|why| err("times", why))
                }
                (None, Some(speed)) => {
                    let speed = bounded(
                        loc,
                        span,
                        key("speed"),
                        Some(speed),
                        0.1,
                        (
                            crate::waypoints::MIN_SPEED,
                            1e3,
                            "a speed in [1e-6, 1e3] m/s",
                        ),
                    )?;
                    // (The speed itself is checked above.)
                    Waypoints::with_speed(points, speed, repeat)
                        .map_err(|why| err("waypoints", why))
                }
            }
        }
        (None, Some(file)) => {
            for (k, set) in [("times", r.times.is_some()), ("speed", r.speed.is_some())] {
                if set {
                    return Err(err(k, "the csv gives the times; remove this key".into()));
                }
            }
            let base = loc.file().parent().unwrap_or(std::path::Path::new(""));
            let path = base.join(file);
            let (times, points) = crate::waypoints::read_csv(&path)?;
            Waypoints::new(points, times, repeat)
                .map_err(|why| err("csv", format!("{}: {why}", path.display())))
        }
    }
}
