//! Motion statistics of target trajectories (the paper's Table I), in SI
//! units: speeds in m/s, velocity changes in m/s (the paper's table mixes
//! units; sinew does not).

use nalgebra::Vector3;

/// Statistics of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisStats {
    /// Mean of |v| along the axis [m/s].
    pub avg_speed: f64,
    /// Standard deviation of the velocity along the axis [m/s].
    pub speed_std: f64,
    /// Largest frame-to-frame change of the velocity along the axis [m/s].
    pub max_velocity_change: f64,
}

/// Per-axis statistics (x, y, z of the world frame).
pub type MotionStats = [AxisStats; 3];

/// Velocities by finite differences between consecutive samples, then the
/// statistics per axis. `None` with fewer than three samples or repeated
/// times.
pub fn motion_stats(times: &[f64], positions: &[Vector3<f64>]) -> Option<MotionStats> {
    if times.len() != positions.len() || times.len() < 3 {
        return None;
    }
    let mut v = Vec::with_capacity(times.len() - 1);
    for k in 1..times.len() {
        let dt = times[k] - times[k - 1];
        if !(dt > 0.0) {
            return None;
        }
        v.push((positions[k] - positions[k - 1]) / dt);
    }
    let n = v.len() as f64;
    let mut out = [AxisStats::default(); 3];
    for (a, o) in out.iter_mut().enumerate() {
        let mean = v.iter().map(|x| x[a]).sum::<f64>() / n;
        o.avg_speed = v.iter().map(|x| x[a].abs()).sum::<f64>() / n;
        o.speed_std = (v.iter().map(|x| (x[a] - mean).powi(2)).sum::<f64>() / n).sqrt();
        o.max_velocity_change = v
            .windows(2)
            .map(|w| (w[1][a] - w[0][a]).abs())
            .fold(0.0, f64::max);
    }
    Some(out)
}

/// Reduction in percent, `100·(raw − filtered)/raw`, per axis and statistic.
pub fn reduction_pct(raw: &MotionStats, filtered: &MotionStats) -> MotionStats {
    let pct = |r: f64, f: f64| if r > 0.0 { 100.0 * (r - f) / r } else { 0.0 };
    let mut out = [AxisStats::default(); 3];
    for a in 0..3 {
        out[a] = AxisStats {
            avg_speed: pct(raw[a].avg_speed, filtered[a].avg_speed),
            speed_std: pct(raw[a].speed_std, filtered[a].speed_std),
            max_velocity_change: pct(raw[a].max_velocity_change, filtered[a].max_velocity_change),
        };
    }
    out
}
