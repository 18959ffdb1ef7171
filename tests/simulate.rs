//! The closed-loop simulation end to end through the CLI, at reduced duration.

use std::process::Command;

fn simulate(args: &[&str]) -> serde_json::Value {
    simulate_file(
        "examples/paper.toml",
        &[&["--duration-scale", "0.3"], args].concat(),
    )
}

/// `sinew simulate CONFIG --json ARGS` (CONFIG relative to the package or
/// absolute), its JSON.
fn simulate_file(config: &str, args: &[&str]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args(["simulate", config, "--json"])
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run sinew");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap()
}

#[test]
fn every_scenario_tracks_within_bounds_without_violations() {
    let v = simulate(&["--seed", "7"]);
    let list = v["scenarios"].as_array().unwrap();
    let names: Vec<&str> = list.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "eight-direction",
            "circle-yz",
            "circle-xy",
            "vertical-plane",
            "horizontal-plane"
        ]
    );
    for s in list {
        let name = s["name"].as_str().unwrap();
        assert!(s["steps"].as_u64().unwrap() >= 60, "{name}");
        assert_eq!(s["violations"], 0, "{name}");
        let max = s["error_cm"]["max"].as_f64().unwrap();
        assert!(
            max <= 1.0,
            "{name}: max tip error {max} cm against the filtered target"
        );
        assert!(s["error_cm"]["mean"].as_f64().unwrap() <= 0.5, "{name}");
        assert!(
            s["true_error_cm"]["mean"].as_f64().unwrap() <= 2.0,
            "{name}"
        );
        assert!(s["relative_error_pct"].as_f64().unwrap() < 2.0, "{name}");
        assert!(
            s["avg_angular_velocity_deg_s"].as_f64().unwrap() > 0.0,
            "{name}"
        );
        // The filtered target is smoother than the raw one on every axis.
        let f = &s["filter"];
        for axis in ["x", "y", "z"] {
            let raw = f["raw"][axis]["speed_std"].as_f64().unwrap();
            let filt = f["filtered"][axis]["speed_std"].as_f64().unwrap();
            assert!(filt < raw, "{name} {axis}: filtered {filt} vs raw {raw}");
            assert!(
                f["filtered"][axis]["max_velocity_change"].as_f64().unwrap()
                    < f["raw"][axis]["max_velocity_change"].as_f64().unwrap()
            );
        }
    }
}

#[test]
fn the_same_seed_gives_identical_metrics() {
    let strip = |mut v: serde_json::Value| {
        // Wall-clock times differ between runs; everything else must not.
        for s in v["scenarios"].as_array_mut().unwrap() {
            s.as_object_mut().unwrap().remove("plan_time_us");
            s.as_object_mut().unwrap().remove("deadline_misses");
            s.as_object_mut().unwrap().remove("worst_deadline_ratio");
            s.as_object_mut()
                .unwrap()
                .remove("worst_cpu_deadline_ratio");
            s.as_object_mut().unwrap().remove("preempted_misses");
        }
        v
    };
    let a = strip(simulate(&["--seed", "3", "--scenario", "circle-yz"]));
    let b = strip(simulate(&["--seed", "3", "--scenario", "circle-yz"]));
    assert_eq!(a, b);
    let c = strip(simulate(&["--seed", "4", "--scenario", "circle-yz"]));
    assert_ne!(a, c, "another seed gives other noise");
}

#[test]
fn unknown_scenario_and_bad_scale_are_errors() {
    for args in [
        vec!["--scenario", "moonwalk"],
        vec!["--duration-scale", "0"],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_sinew"))
            .args(["simulate", "examples/paper.toml"])
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
    }
}

