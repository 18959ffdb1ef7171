//! Cost of second-order tip kinematics on the paper's robot (3 segments,
//! 6 coordinates), one bent configuration:
//!
//! - `fk_jacobian`: `tip_pose_jacobian` (pose + 6×n Jacobian), the planner's
//!   present per-node call;
//! - `jacobian_hessian`: `tip_position_jacobian_hessian` (position + 3×n
//!   Jacobian + 3×n×n Hessian in one pass);
//! - `hessian`: `tip_position_hessian`;
//! - `hessian_by_differences`: the alternative it replaces, central
//!   differences of `tip_pose_jacobian` (2n Jacobian evaluations).

use criterion::{criterion_group, criterion_main, Criterion};
use sinew_core::{Jacobian6, KinematicModel};
use sinew_models::TendonPccRobot;
use std::hint::black_box;
use std::time::Duration;

const Q: [f64; 6] = [0.6, 0.2, 0.5, -0.3, 0.4, 0.5];

fn bench(c: &mut Criterion) {
    let r = TendonPccRobot::paper();
    let n = r.dof();
    let mut jac6 = Jacobian6::zeros(n);
    let mut jac = vec![0.0; 3 * n];
    let mut hess = vec![0.0; 3 * n * n];
    let mut g = c.benchmark_group("tip");
    g.bench_function("fk_jacobian", |b| {
        b.iter(|| r.tip_pose_jacobian(black_box(&Q), &mut jac6).unwrap())
    });
    g.bench_function("jacobian_hessian", |b| {
        b.iter(|| {
            r.tip_position_jacobian_hessian(black_box(&Q), &mut jac, &mut hess)
                .unwrap()
        })
    });
    g.bench_function("hessian", |b| {
        b.iter(|| r.tip_position_hessian(black_box(&Q), &mut hess).unwrap())
    });
    g.bench_function("hessian_by_differences", |b| {
        let mut jp = Jacobian6::zeros(n);
        let mut jm = Jacobian6::zeros(n);
        b.iter(|| {
            let mut q = Q;
            for k in 0..n {
                q[k] = Q[k] + 1e-6;
                r.tip_pose_jacobian(black_box(&q), &mut jp).unwrap();
                q[k] = Q[k] - 1e-6;
                r.tip_pose_jacobian(black_box(&q), &mut jm).unwrap();
                q[k] = Q[k];
                for d in 0..3 {
                    for a in 0..n {
                        hess[(d * n + a) * n + k] = (jp[(d, a)] - jm[(d, a)]) * 5e5;
                    }
                }
            }
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(50);
    targets = bench
}
criterion_main!(benches);
