//! Issue 14's reproducers, through the `sinew` binary where the user meets
//! them: every row of the tables with its correct behaviour (a
//! clear error naming file, line and field with exit code 2, a quiet exit
//! on a closed standard output, bounded memory, never a non-finite number).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_sinew");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn sinew(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(ROOT)
        .output()
        .expect("run sinew")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sinew-robust-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// An error exit (2) whose message has every fragment, and no panic.
fn assert_error(name: &str, o: &Output, fragments: &[&str]) {
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{name}: {err}");
    assert!(!err.contains("panicked"), "{name}: {err}");
    for f in fragments {
        assert!(err.contains(f), "{name}: {err:?} lacks {f:?}");
    }
}

/// `examples/paper.toml` with each `(from, to)` replaced once, written as
/// `NAME.toml` in the configs folder.
fn paper_edited(name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(Path::new(ROOT).join("examples/paper.toml")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?}");
        text = text.replacen(from, to, 1);
    }
    let f = tmp("configs").join(format!("{name}.toml"));
    std::fs::write(&f, text).unwrap();
    f
}

fn paper_with(name: &str, from: &str, to: &str) -> PathBuf {
    paper_edited(name, &[(from, to)])
}

/// `sinew simulate CONFIG --scenario SCENARIO --duration-scale SCALE
/// --json`, which must succeed: that scenario's JSON.
fn simulate_scenario(config: &str, scenario: &str, scale: &str) -> serde_json::Value {
    simulate_scenario_with(config, scenario, &["--duration-scale", scale])
}

/// `sinew simulate CONFIG --scenario SCENARIO EXTRA… --json`, which must
/// succeed: that scenario's JSON.
fn simulate_scenario_with(config: &str, scenario: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["simulate", config, "--scenario", scenario];
    args.extend_from_slice(extra);
    args.push("--json");
    let o = sinew(&args);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v["scenarios"][0].clone()
}

/// Panics and aborts of the configs family: out-of-range durations and
/// rates are rejected by `check` and `simulate` alike, naming the line
/// and key.
#[test]
fn configs_out_of_range_are_rejected_by_check_and_simulate_alike() {
    let cases = [
        // (name, from, to, key); the error names the line of `from`
        (
            "duration_1e300",
            "duration = 4.0",
            "duration = 1e300",
            "`scenario[0].duration`",
        ),
        (
            "duration_1e9",
            "duration = 4.0",
            "duration = 1e9",
            "`scenario[0].duration`",
        ),
        (
            "rate_1e300",
            "control_rate = 30.0",
            "control_rate = 1e300",
            "`simulation.control_rate`",
        ),
        (
            "rate_1e8",
            "control_rate = 30.0",
            "control_rate = 1e8",
            "`simulation.control_rate`",
        ),
        (
            "steps",
            "duration = 4.0",
            "duration = 999999.0",
            "control steps",
        ),
        (
            "stall_one_number",
            "latency = 0.03 ",
            "camera_stall = [1.0]\nlatency = 0.03 ",
            "`simulation.camera_stall`: must be [start, length]",
        ),
        (
            "stall_negative",
            "latency = 0.03 ",
            "camera_stall = [-1.0, 2.0]\nlatency = 0.03 ",
            "start must be a time in [0, 1e6] s",
        ),
        (
            "stall_huge",
            "latency = 0.03 ",
            "camera_stall = [1.0, 1e300]\nlatency = 0.03 ",
            "length must be a time in [0, 1e6] s",
        ),
    ];
    let base = std::fs::read_to_string(Path::new(ROOT).join("examples/paper.toml")).unwrap();
    for (name, from, to, key) in cases {
        let line = 1 + base[..base.find(from).unwrap()].matches('\n').count();
        let f = paper_with(name, from, to);
        let path = f.to_str().unwrap();
        let at = format!("{name}.toml:{line}:");
        let c = sinew(&["check", path]);
        assert_error(name, &c, &[&at, key]);
        let s = sinew(&["simulate", path, "--scenario", "eight-direction"]);
        assert_error(name, &s, &[&at, key]);
        assert_eq!(text(&c.stderr), text(&s.stderr), "{name}: same validation");
    }
}

