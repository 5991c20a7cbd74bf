//! Writing and reading traces: round trips, refused records, log-time order, and files whose
//! writer died before finishing.
//!
//! Why this file is long: the trace crate's round trips, refusals, orderings and crash
//! recoveries share the sample records of common.rs.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::*;
use mcap::read::{MessageStream, Summary};
use serde_json::Value;
use stc_trace::*;

fn options_without_age() -> TraceWriterOptions {
    TraceWriterOptions {
        max_chunk_age: None,
        ..TraceWriterOptions::default()
    }
}

fn write_records(path: &Path, records: &[(Record, i64)], options: TraceWriterOptions) -> TraceStats {
    let mut writer = TraceWriter::create_with_options(path, options).unwrap();
    for (record, t) in records {
        writer.write(record, *t).unwrap();
    }
    writer.finish().unwrap()
}

/// The trace's records as (topic, JSON text), per topic in the trace's order: two equal lists
/// mean bit-exact floats, since serde_json prints distinct f64s (including ±0) differently.
fn payloads_of_trace(trace: &Trace) -> Vec<(Topic, String)> {
    let mut records: Vec<Record> = Vec::new();
    records.extend(trace.run.clone().map(Record::Run));
    let robot = trace.robot(0);
    records.extend(robot.plans.iter().cloned().map(Record::Plan));
    records.extend(robot.measurements.iter().copied().map(Record::Measurement));
    records.extend(robot.commands.iter().copied().map(Record::Command));
    records.extend(robot.controller.iter().copied().map(Record::Controller));
    records.extend(robot.predictions.iter().copied().map(Record::Prediction));
    records.extend(robot.ground_truth.iter().copied().map(Record::GroundTruth));
    records.extend(trace.channel_load.iter().copied().map(Record::ChannelLoad));
    records.extend(robot.robot_poses.iter().cloned().map(Record::RobotPose));
    records.extend(robot.reference_poses.iter().cloned().map(Record::ReferencePose));
    records.extend(trace.logs.iter().cloned().map(Record::Log));
    records.extend(trace.summary.clone().map(Record::Summary));
    records.extend(trace.medium_log.iter().map(|&step| {
        if step.kind == MediumStepKind::Access as u8 {
            Record::Access(step)
        } else {
            Record::MediumLog(step)
        }
    }));
    let mut out: Vec<(Topic, String)> = records
        .iter()
        .map(|r| (r.topic(), payload(r).to_string()))
        .collect();
    out.sort_by_key(|(t, _)| *t); // stable: per topic, in the trace's order
    out
}

fn payloads_of_records(records: &[(Record, i64)]) -> Vec<(Topic, String)> {
    let mut out: Vec<(Topic, String)> = records
        .iter()
        .map(|(r, _)| (r.topic(), payload(r).to_string()))
        .collect();
    out.sort_by_key(|(t, _)| *t); // stable: per topic, in write order
    out
}

#[test]
fn the_writer_and_the_trace_can_move_between_threads() {
    fn send<T: Send>() {}
    send::<TraceWriter>();
    send::<Trace>();
    send::<TraceError>();
}

