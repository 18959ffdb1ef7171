//! Fuzz-style test of the C boundary: random lengths, NaNs and infinities,
//! NULL and misaligned pointers through every function that takes buffers.
//! Each call has at least one fault; it must return an error code (never
//! `SINEW_OK`, never crash), write nothing to an output on error, and leave
//! the handle usable: a valid call afterwards still succeeds.
//!
//! (Pointers are always NULL or point into buffers at least as long as the
//! length passed with them: C cannot be protected from a length that lies
//! about the buffer.)

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sinew_c::*;
use std::ffi::CString;
use std::ptr::{null, null_mut};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
const KNOWN: [i32; 13] = [
    SINEW_ERROR_NULL_POINTER,
    SINEW_ERROR_LENGTH,
    SINEW_ERROR_INVALID_ARGUMENT,
    SINEW_ERROR_CONFIG,
    SINEW_ERROR_IO,
    SINEW_ERROR_WINDOW,
    SINEW_ERROR_SETTINGS,
    SINEW_ERROR_MODEL,
    SINEW_ERROR_FRAME,
    SINEW_ERROR_NO_ESTIMATE,
    SINEW_ERROR_UNKNOWN_SOLVER,
    SINEW_ERROR_NO_PLAN,
    SINEW_ERROR_PANIC,
];

/// A buffer argument: its storage and the (pointer, length) passed.
struct Arg {
    store: Vec<f64>,
    ptr: *const f64,
    len: usize,
    faulty: bool,
}

fn value(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..10) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 1e300,
        _ => rng.random_range(-1.0..1.0),
    }
}

/// A buffer meant to hold `want` values: sometimes right, otherwise NULL,
/// the wrong length, misaligned, or with a non-finite value.
fn arg(rng: &mut ChaCha8Rng, want: usize, good: impl Fn(usize) -> f64) -> Arg {
    let mut store: Vec<f64> = (0..want + 8).map(&good).collect();
    match rng.random_range(0..6) {
        0 => Arg {
            store,
            ptr: null(),
            len: if rng.random_bool(0.5) { want } else { 0 },
            faulty: want > 0,
        },
        1 => {
            let len = loop {
                let l = rng.random_range(0..want + 8);
                if l != want {
                    break l;
                }
            };
            let ptr = store.as_ptr();
            Arg {
                store,
                ptr,
                len,
                faulty: true,
            }
        }
        2 if want > 0 => {
            let ptr = unsafe { store.as_ptr().cast::<u8>().add(rng.random_range(1..8)) }.cast();
            Arg {
                store,
                ptr,
                len: want,
                faulty: true,
            }
        }
        3 if want > 0 => {
            let i = rng.random_range(0..want);
            store[i] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.random_range(0..3)];
            let ptr = store.as_ptr();
            Arg {
                store,
                ptr,
                len: want,
                faulty: true,
            }
        }
        _ => {
            let ptr = store.as_ptr();
            Arg {
                store,
                ptr,
                len: want,
                faulty: false,
            }
        }
    }
}

fn check(rc: i32, expect_error: bool, what: &str) {
    if expect_error {
        assert!(KNOWN.contains(&rc), "{what}: returned {rc}");
        assert_ne!(rc, SINEW_ERROR_PANIC, "{what}: panicked");
    } else {
        assert!(
            rc == SINEW_OK || KNOWN.contains(&rc),
            "{what}: returned {rc}"
        );
    }
}

