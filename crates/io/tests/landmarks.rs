//! The landmark reader in bounded memory: skipped lines counted (the first
//! few kept), a line length limit, an I/O error ending the stream.

use sinew_io::landmarks::{LandmarkReader, KEPT_MESSAGES, MAX_LINE_BYTES};
use std::io::{BufReader, Read};

fn frame(t: f64) -> String {
    format!("{{\"t\": {t}, \"width\": 640, \"height\": 480, \"hands\": []}}\n")
}

#[test]
fn skipped_lines_are_counted_and_only_the_first_kept() {
    let mut text = frame(0.0);
    for _ in 0..1000 {
        text.push_str("garbage\n");
    }
    text.push_str(&frame(0.1));
    let mut r = LandmarkReader::new(text.as_bytes());
    let frames: Vec<_> = r.by_ref().collect();
    assert_eq!(frames.len(), 2);
    assert_eq!(r.skipped_lines(), 1000);
    assert_eq!(r.skipped.len(), KEPT_MESSAGES);
    assert_eq!(r.skipped[0].line, 2);
    assert!(r.error.is_none());
}

#[test]
fn an_overlong_line_is_skipped_unread_and_the_stream_goes_on() {
    let mut text = frame(0.0).into_bytes();
    text.extend(std::iter::repeat_n(b'x', 3 * MAX_LINE_BYTES));
    text.push(b'\n');
    text.extend(frame(0.1).into_bytes());
    // A last line without a newline is read too.
    text.extend(frame(0.2).trim_end().as_bytes());
    let mut r = LandmarkReader::new(&text[..]);
    let t: Vec<f64> = r.by_ref().map(|f| f.t).collect();
    assert_eq!(t, vec![0.0, 0.1, 0.2]);
    assert_eq!(r.skipped_lines(), 1);
    assert_eq!(r.skipped[0].line, 2);
    assert!(r.skipped[0].reason.contains("longer than"));
}

#[test]
fn invalid_utf8_is_a_skipped_line_not_an_io_error() {
    let mut text = frame(0.0).into_bytes();
    text.extend([0xff, 0xfe, b'\n']);
    text.extend(frame(0.1).into_bytes());
    let mut r = LandmarkReader::new(&text[..]);
    assert_eq!(r.by_ref().count(), 2);
    assert_eq!(r.skipped_lines(), 1);
    assert!(r.skipped[0].reason.contains("UTF-8"));
    assert!(r.error.is_none());
}

#[test]
fn time_stamps_closer_than_a_microsecond_are_skipped() {
    let text = [frame(1.0), frame(1.0 + 1e-9), frame(1.0 + 2e-6)].concat();
    let mut r = LandmarkReader::new(text.as_bytes());
    assert_eq!(r.by_ref().count(), 2);
    assert!(r.skipped[0].reason.contains("at least"));
}

/// Fails every read after its data.
struct Failing(Vec<u8>, usize);

impl Read for Failing {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.1 >= self.0.len() {
            return Err(std::io::Error::other("disk on fire"));
        }
        let n = buf.len().min(self.0.len() - self.1);
        buf[..n].copy_from_slice(&self.0[self.1..self.1 + n]);
        self.1 += n;
        Ok(n)
    }
}

#[test]
fn an_io_error_ends_the_stream_with_the_error() {
    let mut r = LandmarkReader::new(BufReader::new(Failing(frame(0.0).into_bytes(), 0)));
    assert_eq!(r.by_ref().count(), 1);
    assert!(r.error.as_deref().unwrap().contains("disk on fire"));
    // Ended: no retry.
    assert!(r.next().is_none());
    assert_eq!(r.skipped_lines(), 0);
}

#[test]
fn a_directory_ends_the_stream_with_an_error() {
    let f = std::fs::File::open(env!("CARGO_MANIFEST_DIR")).unwrap();
    let mut r = LandmarkReader::new(BufReader::new(f));
    assert_eq!(r.by_ref().count(), 0);
    assert!(r.error.is_some());
}
