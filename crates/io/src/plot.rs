//! SVG plots (plotters' SVG backend; no system fonts needed).

use nalgebra::Vector3;
use plotters::prelude::*;
use std::path::Path;
use thiserror::Error;

/// A plot could not be drawn or written.
#[derive(Debug, Error)]
#[error("{file}: cannot draw plot: {reason}")]
pub struct PlotError {
    /// Output file.
    pub file: String,
    /// Why.
    pub reason: String,
}

fn err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError {
        file: path.display().to_string(),
        reason: e.to_string(),
    }
}

fn range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
        (l.min(v), h.max(v))
    });
    if !lo.is_finite() || !hi.is_finite() {
        return -1.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad)..(hi + pad)
}

/// Reachable-workspace picture like the paper's Fig. 2: a 3-D view of the
/// sampled tip positions and their x–z, y–z and x–y projections [m].
pub fn workspace_svg(points: &[Vector3<f64>], title: &str, path: &Path) -> Result<(), PlotError> {
    let e = err(path);
    let root = SVGBackend::new(path, (1200, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(&e)?;
    let panels = root.split_evenly((2, 2));
    let color = RGBColor(31, 119, 180).mix(0.35);
    let (xr, yr, zr) = (
        range(points.iter().map(|p| p.x)),
        range(points.iter().map(|p| p.y)),
        range(points.iter().map(|p| p.z)),
    );
    {
        let mut chart = ChartBuilder::on(&panels[0])
            .caption("tip positions (3-D)", ("sans-serif", 18))
            .margin(10)
            .build_cartesian_3d(xr.clone(), zr.clone(), yr.clone())
            .map_err(&e)?;
        chart.configure_axes().draw().map_err(&e)?;
        chart
            .draw_series(
                points
                    .iter()
                    .map(|p| Circle::new((p.x, p.z, p.y), 1, color.filled())),
            )
            .map_err(&e)?;
    }
    let views: [(&str, &str, fn(&Vector3<f64>) -> (f64, f64), _, _); 3] = [
        ("x [m]", "z [m]", |p| (p.x, p.z), xr.clone(), zr.clone()),
        ("y [m]", "z [m]", |p| (p.y, p.z), yr.clone(), zr),
        ("x [m]", "y [m]", |p| (p.x, p.y), xr, yr),
    ];
    for (panel, (xl, yl, f, a, b)) in panels[1..].iter().zip(views) {
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("{} – {} projection", &xl[..1], &yl[..1]),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(a, b)
            .map_err(&e)?;
        chart
            .configure_mesh()
            .x_desc(xl)
            .y_desc(yl)
            .draw()
            .map_err(&e)?;
        chart
            .draw_series(points.iter().map(|p| Circle::new(f(p), 1, color.filled())))
            .map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}
