//! Closed-loop simulation of the whole system (paper Sec. IV): synthetic
//! hand → camera (tip-mounted or fixed) → landmark frames → the same palm
//! and EKF code as live input → forecast → SQP planner → robot plant →
//! camera pose. The frame source and the command sink are traits
//! ([`FrameSource`], [`CommandSink`]), so a live run can put a camera stream
//! and tendon hardware in their place without touching [`run`].

use crate::core::estimator::Estimator;
use crate::core::planner::{PlanStatus, Planner, PlannerSettings, WarmStart};
use crate::core::qp::QpSolver;
use crate::core::window::{Weights, Window};
use crate::core::KinematicModel;
use crate::io::camera::camera_pose;
use crate::io::config::{CameraConfig, CameraMount, Config};
use crate::io::intent::IntentPipeline;
use crate::io::landmarks::Frame;
use crate::io::metrics::{motion_stats, MotionStats};
use crate::io::scenario::{Motion, Scenario, ScenarioCamera, SimulationConfig};
use crate::io::synth::{FrameFate, SyntheticCamera};
use crate::models::{RobotSpec, SegmentSpec, TendonPccRobot};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::collections::VecDeque;
use std::time::Duration;

/// Where landmark frames come from.
pub trait FrameSource {
    /// The camera is at `world_from_camera` (robot at `q`) at time `t`:
    /// push every frame that has arrived by `t` into `out`.
    fn poll(&mut self, t: f64, world_from_camera: &Isometry3<f64>, q: &[f64], out: &mut Vec<Frame>);
    /// Frames lost so far (no detection).
    fn dropped(&self) -> usize;
}

/// Where joint commands go.
pub trait CommandSink {
    /// Apply the configuration command `u` for the next `dt` seconds.
    fn apply(&mut self, u: &[f64], dt: f64);
    /// The measured configuration.
    fn state(&self) -> &[f64];
}

/// A scenario's true palm motion.
#[derive(Debug, Clone)]
pub struct PalmPath {
    motion: Motion,
    origin: Vector3<f64>,
    axis: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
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
    queue: VecDeque<(f64, Frame)>,
    dropped: usize,
    /// Frames that carried an injected outlier.
    pub outliers: usize,
}

impl FrameSource for SyntheticHand {
    fn poll(
        &mut self,
        t: f64,
        world_from_camera: &Isometry3<f64>,
        q: &[f64],
        out: &mut Vec<Frame>,
    ) {
        let cam_palm = world_from_camera.inverse() * self.path.pose(t);
        let (frame, fate) = self.camera.frame(t, &cam_palm, Some(q.to_vec()));
        match fate {
            FrameFate::Dropped => self.dropped += 1,
            FrameFate::Outlier => self.outliers += 1,
            FrameFate::Detected => {}
        }
        self.queue.push_back((t + self.latency, frame));
        while self
            .queue
            .front()
            .is_some_and(|(arrival, _)| *arrival <= t + 1e-9)
        {
            if let Some((_, f)) = self.queue.pop_front() {
                out.push(f);
            }
        }
    }

    fn dropped(&self) -> usize {
        self.dropped
    }
}

/// The robot plant: a PCC model (possibly mismatched) whose configuration
/// follows the command with a first-order lag and the rate limits (the
/// velocity is scaled as a whole, so a feasible command keeps it feasible).
pub struct SimulatedRobot {
    /// The plant's own model.
    pub model: TendonPccRobot,
    q: Vec<f64>,
    tau: f64,
    rate: Vec<f64>,
}

impl SimulatedRobot {
    /// A plant at configuration `q0`.
    pub fn new(model: TendonPccRobot, q0: &[f64], tau: f64) -> Self {
        let mut rate = vec![0.0; model.dof()];
        model.rate_limits(&mut rate);
        SimulatedRobot {
            model,
            q: q0.to_vec(),
            tau,
            rate,
        }
    }
}

