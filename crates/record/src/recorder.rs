//! The recorder: a [`LoopObserver`] writing every step to an MCAP file.

use crate::messages::{
    FilteredTargetRecord, ForecastRecord, PalmState, PlanRecord, RawMeasurement, RawTargetRecord,
    ReportRecord, RunInfo, RunRecord, StepRecord,
};
use crate::schemas::json_schema;
use crate::view::{ViewOptions, ViewServer};
use crate::{nanos, topics, METADATA_NAME};
use foxglove::messages::{
    ArrowPrimitive, Color, FrameTransform, FrameTransforms, JointState, JointStates, LinePrimitive,
    Point3, Pose as FxPose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp,
    Vector3 as FxVector3,
};
use foxglove::{Channel, Context, McapWriteOptions, McapWriterHandle, PartialMetadata, RawChannel};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use sinew_core::{KinematicModel, Pose};
use sinew_sim::{LoopObserver, LoopSettings, StepView};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created.
    #[error("{path}: cannot create the recording: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The reason.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("{path}: MCAP: {message}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The writer's message.
        message: String,
    },
    /// The live view could not be started.
    #[error("{message}")]
    View {
        /// The reason (names the address).
        message: String,
    },
    /// A message could not be encoded.
    #[error("{path}: encoding {topic}: {message}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: &'static str,
        /// The reason.
        message: String,
    },
}

/// What the loop does when the recorder's queue is full (the writer thread
/// is behind).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WhenFull {
    /// Wait for room: nothing is lost (a simulation, a replay).
    Block,
    /// Drop the step's record and count it: the loop never waits (a live robot).
    Drop,
}

/// Options of a [`Recorder`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecorderOptions {
    /// Steps the queue to the writer thread holds (≥ 1).
    pub queue: usize,
    /// What happens when it is full.
    pub when_full: WhenFull,
    /// Log time of loop time 0 [ns since the Unix epoch]: 0 for a
    /// simulation, the wall clock at the start for a live run.
    pub time_base_ns: u64,
    /// Backbone samples per segment in the scene (≥ 1).
    pub backbone_samples: usize,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            queue: 256,
            when_full: WhenFull::Block,
            time_base_ns: 0,
            backbone_samples: 16,
        }
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    /// The file.
    pub path: PathBuf,
    /// Runs of the loop recorded.
    pub runs: usize,
    /// Steps recorded.
    pub steps: usize,
    /// Messages written.
    pub messages: usize,
    /// Steps not recorded because the queue was full ([`WhenFull::Drop`]).
    pub dropped_steps: usize,
}

struct Json {
    channel: Arc<RawChannel>,
}

struct Channels {
    run: Json,
    frames: Json,
    raw: Json,
    filtered: Json,
    forecast: Json,
    plan: Json,
    step: Json,
    command: Channel<JointStates>,
    measured: Channel<JointStates>,
    backbone: Channel<SceneUpdate>,
    target_scene: Channel<SceneUpdate>,
    camera_scene: Channel<SceneUpdate>,
    tf: Channel<FrameTransforms>,
}

/// Segment colours (one per segment, cycling): blue, orange, green, red,
/// purple, brown — the palette of the report's figures.
pub(crate) const SEGMENT_RGB: [(u8, u8, u8); 6] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
];

/// Records the closed loop to an MCAP file in the calling thread: every
/// step is encoded and written inside [`LoopObserver::step`]. The loop
/// should use [`Recorder`], which does this work on its own thread; this
/// type is what that thread runs (and what the benchmark measures). A write
/// error is kept and reported by [`finish`](Self::finish).
pub struct SyncRecorder<M: KinematicModel> {
    model: M,
    path: PathBuf,
    // Dropped after the writer.
    _ctx: Arc<Context>,
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    // Stopped (when dropped) after the file is closed.
    view: Option<ViewServer>,
    ch: Channels,
    options: RecorderOptions,
    run: Option<usize>,
    scenario: String,
    // Log clock: scenario time + `clock_base` [s]; a new scenario starts
    // where the previous one ended (`clock_end`), so every channel's times
    // strictly increase over a file of several scenarios.
    clock_base: f64,
    clock_end: f64,
    runs: usize,
    steps: usize,
    messages: usize,
    error: Option<RecordError>,
    buf: Vec<u8>,
    poses: Vec<Pose>,
    joint_names: Vec<String>,
}

