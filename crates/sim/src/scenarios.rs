//! Running the scenarios of a configuration (`[[scenario]]`): for each run,
//! the start pose, the synthetic hand on its palm path, the simulated robot
//! (possibly mismatched), the intent pipeline and the planner, handed to
//! [`run_loop`].

use crate::closed_loop::{
    run_loop_observed, Accumulator, GroundTruth, LoopObserver, LoopSettings, NoObserver,
    ScenarioResult, StepSink,
};
use crate::hand::{PalmPath, SyntheticHand};
use crate::plant::SimulatedRobot;
use crate::synth::SyntheticCamera;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use sinew_core::planner::{Planner, PlannerSettings, WarmStart};
use sinew_core::qp::QpSolver;
use sinew_core::terms::{LookOffset, Visibility};
use sinew_core::window::{Weights, Window};
use sinew_core::KinematicModel;
use sinew_io::config::Config;
use sinew_io::scenario::{Motion, Scenario, ScenarioCamera, SimulationConfig};
use sinew_models::Robot;
use sinew_vision::camera::{camera_pose, CameraConfig, CameraMount};
use sinew_vision::intent::IntentPipeline;

/// Why a scenario cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The configuration lacks something the scenario needs.
    #[error("{0}")]
    Config(String),
    /// The planner could not be built.
    #[error("planner: {0}")]
    Planner(#[from] sinew_core::planner::PlannerError),
}

struct Setup {
    camera: CameraConfig,
    path: PalmPath,
    q0: Vec<f64>,
    /// Target = palm − standoff·axis.
    axis: Vector3<f64>,
    standoff: f64,
}

/// The simulator's ground truth: the palm path, the plant's own model.
struct Truth<'a> {
    path: &'a PalmPath,
    camera: &'a CameraConfig,
    plant: &'a Robot,
}

impl GroundTruth for Truth<'_> {
    fn target(&self, t: f64) -> Option<Vector3<f64>> {
        Some(self.path.position(t))
    }
    fn camera(&self, q: &[f64]) -> Option<Isometry3<f64>> {
        camera_pose(self.camera, self.plant, q)
    }
    fn tip(&self, q: &[f64]) -> Option<Vector3<f64>> {
        self.plant.tip_pose(q).ok().map(|p| p.translation.vector)
    }
}

fn weights(n: usize, sim: &SimulationConfig) -> Weights {
    let w = &sim.weights;
    Weights::uniform(n, w.accel, w.align, w.vel, w.lambda_align, w.lambda_vel)
}