fn window_with(name: &str, edit: &dyn Fn(&mut serde_json::Value)) -> PathBuf {
    let mut v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(Path::new(ROOT).join("examples/window.json")).unwrap(),
    )
    .unwrap();
    edit(&mut v);
    let f = tmp("windows").join(format!("{name}.json"));
    std::fs::write(&f, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    f
}

/// Windows: the budget that panicked and the inputs that printed `null`
/// are rejected with file:line:field, for both backends named in the issue.
#[test]
fn windows_out_of_range_are_rejected_naming_file_line_and_field() {
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "budget_1e22",
            Box::new(|v| v["solver"] = serde_json::json!({"time_budget_ms": 1.9e22})),
            "`solver.time_budget_ms`: must be a number in (0, 60000] ms",
        ),
        (
            "budget_inf_like",
            Box::new(|v| v["solver"] = serde_json::json!({"time_budget_ms": 1e308})),
            "`solver.time_budget_ms`",
        ),
        (
            "dt_1e-300",
            Box::new(|v| v["dt"] = serde_json::json!(1e-300)),
            "`dt`: must lie in [0.0001, 10] s",
        ),
        (
            "target_1e300",
            Box::new(|v| v["targets"][4] = serde_json::json!([1e300, 0.0, 0.4])),
            "`targets[4]`: must lie within 1000 m",
        ),
        (
            "q_current_1e308",
            Box::new(|v| v["q_current"][2] = serde_json::json!(1e308)),
            "`q_current[2]`: must lie in [-100, 100] rad",
        ),
        (
            "q_prev_1e150",
            Box::new(|v| v["q_prev"][0] = serde_json::json!(1e150)),
            "`q_prev[0]`",
        ),
        (
            // Found by the fuzzer: the objective overflowed to inf.
            "align_weight_1e308",
            Box::new(|v| v["weights"]["align"] = serde_json::json!(1e308)),
            "`weights.align[0]`: must be at most 1e12",
        ),
        (
            "max_iter_huge",
            Box::new(|v| v["solver"] = serde_json::json!({"max_iter": 1_000_000_000u64})),
            "`solver.max_iter`: must be ≤ 10000",
        ),
    ];
    for (name, edit, fragment) in &cases {
        let f = window_with(name, edit.as_ref());
        let body = std::fs::read_to_string(&f).unwrap();
        let key = fragment
            .split('`')
            .nth(1)
            .and_then(|k| k.rsplit('.').next())
            .map(|k| k.split('[').next().unwrap().to_string())
            .unwrap();
        let line = body
            .lines()
            .position(|l| l.contains(&format!("\"{key}\"")))
            .unwrap()
            + 1;
        for backend in ["stage", "banded"] {
            let o = sinew(&[
                "plan",
                "examples/paper.toml",
                f.to_str().unwrap(),
                "--solver",
                backend,
                "--json",
            ]);
            assert_error(name, &o, &[&format!("{name}.json:{line}:"), fragment]);
            assert!(o.stdout.is_empty(), "{name}: nothing printed");
        }
    }
}