#[test]
fn every_topic_round_trips_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.mcap");
    let records = every_topic();
    let stats = write_records(&path, &records, TraceWriterOptions::default());
    assert_eq!(stats.clamped_log_times, 0);
    assert_eq!(stats.messages.values().sum::<u64>(), records.len() as u64);

    let trace = read_trace(&path).unwrap();
    assert!(!trace.truncated, "{:?}", trace.truncation);
    assert_eq!(trace.truncation, None);
    assert_eq!(trace.run, Some(run_info()));
    assert_eq!(trace.robot(0).plans, vec![plan()]);
    assert_eq!(
        trace.robot(0).measurements,
        (0..4).map(measurement).collect::<Vec<_>>()
    );
    assert_eq!(trace.robot(0).commands, (0..4).map(command).collect::<Vec<_>>());
    assert_eq!(
        trace.robot(0).controller,
        (0..4).map(controller).collect::<Vec<_>>()
    );
    assert_eq!(
        trace.robot(0).predictions,
        (0..4).map(prediction).collect::<Vec<_>>()
    );
    assert_eq!(
        trace.robot(0).ground_truth,
        (0..300).map(ground_truth).collect::<Vec<_>>()
    );
    assert_eq!(trace.channel_load, vec![channel_load(1)]);
    assert_eq!(trace.medium_log, medium_steps());
    assert_eq!(trace.robot(0).robot_poses.len(), 3);
    assert_eq!(trace.robot(0).reference_poses.len(), 3);
    assert_eq!(trace.logs.len(), 2);
    assert_eq!(trace.logs[1].line, 42);
    assert_eq!(trace.summary.as_ref().unwrap()["nested"]["list"][1], 2.5);
    assert_eq!(trace.message_counts[TOPIC_GROUND_TRUTH], 300);
    assert_eq!(trace.message_counts.len(), Topic::ALL.len());

    assert_eq!(payloads_of_trace(&trace), payloads_of_records(&records));
    // And the bits themselves, signed zero and subnormal included.
    for (i, m) in trace.robot(0).measurements.iter().enumerate() {
        assert_eq!(m.x.to_bits(), TRICKY[i % 10].to_bits());
    }
    assert_eq!(
        trace.robot(0).plans[0].header.start_y.to_bits(),
        (-0.0f64).to_bits()
    );
    assert_eq!(
        trace.robot(0).plans[0].segments[1].v.to_bits(),
        5e-324f64.to_bits()
    );
}

#[test]
fn random_f64_bit_patterns_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("random.mcap");
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut samples = Vec::new();
    while samples.len() < 20_000 {
        let (x, y, theta) = (
            f64::from_bits(next()),
            f64::from_bits(next()),
            f64::from_bits(next()),
        );
        if x.is_finite() && y.is_finite() && theta.is_finite() {
            samples.push(PoseSampleWire {
                t_ns: samples.len() as i64,
                x,
                y,
                theta,
            });
        }
    }
    let records: Vec<_> = samples
        .iter()
        .map(|g| (Record::GroundTruth(*g), g.t_ns))
        .collect();
    let stats = write_records(&path, &records, TraceWriterOptions::default());
    assert!(stats.chunks > 1, "expected several chunks, got {}", stats.chunks);
    let trace = read_trace(&path).unwrap();
    assert_eq!(trace.robot(0).ground_truth.len(), samples.len());
    for (a, b) in trace.robot(0).ground_truth.iter().zip(&samples) {
        assert_eq!(
            (a.x.to_bits(), a.y.to_bits(), a.theta.to_bits()),
            (b.x.to_bits(), b.y.to_bits(), b.theta.to_bits())
        );
    }
}

#[test]
fn uncompressed_chunks_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let records = every_topic();
    let path = dir.path().join("uncompressed.mcap");
    write_records(
        &path,
        &records,
        TraceWriterOptions {
            compression: TraceCompression::None,
            ..TraceWriterOptions::default()
        },
    );
    let trace = read_trace(&path).unwrap();
    assert!(!trace.truncated);
    assert_eq!(payloads_of_trace(&trace), payloads_of_records(&records));
}

