//! [`read_trace`]: reads a trace back, complete or cut short by a killed writer.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::read::{MessageStream, Options, Summary};
use serde::de::DeserializeOwned;

use crate::error::{Result, TraceError};
use crate::records::{
    ChannelLoadRecord, CommandRecord, ControllerRecord, GroundTruthRecord, Log, MeasurementRecord,
    PlanRecord, PoseInFrame, PredictionRecord, RunInfo,
};
use crate::topic::{Topic, MESSAGE_ENCODING, SCHEMA_ENCODING};

/// A trace read back: every record of each topic, in log-time order (ties in file order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// The first `/run` message.
    pub run: Option<RunInfo>,
    /// `/plan`.
    pub plans: Vec<PlanRecord>,
    /// `/uplink/measurement`.
    pub measurements: Vec<MeasurementRecord>,
    /// `/downlink/command`.
    pub commands: Vec<CommandRecord>,
    /// `/controller/output`.
    pub controller: Vec<ControllerRecord>,
    /// `/scheduler/prediction`.
    pub predictions: Vec<PredictionRecord>,
    /// `/ground_truth`.
    pub ground_truth: Vec<GroundTruthRecord>,
    /// `/channel/load`.
    pub channel_load: Vec<ChannelLoadRecord>,
    /// `/robot/pose`.
    pub robot_poses: Vec<PoseInFrame>,
    /// `/reference/pose`.
    pub reference_poses: Vec<PoseInFrame>,
    /// `/log`.
    pub logs: Vec<Log>,
    /// The last `/summary` message.
    pub summary: Option<serde_json::Value>,
    /// Messages read, by topic name, including topics this crate does not know (which are
    /// otherwise skipped).
    pub message_counts: BTreeMap<String, u64>,
    /// The file has no summary section: its writer died before finishing it. The records are
    /// those of every chunk that was complete on disk.
    pub truncated: bool,
    /// For a truncated file, where the streaming read stopped and why.
    pub truncation: Option<String>,
}

impl Trace {
    /// Reads the trace at `path`; see [`read_trace`].
    pub fn read(path: impl AsRef<Path>) -> Result<Trace> {
        read_trace(path)
    }
}

/// Records of one topic with their log times, sorted at the end.
struct Stamped<T>(Vec<(u64, T)>);

impl<T> Default for Stamped<T> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<T> Stamped<T> {
    fn into_sorted(mut self) -> Vec<T> {
        // Stable: equal log times keep the file's order.
        self.0.sort_by_key(|(t, _)| *t);
        self.0.into_iter().map(|(_, r)| r).collect()
    }
}

#[derive(Default)]
struct Collector {
    run: Stamped<RunInfo>,
    plans: Stamped<PlanRecord>,
    measurements: Stamped<MeasurementRecord>,
    commands: Stamped<CommandRecord>,
    controller: Stamped<ControllerRecord>,
    predictions: Stamped<PredictionRecord>,
    ground_truth: Stamped<GroundTruthRecord>,
    channel_load: Stamped<ChannelLoadRecord>,
    robot_poses: Stamped<PoseInFrame>,
    reference_poses: Stamped<PoseInFrame>,
    logs: Stamped<Log>,
    summary: Stamped<serde_json::Value>,
}

fn push<T: DeserializeOwned>(into: &mut Stamped<T>, log_time: u64, data: &[u8]) -> Result<(), String> {
    let record = serde_json::from_slice(data).map_err(|e| e.to_string())?;
    into.0.push((log_time, record));
    Ok(())
}

impl Collector {
    fn add(&mut self, topic: Topic, log_time: u64, data: &[u8]) -> Result<(), String> {
        match topic {
            Topic::Run => push(&mut self.run, log_time, data),
            Topic::Plan => push(&mut self.plans, log_time, data),
            Topic::Measurement => push(&mut self.measurements, log_time, data),
            Topic::Command => push(&mut self.commands, log_time, data),
            Topic::Controller => push(&mut self.controller, log_time, data),
            Topic::Prediction => push(&mut self.predictions, log_time, data),
            Topic::GroundTruth => push(&mut self.ground_truth, log_time, data),
            Topic::ChannelLoad => push(&mut self.channel_load, log_time, data),
            Topic::RobotPose => push(&mut self.robot_poses, log_time, data),
            Topic::ReferencePose => push(&mut self.reference_poses, log_time, data),
            Topic::Log => push(&mut self.logs, log_time, data),
            Topic::Summary => {
                let value: serde_json::Value = serde_json::from_slice(data).map_err(|e| e.to_string())?;
                if !value.is_object() {
                    return Err("the summary is not a JSON object".into());
                }
                self.summary.0.push((log_time, value));
                Ok(())
            }
        }
    }

