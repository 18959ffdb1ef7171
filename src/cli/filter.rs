//! `sinew filter`: landmark stream → EKF, Table I. Memory stays bounded
//! however long the stream: statistics are running ones, the CSV is written
//! as frames arrive, the plot keeps evenly spaced samples.

use super::{load, CliResult};
use serde_json::json;
use sinew::core::KinematicModel;
use std::io::Write;
use std::path::Path;

pub fn run(config: &Path, landmarks: &Path, as_json: bool, out: Option<&Path>) -> CliResult {
    use super::render::{finite_stats, stats_json, table};
    use sinew::io::landmarks::LandmarkReader;
    use sinew::sim::metrics::{reduction_pct, Decimated, MotionAccumulator};
    use sinew::vision::intent::IntentPipeline;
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
    let mut csv = match out {
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            let path = dir.join("filtered.csv");
            let mut f = std::io::BufWriter::new(
                std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?,
            );
            f.write_all(
                b"t,raw_x,raw_y,raw_z,filtered_x,filtered_y,filtered_z,vx,vy,vz,rejected\n",
            )
            .map_err(|e| format!("{}: {e}", path.display()))?;
            Some((path, f))
        }
        None => None,
    };
    let mut reader = LandmarkReader::new(input);
    let mut pipeline = IntentPipeline::new(camera, cfg.vision, cfg.estimator);
    let q0 = vec![0.0; cfg.robot.dof()];
    let (mut raw_stats, mut f_stats) = (MotionAccumulator::default(), MotionAccumulator::default());
    let (mut raw_plot, mut f_plot) = (Decimated::default(), Decimated::default());
    let mut line = String::new();
    for frame in reader.by_ref() {
        let r = pipeline.process(&frame, &cfg.robot, &q0);
        if let Some(p) = r.raw {
            raw_stats.push(r.t, p);
            raw_plot.push_with(|| (r.t, p));
        }
        if let Some(s) = r.filtered {
            f_stats.push(r.t, s.position);
            f_plot.push_with(|| (r.t, s.position));
        }
        if let Some((path, f)) = csv.as_mut() {
            use std::fmt::Write as _;
            let o = |o: Option<f64>| o.map_or(String::new(), |v| v.to_string());
            line.clear();
            let _ = writeln!(
                line,
                "{},{},{},{},{},{},{},{},{},{},{}",
                r.t,
                o(r.raw.map(|p| p.x)),
                o(r.raw.map(|p| p.y)),
                o(r.raw.map(|p| p.z)),
                o(r.filtered.map(|s| s.position.x)),
                o(r.filtered.map(|s| s.position.y)),
                o(r.filtered.map(|s| s.position.z)),
                o(r.filtered.map(|s| s.velocity.x)),
                o(r.filtered.map(|s| s.velocity.y)),
                o(r.filtered.map(|s| s.velocity.z)),
                r.rejected as u8
            );
            f.write_all(line.as_bytes())
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
    }
    for s in &reader.skipped {
        errln!(
            "warning: {}:{}: skipped: {}",
            landmarks.display(),
            s.line,
            s.reason
        );
    }
    let skipped = reader.skipped_lines();
    if skipped > reader.skipped.len() {
        errln!(
            "warning: {}: {} more lines skipped",
            landmarks.display(),
            skipped - reader.skipped.len()
        );
    }
    if let Some(e) = &reader.error {
        return Err(format!("{}: {e}", landmarks.display()));
    }
    if let Some((path, mut f)) = csv.take() {
        f.flush().map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let counts = pipeline.counts;
    let (rs, fs) = match (raw_stats.stats(), f_stats.stats()) {
        (Some(a), Some(b)) => (a, b),
        _ => {
            return Err(format!(
                "{}: fewer than 3 usable frames ({} frames read, {} lines skipped)",
                landmarks.display(),
                counts.frames,
                skipped
            ))
        }
    };
    let red = reduction_pct(&rs, &fs);
    finite_stats(&[&rs, &fs, &red]).map_err(|e| format!("{}: {e}", landmarks.display()))?;
    if let Some(dir) = out {
        let path = dir.join("filtered.csv");
        let svg = dir.join("filtered.svg");
        let (tr, raw): (Vec<f64>, Vec<_>) = raw_plot.into_items().into_iter().unzip();
        let (tf, filt): (Vec<f64>, Vec<_>) = f_plot.into_items().into_iter().unzip();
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
            outln!("wrote {} and {}", path.display(), svg.display());
        }
    }
    if as_json {
        let v = json!({
            "raw": stats_json(&rs),
            "filtered": stats_json(&fs),
            "reduction_pct": stats_json(&red),
            "frames": counts.frames,
            "empty_frames": counts.empty_frames,
            "rejected": counts.rejected,
            "retracted": counts.retracted,
            "unusable_hands": counts.unusable_hands,
            "uncertain_hands": counts.uncertain_hands,
            "calibrating_hands": counts.calibrating_hands,
            "skipped_lines": skipped,
            "tracks": pipeline.tracker.tracks.len(),
        });
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
        );
    } else {
        outln!(
            "{}: {} frames ({} without a hand), {} measurements rejected by the gate, {} taken back, {} lines skipped",
            landmarks.display(),
            counts.frames,
            counts.empty_frames,
            counts.rejected,
            counts.retracted,
            skipped
        );
        out!("{}", table(&rs, &fs));
    }
    Ok(())
}
