//! A table of bad configuration files, each with the message it must produce.

use sinew_io::{Config, ConfigError};
use std::path::Path;

const SEGMENT: &str = "length = 0.2\nkappa_max = 7.5\ntendon_travel = 0.04\nmax_bending_rate = 1.5\ntendon_radius = 0.012\n";

fn file(segment: &str) -> String {
    format!("[robot]\nname = \"t\"\n\n[[robot.segments]]\n{segment}")
}

fn replace(key: &str, value: &str) -> String {
    let seg: String = SEGMENT
        .lines()
        .map(|l| {
            if l.starts_with(&format!("{key} =")) {
                format!("{key} = {value}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    file(&seg)
}

#[test]
fn valid_file_parses() {
    let c = Config::from_str(&file(SEGMENT), Path::new("ok.toml")).unwrap();
    assert_eq!(c.robot_name, "t");
    assert!(c.camera.is_none());
}

/// The robot file plus one `[[scenario]]` named "a" with `body` (its first
/// key on line 13).
fn sc(body: &str) -> String {
    format!("{}\n[[scenario]]\nname = \"a\"\n{body}", file(SEGMENT))
}

#[test]
fn bad_files_are_rejected_with_location_key_and_reason() {
    let camera = "\n[camera]\nmount = \"tip\"\nwidth = 640\nheight = 480\nfx = 500.0\nfy = 500.0\ncx = 320.0\ncy = 240.0\n";
    // (file text, expected line, fragments that must appear in the message)
    let cases: Vec<(String, usize, Vec<&str>)> = vec![
        (replace("length", "0.0"), 5, vec!["robot.segments[0].length", "> 0", "got 0"]),
        (replace("length", "-0.2"), 5, vec!["robot.segments[0].length", "> 0"]),
        (replace("length", "nan"), 5, vec!["robot.segments[0].length", "finite"]),
        // Found by the fuzzer (infinite curvature in `fk`); issue 14's bounds.
        (replace("length", "5e-324"), 5, vec!["robot.segments[0].length", "[1e-4, 1e2]"]),
        (replace("kappa_max", "1e300"), 6, vec!["kappa_max", "[0e0, 1e4]"]),
        (replace("kappa_max", "-1.0"), 6, vec!["kappa_max", "> 0"]),
        (replace("kappa_max", "inf"), 6, vec!["kappa_max", "finite"]),
        (replace("tendon_travel", "-0.01"), 7, vec!["tendon_travel", "> 0"]),
        (replace("max_bending_rate", "0.0"), 8, vec!["max_bending_rate"]),
        (replace("tendon_radius", "-0.01"), 9, vec!["tendon_radius", "radius must be"]),
        (file(&format!("{SEGMENT}tendon_count = 2\n")), 10, vec!["tendon_count", "at least 3 tendons"]),
        (file(&format!("{SEGMENT}tendon_count = -4\n")), 10, vec!["tendon_count", "between 3 and 64"]),
        (
            file("length = 0.2\nkappa_max = 7.5\ntendon_travel = 0.04\nmax_bending_rate = 1.5\ntendons = [{ angle = 0.0, radius = 0.01 }, { angle = 6.283185307179586, radius = 0.01 }, { angle = 2.0, radius = 0.01 }]\n"),
            9,
            vec!["tendons", "same angle"],
        ),
        (
            file("length = 0.2\nkappa_max = 7.5\ntendon_travel = 0.04\nmax_bending_rate = 1.5\ntendons = [{ angle = 0.0, radius = 0.01 }, { angle = 1.0, radius = 0.01 }]\n"),
            9,
            vec!["tendons", "at least 3"],
        ),
        (
            file("length = 0.2\nkappa_max = 7.5\ntendon_travel = 0.04\nmax_bending_rate = 1.5\ntendons = [{ angle = 0.0, radius = 0.01 }, { angle = 1.0, radius = 0.01 }, { angle = nan, radius = 0.01 }]\n"),
            9,
            vec!["tendons", "angle must be finite"],
        ),
        (file(&format!("{SEGMENT}tendons = [{{ angle = 0.0, radius = 0.01 }}]\n")), 10, vec!["not both"]),
        (file("length = 0.2\nkappa_max = 7.5\ntendon_travel = 0.04\nmax_bending_rate = 1.5\n"), 5, vec!["needs `tendons` or `tendon_radius`"]),
        (file(&format!("{SEGMENT}colour = \"red\"\n")), 10, vec!["unknown field", "colour"]),
        (file(&SEGMENT.replace("length = 0.2\n", "")), 4, vec!["missing field", "length"]),
        (file(&SEGMENT.replace("0.2", "\"long\"")), 5, vec!["invalid type"]),
        ("[robot]\nsegments = []\n".into(), 2, vec!["robot.segments", "at least one segment"]),
        ("[robot]\nconvention = \"twisty\"\nsegments = []\n".into(), 2, vec!["robot.convention", "unknown convention"]),
        (format!("[robot]\nbase_position = [0.0, 1.0]\n\n[[robot.segments]]\n{SEGMENT}"), 2, vec!["robot.base_position", "3 numbers"]),
        (format!("[robot]\nbase_rpy = [0.0, nan, 0.0]\n\n[[robot.segments]]\n{SEGMENT}"), 2, vec!["robot.base_rpy", "finite"]),
        ("[robot\n".into(), 1, vec!["unclosed table"]),
        (format!("{}{}", file(SEGMENT), camera.replace("fx = 500.0", "fx = 0.0")), 15, vec!["camera.fx", "> 0"]),
        (format!("{}{}", file(SEGMENT), camera.replace("width = 640", "width = -640")), 13, vec!["camera.width", "positive pixel count"]),
        (format!("{}{}", file(SEGMENT), camera.replace("\"tip\"", "\"shoulder\"")), 12, vec!["camera.mount", "unknown mount"]),
        (format!("{}{}distortion = [0.1]\n", file(SEGMENT), camera), 19, vec!["camera.distortion", "k1, k2, p1, p2"]),
        ("[planner]\nx = 1\n".into(), 1, vec!["unknown field", "planner"]),
        (format!("{}\n[vision]\nnominal_hand_width = 0.0\n", file(SEGMENT)), 12, vec!["vision.nominal_hand_width", "> 0"]),
        (format!("{}\n[vision]\npixel_noise = -1.0\n", file(SEGMENT)), 12, vec!["vision.pixel_noise"]),
        (format!("{}\n[estimator]\ngate_probability = 1.5\n", file(SEGMENT)), 12, vec!["estimator.gate_probability", "(0, 1)"]),
        (format!("{}\n[estimator]\naccel_noise = nan\n", file(SEGMENT)), 12, vec!["estimator.accel_noise", "finite"]),
        (format!("{}\n[estimator]\nmax_consecutive_rejections = 0\n", file(SEGMENT)), 12, vec!["estimator.max_consecutive_rejections"]),
        (format!("{}\n[estimator]\nvelocity_time_constant = 0.0\n", file(SEGMENT)), 12, vec!["estimator.velocity_time_constant", "> 0"]),
        (format!("{}\n[estimator]\nvelocity_time_constant = 2e6\n", file(SEGMENT)), 12, vec!["estimator.velocity_time_constant", "at most"]),
        (format!("{}\n[estimator]\nvelocity_time_constant = -inf\n", file(SEGMENT)), 12, vec!["estimator.velocity_time_constant", "inf: constant velocity"]),
        (format!("{}\n[estimator]\nmotion_shape_time = 0.0\n", file(SEGMENT)), 12, vec!["estimator.motion_shape_time", "inf: isotropic process noise"]),
        (format!("{}\n[estimator]\nmotion_shape_floor = 1.5\n", file(SEGMENT)), 12, vec!["estimator.motion_shape_floor", "(0, 1]"]),
        (format!("{}\n[estimator]\nmotion_shape_floor = 0.0\n", file(SEGMENT)), 12, vec!["estimator.motion_shape_floor", "> 0"]),
        (format!("{}\n[estimator]\nmotion_shape_scale = -0.02\n", file(SEGMENT)), 12, vec!["estimator.motion_shape_scale"]),
        (format!("{}\n[estimator]\nwhatever = 1.0\n", file(SEGMENT)), 12, vec!["unknown field", "whatever"]),
        // (Errors in a table name the key's line.)
        (format!("{}\n[simulation]\ndrop_probability = 1.5\n", file(SEGMENT)), 12, vec!["simulation.drop_probability", "probability in [0, 1]"]),
        (format!("{}\n[simulation]\nhorizon = 0\n", file(SEGMENT)), 12, vec!["simulation.horizon", "1 to 500"]),
        (format!("{}\n[simulation]\nmax_iter = 0\n", file(SEGMENT)), 12, vec!["simulation.max_iter", "1 to 10000"]),
        (format!("{}\n[simulation]\nmax_iter = 20000\n", file(SEGMENT)), 12, vec!["simulation.max_iter", "got 20000"]),
        (format!("{}\n[simulation]\nrti_iterations = 20000\n", file(SEGMENT)), 12, vec!["simulation.rti_iterations", "to 10000, got 20000"]),
        (format!("{}\n[simulation]\nterminal_sigma = -1.0\n", file(SEGMENT)), 12, vec!["simulation.terminal_sigma", "≥ 0"]),
        (format!("{}\n[simulation]\nterminal_sigma = nan\n", file(SEGMENT)), 12, vec!["simulation.terminal_sigma"]),
        (format!("{}\n[simulation]\nhessian = \"newton\"\n", file(SEGMENT)), 12, vec!["simulation.hessian", "\"exact\" or \"gauss-newton\""]),
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"spiral\"\nduration = 1.0\n", file(SEGMENT)), 13, vec!["scenario[0].kind", "unknown kind"]),
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"circle\"\nduration = -1.0\n", file(SEGMENT)), 14, vec!["scenario[0].duration", "(0, 1e6] s"]),
        // Issue 14: bounds that keep memory and time bounded (`check` and
        // `simulate` share this validation).
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"circle\"\nduration = 1e300\n", file(SEGMENT)), 14, vec!["scenario[0].duration", "(0, 1e6] s", "1e300"]),
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"circle\"\nduration = 1e9\n", file(SEGMENT)), 14, vec!["scenario[0].duration", "(0, 1e6] s"]),
        (format!("{}\n[simulation]\ncontrol_rate = 1e300\n", file(SEGMENT)), 12, vec!["simulation.control_rate", "[0.1, 1000] Hz"]),
        (format!("{}\n[simulation]\ncontrol_rate = 1e8\n", file(SEGMENT)), 12, vec!["simulation.control_rate", "[0.1, 1000] Hz"]),
        (format!("{}\n[simulation]\ncontrol_rate = 1e-9\n", file(SEGMENT)), 12, vec!["simulation.control_rate"]),
        (format!("{}\n[simulation]\ncontrol_rate = 1000.0\n\n[[scenario]]\nname = \"a\"\nkind = \"depth\"\ndirections = 64\nduration = 1e6\n", file(SEGMENT)), 18, vec!["scenario[0].duration", "control steps", "1e8"]),
        (format!("{}\n[simulation]\nlatency = 1e6\n", file(SEGMENT)), 12, vec!["simulation.latency", "[0, 10] s"]),
        (format!("{}\n[simulation]\ndeadline_ms = 1e30\n", file(SEGMENT)), 12, vec!["simulation.deadline_ms", "(0, 60000] ms"]),
        // Issue 13: a key the scenario's kind does not use is an error, not ignored.
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"figure8\"\nradius = 0.1\nduration = 1.0\n", file(SEGMENT)), 14, vec!["scenario[0].radius", "does not apply to a \"figure8\""]),
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"depth\"\nspeed = 0.3\nduration = 1.0\n", file(SEGMENT)), 14, vec!["scenario[0].speed", "does not apply to a \"depth\""]),
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"depth\"\nradius = 0.1\nduration = 1.0\n", file(SEGMENT)), 14, vec!["scenario[0].radius"]),
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"circle\"\nsize = 0.1\nduration = 1.0\n", file(SEGMENT)), 14, vec!["scenario[0].size", "only to figure8"]),
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"circle\"\nbend = 0.3\nduration = 1.0\n", file(SEGMENT)), 14, vec!["scenario[0].bend", "only to depth"]),
        (format!("{}\n[[scenario]]\nname = \"a\"\nkind = \"circle\"\ncamera = \"tip\"\ncamera_rpy = [0.0, 0.0, 0.0]\nduration = 1.0\n", file(SEGMENT)), 15, vec!["scenario[0].camera_rpy", "tip camera"]),
        (format!("{}{}\n[[scenario]]\nname = \"a\"\nkind = \"circle\"\ncamera = \"tip\"\nduration = 1.0\n", file(SEGMENT), camera.replace("\"tip\"", "\"world\"")), 23, vec!["scenario[0].camera", "world-mounted"]),
        // Issue 13: richer scenarios (waypoint paths, any plane, occlusions,
        // a second hand, a turning palm).
        (sc("kind = \"path\"\nduration = 1.0\n"), 13, vec!["scenario[0].kind", "needs `waypoints`"]),
        (sc("kind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4], [0.3, 0.0, 0.4]]\nduration = 1.0\n"), 14, vec!["scenario[0].waypoints", "`times`"]),
        (sc("kind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4], [0.3, 0.0, 0.4]]\ntimes = [0.0]\nduration = 1.0\n"), 15, vec!["scenario[0].times", "one time per waypoint"]),
        (sc("kind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4], [0.3, 0.0, 0.4]]\ntimes = [0.0, 1.0]\nspeed = 0.1\nduration = 1.0\n"), 16, vec!["scenario[0].speed", "not both"]),
        (sc("kind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4], [0.3, 0.0]]\nspeed = 0.1\nduration = 1.0\n"), 14, vec!["scenario[0].waypoints", "waypoint 1 needs 3 finite numbers"]),
        (sc("kind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4], [0.3, 0.0, 0.4]]\ntimes = [0.0, 0.0]\nduration = 1.0\n"), 15, vec!["scenario[0].times", "increase by at least"]),
        (sc("kind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4], [0.3, 0.0, 0.4]]\ntimes = [0.0, 1.0]\nrepeat = true\nduration = 1.0\n"), 15, vec!["scenario[0].times", "closed"]),
        (sc("kind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4], [0.3, 0.0, 0.4]]\nspeed = 0.0\nduration = 1.0\n"), 15, vec!["scenario[0].speed", "[1e-6, 1e3] m/s", "got 0.0"]),
        (sc("kind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4]]\ncsv = \"p.csv\"\nduration = 1.0\n"), 15, vec!["scenario[0].csv", "not both"]),
        (sc("kind = \"path\"\ncsv = \"p.csv\"\nspeed = 0.2\nduration = 1.0\n"), 15, vec!["scenario[0].speed", "the csv gives the times"]),
        (sc("kind = \"path\"\nradius = 0.1\nduration = 1.0\n"), 14, vec!["scenario[0].radius", "does not apply to a \"path\""]),
        // A key after a multi-line array is still found (its rows start with `[`).
        (sc("kind = \"path\"\nwaypoints = [\n  [0.2, 0.0, 0.4],\n  [0.3, 0.0, 0.4],\n]\ntimes = [0.0, 1e-9]\nduration = 1.0\n"), 18, vec!["scenario[0].times", "increase by at least"]),
        (sc("kind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4], [0.3, 0.0, 0.4]]\nspeed = 1e-300\nduration = 1.0\n"), 15, vec!["scenario[0].speed", "[1e-6, 1e3] m/s"]),
        (sc("kind = \"circle\"\nrotation = { axis = [0.0, 0.0, 1.0], amplitude = 0.5, period = 1e-300 }\nduration = 1.0\n"), 14, vec!["scenario[0].rotation", "period"]),
        (sc("kind = \"circle\"\nrepeat = true\nduration = 1.0\n"), 14, vec!["scenario[0].repeat", "only to path"]),
        (sc("kind = \"path\"\nplane = \"xy\"\nduration = 1.0\n"), 14, vec!["scenario[0].plane", "does not apply"]),
        (sc("kind = \"circle\"\nplane_axes = [[0.0, 1.0, 0.0], [0.0, 2.0, 0.0]]\nduration = 1.0\n"), 14, vec!["scenario[0].plane_axes", "parallel"]),
        (sc("kind = \"circle\"\nplane_axes = [[0.0, 1.0, 0.0]]\nduration = 1.0\n"), 14, vec!["scenario[0].plane_axes", "two directions"]),
        (sc("kind = \"circle\"\nplane_axes = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]\nduration = 1.0\n"), 14, vec!["scenario[0].plane_axes", "not be zero"]),
        (sc("kind = \"circle\"\nplane = \"xy\"\nplane_axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]\nduration = 1.0\n"), 15, vec!["scenario[0].plane_axes", "not both"]),
        (sc("kind = \"circle\"\nocclusions = [[1.0, 0.5], [2.0]]\nduration = 1.0\n"), 14, vec!["scenario[0].occlusions", "burst 1"]),
        (sc("kind = \"circle\"\nocclusions = [[-1.0, 0.5]]\nduration = 1.0\n"), 14, vec!["scenario[0].occlusions", "burst 0"]),
        (sc("kind = \"circle\"\nocclusions = [[1.0, 0.0]]\nduration = 1.0\n"), 14, vec!["scenario[0].occlusions", "length in (0, 1e6]"]),
        (sc("kind = \"circle\"\nsecond_hand = { start = 1.0, length = 2.0, position = [0.3, 0.1, 0.4], hand = \"middle\" }\nduration = 1.0\n"), 14, vec!["scenario[0].second_hand", "\"right\" or \"left\""]),
        (sc("kind = \"circle\"\nsecond_hand = { start = 1.0, length = -2.0, position = [0.3, 0.1, 0.4] }\nduration = 1.0\n"), 14, vec!["scenario[0].second_hand", "length"]),
        (sc("kind = \"circle\"\nsecond_hand = { start = 1.0, length = 2.0, position = [0.3, 0.1] }\nduration = 1.0\n"), 14, vec!["scenario[0].second_hand", "position needs 3"]),
        (sc("kind = \"circle\"\nsecond_hand = { start = 1.0, length = 2.0, position = [0.3, 0.1, 0.4], size = 2 }\nduration = 1.0\n"), 14, vec!["unknown field `size`"]),
        (sc("kind = \"circle\"\nrotation = { axis = [0.0, 0.0, 1.0], amplitude = 4.0, period = 2.0 }\nduration = 1.0\n"), 14, vec!["scenario[0].rotation", "[0, π]"]),
        (sc("kind = \"circle\"\nrotation = { axis = [0.0, 0.0, 0.0], amplitude = 0.5, period = 2.0 }\nduration = 1.0\n"), 14, vec!["scenario[0].rotation", "axis"]),
        (sc("kind = \"circle\"\nrotation = { axis = [0.0, 0.0, 1.0], amplitude = 0.5, period = 0.0 }\nduration = 1.0\n"), 14, vec!["scenario[0].rotation", "period"]),
    ];
    for (i, (text, line, fragments)) in cases.iter().enumerate() {
        let err = Config::from_str(text, Path::new("bad.toml"))
            .expect_err(&format!("case {i} should fail:\n{text}"));
        let msg = err.to_string();
        let got_line = match &err {
            ConfigError::Syntax { line, .. } | ConfigError::Invalid { line, .. } => *line,
            ConfigError::Io { .. } => 0,
        };
        assert!(msg.starts_with("bad.toml:"), "case {i}: {msg}");
        assert_eq!(got_line, *line, "case {i}: wrong line in {msg}\n{text}");
        for f in fragments {
            assert!(msg.contains(f), "case {i}: {msg:?} lacks {f:?}");
        }
    }
}

