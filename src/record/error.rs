//! Errors of the recorder and the reader.
//!
//! Every variant names the file, so a message printed at the top of a long
//! batch run still says which run went wrong.

use std::error::Error as _;
use std::path::PathBuf;

/// What went wrong while writing or reading an MCAP file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The output file could not be created (missing directory, permissions, ...).
    #[error("cannot create MCAP file {}: {source}", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    /// An I/O error after the file was created (or while reading one).
    #[error("MCAP file {}: {action}: {source}", path.display())]
    Io {
        path: PathBuf,
        action: &'static str,
        source: std::io::Error,
    },
    /// The `mcap` crate reported an error; `detail` is its whole error chain.
    #[error("MCAP file {}: {action}: {detail}", path.display())]
    Mcap {
        path: PathBuf,
        action: &'static str,
        detail: String,
        source: mcap::McapError,
    },
    /// A message payload could not be serialised to JSON.
    #[error("MCAP file {}: cannot serialise message on topic {topic:?} to JSON: {source}", path.display())]
    Serialize {
        path: PathBuf,
        topic: String,
        source: serde_json::Error,
    },
    /// Foxglove decodes `json` channels as objects only; a bare number or array would not show.
    #[error("MCAP file {}: message on topic {topic:?} is not a JSON object", path.display())]
    NotAnObject { path: PathBuf, topic: String },
    /// A stored message is not valid JSON (or not of the requested type).
    #[error("MCAP file {}: message on topic {topic:?} at t = {time_ns} ns is not valid JSON for the requested type: {source}", path.display())]
    Decode {
        path: PathBuf,
        topic: String,
        time_ns: u64,
        source: serde_json::Error,
    },
    /// Two channels with one topic would be merged or shadowed by viewers.
    #[error("MCAP file {}: topic {topic:?} was already added", path.display())]
    DuplicateTopic { path: PathBuf, topic: String },
    /// Metadata and attachments are looked up by name, so names must be unique.
    #[error("MCAP file {}: a {kind} named {name:?} was already written", path.display())]
    DuplicateName {
        path: PathBuf,
        kind: &'static str,
        name: String,
    },
    /// `run_status` is written by [`crate::record::Recorder::finish`] only.
    #[error("MCAP file {}: metadata name {name:?} is reserved for the recorder", path.display())]
    ReservedName { path: PathBuf, name: String },
    /// A `ChannelId` that this recorder did not hand out.
    #[error("MCAP file {}: unknown channel id {id}", path.display())]
    UnknownChannel { path: PathBuf, id: u32 },
    /// The requested topic has no channel in the file.
    #[error("MCAP file {}: no topic {topic:?} (topics: {available:?})", path.display())]
    UnknownTopic {
        path: PathBuf,
        topic: String,
        available: Vec<String>,
    },
    /// The requested attachment is not in the file.
    #[error("MCAP file {}: no attachment named {name:?} (attachments: {available:?})", path.display())]
    UnknownAttachment {
        path: PathBuf,
        name: String,
        available: Vec<String>,
    },
    /// The file is structurally inconsistent (e.g. a message before its channel).
    #[error("MCAP file {}: corrupt: {detail}", path.display())]
    Corrupt { path: PathBuf, detail: String },
}

impl RecordError {
    /// Wraps an `mcap` error, flattening its source chain into the message
    /// (the crate's `Io` variant does not print the underlying I/O error).
    pub(crate) fn mcap(
        path: &std::path::Path,
        action: &'static str,
        source: mcap::McapError,
    ) -> Self {
        let mut detail = source.to_string();
        let mut next = source.source();
        while let Some(cause) = next {
            detail.push_str(": ");
            detail.push_str(&cause.to_string());
            next = cause.source();
        }
        RecordError::Mcap {
            path: path.to_path_buf(),
            action,
            detail: one_line(&detail),
            source,
        }
    }

    pub(crate) fn io(path: &std::path::Path, action: &'static str, source: std::io::Error) -> Self {
        RecordError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }
}

/// The parser's messages can span lines, with terminal colours and a drawn
/// backtrace: an error of ours is one line, so keep the text lines, without
/// escape sequences and the backtrace's frame lines, joined by "; ".
fn one_line(text: &str) -> String {
    let mut clean = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            // CSI sequence: ESC [ ... final byte in @..~
            if chars.peek() == Some(&'[') {
                chars.next();
                for d in chars.by_ref() {
                    if ('@'..='~').contains(&d) {
                        break;
                    }
                }
            }
            continue;
        }
        clean.push(c);
    }
    clean
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        // Drop the drawn frame, the backtrace's title and its numbered frames
        // (but keep a numbered line that carries the error itself).
        .filter(|l| l.chars().any(char::is_alphanumeric))
        .filter(|l| !l.contains("Backtrace"))
        .filter(|l| !l.starts_with(|c: char| c.is_ascii_digit()) || l.contains("Error"))
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    #[test]
    fn parser_messages_become_one_line() {
        let text = "Record parse failed: \n \u{1b}[1m\u{1b}[1m╺━━┅ Backtrace ┅━━╸\u{1b}[22m\n\n 0: \u{1b}[1mError: not enough bytes\u{1b}[22m\n   While parsing field 'inner'\n ╺━━━━━╸\n";
        let one = super::one_line(text);
        assert_eq!(one.lines().count(), 1, "{one}");
        assert!(!one.contains('\u{1b}'));
        assert!(
            one.contains("Record parse failed") && one.contains("not enough bytes"),
            "{one}"
        );
    }
}
