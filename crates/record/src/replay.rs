//! Replay: the estimator and planner re-run on a recording's frames.
//!
//! Each recorded run is run again through [`run_loop_observed`] with the
//! recorded landmark frames as the frame source (each frame delivered at the
//! step that received it) and the recorded measured configurations as the
//! robot (open loop: the state after step k is the recorded one, whatever
//! the replayed planner commands). With an unchanged estimator, planner and
//! configuration the replayed plans equal the recorded ones; after a change
//! they show what the change would have planned on the same input.

use crate::messages::{PlanRecord, RunRecord, StepRecord};
use crate::Recording;
use nalgebra::{Isometry3, Vector3};
use sinew_core::KinematicModel;
use sinew_io::config::Config;
use sinew_io::landmarks::Frame;
use sinew_io::ports::{CommandSink, FrameSource};
use sinew_models::Robot;
use sinew_sim::{
    run_loop_observed, scenario_camera, simulation_planner_for, Accumulator, GroundTruth,
    LoopObserver, LoopSettings, ScenarioResult, StepView,
};
use sinew_vision::intent::IntentPipeline;
use std::path::Path;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recorded configuration does not load.
    #[error("recorded configuration ({path}): {message}")]
    Config {
        /// The configuration's recorded path.
        path: String,
        /// The reason.
        message: String,
    },
    /// Something the replay needs is not in the recording.
    #[error("{0}")]
    Recording(String),
    /// The planner could not be built.
    #[error("{0}")]
    Sim(#[from] sinew_sim::SimError),
}

/// How far the replayed plans are from the recorded ones.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanDiff {
    /// Plans compared.
    pub plans: usize,
    /// Largest difference of a node's tip position [m].
    pub max_tip: f64,
    /// Largest difference of a node's configuration [rad].
    pub max_q: f64,
    /// Steps whose plan status differs.
    pub status_changed: usize,
}

/// What a replay gives: the tables' figures per scenario and the plans'
/// agreement with the recording.
#[derive(Debug, Clone)]
pub struct ReplayOutcome {
    /// Per scenario (in the recording's order), the figures of `simulate`.
    pub results: Vec<ScenarioResult>,
    /// Replayed against recorded plans.
    pub diff: PlanDiff,
    /// The QP backend used.
    pub solver: String,
}

/// The recorded frames of one run, each delivered at the step that received it.
struct RecordedFrames {
    frames: Vec<(usize, Frame)>,
    next: usize,
    dt: f64,
}

impl FrameSource for RecordedFrames {
    fn poll(&mut self, t: f64, _: &Isometry3<f64>, _: &[f64], out: &mut Vec<Frame>) {
        let k = (t / self.dt).round() as usize;
        while let Some((fk, f)) = self.frames.get(self.next) {
            if *fk > k {
                break;
            }
            out.push(f.clone());
            self.next += 1;
        }
    }
    fn dropped(&self) -> usize {
        self.frames
            .iter()
            .filter(|(_, f)| f.hands.is_empty())
            .count()
    }
}

/// The recorded robot: after each command its state is the recorded
/// measured configuration of that step.
struct RecordedRobot {
    q: Vec<f64>,
    measured: Vec<Vec<f64>>,
    k: usize,
}

impl CommandSink for RecordedRobot {
    fn apply(&mut self, _u: &[f64], _dt: f64) {
        if let Some(m) = self.measured.get(self.k) {
            self.q.clone_from(m);
        }
        self.k += 1;
    }
    fn state(&self) -> &[f64] {
        &self.q
    }
}

/// The recorded true target (by step) and the plant model's tip.
struct RecordedTruth<'a> {
    truth: Vec<Option<Vector3<f64>>>,
    dt: f64,
    plant: Option<&'a Robot>,
}

impl GroundTruth for RecordedTruth<'_> {
    fn target(&self, t: f64) -> Option<Vector3<f64>> {
        // The loop asks for the target at t + dt of step k.
        let k = ((t - self.dt) / self.dt).round();
        if k < 0.0 {
            return None;
        }
        self.truth.get(k as usize).copied().flatten()
    }
    fn camera(&self, _q: &[f64]) -> Option<Isometry3<f64>> {
        None
    }
    fn tip(&self, q: &[f64]) -> Option<Vector3<f64>> {
        self.plant
            .and_then(|p| p.tip_pose(q).ok())
            .map(|p| p.translation.vector)
    }
}

/// Compares every replayed plan with the recorded one of the same step.
struct Compare<'a> {
    recorded: &'a [PlanRecord],
    diff: PlanDiff,
    run: usize,
    model: &'a Robot,
}

impl LoopObserver for Compare<'_> {
    fn step(&mut self, v: &StepView<'_>) {
        let Some(rec) = self
            .recorded
            .iter()
            .find(|p| p.run == self.run && p.k == v.k)
        else {
            return;
        };
        self.diff.plans += 1;
        let dof = self.model.dof().max(1);
        for (i, node) in v.trajectory.chunks(dof).enumerate() {
            let (Some(rq), Some(rt)) = (rec.nodes.get(i), rec.tips.get(i)) else {
                self.diff.max_q = f64::INFINITY;
                continue;
            };
            for (a, b) in node.iter().zip(rq) {
                self.diff.max_q = self.diff.max_q.max((a - b).abs());
            }
            let d = match self.model.tip_pose(node) {
                Ok(p) => (p.translation.vector - Vector3::from(*rt)).norm(),
                Err(_) => f64::INFINITY,
            };
            // NaN (a recorded tip the model could not evaluate) counts as a difference.
            self.diff.max_tip = if d.is_nan() {
                f64::INFINITY
            } else {
                self.diff.max_tip.max(d)
            };
        }
        if rec.nodes.len() * dof != v.trajectory.len() {
            self.diff.max_q = f64::INFINITY;
        }
        let status = v.report.map(|r| r.status.as_str());
        if status != rec.report.as_ref().map(|r| r.status.as_str()) {
            self.diff.status_changed += 1;
        }
    }
}

