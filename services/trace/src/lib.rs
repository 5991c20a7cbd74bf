//! # stc-trace
//!
//! The project's trace format: what a run records, as an [MCAP](https://mcap.dev) file that
//! Foxglove opens and that survives its writer being killed.
//!
//! - One channel per [`Topic`] (names in the `TOPIC_*` constants), schema encoding
//!   `jsonschema`, message encoding `json`, one record type each ([`RunInfo`], [`PlanRecord`],
//!   [`MeasurementRecord`], [`CommandRecord`], [`ControllerRecord`], [`PredictionRecord`],
//!   [`GroundTruthRecord`], [`ChannelLoadRecord`]; Foxglove's [`PoseInFrame`] for `/robot/pose`
//!   and `/reference/pose` and [`Log`] for `/log`; a free-form JSON object on `/summary`).
//!   [`Topic::schema`] is each channel's JSON Schema: every field required, and no others for
//!   the project's own records.
//! - [`TraceWriter`] writes [`Record`]s with a log time in ns of run time: chunked, zstd
//!   compressed, each chunk appended whole and flushed, so that a killed writer leaves every
//!   completed chunk readable. It refuses non-finite floats (serde_json would write `null`).
//! - [`read_trace`] reads a trace back into a [`Trace`], falling back to a streaming read of the
//!   complete chunks (and setting [`Trace::truncated`]) when the file has no summary section.
//!
//! Floats round-trip exactly: serde_json prints the shortest representation that parses back
//! to the same `f64`.
//!
//! ```
//! use stc_trace::{read_trace, GroundTruthRecord, Record, TraceWriter};
//! # let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("trace.mcap");
//! let mut writer = TraceWriter::create(&path)?;
//! let sample = GroundTruthRecord { t_ns: 1_000, x: 0.1, y: -2.5, theta: 3.0 };
//! writer.write(&Record::GroundTruth(sample), sample.t_ns)?;
//! writer.finish()?;
//! let trace = read_trace(&path)?;
//! assert_eq!(trace.ground_truth, vec![sample]);
//! assert!(!trace.truncated);
//! # Ok::<(), stc_trace::TraceError>(())
//! ```

#![warn(missing_docs)]

mod error;
mod reader;
mod records;
mod topic;
mod writer;

pub use error::{Result, TraceError};
pub use reader::{read_trace, Trace};
pub use records::{
    finite, ChannelLoadRecord, CommandRecord, ControllerRecord, GroundTruthRecord, LinkRecord, Log, LogLevel,
    MeasurementRecord, PlanRecord, Pose3, PoseInFrame, PoseRecord, PredictionRecord, Quaternion, Record,
    RunInfo, SegmentRecord, Timestamp, Vector3, CLOCKS, PHASES, REASONS, WORLD_FRAME,
};
pub use topic::{
    Topic, MESSAGE_ENCODING, SCHEMA_ENCODING, TOPIC_CHANNEL_LOAD, TOPIC_COMMAND, TOPIC_CONTROLLER,
    TOPIC_GROUND_TRUTH, TOPIC_LOG, TOPIC_MEASUREMENT, TOPIC_PLAN, TOPIC_PREDICTION, TOPIC_REFERENCE_POSE,
    TOPIC_ROBOT_POSE, TOPIC_RUN, TOPIC_SUMMARY,
};
pub use writer::{TraceCompression, TraceStats, TraceWriter, TraceWriterOptions};