fn point(p: &Vector3<f64>) -> Point3 {
    Point3 {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

fn vec3(p: &Vector3<f64>) -> FxVector3 {
    FxVector3 {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

fn quat(r: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: r.i,
        y: r.j,
        z: r.k,
        w: r.w,
    }
}

fn fx_pose(p: &Isometry3<f64>) -> FxPose {
    FxPose {
        position: Some(vec3(&p.translation.vector)),
        orientation: Some(quat(&p.rotation)),
    }
}

fn color(rgb: (u8, u8, u8), a: f64) -> Color {
    Color {
        r: rgb.0 as f64 / 255.0,
        g: rgb.1 as f64 / 255.0,
        b: rgb.2 as f64 / 255.0,
        a,
    }
}

fn stamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn arr(p: &Vector3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn sphere(p: &Vector3<f64>, d: f64, c: Color) -> SpherePrimitive {
    SpherePrimitive {
        pose: Some(fx_pose(&Isometry3::translation(p.x, p.y, p.z))),
        size: Some(FxVector3 { x: d, y: d, z: d }),
        color: Some(c),
    }
}

impl<M: KinematicModel> SyncRecorder<M> {
    /// Create `path` and write the metadata record `info` (configuration
    /// text, command, scenario, solver, seed); `model` is the robot whose
    /// backbone and tip are drawn (the nominal model).
    pub fn create(
        path: &Path,
        model: M,
        info: &RunInfo,
        options: RecorderOptions,
    ) -> Result<Self, RecordError> {
        Self::create_with(Some(path), None, model, info, options)
    }

    /// Record to `file` (if any) and serve the same channels live on
    /// `view` (if any; see [`view`](crate::view)).
    pub fn create_with(
        file: Option<&Path>,
        view: Option<&ViewOptions>,
        model: M,
        info: &RunInfo,
        options: RecorderOptions,
    ) -> Result<Self, RecordError> {
        let path = file.map_or_else(|| PathBuf::from("(live view)"), Path::to_path_buf);
        let mcap_err = |e: foxglove::FoxgloveError| RecordError::Mcap {
            path: path.clone(),
            message: e.to_string(),
        };
        let ctx = Context::new();
        let writer = match file {
            Some(p) => {
                let f = File::create(p).map_err(|source| RecordError::Create {
                    path: p.to_path_buf(),
                    source,
                })?;
                let w = ctx
                    .mcap_writer_with_options(McapWriteOptions::new().library(format!(
                        "sinew {} (foxglove SDK)",
                        env!("CARGO_PKG_VERSION")
                    )))
                    .create(BufWriter::new(f))
                    .map_err(mcap_err)?;
                w.write_metadata(METADATA_NAME, info.to_map())
                    .map_err(mcap_err)?;
                Some(w)
            }
            None => None,
        };
        let json = |topic: &'static str, schema: &str| -> Result<Json, RecordError> {
            let channel = ctx
                .channel_builder(topic)
                .message_encoding("json")
                .schema(foxglove::Schema::new(
                    schema,
                    "jsonschema",
                    json_schema(schema).into_bytes(),
                ))
                .build_raw()
                .map_err(mcap_err)?;
            Ok(Json { channel })
        };
        let ch = Channels {
            run: json(topics::RUN, "sinew.Run")?,
            frames: json(topics::FRAMES, "sinew.LandmarkFrame")?,
            raw: json(topics::TARGET_RAW, "sinew.RawTarget")?,
            filtered: json(topics::TARGET_FILTERED, "sinew.FilteredTarget")?,
            forecast: json(topics::FORECAST, "sinew.Forecast")?,
            plan: json(topics::PLAN, "sinew.Plan")?,
            step: json(topics::STEP, "sinew.Step")?,
            command: ctx.channel_builder(topics::COMMAND).build(),
            measured: ctx.channel_builder(topics::MEASURED).build(),
            backbone: ctx.channel_builder(topics::BACKBONE).build(),
            target_scene: ctx.channel_builder(topics::TARGET_SCENE).build(),
            camera_scene: ctx.channel_builder(topics::CAMERA_SCENE).build(),
            tf: ctx.channel_builder(topics::TF).build(),
        };
        let joint_names = (0..model.segment_count())
            .flat_map(|s| [format!("segment{s}.theta_x"), format!("segment{s}.theta_y")])
            .collect();
        let view = match view {
            Some(v) => Some(
                ViewServer::start(&ctx, v, &format!("sinew {}", info.command))
                    .map_err(|message| RecordError::View { message })?,
            ),
            None => None,
        };
        Ok(SyncRecorder {
            model,
            path,
            _ctx: ctx,
            writer,
            view,
            ch,
            options: RecorderOptions {
                backbone_samples: options.backbone_samples.max(1),
                ..options
            },
            run: None,
            scenario: String::new(),
            clock_base: 0.0,
            clock_end: 0.0,
            runs: 0,
            steps: 0,
            messages: 0,
            error: None,
            buf: Vec::with_capacity(4096),
            poses: Vec::new(),
            joint_names,
        })
    }

    /// The live view's TCP port (when serving one).
    pub fn view_port(&self) -> Option<u16> {
        self.view.as_ref().map(ViewServer::port)
    }

    /// Close the file (and stop the live view); the first error met while
    /// recording, if any.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        if let Some(w) = self.writer.take() {
            if let Err(e) = w.close() {
                self.error.get_or_insert(RecordError::Mcap {
                    path: self.path.clone(),
                    message: e.to_string(),
                });
            }
        }
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(RecordSummary {
                path: self.path.clone(),
                runs: self.runs,
                steps: self.steps,
                messages: self.messages,
                dropped_steps: 0,
            }),
        }
    }

    fn ns(&self, t: f64) -> u64 {
        nanos(self.options.time_base_ns, self.clock_base + t)
    }

    fn json<T: serde::Serialize>(
        &mut self,
        which: fn(&Channels) -> &Json,
        topic: &'static str,
        v: &T,
        ns: u64,
    ) {
        self.buf.clear();
        match serde_json::to_writer(&mut self.buf, v) {
            Ok(()) => {
                which(&self.ch)
                    .channel
                    .log_with_meta(&self.buf, PartialMetadata::with_log_time(ns));
                self.messages += 1;
            }
            Err(e) => {
                self.error.get_or_insert(RecordError::Encode {
                    path: self.path.clone(),
                    topic,
                    message: e.to_string(),
                });
            }
        }
    }

    fn joints(&self, q: &[f64], ns: u64) -> JointStates {
        JointStates {
            timestamp: Some(stamp(ns)),
            joints: q
                .iter()
                .enumerate()
                .map(|(i, v)| JointState {
                    name: self
                        .joint_names
                        .get(i)
                        .cloned()
                        .unwrap_or_else(|| format!("q{i}")),
                    position: Some(*v),
                    ..Default::default()
                })
                .collect(),
        }
    }

    /// The backbone as one line strip per segment (world frame), each
    /// strip from the segment's base to its end.
    fn backbone(&mut self, q: &[f64], ns: u64) -> SceneUpdate {
        let n = self.options.backbone_samples;
        let mut lines = Vec::new();
        if self.model.backbone_poses(q, n, &mut self.poses).is_ok() {
            for s in 0..self.model.segment_count() {
                let pts = &self.poses[s * n..=(s + 1) * n];
                lines.push(LinePrimitive {
                    r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
                    pose: Some(fx_pose(&Isometry3::identity())),
                    thickness: 0.008,
                    scale_invariant: false,
                    points: pts.iter().map(|p| point(&p.translation.vector)).collect(),
                    color: Some(color(SEGMENT_RGB[s % SEGMENT_RGB.len()], 1.0)),
                    colors: Vec::new(),
                    indices: Vec::new(),
                });
            }
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities: vec![SceneEntity {
                timestamp: Some(stamp(ns)),
                frame_id: "world".into(),
                id: "backbone".into(),
                lines,
                ..Default::default()
            }],
        }
    }
}

