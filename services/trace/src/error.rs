//! The errors of writing and reading a trace; every one names the file.

use std::path::PathBuf;

/// What went wrong with a trace file.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// The file could not be created, written, flushed or read.
    #[error("trace {path}: {what}: {source}")]
    Io {
        /// The trace file.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP library failed, while writing, or on a complete file while reading.
    #[error("trace {path}: {what}: {source}")]
    Mcap {
        /// The trace file.
        path: PathBuf,
        /// What was being done.
        what: String,
        /// The cause.
        #[source]
        source: mcap::McapError,
    },
    /// The file is not an MCAP file at all.
    #[error("trace {path} is not an MCAP file: {reason}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// Why it is not one.
        reason: String,
    },
    /// A record was refused by the writer (non-finite float, a value its schema does not allow)
    /// or a negative log time; nothing was written.
    #[error("trace {path}: record on {topic} refused: {reason}")]
    InvalidRecord {
        /// The trace file.
        path: PathBuf,
        /// The record's topic.
        topic: &'static str,
        /// Why it was refused.
        reason: String,
    },
    /// A message of the file does not decode as its topic's record, or has an unexpected
    /// encoding.
    #[error("trace {path}: message {sequence} on {topic} at log time {log_time} ns: {reason}")]
    BadMessage {
        /// The trace file.
        path: PathBuf,
        /// The message's topic.
        topic: String,
        /// Its sequence number.
        sequence: u32,
        /// Its log time, ns.
        log_time: u64,
        /// What is wrong with it.
        reason: String,
    },
    /// A complete file (it has a summary section) is inconsistent with its own summary.
    #[error("trace {path}: {reason}")]
    Inconsistent {
        /// The trace file.
        path: PathBuf,
        /// What is inconsistent.
        reason: String,
    },
}

/// The result type of this crate.
pub type Result<T, E = TraceError> = std::result::Result<T, E>;