#[test]
fn schemas_are_objects_that_every_written_record_matches() {
    for topic in Topic::ALL {
        let schema: Value = serde_json::from_str(topic.schema()).unwrap();
        assert_eq!(schema, topic.schema_value());
        assert_eq!(schema["type"], "object", "{topic:?}");
        assert_eq!(schema["title"], topic.schema_name());
        assert_eq!(Topic::from_name(topic.name()), Some(topic));
    }
    assert_eq!(Topic::RobotPose.schema_name(), "foxglove.PoseInFrame");
    assert_eq!(Topic::ReferencePose.schema_name(), "foxglove.PoseInFrame");
    assert_eq!(Topic::Log.schema_name(), "foxglove.Log");
    assert_eq!(Topic::from_name("/nope"), None);

    for (record, _) in every_topic() {
        let schema = record.topic().schema_value();
        let value = payload(&record);
        validate(&schema, &value, record.topic().name()).unwrap();
        if record.topic() == Topic::Summary {
            continue;
        }
        // The validator does reject: every field is required, ...
        for key in value.as_object().unwrap().keys() {
            let mut missing = value.clone();
            missing.as_object_mut().unwrap().remove(key);
            assert!(
                validate(&schema, &missing, "").is_err(),
                "{:?} without {key}",
                record.topic()
            );
        }
        // ... the project's records allow no other field, ...
        if !schema["title"].as_str().unwrap().starts_with("foxglove.") {
            let mut extra = value.clone();
            extra.as_object_mut().unwrap().insert("extra".into(), 1.into());
            assert!(
                validate(&schema, &extra, "").is_err(),
                "{:?} with an extra field",
                record.topic()
            );
        }
    }
    // ... and types, ranges and the fixed sets are checked.
    let schema = Topic::Controller.schema_value();
    let mut value = payload(&Record::Controller(controller(0)));
    value["phase"] = 7.into();
    assert!(validate(&schema, &value, "").is_err());
    value["phase"] = 1.into();
    value["switch_time_ns"] = 1.5.into();
    assert!(validate(&schema, &value, "").is_err());
    let schema = Topic::Log.schema_value();
    let mut value = payload(&Record::Log(Log::new(0, LogLevel::Info, "a", "b")));
    value["level"] = 6.into();
    assert!(validate(&schema, &value, "").is_err());
    let schema = Topic::RobotPose.schema_value();
    let mut value = payload(&Record::RobotPose(PoseInFrame::from_planar(0, 0.0, 0.0, 0.0)));
    value["timestamp"]["nsec"] = 1_000_000_000.into();
    assert!(validate(&schema, &value, "").is_err());
}

#[test]
fn non_finite_and_out_of_schema_records_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("refused.mcap");
    let mut writer = TraceWriter::create(&path).unwrap();
    let good = ground_truth(1);
    writer.write(&Record::GroundTruth(good), 1).unwrap();
    for ok in [
        Record::GroundTruth(good),
        Record::ChannelLoad(channel_load(1)),
        Record::RobotPose(PoseInFrame::from_planar(0, 1.0, 2.0, 0.5)),
    ] {
        assert_eq!(ok.validate(), Ok(()), "{ok:?}");
    }

    let mut refused: Vec<Record> = Vec::new();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        refused.push(Record::GroundTruth(PoseSampleWire { x: bad, ..good }));
        refused.push(Record::GroundTruth(PoseSampleWire { theta: bad, ..good }));
        refused.push(Record::Controller(ControlOutput {
            lyapunov_rate: bad,
            ..controller(1)
        }));
        let mut p = plan();
        p.segments[1].w = bad;
        refused.push(Record::Plan(p));
        refused.push(Record::RobotPose(PoseInFrame::from_planar(0, 0.0, bad, 0.0)));
        refused.push(Record::ReferencePose(PoseInFrame::from_planar(0, 0.0, 0.0, bad)));
        refused.push(Record::ChannelLoad(ChannelLoadRecord {
            accesses_per_s: bad,
            ..channel_load(1)
        }));
        refused.push(Record::Measurement(Measurement {
            y: bad,
            ..measurement(1)
        }));
        refused.push(Record::Command(common::Command { v: bad, ..command(1) }));
    }
    refused.push(Record::Run(RunInfo {
        clock: "cpu".into(),
        ..run_info()
    }));
    refused.push(Record::RobotPose(PoseInFrame::from_planar(-1, 0.0, 0.0, 0.0)));
    refused.push(Record::Log(Log::new(-5, LogLevel::Info, "a", "b")));
    refused.push(Record::Summary(serde_json::json!([1, 2])));
    for record in &refused {
        // `validate` refuses, without serialising, exactly what the writer refuses.
        assert!(record.validate().is_err(), "{record:?}");
        let err = writer.write(record, 10).unwrap_err();
        assert!(
            matches!(err, TraceError::InvalidRecord { .. }),
            "{record:?}: {err}"
        );
        assert!(err.to_string().contains(record.topic().name()), "{err}");
        assert!(err.to_string().contains("refused.mcap"), "{err}");
    }
    let err = writer.write(&Record::GroundTruth(good), -1).unwrap_err();
    assert!(err.to_string().contains("negative"), "{err}");
    // The writer goes on after a refusal, and refused records left nothing behind.
    writer.write(&Record::GroundTruth(good), 2).unwrap();
    let stats = writer.finish().unwrap();
    assert_eq!(stats.messages.len(), 1);
    let trace = read_trace(&path).unwrap();
    assert_eq!(trace.robot(0).ground_truth, vec![good, good]);
    assert_eq!(trace.message_counts.len(), 1, "{:?}", trace.message_counts);
}

