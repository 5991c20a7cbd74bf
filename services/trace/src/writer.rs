//! [`TraceWriter`]: writes the trace as a chunked, compressed MCAP file that stays readable up
//! to its last completed chunk if the writing process is killed.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};

use crate::error::{Result, TraceError};
use crate::records::Record;
use crate::topic::{Topic, MESSAGE_ENCODING, SCHEMA_ENCODING};

/// Bytes of a message record besides its payload: opcode, length, channel id, sequence and
/// the two times.
const MESSAGE_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

/// The zstd level of [`TraceCompression::Zstd`] (see [`TraceWriter::create_with_options`]).
pub const ZSTD_LEVEL: u32 = 1;

/// How chunks are compressed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TraceCompression {
    /// zstd, the default: the best ratio, and what Foxglove and the Python reader expect.
    #[default]
    Zstd,
    /// No compression.
    None,
}

/// When [`TraceWriter`] closes a chunk; a closed chunk is flushed to the file at once.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TraceWriterOptions {
    /// Close the chunk once it holds this many uncompressed bytes (default 256 KiB).
    pub chunk_size: u64,
    /// Close the chunk at the first write after it has been open this long in wall time
    /// (default 1 s), so that a killed writer loses at most about this much of a slow trace.
    /// `None`: only [`TraceWriterOptions::chunk_size`] and [`TraceWriter::flush`] close chunks.
    pub max_chunk_age: Option<Duration>,
    /// The chunks' compression (default zstd).
    pub compression: TraceCompression,
    /// Robots of the run: with more than one, each robot's topics are channels of their own
    /// under `/robot<i>` ([`Topic::channel_name`]).
    pub robots: u32,
}

impl Default for TraceWriterOptions {
    fn default() -> Self {
        Self {
            chunk_size: 256 * 1024,
            max_chunk_age: Some(Duration::from_secs(1)),
            compression: TraceCompression::Zstd,
            robots: 1,
        }
    }
}

/// What [`TraceWriter::finish`] reports.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TraceStats {
    /// Messages written, by channel name (only channels that got any).
    pub messages: BTreeMap<String, u64>,
    /// Chunks written.
    pub chunks: u64,
    /// Messages whose log time was raised to their channel's previous one (see
    /// [`TraceWriter::write`]).
    pub clamped_log_times: u64,
}

#[derive(Clone, Copy, Debug)]
struct ChannelState {
    id: u16,
    next_sequence: u32,
    last_log_time: u64,
    count: u64,
}

/// Writes a trace: one MCAP channel per [`Topic`] (schema encoding `jsonschema`, message
/// encoding `json`), registered on the topic's first message.
///
/// The file is chunked and compressed. Each chunk is built in memory and appended whole, then
/// the file is flushed, so a process killed at any point (even SIGKILL) leaves every completed
/// chunk readable by a streaming reader ([`read_trace`](crate::read_trace) falls back to one
/// and reports `truncated`). A chunk is closed when it reaches
/// [`TraceWriterOptions::chunk_size`], when it is older than
/// [`TraceWriterOptions::max_chunk_age`] at a write, right after a `/run` or `/plan` message
/// (so that they survive any crash), and on [`TraceWriter::flush`].
///
/// Call [`TraceWriter::finish`] to write the summary section and see errors. Dropping the
/// writer without it (e.g. during a panic's unwinding) still finishes the file, ignoring errors;
/// only a killed process leaves a file without its summary section.
pub struct TraceWriter {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    options: TraceWriterOptions,
    /// Per topic, per robot.
    channels: Vec<Vec<Option<ChannelState>>>,
    payload: Vec<u8>,
    /// Per topic: its schema's id, once registered.
    schemas: [Option<u16>; Topic::ALL.len()],
    chunk_bytes: u64,
    chunk_opened: Option<Instant>,
    chunks: u64,
    clamped_log_times: u64,
}

