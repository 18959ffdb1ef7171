//! The `sinew` command-line tool.

use clap::{Parser, Subcommand};
use serde_json::json;
use sinew::core::KinematicModel;
use sinew::io::Config;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "sinew",
    version,
    about = "Real-time trajectory optimization for tendon-driven continuum robots"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a configuration file and print a short summary.
    Check {
        /// Configuration file (TOML).
        config: PathBuf,
    },
    /// Forward kinematics: tip pose, curvatures and tendon lengths for a configuration.
    Fk {
        /// Configuration file (TOML).
        config: PathBuf,
        /// Configuration q = θx1,θy1,θx2,θy2,… [rad], comma separated.
        #[arg(long, allow_hyphen_values = true)]
        q: String,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Plan one sliding window (WINDOW.json) with the SQP planner.
    Plan {
        /// Configuration file (TOML).
        config: PathBuf,
        /// Window file (JSON; schema in the README).
        window: PathBuf,
        /// QP backend (overrides the window file's `solver.backend`).
        #[arg(long)]
        solver: Option<String>,
        /// Print one JSON object instead of a summary.
        #[arg(long)]
        json: bool,
    },
    /// Filter a MediaPipe landmark stream (JSON lines) into a target
    /// trajectory and report Table I (raw vs filtered velocity statistics).
    Filter {
        /// Configuration file (TOML) with a [camera] section.
        config: PathBuf,
        /// Landmark stream, one JSON frame per line (`-`: standard input).
        landmarks: PathBuf,
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Write the filtered trajectory (CSV) and a Fig. 6-style SVG here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the paper's experiments in closed-loop simulation and report
    /// Tables I and II.
    Simulate {
        /// Configuration file (TOML) with [camera], [simulation] and [[scenario]].
        config: PathBuf,
        /// Scenario name, or `all`.
        #[arg(long, default_value = "all")]
        scenario: String,
        /// QP backend (overrides [simulation] solver).
        #[arg(long)]
        solver: Option<String>,
        /// Random seed of the camera noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Shorten every scenario by this factor (0 < f ≤ 1).
        #[arg(long, default_value_t = 1.0)]
        duration_scale: f64,
        /// Print one JSON object instead of the tables.
        #[arg(long)]
        json: bool,
        /// Write per-step CSV and Fig. 6/7-style SVG plots here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Sample the reachable workspace: CSV of tip positions and an SVG picture.
    Workspace {
        /// Configuration file (TOML).
        config: PathBuf,
        /// Number of sampled configurations.
        #[arg(long, default_value_t = 5000)]
        samples: usize,
        /// Random seed (the sampling is reproducible).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { config } => check(&config),
        Command::Fk { config, q, json } => fk(&config, &q, json),
        Command::Workspace {
            config,
            samples,
            seed,
            out,
        } => workspace(&config, samples, seed, &out),
        Command::Plan {
            config,
            window,
            solver,
            json,
        } => plan(&config, &window, solver.as_deref(), json),
        Command::Filter {
            config,
            landmarks,
            json,
            out,
        } => filter(&config, &landmarks, json, out.as_deref()),
        Command::Simulate {
            config,
            scenario,
            solver,
            seed,
            duration_scale,
            json,
            out,
        } => simulate(
            &config,
            &scenario,
            solver.as_deref(),
            seed,
            duration_scale,
            json,
            out.as_deref(),
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::from(2)
        }
    }
}

type CliResult = Result<(), String>;

fn load(path: &Path) -> Result<Config, String> {
    Config::load(path).map_err(|e| e.to_string())
}

fn check(path: &Path) -> CliResult {
    let cfg = load(path)?;
    let r = &cfg.robot;
    println!("{}: valid", path.display());
    println!(
        "robot {:?}: {} segments, {} configuration coordinates, backbone {:.4} m, convention {:?}",
        cfg.robot_name,
        r.segment_count(),
        r.dof(),
        r.backbone_length(),
        r.convention()
    );
    for (i, s) in r.segment_specs().enumerate() {
        println!(
            "  segment {i}: L = {:.4} m, {} tendons, κmax = {:.3} 1/m (bend ≤ {:.1}°), travel ±{:.4} m, rate ≤ {:.3} rad/s",
            s.length,
            s.tendons.len(),
            s.kappa_max,
            (s.kappa_max * s.length).to_degrees(),
            s.tendon_travel,
            s.max_bending_rate
        );
    }
    match &cfg.camera {
        Some(c) => println!(
            "camera: {:?} mount, {}×{} px, fx = {:.1} px",
            c.mount, c.intrinsics.width, c.intrinsics.height, c.intrinsics.fx
        ),
        None => println!("camera: none"),
    }
    Ok(())
}

fn parse_q(text: &str, n: usize) -> Result<Vec<f64>, String> {
    let q: Vec<f64> = text
        .split(',')
        .map(|s| {
            let s = s.trim();
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!("--q: {s:?} is not a finite number")),
            }
        })
        .collect::<Result<_, _>>()?;
    if q.len() != n {
        return Err(format!(
            "--q: the robot has {n} configuration coordinates (θx, θy per segment), got {}",
            q.len()
        ));
    }
    Ok(q)
}

