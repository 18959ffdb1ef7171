//! sinew's own records in a recording (JSON, one per message). Positions
//! [m, world], configurations [rad], times [s] on the loop's clock (the
//! combined log's: a scenario's later runs carry their `time_offset`).
//! `run` numbers the runs of the loop in the file (0, 1, …), `k` the step
//! within a run.

use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;

// JSON has no NaN: serde_json writes a NaN (a value the model could not
// evaluate) as `null`; these read it back as NaN.
fn nan_vec<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    let v: Vec<Option<f64>> = Deserialize::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
}

fn nan_points<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 3]>, D::Error> {
    let v: Vec<[Option<f64>; 3]> = Deserialize::deserialize(d)?;
    Ok(v.into_iter()
        .map(|p| p.map(|x| x.unwrap_or(f64::NAN)))
        .collect())
}

/// One run of the loop: its settings and where it started.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run number in the file.
    pub run: usize,
    /// Scenario name (simulate, replay); empty for a live run.
    pub scenario: String,
    /// Steps the run was started for.
    pub steps: usize,
    /// Measured configuration at the start [rad].
    pub q0: Vec<f64>,
    /// Control period [s].
    pub dt: f64,
    /// Actuator lag the command leads for [s].
    pub actuator_lag: f64,
    /// Errors before this time are not counted [s].
    pub warmup: f64,
    /// Planning deadline [s].
    pub deadline: f64,
    /// `ε_terminal` [m].
    pub terminal_tolerance: f64,
    /// Target = filtered palm − this offset [m, world].
    pub target_offset: [f64; 3],
    /// Time of the run's first step in the combined log [s].
    pub time_offset: f64,
}

/// A landmark frame as received (the `frame` object follows the README's
/// landmark stream schema, one line of it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// Run number.
    pub run: usize,
    /// Step that received it.
    pub k: usize,
    /// The frame (README landmark schema).
    pub frame: serde_json::Value,
}

/// One raw target measurement (followed hand, target offset applied).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RawMeasurement {
    /// Frame time [s].
    pub t: f64,
    /// Position [m, world].
    pub position: [f64; 3],
}

/// The step's raw target measurements (possibly none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawTargetRecord {
    /// Run number.
    pub run: usize,
    /// Step.
    pub k: usize,
    /// Step time [s].
    pub t: f64,
    /// Measurements of this step.
    pub measurements: Vec<RawMeasurement>,
}

/// The followed hand's filter state (the palm, no offset).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PalmState {
    /// State time [s].
    pub t: f64,
    /// Position [m, world].
    pub position: [f64; 3],
    /// Velocity [m/s, world].
    pub velocity: [f64; 3],
    /// Position covariance, row-major 3 × 3 [m²].
    pub position_covariance: [f64; 9],
    /// Velocity covariance, row-major 3 × 3 [m²/s²].
    pub velocity_covariance: [f64; 9],
}

/// The filtered target of the step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FilteredTargetRecord {
    /// Run number.
    pub run: usize,
    /// Step.
    pub k: usize,
    /// Step time [s].
    pub t: f64,
    /// The planner's target at `t` (palm forecast − offset) [m, world];
    /// `None` while no hand is followed.
    pub target: Option<[f64; 3]>,
    /// The followed hand's filter state; `None` while no hand is followed.
    pub palm: Option<PalmState>,
}

/// The targets over the window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForecastRecord {
    /// Run number.
    pub run: usize,
    /// Step.
    pub k: usize,
    /// Step time = node 0's time [s].
    pub t: f64,
    /// Node spacing [s].
    pub dt: f64,
    /// Whether a hand was followed (else every node holds the tip).
    pub followed: bool,
    /// Targets of nodes 0 … T [m, world].
    pub points: Vec<[f64; 3]>,
}

/// A plan's report (see `PlanReport`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportRecord {
    /// Status name (`converged`, `terminal-relaxed`, …).
    pub status: String,
    /// SQP iterations.
    pub iterations: usize,
    /// QP iterations over all SQP iterations.
    pub qp_iterations: u32,
    /// Objective value.
    pub objective: f64,
    /// Terminal tip error [m].
    pub terminal_error: f64,
    /// Terminal slack [m].
    pub terminal_slack: f64,
    /// KKT stationarity residual (`null`: not evaluated at the plan, see
    /// `PlanReport::kkt`).
    pub stationarity: Option<f64>,
    /// KKT feasibility residual (`null`: not evaluated).
    pub feasibility: Option<f64>,
    /// KKT complementarity residual (`null`: not evaluated).
    pub complementarity: Option<f64>,
    /// Wall-clock planning time [s].
    pub solve_time: f64,
    /// Whether the previous plan was kept.
    pub kept_previous: bool,
}

/// One plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRecord {
    /// Run number.
    pub run: usize,
    /// Step.
    pub k: usize,
    /// Step time = node 0's time [s].
    pub t: f64,
    /// Node spacing [s].
    pub dt: f64,
    /// Nodes 0 … T, each the configuration [rad].
    pub nodes: Vec<Vec<f64>>,
    /// Tip position of every node (nominal model; NaN where it could not be
    /// evaluated) [m, world].
    #[serde(deserialize_with = "nan_points")]
    pub tips: Vec<[f64; 3]>,
    /// The report; `None` when the window was rejected and nothing was planned.
    pub report: Option<ReportRecord>,
}

