//! The monitor as an iceoryx2 process: accounts, checks, traces, summarises.

use crate::records::{command_record, controller_record, measurement_record, plan_record, prediction_record};
use crate::{MonitorLogic, PublisherCounts};
use anyhow::{Context, Result};
use ipc_types::convert::plan_from_wire;
use ipc_types::messages::{
    Command, ControlOutput, GroundTruthHeader, Measurement, PlanHeader, PlanSegmentWire, PoseSampleWire,
    PredictionMsg, RunCommand, ServiceId, ServiceState, Status, StatusEvent,
};
use ipc_types::topic::TopicId;
use stc_harness::stc_runtime::{Reactor, SliceSubscriber, TopicSubscriber, Wake};
use stc_harness::{ClockMode, ServiceArgs, ServiceContext};
use stc_trace::{ChannelLoadRecord, GroundTruthRecord, PoseInFrame, RunInfo};
use stc_trace::{Record, TraceWriter};
use std::path::PathBuf;
use std::time::{Duration, Instant};

// Declared here rather than in lib.rs: it is an implementation detail of this service loop.
#[path = "trace_thread.rs"]
mod trace_thread;
use trace_thread::TraceThread;

/// Robot and reference poses go to the trace every this many metric samples (10 ms at 1 ms).
const POSE_DECIMATION: i64 = 10;
/// The monitor's nice value in sim mode (the lowest priority of the normal scheduler).
const MONITOR_NICE: i32 = 19;
/// Longest time the open trace chunk stays in memory only.
const FLUSH_PERIOD: Duration = Duration::from_secs(1);
/// Longest wait without a wake-up: then the monitor clears a possibly lost wake-up of the
/// ground truth or status topic (`Reactor::consume`) and drains every topic, so a lost
/// wake-up (rare: about once in 10⁵–10⁶ updates) delays the monitor by this much at most.
/// Otherwise an idle wake-up costs ~10 µs: 0.1 % of a core.
const LOST_WAKEUP_WATCHDOG: Duration = Duration::from_millis(10);
/// How long to wait for messages the publishers say they sent before declaring them lost.
const ACCOUNTING_GRACE: Duration = Duration::from_millis(500);

/// Undoes the sim-mode priority drop once the run is over, so that finishing and shutting down
/// are not starved by other load. Linux lets a thread raise its priority back only with
/// CAP_SYS_NICE (as root, in CI); without it the monitor stays at nice 19, which only slows
/// its last few milliseconds of work when other processes keep every core busy.
fn restore_priority(ctx: &ServiceContext) {
    if ctx.args.clock == ClockMode::Sim {
        let _ = stc_harness::stc_runtime::set_thread_nice(0);
    }
}

