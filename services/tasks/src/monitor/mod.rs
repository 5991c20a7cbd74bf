//! The channel-load monitor.
//!
//! It accounts for every publish on the wireless link (uplink measurements, downlink
//! commands) as one channel access: counts, bytes, accesses per second and channel utilisation
//! under an IEEE 802.11g airtime model ([`airtime`]). It checks sequence numbers for gaps and,
//! at the end, compares its counts with each publisher's own: a run with any unaccounted
//! publish fails. It also rebuilds the run's report from the controller's outputs, the
//! scheduler's predictions and the plant's ground truth with the core's [`RunRecorder`] —
//! receiving each message through its contract like any other receiver — and writes the MCAP
//! trace ([`task`]). [`replay`] recomputes the summary from a trace with the same logic.
//!
//! Why this file is long: the monitor's accounting (links, gaps, claims, lateness) and the
//! summary it makes are one state machine.

/// The airtime model lives in the core (one model for the monitor and the DCF emulator).
pub use stc_core::medium::airtime;
pub mod fleet;
pub mod replay;
mod summary_file;
pub mod task;
mod trace_thread;
pub mod view;

pub use summary_file::{complete_summary, summary_text};

use airtime::Airtime80211g;
use ipc_types::contract::{
    check_instants, check_no_link, Contract, LinkEvent, LinkReceiver, Refusal, SliceContract,
};
use ipc_types::messages::{
    Command, ControlOutput, GroundTruthHeader, Measurement, PoseSampleWire, PredictionMsg,
};
use serde::{Deserialize, Serialize};
use stc_core::channel::ChannelConfig;
use stc_core::plant::PoseSample;
use stc_core::report::ChannelStats;
use stc_core::{
    Nanos, PhaseContext, Plan, Pose, RunRecorder, RunReport, RunSpec, TriggerReason, UpdateRecord,
};
use std::collections::BTreeMap;

/// Accesses seen on one direction of the wireless link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkCounter {
    /// Publishes seen.
    pub publishes: u64,
    /// Payload bytes seen.
    pub bytes: u64,
    /// Airtime used (s).
    pub airtime_s: f64,
    /// Sequence numbers skipped (each a publish never seen).
    pub gaps: u64,
    /// Sequence numbers seen twice or going backwards.
    pub out_of_order: u64,
    last_seq: u64,
}

impl LinkCounter {
    /// Publishes never seen, given how many the publisher says it made (`None`: it has not
    /// said): what it claims beyond the distinct ones seen, and at least every sequence number
    /// skipped.
    pub fn unaccounted(&self, claimed: Option<u64>) -> u64 {
        let distinct = self.publishes - self.out_of_order;
        claimed
            .map(|c| c.saturating_sub(distinct))
            .unwrap_or(0)
            .max(self.gaps)
    }

    /// Accounts for one publish with sequence number `seq` carrying `bytes`.
    pub fn observe(&mut self, seq: u64, bytes: usize, airtime: &Airtime80211g) {
        self.publishes += 1;
        self.bytes += bytes as u64;
        self.airtime_s += airtime.access_seconds(bytes);
        // `seq > last + 1`, written so that `last_seq = u64::MAX` cannot overflow.
        if seq > self.last_seq && seq - self.last_seq > 1 {
            self.gaps += seq - self.last_seq - 1;
        }
        if seq <= self.last_seq {
            self.out_of_order += 1;
        } else {
            self.last_seq = seq;
        }
    }
}

/// What each publisher says it published (from its final status).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PublisherCounts {
    /// Messages each process of the run says it rejected as corrupt or impossible, by
    /// process name (`None` until it reported; the monitor's own entry is its own count).
    pub rejected: BTreeMap<String, Option<u64>>,
    /// Measurements the plant published (uplink).
    pub uplink: Option<u64>,
    /// Commands the scheduler published (downlink).
    pub downlink: Option<u64>,
    /// Times the plant stopped the robot for hearing nothing within its safety timeout.
    pub safety_stops: Option<u64>,
}

impl PublisherCounts {
    /// True once every claim is in.
    pub fn complete(&self) -> bool {
        self.uplink.is_some() && self.downlink.is_some() && every_process_reported(&self.rejected)
    }
}

