//! The closed loop's ports: where landmark frames come from
//! ([`FrameSource`]) and where configuration commands go ([`CommandSink`]),
//! with the adapters for files and streams. The simulator (`sinew-sim`)
//! provides a synthetic hand and a simulated robot behind the same traits; a
//! live run puts a camera stream and tendon hardware there.

use crate::landmarks::{Frame, LandmarkReader};
use nalgebra::Isometry3;
use std::collections::VecDeque;
use std::io::{BufRead, Write};

/// Where landmark frames come from.
pub trait FrameSource {
    /// The camera is at `world_from_camera` (robot at `q`) at time `t` [s]:
    /// push every frame that has arrived by `t` into `out`. (A recorded or
    /// live source ignores the pose; a synthetic one renders from it.)
    fn poll(&mut self, t: f64, world_from_camera: &Isometry3<f64>, q: &[f64], out: &mut Vec<Frame>);
    /// Frames lost so far (no detection, or unreadable).
    fn dropped(&self) -> usize;
    /// Frames so far in which the hand was out of the camera's view (not
    /// detected), and of those, the ones with the palm centre outside the
    /// image; `None` when the source cannot know (a recording, a live
    /// camera).
    fn out_of_view(&self) -> Option<(usize, usize)> {
        None
    }
    /// Frames so far in which the scene hid the hand (an occlusion burst;
    /// counted in [`dropped`](Self::dropped) too), and frames that showed a
    /// second hand; `None` when the source cannot know.
    fn scene_frames(&self) -> Option<(usize, usize)> {
        None
    }
}

/// Where configuration commands go.
pub trait CommandSink {
    /// Apply the configuration command `u` [rad] for the next `dt` seconds.
    fn apply(&mut self, u: &[f64], dt: f64);
    /// The measured configuration [rad].
    fn state(&self) -> &[f64];
}

impl<T: FrameSource + ?Sized> FrameSource for &mut T {
    fn poll(&mut self, t: f64, w: &Isometry3<f64>, q: &[f64], out: &mut Vec<Frame>) {
        (**self).poll(t, w, q, out)
    }
    fn dropped(&self) -> usize {
        (**self).dropped()
    }
    fn out_of_view(&self) -> Option<(usize, usize)> {
        (**self).out_of_view()
    }
    fn scene_frames(&self) -> Option<(usize, usize)> {
        (**self).scene_frames()
    }
}

impl<T: CommandSink + ?Sized> CommandSink for &mut T {
    fn apply(&mut self, u: &[f64], dt: f64) {
        (**self).apply(u, dt)
    }
    fn state(&self) -> &[f64] {
        (**self).state()
    }
}

/// Frames replayed from a landmark stream (JSON lines, the README's schema)
/// at their recorded times: a frame with time stamp `t_f` is delivered at the
/// first poll with `t ≥ t_f − offset` (`offset` = the first frame's time, so a
/// recording starts at loop time 0). Bad lines are skipped and counted by the
/// reader; frames without a hand count as dropped.
pub struct ReplaySource<R: BufRead> {
    reader: LandmarkReader<R>,
    pending: VecDeque<Frame>,
    offset: Option<f64>,
    dropped: usize,
    done: bool,
}

impl<R: BufRead> ReplaySource<R> {
    /// Replay `input`.
    pub fn new(input: R) -> Self {
        ReplaySource {
            reader: LandmarkReader::new(input),
            pending: VecDeque::new(),
            offset: None,
            dropped: 0,
            done: false,
        }
    }

    /// The underlying reader (skipped-line counts and messages).
    pub fn reader(&self) -> &LandmarkReader<R> {
        &self.reader
    }

    /// Whether the stream has ended and every frame was delivered.
    pub fn finished(&self) -> bool {
        self.done && self.pending.is_empty()
    }
}

impl<R: BufRead> FrameSource for ReplaySource<R> {
    fn poll(&mut self, t: f64, _: &Isometry3<f64>, _: &[f64], out: &mut Vec<Frame>) {
        loop {
            if self.pending.is_empty() && !self.done {
                match self.reader.next() {
                    Some(f) => self.pending.push_back(f),
                    None => self.done = true,
                }
            }
            let Some(front) = self.pending.front() else {
                return;
            };
            let offset = *self.offset.get_or_insert(front.t);
            if front.t - offset > t + 1e-9 {
                return;
            }
            if let Some(mut f) = self.pending.pop_front() {
                if f.hands.is_empty() {
                    self.dropped += 1;
                }
                f.t -= offset;
                out.push(f);
            }
        }
    }

    fn dropped(&self) -> usize {
        self.dropped + self.reader.skipped_lines()
    }
}

/// Commands written as JSON lines `{"t": …, "dt": …, "u": […]}` to a writer
/// (a file, a pipe to a motor driver); the measured state is taken to be the
/// last command (an ideal actuator). A write error is kept and stops further
/// writes; [`error`](Self::error) reports it.
pub struct JsonlCommandSink<W: Write> {
    out: W,
    q: Vec<f64>,
    t: f64,
    error: Option<std::io::Error>,
}

impl<W: Write> JsonlCommandSink<W> {
    /// A sink starting at configuration `q0` [rad].
    pub fn new(out: W, q0: &[f64]) -> Self {
        JsonlCommandSink {
            out,
            q: q0.to_vec(),
            t: 0.0,
            error: None,
        }
    }

    /// The first write error, if any.
    pub fn error(&self) -> Option<&std::io::Error> {
        self.error.as_ref()
    }

    /// The writer back.
    pub fn into_inner(self) -> W {
        self.out
    }
}

impl<W: Write> CommandSink for JsonlCommandSink<W> {
    fn apply(&mut self, u: &[f64], dt: f64) {
        if self.error.is_none() {
            let line = serde_json::json!({"t": self.t, "dt": dt, "u": u});
            if let Err(e) = writeln!(self.out, "{line}") {
                self.error = Some(e);
            }
        }
        self.t += dt;
        self.q.clear();
        self.q.extend_from_slice(u);
    }

    fn state(&self) -> &[f64] {
        &self.q
    }
}