/// Two observers in turn.
pub struct Tee<'a>(pub &'a mut dyn LoopObserver, pub &'a mut dyn LoopObserver);

impl LoopObserver for Tee<'_> {
    fn run_started(&mut self, s: &LoopSettings, q0: &[f64], steps: usize) {
        self.0.run_started(s, q0, steps);
        self.1.run_started(s, q0, steps);
    }
    fn step(&mut self, v: &StepView<'_>) {
        self.0.step(v);
        self.1.step(v);
    }
    fn run_finished(&mut self, n: usize) {
        self.0.run_finished(n);
        self.1.run_finished(n);
    }
}

/// The recording's configuration (its recorded text, read as if at its
/// recorded path, so relative paths in it resolve as they did).
pub fn recorded_config(rec: &Recording) -> Result<Config, ReplayError> {
    let path = &rec.info.config_path;
    Config::from_str(&rec.info.config_toml, Path::new(path)).map_err(|e| ReplayError::Config {
        path: path.clone(),
        message: e.to_string(),
    })
}

fn settings(r: &RunRecord) -> LoopSettings {
    LoopSettings {
        dt: r.dt,
        actuator_lag: r.actuator_lag,
        warmup: r.warmup,
        deadline: r.deadline,
        terminal_tolerance: r.terminal_tolerance,
        // (The recorded configuration's, set where the replay runs.)
        terminal_sigma: 0.0,
        target_offset: Vector3::from(r.target_offset),
        time_offset: r.time_offset,
        look: None,
    }
}

/// Replay `rec` with the backend `solver` (default: the recorded one), its
/// steps also shown to `observer` (a recorder writing a new file, or
/// [`NoObserver`](sinew_sim::NoObserver)).
pub fn replay(
    rec: &Recording,
    solver: Option<&str>,
    observer: &mut dyn LoopObserver,
) -> Result<ReplayOutcome, ReplayError> {
    let cfg = recorded_config(rec)?;
    let solver = solver
        .map(str::to_string)
        .or_else(|| (!rec.info.solver.is_empty()).then(|| rec.info.solver.clone()))
        .unwrap_or_else(|| cfg.simulation.solver.clone());
    // A simulation's metrics use the plant's own tip (the mismatched model).
    let simulated = rec.info.simulated();
    let plant = simulated.then(|| cfg.robot.scaled(cfg.simulation.model_mismatch));
    let mut scenarios: Vec<&str> = Vec::new();
    for r in &rec.runs {
        if !scenarios.contains(&r.scenario.as_str()) {
            scenarios.push(&r.scenario);
        }
    }
    let mut diff = PlanDiff::default();
    let mut results = Vec::new();
    for name in scenarios {
        let camera = match cfg.scenarios.iter().find(|s| s.name == name) {
            Some(sc) => scenario_camera(&cfg, sc)?,
            None => cfg.camera.clone().ok_or_else(|| {
                ReplayError::Recording(format!(
                    "scenario {name:?} is not in the recorded configuration and it has no [camera]"
                ))
            })?,
        };
        observer.scenario(name);
        let (mut planner, look) = simulation_planner_for(&cfg, &solver, Some(&camera))?;
        let mut acc = Accumulator::default();
        for run in rec.runs.iter().filter(|r| r.scenario == name) {
            let steps: Vec<&StepRecord> = rec.run_steps(run.run).collect();
            if steps.is_empty() {
                continue;
            }
            let mut source = RecordedFrames {
                frames: rec
                    .frames
                    .iter()
                    .filter(|(r, _, _)| *r == run.run)
                    .map(|(_, k, f)| (*k, f.clone()))
                    .collect(),
                next: 0,
                dt: run.dt,
            };
            let mut robot = RecordedRobot {
                q: run.q0.clone(),
                measured: steps.iter().map(|s| s.measured.clone()).collect(),
                k: 0,
            };
            let truth = RecordedTruth {
                truth: steps.iter().map(|s| s.truth.map(Vector3::from)).collect(),
                dt: run.dt,
                plant: plant.as_ref(),
            };
            let mut pipeline = IntentPipeline::new(camera.clone(), cfg.vision, cfg.estimator);
            let mut compare = Compare {
                recorded: &rec.plans,
                diff,
                run: run.run,
                model: &cfg.robot,
            };
            let has_truth = simulated || truth.truth.iter().any(|t| t.is_some());
            let truth_ref: Option<&dyn GroundTruth> = has_truth.then_some(&truth);
            run_loop_observed(
                &LoopSettings {
                    look: look.clone(),
                    terminal_sigma: cfg.simulation.terminal_sigma,
                    ..settings(run)
                },
                &mut planner,
                &mut pipeline,
                &mut source,
                &mut robot,
                truth_ref,
                steps.len(),
                &mut acc,
                &mut || {},
                &mut Tee(&mut compare, observer),
            );
            diff = compare.diff;
        }
        results.push(acc.finish(name, cfg.robot.backbone_length()));
    }
    Ok(ReplayOutcome {
        results,
        diff,
        solver,
    })
}