/// True once every process but the monitor (which counts its own) has claimed its rejections.
pub(crate) fn every_process_reported(rejected: &BTreeMap<String, Option<u64>>) -> bool {
    rejected.iter().all(|(name, n)| name == "monitor" || n.is_some())
}

/// The channel accounting of a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChannelAccounting {
    /// Measurements seen (uplink publishes).
    pub uplink_publishes: u64,
    /// Commands seen (downlink publishes).
    pub downlink_publishes: u64,
    /// Uplink plus downlink: one access per publish.
    pub wireless_accesses: u64,
    /// Payload bytes over the link.
    pub wireless_bytes: u64,
    /// Accesses per second of run time.
    pub accesses_per_s: f64,
    /// Fraction of the channel's time used by these accesses (802.11g airtime model).
    pub channel_utilisation: f64,
    /// Publishes not seen by the monitor (sequence gaps, and publishers' counts above what
    /// was seen); a run with any fails.
    pub unaccounted_publishes: u64,
    /// Plant's own count of measurements published, if reported.
    pub uplink_published_by_plant: Option<u64>,
    /// Scheduler's own count of commands published, if reported.
    pub downlink_published_by_scheduler: Option<u64>,
    /// Times the plant stopped the robot for hearing nothing from the remote centre within
    /// its safety timeout (wall clock; as the plant reported it).
    pub safety_stops: u64,
}

/// The statistics of a duration measured once per update: how late measurements were taken
/// against the instants their commands scheduled (wall-clock runs), the link's delays across
/// hosts ([`crate::bridge::LinkSummary`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Updates measured.
    pub updates: u64,
    /// Median (s).
    pub p50_s: f64,
    /// 99th percentile (s).
    pub p99_s: f64,
    /// Maximum (s).
    pub max_s: f64,
}

impl UpdateStats {
    /// The statistics of values in nanoseconds (nearest-rank percentiles).
    pub fn of(mut values: Vec<Nanos>) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let s = stc_core::time::to_seconds;
        let mut rank = |num| stc_core::metrics::nearest_rank(&mut values, num, 100).map(s);
        Some(Self {
            p50_s: rank(50)?,
            p99_s: rank(99)?,
            max_s: rank(100)?,
            updates: values.len() as u64,
        })
    }
}

/// A service that died mid-run and was restarted (`stc run --restart on-failure`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RestartRecord {
    /// The service.
    pub service: String,
    /// Simulated (run) time when the monitor learnt of the restart: the sample instant of the
    /// latest measurement it had seen (s).
    pub t_sim_s: f64,
    /// The signal that killed the previous process, if it was killed.
    pub signal: Option<i32>,
    /// The previous process's exit code, if it exited.
    pub exit_code: Option<i32>,
}

/// The summary of a system run: the report of `stc simulate` plus the channel accounting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SystemSummary {
    /// The run report, as the in-process simulator produces it.
    #[serde(flatten)]
    pub report: RunReport,
    /// `sim` or `wall`.
    pub clock: String,
    /// The channel accounting.
    #[serde(flatten)]
    pub channel: ChannelAccounting,
    /// Lateness of each update against its scheduled instant (wall clock only).
    pub lateness: Option<UpdateStats>,
    /// How the run went: rejections, restarts, the link, an early end.
    #[serde(flatten)]
    pub conduct: RunConduct,
}

/// What every `stc run` summary says of how the run went, one robot or a fleet (the last
/// fields of both summaries).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunConduct {
    /// Messages each process rejected as corrupt or impossible (non-finite, out of order,
    /// impossible instants, unknown codes), by process name; 0 in a normal run.
    #[serde(default)]
    pub rejected: BTreeMap<String, u64>,
    /// Processes that died mid-run and were restarted, in order.
    #[serde(default)]
    pub restarts: Vec<RestartRecord>,
    /// A run split over hosts: what the centre's bridge measured of the link, every robot's
    /// updates together (absent on one host).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<crate::bridge::LinkSummary>,
    /// A run stopped before its end: why, and up to when it was recorded (the summary is of
    /// what was recorded). Absent for a whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_reason: Option<String>,
}

