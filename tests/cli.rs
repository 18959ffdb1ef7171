//! End-to-end tests through the `sinew` binary.

use std::path::PathBuf;
use std::process::{Command, Output};

fn sinew(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run sinew")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sinew-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn check_accepts_the_paper_robot() {
    let o = sinew(&["check", "examples/paper.toml"]);
    assert!(o.status.success(), "{o:?}");
    assert!(stdout(&o).contains("3 segments"));
}

#[test]
fn check_describes_every_scenario_and_its_events() {
    let o = sinew(&["check", "examples/scenes.toml"]);
    assert!(o.status.success(), "{o:?}");
    let out = stdout(&o);
    for line in [
        "scenario \"waypoints\": path of 5 waypoints over 4.00 s (repeating), peak speed 0.273 m/s",
        "scenario \"csv-path\": path of 25 waypoints over 6.00 s",
        "scenario \"tilted-circle\": circle r = 0.080 m in the plane spanned by [0.000, 1.000, 0.000] and [0.500, 0.000, 0.866]",
        "2 occlusion bursts (1.50 s of each run hidden)",
        "a second right hand from 2.00 s to 5.00 s",
        "the palm turning ±49.8° every 2.00 s",
    ] {
        assert!(out.contains(line), "{line:?} missing from\n{out}");
    }
}

#[test]
fn check_rejects_a_bad_file_with_its_location() {
    let dir = tmp("bad");
    let f = dir.join("bad.toml");
    std::fs::write(&f, "[robot]\n[[robot.segments]]\nlength = -0.2\nkappa_max = 7.5\ntendon_travel = 0.04\nmax_bending_rate = 1.5\ntendon_radius = 0.012\n").unwrap();
    let o = sinew(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.toml:3:10") && err.contains("robot.segments[0].length"),
        "{err}"
    );
}

/// A rest pose the robot cannot reach (bent past segment 1's 1.5 rad):
/// `check` (and `run`) name its line; the supervisor would have eased
/// towards it until the stop timed out.
#[test]
fn check_rejects_a_rest_pose_outside_the_limits() {
    let dir = tmp("rest");
    let f = dir.join("rest.toml");
    let text = std::fs::read_to_string("examples/live-sim.toml")
        .unwrap()
        .replace(
            "[hardware.safety]\n",
            "[hardware.safety]\nrest = [2.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n",
        );
    let line = text.lines().position(|l| l.starts_with("rest =")).unwrap() + 1;
    std::fs::write(&f, text).unwrap();
    let o = sinew(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("rest.toml:{line}:")) && err.contains("hardware.safety.rest"),
        "{err}"
    );
}

fn fk_json(q: &str) -> serde_json::Value {
    let o = sinew(&["fk", "examples/paper.toml", "--q", q, "--json"]);
    assert!(o.status.success(), "{o:?}");
    serde_json::from_str(&stdout(&o)).unwrap()
}

#[test]
fn fk_straight_is_0_0_06() {
    let v = fk_json("0,0,0,0,0,0");
    let p: Vec<f64> = v["tip_position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        (p[0]).abs() < 1e-15 && p[1].abs() < 1e-15 && (p[2] - 0.6).abs() < 1e-12,
        "{p:?}"
    );
    assert_eq!(v["tip_pose"].as_array().unwrap().len(), 4);
    assert_eq!(v["tendon_lengths"][2].as_array().unwrap().len(), 4);
}

