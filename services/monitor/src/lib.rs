//! # stc-monitor — the channel-load monitor
//!
//! Subscribes to the uplink (measurements) and downlink (commands) and accounts for every
//! publish on the wireless link as one channel access: counts, bytes, accesses per second and
//! channel utilisation under an IEEE 802.11g airtime model ([`airtime`]). It checks sequence
//! numbers for gaps and, at the end, compares its counts with each publisher's own: a run with
//! any unaccounted publish fails. It also rebuilds the run's report from the controller's
//! outputs, the scheduler's predictions and the plant's ground truth with the core's
//! [`RunRecorder`], and writes the MCAP trace ([`service`]).

pub mod airtime;
pub mod records;
pub mod replay;
pub mod service;

use airtime::Airtime80211g;
use ipc_types::messages::{
    Command, ControlOutput, GroundTruthHeader, Measurement, PoseSampleWire, PredictionMsg,
};
use serde::{Deserialize, Serialize};
use stc_core::plant::PoseSample;
use stc_core::{Nanos, Plan, Pose, RunRecorder, RunReport, TriggerReason, UpdateRecord};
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
    /// Accounts for one publish with sequence number `seq` carrying `bytes`.
    pub fn observe(&mut self, seq: u64, bytes: usize, airtime: &Airtime80211g) {
        self.publishes += 1;
        self.bytes += bytes as u64;
        self.airtime_s += airtime.access_seconds(bytes);
        if seq > self.last_seq + 1 {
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PublisherCounts {
    /// Measurements the plant published (uplink).
    pub uplink: Option<u64>,
    /// Commands the scheduler published (downlink).
    pub downlink: Option<u64>,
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
}

/// How late measurements were taken against the instants their commands scheduled
/// (wall-clock runs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatenessStats {
    /// Updates measured.
    pub updates: u64,
    /// Median lateness (s).
    pub p50_s: f64,
    /// 99th percentile (s).
    pub p99_s: f64,
    /// Maximum (s).
    pub max_s: f64,
}

impl LatenessStats {
    /// The statistics of lateness values in nanoseconds (nearest-rank percentiles).
    pub fn of(mut values: Vec<Nanos>) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        values.sort_unstable();
        let rank = |q: f64| values[((q * values.len() as f64).ceil() as usize).clamp(1, values.len()) - 1];
        let s = stc_core::time::to_seconds;
        Some(Self {
            updates: values.len() as u64,
            p50_s: s(rank(0.50)),
            p99_s: s(rank(0.99)),
            max_s: s(*values.last().expect("non-empty")),
        })
    }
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
    pub lateness: Option<LatenessStats>,
}

