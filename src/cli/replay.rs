//! `sinew replay`: the estimator and planner re-run on a recording's frames;
//! the tables of `simulate` and how far the replayed plans are from the
//! recorded ones.

use super::render::scenario_json;
use super::CliResult;
use serde_json::json;
use sinew::models::Robot;
use sinew::record::messages::RunInfo;
use sinew::record::{Recorder, RecorderOptions, Recording};
use std::path::Path;

/// A recorder of `robot`'s loop writing `path`.
pub(crate) fn recorder(path: &Path, robot: &Robot, info: RunInfo) -> Result<Recorder, String> {
    Recorder::create(path, robot.clone(), &info, RecorderOptions::default())
        .map_err(|e| e.to_string())
}

pub fn run(
    recording: &Path,
    solver: Option<&str>,
    as_json: bool,
    record: Option<&Path>,
) -> CliResult {
    let rec = Recording::open(recording).map_err(|e| e.to_string())?;
    if let Some(first) = rec.skipped.first() {
        errln!(
            "warning: {}: {} messages could not be decoded and were skipped (first: {first})",
            recording.display(),
            rec.skipped.len()
        );
    }
    let cfg = sinew::record::replay::recorded_config(&rec)
        .map_err(|e| format!("{}: {e}", recording.display()))?;
    let mut recorder = match record {
        Some(path) => Some(recorder(
            path,
            &cfg.robot,
            RunInfo {
                command: "replay".into(),
                replayed: if rec.info.command == "replay" {
                    rec.info.replayed.clone()
                } else {
                    rec.info.command.clone()
                },
                solver: solver.map_or(rec.info.solver.clone(), str::to_string),
                ..rec.info.clone()
            },
        )?),
        None => None,
    };
    let mut no_observer = sinew::sim::NoObserver;
    let observer: &mut dyn sinew::sim::LoopObserver = match recorder.as_mut() {
        Some(r) => r,
        None => &mut no_observer,
    };
    let out = sinew::record::replay::replay(&rec, solver, observer)
        .map_err(|e| format!("{}: {e}", recording.display()))?;
    if let Some(r) = recorder {
        let s = r.finish().map_err(|e| e.to_string())?;
        errln!(
            "recorded {} steps ({} runs, {} messages) to {}",
            s.steps,
            s.runs,
            s.messages,
            s.path.display()
        );
    }
    let d = out.diff;
    if as_json {
        let list: Vec<_> = out.results.iter().map(scenario_json).collect();
        outln!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "recording": recording.display().to_string(),
                "solver": out.solver,
                "plans_compared": d.plans,
                "max_tip_difference_m": d.max_tip,
                "max_configuration_difference_rad": d.max_q,
                "status_changed": d.status_changed,
                "skipped_messages": rec.skipped.len(),
                "scenarios": list,
            }))
            .map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    outln!(
        "sinew replay {} — backend {}, recorded by `sinew {}` ({})",
        recording.display(),
        out.solver,
        rec.info.command,
        rec.info.config_path
    );
    outln!(
        "{} plans replayed: largest difference from the recorded plans {:.3e} m (tip), {:.3e} rad (configuration); {} statuses changed",
        d.plans, d.max_tip, d.max_q, d.status_changed
    );
    super::simulate::print_tables(&out.results)?;
    Ok(())
}
