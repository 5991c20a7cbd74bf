//! The monitor as a service: accounts, checks, traces, summarises.
//!
//! It is passive: its declaration (stc-runtime's graph) lets it wake at most once per update,
//! on the interval's ground truth — the last message of an update, after its measurement,
//! control output, prediction and command — and then the runner hands it everything pending,
//! topic by topic. Measurements are accounted in update order with the commands (each before
//! the command of its update, which follows it on the link), so that a command's channel-load
//! record counts exactly the accesses up to its update, however many updates one wake-up
//! drained.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result};
use ipc_types::contract::plan_from_wire;
use ipc_types::messages::{Measurement, PlanMessage, ServiceState, StatusEvent};
use ipc_types::TopicId;
use stc_core::Nanos;
use stc_runtime::{Context, Input, Msg, Outbox, Task, TaskError};
use stc_trace::{ChannelLoadRecord, PoseInFrame, Record, RunInfo, TraceWriter, TraceWriterOptions};

use super::fleet::{FleetClaims, FleetRecord};
use super::trace_thread::TraceThread;
use super::view::ViewFeed;
use super::{MonitorLogic, PublisherCounts, RestartRecord};

/// Robot and reference poses go to the trace every this many metric samples (10 ms at 1 ms).
const POSE_DECIMATION: i64 = 10;
/// Longest time the open trace chunk stays in memory only.
const FLUSH_PERIOD: Duration = Duration::from_secs(1);
/// Longest wait without a wake-up: then the runner clears a possibly lost wake-up of the
/// ground truth or status topic and drains every topic, so a lost wake-up (rare: about once in
/// 10⁵–10⁶ updates) delays the monitor by this much at most. Otherwise an idle wake-up costs
/// ~10 µs: 0.1 % of a core.
const LOST_WAKEUP_WATCHDOG: Duration = Duration::from_millis(10);
/// How long to wait for messages the publishers say they sent before declaring them lost.
const ACCOUNTING_GRACE: Duration = Duration::from_millis(500);

/// What the monitor records: one robot over a direct or emulated link, or a fleet on the
/// shared medium.
// One value per monitor, never moved in a loop: its size does not matter.
#[allow(clippy::large_enum_variant)]
enum Accounts {
    One(MonitorLogic),
    Fleet(FleetRecord),
}

/// The monitor of a run.
pub struct MonitorTask {
    record: Accounts,
    trace: Option<TraceThread>,
    out: PathBuf,
    horizon: Nanos,
    horizon_s: f64,
    metric_step: Nanos,
    clock: &'static str,
    claims: PublisherCounts,
    fleet_claims: FleetClaims,
    restarts: Vec<RestartRecord>,
    /// The graph's process names by (service code, instance), to name a status's sender.
    names: BTreeMap<(u8, u32), String>,
    /// Measurements of this wake-up not accounted yet (they go before their commands), with
    /// their robot.
    pending: Vec<(u32, Measurement)>,
    /// Commands whose measurement has not been drained yet, with their robot: a command's
    /// record counts the accesses up to its own update, so it waits for that measurement
    /// (which a relay, such as the cross-host bridge, may publish after the wake-up began).
    commands: Vec<(u32, ipc_types::messages::Command)>,
    /// The latest update whose measurement was accounted, per robot.
    measured: BTreeMap<u32, u64>,
    items: Vec<(u32, Nanos, Record)>,
    grace_until: Option<Instant>,
    last_flush: Instant,
    finished: bool,
    /// The run has started (its record is worth a summary if it stops early).
    started: bool,
    /// The latest sample instant accounted (the run time the record reaches).
    recorded_to: Nanos,
    /// The live viewer's feed of each robot, in a run watched live (`stc run --live`; else
    /// none).
    views: Vec<ViewFeed>,
}

