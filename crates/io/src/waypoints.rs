//! Palm paths through waypoints (`kind = "path"` scenarios): a C¹
//! piecewise-cubic curve through positions at given times, and the CSV
//! format that gives them (`t,x,y,z` per line).

use crate::locate::ConfigError;
use nalgebra::Vector3;
use std::io::Read;
use std::path::Path;

/// Most waypoints a path may have.
pub const MAX_WAYPOINTS: usize = 100_000;
/// Largest accepted path CSV [bytes].
pub const MAX_CSV_BYTES: u64 = 16 << 20;
/// Largest coordinate of a waypoint [m] (as for every position of a config).
pub const MAX_COORDINATE: f64 = 1e3;
/// Largest waypoint time [s].
pub const MAX_TIME: f64 = 1e6;
/// Shortest interval between two waypoints [s].
pub const MIN_INTERVAL: f64 = 1e-3;
/// Slowest path speed of [`Waypoints::with_speed`] [m/s].
pub const MIN_SPEED: f64 = 1e-6;
/// Two points closer than this [m] coincide.
const COINCIDE: f64 = 1e-6;

/// A palm path through `points[i]` [m, world] at `times[i]` [s]: a cubic
/// Hermite curve on each interval, its velocity at an interior waypoint the
/// three-point estimate `((t₊−t)·s₋ + (t−t₋)·s₊)/(t₊−t₋)` of the two
/// neighbouring chords' slopes `s₋`, `s₊` (exact for a quadratic motion),
/// so the position and the velocity are continuous. Each velocity is then
/// shortened, if need be, so that `‖v‖·h ≤ 3‖Δp‖` on both intervals it
/// bounds (`h` their lengths, `Δp` their chords: the bound of Fritsch and
/// Carlson's monotone cubics, here on the vector): a waypoint between a
/// short and a long interval cannot fling the curve far off its chords,
/// and a pause (two equal waypoints) is at rest. A path that does not
/// repeat starts and ends at rest (velocity 0 at the first and last
/// waypoint) and holds its last waypoint after its last time (its first
/// before time 0). A repeating path is closed (its last waypoint is its
/// first) and runs round again with period `times.last()`, its velocity
/// continuous across the join.
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoints {
    points: Vec<Vector3<f64>>,
    times: Vec<f64>,
    /// Velocity at each waypoint [m/s].
    velocities: Vec<Vector3<f64>>,
    repeat: bool,
}

