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

/// Colour of raw series.
pub const RAW: RGBColor = RGBColor(214, 39, 40);
/// Colour of filtered series.
pub const FILTERED: RGBColor = RGBColor(31, 119, 180);

/// A time series of positions [s, m].
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Times [s].
    pub t: &'a [f64],
    /// Positions [m].
    pub p: &'a [Vector3<f64>],
    /// Drawn dashed (raw) or solid (filtered).
    pub dashed: bool,
    /// Colour.
    pub color: RGBColor,
}

/// Raw (dashed) and filtered (solid) trajectories like the paper's Fig. 6:
/// x, y and z over time and the 3-D path.
pub fn trajectories_svg(series: &[Series], title: &str, path: &Path) -> Result<(), PlotError> {
    let e = err(path);
    let root = SVGBackend::new(path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(&e)?;
    let panels = root.split_evenly((2, 2));
    let tr = range(series.iter().flat_map(|s| s.t.iter().copied()));
    for (a, name) in ["x", "y", "z"].iter().enumerate() {
        let yr = range(series.iter().flat_map(|s| s.p.iter().map(move |p| p[a])));
        let mut chart = ChartBuilder::on(&panels[a])
            .caption(format!("{name}(t)"), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(tr.clone(), yr)
            .map_err(&e)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(format!("{name} [m]"))
            .draw()
            .map_err(&e)?;
        for s in series {
            let pts = s.t.iter().zip(s.p).map(|(t, p)| (*t, p[a]));
            if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts, 4, 3, s.color.stroke_width(1)))
                    .map_err(&e)?
                    .label(s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], s.color));
            } else {
                chart
                    .draw_series(LineSeries::new(pts, s.color.stroke_width(2)))
                    .map_err(&e)?
                    .label(s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], s.color));
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(&e)?;
    }
    let (xr, yr, zr) = (
        range(series.iter().flat_map(|s| s.p.iter().map(|p| p.x))),
        range(series.iter().flat_map(|s| s.p.iter().map(|p| p.y))),
        range(series.iter().flat_map(|s| s.p.iter().map(|p| p.z))),
    );
    let mut chart = ChartBuilder::on(&panels[3])
        .caption("3-D path", ("sans-serif", 16))
        .margin(10)
        .build_cartesian_3d(xr, zr, yr)
        .map_err(&e)?;
    chart.configure_axes().draw().map_err(&e)?;
    for s in series {
        let pts = s.p.iter().map(|p| (p.x, p.z, p.y));
        if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts, 4, 3, s.color.stroke_width(1)))
                .map_err(&e)?;
        } else {
            chart
                .draw_series(LineSeries::new(pts, s.color.stroke_width(2)))
                .map_err(&e)?;
        }
    }
    root.present().map_err(&e)?;
    Ok(())
}

/// Closed-loop tracking like the paper's Fig. 7: actual (solid) vs desired
/// (dashed) tip position per axis [m], the Euclidean error [cm], the
/// segments' bending angles [deg] and the planning time per step [µs].
pub struct Tracking<'a> {
    /// Times [s].
    pub t: &'a [f64],
    /// Actual tip positions [m].
    pub tip: &'a [Vector3<f64>],
    /// Desired (filtered target) positions [m].
    pub target: &'a [Vector3<f64>],
    /// Bending angle |θ_s| of each segment per step [rad].
    pub bend: &'a [Vec<f64>],
    /// Planning time per step [µs].
    pub plan_us: &'a [f64],
}

/// Draw a [`Tracking`] record.
pub fn tracking_svg(title: &str, d: &Tracking, path: &Path) -> Result<(), PlotError> {
    let e = err(path);
    let root = SVGBackend::new(path, (1500, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(&e)?;
    let panels = root.split_evenly((2, 3));
    let tr = range(d.t.iter().copied());
    let line_panel = |i: usize,
                      caption: &str,
                      ylabel: &str,
                      lines: Vec<(Vec<(f64, f64)>, RGBColor, bool, String)>|
     -> Result<(), PlotError> {
        let yr = range(lines.iter().flat_map(|l| l.0.iter().map(|p| p.1)));
        let mut chart = ChartBuilder::on(&panels[i])
            .caption(caption, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(tr.clone(), yr)
            .map_err(&e)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(ylabel)
            .draw()
            .map_err(&e)?;
        for (pts, color, dashed, label) in lines {
            let c = color;
            if dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts, 5, 3, c.stroke_width(2)))
                    .map_err(&e)?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
            } else {
                chart
                    .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                    .map_err(&e)?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(&e)?;
        Ok(())
    };
    for (a, name) in ["x", "y", "z"].iter().enumerate() {
        line_panel(
            a,
            &format!("tip {name}: actual vs desired"),
            &format!("{name} [m]"),
            vec![
                (
                    d.t.iter().zip(d.target).map(|(t, p)| (*t, p[a])).collect(),
                    RAW,
                    true,
                    "desired".into(),
                ),
                (
                    d.t.iter().zip(d.tip).map(|(t, p)| (*t, p[a])).collect(),
                    FILTERED,
                    false,
                    "actual".into(),
                ),
            ],
        )?;
    }
    line_panel(
        3,
        "Euclidean error",
        "error [cm]",
        vec![(
            d.t.iter()
                .zip(d.tip.iter().zip(d.target))
                .map(|(t, (a, b))| (*t, (a - b).norm() * 100.0))
                .collect(),
            RAW,
            false,
            "|tip − desired|".into(),
        )],
    )?;
    let palette = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
    ];
    let nseg = d.bend.first().map_or(0, |b| b.len());
    line_panel(
        4,
        "bending angles",
        "|θ| [deg]",
        (0..nseg)
            .map(|s| {
                (
                    d.t.iter()
                        .zip(d.bend)
                        .map(|(t, b)| (*t, b[s].to_degrees()))
                        .collect(),
                    palette[s % 4],
                    false,
                    format!("θ{}", s + 1),
                )
            })
            .collect(),
    )?;
    line_panel(
        5,
        "planning time per step",
        "time [µs]",
        vec![(
            d.t.iter().copied().zip(d.plan_us.iter().copied()).collect(),
            FILTERED,
            false,
            "plan".into(),
        )],
    )?;
    root.present().map_err(&e)?;
    Ok(())
}