#[test]
fn pose_in_frame_quaternion_and_timestamp() {
    use std::f64::consts::{FRAC_PI_2, PI};
    let p = PoseInFrame::from_planar(1_500_000_000, 1.0, -2.0, FRAC_PI_2);
    assert_eq!(p.frame_id, "world");
    assert_eq!(
        p.timestamp,
        Timestamp {
            sec: 1,
            nsec: 500_000_000
        }
    );
    assert_eq!(
        (p.pose.position.x, p.pose.position.y, p.pose.position.z),
        (1.0, -2.0, 0.0)
    );
    let q = p.pose.orientation;
    assert_eq!((q.x, q.y), (0.0, 0.0));
    assert!((q.z - (0.5f64).sqrt()).abs() < 1e-15 && (q.w - (0.5f64).sqrt()).abs() < 1e-15);

    for theta in [0.0, 0.3, -0.3, FRAC_PI_2, -FRAC_PI_2, 3.0, -3.0, PI - 1e-9] {
        let q = PoseInFrame::from_planar(0, 0.0, 0.0, theta).pose.orientation;
        assert_eq!(q.z, (theta / 2.0).sin());
        assert_eq!(q.w, (theta / 2.0).cos());
        assert!((q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0).abs() < 1e-15);
        let back = PoseInFrame::from_planar(0, 0.0, 0.0, theta).heading();
        assert!((back - theta).abs() < 1e-12, "{theta} -> {back}");
    }
    let q = PoseInFrame::from_planar(0, 0.0, 0.0, 0.0).pose.orientation;
    assert_eq!((q.x, q.y, q.z, q.w), (0.0, 0.0, 0.0, 1.0));

    let cases = [
        (0, 0, 0),
        (1, 0, 1),
        (999_999_999, 0, 999_999_999),
        (1_000_000_000, 1, 0),
        (1_999_999_999, 1, 999_999_999),
        (-1, -1, 999_999_999),
        (-1_000_000_000, -1, 0),
        (-1_000_000_001, -2, 999_999_999),
        (i64::MAX, 9_223_372_036, 854_775_807),
        (i64::MIN, -9_223_372_037, 145_224_192),
    ];
    for (t, sec, nsec) in cases {
        let ts = Timestamp::from_ns(t);
        assert_eq!(ts, Timestamp { sec, nsec }, "{t}");
        assert!(ts.nsec <= 999_999_999);
        assert_eq!(ts.to_ns(), t);
    }
    // On the wire: integers, nsec in range.
    let value = payload(&Record::RobotPose(PoseInFrame::from_planar(
        2_000_000_001,
        0.0,
        0.0,
        0.0,
    )));
    assert_eq!(value["timestamp"], serde_json::json!({"sec": 2, "nsec": 1}));
    let log = payload(&Record::Log(Log::new(3_000_000_000, LogLevel::Error, "n", "m")));
    assert_eq!(log["level"], 4);
    assert_eq!(log["timestamp"], serde_json::json!({"sec": 3, "nsec": 0}));
}

/// (log_time, publish_time, sequence) of every message on `topic`, in file order.
fn raw_times(path: &Path, topic: &str) -> Vec<(u64, u64, u32)> {
    let bytes = std::fs::read(path).unwrap();
    MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == topic)
        .map(|m| (m.log_time, m.publish_time, m.sequence))
        .collect()
}

#[test]
fn decreasing_log_times_are_clamped_per_channel() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clamp.mcap");
    let mut writer = TraceWriter::create(&path).unwrap();
    let g = |t_ns| {
        Record::GroundTruth(PoseSampleWire {
            t_ns,
            ..ground_truth(0)
        })
    };
    writer.write(&g(100), 100).unwrap();
    writer.write(&g(50), 50).unwrap();
    // Another channel keeps its own times.
    writer.write(&Record::Measurement(measurement(0)), 10).unwrap();
    writer.write(&g(200), 200).unwrap();
    writer.write(&g(150), 150).unwrap();
    assert_eq!(writer.clamped_log_times(), 2);
    assert_eq!(writer.message_count(Topic::GroundTruth), 4);
    let stats = writer.finish().unwrap();
    assert_eq!(stats.clamped_log_times, 2);

    assert_eq!(
        raw_times(&path, TOPIC_GROUND_TRUTH),
        vec![(100, 100, 0), (100, 50, 1), (200, 200, 2), (200, 150, 3)]
    );
    assert_eq!(raw_times(&path, TOPIC_MEASUREMENT), vec![(10, 10, 0)]);
    // The records are unchanged and come back in write order.
    let trace = read_trace(&path).unwrap();
    let times: Vec<i64> = trace.robot(0).ground_truth.iter().map(|g| g.t_ns).collect();
    assert_eq!(times, vec![100, 50, 200, 150]);
}