impl MonitorTask {
    /// Creates the trace and writes what the run is.
    pub fn new(ctx: &Context) -> Result<Self> {
        let out = ctx.args.out.clone().context("the monitor needs --out DIR")?;
        let spec = ctx.spec(0);
        let options = TraceWriterOptions {
            robots: ctx.graph.shape.robots,
            ..Default::default()
        };
        let mut writer = TraceWriter::create_with_options(out.join("trace.mcap"), options)?;
        writer.write(
            &Record::Run(RunInfo {
                run_id: ctx.ns.run_id.clone(),
                robots: ctx.graph.shape.robots,
                scenario: spec.name.clone(),
                trigger: spec.trigger.rule.label(),
                clock: ctx.clock().name().to_string(),
                horizon_ns: spec.trigger.horizon,
                metric_step_ns: spec.metric_step,
                scenario_toml: ctx.scenario.to_toml(),
            }),
            0,
        )?;
        // The observers (the live viewer) are no part of the record: a run's summary is the
        // same watched or not.
        let rejected: BTreeMap<String, Option<u64>> = ctx
            .graph
            .recorded()
            .map(|p| (p.name(&ctx.graph.shape), None))
            .collect();
        let claims = PublisherCounts {
            rejected: rejected.clone(),
            ..Default::default()
        };
        let fleet_claims = FleetClaims {
            uplink: vec![None; ctx.fleet.len() as usize],
            rejected,
            ..Default::default()
        };
        let record = if ctx.graph.shape.medium {
            Accounts::Fleet(FleetRecord::new(&ctx.fleet))
        } else {
            Accounts::One(MonitorLogic::for_spec(spec))
        };
        let names = ctx
            .graph
            .recorded()
            .map(|p| ((p.service().code(), p.instance), p.name(&ctx.graph.shape)))
            .collect();
        Ok(Self {
            record,
            trace: Some(TraceThread::spawn(writer)?),
            out,
            horizon: spec.trigger.horizon,
            horizon_s: stc_core::time::to_seconds(spec.trigger.horizon),
            metric_step: spec.metric_step,
            clock: ctx.clock().name(),
            claims,
            fleet_claims,
            restarts: Vec::new(),
            names,
            pending: Vec::new(),
            commands: Vec::new(),
            measured: BTreeMap::new(),
            items: Vec::new(),
            grace_until: None,
            last_flush: Instant::now(),
            finished: false,
            started: false,
            recorded_to: 0,
            views: if ctx.graph.reads(TopicId::View) {
                (0..ctx.fleet.len()).map(ViewFeed::new).collect()
            } else {
                Vec::new()
            },
        })
    }

    /// The record of robot `robot`.
    fn logic(&mut self, robot: u32) -> Option<&mut MonitorLogic> {
        match &mut self.record {
            Accounts::One(l) => (robot == 0).then_some(l),
            Accounts::Fleet(f) => f.robots.get_mut(robot as usize),
        }
    }

    /// The robots recorded.
    fn robots(&self) -> u32 {
        match &self.record {
            Accounts::One(_) => 1,
            Accounts::Fleet(f) => f.robots.len() as u32,
        }
    }

    /// Accounts the pending measurements of `robot` up to update `up_to` (all of them, and
    /// every robot's, without).
    fn account_pending(&mut self, up_to: Option<(u32, u64)>) {
        let mut i = 0;
        while i < self.pending.len() {
            let (robot, m) = self.pending[i];
            let due = match up_to {
                Some((r, k)) => robot == r && m.update_index <= k,
                None => true,
            };
            if !due {
                i += 1;
                continue;
            }
            self.pending.remove(i);
            if let Some(l) = self.logic(robot) {
                l.on_measurement(&m);
            }
            let last = self.measured.entry(robot).or_insert(m.update_index);
            *last = (*last).max(m.update_index);
            self.recorded_to = self.recorded_to.max(m.sample_time_ns);
            record(&mut self.items, robot, m.header.t_ns, Record::Measurement(m));
        }
    }

    /// Accounts everything drained so far in update order: first each waiting command whose
    /// measurement has come (with the measurements up to its update), then the measurements
    /// left (a command still waiting has no measurement yet, so none of a later update).
    fn catch_up(&mut self) {
        self.settle_commands(false);
        self.account_pending(None);
    }

    /// Records the waiting commands whose measurement has been drained, in their order; with
    /// `all`, every waiting command (the loop is over: no measurement can follow).
    fn settle_commands(&mut self, all: bool) {
        while let Some(&(robot, c)) = self.commands.first() {
            let seen = self
                .pending
                .iter()
                .any(|(r, m)| *r == robot && m.update_index >= c.update_index)
                || self.measured.get(&robot).is_some_and(|&k| k >= c.update_index);
            if !seen && !all {
                return;
            }
            self.commands.remove(0);
            self.on_command(robot, &c);
        }
    }