/// `max_violation.travel` counts every tendon: with the curvature also
/// violated (a start far outside the limits that the rate limit cannot
/// leave in one window), a tendon past its travel was reported as 0 when its
/// row had been dropped from the QP as implied by the curvature limits.
#[test]
fn travel_violation_includes_rows_dropped_as_redundant() {
    use sinew::core::KinematicModel;
    let f = window_with("travel", &|v| {
        // Segments 1 and 2 bent far in opposite directions: the distal
        // tendons (the QP's rows) cancel, a proximal one (implied by the
        // curvature limit, so dropped) is 19.4 mm past its travel.
        v["q_prev"] = serde_json::json!([3.5, 3.5, -3.5, -3.5, 0.0, 0.0]);
        v["q_current"] = serde_json::json!([3.5, 3.5, -3.5, -3.5, 0.0, 0.0]);
    });
    let cfg = sinew::io::Config::load(&Path::new(ROOT).join("examples/paper.toml")).unwrap();
    let robot = &cfg.robot;
    let m = robot.actuator_count();
    let mut lim = vec![(0.0, 0.0); m];
    robot.actuator_limits(&mut lim);
    for (backend, exceeds) in [("stage", true), ("banded", false)] {
        let o = sinew(&[
            "plan",
            "examples/paper.toml",
            f.to_str().unwrap(),
            "--solver",
            backend,
            "--json",
        ]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        // The travel excess over every tendon and free node, measured here.
        let mut worst: f64 = 0.0;
        let mut disp = vec![0.0; m];
        for q in v["q"].as_array().unwrap().iter().skip(1) {
            let q: Vec<f64> = q
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            robot.actuator_displacements(&q, &mut disp).unwrap();
            for (d, (lo, hi)) in disp.iter().zip(&lim) {
                worst = worst.max(d - hi).max(lo - d);
            }
        }
        if exceeds {
            // (The stage backend's last plan keeps the curvature violated.)
            assert!(v["max_violation"]["curvature"].as_f64().unwrap() > 0.1);
            assert!(worst > 0.019, "the case exceeds a travel limit: {worst}");
        }
        let reported = v["max_violation"]["travel"].as_f64().unwrap();
        assert!(
            (reported - worst).abs() <= 1e-12,
            "{backend}: reported {reported}, measured {worst}"
        );
        assert_eq!(v["violations"]["travel"].as_f64().unwrap(), reported);
    }
}

#[test]
fn fk_of_a_huge_configuration_is_an_error_not_nan() {
    for q in ["1e308,0,0,0,0,0", "0,0,0,0,0,-1e200", "101,0,0,0,0,0"] {
        let o = sinew(&["fk", "examples/paper.toml", "--q", q, "--json"]);
        assert_error(q, &o, &["--q", "[-100, 100] rad"]);
        assert!(o.stdout.is_empty());
    }
    // The bound itself is fine and finite.
    let o = sinew(&[
        "fk",
        "examples/paper.toml",
        "--q",
        "100,0,0,0,0,-100",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(!text(&o.stdout).contains("null"));
}

/// A stream built from the circle fixture with some lines edited.
/// `edit` gets the line index, the frame and the previous line's time stamp.
fn stream_with(name: &str, edit: &dyn Fn(usize, &mut serde_json::Value, f64) -> bool) -> PathBuf {
    let base = std::fs::read_to_string(Path::new(ROOT).join("tests/data/circle_yz.jsonl")).unwrap();
    let mut out = String::new();
    let mut prev_t = f64::NEG_INFINITY;
    for (i, l) in base.lines().enumerate() {
        let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
        let t = v["t"].as_f64().unwrap();
        let keep = edit(i, &mut v, prev_t);
        prev_t = t;
        if keep {
            out.push_str(&v.to_string());
            out.push('\n');
        }
    }
    let f = tmp("streams").join(format!("{name}.jsonl"));
    std::fs::write(&f, out).unwrap();
    f
}

fn all_finite(v: &serde_json::Value) -> bool {
    match v {
        serde_json::Value::Null => false,
        serde_json::Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
        serde_json::Value::Array(a) => a.iter().all(all_finite),
        serde_json::Value::Object(o) => o.values().all(all_finite),
        _ => true,
    }
}

/// Filter: the inputs that printed non-finite Table I entries are skipped
/// and counted, the table stays finite.
#[test]
fn filter_skips_out_of_range_frames_and_prints_only_finite_numbers() {
    type Edit = Box<dyn Fn(usize, &mut serde_json::Value, f64) -> bool>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "t_one_ulp_apart",
            Box::new(|i, v, prev| {
                if i % 10 == 5 {
                    // (the next larger f64; prev > 0 here)
                    v["t"] = serde_json::json!(f64::from_bits(prev.to_bits() + 1));
                }
                true
            }),
            "does not increase by at least",
        ),
        (
            "q_1e308",
            Box::new(|i, v, _| {
                if i % 10 == 5 {
                    v["q"] = serde_json::json!([1e308, 0.0, 0.0, 0.0, 0.0, 0.0]);
                }
                true
            }),
            "`q[0]` must lie in",
        ),
        (
            "landmark_1e300",
            Box::new(|i, v, _| {
                if i % 10 == 5 {
                    v["hands"][0]["landmarks"][9] = serde_json::json!([1e300, 0.5, 0.0]);
                }
                true
            }),
            "a coordinate beyond",
        ),
    ];
    for (name, edit, reason) in &cases {
        let f = stream_with(name, edit.as_ref());
        let o = sinew(&[
            "filter",
            "tests/data/circle_yz.toml",
            f.to_str().unwrap(),
            "--json",
        ]);
        let err = text(&o.stderr);
        assert!(o.status.success(), "{name}: {err}");
        assert!(err.contains(reason), "{name}: {err}");
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert!(all_finite(&v), "{name}: {v}");
        assert_eq!(v["skipped_lines"], 36, "{name}");
    }
    // Every time stamp 1e-300 after the previous: no usable frames, an error.
    let f = stream_with("t_1e-300_apart", &|i, v, _| {
        v["t"] = serde_json::json!(i as f64 * 1e-300);
        true
    });
    let o = sinew(&[
        "filter",
        "tests/data/circle_yz.toml",
        f.to_str().unwrap(),
        "--json",
    ]);
    assert_error(
        "t_1e-300_apart",
        &o,
        &["fewer than 3 usable frames", "359 lines skipped"],
    );
    assert!(o.stdout.is_empty());
}

/// A directory as the stream ends with an I/O error (it was retried
/// forever, storing each error).
#[test]
fn filter_on_a_directory_is_an_io_error() {
    let start = Instant::now();
    let o = sinew(&["filter", "tests/data/circle_yz.toml", "tests/data"]);
    assert_error("dir", &o, &["tests/data", "cannot read", "directory"]);
    assert!(start.elapsed() < Duration::from_secs(20));
}

/// Resident memory of a running process [kB].
fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let l = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    l.split_whitespace().nth(1)?.parse().ok()
}

