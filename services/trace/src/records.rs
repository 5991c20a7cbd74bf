//! The record types of the trace and the [`Record`] enum that carries any of them to
//! [`TraceWriter::write`](crate::TraceWriter::write).
//!
//! The messages of the system are recorded as they are: the wire types of `ipc-types`
//! ([`Measurement`], [`Command`], [`ControlOutput`], [`PredictionMsg`], [`PlanMessage`],
//! [`PoseSampleWire`]), serialised by their serde derive, their JSON Schemas derived from the
//! same types ([`crate::Topic::schema`]). Only what the monitor computes ([`RunInfo`],
//! [`ChannelLoadRecord`]) and Foxglove's well-known types ([`PoseInFrame`], [`Log`]) are
//! defined here. A record with a NaN or infinite float is refused (serde_json would write
//! `null`, which no schema allows).

use ipc_types::messages::{
    Command, ControlOutput, Measurement, MediumStep, PlanMessage, PoseSampleWire, PredictionMsg,
};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize, Serializer};

use crate::topic::Topic;

/// The values allowed in [`RunInfo::clock`].
pub const CLOCKS: [&str; 2] = ["sim", "wall"];
/// The frame of every [`PoseInFrame`] of the trace.
pub const WORLD_FRAME: &str = "world";

/// Serializes an `f64`, failing on NaN and ±∞ instead of writing `null`.
pub fn finite<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    if value.is_finite() {
        serializer.serialize_f64(*value)
    } else {
        Err(serde::ser::Error::custom(format_args!(
            "non-finite float {value} cannot be written"
        )))
    }
}

/// `/run`: what this run is, written once at its start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunInfo {
    /// A unique name of the run.
    pub run_id: String,
    /// The robots of the run.
    pub robots: u32,
    /// The scenario's name.
    pub scenario: String,
    /// The triggering rule's name.
    pub trigger: String,
    /// The clock the run was timed with: one of [`CLOCKS`] (`"sim"` or `"wall"`).
    pub clock: String,
    /// The run's horizon, in ns of run time.
    pub horizon_ns: i64,
    /// The step of the metric grid (the ground truth's), in ns.
    pub metric_step_ns: i64,
    /// The scenario as TOML, verbatim.
    pub scenario_toml: String,
}

/// `/channel/load`: cumulative load on the shared channel at a run time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ChannelLoadRecord {
    /// Run time of the sample, ns.
    pub t_ns: i64,
    /// Measurements published so far.
    pub uplink_publishes: u64,
    /// Commands published so far.
    pub downlink_publishes: u64,
    /// Wireless channel accesses so far (uplink + downlink).
    pub wireless_accesses: u64,
    /// Bytes sent on the wireless channel so far.
    pub wireless_bytes: u64,
    /// Accesses per second of run time.
    #[serde(serialize_with = "finite")]
    pub accesses_per_s: f64,
    /// Fraction of the channel's capacity in use.
    #[serde(serialize_with = "finite")]
    pub channel_utilisation: f64,
}

/// A time as Foxglove writes it: whole seconds and nanoseconds `0 ≤ nsec ≤ 999 999 999`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema)]
pub struct Timestamp {
    /// Whole seconds, rounded towards −∞ (so `nsec` is never negative). Foxglove requires
    /// `sec ≥ 0`, so the writer rejects a negative one.
    pub sec: i64,
    /// Nanoseconds past `sec`, `0..=999_999_999`.
    #[schemars(range(max = 999_999_999))]
    pub nsec: u32,
}

impl Timestamp {
    /// The timestamp of `t_ns` nanoseconds: floor division, exact for every `i64`
    /// (−1 ns is `{sec: -1, nsec: 999_999_999}`).
    pub fn from_ns(t_ns: i64) -> Self {
        Self {
            sec: t_ns.div_euclid(1_000_000_000),
            nsec: t_ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since 0; the inverse of [`Timestamp::from_ns`] (saturating outside `i64`).
    pub fn to_ns(self) -> i64 {
        let ns = i128::from(self.sec) * 1_000_000_000 + i128::from(self.nsec);
        ns.clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64
    }
}

/// A 3-vector, `foxglove.Vector3`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Vector3 {
    /// x.
    #[serde(serialize_with = "finite")]
    pub x: f64,
    /// y.
    #[serde(serialize_with = "finite")]
    pub y: f64,
    /// z.
    #[serde(serialize_with = "finite")]
    pub z: f64,
}

/// A unit quaternion, `foxglove.Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Quaternion {
    /// x.
    #[serde(serialize_with = "finite")]
    pub x: f64,
    /// y.
    #[serde(serialize_with = "finite")]
    pub y: f64,
    /// z.
    #[serde(serialize_with = "finite")]
    pub z: f64,
    /// w.
    #[serde(serialize_with = "finite")]
    pub w: f64,
}

