//! The viewer's thread: takes the sink's events, keeps what late clients need (decimated paths,
//! the updates so far, the latest counters) and logs the messages on the SDK's channels.
//!
//! Why this file is long: the viewer's feed: every Foxglove channel and the page's state, built
//! from one event stream.

use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::messages::{
    Color, Pose, PoseInFrame, PosesInFrame, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp,
    Vector3,
};
use foxglove::{Channel, Context, RawChannel, Schema, SinkId};
use schemars::JsonSchema;
use serde::Serialize;

use crate::messages::{
    json_schema, ChannelLoadMessage, CountersMessage, RobotCountersMessage, RunMessage, TotalCountersMessage,
    TrackMessage, UpdateMessage, ViewerStatsMessage,
};
use crate::{
    ChannelLoad, Event, EventReceiver, Planar, PoseSample, RobotCounters, RunStart, Stats, Update,
    ViewerOptions, MAX_ROBOTS,
};

/// The frame of every pose.
pub(crate) const WORLD_FRAME: &str = "world";

fn seconds(t_ns: i64) -> f64 {
    t_ns as f64 * 1e-9
}

/// Foxglove's timestamp of a run time; negative times are clamped to 0 (Foxglove has none).
pub fn timestamp(t_ns: i64) -> Timestamp {
    let t = t_ns.max(0);
    let sec = u32::try_from(t / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (t % 1_000_000_000) as u32)
}

fn pose3(p: Planar) -> Pose {
    let (s, c) = (p.theta / 2.0).sin_cos();
    Pose {
        position: Some(Vector3 {
            x: p.x,
            y: p.y,
            z: 0.0,
        }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }),
    }
}

/// Robot `i`'s colour, the same as the page's (`robotColour` in viewer.js): hue `i·137.508°`,
/// saturation 70 %, lightness 45 %.
pub fn robot_colour(robot: u32) -> Color {
    let h = (f64::from(robot) * 137.508).rem_euclid(360.0) / 360.0;
    let (s, l) = (0.7, 0.45);
    let q = if l < 0.5 { l * (1.0 + s) } else { l + s - l * s };
    let p = 2.0 * l - q;
    let channel = |mut t: f64| {
        t = t.rem_euclid(1.0);
        if t < 1.0 / 6.0 {
            p + (q - p) * 6.0 * t
        } else if t < 0.5 {
            q
        } else if t < 2.0 / 3.0 {
            p + (q - p) * (2.0 / 3.0 - t) * 6.0
        } else {
            p
        }
    };
    Color {
        r: channel(h + 1.0 / 3.0),
        g: channel(h),
        b: channel(h - 1.0 / 3.0),
        a: 1.0,
    }
}

/// A JSON channel whose schema `schemars` generated from `T`.
struct JsonChannel<T> {
    raw: Arc<RawChannel>,
    buf: Vec<u8>,
    _t: std::marker::PhantomData<T>,
}

impl<T: Serialize + JsonSchema> JsonChannel<T> {
    fn new(context: &Arc<Context>, topic: &str, schema_name: &str) -> Self {
        let raw = context
            .channel_builder(topic)
            .message_encoding("json")
            .schema(Schema::new(schema_name, "jsonschema", json_schema::<T>()))
            .build_raw()
            .unwrap_or_else(|e| panic!("channel {topic}: {e}"));
        Self {
            raw,
            buf: Vec::new(),
            _t: std::marker::PhantomData,
        }
    }

    fn log(&mut self, msg: &T, sink: Option<SinkId>) {
        if sink.is_none() && !self.raw.has_sinks() {
            return;
        }
        self.buf.clear();
        // Every float was checked finite on the way in, so this cannot fail; if it did, the
        // message is skipped rather than sent malformed.
        if serde_json::to_writer(&mut self.buf, msg).is_ok() {
            self.raw.log_to_sink(&self.buf, sink);
        }
    }
}

/// A path thinned to at most `cap` points: a point is kept when it is at least `step` from the
/// last kept one; when full, every other point is dropped and `step` doubles.
#[derive(Debug)]
pub struct Decimated {
    /// The points kept, in order.
    pub points: Vec<[f64; 2]>,
    /// The least distance between kept points (m).
    pub step: f64,
    cap: usize,
    /// Points published so far; reset to 0 (publish whole) when the points were thinned.
    published: usize,
    whole: bool,
}