/// An MCAP file from another writer than the trace's, with the trace's ground-truth channel:
/// `write` adds the messages (given the writer and that channel's id), then the file is
/// finished.
fn foreign_file(path: &Path, write: impl FnOnce(&mut mcap::Writer<std::io::BufWriter<std::fs::File>>, u16)) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut writer = mcap::Writer::new(file).unwrap();
    let schema = writer
        .add_schema(
            "stc.GroundTruth",
            "jsonschema",
            Topic::GroundTruth.schema().as_bytes(),
        )
        .unwrap();
    let channel = writer
        .add_channel(schema, TOPIC_GROUND_TRUTH, "json", &Default::default())
        .unwrap();
    write(&mut writer, channel);
    writer.finish().unwrap();
}

/// The header of a message logged and published at `t`.
fn message_header(channel_id: u16, sequence: u32, t: u64) -> mcap::records::MessageHeader {
    mcap::records::MessageHeader {
        channel_id,
        sequence,
        log_time: t,
        publish_time: t,
    }
}

#[test]
fn reader_returns_each_topic_in_log_time_order() {
    // A file from another writer, with log times out of order.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("unordered.mcap");
    foreign_file(&path, |writer, channel| {
        let other = writer
            .add_channel(0, "/something/else", "cbor", &Default::default())
            .unwrap();
        for (seq, t) in [30u64, 10, 20, 10].into_iter().enumerate() {
            let record = PoseSampleWire {
                t_ns: t as i64,
                x: seq as f64,
                y: 0.0,
                theta: 0.0,
            };
            writer
                .write_to_known_channel(
                    &message_header(channel, seq as u32, t),
                    &serde_json::to_vec(&record).unwrap(),
                )
                .unwrap();
            writer
                .write_to_known_channel(&message_header(other, seq as u32, t), b"\x00\x01")
                .unwrap();
        }
    });
    let trace = read_trace(&path).unwrap();
    let order: Vec<(i64, f64)> = trace
        .robot(0)
        .ground_truth
        .iter()
        .map(|g| (g.t_ns, g.x))
        .collect();
    assert_eq!(order, vec![(10, 1.0), (10, 3.0), (20, 2.0), (30, 0.0)]);
    assert_eq!(trace.message_counts["/something/else"], 4);
}

#[test]
fn a_message_that_is_not_its_record_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    foreign_file(&path, |writer, channel| {
        writer
            .write_to_known_channel(
                &message_header(channel, 7, 5),
                br#"{"t_ns": 1, "x": null, "y": 0, "theta": 0}"#,
            )
            .unwrap();
    });
    let err = read_trace(&path).unwrap_err();
    assert!(
        matches!(
            err,
            TraceError::BadMessage {
                sequence: 7,
                log_time: 5,
                ..
            }
        ),
        "{err}"
    );
    let text = err.to_string();
    assert!(
        text.contains("bad.mcap") && text.contains(TOPIC_GROUND_TRUTH),
        "{text}"
    );
}

/// Writes the ground-truth samples `samples` ([`ground_truth`]), each logged at its instant.
fn write_ground_truth(writer: &mut TraceWriter, samples: impl IntoIterator<Item = u64>) {
    for i in samples {
        writer
            .write(&Record::GroundTruth(ground_truth(i)), ground_truth(i).t_ns)
            .unwrap();
    }
}

/// What a reader sees of the file at `path` now (copied to `snapshot`, then read).
fn read_snapshot(path: &Path, snapshot: &Path) -> Trace {
    std::fs::copy(path, snapshot).unwrap();
    read_trace(snapshot).unwrap()
}

