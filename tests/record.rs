//! Recording end to end: `simulate --record` read back with the `mcap`
//! crate's reader and protobuf decoding (not sinew's reader), checked
//! against `sinew fk`; `replay` of the recording reproduces its plans.

use foxglove::messages::{JointStates, SceneUpdate};
use prost::Message;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

fn sinew(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run sinew");
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn json(args: &[&str]) -> serde_json::Value {
    serde_json::from_str(&sinew(args)).expect("JSON output")
}

const PER_STEP: [&str; 12] = [
    "/target/raw",
    "/target/filtered",
    "/target/forecast",
    "/planner/plan",
    "/sinew/step",
    "/robot/command",
    "/robot/measured",
    "/robot/backbone",
    "/target/scene",
    "/camera/axes",
    "/tf",
    // (frames are counted against the steps' frame counts)
    "/camera/landmarks",
];

struct Msg {
    topic: String,
    log_time: u64,
    data: Vec<u8>,
}

fn read(path: &Path) -> (mcap::Summary, Vec<Msg>) {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let msgs = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            Msg {
                topic: m.channel.topic.clone(),
                log_time: m.log_time,
                data: m.data.into_owned(),
            }
        })
        .collect();
    (summary, msgs)
}

fn plans(msgs: &[Msg]) -> Vec<serde_json::Value> {
    msgs.iter()
        .filter(|m| m.topic == "/planner/plan")
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect()
}