/// A position and orientation, `foxglove.Pose`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Pose3 {
    /// Position, m.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `/robot/pose` and `/reference/pose`: Foxglove's well-known `foxglove.PoseInFrame`, so that
/// Foxglove's 3D and Plot panels show them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PoseInFrame {
    /// The time of the pose.
    pub timestamp: Timestamp,
    /// The frame of the pose, [`WORLD_FRAME`] in this project.
    pub frame_id: String,
    /// The pose.
    pub pose: Pose3,
}

impl PoseInFrame {
    /// The planar pose (x, y, θ) at run time `t_ns`, in frame [`WORLD_FRAME`], at z = 0 with the
    /// heading as the rotation about z: quaternion (0, 0, sin θ/2, cos θ/2).
    pub fn from_planar(t_ns: i64, x: f64, y: f64, theta: f64) -> Self {
        let (s, c) = (theta / 2.0).sin_cos();
        Self {
            timestamp: Timestamp::from_ns(t_ns),
            frame_id: WORLD_FRAME.to_string(),
            pose: Pose3 {
                position: Vector3 { x, y, z: 0.0 },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: s,
                    w: c,
                },
            },
        }
    }

    /// The heading θ ∈ (−π, π] of the rotation about z this pose holds.
    pub fn heading(&self) -> f64 {
        let q = self.pose.orientation;
        2.0 * q.z.atan2(q.w)
    }
}

/// The level of a [`Log`], `foxglove.LogLevel`: an integer 0–5 on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum LogLevel {
    /// 0.
    Unknown = 0,
    /// 1.
    Debug = 1,
    /// 2.
    Info = 2,
    /// 3.
    Warning = 3,
    /// 4.
    Error = 4,
    /// 5.
    Fatal = 5,
}

impl LogLevel {
    /// The level of a wire value 0–5.
    pub fn from_u8(value: u8) -> Option<Self> {
        Some(match value {
            0 => Self::Unknown,
            1 => Self::Debug,
            2 => Self::Info,
            3 => Self::Warning,
            4 => Self::Error,
            5 => Self::Fatal,
            _ => return None,
        })
    }
}

impl Serialize for LogLevel {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_u8(*self as u8)
    }
}

impl JsonSchema for LogLevel {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "foxglove.LogLevel".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "description": "Log level: 0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal",
            "type": "integer",
            "minimum": 0,
            "maximum": 5,
        })
    }
}

impl<'de> Deserialize<'de> for LogLevel {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let value = u8::deserialize(deserializer)?;
        Self::from_u8(value)
            .ok_or_else(|| serde::de::Error::custom(format_args!("log level {value} is not in 0..=5")))
    }
}

/// `/log`: Foxglove's well-known `foxglove.Log`, shown by Foxglove's Log panel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Log {
    /// The time of the message.
    pub timestamp: Timestamp,
    /// Its level.
    pub level: LogLevel,
    /// The text.
    pub message: String,
    /// The process or component that logged it.
    pub name: String,
    /// Source file, or empty.
    pub file: String,
    /// Source line, or 0.
    pub line: u32,
}

impl Log {
    /// A message from `name` at run time `t_ns`, with no source location.
    pub fn new(t_ns: i64, level: LogLevel, name: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            timestamp: Timestamp::from_ns(t_ns),
            level,
            message: message.into(),
            name: name.into(),
            file: String::new(),
            line: 0,
        }
    }
}

/// Any message of the trace, tagged with its topic: what [`TraceWriter::write`](crate::TraceWriter::write)
/// takes (with the robot, for a robot's topics).
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    /// `/run`.
    Run(RunInfo),
    /// `/plan`.
    Plan(PlanMessage),
    /// `/uplink/measurement`.
    Measurement(Measurement),
    /// `/downlink/command`.
    Command(Command),
    /// `/controller/output`.
    Controller(ControlOutput),
    /// `/scheduler/prediction`.
    Prediction(PredictionMsg),
    /// `/ground_truth`: one sample of the metric grid.
    GroundTruth(PoseSampleWire),
    /// `/channel/load`.
    ChannelLoad(ChannelLoadRecord),
    /// `/robot/pose`.
    RobotPose(PoseInFrame),
    /// `/reference/pose`.
    ReferencePose(PoseInFrame),
    /// `/log`.
    Log(Log),
    /// `/summary`: a free-form JSON object, written once at the end.
    Summary(serde_json::Value),
    /// `/channel/access`: a transmission attempt on a fleet's shared medium.
    Access(MediumStep),
    /// `/channel/medium`: another step of a fleet's shared medium.
    MediumLog(MediumStep),
}

