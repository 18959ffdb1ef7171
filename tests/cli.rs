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
fn check_rejects_a_bad_file_with_its_location() {
    let dir = tmp("bad");
    let f = dir.join("bad.toml");
    std::fs::write(&f, "[robot]\n[[robot.segments]]\nlength = -0.2\nkappa_max = 7.5\ntendon_travel = 0.04\nmax_bending_rate = 1.5\ntendon_radius = 0.012\n").unwrap();
    let o = sinew(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.toml:3:10") && err.contains("robot.segments[0].length"), "{err}");
}

fn fk_json(q: &str) -> serde_json::Value {
    let o = sinew(&["fk", "examples/paper.toml", "--q", q, "--json"]);
    assert!(o.status.success(), "{o:?}");
    serde_json::from_str(&stdout(&o)).unwrap()
}

#[test]
fn fk_straight_is_0_0_06() {
    let v = fk_json("0,0,0,0,0,0");
    let p: Vec<f64> = v["tip_position"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!((p[0]).abs() < 1e-15 && p[1].abs() < 1e-15 && (p[2] - 0.6).abs() < 1e-12, "{p:?}");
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
    let o = sinew(&["workspace", "examples/paper.toml", "--samples", "300", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{o:?}");
    let csv = std::fs::read_to_string(dir.join("workspace.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 300);
    // Every tip lies within the backbone length of the base.
    assert!(rows.iter().all(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt() <= 0.6 + 1e-12));
    let svg = std::fs::read_to_string(dir.join("workspace.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.matches("<circle").count() >= 4 * 300);
}