/// The monitor's state during a run.
#[derive(Debug)]
pub struct MonitorLogic {
    recorder: RunRecorder,
    horizon: Nanos,
    airtime: Airtime80211g,
    plan: Option<Plan>,
    controls: BTreeMap<u64, ControlOutput>,
    predictions: BTreeMap<u64, PredictionMsg>,
    ground_truth: BTreeMap<u64, Vec<PoseSample>>,
    next_update: u64,
    next_interval: u64,
    uplink: LinkCounter,
    downlink: LinkCounter,
    final_interval_seen: bool,
    rejected: u64,
    poses: Vec<(Nanos, Pose, Pose)>,
    sample_times: BTreeMap<u64, Nanos>,
    scheduled: BTreeMap<u64, Nanos>,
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
            next_update: 0,
            next_interval: 0,
            uplink: LinkCounter::default(),
            downlink: LinkCounter::default(),
            final_interval_seen: false,
            rejected: 0,
            poses: Vec::new(),
            sample_times: BTreeMap::new(),
            scheduled: BTreeMap::new(),
        }
    }

    /// The plan the metrics are measured against.
    pub fn on_plan(&mut self, plan: Plan) {
        self.plan = Some(plan);
        self.flush();
    }

    /// An uplink publish.
    pub fn on_measurement(&mut self, m: &Measurement) {
        self.uplink
            .observe(m.header.seq, std::mem::size_of::<Measurement>(), &self.airtime);
        self.sample_times.insert(m.update_index, m.sample_time_ns);
    }

    /// A downlink publish.
    pub fn on_command(&mut self, c: &Command) {
        self.downlink
            .observe(c.header.seq, std::mem::size_of::<Command>(), &self.airtime);
        self.scheduled.insert(c.update_index + 1, c.t_next_ns);
    }

    /// A controller output.
    pub fn on_control(&mut self, o: &ControlOutput) {
        if o.phase().is_none() {
            self.rejected += 1;
            return;
        }
        self.controls.insert(o.update_index, *o);
        self.flush();
    }

    /// A scheduler prediction.
    pub fn on_prediction(&mut self, p: &PredictionMsg) {
        if TriggerReason::from_code(p.reason).is_none() {
            self.rejected += 1;
            return;
        }
        self.predictions.insert(p.update_index, *p);
        self.flush();
    }

    /// Ground truth of one interval.
    pub fn on_ground_truth(&mut self, h: &GroundTruthHeader, samples: &[PoseSampleWire]) {
        self.ground_truth
            .insert(h.update_index, samples.iter().map(PoseSample::from).collect());
        self.final_interval_seen |= h.final_interval();
        self.flush();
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

    /// Uplink and downlink publishes seen so far.
    pub fn link_counts(&self) -> (LinkCounter, LinkCounter) {
        (self.uplink, self.downlink)
    }

    /// Messages refused as invalid.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Records updates and ground truth in update order as soon as their parts are known.
    fn flush(&mut self) {
        while let (Some(o), Some(p)) = (
            self.controls.get(&self.next_update),
            self.predictions.get(&self.next_update),
        ) {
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
        while self.next_interval < self.next_update {
            let Some(samples) = self.ground_truth.get(&self.next_interval) else {
                break;
            };
            let Some(ctx) = self.controls.get(&self.next_interval).and_then(|o| o.context()) else {
                break;
            };
            self.recorder.record_ground_truth(plan, ctx, samples);
            self.poses.extend(
                samples
                    .iter()
                    .map(|s| (s.t, s.pose, ctx.reference(plan, s.t).pose)),
            );
            self.ground_truth.remove(&self.next_interval);
            self.controls.remove(&self.next_interval);
            self.next_interval += 1;
        }
    }

    /// Lateness of every measurement against the instant its command scheduled.
    pub fn lateness(&self) -> Option<LatenessStats> {
        let late = self
            .sample_times
            .iter()
            .filter_map(|(k, t)| self.scheduled.get(k).map(|s| t - s))
            .collect::<Vec<_>>();
        LatenessStats::of(late)
    }

    /// The summary, given what the publishers say they published.
    pub fn summary(&self, clock: &str, publishers: PublisherCounts) -> SystemSummary {
        // Publishes never seen: what the publisher claims beyond the distinct ones seen, and at
        // least every sequence number skipped.
        let missing = |l: &LinkCounter, claimed: Option<u64>| {
            let distinct = l.publishes - l.out_of_order;
            claimed
                .map(|c| c.saturating_sub(distinct))
                .unwrap_or(0)
                .max(l.gaps)
        };
        let unaccounted =
            missing(&self.uplink, publishers.uplink) + missing(&self.downlink, publishers.downlink);
        let horizon_s = stc_core::time::to_seconds(self.horizon);
        let accesses = self.uplink.publishes + self.downlink.publishes;
        SystemSummary {
            report: self.recorder.finish(),
            clock: clock.to_string(),
            channel: ChannelAccounting {
                uplink_publishes: self.uplink.publishes,
                downlink_publishes: self.downlink.publishes,
                wireless_accesses: accesses,
                wireless_bytes: self.uplink.bytes + self.downlink.bytes,
                accesses_per_s: accesses as f64 / horizon_s,
                channel_utilisation: (self.uplink.airtime_s + self.downlink.airtime_s) / horizon_s,
                unaccounted_publishes: unaccounted,
                uplink_published_by_plant: publishers.uplink,
                downlink_published_by_scheduler: publishers.downlink,
            },
            lateness: (clock == "wall").then(|| self.lateness()).flatten(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lateness_percentiles() {
        let l = LatenessStats::of((1..=100).map(|v| v * 1_000).collect()).unwrap();
        assert_eq!(
            (l.updates, l.p50_s, l.p99_s, l.max_s),
            (100, 50e-6, 99e-6, 100e-6)
        );
        assert_eq!(LatenessStats::of(vec![]), None);
    }

    #[test]
    fn sequence_gaps_are_unaccounted_publishes() {
        let air = Airtime80211g::default();
        let mut l = LinkCounter::default();
        for seq in [1, 2, 4, 5, 5] {
            l.observe(seq, 56, &air);
        }
        assert_eq!((l.publishes, l.gaps, l.out_of_order), (5, 1, 1));
        let mut m = MonitorLogic::new("s", "t", 1_000_000_000);
        for seq in [1, 3] {
            m.on_measurement(&Measurement {
                header: ipc_types::messages::Header { t_ns: 0, seq },
                ..Default::default()
            });
        }
        let s = m.summary(
            "sim",
            PublisherCounts {
                uplink: Some(4),
                downlink: Some(0),
            },
        );
        // Seq 2 skipped (a gap), seq 4 never arrived (the plant says it sent 4).
        assert_eq!(s.channel.unaccounted_publishes, 2);
        assert_eq!(s.channel.uplink_publishes, 2);
        let clean = m.summary(
            "sim",
            PublisherCounts {
                uplink: Some(2),
                downlink: Some(0),
            },
        );
        assert_eq!(clean.channel.unaccounted_publishes, 1);
    }
}