fn fk(path: &Path, q: &str, as_json: bool) -> CliResult {
    let cfg = load(path)?;
    let r = &cfg.robot;
    let q = parse_q(q, r.dof())?;
    let err = |e: sinew::core::ModelError| e.to_string();
    let t = r.tip_pose(&q).map_err(err)?.to_homogeneous();
    let planes = r.curvature_and_plane(&q).map_err(err)?;
    let lengths = r.tendon_lengths(&q).map_err(err)?;
    let rows: Vec<[f64; 4]> = (0..4)
        .map(|i| [t[(i, 0)], t[(i, 1)], t[(i, 2)], t[(i, 3)]])
        .collect();
    if as_json {
        let out = json!({
            "q": q,
            "tip_pose": rows,
            "tip_position": [t[(0, 3)], t[(1, 3)], t[(2, 3)]],
            "segments": planes.iter().map(|(k, b)| json!({"curvature": k, "bending_plane": b})).collect::<Vec<_>>(),
            "tendon_lengths": lengths,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "tip position [m]: ({:.6}, {:.6}, {:.6})",
            t[(0, 3)],
            t[(1, 3)],
            t[(2, 3)]
        );
        println!("tip pose (world ← tip):");
        for row in &rows {
            println!(
                "  {:>10.6} {:>10.6} {:>10.6} {:>10.6}",
                row[0], row[1], row[2], row[3]
            );
        }
        println!(
            "{:>8} {:>14} {:>16}  tendon lengths [m]",
            "segment", "κ [1/m]", "β [rad]"
        );
        for (i, ((k, b), l)) in planes.iter().zip(&lengths).enumerate() {
            let l: Vec<String> = l.iter().map(|v| format!("{v:.6}")).collect();
            println!("{i:>8} {k:>14.6} {b:>16.6}  {}", l.join(" "));
        }
    }
    Ok(())
}

fn workspace(path: &Path, samples: usize, seed: u64, out: &Path) -> CliResult {
    if samples == 0 {
        return Err("--samples must be at least 1".into());
    }
    let cfg = load(path)?;
    let points = sinew::models::sample_workspace(&cfg.robot, samples, seed);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let csv = out.join("workspace.csv");
    let mut text = String::from("x,y,z\n");
    for p in &points {
        text.push_str(&format!("{},{},{}\n", p.x, p.y, p.z));
    }
    std::fs::write(&csv, text).map_err(|e| format!("{}: {e}", csv.display()))?;
    let svg = out.join("workspace.svg");
    sinew::io::plot::workspace_svg(
        &points,
        &format!(
            "Reachable workspace of {} ({} samples)",
            cfg.robot_name,
            points.len()
        ),
        &svg,
    )
    .map_err(|e| e.to_string())?;
    println!("wrote {} and {}", csv.display(), svg.display());
    Ok(())
}

fn plan(config: &Path, window: &Path, solver: Option<&str>, as_json: bool) -> CliResult {
    use sinew::core::planner::Planner;
    let cfg = load(config)?;
    let robot = cfg.robot;
    let n = robot.dof();
    let file = sinew::io::WindowFile::load(window, n).map_err(|e| e.to_string())?;
    let name = solver
        .or(file.solver.backend.as_deref())
        .unwrap_or("clarabel");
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
    let mut planner = Planner::new(robot, backend, horizon, settings).map_err(|e| e.to_string())?;
    let report = planner
        .plan(&file.window)
        .map_err(|e| format!("{}: {e}", window.display()))?
        .clone();
    let nodes: Vec<Vec<f64>> = (0..=horizon).map(|i| planner.node(i).to_vec()).collect();
    let term = |k: &str| report.term(k).unwrap_or(0.0);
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
            "status": report.status.as_str(),
            "solve_time_us": report.solve_time.as_secs_f64() * 1e6,
            "solver": planner.solver_name(),
            "kept_previous": report.kept_previous,
            "kkt": {"stationarity": report.kkt.stationarity, "feasibility": report.kkt.feasibility, "complementarity": report.kkt.complementarity},
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "{}: {} after {} SQP iterations in {:.0} µs ({} backend)",
            window.display(),
            report.status.as_str(),
            report.iterations,
            report.solve_time.as_secs_f64() * 1e6,
            planner.solver_name()
        );
        println!(
            "objective {:.6e} = smooth {:.6e} + align {:.6e} + cont {:.6e}",
            report.objective,
            term("smooth"),
            term("align"),
            term("cont")
        );
        println!(
            "terminal error {:.4} m, slack {:.4} m",
            report.terminal_error, report.terminal_slack
        );
        let v = report.max_violation;
        println!(
            "max violation: curvature {:.1e} 1/m, travel {:.1e} m, rate {:.1e} rad/s",
            v.curvature, v.travel, v.rate
        );
        for (i, q) in nodes.iter().enumerate() {
            let q: Vec<String> = q.iter().map(|v| format!("{v:>9.5}")).collect();
            println!("  node {i:>3}: {}", q.join(" "));
        }
    }
    Ok(())
}