/// `filter` fed an endless stream for a while: memory stays flat.
fn filter_memory_while_fed(name: &str, chunk: Vec<u8>, seconds: f64) -> (u64, u64, u64) {
    let mut child = Command::new(BIN)
        .args(["filter", "tests/data/circle_yz.toml", "-"])
        .current_dir(ROOT)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    let mut stdin = child.stdin.take().unwrap();
    let feeder = std::thread::spawn(move || {
        let mut sent = 0u64;
        while stdin.write_all(&chunk).is_ok() {
            sent += chunk.len() as u64;
        }
        sent
    });
    let start = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(seconds / 4.0));
    let early = rss_kb(pid).unwrap_or(0);
    let mut peak = early;
    while start.elapsed().as_secs_f64() < seconds {
        std::thread::sleep(Duration::from_millis(100));
        peak = peak.max(rss_kb(pid).unwrap_or(0));
    }
    let _ = child.kill();
    let _ = child.wait();
    let sent = feeder.join().unwrap();
    assert!(sent > 10 << 20, "{name}: only {sent} bytes went in");
    (early, peak, sent)
}

#[test]
fn filter_memory_is_bounded_on_endless_garbage_and_zeros() {
    // Short garbage lines: each was stored as a skipped line.
    let garbage = b"{not json at all}\n".repeat(4096);
    let (early, peak, sent) = filter_memory_while_fed("garbage", garbage, 4.0);
    assert!(
        peak < 64 * 1024,
        "garbage: peak RSS {peak} kB after {sent} bytes"
    );
    assert!(peak < early + 16 * 1024, "garbage: {early} → {peak} kB");
    // Zeros: one endless line (as /dev/zero).
    let (early, peak, sent) = filter_memory_while_fed("zeros", vec![0u8; 1 << 16], 4.0);
    assert!(
        peak < 64 * 1024,
        "zeros: peak RSS {peak} kB after {sent} bytes"
    );
    assert!(peak < early + 16 * 1024, "zeros: {early} → {peak} kB");
}