impl RunConduct {
    /// The conduct of a whole run: each process's rejections as its final status claimed them
    /// (0 for a claim that never came), except the monitor's, which is `monitor_rejected`.
    pub fn of_whole_run(
        claimed: &BTreeMap<String, Option<u64>>,
        monitor_rejected: u64,
        restarts: Vec<RestartRecord>,
    ) -> Self {
        let rejected = claimed
            .iter()
            .map(|(name, n)| {
                let n = if name == "monitor" {
                    monitor_rejected
                } else {
                    n.unwrap_or(0)
                };
                (name.clone(), n)
            })
            .collect();
        Self {
            rejected,
            restarts,
            link: None,
            end_reason: None,
        }
    }
}

/// What the monitor checks and counts of an emulated channel.
#[derive(Debug, Clone)]
struct ChannelMonitor {
    uplink: LinkReceiver,
    downlink: LinkReceiver,
    stats: ChannelStats,
}

/// The monitor's state during a run.
///
/// Every message is validated before it is recorded. A refused message is counted in
/// [`rejected`](Self::rejected) and changes nothing else — with one exception by design: a
/// measurement or command with invalid content still occupied the wireless channel, so it is
/// still accounted as a channel access (publishes, bytes, airtime, sequence numbers); only its
/// content (sample instant, scheduled instant) is ignored.
#[derive(Debug, Clone)]
pub struct MonitorLogic {
    recorder: RunRecorder,
    horizon: Nanos,
    airtime: Airtime80211g,
    plan: Option<Plan>,
    controls: BTreeMap<u64, ControlOutput>,
    predictions: BTreeMap<u64, PredictionMsg>,
    /// Per interval: the updates made before it and its samples.
    ground_truth: BTreeMap<u64, (u64, Vec<PoseSample>)>,
    /// The phase context of the ground truth before the first update.
    initial_context: PhaseContext,
    channel: Option<ChannelMonitor>,
    /// The robot is on the shared medium: a lost exchange makes it resend, repeating an
    /// update index or sampling before the instant last commanded.
    medium: bool,
    /// `updates_before` of the last interval accepted.
    last_updates_before: u64,
    next_update: u64,
    next_interval: u64,
    uplink: LinkCounter,
    downlink: LinkCounter,
    final_interval_seen: bool,
    rejected: u64,
    poses: Vec<(Nanos, Pose, Pose)>,
    sample_times: BTreeMap<u64, Nanos>,
    scheduled: BTreeMap<u64, Nanos>,
    /// Per topic: the next update index expected and the latest instant seen (the last
    /// sample instant, the last `t_next`, the last interval end).
    measurements_seen: Expect,
    commands_seen: Expect,
    controls_seen: Expect,
    predictions_seen: Expect,
    intervals_seen: Expect,
    /// The last control output and prediction accepted (sequence number cleared): the same
    /// message again is a repeat after a restart, not an error.
    last_control: Option<ControlOutput>,
    last_prediction: Option<PredictionMsg>,
    repeats: u64,
    restarts: Vec<RestartRecord>,
}

/// What the next message of one topic must carry.
#[derive(Clone, Copy, Debug, Default)]
struct Expect {
    /// The next update index.
    index: u64,
    /// The earliest valid instant of the next message.
    earliest: Nanos,
}

impl MonitorLogic {
    /// A monitor for a run of `scenario` under `trigger` lasting `horizon`.
    pub fn new(scenario: &str, trigger: &str, horizon: Nanos) -> Self {
        Self {
            recorder: RunRecorder::new(scenario, trigger, horizon),
            horizon,
            airtime: Airtime80211g::default(),
            plan: None,
            controls: BTreeMap::new(),
            predictions: BTreeMap::new(),
            ground_truth: BTreeMap::new(),
            initial_context: PhaseContext {
                phase: stc_core::Phase::Approaching,
                reference_epoch: 0,
            },
            channel: None,
            medium: false,
            last_updates_before: 0,
            next_update: 0,
            next_interval: 0,
            uplink: LinkCounter::default(),
            downlink: LinkCounter::default(),
            final_interval_seen: false,
            rejected: 0,
            poses: Vec::new(),
            sample_times: BTreeMap::new(),
            scheduled: BTreeMap::new(),
            measurements_seen: Expect::default(),
            commands_seen: Expect::default(),
            controls_seen: Expect::default(),
            predictions_seen: Expect::default(),
            intervals_seen: Expect::default(),
            last_control: None,
            last_prediction: None,
            repeats: 0,
            restarts: Vec::new(),
        }
    }