impl TraceWriter {
    /// Creates (or truncates) the file at `path` with the default options.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        Self::create_with_options(path, TraceWriterOptions::default())
    }

    /// Creates (or truncates) the file at `path`.
    pub fn create_with_options(path: impl AsRef<Path>, options: TraceWriterOptions) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| TraceError::Io {
            path: path.clone(),
            what: "creating the file",
            source,
        })?;
        let compression = match options.compression {
            TraceCompression::Zstd => Some(Compression::Zstd),
            TraceCompression::None => None,
        };
        let writer = WriteOptions::new()
            .library(format!(
                "stc-trace/{} ({})",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ))
            .compression(compression)
            // Chunks are closed by this writer (see `write`), not by the library.
            .chunk_size(None)
            // Build each chunk in memory and append it whole: the file only ever grows at its
            // end and never holds a chunk header that is patched later.
            .disable_seeking(true)
            // The monitor shares the machine with the control loop: compress on this thread.
            .compression_threads(0)
            // zstd level 1 (the library's default is 3): the monitor's largest single cost
            // (a third of its CPU time at level 3) is compressing the trace's chunks, and
            // level 1 compresses them ~2× faster for traces ~10 % larger; readers decompress
            // any level alike (BENCHMARKS.md).
            .compression_level(ZSTD_LEVEL)
            .create(BufWriter::new(file))
            .and_then(|mut writer| {
                // Put the magic and header on disk now: a writer killed before its first chunk
                // leaves a valid, empty, truncated trace rather than an empty file.
                writer.flush()?;
                Ok(writer)
            })
            .map_err(|source| TraceError::Mcap {
                path: path.clone(),
                what: "writing the header".into(),
                source,
            })?;
        Ok(Self {
            path,
            writer: Some(writer),
            options,
            channels: vec![Vec::new(); Topic::ALL.len()],
            schemas: [None; Topic::ALL.len()],
            payload: Vec::with_capacity(1024),
            chunk_bytes: 0,
            chunk_opened: None,
            chunks: 0,
            clamped_log_times: 0,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages written so far on `topic` (every robot's).
    pub fn message_count(&self, topic: Topic) -> u64 {
        self.channels[topic as usize]
            .iter()
            .flatten()
            .map(|c| c.count)
            .sum()
    }

    /// Messages so far whose log time was clamped (see [`TraceWriter::write`]).
    pub fn clamped_log_times(&self) -> u64 {
        self.clamped_log_times
    }

    /// Writes `record` on its topic with log time `log_time_ns` (run time, ns).
    ///
    /// Refused with [`TraceError::InvalidRecord`], writing nothing, when `log_time_ns` is
    /// negative or the record does not match its schema (a NaN or infinite float, a string
    /// outside its fixed set, a Foxglove timestamp before 0, a summary that is not an object).
    ///
    /// Log times never decrease within a channel: a log time below the channel's previous one
    /// is **clamped** up to it (and counted in [`TraceWriter::clamped_log_times`]); the
    /// message's publish time keeps the requested value, and the record itself is unchanged.
    /// Each channel numbers its messages 0, 1, 2, … in its `sequence` field.
    pub fn write(&mut self, record: &Record, log_time_ns: i64) -> Result<()> {
        self.write_for(0, record, log_time_ns)
    }

    /// [`write`](Self::write) on the channel of robot `robot` (a robot's topics; the run's
    /// topics have one channel whatever the robot).
    pub fn write_for(&mut self, robot: u32, record: &Record, log_time_ns: i64) -> Result<()> {
        let topic = record.topic();
        let robot = if topic.per_robot() { robot } else { 0 };
        let refuse = |reason: String| TraceError::InvalidRecord {
            path: self.path.clone(),
            topic: topic.name(),
            reason,
        };
        let requested = u64::try_from(log_time_ns)
            .map_err(|_| refuse(format!("log time {log_time_ns} ns is negative")))?;
        self.payload.clear();
        record.to_json(&mut self.payload).map_err(refuse)?;

        let mut channel = self.channel(topic, robot)?;
        let log_time = if requested < channel.last_log_time {
            self.clamped_log_times += 1;
            channel.last_log_time
        } else {
            requested
        };
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: channel.next_sequence,
            log_time,
            publish_time: requested,
        };
        let writer = self.writer.as_mut().expect("the writer is only taken by finish");
        writer
            .write_to_known_channel(&header, &self.payload)
            .map_err(|source| TraceError::Mcap {
                path: self.path.clone(),
                what: format!("writing a message on {}", topic.name()),
                source,
            })?;
        channel.next_sequence = channel.next_sequence.wrapping_add(1);
        channel.last_log_time = log_time;
        channel.count += 1;
        self.channels[topic as usize][robot as usize] = Some(channel);
        self.chunk_bytes += MESSAGE_OVERHEAD + self.payload.len() as u64;
        let opened = *self.chunk_opened.get_or_insert_with(Instant::now);

        let full = self.chunk_bytes >= self.options.chunk_size;
        let old = self
            .options
            .max_chunk_age
            .is_some_and(|age| opened.elapsed() >= age);
        if full || old || matches!(topic, Topic::Run | Topic::Plan) {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk, if any, and flushes the file to the operating system, so that
    /// everything written so far survives the process being killed.
    pub fn flush(&mut self) -> Result<()> {
        if self.chunk_opened.is_none() {
            return Ok(());
        }
        let writer = self.writer.as_mut().expect("the writer is only taken by finish");
        writer.flush().map_err(|source| TraceError::Mcap {
            path: self.path.clone(),
            what: "closing a chunk".into(),
            source,
        })?;
        self.chunks += 1;
        self.chunk_bytes = 0;
        self.chunk_opened = None;
        Ok(())
    }

    /// Closes the last chunk, writes the summary section (schemas, channels, statistics,
    /// chunk indexes) and the footer, and flushes and syncs the file.
    pub fn finish(mut self) -> Result<TraceStats> {
        if self.chunk_opened.is_some() {
            self.chunks += 1;
        }
        let mut writer = self.writer.take().expect("the writer is only taken by finish");
        let mcap_error = |what: &str, source| TraceError::Mcap {
            path: self.path.clone(),
            what: what.into(),
            source,
        };
        writer
            .finish()
            .map_err(|e| mcap_error("writing the summary section", e))?;
        let file = writer.into_inner().into_inner().map_err(|e| TraceError::Io {
            path: self.path.clone(),
            what: "flushing the file",
            source: e.into_error(),
        })?;
        file.sync_data().map_err(|source| TraceError::Io {
            path: self.path.clone(),
            what: "syncing the file",
            source,
        })?;
        let robots = self.options.robots;
        let messages = Topic::ALL
            .iter()
            .flat_map(|&t| {
                self.channels[t as usize]
                    .iter()
                    .enumerate()
                    .filter_map(move |(r, c)| c.map(|c| (t.channel_name(r as u32, robots), c.count)))
            })
            .collect();
        Ok(TraceStats {
            messages,
            chunks: self.chunks,
            clamped_log_times: self.clamped_log_times,
        })
    }

    /// The channel of `topic` for `robot`, registering its schema and channel on first use.
    fn channel(&mut self, topic: Topic, robot: u32) -> Result<ChannelState> {
        let slots = &mut self.channels[topic as usize];
        if slots.len() <= robot as usize {
            slots.resize(robot as usize + 1, None);
        }
        if let Some(channel) = slots[robot as usize] {
            return Ok(channel);
        }
        let name = topic.channel_name(robot, self.options.robots);
        let schema_id = match self.schemas[topic as usize] {
            Some(id) => id,
            None => {
                let writer = self.writer.as_mut().expect("the writer is only taken by finish");
                let schema = topic.schema();
                let id = writer
                    .add_schema(topic.schema_name(), SCHEMA_ENCODING, schema.as_bytes())
                    .map_err(|source| TraceError::Mcap {
                        path: self.path.clone(),
                        what: format!("registering the schema of {name}"),
                        source,
                    })?;
                self.chunk_bytes += (schema.len() + topic.schema_name().len()) as u64 + 32;
                self.schemas[topic as usize] = Some(id);
                id
            }
        };
        let writer = self.writer.as_mut().expect("the writer is only taken by finish");
        let id = writer
            .add_channel(schema_id, &name, MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(|source| TraceError::Mcap {
                path: self.path.clone(),
                what: format!("registering the channel {name}"),
                source,
            })?;
        // The schema and channel records go into the open chunk.
        self.chunk_bytes += name.len() as u64 + 32;
        self.chunk_opened.get_or_insert_with(Instant::now);
        let channel = ChannelState {
            id,
            next_sequence: 0,
            last_log_time: 0,
            count: 0,
        };
        self.channels[topic as usize][robot as usize] = Some(channel);
        Ok(channel)
    }
}
