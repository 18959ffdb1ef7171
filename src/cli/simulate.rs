//! `sinew simulate`: the closed loop over a configuration's scenarios, Tables I and II.

use super::{load, CliResult};
use serde_json::json;
use std::path::Path;

use super::render::{scenario_json, write_plots, CsvSteps};
use sinew::core::KinematicModel;

#[allow(clippy::too_many_arguments)]
pub fn run(
    config: &Path,
    which: &str,
    solver: Option<&str>,
    seed: u64,
    scale: f64,
    as_json: bool,
    out: Option<&Path>,
    record: Option<&Path>,
) -> CliResult {
    use std::io::IsTerminal;
    if !(scale > 0.0 && scale <= 1.0) {
        return Err(format!("--duration-scale must lie in (0, 1], got {scale}"));
    }
    let cfg = load(config)?;
    let scenarios: Vec<_> = cfg
        .scenarios
        .iter()
        .filter(|s| which == "all" || s.name == which)
        .collect();
    if scenarios.is_empty() {
        let names: Vec<&str> = cfg.scenarios.iter().map(|s| s.name.as_str()).collect();
        return Err(format!(
            "{}: no scenario {which:?}; it has {names:?}",
            config.display()
        ));
    }
    let solver = solver.unwrap_or(&cfg.simulation.solver).to_string();
    let bar = (std::io::stderr().is_terminal() && !as_json).then(|| {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix:>18} [{bar:40}] {pos}/{len} steps {elapsed}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b
    });
    let mut recorder = match record {
        Some(path) => Some(super::replay::recorder(
            path,
            &cfg.robot,
            sinew::record::messages::RunInfo {
                command: "simulate".into(),
                replayed: String::new(),
                config_path: config.display().to_string(),
                config_toml: std::fs::read_to_string(config)
                    .map_err(|e| format!("{}: {e}", config.display()))?,
                scenario: which.to_string(),
                solver: solver.clone(),
                seed: Some(seed),
                duration_scale: Some(scale),
            },
        )?),
        None => None,
    };
    let mut results = Vec::new();
    for sc in scenarios {
        if let Some(b) = &bar {
            b.set_prefix(sc.name.clone());
            b.set_position(0);
        }
        let sink: Option<Box<dyn sinew::sim::StepSink>> = match out {
            Some(dir) => Some(Box::new(CsvSteps::create(dir, &sc.name, cfg.robot.dof())?)),
            None => None,
        };
        let mut no_observer = sinew::sim::NoObserver;
        let observer: &mut dyn sinew::sim::LoopObserver = match recorder.as_mut() {
            Some(r) => r,
            None => &mut no_observer,
        };
        let (r, sink) = sinew::sim::run_with(
            &cfg,
            sc,
            &solver,
            seed,
            scale,
            sink,
            &mut |done, total| {
                if let Some(b) = &bar {
                    b.set_length(total as u64);
                    b.set_position(done as u64);
                }
            },
            observer,
        )
        .map_err(|e| format!("{}: scenario {}: {e}", config.display(), sc.name))?;
        if let Some(mut sink) = sink {
            sink.finish()?;
        }
        if let Some(dir) = out {
            write_plots(dir, &r)?;
        }
        results.push(r);
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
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
    if as_json {
        let list: Vec<_> = results.iter().map(scenario_json).collect();
        outln!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"solver": solver, "seed": seed, "scenarios": list})
            )
            .map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    outln!(
        "sinew simulate {} — backend {solver}, seed {seed}",
        config.display()
    );
    print_tables(&results)
}

/// Tables II and I of scenario results (shared with `sinew replay`).
pub(crate) fn print_tables(results: &[sinew::sim::ScenarioResult]) -> CliResult {
    outln!();
    outln!("Table II — tracking (errors after the warm-up, tip vs target at the same time)");
    outln!(
        "{:<18} {:>6} {:>22} {:>10} {:>20} {:>20} {:>7} {:>8} {:>5} {:>7} {:>8} {:>6} {:>7} {:>7}",
        "scenario",
        "steps",
        "plan µs med/p99/max",
        "SQP it",
        "err cm mean/rms/max",
        "true cm mean/rms/max",
        "rel %",
        "ang °/s",
        "viol",
        "relaxed",
        "iter-cap",
        "failed",
        "misses",
        "dropped"
    );
    for r in results {
        outln!(
            "{:<18} {:>6} {:>22} {:>10} {:>20} {:>20} {:>7} {:>8} {:>5} {:>7} {:>8} {:>6} {:>7} {:>7}",
            r.name,
            r.steps,
            format!(
                "{:.0}/{:.0}/{:.0}",
                r.plan_time_us[0], r.plan_time_us[1], r.plan_time_us[2]
            ),
            r.sqp_iterations
                .map_or("–".to_string(), |[m, x]| format!("{m:.1}/{x:.0}")),
            trio(r.error_cm),
            trio(r.true_error_cm),
            opt2(r.relative_error_pct),
            opt2(r.avg_angular_velocity_deg_s),
            r.violations,
            r.relaxed_steps,
            r.statuses.iteration_limit,
            r.statuses.failed(),
            r.deadline_misses,
            r.dropped_frames
        );
    }
    outln!();
    outln!("Table I — velocity std of the target, raw → filtered [m/s] (reduction)");
    for r in results {
        if let Some((raw, f)) = &r.filter {
            let red = sinew::sim::metrics::reduction_pct(raw, f);
            let cell = |a: usize| {
                format!(
                    "{:.3} → {:.3} ({:.0} %)",
                    raw[a].speed_std, f[a].speed_std, red[a].speed_std
                )
            };
            outln!(
                "{:<18} x {:<26} y {:<26} z {:<26}",
                r.name,
                cell(0),
                cell(1),
                cell(2)
            );
        }
    }
    Ok(())
}

/// `mean/rms/max` with 3 decimals, or `–` when missing.
fn trio(v: Option<[f64; 3]>) -> String {
    v.map_or("–".into(), |v| {
        format!("{:.3}/{:.3}/{:.3}", v[0], v[1], v[2])
    })
}

/// A number with 2 decimals, or `–` when missing.
fn opt2(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.2}"))
}