    /// A service was restarted (a `Rejoined` from the launcher): recorded in the summary at
    /// the sample instant of the latest measurement seen.
    pub fn on_restart(&mut self, service: &str, signal: Option<i32>, exit_code: Option<i32>) {
        self.restarts.push(RestartRecord {
            service: service.to_string(),
            t_sim_s: stc_core::time::to_seconds(self.measurements_seen.earliest),
            signal,
            exit_code,
        });
    }

    /// The restarts recorded so far.
    pub fn restarts(&self) -> &[RestartRecord] {
        &self.restarts
    }

    /// A restart as recorded by a run (`stc report` takes them from the stored summary).
    pub fn record_restart(&mut self, r: RestartRecord) {
        self.restarts.push(r);
    }

    /// Control outputs and predictions received again, identical to the last one accepted
    /// (after a restart, a peer asked again for the update in flight); not recorded twice,
    /// not rejected.
    pub fn repeats(&self) -> u64 {
        self.repeats
    }

    /// True (and counted) if `msg` is the last accepted one again, sequence number aside.
    fn is_repeat<T: ipc_types::messages::FixedMessage + PartialEq>(
        &mut self,
        last: Option<T>,
        msg: &T,
    ) -> bool {
        let mut m = *msg;
        m.header_mut().seq = 0;
        let repeat = last == Some(m);
        self.repeats += repeat as u64;
        repeat
    }

    /// A monitor for a compiled scenario: its name, rule and horizon, the supervisor's
    /// initial phase context, and its emulated channel if any.
    pub fn for_spec(spec: &RunSpec) -> Self {
        let mut m = Self::new(&spec.name, &spec.trigger.rule.label(), spec.trigger.horizon);
        m.initial_context = stc_core::Supervisor::new(spec.controller).context();
        if let Some(cfg) = spec.channel {
            m = m.with_channel(cfg);
        }
        m
    }

    /// Checks the messages of a robot on the shared medium: a lost exchange makes the robot
    /// resend, repeating an update index or sampling before the instant last commanded.
    pub fn on_medium(mut self) -> Self {
        self.medium = true;
        self
    }

    /// Checks and counts the transmissions of the emulated channel `cfg`; the report then
    /// carries the channel statistics.
    pub fn with_channel(mut self, cfg: ChannelConfig) -> Self {
        self.channel = Some(ChannelMonitor {
            uplink: LinkReceiver::new(cfg.uplink.max_delay()),
            downlink: LinkReceiver::new(cfg.downlink.max_delay()),
            stats: ChannelStats::default(),
        });
        self
    }

    /// The channel statistics so far (emulated-channel runs).
    pub fn channel_stats(&self) -> Option<ChannelStats> {
        self.channel.as_ref().map(|c| c.stats)
    }

    /// Checks a transmission's channel information: the event on an emulated channel, `None`
    /// without one (where any channel information is refused).
    fn check_link(
        &self,
        message: &'static str,
        link: &ipc_types::messages::LinkInfo,
        uplink: bool,
    ) -> Result<Option<LinkEvent>, Refusal> {
        match &self.channel {
            Some(c) => {
                let r = if uplink { &c.uplink } else { &c.downlink };
                r.check(link)
                    .map(Some)
                    .map_err(|error| Refusal::Link { message, error })
            }
            None => check_no_link(message, link).map(|()| None),
        }
    }

    fn count(&mut self, r: Result<(), Refusal>) -> Result<(), Refusal> {
        if r.is_err() {
            self.rejected += 1;
        }
        r
    }

    fn expect_index(message: &'static str, e: Expect, got: u64) -> Result<(), Refusal> {
        ipc_types::contract::Sequence::starting_at(e.index).check(message, got)
    }

    /// Checks `earliest ≤ t_k < t_next ≤ horizon` (`t_next` only if given; `t_k ≤ horizon`
    /// when it is not).
    fn check_times(
        &self,
        message: &'static str,
        index: u64,
        earliest: Nanos,
        t_k: Nanos,
        t_next: Option<Nanos>,
    ) -> Result<(), Refusal> {
        check_instants(message, index, earliest, t_k, t_next, self.horizon)
    }

