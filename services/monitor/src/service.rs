//! The monitor as an iceoryx2 process: accounts, checks, traces, summarises.

use crate::records::{command_record, controller_record, measurement_record, plan_record, prediction_record};
use crate::{MonitorLogic, PublisherCounts};
use anyhow::{Context, Result};
use ipc_types::convert::plan_from_wire;
use ipc_types::messages::{
    Command, ControlOutput, GroundTruthHeader, Measurement, PlanHeader, PlanSegmentWire, PoseSampleWire,
    PredictionMsg, RunCommand, ServiceId, ServiceState, Status,
};
use ipc_types::topic::TopicId;
use stc_harness::stc_runtime::{Reactor, SliceSubscriber, TopicSubscriber, Wake};
use stc_harness::{ServiceArgs, ServiceContext};
use stc_trace::{ChannelLoadRecord, GroundTruthRecord, PoseInFrame, RunInfo};
use stc_trace::{Record, TraceWriter};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Robot and reference poses go to the trace every this many metric samples (10 ms at 1 ms).
const POSE_DECIMATION: i64 = 10;
/// Longest time the open trace chunk stays in memory only.
const FLUSH_PERIOD: Duration = Duration::from_secs(1);
/// How long to wait for messages the publishers say they sent before declaring them lost.
const ACCOUNTING_GRACE: Duration = Duration::from_millis(500);

