//! Overhead of one `plan` call through the C ABI over the same call in Rust.
//!
//! Both plan the same window of the paper's robot (T_w = 20, `banded`, one
//! real-time iteration per call, warm-started) in a loop. The solve itself
//! varies by more than the overhead, so each call's reported solve time
//! (`PlanReport::solve_time`, measured inside `Planner::plan`) is
//! subtracted from its wall-clock time: `overhead/rust` is what a Rust
//! caller pays around the solve, `overhead/c_abi` what a C caller pays
//! (length and pointer checks, copying the inputs into the window, the
//! trajectory and report out, the panic guard). Their difference is the C
//! API's cost. `total/*` are the plain wall-clock times per call.
//!
//! `cargo bench -p sinew-capi --bench overhead`

use criterion::{criterion_group, criterion_main, Criterion};
use sinew_c::*;
use std::ffi::CString;
use std::hint::black_box;
use std::ptr::null_mut;
use std::time::{Duration, Instant};

const T: usize = 20;
const N: usize = 6;

struct Setup {
    robot: *mut SinewRobot,
    planner: *mut SinewPlanner,
    q: [f64; N],
    targets: Vec<f64>,
}

fn setup() -> Setup {
    let path = CString::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/paper.toml"
    ))
    .unwrap();
    let mut robot = null_mut();
    assert_eq!(
        unsafe { sinew_robot_from_toml_file(path.as_ptr(), &mut robot) },
        SINEW_OK
    );
    let (a, one) = ([1e-3], [1.0]);
    let w = SinewWeights {
        accel: a.as_ptr(),
        accel_len: 1,
        align: one.as_ptr(),
        align_len: 1,
        vel: one.as_ptr(),
        vel_len: 1,
        lambda_align: 1e3,
        lambda_vel: 0.1,
    };
    let mut o = std::mem::MaybeUninit::uninit();
    unsafe { sinew_planner_options_default(o.as_mut_ptr()) };
    let mut o: SinewPlannerOptions = unsafe { o.assume_init() };
    o.backend = c"banded".as_ptr();
    o.rti_iterations = 1;
    let mut planner = null_mut();
    assert_eq!(
        unsafe { sinew_planner_create(robot, T, &w, &o, &mut planner) },
        SINEW_OK
    );
    let targets: Vec<f64> = (0..=T)
        .flat_map(|i| {
            let s = i as f64 * 0.05;
            [0.25, 0.05 * s.cos(), 0.40 + 0.05 * s.sin()]
        })
        .collect();
    Setup {
        robot,
        planner,
        q: [0.6, 0.2, 0.5, -0.3, 0.4, 0.5],
        targets,
    }
}

/// The same planner, window and settings as `setup`, in plain Rust.
fn rust_planner() -> (
    sinew_core::planner::Planner<sinew_models::Robot, Box<dyn sinew_core::qp::QpSolver>>,
    sinew_core::window::Window,
) {
    let s = setup();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/paper.toml");
    let robot = sinew_c::safe::RobotHandle::from_file(std::path::Path::new(path)).unwrap();
    let w = sinew_core::window::Weights::uniform(N, 1e-3, 1.0, 1.0, 1e3, 0.1);
    let settings = sinew_core::planner::PlannerSettings::default().with_rti(1);
    let planner = sinew_core::planner::Planner::builder(
        robot.robot().clone(),
        sinew_solvers::by_name("banded").unwrap(),
    )
    .horizon(T)
    .settings(settings)
    .terms(sinew_core::terms::paper(robot.robot(), &w).unwrap())
    .build()
    .unwrap();
    let window = sinew_core::window::Window {
        dt: 0.05,
        q_prev: s.q.to_vec(),
        q_current: s.q.to_vec(),
        targets: s
            .targets
            .chunks_exact(3)
            .map(|p| nalgebra::Vector3::new(p[0], p[1], p[2]))
            .collect(),
        terminal_tolerance: 0.005,
    };
    unsafe {
        sinew_planner_destroy(s.planner);
        sinew_robot_destroy(s.robot);
    }
    (planner, window)
}

fn c_call(s: &Setup, traj: &mut [f64], report: &mut SinewPlanReport) -> i32 {
    unsafe {
        sinew_planner_plan(
            s.planner,
            s.q.as_ptr(),
            N,
            s.q.as_ptr(),
            N,
            s.targets.as_ptr(),
            s.targets.len(),
            0.05,
            traj.as_mut_ptr(),
            traj.len(),
            report,
        )
    }
}

fn bench(c: &mut Criterion) {
    let (mut rust, window) = rust_planner();
    let s = setup();
    let mut traj = vec![0.0; N * (T + 1)];
    let mut report = SinewPlanReport::default();
    rust.plan(&window).unwrap();
    assert_eq!(c_call(&s, &mut traj, &mut report), SINEW_OK);

    let mut g = c.benchmark_group("overhead");
    g.bench_function("rust", |b| {
        b.iter_custom(|iters| {
            let mut sum = Duration::ZERO;
            for _ in 0..iters {
                let t0 = Instant::now();
                let r = rust.plan(black_box(&window)).unwrap();
                let solve = r.solve_time;
                sum += t0.elapsed().saturating_sub(solve);
            }
            sum
        })
    });
    g.bench_function("c_abi", |b| {
        b.iter_custom(|iters| {
            let mut sum = Duration::ZERO;
            for _ in 0..iters {
                let t0 = Instant::now();
                let rc = c_call(&s, &mut traj, &mut report);
                let wall = t0.elapsed();
                assert_eq!(rc, SINEW_OK);
                sum += wall.saturating_sub(Duration::from_secs_f64(report.solve_time_us * 1e-6));
            }
            sum
        })
    });
    g.finish();
    let mut g = c.benchmark_group("total");
    g.bench_function("rust", |b| {
        b.iter(|| rust.plan(black_box(&window)).map(|r| r.iterations))
    });
    g.bench_function("c_abi", |b| b.iter(|| c_call(&s, &mut traj, &mut report)));
    g.finish();
    unsafe {
        sinew_planner_destroy(s.planner);
        sinew_robot_destroy(s.robot);
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