/// The step's metrics (the `StepLog` of `sinew simulate`) and configurations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Run number.
    pub run: usize,
    /// Step.
    pub k: usize,
    /// Step start time [s].
    pub t: f64,
    /// Control period [s]; the metrics are for `t + dt`.
    pub dt: f64,
    /// Measured configuration at the start [rad].
    pub q: Vec<f64>,
    /// Command sent [rad].
    pub command: Vec<f64>,
    /// Measured configuration at `t + dt` [rad].
    pub measured: Vec<f64>,
    /// Tip at `t + dt` (true plant tip when known) [m, world].
    pub tip: [f64; 3],
    /// The nominal model's tip at `t + dt` [m, world], the frame `target`
    /// is in (`None` in recordings made before it was recorded).
    #[serde(default)]
    pub model_tip: Option<[f64; 3]>,
    /// Target for `t + dt` [m, world].
    pub target: [f64; 3],
    /// True target at `t + dt`, when known [m, world].
    pub truth: Option<[f64; 3]>,
    /// Planning time [s].
    pub plan_time: f64,
    /// Plan status name.
    pub status: String,
    /// Bending angle of every segment at `t + dt` [rad] (NaN: not evaluated).
    #[serde(deserialize_with = "nan_vec")]
    pub bend: Vec<f64>,
    /// Frames received this step.
    pub frames: usize,
}

/// What the MCAP metadata record `sinew` says about the recording.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunInfo {
    /// The command that recorded it (`simulate`, `replay`, `run`).
    pub command: String,
    /// For a replay: the command that made the recording replayed (the
    /// original one, through replays of replays).
    pub replayed: String,
    /// Path of the configuration file.
    pub config_path: String,
    /// The configuration file's text (TOML).
    pub config_toml: String,
    /// Scenario name (simulate, replay), empty for a live run.
    pub scenario: String,
    /// QP backend.
    pub solver: String,
    /// Random seed (simulate).
    pub seed: Option<u64>,
    /// Duration scale (simulate).
    pub duration_scale: Option<f64>,
}

impl RunInfo {
    /// Whether the recorded loop ran a simulated robot (its metrics use the
    /// plant's own tip).
    pub fn simulated(&self) -> bool {
        self.command == "simulate" || (self.command == "replay" && self.replayed == "simulate")
    }

    /// As MCAP metadata (string map).
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("command".into(), self.command.clone());
        m.insert("replayed".into(), self.replayed.clone());
        m.insert("config_path".into(), self.config_path.clone());
        m.insert("config_toml".into(), self.config_toml.clone());
        m.insert("scenario".into(), self.scenario.clone());
        m.insert("solver".into(), self.solver.clone());
        if let Some(s) = self.seed {
            m.insert("seed".into(), s.to_string());
        }
        if let Some(d) = self.duration_scale {
            m.insert("duration_scale".into(), format!("{d:?}"));
        }
        m.insert("sinew_version".into(), env!("CARGO_PKG_VERSION").into());
        m
    }

    /// From MCAP metadata; a missing key is empty, an unreadable number `None`.
    pub fn from_map(m: &BTreeMap<String, String>) -> Self {
        let s = |k: &str| m.get(k).cloned().unwrap_or_default();
        RunInfo {
            command: s("command"),
            replayed: s("replayed"),
            config_path: s("config_path"),
            config_toml: s("config_toml"),
            scenario: s("scenario"),
            solver: s("solver"),
            seed: m.get("seed").and_then(|v| v.parse().ok()),
            duration_scale: m.get("duration_scale").and_then(|v| v.parse().ok()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nan_survives_the_json_round_trip_as_nan() {
        let s = StepRecord {
            run: 0,
            k: 1,
            t: 0.1,
            dt: 0.05,
            q: vec![0.1, -0.2],
            command: vec![0.1, -0.2],
            measured: vec![0.1 + 1e-17, -0.2],
            tip: [0.0, 0.1, 0.5],
            model_tip: Some([0.0, 0.1, 0.5]),
            target: [0.0, 0.1, 0.5],
            truth: None,
            plan_time: 1e-3,
            status: "converged".into(),
            bend: vec![0.3, f64::NAN],
            frames: 1,
        };
        let text = serde_json::to_string(&s).unwrap();
        let back: StepRecord = serde_json::from_str(&text).unwrap();
        assert_eq!(back.bend[0], 0.3);
        assert!(back.bend[1].is_nan());
        // Every other number bit for bit.
        assert_eq!(back.measured, s.measured);
        assert_eq!(back.t.to_bits(), s.t.to_bits());
        assert_eq!(back.model_tip, s.model_tip);
        // A recording made before `model_tip` was recorded still loads.
        let mut old: serde_json::Value = serde_json::from_str(&text).unwrap();
        old.as_object_mut().unwrap().remove("model_tip");
        let back: StepRecord = serde_json::from_value(old).unwrap();
        assert_eq!(back.model_tip, None);
        assert_eq!(back.tip, s.tip);
    }

    #[test]
    fn run_info_round_trips_through_metadata() {
        let i = RunInfo {
            command: "replay".into(),
            replayed: "simulate".into(),
            config_path: "examples/paper.toml".into(),
            config_toml: "[robot]\n".into(),
            scenario: "all".into(),
            solver: "stage".into(),
            seed: Some(7),
            duration_scale: Some(0.1),
        };
        assert_eq!(RunInfo::from_map(&i.to_map()), i);
        assert!(i.simulated());
        let live = RunInfo {
            command: "run".into(),
            ..Default::default()
        };
        assert!(!live.simulated());
    }
}
