//! What each fuzzed input goes through, in-process, exactly as the CLI
//! commands do: a configuration through `Config::from_str` (`check`), the
//! forward kinematics (`fk`) and, for some, a short simulation
//! (`simulate`); a window through `WindowFile::from_str` and the planner
//! (`plan`); a landmark stream through the reader, the intent pipeline and
//! Table I's statistics (`filter`). An input that is rejected with an error
//! is fine; a panic, or a non-finite number in the result of an accepted
//! input, is a defect ([`Defect`]).

use crate::mutate::{apply, damage, write_json, write_toml, ByteEdit, Edit};
use serde_json::Value;
use sinew_core::planner::Planner;
use sinew_core::KinematicModel;
use sinew_io::config::Config;
use sinew_io::landmarks::LandmarkReader;
use sinew_io::WindowFile;
use sinew_sim::metrics::{reduction_pct, MotionAccumulator};
use sinew_vision::intent::IntentPipeline;
use std::path::Path;

/// A defect: what was not finite, or what else went wrong.
pub type Defect = String;

/// How an input fared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Rejected with an error message (as the CLI would, exit 2).
    Rejected,
    /// Accepted and its results were checked.
    Accepted,
    /// Accepted, and also planned / simulated (the expensive part ran).
    Exercised,
}

/// The seed documents mutations start from: the repository's own files.
pub struct Corpus {
    /// Configurations (TOML trees).
    pub configs: Vec<Value>,
    /// Windows (JSON trees) for the paper robot.
    pub windows: Vec<Value>,
    /// Landmark frames (JSON trees), consecutive, from the circle fixture.
    pub frames: Vec<Value>,
    /// The paper robot's configuration (windows are planned for it).
    pub paper: Config,
    /// The circle fixture's configuration (streams are filtered with it).
    pub circle: Config,
}

const CONFIGS: &[&str] = &[
    include_str!("../../../examples/paper.toml"),
    include_str!("../../../examples/robot-2seg.toml"),
    include_str!("../../../examples/robot-4seg.toml"),
    include_str!("../../../examples/tool.toml"),
    include_str!("../../../tests/data/circle_yz.toml"),
    include_str!("../../../examples/scenes.toml"),
];
/// Where a mutated configuration is said to be read from: beside the
/// examples, so `examples/scenes.toml`'s `csv = "scenes-path.csv"` (and a
/// mutated path) is read relative to the examples folder.
const CONFIG_FILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/fuzz.toml");
const WINDOW: &str = include_str!("../../../examples/window.json");
const IPOPT_WINDOWS: &str = include_str!("../../../tests/data/windows_ipopt.json");
const STREAM: &str = include_str!("../../../tests/data/circle_yz.jsonl");

impl Corpus {
    /// Parse the seed files (they are the repository's; a failure here is a
    /// broken checkout, so it panics).
    pub fn load() -> Corpus {
        let configs = CONFIGS
            .iter()
            .map(|t| toml::from_str::<Value>(t).expect("seed config"))
            .collect();
        let mut windows = vec![serde_json::from_str::<Value>(WINDOW).expect("seed window")];
        let ipopt: Value = serde_json::from_str(IPOPT_WINDOWS).expect("seed windows");
        if let Some(cases) = ipopt["cases"].as_array() {
            windows.extend(cases.iter().map(|c| c["window"].clone()));
        }
        let frames = STREAM
            .lines()
            .map(|l| serde_json::from_str::<Value>(l).expect("seed frame"))
            .collect();
        let paper = Config::from_str(CONFIGS[0], Path::new("paper.toml")).expect("paper");
        let circle = Config::from_str(CONFIGS[4], Path::new("circle_yz.toml")).expect("circle");
        Corpus {
            configs,
            windows,
            frames,
            paper,
            circle,
        }
    }
}

fn finite(what: &str, v: impl IntoIterator<Item = f64>) -> Result<(), Defect> {
    match v.into_iter().find(|x| !x.is_finite()) {
        Some(x) => Err(format!("{what} is {x}")),
        None => Ok(()),
    }
}

