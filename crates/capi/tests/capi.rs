//! The C functions called from Rust as C would call them: kinematics
//! against the CRVisToolkit fixture, a plan equal to the Rust planner's (as
//! `sinew plan` builds it) on `examples/window.json`, the report, errors with
//! their messages, set_weights, the estimator.

use sinew_c::*;
use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn last_error() -> String {
    unsafe { CStr::from_ptr(sinew_last_error_message()) }
        .to_string_lossy()
        .into_owned()
}

fn robot(file: &str) -> *mut SinewRobot {
    let path = CString::new(format!("{ROOT}/{file}")).unwrap();
    let mut r = null_mut();
    let rc = unsafe { sinew_robot_from_toml_file(path.as_ptr(), &mut r) };
    assert_eq!(rc, SINEW_OK, "{}", last_error());
    r
}

fn weights(accel: &[f64], align: &[f64], vel: &[f64], l1: f64, l2: f64) -> SinewWeights {
    SinewWeights {
        accel: accel.as_ptr(),
        accel_len: accel.len(),
        align: align.as_ptr(),
        align_len: align.len(),
        vel: vel.as_ptr(),
        vel_len: vel.len(),
        lambda_align: l1,
        lambda_vel: l2,
    }
}

fn options(backend: &CStr) -> SinewPlannerOptions {
    let mut o = std::mem::MaybeUninit::<SinewPlannerOptions>::uninit();
    assert_eq!(
        unsafe { sinew_planner_options_default(o.as_mut_ptr()) },
        SINEW_OK
    );
    let mut o = unsafe { o.assume_init() };
    o.backend = backend.as_ptr();
    o
}

#[derive(serde::Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}
#[derive(serde::Deserialize)]
struct Case {
    segments: Vec<Seg>,
    tip_pose: [[f64; 4]; 4],
}
#[derive(serde::Deserialize)]
struct Seg {
    kappa: f64,
    phi: f64,
    length: f64,
}

#[test]
fn fk_matches_the_crvistoolkit_fixture() {
    let text = std::fs::read_to_string(format!("{ROOT}/tests/data/pcc_crvistoolkit_2seg.json"))
        .expect("fixture");
    let fixture: Fixture = serde_json::from_str(&text).unwrap();
    let mut worst = 0.0_f64;
    for case in &fixture.cases {
        let mut toml = String::from("[robot]\n");
        for s in &case.segments {
            toml += &format!(
                "[[robot.segments]]\nlength = {}\nkappa_max = 1000.0\ntendon_travel = 1.0\nmax_bending_rate = 1.0\ntendon_radius = 0.005\n",
                s.length
            );
        }
        let toml = CString::new(toml).unwrap();
        let mut r = null_mut();
        assert_eq!(
            unsafe { sinew_robot_from_toml_str(toml.as_ptr(), null(), &mut r) },
            SINEW_OK,
            "{}",
            last_error()
        );
        let q: Vec<f64> = case
            .segments
            .iter()
            .flat_map(|s| {
                [
                    s.kappa * s.length * s.phi.cos(),
                    s.kappa * s.length * s.phi.sin(),
                ]
            })
            .collect();
        let mut pose = [0.0; 16];
        assert_eq!(
            unsafe { sinew_robot_fk(r, q.as_ptr(), q.len(), pose.as_mut_ptr(), 16) },
            SINEW_OK
        );
        for a in 0..4 {
            for b in 0..4 {
                worst = worst.max((pose[4 * a + b] - case.tip_pose[a][b]).abs());
            }
        }
        unsafe { sinew_robot_destroy(r) };
    }
    assert!(worst < 1e-12, "worst error {worst:e}");
}

