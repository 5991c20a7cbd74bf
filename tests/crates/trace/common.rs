//! Shared by the integration tests: a sample of every record, and a small JSON Schema validator
//! for the keywords the trace's schemas use.

#![allow(dead_code)]

pub use ipc_types::messages::{
    Command, ControlOutput, Header, LinkInfo, Measurement, MediumStep, MediumStepKind, PlanHeader,
    PlanMessage, PlanSegmentWire, PoseSampleWire, PredictionMsg,
};
use serde_json::Value;
use stc_trace::*;

/// Floats that are easy to get wrong in text: subnormals, extremes, signed zero, non-terminating
/// binary fractions.
pub const TRICKY: [f64; 10] = [
    0.1,
    -0.0,
    5e-324,
    f64::MIN_POSITIVE,
    f64::MAX,
    -f64::MAX,
    1.0 / 3.0,
    std::f64::consts::PI,
    123_456_789.123_456_79,
    -2.2250738585072014e-308,
];

pub fn run_info() -> RunInfo {
    RunInfo {
        run_id: "run-0001".into(),
        robots: 1,
        scenario: "paper-experiment".into(),
        trigger: "lyapunov".into(),
        clock: "sim".into(),
        horizon_ns: 60_000_000_000,
        metric_step_ns: 1_000_000,
        scenario_toml: "[scenario]\nname = \"paper\"\n# ünïcødé \"quotes\" \\ back\n".into(),
    }
}

pub fn plan() -> PlanMessage {
    PlanMessage {
        header: PlanHeader {
            header: Header { t_ns: 0, seq: 1 },
            version: 3,
            start_x: TRICKY[0],
            start_y: TRICKY[1],
            start_theta: TRICKY[7],
            segment_count: 2,
        },
        segments: vec![
            PlanSegmentWire {
                duration_ns: 5_000_000_000,
                v: 0.2,
                w: 0.0,
            },
            PlanSegmentWire {
                duration_ns: 1,
                v: TRICKY[2],
                w: TRICKY[6],
            },
        ],
    }
}

pub fn measurement(i: u64) -> Measurement {
    Measurement {
        header: Header {
            t_ns: i as i64 * 100_000_000,
            seq: i,
        },
        sample_time_ns: i as i64 * 100_000_000 - 250_000,
        update_index: i,
        x: TRICKY[(i % 10) as usize],
        y: -TRICKY[((i + 3) % 10) as usize],
        theta: TRICKY[((i + 7) % 10) as usize],
        held_v: TRICKY[((i + 2) % 10) as usize],
        held_w: 0.0,
        link: LinkInfo {
            link_seq: i,
            send_ns: i as i64 * 100_000_000 - 250_000,
            arrival_ns: i64::MAX,
            attempt: u32::MAX,
            delivered: 0,
            duplicate: 1,
        },
    }
}

pub fn command(i: u64) -> Command {
    Command {
        header: Header {
            t_ns: i as i64 * 100_000_000 + 1_000_000,
            seq: i,
        },
        update_index: i,
        v: TRICKY[(i % 10) as usize],
        w: TRICKY[((i + 1) % 10) as usize],
        t_k_ns: i as i64 * 100_000_000,
        t_next_ns: (i as i64 + 1) * 100_000_000,
        apply_from_ns: i as i64 * 100_000_000 + 2_000_000,
        link: Default::default(),
    }
}

pub fn controller(i: u64) -> ControlOutput {
    ControlOutput {
        header: Header {
            t_ns: i as i64 * 100_000_000 + 500_000,
            seq: i,
        },
        update_index: i,
        v: 0.25,
        w: -TRICKY[((i + 2) % 10) as usize],
        lyapunov: TRICKY[((i + 4) % 10) as usize].abs(),
        lyapunov_rate: -1e-12,
        phase: u8::from(i >= 2),
        stopped: u8::from(i == 3),
        has_switch: u8::from(i >= 2),
        switch_time_ns: if i < 2 { 0 } else { 150_000_000 },
        reference_epoch_ns: -5,
    }
}

pub fn prediction(i: u64) -> PredictionMsg {
    PredictionMsg {
        header: Header {
            t_ns: i as i64 * 100_000_000 + 600_000,
            seq: i,
        },
        update_index: i,
        t_k_ns: i as i64 * 100_000_000,
        t_next_ns: (i as i64 + 1) * 100_000_000,
        reason: (i % 6) as u8,
        plan_version: u64::MAX,
    }
}

pub fn ground_truth(i: u64) -> PoseSampleWire {
    PoseSampleWire {
        t_ns: i as i64 * 1_000_000,
        x: (i as f64 * 0.001).cos() + TRICKY[(i % 10) as usize] * 1e-300,
        y: (i as f64 * 0.001).sin(),
        theta: i as f64 * 0.001 + 0.1,
    }
}

pub fn channel_load(i: u64) -> ChannelLoadRecord {
    ChannelLoadRecord {
        t_ns: i as i64 * 1_000_000_000,
        uplink_publishes: i * 10,
        downlink_publishes: i * 10,
        wireless_accesses: i * 20,
        wireless_bytes: i * 20 * 48,
        accesses_per_s: 20.0 / 3.0,
        channel_utilisation: 0.0123456789,
    }
}