impl Record {
    /// The topic the record is written to.
    pub fn topic(&self) -> Topic {
        match self {
            Record::Run(_) => Topic::Run,
            Record::Plan(_) => Topic::Plan,
            Record::Measurement(_) => Topic::Measurement,
            Record::Command(_) => Topic::Command,
            Record::Controller(_) => Topic::Controller,
            Record::Prediction(_) => Topic::Prediction,
            Record::GroundTruth(_) => Topic::GroundTruth,
            Record::ChannelLoad(_) => Topic::ChannelLoad,
            Record::RobotPose(_) => Topic::RobotPose,
            Record::ReferencePose(_) => Topic::ReferencePose,
            Record::Log(_) => Topic::Log,
            Record::Summary(_) => Topic::Summary,
            Record::Access(_) => Topic::Access,
            Record::MediumLog(_) => Topic::MediumLog,
        }
    }

    /// Appends the record's JSON to `out`. Fails on a non-finite float or a value its schema
    /// does not allow (a clock other than `sim`/`wall`, a negative Foxglove timestamp, a
    /// summary that is not an object), so that every message written matches its schema.
    pub fn to_json(&self, out: &mut Vec<u8>) -> Result<(), String> {
        self.validate()?;
        let result = match self {
            Record::Run(r) => serde_json::to_writer(&mut *out, r),
            Record::Plan(r) => serde_json::to_writer(&mut *out, r),
            Record::Measurement(r) => serde_json::to_writer(&mut *out, r),
            Record::Command(r) => serde_json::to_writer(&mut *out, r),
            Record::Controller(r) => serde_json::to_writer(&mut *out, r),
            Record::Prediction(r) => serde_json::to_writer(&mut *out, r),
            Record::GroundTruth(r) => serde_json::to_writer(&mut *out, r),
            Record::ChannelLoad(r) => serde_json::to_writer(&mut *out, r),
            Record::RobotPose(r) | Record::ReferencePose(r) => serde_json::to_writer(&mut *out, r),
            Record::Log(r) => serde_json::to_writer(&mut *out, r),
            Record::Summary(r) => serde_json::to_writer(&mut *out, r),
            Record::Access(r) | Record::MediumLog(r) => serde_json::to_writer(&mut *out, r),
        };
        result.map_err(|e| e.to_string())
    }

    /// Whether [`Record::to_json`] writes the record, without serialising it: every way it can
    /// fail (the schema constraints that serde cannot express, and the non-finite floats that
    /// `finite` refuses). Cheap: the monitor asks it of every message it queues for the trace.
    pub fn validate(&self) -> Result<(), String> {
        fn finite(ok: bool) -> Result<(), String> {
            ok.then_some(())
                .ok_or_else(|| "non-finite float cannot be written".to_string())
        }
        fn foxglove_time(t: &Timestamp) -> Result<(), String> {
            if (0..=i64::from(u32::MAX)).contains(&t.sec) && t.nsec <= 999_999_999 {
                Ok(())
            } else {
                Err(format!(
                    "timestamp {t:?} is outside Foxglove's range (0 ≤ sec < 2^32, nsec < 1e9)"
                ))
            }
        }
        match self {
            Record::Run(r) if !CLOCKS.contains(&r.clock.as_str()) => {
                Err(format!("clock is {:?}, not one of {CLOCKS:?}", r.clock))
            }
            Record::Plan(p) => finite(p.header.is_finite() && p.segments.iter().all(|s| s.is_finite())),
            Record::Measurement(m) => finite(m.is_finite()),
            Record::Command(c) => finite(c.is_finite()),
            Record::Controller(o) => finite(o.is_finite()),
            Record::GroundTruth(s) => finite(s.is_finite()),
            Record::ChannelLoad(l) => {
                finite(l.accesses_per_s.is_finite() && l.channel_utilisation.is_finite())
            }
            Record::RobotPose(r) | Record::ReferencePose(r) => {
                let (p, q) = (r.pose.position, r.pose.orientation);
                finite([p.x, p.y, p.z, q.x, q.y, q.z, q.w].iter().all(|v| v.is_finite()))?;
                foxglove_time(&r.timestamp)
            }
            Record::Log(r) => foxglove_time(&r.timestamp),
            Record::Summary(v) if !v.is_object() => Err("the summary is not a JSON object".to_string()),
            _ => Ok(()),
        }
    }
}

macro_rules! record_from {
    ($($ty:ty => $variant:ident),* $(,)?) => {
        $(impl From<$ty> for Record {
            fn from(r: $ty) -> Self {
                Record::$variant(r)
            }
        })*
    };
}

record_from!(
    RunInfo => Run,
    PlanMessage => Plan,
    Measurement => Measurement,
    Command => Command,
    ControlOutput => Controller,
    PredictionMsg => Prediction,
    PoseSampleWire => GroundTruth,
    ChannelLoadRecord => ChannelLoad,
    Log => Log,
);