impl<M: KinematicModel> LoopObserver for SyncRecorder<M> {
    fn scenario(&mut self, name: &str) {
        self.scenario = name.to_string();
        self.clock_base = self.clock_end;
    }

    fn run_started(&mut self, s: &LoopSettings, q0: &[f64], steps: usize) {
        let run = self.runs;
        self.run = Some(run);
        self.runs += 1;
        let rec = RunRecord {
            run,
            scenario: self.scenario.clone(),
            steps,
            q0: q0.to_vec(),
            dt: s.dt,
            actuator_lag: s.actuator_lag,
            warmup: s.warmup,
            deadline: s.deadline,
            terminal_tolerance: s.terminal_tolerance,
            target_offset: arr(&s.target_offset),
            time_offset: s.time_offset,
        };
        let ns = self.ns(s.time_offset);
        self.json(|c| &c.run, topics::RUN, &rec, ns);
    }

    fn step(&mut self, v: &StepView<'_>) {
        let run = self.run.unwrap_or(0);
        let (k, t, dt) = (v.k, v.t, v.dt);
        let ns0 = self.ns(t);
        let ns1 = self.ns(t + dt);
        // Frames as received (a frame a nanosecond after the previous one of
        // the step keeps the channel's times strictly increasing).
        for (i, f) in v.frames.iter().enumerate() {
            let text = format!(
                "{{\"run\":{run},\"k\":{k},\"frame\":{}}}",
                sinew_io::landmarks::frame_json(f)
            );
            self.ch.frames.channel.log_with_meta(
                text.as_bytes(),
                PartialMetadata::with_log_time(ns0 + i as u64),
            );
            self.messages += 1;
        }
        let raw = RawTargetRecord {
            run,
            k,
            t,
            measurements: v
                .raw_t
                .iter()
                .zip(v.raw_p)
                .map(|(t, p)| RawMeasurement {
                    t: *t,
                    position: arr(p),
                })
                .collect(),
        };
        self.json(|c| &c.raw, topics::TARGET_RAW, &raw, ns0);
        let palm = v.filtered.map(|s| {
            let block = |r: usize| {
                let mut out = [0.0; 9];
                for i in 0..3 {
                    for j in 0..3 {
                        out[3 * i + j] = s.covariance[(r + i, r + j)];
                    }
                }
                out
            };
            PalmState {
                t: s.t,
                position: arr(&s.position),
                velocity: arr(&s.velocity),
                position_covariance: block(0),
                velocity_covariance: block(3),
            }
        });
        let filtered = FilteredTargetRecord {
            run,
            k,
            t,
            target: palm.and(v.forecast.first().map(arr)),
            palm,
        };
        self.json(|c| &c.filtered, topics::TARGET_FILTERED, &filtered, ns0);
        let forecast = ForecastRecord {
            run,
            k,
            t,
            dt,
            followed: v.filtered.is_some(),
            points: v.forecast.iter().map(arr).collect(),
        };
        self.json(|c| &c.forecast, topics::FORECAST, &forecast, ns0);
        let n = self.model.dof().max(1);
        let nodes: Vec<Vec<f64>> = v.trajectory.chunks(n).map(|c| c.to_vec()).collect();
        let tips = nodes
            .iter()
            .map(|q| {
                self.model
                    .tip_pose(q)
                    .map(|p| arr(&p.translation.vector))
                    .unwrap_or([f64::NAN; 3])
            })
            .collect();
        let plan = PlanRecord {
            run,
            k,
            t,
            dt,
            nodes,
            tips,
            report: v.report.map(|r| ReportRecord {
                status: r.status.as_str().into(),
                iterations: r.iterations,
                qp_iterations: r.qp_iterations,
                objective: r.objective,
                terminal_error: r.terminal_error,
                terminal_slack: r.terminal_slack,
                stationarity: r.kkt.map(|k| k.stationarity),
                feasibility: r.kkt.map(|k| k.feasibility),
                complementarity: r.kkt.map(|k| k.complementarity),
                solve_time: r.solve_time.as_secs_f64(),
                kept_previous: r.kept_previous,
            }),
        };
        self.json(|c| &c.plan, topics::PLAN, &plan, ns0);
        let l = v.log;
        let step = StepRecord {
            run,
            k,
            t,
            dt,
            q: v.q.to_vec(),
            command: v.command.to_vec(),
            measured: v.measured.to_vec(),
            tip: arr(&l.tip),
            model_tip: Some(arr(&l.model_tip)),
            target: arr(&l.target),
            truth: l.truth.as_ref().map(arr),
            plan_time: l.plan_time,
            status: l.status.as_str().into(),
            bend: l.bend.clone(),
            frames: v.frames.len(),
        };
        self.json(|c| &c.step, topics::STEP, &step, ns1);
        // Well-known schemas.
        let cmd = self.joints(v.command, ns0);
        self.ch.command.log_with_time(&cmd, ns0);
        let meas = self.joints(v.measured, ns1);
        self.ch.measured.log_with_time(&meas, ns1);
        let bb = self.backbone(v.measured, ns1);
        self.ch.backbone.log_with_time(&bb, ns1);
        let mut spheres = Vec::new();
        if v.filtered.is_some() {
            if let Some(p) = v.forecast.first() {
                spheres.push(sphere(p, 0.02, color((214, 39, 40), 0.9)));
            }
            for p in v.forecast.iter().skip(1) {
                spheres.push(sphere(p, 0.008, color((255, 152, 150), 0.6)));
            }
        }
        let raw_spheres = v
            .raw_p
            .iter()
            .map(|p| sphere(p, 0.01, color((127, 127, 127), 0.8)))
            .collect();
        let truth_spheres = l
            .truth
            .iter()
            .map(|p| sphere(p, 0.012, color((44, 160, 44), 0.8)))
            .collect();
        let entity = |id: &str, spheres: Vec<SpherePrimitive>| SceneEntity {
            timestamp: Some(stamp(ns0)),
            frame_id: "world".into(),
            id: id.into(),
            spheres,
            ..Default::default()
        };
        let scene = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![
                entity("target+forecast", spheres),
                entity("raw", raw_spheres),
                entity("truth", truth_spheres),
            ],
        };
        self.ch.target_scene.log_with_time(&scene, ns0);
        // Camera axes (x red, y green, z blue; an arrow points along +x).
        let axes = [
            (UnitQuaternion::identity(), (214, 39, 40)),
            (
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
                (44, 160, 44),
            ),
            (
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2),
                (31, 119, 180),
            ),
        ];
        let cam = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![SceneEntity {
                timestamp: Some(stamp(ns0)),
                frame_id: "camera".into(),
                id: "camera-axes".into(),
                frame_locked: true,
                arrows: axes
                    .iter()
                    .map(|(r, c)| ArrowPrimitive {
                        pose: Some(FxPose {
                            position: Some(FxVector3::default()),
                            orientation: Some(quat(r)),
                        }),
                        shaft_length: 0.04,
                        shaft_diameter: 0.003,
                        head_length: 0.01,
                        head_diameter: 0.008,
                        color: Some(color(*c, 1.0)),
                    })
                    .collect(),
                ..Default::default()
            }],
        };
        self.ch.camera_scene.log_with_time(&cam, ns0);
        let mut transforms = vec![FrameTransform {
            timestamp: Some(stamp(ns0)),
            parent_frame_id: "world".into(),
            child_frame_id: "camera".into(),
            translation: Some(vec3(&v.world_from_camera.translation.vector)),
            rotation: Some(quat(&v.world_from_camera.rotation)),
        }];
        if let Ok(tip) = self.model.tip_pose(v.measured) {
            transforms.push(FrameTransform {
                timestamp: Some(stamp(ns1)),
                parent_frame_id: "world".into(),
                child_frame_id: "tip".into(),
                translation: Some(vec3(&tip.translation.vector)),
                rotation: Some(quat(&tip.rotation)),
            });
        }
        self.ch
            .tf
            .log_with_time(&FrameTransforms { transforms }, ns1);
        self.messages += 6;
        self.steps += 1;
        self.clock_end = self.clock_end.max(self.clock_base + t + dt);
    }

    fn run_finished(&mut self, _steps_run: usize) {
        self.run = None;
    }
}