#[test]
fn a_dropped_writer_still_finishes_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dropped.mcap");
    let mut writer = TraceWriter::create_with_options(&path, options_without_age()).unwrap();
    writer.write(&Record::Run(run_info()), 0).unwrap();
    write_ground_truth(&mut writer, 0..500);
    drop(writer);
    let trace = read_trace(&path).unwrap();
    assert!(!trace.truncated);
    assert_eq!(trace.run, Some(run_info()));
    assert_eq!(trace.robot(0).ground_truth.len(), 500);
    assert_eq!(trace.summary, None);
}

#[test]
fn a_live_writers_file_holds_every_completed_chunk() {
    // What is on disk while the writer runs is what a SIGKILL would leave.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.mcap");
    let snapshot = dir.path().join("snapshot.mcap");
    let mut writer = TraceWriter::create_with_options(&path, options_without_age()).unwrap();
    let trace = read_snapshot(&path, &snapshot); // the magic and header are on disk at once
    assert!(trace.truncated);
    assert!(trace.message_counts.is_empty());

    writer.write(&Record::Run(run_info()), 0).unwrap(); // closes its chunk at once
    writer.write(&Record::Plan(plan()), 0).unwrap(); // so does a plan
    write_ground_truth(&mut writer, 0..100);
    let trace = read_snapshot(&path, &snapshot);
    assert!(trace.truncated);
    assert!(trace.truncation.is_some());
    assert_eq!(trace.run, Some(run_info()));
    assert_eq!(trace.robot(0).plans, vec![plan()]);
    assert!(trace.robot(0).ground_truth.is_empty());

    writer.flush().unwrap();
    write_ground_truth(&mut writer, 100..150);
    let trace = read_snapshot(&path, &snapshot);
    assert!(trace.truncated);
    assert_eq!(
        trace.robot(0).ground_truth,
        (0..100).map(ground_truth).collect::<Vec<_>>()
    );

    writer.finish().unwrap();
    let trace = read_trace(&path).unwrap();
    assert!(!trace.truncated);
    assert_eq!(trace.robot(0).ground_truth.len(), 150);
}

#[test]
fn full_chunks_are_flushed_as_they_complete() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.mcap");
    let snapshot = dir.path().join("snapshot.mcap");
    let chunk_size = 4096;
    let options = TraceWriterOptions {
        chunk_size,
        ..options_without_age()
    };
    let mut writer = TraceWriter::create_with_options(&path, options).unwrap();
    let mut last = 0;
    for i in 0..5000 {
        write_ground_truth(&mut writer, [i]);
        if i % 250 == 249 {
            let trace = read_snapshot(&path, &snapshot);
            let read = trace.robot(0).ground_truth.len() as u64;
            assert!(trace.truncated);
            assert!(read >= last && read <= i + 1);
            // At most one chunk's worth (messages are > 60 bytes) is not on disk yet.
            assert!(i + 1 - read <= chunk_size / 60, "{read} of {} on disk", i + 1);
            assert_eq!(
                trace.robot(0).ground_truth,
                (0..read).map(ground_truth).collect::<Vec<_>>()
            );
            last = read;
        }
    }
    let stats = writer.finish().unwrap();
    assert!(stats.chunks > 50, "{stats:?}");
}

#[test]
fn the_chunk_age_limit_closes_chunks_of_a_slow_trace() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("slow.mcap");
    let options = TraceWriterOptions {
        max_chunk_age: Some(std::time::Duration::from_millis(20)),
        ..TraceWriterOptions::default()
    };
    let mut writer = TraceWriter::create_with_options(&path, options).unwrap();
    writer.write(&Record::GroundTruth(ground_truth(0)), 0).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(30));
    writer.write(&Record::GroundTruth(ground_truth(1)), 1).unwrap(); // the chunk is old: closed
    let trace = read_trace(&path).unwrap();
    assert_eq!(trace.robot(0).ground_truth.len(), 2);
    writer.finish().unwrap();
}