#[test]
fn missing_file_is_an_io_error() {
    let err = Config::load(Path::new("/nonexistent/robot.toml")).unwrap_err();
    assert!(matches!(err, ConfigError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/robot.toml"));
}

#[test]
fn the_paper_example_is_valid() {
    let c = Config::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/paper.toml"
    )))
    .unwrap();
    assert!(c.camera.is_some());
    assert_eq!(sinew_core::KinematicModel::dof(&c.robot), 6);
    // The target filter's motion model: an Ornstein–Uhlenbeck velocity.
    assert_eq!(c.estimator.accel_noise, 0.06);
    assert_eq!(c.estimator.velocity_time_constant, 1.0);
    // It learns the hand's spread along the line of sight.
    assert_eq!(c.estimator.motion_shape_time, 1.5);
    assert_eq!(c.estimator.motion_shape_floor, 0.02);
    assert_eq!(c.estimator.motion_shape_scale, 0.02);
    // Absent, the constant-velocity model.
    let plain = Config::from_str(
        &format!("{}\n[estimator]\naccel_noise = 0.1\n", file(SEGMENT)),
        Path::new("plain.toml"),
    )
    .unwrap();
    assert!(plain.estimator.velocity_time_constant.is_infinite());
    assert!(plain.estimator.motion_shape_time.is_infinite());
    let inf = Config::from_str(
        &format!(
            "{}\n[estimator]\nvelocity_time_constant = inf\n",
            file(SEGMENT)
        ),
        Path::new("inf.toml"),
    )
    .unwrap();
    assert_eq!(inf.estimator.velocity_time_constant, f64::INFINITY);
}

