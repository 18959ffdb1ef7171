//! Figures from a recording: the 3-D backbone snapshot sequence (like the
//! paper's Fig. 7 (a)/(b)) as SVG, and SVG → PNG (resvg).

use crate::recorder::SEGMENT_RGB;
use nalgebra::Vector3;
use plotters::prelude::*;
use sinew_core::{KinematicModel, Pose};
use std::path::Path;

/// A figure could not be drawn, read or written.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {reason}")]
pub struct FigureError {
    /// The file.
    pub file: String,
    /// Why.
    pub reason: String,
}

fn err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> FigureError + '_ {
    move |e| FigureError {
        file: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// One snapshot: a time and the configuration then.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Time [s].
    pub t: f64,
    /// Configuration [rad].
    pub q: Vec<f64>,
    /// The target then [m, world].
    pub target: Vector3<f64>,
}

/// `count` indices evenly spread over `0..n` (first and last included).
pub fn spread(n: usize, count: usize) -> Vec<usize> {
    if n == 0 || count == 0 {
        return Vec::new();
    }
    if count == 1 || n == 1 {
        return vec![n - 1];
    }
    let mut v: Vec<usize> = (0..count)
        .map(|j| ((j as f64) * (n - 1) as f64 / (count - 1) as f64).round() as usize)
        .collect();
    v.dedup();
    v
}

type Pt = (f64, f64, f64);