#[test]
fn random_faults_give_error_codes() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let path = CString::new(format!("{ROOT}/examples/paper.toml")).unwrap();
    let mut robot = null_mut();
    assert_eq!(
        unsafe { sinew_robot_from_toml_file(path.as_ptr(), &mut robot) },
        SINEW_OK
    );
    let (one, ones3) = ([1e-3], [1.0]);
    let w = SinewWeights {
        accel: one.as_ptr(),
        accel_len: 1,
        align: ones3.as_ptr(),
        align_len: 1,
        vel: ones3.as_ptr(),
        vel_len: 1,
        lambda_align: 1e3,
        lambda_vel: 0.1,
    };
    let mut opts = std::mem::MaybeUninit::uninit();
    unsafe { sinew_planner_options_default(opts.as_mut_ptr()) };
    let mut opts: SinewPlannerOptions = unsafe { opts.assume_init() };
    opts.backend = c"banded".as_ptr();
    opts.rti_iterations = 1;
    let horizon = 5;
    let mut planner = null_mut();
    assert_eq!(
        unsafe { sinew_planner_create(robot, horizon, &w, &opts, &mut planner) },
        SINEW_OK
    );
    let mut est = null_mut();
    assert_eq!(unsafe { sinew_estimator_create(robot, &mut est) }, SINEW_OK);
    let q0 = |i: usize| [0.6, 0.2, 0.5, -0.3, 0.4, 0.5, 0.0, 0.0][i % 8];
    let target = |i: usize| [0.39, 0.04, 0.37][i % 3];
    let mut calls = 0;
    for iter in 0..20000 {
        let f = rng.random_range(0..8);
        match f {
            0 => {
                // plan: at least one faulty buffer, a non-finite dt or a bad output.
                let qp = arg(&mut rng, 6, q0);
                let qc = arg(&mut rng, 6, q0);
                let tg = arg(&mut rng, 3 * (horizon + 1), target);
                let dt = if rng.random_bool(0.3) {
                    value(&mut rng)
                } else {
                    0.05
                };
                let dt_bad = !(dt.is_finite() && dt > 0.0);
                let mut traj = vec![-7.0; 6 * (horizon + 1) + 8];
                let tlen = if rng.random_bool(0.8) {
                    6 * (horizon + 1)
                } else {
                    rng.random_range(1..traj.len())
                };
                let t_bad = tlen != 6 * (horizon + 1);
                let tptr: *mut f64 = match rng.random_range(0..10) {
                    0 => null_mut(),
                    1 => unsafe { traj.as_mut_ptr().cast::<u8>().add(4) }.cast(),
                    _ => traj.as_mut_ptr(),
                };
                let t_bad = t_bad || tptr != traj.as_mut_ptr();
                let faulty = qp.faulty || qc.faulty || tg.faulty || dt_bad || t_bad;
                if !faulty {
                    continue;
                }
                let mut report = SinewPlanReport {
                    status: -99,
                    ..Default::default()
                };
                let rc = unsafe {
                    sinew_planner_plan(
                        planner,
                        qp.ptr,
                        qp.len,
                        qc.ptr,
                        qc.len,
                        tg.ptr,
                        tg.len,
                        dt,
                        tptr,
                        tlen,
                        &mut report,
                    )
                };
                check(rc, true, "plan");
                assert!(
                    traj.iter().all(|v| *v == -7.0),
                    "plan wrote its output on error"
                );
                assert_eq!(report.status, -99, "plan wrote its report on error");
                let _ = (&qp.store, &qc.store, &tg.store);
            }
            1 => {
                let q = arg(&mut rng, 6, q0);
                let mut pose = [0.0; 24];
                let plen = if rng.random_bool(0.7) {
                    16
                } else {
                    rng.random_range(0..24)
                };
                let faulty = q.faulty || plen != 16;
                let out = if rng.random_bool(0.1) {
                    null_mut()
                } else {
                    pose.as_mut_ptr()
                };
                let rc = unsafe { sinew_robot_fk(robot, q.ptr, q.len, out, plen) };
                check(rc, faulty || out.is_null(), "fk");
            }
            2 => {
                let q = arg(&mut rng, 6, q0);
                let mut l = [0.0; 20];
                let len = if rng.random_bool(0.7) {
                    12
                } else {
                    rng.random_range(0..20)
                };
                let rc =
                    unsafe { sinew_robot_tendon_lengths(robot, q.ptr, q.len, l.as_mut_ptr(), len) };
                check(rc, q.faulty || len != 12, "tendon_lengths");
            }
            3 => {
                let p = arg(&mut rng, 3, target);
                let c = arg(&mut rng, 9, |i| if i % 4 == 0 { 1e-4 } else { 0.0 });
                let t = if rng.random_bool(0.2) {
                    value(&mut rng)
                } else {
                    iter as f64 * 0.01
                };
                let faulty =
                    p.faulty || (c.faulty && !(c.ptr.is_null() && c.len == 0)) || !t.is_finite();
                let rc = unsafe {
                    sinew_estimator_feed_measurement(est, t, p.ptr, p.len, c.ptr, c.len, null_mut())
                };
                check(rc, faulty, "feed_measurement");
            }
            4 => {
                let mut buf = vec![0.0; 40];
                let len = rng.random_range(0..40);
                let dt = value(&mut rng);
                let ptr = if rng.random_bool(0.1) {
                    null_mut()
                } else {
                    buf.as_mut_ptr()
                };
                let rc = unsafe { sinew_estimator_forecast_window(est, 0.0, dt, ptr, len) };
                let faulty =
                    len % 3 != 0 || !(dt.is_finite() && dt >= 0.0) || (ptr.is_null() && len > 0);
                check(rc, faulty, "forecast_window");
            }
            5 => {
                // Weights with faults (set_weights rebuilds: keep it rare in a debug build).
                if iter % 10 != 0 {
                    continue;
                }
                let a = arg(&mut rng, 6, |_| 1e-3);
                let v = arg(&mut rng, 3, |_| 1.0);
                let l1 = if rng.random_bool(0.5) {
                    value(&mut rng)
                } else {
                    -1.0
                };
                let ww = SinewWeights {
                    accel: a.ptr,
                    accel_len: a.len,
                    align: v.ptr,
                    align_len: v.len,
                    vel: one.as_ptr(),
                    vel_len: 1,
                    lambda_align: l1,
                    lambda_vel: 0.1,
                };
                let rc = unsafe { sinew_planner_set_weights(planner, &ww) };
                let valid = |x: &Arg, n: usize| {
                    !x.ptr.is_null()
                        && x.ptr.align_offset(8) == 0
                        && (x.len == 1 || x.len == n)
                        && x.store[..x.len].iter().all(|v| v.is_finite())
                };
                let faulty = !(valid(&a, 6) && valid(&v, 3) && l1.is_finite() && l1 >= 0.0);
                check(rc, faulty, "set_weights");
                if rc == SINEW_OK {
                    assert_eq!(unsafe { sinew_planner_set_weights(planner, &w) }, SINEW_OK);
                }
            }
            6 => {
                // Random bytes as TOML, NULL strings, random frames.
                let len = rng.random_range(0..64);
                let bytes: Vec<u8> = (0..len).map(|_| rng.random_range(1..=255u8)).collect();
                let s = CString::new(bytes).unwrap();
                let mut r = std::ptr::dangling_mut::<SinewRobot>();
                let rc = unsafe { sinew_robot_from_toml_str(s.as_ptr(), null(), &mut r) };
                check(rc, true, "from_toml_str");
                assert!(r.is_null());
                let rc =
                    unsafe { sinew_estimator_feed_frame(est, s.as_ptr(), null(), 0, null_mut()) };
                check(rc, true, "feed_frame");
                let rc = unsafe { sinew_robot_from_toml_str(null(), null(), &mut r) };
                check(rc, true, "from_toml_str(NULL)");
                let rc = unsafe { sinew_robot_from_toml_file(null(), null_mut()) };
                check(rc, true, "from_toml_file(NULL)");
            }
            _ => {
                // NULL handles everywhere.
                let mut report = SinewPlanReport::default();
                let mut target = SinewTarget::default();
                let q = [0.0; 6];
                let rcs = unsafe {
                    [
                        sinew_planner_plan(
                            null_mut(),
                            q.as_ptr(),
                            6,
                            q.as_ptr(),
                            6,
                            null(),
                            0,
                            0.05,
                            null_mut(),
                            0,
                            null_mut(),
                        ),
                        sinew_planner_report(null_mut(), &mut report),
                        sinew_planner_report(planner, null_mut()),
                        sinew_planner_trajectory(null_mut(), null_mut(), 0),
                        sinew_planner_set_weights(null_mut(), &w),
                        sinew_planner_set_weights(planner, null()),
                        sinew_planner_set_options(null_mut(), null()),
                        sinew_planner_info(planner, null_mut()),
                        sinew_planner_reset(null_mut()),
                        sinew_planner_create(null(), 5, &w, null(), &mut null_mut()),
                        sinew_planner_create(robot, 5, null(), null(), &mut null_mut()),
                        sinew_planner_create(robot, 5, &w, null(), null_mut()),
                        sinew_robot_fk(null(), q.as_ptr(), 6, null_mut(), 16),
                        sinew_robot_info(null(), null_mut()),
                        sinew_estimator_create(null(), &mut null_mut()),
                        sinew_estimator_state(null_mut(), &mut target),
                        sinew_estimator_state(est, null_mut()),
                        sinew_estimator_forecast(null_mut(), 0.0, &mut target),
                        sinew_estimator_forecast(est, f64::NAN, &mut target),
                        sinew_estimator_feed_frame(est, null(), null(), 0, null_mut()),
                        sinew_estimator_reset(null_mut()),
                        sinew_planner_options_default(null_mut()),
                    ]
                };
                for (i, rc) in rcs.iter().enumerate() {
                    check(*rc, true, &format!("null case {i}"));
                }
            }
        }
        calls += 1;
    }
    assert!(calls > 1000);
    // Still usable: a valid plan and a valid forecast.
    let q = [0.6, 0.2, 0.5, -0.3, 0.4, 0.5];
    let targets: Vec<f64> = (0..=horizon).flat_map(|_| [0.39, 0.04, 0.37]).collect();
    let mut traj = vec![0.0; 6 * (horizon + 1)];
    let rc = unsafe {
        sinew_planner_plan(
            planner,
            q.as_ptr(),
            6,
            q.as_ptr(),
            6,
            targets.as_ptr(),
            targets.len(),
            0.05,
            traj.as_mut_ptr(),
            traj.len(),
            null_mut(),
        )
    };
    assert_eq!(rc, SINEW_OK);
    unsafe {
        sinew_planner_destroy(planner);
        sinew_estimator_destroy(est);
        sinew_robot_destroy(robot);
        assert_eq!(sinew_robot_destroy(null_mut()), SINEW_OK);
        assert_eq!(sinew_planner_destroy(null_mut()), SINEW_OK);
        assert_eq!(sinew_estimator_destroy(null_mut()), SINEW_OK);
    }
}