/// Runs the monitor until the launcher stops it.
pub fn run(args: ServiceArgs) -> Result<()> {
    let mut ctx = ServiceContext::start(ServiceId::Monitor, args)?;
    let c = ctx.counters.clone();
    let mut uplink = TopicSubscriber::<Measurement>::open(&ctx.node, &ctx.ns, c.clone())?;
    let mut downlink = TopicSubscriber::<Command>::open(&ctx.node, &ctx.ns, c.clone())?;
    let mut outputs = TopicSubscriber::<ControlOutput>::open(&ctx.node, &ctx.ns, c.clone())?;
    let mut predictions = TopicSubscriber::<PredictionMsg>::open(&ctx.node, &ctx.ns, c.clone())?;
    let mut plans = SliceSubscriber::<PlanHeader, PlanSegmentWire>::open(&ctx.node, &ctx.ns, c.clone())?;
    let mut truth =
        SliceSubscriber::<GroundTruthHeader, PoseSampleWire>::open(&ctx.node, &ctx.ns, c.clone())?;
    let mut statuses = TopicSubscriber::<Status>::open(&ctx.node, &ctx.ns, c)?;
    let mut reactor = Reactor::new()?;
    for a in [
        reactor.attach(&uplink),
        reactor.attach(&downlink),
        reactor.attach(&outputs),
        reactor.attach(&predictions),
        reactor.attach(&plans),
        reactor.attach(&truth),
        reactor.attach(&statuses),
        reactor.attach(&ctx.control),
    ] {
        a?;
    }

    let out: PathBuf = ctx.args.out.clone().context("the monitor needs --out DIR")?;
    let mut trace = TraceWriter::create(out.join("trace.mcap"))?;
    let spec = ctx.spec.clone();
    let spec = &spec;
    let trigger = spec.trigger.rule.label();
    trace.write(
        &Record::Run(RunInfo {
            run_id: ctx.ns.run_id.clone(),
            robot_id: ctx.ns.robot_id,
            scenario: spec.name.clone(),
            trigger: trigger.clone(),
            clock: ctx.args.clock.name().to_string(),
            horizon_ns: spec.trigger.horizon,
            metric_step_ns: spec.metric_step,
            scenario_toml: ctx.scenario.to_toml(),
        }),
        0,
    )?;
    let mut logic = MonitorLogic::new(&spec.name, &trigger, spec.trigger.horizon);
    let horizon_s = stc_core::time::to_seconds(spec.trigger.horizon);
    let clock = ctx.args.clock.name();
    ctx.connect(&[
        &uplink,
        &downlink,
        &outputs,
        &predictions,
        &plans,
        &truth,
        &statuses,
        &ctx.control,
    ])?;
    ctx.announce(ServiceState::Ready)?;

    let mut claims = PublisherCounts::default();
    let mut finished = false;
    let mut grace_deadline: Option<Instant> = None;
    loop {
        // Wake at least every FLUSH_PERIOD so that a quiet run still gets its trace onto disk
        // chunk by chunk (what was written survives a kill of the monitor).
        let timeout = grace_deadline
            .map(|d| d.saturating_duration_since(Instant::now()).min(FLUSH_PERIOD))
            .unwrap_or(FLUSH_PERIOD);
        let wake = reactor.wait(Some(timeout))?;
        if wake.is_terminate() {
            break;
        }
        if wake == Wake::Timeout {
            trace.flush()?;
        }
        if ctx.run_commands()?.contains(&RunCommand::Stop) {
            break;
        }
        if finished {
            continue;
        }
        let mut items: Vec<(i64, Record)> = Vec::new();
        plans.drain(|h, segs| {
            items.push((h.header.t_ns, Record::Plan(plan_record(h, segs))));
            match plan_from_wire(h, segs) {
                Ok(p) => logic.on_plan(p),
                Err(e) => tracing::warn!("monitor: invalid plan: {e}"),
            }
        })?;
        uplink.drain(|m| {
            logic.on_measurement(m);
            items.push((m.header.t_ns, Record::Measurement(measurement_record(m))));
        })?;
        outputs.drain(|o| {
            logic.on_control(o);
            if let Some(r) = controller_record(o) {
                items.push((o.header.t_ns, Record::Controller(r)));
            }
        })?;
        predictions.drain(|p| {
            logic.on_prediction(p);
            if let Some(r) = prediction_record(p) {
                items.push((p.header.t_ns, Record::Prediction(r)));
            }
        })?;
        downlink.drain(|cmd| {
            logic.on_command(cmd);
            items.push((cmd.header.t_ns, Record::Command(command_record(cmd))));
            let (up, down) = logic.link_counts();
            let accesses = up.publishes + down.publishes;
            items.push((
                cmd.header.t_ns,
                Record::ChannelLoad(ChannelLoadRecord {
                    t_ns: cmd.header.t_ns,
                    uplink_publishes: up.publishes,
                    downlink_publishes: down.publishes,
                    wireless_accesses: accesses,
                    wireless_bytes: up.bytes + down.bytes,
                    accesses_per_s: accesses as f64 / horizon_s,
                    channel_utilisation: (up.airtime_s + down.airtime_s) / horizon_s,
                }),
            ));
        })?;
        truth.drain(|h, samples| {
            logic.on_ground_truth(h, samples);
            for s in samples {
                items.push((
                    s.t_ns,
                    Record::GroundTruth(GroundTruthRecord {
                        t_ns: s.t_ns,
                        x: s.x,
                        y: s.y,
                        theta: s.theta,
                    }),
                ));
            }
        })?;
        statuses.drain(|s| {
            if s.service_state() == Some(ServiceState::Done) {
                match s.service_id() {
                    Some(ServiceId::Plant) => claims.uplink = Some(s.published[TopicId::Measurement.index()]),
                    Some(ServiceId::Scheduler) => {
                        claims.downlink = Some(s.published[TopicId::Command.index()])
                    }
                    _ => {}
                }
            }
        })?;
        for (t, robot, reference) in logic.take_poses() {
            if t % (POSE_DECIMATION * spec.metric_step) == 0 {
                items.push((
                    t,
                    Record::RobotPose(PoseInFrame::from_planar(t, robot.x, robot.y, robot.theta)),
                ));
                items.push((
                    t,
                    Record::ReferencePose(PoseInFrame::from_planar(
                        t,
                        reference.x,
                        reference.y,
                        reference.theta,
                    )),
                ));
            }
        }
        for (t, record) in &items {
            trace.write(record, *t)?;
        }

        // The run is over once the last interval is in and both link publishers have said
        // how much they sent; then every publish they claim must have been seen.
        if logic.run_complete() && claims.uplink.is_some() && claims.downlink.is_some() {
            let (up, down) = logic.link_counts();
            let all_seen = claims.uplink == Some(up.publishes) && claims.downlink == Some(down.publishes);
            let grace_over = grace_deadline.is_some_and(|d| Instant::now() >= d);
            if all_seen || grace_over {
                let summary = logic.summary(clock, claims);
                let json = serde_json::to_value(&summary)?;
                trace.write(&Record::Summary(json.clone()), spec.trigger.horizon)?;
                std::fs::write(
                    out.join("summary.json"),
                    serde_json::to_string_pretty(&json)? + "\n",
                )
                .context("writing summary.json")?;
                finished = true;
                ctx.announce(ServiceState::Done)?;
            } else if grace_deadline.is_none() {
                grace_deadline = Some(Instant::now() + ACCOUNTING_GRACE);
            }
        }
        if finished {
            grace_deadline = None;
        }
    }
    // Finalise the trace in every case (also when stopped early): what was recorded stays.
    trace.finish()?;
    Ok(())
}