/// Plan repeatedly towards a fixed target from `q` (teleporting along the
/// plan) until the tip stops moving: an inverse-kinematics start pose.
fn settle(
    robot: &Robot,
    solver: &str,
    target: Vector3<f64>,
    q: &[f64],
    sim: &SimulationConfig,
) -> Vec<f64> {
    let Some(backend) = sinew_solvers::by_name(solver) else {
        return q.to_vec();
    };
    let horizon = 10;
    let n = robot.dof();
    let mut w = Window {
        dt: 1.0 / sim.control_rate,
        q_prev: q.to_vec(),
        q_current: q.to_vec(),
        targets: vec![target; horizon + 1],
        terminal_tolerance: sim.terminal_tolerance,
    };
    let Ok(mut p) = Planner::paper(
        robot.clone(),
        backend,
        horizon,
        PlannerSettings::default().with_warm_start(WarmStart::Cold),
        &weights(n, sim),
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
    // A plan meets its limits to the planner's tolerance (~1e-7); the plant
    // starts exactly inside them.
    robot.project_to_curvature_limits(&mut q);
    q
}

/// The camera of scenario `sc`: the configuration's `[camera]` intrinsics
/// with the scenario's mount (tip or a fixed world pose).
pub fn scenario_camera(cfg: &Config, sc: &Scenario) -> Result<CameraConfig, SimError> {
    let base_camera = cfg.camera.clone().ok_or_else(|| {
        SimError::Config("the simulation needs a [camera] section (intrinsics)".into())
    })?;
    Ok(match sc.camera {
        ScenarioCamera::Tip => CameraConfig {
            mount: CameraMount::Tip,
            ..base_camera
        },
        ScenarioCamera::World(pose) => CameraConfig {
            mount: CameraMount::World,
            pose,
            ..base_camera
        },
    })
}

/// The planner a simulation runs: the configuration's robot and any backend.
pub type SimPlanner = Planner<Robot, Box<dyn QpSolver>>;

/// The simulation's planner: the configuration's robot, the backend named
/// `solver`, `[simulation]` horizon, weights and RTI setting, shifted warm
/// start, no wall-clock budget (a simulation is deterministic for a seed).
pub fn simulation_planner(cfg: &Config, solver: &str) -> Result<SimPlanner, SimError> {
    Ok(simulation_planner_for(cfg, solver, None)?.0)
}

/// [`simulation_planner`] for a scenario's `camera`: with `[simulation.weights]
/// visibility` > 0 and a tip-mounted camera, the planner also keeps the
/// camera facing the palm ([`Visibility`]); the returned handle is the
/// offset palm − target the loop sets ([`LoopSettings::look`]).
pub fn simulation_planner_for(
    cfg: &Config,
    solver: &str,
    camera: Option<&CameraConfig>,
) -> Result<(SimPlanner, Option<LookOffset>), SimError> {
    let sim = &cfg.simulation;
    let backend: Box<dyn QpSolver> = sinew_solvers::by_name(solver).ok_or_else(|| {
        SimError::Config(format!(
            "unknown solver {solver:?}; this build has {:?}",
            sinew_solvers::available()
        ))
    })?;
    let settings = PlannerSettings::default().with_warm_start(WarmStart::Shift);
    configured_planner(&cfg.robot, backend, sim, settings, camera)
}

/// The planner `[simulation]` describes for `robot` on `backend` with
/// `settings`: the paper's terms with its weights and horizon, plus, for a
/// tip-mounted `camera` and `weights.visibility` > 0, the [`Visibility`]
/// cost and the handle of its offset palm − target
/// ([`LoopSettings::look`]). `[simulation]`'s `rti_iterations` and
/// `max_iter` replace `settings`' and its `hessian`, when set, replaces
/// `settings`' Hessian in both modes. Shared by `simulate`, replay and
/// `sinew run`.
pub fn configured_planner(
    robot: &Robot,
    backend: Box<dyn QpSolver>,
    sim: &SimulationConfig,
    mut settings: PlannerSettings,
    camera: Option<&CameraConfig>,
) -> Result<(SimPlanner, Option<LookOffset>), SimError> {
    settings.rti_iterations = sim.rti_iterations;
    settings.max_iter = sim.max_iter;
    if let Some(h) = sim.hessian {
        // (What the user sets holds in real-time iteration too.)
        settings = settings.with_hessian(h).with_rti_hessian(None);
    }
    let terms = sinew_core::terms::paper(robot, &weights(robot.dof(), sim))
        .map_err(sinew_core::planner::PlannerError::from)?;
    let mut builder = Planner::builder(robot.clone(), backend)
        .horizon(sim.horizon)
        .settings(settings)
        .terms(terms);
    let mut look = None;
    if let Some(cam) = camera.filter(|c| c.mount == CameraMount::Tip) {
        let offset = LookOffset::default();
        if let Some(v) = Visibility::new(sim.weights.visibility, cam.pose, offset.clone()) {
            builder = builder.cost(Box::new(v));
            look = Some(offset);
        }
    }
    Ok((builder.build()?, look))
}

/// Start pose, camera and palm path of one run (`direction` for `Depth`;
/// `plant`: the simulated robot, possibly mismatched).
fn setup(
    cfg: &Config,
    plant: &Robot,
    sc: &Scenario,
    direction: usize,
    solver: &str,
) -> Result<Setup, SimError> {
    let robot = &cfg.robot;
    let camera = scenario_camera(cfg, sc)?;
    let n = robot.dof();
    let face = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    match &sc.motion {
        Motion::Depth {
            directions,
            bend,
            distance,
            ..
        } => {
            let beta = std::f64::consts::TAU * direction as f64 / *directions as f64;
            let mut q0 = vec![0.0; n];
            robot.uniform_bend(beta, *bend, &mut q0);
            // The person holds the hand in front of the real camera: the
            // plant's (mismatched) pose, not the one the software believes.
            let wc = camera_pose(&camera, plant, &q0)
                .ok_or_else(|| SimError::Config("camera pose".into()))?;
            let axis = wc.rotation * Vector3::z();
            let origin = wc.translation.vector;
            let tip = plant
                .tip_pose(&q0)
                .map_err(|e| SimError::Config(e.to_string()))?
                .translation
                .vector;
            let path = PalmPath {
                motion: sc.motion.clone(),
                origin,
                axis,
                rotation: wc.rotation * face,
                turn: sc.rotation,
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
        _ => {
            let straight = vec![0.0; n];
            let wc = camera_pose(&camera, robot, &straight)
                .ok_or_else(|| SimError::Config("camera pose".into()))?;
            let axis = wc.rotation * Vector3::z();
            let path = PalmPath {
                motion: sc.motion.clone(),
                origin: Vector3::zeros(),
                axis,
                rotation: wc.rotation * face,
                turn: sc.rotation,
            };
            let target0 = path.position(0.0) - axis * sc.standoff;
            let mut guess = vec![0.0; n];
            robot.uniform_bend(0.0, 0.3, &mut guess);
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

/// Run one scenario with the backend named `solver`. `duration_scale`
/// shortens it (tests); `progress` is called after every step with (done,
/// total).
pub fn run(
    cfg: &Config,
    sc: &Scenario,
    solver: &str,
    seed: u64,
    duration_scale: f64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ScenarioResult, SimError> {
    run_with(
        cfg,
        sc,
        solver,
        seed,
        duration_scale,
        None,
        progress,
        &mut NoObserver,
    )
    .map(|(r, _)| r)
}

/// [`run`] with an observer of every run and step (a recorder).
pub fn run_observed(
    cfg: &Config,
    sc: &Scenario,
    solver: &str,
    seed: u64,
    duration_scale: f64,
    progress: &mut dyn FnMut(usize, usize),
    observer: &mut dyn LoopObserver,
) -> Result<ScenarioResult, SimError> {
    run_with(
        cfg,
        sc,
        solver,
        seed,
        duration_scale,
        None,
        progress,
        observer,
    )
    .map(|(r, _)| r)
}

/// [`run`], handing every step's log to `sink` as it happens (memory stays
/// constant however long the scenario); the sink is handed back.
pub fn run_with_sink(
    cfg: &Config,
    sc: &Scenario,
    solver: &str,
    seed: u64,
    duration_scale: f64,
    sink: Option<Box<dyn StepSink>>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(ScenarioResult, Option<Box<dyn StepSink>>), SimError> {
    run_with(
        cfg,
        sc,
        solver,
        seed,
        duration_scale,
        sink,
        progress,
        &mut NoObserver,
    )
}

/// The camera-noise seed of one run of a scenario: independent streams for
/// every scenario and run (the scenario's name is hashed in, so a scenario
/// draws the same noise whether it runs alone or with others, and two
/// scenarios never share a stream).
pub fn noise_seed(seed: u64, scenario: &str, run_index: usize) -> u64 {
    // FNV-1a of the name: stable across platforms and Rust versions.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in scenario.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    seed.wrapping_mul(1000).wrapping_add(run_index as u64) ^ h
}

/// [`run`] with a step sink ([`run_with_sink`]) and an observer
/// ([`run_observed`]).
#[allow(clippy::too_many_arguments)]
pub fn run_with(
    cfg: &Config,
    sc: &Scenario,
    solver: &str,
    seed: u64,
    duration_scale: f64,
    sink: Option<Box<dyn StepSink>>,
    progress: &mut dyn FnMut(usize, usize),
    observer: &mut dyn LoopObserver,
) -> Result<(ScenarioResult, Option<Box<dyn StepSink>>), SimError> {
    let sim = &cfg.simulation;
    // (The same bound `check` applies; a configuration built in code is
    // held to it too.)
    sc.check_steps(sim.control_rate)
        .map_err(|r| SimError::Config(format!("`duration`: {r}")))?;
    if !(duration_scale > 0.0 && duration_scale <= 1.0) {
        return Err(SimError::Config(format!(
            "duration scale must lie in (0, 1], got {duration_scale}"
        )));
    }
    let runs = sc.runs();
    let dt = 1.0 / sim.control_rate;
    let steps_per_run = sc.steps_per_run(sim.control_rate, duration_scale);
    let total = runs * steps_per_run;
    // (No wall-clock budget here: a simulation is deterministic for a seed;
    // deadline misses are counted instead. A live loop sets one.)
    let (mut planner, look) =
        simulation_planner_for(cfg, solver, Some(&scenario_camera(cfg, sc)?))?;
    let plant_model = cfg.robot.scaled(sim.model_mismatch);
    let mut acc = match sink {
        Some(s) => Accumulator::with_sink(s),
        None => Accumulator::default(),
    };
    observer.scenario(&sc.name);
    let mut done = 0;
    for run_index in 0..runs {
        let s = setup(cfg, &plant_model, sc, run_index, solver)?;
        let mut source = SyntheticHand::new(
            s.path.clone(),
            SyntheticCamera::new(
                s.camera.intrinsics.clone(),
                sim.noise,
                cfg.vision.nominal_hand_width,
                noise_seed(seed, &sc.name, run_index),
            ),
            sim.latency,
        )
        .with_stall(sim.camera_stall)
        .with_occlusions(&sc.occlusions)
        .with_second_hand(sc.second_hand);
        let mut plant = SimulatedRobot::new(plant_model.clone(), &s.q0, sim.actuator_lag);
        let mut pipeline = IntentPipeline::new(s.camera.clone(), cfg.vision, cfg.estimator);
        let truth = Truth {
            path: &s.path,
            camera: &s.camera,
            plant: &plant_model,
        };
        let settings = LoopSettings {
            dt,
            actuator_lag: sim.actuator_lag,
            warmup: sim.warmup,
            deadline: sim.deadline,
            terminal_tolerance: sim.terminal_tolerance,
            terminal_sigma: sim.terminal_sigma,
            target_offset: s.axis * s.standoff,
            time_offset: run_index as f64 * steps_per_run as f64 * dt,
            look: look.clone(),
        };
        run_loop_observed(
            &settings,
            &mut planner,
            &mut pipeline,
            &mut source,
            &mut plant,
            Some(&truth),
            steps_per_run,
            &mut acc,
            &mut || {
                done += 1;
                progress(done, total);
            },
            observer,
        );
    }
    let sink = acc.take_sink();
    Ok((acc.finish(&sc.name, cfg.robot.backbone_length()), sink))
}
