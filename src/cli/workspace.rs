//! `sinew workspace`: sample the reachable workspace.

use super::{load, CliResult};
use std::path::Path;

/// Largest accepted `--samples` (the points are kept for the picture).
const MAX_SAMPLES: usize = 10_000_000;

pub fn run(path: &Path, samples: usize, seed: u64, out: &Path) -> CliResult {
    if !(1..=MAX_SAMPLES).contains(&samples) {
        return Err(format!(
            "--samples must lie in [1, {MAX_SAMPLES}], got {samples}"
        ));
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
    outln!("wrote {} and {}", csv.display(), svg.display());
    Ok(())
}
