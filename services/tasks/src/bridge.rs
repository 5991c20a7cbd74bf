//! The link bridge of a run split over two hosts (`stc run --role centre|robot`).
//!
//! One per host, a [`Task`] like every service: the iceoryx2 side is the runner's (the ports
//! its declaration in the graph lists), the other side is a Zenoh session of `stc-link`
//! (TCP only, docs/WIRE.md). What this host's services publish and the other host needs goes
//! out as wire frames; the peer's frames are checked (decoded, kind, robot, sequence number:
//! a malformed, lost, late or duplicate frame is counted and never acted on) and published
//! here as if a local service had sent them.
//!
//! * Centre: commands (in a fleet, the shared medium's received copies — the medium is
//!   resolved at the centre, in global time order) and the run control go out; the robots'
//!   measurements, ground truth and plant status come in.
//! * Robot host: the plants' measurements, ground truth and status go out; commands and the
//!   run control come in (the robot host has no launcher of its own on the loop: the
//!   centre's run control is published here by the bridge).
//!
//! Zenoh input arrives on Zenoh's threads: they wake the runner's loop through an iceoryx2
//! event of the bridge's own ([`Task::wake_source`]), notified by a small waker thread.
//! When the other host disappears (its liveliness token goes: its process ended, or nothing
//! was heard for the lease), the bridge ends with an error naming it; the launcher ends the
//! run. On the centre, the link's clock exchange and the robots' receipts give each update's
//! one-way delays; the bridge leaves them, when it ends, in a report the launcher folds into
//! the run's summary.json as its `link` section ([`LinkSummary`]; everything else in the
//! summary is that of a single-host run).
//!
//! Why this file is long: both hosts' sides of the relay, the link's figures (`LinkSummary`) and
//! the measured delay bound share the streams, the receipts and the clock exchange of one task.

use std::collections::BTreeMap;
use std::rc::Rc;
use std::sync::{mpsc, Arc};
use std::time::Duration;

use anyhow::{anyhow, bail, ensure, Context as _, Result};
use ipc_types::iceoryx2::port::listener::Listener;
use ipc_types::iceoryx2::prelude::*;
use ipc_types::{Command, LinkDelay, RunControl, ServiceId, Status, Svc, TopicId};
use serde::{Deserialize, Serialize};
use stc_core::Nanos;
use stc_link::handshake::{new_incarnation, CentreRun};
use stc_link::wire::{ClockKind, Kind, Message, Receipt, NO_ROBOT};
use stc_link::{
    scenario_hash, CentreHandshake, ClockExchange, Endpoint, Incoming, Keys, LinkConfig, PeerEvent,
    PeerWatch, RobotHandshake, StreamReceiver, Subscription, WirePublisher, ZenohLink,
};
use stc_runtime::graph::Host;
use stc_runtime::{ClockMode, Context, DelayBound, Input, Msg, Outbox, Task, TaskError};

use crate::monitor::UpdateStats;

/// The key-expression id of the link (`stc/<id>/…`): each host's iceoryx2 name space has its
/// own run id; the link between them has this one.
pub const LINK_ID: &str = "link";

/// How often the centre pings each robot host for the clock offset.
const PING_EVERY: Duration = Duration::from_millis(50);

/// An input error of the two hosts (another scenario, clock or wire version): the bridge
/// exits 2 and so does `stc run`.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PeerMismatch(pub String);

/// The bridge's exit code for an error: 2 for a mismatch of the two hosts' inputs, else 1.
pub fn exit_code(e: &anyhow::Error) -> i32 {
    if e.downcast_ref::<PeerMismatch>().is_some() {
        2
    } else {
        1
    }
}

/// One incoming stream: the Zenoh queue and its checker.
struct Stream {
    robot: u32,
    sub: Subscription,
    rx: StreamReceiver,
}

impl Stream {
    fn new(link: &ZenohLink, key: &str, robot: u32, kinds: &[Kind]) -> Result<Self> {
        Ok(Self {
            robot,
            sub: link.subscribe(key)?,
            rx: StreamReceiver::new(robot, kinds),
        })
    }
}

/// The file in the run folder in which the centre's bridge leaves its [`LinkSummary`] when it
/// ends; the launcher folds it into summary.json (`stc_tasks::monitor::complete_summary`).
pub const LINK_REPORT: &str = "link.json";

