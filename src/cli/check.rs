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
    if let Some(hw) = &hw {
        hw.check_rest(r).map_err(|e| e.to_string())?;
    }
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
    for sc in &cfg.scenarios {
        outln!("scenario {:?}: {}", sc.name, describe(sc));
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

/// One line about a scenario: its motion, duration, camera and events.
fn describe(sc: &sinew::io::scenario::Scenario) -> String {
    use sinew::io::scenario::{Motion, Plane, ScenarioCamera};
    let plane = |p: &Plane| match p {
        Plane::Yz => "the yz-plane".to_string(),
        Plane::Xy => "the xy-plane".to_string(),
        Plane::Xz => "the xz-plane".to_string(),
        Plane::Axes(u, v) => format!(
            "the plane spanned by [{:.3}, {:.3}, {:.3}] and [{:.3}, {:.3}, {:.3}]",
            u.x, u.y, u.z, v.x, v.y, v.z
        ),
    };
    let mut s = match &sc.motion {
        Motion::Depth {
            directions,
            distance,
            amplitude,
            period,
            ..
        } => format!(
            "depth, {directions} directions × {:.2} s, palm {distance:.3} m from the camera ± {amplitude:.3} m every {period:.2} s",
            sc.duration
        ),
        Motion::Circle {
            plane: p,
            radius,
            speed,
            ..
        } => format!(
            "circle r = {radius:.3} m in {} at {speed:.3} m/s, {:.2} s",
            plane(p),
            sc.duration
        ),
        Motion::Figure8 {
            plane: p,
            size,
            speed,
            ..
        } => format!(
            "figure8 half-width {size:.3} m in {} at {speed:.3} m/s peak, {:.2} s",
            plane(p),
            sc.duration
        ),
        Motion::Path(w) => format!(
            "path of {} waypoints over {:.2} s{}, peak speed {:.3} m/s, {:.2} s",
            w.points().len(),
            w.end_time(),
            if w.repeats() { " (repeating)" } else { "" },
            w.peak_speed(),
            sc.duration
        ),
    };
    s += match sc.camera {
        ScenarioCamera::Tip => ", tip camera",
        ScenarioCamera::World(_) => ", world camera",
    };
    if !sc.occlusions.is_empty() {
        // The time hidden in each run: the bursts' union within the run.
        let mut bursts: Vec<(f64, f64)> = sc
            .occlusions
            .iter()
            .map(|&(a, l)| (a.min(sc.duration), (a + l).min(sc.duration)))
            .collect();
        bursts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (mut total, mut reach) = (0.0, 0.0_f64);
        for (a, b) in bursts {
            let a = a.max(reach);
            if b > a {
                total += b - a;
                reach = b;
            }
        }
        s += &format!(
            ", {} occlusion bursts ({total:.2} s of each run hidden)",
            sc.occlusions.len()
        );
    }
    if let Some(h) = &sc.second_hand {
        s += &format!(
            ", a second {} hand from {:.2} s to {:.2} s",
            if h.right { "right" } else { "left" },
            h.start,
            h.start + h.length
        );
    }
    if let Some(r) = &sc.rotation {
        s += &format!(
            ", the palm turning ±{:.1}° every {:.2} s",
            r.amplitude.to_degrees(),
            r.period
        );
    }
    s
}