/// Writes run + 200 + 200 ground truth in three flushed chunks, then 100 more in a last chunk
/// closed by finish; returns the file and its chunk indexes sorted by offset.
fn four_chunk_trace(dir: &Path) -> (PathBuf, Vec<mcap::records::ChunkIndex>) {
    let path = dir.join("four.mcap");
    let mut writer = TraceWriter::create_with_options(&path, options_without_age()).unwrap();
    writer.write(&Record::Run(run_info()), 0).unwrap();
    for i in 0..500 {
        write_ground_truth(&mut writer, [i]);
        if i == 199 || i == 399 {
            writer.flush().unwrap();
        }
    }
    assert_eq!(writer.finish().unwrap().chunks, 4);
    let bytes = std::fs::read(&path).unwrap();
    let mut chunks = Summary::read(&bytes).unwrap().unwrap().chunk_indexes;
    chunks.sort_by_key(|c| c.chunk_start_offset);
    assert_eq!(chunks.len(), 4);
    (path, chunks)
}

fn read_cut(path: &Path, len: u64, out: &Path) -> stc_trace::Result<Trace> {
    let bytes = std::fs::read(path).unwrap();
    std::fs::write(out, &bytes[..len as usize]).unwrap();
    read_trace(out)
}

#[test]
fn a_file_cut_in_its_last_chunk_keeps_the_earlier_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let (path, chunks) = four_chunk_trace(dir.path());
    let cut = dir.path().join("cut.mcap");
    let last = &chunks[3];
    for len in [
        last.chunk_start_offset + 1,
        last.chunk_start_offset + 20,
        last.chunk_start_offset + last.chunk_length / 2,
        last.chunk_start_offset + last.chunk_length - 1,
    ] {
        let trace = read_cut(&path, len, &cut).unwrap();
        assert!(trace.truncated, "cut at {len}");
        assert_eq!(trace.run, Some(run_info()));
        assert_eq!(
            trace.robot(0).ground_truth,
            (0..400).map(ground_truth).collect::<Vec<_>>(),
            "cut at {len}"
        );
    }
    // Cut after the last chunk (in its message indexes or the summary): every message is there.
    let end_of_chunk = last.chunk_start_offset + last.chunk_length;
    let size = std::fs::metadata(&path).unwrap().len();
    for len in [end_of_chunk, end_of_chunk + 1, size - 9, size - 1] {
        let trace = read_cut(&path, len, &cut).unwrap();
        assert!(trace.truncated, "cut at {len}");
        assert_eq!(trace.robot(0).ground_truth.len(), 500, "cut at {len}");
    }
    // Damage inside the last chunk (CRC failure) of a truncated file stops the read there too.
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[(last.chunk_start_offset + last.chunk_length - 3) as usize] ^= 0xFF;
    bytes.truncate((size - 1) as usize);
    std::fs::write(&cut, &bytes).unwrap();
    let trace = read_trace(&cut).unwrap();
    assert!(trace.truncated);
    assert_eq!(trace.robot(0).ground_truth.len(), 400);
}

#[test]
fn cuts_of_a_small_trace_read_a_prefix() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("small.mcap");
    let records: Vec<(Record, i64)> = every_topic().into_iter().take(30).collect();
    let options = TraceWriterOptions {
        chunk_size: 1024,
        ..options_without_age()
    };
    write_records(&path, &records, options);
    let bytes = std::fs::read(&path).unwrap();
    let size = bytes.len();
    let by_topic = |payloads: Vec<(Topic, String)>| {
        let mut out: std::collections::BTreeMap<Topic, Vec<String>> = Default::default();
        for (topic, text) in payloads {
            out.entry(topic).or_default().push(text);
        }
        out
    };
    let written = by_topic(payloads_of_records(&records));
    // Every fifth cut, and every cut near the ends and around each chunk's start and end.
    let mut boundaries = vec![0, size];
    for chunk in Summary::read(&bytes).unwrap().unwrap().chunk_indexes {
        boundaries.push(chunk.chunk_start_offset as usize);
        boundaries.push((chunk.chunk_start_offset + chunk.chunk_length) as usize);
    }
    assert!(boundaries.len() > 8, "expected several chunks");
    let near_boundary = |len: usize| boundaries.iter().any(|&b| len.abs_diff(b) <= 40);
    let cut = dir.path().join("cut.mcap");
    let mut last = 0;
    for len in (0..=size).filter(|&len| len % 5 == 0 || near_boundary(len)) {
        // A new file each time: truncating and rewriting one makes ext4 flush it on close
        // (auto_da_alloc), most of this test's time.
        let _ = std::fs::remove_file(&cut);
        std::fs::write(&cut, &bytes[..len]).unwrap();
        match read_trace(&cut) {
            Err(TraceError::NotMcap { .. }) if len < 8 => {}
            Ok(trace) => {
                let read: u64 = trace.message_counts.values().sum();
                assert!(read >= last, "cut at {len}: {read} < {last}");
                assert_eq!(trace.truncated, len < size, "cut at {len}");
                // What is read is, per topic, a prefix of what was written.
                for (topic, texts) in by_topic(payloads_of_trace(&trace)) {
                    assert!(written[&topic].starts_with(&texts), "cut at {len}: {topic:?}");
                }
                last = read;
            }
            other => panic!("cut at {len}: {other:?}"),
        }
    }
    assert_eq!(last, 30);
}