/// What the centre's bridge measured of the link over a run: the `link` section of a split
/// run's summary.json. The delays are of the real transport on the hosts' own clocks (in a sim
/// run as on the wall clock), one per update, nearest-rank percentiles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinkSummary {
    /// Measurement sent by the robot → received by the centre, from the clock-offset estimate.
    pub uplink_delay: Option<UpdateStats>,
    /// Command sent by the centre → received by the robot (its receipt), from the estimate.
    pub downlink_delay: Option<UpdateStats>,
    /// Measurement sent → its command received, both on the robot's clock (no offset needed).
    pub round_trip: Option<UpdateStats>,
    /// Each one-way delay is true within ± this: the largest half round trip of the offset
    /// estimates used (s); `None` without a one-way delay.
    pub offset_uncertainty_s: Option<f64>,
    /// Frames refused: malformed, of the wrong kind or robot, lost, late or repeated.
    pub refused_frames: u64,
    /// Well-formed frames of a kind this side does not relay.
    pub not_relayed: u64,
    /// Why the link ended before the run's end: the peer host disappeared.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peer_lost: Option<String>,
    /// With `--compensate-delay measured`: the bounds the compensation used and how often
    /// the link exceeded them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compensation: Option<CompensationSummary>,
}

/// How the measured delay compensation fared (`summary.json`, `link.compensation`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompensationSummary {
    /// The bound in force at each update decided with one (s, on the link's clock: the run
    /// time's bound divided by `--speed`): the 90th percentile of the round trips of the last
    /// `LinkDelay::WINDOW` updates plus the margin; `None` if none was.
    pub bound: Option<UpdateStats>,
    /// The margin added to the measured round trip (s).
    pub margin_s: f64,
    /// Updates whose round trip exceeded the bound they were decided with: their command
    /// reached the robot after the instant it was computed for, and applied on arrival.
    pub exceeded: u64,
}

/// The measured delay compensation's bound, per robot (`--compensate-delay measured`).
#[derive(Debug, Default, Clone)]
struct MeasuredBound {
    /// On the link's clock (ns), as every figure here but the bound published.
    margin_ns: i64,
    /// `--speed`: the bound published is in run time.
    speed: f64,
    /// The last round trips of each robot, oldest first.
    recent: BTreeMap<u32, std::collections::VecDeque<i64>>,
    /// Round trips measured, per robot.
    trips: BTreeMap<u32, u64>,
    /// Robots for which a bound was published (from the clock exchange, before the first
    /// update's round trip).
    seeded: std::collections::BTreeSet<u32>,
    /// The bound of each update decided with one.
    used: Vec<i64>,
    exceeded: u64,
}

impl MeasuredBound {
    /// A round trip of `robot`'s update decided with `bound` (on the link's clock): the new
    /// bound to publish.
    fn round_trip(&mut self, now: Nanos, robot: u32, rtt: i64, bound: Option<i64>) -> LinkDelay {
        if let Some(b) = bound {
            self.used.push(b);
            self.exceeded += (rtt > b) as u64;
        }
        let recent = self.recent.entry(robot).or_default();
        if recent.len() == LinkDelay::WINDOW {
            recent.pop_front();
        }
        recent.push_back(rtt.max(0));
        let mut window: Vec<i64> = recent.iter().copied().collect();
        let quantile = stc_core::metrics::nearest_rank(&mut window, LinkDelay::QUANTILE_PERCENT, 100);
        let bound = quantile.unwrap_or(0).saturating_add(self.margin_ns);
        let trips = self.trips.entry(robot).or_default();
        *trips += 1;
        let trips = *trips;
        self.delay(now, bound, trips)
    }

    /// Before `robot`'s first update's round trip: a bound from the link's clock exchange
    /// (the bridges' own round trips, `pings`), published once, so that even the first update,
    /// whose command the robot holds the longest, is compensated.
    fn seed(&mut self, now: Nanos, robot: u32, mut pings: Vec<i64>) -> Option<LinkDelay> {
        if self.trips.contains_key(&robot) || self.seeded.contains(&robot) {
            return None;
        }
        let ping = stc_core::metrics::nearest_rank(&mut pings, LinkDelay::QUANTILE_PERCENT, 100)?;
        self.seeded.insert(robot);
        Some(self.delay(now, ping.max(0).saturating_add(self.margin_ns), 0))
    }

    fn delay(&self, now: Nanos, bound: i64, round_trips: u64) -> LinkDelay {
        LinkDelay {
            header: ipc_types::Header::at(now),
            bound_ns: (bound as f64 * self.speed).round() as i64,
            round_trips,
        }
    }