impl CommandSink for SimulatedRobot {
    fn apply(&mut self, u: &[f64], dt: f64) {
        let steps = 10;
        let h = dt / steps as f64;
        for _ in 0..steps {
            let mut scale: f64 = 1.0;
            let v: Vec<f64> = self
                .q
                .iter()
                .zip(u)
                .map(|(q, u)| {
                    if self.tau > 0.0 {
                        (u - q) / self.tau
                    } else {
                        (u - q) / h
                    }
                })
                .collect();
            for (vi, r) in v.iter().zip(&self.rate) {
                if vi.abs() * scale > *r {
                    scale = r / vi.abs();
                }
            }
            for (q, vi) in self.q.iter_mut().zip(&v) {
                *q += vi * scale * h;
            }
        }
    }

    fn state(&self) -> &[f64] {
        &self.q
    }
}

/// A copy of `robot` with segment lengths and tendon radii scaled by `1 + f`.
pub fn mismatched(robot: &TendonPccRobot, f: f64) -> TendonPccRobot {
    let segments: Vec<SegmentSpec> = robot
        .segment_specs()
        .map(|s| {
            let mut s = s.clone();
            s.length *= 1.0 + f;
            s.tendons.iter_mut().for_each(|t| t.radius *= 1.0 + f);
            s
        })
        .collect();
    TendonPccRobot::new(RobotSpec {
        segments,
        base: *robot.base(),
        convention: robot.convention(),
    })
    .unwrap_or_else(|_| robot.clone())
}

/// One logged control step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLog {
    /// Time [s].
    pub t: f64,
    /// Actual tip position (plant model) [m].
    pub tip: Vector3<f64>,
    /// Filtered target used by the planner [m].
    pub target: Vector3<f64>,
    /// True target (from the true palm) [m].
    pub truth: Vector3<f64>,
    /// Configuration [rad].
    pub q: Vec<f64>,
    /// Planning time [s].
    pub plan_time: f64,
    /// Planner status.
    pub status: PlanStatus,
}

/// Statistics of a scenario (Tables I and II).
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioResult {
    /// Name.
    pub name: String,
    /// Control steps.
    pub steps: usize,
    /// Planning time median, p99, max [µs].
    pub plan_time_us: [f64; 3],
    /// Tip error against the filtered target: mean, RMS, max [cm].
    pub error_cm: [f64; 3],
    /// Tip error against the true target: mean, RMS, max [cm].
    pub true_error_cm: [f64; 3],
    /// Largest error against the filtered target as % of the robot length.
    pub relative_error_pct: f64,
    /// Mean |d/dt| of the segments' bending angles [deg/s].
    pub avg_angular_velocity_deg_s: f64,
    /// Steps with a limit violated (plan or plant).
    pub violations: usize,
    /// Steps whose plan relaxed the terminal constraint.
    pub relaxed_steps: usize,
    /// Steps whose planning exceeded the deadline.
    pub deadline_misses: usize,
    /// Camera frames without a detection.
    pub dropped_frames: usize,
    /// Gate rejections in the filter.
    pub rejected: usize,
    /// Raw and filtered target statistics (Table I).
    pub filter: Option<(MotionStats, MotionStats)>,
    /// Raw target samples (t, p) for plots.
    pub raw: Vec<(f64, Vector3<f64>)>,
    /// Filtered target samples (t, p) for plots.
    pub filtered: Vec<(f64, Vector3<f64>)>,
    /// Per-step log.
    pub log: Vec<StepLog>,
}

