//! Live camera sources for `sinew run`: the hand-tracking sidecar's JSON
//! lines over UDP (`udp:HOST:PORT`, one frame per datagram), over standard
//! input (`-`), or a recorded stream replayed at its recorded speed
//! (`file:PATH`).
//!
//! Frames carry their capture time `t` [s]. A live source converts it to
//! loop time, so the estimator forecasts from the capture time, not the
//! arrival time (latency compensation), and drops frames older than
//! `max_age` when the loop takes them. Two clocks are understood:
//! - `t` above 10⁹ s is Unix time (seconds since 1970): the age is
//!   measured against this machine's clock (absolute latency);
//! - any other `t` is the sender's own monotonic clock (what
//!   `tools/hand_tracker.py` sends): the clock offset is the smallest
//!   `arrival − t` seen so far, so the age is the latency in excess of the
//!   fastest frame's.
//!
//! Bad lines are skipped and counted; the stream goes on.

use crate::landmarks::{parse_line, Frame};
use crate::ports::{FrameSource, ReplaySource};
use nalgebra::Isometry3;
use std::cell::Cell;
use std::io::BufRead;
use std::net::{SocketAddr, UdpSocket};
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Where frames come from (`--camera`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CameraSpec {
    /// `udp:HOST:PORT`: listen on this address.
    Udp(SocketAddr),
    /// `-`: standard input.
    Stdin,
    /// `file:PATH`: replay at recorded speed.
    File(std::path::PathBuf),
}

impl CameraSpec {
    /// Parse `udp:HOST:PORT`, `-` or `file:PATH`.
    pub fn parse(s: &str) -> Result<CameraSpec, String> {
        if s == "-" {
            return Ok(CameraSpec::Stdin);
        }
        if let Some(a) = s.strip_prefix("udp:") {
            return a
                .parse()
                .map(CameraSpec::Udp)
                .map_err(|e| format!("--camera {s:?}: bad address {a:?} ({e}); expected udp:HOST:PORT, e.g. udp:127.0.0.1:5005"));
        }
        if let Some(p) = s.strip_prefix("file:") {
            if p.is_empty() {
                return Err(format!("--camera {s:?}: empty path"));
            }
            return Ok(CameraSpec::File(p.into()));
        }
        Err(format!(
            "--camera {s:?}: expected udp:HOST:PORT, - (standard input) or file:PATH"
        ))
    }
}

/// What a live source has seen, shared with whoever supervises the loop.
#[derive(Debug, Default)]
pub struct SourceStatus {
    /// Loop time [s] of the capture of the last frame with a hand.
    pub last_accepted: Cell<Option<f64>>,
    /// Wall-clock instant of that capture (the loop clock lags the wall
    /// clock after overruns; staleness is judged on the wall clock).
    pub last_seen: Cell<Option<Instant>>,
    /// Age [s] of the last delivered frame when the loop took it.
    pub last_age: Cell<Option<f64>>,
    /// The stream has ended (end of input, or idle for `end_after`).
    pub ended: Cell<bool>,
    /// Frames received (lines or datagrams).
    pub received: Cell<usize>,
    /// Lines that were not a valid frame.
    pub bad: Cell<usize>,
    /// Frames dropped as older than `max_age`.
    pub too_old: Cell<usize>,
    /// Frames dropped as older than a frame already delivered.
    pub out_of_order: Cell<usize>,
    /// Frames without a hand.
    pub no_hand: Cell<usize>,
    /// Times the sender's clock (relative `t`) was aligned with arrivals
    /// again: [`REALIGN_AFTER`] frames in a row had a `t` more than
    /// [`CLOCK_JUMP`] before the last one used (a restarted sender) or
    /// claimed a capture more than [`CLOCK_JUMP`] after their arrival (its
    /// clock set forward). Fewer such frames are skipped and counted in
    /// `bad` (one packet delivered very late, one stray `t`). After an
    /// alignment the latency is learnt again from the frames that follow.
    pub realigned: Cell<usize>,
}

/// A relative capture time `t` that moves against the arrivals by more
/// than this [s] is a clock jump, not latency (see
/// [`SourceStatus::realigned`]).
pub const CLOCK_JUMP: f64 = 0.5;
/// Frames in a row whose `t` jumped before the sender's clock is aligned
/// again (see [`SourceStatus::realigned`]).
pub const REALIGN_AFTER: u32 = 5;

impl SourceStatus {
    /// Time [s] since the last frame with a hand, at loop time `t`.
    pub fn target_age(&self, t: f64) -> Option<f64> {
        self.last_accepted.get().map(|a| (t - a).max(0.0))
    }

    /// Wall-clock time [s] since the capture of the last frame with a hand.
    pub fn stale_for(&self) -> Option<f64> {
        self.last_seen.get().map(|i| i.elapsed().as_secs_f64())
    }

    fn seen(&self, age: f64) {
        let now = Instant::now();
        let at = now
            .checked_sub(Duration::from_secs_f64(age.max(0.0)))
            .unwrap_or(now);
        self.last_seen.set(Some(at));
    }

    fn bump(c: &Cell<usize>) {
        c.set(c.get() + 1);
    }
}

enum Msg {
    Line(String, Instant, SystemTime),
    End,
}

enum Inner {
    Stream {
        rx: Receiver<Msg>,
        stop: Arc<AtomicBool>,
        end_after: Option<f64>,
        /// Arrival of the last datagram (`None`: none yet; the idle time
        /// only counts once the stream has begun).
        last_arrival: Option<Instant>,
        /// Smallest `arrival − t` seen [s] (relative sender times): the
        /// sender's clock offset, as if its fastest frame had no latency.
        min_offset: Option<f64>,
        /// The last frame's relative `t` [s].
        last_raw_t: Option<f64>,
        /// Frames in a row whose `t` jumped (back or forward).
        jumped: u32,
    },
    File(ReplaySource<std::io::BufReader<std::fs::File>>),
}

/// A live frame source (see the module docs).
pub struct LiveSource {
    inner: Inner,
    start: Instant,
    max_age: f64,
    last_t: f64,
    status: Rc<SourceStatus>,
    /// Frames taken from the channel this poll (kept for its capacity).
    got: Vec<(Frame, f64)>,
}

impl LiveSource {
    /// Open `spec`. `max_age` [s]: older frames are dropped. `end_after`
    /// [s]: a UDP stream idle this long has ended (`None`: never).
    pub fn open(
        spec: &CameraSpec,
        max_age: f64,
        end_after: Option<f64>,
    ) -> Result<LiveSource, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = channel();
        let inner = match spec {
            CameraSpec::File(p) => {
                let f = std::fs::File::open(p)
                    .map_err(|e| format!("{}: cannot read: {e}", p.display()))?;
                Inner::File(ReplaySource::new(std::io::BufReader::new(f)))
            }
            CameraSpec::Udp(addr) => {
                let sock =
                    UdpSocket::bind(addr).map_err(|e| format!("udp:{addr}: cannot listen: {e}"))?;
                sock.set_read_timeout(Some(Duration::from_millis(50)))
                    .map_err(|e| format!("udp:{addr}: {e}"))?;
                let flag = stop.clone();
                std::thread::Builder::new()
                    .name("camera-udp".into())
                    .spawn(move || {
                        let stop = flag;
                        let mut buf = vec![0u8; 65536];
                        while !stop.load(Ordering::Relaxed) {
                            match sock.recv_from(&mut buf) {
                                Ok((n, _)) => {
                                    let s = String::from_utf8_lossy(&buf[..n]).trim().to_string();
                                    if tx
                                        .send(Msg::Line(s, Instant::now(), SystemTime::now()))
                                        .is_err()
                                    {
                                        return;
                                    }
                                }
                                Err(_) => continue,
                            }
                        }
                    })
                    .map_err(|e| e.to_string())?;
                Inner::Stream {
                    rx,
                    stop,
                    end_after,
                    last_arrival: None,
                    min_offset: None,
                    last_raw_t: None,
                    jumped: 0,
                }
            }
            CameraSpec::Stdin => {
                std::thread::Builder::new()
                    .name("camera-stdin".into())
                    .spawn(move || {
                        let stdin = std::io::stdin();
                        for line in stdin.lock().lines() {
                            let Ok(line) = line else { break };
                            if tx
                                .send(Msg::Line(line, Instant::now(), SystemTime::now()))
                                .is_err()
                            {
                                return;
                            }
                        }
                        let _ = tx.send(Msg::End);
                    })
                    .map_err(|e| e.to_string())?;
                Inner::Stream {
                    rx,
                    stop,
                    end_after: None,
                    last_arrival: None,
                    min_offset: None,
                    last_raw_t: None,
                    jumped: 0,
                }
            }
        };
        Ok(LiveSource {
            inner,
            start: Instant::now(),
            max_age,
            last_t: f64::NEG_INFINITY,
            status: Rc::new(SourceStatus::default()),
            got: Vec::with_capacity(64),
        })
    }

    /// Restart the loop clock (call right before the loop's first step).
    pub fn start_clock(&mut self) {
        self.start = Instant::now();
        if let Inner::Stream { last_arrival, .. } = &mut self.inner {
            *last_arrival = None;
        }
    }

    /// The shared status.
    pub fn status(&self) -> Rc<SourceStatus> {
        self.status.clone()
    }

    fn deliver(&mut self, mut f: Frame, capture: f64, now_loop: f64, out: &mut Vec<Frame>) {
        let st = &self.status;
        let age = now_loop - capture;
        if age > self.max_age {
            SourceStatus::bump(&st.too_old);
            return;
        }
        if capture <= self.last_t {
            SourceStatus::bump(&st.out_of_order);
            return;
        }
        self.last_t = capture;
        st.last_age.set(Some(age.max(0.0)));
        if f.hands.is_empty() {
            SourceStatus::bump(&st.no_hand);
        } else {
            st.last_accepted.set(Some(capture));
            st.seen(age);
        }
        f.t = capture;
        out.push(f);
    }
}

