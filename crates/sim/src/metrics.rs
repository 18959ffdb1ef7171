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
/// statistics per axis (the same numbers as a [`MotionAccumulator`] fed the
/// samples). `None` with fewer than three samples, repeated times or a
/// non-finite velocity.
pub fn motion_stats(times: &[f64], positions: &[Vector3<f64>]) -> Option<MotionStats> {
    if times.len() != positions.len() {
        return None;
    }
    let mut acc = MotionAccumulator::default();
    for (t, p) in times.iter().zip(positions) {
        acc.push(*t, *p);
    }
    acc.stats()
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

/// Mean, RMS and maximum of a stream of numbers in constant memory.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunningStats {
    n: u64,
    sum: f64,
    sum_sq: f64,
    max: f64,
}

impl RunningStats {
    /// Add one value.
    pub fn push(&mut self, v: f64) {
        self.n += 1;
        self.sum += v;
        self.sum_sq += v * v;
        self.max = if self.n == 1 { v } else { self.max.max(v) };
    }

    /// Values added.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Mean (`None` without values).
    pub fn mean(&self) -> Option<f64> {
        (self.n > 0).then(|| self.sum / self.n as f64)
    }

    /// `[mean, rms, max]` (`None` without values).
    pub fn mean_rms_max(&self) -> Option<[f64; 3]> {
        (self.n > 0).then(|| {
            let n = self.n as f64;
            [self.sum / n, (self.sum_sq / n).sqrt(), self.max]
        })
    }
}

/// Welford accumulator of one axis's velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct AxisAccumulator {
    abs_sum: f64,
    mean: f64,
    m2: f64,
    max_change: f64,
}

/// [`motion_stats`] of a stream of samples, in constant memory: the
/// velocity by finite differences between consecutive samples, running
/// mean |v|, variance (Welford) and largest frame-to-frame change per axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotionAccumulator {
    last: Option<(f64, Vector3<f64>)>,
    last_v: Option<Vector3<f64>>,
    velocities: u64,
    axes: [AxisAccumulator; 3],
    /// A time that did not increase or a non-finite velocity was seen.
    invalid: bool,
}

impl MotionAccumulator {
    /// Add the sample at time `t` [s], position `p` [m].
    pub fn push(&mut self, t: f64, p: Vector3<f64>) {
        if let Some((t0, p0)) = self.last {
            let dt = t - t0;
            let v = (p - p0) / dt;
            if !(dt > 0.0) || v.iter().any(|x| !x.is_finite()) {
                self.invalid = true;
            } else {
                self.velocities += 1;
                let n = self.velocities as f64;
                for (a, ax) in self.axes.iter_mut().enumerate() {
                    ax.abs_sum += v[a].abs();
                    let d = v[a] - ax.mean;
                    ax.mean += d / n;
                    ax.m2 += d * (v[a] - ax.mean);
                    if let Some(lv) = self.last_v {
                        ax.max_change = ax.max_change.max((v[a] - lv[a]).abs());
                    }
                }
                self.last_v = Some(v);
            }
        }
        self.last = Some((t, p));
    }

    /// The statistics: `None` with fewer than three samples, a time that
    /// did not increase, or a non-finite velocity.
    pub fn stats(&self) -> Option<MotionStats> {
        if self.invalid || self.velocities < 2 {
            return None;
        }
        let n = self.velocities as f64;
        let mut out = [AxisStats::default(); 3];
        for (o, ax) in out.iter_mut().zip(&self.axes) {
            o.avg_speed = ax.abs_sum / n;
            o.speed_std = (ax.m2 / n).max(0.0).sqrt();
            o.max_velocity_change = ax.max_change;
        }
        out.iter()
            .all(|a| {
                a.avg_speed.is_finite()
                    && a.speed_std.is_finite()
                    && a.max_velocity_change.is_finite()
            })
            .then_some(out)
    }
}

/// Quantiles of positive durations in constant memory: a histogram with
/// logarithmic bins from 0.01 µs to 100 s, each 0.5 % wide. A quantile is
/// reported as its bin's geometric centre (within 0.25 % of the exact
/// value inside the range); the maximum is exact.
#[derive(Debug, Clone, PartialEq)]
pub struct LogHistogram {
    bins: Vec<u64>,
    n: u64,
    max: f64,
}

const HIST_LO: f64 = 1e-2;
const HIST_RATIO: f64 = 1.005;
const HIST_BINS: usize = 4622; // ln(1e10) / ln(1.005)

impl Default for LogHistogram {
    fn default() -> Self {
        LogHistogram {
            bins: vec![0; HIST_BINS],
            n: 0,
            max: 0.0,
        }
    }
}

impl LogHistogram {
    /// Add one value (in the unit the caller uses, e.g. µs; values below
    /// the range fall into the first bin, above it into the last).
    pub fn push(&mut self, v: f64) {
        let k = if v > HIST_LO {
            ((v / HIST_LO).ln() / HIST_RATIO.ln()) as usize
        } else {
            0
        };
        self.bins[k.min(HIST_BINS - 1)] += 1;
        self.max = if self.n == 0 { v } else { self.max.max(v) };
        self.n += 1;
    }

    /// Values added.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Largest value (exact; 0 without values).
    pub fn max(&self) -> f64 {
        self.max
    }

    /// The `p`-quantile (0 ≤ p ≤ 1) as the centre of its bin, never above
    /// the maximum (0 without values).
    pub fn quantile(&self, p: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let rank = ((self.n - 1) as f64 * p.clamp(0.0, 1.0)).round() as u64;
        let mut seen = 0;
        for (k, c) in self.bins.iter().enumerate() {
            seen += c;
            if seen > rank {
                let centre = HIST_LO * HIST_RATIO.powf(k as f64 + 0.5);
                return centre.min(self.max);
            }
        }
        self.max
    }
}

/// At most `capacity` evenly spaced items of a stream (for plots): when
/// full, every other item is dropped and the stride doubles.
#[derive(Debug, Clone, PartialEq)]
pub struct Decimated<T> {
    items: Vec<T>,
    capacity: usize,
    stride: u64,
    seen: u64,
}

impl<T> Decimated<T> {
    /// An empty buffer keeping at most `capacity` (≥ 2) items.
    pub fn new(capacity: usize) -> Self {
        Decimated {
            items: Vec::new(),
            capacity: capacity.max(2),
            stride: 1,
            seen: 0,
        }
    }

    /// Offer one item; `make` runs only when it is kept.
    pub fn push_with(&mut self, make: impl FnOnce() -> T) {
        // (`stride` is a power of two: the mask tests divisibility.)
        if self.seen & (self.stride - 1) == 0 {
            if self.items.len() == self.capacity {
                let mut i = 0;
                self.items.retain(|_| {
                    i += 1;
                    i % 2 == 1
                });
                self.stride *= 2;
            }
            if self.seen & (self.stride - 1) == 0 {
                self.items.push(make());
            }
        }
        self.seen += 1;
    }

    /// The kept items, in stream order.
    pub fn items(&self) -> &[T] {
        &self.items
    }

    /// Items offered.
    pub fn seen(&self) -> u64 {
        self.seen
    }

    /// The kept items.
    pub fn into_items(self) -> Vec<T> {
        self.items
    }
}

impl<T> Default for Decimated<T> {
    fn default() -> Self {
        Decimated::new(PLOT_SAMPLES)
    }
}

/// Samples kept for a plot of a run ([`Decimated`]).
pub const PLOT_SAMPLES: usize = 4096;