impl Decimated {
    /// An empty path of at most `cap` points (at least 4).
    pub fn new(cap: usize) -> Self {
        Self {
            points: Vec::new(),
            step: 0.005,
            cap: cap.max(4),
            published: 0,
            whole: true,
        }
    }

    /// Adds a point, unless it is within `step` of the last one kept.
    pub fn push(&mut self, x: f64, y: f64) {
        if let Some(&[lx, ly]) = self.points.last() {
            if (x - lx).hypot(y - ly) < self.step {
                return;
            }
        }
        self.points.push([x, y]);
        if self.points.len() > self.cap {
            let last = *self.points.last().unwrap_or(&[x, y]);
            let mut i = 0;
            self.points.retain(|_| {
                i += 1;
                i % 2 == 1
            });
            if self.points.last() != Some(&last) {
                self.points.push(last);
            }
            self.step *= 2.0;
            self.published = 0;
            self.whole = true;
        }
    }

    /// The points not published yet, and whether they are the whole path.
    pub fn take_new(&mut self) -> (bool, Vec<[f64; 2]>) {
        let whole = self.whole;
        let new = self.points[self.published..].to_vec();
        self.published = self.points.len();
        self.whole = false;
        (whole, new)
    }

    fn poses_in_frame(&self, t_ns: i64) -> PosesInFrame {
        PosesInFrame {
            timestamp: Some(timestamp(t_ns)),
            frame_id: WORLD_FRAME.into(),
            poses: self
                .points
                .iter()
                .map(|&[x, y]| Pose {
                    position: Some(Vector3 { x, y, z: 0.0 }),
                    orientation: Some(Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    }),
                })
                .collect(),
        }
    }
}

struct RobotChannels {
    pose: Channel<PoseInFrame>,
    reference: Channel<PoseInFrame>,
    path: Channel<PosesInFrame>,
    reference_path: Channel<PosesInFrame>,
    update: JsonChannel<UpdateMessage>,
    track: JsonChannel<TrackMessage>,
}

struct Robot {
    id: u32,
    channels: RobotChannels,
    last: Option<PoseSample>,
    path: Decimated,
    reference_path: Decimated,
    /// Whether a pose came since the last publish.
    moved: bool,
    updates: VecDeque<UpdateMessage>,
    update_count: u64,
    last_update_ns: Option<i64>,
    counters: Option<RobotCounters>,
}

impl Robot {
    fn new(context: &Arc<Context>, id: u32, options: &ViewerOptions) -> Self {
        let topic = |name: &str| format!("/robot{id}/{name}");
        Self {
            id,
            channels: RobotChannels {
                pose: context.channel_builder(topic("pose")).build(),
                reference: context.channel_builder(topic("reference")).build(),
                path: context.channel_builder(topic("path")).build(),
                reference_path: context.channel_builder(topic("reference_path")).build(),
                update: JsonChannel::new(context, &topic("update"), "stc.viewer.Update"),
                track: JsonChannel::new(context, &topic("track"), "stc.viewer.Track"),
            },
            last: None,
            path: Decimated::new(options.path_points),
            reference_path: Decimated::new(options.path_points),
            moved: false,
            updates: VecDeque::new(),
            update_count: 0,
            last_update_ns: None,
            counters: None,
        }
    }

    fn whole_track(&self) -> Option<TrackMessage> {
        let last = self.last?;
        Some(TrackMessage {
            robot: self.id,
            t_s: seconds(last.t_ns),
            pose: [last.pose.x, last.pose.y, last.pose.theta],
            reference: [last.reference.x, last.reference.y, last.reference.theta],
            whole: true,
            path: self.path.points.clone(),
            reference_path: self.reference_path.points.clone(),
        })
    }
}

