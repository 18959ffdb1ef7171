//! The closed-loop simulation end to end through the CLI, at reduced duration.

use std::process::Command;

fn simulate(args: &[&str]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args([
            "simulate",
            "examples/paper.toml",
            "--json",
            "--duration-scale",
            "0.3",
        ])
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
    for f in ["vertical-plane-tracking.svg", "vertical-plane-target.svg"] {
        assert!(
            std::fs::read_to_string(dir.join(f))
                .unwrap()
                .starts_with("<svg"),
            "{f}"
        );
    }
}

#[test]
fn a_mismatched_plant_is_still_followed_within_limits() {
    // Plant segments and tendon radii 2 % longer than the planner believes:
    // the tip is off by about the mismatch times the reach (open-loop
    // kinematics), and every limit still holds.
    let paper =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/paper.toml"))
            .unwrap();
    let text = paper.replace("model_mismatch = 0.0 ", "model_mismatch = 0.02 ");
    assert_ne!(text, paper);
    let f = std::env::temp_dir().join(format!("sinew-mismatch-{}.toml", std::process::id()));
    std::fs::write(&f, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args([
            "simulate",
            f.to_str().unwrap(),
            "--json",
            "--duration-scale",
            "0.3",
            "--scenario",
            "vertical-plane",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap();
    let s = &v["scenarios"][0];
    assert_eq!(s["violations"], 0);
    let max = s["error_cm"]["max"].as_f64().unwrap();
    eprintln!(
        "with 2 % model mismatch: max error {max:.3} cm, mean {:.3} cm",
        s["error_cm"]["mean"].as_f64().unwrap()
    );
    assert!(max < 0.02 * 60.0 + 1.0, "max error {max} cm");
}
