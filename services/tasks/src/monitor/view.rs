//! The monitor's feed of the live viewer (`stc run --live`): view frames on the view topic.
//!
//! Why the monitor feeds the viewer, on a topic of its own, instead of the viewer subscribing
//! to the loop's topics:
//!
//! - Every topic of the loop keeps every message: safe overflow off and a publisher that blocks
//!   while a subscriber's buffer is full. In iceoryx2 safe overflow is a property of the topic
//!   and back-pressure one of the publisher, never of one subscriber, so a viewer subscribed to
//!   the loop's topics and late to drain them would stop the plant, the scheduler or the
//!   controller at its next publish. No buffer is large enough for that not to happen: in sim
//!   mode the loop runs as fast as the machine allows (40 000 updates/s; the ground truth's
//!   buffer holds 8 intervals, the others 256 messages, a few milliseconds), while a viewer at
//!   the lowest priority may wait longer than that for a core on a loaded machine.
//! - The view topic drops the oldest frame a slow subscriber has not taken, and its publisher
//!   never waits (`TopicId::View`'s QoS); the monitor, already off the loop's critical path
//!   (passive, at the lowest priority in sim mode), publishes at most one frame per
//!   [`FRAME_PERIOD`] of wall time (more only when a frame is full), so its added work is a
//!   few pushes per update and a publish per frame.
//! - The monitor already rebuilds, with the core's own `RunRecorder`, everything the viewer
//!   shows: the poses and references, the updates, the accesses and the RMS distance, whose
//!   last value is the summary's `d_rms_m` bit for bit.
//!
//! Counters are cumulative and carried by every frame, so a frame the viewer lost costs only
//! its poses and updates; the robot's last frame, the newest, is never the one dropped.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use ipc_types::messages::{Header, Measurement, ViewHeader, ViewItem, ViewKind};
use stc_core::{Nanos, Pose};

use super::MonitorLogic;

/// Poses sent: one per this much run time at most (50 per second of run time: what a
/// browser's plane and Foxglove's 3D panel need), and the last one of the run.
pub const POSE_STEP: Nanos = 20_000_000;
/// A frame is published at most this often on the wall clock, unless it is full or the last.
pub const FRAME_PERIOD: Duration = Duration::from_millis(20);

/// What the monitor has to send the viewer about one robot.
#[derive(Debug)]
pub struct ViewFeed {
    robot: u32,
    items: Vec<ViewItem>,
    /// Updates already sent.
    sent_updates: usize,
    /// Measured poses by update index, until their update is sent.
    measured: BTreeMap<u64, (f64, f64, f64)>,
    /// Run time of the last pose kept.
    last_pose: Option<Nanos>,
    /// The latest pose seen, kept or not (the run's last one ends the path).
    latest: Option<ViewItem>,
    latest_kept: bool,
    /// Latest run time seen.
    t_ns: Nanos,
    dropped: u64,
    last_frame: Option<Instant>,
    /// Counters of the last frame sent: a frame with nothing new is not sent.
    last_counters: (u64, u64, u64),
    done: bool,
}

impl ViewFeed {
    /// The feed of robot `robot`.
    pub fn new(robot: u32) -> Self {
        Self {
            robot,
            items: Vec::with_capacity(ViewHeader::MAX_ITEMS),
            sent_updates: 0,
            measured: BTreeMap::new(),
            last_pose: None,
            latest: None,
            latest_kept: false,
            t_ns: 0,
            dropped: 0,
            last_frame: None,
            last_counters: (0, 0, 0),
            done: false,
        }
    }

    /// A measurement received: where the robot was for its update (a delivered one; a lost
    /// transmission over an emulated channel is not the update's).
    pub fn on_measurement(&mut self, m: &Measurement) {
        let delivered = !m.link.on_channel() || m.link.delivered == 1;
        if delivered && m.is_finite() {
            self.measured.insert(m.update_index, (m.x, m.y, m.theta));
        }
    }