    /// The plan the metrics are measured against.
    pub fn on_plan(&mut self, plan: Plan) {
        self.plan = Some(plan);
        self.flush();
    }

    /// An uplink publish: always a channel access; its sample instant is recorded (for the
    /// lateness statistics) only if the measurement is valid ([`try_on_measurement`]).
    ///
    /// [`try_on_measurement`]: Self::try_on_measurement
    pub fn on_measurement(&mut self, m: &Measurement) {
        let _ = self.try_on_measurement(m);
    }

    /// [`on_measurement`](Self::on_measurement), saying why the content was refused: a
    /// non-finite pose, an update index other than the next one, or a sample instant before
    /// the previous one (before 0 at first) or after the horizon.
    pub fn try_on_measurement(&mut self, m: &Measurement) -> Result<(), Refusal> {
        self.uplink
            .observe(m.header.seq, std::mem::size_of::<Measurement>(), &self.airtime);
        if let Some(c) = &mut self.channel {
            c.stats.uplink_transmissions += 1;
        }
        let r = self.check_link("measurement", &m.link, true);
        let event = match r {
            Ok(e) => e,
            Err(e) => return self.count(Err(e)),
        };
        if event == Some(LinkEvent::Duplicate) {
            let c = self.channel.as_mut().expect("a channel run");
            c.uplink.commit(&m.link, LinkEvent::Duplicate);
            c.stats.duplicates += 1;
            return Ok(());
        }
        let r = self.check_measurement(m);
        self.count(r)?;
        if let (Some(c), Some(e)) = (&mut self.channel, event) {
            c.uplink.commit(&m.link, e);
            c.stats.uplink_lost += (e == LinkEvent::Lost) as u64;
            c.stats.retransmissions += (m.link.attempt > 0) as u64;
        }
        self.measurements_seen = Expect {
            index: m.update_index + 1,
            earliest: m.sample_time_ns,
        };
        if m.link.delivered == 0 && self.channel.is_some() {
            // A lost measurement has no sample instant at the centre (lateness).
            return Ok(());
        }
        self.sample_times.insert(m.update_index, m.sample_time_ns);
        Ok(())
    }

    fn check_measurement(&self, m: &Measurement) -> Result<(), Refusal> {
        m.check()?;
        let e = self.measurements_seen;
        if self.channel.is_some() {
            // Over an emulated channel a resend repeats the update index of a lost
            // measurement, or takes the next one after a lost command.
            let first = m.update_index == 0 && e.index == 0;
            let repeat = m.link.attempt > 0 && m.update_index + 1 == e.index;
            if !(first || repeat) {
                Self::expect_index("measurement", e, m.update_index)?;
            }
        } else if !(self.medium && m.update_index + 1 == e.index) {
            // (On the shared medium a resend repeats the index of a lost measurement.)
            Self::expect_index("measurement", e, m.update_index)?;
        }
        // Strictly after the previous sample: two updates (or transmissions) never share an
        // instant.
        let first = match &self.channel {
            Some(c) => c.uplink.last().is_none(),
            None => m.update_index == 0,
        };
        let earliest = if first { 0 } else { e.earliest.saturating_add(1) };
        self.check_times("measurement", m.update_index, earliest, m.sample_time_ns, None)
    }

    /// A downlink publish: always a channel access; its scheduled instant is recorded only
    /// if the command is valid ([`try_on_command`]).
    ///
    /// [`try_on_command`]: Self::try_on_command
    pub fn on_command(&mut self, c: &Command) {
        let _ = self.try_on_command(c);
    }