impl Waypoints {
    /// The path through `points` at `times` (starting at 0, strictly
    /// increasing); the reason otherwise. With `repeat`, the last point
    /// must equal the first.
    pub fn new(points: Vec<Vector3<f64>>, times: Vec<f64>, repeat: bool) -> Result<Self, String> {
        check_points(&points)?;
        if times.len() != points.len() {
            return Err(format!(
                "{} times for {} waypoints: give one time per waypoint",
                times.len(),
                points.len()
            ));
        }
        if times[0] != 0.0 {
            return Err(format!("the first time must be 0 s, got {:?}", times[0]));
        }
        for (i, w) in times.windows(2).enumerate() {
            if !(w[1].is_finite() && w[1] - w[0] >= MIN_INTERVAL && w[1] <= MAX_TIME) {
                return Err(format!(
                    "times must increase by at least {MIN_INTERVAL} s up to {MAX_TIME:e} s: times[{}] = {:?} after {:?}",
                    i + 1,
                    w[1],
                    w[0]
                ));
            }
        }
        let n = points.len();
        if repeat && (points[n - 1] - points[0]).norm() > 1e-9 {
            return Err(format!(
                "a repeating path is closed: its last waypoint {:?} must equal its first {:?}",
                points[n - 1].as_slice(),
                points[0].as_slice()
            ));
        }
        let mut velocities = vec![Vector3::zeros(); n];
        let slope = |a: usize, b: usize| (points[b] - points[a]) / (times[b] - times[a]);
        for i in 1..n - 1 {
            let (h0, h1) = (times[i] - times[i - 1], times[i + 1] - times[i]);
            velocities[i] = (slope(i - 1, i) * h1 + slope(i, i + 1) * h0) / (h0 + h1);
        }
        if repeat && n >= 3 {
            // Across the join: the last interval before it, the first after.
            let (h0, h1) = (times[n - 1] - times[n - 2], times[1]);
            let v = (slope(n - 2, n - 1) * h1 + slope(0, 1) * h0) / (h0 + h1);
            velocities[0] = v;
            velocities[n - 1] = v;
        }
        // ‖v‖·h ≤ 3‖Δp‖ on every interval, at both of its ends (at the join
        // of a repeating path both ends are one waypoint: the smaller
        // velocity is kept for both).
        for k in 0..n - 1 {
            let limit = 3.0 * (points[k + 1] - points[k]).norm() / (times[k + 1] - times[k]);
            for i in [k, k + 1] {
                let speed = velocities[i].norm();
                if speed > limit {
                    velocities[i] *= limit / speed;
                }
            }
        }
        if repeat && n >= 3 {
            let v = if velocities[0].norm() < velocities[n - 1].norm() {
                velocities[0]
            } else {
                velocities[n - 1]
            };
            velocities[0] = v;
            velocities[n - 1] = v;
        }
        if let Some(i) = velocities
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(format!("the velocity at waypoint {i} is not finite"));
        }
        Ok(Waypoints {
            points,
            times,
            velocities,
            repeat,
        })
    }

    /// The path through `points` at a path speed of `speed` [m/s] along
    /// its chords (waypoint times from the chord lengths, at least
    /// [`MIN_INTERVAL`] apart; consecutive points must differ, and `speed`
    /// be at least [`MIN_SPEED`]). With `repeat`, the path is closed back to
    /// the first point (appended; a last point within 1e-6 m of the first is
    /// replaced by it).
    pub fn with_speed(
        mut points: Vec<Vector3<f64>>,
        speed: f64,
        repeat: bool,
    ) -> Result<Self, String> {
        check_points(&points)?;
        if !(speed.is_finite() && speed >= MIN_SPEED) {
            return Err(format!(
                "the speed must be at least {MIN_SPEED:e} m/s, got {speed:?}"
            ));
        }
        let last = points.len() - 1;
        if repeat {
            if (points[last] - points[0]).norm() <= COINCIDE {
                points[last] = points[0];
            } else {
                points.push(points[0]);
            }
        }
        let mut times = vec![0.0];
        for (i, w) in points.windows(2).enumerate() {
            let d = (w[1] - w[0]).norm();
            if d < COINCIDE {
                return Err(format!(
                    "waypoints {i} and {} coincide: with a speed, consecutive waypoints must be apart (or give `times`)",
                    i + 1
                ));
            }
            times.push(times[i] + (d / speed).max(MIN_INTERVAL));
        }
        if times[times.len() - 1] > MAX_TIME {
            return Err(format!(
                "at {speed:e} m/s the path takes {:.3e} s, more than {MAX_TIME:e} s",
                times[times.len() - 1]
            ));
        }
        Waypoints::new(points, times, repeat)
    }

    /// The waypoints [m, world].
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// The waypoint times [s].
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Whether the path runs round again after its last time.
    pub fn repeats(&self) -> bool {
        self.repeat
    }

    /// Time of the last waypoint (the period of a repeating path) [s].
    pub fn end_time(&self) -> f64 {
        self.times[self.times.len() - 1]
    }

    /// Largest speed along the path [m/s], sampled at 32 points of every
    /// interval (the velocity is a quadratic in time on each).
    pub fn peak_speed(&self) -> f64 {
        let mut peak = 0.0_f64;
        for w in self.times.windows(2) {
            for k in 0..=32 {
                let t = w[0] + (w[1] - w[0]) * k as f64 / 32.0;
                peak = peak.max(self.velocity(t).norm());
            }
        }
        peak
    }

    /// The interval `i` and the local time `s ∈ [0, 1]` of time `t` (clamped
    /// or wrapped), with the interval's length [s].
    fn locate(&self, t: f64) -> (usize, f64, f64) {
        let end = self.end_time();
        let t = if self.repeat {
            t.rem_euclid(end)
        } else {
            t.clamp(0.0, end)
        };
        let t = if t.is_finite() { t } else { 0.0 };
        // The interval [times[i], times[i+1]] holding t.
        let i = match self.times.partition_point(|&ti| ti <= t) {
            0 => 0,
            k => (k - 1).min(self.times.len() - 2),
        };
        let h = self.times[i + 1] - self.times[i];
        (i, ((t - self.times[i]) / h).clamp(0.0, 1.0), h)
    }

    /// Position at time `t` [s] → [m, world].
    pub fn position(&self, t: f64) -> Vector3<f64> {
        let (i, s, h) = self.locate(t);
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        self.points[i] * h00
            + self.velocities[i] * (h10 * h)
            + self.points[i + 1] * h01
            + self.velocities[i + 1] * (h11 * h)
    }

    /// Velocity at time `t` [s] → [m/s, world] (0 outside a path that does
    /// not repeat).
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        if !self.repeat && (t <= 0.0 || t >= self.end_time()) {
            return Vector3::zeros();
        }
        let (i, s, h) = self.locate(t);
        let s2 = s * s;
        let d00 = 6.0 * s2 - 6.0 * s;
        let d10 = 3.0 * s2 - 4.0 * s + 1.0;
        let d01 = -6.0 * s2 + 6.0 * s;
        let d11 = 3.0 * s2 - 2.0 * s;
        (self.points[i] * d00 + self.points[i + 1] * d01) / h
            + self.velocities[i] * d10
            + self.velocities[i + 1] * d11
    }
}

