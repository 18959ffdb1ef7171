//! The short fuzzing run of CI: every family for a few thousand inputs
//! (the long campaign: `cargo run --release -p sinew-fuzz -- --help`, see
//! the README). A failure prints the shrunk input.

use sinew_fuzz::{run, Family};

fn short(family: Family, inputs: u32) {
    let seed = std::env::var("SINEW_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let t = run(family, inputs, seed).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.inputs, inputs as u64);
    // The mutations must reach past the parsers, or the run proves little.
    assert!(
        t.accepted * 20 >= t.inputs,
        "{family:?}: only {} of {} inputs accepted",
        t.accepted,
        t.inputs
    );
}

#[test]
fn configs_check_fk_simulate() {
    short(Family::Config, 1500);
}

#[test]
fn windows_plan() {
    short(Family::Window, 1500);
}

#[test]
fn streams_filter() {
    short(Family::Stream, 1500);
}