    /// The bound a command was decided with, on the link's clock: how far ahead of its sample
    /// it applies (`None`: decided as sampled).
    fn of_command(&self, c: &Command) -> Option<i64> {
        let ahead = c.apply_from_ns.saturating_sub(c.t_k_ns);
        (ahead > 0).then(|| (ahead as f64 / self.speed).round() as i64)
    }

    fn summary(&self) -> CompensationSummary {
        CompensationSummary {
            bound: UpdateStats::of(self.used.clone()),
            margin_s: stc_core::time::to_seconds(self.margin_ns),
            exceeded: self.exceeded,
        }
    }
}

/// Per-update delays measured at the centre (ns), with the offset's uncertainty (`None`
/// before a one-way delay was measured).
#[derive(Debug, Default, Clone)]
struct Delays {
    uplink: Vec<i64>,
    downlink: Vec<i64>,
    round_trip: Vec<i64>,
    uncertainty_ns: Option<i64>,
}

impl Delays {
    fn uncertain_by(&mut self, ns: i64) {
        self.uncertainty_ns = Some(self.uncertainty_ns.map_or(ns, |u| u.max(ns)));
    }
}

/// The bridge of one host.
pub struct BridgeTask {
    host: Host,
    medium: bool,
    /// Relayed to the robot host, in a sim run, also the link's clock kind.
    link: Option<ZenohLink>,
    /// Frames out, per robot (`NO_ROBOT`: the run control).
    out: BTreeMap<(TopicId, u32), WirePublisher>,
    receipts: BTreeMap<u32, WirePublisher>,
    streams: Vec<Stream>,
    receipts_in: Vec<Stream>,
    peers: Vec<PeerWatch>,
    peer_name: &'static str,
    _alive: Vec<ipc_types_token::Token>,
    clocks: Vec<ClockExchange>,
    listener: Rc<Listener<Svc>>,
    _waker: std::thread::JoinHandle<()>,
    /// Centre: when each command went out (link clock), when its measurement was sent (the
    /// robot's link clock) and the measured bound it was decided with, by (robot, downlink
    /// sequence number).
    sent: BTreeMap<(u32, u64), (i64, i64, Option<i64>)>,
    /// Centre, `--compensate-delay measured` on the wall clock: the bound it publishes.
    measured: Option<MeasuredBound>,
    /// Centre: the robot's link clock when it sent its last measurement, per robot.
    last_uplink_sent: BTreeMap<u32, i64>,
    delays: Delays,
    refused: u64,
    out_dir: Option<std::path::PathBuf>,
    stopping: bool,
    /// The other host disappeared before the run's end: why.
    peer_lost: Option<String>,
    _handshake: Option<stc_link::HandshakeServer>,
}

mod ipc_types_token {
    /// Keeps this host's liveliness token declared while the bridge lives.
    pub type Token = stc_link::zenoh::liveliness::LivelinessToken;
}