/// One mutated configuration through `check`, `fk` and (with `simulate`)
/// two steps per run of its first scenario.
pub fn config(
    c: &Corpus,
    base: usize,
    edits: &[Edit],
    bytes: Option<ByteEdit>,
    simulate: bool,
) -> Result<Outcome, Defect> {
    let mut tree = c.configs[base % c.configs.len()].clone();
    apply(&mut tree, edits);
    let Some(text) = write_toml(&tree) else {
        return Ok(Outcome::Rejected);
    };
    let text = match bytes {
        Some(b) => damage(text.as_bytes(), &b),
        None => text.into_bytes(),
    };
    // (`check` reads a file as UTF-8: invalid UTF-8 is its error.)
    let Ok(text) = std::str::from_utf8(&text) else {
        return Ok(Outcome::Rejected);
    };
    let Ok(cfg) = Config::from_str(text, Path::new(CONFIG_FILE)) else {
        return Ok(Outcome::Rejected);
    };
    // `check`'s summary.
    let r = &cfg.robot;
    finite("backbone length", [r.backbone_length()])?;
    for s in r.pcc().segment_specs() {
        finite(
            "segment spec",
            [s.length, s.kappa_max, s.tendon_travel, s.max_bending_rate],
        )?;
    }
    // `fk` at the straight pose and at a bent one inside the accepted range.
    let n = r.dof();
    let seed = edits.first().map_or(0, |e| e.param);
    for q in [
        vec![0.0; n],
        (0..n)
            .map(|i| ((seed >> (i % 60)) & 0xff) as f64 / 255.0 * 200.0 - 100.0)
            .collect::<Vec<_>>(),
    ] {
        if let Ok(t) = r.tip_pose(&q) {
            finite("fk tip pose", t.to_homogeneous().iter().copied())?;
        }
        if let Ok(planes) = r.pcc().curvature_and_plane(&q) {
            finite("fk curvature", planes.iter().flat_map(|(k, b)| [*k, *b]))?;
        }
        if let Ok(lengths) = r.pcc().tendon_lengths(&q) {
            finite("fk tendon lengths", lengths.iter().flatten().copied())?;
        }
    }
    // `check`'s scenario lines: a path's peak speed.
    for sc in &cfg.scenarios {
        if let sinew_io::scenario::Motion::Path(w) = &sc.motion {
            finite("path peak speed", [w.peak_speed()])?;
            finite(
                "path position",
                w.position(0.5 * w.end_time()).iter().copied(),
            )?;
        }
    }
    if !simulate {
        return Ok(Outcome::Accepted);
    }
    // (Any scenario, by the first edit's parameter: the events of
    // examples/scenes.toml's later ones are simulated too.)
    if cfg.scenarios.is_empty() {
        return Ok(Outcome::Accepted);
    }
    let sc = &cfg.scenarios[seed as usize % cfg.scenarios.len()];
    // Two steps per run: the shortest the simulator runs.
    let solver = cfg.simulation.solver.clone();
    match sinew_sim::run(&cfg, sc, &solver, 1, 1e-12, &mut |_, _| {}) {
        Err(_) => Ok(Outcome::Accepted),
        Ok(res) => {
            finite("plan time", res.plan_time_us)?;
            for v in [res.error_cm, res.true_error_cm].into_iter().flatten() {
                finite("error_cm", v)?;
            }
            finite(
                "relative / angular",
                [res.relative_error_pct, res.avg_angular_velocity_deg_s]
                    .into_iter()
                    .flatten(),
            )?;
            if let Some((raw, f)) = &res.filter {
                for s in [raw, f, &reduction_pct(raw, f)] {
                    finite(
                        "Table I",
                        s.iter()
                            .flat_map(|a| [a.avg_speed, a.speed_std, a.max_velocity_change]),
                    )?;
                }
            }
            Ok(Outcome::Exercised)
        }
    }
}

/// The planning time budget the fuzzer allows one window (a file's larger
/// budget is cut to this, for throughput; its validation ran first).
pub const FUZZ_BUDGET_MS: f64 = 20.0;

