//! Errors of configuration files and the [`Locator`] that turns byte spans
//! into `file:line:column` positions.

use std::ops::Range;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A configuration that could not be read or is invalid.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML, has an unknown key, a missing key or a
    /// value of the wrong type.
    #[error("{file}:{line}:{column}: {reason}")]
    Syntax {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What the parser said.
        reason: String,
    },
    /// A value parses but is not acceptable.
    #[error("{file}:{line}:{column}: `{key}`: {reason}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// Dotted key path, e.g. `robot.segments[1].length`.
        key: String,
        /// Why it is rejected.
        reason: String,
    },
}

/// Whether `line` (from its start) opens a table (`[name]`, `[[name]]`,
/// `["quoted"]`), not a line of a multi-line array (`[0.1, 0.2],`).
fn is_table_header(line: &str) -> bool {
    let t = line.trim_start();
    t.strip_prefix('[')
        .map(|r| r.strip_prefix('[').unwrap_or(r).trim_start())
        .and_then(|r| r.chars().next())
        .is_some_and(|c| c.is_alphabetic() || c == '_' || c == '"' || c == '\'')
}

/// Turns byte spans into `file:line:column` errors.
pub struct Locator<'a> {
    file: &'a Path,
    text: &'a str,
}

impl<'a> Locator<'a> {
    /// A locator for `text` read from `file`.
    pub fn new(file: &'a Path, text: &'a str) -> Self {
        Locator { file, text }
    }

    /// The file the text was read from.
    pub fn file(&self) -> &Path {
        self.file
    }

    /// 1-based (line, column) of a byte offset.
    pub fn line_column(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let before = &self.text.as_bytes()[..offset];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let start = before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1);
        let column = self.text[start..offset].chars().count() + 1;
        (line, column)
    }

    /// Where the key `name = …` is written inside `span` (a table's span):
    /// the offset of its first character.
    fn key_in(&self, span: &Range<usize>, name: &str) -> Option<usize> {
        // (A table's span may cover only its header: search on to the next
        // table header.)
        let start = span.start.min(self.text.len());
        let after = self.text.get(start..)?;
        let first_line = after.find('\n').map_or(after.len(), |i| i + 1);
        let next_header = after[first_line..]
            .match_indices('\n')
            .map(|(i, _)| first_line + i + 1)
            .find(|&i| is_table_header(&after[i..]))
            .unwrap_or(after.len());
        let end = (start + next_header).max(span.end.min(self.text.len()));
        let body = self.text.get(start..end)?;
        let mut offset = start;
        for line in body.split_inclusive('\n') {
            let trimmed = line.trim_start();
            if let Some(rest) = trimmed.strip_prefix(name) {
                if rest.trim_start().starts_with('=') {
                    return Some(offset + (line.len() - trimmed.len()));
                }
            }
            offset += line.len();
        }
        None
    }

    /// An [`ConfigError::Invalid`] at `span`; when `span` is a table's and
    /// the key's last component is written in it, at that key's line.
    pub fn invalid(
        &self,
        span: Range<usize>,
        key: impl Into<String>,
        reason: impl Into<String>,
    ) -> ConfigError {
        let key = key.into();
        let last = key.rsplit('.').next().unwrap_or_default();
        let last = last.split('[').next().unwrap_or_default();
        let at = (!last.is_empty())
            .then(|| self.key_in(&span, last))
            .flatten()
            .unwrap_or(span.start);
        let (line, column) = self.line_column(at);
        ConfigError::Invalid {
            file: self.file.to_path_buf(),
            line,
            column,
            key,
            reason: reason.into(),
        }
    }

    /// A [`ConfigError::Syntax`] from a TOML error.
    pub fn syntax(&self, e: &toml::de::Error) -> ConfigError {
        let (line, column) = self.line_column(e.span().map_or(0, |s| s.start));
        ConfigError::Syntax {
            file: self.file.to_path_buf(),
            line,
            column,
            reason: e.message().trim().to_string(),
        }
    }

    /// Parse `text` as TOML into `T`.
    pub fn parse<T: serde::de::DeserializeOwned>(&self) -> Result<T, ConfigError> {
        toml::from_str(self.text).map_err(|e| self.syntax(&e))
    }
}