#[test]
fn the_paper_preset_matches_the_paper_example() {
    let c = Config::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/paper.toml"
    )))
    .unwrap();
    let preset = sinew_models::TendonPccRobot::paper();
    let from_file: Vec<_> = c.robot.pcc().segment_specs().cloned().collect();
    let from_code: Vec<_> = preset.segment_specs().cloned().collect();
    assert_eq!(from_file, from_code);
    assert_eq!(c.robot.pcc().convention(), preset.convention());
    assert_eq!(c.robot.pcc().base(), preset.base());
}

/// Issue 13: a scenario without a `camera` key uses the configured mount; a
/// world-mounted `[camera]` used to be replaced by the tip camera.
#[test]
fn a_scenario_without_camera_uses_the_configured_mount() {
    use sinew_io::scenario::ScenarioCamera;
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/paper.toml"
    ))
    .unwrap();
    let world = text
        .replace("mount = \"tip\"", "mount = \"world\"")
        .replace("position = [0.0, 0.0, 0.01]", "position = [0.9, 0.0, 0.4]")
        .replace("camera = \"tip\"\n", "");
    let c = Config::from_str(&world, Path::new("world.toml")).unwrap();
    let eight = c
        .scenarios
        .iter()
        .find(|s| s.name == "eight-direction")
        .unwrap();
    match eight.camera {
        ScenarioCamera::World(pose) => {
            assert!(
                (pose.translation.vector - nalgebra::Vector3::new(0.9, 0.0, 0.4)).norm() < 1e-12
            )
        }
        ScenarioCamera::Tip => panic!("the world-mounted [camera] was replaced by a tip camera"),
    }
    // With the tip mount it stays the tip camera.
    let c = Config::from_str(
        &text.replace("camera = \"tip\"\n", ""),
        Path::new("tip.toml"),
    )
    .unwrap();
    let eight = c
        .scenarios
        .iter()
        .find(|s| s.name == "eight-direction")
        .unwrap();
    assert_eq!(eight.camera, ScenarioCamera::Tip);
}