/// One record of every topic, with its log time, in an order whose log times do not decrease
/// per topic.
pub fn every_topic() -> Vec<(Record, i64)> {
    let mut out = vec![(Record::Run(run_info()), 0), (Record::Plan(plan()), 0)];
    for i in 0..4 {
        let m = measurement(i);
        out.push((Record::Measurement(m), m.header.t_ns));
        let c = controller(i);
        out.push((Record::Controller(c), c.header.t_ns));
        let p = prediction(i);
        out.push((Record::Prediction(p), p.header.t_ns));
        let d = command(i);
        out.push((Record::Command(d), d.header.t_ns));
    }
    for i in 0..300 {
        let g = ground_truth(i);
        out.push((Record::GroundTruth(g), g.t_ns));
        if i % 100 == 0 {
            out.push((
                Record::RobotPose(PoseInFrame::from_planar(g.t_ns, g.x, g.y, g.theta)),
                g.t_ns,
            ));
            out.push((
                Record::ReferencePose(PoseInFrame::from_planar(g.t_ns, 1.0, 2.0, -3.0)),
                g.t_ns,
            ));
        }
    }
    out.push((Record::ChannelLoad(channel_load(1)), 1_000_000_000));
    for step in medium_steps() {
        let record = if step.kind == MediumStepKind::Access as u8 {
            Record::Access(step)
        } else {
            Record::MediumLog(step)
        };
        out.push((record, step.t_ns));
    }
    out.push((
        Record::Log(Log::new(5, LogLevel::Warning, "monitor", "late \"command\"\n")),
        5,
    ));
    let mut log = Log::new(6, LogLevel::Fatal, "robot", "stopped");
    log.file = "robot.rs".into();
    log.line = 42;
    out.push((Record::Log(log), 6));
    out.push((
        Record::Summary(serde_json::json!({
            "uplink_publishes": 4, "downlink_publishes": 4, "wireless_accesses": 8,
            "updates": 4, "unaccounted_publishes": 0, "nested": {"x": 0.1, "list": [1, 2.5, null]},
        })),
        1_000_000_000,
    ));
    out
}

/// The JSON of a record's payload, as the writer serializes it.
pub fn payload(record: &Record) -> Value {
    let mut out = Vec::new();
    record.to_json(&mut out).unwrap();
    serde_json::from_slice(&out).unwrap()
}

/// Checks `value` against `schema`, supporting the keywords the trace's schemas use: type,
/// properties, required, additionalProperties (false), items, enum, const, oneOf, minimum,
/// maximum. Returns the first violation.
pub fn validate(schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    let fail = |why: String| Err(format!("{at}: {why} (value {value})"));
    if let Some(ty) = schema.get("type") {
        let types: Vec<&str> = match ty {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => a.iter().map(|t| t.as_str().unwrap()).collect(),
            _ => panic!("bad type keyword {ty}"),
        };
        let ok = types.iter().any(|t| match *t {
            "object" => value.is_object(),
            "array" => value.is_array(),
            "string" => value.is_string(),
            "boolean" => value.is_boolean(),
            "null" => value.is_null(),
            "number" => value.is_number(),
            "integer" => value.is_i64() || value.is_u64(),
            other => panic!("unknown type {other}"),
        });
        if !ok {
            return fail(format!("not of type {ty}"));
        }
    }
    for (keyword, below) in [("minimum", true), ("maximum", false)] {
        let Some(bound) = schema.get(keyword) else {
            continue;
        };
        let outside = match (as_i128(value), as_i128(bound)) {
            (Some(v), Some(b)) => (v < b) == below && v != b,
            _ => match (value.as_f64(), bound.as_f64()) {
                (Some(v), Some(b)) => (v < b) == below && v != b,
                _ => false,
            },
        };
        if outside {
            return fail(format!("outside {keyword} {bound}"));
        }
    }
    if let Some(allowed) = schema.get("enum") {
        if !allowed.as_array().unwrap().contains(value) {
            return fail(format!("not in enum {allowed}"));
        }
    }
    if let Some(c) = schema.get("const") {
        if c != value {
            return fail(format!("not const {c}"));
        }
    }
    if let Some(options) = schema.get("oneOf") {
        let matching = options
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| validate(s, value, at).is_ok())
            .count();
        if matching != 1 {
            return fail(format!("matches {matching} of oneOf, not exactly 1"));
        }
    }
    if let Some(object) = value.as_object() {
        if let Some(required) = schema.get("required") {
            for key in required.as_array().unwrap() {
                if !object.contains_key(key.as_str().unwrap()) {
                    return fail(format!("missing required {key}"));
                }
            }
        }
        let properties = schema.get("properties").and_then(Value::as_object);
        for (key, v) in object {
            match properties.and_then(|p| p.get(key)) {
                Some(s) => validate(s, v, &format!("{at}.{key}"))?,
                None if schema.get("additionalProperties") == Some(&Value::Bool(false)) => {
                    return fail(format!("unexpected property {key:?}"))
                }
                None => {}
            }
        }
    }
    if let (Some(items), Some(array)) = (schema.get("items"), value.as_array()) {
        for (i, v) in array.iter().enumerate() {
            validate(items, v, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

fn as_i128(v: &Value) -> Option<i128> {
    v.as_i64().map(i128::from).or_else(|| v.as_u64().map(i128::from))
}

/// A fleet medium's log: a sample, its collided access and its retry, in the medium's order.
pub fn medium_steps() -> Vec<MediumStep> {
    let step = |seq: u64, kind: MediumStepKind, t_ns: i64, t2_ns: i64, attempt: u32, flag: u8| MediumStep {
        header: Header { t_ns, seq },
        kind: kind as u8,
        flag,
        robot: 1,
        t_ns,
        t2_ns,
        update_index: 3,
        attempt,
        station: 2,
        tag: 77,
        payload_bytes: 56,
    };
    vec![
        step(0, MediumStepKind::Sample, 100_000, MediumStep::NONE, 0, 0),
        step(1, MediumStepKind::Access, 128_000, 318_000, 1, 1),
        step(2, MediumStepKind::Access, 400_000, 590_000, 2, 0),
        step(3, MediumStepKind::Measurement, 590_000, 0, 0, 0),
    ]
}