    fn on_command(&mut self, robot: u32, c: &ipc_types::messages::Command) {
        self.account_pending(Some((robot, c.update_index)));
        let horizon_s = self.horizon_s;
        let Some(l) = self.logic(robot) else { return };
        l.on_command(c);
        let (up, down) = l.link_counts();
        record(&mut self.items, robot, c.header.t_ns, Record::Command(*c));
        // The channel load of a direct or emulated link (a fleet's is in its log).
        if matches!(self.record, Accounts::One(_)) {
            let accesses = up.publishes + down.publishes;
            self.items.push((
                robot,
                c.header.t_ns,
                Record::ChannelLoad(ChannelLoadRecord {
                    t_ns: c.header.t_ns,
                    uplink_publishes: up.publishes,
                    downlink_publishes: down.publishes,
                    wireless_accesses: accesses,
                    wireless_bytes: up.bytes + down.bytes,
                    accesses_per_s: accesses as f64 / horizon_s,
                    channel_utilisation: (up.airtime_s + down.airtime_s) / horizon_s,
                }),
            ));
        }
    }

    fn on_message(&mut self, robot: u32, msg: Msg<'_>) {
        match msg {
            Msg::Plan(h, segments) => {
                record(
                    &mut self.items,
                    robot,
                    h.header.t_ns,
                    Record::Plan(PlanMessage {
                        header: *h,
                        segments: segments.to_vec(),
                    }),
                );
                match plan_from_wire(h, segments) {
                    Ok(p) => {
                        if let Some(l) = self.logic(robot) {
                            l.on_plan(p)
                        }
                    }
                    Err(e) => tracing::warn!("monitor: invalid plan: {e}"),
                }
            }
            Msg::Measurement(m) => {
                if let Some(v) = self.views.get_mut(robot as usize) {
                    v.on_measurement(m);
                }
                self.pending.push((robot, *m));
            }
            Msg::ControlOutput(o) => {
                if let Some(l) = self.logic(robot) {
                    l.on_control(o);
                }
                record(&mut self.items, robot, o.header.t_ns, Record::Controller(*o));
            }
            Msg::Prediction(p) => {
                if let Some(l) = self.logic(robot) {
                    l.on_prediction(p);
                }
                record(&mut self.items, robot, p.header.t_ns, Record::Prediction(*p));
            }
            Msg::Command(c) => {
                self.commands.push((robot, *c));
                self.settle_commands(false);
            }
            Msg::GroundTruth(h, samples) => {
                self.catch_up();
                if let Some(l) = self.logic(robot) {
                    l.on_ground_truth(h, samples);
                }
                self.items
                    .extend(samples.iter().map(|s| (robot, s.t_ns, Record::GroundTruth(*s))));
            }
            Msg::MediumStep(m) => {
                if let Accounts::Fleet(f) = &mut self.record {
                    if let Err(e) = f.on_step(m) {
                        tracing::warn!("monitor: medium log entry refused: {e}");
                    }
                }
                let r = if m.kind == ipc_types::messages::MediumStepKind::Access as u8 {
                    Record::Access(*m)
                } else {
                    Record::MediumLog(*m)
                };
                record(&mut self.items, 0, m.header.t_ns, r);
            }
            Msg::Status(s) => {
                self.catch_up();
                if s.service_state() == Some(ServiceState::Done) {
                    self.claim(s);
                }
            }
            Msg::Wake(_) | Msg::View(..) | Msg::LinkDelay(_) => {}
        }
    }

    /// What a process says, in its final status, it published and rejected.
    fn claim(&mut self, s: &ipc_types::Status) {
        let Some(name) = self.names.get(&(s.service, s.instance)).cloned() else {
            return;
        };
        let rejected = Some(s.events[StatusEvent::Rejected.index()]);
        self.claims.rejected.insert(name.clone(), rejected);
        self.fleet_claims.rejected.insert(name, rejected);
        let published = |t: TopicId| s.published[t.index()];
        match s.service_id() {
            Some(ipc_types::ServiceId::Plant) => {
                self.claims.uplink = Some(published(TopicId::Measurement));
                self.claims.safety_stops = Some(s.events[StatusEvent::SafetyStops.index()]);
                if let Some(c) = self.fleet_claims.uplink.get_mut(s.instance as usize) {
                    *c = Some(published(TopicId::Measurement));
                }
            }
            Some(ipc_types::ServiceId::Scheduler) => {
                self.claims.downlink = Some(published(TopicId::Command));
                self.fleet_claims.downlink = Some(published(TopicId::Command));
            }
            Some(ipc_types::ServiceId::Medium) => self.fleet_claims.log = Some(published(TopicId::MediumLog)),
            _ => {}
        }
    }