    fn into_trace(self, message_counts: BTreeMap<String, u64>, truncation: Option<String>) -> Trace {
        Trace {
            run: self.run.into_sorted().into_iter().next(),
            plans: self.plans.into_sorted(),
            measurements: self.measurements.into_sorted(),
            commands: self.commands.into_sorted(),
            controller: self.controller.into_sorted(),
            predictions: self.predictions.into_sorted(),
            ground_truth: self.ground_truth.into_sorted(),
            channel_load: self.channel_load.into_sorted(),
            robot_poses: self.robot_poses.into_sorted(),
            reference_poses: self.reference_poses.into_sorted(),
            logs: self.logs.into_sorted(),
            summary: self.summary.into_sorted().pop(),
            message_counts,
            truncated: truncation.is_some(),
            truncation,
        }
    }
}

/// Reads the trace at `path`.
///
/// A complete file (it ends with the MCAP magic and has a summary section) is read in full:
/// any damage, or a message count that differs from its statistics, is an error. A file
/// without a valid end, such as one whose writer was killed, is read by a streaming reader up to
/// the first record it cannot read (a chunk cut short, a chunk whose CRC fails): the result has
/// every message of the chunks before it and [`Trace::truncated`] set. In both cases a message
/// that is not JSON of its topic's record is an error ([`TraceError::BadMessage`]); messages on
/// topics this crate does not know are counted and skipped.
///
/// A file that does not start with the MCAP magic bytes (including an empty one) is
/// [`TraceError::NotMcap`].
pub fn read_trace(path: impl AsRef<Path>) -> Result<Trace> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| TraceError::Io {
        path: path.to_path_buf(),
        what: "reading the file",
        source,
    })?;
    if bytes.is_empty() {
        return Err(TraceError::NotMcap {
            path: path.to_path_buf(),
            reason: "the file is empty".into(),
        });
    }
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(TraceError::NotMcap {
            path: path.to_path_buf(),
            reason: "it does not start with the MCAP magic bytes".into(),
        });
    }
    let mcap_error = |what: &str, source| TraceError::Mcap {
        path: path.to_path_buf(),
        what: what.into(),
        source,
    };

    // Complete: the file ends with the magic bytes; its summary section must then be readable.
    let complete = bytes.len() >= 2 * mcap::MAGIC.len() && bytes.ends_with(mcap::MAGIC);
    let summary = if complete {
        Summary::read(&bytes).map_err(|e| mcap_error("reading the summary section", e))?
    } else {
        None
    };

    let mut messages = MessageStream::new_with_options(&bytes, Options::ValidateChunkCrcs.into())
        .map_err(|e| mcap_error("opening", e))?;
    let mut collector = Collector::default();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut total: u64 = 0;
    let mut truncation = None;
    loop {
        let message = match messages.next() {
            None => break,
            Some(Ok(m)) => m,
            Some(Err(e)) if !complete => {
                truncation = Some(format!("after {total} messages: {e}"));
                break;
            }
            Some(Err(e)) => return Err(mcap_error(&format!("reading after {total} messages"), e)),
        };
        total += 1;
        let topic_name = message.channel.topic.as_str();
        *counts.entry(topic_name.to_string()).or_insert(0) += 1;
        let Some(topic) = Topic::from_name(topic_name) else {
            continue;
        };
        let bad = |reason: String| TraceError::BadMessage {
            path: path.to_path_buf(),
            topic: topic_name.to_string(),
            sequence: message.sequence,
            log_time: message.log_time,
            reason,
        };
        if message.channel.message_encoding != MESSAGE_ENCODING {
            return Err(bad(format!(
                "message encoding {:?}, not {MESSAGE_ENCODING:?}",
                message.channel.message_encoding
            )));
        }
        match &message.channel.schema {
            Some(schema) if schema.encoding == SCHEMA_ENCODING => {}
            Some(schema) => {
                return Err(bad(format!(
                    "schema encoding {:?}, not {SCHEMA_ENCODING:?}",
                    schema.encoding
                )))
            }
            None => return Err(bad("the channel has no schema".into())),
        }
        collector
            .add(topic, message.log_time, &message.data)
            .map_err(bad)?;
    }

    if let Some(stats) = summary.as_ref().and_then(|s| s.stats.as_ref()) {
        if stats.message_count != total {
            return Err(TraceError::Inconsistent {
                path: path.to_path_buf(),
                reason: format!(
                    "{total} messages read, but the statistics count {}",
                    stats.message_count
                ),
            });
        }
    }
    Ok(collector.into_trace(counts, truncation))
}
