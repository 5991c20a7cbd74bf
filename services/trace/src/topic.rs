//! The topics of the trace, one channel each, with their schema names and JSON Schemas.

use std::sync::OnceLock;

use serde_json::{json, Map, Value};

/// Topic of [`RunInfo`](crate::RunInfo).
pub const TOPIC_RUN: &str = "/run";
/// Topic of [`PlanRecord`](crate::PlanRecord).
pub const TOPIC_PLAN: &str = "/plan";
/// Topic of [`MeasurementRecord`](crate::MeasurementRecord).
pub const TOPIC_MEASUREMENT: &str = "/uplink/measurement";
/// Topic of [`CommandRecord`](crate::CommandRecord).
pub const TOPIC_COMMAND: &str = "/downlink/command";
/// Topic of [`ControllerRecord`](crate::ControllerRecord).
pub const TOPIC_CONTROLLER: &str = "/controller/output";
/// Topic of [`PredictionRecord`](crate::PredictionRecord).
pub const TOPIC_PREDICTION: &str = "/scheduler/prediction";
/// Topic of [`GroundTruthRecord`](crate::GroundTruthRecord).
pub const TOPIC_GROUND_TRUTH: &str = "/ground_truth";
/// Topic of [`ChannelLoadRecord`](crate::ChannelLoadRecord).
pub const TOPIC_CHANNEL_LOAD: &str = "/channel/load";
/// Topic of the robot's [`PoseInFrame`](crate::PoseInFrame).
pub const TOPIC_ROBOT_POSE: &str = "/robot/pose";
/// Topic of the reference's [`PoseInFrame`](crate::PoseInFrame).
pub const TOPIC_REFERENCE_POSE: &str = "/reference/pose";
/// Topic of [`Log`](crate::Log).
pub const TOPIC_LOG: &str = "/log";
/// Topic of the run's summary, a free-form JSON object.
pub const TOPIC_SUMMARY: &str = "/summary";

/// The schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// The message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";

/// A topic of the trace.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Topic {
    /// [`TOPIC_RUN`].
    Run,
    /// [`TOPIC_PLAN`].
    Plan,
    /// [`TOPIC_MEASUREMENT`].
    Measurement,
    /// [`TOPIC_COMMAND`].
    Command,
    /// [`TOPIC_CONTROLLER`].
    Controller,
    /// [`TOPIC_PREDICTION`].
    Prediction,
    /// [`TOPIC_GROUND_TRUTH`].
    GroundTruth,
    /// [`TOPIC_CHANNEL_LOAD`].
    ChannelLoad,
    /// [`TOPIC_ROBOT_POSE`].
    RobotPose,
    /// [`TOPIC_REFERENCE_POSE`].
    ReferencePose,
    /// [`TOPIC_LOG`].
    Log,
    /// [`TOPIC_SUMMARY`].
    Summary,
}

impl Topic {
    /// Every topic, in this order (the order of [`Topic`]'s variants).
    pub const ALL: [Topic; 12] = [
        Topic::Run,
        Topic::Plan,
        Topic::Measurement,
        Topic::Command,
        Topic::Controller,
        Topic::Prediction,
        Topic::GroundTruth,
        Topic::ChannelLoad,
        Topic::RobotPose,
        Topic::ReferencePose,
        Topic::Log,
        Topic::Summary,
    ];