#[test]
fn fk_single_bend_matches_the_arc_formula() {
    // Only the first segment bends, by φ = 1 rad in the plane β = π/2 (+y).
    let v = fk_json("0,1,0,0,0,0");
    let (l, phi) = (0.2_f64, 1.0_f64);
    let rho = l / phi;
    // Tip of segment 1 and its tangent; segments 2, 3 continue straight.
    let p1 = [0.0, rho * (1.0 - phi.cos()), rho * phi.sin()];
    let t = [0.0, phi.sin(), phi.cos()];
    let expected = [p1[0] + 0.4 * t[0], p1[1] + 0.4 * t[1], p1[2] + 0.4 * t[2]];
    for i in 0..3 {
        assert!((v["tip_position"][i].as_f64().unwrap() - expected[i]).abs() < 1e-12);
    }
    let seg = &v["segments"][0];
    assert!((seg["curvature"].as_f64().unwrap() - 5.0).abs() < 1e-12);
    assert!((seg["bending_plane"].as_f64().unwrap() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    // Tendon at π/4 (radius 12 mm): Δl = −r·θy·sin(π/4).
    let l1 = v["tendon_lengths"][0][0].as_f64().unwrap();
    assert!((l1 - (0.2 - 0.012 * std::f64::consts::FRAC_1_SQRT_2)).abs() < 1e-12);
}

#[test]
fn fk_rejects_a_wrong_q() {
    for q in ["1,2", "a,0,0,0,0,0", "nan,0,0,0,0,0"] {
        let o = sinew(&["fk", "examples/paper.toml", "--q", q]);
        assert_eq!(o.status.code(), Some(2), "{q}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("--q"));
    }
}

#[test]
fn fk_table_is_readable() {
    let o = sinew(&["fk", "examples/paper.toml", "--q", "0.1,-0.2,0,0,0.3,0"]);
    assert!(o.status.success());
    assert!(stdout(&o).contains("tip position [m]"));
}

#[test]
fn workspace_writes_csv_and_svg() {
    let dir = tmp("ws");
    let o = sinew(&[
        "workspace",
        "examples/paper.toml",
        "--samples",
        "300",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{o:?}");
    let csv = std::fs::read_to_string(dir.join("workspace.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 300);
    // Every tip lies within the backbone length of the base.
    assert!(rows
        .iter()
        .all(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt() <= 0.6 + 1e-12));
    let svg = std::fs::read_to_string(dir.join("workspace.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.matches("<circle").count() >= 4 * 300);
}

fn plan_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec![
        "plan",
        "examples/paper.toml",
        "examples/window.json",
        "--json",
    ];
    all.extend_from_slice(args);
    let o = sinew(&all);
    assert!(o.status.success(), "{o:?}");
    serde_json::from_str(&stdout(&o)).unwrap()
}

#[test]
fn plan_example_window_converges_with_each_backend() {
    let mut objectives = Vec::new();
    for solver in ["clarabel", "banded"] {
        let v = plan_json(&["--solver", solver]);
        assert_eq!(v["status"], "converged", "{solver}: {v}");
        assert_eq!(v["q"].as_array().unwrap().len(), 21);
        assert_eq!(v["q"][0].as_array().unwrap().len(), 6);
        let terms = &v["objective_terms"];
        let sum = terms["smooth"].as_f64().unwrap()
            + terms["align"].as_f64().unwrap()
            + terms["cont"].as_f64().unwrap();
        let obj = v["objective"].as_f64().unwrap();
        assert!((sum - obj).abs() <= 1e-12 * obj.abs().max(1.0));
        assert!(v["terminal_error"].as_f64().unwrap() <= 0.005 + 1e-9);
        for k in ["curvature", "travel", "rate"] {
            assert!(
                v["max_violation"][k].as_f64().unwrap() <= 1e-6,
                "{solver}: {k}"
            );
        }
        assert!(v["solve_time_us"].as_f64().unwrap() > 0.0);
        objectives.push(obj);
    }
    assert!((objectives[0] - objectives[1]).abs() <= 1e-6 * objectives[0]);
}

#[test]
fn plan_objective_is_reproducible_from_the_readme_definition() {
    // Recompute J from the returned nodes with the README's formula and an
    // independent forward kinematics (the README's closed form).
    let v = plan_json(&[]);
    let w: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/window.json"))
            .unwrap(),
    )
    .unwrap();
    let q: Vec<Vec<f64>> = v["q"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| {
            n.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect();
    let f = |a: &serde_json::Value| a.as_f64().unwrap();
    let dt = f(&w["dt"]);
    let qprev: Vec<f64> = w["q_prev"].as_array().unwrap().iter().map(f).collect();
    let (wa, wp, wv, l1, l2) = (
        f(&w["weights"]["accel"]),
        f(&w["weights"]["align"]),
        f(&w["weights"]["vel"]),
        f(&w["weights"]["lambda_align"]),
        f(&w["weights"]["lambda_vel"]),
    );
    let tip = |q: &[f64]| -> [f64; 3] {
        // T = Rz(β)·[Ry(φ), p]·Rz(−β) per segment, composed from the base.
        let mut r = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut p = [0.0; 3];
        for s in 0..3 {
            let (tx, ty, l) = (q[2 * s], q[2 * s + 1], 0.2_f64);
            let phi = tx.hypot(ty);
            let (rs, ps) = if phi == 0.0 {
                (
                    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                    [0.0, 0.0, l],
                )
            } else {
                let (cb, sb, cp, sp) = (tx / phi, ty / phi, phi.cos(), phi.sin());
                (
                    [
                        [cb * cb * cp + sb * sb, cb * sb * (cp - 1.0), cb * sp],
                        [cb * sb * (cp - 1.0), sb * sb * cp + cb * cb, sb * sp],
                        [-cb * sp, -sb * sp, cp],
                    ],
                    [
                        l * cb * (1.0 - cp) / phi,
                        l * sb * (1.0 - cp) / phi,
                        l * sp / phi,
                    ],
                )
            };
            for i in 0..3 {
                p[i] += (0..3).map(|k| r[i][k] * ps[k]).sum::<f64>();
            }
            let mut nr = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    nr[i][j] = (0..3).map(|k| r[i][k] * rs[k][j]).sum();
                }
            }
            r = nr;
        }
        p
    };
    let t = q.len() - 1;
    let node = |i: isize| {
        if i < 0 {
            qprev.clone()
        } else {
            q[i as usize].clone()
        }
    };
    let (mut smooth, mut align, mut cont) = (0.0, 0.0, 0.0);
    for i in 0..t as isize {
        for c in 0..6 {
            let acc = (node(i + 1)[c] - 2.0 * node(i)[c] + node(i - 1)[c]) / (dt * dt);
            smooth += wa * acc * acc;
            let d = node(i + 1)[c] - node(i)[c];
            cont += l2 * wv * d * d;
        }
    }
    for i in 0..=t {
        let p = tip(&q[i]);
        for d in 0..3 {
            let e = p[d] - f(&w["targets"][i][d]);
            align += l1 * wp * e * e;
        }
    }
    let j = smooth + align + cont;
    let reported = v["objective"].as_f64().unwrap();
    assert!(
        (j - reported).abs() <= 1e-9 * reported.abs().max(1e-12),
        "independent {j} vs reported {reported}"
    );
}

#[test]
fn plan_rejects_bad_window_files_naming_the_field() {
    let dir = tmp("windows");
    let good: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/window.json"))
            .unwrap(),
    )
    .unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = good.clone();
        f(&mut v);
        v.to_string()
    };
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "short_q",
            edit(&|v| v["q_current"] = serde_json::json!([0.1, 0.2])),
            "`q_current`: needs 6 values",
        ),
        (
            "dt_zero",
            edit(&|v| v["dt"] = serde_json::json!(0.0)),
            "`dt`: must be a finite number > 0",
        ),
        (
            "dt_negative",
            edit(&|v| v["dt"] = serde_json::json!(-0.05)),
            "`dt`",
        ),
        (
            "horizon_zero",
            edit(&|v| v["targets"] = serde_json::json!([[0.3, 0.0, 0.4]])),
            "`targets`: needs T_w + 1 ≥ 2 points",
        ),
        (
            "accel_len",
            edit(&|v| v["weights"]["accel"] = serde_json::json!([1.0, 2.0])),
            "`weights.accel`: needs 6 values",
        ),
        (
            "neg_weight",
            edit(&|v| v["weights"]["lambda_vel"] = serde_json::json!(-1.0)),
            "`weights.lambda_vel[0]`: must be ≥ 0",
        ),
        (
            "eps_neg",
            edit(&|v| v["terminal_tolerance"] = serde_json::json!(-0.1)),
            "`terminal_tolerance`",
        ),
        (
            "nan_null",
            edit(&|v| v["q_prev"][3] = serde_json::Value::Null),
            "invalid type: null",
        ),
        (
            "unknown",
            edit(&|v| v["colour"] = serde_json::json!("red")),
            "unknown field `colour`",
        ),
        (
            "bad_backend_opt",
            edit(&|v| v["solver"]["max_iter"] = serde_json::json!(0)),
            "`solver.max_iter`: must be ≥ 1",
        ),
        (
            "target_len",
            edit(&|v| v["targets"][2] = serde_json::json!([0.1, 0.2])),
            "invalid length 2",
        ),
        ("not_json", "{\"dt\": 0.05,\n  nope".into(), ":2:3:"),
        ("nan_token", "{\"dt\": NaN}".into(), ":1:8:"),
    ];
    for (name, text, fragment) in cases {
        let f = dir.join(format!("{name}.json"));
        std::fs::write(&f, text).unwrap();
        let o = sinew(&["plan", "examples/paper.toml", f.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(fragment) && err.contains(&format!("{name}.json")),
            "{name}: {err:?} lacks {fragment:?}"
        );
        assert!(!err.contains("panicked"), "{name}");
    }
    let o = sinew(&[
        "plan",
        "examples/paper.toml",
        "examples/window.json",
        "--solver",
        "simplex",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown solver"));
}

#[test]
fn filter_smooths_the_circle_fixture_without_lag() {
    let dir = tmp("filter");
    let o = sinew(&[
        "filter",
        "tests/data/circle_yz.toml",
        "tests/data/circle_yz.jsonl",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{o:?}");
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["frames"], 360);
    assert_eq!(v["skipped_lines"], 0);
    assert!(
        v["rejected"].as_u64().unwrap() >= 1,
        "the fixture has depth outliers"
    );
    for axis in ["x", "y", "z"] {
        let r = v["reduction_pct"][axis]["speed_std"].as_f64().unwrap();
        assert!(r >= 60.0, "{axis}: velocity-std reduction {r:.1} %");
        assert!(
            v["raw"][axis]["speed_std"].as_f64().unwrap()
                > v["filtered"][axis]["speed_std"].as_f64().unwrap()
        );
    }
    // Lag against the true circle (centre (0.30, 0, 0.35), r 0.08 m, period 6 s).
    let csv = std::fs::read_to_string(dir.join("filtered.csv")).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    let samples: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter(|r| !r[5].is_empty())
        .map(|r| {
            (
                r[0].parse().unwrap(),
                r[5].parse().unwrap(),
                r[6].parse().unwrap(),
            )
        })
        .filter(|s: &(f64, f64, f64)| s.0 >= 2.0)
        .collect();
    let rms = |tau: f64| {
        let s: f64 = samples
            .iter()
            .map(|(t, y, z)| {
                let a = std::f64::consts::TAU * (t - tau) / 6.0;
                (y - 0.08 * a.cos()).powi(2) + (z - 0.35 - 0.08 * a.sin()).powi(2)
            })
            .sum();
        (s / samples.len() as f64).sqrt()
    };
    let lag = (-300..=300)
        .map(|k| k as f64 * 1e-3)
        .min_by(|a, b| rms(*a).total_cmp(&rms(*b)))
        .unwrap();
    eprintln!(
        "filtered lag {lag:.3} s, rms error at that lag {:.4} m",
        rms(lag)
    );
    assert!(lag.abs() < 0.1, "lag {lag} s");
    assert!(rms(lag) < 0.01);
    let svg = std::fs::read_to_string(dir.join("filtered.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("<polyline"));
}

#[test]
fn filter_reports_skipped_lines_and_goes_on() {
    let dir = tmp("filter-bad");
    let text = std::fs::read_to_string("tests/data/circle_yz.jsonl").unwrap();
    let mut lines: Vec<&str> = text.lines().take(60).collect();
    lines.insert(10, "{broken");
    lines.insert(20, "{\"t\": 100.0, \"width\": 0, \"height\": 1080}");
    let f = dir.join("bad.jsonl");
    std::fs::write(&f, lines.join("\n")).unwrap();
    let o = sinew(&[
        "filter",
        "tests/data/circle_yz.toml",
        f.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{o:?}");
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["skipped_lines"], 2);
    assert_eq!(v["frames"], 60);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.jsonl:11: skipped: bad JSON") && err.contains("bad.jsonl:21: skipped"),
        "{err}"
    );
    // No camera section: a clear error naming it.
    let paper = std::fs::read_to_string("examples/paper.toml").unwrap();
    let no_camera = dir.join("no_camera.toml");
    std::fs::write(&no_camera, paper.split("\n[camera]").next().unwrap()).unwrap();
    let o = sinew(&["filter", no_camera.to_str().unwrap(), f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("`camera`: a [camera] section is needed"));
}

/// A build without the `view` feature says so when asked for a live view,
/// names the address and how to build with it, and exits non-zero before
/// touching any hardware.
#[cfg(not(feature = "view"))]
#[test]
fn run_view_without_the_feature_says_how_to_build_it() {
    let run_view = |addr: &str| {
        sinew(&[
            "run",
            "examples/live-sim.toml",
            "--camera",
            "file:tests/data/circle_yz.jsonl",
            "--hardware",
            "sim",
            "--view",
            addr,
        ])
    };
    let o = run_view("127.0.0.1:0");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("127.0.0.1:0"), "{err}");
    assert!(err.contains("--features view"), "{err}");
    // A bad address is rejected with its reason.
    let o = run_view("localhost:99999");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("not a TCP port"), "{err}");
}

/// The 24 windows of `tests/data/windows_ipopt.json` (IPOPT optimum at tol
/// 1e-12; 8 curvature-active, 1 whose terminal ball is out of reach) through
/// `sinew plan` with every built-in backend: each ends with the status the
/// fixture expects, the backends' objectives agree to 1e-8, and the stage
/// objective matches the fixture's IPOPT optimum (to 2e-6: its bias). (With exact
/// cones in the exact-Hessian SQP, clarabel ended cases 5 and 11 in a QP
/// failure after 58–99 iterations and case 20 at the iteration limit.)
#[test]
fn every_backend_reaches_the_fixture_windows_optimum() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/windows_ipopt.json"),
    )
    .unwrap();
    let fx: serde_json::Value = serde_json::from_str(&text).unwrap();
    let robot = &fx["robot"];
    let dir = tmp("fixture");
    let mut toml = format!("[robot]\nconvention = {}\n", robot["convention"]);
    for _ in 0..robot["segments"].as_u64().unwrap() {
        toml += &format!(
            "\n[[robot.segments]]\nlength = {}\nkappa_max = {}\ntendon_travel = 1.0\nmax_bending_rate = {}\ntendon_radius = 0.012\ntendon_count = 4\n",
            robot["length"], robot["kappa_max"], robot["max_bending_rate"]
        );
    }
    let robot_path = dir.join("robot.toml");
    std::fs::write(&robot_path, toml).unwrap();
    let mut failures = Vec::new();
    for (k, case) in fx["cases"].as_array().unwrap().iter().enumerate() {
        let w = dir.join(format!("w{k}.json"));
        std::fs::write(&w, case["window"].to_string()).unwrap();
        let mut objectives = Vec::new();
        for solver in ["stage", "banded", "clarabel"] {
            let o = sinew(&[
                "plan",
                robot_path.to_str().unwrap(),
                w.to_str().unwrap(),
                "--solver",
                solver,
                "--json",
            ]);
            if !o.status.success() {
                failures.push(format!("case {k} {solver}: {o:?}"));
                continue;
            }
            let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
            if v["status"] != case["expect"] {
                failures.push(format!(
                    "case {k} {solver}: {} (expected {})",
                    v["status"], case["expect"]
                ));
            }
            objectives.push((solver, v["objective"].as_f64().unwrap()));
        }
        let Some(&(_, j0)) = objectives.first() else {
            continue;
        };
        for (solver, j) in &objectives[1..] {
            if (j - j0).abs() > 1e-8 * j0.abs() {
                failures.push(format!("case {k}: {solver} J {j:.12e} vs stage {j0:.12e}"));
            }
        }
        // The fixture's IPOPT objective was found with bounds relaxed by
        // 1e-8 per row (IPOPT's default), which lowers it by up to ~1e-6
        // relative where limits are active (`tools/nlp_check.py`'s
        // `fixture bias`); sinew's plans meet the limits exactly.
        if let Some(jf) = case["objective"].as_f64() {
            if (j0 - jf).abs() > 2e-6 * jf.abs() {
                failures.push(format!("case {k}: stage J {j0:.12e} vs fixture {jf:.12e}"));
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(failures.is_empty(), "{failures:#?}");
}
