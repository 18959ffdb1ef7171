//! `sinew workspace`: sample the reachable workspace.

use super::{load, CliResult};
use std::path::Path;

pub fn run(path: &Path, samples: usize, seed: u64, out: &Path) -> CliResult {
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
    outln!("wrote {} and {}", csv.display(), svg.display());
    Ok(())
}