/// Accounts an uplink publish and traces it.
fn account_measurement(m: &Measurement, logic: &mut MonitorLogic, items: &mut Vec<(i64, Record)>) {
    logic.on_measurement(m);
    items.push((m.header.t_ns, Record::Measurement(measurement_record(m))));
}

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
    // The monitor is passive: it wakes at most once per update, when the plant publishes the
    // interval's ground truth — the last message of an update, after its measurement, control
    // output, prediction and command — and then drains every topic. The four per-update
    // topics are therefore not attached: iceoryx2 sends a wake-up datagram to a listener only
    // once its previous notification has been consumed, so a listener that is never waited on
    // costs its publisher one atomic operation per notify instead of a system call, and the
    // monitor one wake-up per update instead of five (BENCHMARKS.md). Their buffers (256)
    // cannot fill between two ground-truth messages. Plans, statuses and run control stay
    // attached. A lost wake-up of the ground truth (see `Reactor::consume`) is caught by the
    // LOST_WAKEUP_WATCHDOG timeout.
    let mut reactor = Reactor::new()?;
    let truth_key = reactor.attach(&truth)?;
    let status_key = reactor.attach(&statuses)?;
    reactor.attach(&plans)?;
    reactor.attach(&ctx.control)?;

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
    let mut trace = TraceThread::spawn(trace)?;
    if ctx.args.clock == ClockMode::Sim {
        // In lockstep the control loop never waits for anything but its own messages, so the
        // monitor is worth most when it takes the CPU only when the loop cannot use it: at the
        // lowest priority (this thread only; the trace writer keeps its own), it runs mostly
        // when the ground-truth back-pressure (8 intervals) holds the plant, and then drains
        // those updates in one go instead of interleaving with the loop (per update on one
        // core: p50 26 → 16 µs, mean 32 → 25 µs; BENCHMARKS.md). Nothing it computes depends
        // on when it runs.
        if let Err(e) = stc_harness::stc_runtime::set_thread_nice(MONITOR_NICE) {
            tracing::debug!("monitor: cannot lower its priority: {e}");
        }
    }
    let mut logic = MonitorLogic::for_spec(spec);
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
    let mut last_flush = Instant::now();
    let mut measurements: Vec<Measurement> = Vec::new();
    loop {
        let timeout = grace_deadline
            .map(|d| {
                d.saturating_duration_since(Instant::now())
                    .min(LOST_WAKEUP_WATCHDOG)
            })
            .unwrap_or(LOST_WAKEUP_WATCHDOG);
        let wake = reactor.wait(Some(timeout))?;
        if wake.is_terminate() {
            break;
        }
        if wake == Wake::Timeout {
            // Nothing for a while: clear a lost wake-up, if any, and drain below.
            reactor.consume(truth_key)?;
            reactor.consume(status_key)?;
            // A quiet run still gets its trace onto disk chunk by chunk (what was written
            // survives a kill of the monitor).
            if last_flush.elapsed() >= FLUSH_PERIOD {
                trace.flush()?;
                last_flush = Instant::now();
            }
        }
        let control = ctx.run_control()?;
        if control.iter().any(|c| c.run_command() == Some(RunCommand::Stop)) {
            break;
        }
        if finished {
            continue;
        }
        for c in &control {
            if let (Some(RunCommand::Rejoined), Some(id)) = (c.run_command(), c.service_id()) {
                let signal = (c.signal != 0).then_some(c.signal);
                let code = (c.exit_code >= 0).then_some(c.exit_code);
                logic.on_restart(id.name(), signal, code);
            }
        }
        let mut items: Vec<(i64, Record)> = Vec::new();
        plans.drain(|h, segs| {
            items.push((h.header.t_ns, Record::Plan(plan_record(h, segs))));
            match plan_from_wire(h, segs) {
                Ok(p) => logic.on_plan(p),
                Err(e) => tracing::warn!("monitor: invalid plan: {e}"),
            }
        })?;
        // Measurements are accounted in update order with the commands (each before the
        // command of its update, which follows it on the link), so that a command's
        // channel-load record counts exactly the accesses up to its update, however many
        // updates this wake-up drained.
        measurements.clear();
        uplink.drain(|m| measurements.push(*m))?;
        let mut pending = measurements.iter().peekable();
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
            while let Some(m) = pending.next_if(|m| m.update_index <= cmd.update_index) {
                account_measurement(m, &mut logic, &mut items);
            }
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
        for m in pending {
            account_measurement(m, &mut logic, &mut items);
        }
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
                if let Some(id) = s.service_id() {
                    claims.rejected[id.code() as usize] = Some(s.events[StatusEvent::Rejected.index()]);
                }
                match s.service_id() {
                    Some(ServiceId::Plant) => {
                        claims.uplink = Some(s.published[TopicId::Measurement.index()]);
                        claims.safety_stops = Some(s.events[StatusEvent::SafetyStops.index()]);
                    }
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
        trace.write(items)?;

        // The run is over once the last interval is in and both link publishers have said
        // how much they sent; then every publish they claim must have been seen.
        // Every other service reports its final counts (rejected messages) in its Done
        // status, the controller and the generator on the launcher's Finish.
        let all_reported = ServiceId::ALL
            .iter()
            .filter(|id| **id != ServiceId::Monitor)
            .all(|id| claims.rejected[id.code() as usize].is_some());
        if logic.run_complete() && claims.uplink.is_some() && claims.downlink.is_some() && all_reported {
            let (up, down) = logic.link_counts();
            let all_seen = claims.uplink == Some(up.publishes) && claims.downlink == Some(down.publishes);
            let grace_over = grace_deadline.is_some_and(|d| Instant::now() >= d);
            if all_seen || grace_over {
                restore_priority(&ctx);
                let summary = logic.summary(clock, claims);
                let json = serde_json::to_value(&summary)?;
                // Written by the trace thread (which never lowered its priority), and on disk
                // with everything before it before the launcher hears Done (and soon stops us).
                trace.finish_run(spec.trigger.horizon, json, out.join("summary.json"))?;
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
    restore_priority(&ctx);
    // Finalise the trace in every case (also when stopped early): what was recorded stays.
    trace.finish()?;
    Ok(())
}
