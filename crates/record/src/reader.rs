//! Reading a recording back into typed records (the `mcap` crate's reader).

use crate::messages::{
    FilteredTargetRecord, ForecastRecord, FrameRecord, PlanRecord, RawTargetRecord, RunInfo,
    RunRecord, StepRecord,
};
use crate::{topics, METADATA_NAME};
use sinew_io::landmarks::{parse_line, Frame};
use std::path::{Path, PathBuf};

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The reason.
        source: std::io::Error,
    },
    /// Not a readable MCAP file.
    #[error("{path}: not a readable MCAP file: {message}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The reader's message.
        message: String,
    },
    /// A sinew recording needs this and the file lacks it.
    #[error("{path}: not a sinew recording: {what}")]
    Missing {
        /// The file.
        path: PathBuf,
        /// What is missing.
        what: String,
    },
}

/// A recording, decoded: sinew's own channels as typed records in file
/// order (the loop's order). Messages that do not decode are skipped and
/// listed in [`skipped`](Self::skipped).
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The `sinew` metadata record.
    pub info: RunInfo,
    /// One per run of the loop.
    pub runs: Vec<RunRecord>,
    /// Landmark frames: (run, step, frame).
    pub frames: Vec<(usize, usize, Frame)>,
    /// Raw target measurements per step.
    pub raw: Vec<RawTargetRecord>,
    /// Filtered target per step.
    pub filtered: Vec<FilteredTargetRecord>,
    /// Forecast per step.
    pub forecasts: Vec<ForecastRecord>,
    /// Plan per step.
    pub plans: Vec<PlanRecord>,
    /// Metrics and configurations per step.
    pub steps: Vec<StepRecord>,
    /// Messages skipped: `topic #sequence: reason`.
    pub skipped: Vec<String>,
}

fn decode<T: serde::de::DeserializeOwned>(
    data: &[u8],
    topic: &str,
    seq: u32,
    skipped: &mut Vec<String>,
) -> Option<T> {
    match serde_json::from_slice(data) {
        Ok(v) => Some(v),
        Err(e) => {
            skipped.push(format!("{topic} #{seq}: {e}"));
            None
        }
    }
}

impl Recording {
    /// Read `path`.
    pub fn open(path: &Path) -> Result<Recording, ReadError> {
        let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Decode an MCAP file's bytes (`path` names it in errors).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Recording, ReadError> {
        let mcap_err = |e: mcap::McapError| ReadError::Mcap {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut rec = Recording::default();
        let mut info = None;
        for r in mcap::read::LinearReader::new(bytes).map_err(mcap_err)? {
            if let mcap::records::Record::Metadata(m) = r.map_err(mcap_err)? {
                if m.name == METADATA_NAME {
                    info = Some(RunInfo::from_map(&m.metadata));
                }
            }
        }
        rec.info = info.ok_or_else(|| ReadError::Missing {
            path: path.to_path_buf(),
            what: format!("no '{METADATA_NAME}' metadata record"),
        })?;
        for m in mcap::MessageStream::new(bytes).map_err(mcap_err)? {
            let m = m.map_err(mcap_err)?;
            let (topic, seq, data) = (m.channel.topic.as_str(), m.sequence, &m.data[..]);
            let sk = &mut rec.skipped;
            match topic {
                topics::RUN => rec.runs.extend(decode(data, topic, seq, sk)),
                topics::FRAMES => {
                    if let Some(f) = decode::<FrameRecord>(data, topic, seq, sk) {
                        match parse_line(&f.frame.to_string()) {
                            Ok(frame) => rec.frames.push((f.run, f.k, frame)),
                            Err(e) => sk.push(format!("{topic} #{seq}: {e}")),
                        }
                    }
                }
                topics::TARGET_RAW => rec.raw.extend(decode(data, topic, seq, sk)),
                topics::TARGET_FILTERED => rec.filtered.extend(decode(data, topic, seq, sk)),
                topics::FORECAST => rec.forecasts.extend(decode(data, topic, seq, sk)),
                topics::PLAN => rec.plans.extend(decode(data, topic, seq, sk)),
                topics::STEP => rec.steps.extend(decode(data, topic, seq, sk)),
                _ => {}
            }
        }
        if rec.runs.is_empty() {
            return Err(ReadError::Missing {
                path: path.to_path_buf(),
                what: format!("no message on {}", topics::RUN),
            });
        }
        Ok(rec)
    }

    /// The steps of run `run`, in order.
    pub fn run_steps(&self, run: usize) -> impl Iterator<Item = &StepRecord> {
        self.steps.iter().filter(move |s| s.run == run)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_files_are_typed_errors_naming_the_file() {
        let path = Path::new("x.mcap");
        // An MCAP file with no sinew metadata (written by the mcap crate).
        let mut empty = std::io::Cursor::new(Vec::new());
        mcap::Writer::new(&mut empty).unwrap().finish().unwrap();
        let cases: [(&[u8], &str); 3] = [
            (b"", "not a readable MCAP file"),
            (b"\x89MCAP0\r\n truncated", "not a readable MCAP file"),
            (empty.get_ref(), "no 'sinew' metadata record"),
        ];
        for (bytes, want) in cases {
            let e = Recording::from_bytes(bytes, path).unwrap_err().to_string();
            assert!(e.starts_with("x.mcap: ") && e.contains(want), "{e}");
        }
        let e = Recording::open(Path::new("/nonexistent/x.mcap")).unwrap_err();
        assert!(matches!(e, ReadError::Io { .. }), "{e}");
    }
}