fn filter(config: &Path, landmarks: &Path, as_json: bool, out: Option<&Path>) -> CliResult {
    use sinew::io::intent::IntentPipeline;
    use sinew::io::landmarks::LandmarkReader;
    use sinew::io::metrics::{motion_stats, reduction_pct, stats_json, table};
    let cfg = load(config)?;
    let camera = cfg.camera.clone().ok_or_else(|| {
        format!(
            "{}: `camera`: a [camera] section is needed to filter landmarks",
            config.display()
        )
    })?;
    let input: Box<dyn std::io::BufRead> = if landmarks == Path::new("-") {
        Box::new(std::io::stdin().lock())
    } else {
        let file = std::fs::File::open(landmarks)
            .map_err(|e| format!("{}: cannot read: {e}", landmarks.display()))?;
        Box::new(std::io::BufReader::new(file))
    };
    let mut reader = LandmarkReader::new(input);
    let mut pipeline = IntentPipeline::new(camera, cfg.vision, cfg.estimator);
    let q0 = vec![0.0; cfg.robot.dof()];
    let (mut tr, mut raw, mut tf, mut filt) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut csv =
        String::from("t,raw_x,raw_y,raw_z,filtered_x,filtered_y,filtered_z,vx,vy,vz,rejected\n");
    for frame in reader.by_ref() {
        let r = pipeline.process(&frame, &cfg.robot, &q0);
        if let Some(p) = r.raw {
            tr.push(r.t);
            raw.push(p);
        }
        if let Some(s) = r.filtered {
            tf.push(r.t);
            filt.push(s.position);
        }
        let f = |o: Option<f64>| o.map_or(String::new(), |v| v.to_string());
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{}\n",
            r.t,
            f(r.raw.map(|p| p.x)),
            f(r.raw.map(|p| p.y)),
            f(r.raw.map(|p| p.z)),
            f(r.filtered.map(|s| s.position.x)),
            f(r.filtered.map(|s| s.position.y)),
            f(r.filtered.map(|s| s.position.z)),
            f(r.filtered.map(|s| s.velocity.x)),
            f(r.filtered.map(|s| s.velocity.y)),
            f(r.filtered.map(|s| s.velocity.z)),
            r.rejected as u8
        ));
    }
    for s in &reader.skipped {
        eprintln!(
            "warning: {}:{}: skipped: {}",
            landmarks.display(),
            s.line,
            s.reason
        );
    }
    let counts = pipeline.counts;
    let (rs, fs) = match (motion_stats(&tr, &raw), motion_stats(&tf, &filt)) {
        (Some(a), Some(b)) => (a, b),
        _ => {
            return Err(format!(
                "{}: fewer than 3 usable frames ({} frames read, {} lines skipped)",
                landmarks.display(),
                counts.frames,
                reader.skipped.len()
            ))
        }
    };
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let path = dir.join("filtered.csv");
        std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
        let svg = dir.join("filtered.svg");
        let series = [
            sinew::io::plot::Series {
                label: "raw",
                t: &tr,
                p: &raw,
                dashed: true,
                color: sinew::io::plot::RAW,
            },
            sinew::io::plot::Series {
                label: "EKF",
                t: &tf,
                p: &filt,
                dashed: false,
                color: sinew::io::plot::FILTERED,
            },
        ];
        sinew::io::plot::trajectories_svg(
            &series,
            &format!(
                "{}: raw (dashed) and filtered (solid) target",
                landmarks.display()
            ),
            &svg,
        )
        .map_err(|e| e.to_string())?;
        if !as_json {
            println!("wrote {} and {}", path.display(), svg.display());
        }
    }
    if as_json {
        let v = json!({
            "raw": stats_json(&rs),
            "filtered": stats_json(&fs),
            "reduction_pct": stats_json(&reduction_pct(&rs, &fs)),
            "frames": counts.frames,
            "empty_frames": counts.empty_frames,
            "rejected": counts.rejected,
            "unusable_hands": counts.unusable_hands,
            "skipped_lines": reader.skipped.len(),
            "tracks": pipeline.tracker.tracks.len(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "{}: {} frames ({} without a hand), {} measurements rejected by the gate, {} lines skipped",
            landmarks.display(),
            counts.frames,
            counts.empty_frames,
            counts.rejected,
            reader.skipped.len()
        );
        print!("{}", table(&rs, &fs));
    }
    Ok(())
}

fn simulate(
    config: &Path,
    which: &str,
    solver: Option<&str>,
    seed: u64,
    scale: f64,
    as_json: bool,
    out: Option<&Path>,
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
    let mut results = Vec::new();
    for sc in scenarios {
        if let Some(b) = &bar {
            b.set_prefix(sc.name.clone());
            b.set_position(0);
        }
        let r = sinew::sim::run(&cfg, sc, &solver, seed, scale, &mut |done, total| {
            if let Some(b) = &bar {
                b.set_length(total as u64);
                b.set_position(done as u64);
            }
        })
        .map_err(|e| format!("{}: scenario {}: {e}", config.display(), sc.name))?;
        if let Some(dir) = out {
            write_scenario(dir, &r)?;
        }
        results.push(r);
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if as_json {
        let list: Vec<_> = results.iter().map(scenario_json).collect();
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"solver": solver, "seed": seed, "scenarios": list})
            )
            .map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    println!(
        "sinew simulate {} — backend {solver}, seed {seed}",
        config.display()
    );
    println!();
    println!("Table II — tracking (errors after the warm-up, tip vs target at the same time)");
    println!(
        "{:<18} {:>6} {:>22} {:>20} {:>20} {:>7} {:>8} {:>5} {:>7} {:>7} {:>7}",
        "scenario",
        "steps",
        "plan µs med/p99/max",
        "err cm mean/rms/max",
        "true cm mean/rms/max",
        "rel %",
        "ang °/s",
        "viol",
        "relaxed",
        "misses",
        "dropped"
    );
    for r in &results {
        println!(
            "{:<18} {:>6} {:>22} {:>20} {:>20} {:>7.2} {:>8.2} {:>5} {:>7} {:>7} {:>7}",
            r.name,
            r.steps,
            format!(
                "{:.0}/{:.0}/{:.0}",
                r.plan_time_us[0], r.plan_time_us[1], r.plan_time_us[2]
            ),
            format!(
                "{:.3}/{:.3}/{:.3}",
                r.error_cm[0], r.error_cm[1], r.error_cm[2]
            ),
            format!(
                "{:.3}/{:.3}/{:.3}",
                r.true_error_cm[0], r.true_error_cm[1], r.true_error_cm[2]
            ),
            r.relative_error_pct,
            r.avg_angular_velocity_deg_s,
            r.violations,
            r.relaxed_steps,
            r.deadline_misses,
            r.dropped_frames
        );
    }
    println!();
    println!("Table I — velocity std of the target, raw → filtered [m/s] (reduction)");
    for r in &results {
        if let Some((raw, f)) = &r.filter {
            let red = sinew::io::metrics::reduction_pct(raw, f);
            let cell = |a: usize| {
                format!(
                    "{:.3} → {:.3} ({:.0} %)",
                    raw[a].speed_std, f[a].speed_std, red[a].speed_std
                )
            };
            println!(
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

fn scenario_json(r: &sinew::sim::ScenarioResult) -> serde_json::Value {
    let trio = |v: [f64; 3]| json!({"mean": v[0], "rms": v[1], "max": v[2]});
    let filter = r.filter.as_ref().map(|(raw, f)| {
        json!({
            "raw": sinew::io::metrics::stats_json(raw),
            "filtered": sinew::io::metrics::stats_json(f),
            "reduction_pct": sinew::io::metrics::stats_json(&sinew::io::metrics::reduction_pct(raw, f)),
            "frames": r.steps,
            "rejected": r.rejected,
            "skipped_lines": 0,
        })
    });
    json!({
        "name": r.name,
        "steps": r.steps,
        "plan_time_us": {"median": r.plan_time_us[0], "p99": r.plan_time_us[1], "max": r.plan_time_us[2]},
        "error_cm": trio(r.error_cm),
        "true_error_cm": trio(r.true_error_cm),
        "relative_error_pct": r.relative_error_pct,
        "avg_angular_velocity_deg_s": r.avg_angular_velocity_deg_s,
        "violations": r.violations,
        "relaxed_steps": r.relaxed_steps,
        "deadline_misses": r.deadline_misses,
        "dropped_frames": r.dropped_frames,
        "filter": filter,
    })
}

fn write_scenario(dir: &Path, r: &sinew::sim::ScenarioResult) -> CliResult {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv =
        String::from("t,tip_x,tip_y,tip_z,target_x,target_y,target_z,true_x,true_y,true_z,error_m");
    let n = r.log.first().map_or(0, |l| l.q.len());
    for i in 0..n {
        csv.push_str(&format!(",q{i}"));
    }
    csv.push_str(",plan_time_us,status\n");
    for l in &r.log {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{}",
            l.t,
            l.tip.x,
            l.tip.y,
            l.tip.z,
            l.target.x,
            l.target.y,
            l.target.z,
            l.truth.x,
            l.truth.y,
            l.truth.z,
            (l.tip - l.target).norm()
        ));
        for q in &l.q {
            csv.push_str(&format!(",{q}"));
        }
        csv.push_str(&format!(",{},{}\n", l.plan_time * 1e6, l.status.as_str()));
    }
    let path = dir.join(format!("{}.csv", r.name));
    std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
    let t: Vec<f64> = r.log.iter().map(|l| l.t).collect();
    let tip: Vec<_> = r.log.iter().map(|l| l.tip).collect();
    let target: Vec<_> = r.log.iter().map(|l| l.target).collect();
    let bend: Vec<Vec<f64>> = r
        .log
        .iter()
        .map(|l| l.q.chunks(2).map(|c| c[0].hypot(c[1])).collect())
        .collect();
    let plan_us: Vec<f64> = r.log.iter().map(|l| l.plan_time * 1e6).collect();
    let rec = sinew::io::plot::Tracking {
        t: &t,
        tip: &tip,
        target: &target,
        bend: &bend,
        plan_us: &plan_us,
    };
    sinew::io::plot::tracking_svg(
        &format!("{}: closed-loop tracking", r.name),
        &rec,
        &dir.join(format!("{}-tracking.svg", r.name)),
    )
    .map_err(|e| e.to_string())?;
    let (rt, rp): (Vec<f64>, Vec<_>) = r.raw.iter().cloned().unzip();
    let (ft, fp): (Vec<f64>, Vec<_>) = r.filtered.iter().cloned().unzip();
    let series = [
        sinew::io::plot::Series {
            label: "raw",
            t: &rt,
            p: &rp,
            dashed: true,
            color: sinew::io::plot::RAW,
        },
        sinew::io::plot::Series {
            label: "EKF",
            t: &ft,
            p: &fp,
            dashed: false,
            color: sinew::io::plot::FILTERED,
        },
    ];
    sinew::io::plot::trajectories_svg(
        &series,
        &format!("{}: target raw (dashed) and filtered (solid)", r.name),
        &dir.join(format!("{}-target.svg", r.name)),
    )
    .map_err(|e| e.to_string())?;
    Ok(())
}