    /// The topic's name, e.g. `/uplink/measurement`.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Run => TOPIC_RUN,
            Topic::Plan => TOPIC_PLAN,
            Topic::Measurement => TOPIC_MEASUREMENT,
            Topic::Command => TOPIC_COMMAND,
            Topic::Controller => TOPIC_CONTROLLER,
            Topic::Prediction => TOPIC_PREDICTION,
            Topic::GroundTruth => TOPIC_GROUND_TRUTH,
            Topic::ChannelLoad => TOPIC_CHANNEL_LOAD,
            Topic::RobotPose => TOPIC_ROBOT_POSE,
            Topic::ReferencePose => TOPIC_REFERENCE_POSE,
            Topic::Log => TOPIC_LOG,
            Topic::Summary => TOPIC_SUMMARY,
        }
    }

    /// The topic of a name, if it is one of the trace's.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The name of the topic's schema: Foxglove's well-known names for the poses and the log
    /// (`foxglove.PoseInFrame`, `foxglove.Log`), `stc.*` for the others.
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::Run => "stc.RunInfo",
            Topic::Plan => "stc.Plan",
            Topic::Measurement => "stc.Measurement",
            Topic::Command => "stc.Command",
            Topic::Controller => "stc.ControllerOutput",
            Topic::Prediction => "stc.Prediction",
            Topic::GroundTruth => "stc.GroundTruth",
            Topic::ChannelLoad => "stc.ChannelLoad",
            Topic::RobotPose | Topic::ReferencePose => "foxglove.PoseInFrame",
            Topic::Log => "foxglove.Log",
            Topic::Summary => "stc.Summary",
        }
    }

    /// The topic's JSON Schema (encoding [`SCHEMA_ENCODING`]), as written to the trace.
    pub fn schema(self) -> &'static str {
        static SCHEMAS: OnceLock<Vec<String>> = OnceLock::new();
        let all = SCHEMAS.get_or_init(|| Topic::ALL.iter().map(|t| t.schema_value().to_string()).collect());
        &all[self as usize]
    }

    /// The topic's JSON Schema as a value.
    pub fn schema_value(self) -> Value {
        let title = self.schema_name();
        match self {
            Topic::Run => record(
                title,
                "What the run is, written once at its start",
                [
                    ("run_id", string()),
                    ("robot_id", uint(u32::MAX.into())),
                    ("scenario", string()),
                    ("trigger", string()),
                    ("clock", one_of_strings(&crate::CLOCKS)),
                    ("horizon_ns", int()),
                    ("metric_step_ns", int()),
                    ("scenario_toml", string()),
                ],
            ),
            Topic::Plan => record(
                title,
                "A version of the reference plan",
                [
                    ("version", uint(u64::MAX)),
                    (
                        "start",
                        record(
                            "stc.PlanarPose",
                            "Planar pose, m and rad",
                            [("x", number()), ("y", number()), ("theta", number())],
                        ),
                    ),
                    (
                        "segments",
                        json!({
                            "type": "array",
                            "items": record(
                                "stc.Segment",
                                "Constant-velocity piece of the plan",
                                [("duration_ns", int()), ("v", number()), ("w", number())],
                            ),
                        }),
                    ),
                ],
            ),
            Topic::Measurement => record(
                title,
                "A measurement published by the robot on the shared channel",
                [
                    ("seq", uint(u64::MAX)),
                    ("t_ns", int()),
                    ("sample_time_ns", int()),
                    ("update_index", uint(u64::MAX)),
                    ("x", number()),
                    ("y", number()),
                    ("theta", number()),
                    ("bytes", uint(u32::MAX.into())),
                    ("held_v", number()),
                    ("held_w", number()),
                    ("link_seq", uint(u64::MAX)),
                    ("send_ns", int()),
                    ("arrival_ns", int()),
                    ("attempt", uint(u32::MAX.into())),
                    ("delivered", uint(u8::MAX.into())),
                    ("duplicate", uint(u8::MAX.into())),
                ],
            ),
            Topic::Command => record(
                title,
                "A command published to the robot on the shared channel",
                [
                    ("seq", uint(u64::MAX)),
                    ("t_ns", int()),
                    ("update_index", uint(u64::MAX)),
                    ("v", number()),
                    ("w", number()),
                    ("t_k_ns", int()),
                    ("t_next_ns", int()),
                    ("apply_from_ns", int()),
                    ("bytes", uint(u32::MAX.into())),
                    ("link_seq", uint(u64::MAX)),
                    ("send_ns", int()),
                    ("arrival_ns", int()),
                    ("attempt", uint(u32::MAX.into())),
                    ("delivered", uint(u8::MAX.into())),
                    ("duplicate", uint(u8::MAX.into())),
                ],
            ),
            Topic::Controller => record(
                title,
                "What the controller computed at an update",
                [
                    ("seq", uint(u64::MAX)),
                    ("t_ns", int()),
                    ("update_index", uint(u64::MAX)),
                    ("v", number()),
                    ("w", number()),
                    ("lyapunov", number()),
                    ("lyapunov_rate", number()),
                    ("phase", one_of_strings(&crate::PHASES)),
                    ("stopped", json!({"type": "boolean"})),
                    ("switch_time_ns", json!({"type": ["integer", "null"]})),
                    ("reference_epoch_ns", int()),
                ],
            ),
            Topic::Prediction => record(
                title,
                "When the scheduler predicts the next update, and why",
                [
                    ("seq", uint(u64::MAX)),
                    ("t_ns", int()),
                    ("update_index", uint(u64::MAX)),
                    ("t_k_ns", int()),
                    ("t_next_ns", int()),
                    ("reason", one_of_strings(&crate::REASONS)),
                    ("plan_version", uint(u64::MAX)),
                ],
            ),
            Topic::GroundTruth => record(
                title,
                "The robot's true pose at a sample of the metric grid",
                [
                    ("t_ns", int()),
                    ("x", number()),
                    ("y", number()),
                    ("theta", number()),
                ],
            ),
            Topic::ChannelLoad => record(
                title,
                "Cumulative load on the shared channel",
                [
                    ("t_ns", int()),
                    ("uplink_publishes", uint(u64::MAX)),
                    ("downlink_publishes", uint(u64::MAX)),
                    ("wireless_accesses", uint(u64::MAX)),
                    ("wireless_bytes", uint(u64::MAX)),
                    ("accesses_per_s", number()),
                    ("channel_utilisation", number()),
                ],
            ),
            Topic::RobotPose | Topic::ReferencePose => foxglove(
                title,
                "A timestamped pose for an object or reference frame in 3D space",
                [
                    ("timestamp", time()),
                    ("frame_id", string()),
                    (
                        "pose",
                        foxglove(
                            "foxglove.Pose",
                            "Pose in 3D space",
                            [
                                (
                                    "position",
                                    foxglove(
                                        "foxglove.Vector3",
                                        "Point denoting position in 3D space",
                                        [("x", number()), ("y", number()), ("z", number())],
                                    ),
                                ),
                                (
                                    "orientation",
                                    foxglove(
                                        "foxglove.Quaternion",
                                        "Quaternion denoting orientation in 3D space",
                                        [("x", number()), ("y", number()), ("z", number()), ("w", number())],
                                    ),
                                ),
                            ],
                        ),
                    ),
                ],
            ),
            Topic::Log => {
                let levels = ["UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"];
                let level = json!({
                    "title": "foxglove.LogLevel",
                    "description": "Log level",
                    "oneOf": levels.iter().enumerate()
                        .map(|(i, name)| json!({"title": name, "const": i}))
                        .collect::<Vec<_>>(),
                });
                foxglove(
                    title,
                    "A log message",
                    [
                        ("timestamp", time()),
                        ("level", level),
                        ("message", string()),
                        ("name", string()),
                        ("file", string()),
                        ("line", uint(u32::MAX.into())),
                    ],
                )
            }
            Topic::Summary => json!({
                "title": title,
                "description": "Summary of the run, a free-form object written once at its end",
                "type": "object",
            }),
        }
    }
}