/// An owned copy of a [`StepView`], sent to the writer thread.
#[derive(Debug, Clone, Default)]
struct Snapshot {
    k: usize,
    t: f64,
    dt: f64,
    q: Vec<f64>,
    wc: Isometry3<f64>,
    frames: Vec<sinew_io::landmarks::Frame>,
    raw_t: Vec<f64>,
    raw_p: Vec<Vector3<f64>>,
    filtered: Option<sinew_core::estimator::TargetState>,
    forecast: Vec<Vector3<f64>>,
    trajectory: Vec<f64>,
    report: Option<sinew_core::planner::PlanReport>,
    command: Vec<f64>,
    measured: Vec<f64>,
    log: Option<sinew_sim::StepLog>,
}

impl Snapshot {
    /// Copy `v` in, reusing this snapshot's buffers.
    fn fill(&mut self, v: &StepView<'_>) {
        self.k = v.k;
        self.t = v.t;
        self.dt = v.dt;
        self.q.clone_from_slice_or_extend(v.q);
        self.wc = *v.world_from_camera;
        self.frames.clear();
        self.frames.extend_from_slice(v.frames);
        self.raw_t.clone_from_slice_or_extend(v.raw_t);
        self.raw_p.clone_from_slice_or_extend(v.raw_p);
        self.filtered = v.filtered.copied();
        self.forecast.clone_from_slice_or_extend(v.forecast);
        self.trajectory.clone_from_slice_or_extend(v.trajectory);
        match (&mut self.report, v.report) {
            (Some(a), Some(b)) => a.clone_from(b),
            (a, b) => *a = b.cloned(),
        }
        self.command.clone_from_slice_or_extend(v.command);
        self.measured.clone_from_slice_or_extend(v.measured);
        match (&mut self.log, v.log) {
            (Some(a), b) => a.clone_from(b),
            (a, b) => *a = Some(b.clone()),
        }
    }
}