fn stats3(v: &[f64]) -> [f64; 3] {
    if v.is_empty() {
        return [0.0; 3];
    }
    let n = v.len() as f64;
    [
        v.iter().sum::<f64>() / n,
        (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        v.iter().cloned().fold(0.0, f64::max),
    ]
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let k = ((v.len() - 1) as f64 * p).round() as usize;
    v[k]
}

/// Pool per-run statistics (runs of equal length): mean speeds, pooled
/// standard deviations, largest changes.
fn combine(runs: &[(MotionStats, MotionStats)]) -> Option<(MotionStats, MotionStats)> {
    if runs.is_empty() {
        return None;
    }
    let pool = |pick: &dyn Fn(&(MotionStats, MotionStats)) -> MotionStats| {
        let mut out = [crate::io::metrics::AxisStats::default(); 3];
        let n = runs.len() as f64;
        for (a, o) in out.iter_mut().enumerate() {
            o.avg_speed = runs.iter().map(|r| pick(r)[a].avg_speed).sum::<f64>() / n;
            o.speed_std = (runs
                .iter()
                .map(|r| pick(r)[a].speed_std.powi(2))
                .sum::<f64>()
                / n)
                .sqrt();
            o.max_velocity_change = runs
                .iter()
                .map(|r| pick(r)[a].max_velocity_change)
                .fold(0.0, f64::max);
        }
        out
    };
    Some((pool(&|r| r.0), pool(&|r| r.1)))
}

/// Why a scenario cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The configuration lacks something the scenario needs.
    #[error("{0}")]
    Config(String),
}

struct Setup {
    camera: CameraConfig,
    path: PalmPath,
    q0: Vec<f64>,
    /// Target = palm − standoff·axis.
    axis: Vector3<f64>,
    standoff: f64,
}

/// Plan repeatedly towards a fixed target from `q` (teleporting along the
/// plan) until the tip stops moving: an inverse-kinematics start pose.
fn settle(
    robot: &TendonPccRobot,
    solver: &str,
    target: Vector3<f64>,
    q: &[f64],
    sim: &SimulationConfig,
) -> Vec<f64> {
    let Some(backend) = crate::solvers::by_name(solver) else {
        return q.to_vec();
    };
    let horizon = 10;
    let n = robot.dof();
    let mut w = window(n, horizon, sim, q, q, &vec![target; horizon + 1]);
    let Ok(mut p) = Planner::new(
        robot.clone(),
        backend,
        horizon,
        PlannerSettings::default().with_warm_start(WarmStart::Cold),
    ) else {
        return q.to_vec();
    };
    let mut q = q.to_vec();
    for _ in 0..20 {
        if p.plan(&w).is_err() {
            break;
        }
        q = p.node(horizon).to_vec();
        w.q_prev.copy_from_slice(&q);
        w.q_current.copy_from_slice(&q);
        let tip = robot
            .tip_pose(&q)
            .map(|t| t.translation.vector)
            .unwrap_or(target);
        if (tip - target).norm() < 1e-5 {
            break;
        }
    }
    q
}

fn window(
    n: usize,
    horizon: usize,
    sim: &SimulationConfig,
    q_prev: &[f64],
    q: &[f64],
    targets: &[Vector3<f64>],
) -> Window {
    let w = &sim.weights;
    Window {
        dt: 1.0 / sim.control_rate,
        q_prev: q_prev.to_vec(),
        q_current: q.to_vec(),
        targets: targets[..horizon + 1].to_vec(),
        weights: Weights::uniform(n, w.accel, w.align, w.vel, w.lambda_align, w.lambda_vel),
        terminal_tolerance: sim.terminal_tolerance,
    }
}

