//! Writes a small, self-consistent sample trace and its summary, e.g. to try
//! `.ci/check_trace.py` or Foxglove on:
//!
//! ```text
//! cargo run -p stc-trace --example write_sample -- OUT.mcap OUT.json [--abort-before-finish]
//! ```
//!
//! A unicycle follows a straight-then-circular reference for 10 s of simulated time under a
//! simple held-input controller that updates every 80–230 ms; ground truth is sampled every
//! millisecond. With `--abort-before-finish` the process aborts instead of finishing the trace,
//! leaving what a killed monitor leaves (the summary JSON is written first).

use std::f64::consts::PI;

use anyhow::{bail, Context};
use serde_json::json;
use stc_trace::*;

const MS: i64 = 1_000_000;
const HORIZON_NS: i64 = 10_000 * MS;
const METRIC_STEP_NS: i64 = MS;
const MEASUREMENT_BYTES: u32 = 40;
const COMMAND_BYTES: u32 = 56;

/// The reference at run time `t_ns`: 4 s straight along x at 0.2 m/s, then a circle.
fn reference(t_ns: i64) -> (f64, f64, f64) {
    let t = t_ns as f64 * 1e-9;
    if t <= 4.0 {
        (0.2 * t, 0.0, 0.0)
    } else {
        let (r, w) = (0.5, 0.4);
        let a = w * (t - 4.0);
        (0.8 + r * a.sin(), r * (1.0 - a.cos()), a)
    }
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let abort = args.iter().any(|a| a == "--abort-before-finish");
    let paths: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let [trace_path, summary_path] = paths[..] else {
        bail!("usage: write_sample OUT.mcap OUT.json [--abort-before-finish]");
    };

    let mut w = TraceWriter::create(trace_path)?;
    w.write(
        &Record::Run(RunInfo {
            run_id: "sample-0001".into(),
            robot_id: 1,
            scenario: "sample".into(),
            trigger: "lyapunov".into(),
            clock: "sim".into(),
            horizon_ns: HORIZON_NS,
            metric_step_ns: METRIC_STEP_NS,
            scenario_toml: "name = \"sample\"\nhorizon_s = 10.0\n".into(),
        }),
        0,
    )?;
    w.write(
        &Record::Plan(PlanRecord {
            version: 1,
            start: PoseRecord {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
            },
            segments: vec![
                SegmentRecord {
                    duration_ns: 4_000 * MS,
                    v: 0.2,
                    w: 0.0,
                },
                SegmentRecord {
                    duration_ns: 6_000 * MS,
                    v: 0.2,
                    w: 0.4,
                },
            ],
        }),
        0,
    )?;
    w.write(
        &Record::Log(Log::new(0, LogLevel::Info, "monitor", "run started")),
        0,
    )?;

    let (mut x, mut y, mut theta) = (-0.3, 0.2, 0.5);
    let (mut v, mut om) = (0.0, 0.0);
    let mut next_update = 0i64;
    let mut updates = 0u64;
    let mut wireless_bytes = 0u64;
    let mut switch_time: Option<i64> = None;
    let mut t = 0i64;
    while t <= HORIZON_NS {
        if t == next_update {
            let k = updates;
            let (rx, ry, rth) = reference(t);
            let (ex, ey, eth) = (rx - x, ry - y, wrap(rth - theta));
            let lyapunov = 0.5 * (ex * ex + ey * ey) + (1.0 - eth.cos());
            let phase = if lyapunov < 0.02 || switch_time.is_some() {
                "tracking"
            } else {
                "approaching"
            };
            if phase == "tracking" && switch_time.is_none() {
                switch_time = Some(t);
                w.write(
                    &Record::Log(Log::new(t, LogLevel::Info, "controller", "switched to tracking")),
                    t,
                )?;
            }
            // Heading towards the reference point and the reference heading.
            let along = ex * theta.cos() + ey * theta.sin();
            v = (0.2 + 1.5 * along).clamp(-0.4, 0.4);
            om = (2.0 * wrap(ey.atan2(ex.abs().max(1e-9)) * 0.5 + eth)).clamp(-1.5, 1.5);
            let lyapunov_rate = -(ex * ex + ey * ey) * 1.5 - eth.sin() * 2.0 * eth;
            let interval = (80 + (k * 37) % 151) as i64 * MS;
            let t_next = (t + interval).min(HORIZON_NS + MS);
            let reason = if t_next > HORIZON_NS {
                "horizon"
            } else {
                ["rule", "heartbeat"][(k % 2) as usize]
            };

            w.write(
                &Record::Measurement(MeasurementRecord {
                    seq: k,
                    t_ns: t,
                    sample_time_ns: t,
                    update_index: k,
                    x,
                    y,
                    theta,
                    bytes: MEASUREMENT_BYTES,
                    held_v: 0.0,
                    held_w: 0.0,
                    link: Default::default(),
                }),
                t,
            )?;
            w.write(
                &Record::Controller(ControllerRecord {
                    seq: k,
                    t_ns: t + 200_000,
                    update_index: k,
                    v,
                    w: om,
                    lyapunov,
                    lyapunov_rate,
                    phase: phase.into(),
                    stopped: false,
                    switch_time_ns: switch_time,
                    reference_epoch_ns: 0,
                }),
                t + 200_000,
            )?;
            w.write(
                &Record::Prediction(PredictionRecord {
                    seq: k,
                    t_ns: t + 300_000,
                    update_index: k,
                    t_k_ns: t,
                    t_next_ns: t_next,
                    reason: reason.into(),
                    plan_version: 1,
                }),
                t + 300_000,
            )?;
            w.write(
                &Record::Command(CommandRecord {
                    seq: k,
                    t_ns: t + 500_000,
                    update_index: k,
                    v,
                    w: om,
                    t_k_ns: t,
                    t_next_ns: t_next,
                    apply_from_ns: t + 500_000,
                    bytes: COMMAND_BYTES,
                    link: Default::default(),
                }),
                t + 500_000,
            )?;
            updates += 1;
            wireless_bytes += u64::from(MEASUREMENT_BYTES + COMMAND_BYTES);
            next_update = t_next;
        }

        w.write(
            &Record::GroundTruth(GroundTruthRecord { t_ns: t, x, y, theta }),
            t,
        )?;
        if t % (50 * MS) == 0 {
            w.write(&Record::RobotPose(PoseInFrame::from_planar(t, x, y, theta)), t)?;
            let (rx, ry, rth) = reference(t);
            w.write(
                &Record::ReferencePose(PoseInFrame::from_planar(t, rx, ry, rth)),
                t,
            )?;
        }
        if t % (1_000 * MS) == 0 && t > 0 {
            let seconds = t as f64 * 1e-9;
            w.write(
                &Record::ChannelLoad(ChannelLoadRecord {
                    t_ns: t,
                    uplink_publishes: updates,
                    downlink_publishes: updates,
                    wireless_accesses: 2 * updates,
                    wireless_bytes,
                    accesses_per_s: 2.0 * updates as f64 / seconds,
                    channel_utilisation: wireless_bytes as f64 * 8.0 / (seconds * 250_000.0),
                }),
                t,
            )?;
        }

        // The robot holds (v, ω) for one metric step (exact unicycle integration).
        let dt = METRIC_STEP_NS as f64 * 1e-9;
        if om.abs() < 1e-12 {
            x += v * dt * theta.cos();
            y += v * dt * theta.sin();
        } else {
            let th1 = theta + om * dt;
            x += v / om * (th1.sin() - theta.sin());
            y -= v / om * (th1.cos() - theta.cos());
            theta = th1;
        }
        t += METRIC_STEP_NS;
    }

    let summary = json!({
        "run_id": "sample-0001",
        "updates": updates,
        "uplink_publishes": updates,
        "downlink_publishes": updates,
        "wireless_accesses": 2 * updates,
        "wireless_bytes": wireless_bytes,
        "unaccounted_publishes": 0,
        "switch_time_ns": switch_time,
        "ground_truth_samples": w.message_count(Topic::GroundTruth),
    });
    std::fs::write(summary_path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("writing {summary_path}"))?;
    w.write(
        &Record::Log(Log::new(HORIZON_NS, LogLevel::Info, "monitor", "run finished")),
        HORIZON_NS,
    )?;
    w.write(&Record::Summary(summary), HORIZON_NS)?;
    if abort {
        eprintln!("aborting before finish, as asked");
        std::process::abort();
    }
    let stats = w.finish()?;
    eprintln!(
        "wrote {trace_path}: {} messages in {} chunks; {summary_path}: {updates} updates",
        stats.messages.values().sum::<u64>(),
        stats.chunks
    );
    Ok(())
}