pub(crate) struct Feed {
    context: Arc<Context>,
    options: ViewerOptions,
    stats: Arc<Stats>,
    robots: Vec<Robot>,
    run: Option<RunMessage>,
    run_channel: JsonChannel<RunMessage>,
    counters_channel: JsonChannel<CountersMessage>,
    load_channel: JsonChannel<ChannelLoadMessage>,
    stats_channel: JsonChannel<ViewerStatsMessage>,
    updates_scene: Channel<SceneUpdate>,
    load: Option<ChannelLoad>,
    counters_dirty: bool,
    load_dirty: bool,
    latest_t_ns: i64,
}

impl Feed {
    pub(crate) fn new(context: Arc<Context>, options: ViewerOptions, stats: Arc<Stats>) -> Self {
        Self {
            run_channel: JsonChannel::new(&context, "/run", "stc.viewer.Run"),
            counters_channel: JsonChannel::new(&context, "/counters", "stc.viewer.Counters"),
            load_channel: JsonChannel::new(&context, "/channel/load", "stc.viewer.ChannelLoad"),
            stats_channel: JsonChannel::new(&context, "/viewer/stats", "stc.viewer.Stats"),
            updates_scene: context.channel_builder("/updates").build(),
            context,
            options,
            stats,
            robots: Vec::new(),
            run: None,
            load: None,
            counters_dirty: false,
            load_dirty: false,
            latest_t_ns: 0,
        }
    }