#[test]
fn tendon_lengths_and_info() {
    let r = robot("examples/robot-2seg.toml");
    let mut info = SinewRobotInfo::default();
    assert_eq!(unsafe { sinew_robot_info(r, &mut info) }, SINEW_OK);
    assert_eq!(
        (info.dof, info.segments, info.tendons, info.has_camera),
        (4, 2, 6, 1)
    );
    assert!((info.backbone_length - 0.5).abs() < 1e-15);
    let mut l = [0.0; 6];
    let q = [0.0; 4];
    assert_eq!(
        unsafe { sinew_robot_tendon_lengths(r, q.as_ptr(), 4, l.as_mut_ptr(), 6) },
        SINEW_OK
    );
    // Straight: segment 1's tendons run 0.25 m, segment 2's 0.5 m.
    for (i, v) in l.iter().enumerate() {
        let want = if i < 3 { 0.25 } else { 0.5 };
        assert!((v - want).abs() < 1e-15, "{l:?}");
    }
    // Bending segment 1 by θx shortens the tendon at angle π/4 by r·θx·cos(π/4), in both segments.
    let q = [0.3, 0.0, 0.0, 0.0];
    unsafe { sinew_robot_tendon_lengths(r, q.as_ptr(), 4, l.as_mut_ptr(), 6) };
    let d = 0.012 * 0.3 * std::f64::consts::FRAC_PI_4.cos();
    assert!(
        (l[0] - (0.25 - d)).abs() < 1e-12 && (l[3] - (0.5 - d)).abs() < 1e-12,
        "{l:?}"
    );
    assert_eq!(
        unsafe { sinew_robot_tendon_lengths(r, q.as_ptr(), 4, l.as_mut_ptr(), 5) },
        SINEW_ERROR_LENGTH
    );
    assert!(last_error().contains("needs 6 values"), "{}", last_error());
    unsafe { sinew_robot_destroy(r) };
}

#[test]
fn config_errors_carry_the_cli_message() {
    let toml = CString::new("[robot]\n[[robot.segments]]\nlength = -0.2\nkappa_max = 7.5\ntendon_travel = 0.04\nmax_bending_rate = 1.5\ntendon_radius = 0.01\n").unwrap();
    let name = CString::new("robot.toml").unwrap();
    let mut r = std::ptr::dangling_mut::<SinewRobot>();
    let rc = unsafe { sinew_robot_from_toml_str(toml.as_ptr(), name.as_ptr(), &mut r) };
    assert_eq!(rc, SINEW_ERROR_CONFIG);
    assert!(r.is_null());
    let msg = last_error();
    assert!(
        msg.starts_with("robot.toml:3:10: `robot.segments[0].length`"),
        "{msg}"
    );
    // The same text through the safe layer (what the CLI prints).
    let e = sinew_c::safe::RobotHandle::from_toml_str(toml.to_str().unwrap(), "robot.toml")
        .unwrap_err();
    assert_eq!(e.message, msg);
    let mut buf = [0 as c_char; 12];
    let n = unsafe { sinew_last_error_copy(buf.as_mut_ptr(), buf.len()) };
    assert_eq!(n, msg.len());
    let copied = unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap();
    assert_eq!(copied, &msg[..11]);
    let missing = CString::new("/nonexistent/robot.toml").unwrap();
    assert_eq!(
        unsafe { sinew_robot_from_toml_file(missing.as_ptr(), &mut r) },
        SINEW_ERROR_IO
    );
    assert!(last_error().contains("/nonexistent/robot.toml"));
}

struct WindowJson {
    dt: f64,
    q_prev: Vec<f64>,
    q_current: Vec<f64>,
    targets: Vec<f64>,
}