#[test]
fn richer_scenarios_parse_to_what_they_say() {
    use sinew_io::scenario::{Motion, Plane};
    let text = format!(
        "{}\n[[scenario]]\nname = \"p\"\nkind = \"path\"\nwaypoints = [[0.2, 0.0, 0.4], [0.2, 0.1, 0.4], [0.2, 0.1, 0.5]]\nspeed = 0.1\nrepeat = true\nduration = 5.0\nocclusions = [[1.0, 0.5], [3.0, 0.25]]\nsecond_hand = {{ start = 2.0, length = 1.5, position = [0.3, -0.1, 0.4], velocity = [0.0, 0.05, 0.0], hand = \"left\" }}\nrotation = {{ axis = [0.0, 0.0, 2.0], amplitude = 0.6, period = 3.0 }}\n\n[[scenario]]\nname = \"c\"\nkind = \"circle\"\nplane_axes = [[0.0, 1.0, 1.0], [0.0, 0.0, 1.0]]\nduration = 1.0\n",
        file(SEGMENT)
    );
    let c = Config::from_str(&text, Path::new("ok.toml")).unwrap();
    let p = &c.scenarios[0];
    let Motion::Path(w) = &p.motion else {
        panic!("{:?}", p.motion)
    };
    // Closed back to the first waypoint: chords 0.1, 0.1 and √2·0.1 at 0.1 m/s.
    assert_eq!(w.points().len(), 4);
    assert!(w.repeats());
    assert!((w.end_time() - (2.0 + 2f64.sqrt())).abs() < 1e-12);
    assert_eq!(p.occlusions, vec![(1.0, 0.5), (3.0, 0.25)]);
    let h = p.second_hand.unwrap();
    assert_eq!((h.start, h.length, h.right), (2.0, 1.5, false));
    assert_eq!(h.velocity, nalgebra::Vector3::new(0.0, 0.05, 0.0));
    let r = p.rotation.unwrap();
    assert_eq!(
        (r.axis.into_inner(), r.amplitude, r.period),
        (nalgebra::Vector3::z(), 0.6, 3.0)
    );
    let Motion::Circle {
        plane: Plane::Axes(u, v),
        ..
    } = c.scenarios[1].motion
    else {
        panic!("{:?}", c.scenarios[1].motion)
    };
    assert!((u.norm() - 1.0).abs() < 1e-15 && (v.norm() - 1.0).abs() < 1e-15);
    assert!(u.dot(&v).abs() < 1e-15);
    assert!((u - nalgebra::Vector3::new(0.0, 1.0, 1.0) / 2f64.sqrt()).norm() < 1e-15);
}