/// Run with standard output a pipe whose reading end is already closed.
fn with_closed_stdout(args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let child = Command::new(BIN)
        .args(args)
        .current_dir(ROOT)
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.wait_with_output().unwrap()
}

/// Every command ends quietly with exit status 141 (as `cat`, killed by
/// SIGPIPE, shows in a shell) when its standard output is closed.
#[test]
fn closed_stdout_ends_every_command_quietly() {
    let ws = tmp("ws");
    let cases: Vec<Vec<&str>> = vec![
        vec!["check", "examples/paper.toml"],
        vec!["fk", "examples/paper.toml", "--q", "0.1,0,0,0,0,0"],
        vec![
            "fk",
            "examples/paper.toml",
            "--q",
            "0.1,0,0,0,0,0",
            "--json",
        ],
        vec!["plan", "examples/paper.toml", "examples/window.json"],
        vec![
            "plan",
            "examples/paper.toml",
            "examples/window.json",
            "--json",
        ],
        vec![
            "filter",
            "tests/data/circle_yz.toml",
            "tests/data/circle_yz.jsonl",
        ],
        vec![
            "simulate",
            "examples/paper.toml",
            "--scenario",
            "circle-yz",
            "--duration-scale",
            "0.05",
        ],
        vec![
            "workspace",
            "examples/paper.toml",
            "--samples",
            "50",
            "--out",
            ws.to_str().unwrap(),
        ],
    ];
    for args in &cases {
        let o = with_closed_stdout(args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(141), "{args:?}: {err}");
        assert!(err.is_empty(), "{args:?}: quiet, got {err:?}");
    }
}