#[test]
fn files_that_are_not_mcap_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    for (name, content) in [
        ("empty.mcap", &b""[..]),
        ("text.mcap", b"hello, this is not a trace\n"),
        ("json.mcap", br#"{"uplink_publishes": 3}"#),
        ("short.mcap", b"\x89MC"),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, content).unwrap();
        let err = read_trace(&path).unwrap_err();
        assert!(matches!(err, TraceError::NotMcap { .. }), "{name}: {err}");
        let text = err.to_string();
        assert!(text.contains(name) && text.contains("not an MCAP file"), "{text}");
    }
    let missing = dir.path().join("missing.mcap");
    let err = read_trace(&missing).unwrap_err();
    assert!(
        matches!(err, TraceError::Io { .. }) && err.to_string().contains("missing.mcap"),
        "{err}"
    );
    let err = TraceWriter::create(dir.path().join("no/such/dir/t.mcap"))
        .err()
        .unwrap();
    assert!(err.to_string().contains("no/such/dir/t.mcap"), "{err}");
}

#[test]
fn a_complete_file_with_damage_is_an_error_not_a_truncation() {
    let dir = tempfile::tempdir().unwrap();
    let (path, chunks) = four_chunk_trace(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    let second = &chunks[1];
    bytes[(second.chunk_start_offset + second.chunk_length - 3) as usize] ^= 0xFF;
    let damaged = dir.path().join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let err = read_trace(&damaged).unwrap_err();
    assert!(matches!(err, TraceError::Mcap { .. }), "{err}");
    assert!(err.to_string().contains("damaged.mcap"), "{err}");
}

const CHILD_ENV: &str = "STC_TRACE_SIGKILL_CHILD";
const CHILD_READY: &str = "STC_TRACE_CHILD_READY";

/// The writer process of [`a_killed_writer_leaves_its_completed_chunks`]; does nothing when run
/// on its own.
#[test]
#[ignore = "run as a child process by a_killed_writer_leaves_its_completed_chunks"]
fn sigkill_child() {
    let Ok(path) = std::env::var(CHILD_ENV) else {
        return;
    };
    let mut writer = TraceWriter::create_with_options(path, options_without_age()).unwrap();
    writer.write(&Record::Run(run_info()), 0).unwrap();
    write_ground_truth(&mut writer, 0..1000);
    writer.flush().unwrap();
    write_ground_truth(&mut writer, 1000..1300);
    let mut out = std::io::stdout();
    writeln!(out, "{CHILD_READY}").unwrap();
    out.flush().unwrap();
    std::thread::sleep(std::time::Duration::from_secs(120));
}

#[test]
fn a_killed_writer_leaves_its_completed_chunks() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    // libtest names a test by its module path without the crate's name.
    let (_, module) = module_path!().split_once("::").unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            &format!("{module}::sigkill_child"),
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let ready = BufReader::new(stdout)
        .lines()
        .map_while(Result::ok)
        .any(|line| line.contains(CHILD_READY));
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(ready, "the child did not get ready: {status:?}");
    assert_eq!(status.signal(), Some(9), "{status:?}");

    let trace = read_trace(&path).unwrap();
    assert!(trace.truncated);
    assert_eq!(trace.run, Some(run_info()));
    assert_eq!(
        trace.robot(0).ground_truth,
        (0..1000).map(ground_truth).collect::<Vec<_>>()
    );
}
