//! The viewer's own JSON messages (message encoding `json`, schema encoding `jsonschema`), with
//! their JSON Schemas generated from these Rust types by `schemars`.
//!
//! The poses, paths and update markers use Foxglove's well-known schemas instead (protobuf,
//! from the SDK); see the crate documentation for the list of channels.

use schemars::generate::SchemaSettings;
use schemars::JsonSchema;
use serde::Serialize;

/// `/run`: what is being shown.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct RunMessage {
    /// The scenario's name.
    pub scenario: String,
    /// The triggering rule.
    pub trigger: String,
    /// `sim` or `wall`, or `replay` for `stc replay`.
    pub clock: String,
    /// Number of robots (ids `0..robots`).
    pub robots: u32,
    /// The run's horizon, s.
    pub horizon_s: f64,
}

/// `/robot<i>/update`: one update of robot `i` (one uplink measurement answered by one
/// downlink command).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, JsonSchema)]
pub struct UpdateMessage {
    /// The robot.
    pub robot: u32,
    /// 1 for the robot's first update seen by the viewer, then 2, 3, …
    pub index: u64,
    /// Run time of the update, s.
    pub t_s: f64,
    /// Where the robot was (its measured position), m.
    pub x: f64,
    /// Where the robot was, m.
    pub y: f64,
    /// Time since the robot's previous update, s (0 for its first).
    pub interval_s: f64,
    /// The next update instant the scheduler predicted, s, if the feeder gave it.
    pub next_t_s: Option<f64>,
}

/// `/robot<i>/track`: what the page draws of robot `i` — its pose and its reference now, and the
/// points of its decimated path and reference path added since the previous `/robot<i>/track`
/// message (a client that subscribes gets one message with the whole path so far first).
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct TrackMessage {
    /// The robot.
    pub robot: u32,
    /// Run time of the latest pose, s.
    pub t_s: f64,
    /// The robot's pose `[x, y, theta]` (m, m, rad).
    pub pose: [f64; 3],
    /// The reference pose `[x, y, theta]`.
    pub reference: [f64; 3],
    /// `true` if `path` and `reference_path` hold the whole path so far (draw them afresh),
    /// `false` if they continue the previous message.
    pub whole: bool,
    /// New points `[x, y]` of the robot's path.
    pub path: Vec<[f64; 2]>,
    /// New points `[x, y]` of the reference's path.
    pub reference_path: Vec<[f64; 2]>,
}

/// The counters of one robot, in [`CountersMessage`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, JsonSchema)]
pub struct RobotCountersMessage {
    /// The robot.
    pub robot: u32,
    /// Updates so far.
    pub updates: u64,
    /// Wireless channel accesses so far (uplink + downlink).
    pub accesses: u64,
    /// RMS distance to the reference so far, m (`null` before the first sample).
    pub d_rms: Option<f64>,
}

/// The fleet's totals, in [`CountersMessage`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, JsonSchema)]
pub struct TotalCountersMessage {
    /// Updates so far, all robots.
    pub updates: u64,
    /// Wireless channel accesses so far, all robots.
    pub accesses: u64,
    /// RMS distance over every robot's samples so far, m (`null` before the first sample).
    pub d_rms: Option<f64>,
}

/// `/counters`: the running counters, per robot and in total.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct CountersMessage {
    /// Run time of the latest counters, s.
    pub t_s: f64,
    /// One entry per robot, by id.
    pub robots: Vec<RobotCountersMessage>,
    /// The totals.
    pub total: TotalCountersMessage,
}

/// `/channel/load`: the load on the shared channel.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct ChannelLoadMessage {
    /// Run time, s.
    pub t_s: f64,
    /// Fraction of the channel's capacity in use (0..1).
    pub utilisation: f64,
    /// Wireless accesses so far, all robots.
    pub accesses: u64,
    /// Accesses per second of run time.
    pub accesses_per_s: f64,
    /// Accesses so far per robot, by id (from the latest counters of each).
    pub accesses_per_robot: Vec<u64>,
    /// Collisions on the channel so far, if the feeder counts them (fleet).
    pub collisions: Option<u64>,
    /// Transmissions dropped so far, if the feeder counts them (fleet).
    pub drops: Option<u64>,
}

/// `/viewer/stats`: the viewer's own accounting.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, JsonSchema)]
pub struct ViewerStatsMessage {
    /// Events the feeder handed over and the viewer took.
    pub events: u64,
    /// Events dropped because the viewer's queue was full (the feeder never waits).
    pub dropped: u64,
    /// Events refused: a non-finite number, or a robot id out of range.
    pub rejected: u64,
    /// Connected clients.
    pub clients: u64,
}

/// The JSON Schema of `T`, subschemas inlined (Foxglove resolves no `$ref`), as bytes.
pub fn json_schema<T: JsonSchema>() -> Vec<u8> {
    let generator = SchemaSettings::draft07()
        .with(|s| s.inline_subschemas = true)
        .into_generator();
    let schema = generator.into_root_schema_for::<T>();
    serde_json::to_vec(&schema).expect("a generated JSON Schema serializes")
}
