//! Planning-step benchmarks on the paper's robot (3 segments, 6 coordinates).
//!
//! - `warm/<backend>/T`: one receding-horizon step with the previous plan
//!   shifted as warm start, the target moving on a 0.08 m circle at 0.08 m/s (centre (0.25, 0, 0.40) m),
//!   SQP run to convergence (default settings);
//! - `rti/<backend>/T`: the same with one SQP iteration per step
//!   (real-time iteration);
//! - `cold/<backend>/20`: a step from scratch (every node at q_current);
//! - `warm-unreachable-<d>/stage/20`: `warm` with the circle's centre moved
//!   out of the 0.6 m robot's reach, `d` = 1.5 m or 10 m from the base (every
//!   step ends `terminal-relaxed`).
//!
//! Each benchmark first runs 20 steps so the loop is in its steady state.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::Vector3;
use sinew_core::planner::{HessianMode, Planner, PlannerSettings, WarmStart};
use sinew_core::qp::QpSolver;
use sinew_core::window::{Weights, Window};
use sinew_models::TendonPccRobot;
use std::hint::black_box;

fn robot() -> TendonPccRobot {
    TendonPccRobot::paper()
}

const Q0: [f64; 6] = [0.6, 0.2, 0.5, -0.3, 0.4, 0.5];
const DT: f64 = 1.0 / 30.0;

struct Loop<S: QpSolver> {
    planner: Planner<TendonPccRobot, S>,
    window: Window,
    centre: Vector3<f64>,
    t: f64,
}

impl<S: QpSolver> Loop<S> {
    fn new(solver: S, horizon: usize, settings: PlannerSettings) -> Self {
        Self::around(solver, horizon, settings, Vector3::new(0.25, 0.0, 0.40))
    }

    /// The loop with the target circle around `centre` [m].
    fn around(solver: S, horizon: usize, settings: PlannerSettings, centre: Vector3<f64>) -> Self {
        let r = robot();
        let window = Window {
            dt: DT,
            q_prev: Q0.to_vec(),
            q_current: Q0.to_vec(),
            targets: vec![Vector3::zeros(); horizon + 1],
            terminal_tolerance: 0.005,
        };
        let mut l = Loop {
            planner: Planner::paper(
                r,
                solver,
                horizon,
                settings,
                &Weights::uniform(6, 1e-3, 1.0, 1.0, 1e3, 1e-1),
            )
            .unwrap(),
            window,
            centre,
            t: 0.0,
        };
        l.targets();
        l
    }

    fn targets(&mut self) {
        let w = 1.0; // rad/s: 0.08 m/s on a 0.08 m circle
        for (i, p) in self.window.targets.iter_mut().enumerate() {
            let a = w * (self.t + i as f64 * DT);
            *p = self.centre + Vector3::new(0.0, 0.08 * a.cos(), 0.08 * a.sin());
        }
    }

    /// Plan, then move the robot to the plan's first node.
    fn step(&mut self) {
        let status = self.planner.plan(&self.window).map(|r| r.status);
        black_box(status.ok());
        let n = 6;
        let (prev, cur) = (&mut self.window.q_prev, &mut self.window.q_current);
        prev.copy_from_slice(cur);
        cur.copy_from_slice(&self.planner.trajectory()[n..2 * n]);
        self.t += DT;
        self.targets();
    }
}

type Backend = (&'static str, fn() -> Box<dyn QpSolver>);

fn backends() -> Vec<Backend> {
    #[allow(unused_mut)] // pushed to with the `osqp` feature
    let mut v: Vec<Backend> = vec![
        ("stage", || Box::new(sinew_solvers::StageIpm::new())),
        ("banded", || Box::new(sinew_solvers::BandedIpm::new())),
        ("clarabel", || Box::new(sinew_solvers::ClarabelQp::new())),
    ];
    #[cfg(feature = "osqp")]
    v.push(("osqp", || Box::new(sinew_solvers::OsqpQp::new())));
    v
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("planning_step");
    g.sample_size(10)
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(3));
    for (name, make) in backends() {
        for &t in &[20usize, 40] {
            for (mode, settings) in [
                ("warm", PlannerSettings::default()),
                // (Real-time iteration: Gauss-Newton by default, and with
                // the exact Hessian beside it.)
                ("rti", PlannerSettings::default().with_rti(1)),
                (
                    "rti-exact",
                    PlannerSettings::default()
                        .with_rti(1)
                        .with_rti_hessian(None),
                ),
                (
                    "warm-gauss-newton",
                    PlannerSettings::default().with_hessian(HessianMode::GaussNewton),
                ),
            ] {
                g.bench_with_input(BenchmarkId::new(format!("{mode}/{name}"), t), &t, |b, _| {
                    let mut l = Loop::new(make(), t, settings.clone());
                    for _ in 0..20 {
                        l.step();
                    }
                    b.iter(|| l.step())
                });
            }
        }
        g.bench_with_input(BenchmarkId::new(format!("cold/{name}"), 20), &20, |b, _| {
            let mut l = Loop::new(
                make(),
                20,
                PlannerSettings::default().with_warm_start(WarmStart::Cold),
            );
            for _ in 0..20 {
                l.step();
            }
            b.iter(|| l.step())
        });
    }
    for (label, centre) in [
        ("1.5", Vector3::new(0.0, 1.06, 1.06)),
        ("10", Vector3::new(10.0, 0.0, 0.4)),
    ] {
        let id = BenchmarkId::new(format!("warm-unreachable-{label}/stage"), 20);
        g.bench_with_input(id, &20, |b, _| {
            let mut l = Loop::around(
                sinew_solvers::StageIpm::new(),
                20,
                PlannerSettings::default(),
                centre,
            );
            for _ in 0..20 {
                l.step();
            }
            b.iter(|| l.step())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