trait Refill<T: Clone> {
    fn clone_from_slice_or_extend(&mut self, src: &[T]);
}

impl<T: Clone> Refill<T> for Vec<T> {
    fn clone_from_slice_or_extend(&mut self, src: &[T]) {
        self.clear();
        self.extend_from_slice(src);
    }
}

enum ToWriter {
    Scenario(String),
    RunStarted(LoopSettings, Vec<f64>, usize),
    Step(Box<Snapshot>),
    RunFinished(usize),
}

/// Records the closed loop to an MCAP file; attach it to the loop as its
/// [`LoopObserver`], then call [`finish`](Self::finish). The loop only
/// copies each step into a recycled buffer and queues it (bounded,
/// [`RecorderOptions::queue`]); a thread encodes and writes
/// ([`SyncRecorder`]). With [`WhenFull::Drop`] a slow disk never slows the
/// loop: steps that find the queue full are dropped and counted.
///
/// ```no_run
/// # fn demo(robot: sinew_models::Robot) -> Result<(), sinew_record::RecordError> {
/// use sinew_record::{messages::RunInfo, Recorder, RecorderOptions};
/// let mut rec = Recorder::create("run.mcap".as_ref(), robot, &RunInfo::default(), RecorderOptions::default())?;
/// // run_loop_observed(…, &mut rec);
/// let summary = rec.finish()?;
/// # Ok(()) }
/// ```
pub struct Recorder {
    tx: Option<std::sync::mpsc::SyncSender<ToWriter>>,
    free: std::sync::mpsc::Receiver<Box<Snapshot>>,
    thread: Option<std::thread::JoinHandle<Result<RecordSummary, RecordError>>>,
    when_full: WhenFull,
    dropped: usize,
    path: PathBuf,
    view_port: Option<u16>,
}