    /// [`on_command`](Self::on_command), saying why the content was refused: a non-finite
    /// velocity, an update index other than the next one, or instants not satisfying
    /// `previous t_next ≤ t_k < t_next ≤ horizon`.
    pub fn try_on_command(&mut self, c: &Command) -> Result<(), Refusal> {
        self.downlink
            .observe(c.header.seq, std::mem::size_of::<Command>(), &self.airtime);
        if let Some(ch) = &mut self.channel {
            ch.stats.downlink_transmissions += 1;
        }
        let r = self.check_link("command", &c.link, false);
        let event = match r {
            Ok(e) => e,
            Err(e) => return self.count(Err(e)),
        };
        if event == Some(LinkEvent::Duplicate) {
            let ch = self.channel.as_mut().expect("a channel run");
            ch.downlink.commit(&c.link, LinkEvent::Duplicate);
            ch.stats.duplicates += 1;
            return Ok(());
        }
        let r = self.check_command(c);
        self.count(r)?;
        if let (Some(ch), Some(e)) = (&mut self.channel, event) {
            ch.downlink.commit(&c.link, e);
            ch.stats.downlink_lost += (e == LinkEvent::Lost) as u64;
        }
        self.commands_seen = Expect {
            index: c.update_index + 1,
            earliest: self.next_earliest(c.t_k_ns, c.t_next_ns),
        };
        if event != Some(LinkEvent::Lost) {
            self.scheduled.insert(c.update_index + 1, c.t_next_ns);
        }
        Ok(())
    }

    fn check_command(&self, c: &Command) -> Result<(), Refusal> {
        c.check()?;
        let e = self.commands_seen;
        Self::expect_index("command", e, c.update_index)?;
        self.check_times("command", c.update_index, e.earliest, c.t_k_ns, Some(c.t_next_ns))
    }

    /// The earliest `t_k` of the next update after one at `t_k` predicting `t_next`: the
    /// predicted instant; over an emulated channel, where a loss makes the robot resend after
    /// its timeout, possibly before it, only strictly later than `t_k`.
    fn next_earliest(&self, t_k: Nanos, t_next: Nanos) -> Nanos {
        if self.channel.is_some() || self.medium {
            t_k.saturating_add(1)
        } else {
            t_next
        }
    }

    /// A controller output; recorded only if valid ([`try_on_control`]).
    ///
    /// [`try_on_control`]: Self::try_on_control
    pub fn on_control(&mut self, o: &ControlOutput) {
        let _ = self.try_on_control(o);
    }

    /// [`on_control`](Self::on_control), saying why it was refused: a non-finite value
    /// (`V` included), an unknown phase code, flags other than 0/1, a reference epoch that
    /// does not match the switch or lies after the horizon, or an update index other than
    /// the next one (a duplicate, or one already recorded).
    pub fn try_on_control(&mut self, o: &ControlOutput) -> Result<(), Refusal> {
        if self.is_repeat(self.last_control, o) {
            return Ok(());
        }
        let r = self.check_control(o);
        self.count(r)?;
        self.last_control = Some(ControlOutput {
            header: ipc_types::messages::Header::at(o.header.t_ns),
            ..*o
        });
        self.controls_seen.index = o.update_index + 1;
        self.controls.insert(o.update_index, *o);
        self.flush();
        Ok(())
    }

    fn check_control(&self, o: &ControlOutput) -> Result<(), Refusal> {
        let ctx = o.validate()?;
        Self::expect_index("control output", self.controls_seen, o.update_index)?;
        if ctx.reference_epoch > self.horizon {
            return Err(Refusal::BadInstants {
                message: "control output",
                index: o.update_index,
                detail: format!("reference epoch {} ns", ctx.reference_epoch),
            });
        }
        Ok(())
    }

    /// A scheduler prediction; recorded only if valid ([`try_on_prediction`]).
    ///
    /// [`try_on_prediction`]: Self::try_on_prediction
    pub fn on_prediction(&mut self, p: &PredictionMsg) {
        let _ = self.try_on_prediction(p);
    }

    /// [`on_prediction`](Self::on_prediction), saying why it was refused: an unknown reason
    /// code, an update index other than the next one, or instants not satisfying
    /// `previous t_next ≤ t_k < t_next ≤ horizon`.
    pub fn try_on_prediction(&mut self, p: &PredictionMsg) -> Result<(), Refusal> {
        if self.is_repeat(self.last_prediction, p) {
            return Ok(());
        }
        let r = self.check_prediction(p);
        self.count(r)?;
        self.last_prediction = Some(PredictionMsg {
            header: ipc_types::messages::Header::at(p.header.t_ns),
            ..*p
        });
        self.predictions_seen = Expect {
            index: p.update_index + 1,
            earliest: self.next_earliest(p.t_k_ns, p.t_next_ns),
        };
        self.predictions.insert(p.update_index, *p);
        self.flush();
        Ok(())
    }