#[test]
fn a_path_csv_is_read_beside_the_config_and_its_errors_name_the_csv() {
    let dir = std::env::temp_dir().join(format!("sinew-path-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("p.csv"),
        "t,x,y,z\n0,0.2,0,0.4\n1,0.2,0.1,0.4\n2.5,0.25,0.1,0.45\n",
    )
    .unwrap();
    std::fs::write(dir.join("bad.csv"), "0,0.2,0,0.4\n1,0.2,x,0.4\n").unwrap();
    let cfg = |csv: &str| {
        format!(
            "{}\n[[scenario]]\nname = \"p\"\nkind = \"path\"\ncsv = \"{csv}\"\nduration = 3.0\n",
            file(SEGMENT)
        )
    };
    let toml = dir.join("robot.toml");
    std::fs::write(&toml, cfg("p.csv")).unwrap();
    let c = Config::load(&toml).unwrap();
    let sinew_io::scenario::Motion::Path(w) = &c.scenarios[0].motion else {
        panic!()
    };
    assert_eq!(w.times(), &[0.0, 1.0, 2.5]);
    assert_eq!(w.points()[2], nalgebra::Vector3::new(0.25, 0.1, 0.45));
    std::fs::write(&toml, cfg("bad.csv")).unwrap();
    let e = Config::load(&toml).unwrap_err().to_string();
    assert!(e.contains("bad.csv:2:1: `y`: not a finite number"), "{e}");
    std::fs::write(&toml, cfg("missing.csv")).unwrap();
    let e = Config::load(&toml).unwrap_err();
    assert!(
        matches!(e, ConfigError::Io { .. }) && e.to_string().contains("missing.csv"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
