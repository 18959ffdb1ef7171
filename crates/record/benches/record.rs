//! What recording costs the loop: the paper configuration's circle-yz
//! scenario (30 steps) with and without a [`Recorder`], and the recorder's
//! work for one step alone (a step captured from that run).

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Vector3};
use sinew_core::estimator::TargetState;
use sinew_core::planner::PlanReport;
use sinew_io::config::Config;
use sinew_io::landmarks::Frame;
use sinew_record::messages::RunInfo;
use sinew_record::{Recorder, RecorderOptions, SyncRecorder, WhenFull};
use sinew_sim::{LoopObserver, NoObserver, StepLog, StepView};
use std::path::Path;

#[derive(Default)]
struct Captured {
    k: usize,
    t: f64,
    dt: f64,
    q: Vec<f64>,
    wc: Isometry3<f64>,
    frames: Vec<Frame>,
    raw_t: Vec<f64>,
    raw_p: Vec<Vector3<f64>>,
    filtered: Option<TargetState>,
    forecast: Vec<Vector3<f64>>,
    trajectory: Vec<f64>,
    report: Option<PlanReport>,
    command: Vec<f64>,
    measured: Vec<f64>,
    log: Option<StepLog>,
}

impl LoopObserver for Captured {
    fn step(&mut self, v: &StepView<'_>) {
        // Keep a step that saw a frame and followed a hand.
        if v.frames.is_empty() || v.filtered.is_none() {
            return;
        }
        *self = Captured {
            k: v.k,
            t: v.t,
            dt: v.dt,
            q: v.q.to_vec(),
            wc: *v.world_from_camera,
            frames: v.frames.to_vec(),
            raw_t: v.raw_t.to_vec(),
            raw_p: v.raw_p.to_vec(),
            filtered: v.filtered.copied(),
            forecast: v.forecast.to_vec(),
            trajectory: v.trajectory.to_vec(),
            report: v.report.cloned(),
            command: v.command.to_vec(),
            measured: v.measured.to_vec(),
            log: Some(v.log.clone()),
        };
    }
}

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper.toml");
    let cfg = Config::load(&path).expect("examples/paper.toml");
    let sc = cfg
        .scenarios
        .iter()
        .find(|s| s.name == "circle-yz")
        .expect("circle-yz")
        .clone();
    let dt = 1.0 / cfg.simulation.control_rate;
    let scale = 30.0 * dt / sc.duration;
    let dir = std::env::temp_dir().join(format!("sinew-record-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bench.mcap");
    let info = RunInfo {
        command: "simulate".into(),
        ..Default::default()
    };
    let mut g = c.benchmark_group("record");
    g.sample_size(20);
    g.bench_function("circle-yz 30 steps, no recorder", |b| {
        b.iter(|| {
            sinew_sim::run_observed(
                &cfg,
                &sc,
                "stage",
                1,
                scale,
                &mut |_, _| {},
                &mut NoObserver,
            )
            .unwrap()
        })
    });
    g.bench_function("circle-yz 30 steps, recorded", |b| {
        b.iter(|| {
            let mut rec =
                Recorder::create(&file, cfg.robot.clone(), &info, RecorderOptions::default())
                    .unwrap();
            let r = sinew_sim::run_observed(&cfg, &sc, "stage", 1, scale, &mut |_, _| {}, &mut rec)
                .unwrap();
            rec.finish().unwrap();
            r
        })
    });
    let mut cap = Captured::default();
    sinew_sim::run_observed(&cfg, &sc, "stage", 1, scale, &mut |_, _| {}, &mut cap).unwrap();
    let log = cap
        .log
        .clone()
        .expect("a step with a frame and a followed hand");
    let view = StepView {
        k: cap.k,
        t: cap.t,
        dt: cap.dt,
        q: &cap.q,
        world_from_camera: &cap.wc,
        frames: &cap.frames,
        raw_t: &cap.raw_t,
        raw_p: &cap.raw_p,
        filtered: cap.filtered.as_ref(),
        forecast: &cap.forecast,
        trajectory: &cap.trajectory,
        report: cap.report.as_ref(),
        command: &cap.command,
        measured: &cap.measured,
        log: &log,
    };
    // The loop's side: copy the step and queue it (the writer thread runs
    // meanwhile; a full queue drops, so the loop never waits).
    let drop_opts = RecorderOptions {
        when_full: WhenFull::Drop,
        ..RecorderOptions::default()
    };
    let mut rec = Recorder::create(&file, cfg.robot.clone(), &info, drop_opts).unwrap();
    let mut t = 0.0;
    g.bench_function("recorder (loop side), one step", |b| {
        b.iter(|| {
            t += dt;
            rec.step(&StepView { t, ..view });
        })
    });
    let s = rec.finish().unwrap();
    eprintln!(
        "(loop side: {} steps written, {} dropped while the writer was behind)",
        s.steps, s.dropped_steps
    );
    // The writer thread's work per step (encode and write).
    let mut sync =
        SyncRecorder::create(&file, cfg.robot.clone(), &info, RecorderOptions::default()).unwrap();
    let mut t = 0.0;
    g.bench_function("writer (its own thread), one step", |b| {
        b.iter(|| {
            t += dt;
            sync.step(&StepView { t, ..view });
        })
    });
    sync.finish().unwrap();
    g.finish();
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, bench);
criterion_main!(benches);
