//! Every command on robots other than the paper's: a 2-segment robot with
//! three tendons per segment, a 4-segment robot, and the `tendon-pcc-tool`
//! kind (the custom model of `examples/custom_model.rs`, reached from TOML);
//! and a user constraint (`tip_halfspaces`) reported by name.

use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};

fn sinew(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run sinew")
}

fn ok_json(args: &[&str]) -> Value {
    let o = sinew(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sinew-robots-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A window for `config` at a bent pose `q`, targets a few mm from its tip.
fn window_file(config: &str, q: &[f64], extra: &str) -> PathBuf {
    let qs: Vec<String> = q.iter().map(|v| v.to_string()).collect();
    let fk = ok_json(&["fk", config, "--q", &qs.join(","), "--json"]);
    let tip: Vec<f64> = fk["tip_position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let targets: Vec<String> = (0..=10)
        .map(|i| {
            let s = i as f64 * 0.001;
            format!("[{}, {}, {}]", tip[0] + s, tip[1] - s, tip[2])
        })
        .collect();
    let q = format!("[{}]", qs.join(", "));
    let text = format!(
        r#"{{"dt": 0.05, "q_prev": {q}, "q_current": {q}, "targets": [{}],
            "weights": {{"accel": 1e-4, "align": 1.0, "vel": 1.0, "lambda_align": 1000.0, "lambda_vel": 0.1}},
            "terminal_tolerance": 0.005{extra}}}"#,
        targets.join(", ")
    );
    let dir = tmp(&config.replace(['/', '.'], "_"));
    let f = dir.join("window.json");
    std::fs::write(&f, text).unwrap();
    f
}

fn every_command(config: &str, n: usize, kind: &str) {
    let check = sinew(&["check", config]);
    assert!(check.status.success());
    let text = String::from_utf8_lossy(&check.stdout);
    assert!(
        text.contains(&format!("{} configuration coordinates", n)),
        "{text}"
    );
    assert!(text.contains(&format!("kind: {kind}")), "{text}");

    let q: Vec<f64> = (0..n).map(|i| 0.2 + 0.05 * i as f64).collect();
    let qs: Vec<String> = q.iter().map(|v| v.to_string()).collect();
    let fk = ok_json(&["fk", config, "--q", &qs.join(","), "--json"]);
    assert_eq!(fk["segments"].as_array().unwrap().len(), n / 2);
    assert!(fk["tip_position"][2].as_f64().unwrap().is_finite());

    let out = tmp(&format!("ws-{n}-{kind}"));
    let ws = sinew(&[
        "workspace",
        config,
        "--samples",
        "200",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ws.status.success());
    let csv = std::fs::read_to_string(out.join("workspace.csv")).unwrap();
    assert_eq!(csv.lines().count(), 201);

    let w = window_file(config, &q, "");
    for solver in ["clarabel", "banded"] {
        let plan = ok_json(&[
            "plan",
            config,
            w.to_str().unwrap(),
            "--solver",
            solver,
            "--json",
        ]);
        assert_eq!(plan["status"], "converged", "{config} {solver}: {plan}");
        assert_eq!(plan["q"].as_array().unwrap().len(), 11);
        assert_eq!(plan["q"][0].as_array().unwrap().len(), n);
        assert!(plan["terminal_error"].as_f64().unwrap() <= 0.005 + 1e-6);
    }

    let sim = ok_json(&["simulate", config, "--duration-scale", "0.25", "--json"]);
    for sc in sim["scenarios"].as_array().unwrap() {
        assert_eq!(sc["violations"], 0, "{config}: {sc}");
        assert!(
            sc["error_cm"]["max"].as_f64().unwrap() < 5.0,
            "{config}: {sc}"
        );
    }

    let f = ok_json(&["filter", config, "tests/data/circle_yz.jsonl", "--json"]);
    assert!(f["frames"].as_u64().unwrap() > 100);
}

#[test]
fn a_two_segment_robot_runs_through_every_command() {
    every_command("examples/robot-2seg.toml", 4, "tendon-pcc");
}

#[test]
fn a_four_segment_robot_runs_through_every_command() {
    every_command("examples/robot-4seg.toml", 8, "tendon-pcc");
}

#[test]
fn the_tool_robot_kind_runs_through_every_command() {
    every_command("examples/tool.toml", 6, "tendon-pcc-tool");
    // The tool tip is 5 cm beyond the PCC tip along the tip axis.
    let straight = ok_json(&["fk", "examples/tool.toml", "--q", "0,0,0,0,0,0", "--json"]);
    assert!((straight["tip_position"][2].as_f64().unwrap() - 0.65).abs() < 1e-12);
}

#[test]
fn an_unknown_robot_kind_is_an_error_naming_the_key() {
    let dir = tmp("kind");
    let f = dir.join("r.toml");
    std::fs::write(
        &f,
        "[robot]\nkind = \"cosserat\"\n[[robot.segments]]\nlength = 0.2\nkappa_max = 7.5\ntendon_travel = 0.04\nmax_bending_rate = 1.5\ntendon_radius = 0.012\n",
    )
    .unwrap();
    let o = sinew(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("r.toml:2:8") && err.contains("robot.kind"),
        "{err}"
    );
}

#[test]
fn a_tip_halfspace_from_the_window_file_is_planned_and_reported_by_name() {
    let q = [0.4, 0.1, 0.3, -0.2, 0.2, 0.1];
    let plain = window_file("examples/paper.toml", &q, "");
    let free = ok_json(&[
        "plan",
        "examples/paper.toml",
        plain.to_str().unwrap(),
        "--json",
    ]);
    // A plane through the start tip whose normal points against the targets'
    // motion (+x, −y): the targets lie outside, so the plane binds.
    let fk = ok_json(&[
        "fk",
        "examples/paper.toml",
        "--q",
        "0.4,0.1,0.3,-0.2,0.2,0.1",
        "--json",
    ]);
    let tip = &fk["tip_position"];
    let extra = format!(
        r#", "tip_halfspaces": [{{"name": "wall", "point": [{}, {}, {}], "normal": [-1.0, 1.0, 0.0]}}]"#,
        tip[0], tip[1], tip[2]
    );
    let w = window_file("examples/paper.toml", &q, &extra);
    for solver in ["clarabel", "banded"] {
        let plan = ok_json(&[
            "plan",
            "examples/paper.toml",
            w.to_str().unwrap(),
            "--solver",
            solver,
            "--json",
        ]);
        let wall = plan["violations"]["wall"]
            .as_f64()
            .expect("the wall is reported by name");
        assert!(wall <= 1e-6, "{solver}: wall violated by {wall}");
        assert!(plan["violations"]["curvature"].is_number());
        // The wall costs alignment: the objective rises above the free plan's.
        assert!(
            plan["objective"].as_f64().unwrap() > free["objective"].as_f64().unwrap() * 1.01,
            "{solver}: {} vs free {}",
            plan["objective"],
            free["objective"]
        );
    }
    assert!(free["violations"].get("wall").is_none());
}
