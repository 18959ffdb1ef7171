//! `sinew filter`: landmark stream → EKF, Table I.

use super::{load, CliResult};
use serde_json::json;
use sinew::core::KinematicModel;
use std::path::Path;

pub fn run(config: &Path, landmarks: &Path, as_json: bool, out: Option<&Path>) -> CliResult {
    use super::render::{stats_json, table};
    use sinew::io::landmarks::LandmarkReader;
    use sinew::sim::metrics::{motion_stats, reduction_pct};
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
        errln!(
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
            outln!("wrote {} and {}", path.display(), svg.display());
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
        outln!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
        );
    } else {
        outln!(
            "{}: {} frames ({} without a hand), {} measurements rejected by the gate, {} lines skipped",
            landmarks.display(),
            counts.frames,
            counts.empty_frames,
            counts.rejected,
            reader.skipped.len()
        );
        out!("{}", table(&rs, &fs));
    }
    Ok(())
}