    /// The ground-truth poses and references recorded since the last call (every sample).
    pub fn on_poses(&mut self, poses: &[(Nanos, Pose, Pose)]) {
        for &(t, robot, reference) in poses {
            let item = ViewItem {
                t_ns: t.max(0),
                x: robot.x,
                y: robot.y,
                theta: robot.theta,
                ref_x: reference.x,
                ref_y: reference.y,
                ref_theta: reference.theta,
                next_t_ns: 0,
                kind: ViewKind::Pose.code(),
            };
            if !item.is_finite() {
                continue;
            }
            self.t_ns = self.t_ns.max(item.t_ns);
            self.latest = Some(item);
            self.latest_kept = self.last_pose.is_none_or(|l| t - l >= POSE_STEP);
            if self.latest_kept {
                self.last_pose = Some(t);
                self.items.push(item);
            }
        }
    }

    /// The updates recorded since the last call, each where the robot was measured.
    fn take_updates(&mut self, logic: &MonitorLogic) {
        let updates = logic.recorded_updates();
        for (k, u) in updates.iter().enumerate().skip(self.sent_updates) {
            let measured = self.measured.get(&(k as u64)).copied();
            let at = measured.or_else(|| self.latest.map(|p| (p.x, p.y, p.theta)));
            let Some((x, y, theta)) = at else {
                self.dropped += 1;
                continue;
            };
            self.t_ns = self.t_ns.max(u.t);
            self.items.push(ViewItem {
                t_ns: u.t.max(0),
                x,
                y,
                theta,
                next_t_ns: u.next.max(0),
                kind: ViewKind::Update.code(),
                ..Default::default()
            });
        }
        self.sent_updates = updates.len();
        self.measured = self.measured.split_off(&(self.sent_updates as u64));
    }

    /// The frames due: full frames at once, the rest at most every [`FRAME_PERIOD`], and
    /// everything once the run's record is complete (`last`; then never again).
    pub fn take_frames(&mut self, logic: &MonitorLogic, last: bool) -> Vec<(ViewHeader, Vec<ViewItem>)> {
        if self.done {
            return Vec::new();
        }
        self.take_updates(logic);
        if last && !self.latest_kept {
            if let Some(p) = self.latest {
                self.items.push(p);
                self.latest_kept = true;
            }
        }
        let (up, down) = logic.link_counts();
        let distance = logic.distance();
        let counters = (
            logic.updates_recorded(),
            up.publishes + down.publishes,
            distance.samples(),
        );
        let due = last
            || self.items.len() >= ViewHeader::MAX_ITEMS
            || self.last_frame.is_none_or(|t| t.elapsed() >= FRAME_PERIOD);
        if !due || (!last && self.items.is_empty() && counters == self.last_counters) {
            return Vec::new();
        }
        let (accesses_per_s, channel_utilisation) = logic.channel_load();
        let header = ViewHeader {
            header: Header::at(self.t_ns),
            updates: counters.0,
            accesses: counters.1,
            d_samples: counters.2,
            d_rms_m: distance.rms().unwrap_or(0.0),
            channel_utilisation,
            accesses_per_s,
            dropped_items: self.dropped,
            ..Default::default()
        };
        if !(header.d_rms_m.is_finite() && accesses_per_s.is_finite() && channel_utilisation.is_finite()) {
            // Nothing non-finite leaves the monitor; the next frame carries the counters.
            return Vec::new();
        }
        let mut frames = Vec::with_capacity(self.items.len() / ViewHeader::MAX_ITEMS + 1);
        loop {
            let n = self.items.len().min(ViewHeader::MAX_ITEMS);
            let items: Vec<ViewItem> = self.items.drain(..n).collect();
            let final_frame = last && self.items.is_empty();
            frames.push((
                ViewHeader {
                    item_count: items.len() as u32,
                    final_frame: final_frame as u8,
                    ..header
                },
                items,
            ));
            if self.items.is_empty() {
                break;
            }
        }
        self.last_frame = Some(Instant::now());
        self.last_counters = counters;
        self.done = last;
        frames
    }

    /// The robot these frames are of.
    pub fn robot(&self) -> u32 {
        self.robot
    }
}