#[test]
fn out_writes_csv_and_plots() {
    let dir = std::env::temp_dir().join(format!("sinew-sim-{}", std::process::id()));
    let o = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args([
            "simulate",
            "examples/paper.toml",
            "--scenario",
            "vertical-plane",
            "--duration-scale",
            "0.2",
            "--out",
            dir.to_str().unwrap(),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("Table II") && text.contains("Table I"));
    let csv = std::fs::read_to_string(dir.join("vertical-plane.csv")).unwrap();
    assert!(csv.lines().count() > 40 && csv.starts_with("t,tip_x"));
    // `error_m` is the nominal model's tip (the last three columns) against
    // the filtered target, in every row.
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (e, m, tg) = (col("error_m"), col("model_tip_x"), col("target_x"));
    assert_eq!(m, header.len() - 3, "{header:?}");
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), header.len(), "{line}");
        let v = |i: usize| f[i].parse::<f64>().unwrap();
        let d = ((v(m) - v(tg)).powi(2)
            + (v(m + 1) - v(tg + 1)).powi(2)
            + (v(m + 2) - v(tg + 2)).powi(2))
        .sqrt();
        assert!((d - v(e)).abs() <= 1e-12, "{line}");
    }
    for f in ["vertical-plane-tracking.svg", "vertical-plane-target.svg"] {
        assert!(
            std::fs::read_to_string(dir.join(f))
                .unwrap()
                .starts_with("<svg"),
            "{f}"
        );
    }
}