impl Drop for LiveSource {
    fn drop(&mut self) {
        if let Inner::Stream { stop, .. } = &self.inner {
            stop.store(true, Ordering::Relaxed);
        }
    }
}

impl FrameSource for LiveSource {
    fn poll(&mut self, t: f64, w: &Isometry3<f64>, q: &[f64], out: &mut Vec<Frame>) {
        let now = Instant::now();
        let el = |i: Instant, s: Instant| i.saturating_duration_since(s).as_secs_f64();
        let now_l = el(now, self.start);
        // Loop time lags the wall clock after an overrun: shift = t − now.
        let shift = t - now_l;
        match &mut self.inner {
            Inner::File(r) => {
                let before = out.len();
                r.poll(t, w, q, out);
                let st = &self.status;
                for f in &out[before..] {
                    SourceStatus::bump(&st.received);
                    if !f.hands.is_empty() {
                        st.last_accepted.set(Some(f.t));
                        st.seen(t - f.t);
                    }
                    st.last_age.set(Some((t - f.t).max(0.0)));
                }
                st.bad.set(r.reader().skipped.len());
                st.no_hand.set(r.dropped() - r.reader().skipped.len());
                st.ended.set(r.finished());
            }
            Inner::Stream { .. } => {
                let mut got = std::mem::take(&mut self.got);
                got.clear();
                let start = self.start;
                if let Inner::Stream {
                    rx,
                    end_after,
                    last_arrival,
                    min_offset,
                    last_raw_t,
                    jumped,
                    ..
                } = &mut self.inner
                {
                    loop {
                        match rx.try_recv() {
                            Ok(Msg::Line(line, arrival, wall)) => {
                                *last_arrival = Some(arrival);
                                SourceStatus::bump(&self.status.received);
                                let f = match parse_line(&line) {
                                    Ok(f) => f,
                                    Err(_) => {
                                        SourceStatus::bump(&self.status.bad);
                                        continue;
                                    }
                                };
                                let arr_l = el(arrival, start);
                                let capture = if f.t > 1e9 {
                                    let unix = wall
                                        .duration_since(UNIX_EPOCH)
                                        .map_or(0.0, |d| d.as_secs_f64());
                                    arr_l - (unix - f.t).max(0.0)
                                } else {
                                    let off = arr_l - f.t;
                                    // The sender's clock jumped: its `t`
                                    // back by more than reordering explains
                                    // (a restarted sender; or one packet
                                    // delivered very late), or a capture
                                    // claimed long after its arrival (a
                                    // stray `t`; or the clock set forward).
                                    // One such frame is skipped (counted
                                    // bad): it would set the offset for
                                    // good, or be taken for fresh. When
                                    // `REALIGN_AFTER` frames in a row keep
                                    // it up, the clock is aligned again.
                                    // (Before, the offset stayed, and every
                                    // later frame was too old.)
                                    let back = last_raw_t.is_some_and(|p| f.t < p - CLOCK_JUMP);
                                    let ahead = min_offset.is_some_and(|m| off < m - CLOCK_JUMP);
                                    if back || ahead {
                                        *jumped += 1;
                                        if *jumped < REALIGN_AFTER {
                                            SourceStatus::bump(&self.status.bad);
                                            continue;
                                        }
                                        *min_offset = None;
                                        SourceStatus::bump(&self.status.realigned);
                                    }
                                    *jumped = 0;
                                    *last_raw_t = Some(f.t);
                                    let m = min_offset.map_or(off, |m: f64| m.min(off));
                                    *min_offset = Some(m);
                                    f.t + m
                                };
                                got.push((f, capture + shift));
                            }
                            Ok(Msg::End) => {
                                self.status.ended.set(true);
                                break;
                            }
                            Err(TryRecvError::Empty) => break,
                            Err(TryRecvError::Disconnected) => {
                                self.status.ended.set(true);
                                break;
                            }
                        }
                    }
                    if let Some(e) = end_after {
                        if last_arrival.is_some_and(|a| el(now, a) > *e) {
                            self.status.ended.set(true);
                        }
                    }
                }
                for (f, capture) in got.drain(..) {
                    self.deliver(f, capture, t, out);
                }
                self.got = got;
            }
        }
    }

