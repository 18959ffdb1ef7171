//! `sinew report`: the paper's figures from a recording — Fig. 6 (raw vs
//! filtered target), Fig. 7 (tracking per axis, Euclidean error, bending
//! angles, planning time) and the 3-D backbone snapshot sequence, each as
//! SVG and PNG, per scenario (a live run's recording: one set).

use super::CliResult;
use nalgebra::Vector3;
use sinew::record::figures::{snapshots_svg, spread, PngRenderer, Snapshot};
use sinew::record::Recording;
use std::path::{Path, PathBuf};

pub fn run(recording: &Path, out: &Path) -> CliResult {
    let rec = Recording::open(recording).map_err(|e| e.to_string())?;
    let cfg = sinew::record::replay::recorded_config(&rec)
        .map_err(|e| format!("{}: {e}", recording.display()))?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut names: Vec<&str> = Vec::new();
    for r in &rec.runs {
        if !names.contains(&r.scenario.as_str()) {
            names.push(&r.scenario);
        }
    }
    let png = PngRenderer::new();
    let mut written: Vec<PathBuf> = Vec::new();
    for name in names {
        let runs: Vec<usize> = rec
            .runs
            .iter()
            .filter(|r| r.scenario == name)
            .map(|r| r.run)
            .collect();
        let label = if name.is_empty() { "run" } else { name };
        let steps: Vec<_> = rec.steps.iter().filter(|s| runs.contains(&s.run)).collect();
        if steps.is_empty() {
            continue;
        }
        let v3 = |a: &[f64; 3]| Vector3::new(a[0], a[1], a[2]);
        // Fig. 7.
        let t: Vec<f64> = steps.iter().map(|s| s.t + s.dt).collect();
        // Tip and target in one frame, the planner's (older recordings
        // without the nominal model's tip: the recorded tip).
        let tip: Vec<_> = steps
            .iter()
            .map(|s| v3(s.model_tip.as_ref().unwrap_or(&s.tip)))
            .collect();
        let target: Vec<_> = steps.iter().map(|s| v3(&s.target)).collect();
        let bend: Vec<Vec<f64>> = steps.iter().map(|s| s.bend.clone()).collect();
        let plan_us: Vec<f64> = steps.iter().map(|s| s.plan_time * 1e6).collect();
        let tracking = out.join(format!("{label}-tracking.svg"));
        sinew::io::plot::tracking_svg(
            &format!("{label}: closed-loop tracking (Fig. 7)"),
            &sinew::io::plot::Tracking {
                t: &t,
                tip: &tip,
                target: &target,
                bend: &bend,
                plan_us: &plan_us,
            },
            &tracking,
        )
        .map_err(|e| e.to_string())?;
        written.push(tracking);
        // Fig. 6.
        let (mut rt, mut rp) = (Vec::new(), Vec::new());
        for r in rec.raw.iter().filter(|r| runs.contains(&r.run)) {
            for m in &r.measurements {
                rt.push(m.t);
                rp.push(v3(&m.position));
            }
        }
        let (mut ft, mut fp) = (Vec::new(), Vec::new());
        for f in rec.filtered.iter().filter(|f| runs.contains(&f.run)) {
            if let Some(p) = &f.target {
                ft.push(f.t);
                fp.push(v3(p));
            }
        }
        if !rt.is_empty() || !ft.is_empty() {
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
            let target_svg = out.join(format!("{label}-target.svg"));
            sinew::io::plot::trajectories_svg(
                &series,
                &format!("{label}: target raw (dashed) and filtered (solid) (Fig. 6)"),
                &target_svg,
            )
            .map_err(|e| e.to_string())?;
            written.push(target_svg);
        }
        // 3-D snapshots: six poses over the run.
        let snaps: Vec<Snapshot> = spread(steps.len(), 6)
            .into_iter()
            .map(|i| Snapshot {
                t: steps[i].t + steps[i].dt,
                q: steps[i].measured.clone(),
                target: v3(&steps[i].target),
            })
            .collect();
        let truth: Vec<_> = steps
            .iter()
            .filter_map(|s| s.truth.as_ref().map(v3))
            .collect();
        let snap_svg = out.join(format!("{label}-snapshots.svg"));
        snapshots_svg(
            &cfg.robot,
            &snaps,
            &target,
            &truth,
            &format!("{label}: backbone at six instants, target path"),
            &snap_svg,
        )
        .map_err(|e| e.to_string())?;
        written.push(snap_svg);
    }
    if written.is_empty() {
        return Err(format!(
            "{}: the recording has no steps",
            recording.display()
        ));
    }
    for svg in &written {
        png.render(svg, &svg.with_extension("png"))
            .map_err(|e| e.to_string())?;
        outln!("{}", svg.display());
        outln!("{}", svg.with_extension("png").display());
    }
    Ok(())
}