/// `simulate … | head -c 300`: the reader goes away mid-output.
#[test]
fn simulate_into_head_ends_quietly() {
    let (mut reader, writer) = std::io::pipe().unwrap();
    let child = Command::new(BIN)
        .args([
            "simulate",
            "examples/paper.toml",
            "--scenario",
            "circle-yz",
            "--duration-scale",
            "0.05",
            "--json",
        ])
        .current_dir(ROOT)
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut head = [0u8; 300];
    reader.read_exact(&mut head).unwrap();
    drop(reader);
    let o = child.wait_with_output().unwrap();
    let err = text(&o.stderr);
    // All of it may have fit in the pipe before the reader left.
    assert!(matches!(o.status.code(), Some(0) | Some(141)), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Drop probability 1.0: no hand is ever seen. The error against a target
/// is missing (it read 0.000 while the tip was centimetres from the palm),
/// every step after the warm-up is counted as without a target, and the
/// error against the true palm is still reported.
#[test]
fn simulate_without_any_detection_reports_no_target_not_zero_error() {
    let f = paper_with(
        "drop_all",
        "drop_probability = 0.02",
        "drop_probability = 1.0",
    );
    let s = &simulate_scenario(f.to_str().unwrap(), "circle-yz", "0.25");
    assert!(s["error_cm"].is_null(), "{s}");
    let steps = s["steps"].as_u64().unwrap();
    let without = s["steps_without_target"].as_u64().unwrap();
    // Every step after the 0.5 s warm-up (30 Hz).
    assert_eq!(without, steps - 14, "{s}");
    assert!(s["true_error_cm"]["max"].as_f64().unwrap() > 1.0, "{s}");
    assert_eq!(s["violations"], 0);
    // It holds all the time, still, and nothing is "tracking".
    assert_eq!(s["hold_steps"].as_u64().unwrap(), without, "{s}");
    assert!(s["hold_motion_cm"].as_f64().unwrap() < 0.01, "{s}");
    assert!(s["tracking_true_error_cm"].is_null(), "{s}");
}

/// A stalled camera (`camera_stall`): the robot holds still while no
/// frame arrives (counted, tip motion < 1 cm) and tracks before and after;
/// the error while tracking is reported apart from the one while holding.
#[test]
fn a_stalled_camera_holds_still_and_is_counted() {
    let f = paper_with(
        "stall",
        "latency = 0.03 ",
        "camera_stall = [2.0, 2.0]\nlatency = 0.03 ",
    );
    let s = &simulate_scenario(f.to_str().unwrap(), "circle-xy", "1");
    let hold = s["hold_steps"].as_u64().unwrap();
    // 2 s at 30 Hz less the 0.3 s `hold_after`, plus the frames that confirm
    // the hand again (`confirm_after`, 6) (± a frame of latency).
    assert!((54..=60).contains(&hold), "{hold} hold steps: {s}");
    assert!(s["hold_motion_cm"].as_f64().unwrap() < 1.0, "{s}");
    assert!(s["tracking_true_error_cm"]["max"].as_f64().is_some(), "{s}");
    assert_eq!(s["violations"], 0);
    // The hand moved ~17 cm during the stall: the robot approaches it at
    // `acquire_speed` (0.3 m/s, ≥ 0.4 s) instead of jumping there, and once
    // it has, it tracks within 5 cm again (the catch-up read 13.6 cm).
    assert!(s["longest_acquire_s"].as_f64().unwrap() >= 0.4, "{s}");
    assert!(
        s["tracking_true_error_cm"]["max"].as_f64().unwrap() < 5.0,
        "{s}"
    );
    let csv_dir = std::env::temp_dir().join(format!("sinew-stall-{}", std::process::id()));
    let o = sinew(&[
        "simulate",
        f.to_str().unwrap(),
        "--scenario",
        "circle-xy",
        "--out",
        csv_dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let csv = std::fs::read_to_string(csv_dir.join("circle-xy.csv")).unwrap();
    let tips: Vec<[f64; 4]> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<f64> = l.split(',').take(4).map(|x| x.parse().unwrap()).collect();
            [c[0], c[1], c[2], c[3]]
        })
        .collect();
    // The tip moves at most about as fast as the hand (0.15 m/s) plus the
    // approach (0.3 m/s), with a margin for the plan catching up on its lag
    // (0.60 m/s measured; before, the 17 cm gap was closed in 0.2 s).
    let fastest = tips
        .windows(2)
        .map(|w| {
            let d = ((w[1][1] - w[0][1]).powi(2)
                + (w[1][2] - w[0][2]).powi(2)
                + (w[1][3] - w[0][3]).powi(2))
            .sqrt();
            d / (w[1][0] - w[0][0])
        })
        .fold(0.0, f64::max);
    assert!(fastest < 0.65, "the tip moved at {fastest} m/s");
    std::fs::remove_dir_all(&csv_dir).ok();
    // Without the stall: no hold.
    let s = simulate_scenario(&format!("{ROOT}/examples/paper.toml"), "circle-xy", "1");
    assert_eq!(s["hold_steps"], 0, "{s}");
}

/// 20 px landmark noise (ten times the configured 2 px): the online noise
/// estimate puts the depth σ at ~17 % of the depth, beyond `[vision]
/// max_relative_depth_std`, so no hand is followed and the robot holds
/// still (it tracked at 10–15 cm off the true palm before).
#[test]
fn a_hand_measured_too_uncertainly_is_not_followed() {
    let f = paper_with("px20", "pixel_noise = 2.0", "pixel_noise = 20.0");
    let s = &simulate_scenario(f.to_str().unwrap(), "circle-xy", "0.5");
    assert!(s["uncertain_hands"].as_u64().unwrap() > 100, "{s}");
    assert!(s["tracking_true_error_cm"].is_null(), "{s}");
    assert_eq!(s["hold_steps"], s["steps_without_target"], "{s}");
    assert!(s["hold_motion_cm"].as_f64().unwrap() < 1.0, "{s}");
    assert_eq!(s["violations"], 0);
    // At 4 px the same hand is followed (σ 4 %).
    let f = paper_with("px4", "pixel_noise = 2.0", "pixel_noise = 4.0");
    let s = &simulate_scenario(f.to_str().unwrap(), "circle-xy", "0.5");
    assert_eq!(s["uncertain_hands"], 0, "{s}");
    assert!(
        s["tracking_true_error_cm"]["max"].as_f64().unwrap() < 5.0,
        "{s}"
    );
}

/// 0.3 s latency with the tip camera: without the visibility cost the late
/// target's overshoot turns the camera until the palm leaves the image
/// (and the robot loses the hand); with `[simulation.weights] visibility`
/// (paper.toml: 3.0) the palm centre stays in the image in every frame.
#[test]
fn the_visibility_cost_keeps_the_palm_in_the_tip_cameras_image() {
    let run = |name: &str, visibility: &str| {
        let f = paper_edited(
            name,
            &[
                ("latency = 0.03 ", "latency = 0.3 "),
                ("visibility = 3.0", visibility),
            ],
        );
        simulate_scenario(f.to_str().unwrap(), "eight-direction", "0.5")
    };
    let off = run("vis_off", "visibility = 0.0");
    assert!(
        off["palm_outside_image_frames"].as_u64().unwrap() > 0,
        "{off}"
    );
    let on = run("vis_on", "visibility = 3.0");
    assert_eq!(on["palm_outside_image_frames"], 0, "{on}");
    assert_eq!(on["out_of_view_frames"], 0, "{on}");
    assert!(
        on["tracking_true_error_cm"]["max"].as_f64().unwrap() < 5.0,
        "{on}"
    );
    assert_eq!(on["violations"], 0);
}

/// `examples/fast.toml`'s fast tip-camera scenario: with its visibility
/// cost the palm centre never leaves the image (without it, 14 frames in
/// this quarter-length run; 504 in the full one).
#[test]
fn the_fast_tip_camera_scenario_keeps_the_palm_in_view() {
    let s = &simulate_scenario(
        &format!("{ROOT}/examples/fast.toml"),
        "eight-direction-fast",
        "0.25",
    );
    assert_eq!(s["palm_outside_image_frames"], 0, "{s}");
    assert_eq!(s["violations"], 0, "{s}");
}

/// `examples/fast.toml`, seed 18, eight-direction-fast: at 19.6 s a depth
/// outlier inside the gate, after a dropped frame, kicked the filter's
/// velocity to 0.39 m/s; the hand's next five measurements failed the gate,
/// the target was carried 22 cm from the palm and the tip 26.3 cm. The next
/// measurement now takes the outlier back (`PoseEkf::retractions`): 7.2 cm
/// at most (2026-12-21).
#[test]
fn an_outlier_inside_the_gate_does_not_lock_out_a_fast_hand() {
    let s = &simulate_scenario_with(
        &format!("{ROOT}/examples/fast.toml"),
        "eight-direction-fast",
        &["--seed", "18"],
    );
    assert_eq!(s["violations"], 0, "{s}");
    let max = s["true_error_cm"]["max"].as_f64().unwrap();
    assert!(max < 10.0, "tip {max} cm from the true palm");
    assert!(s["filter"]["retracted"].as_u64().unwrap() >= 1, "{s}");
    assert_eq!(s["statuses"]["iteration-limit"], 0, "{s}");
}

/// 30 % outliers, tip camera, seed 9 (the fault table's family): a young
/// track built on an outlier and the true hand used to be confirmed on
/// innovations inconsistent with its covariance, drifted off and drew the
/// tip 9.5 cm from the palm. With the NIS test at confirmation it tracks
/// within the fault table's 5 cm.
#[test]
fn outliers_do_not_get_a_drifting_track_confirmed() {
    let cfg = paper_with(
        "outliers-30",
        "outlier_probability = 0.01",
        "outlier_probability = 0.3",
    );
    let s = &simulate_scenario_with(cfg.to_str().unwrap(), "eight-direction", &["--seed", "9"]);
    assert_eq!(s["violations"], 0);
    let max = s["tracking_true_error_cm"]["max"].as_f64().unwrap();
    assert!(max < 5.0, "tracking error {max} cm vs the true palm");
}
