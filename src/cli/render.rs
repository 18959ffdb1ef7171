//! Output shared by the commands: JSON of scenario results, Table I, per-step CSV and plots.

use super::CliResult;
use serde_json::json;
use sinew::sim::metrics::{reduction_pct, AxisStats, MotionStats};
use std::path::Path;

pub fn scenario_json(r: &sinew::sim::ScenarioResult) -> serde_json::Value {
    let trio = |v: Option<[f64; 3]>| v.map(|v| json!({"mean": v[0], "rms": v[1], "max": v[2]}));
    let filter = r.filter.as_ref().map(|(raw, f)| {
        json!({
            "raw": stats_json(raw),
            "filtered": stats_json(f),
            "reduction_pct": stats_json(&reduction_pct(raw, f)),
            "frames": r.steps,
            "rejected": r.rejected,
            "retracted": r.retracted,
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
        "inexact_qp_steps": r.inexact_qp_steps,
        "statuses": r.statuses.entries().iter().map(|(k, n)| ((*k).to_string(), json!(n))).collect::<serde_json::Map<_, _>>(),
        "deadline_misses": r.deadline_misses,
        "worst_deadline_ratio": r.worst_deadline_ratio,
        "worst_cpu_deadline_ratio": r.worst_cpu_deadline_ratio,
        "preempted_misses": r.preempted_misses,
        "steps_without_target": r.steps_without_target,
        "uncertain_hands": r.uncertain_hands,
        "hold_steps": r.hold_steps,
        "hold_motion_cm": r.hold_motion_cm,
        "acquire_steps": r.acquire_steps,
        "longest_acquire_s": r.longest_acquire_s,
        "tracking_true_error_cm": trio(r.tracking_true_error_cm),
        "sqp_iterations": r.sqp_iterations.map(|v| json!({"mean": v[0], "max": v[1]})),
        "qp_iterations": r.qp_iterations.map(|v| json!({"mean": v[0], "max": v[1]})),
        "dropped_frames": r.dropped_frames,
        "out_of_view_frames": r.out_of_view_frames.map(|(o, _)| o),
        "palm_outside_image_frames": r.out_of_view_frames.map(|(_, c)| c),
        "occluded_frames": r.scene_frames.map(|(o, _)| o),
        "second_hand_frames": r.scene_frames.map(|(_, s)| s),
        "filter": filter,
    })
}

/// The per-step CSV of a scenario (`DIR/NAME.csv`), written line by line as
/// the loop runs (a [`StepSink`](sinew::sim::StepSink)): memory does not
/// grow with the run. The first write error is kept and reported by
/// `finish`; later steps are not written.
pub struct CsvSteps {
    path: std::path::PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
    error: Option<String>,
    line: String,
}

impl CsvSteps {
    /// Create `DIR/NAME.csv` with its header for a robot with `dof` coordinates.
    pub fn create(dir: &Path, name: &str, dof: usize) -> Result<CsvSteps, String> {
        use std::io::Write;
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let path = dir.join(format!("{name}.csv"));
        let err = |e: std::io::Error| format!("{}: {e}", path.display());
        let mut file = std::io::BufWriter::new(std::fs::File::create(&path).map_err(err)?);
        let mut header = String::from(
            "t,tip_x,tip_y,tip_z,target_x,target_y,target_z,true_x,true_y,true_z,error_m",
        );
        for i in 0..dof {
            header.push_str(&format!(",q{i}"));
        }
        // (The nominal model's tip last: columns added later go at the end,
        // so readers by position keep working.)
        header.push_str(",plan_time_us,status,model_tip_x,model_tip_y,model_tip_z\n");
        file.write_all(header.as_bytes()).map_err(err)?;
        Ok(CsvSteps {
            path,
            file: Some(file),
            error: None,
            line: String::new(),
        })
    }
}

impl sinew::sim::StepSink for CsvSteps {
    fn step(&mut self, l: &sinew::sim::StepLog) {
        use std::fmt::Write as _;
        use std::io::Write as _;
        let Some(file) = self.file.as_mut() else {
            return;
        };
        let line = &mut self.line;
        line.clear();
        let _ = write!(
            line,
            "{},{},{},{},{},{},{},{},{},{},{}",
            l.t,
            l.tip.x,
            l.tip.y,
            l.tip.z,
            l.target.x,
            l.target.y,
            l.target.z,
            opt(l.truth.map(|p| p.x)),
            opt(l.truth.map(|p| p.y)),
            opt(l.truth.map(|p| p.z)),
            (l.model_tip - l.target).norm()
        );
        for q in &l.q {
            let _ = write!(line, ",{q}");
        }
        let _ = writeln!(
            line,
            ",{},{},{},{},{}",
            l.plan_time * 1e6,
            l.status.as_str(),
            l.model_tip.x,
            l.model_tip.y,
            l.model_tip.z
        );
        if let Err(e) = file.write_all(line.as_bytes()) {
            self.error = Some(format!("{}: {e}", self.path.display()));
            self.file = None;
        }
    }

    fn finish(&mut self) -> Result<(), String> {
        use std::io::Write as _;
        if let Some(mut f) = self.file.take() {
            if let Err(e) = f.flush() {
                self.error = Some(format!("{}: {e}", self.path.display()));
            }
        }
        self.error.take().map_or(Ok(()), Err)
    }
}

/// The plots of a scenario (`DIR/NAME-tracking.svg`, `DIR/NAME-target.svg`)
/// from its evenly spaced plot samples.
pub fn write_plots(dir: &Path, r: &sinew::sim::ScenarioResult) -> CliResult {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let t: Vec<f64> = r.plot_log.iter().map(|l| l.t).collect();
    // Tip and target in one frame, the planner's (see `StepLog::model_tip`).
    let tip: Vec<_> = r.plot_log.iter().map(|l| l.model_tip).collect();
    let target: Vec<_> = r.plot_log.iter().map(|l| l.target).collect();
    let bend: Vec<Vec<f64>> = r.plot_log.iter().map(|l| l.bend.clone()).collect();
    let plan_us: Vec<f64> = r.plot_log.iter().map(|l| l.plan_time * 1e6).collect();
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

/// A number, or an empty CSV cell when it is missing.
fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// JSON object `{"x": {...}, "y": {...}, "z": {...}}`.
pub fn stats_json(s: &MotionStats) -> serde_json::Value {
    let axis = |a: &AxisStats| serde_json::json!({"avg_speed": a.avg_speed, "speed_std": a.speed_std, "max_velocity_change": a.max_velocity_change});
    serde_json::json!({"x": axis(&s[0]), "y": axis(&s[1]), "z": axis(&s[2])})
}

/// Table I as text: raw, filtered, Δ and reduction per axis and statistic.
pub fn table(raw: &MotionStats, filtered: &MotionStats) -> String {
    let red = reduction_pct(raw, filtered);
    let mut s = format!(
        "{:<24} {:>10} {:>10} {:>10} {:>10}\n",
        "", "raw", "filtered", "Δ", "reduction"
    );
    for (a, name) in ["X", "Y", "Z"].iter().enumerate() {
        s.push_str(&format!("{name} direction\n"));
        for (label, r, f, p) in [
            (
                "avg speed [m/s]",
                raw[a].avg_speed,
                filtered[a].avg_speed,
                red[a].avg_speed,
            ),
            (
                "velocity std [m/s]",
                raw[a].speed_std,
                filtered[a].speed_std,
                red[a].speed_std,
            ),
            (
                "max Δv per frame [m/s]",
                raw[a].max_velocity_change,
                filtered[a].max_velocity_change,
                red[a].max_velocity_change,
            ),
        ] {
            s.push_str(&format!(
                "  {label:<22} {r:>10.4} {f:>10.4} {:>10.4} {p:>9.1}%\n",
                r - f
            ));
        }
    }
    s
}

/// `Err` naming the first non-finite entry of any of the statistics.
pub fn finite_stats(all: &[&MotionStats]) -> Result<(), String> {
    for s in all {
        for (a, axis) in s.iter().enumerate() {
            for (name, v) in [
                ("avg_speed", axis.avg_speed),
                ("speed_std", axis.speed_std),
                ("max_velocity_change", axis.max_velocity_change),
            ] {
                if !v.is_finite() {
                    return Err(format!(
                        "Table I: {name} along {} is not finite ({v}); the stream's numbers are out of range",
                        ["x", "y", "z"][a]
                    ));
                }
            }
        }
    }
    Ok(())
}
