//! MediaPipe Hands output as JSON lines, one frame a line (schema in the
//! README). A malformed line is skipped with a warning that names its line
//! number and the reason; the stream goes on. Memory stays bounded: lines
//! longer than [`MAX_LINE_BYTES`] are skipped unread, skipped lines are
//! counted and only the first [`KEPT_MESSAGES`] reasons kept; an I/O error
//! ends the stream ([`LandmarkReader::error`]).

use serde::Deserialize;
use std::io::BufRead;

pub use sinew_vision::frame::{Frame, Hand, LANDMARKS};

/// Longest accepted line [bytes] (a frame with two hands is ~5 kB).
pub const MAX_LINE_BYTES: usize = 1 << 20;
/// Skip reasons kept by a [`LandmarkReader`] (later skips are only counted).
pub const KEPT_MESSAGES: usize = 20;
/// Smallest accepted time between frames [s] (a 1 MHz camera).
pub const MIN_FRAME_INTERVAL: f64 = 1e-6;
/// Largest accepted |time stamp| [s].
pub const MAX_TIME_STAMP: f64 = 1e12;
/// Largest accepted |coordinate| of a landmark (image landmarks in image
/// widths, world landmarks in m).
pub const MAX_LANDMARK: f64 = 1e3;
/// Largest accepted number of hands in a frame.
pub const MAX_HANDS: usize = 16;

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
    if let Some(i) = v
        .iter()
        .position(|p| p.iter().any(|x| x.abs() > MAX_LANDMARK))
    {
        return Err(format!(
            "{what}[{i}]: a coordinate beyond ±{MAX_LANDMARK}, got {:?}",
            v[i]
        ));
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
    if raw.t.abs() > MAX_TIME_STAMP {
        return Err(format!(
            "`t` must lie within ±{MAX_TIME_STAMP} s, got {:?}",
            raw.t
        ));
    }
    if raw.hands.len() > MAX_HANDS {
        return Err(format!(
            "`hands`: at most {MAX_HANDS} hands, got {}",
            raw.hands.len()
        ));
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
        let max = sinew_core::window::MAX_CONFIGURATION;
        if let Some(i) = q.iter().position(|v| v.abs() > max) {
            return Err(format!(
                "`q[{i}]` must lie in [-{max}, {max}] rad, got {:?}",
                q[i]
            ));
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

/// Reads frames from JSON lines, skipping (and counting) bad ones:
/// malformed JSON or UTF-8, lines longer than [`MAX_LINE_BYTES`], wrong
/// landmark counts, non-finite or out-of-range numbers, zero image size, and
/// time stamps that do not increase by at least [`MIN_FRAME_INTERVAL`]. An
/// I/O error ends the stream and is kept in [`error`](Self::error). Memory
/// is bounded whatever the input.
pub struct LandmarkReader<R> {
    input: R,
    line: usize,
    last_t: f64,
    buf: Vec<u8>,
    skipped_lines: usize,
    /// The first [`KEPT_MESSAGES`] skipped lines (all are counted in
    /// [`skipped_lines`](Self::skipped_lines)).
    pub skipped: Vec<Skipped>,
    /// The I/O error that ended the stream, if one did.
    pub error: Option<String>,
}

impl<R: BufRead> LandmarkReader<R> {
    /// A reader over `input`.
    pub fn new(input: R) -> Self {
        LandmarkReader {
            input,
            line: 0,
            last_t: f64::NEG_INFINITY,
            buf: Vec::new(),
            skipped_lines: 0,
            skipped: Vec::new(),
            error: None,
        }
    }

    /// Lines skipped so far.
    pub fn skipped_lines(&self) -> usize {
        self.skipped_lines
    }

    fn skip(&mut self, reason: impl FnOnce() -> String) {
        self.skipped_lines += 1;
        if self.skipped.len() < KEPT_MESSAGES {
            self.skipped.push(Skipped {
                line: self.line,
                reason: reason(),
            });
        }
    }

    /// Read one line into `buf` (without its newline), at most
    /// [`MAX_LINE_BYTES`]: `Ok(None)` at the end, `Ok(Some(true))` for a line
    /// that was too long (the rest of it is read and dropped).
    fn read_line(&mut self) -> std::io::Result<Option<bool>> {
        use std::io::Read;
        self.buf.clear();
        let limit = MAX_LINE_BYTES as u64 + 1;
        let n = (&mut self.input)
            .take(limit)
            .read_until(b'\n', &mut self.buf)?;
        if n == 0 {
            return Ok(None);
        }
        if self.buf.last() == Some(&b'\n') {
            self.buf.pop();
            return Ok(Some(false));
        }
        if self.buf.len() <= MAX_LINE_BYTES {
            return Ok(Some(false)); // the last line, without a newline
        }
        // Too long: drop the rest of the line chunk by chunk.
        self.buf.clear();
        loop {
            let chunk = self.input.fill_buf()?;
            if chunk.is_empty() {
                return Ok(Some(true));
            }
            match chunk.iter().position(|&b| b == b'\n') {
                Some(i) => {
                    self.input.consume(i + 1);
                    return Ok(Some(true));
                }
                None => {
                    let k = chunk.len();
                    self.input.consume(k);
                }
            }
        }
    }
}

impl<R: BufRead> Iterator for LandmarkReader<R> {
    type Item = Frame;

    fn next(&mut self) -> Option<Frame> {
        if self.error.is_some() {
            return None;
        }
        loop {
            let too_long = loop {
                match self.read_line() {
                    Ok(None) => return None,
                    Ok(Some(long)) => break long,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(e) => {
                        self.error = Some(format!("cannot read after line {}: {e}", self.line));
                        return None;
                    }
                }
            };
            self.line += 1;
            if too_long {
                self.skip(|| format!("line longer than {MAX_LINE_BYTES} bytes"));
                continue;
            }
            let text = match std::str::from_utf8(&self.buf) {
                Ok(t) => t.trim(),
                Err(e) => {
                    self.skip(|| format!("not UTF-8: {e}"));
                    continue;
                }
            };
            if text.is_empty() {
                continue;
            }
            match parse_line(text) {
                Ok(f) if !(f.t - self.last_t >= MIN_FRAME_INTERVAL) => {
                    let last = self.last_t;
                    self.skip(|| {
                        format!(
                            "time stamp {} does not increase by at least {MIN_FRAME_INTERVAL} s (previous {last})",
                            f.t
                        )
                    })
                }
                Ok(f) => {
                    self.last_t = f.t;
                    return Some(f);
                }
                Err(reason) => self.skip(|| reason),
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