    fn dropped(&self) -> usize {
        let s = &self.status;
        s.bad.get() + s.too_old.get() + s.out_of_order.get() + s.no_hand.get()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_reject() {
        assert_eq!(CameraSpec::parse("-"), Ok(CameraSpec::Stdin));
        assert_eq!(
            CameraSpec::parse("udp:127.0.0.1:5005"),
            Ok(CameraSpec::Udp("127.0.0.1:5005".parse().unwrap()))
        );
        assert_eq!(
            CameraSpec::parse("file:a.jsonl"),
            Ok(CameraSpec::File("a.jsonl".into()))
        );
        for bad in ["udp:nohost", "tcp:1.2.3.4:5", "file:", ""] {
            assert!(CameraSpec::parse(bad).is_err(), "{bad}");
        }
    }

    fn frame(t: f64) -> String {
        let lm: Vec<[f64; 3]> = (0..21)
            .map(|i| [0.5 + 0.001 * i as f64, 0.5, 0.0])
            .collect();
        serde_json::json!({"t": t, "width": 640, "height": 480,
            "hands": [{"handedness": "Right", "score": 0.9, "landmarks": lm}]})
        .to_string()
    }

    #[test]
    fn udp_frames_old_ones_dropped_bad_ones_counted() {
        let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = probe.local_addr().unwrap();
        drop(probe);
        let mut src = LiveSource::open(&CameraSpec::Udp(addr), 0.3, Some(0.3)).unwrap();
        src.start_clock();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        // Unix-time stamps: one 0.1 s old, one 0.5 s old, one garbage line.
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap()
            .as_secs_f64();
        tx.send_to(frame(now - 0.1).as_bytes(), addr).unwrap();
        tx.send_to(frame(now - 0.5).as_bytes(), addr).unwrap();
        tx.send_to(b"{not json", addr).unwrap();
        let st = src.status();
        let mut out = Vec::new();
        let t0 = Instant::now();
        let mut first_poll = None;
        while st.received.get() < 3 && t0.elapsed() < Duration::from_secs(5) {
            let t = src.start.elapsed().as_secs_f64();
            src.poll(t, &Isometry3::identity(), &[], &mut out);
            if !out.is_empty() && first_poll.is_none() {
                first_poll = Some(t);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        // Latency compensation: the frame sits at its capture time on the
        // loop clock, 0.1 s (plus the transit) before the poll that took it.
        let lag = first_poll.unwrap() - out[0].t;
        assert!((0.1..0.3).contains(&lag), "{lag}");
        assert_eq!(st.received.get(), 3);
        assert_eq!(out.len(), 1);
        assert_eq!((st.too_old.get(), st.bad.get()), (1, 1));
        assert!(st.target_age(out[0].t).is_some());
        // Idle for end_after → ended.
        std::thread::sleep(Duration::from_millis(400));
        src.poll(1.0, &Isometry3::identity(), &[], &mut out);
        assert!(st.ended.get());
    }
}
