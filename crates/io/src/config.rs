//! The sinew configuration file (TOML): robot, camera, and later planner,
//! estimator and scenario sections.
//!
//! Every value is checked; the first invalid one is reported as a
//! [`ConfigError`] naming the file, line, column, key and reason. Unknown keys
//! are errors. Nothing here panics on user input.

pub use crate::locate::{ConfigError, Locator};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use sinew_models::{
    evenly_spaced, Convention, RigidTool, Robot, RobotSpec, SegmentSpec, SpecError, Tendon,
    TendonPccRobot,
};
use sinew_vision::camera::{CameraConfig, CameraMount, Intrinsics, VisionSettings};
use std::ops::Range;
use std::path::Path;
use toml::Spanned;

/// A validated configuration.
#[derive(Debug, Clone)]
pub struct Config {
    /// Name of the robot (free text).
    pub robot_name: String,
    /// The robot model.
    /// The robot model (its kind from `robot.kind`).
    pub robot: Robot,
    /// The camera, when configured.
    pub camera: Option<CameraConfig>,
    /// Palm measurement settings (`[vision]`, defaults when absent).
    pub vision: VisionSettings,
    /// Target filter settings (`[estimator]`, defaults when absent).
    pub estimator: sinew_core::estimator::EkfSettings,
    /// Closed-loop simulation settings (`[simulation]`, defaults when absent).
    pub simulation: crate::scenario::SimulationConfig,
    /// Scenarios (`[[scenario]]`).
    pub scenarios: Vec<crate::scenario::Scenario>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    robot: RawRobot,
    camera: Option<RawCamera>,
    vision: Option<RawVision>,
    estimator: Option<RawEstimator>,
    simulation: Option<Spanned<crate::scenario::RawSimulation>>,
    #[serde(default)]
    scenario: Vec<Spanned<crate::scenario::RawScenario>>,
    /// `[hardware]`: read and validated by `sinew-hardware`.
    #[allow(dead_code)]
    hardware: Option<toml::Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVision {
    nominal_hand_width: Option<Spanned<f64>>,
    pixel_noise: Option<Spanned<f64>>,
    hand_width_noise: Option<Spanned<f64>>,
    max_hand_speed: Option<Spanned<f64>>,
    hold_after: Option<Spanned<f64>>,
    max_extrapolation: Option<Spanned<f64>>,
    max_depth_std: Option<Spanned<f64>>,
    max_relative_depth_std: Option<Spanned<f64>>,
    acquire_speed: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEstimator {
    accel_noise: Option<Spanned<f64>>,
    velocity_time_constant: Option<Spanned<f64>>,
    angular_accel_noise: Option<Spanned<f64>>,
    orientation_noise: Option<Spanned<f64>>,
    initial_velocity_std: Option<Spanned<f64>>,
    gate_probability: Option<Spanned<f64>>,
    reinit_after: Option<Spanned<f64>>,
    max_consecutive_rejections: Option<Spanned<i64>>,
    max_speed: Option<Spanned<f64>>,
    confirm_after: Option<Spanned<i64>>,
    motion_shape_time: Option<Spanned<f64>>,
    motion_shape_floor: Option<Spanned<f64>>,
    motion_shape_scale: Option<Spanned<f64>>,
}

/// Largest accepted value of a `[vision]` or `[estimator]` setting.
pub const MAX_SETTING: f64 = 1e6;
/// Largest accepted |coordinate| of a position [m] or angle [rad] in a pose.
pub const MAX_POSE: f64 = 1e3;

/// A present value must be finite and > 0 (or ≥ 0 with `allow_zero`) and
/// at most [`MAX_SETTING`].
fn opt_positive(
    loc: &Locator,
    v: &Option<Spanned<f64>>,
    key: &str,
    default: f64,
    allow_zero: bool,
) -> Result<f64, ConfigError> {
    match v {
        None => Ok(default),
        Some(s) => {
            let x = *s.get_ref();
            if x > MAX_SETTING && x.is_finite() {
                Err(loc.invalid(
                    s.span(),
                    key,
                    format!("must be at most {MAX_SETTING:e}, got {x:?}"),
                ))
            } else if x.is_finite() && (x > 0.0 || (allow_zero && x == 0.0)) {
                Ok(x)
            } else {
                Err(loc.invalid(
                    s.span(),
                    key,
                    format!(
                        "must be a finite number {} 0, got {x}",
                        if allow_zero { "≥" } else { ">" }
                    ),
                ))
            }
        }
    }
}

fn vision(loc: &Locator, raw: &Option<RawVision>) -> Result<VisionSettings, ConfigError> {
    let d = VisionSettings::default();
    let Some(v) = raw else { return Ok(d) };
    Ok(VisionSettings {
        nominal_hand_width: opt_positive(
            loc,
            &v.nominal_hand_width,
            "vision.nominal_hand_width",
            d.nominal_hand_width,
            false,
        )?,
        pixel_noise: opt_positive(
            loc,
            &v.pixel_noise,
            "vision.pixel_noise",
            d.pixel_noise,
            false,
        )?,
        hand_width_noise: opt_positive(
            loc,
            &v.hand_width_noise,
            "vision.hand_width_noise",
            d.hand_width_noise,
            true,
        )?,
        max_depth_std: opt_positive(
            loc,
            &v.max_depth_std,
            "vision.max_depth_std",
            d.max_depth_std,
            false,
        )?,
        max_relative_depth_std: opt_positive(
            loc,
            &v.max_relative_depth_std,
            "vision.max_relative_depth_std",
            d.max_relative_depth_std,
            false,
        )?,
        forecast: sinew_vision::camera::ForecastLimits {
            max_hand_speed: opt_positive(
                loc,
                &v.max_hand_speed,
                "vision.max_hand_speed",
                d.forecast.max_hand_speed,
                false,
            )?,
            hold_after: opt_positive(
                loc,
                &v.hold_after,
                "vision.hold_after",
                d.forecast.hold_after,
                true,
            )?,
            max_extrapolation: opt_positive(
                loc,
                &v.max_extrapolation,
                "vision.max_extrapolation",
                d.forecast.max_extrapolation,
                true,
            )?,
            acquire_speed: opt_positive(
                loc,
                &v.acquire_speed,
                "vision.acquire_speed",
                d.forecast.acquire_speed,
                false,
            )?,
        },
    })
}

/// A time [s] that is positive, or `inf` (which means `inf_means`); absent:
/// `default`.
fn opt_time_or_inf(
    loc: &Locator,
    v: &Option<Spanned<f64>>,
    key: &str,
    inf_means: &str,
    default: f64,
) -> Result<f64, ConfigError> {
    match v {
        Some(v) if *v.get_ref() == f64::INFINITY => Ok(f64::INFINITY),
        Some(v) if !(*v.get_ref() > 0.0) => Err(loc.invalid(
            v.span(),
            key,
            format!(
                "must be a number > 0 [s] (inf: {inf_means}), got {}",
                v.get_ref()
            ),
        )),
        v => opt_positive(loc, v, key, default, false),
    }
}

fn estimator(
    loc: &Locator,
    raw: &Option<RawEstimator>,
) -> Result<sinew_core::estimator::EkfSettings, ConfigError> {
    let d = sinew_core::estimator::EkfSettings::default();
    let Some(e) = raw else { return Ok(d) };
    let gate = opt_positive(
        loc,
        &e.gate_probability,
        "estimator.gate_probability",
        d.gate_probability,
        false,
    )?;
    if gate >= 1.0 {
        let span = e.gate_probability.as_ref().map_or(0..0, |s| s.span());
        return Err(loc.invalid(
            span,
            "estimator.gate_probability",
            format!("must lie in (0, 1), got {gate}"),
        ));
    }
    let max_rej = match &e.max_consecutive_rejections {
        None => d.max_consecutive_rejections,
        Some(s) => u32::try_from(*s.get_ref())
            .ok()
            .filter(|n| *n >= 1)
            .ok_or_else(|| {
                loc.invalid(
                    s.span(),
                    "estimator.max_consecutive_rejections",
                    format!("must be a whole number ≥ 1, got {}", s.get_ref()),
                )
            })?,
    };
    let confirm_after = match &e.confirm_after {
        None => d.confirm_after,
        Some(s) => u32::try_from(*s.get_ref())
            .ok()
            .filter(|n| *n <= 1000)
            .ok_or_else(|| {
                loc.invalid(
                    s.span(),
                    "estimator.confirm_after",
                    format!("must be a whole number in [0, 1000], got {}", s.get_ref()),
                )
            })?,
    };
    Ok(sinew_core::estimator::EkfSettings {
        max_speed: opt_positive(loc, &e.max_speed, "estimator.max_speed", d.max_speed, false)?,
        confirm_after,
        accel_noise: opt_positive(
            loc,
            &e.accel_noise,
            "estimator.accel_noise",
            d.accel_noise,
            false,
        )?,
        // (`inf` is the constant-velocity model, as when absent.)
        velocity_time_constant: opt_time_or_inf(
            loc,
            &e.velocity_time_constant,
            "estimator.velocity_time_constant",
            "constant velocity",
            d.velocity_time_constant,
        )?,
        // (`inf`: the motion shape is not learned, as when absent.)
        motion_shape_time: opt_time_or_inf(
            loc,
            &e.motion_shape_time,
            "estimator.motion_shape_time",
            "isotropic process noise",
            d.motion_shape_time,
        )?,
        motion_shape_floor: {
            let f = opt_positive(
                loc,
                &e.motion_shape_floor,
                "estimator.motion_shape_floor",
                d.motion_shape_floor,
                false,
            )?;
            if f > 1.0 {
                let span = e.motion_shape_floor.as_ref().map_or(0..0, |s| s.span());
                return Err(loc.invalid(
                    span,
                    "estimator.motion_shape_floor",
                    format!("must be in (0, 1], got {f}"),
                ));
            }
            f
        },
        motion_shape_scale: opt_positive(
            loc,
            &e.motion_shape_scale,
            "estimator.motion_shape_scale",
            d.motion_shape_scale,
            false,
        )?,
        angular_accel_noise: opt_positive(
            loc,
            &e.angular_accel_noise,
            "estimator.angular_accel_noise",
            d.angular_accel_noise,
            false,
        )?,
        orientation_noise: opt_positive(
            loc,
            &e.orientation_noise,
            "estimator.orientation_noise",
            d.orientation_noise,
            false,
        )?,
        initial_velocity_std: opt_positive(
            loc,
            &e.initial_velocity_std,
            "estimator.initial_velocity_std",
            d.initial_velocity_std,
            false,
        )?,
        gate_probability: gate,
        reinit_after: opt_positive(
            loc,
            &e.reinit_after,
            "estimator.reinit_after",
            d.reinit_after,
            false,
        )?,
        max_consecutive_rejections: max_rej,
    })
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    name: Option<String>,
    kind: Option<Spanned<String>>,
    tool_length: Option<Spanned<f64>>,
    convention: Option<Spanned<String>>,
    base_position: Option<Spanned<Vec<f64>>>,
    base_rpy: Option<Spanned<Vec<f64>>>,
    segments: Spanned<Vec<RawSegment>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSegment {
    length: Spanned<f64>,
    kappa_max: Spanned<f64>,
    tendon_travel: Spanned<f64>,
    max_bending_rate: Spanned<f64>,
    tendon_radius: Option<Spanned<f64>>,
    tendon_count: Option<Spanned<i64>>,
    tendon_angle_offset: Option<Spanned<f64>>,
    tendons: Option<Spanned<Vec<RawTendon>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTendon {
    angle: f64,
    radius: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    mount: Spanned<String>,
    position: Option<Spanned<Vec<f64>>>,
    rpy: Option<Spanned<Vec<f64>>>,
    width: Spanned<i64>,
    height: Spanned<i64>,
    fx: Spanned<f64>,
    fy: Spanned<f64>,
    cx: Spanned<f64>,
    cy: Spanned<f64>,
    distortion: Option<Spanned<Vec<f64>>>,
}

fn vec3(
    loc: &Locator,
    v: &Option<Spanned<Vec<f64>>>,
    key: &str,
) -> Result<Vector3<f64>, ConfigError> {
    match v {
        None => Ok(Vector3::zeros()),
        Some(s) => {
            let x = s.get_ref();
            if x.len() != 3 {
                return Err(loc.invalid(
                    s.span(),
                    key,
                    format!("needs 3 numbers, got {}", x.len()),
                ));
            }
            if x.iter().any(|v| !v.is_finite()) {
                return Err(loc.invalid(s.span(), key, "must be finite"));
            }
            if x.iter().any(|v| v.abs() > MAX_POSE) {
                return Err(loc.invalid(
                    s.span(),
                    key,
                    format!("every number must lie in [-{MAX_POSE:e}, {MAX_POSE:e}], got {x:?}"),
                ));
            }
            Ok(Vector3::new(x[0], x[1], x[2]))
        }
    }
}

/// Pose from a position [m] and roll-pitch-yaw [rad], `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
fn pose(
    loc: &Locator,
    position: &Option<Spanned<Vec<f64>>>,
    rpy: &Option<Spanned<Vec<f64>>>,
    keys: [&str; 2],
) -> Result<Isometry3<f64>, ConfigError> {
    let p = vec3(loc, position, keys[0])?;
    let r = vec3(loc, rpy, keys[1])?;
    Ok(Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_euler_angles(r.x, r.y, r.z),
    ))
}

fn segment_spec(loc: &Locator, i: usize, s: &RawSegment) -> Result<SegmentSpec, ConfigError> {
    let key = |f: &str| format!("robot.segments[{i}].{f}");
    let tendons: Vec<Tendon> = match (&s.tendons, &s.tendon_radius) {
        (Some(t), None) => {
            for k in ["tendon_count", "tendon_angle_offset"] {
                let span = if k == "tendon_count" {
                    s.tendon_count.as_ref().map(|v| v.span())
                } else {
                    s.tendon_angle_offset.as_ref().map(|v| v.span())
                };
                if let Some(span) = span {
                    return Err(loc.invalid(span, key(k), "not allowed together with `tendons`"));
                }
            }
            t.get_ref()
                .iter()
                .map(|t| Tendon {
                    angle: t.angle,
                    radius: t.radius,
                })
                .collect()
        }
        (None, Some(r)) => {
            let count = match &s.tendon_count {
                None => 4,
                Some(c) => match usize::try_from(*c.get_ref()) {
                    Ok(n) if n <= 64 => n,
                    _ => {
                        return Err(loc.invalid(
                            c.span(),
                            key("tendon_count"),
                            format!("must be between 3 and 64, got {}", c.get_ref()),
                        ))
                    }
                },
            };
            let offset = match &s.tendon_angle_offset {
                None => std::f64::consts::FRAC_PI_4,
                Some(o) if o.get_ref().is_finite() => *o.get_ref(),
                Some(o) => {
                    return Err(loc.invalid(o.span(), key("tendon_angle_offset"), "must be finite"))
                }
            };
            evenly_spaced(count, *r.get_ref(), offset)
        }
        (Some(t), Some(_)) => {
            return Err(loc.invalid(
                t.span(),
                key("tendons"),
                "give either `tendons` or `tendon_radius` (with `tendon_count`), not both",
            ))
        }
        (None, None) => {
            return Err(loc.invalid(
                s.length.span(),
                format!("robot.segments[{i}]"),
                "needs `tendons` or `tendon_radius`",
            ))
        }
    };
    Ok(SegmentSpec {
        length: *s.length.get_ref(),
        tendons,
        kappa_max: *s.kappa_max.get_ref(),
        tendon_travel: *s.tendon_travel.get_ref(),
        max_bending_rate: *s.max_bending_rate.get_ref(),
    })
}

/// The span of a segment field named by a [`SpecError`].
fn segment_field_span(s: &RawSegment, field: &str) -> (Range<usize>, &'static str) {
    match field {
        "length" => (s.length.span(), "length"),
        "kappa_max" => (s.kappa_max.span(), "kappa_max"),
        "tendon_travel" => (s.tendon_travel.span(), "tendon_travel"),
        "max_bending_rate" => (s.max_bending_rate.span(), "max_bending_rate"),
        _ => match (&s.tendons, &s.tendon_radius, &s.tendon_count) {
            (Some(t), _, _) => (t.span(), "tendons"),
            (None, _, Some(c)) if field == "count" => (c.span(), "tendon_count"),
            (None, Some(r), _) => (r.span(), "tendon_radius"),
            _ => (s.length.span(), "tendons"),
        },
    }
}

/// The robot of `[robot]`, of the kind `robot.kind` names (the registry of
/// kinds is [`Robot`]; a new kind is one more arm here).
fn robot(loc: &Locator, raw: &RawRobot) -> Result<Robot, ConfigError> {
    let kind = raw
        .kind
        .as_ref()
        .map_or(Robot::KINDS[0], |k| k.get_ref().as_str());
    let tool = match (kind, &raw.tool_length) {
        ("tendon-pcc", None) => None,
        ("tendon-pcc-tool", Some(l)) => {
            if !(l.get_ref().is_finite() && (0.0..=100.0).contains(l.get_ref())) {
                return Err(loc.invalid(
                    l.span(),
                    "robot.tool_length",
                    format!(
                        "must be a finite number ≥ 0 [m], at most 100, got {:?}",
                        l.get_ref()
                    ),
                ));
            }
            Some(*l.get_ref())
        }
        ("tendon-pcc-tool", None) => {
            let span = raw.kind.as_ref().map_or(0..0, |k| k.span());
            return Err(loc.invalid(
                span,
                "robot.tool_length",
                "kind \"tendon-pcc-tool\" needs `tool_length` [m]",
            ));
        }
        ("tendon-pcc", Some(l)) => {
            return Err(loc.invalid(
                l.span(),
                "robot.tool_length",
                "only kind \"tendon-pcc-tool\" has a tool",
            ))
        }
        (other, _) => {
            let span = raw.kind.as_ref().map_or(0..0, |k| k.span());
            return Err(loc.invalid(
                span,
                "robot.kind",
                format!(
                    "unknown robot kind {other:?}; known kinds: {:?}",
                    Robot::KINDS
                ),
            ));
        }
    };
    let pcc = tendon_pcc(loc, raw)?;
    Ok(match tool {
        None => Robot::TendonPcc(pcc),
        Some(length) => Robot::TendonPccTool(RigidTool::new(pcc, length)),
    })
}

fn tendon_pcc(loc: &Locator, raw: &RawRobot) -> Result<TendonPccRobot, ConfigError> {
    let convention = match &raw.convention {
        None => Convention::TorsionFree,
        Some(c) => match c.get_ref().as_str() {
            "torsion-free" => Convention::TorsionFree,
            "paper-eq10" => Convention::PaperEq10,
            other => {
                return Err(loc.invalid(
                    c.span(),
                    "robot.convention",
                    format!("unknown convention {other:?}; use \"torsion-free\" or \"paper-eq10\""),
                ))
            }
        },
    };
    let base = pose(
        loc,
        &raw.base_position,
        &raw.base_rpy,
        ["robot.base_position", "robot.base_rpy"],
    )?;
    let segs = raw.segments.get_ref();
    if segs.is_empty() {
        return Err(loc.invalid(
            raw.segments.span(),
            "robot.segments",
            "a robot needs at least one segment",
        ));
    }
    let segments = segs
        .iter()
        .enumerate()
        .map(|(i, s)| segment_spec(loc, i, s))
        .collect::<Result<Vec<_>, _>>()?;
    TendonPccRobot::new(RobotSpec {
        segments,
        base,
        convention,
    })
    .map_err(|e| match e {
        SpecError::Segment {
            segment,
            field,
            reason,
        } => {
            // A too-small tendon count written as shorthand points at `tendon_count`.
            let field = if reason.starts_with("needs at least 3") {
                "count"
            } else {
                field
            };
            let (span, name) = segment_field_span(&segs[segment], field);
            loc.invalid(span, format!("robot.segments[{segment}].{name}"), reason)
        }
        SpecError::NoSegments => loc.invalid(raw.segments.span(), "robot.segments", e.to_string()),
        SpecError::Base => loc.invalid(raw.segments.span(), "robot.base_position", e.to_string()),
    })
}

fn camera(loc: &Locator, c: &RawCamera) -> Result<CameraConfig, ConfigError> {
    let mount = match c.mount.get_ref().as_str() {
        "tip" => CameraMount::Tip,
        "world" => CameraMount::World,
        other => {
            return Err(loc.invalid(
                c.mount.span(),
                "camera.mount",
                format!("unknown mount {other:?}; use \"tip\" or \"world\""),
            ))
        }
    };
    let pose = pose(loc, &c.position, &c.rpy, ["camera.position", "camera.rpy"])?;
    let px = |v: &Spanned<i64>, key: &str| -> Result<u32, ConfigError> {
        match u32::try_from(*v.get_ref()) {
            Ok(n) if n > 0 && n <= 100_000 => Ok(n),
            _ => Err(loc.invalid(
                v.span(),
                key,
                format!(
                    "must be a positive pixel count ≤ 100000, got {}",
                    v.get_ref()
                ),
            )),
        }
    };
    let focal = |v: &Spanned<f64>, key: &str| -> Result<f64, ConfigError> {
        let x = *v.get_ref();
        if x.is_finite() && x > 0.0 && x <= 1e7 {
            Ok(x)
        } else {
            Err(loc.invalid(
                v.span(),
                key,
                format!("must be a finite number > 0 [px], at most 1e7, got {x:?}"),
            ))
        }
    };
    let finite = |v: &Spanned<f64>, key: &str| -> Result<f64, ConfigError> {
        let x = *v.get_ref();
        if x.is_finite() && x.abs() <= 1e7 {
            Ok(x)
        } else {
            Err(loc.invalid(
                v.span(),
                key,
                format!("must be finite, within ±1e7 px, got {x:?}"),
            ))
        }
    };
    let mut distortion = [0.0; 5];
    if let Some(d) = &c.distortion {
        let v = d.get_ref();
        if !(v.len() == 4 || v.len() == 5) {
            return Err(loc.invalid(
                d.span(),
                "camera.distortion",
                format!(
                    "needs [k1, k2, p1, p2] or [k1, k2, p1, p2, k3], got {} numbers",
                    v.len()
                ),
            ));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(loc.invalid(d.span(), "camera.distortion", "must be finite"));
        }
        if v.iter().any(|x| x.abs() > 100.0) {
            return Err(loc.invalid(
                d.span(),
                "camera.distortion",
                format!("every coefficient must lie in [-100, 100], got {v:?}"),
            ));
        }
        distortion[..v.len()].copy_from_slice(v);
    }
    Ok(CameraConfig {
        mount,
        pose,
        intrinsics: Intrinsics {
            width: px(&c.width, "camera.width")?,
            height: px(&c.height, "camera.height")?,
            fx: focal(&c.fx, "camera.fx")?,
            fy: focal(&c.fy, "camera.fy")?,
            cx: finite(&c.cx, "camera.cx")?,
            cy: finite(&c.cy, "camera.cy")?,
            distortion,
        },
    })
}

impl Config {
    /// Parse and validate configuration text; `file` is used in messages.
    pub fn from_str(text: &str, file: &Path) -> Result<Config, ConfigError> {
        let loc = Locator::new(file, text);
        let raw: RawFile = loc.parse()?;
        let simulation = crate::scenario::simulation(&loc, &raw.simulation)?;
        let camera = raw.camera.as_ref().map(|c| camera(&loc, c)).transpose()?;
        // A scenario without a `camera` key uses the configured mount.
        let world_camera = camera
            .as_ref()
            .filter(|c| c.mount == CameraMount::World)
            .map(|c| c.pose);
        Ok(Config {
            robot_name: raw.robot.name.clone().unwrap_or_else(|| "robot".into()),
            robot: robot(&loc, &raw.robot)?,
            vision: vision(&loc, &raw.vision)?,
            estimator: estimator(&loc, &raw.estimator)?,
            scenarios: crate::scenario::scenarios(
                &loc,
                &raw.scenario,
                simulation.control_rate,
                world_camera,
            )?,
            camera,
            simulation,
        })
    }

    /// Read, parse and validate a configuration file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        Config::from_str(&text, path)
    }
}