    fn check_prediction(&self, p: &PredictionMsg) -> Result<(), Refusal> {
        p.check()?;
        let e = self.predictions_seen;
        Self::expect_index("prediction", e, p.update_index)?;
        self.check_times(
            "prediction",
            p.update_index,
            e.earliest,
            p.t_k_ns,
            Some(p.t_next_ns),
        )
    }

    /// Ground truth of one interval; recorded only if valid ([`try_on_ground_truth`]).
    ///
    /// [`try_on_ground_truth`]: Self::try_on_ground_truth
    pub fn on_ground_truth(&mut self, h: &GroundTruthHeader, samples: &[PoseSampleWire]) {
        let _ = self.try_on_ground_truth(h, samples);
    }

    /// [`on_ground_truth`](Self::on_ground_truth), saying why it was refused: a non-finite
    /// sample, an update index other than the next interval's, anything after the final
    /// interval, an `is_final` flag other than 0/1, an interval not within
    /// `[previous end, horizon]` (a final one must end at the horizon), or sample instants
    /// not strictly increasing inside `[start, end)`.
    pub fn try_on_ground_truth(
        &mut self,
        h: &GroundTruthHeader,
        samples: &[PoseSampleWire],
    ) -> Result<(), Refusal> {
        let r = self.check_ground_truth(h, samples);
        self.count(r)?;
        self.intervals_seen = Expect {
            index: h.interval_index + 1,
            earliest: h.interval_end_ns,
        };
        self.last_updates_before = h.updates_before;
        self.ground_truth.insert(
            h.interval_index,
            (h.updates_before, samples.iter().map(PoseSample::from).collect()),
        );
        self.final_interval_seen |= h.final_interval();
        self.flush();
        Ok(())
    }

    fn check_ground_truth(&self, h: &GroundTruthHeader, samples: &[PoseSampleWire]) -> Result<(), Refusal> {
        const MESSAGE: &str = "ground truth";
        SliceContract::check(h, samples)?;
        if self.final_interval_seen {
            return Err(Refusal::AfterFinal(h.interval_index));
        }
        let e = self.intervals_seen;
        Self::expect_index(MESSAGE, e, h.interval_index)?;
        let bad = |detail: String| {
            Err(Refusal::BadInstants {
                message: MESSAGE,
                index: h.interval_index,
                detail,
            })
        };
        // The context an interval is measured in is never an earlier update's than the last
        // interval's.
        if h.updates_before < self.last_updates_before {
            return bad(format!(
                "measured after {} updates, after {} for the previous interval",
                h.updates_before, self.last_updates_before
            ));
        }
        let (start, end) = (h.interval_start_ns, h.interval_end_ns);
        if start < e.earliest || end > self.horizon {
            return bad(format!(
                "interval [{start}, {end}) ns is not within [{}, {}] ns",
                e.earliest, self.horizon
            ));
        }
        if h.final_interval() && end != self.horizon {
            return bad(format!("the final interval ends at {end} ns, not at the horizon"));
        }
        Ok(())
    }

    /// True once the last interval's ground truth has been accounted for.
    pub fn run_complete(&self) -> bool {
        self.final_interval_seen && self.ground_truth.is_empty()
    }

    /// Robot and reference poses of the ground-truth samples recorded since the last call.
    pub fn take_poses(&mut self) -> Vec<(Nanos, Pose, Pose)> {
        std::mem::take(&mut self.poses)
    }

    /// Updates recorded so far.
    pub fn updates_recorded(&self) -> u64 {
        self.next_update
    }

    /// The updates recorded so far, in order (what the summary's updates are made of).
    pub fn recorded_updates(&self) -> &[UpdateRecord] {
        self.recorder.updates()
    }

    /// The RMS distance accumulated so far, over the whole run: the summary's `d_rms_m` is
    /// its RMS at the end.
    pub fn distance(&self) -> stc_core::metrics::DistanceAccumulator {
        self.recorder.distance().total
    }

    /// Accesses per second and channel utilisation of the accesses seen so far, over the
    /// horizon (the summary's figures at the end).
    pub fn channel_load(&self) -> (f64, f64) {
        let horizon_s = stc_core::time::to_seconds(self.horizon);
        let (up, down) = (self.uplink, self.downlink);
        (
            (up.publishes + down.publishes) as f64 / horizon_s,
            (up.airtime_s + down.airtime_s) / horizon_s,
        )
    }