fn window_json() -> WindowJson {
    let text = std::fs::read_to_string(format!("{ROOT}/examples/window.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let nums = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    WindowJson {
        dt: v["dt"].as_f64().unwrap(),
        q_prev: nums("q_prev"),
        q_current: nums("q_current"),
        targets: v["targets"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|p| p.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
            .collect(),
    }
}

#[test]
fn plan_equals_the_rust_planner_on_window_json() {
    // The Rust side exactly as `sinew plan examples/paper.toml examples/window.json` builds it.
    let path = std::path::Path::new(ROOT);
    let cfg = sinew_io::Config::load(&path.join("examples/paper.toml")).unwrap();
    let file = sinew_io::WindowFile::load(&path.join("examples/window.json"), 6).unwrap();
    let mut rust = sinew_core::planner::Planner::builder(
        cfg.robot.clone(),
        sinew_solvers::by_name("clarabel").unwrap(),
    )
    .horizon(file.window.horizon())
    .settings(file.solver.settings().unwrap())
    .terms(sinew_core::terms::paper(&cfg.robot, &file.weights).unwrap())
    .build()
    .unwrap();
    let expected = rust.plan(&file.window).unwrap().clone();

    let r = robot("examples/paper.toml");
    let w = window_json();
    let (a, p, v) = ([1e-3], [1.0], [1.0]);
    let wts = weights(&a, &p, &v, 1000.0, 0.1);
    let mut o = options(c"clarabel");
    o.max_iter = 50;
    o.terminal_tolerance = 0.005;
    let mut planner = null_mut();
    let horizon = w.targets.len() / 3 - 1;
    assert_eq!(
        unsafe { sinew_planner_create(r, horizon, &wts, &o, &mut planner) },
        SINEW_OK,
        "{}",
        last_error()
    );
    let mut info = SinewPlannerInfo::default();
    unsafe { sinew_planner_info(planner, &mut info) };
    assert_eq!(
        (
            info.dof,
            info.horizon,
            info.targets_len,
            info.trajectory_len
        ),
        (6, 20, 63, 126)
    );
    let mut report = SinewPlanReport::default();
    assert_eq!(
        unsafe { sinew_planner_report(planner, &mut report) },
        SINEW_ERROR_NO_PLAN
    );
    let mut traj = vec![0.0; info.trajectory_len];
    let rc = unsafe {
        sinew_planner_plan(
            planner,
            w.q_prev.as_ptr(),
            6,
            w.q_current.as_ptr(),
            6,
            w.targets.as_ptr(),
            w.targets.len(),
            w.dt,
            traj.as_mut_ptr(),
            traj.len(),
            &mut report,
        )
    };
    assert_eq!(rc, SINEW_OK, "{}", last_error());
    assert_eq!(report.objective, expected.objective);
    assert_eq!(report.iterations as usize, expected.iterations);
    assert_eq!(traj, rust.trajectory());
    assert_eq!(report.status, SINEW_PLAN_CONVERGED);
    assert_eq!(
        unsafe { CStr::from_ptr(sinew_plan_status_name(report.status)) }
            .to_str()
            .unwrap(),
        expected.status.as_str()
    );
    assert_eq!(report.objective_align, expected.term("align").unwrap());
    assert_eq!(
        report.kkt_stationarity,
        expected.kkt.expect("evaluated").stationarity
    );
    assert_eq!(report.terminal_error, expected.terminal_error);
    assert!(report.solve_time_us > 0.0);
    assert_eq!(report.failure_node, -1);
    assert_eq!(report.violation_count as usize, expected.violations.len());
    assert_eq!(report.inexact_qps, expected.inexact_qps);
    for (i, v) in expected.violations.iter().enumerate() {
        let mut name = [0 as c_char; 32];
        let mut value = f64::NAN;
        assert_eq!(
            unsafe { sinew_planner_violation(planner, i, name.as_mut_ptr(), 32, &mut value) },
            SINEW_OK
        );
        assert_eq!(
            unsafe { CStr::from_ptr(name.as_ptr()) }.to_str().unwrap(),
            v.name
        );
        assert_eq!(value, v.max);
    }
    let mut value = 0.0;
    assert_eq!(
        unsafe { sinew_planner_violation(planner, 99, null_mut(), 0, &mut value) },
        SINEW_ERROR_LENGTH
    );
    let mut again = SinewPlanReport::default();
    assert_eq!(
        unsafe { sinew_planner_report(planner, &mut again) },
        SINEW_OK
    );
    assert_eq!(again, report);

    // New weights rebuild the planner: a different objective.
    let a2 = [1e-2];
    let w2 = weights(&a2, &p, &v, 1000.0, 0.1);
    assert_eq!(unsafe { sinew_planner_set_weights(planner, &w2) }, SINEW_OK);
    let rc = unsafe {
        sinew_planner_plan(
            planner,
            w.q_prev.as_ptr(),
            6,
            w.q_current.as_ptr(),
            6,
            w.targets.as_ptr(),
            w.targets.len(),
            w.dt,
            null_mut(),
            0,
            &mut again,
        )
    };
    assert_eq!(rc, SINEW_OK);
    assert!(again.objective_smooth > report.objective_smooth);
    // Bad weights are refused and leave the planner as it was.
    let bad = [1.0, 2.0];
    let w3 = weights(&bad, &p, &v, 1000.0, 0.1);
    assert_eq!(
        unsafe { sinew_planner_set_weights(planner, &w3) },
        SINEW_ERROR_LENGTH
    );
    assert_eq!(last_error(), "`weights.accel`: needs 1 or 6 values, got 2");
    unsafe {
        sinew_planner_destroy(planner);
        sinew_robot_destroy(r);
    }
}

#[test]
fn window_errors_are_codes_with_messages() {
    let r = robot("examples/paper.toml");
    let w = window_json();
    let (a, p, v) = ([1e-3], [1.0], [1.0]);
    let wts = weights(&a, &p, &v, 1000.0, 0.1);
    let o = options(c"banded");
    let mut planner = null_mut();
    assert_eq!(
        unsafe { sinew_planner_create(r, 20, &wts, &o, &mut planner) },
        SINEW_OK
    );
    let plan = |q_prev: &[f64], targets: &[f64], dt: f64, traj: &mut [f64]| unsafe {
        sinew_planner_plan(
            planner,
            q_prev.as_ptr(),
            q_prev.len(),
            w.q_current.as_ptr(),
            w.q_current.len(),
            targets.as_ptr(),
            targets.len(),
            dt,
            traj.as_mut_ptr(),
            traj.len(),
            null_mut(),
        )
    };
    let mut traj = vec![0.0; 126];
    assert_eq!(
        plan(&w.q_prev[..4], &w.targets, w.dt, &mut traj),
        SINEW_ERROR_LENGTH
    );
    assert_eq!(
        last_error(),
        "`q_prev`: needs 6 values (the robot's configuration), got 4"
    );
    assert_eq!(
        plan(&w.q_prev, &w.targets[..60], w.dt, &mut traj),
        SINEW_ERROR_LENGTH
    );
    assert_eq!(
        plan(&w.q_prev, &w.targets, 0.0, &mut traj),
        SINEW_ERROR_WINDOW
    );
    assert_eq!(last_error(), "`dt`: must be a finite number > 0 [s], got 0");
    let mut t = w.targets.clone();
    t[7] = f64::NAN;
    assert_eq!(plan(&w.q_prev, &t, w.dt, &mut traj), SINEW_ERROR_WINDOW);
    assert_eq!(last_error(), "`targets[2][1]`: must be finite, got NaN");
    assert_eq!(
        plan(&w.q_prev, &w.targets, w.dt, &mut traj[..5]),
        SINEW_ERROR_LENGTH
    );
    assert!(traj.iter().all(|v| *v == 0.0), "outputs untouched on error");
    assert_eq!(plan(&w.q_prev, &w.targets, w.dt, &mut traj), SINEW_OK);
    assert_eq!(&traj[..6], &w.q_current[..]);
    // Unknown backend, bad settings, zero horizon.
    let mut o2 = options(c"simplex");
    let mut p2 = null_mut();
    assert_eq!(
        unsafe { sinew_planner_create(r, 20, &wts, &o2, &mut p2) },
        SINEW_ERROR_UNKNOWN_SOLVER
    );
    assert!(last_error().starts_with("unknown solver \"simplex\""));
    o2 = options(c"banded");
    o2.tol_stationarity = f64::NAN;
    assert_eq!(
        unsafe { sinew_planner_create(r, 20, &wts, &o2, &mut p2) },
        SINEW_ERROR_SETTINGS
    );
    assert_eq!(
        last_error(),
        "`solver.tol_stationarity`: must be a finite number > 0"
    );
    assert_eq!(
        unsafe { sinew_planner_create(r, 0, &wts, null(), &mut p2) },
        SINEW_ERROR_SETTINGS
    );
    assert!(p2.is_null());
    // A huge horizon is an error, not an allocation that aborts the host.
    assert_eq!(
        unsafe { sinew_planner_create(r, 1 << 40, &wts, null(), &mut p2) },
        SINEW_ERROR_SETTINGS
    );
    assert!(last_error().contains("from 1 to 10000"), "{}", last_error());
    assert!(p2.is_null());
    unsafe {
        sinew_planner_destroy(planner);
        sinew_robot_destroy(r);
    }
}

#[test]
fn estimator_measurements_and_frames() {
    let r = robot("tests/data/circle_yz.toml");
    let mut e = null_mut();
    assert_eq!(unsafe { sinew_estimator_create(r, &mut e) }, SINEW_OK);
    let mut target = SinewTarget::default();
    assert_eq!(
        unsafe { sinew_estimator_state(e, &mut target) },
        SINEW_ERROR_NO_ESTIMATE
    );
    // A misaligned `outcome` is refused before the filter changes (it
    // changed first, so a retry fed the measurement twice).
    let mut words = [0i32; 2];
    let misaligned = unsafe { (words.as_mut_ptr() as *mut u8).add(1) as *mut i32 };
    let p0 = [0.3, 0.0, 0.4];
    assert_eq!(
        unsafe { sinew_estimator_feed_measurement(e, 0.0, p0.as_ptr(), 3, null(), 0, misaligned) },
        SINEW_ERROR_INVALID_ARGUMENT
    );
    assert_eq!(
        unsafe { sinew_estimator_state(e, &mut target) },
        SINEW_ERROR_NO_ESTIMATE
    );
    // A target moving at 0.1 m/s along y, measured at 30 Hz.
    let mut outcome = -1;
    for k in 0..60 {
        let t = k as f64 / 30.0;
        let p = [0.3, 0.1 * t, 0.4];
        assert_eq!(
            unsafe {
                sinew_estimator_feed_measurement(e, t, p.as_ptr(), 3, null(), 0, &mut outcome)
            },
            SINEW_OK
        );
        assert_eq!(
            outcome,
            if k == 0 {
                SINEW_UPDATE_INITIALIZED
            } else {
                SINEW_UPDATE_ACCEPTED
            }
        );
    }
    assert_eq!(unsafe { sinew_estimator_state(e, &mut target) }, SINEW_OK);
    assert!((target.velocity[1] - 0.1).abs() < 0.02, "{target:?}");
    let mut window = [0.0; 3 * 11];
    assert_eq!(
        unsafe {
            sinew_estimator_forecast_window(e, target.t, 0.05, window.as_mut_ptr(), window.len())
        },
        SINEW_OK
    );
    assert!(
        (window[30 + 1] - window[1] - 0.05).abs() < 0.01,
        "{window:?}"
    );
    let mut f = SinewTarget::default();
    assert_eq!(
        unsafe { sinew_estimator_forecast(e, target.t + 0.5, &mut f) },
        SINEW_OK
    );
    assert!((f.position[1] - target.position[1] - 0.05).abs() < 0.01);
    // Bad inputs.
    let nan = [f64::NAN, 0.0, 0.0];
    assert_eq!(
        unsafe { sinew_estimator_feed_measurement(e, 3.0, nan.as_ptr(), 3, null(), 0, null_mut()) },
        SINEW_ERROR_INVALID_ARGUMENT
    );
    let p = [0.3, 0.2, 0.4];
    let not_pd = [1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0];
    assert_eq!(
        unsafe {
            sinew_estimator_feed_measurement(e, 3.0, p.as_ptr(), 3, not_pd.as_ptr(), 9, null_mut())
        },
        SINEW_ERROR_INVALID_ARGUMENT
    );
    assert_eq!(
        unsafe { sinew_estimator_forecast_window(e, 0.0, 0.05, window.as_mut_ptr(), 32) },
        SINEW_ERROR_LENGTH
    );

    // Landmark frames, as `sinew filter` reads them.
    assert_eq!(unsafe { sinew_estimator_reset(e) }, SINEW_OK);
    assert_eq!(
        unsafe { sinew_estimator_state(e, &mut target) },
        SINEW_ERROR_NO_ESTIMATE
    );
    let text = std::fs::read_to_string(format!("{ROOT}/tests/data/circle_yz.jsonl")).unwrap();
    let mut accepted = 0;
    for line in text.lines().take(90) {
        let line = CString::new(line).unwrap();
        let rc = unsafe { sinew_estimator_feed_frame(e, line.as_ptr(), null(), 0, &mut outcome) };
        assert_eq!(rc, SINEW_OK, "{}", last_error());
        accepted += i32::from(outcome == SINEW_UPDATE_ACCEPTED);
    }
    assert!(accepted > 70, "{accepted}");
    assert_eq!(unsafe { sinew_estimator_state(e, &mut target) }, SINEW_OK);
    assert!((target.t - 3.0).abs() < 0.05, "{target:?}");
    let bad = CString::new("{\"t\": 1.0, \"width\": 0, \"height\": 1080}").unwrap();
    assert_eq!(
        unsafe { sinew_estimator_feed_frame(e, bad.as_ptr(), null(), 0, null_mut()) },
        SINEW_ERROR_FRAME
    );
    assert_eq!(
        last_error(),
        "frame: `width` must be a positive pixel count, got 0"
    );
    unsafe {
        sinew_estimator_destroy(e);
        sinew_robot_destroy(r);
    }
}

#[test]
fn names_and_version() {
    let s = |p: *const c_char| unsafe { CStr::from_ptr(p) }.to_str().unwrap().to_string();
    assert_eq!(s(sinew_version()), env!("CARGO_PKG_VERSION"));
    assert_eq!(s(sinew_status_name(SINEW_ERROR_LENGTH)), "length");
    assert_eq!(s(sinew_status_name(999)), "unknown");
    assert_eq!(
        s(sinew_plan_status_name(SINEW_PLAN_TERMINAL_RELAXED)),
        "terminal-relaxed"
    );
    assert_eq!(unsafe { sinew_solver_available(c"banded".as_ptr()) }, 1);
    assert_eq!(unsafe { sinew_solver_available(c"simplex".as_ptr()) }, 0);
    assert_eq!(unsafe { sinew_solver_available(null()) }, 0);
}
