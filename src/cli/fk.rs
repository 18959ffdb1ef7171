//! `sinew fk`: forward kinematics of one configuration.

use super::{load, CliResult};
use serde_json::json;
use sinew::core::KinematicModel;
use std::path::Path;

pub(crate) fn parse_q(text: &str, n: usize) -> Result<Vec<f64>, String> {
    let q: Vec<f64> = text
        .split(',')
        .map(|s| {
            let s = s.trim();
            let max = sinew::core::window::MAX_CONFIGURATION;
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() && v.abs() <= max => Ok(v),
                Ok(v) if v.is_finite() => {
                    Err(format!("--q: {s:?} lies outside [-{max}, {max}] rad"))
                }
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

pub fn run(path: &Path, q: &str, as_json: bool) -> CliResult {
    let cfg = load(path)?;
    let r = &cfg.robot;
    let q = parse_q(q, r.dof())?;
    let err = |e: sinew::core::ModelError| e.to_string();
    let t = r.tip_pose(&q).map_err(err)?.to_homogeneous();
    let planes = r.pcc().curvature_and_plane(&q).map_err(err)?;
    let lengths = r.pcc().tendon_lengths(&q).map_err(err)?;
    let rows: Vec<[f64; 4]> = (0..4)
        .map(|i| [t[(i, 0)], t[(i, 1)], t[(i, 2)], t[(i, 3)]])
        .collect();
    // No non-finite number is ever printed as a result.
    let finite = rows.iter().flatten().all(|v| v.is_finite())
        && planes.iter().all(|(k, b)| k.is_finite() && b.is_finite())
        && lengths.iter().flatten().all(|v| v.is_finite());
    if !finite {
        return Err(format!(
            "--q: the kinematics of this configuration are not finite ({})",
            path.display()
        ));
    }
    if as_json {
        let out = json!({
            "q": q,
            "tip_pose": rows,
            "tip_position": [t[(0, 3)], t[(1, 3)], t[(2, 3)]],
            "segments": planes.iter().map(|(k, b)| json!({"curvature": k, "bending_plane": b})).collect::<Vec<_>>(),
            "tendon_lengths": lengths,
        });
        outln!(
            "{}",
            serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
        );
    } else {
        outln!(
            "tip position [m]: ({:.6}, {:.6}, {:.6})",
            t[(0, 3)],
            t[(1, 3)],
            t[(2, 3)]
        );
        outln!("tip pose (world ← tip):");
        for row in &rows {
            outln!(
                "  {:>10.6} {:>10.6} {:>10.6} {:>10.6}",
                row[0],
                row[1],
                row[2],
                row[3]
            );
        }
        outln!(
            "{:>8} {:>14} {:>16}  tendon lengths [m]",
            "segment",
            "κ [1/m]",
            "β [rad]"
        );
        for (i, ((k, b), l)) in planes.iter().zip(&lengths).enumerate() {
            let l: Vec<String> = l.iter().map(|v| format!("{v:.6}")).collect();
            outln!("{i:>8} {k:>14.6} {b:>16.6}  {}", l.join(" "));
        }
    }
    Ok(())
}