    /// The end of a wake-up: write what was recorded; finish the record once the run is over;
    /// send the live viewer what is due.
    fn drained(&mut self, out: &mut Outbox<'_>) -> Result<()> {
        self.catch_up();
        let step = POSE_DECIMATION * self.metric_step;
        for robot in 0..self.robots() {
            let poses = self.logic(robot).map(|l| l.take_poses()).unwrap_or_default();
            for &(t, pose, reference) in &poses {
                if t % step == 0 {
                    let frame = |p: stc_core::Pose| PoseInFrame::from_planar(t, p.x, p.y, p.theta);
                    self.items.push((robot, t, Record::RobotPose(frame(pose))));
                    self.items
                        .push((robot, t, Record::ReferencePose(frame(reference))));
                }
            }
            if let Some(v) = self.views.get_mut(robot as usize) {
                v.on_poses(&poses);
            }
        }
        // The batch goes to the trace thread; the next starts at its size (one allocation per
        // wake-up rather than a series of doublings, each a copy of the records so far).
        let next = Vec::with_capacity(self.items.len());
        let batch = std::mem::replace(&mut self.items, next);
        let trace = self.trace.as_mut().expect("the trace is open until stop");
        trace.write(batch)?;
        if !self.finished {
            self.finish_if_complete()?;
        }
        self.send_view(out);
        Ok(())
    }

    /// Sends the live viewer the frames that are due.
    fn send_view(&mut self, out: &mut Outbox<'_>) {
        if self.views.is_empty() {
            return;
        }
        let logics: Vec<&MonitorLogic> = match &self.record {
            Accounts::One(l) => vec![l],
            Accounts::Fleet(f) => f.robots.iter().collect(),
        };
        for (view, logic) in self.views.iter_mut().zip(logics) {
            for (header, items) in view.take_frames(logic, self.finished) {
                // The viewer is an observer: a frame that cannot be sent ends the view, not the
                // run. (A publish on the view topic never waits.)
                if let Err(e) = out.publish_slice(view.robot(), header, &items) {
                    tracing::warn!("monitor: the live view stops: {e:#}");
                    self.views.clear();
                    return;
                }
            }
        }
    }

    /// Whether every process has said how much it sent and the run is over, and whether every
    /// publish they claim has been seen.
    fn completeness(&self) -> (bool, bool) {
        match &self.record {
            Accounts::One(logic) => {
                let all_reported = self
                    .claims
                    .rejected
                    .iter()
                    .all(|(name, n)| name == "monitor" || n.is_some());
                let complete = logic.run_complete()
                    && self.claims.uplink.is_some()
                    && self.claims.downlink.is_some()
                    && all_reported;
                let (up, down) = logic.link_counts();
                (
                    complete,
                    self.claims.uplink == Some(up.publishes) && self.claims.downlink == Some(down.publishes),
                )
            }
            Accounts::Fleet(f) => {
                let complete = f.run_complete() && self.fleet_claims.complete();
                let up_seen = f
                    .robots
                    .iter()
                    .zip(&self.fleet_claims.uplink)
                    .all(|(l, c)| *c == Some(l.link_counts().0.publishes));
                let down: u64 = f.robots.iter().map(|l| l.link_counts().1.publishes).sum();
                let seen = up_seen
                    && self.fleet_claims.downlink == Some(down)
                    && self.fleet_claims.log == Some(f.log_entries());
                (complete, seen)
            }
        }
    }

    /// The run's summary as JSON; `end_reason` for a run stopped before its end.
    fn summary(&self, end_reason: Option<String>) -> Result<serde_json::Value> {
        Ok(match &self.record {
            Accounts::One(logic) => {
                let mut s = logic.summary(self.clock, self.claims.clone());
                s.conduct.end_reason = end_reason;
                serde_json::to_value(s)?
            }
            Accounts::Fleet(f) => {
                let mut s = f.summary(self.clock, &self.fleet_claims, self.restarts.clone());
                s.conduct.end_reason = end_reason;
                serde_json::to_value(s)?
            }
        })
    }