/// Start pose, camera and palm path of one run (`direction` for `Depth`).
fn setup(cfg: &Config, sc: &Scenario, direction: usize, solver: &str) -> Result<Setup, SimError> {
    let robot = &cfg.robot;
    let base_camera = cfg.camera.clone().ok_or_else(|| {
        SimError::Config("the simulation needs a [camera] section (intrinsics)".into())
    })?;
    let n = robot.dof();
    let face = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    match (&sc.motion, sc.camera) {
        (
            Motion::Depth {
                directions,
                bend,
                distance,
                ..
            },
            cam,
        ) => {
            let camera = match cam {
                ScenarioCamera::Tip => CameraConfig {
                    mount: CameraMount::Tip,
                    ..base_camera
                },
                ScenarioCamera::World(pose) => CameraConfig {
                    mount: CameraMount::World,
                    pose,
                    ..base_camera
                },
            };
            let beta = std::f64::consts::TAU * direction as f64 / *directions as f64;
            let q0: Vec<f64> = (0..n / 2)
                .flat_map(|_| [bend * beta.cos(), bend * beta.sin()])
                .collect();
            let wc = camera_pose(&camera, robot, &q0)
                .ok_or_else(|| SimError::Config("camera pose".into()))?;
            let axis = wc.rotation * Vector3::z();
            let origin = wc.translation.vector;
            let tip = robot
                .tip_pose(&q0)
                .map_err(|e| SimError::Config(e.to_string()))?
                .translation
                .vector;
            let path = PalmPath {
                motion: sc.motion.clone(),
                origin,
                axis,
                rotation: wc.rotation * face,
            };
            // The target starts at the tip: standoff = palm-to-tip along the axis.
            let standoff = (origin + axis * *distance - tip).dot(&axis);
            Ok(Setup {
                camera,
                path,
                q0,
                axis,
                standoff,
            })
        }
        (_, cam) => {
            let camera = match cam {
                ScenarioCamera::Tip => CameraConfig {
                    mount: CameraMount::Tip,
                    ..base_camera
                },
                ScenarioCamera::World(pose) => CameraConfig {
                    mount: CameraMount::World,
                    pose,
                    ..base_camera
                },
            };
            let straight = vec![0.0; n];
            let wc = camera_pose(&camera, robot, &straight)
                .ok_or_else(|| SimError::Config("camera pose".into()))?;
            let axis = wc.rotation * Vector3::z();
            let path = PalmPath {
                motion: sc.motion.clone(),
                origin: Vector3::zeros(),
                axis,
                rotation: wc.rotation * face,
            };
            let target0 = path.position(0.0) - axis * sc.standoff;
            let guess: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 0.3 } else { 0.0 }).collect();
            let q0 = settle(robot, solver, target0, &guess, &cfg.simulation);
            Ok(Setup {
                camera,
                path,
                q0,
                axis,
                standoff: sc.standoff,
            })
        }
    }
}

