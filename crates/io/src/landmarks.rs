//! MediaPipe Hands output as JSON lines, one frame a line (schema in the
//! README). A malformed line is skipped with a warning that names its line
//! number and the reason; the stream goes on.

use serde::Deserialize;
use std::io::BufRead;

pub use sinew_vision::frame::{Frame, Hand, LANDMARKS};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHand {
    handedness: String,
    score: f64,
    landmarks: Vec<[f64; 3]>,
    world_landmarks: Option<Vec<[f64; 3]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFrame {
    t: f64,
    width: i64,
    height: i64,
    #[serde(default)]
    hands: Vec<RawHand>,
    q: Option<Vec<f64>>,
}

fn points(v: &[[f64; 3]], what: &str) -> Result<[[f64; 3]; LANDMARKS], String> {
    if v.len() != LANDMARKS {
        return Err(format!("{what}: needs {LANDMARKS} points, got {}", v.len()));
    }
    if let Some(i) = v.iter().position(|p| p.iter().any(|x| !x.is_finite())) {
        return Err(format!("{what}[{i}]: not finite"));
    }
    let mut out = [[0.0; 3]; LANDMARKS];
    out.copy_from_slice(v);
    Ok(out)
}

/// Parse one line (without checking time order).
pub fn parse_line(line: &str) -> Result<Frame, String> {
    let raw: RawFrame = serde_json::from_str(line).map_err(|e| format!("bad JSON: {e}"))?;
    if !raw.t.is_finite() {
        return Err("`t` is not finite".into());
    }
    let px = |v: i64, k: &str| match u32::try_from(v) {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(format!("`{k}` must be a positive pixel count, got {v}")),
    };
    let (width, height) = (px(raw.width, "width")?, px(raw.height, "height")?);
    let mut hands = Vec::with_capacity(raw.hands.len());
    for (i, h) in raw.hands.iter().enumerate() {
        let right = match h.handedness.as_str() {
            "Right" | "right" => true,
            "Left" | "left" => false,
            other => {
                return Err(format!(
                    "hands[{i}].handedness: expected \"Left\" or \"Right\", got {other:?}"
                ))
            }
        };
        if !(h.score.is_finite() && (0.0..=1.0).contains(&h.score)) {
            return Err(format!(
                "hands[{i}].score must lie in [0, 1], got {}",
                h.score
            ));
        }
        let landmarks = points(&h.landmarks, &format!("hands[{i}].landmarks"))?;
        let world_landmarks = h
            .world_landmarks
            .as_deref()
            .map(|w| points(w, &format!("hands[{i}].world_landmarks")))
            .transpose()?;
        hands.push(Hand {
            right,
            score: h.score,
            landmarks,
            world_landmarks,
        });
    }
    if let Some(q) = &raw.q {
        if q.iter().any(|v| !v.is_finite()) {
            return Err("`q` is not finite".into());
        }
    }
    Ok(Frame {
        t: raw.t,
        width,
        height,
        hands,
        q: raw.q,
    })
}

/// A skipped line.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    /// 1-based line number.
    pub line: usize,
    /// Why it was skipped.
    pub reason: String,
}

/// Reads frames from JSON lines, skipping (and recording) bad ones:
/// malformed JSON, wrong landmark counts, non-finite numbers, zero image
/// size, and time stamps that do not increase.
pub struct LandmarkReader<R> {
    input: R,
    line: usize,
    last_t: f64,
    buf: String,
    /// Lines skipped so far.
    pub skipped: Vec<Skipped>,
}

impl<R: BufRead> LandmarkReader<R> {
    /// A reader over `input`.
    pub fn new(input: R) -> Self {
        LandmarkReader {
            input,
            line: 0,
            last_t: f64::NEG_INFINITY,
            buf: String::new(),
            skipped: Vec::new(),
        }
    }
}

impl<R: BufRead> Iterator for LandmarkReader<R> {
    type Item = Frame;

    fn next(&mut self) -> Option<Frame> {
        loop {
            self.buf.clear();
            match self.input.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(e) => {
                    self.line += 1;
                    self.skipped.push(Skipped {
                        line: self.line,
                        reason: format!("cannot read: {e}"),
                    });
                    continue;
                }
            }
            self.line += 1;
            let text = self.buf.trim();
            if text.is_empty() {
                continue;
            }
            match parse_line(text) {
                Ok(f) if f.t <= self.last_t => self.skipped.push(Skipped {
                    line: self.line,
                    reason: format!(
                        "time stamp {} does not increase (previous {})",
                        f.t, self.last_t
                    ),
                }),
                Ok(f) => {
                    self.last_t = f.t;
                    return Some(f);
                }
                Err(reason) => self.skipped.push(Skipped {
                    line: self.line,
                    reason,
                }),
            }
        }
    }
}

/// Write one frame as a JSON line (the schema the reader accepts).
pub fn frame_json(f: &Frame) -> String {
    let hands: Vec<serde_json::Value> = f
        .hands
        .iter()
        .map(|h| {
            let mut v = serde_json::json!({
                "handedness": if h.right { "Right" } else { "Left" },
                "score": h.score,
                "landmarks": h.landmarks.to_vec(),
            });
            if let Some(w) = &h.world_landmarks {
                v["world_landmarks"] = serde_json::json!(w.to_vec());
            }
            v
        })
        .collect();
    let mut v = serde_json::json!({"t": f.t, "width": f.width, "height": f.height, "hands": hands});
    if let Some(q) = &f.q {
        v["q"] = serde_json::json!(q);
    }
    v.to_string()
}
