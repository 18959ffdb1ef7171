//! Sampling the reachable workspace (paper Fig. 2).

use crate::kind::Robot;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sinew_core::KinematicModel;

/// Tip positions [m, world frame] for `samples` configurations drawn uniformly
/// over each segment's admissible disk `|θ| ≤ κmax·L`, with a fixed seed so
/// the picture is reproducible.
pub fn sample_workspace(robot: &Robot, samples: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut q = vec![0.0; robot.dof()];
    let radii: Vec<f64> = robot
        .pcc()
        .segment_specs()
        .map(|s| s.kappa_max * s.length)
        .collect();
    (0..samples)
        .filter_map(|_| {
            for (s, rmax) in radii.iter().enumerate() {
                let r = rmax * rng.random::<f64>().sqrt();
                let a = std::f64::consts::TAU * rng.random::<f64>();
                q[2 * s] = r * a.cos();
                q[2 * s + 1] = r * a.sin();
            }
            robot.tip_pose(&q).ok().map(|t| t.translation.vector)
        })
        .collect()
}
