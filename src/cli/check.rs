//! `sinew check`: validate a configuration and print a summary.

use super::{load, CliResult};
use sinew::core::KinematicModel;
use std::path::Path;

pub fn run(path: &Path) -> CliResult {
    let cfg = load(path)?;
    let r = &cfg.robot;
    // [hardware] is validated by its own reader; `valid` covers it too.
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let hw = sinew::hardware::HardwareConfig::from_str(&text, path, r.dof(), r.actuator_count())
        .map_err(|e| e.to_string())?;
    outln!("{}: valid", path.display());
    outln!(
        "robot {:?}: {} segments, {} configuration coordinates, backbone {:.4} m, convention {:?}",
        cfg.robot_name,
        r.segment_count(),
        r.dof(),
        r.backbone_length(),
        r.pcc().convention()
    );
    outln!("kind: {}", r.kind());
    for (i, s) in r.pcc().segment_specs().enumerate() {
        outln!(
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
        Some(c) => outln!(
            "camera: {:?} mount, {}×{} px, fx = {:.1} px",
            c.mount,
            c.intrinsics.width,
            c.intrinsics.height,
            c.intrinsics.fx
        ),
        None => outln!("camera: none"),
    }
    if let Some(h) = hw {
        outln!(
            "hardware: {} motors (ids {:?}) on {} at {} bit/s",
            h.motors.len(),
            h.ids(),
            h.device,
            h.baud
        );
    }
    Ok(())
}