#[test]
fn simulate_records_every_channel_and_replay_reproduces_the_plans() {
    let dir = std::env::temp_dir().join(format!("sinew-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("run.mcap");
    let f = file.to_str().unwrap();
    // Every scenario (the depth scenario has 8 runs), shortened.
    let sim = json(&[
        "simulate",
        "examples/paper.toml",
        "--duration-scale",
        "0.02",
        "--json",
        "--record",
        f,
    ]);
    let steps: u64 = sim["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["steps"].as_u64().unwrap())
        .sum();
    assert!(steps >= 30, "{steps} steps");

    let (summary, msgs) = read(&file);
    // Every channel with its schema.
    let expected = [
        ("/sinew/run", "sinew.Run", "json", "jsonschema"),
        (
            "/camera/landmarks",
            "sinew.LandmarkFrame",
            "json",
            "jsonschema",
        ),
        ("/target/raw", "sinew.RawTarget", "json", "jsonschema"),
        (
            "/target/filtered",
            "sinew.FilteredTarget",
            "json",
            "jsonschema",
        ),
        ("/target/forecast", "sinew.Forecast", "json", "jsonschema"),
        ("/planner/plan", "sinew.Plan", "json", "jsonschema"),
        ("/sinew/step", "sinew.Step", "json", "jsonschema"),
        (
            "/robot/command",
            "foxglove.JointStates",
            "protobuf",
            "protobuf",
        ),
        (
            "/robot/measured",
            "foxglove.JointStates",
            "protobuf",
            "protobuf",
        ),
        (
            "/robot/backbone",
            "foxglove.SceneUpdate",
            "protobuf",
            "protobuf",
        ),
        (
            "/target/scene",
            "foxglove.SceneUpdate",
            "protobuf",
            "protobuf",
        ),
        (
            "/camera/axes",
            "foxglove.SceneUpdate",
            "protobuf",
            "protobuf",
        ),
        ("/tf", "foxglove.FrameTransforms", "protobuf", "protobuf"),
    ];
    let channels: BTreeMap<&str, _> = summary
        .channels
        .values()
        .map(|c| (c.topic.as_str(), c.clone()))
        .collect();
    assert_eq!(channels.len(), expected.len(), "{:?}", channels.keys());
    for (topic, schema, enc, schema_enc) in expected {
        let c = channels
            .get(topic)
            .unwrap_or_else(|| panic!("no channel {topic}"));
        let s = c
            .schema
            .as_ref()
            .unwrap_or_else(|| panic!("{topic}: no schema"));
        assert_eq!(s.name, schema, "{topic}");
        assert_eq!(c.message_encoding, enc, "{topic}");
        assert_eq!(s.encoding, schema_enc, "{topic}");
        if schema_enc == "protobuf" {
            // A FileDescriptorSet that defines the message.
            let set = prost_types::FileDescriptorSet::decode(&s.data[..]).unwrap();
            let short = schema.trim_start_matches("foxglove.");
            assert!(
                set.file.iter().any(|f| f.package() == "foxglove"
                    && f.message_type.iter().any(|m| m.name() == short)),
                "{topic}: the descriptor lacks {schema}"
            );
        } else {
            let v: serde_json::Value = serde_json::from_slice(&s.data).unwrap();
            assert_eq!(v["type"], "object", "{topic}");
        }
    }
    // Message counts: one per step on every per-step channel, one per run.
    let count = |t: &str| msgs.iter().filter(|m| m.topic == t).count() as u64;
    let step_msgs: Vec<serde_json::Value> = msgs
        .iter()
        .filter(|m| m.topic == "/sinew/step")
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    let frames: u64 = step_msgs
        .iter()
        .map(|s| s["frames"].as_u64().unwrap())
        .sum();
    for t in PER_STEP {
        let want = if t == "/camera/landmarks" {
            frames
        } else {
            steps
        };
        assert_eq!(count(t), want, "{t}");
    }
    assert!(frames > 0);
    assert_eq!(count("/sinew/run"), 8 + 4, "8 depth runs + 4 scenarios");
    // The summary's statistics agree with what was read.
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count, msgs.len() as u64);
    // Timestamps strictly increase per channel.
    let mut last: BTreeMap<&str, u64> = BTreeMap::new();
    for m in &msgs {
        if let Some(prev) = last.insert(&m.topic, m.log_time) {
            assert!(
                m.log_time > prev,
                "{}: {} after {prev}",
                m.topic,
                m.log_time
            );
        }
    }
    // Every decoded backbone's tip equals `sinew fk` of the measured
    // configuration recorded at the same time.
    let measured: BTreeMap<u64, Vec<f64>> = msgs
        .iter()
        .filter(|m| m.topic == "/robot/measured")
        .map(|m| {
            let js = JointStates::decode(&m.data[..]).unwrap();
            (
                m.log_time,
                js.joints.iter().map(|j| j.position.unwrap()).collect(),
            )
        })
        .collect();
    let mut checked = 0;
    for m in msgs.iter().filter(|m| m.topic == "/robot/backbone") {
        let scene = SceneUpdate::decode(&m.data[..]).unwrap();
        let lines = &scene.entities[0].lines;
        assert_eq!(lines.len(), 3, "one line strip per segment");
        for w in lines.windows(2) {
            // Segments join: each strip starts where the previous ended.
            let (a, b) = (w[0].points.last().unwrap(), &w[1].points[0]);
            assert!((a.x - b.x).abs() + (a.y - b.y).abs() + (a.z - b.z).abs() < 1e-12);
        }
        let tip = lines[2].points.last().unwrap();
        let q = &measured[&m.log_time];
        let q_text: Vec<String> = q.iter().map(|v| format!("{v:?}")).collect();
        let fk = json(&[
            "fk",
            "examples/paper.toml",
            "--json",
            "--q",
            &q_text.join(","),
        ]);
        let p: Vec<f64> = fk["tip_position"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let d = ((tip.x - p[0]).powi(2) + (tip.y - p[1]).powi(2) + (tip.z - p[2]).powi(2)).sqrt();
        assert!(
            d <= 1e-9,
            "t = {} ns: backbone tip {tip:?} vs fk {p:?}",
            m.log_time
        );
        checked += 1;
    }
    assert_eq!(checked, steps);

    // Replay reproduces the recorded plans (its own comparison and the
    // plans it records, compared here).
    let again = dir.join("replay.mcap");
    let r = json(&["replay", f, "--json", "--record", again.to_str().unwrap()]);
    assert_eq!(r["plans_compared"].as_u64(), Some(steps));
    assert!(r["max_tip_difference_m"].as_f64().unwrap() <= 1e-9, "{r}");
    assert_eq!(r["status_changed"], 0);
    // The same tables as simulate (errors and counts; the planning times differ).
    for (a, b) in sim["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .zip(r["scenarios"].as_array().unwrap())
    {
        for key in [
            "name",
            "steps",
            "error_cm",
            "true_error_cm",
            "violations",
            "relaxed_steps",
            "dropped_frames",
        ] {
            assert_eq!(a[key], b[key], "{key}");
        }
    }
    let (_, replayed) = read(&again);
    let (p0, p1) = (plans(&msgs), plans(&replayed));
    assert_eq!(p0.len(), p1.len());
    let mut worst: f64 = 0.0;
    for (a, b) in p0.iter().zip(&p1) {
        for (ta, tb) in a["tips"]
            .as_array()
            .unwrap()
            .iter()
            .zip(b["tips"].as_array().unwrap())
        {
            for i in 0..3 {
                worst = worst.max((ta[i].as_f64().unwrap() - tb[i].as_f64().unwrap()).abs());
            }
        }
    }
    assert!(worst <= 1e-9, "replayed plan tips differ by {worst} m");

    // The figures: Fig. 6, Fig. 7 and the snapshots per scenario, SVG and PNG.
    let figs = dir.join("figures");
    let listed = sinew(&["report", f, "--out", figs.to_str().unwrap()]);
    for s in sim["scenarios"].as_array().unwrap() {
        let name = s["name"].as_str().unwrap();
        for kind in ["target", "tracking", "snapshots"] {
            for ext in ["svg", "png"] {
                let p = figs.join(format!("{name}-{kind}.{ext}"));
                assert!(listed.contains(p.to_str().unwrap()), "{listed}");
                let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                match ext {
                    "png" => assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", p.display()),
                    _ => assert!(
                        String::from_utf8_lossy(&bytes).contains("<polyline"),
                        "{}",
                        p.display()
                    ),
                }
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn replay_of_a_file_that_is_not_a_recording_fails_with_a_message() {
    let dir = std::env::temp_dir().join(format!("sinew-record-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, b"not an mcap file").unwrap();
    for cmd in ["replay", "report"] {
        let mut args = vec![cmd, bad.to_str().unwrap()];
        if cmd == "report" {
            args.extend(["--out", dir.to_str().unwrap()]);
        }
        let o = Command::new(env!("CARGO_BIN_EXE_sinew"))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{cmd}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("bad.mcap") && err.contains("MCAP"),
            "{cmd}: {err}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