/// Issue 13: with a mismatched plant, `error_cm` compares the tip and the
/// filtered target in one frame, the planner's (the nominal model's tip
/// against the target the camera gives through that model), and
/// `true_error_cm` the plant's tip against the true palm. It used to take
/// the plant's tip against the filtered target, two different frames: with
/// the tip camera and 10 % mismatch it read 4.5-4.8 cm while the tip was
/// 0.6 cm from the palm on average.
///
/// The eight-direction scenario holds the hand in front of the real
/// camera (the plant's pose): it used to place it in front of the nominal
/// model's, so with a 10 % shorter plant each direction started with the
/// palm 5 cm off the tip and the tip-camera run read 1.5 cm RMS against
/// the true palm.
#[test]
fn a_mismatched_plant_is_measured_in_one_frame() {
    let stat = |s: &serde_json::Value, k: &str, m: &str| s[k][m].as_f64().unwrap();
    // Plant segments and tendon radii 10 % longer, then shorter, than the
    // planner believes.
    for (mismatch, name) in [
        ("0.10", "eight-direction"),
        ("-0.10", "eight-direction"),
        ("0.10", "vertical-plane"),
    ] {
        let (dir, f) = paper_edited(
            "sinew-mismatch-",
            "mismatch.toml",
            "model_mismatch = 0.0 ",
            &format!("model_mismatch = {mismatch}"),
        );
        let v = simulate_file(
            f.to_str().unwrap(),
            &["--duration-scale", "0.25", "--scenario", name],
        );
        let s = &v["scenarios"][0];
        assert_eq!(s["name"], name);
        let (err, truth) = (stat(s, "error_cm", "max"), stat(s, "true_error_cm", "mean"));
        eprintln!(
            "{name}, mismatch {mismatch}: error_cm max {err:.3}, true_error_cm mean {truth:.3}"
        );
        assert_eq!(s["violations"], 0, "{name}");
        // The planner's own frame: tracking as without a mismatch.
        assert!(err < 0.5, "{name}: error vs the filtered target {err} cm");
        match name {
            // Eye in hand: the palm is measured from the tip, so the
            // plant's tip stays close to the true palm.
            "eight-direction" => assert!(truth < 1.0, "{name}: {truth} cm"),
            // A world camera: the nominal model puts the tip where the
            // plant does not; about the mismatch times the reach.
            "vertical-plane" => assert!(truth > 3.0 && truth < 8.0, "{name}: {truth} cm"),
            _ => unreachable!(),
        }
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// Issue 13, forecast uncertainty used by the planner: with
/// `terminal_sigma = 1` (`examples/fast.toml`) the terminal ball grows with
/// the forecast's σ at the window's end, so a fast hand's plans are
/// relaxed far less often than with a fixed 3 cm ball (0), within limits.
#[test]
fn the_terminal_ball_grows_with_the_forecast_uncertainty() {
    let fast = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/fast.toml"))
        .unwrap();
    assert!(fast.contains("terminal_sigma = 1.0\n"));
    let dir = std::env::temp_dir().join(format!("sinew-sigma-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut relaxed = Vec::new();
    for sigma in ["1.0", "0.0"] {
        let f = dir.join(format!("fast-{sigma}.toml"));
        std::fs::write(
            &f,
            fast.replace(
                "terminal_sigma = 1.0\n",
                &format!("terminal_sigma = {sigma}\n"),
            ),
        )
        .unwrap();
        let v = simulate_file(
            f.to_str().unwrap(),
            &["--duration-scale", "0.5", "--scenario", "circle-yz-fast"],
        );
        let s = &v["scenarios"][0];
        assert_eq!(s["violations"], 0, "terminal_sigma {sigma}");
        relaxed.push(s["relaxed_steps"].as_u64().unwrap());
    }
    eprintln!("relaxed plans with terminal_sigma 1 and 0: {relaxed:?}");
    assert!(relaxed[0] * 4 < relaxed[1], "{relaxed:?}");
    let _ = std::fs::remove_dir_all(dir);
}

/// `examples/paper.toml` with every `from` replaced by `to`, written as
/// `FILE` in a fresh temp folder `DIR<pid>`: (folder, file).
fn paper_edited(
    dir: &str,
    file: &str,
    from: &str,
    to: &str,
) -> (std::path::PathBuf, std::path::PathBuf) {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/paper.toml"))
        .unwrap()
        .replace(from, to);
    let dir = std::env::temp_dir().join(format!("{dir}{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(file);
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

/// Issue 13: every step's planning status is counted in the JSON and the
/// table (iteration-limit and failed steps used to be invisible).
#[test]
fn plan_statuses_are_counted() {
    // (`examples/paper.toml` runs one real-time iteration per step.)
    let (dir, path) = paper_edited(
        "sinew-statuses-",
        "rti.toml",
        "rti_iterations = 1 ",
        "rti_iterations = 1 ",
    );
    let run = |json: bool| {
        let mut args = vec![
            "simulate".to_string(),
            path.display().to_string(),
            "--scenario".into(),
            "circle-yz".into(),
            "--duration-scale".into(),
            "0.3".into(),
        ];
        if json {
            args.push("--json".into());
        }
        let o = Command::new(env!("CARGO_BIN_EXE_sinew"))
            .args(&args)
            .output()
            .expect("run sinew");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let v: serde_json::Value = serde_json::from_str(&run(true)).unwrap();
    let s = &v["scenarios"][0];
    let st = s["statuses"].as_object().unwrap();
    let total: u64 = st.values().map(|n| n.as_u64().unwrap()).sum();
    assert_eq!(total, s["steps"].as_u64().unwrap(), "{st:?}");
    // One SQP iteration per step does not converge every step.
    let capped = st["iteration-limit"].as_u64().unwrap();
    assert!(capped > 0, "{st:?}");
    // Relaxed: the `terminal-relaxed` plans and the capped ones whose
    // terminal slack is positive.
    let relaxed = s["relaxed_steps"].as_u64().unwrap();
    let tr = st["terminal-relaxed"].as_u64().unwrap();
    assert!(tr <= relaxed && relaxed <= tr + capped, "{relaxed} {st:?}");
    let table = run(false);
    assert!(table.contains("iter-cap"), "{table}");
    let row = table.lines().find(|l| l.starts_with("circle-yz")).unwrap();
    assert!(
        row.split_whitespace().any(|c| c == capped.to_string()),
        "{row}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The SQP run to its KKT tolerances each step (`rti_iterations = 0`, the
/// converged mode beside `examples/paper.toml`'s real-time iteration) tracks
/// within the same bounds, and its steps converge.
#[test]
fn the_converged_sqp_tracks_in_closed_loop_too() {
    let (dir, path) = paper_edited(
        "sinew-converged-",
        "converged.toml",
        "rti_iterations = 1 ",
        "rti_iterations = 0 ",
    );
    let v = simulate_file(
        &path.display().to_string(),
        &["--scenario", "circle-yz", "--duration-scale", "0.5"],
    );
    let s = &v["scenarios"][0];
    assert_eq!(s["violations"], 0);
    let max = s["error_cm"]["max"].as_f64().unwrap();
    assert!(max <= 0.5, "max error {max} cm against the filtered target");
    let st = s["statuses"].as_object().unwrap();
    let steps = s["steps"].as_u64().unwrap();
    let done = st["converged"].as_u64().unwrap() + st["terminal-relaxed"].as_u64().unwrap();
    assert!(done * 10 >= steps * 9, "{st:?} of {steps}");
    assert!(s["sqp_iterations"]["mean"].as_f64().unwrap() > 1.0, "{s:?}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14: a steady 0.3 s camera latency is not a lost hand. The hold rule
/// counted from a frame's capture time, so every other step held the target
/// (87–449 hold steps per scenario); it counts from the frame's arrival now.
#[test]
fn a_long_latency_does_not_hold_the_target() {
    let (dir, path) = paper_edited(
        "sinew-latency-",
        "latency.toml",
        "latency = 0.03 ",
        "latency = 0.3 ",
    );
    let v = simulate_file(
        &path.display().to_string(),
        &["--duration-scale", "0.3", "--scenario", "circle-xy"],
    );
    let s = &v["scenarios"][0];
    // (The only steps without a target are the first ones after the
    // warm-up, before the first frames, 0.3 s late, confirm the hand.)
    assert_eq!(s["hold_steps"], s["steps_without_target"], "{s}");
    assert!(s["hold_steps"].as_u64().unwrap() <= 3, "{s}");
    assert_eq!(s["violations"], 0);
    std::fs::remove_dir_all(&dir).ok();
}

/// Issues 13/14: no runaway. With the old estimator behaviour (a new track
/// followed from its first measurement, no speed limit: `confirm_after = 0`,
/// `max_speed = 1000`) seed 49 runs the eight-direction target off at a
/// direction change (27.6 cm from the true palm at this length: a track
/// started on a depth outlier takes a 0.6–5 m/s velocity from the next
/// measurements); seed 20 was the case (84.6 cm with the noise
/// streams of then). The tip now stays within a few cm of the true palm.
#[test]
fn the_runaway_seeds_stay_near_the_true_palm() {
    for seed in ["20", "49"] {
        let v = simulate(&["--scenario", "eight-direction", "--seed", seed]);
        let s = &v["scenarios"][0];
        let max = s["tracking_true_error_cm"]["max"].as_f64().unwrap();
        assert!(max <= 5.0, "seed {seed}: {max} cm from the true palm");
        assert_eq!(s["violations"], 0, "seed {seed}");
    }
}

/// Issue 13's richer scenarios (`examples/scenes.toml`): a waypoint path
/// with a speed profile, a CSV path, a tilted plane, occlusion bursts, a
/// second hand and a turning palm all run, count their events, and are
/// followed within the paper's bounds; the second hand does not steal the
/// target.
#[test]
fn richer_scenarios_run_count_their_events_and_are_followed() {
    let v = simulate_file("examples/scenes.toml", &["--seed", "3"]);
    let list = v["scenarios"].as_array().unwrap();
    let get = |name: &str| {
        list.iter()
            .find(|s| s["name"] == name)
            .unwrap_or_else(|| panic!("{name} missing"))
    };
    for s in list {
        let name = s["name"].as_str().unwrap();
        assert_eq!(s["violations"], 0, "{name}");
        // (After an occlusion burst the filtered target jumps to the hand
        // by what the forecast lagged, up to ~3 cm: the tip follows within
        // its rate limits. 0.69 cm at this seed.)
        let bound = if name == "occluded" { 2.0 } else { 0.5 };
        let err = s["error_cm"]["max"].as_f64().unwrap();
        assert!(err <= bound, "{name}: {err} cm vs the filtered target");
        let truth = s["tracking_true_error_cm"]["max"].as_f64().unwrap();
        assert!(truth <= 4.0, "{name}: {truth} cm vs the true palm");
    }
    // Bursts of 0.3 s and 1.2 s at 30 Hz: 45 frames without the hand; the
    // robot holds in the long one.
    let occ = get("occluded");
    assert_eq!(occ["occluded_frames"], 45, "{occ}");
    assert!(occ["dropped_frames"].as_u64().unwrap() >= 45, "{occ}");
    assert!(occ["hold_steps"].as_u64().unwrap() > 0, "{occ}");
    assert_eq!(get("waypoints")["occluded_frames"], 0);
    // The second hand is in view for most of its 3 s (90 frames), 10–20 cm
    // from the first: following it would put the tip that far off.
    let two = get("second-hand");
    assert!(two["second_hand_frames"].as_u64().unwrap() >= 80, "{two}");
    assert!(
        two["tracking_true_error_cm"]["max"].as_f64().unwrap() <= 3.0,
        "{two}"
    );
    assert_eq!(get("turning-palm")["out_of_view_frames"], 0);
}

/// A palm turned beyond the detection model's 75° is not detected: the
/// turning palm's frames at ±83° include edge-on ones, counted out of view
/// (the rotation is applied to the rendered hand).
#[test]
fn a_palm_turned_edge_on_is_out_of_view() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/scenes.toml"))
            .unwrap()
            .replace("amplitude = 0.87", "amplitude = 1.45");
    let dir = std::env::temp_dir().join(format!("sinew-turn{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("scenes.toml");
    std::fs::write(&path, text).unwrap();
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/examples/scenes-path.csv"),
        dir.join("scenes-path.csv"),
    )
    .unwrap();
    let v = simulate_file(path.to_str().unwrap(), &["--scenario", "turning-palm"]);
    let s = &v["scenarios"][0];
    let out = s["out_of_view_frames"].as_u64().unwrap();
    assert!(out > 20, "{s}");
    assert_eq!(s["violations"], 0);
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 13: `examples/paper.toml`'s filter learns the hand's spread along
/// the camera's line of sight (`motion_shape_time`): in circle-yz (a world
/// camera, the palm moving across its view at one depth) the error against
/// the true palm is clearly below the same file's without it, and the error
/// against the filtered target stays within the 0.5 cm of the paper
/// scenarios.
#[test]
fn learning_the_depth_spread_lowers_the_error_against_the_true_palm() {
    let (dir, off) = paper_edited(
        "sinew-shape-",
        "off.toml",
        "motion_shape_time = 1.5 ",
        "motion_shape_time = inf ",
    );
    let run = |path: &str| {
        let v = simulate_file(path, &["--scenario", "circle-yz", "--seed", "1"]);
        let s = v["scenarios"][0].clone();
        (
            s["tracking_true_error_cm"]["rms"].as_f64().unwrap(),
            s["error_cm"]["max"].as_f64().unwrap(),
            s["violations"].as_u64().unwrap(),
        )
    };
    let (rms_on, filt_on, viol_on) = run("examples/paper.toml");
    let (rms_off, _, _) = run(off.to_str().unwrap());
    assert!(
        rms_on < 0.8 * rms_off,
        "true-palm RMS {rms_on} cm with, {rms_off} cm without"
    );
    assert!(
        filt_on <= 0.5 && viol_on == 0,
        "{filt_on} cm, {viol_on} violations"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A tip camera that never sees the hand: the robot holds. (The visibility
/// term used to keep facing `target + stand-off` while the target was the
/// tip itself: the camera turned, the tip moved, the target with it, and
/// the robot wandered 37 cm with no hand in view.)
#[test]
fn a_tip_camera_without_a_hand_in_view_holds_still() {
    let (dir, path) = paper_edited(
        "sinew-blind-",
        "blind.toml",
        "camera = \"world\"\ncamera_position = [0.9, 0.0, 0.4]\ncamera_rpy = [-1.5707963267948966, 0.0, 1.5707963267948966]",
        "camera = \"tip\"\nstandoff = 0.3",
    );
    let v = simulate_file(
        path.to_str().unwrap(),
        &["--scenario", "circle-yz", "--seed", "1"],
    );
    let s = &v["scenarios"][0];
    let steps = s["steps"].as_u64().unwrap();
    assert!(
        s["steps_without_target"].as_u64().unwrap() > steps / 2,
        "the hand was followed: {s}"
    );
    let moved = s["hold_motion_cm"].as_f64().unwrap();
    assert!(moved < 0.1, "the tip moved {moved} cm while holding");
    assert_eq!(s["violations"].as_u64(), Some(0));
    std::fs::remove_dir_all(&dir).ok();
}