/// One mutated window through `plan` (with `plan`: parse, validate, plan
/// with the file's backend or `stage`/`banded` by `alt`; without: parse and
/// validate only).
pub fn window(
    c: &Corpus,
    base: usize,
    edits: &[Edit],
    bytes: Option<ByteEdit>,
    plan: bool,
    alt: bool,
) -> Result<Outcome, Defect> {
    let mut tree = c.windows[base % c.windows.len()].clone();
    apply(&mut tree, edits);
    let text = write_json(&tree, base & 1 == 0);
    let text = match bytes {
        Some(b) => damage(text.as_bytes(), &b),
        None => text.into_bytes(),
    };
    let Ok(text) = std::str::from_utf8(&text) else {
        return Ok(Outcome::Rejected);
    };
    let robot = c.paper.robot.clone();
    let Ok(file) = WindowFile::from_str(text, Path::new("fuzz.json"), robot.dof()) else {
        return Ok(Outcome::Rejected);
    };
    if !plan {
        return Ok(Outcome::Accepted);
    }
    // As `sinew plan` does.
    let name = file
        .solver
        .backend
        .as_deref()
        .unwrap_or(if alt { "banded" } else { "stage" });
    let Some(backend) = sinew_solvers::by_name(name) else {
        return Ok(Outcome::Accepted);
    };
    let Ok(mut settings) = file.solver.settings() else {
        return Ok(Outcome::Accepted);
    };
    let cap = std::time::Duration::from_secs_f64(FUZZ_BUDGET_MS * 1e-3);
    settings.time_budget = Some(settings.time_budget.map_or(cap, |b| b.min(cap)));
    let horizon = file.window.horizon();
    let Ok(terms) = sinew_core::terms::paper(&robot, &file.weights) else {
        return Ok(Outcome::Accepted);
    };
    let mut builder = Planner::builder(robot, backend)
        .horizon(horizon)
        .settings(settings)
        .terms(terms);
    for h in file.tip_halfspaces {
        builder = builder.constraint(Box::new(h));
    }
    let Ok(mut planner) = builder.build() else {
        return Ok(Outcome::Accepted);
    };
    let Ok(report) = planner.plan(&file.window) else {
        return Ok(Outcome::Exercised);
    };
    if let Some((field, v)) = report.first_non_finite() {
        return Err(format!(
            "plan `{field}` is {v} (status {})",
            report.status.as_str()
        ));
    }
    for i in 0..=horizon {
        finite(&format!("plan node {i}"), planner.node(i).iter().copied())?;
    }
    Ok(Outcome::Exercised)
}

/// A mutated landmark stream: `len` consecutive fixture frames from
/// `start`, each edit applied to the frame it picks, some lines replaced
/// by garbage, then through `filter` (an odd `start` with
/// `examples/paper.toml`'s filter, the Ornstein–Uhlenbeck velocity; an even
/// one with the circle fixture's, constant velocity).
pub fn stream(
    c: &Corpus,
    start: usize,
    len: usize,
    edits: &[(usize, Edit)],
    bytes: Option<ByteEdit>,
) -> Result<(Outcome, usize), Defect> {
    let len = len.clamp(1, 64);
    let mut frames: Vec<Value> = (0..len)
        .map(|k| c.frames[(start + k) % c.frames.len()].clone())
        .collect();
    for (which, e) in edits {
        apply(&mut frames[which % len], std::slice::from_ref(e));
    }
    let mut text = Vec::new();
    for f in &frames {
        text.extend_from_slice(write_json(f, false).as_bytes());
        text.push(b'\n');
    }
    if let Some(b) = bytes {
        text = damage(&text, &b);
    }
    let cfg = &c.circle;
    let Some(camera) = cfg.camera.clone() else {
        return Err("the circle fixture has no camera".into());
    };
    let mut reader = LandmarkReader::new(&text[..]);
    let estimator = if start % 2 == 1 {
        c.paper.estimator
    } else {
        cfg.estimator
    };
    let mut pipeline = IntentPipeline::new(camera, cfg.vision, estimator);
    let q0 = vec![0.0; cfg.robot.dof()];
    let (mut raw, mut filt) = (MotionAccumulator::default(), MotionAccumulator::default());
    let mut accepted = 0;
    for frame in reader.by_ref() {
        accepted += 1;
        let r = pipeline.process(&frame, &cfg.robot, &q0);
        if let Some(p) = r.raw {
            finite("raw palm", p.iter().copied())?;
            raw.push(r.t, p);
        }
        if let Some(s) = r.filtered {
            finite(
                "filtered state",
                s.position.iter().chain(s.velocity.iter()).copied(),
            )?;
            filt.push(r.t, s.position);
        }
    }
    if reader.skipped.len() > sinew_io::landmarks::KEPT_MESSAGES {
        return Err("the reader kept more messages than it may".into());
    }
    if let (Some(a), Some(b)) = (raw.stats(), filt.stats()) {
        for s in [a, b, reduction_pct(&a, &b)] {
            finite(
                "Table I",
                s.iter()
                    .flat_map(|x| [x.avg_speed, x.speed_std, x.max_velocity_change]),
            )?;
        }
    }
    let lines = reader.skipped_lines() + accepted;
    Ok((
        if accepted > 0 {
            Outcome::Accepted
        } else {
            Outcome::Rejected
        },
        lines,
    ))
}
