//! `sinew plan`: solve one sliding window.

use super::{load, CliResult};
use serde_json::json;
use sinew::core::KinematicModel;
use std::path::Path;

pub fn run(config: &Path, window: &Path, solver: Option<&str>, as_json: bool) -> CliResult {
    use sinew::core::planner::Planner;
    let cfg = load(config)?;
    let robot = cfg.robot;
    let n = robot.dof();
    let file = sinew::io::WindowFile::load(window, n).map_err(|e| e.to_string())?;
    let name = solver.or(file.solver.backend.as_deref()).unwrap_or("stage");
    let backend = sinew::solvers::by_name(name).ok_or_else(|| {
        format!(
            "unknown solver {name:?}; this build has {:?}",
            sinew::solvers::available()
        )
    })?;
    let settings = file
        .solver
        .settings()
        .map_err(|(f, r)| format!("{}: `{f}`: {r}", window.display()))?;
    let horizon = file.window.horizon();
    let terms = sinew::core::terms::paper(&robot, &file.weights)
        .map_err(|e| format!("{}: {e}", window.display()))?;
    let mut builder = Planner::builder(robot, backend)
        .horizon(horizon)
        .settings(settings)
        .terms(terms);
    for h in file.tip_halfspaces {
        builder = builder.constraint(Box::new(h));
    }
    let mut planner = builder.build().map_err(|e| e.to_string())?;
    let report = planner
        .plan(&file.window)
        .map_err(|e| format!("{}: {e}", window.display()))?
        .clone();
    let nodes: Vec<Vec<f64>> = (0..=horizon).map(|i| planner.node(i).to_vec()).collect();
    let term = |k: &str| report.term(k).unwrap_or(0.0);
    // No non-finite number is ever printed as a result.
    let mut bad = report.first_non_finite();
    for (i, q) in nodes.iter().enumerate() {
        if bad.is_none() {
            bad = q
                .iter()
                .position(|v| !v.is_finite())
                .map(|c| (format!("q[{i}][{c}]"), q[c]));
        }
    }
    if let Some((field, v)) = bad {
        return Err(format!(
            "{}: no usable plan: `{field}` is {v} (status {}{})",
            window.display(),
            report.status.as_str(),
            match failure(&report.status) {
                serde_json::Value::String(f) => format!(": {f}"),
                _ => String::new(),
            }
        ));
    }
    if as_json {
        let out = json!({
            "q": nodes,
            "objective": report.objective,
            "objective_terms": {"smooth": term("smooth"), "align": term("align"), "cont": term("cont")},
            "max_violation": {
                "curvature": report.max_violation.curvature,
                "travel": report.max_violation.travel,
                "rate": report.max_violation.rate,
            },
            "terminal_error": report.terminal_error,
            "terminal_slack": report.terminal_slack,
            "iterations": report.iterations,
            "inexact_qps": report.inexact_qps,
            "status": report.status.as_str(),
            "solve_time_us": report.solve_time.as_secs_f64() * 1e6,
            "solver": planner.solver_name(),
            "kept_previous": report.kept_previous,
            "violations": report
                .violations
                .iter()
                .map(|v| (v.name.clone(), json!(v.max)))
                .collect::<serde_json::Map<_, _>>(),
            "failure": failure(&report.status),
            "kkt": report.kkt.map(|k| json!({"stationarity": k.stationarity, "feasibility": k.feasibility, "complementarity": k.complementarity})),
        });
        outln!(
            "{}",
            serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
        );
    } else {
        outln!(
            "{}: {} after {} SQP iterations in {:.0} µs ({} backend)",
            window.display(),
            report.status.as_str(),
            report.iterations,
            report.solve_time.as_secs_f64() * 1e6,
            planner.solver_name()
        );
        outln!(
            "objective {:.6e} = smooth {:.6e} + align {:.6e} + cont {:.6e}",
            report.objective,
            term("smooth"),
            term("align"),
            term("cont")
        );
        outln!(
            "terminal error {:.4} m, slack {:.4} m",
            report.terminal_error,
            report.terminal_slack
        );
        let v = report.max_violation;
        outln!(
            "max violation: curvature {:.1e} 1/m, travel {:.1e} m, rate {:.1e} rad/s",
            v.curvature,
            v.travel,
            v.rate
        );
        for (i, q) in nodes.iter().enumerate() {
            let q: Vec<String> = q.iter().map(|v| format!("{v:>9.5}")).collect();
            outln!("  node {i:>3}: {}", q.join(" "));
        }
    }
    Ok(())
}

/// What failed, for a failure status (`null` otherwise).
fn failure(status: &sinew::core::planner::PlanStatus) -> serde_json::Value {
    use sinew::core::planner::PlanStatus;
    match status {
        PlanStatus::QpFailure { cause } => json!(format!("{cause:?}")),
        PlanStatus::ModelFailure { node, error } => json!(format!("node {node}: {error}")),
        _ => serde_json::Value::Null,
    }
}