/// Run one scenario. `duration_scale` shortens it (tests); `progress` is
/// called after every step with (done, total).
pub fn run(
    cfg: &Config,
    sc: &Scenario,
    solver: &str,
    seed: u64,
    duration_scale: f64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ScenarioResult, SimError> {
    let sim = &cfg.simulation;
    let runs = match sc.motion {
        Motion::Depth { directions, .. } => directions,
        _ => 1,
    };
    let dt = 1.0 / sim.control_rate;
    let steps_per_run = ((sc.duration * duration_scale) / dt).round().max(2.0) as usize;
    let total = runs * steps_per_run;
    let n = cfg.robot.dof();
    let horizon = sim.horizon;
    let backend: Box<dyn QpSolver> = crate::solvers::by_name(solver).ok_or_else(|| {
        SimError::Config(format!(
            "unknown solver {solver:?}; this build has {:?}",
            crate::solvers::available()
        ))
    })?;
    let mut settings = PlannerSettings::default().with_warm_start(WarmStart::Shift);
    settings.rti_iterations = sim.rti_iterations;
    let mut planner = Planner::new(cfg.robot.clone(), backend, horizon, settings)
        .map_err(|e| SimError::Config(e.to_string()))?;
    let plant_model = mismatched(&cfg.robot, sim.model_mismatch);
    let mut result = ScenarioResult {
        name: sc.name.clone(),
        steps: 0,
        plan_time_us: [0.0; 3],
        error_cm: [0.0; 3],
        true_error_cm: [0.0; 3],
        relative_error_pct: 0.0,
        avg_angular_velocity_deg_s: 0.0,
        violations: 0,
        relaxed_steps: 0,
        deadline_misses: 0,
        dropped_frames: 0,
        rejected: 0,
        filter: None,
        raw: Vec::new(),
        filtered: Vec::new(),
        log: Vec::with_capacity(total),
    };
    let (mut errors, mut true_errors, mut times, mut ang) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut raw_t, mut raw_p, mut f_t, mut f_p) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut run_stats: Vec<(MotionStats, MotionStats)> = Vec::new();
    let mut done = 0;
    let kmax = cfg
        .robot
        .segment_specs()
        .map(|s| s.kappa_max)
        .collect::<Vec<_>>();
    let mut disp = vec![0.0; cfg.robot.actuator_count()];
    let mut lim = vec![(0.0, 0.0); cfg.robot.actuator_count()];
    cfg.robot.actuator_limits(&mut lim);
    for run_index in 0..runs {
        let s = setup(cfg, sc, run_index, solver)?;
        let mut source = SyntheticHand {
            path: s.path.clone(),
            camera: SyntheticCamera::new(
                s.camera.intrinsics.clone(),
                sim.noise,
                cfg.vision.nominal_hand_width,
                seed.wrapping_mul(1000).wrapping_add(run_index as u64),
            ),
            latency: sim.latency,
            queue: VecDeque::new(),
            dropped: 0,
            outliers: 0,
        };
        let mut plant = SimulatedRobot::new(plant_model.clone(), &s.q0, sim.actuator_lag);
        let mut pipeline = IntentPipeline::new(s.camera.clone(), cfg.vision, cfg.estimator);
        planner.reset();
        let mut q_prev = s.q0.clone();
        let (raw_start, f_start) = (raw_t.len(), f_t.len());
        let mut frames = Vec::new();
        let mut targets = vec![Vector3::zeros(); horizon + 1];
        let t_offset = run_index as f64 * steps_per_run as f64 * dt;
        for k in 0..steps_per_run {
            let t = k as f64 * dt;
            let q = plant.state().to_vec();
            // Camera: the nominal model gives the pose the software believes.
            let wc = camera_pose(&s.camera, &plant.model, &q).unwrap_or_else(Isometry3::identity);
            frames.clear();
            source.poll(t, &wc, &q, &mut frames);
            for f in &frames {
                let r = pipeline.process(f, &cfg.robot, &q);
                if let Some(p) = r.raw {
                    raw_t.push(t_offset + r.t);
                    raw_p.push(p - s.axis * s.standoff);
                }
            }
            // Forecast over the window.
            let tip_nominal = cfg
                .robot
                .tip_pose(&q)
                .map(|p| p.translation.vector)
                .unwrap_or_default();
            let followed = pipeline.tracker.followed().map(|tr| tr.filter.clone());
            for (i, tg) in targets.iter_mut().enumerate() {
                *tg = match followed
                    .as_ref()
                    .and_then(|f| f.forecast(t + i as f64 * dt))
                {
                    Some((p, _)) => p - s.axis * s.standoff,
                    None => tip_nominal,
                };
            }
            if followed.is_some() {
                f_t.push(t_offset + t);
                f_p.push(targets[0]);
            }
            let w = window(n, horizon, sim, &q_prev, &q, &targets);
            let (status, plan_time) = match planner.plan(&w) {
                Ok(r) => (r.status, r.solve_time),
                Err(_) => (PlanStatus::QpFailure, Duration::ZERO),
            };
            // Command node 1 with first-order lead for the actuator lag,
            // projected back into the curvature limits.
            let q1 = planner.node(1).to_vec();
            let mut u: Vec<f64> = q1
                .iter()
                .zip(&q)
                .map(|(a, b)| a + sim.actuator_lag * (a - b) / dt)
                .collect();
            for (sidx, km) in kmax.iter().enumerate() {
                let l = cfg
                    .robot
                    .segment_specs()
                    .nth(sidx)
                    .map_or(1.0, |s| s.length);
                let (a, b) = (u[2 * sidx], u[2 * sidx + 1]);
                let norm = a.hypot(b);
                let r = km * l;
                if norm > r {
                    u[2 * sidx] *= r / norm;
                    u[2 * sidx + 1] *= r / norm;
                }
            }
            // The lead may not push a tendon past its travel: fall back to q1.
            if cfg.robot.actuator_displacements(&u, &mut disp).is_err()
                || disp
                    .iter()
                    .zip(&lim)
                    .any(|(d, (lo, hi))| *d < *lo || *d > *hi)
            {
                u.copy_from_slice(&q1);
            }
            q_prev = q.clone();
            plant.apply(&u, dt);
            let qn = plant.state().to_vec();
            // Metrics.
            let tip = plant
                .model
                .tip_pose(&qn)
                .map(|p| p.translation.vector)
                .unwrap_or_default();
            let truth_next = s.path.position(t + dt) - s.axis * s.standoff;
            // A violation is the robot (plant state) or its command leaving a
            // curvature or travel limit (the plan's later nodes are never
            // executed as such; an unconverged plan may exceed a limit there
            // by a rounding-level amount, which the next step corrects).
            let mut violated = false;
            for (sidx, km) in kmax.iter().enumerate() {
                violated |= cfg.robot.curvature(&qn, sidx).unwrap_or(f64::INFINITY) > km + 1e-9;
                violated |= cfg.robot.curvature(&u, sidx).unwrap_or(f64::INFINITY) > km + 1e-9;
            }
            if cfg.robot.actuator_displacements(&qn, &mut disp).is_ok() {
                violated |= disp
                    .iter()
                    .zip(&lim)
                    .any(|(d, (lo, hi))| *d < lo - 1e-6 || *d > hi + 1e-6);
            }
            result.violations += violated as usize;
            result.relaxed_steps += (status == PlanStatus::TerminalRelaxed) as usize;
            result.deadline_misses += (plan_time.as_secs_f64() > sim.deadline) as usize;
            times.push(plan_time.as_secs_f64() * 1e6);
            // The tip at t + dt against the target for t + dt (node 1 of this plan).
            if t + dt >= sim.warmup {
                errors.push((tip - targets[1]).norm() * 100.0);
                true_errors.push((tip - truth_next).norm() * 100.0);
                for sidx in 0..n / 2 {
                    let a0 = q[2 * sidx].hypot(q[2 * sidx + 1]);
                    let a1 = qn[2 * sidx].hypot(qn[2 * sidx + 1]);
                    ang.push(((a1 - a0) / dt).abs().to_degrees());
                }
            }
            result.log.push(StepLog {
                t: t_offset + t + dt,
                tip,
                target: targets[1],
                truth: truth_next,
                q: qn,
                plan_time: plan_time.as_secs_f64(),
                status,
            });
            done += 1;
            progress(done, total);
        }
        if let (Some(a), Some(b)) = (
            motion_stats(&raw_t[raw_start..], &raw_p[raw_start..]),
            motion_stats(&f_t[f_start..], &f_p[f_start..]),
        ) {
            run_stats.push((a, b));
        }
        result.dropped_frames += source.dropped();
        result.rejected += pipeline.counts.rejected;
    }
    result.steps = total;
    result.error_cm = stats3(&errors);
    result.true_error_cm = stats3(&true_errors);
    result.relative_error_pct = result.error_cm[2] / 100.0 / cfg.robot.backbone_length() * 100.0;
    result.avg_angular_velocity_deg_s = if ang.is_empty() {
        0.0
    } else {
        ang.iter().sum::<f64>() / ang.len() as f64
    };
    let median = percentile(&mut times.clone(), 0.5);
    let p99 = percentile(&mut times.clone(), 0.99);
    result.plan_time_us = [median, p99, times.iter().cloned().fold(0.0, f64::max)];
    // Table I within runs only (a jump between directions is not motion).
    result.filter = combine(&run_stats);
    result.raw = raw_t.into_iter().zip(raw_p).collect();
    result.filtered = f_t.into_iter().zip(f_p).collect();
    Ok(result)
}
