//! The constant-memory statistics agree with computing them from every
//! sample (what the simulator did when it kept every step).

use nalgebra::Vector3;
use proptest::prelude::*;
use sinew_sim::metrics::{motion_stats, Decimated, LogHistogram, MotionAccumulator, RunningStats};

/// Two-pass Table I statistics from all samples (the former definition).
fn two_pass(t: &[f64], p: &[Vector3<f64>]) -> [[f64; 3]; 3] {
    let v: Vec<Vector3<f64>> = (1..t.len())
        .map(|k| (p[k] - p[k - 1]) / (t[k] - t[k - 1]))
        .collect();
    let n = v.len() as f64;
    let mut out = [[0.0; 3]; 3];
    for a in 0..3 {
        let mean = v.iter().map(|x| x[a]).sum::<f64>() / n;
        out[a][0] = v.iter().map(|x| x[a].abs()).sum::<f64>() / n;
        out[a][1] = (v.iter().map(|x| (x[a] - mean).powi(2)).sum::<f64>() / n).sqrt();
        out[a][2] = v
            .windows(2)
            .map(|w| (w[1][a] - w[0][a]).abs())
            .fold(0.0, f64::max);
    }
    out
}

proptest! {
    #[test]
    fn running_motion_stats_equal_the_two_pass_ones(
        steps in prop::collection::vec((1e-3f64..0.2, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), 3..200)
    ) {
        let mut t = vec![0.0];
        let mut p = vec![Vector3::zeros()];
        for (dt, x, y, z) in &steps {
            t.push(t.last().unwrap() + dt);
            p.push(Vector3::new(*x, *y, *z));
        }
        let mut acc = MotionAccumulator::default();
        for (ti, pi) in t.iter().zip(&p) {
            acc.push(*ti, *pi);
        }
        let s = acc.stats().unwrap();
        prop_assert_eq!(Some(s), motion_stats(&t, &p));
        let r = two_pass(&t, &p);
        for a in 0..3 {
            let tol = |x: f64| 1e-9 * (1.0 + x.abs());
            prop_assert!((s[a].avg_speed - r[a][0]).abs() <= tol(r[a][0]));
            prop_assert!((s[a].speed_std - r[a][1]).abs() <= 1e-7 * (1.0 + r[a][1]));
            prop_assert!((s[a].max_velocity_change - r[a][2]).abs() <= tol(r[a][2]));
        }
    }

    #[test]
    fn running_stats_equal_the_direct_ones(v in prop::collection::vec(0.0f64..100.0, 1..300)) {
        let mut r = RunningStats::default();
        v.iter().for_each(|x| r.push(*x));
        let [mean, rms, max] = r.mean_rms_max().unwrap();
        let n = v.len() as f64;
        prop_assert!((mean - v.iter().sum::<f64>() / n).abs() < 1e-9);
        prop_assert!((rms - (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt()).abs() < 1e-9);
        prop_assert_eq!(max, v.iter().cloned().fold(f64::MIN, f64::max));
    }

    #[test]
    fn histogram_quantiles_within_half_a_percent(
        mut v in prop::collection::vec(0.1f64..1e7, 1..2000), p in 0.0f64..=1.0
    ) {
        let mut h = LogHistogram::default();
        v.iter().for_each(|x| h.push(*x));
        v.sort_by(f64::total_cmp);
        let exact = v[((v.len() - 1) as f64 * p).round() as usize];
        let q = h.quantile(p);
        prop_assert!((q / exact - 1.0).abs() <= 0.0026, "{} vs {}", q, exact);
        prop_assert_eq!(h.max(), *v.last().unwrap());
    }

    #[test]
    fn decimation_keeps_evenly_spaced_items(n in 0usize..20_000, cap in 2usize..64) {
        let mut d = Decimated::new(cap);
        for i in 0..n {
            d.push_with(|| i);
        }
        let kept = d.items();
        prop_assert!(kept.len() <= cap);
        if n > 0 {
            prop_assert_eq!(kept[0], 0);
            // Evenly spaced, and covering at least half of the stream.
            let stride = if kept.len() > 1 { kept[1] - kept[0] } else { 1 };
            prop_assert!(kept.windows(2).all(|w| w[1] - w[0] == stride));
            prop_assert!(*kept.last().unwrap() + 2 * stride >= n.saturating_sub(1) / 2);
        }
    }
}

#[test]
fn motion_stats_reject_repeated_times_and_infinite_velocities() {
    let p = [Vector3::zeros(), Vector3::x(), Vector3::y()];
    assert!(motion_stats(&[0.0, 0.0, 1.0], &p).is_none());
    assert!(motion_stats(
        &[0.0, 1e-300, 1.0],
        &[Vector3::zeros(), Vector3::x() * 1e300, Vector3::y()]
    )
    .is_none());
    assert!(motion_stats(&[0.0, 1.0, 2.0], &p).is_some());
}