impl BridgeTask {
    /// Opens the link (the centre listens, the robot host connects), completes the handshake
    /// (same scenario text by hash, same clock, same wire version) within `--peer-timeout`,
    /// and declares the streams.
    pub fn new(ctx: &Context) -> Result<Self> {
        let host = ctx
            .args
            .host
            .context("the bridge runs only in a run split over two hosts (--host)")?;
        let endpoint = ctx
            .args
            .link
            .as_deref()
            .context("the bridge needs --link ENDPOINT")?;
        let timeout = Duration::try_from_secs_f64(ctx.args.peer_timeout)
            .ok()
            .filter(|d| !d.is_zero())
            .ok_or_else(|| {
                PeerMismatch(format!(
                    "--peer-timeout {}: not a positive duration",
                    ctx.args.peer_timeout
                ))
            })?;
        let endpoint = match host {
            Host::Centre => Endpoint::listen(endpoint),
            Host::Robot => Endpoint::connect(endpoint),
        }
        .map_err(|e| PeerMismatch(e.to_string()))?;
        let mut config = LinkConfig::new(endpoint);
        config.connect_timeout = timeout.min(Duration::from_secs(30));

        // The waker: Zenoh threads send on a channel, one thread notifies the runner's loop.
        let service_name = format!("stc/{}/bridge_wake", ctx.ns.run_id);
        let node = NodeBuilder::new()
            .create::<Svc>()
            .map_err(|e| anyhow!("bridge: creating its node: {e:?}"))?;
        let name = ServiceName::new(&service_name).map_err(|e| anyhow!("bridge: service name: {e:?}"))?;
        let events = node
            .service_builder(&name)
            .event()
            .open_or_create()
            .map_err(|e| anyhow!("bridge: wake event: {e:?}"))?;
        let listener = Rc::new(
            events
                .listener_builder()
                .create()
                .map_err(|e| anyhow!("bridge: wake listener: {e:?}"))?,
        );
        let (tx, rx) = mpsc::channel::<()>();
        let waker = std::thread::Builder::new()
            .name("stc-bridge-wake".into())
            .spawn(move || {
                let Ok(node) = NodeBuilder::new().create::<Svc>() else {
                    return;
                };
                let Ok(name) = ServiceName::new(&service_name) else {
                    return;
                };
                let Ok(events) = node.service_builder(&name).event().open_or_create() else {
                    return;
                };
                let Ok(notifier) = events.notifier_builder().create() else {
                    return;
                };
                while rx.recv().is_ok() {
                    while rx.try_recv().is_ok() {}
                    let _ = notifier.notify();
                }
            })?;
        let tx = std::sync::Mutex::new(tx);
        let hook: stc_link::WakeHook = Arc::new(move || {
            let _ = tx.lock().map(|t| t.send(()));
        });
        let link = ZenohLink::open(&config, Some(hook)).map_err(|e| anyhow!("bridge: {e}"))?;
        let keys = Keys::new(LINK_ID)?;
        let robots: Vec<u32> = ctx.robots().collect();
        let toml = ctx.scenario.to_toml();
        let clock = match ctx.clock() {
            ClockMode::Sim => ClockKind::Sim,
            ClockMode::Wall => ClockKind::Wall,
        };
        let medium = ctx.graph.shape.medium;
        let mut out = BTreeMap::new();
        let mut receipts = BTreeMap::new();
        let mut streams = Vec::new();
        let mut receipts_in = Vec::new();
        let mut clocks = Vec::new();
        let handshake_error = |e: stc_link::HandshakeError| -> anyhow::Error {
            if e.is_input_error() {
                PeerMismatch(format!("the other host: {e}")).into()
            } else {
                anyhow!("the other host: {e}")
            }
        };
        let (alive, peers, peer_name, server) = match host {
            Host::Centre => {
                for &r in &robots {
                    streams.push(Stream::new(&link, &keys.uplink(r), r, &[Kind::Measurement])?);
                    streams.push(Stream::new(
                        &link,
                        &keys.ground_truth(r),
                        r,
                        &[Kind::GroundTruth],
                    )?);
                    streams.push(Stream::new(&link, &keys.status(r), r, &[Kind::Status])?);
                    receipts_in.push(Stream::new(&link, &keys.receipt(r), r, &[Kind::Receipt])?);
                    out.insert((TopicId::Command, r), link.publisher(&keys.downlink(r), r)?);
                    clocks.push(link.clock_exchange(
                        r,
                        &keys.clock_from_centre(r),
                        &keys.clock_from_robot(r),
                        Some(PING_EVERY),
                    )?);
                }
                out.insert(
                    (TopicId::RunControl, NO_ROBOT),
                    link.publisher(&keys.control(), NO_ROBOT)?,
                );
                let spec0 = ctx.spec(0);
                let run = CentreRun {
                    scenario_hash: scenario_hash(&toml),
                    clock,
                    horizon_ns: spec0.trigger.horizon,
                    metric_step_ns: spec0.metric_step,
                    robots: robots
                        .iter()
                        .map(|&r| {
                            let s = ctx.spec(r).start;
                            (r, (s.x, s.y, s.theta))
                        })
                        .collect(),
                    incarnation: new_incarnation(),
                };
                let alive = vec![link.declare_alive(&keys.alive_centre())?];
                let server = link.serve_handshake(&keys, CentreHandshake::new(run))?;
                eprintln!(
                    "stc run --role centre: waiting for the robot host(s) of robots {robots:?} on {} (at most {:.0} s)",
                    link.endpoint().locator(),
                    timeout.as_secs_f64()
                );
                server.wait_complete(timeout).map_err(handshake_error)?;
                // Robots' liveliness: any of them gone is the peer's loss.
                let peers = robots
                    .iter()
                    .map(|&r| link.watch_peer(&keys.alive_robot(r)))
                    .collect::<Result<Vec<_>, _>>()?;
                (alive, peers, "the robot host", Some(server))
            }
            Host::Robot => {
                for &r in &robots {
                    streams.push(Stream::new(&link, &keys.downlink(r), r, &[Kind::Command])?);
                    out.insert((TopicId::Measurement, r), link.publisher(&keys.uplink(r), r)?);
                    out.insert(
                        (TopicId::GroundTruth, r),
                        link.publisher(&keys.ground_truth(r), r)?,
                    );
                    out.insert((TopicId::Status, r), link.publisher(&keys.status(r), r)?);
                    receipts.insert(r, link.publisher(&keys.receipt(r), r)?);
                    clocks.push(link.clock_exchange(
                        r,
                        &keys.clock_from_robot(r),
                        &keys.clock_from_centre(r),
                        None,
                    )?);
                }
                streams.push(Stream::new(
                    &link,
                    &keys.control(),
                    NO_ROBOT,
                    &[Kind::RunControl],
                )?);
                // One token per robot served, each kept for the run (the centre watches each).
                let alive = robots
                    .iter()
                    .map(|&r| link.declare_alive(&keys.alive_robot(r)))
                    .collect::<Result<Vec<_>, _>>()?;
                ensure!(!alive.is_empty(), "a robot host without robots");
                let hs = RobotHandshake::new(scenario_hash(&toml), clock, robots.clone(), new_incarnation());
                link.join(&keys, hs, timeout).map_err(handshake_error)?;
                let peers = vec![link.watch_peer(&keys.alive_centre())?];
                (alive, peers, "the centre", None)
            }
        };
        // The peer answered the handshake moments ago; had it gone since, before its token
        // was watched or as it was, its going would never be seen and this host would wait for
        // the run forever (seen: a centre that refused another robot host's claim and ended).
        if !peers.iter().all(|w| w.wait_alive(timeout)) {
            bail!(
                "{peer_name} is not on the link (not seen alive within {:.0} s of the handshake)",
                timeout.as_secs_f64()
            );
        }
        let measured = (host == Host::Centre
            && ctx.clock() == ClockMode::Wall
            && ctx.args.compensate_delay == Some(DelayBound::Measured))
        .then(|| MeasuredBound {
            margin_ns: stc_core::time::from_seconds(ctx.args.delay_margin)
                .unwrap_or(0)
                .max(0),
            speed: ctx.args.speed,
            ..MeasuredBound::default()
        });
        // The first update's bound comes from the clock exchange: wait (bounded) for a pong
        // from every robot host before announcing Ready, so that the first measurement, which
        // may follow the handshake within milliseconds, finds one.
        if measured.is_some() {
            let deadline = std::time::Instant::now() + Duration::from_secs(2);
            while clocks.iter().any(|c| c.estimate().is_none()) && std::time::Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(5));
            }
            if clocks.iter().any(|c| c.estimate().is_none()) {
                tracing::warn!(
                    "bridge: no clock-exchange round trip within 2 s: the first update is decided as sampled"
                );
            }
        }
        eprintln!(
            "stc run --role {}: linked with {} over {}",
            match host {
                Host::Centre => "centre",
                Host::Robot => "robot",
            },
            peer_name,
            link.endpoint().locator()
        );
        Ok(Self {
            host,
            medium,
            link: Some(link),
            out,
            receipts,
            streams,
            receipts_in,
            peers,
            peer_name,
            _alive: alive,
            clocks,
            listener,
            _waker: waker,
            sent: BTreeMap::new(),
            measured,
            last_uplink_sent: BTreeMap::new(),
            delays: Delays::default(),
            refused: 0,
            out_dir: ctx.args.out.clone(),
            stopping: false,
            peer_lost: None,
            _handshake: server,
        })
    }

    fn send(&self, topic: TopicId, robot: u32, message: &Message) -> Result<u64> {
        let p = self
            .out
            .get(&(topic, robot))
            .ok_or_else(|| anyhow!("the bridge sends no {topic} for robot {robot}"))?;
        Ok(p.send(message)?)
    }

    /// Everything the peer sent since the last call, checked, published on this host.
    fn pump(&mut self, now: Nanos, out: &mut Outbox<'_>) -> Result<()> {
        let mut incoming: Vec<(usize, Incoming)> = Vec::new();
        for (i, s) in self.streams.iter().enumerate() {
            s.sub.drain(|m| incoming.push((i, m)));
        }
        for (i, m) in incoming {
            let robot = self.streams[i].robot;
            let frame = match self.streams[i].rx.accept(&m.bytes) {
                Ok(f) => f,
                Err(e) => {
                    self.refused += 1;
                    tracing::warn!("bridge: refused a frame on {}: {e}", self.streams[i].sub.key());
                    continue;
                }
            };
            match (self.host, frame.message) {
                (Host::Centre, Message::Measurement(meas)) => {
                    self.last_uplink_sent.insert(robot, frame.envelope.sent_ns);
                    // Published before the measurement, which the scheduler drains after it.
                    if let (Some(mb), Some(clock)) = (&mut self.measured, self.clocks.get(robot as usize)) {
                        if let Some(seed) = mb.seed(now, robot, clock.round_trips()) {
                            out.publish(robot, seed)?;
                        }
                    }

                    if let Some(est) = self.clocks.get(robot as usize).and_then(|c| c.estimate()) {
                        let d = est.one_way_delay(frame.envelope.sent_ns, m.recv_ns);
                        self.delays.uplink.push(d.delay_ns);
                        self.delays.uncertain_by(d.uncertainty_ns);
                    }
                    out.publish(robot, meas)?;
                }
                (Host::Centre, Message::GroundTruth(h, samples)) => {
                    out.publish_slice(robot, h, &samples)?;
                }
                (Host::Centre, Message::Status(s)) if s.service_id() == Some(ServiceId::Plant) => {
                    out.publish::<Status>(0, s)?;
                }
                (Host::Robot, Message::Command(c)) => {
                    if let Some(p) = self.receipts.get(&robot) {
                        let seq = frame.envelope.stream_seq;
                        let _ = p.send(&Message::Receipt(Receipt {
                            kind: Kind::Command,
                            seq,
                            recv_ns: m.recv_ns,
                        }));
                    }
                    let topic = if self.medium {
                        TopicId::CommandRx
                    } else {
                        TopicId::Command
                    };
                    out.publish_on::<Command>(topic, robot, c)?;
                }
                (Host::Robot, Message::RunControl(c)) => {
                    // The centre's Stop: its going away from now on is the run's end.
                    if c.run_command() == Some(ipc_types::RunCommand::Stop) {
                        self.stopping = true;
                    }
                    out.publish::<RunControl>(0, c)?;
                }
                (_, other) => {
                    self.refused += 1;
                    tracing::warn!("bridge: a {} frame it does not relay", other.kind().name());
                }
            }
        }
        // Peer loss after the frames it sent before it went: a Stop that came with its
        // departure is relayed, and ends the run normally.
        let mut gone = None;
        for watch in &self.peers {
            while let Some(event) = watch.try_recv() {
                if let PeerEvent::Gone(key) = event {
                    gone = gone.or(Some(key));
                }
            }
        }
        if let Some(key) = gone.filter(|_| !self.stopping) {
            let why = format!("{} disappeared from the link ({key} gone)", self.peer_name);
            // The runner ends on this error without stopping the task: the link's figures
            // until now are kept here.
            self.peer_lost = Some(why.clone());
            if let Err(e) = self.write_link_report() {
                tracing::warn!("bridge: {e:#}");
            }
            return Err(anyhow!("{why}: the run ends here"));
        }
        // Receipts of commands: the downlink delay and the update's round trip.
        let mut receipts: Vec<(u32, Incoming)> = Vec::new();
        for s in &self.receipts_in {
            s.sub.drain(|m| receipts.push((s.robot, m)));
        }
        for (robot, m) in receipts {
            let Some(s) = self.receipts_in.iter_mut().find(|s| s.robot == robot) else {
                continue;
            };
            match s.rx.accept(&m.bytes) {
                Ok(frame) => {
                    if let Message::Receipt(r) = frame.message {
                        let Some((sent, up_sent, bound)) = self.sent.remove(&(robot, r.seq)) else {
                            continue;
                        };
                        // The update's round trip, measurement sent → its command received,
                        // both on the robot's clock: no offset needed.
                        let rtt = r.recv_ns - up_sent;
                        self.delays.round_trip.push(rtt);
                        if let Some(est) = self.clocks.get(robot as usize).and_then(|c| c.estimate()) {
                            let d = est.one_way_delay_to_peer(sent, r.recv_ns);
                            self.delays.downlink.push(d.delay_ns);
                            self.delays.uncertain_by(d.uncertainty_ns);
                        }
                        if let Some(mb) = &mut self.measured {
                            let bound = mb.round_trip(now, robot, rtt, bound);
                            out.publish(robot, bound)?;
                        }
                    }
                }
                Err(e) => {
                    self.refused += 1;
                    tracing::warn!("bridge: refused a receipt: {e}");
                }
            }
        }
        Ok(())
    }

    /// The link's figures so far.
    fn link_summary(&self) -> LinkSummary {
        let refused_streams: u64 = self
            .streams
            .iter()
            .chain(&self.receipts_in)
            .map(|s| s.rx.stats().refused())
            .sum();
        LinkSummary {
            uplink_delay: UpdateStats::of(self.delays.uplink.clone()),
            downlink_delay: UpdateStats::of(self.delays.downlink.clone()),
            round_trip: UpdateStats::of(self.delays.round_trip.clone()),
            offset_uncertainty_s: self.delays.uncertainty_ns.map(stc_core::time::to_seconds),
            refused_frames: refused_streams,
            not_relayed: self.refused.saturating_sub(refused_streams),
            peer_lost: self.peer_lost.clone(),
            compensation: self.measured.as_ref().map(MeasuredBound::summary),
        }
    }

    /// The centre's bridge leaves the link's figures in the run folder for the launcher
    /// ([`LINK_REPORT`]).
    fn write_link_report(&self) -> Result<()> {
        let Some(dir) = &self.out_dir else { return Ok(()) };
        if self.host != Host::Centre {
            return Ok(());
        }
        let path = dir.join(LINK_REPORT);
        std::fs::write(&path, serde_json::to_string_pretty(&self.link_summary())?)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(())
    }
}