    /// Uplink and downlink publishes seen so far.
    pub fn link_counts(&self) -> (LinkCounter, LinkCounter) {
        (self.uplink, self.downlink)
    }

    /// Messages refused as invalid so far, on every topic: non-finite values, unknown codes,
    /// duplicate or out-of-order update indices, impossible instants. None of them was
    /// recorded (invalid measurements and commands still count as channel accesses). Not
    /// part of [`SystemSummary`]; the services report it alongside.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Records updates and ground truth in update order as soon as their parts are known.
    fn flush(&mut self) {
        while let (Some(o), Some(p)) = (
            self.controls.get(&self.next_update),
            self.predictions.get(&self.next_update),
        ) {
            // Both were validated on arrival.
            let (Some(phase), Some(reason)) = (o.phase(), TriggerReason::from_code(p.reason)) else {
                break;
            };
            self.recorder.record_update(UpdateRecord {
                t: p.t_k_ns,
                phase,
                u: o.velocity(),
                lyapunov: o.lyapunov,
                lyapunov_rate: o.lyapunov_rate,
                next: p.t_next_ns,
                reason,
                switch_time: o.switch_time(),
            });
            self.predictions.remove(&self.next_update);
            self.next_update += 1;
        }
        let Some(plan) = &self.plan else { return };
        // An interval's ground truth is recorded after its update, whose control it keeps
        // until then (messages of different topics may arrive in any order).
        // Each interval is measured in the context of the last update made before it.
        while let Some((before, samples)) = self.ground_truth.get(&self.next_interval) {
            let before = *before;
            if before > self.next_update {
                break;
            }
            let ctx = match before.checked_sub(1) {
                None => self.initial_context,
                Some(k) => match self.controls.get(&k).and_then(|o| o.context()) {
                    Some(ctx) => ctx,
                    None => break,
                },
            };
            self.recorder.record_ground_truth(plan, ctx, samples);
            self.poses.extend(
                samples
                    .iter()
                    .map(|s| (s.t, s.pose, ctx.reference(plan, s.t).pose)),
            );
            self.ground_truth.remove(&self.next_interval);
            // Outputs of updates before this context are needed no more.
            if let Some(k) = before.checked_sub(1) {
                self.controls = self.controls.split_off(&k);
            }
            self.next_interval += 1;
        }
    }

    /// Lateness of every measurement against the instant its command scheduled.
    pub fn lateness(&self) -> Option<UpdateStats> {
        let late = self
            .sample_times
            .iter()
            .filter_map(|(k, t)| self.scheduled.get(k).map(|s| t - s))
            .collect::<Vec<_>>();
        UpdateStats::of(late)
    }

    /// The run's report so far, as the in-process simulator makes it.
    pub fn report(&self) -> RunReport {
        let mut report = self.recorder.finish();
        report.channel = self.channel_stats();
        report
    }

    /// The summary, given what the publishers say they published.
    pub fn summary(&self, clock: &str, publishers: PublisherCounts) -> SystemSummary {
        let unaccounted = self
            .uplink
            .unaccounted(publishers.uplink)
            .saturating_add(self.downlink.unaccounted(publishers.downlink));
        let accesses = self.uplink.publishes + self.downlink.publishes;
        let (accesses_per_s, channel_utilisation) = self.channel_load();
        SystemSummary {
            report: self.report(),
            clock: clock.to_string(),
            channel: ChannelAccounting {
                uplink_publishes: self.uplink.publishes,
                downlink_publishes: self.downlink.publishes,
                wireless_accesses: accesses,
                wireless_bytes: self.uplink.bytes + self.downlink.bytes,
                accesses_per_s,
                channel_utilisation,
                unaccounted_publishes: unaccounted,
                uplink_published_by_plant: publishers.uplink,
                downlink_published_by_scheduler: publishers.downlink,
                safety_stops: publishers.safety_stops.unwrap_or(0),
            },
            lateness: (clock == "wall").then(|| self.lateness()).flatten(),
            conduct: RunConduct::of_whole_run(&publishers.rejected, self.rejected, self.restarts.clone()),
        }
    }
}