fn string() -> Value {
    json!({"type": "string"})
}

fn number() -> Value {
    json!({"type": "number"})
}

fn int() -> Value {
    json!({"type": "integer", "minimum": i64::MIN, "maximum": i64::MAX})
}

fn uint(max: u64) -> Value {
    json!({"type": "integer", "minimum": 0, "maximum": max})
}

fn one_of_strings(values: &[&str]) -> Value {
    json!({"type": "string", "enum": values})
}

fn time() -> Value {
    foxglove(
        "time",
        "Timestamp",
        [("sec", uint(u32::MAX.into())), ("nsec", uint(999_999_999))],
    )
}

fn object<const N: usize>(
    title: &str,
    description: &str,
    properties: [(&str, Value); N],
) -> Map<String, Value> {
    let mut schema = Map::new();
    schema.insert("title".into(), title.into());
    schema.insert("description".into(), description.into());
    schema.insert("type".into(), "object".into());
    schema.insert(
        "required".into(),
        properties.iter().map(|(k, _)| Value::from(*k)).collect(),
    );
    schema.insert(
        "properties".into(),
        properties
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect::<Map<_, _>>()
            .into(),
    );
    schema
}

/// A project record: every field required, no others allowed.
fn record<const N: usize>(title: &str, description: &str, properties: [(&str, Value); N]) -> Value {
    let mut schema = object(title, description, properties);
    schema.insert("additionalProperties".into(), false.into());
    schema.into()
}

/// A Foxglove schema as published, with every field required.
fn foxglove<const N: usize>(title: &str, description: &str, properties: [(&str, Value); N]) -> Value {
    object(title, description, properties).into()
}
