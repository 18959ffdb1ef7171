//! Where a planning step spends its time: QP backend vs the rest (sinew's
//! own assembly, kinematics and step control). Run in release:
//! `cargo run --release -p sinew-solvers --example step_timing [-- clarabel|osqp [T [rti]]]`.
//! Env: `STEPS` (200), `VERBOSE`, `DIMS` (QP sizes), `QP_TOL`, `COLD` (every
//! step from scratch), `WARMUP` (30), `GN` (Gauss-Newton in every mode), `EXACT` (the exact Hessian in RTI mode too), `CENTRE` (`x,y,z` of the circle [m]). Prints the mean step time and the
//! median and 99th percentile of the steps after the first `WARMUP` (the
//! first step is cold, the next ones settle onto the circle).

use nalgebra::Vector3;
use sinew_core::planner::{Planner, PlannerSettings};
use sinew_core::qp::{QpCapabilities, QpError, QpInfo, QpProblem, QpSettings, QpSolver};
use sinew_core::window::{Weights, Window};
use sinew_models::TendonPccRobot;
use std::time::{Duration, Instant};

/// Wraps a backend and adds up the time spent in it.
struct Timed<S> {
    inner: S,
    spent: Duration,
    solves: u32,
    iterations: u32,
}

impl<S: QpSolver> QpSolver for Timed<S> {
    fn capabilities(&self) -> QpCapabilities {
        self.inner.capabilities()
    }
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn setup(&mut self, p: &QpProblem, s: &QpSettings) -> Result<(), QpError> {
        self.inner.setup(p, s)
    }
    fn solve(
        &mut self,
        p: &QpProblem,
        w: Option<(&[f64], &[f64])>,
        x: &mut [f64],
        z: &mut [f64],
    ) -> Result<QpInfo, QpError> {
        let t = Instant::now();
        let r = self.inner.solve(p, w, x, z);
        self.spent += t.elapsed();
        self.solves += 1;
        if let Ok(i) = &r {
            self.iterations += i.iterations;
        }
        r
    }
    fn set_tolerance(&mut self, tolerance: f64) -> bool {
        self.inner.set_tolerance(tolerance)
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let backend = args.get(1).map_or("clarabel", |s| s.as_str());
    let horizon: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let rti = args.get(3).is_some_and(|s| s == "rti");
    let robot = TendonPccRobot::paper();
    let q0 = [0.6, 0.2, 0.5, -0.3, 0.4, 0.5];
    // `CENTRE=x,y,z` [m]: the circle's centre (the bench's unreachable loops
    // use 0,1.06,1.06 and 10,0,0.4).
    let centre = std::env::var("CENTRE")
        .ok()
        .and_then(|v| {
            let c: Vec<f64> = v.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            (c.len() == 3).then(|| Vector3::new(c[0], c[1], c[2]))
        })
        .unwrap_or_else(|| Vector3::new(0.25, 0.0, 0.40));
    let solver = match sinew_solvers::by_name(backend) {
        Some(s) => s,
        None => {
            eprintln!(
                "unknown backend {backend}; available: {:?}",
                sinew_solvers::available()
            );
            std::process::exit(2);
        }
    };
    let mut timed = Timed {
        inner: solver,
        spent: Duration::ZERO,
        solves: 0,
        iterations: 0,
    };
    let mut settings = if rti {
        PlannerSettings::default().with_rti(1)
    } else {
        PlannerSettings::default()
    };
    if std::env::var_os("EXACT").is_some() {
        settings.rti_hessian = None;
    }
    if std::env::var_os("GN").is_some() {
        settings.hessian = sinew_core::planner::HessianMode::GaussNewton;
    }
    if std::env::var_os("COLD").is_some() {
        settings = settings.with_warm_start(sinew_core::planner::WarmStart::Cold);
    }
    if let Some(t) = std::env::var("QP_TOL").ok().and_then(|v| v.parse().ok()) {
        settings.qp.tolerance = Some(t);
        settings.rti_qp_tolerance = None;
    }
    let dt = 1.0 / 30.0; // as in benches/planner.rs
    let mut w = Window {
        dt,
        q_prev: q0.to_vec(),
        q_current: q0.to_vec(),
        targets: vec![Vector3::zeros(); horizon + 1],
        terminal_tolerance: 0.005,
    };
    let steps: usize = std::env::var("STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let mut total = Duration::ZERO;
    let warmup: usize = std::env::var("WARMUP")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(30)
        .min(steps.saturating_sub(1));
    let mut times = Vec::with_capacity(steps);
    let mut sqp = 0;
    // `HASH=1`: print a hash of every plan and report (bit-identity checks
    // of changes that must not change the plans).
    let hash_plans = std::env::var_os("HASH").is_some();
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let weights = Weights::uniform(6, 1e-3, 1.0, 1.0, 1e3, 1e-1);
    let mut planner = Planner::paper(robot, &mut timed, horizon, settings, &weights).unwrap();
    for k in 0..steps {
        let t = k as f64 * dt;
        for (i, p) in w.targets.iter_mut().enumerate() {
            let a = t + i as f64 * dt;
            *p = centre + Vector3::new(0.0, 0.08 * a.cos(), 0.08 * a.sin());
        }
        let t0 = Instant::now();
        let rep = planner.plan(&w).unwrap();
        let took = t0.elapsed();
        total += took;
        if k >= warmup {
            times.push(took);
        }
        sqp += rep.iterations;
        if std::env::var_os("VERBOSE").is_some() {
            let kkt = rep.kkt.unwrap_or(sinew_core::planner::Kkt {
                stationarity: f64::NAN,
                feasibility: f64::NAN,
                complementarity: f64::NAN,
                scale: f64::NAN,
                gap_scale: f64::NAN,
            });
            eprintln!(
                "{k} {:?} it {} kkt {:.2e} {:.2e} {:.2e} scale {:.1e} obj {:.4e} slack {:.2e}",
                rep.status,
                rep.iterations,
                kkt.stationarity,
                kkt.feasibility,
                kkt.complementarity,
                kkt.scale,
                rep.objective,
                rep.terminal_slack
            );
            eprintln!(
                "   history {:?}",
                rep.stationarity_history
                    .iter()
                    .map(|v| format!("{v:.1e}"))
                    .collect::<Vec<_>>()
            );
        }
        if hash_plans {
            // FNV-1a over the bits of every plan and its reported figures.
            let mv = rep.max_violation;
            let figures = [
                rep.objective,
                rep.terminal_error,
                rep.terminal_slack,
                mv.curvature,
                mv.travel,
                mv.rate,
                mv.terminal,
            ];
            let status = rep.status.as_str().len() as u64 + 31 * rep.iterations as u64;
            for v in planner
                .trajectory()
                .iter()
                .chain(&figures)
                .map(|v| v.to_bits())
                .chain([status])
            {
                hash = (hash ^ v).wrapping_mul(0x100_0000_01b3);
            }
        }
        let next = planner.trajectory()[6..12].to_vec();
        w.q_prev.copy_from_slice(&w.q_current);
        w.q_current.copy_from_slice(&next);
    }
    if hash_plans {
        eprintln!("plan hash {hash:016x}");
    }
    if std::env::var_os("DIMS").is_some() {
        let qp = planner.qp();
        let mut counts = std::collections::BTreeMap::new();
        for c in &qp.cones {
            *counts
                .entry(format!("{:?}", c).split('(').next().unwrap().to_string())
                .or_insert(0usize) += c.dim();
        }
        eprintln!(
            "n = {} m = {} nnz(A) = {} nnz(P) = {} cones {:?}",
            qp.q.len(),
            qp.b.len(),
            qp.a.nzval.len(),
            qp.p.nzval.len(),
            counts
        );
    }
    drop(planner);
    let per = |d: Duration| d.as_secs_f64() * 1e6 / steps as f64;
    times.sort();
    let pct = |f: f64| times[((times.len() - 1) as f64 * f).round() as usize].as_secs_f64() * 1e6;
    println!(
        "{backend} T={horizon} {}: {:.0} µs/step (median {:.0}, p99 {:.0}), of which QP {:.0} µs ({} QPs, {:.1} SQP it/step, {:.1} backend it/QP)",
        if rti { "rti" } else { "converged" },
        per(total),
        pct(0.5),
        pct(0.99),
        per(timed.spent),
        timed.solves,
        sqp as f64 / steps as f64,
        timed.iterations as f64 / timed.solves.max(1) as f64
    );
}
