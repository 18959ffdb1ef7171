//! Planning windows as JSON lines (`dt`, `q_prev`, `q_current`, `targets`,
//! `eps`): the format of the closed-loop window dumps that
//! `examples/replay_windows.rs` replays and `tests/planner.rs` checks.
//! (A test-data reader: malformed lines panic with the key.)

use nalgebra::Vector3;
use sinew_core::window::Window;

/// One window from one JSON line.
pub fn parse_window_line(line: &str) -> Window {
    let v: serde_json::Value = serde_json::from_str(line).expect("window JSON line");
    let num = |x: &serde_json::Value, key: &str| x.as_f64().unwrap_or_else(|| panic!("{key}"));
    let vec = |x: &serde_json::Value, key: &str| -> Vec<f64> {
        x.as_array()
            .unwrap_or_else(|| panic!("{key}"))
            .iter()
            .map(|a| num(a, key))
            .collect()
    };
    let targets = v["targets"]
        .as_array()
        .expect("targets")
        .iter()
        .map(|t| {
            let a = vec(t, "targets");
            Vector3::new(a[0], a[1], a[2])
        })
        .collect();
    Window {
        dt: num(&v["dt"], "dt"),
        q_prev: vec(&v["q_prev"], "q_prev"),
        q_current: vec(&v["q_current"], "q_current"),
        targets,
        terminal_tolerance: num(&v["eps"], "eps"),
    }
}