    pub(crate) fn run(mut self, rx: EventReceiver) {
        let period = self.options.publish_period.max(Duration::from_millis(1));
        let mut next = Instant::now() + period;
        loop {
            let wait = next.saturating_duration_since(Instant::now());
            match rx.recv_timeout(wait) {
                Ok(event) => self.handle(event),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    self.publish();
                    return;
                }
            }
            if Instant::now() >= next {
                self.publish();
                next = Instant::now() + period;
            }
        }
    }

    fn reject(&self) {
        self.stats.rejected.fetch_add(1, Ordering::Relaxed);
    }

    /// The robot `id`, created (and its channels advertised) on first use.
    fn robot(&mut self, id: u32) -> Option<&mut Robot> {
        if id >= MAX_ROBOTS {
            return None;
        }
        while self.robots.len() <= id as usize {
            let next = self.robots.len() as u32;
            let robot = Robot::new(&self.context, next, &self.options);
            self.robots.push(robot);
        }
        self.robots.get_mut(id as usize)
    }

    fn handle(&mut self, event: Event) {
        if !matches!(event, Event::Snapshot(..) | Event::Flush(_)) {
            self.stats.events.fetch_add(1, Ordering::Relaxed);
        }
        match event {
            Event::Run(run) => self.on_run(*run),
            Event::Pose(id, sample) => self.on_pose(id, sample),
            Event::Update(id, update) => self.on_update(id, update),
            Event::Counters(id, counters) => self.on_counters(id, counters),
            Event::Load(load) => self.on_load(load),
            Event::Snapshot(sink, topic) => self.on_snapshot(sink, &topic),
            Event::Flush(done) => {
                self.publish();
                let _ = done.try_send(());
            }
        }
    }

    fn on_run(&mut self, run: RunStart) {
        if run.robots > MAX_ROBOTS || run.horizon_ns < 0 {
            return self.reject();
        }
        if run.robots > 0 {
            self.robot(run.robots - 1);
        }
        let msg = RunMessage {
            scenario: run.scenario,
            trigger: run.trigger,
            clock: run.clock,
            robots: run.robots,
            horizon_s: seconds(run.horizon_ns),
        };
        self.run_channel.log(&msg, None);
        self.run = Some(msg);
    }

    fn on_pose(&mut self, id: u32, s: PoseSample) {
        if !s.pose.is_finite() || !s.reference.is_finite() {
            return self.reject();
        }
        self.latest_t_ns = self.latest_t_ns.max(s.t_ns);
        let Some(robot) = self.robot(id) else {
            return self.reject();
        };
        let stamp = timestamp(s.t_ns);
        robot.channels.pose.log(&PoseInFrame {
            timestamp: Some(stamp),
            frame_id: WORLD_FRAME.into(),
            pose: Some(pose3(s.pose)),
        });
        robot.channels.reference.log(&PoseInFrame {
            timestamp: Some(stamp),
            frame_id: WORLD_FRAME.into(),
            pose: Some(pose3(s.reference)),
        });
        robot.path.push(s.pose.x, s.pose.y);
        robot.reference_path.push(s.reference.x, s.reference.y);
        robot.last = Some(s);
        robot.moved = true;
    }

    fn on_update(&mut self, id: u32, u: Update) {
        if !u.x.is_finite() || !u.y.is_finite() {
            return self.reject();
        }
        let history = self.options.update_history.max(1);
        self.latest_t_ns = self.latest_t_ns.max(u.t_ns);
        let Some(robot) = self.robot(id) else {
            return self.reject();
        };
        robot.update_count += 1;
        let interval_s = robot
            .last_update_ns
            .map(|prev| seconds(u.t_ns - prev))
            .unwrap_or(0.0);
        robot.last_update_ns = Some(u.t_ns);
        let msg = UpdateMessage {
            robot: id,
            index: robot.update_count,
            t_s: seconds(u.t_ns),
            x: u.x,
            y: u.y,
            interval_s,
            next_t_s: u.next_t_ns.map(seconds),
        };
        robot.channels.update.log(&msg, None);
        if robot.updates.len() == history {
            robot.updates.pop_front();
        }
        robot.updates.push_back(msg);
        let entity = update_entity(&msg);
        self.updates_scene.log(&SceneUpdate {
            deletions: Vec::new(),
            entities: vec![entity],
        });
    }

    fn on_counters(&mut self, id: u32, c: RobotCounters) {
        if c.d_rms.is_some_and(|d| !d.is_finite()) {
            return self.reject();
        }
        self.latest_t_ns = self.latest_t_ns.max(c.t_ns);
        let Some(robot) = self.robot(id) else {
            return self.reject();
        };
        robot.counters = Some(c);
        self.counters_dirty = true;
    }

    fn on_load(&mut self, load: ChannelLoad) {
        if !load.utilisation.is_finite() || !load.accesses_per_s.is_finite() {
            return self.reject();
        }
        self.latest_t_ns = self.latest_t_ns.max(load.t_ns);
        self.load = Some(load);
        self.load_dirty = true;
    }

    fn counters_message(&self) -> CountersMessage {
        let mut total = TotalCountersMessage {
            updates: 0,
            accesses: 0,
            d_rms: None,
        };
        let (mut sum_sq, mut samples) = (0.0, 0u64);
        let mut t_ns = 0;
        let robots = self
            .robots
            .iter()
            .map(|r| {
                let c = r.counters.unwrap_or_default();
                t_ns = t_ns.max(c.t_ns);
                total.updates += c.updates;
                total.accesses += c.accesses;
                if let Some(d) = c.d_rms {
                    let n = c.d_samples.max(1);
                    sum_sq += d * d * n as f64;
                    samples += n;
                }
                RobotCountersMessage {
                    robot: r.id,
                    updates: c.updates,
                    accesses: c.accesses,
                    d_rms: c.d_rms,
                }
            })
            .collect();
        if samples > 0 {
            total.d_rms = Some((sum_sq / samples as f64).sqrt()).filter(|d| d.is_finite());
        }
        CountersMessage {
            t_s: seconds(t_ns),
            robots,
            total,
        }
    }

    fn load_message(&self) -> Option<ChannelLoadMessage> {
        let load = self.load?;
        Some(ChannelLoadMessage {
            t_s: seconds(load.t_ns),
            utilisation: load.utilisation,
            accesses: load.accesses,
            accesses_per_s: load.accesses_per_s,
            accesses_per_robot: self
                .robots
                .iter()
                .map(|r| r.counters.map_or(0, |c| c.accesses))
                .collect(),
            collisions: load.collisions,
            drops: load.drops,
        })
    }

    /// Publishes what is pending: tracks and paths of robots that moved, changed counters and
    /// load, the viewer's stats.
    fn publish(&mut self) {
        for robot in &mut self.robots {
            if !robot.moved {
                continue;
            }
            robot.moved = false;
            let Some(last) = robot.last else { continue };
            let (whole, path) = robot.path.take_new();
            let (ref_whole, reference_path) = robot.reference_path.take_new();
            let (path, reference_path) = if whole != ref_whole {
                (robot.path.points.clone(), robot.reference_path.points.clone())
            } else {
                (path, reference_path)
            };
            let msg = TrackMessage {
                robot: robot.id,
                t_s: seconds(last.t_ns),
                pose: [last.pose.x, last.pose.y, last.pose.theta],
                reference: [last.reference.x, last.reference.y, last.reference.theta],
                whole: whole || ref_whole,
                path,
                reference_path,
            };
            robot.channels.track.log(&msg, None);
            if robot.channels.path.has_sinks() {
                robot.channels.path.log(&robot.path.poses_in_frame(last.t_ns));
            }
            if robot.channels.reference_path.has_sinks() {
                robot
                    .channels
                    .reference_path
                    .log(&robot.reference_path.poses_in_frame(last.t_ns));
            }
        }
        if self.counters_dirty {
            self.counters_dirty = false;
            let msg = self.counters_message();
            self.counters_channel.log(&msg, None);
        }
        if self.load_dirty {
            self.load_dirty = false;
            if let Some(msg) = self.load_message() {
                self.load_channel.log(&msg, None);
            }
        }
        let stats = self.stats_message();
        self.stats_channel.log(&stats, None);
    }

    fn stats_message(&self) -> ViewerStatsMessage {
        ViewerStatsMessage {
            events: self.stats.events.load(Ordering::Relaxed),
            dropped: self.stats.dropped.load(Ordering::Relaxed),
            rejected: self.stats.rejected.load(Ordering::Relaxed),
            clients: self.stats.clients.load(Ordering::Relaxed),
        }
    }

    /// A client subscribed to `topic`: send it, and it only, what it missed.
    fn on_snapshot(&mut self, sink: SinkId, topic: &str) {
        let to = Some(sink);
        match topic {
            "/run" => {
                if let Some(run) = self.run.clone() {
                    self.run_channel.log(&run, to);
                }
            }
            "/counters" => {
                let msg = self.counters_message();
                self.counters_channel.log(&msg, to);
            }
            "/channel/load" => {
                if let Some(msg) = self.load_message() {
                    self.load_channel.log(&msg, to);
                }
            }
            "/updates" => {
                let entities: Vec<SceneEntity> = self
                    .robots
                    .iter()
                    .flat_map(|r| r.updates.iter().map(update_entity))
                    .collect();
                if !entities.is_empty() {
                    self.updates_scene.log_to_sink(
                        &SceneUpdate {
                            deletions: Vec::new(),
                            entities,
                        },
                        to,
                    );
                }
            }
            _ => {
                let Some((id, name)) = topic
                    .strip_prefix("/robot")
                    .and_then(|rest| rest.split_once('/'))
                    .and_then(|(id, name)| Some((id.parse::<u32>().ok()?, name)))
                else {
                    return;
                };
                let Some(robot) = self.robots.get_mut(id as usize) else {
                    return;
                };
                let t_ns = robot.last.map_or(0, |l| l.t_ns);
                match name {
                    "update" => {
                        for u in &robot.updates {
                            robot.channels.update.log(u, to);
                        }
                    }
                    "track" => {
                        if let Some(msg) = robot.whole_track() {
                            robot.channels.track.log(&msg, to);
                        }
                    }
                    "path" => robot
                        .channels
                        .path
                        .log_to_sink(&robot.path.poses_in_frame(t_ns), to),
                    "reference_path" => robot
                        .channels
                        .reference_path
                        .log_to_sink(&robot.reference_path.poses_in_frame(t_ns), to),
                    _ => {}
                }
            }
        }
    }
}

/// The marker of one update in `/updates`: a sphere where it happened, in the robot's colour.
fn update_entity(u: &UpdateMessage) -> SceneEntity {
    let t_ns = (u.t_s * 1e9).round() as i64;
    SceneEntity {
        timestamp: Some(timestamp(t_ns)),
        frame_id: WORLD_FRAME.into(),
        id: format!("robot{}/update/{}", u.robot, u.index),
        frame_locked: true,
        spheres: vec![SpherePrimitive {
            pose: Some(pose3(Planar::new(u.x, u.y, 0.0))),
            size: Some(Vector3 {
                x: 0.12,
                y: 0.12,
                z: 0.12,
            }),
            color: Some(robot_colour(u.robot)),
        }],
        ..Default::default()
    }
}