impl Recorder {
    /// Create `path` and write the metadata record `info`; `model` is the
    /// robot whose backbone and tip are drawn (the nominal model). Errors
    /// creating the file are returned here.
    pub fn create<M: KinematicModel + Send + 'static>(
        path: &Path,
        model: M,
        info: &RunInfo,
        options: RecorderOptions,
    ) -> Result<Self, RecordError> {
        Self::create_with(Some(path), None, model, info, options)
    }

    /// Record to `file` (if any) and serve the same channels live on
    /// `view` (if any; see [`view`](crate::view)), on the writer thread.
    pub fn create_with<M: KinematicModel + Send + 'static>(
        file: Option<&Path>,
        view: Option<&ViewOptions>,
        model: M,
        info: &RunInfo,
        options: RecorderOptions,
    ) -> Result<Self, RecordError> {
        let mut writer = SyncRecorder::create_with(file, view, model, info, options)?;
        let view_port = writer.view_port();
        let path = writer.path.clone();
        let queue = options.queue.max(1);
        let (tx, rx) = std::sync::mpsc::sync_channel::<ToWriter>(queue);
        let (free_tx, free) = std::sync::mpsc::sync_channel::<Box<Snapshot>>(queue + 2);
        // Buffers allocated up front, recycled by the writer.
        for _ in 0..queue.min(8) {
            let _ = free_tx.try_send(Box::default());
        }
        let thread = std::thread::Builder::new()
            .name("sinew-recorder".into())
            .spawn(move || {
                for m in rx {
                    match m {
                        ToWriter::Scenario(name) => writer.scenario(&name),
                        ToWriter::RunStarted(s, q0, n) => writer.run_started(&s, &q0, n),
                        ToWriter::Step(snap) => {
                            if let Some(log) = &snap.log {
                                writer.step(&StepView {
                                    k: snap.k,
                                    t: snap.t,
                                    dt: snap.dt,
                                    q: &snap.q,
                                    world_from_camera: &snap.wc,
                                    frames: &snap.frames,
                                    raw_t: &snap.raw_t,
                                    raw_p: &snap.raw_p,
                                    filtered: snap.filtered.as_ref(),
                                    forecast: &snap.forecast,
                                    trajectory: &snap.trajectory,
                                    report: snap.report.as_ref(),
                                    command: &snap.command,
                                    measured: &snap.measured,
                                    log,
                                });
                            }
                            let _ = free_tx.try_send(snap);
                        }
                        ToWriter::RunFinished(n) => writer.run_finished(n),
                    }
                }
                writer.finish()
            })
            .map_err(|source| RecordError::Create {
                path: path.clone(),
                source,
            })?;
        Ok(Recorder {
            tx: Some(tx),
            free,
            thread: Some(thread),
            when_full: options.when_full,
            dropped: 0,
            path,
            view_port,
        })
    }

    /// The live view's TCP port (when serving one).
    pub fn view_port(&self) -> Option<u16> {
        self.view_port
    }

    /// Steps dropped so far (queue full with [`WhenFull::Drop`]).
    pub fn dropped_steps(&self) -> usize {
        self.dropped
    }

    fn send(&mut self, m: ToWriter) -> Option<ToWriter> {
        let tx = self.tx.as_ref()?;
        match self.when_full {
            WhenFull::Block => tx.send(m).err().map(|e| e.0),
            WhenFull::Drop => match tx.try_send(m) {
                Ok(()) => None,
                Err(std::sync::mpsc::TrySendError::Full(m))
                | Err(std::sync::mpsc::TrySendError::Disconnected(m)) => Some(m),
            },
        }
    }

    /// Wait for the writer to write everything queued and close the file;
    /// the first error met while recording, if any.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        self.tx = None;
        let dropped = self.dropped;
        match self.thread.take().map(|h| h.join()) {
            Some(Ok(r)) => r.map(|s| RecordSummary {
                dropped_steps: dropped,
                ..s
            }),
            _ => Err(RecordError::Mcap {
                path: self.path.clone(),
                message: "the writer thread panicked".into(),
            }),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.thread.take() {
            let _ = h.join();
        }
    }
}

impl LoopObserver for Recorder {
    fn scenario(&mut self, name: &str) {
        // (Control messages always wait: they are rare and tiny.)
        if let Some(tx) = &self.tx {
            let _ = tx.send(ToWriter::Scenario(name.to_string()));
        }
    }

    fn run_started(&mut self, s: &LoopSettings, q0: &[f64], steps: usize) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(ToWriter::RunStarted(s.clone(), q0.to_vec(), steps));
        }
    }

    fn step(&mut self, v: &StepView<'_>) {
        let mut snap = self.free.try_recv().unwrap_or_default();
        snap.fill(v);
        if self.send(ToWriter::Step(snap)).is_some() {
            self.dropped += 1;
        }
    }

    fn run_finished(&mut self, n: usize) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(ToWriter::RunFinished(n));
        }
    }
}