impl Task for BridgeTask {
    fn process(&mut self, now: Nanos, input: Input<'_>, out: &mut Outbox<'_>) -> Result<(), TaskError> {
        match (self.host, input) {
            (
                Host::Centre,
                Input::Message {
                    robot,
                    msg: Msg::Command(c),
                },
            ) => {
                let seq = self.send(TopicId::Command, robot, &Message::Command(*c))?;
                // The publisher stamps the frame just before the put; this is within µs of it.
                let sent_at = self.link.as_ref().map_or(0, |l| l.clock().now_ns());
                if let Some(up) = self.last_uplink_sent.get(&robot).copied() {
                    let bound = self.measured.as_ref().and_then(|m| m.of_command(c));
                    self.sent.insert((robot, seq), (sent_at, up, bound));
                }
            }
            (
                Host::Robot,
                Input::Message {
                    robot,
                    msg: Msg::Measurement(m),
                },
            ) => {
                self.send(TopicId::Measurement, robot, &Message::Measurement(*m))?;
            }
            (
                Host::Robot,
                Input::Message {
                    robot,
                    msg: Msg::GroundTruth(h, s),
                },
            ) => {
                self.send(TopicId::GroundTruth, robot, &Message::GroundTruth(*h, s.to_vec()))?;
            }
            (
                Host::Robot,
                Input::Message {
                    msg: Msg::Status(s), ..
                },
                // Only the plants' status crosses (not this bridge's, nor the robot host's).
            ) if s.service_id() == Some(ServiceId::Plant) => {
                self.send(TopicId::Status, s.instance, &Message::Status(*s))?;
            }
            (_, Input::Drained | Input::Idle) => self.pump(now, out)?,
            _ => {}
        }
        Ok(())
    }

    fn control(&mut self, _now: Nanos, control: &RunControl, _out: &mut Outbox<'_>) -> Result<(), TaskError> {
        if control.run_command() == Some(ipc_types::RunCommand::Stop) {
            self.stopping = true;
        }
        if self.host == Host::Centre {
            self.send(TopicId::RunControl, NO_ROBOT, &Message::RunControl(*control))?;
        }
        Ok(())
    }

    fn watchdog(&self) -> Option<Duration> {
        // Peer loss is also reported through the wake-up; this bounds a lost one.
        Some(Duration::from_millis(100))
    }

    fn wake_source(&self) -> Option<Rc<Listener<Svc>>> {
        Some(self.listener.clone())
    }

    fn stop(&mut self) -> Result<()> {
        self.stopping = true;
        self.write_link_report()?;
        self.clocks.clear();
        if let Some(link) = self.link.take() {
            let _ = link.close();
        }
        Ok(())
    }
}