    /// Writes the summary once the run is over and every publish is accounted for.
    fn finish_if_complete(&mut self) -> Result<()> {
        let claims_in = match &self.record {
            Accounts::One(_) => self.claims.complete(),
            Accounts::Fleet(_) => self.fleet_claims.complete(),
        };
        // Every measurement the plants say they sent has been drained (a relay may deliver the
        // plants' final status before their last measurements).
        let pending_of = |robot: u32| self.pending.iter().filter(|(r, _)| *r == robot).count() as u64;
        let uplink_in = match &self.record {
            Accounts::One(l) => self.claims.uplink == Some(l.link_counts().0.publishes + pending_of(0)),
            Accounts::Fleet(f) => f.robots.iter().enumerate().all(|(i, l)| {
                self.fleet_claims.uplink.get(i).copied().flatten()
                    == Some(l.link_counts().0.publishes + pending_of(i as u32))
            }),
        };
        if claims_in && uplink_in && !self.commands.is_empty() {
            // Every process is done and every measurement is in: no measurement can follow a
            // waiting command.
            self.settle_commands(true);
        }
        // The run is over once every last interval is in and every other process has said how
        // much it sent (its Done status); then every publish they claim must have been seen.
        let (complete, all_seen) = self.completeness();
        if complete {
            let grace_over = self.grace_until.is_some_and(|d| Instant::now() >= d);
            if all_seen || grace_over {
                // After the grace, a command still waiting is recorded without its measurement.
                self.settle_commands(true);
                let json = self.summary(None)?;
                // Written by the trace thread, and on disk with everything before it before the
                // launcher hears Done (and soon stops us).
                let trace = self.trace.as_mut().expect("the trace is open until stop");
                trace.write(std::mem::take(&mut self.items))?;
                trace.finish_run(self.horizon, json, self.out.join("summary.json"))?;
                self.finished = true;
                self.grace_until = None;
            } else if self.grace_until.is_none() {
                self.grace_until = Some(Instant::now() + ACCOUNTING_GRACE);
            }
        }
        Ok(())
    }
}

/// Queues a message for the trace, if it can be written (a non-finite value cannot; the
/// message was refused and counted anyway).
fn record(items: &mut Vec<(u32, Nanos, Record)>, robot: u32, t: Nanos, r: Record) {
    if r.validate().is_ok() {
        items.push((robot, t, r));
    }
}

impl Task for MonitorTask {
    fn process(&mut self, _now: Nanos, input: Input<'_>, out: &mut Outbox<'_>) -> Result<(), TaskError> {
        if self.finished && !matches!(input, Input::Idle) {
            return Ok(());
        }
        match input {
            Input::Start => self.started = true,
            Input::Message { robot, msg } => self.on_message(robot, msg),
            Input::Rejoined(r) => {
                let name = self
                    .names
                    .get(&(r.service.code(), r.instance))
                    .cloned()
                    .unwrap_or_else(|| r.service.name().to_string());
                // At the sample instant of the latest measurement seen (robot 0's).
                if let Some(l) = self.logic(0) {
                    l.on_restart(&name, r.signal, r.exit_code);
                    self.restarts = l.restarts().to_vec();
                }
            }
            Input::Drained => self.drained(out)?,
            // A quiet run still gets its trace onto disk chunk by chunk (what was written
            // survives a kill of the monitor).
            Input::Idle if self.last_flush.elapsed() >= FLUSH_PERIOD => {
                if let Some(t) = self.trace.as_mut() {
                    t.flush()?;
                }
                self.last_flush = Instant::now();
            }
            _ => {}
        }
        Ok(())
    }

    fn refused(&mut self, robot: u32, msg: Msg<'_>, _refusal: &ipc_types::Refusal) {
        // The monitor's own checks refuse it again and count it; a measurement or command
        // still occupied the channel and is accounted as an access.
        if !self.finished {
            self.on_message(robot, msg);
        }
    }

    fn watchdog(&self) -> Option<Duration> {
        Some(LOST_WAKEUP_WATCHDOG)
    }

    fn is_done(&self) -> bool {
        self.finished
    }

    fn background(&self) -> bool {
        match &self.record {
            Accounts::One(l) => !l.run_complete(),
            Accounts::Fleet(f) => !f.run_complete(),
        }
    }

    fn stop(&mut self) -> Result<()> {
        // Stopped before the run's end (a host lost, a service dead, interrupted): the summary
        // of what was recorded, saying so; the launcher adds why.
        if self.started && !self.finished {
            self.settle_commands(true);
            self.account_pending(None);
            let reason = format!(
                "stopped before the run's end: recorded up to run time {:.3} s of {:.3} s",
                stc_core::time::to_seconds(self.recorded_to),
                self.horizon_s
            );
            let json = self.summary(Some(reason))?;
            if let Some(trace) = self.trace.as_mut() {
                trace.write(std::mem::take(&mut self.items))?;
                trace.finish_run(self.recorded_to, json, self.out.join("summary.json"))?;
            }
            self.finished = true;
        }
        // Finalise the trace in every case (also when stopped early): what was recorded stays.
        if let Some(t) = self.trace.take() {
            t.finish()?;
        }
        Ok(())
    }
}