/// The backbone snapshot figure: the poses of `snapshots` (one colour per
/// segment, later poses more opaque, the time at each tip), the target path
/// `path` (black) and the true target path `truth` (grey, when known), in a
/// 3-D view with equal axis scales and the x–z and y–z side views. Axes in
/// metres, world frame (z up from the base).
pub fn snapshots_svg<M: KinematicModel>(
    model: &M,
    snapshots: &[Snapshot],
    path: &[Vector3<f64>],
    truth: &[Vector3<f64>],
    title: &str,
    file: &Path,
) -> Result<(), FigureError> {
    let e = err(file);
    let samples = 16;
    let mut poses: Vec<Pose> = Vec::new();
    // Segment polylines per snapshot.
    let mut shapes: Vec<Vec<Vec<Vector3<f64>>>> = Vec::new();
    for s in snapshots {
        model
            .backbone_poses(&s.q, samples, &mut poses)
            .map_err(err(file))?;
        shapes.push(
            (0..model.segment_count())
                .map(|g| {
                    poses[g * samples..=(g + 1) * samples]
                        .iter()
                        .map(|p| p.translation.vector)
                        .collect()
                })
                .collect(),
        );
    }
    let all = shapes
        .iter()
        .flatten()
        .flatten()
        .chain(path)
        .chain(truth)
        .chain(snapshots.iter().map(|s| &s.target));
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for p in all {
        if p.iter().all(|v| v.is_finite()) {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
    }
    if !lo.iter().all(|v| v.is_finite()) {
        return Err(FigureError {
            file: file.display().to_string(),
            reason: "nothing to draw".into(),
        });
    }
    // Equal scales: a cube around the drawn points.
    let half = ((hi - lo).max() / 2.0 * 1.08).max(0.05);
    let c = (lo + hi) / 2.0;
    let r = |i: usize| (c[i] - half)..(c[i] + half);
    let root = SVGBackend::new(file, (1500, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(&e)?;
    let (left, right) = root.split_horizontally(860);
    let side = right.split_evenly((2, 1));
    let alpha = |j: usize| 0.3 + 0.7 * (j as f64 + 1.0) / snapshots.len().max(1) as f64;
    // 3-D: chart coordinates (x, z, y) so that z is up.
    {
        let mut chart = ChartBuilder::on(&left)
            .caption(
                "backbone snapshots (3-D, equal scales, axes in m)",
                ("sans-serif", 18),
            )
            .margin(20)
            .build_cartesian_3d(r(0), r(2), r(1))
            .map_err(&e)?;
        chart.with_projection(|mut p| {
            p.pitch = 0.35;
            p.yaw = 0.75;
            p.scale = 0.85;
            p.into_matrix()
        });
        chart
            .configure_axes()
            .x_formatter(&|v| format!("{v:.2}"))
            .y_formatter(&|v| format!("{v:.2}"))
            .z_formatter(&|v| format!("{v:.2}"))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(&e)?;
        let to3 = |p: &Vector3<f64>| -> Pt { (p.x, p.z, p.y) };
        let lab = ("sans-serif", 17).into_font().color(&BLACK);
        // Each axis name beside the middle of the edge plotters ticks.
        for (text, at) in [
            ("x [m]", (c.x, c.z - half, c.y + half * 1.3)),
            ("y [m]", (c.x + half * 1.3, c.z - half, c.y)),
            ("z [m]", (c.x - half, c.z + half * 1.08, c.y + half)),
        ] {
            chart
                .draw_series(std::iter::once(Text::new(text, at, lab.clone())))
                .map_err(&e)?;
        }
        chart
            .draw_series(LineSeries::new(path.iter().map(to3), BLACK.stroke_width(1)))
            .map_err(&e)?
            .label("target path (filtered, the planner's)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(1)));
        if truth.len() > 1 {
            chart
                .draw_series(LineSeries::new(
                    truth.iter().map(to3),
                    RGBColor(140, 140, 140).mix(0.8).stroke_width(3),
                ))
                .map_err(&e)?
                .label("true target path")
                .legend(|(x, y)| {
                    PathElement::new(
                        [(x, y), (x + 20, y)],
                        RGBColor(140, 140, 140).stroke_width(3),
                    )
                });
        }
        for (j, (shape, s)) in shapes.iter().zip(snapshots).enumerate() {
            for (g, seg) in shape.iter().enumerate() {
                let (r8, g8, b8) = SEGMENT_RGB[g % SEGMENT_RGB.len()];
                let style = RGBColor(r8, g8, b8).mix(alpha(j)).stroke_width(4);
                let series = chart
                    .draw_series(LineSeries::new(seg.iter().map(to3), style))
                    .map_err(&e)?;
                if j + 1 == shapes.len() {
                    series
                        .label(format!("segment {}", g + 1))
                        .legend(move |(x, y)| {
                            PathElement::new(
                                [(x, y), (x + 20, y)],
                                RGBColor(r8, g8, b8).stroke_width(4),
                            )
                        });
                }
            }
            chart
                .draw_series(std::iter::once(Circle::new(
                    to3(&s.target),
                    5,
                    RGBColor(214, 39, 40).mix(alpha(j)).filled(),
                )))
                .map_err(&e)?;
            if let Some(tip) = shape.last().and_then(|seg| seg.last()) {
                chart
                    .draw_series(std::iter::once(Text::new(
                        format!("{:.1} s", s.t),
                        to3(tip),
                        ("sans-serif", 14).into_font().color(&BLACK),
                    )))
                    .map_err(&e)?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(&e)?;
    }
    // Side views.
    for (panel, (a, b, an, bn)) in side
        .iter()
        .zip([(0, 2, "x [m]", "z [m]"), (1, 2, "y [m]", "z [m]")])
    {
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "{} – {} side view (red dots: target at each pose)",
                    &an[..1],
                    &bn[..1]
                ),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(
                {
                    // Equal scales: widen the horizontal range to the
                    // plotting area's aspect ratio.
                    let (w, h) = panel.dim_in_pixel();
                    let aspect = (w as f64 - 75.0) / (h as f64 - 85.0).max(1.0);
                    let hw = half * aspect.max(1.0);
                    (c[a] - hw)..(c[a] + hw)
                },
                r(b),
            )
            .map_err(&e)?;
        chart
            .configure_mesh()
            .x_desc(an)
            .y_desc(bn)
            .x_label_formatter(&|v| format!("{v:.2}"))
            .y_label_formatter(&|v| format!("{v:.2}"))
            .draw()
            .map_err(&e)?;
        let to2 = move |p: &Vector3<f64>| (p[a], p[b]);
        chart
            .draw_series(LineSeries::new(path.iter().map(to2), BLACK.stroke_width(1)))
            .map_err(&e)?;
        if truth.len() > 1 {
            chart
                .draw_series(LineSeries::new(
                    truth.iter().map(to2),
                    RGBColor(140, 140, 140).mix(0.8).stroke_width(3),
                ))
                .map_err(&e)?;
        }
        for (j, (shape, s)) in shapes.iter().zip(snapshots).enumerate() {
            for (g, seg) in shape.iter().enumerate() {
                let (r8, g8, b8) = SEGMENT_RGB[g % SEGMENT_RGB.len()];
                chart
                    .draw_series(LineSeries::new(
                        seg.iter().map(to2),
                        RGBColor(r8, g8, b8).mix(alpha(j)).stroke_width(3),
                    ))
                    .map_err(&e)?;
            }
            chart
                .draw_series(std::iter::once(Circle::new(
                    to2(&s.target),
                    4,
                    RGBColor(214, 39, 40).mix(alpha(j)).filled(),
                )))
                .map_err(&e)?;
        }
    }
    root.present().map_err(&e)?;
    Ok(())
}

/// Render SVG files to PNG (resvg; text with the system's fonts, the
/// generic `sans-serif` mapped to an installed sans face).
pub struct PngRenderer {
    options: resvg::usvg::Options<'static>,
}

impl Default for PngRenderer {
    fn default() -> Self {
        Self::new()
    }
}

impl PngRenderer {
    /// Load the system's fonts.
    pub fn new() -> Self {
        let mut options = resvg::usvg::Options::default();
        let db = options.fontdb_mut();
        db.load_system_fonts();
        let has = |db: &resvg::usvg::fontdb::Database, name: &str| {
            db.faces()
                .any(|f| f.families.iter().any(|(n, _)| n == name))
        };
        if !has(db, "Arial") {
            let pick = ["DejaVu Sans", "Liberation Sans", "Noto Sans", "FreeSans"]
                .into_iter()
                .find(|n| has(db, n))
                .map(str::to_string)
                .or_else(|| {
                    db.faces()
                        .next()
                        .and_then(|f| f.families.first().map(|(n, _)| n.clone()))
                });
            if let Some(name) = pick {
                db.set_sans_serif_family(name);
            }
        }
        PngRenderer { options }
    }

    /// Render `svg` to `png` at its own size.
    pub fn render(&self, svg: &Path, png: &Path) -> Result<(), FigureError> {
        let data = std::fs::read(svg).map_err(err(svg))?;
        let tree = resvg::usvg::Tree::from_data(&data, &self.options).map_err(err(svg))?;
        let size = tree.size().to_int_size();
        let mut pixmap =
            resvg::tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| {
                FigureError {
                    file: svg.display().to_string(),
                    reason: "empty picture".into(),
                }
            })?;
        pixmap.fill(resvg::tiny_skia::Color::WHITE);
        resvg::render(
            &tree,
            resvg::tiny_skia::Transform::default(),
            &mut pixmap.as_mut(),
        );
        pixmap.save_png(png).map_err(err(png))
    }
}

#[cfg(test)]
mod tests {
    use super::spread;

    #[test]
    fn spread_picks_first_and_last() {
        assert_eq!(spread(11, 6), vec![0, 2, 4, 6, 8, 10]);
        assert_eq!(spread(3, 6), vec![0, 1, 2]);
        assert_eq!(spread(1, 6), vec![0]);
        assert!(spread(0, 6).is_empty());
    }
}