fn check_points(points: &[Vector3<f64>]) -> Result<(), String> {
    if points.len() < 2 || points.len() > MAX_WAYPOINTS {
        return Err(format!(
            "needs 2 to {MAX_WAYPOINTS} waypoints, got {}",
            points.len()
        ));
    }
    if let Some((i, p)) = points
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|v| v.is_finite() && v.abs() <= MAX_COORDINATE))
    {
        return Err(format!(
            "waypoint {i} {:?}: coordinates must be finite and within ±{MAX_COORDINATE:e} m",
            p.as_slice()
        ));
    }
    Ok(())
}

/// Read a path CSV: one waypoint per line as `t,x,y,z` (time [s], position
/// [m, world]); blank lines and lines starting with `#` are skipped, and the
/// first other line may be the header `t,x,y,z` (a leading byte-order mark
/// is ignored). The times start at 0 and increase by at least
/// [`MIN_INTERVAL`] up to [`MAX_TIME`]; coordinates are within
/// ±[`MAX_COORDINATE`]. Returns (times, points); an error names the file
/// and line. Only a regular file of at most [`MAX_CSV_BYTES`] is read.
pub fn read_csv(path: &Path) -> Result<(Vec<f64>, Vec<Vector3<f64>>), ConfigError> {
    let invalid = |line: usize, key: &str, reason: String| ConfigError::Invalid {
        file: path.to_path_buf(),
        line,
        column: 1,
        key: key.into(),
        reason,
    };
    let io = |source| ConfigError::Io {
        file: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(invalid(1, "csv", "is not a regular file".into()));
    }
    if meta.len() > MAX_CSV_BYTES {
        return Err(invalid(
            1,
            "csv",
            format!("is larger than {MAX_CSV_BYTES} bytes"),
        ));
    }
    let mut text = String::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(MAX_CSV_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(io)?;
    if text.len() as u64 > MAX_CSV_BYTES {
        return Err(invalid(
            1,
            "csv",
            format!("is larger than {MAX_CSV_BYTES} bytes"),
        ));
    }
    let (mut times, mut points) = (Vec::new(), Vec::new());
    let mut header_allowed = true;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let raw = if k == 0 {
            raw.strip_prefix('\u{feff}').unwrap_or(raw)
        } else {
            raw
        };
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if std::mem::take(&mut header_allowed)
            && fields
                .iter()
                .map(|f| f.to_ascii_lowercase())
                .eq(["t", "x", "y", "z"])
        {
            continue;
        }
        if fields.len() != 4 {
            return Err(invalid(
                line,
                "t,x,y,z",
                format!(
                    "needs 4 comma-separated numbers, got {} fields",
                    fields.len()
                ),
            ));
        }
        let mut v = [0.0; 4];
        for (j, (f, name)) in fields.iter().zip(["t", "x", "y", "z"]).enumerate() {
            v[j] = f
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| invalid(line, name, format!("not a finite number: {f:?}")))?;
        }
        match times.last() {
            None if v[0] != 0.0 => {
                return Err(invalid(
                    line,
                    "t",
                    format!("the first time must be 0 s, got {}", v[0]),
                ))
            }
            Some(&last) if !(v[0] - last >= MIN_INTERVAL && v[0] <= MAX_TIME) => {
                return Err(invalid(
                    line,
                    "t",
                    format!(
                        "times must increase by at least {MIN_INTERVAL} s up to {MAX_TIME:e} s: {} after {last}",
                        v[0]
                    ),
                ))
            }
            _ => {}
        }
        if let Some((j, c)) = v[1..]
            .iter()
            .enumerate()
            .find(|(_, c)| c.abs() > MAX_COORDINATE)
        {
            return Err(invalid(
                line,
                ["x", "y", "z"][j],
                format!("{c} m is beyond ±{MAX_COORDINATE:e} m"),
            ));
        }
        if points.len() >= MAX_WAYPOINTS {
            return Err(invalid(
                line,
                "t,x,y,z",
                format!("more than {MAX_WAYPOINTS} waypoints"),
            ));
        }
        times.push(v[0]);
        points.push(Vector3::new(v[1], v[2], v[3]));
    }
    Ok((times, points))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn square() -> Vec<Vector3<f64>> {
        vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.1, 0.1, 0.0),
            Vector3::new(0.0, 0.1, 0.0),
        ]
    }

    #[test]
    fn passes_through_its_waypoints_at_their_times_at_rest_at_the_ends() {
        let w = Waypoints::new(square(), vec![0.0, 1.0, 1.5, 3.0], false).unwrap();
        for (p, &t) in w.points().iter().zip(w.times()) {
            assert!((w.position(t) - p).norm() < 1e-15, "t = {t}");
        }
        assert_eq!(w.velocity(0.0), Vector3::zeros());
        assert_eq!(w.velocity(3.0), Vector3::zeros());
        // Holds outside.
        assert!((w.position(-1.0) - square()[0]).norm() < 1e-15);
        assert!((w.position(10.0) - square()[3]).norm() < 1e-15);
        assert!((w.position(f64::NAN) - square()[0]).norm() < 1e-15);
    }

    #[test]
    fn a_quadratic_motion_is_reproduced_between_interior_waypoints() {
        // p(t) = a t² + b t: the three-point velocities are exact, so the
        // cubic Hermite pieces reproduce it away from the resting ends.
        let (a, b) = (Vector3::new(0.1, -0.2, 0.05), Vector3::new(0.3, 0.0, -0.1));
        let times: Vec<f64> = vec![0.0, 0.4, 1.0, 1.3, 2.0, 2.2, 3.0];
        let pts = times.iter().map(|&t| a * t * t + b * t).collect();
        let w = Waypoints::new(pts, times, false).unwrap();
        for k in 0..=100 {
            let t = 0.4 + 1.8 * k as f64 / 100.0;
            let err = (w.position(t) - (a * t * t + b * t)).norm();
            assert!(err < 1e-14, "t = {t}: {err}");
            let verr = (w.velocity(t) - (a * 2.0 * t + b)).norm();
            assert!(verr < 1e-13, "t = {t}: {verr}");
        }
    }

    #[test]
    fn uneven_intervals_do_not_fling_the_curve_and_a_pause_is_at_rest() {
        // 0.12 m in 1 ms, then 0.12 m in 5 s: the three-point velocity at
        // the middle waypoint is 120 m/s, which over the 5 s interval would
        // swing the palm ~100 m off; limited, ‖v‖·h ≤ 3‖Δp‖ on both sides.
        let pts = vec![
            Vector3::zeros(),
            Vector3::new(0.12, 0.0, 0.0),
            Vector3::new(0.12, 0.12, 0.0),
        ];
        let w = Waypoints::new(pts, vec![0.0, 0.001, 5.0], false).unwrap();
        for k in 0..=1000 {
            let p = w.position(5.0 * k as f64 / 1000.0);
            assert!(p.norm() < 0.4, "t = {}: {p}", 5.0 * k as f64 / 1000.0);
        }
        assert!(w.velocity(0.5).norm() <= 3.0 * 0.12 / 4.999 + 1e-12);
        // A pause: two equal waypoints, at rest between them.
        let pts = vec![
            Vector3::zeros(),
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.1, 0.1, 0.0),
        ];
        let w = Waypoints::new(pts, vec![0.0, 1.0, 2.0, 3.0], false).unwrap();
        for t in [1.0, 1.3, 1.5, 2.0] {
            assert!(w.velocity(t).norm() < 1e-15, "t = {t}");
            assert!((w.position(t) - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-15);
        }
    }

    #[test]
    fn the_peak_speed_is_the_largest_velocity_on_the_path() {
        // Rest to rest over one chord of 0.1 m in 1 s: the cubic's peak
        // speed is 1.5 × the mean, at the middle.
        let w = Waypoints::new(
            vec![Vector3::zeros(), Vector3::new(0.1, 0.0, 0.0)],
            vec![0.0, 1.0],
            false,
        )
        .unwrap();
        assert!((w.peak_speed() - 0.15).abs() < 1e-12, "{}", w.peak_speed());
    }

    #[test]
    fn a_speed_gives_chord_times_and_a_repeat_closes_the_path() {
        let w = Waypoints::with_speed(square(), 0.1, true).unwrap();
        assert_eq!(w.points().len(), 5);
        assert!((w.end_time() - 4.0).abs() < 1e-12);
        assert!((w.position(4.0 + 1.0) - w.position(1.0)).norm() < 1e-15);
        // Continuous velocity across the join.
        let (before, after) = (w.velocity(4.0 - 1e-9), w.velocity(1e-9));
        assert!((before - after).norm() < 1e-6, "{before} {after}");
        assert!(w.velocity(0.0).norm() > 0.05);
    }

    #[test]
    fn bad_paths_are_rejected_with_the_reason() {
        let cases: Vec<(Result<Waypoints, String>, &str)> = vec![
            (
                Waypoints::new(vec![Vector3::zeros()], vec![0.0], false),
                "2 to",
            ),
            (
                Waypoints::new(square(), vec![0.0, 1.0, 2.0], false),
                "one time per",
            ),
            (
                Waypoints::new(square(), vec![0.5, 1.0, 2.0, 3.0], false),
                "first time",
            ),
            (
                Waypoints::new(square(), vec![0.0, 1.0, 1.0, 3.0], false),
                "increase by at least",
            ),
            (
                Waypoints::new(square(), vec![0.0, 1e-320, 2.0, 3.0], false),
                "increase by at least",
            ),
            (
                Waypoints::new(square(), vec![0.0, 1.0, f64::NAN, 3.0], false),
                "increase by at least",
            ),
            (
                Waypoints::with_speed(square(), 1e-300, false),
                "speed must be at least",
            ),
            (
                Waypoints::new(square(), vec![0.0, 1.0, 2.0, 3.0], true),
                "closed",
            ),
            (
                Waypoints::new(
                    vec![Vector3::zeros(), Vector3::new(f64::INFINITY, 0.0, 0.0)],
                    vec![0.0, 1.0],
                    false,
                ),
                "finite",
            ),
            (
                Waypoints::with_speed(vec![Vector3::zeros(), Vector3::zeros()], 1.0, false),
                "coincide",
            ),
        ];
        for (r, want) in cases {
            let e = r.expect_err(want);
            assert!(e.contains(want), "{e:?} should say {want:?}");
        }
    }

    #[test]
    fn csv_rows_header_comments_and_errors_with_their_line() {
        let dir = std::env::temp_dir().join(format!("sinew-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("good.csv");
        std::fs::write(
            &good,
            "# a path\nt, x, y, z\n0,0.1,0,0.4\n\n1.5,0.2,0.1,0.4\n",
        )
        .unwrap();
        let (t, p) = read_csv(&good).unwrap();
        assert_eq!(t, vec![0.0, 1.5]);
        assert_eq!(p[1], Vector3::new(0.2, 0.1, 0.4));
        let cases = [
            ("0,0,0,0\n1,0,0\n", 2, "4 comma-separated"),
            ("0,0,0,0\n1,0,nan,0\n", 2, "`y`"),
            ("0,0,0,0\n0,1,0,0\n", 2, "increase by at least"),
            ("0,0,0,0\n1e-300,1,0,0\n", 2, "increase by at least"),
            ("0.5,0,0,0\n", 1, "first time must be 0"),
            ("0,0,0,0\n1,0,2e3,0\n", 2, "`y`: 2000 m is beyond"),
            ("\u{feff}t,x,y,z\n0,0,0,0\n1,0,2e3,0\n", 3, "`y`"),
            ("0,0,0,0\nt,x,y,z\n", 2, "`t`"),
        ];
        for (i, (text, line, want)) in cases.iter().enumerate() {
            let f = dir.join(format!("bad{i}.csv"));
            std::fs::write(&f, text).unwrap();
            let e = read_csv(&f).unwrap_err().to_string();
            assert!(
                e.contains(&format!("bad{i}.csv:{line}:")) && e.contains(want),
                "{e}"
            );
        }
        assert!(read_csv(&dir)
            .unwrap_err()
            .to_string()
            .contains("regular file"));
        assert!(read_csv(&dir.join("missing.csv")).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    proptest! {
        /// Position and velocity are continuous at every waypoint, and the
        /// velocity is the position's derivative.
        #[test]
        fn the_path_is_c1(
            gaps in proptest::collection::vec(0.05f64..2.0, 2..8),
            coords in proptest::collection::vec(-0.5f64..0.5, 27),
        ) {
            let mut times = vec![0.0];
            for g in &gaps { times.push(times.last().unwrap() + g); }
            let pts: Vec<_> = (0..times.len())
                .map(|i| Vector3::new(coords[3 * i], coords[3 * i + 1], coords[3 * i + 2]))
                .collect();
            let w = Waypoints::new(pts, times.clone(), false).unwrap();
            // Across 2e-9 s the velocity moves by at most the cubic's
            // acceleration (≤ 6·|Δp|/h² ≈ 10/h² here) times 2e-9; a kink
            // would jump it by |Δp|/h.
            let h_min = gaps.iter().fold(f64::INFINITY, |m, g| m.min(*g));
            let tol_v = 1e-7 * (1.0 + 1.0 / (h_min * h_min));
            for &t in &times[1..times.len() - 1] {
                let e = 1e-9;
                prop_assert!((w.position(t - e) - w.position(t + e)).norm() < 1e-7);
                prop_assert!((w.velocity(t - e) - w.velocity(t + e)).norm() < tol_v);
            }
            let (t, h) = (0.5 * (times[0] + times[1]), 1e-6);
            let fd = (w.position(t + h) - w.position(t - h)) / (2.0 * h);
            prop_assert!((fd - w.velocity(t)).norm() < 1e-6 * (1.0 + fd.norm()));
        }
    }
}
