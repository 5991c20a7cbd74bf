//! # stc-viewer
//!
//! Watch a run live: a [Foxglove](https://foxglove.dev) WebSocket server (the official Foxglove
//! SDK, subprotocol `foxglove.sdk.v1`) and a built-in web page, both on one address.
//!
//! - [`Viewer::bind`] takes the address first, and fails with [`ViewerError::Bind`] naming it
//!   when it cannot be bound (port in use, no such interface), before anything else starts.
//! - [`Viewer::sink`] hands out a [`ViewerSink`]: plain Rust structs in ([`PoseSample`],
//!   [`Update`], [`RobotCounters`], [`ChannelLoad`], [`RunStart`]). Each call is one
//!   non-blocking `try_send` of a small value on a bounded queue: it never waits, and when the
//!   viewer falls behind the event is dropped and counted ([`ViewerSink::dropped`]).
//! - A thread of the viewer turns events into messages; the SDK gives each client a bounded
//!   queue and drops a slow client's oldest data messages instead of waiting for it.
//! - `http://ADDR:PORT/` serves the page (HTML, CSS and script compiled into the binary); it is
//!   itself a client of the Foxglove protocol, through Foxglove's own browser client
//!   (`@foxglove/ws-protocol`, bundled in `assets/vendor/`).
//!
//! ## Channels
//!
//! | topic | schema | encoding | when |
//! |---|---|---|---|
//! | `/robot<i>/pose` | `foxglove.PoseInFrame` (frame `world`) | protobuf | every [`PoseSample`] |
//! | `/robot<i>/reference` | `foxglove.PoseInFrame` | protobuf | every [`PoseSample`] |
//! | `/robot<i>/path` | `foxglove.PosesInFrame`, the decimated path so far | protobuf | every publish period |
//! | `/robot<i>/reference_path` | `foxglove.PosesInFrame` | protobuf | every publish period |
//! | `/updates` | `foxglove.SceneUpdate`, a sphere where each update happened | protobuf | every [`Update`] |
//! | `/robot<i>/update` | [`messages::UpdateMessage`] | json | every [`Update`] |
//! | `/robot<i>/track` | [`messages::TrackMessage`] (what the page draws) | json | every publish period |
//! | `/counters` | [`messages::CountersMessage`] | json | every publish period, if changed |
//! | `/channel/load` | [`messages::ChannelLoadMessage`] | json | every publish period, if changed |
//! | `/run` | [`messages::RunMessage`] | json | on [`RunStart`] |
//! | `/viewer/stats` | [`messages::ViewerStatsMessage`] | json | every publish period |
//!
//! A client that subscribes to `/run`, `/robot<i>/update`, `/robot<i>/track`, `/updates`,
//! `/counters`, `/channel/load` or a path gets what it missed first, on that channel only: the
//! run, the updates so far, the whole decimated path, the latest counters.
//!
//! ```no_run
//! use stc_viewer::{Planar, PoseSample, Viewer};
//! let viewer = Viewer::bind("127.0.0.1:8765".parse().unwrap())?;
//! let sink = viewer.sink();
//! sink.pose(0, PoseSample { t_ns: 0, pose: Planar::new(0.0, 0.0, 0.0), reference: Planar::new(1.0, 0.0, 0.0) });
//! viewer.flush();
//! # Ok::<(), stc_viewer::ViewerError>(())
//! ```

#![warn(missing_docs)]

// Public for tests/crates/viewer/feed.rs.
#[doc(hidden)]
pub mod feed;
mod front;
pub mod messages;

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, WebSocketServerHandle};

/// Robot ids the viewer accepts: `0..MAX_ROBOTS`.
pub const MAX_ROBOTS: u32 = 1024;

/// Why the viewer could not start.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The address cannot be listened on (in use, not an address of this machine, …).
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// What the system said.
        source: std::io::Error,
    },
    /// The viewer's runtime or threads could not be started.
    #[error("cannot start the viewer: {0}")]
    Start(String),
}

/// A planar pose: position in m, heading in rad.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Planar {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
}

impl Planar {
    /// `(x, y, theta)`.
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

/// The robot's pose and its reference at one instant (e.g. a ground-truth sample).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseSample {
    /// Run time, ns (≥ 0: Foxglove's timestamps start at 0).
    pub t_ns: i64,
    /// The robot.
    pub pose: Planar,
    /// Its reference.
    pub reference: Planar,
}

/// One update of a robot: an uplink measurement answered by a downlink command.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Update {
    /// Run time of the update t_k, ns.
    pub t_ns: i64,
    /// Where the robot was (its measured position), m.
    pub x: f64,
    /// Where the robot was, m.
    pub y: f64,
    /// The next update instant t_{k+1} the scheduler predicted, ns, if known.
    pub next_t_ns: Option<i64>,
}

/// A robot's running counters, cumulative: the latest one wins, so a dropped one costs nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RobotCounters {
    /// Run time, ns.
    pub t_ns: i64,
    /// Updates so far.
    pub updates: u64,
    /// Wireless accesses so far (uplink + downlink publishes, retransmissions included).
    pub accesses: u64,
    /// RMS distance to the reference so far, m, if any sample was taken.
    pub d_rms: Option<f64>,
    /// The number of samples `d_rms` is over (weights the fleet's total).
    pub d_samples: u64,
}

/// The load on the shared channel, cumulative.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ChannelLoad {
    /// Run time, ns.
    pub t_ns: i64,
    /// Fraction of the channel's capacity in use (0..1).
    pub utilisation: f64,
    /// Wireless accesses so far, all robots.
    pub accesses: u64,
    /// Accesses per second of run time.
    pub accesses_per_s: f64,
    /// Collisions so far, if counted (fleet).
    pub collisions: Option<u64>,
    /// Transmissions dropped so far, if counted (fleet).
    pub drops: Option<u64>,
}

/// What is being shown; sets the number of robots, whose channels are then advertised at once.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunStart {
    /// The scenario's name.
    pub scenario: String,
    /// The triggering rule.
    pub trigger: String,
    /// `sim`, `wall` or `replay`.
    pub clock: String,
    /// Number of robots, ids `0..robots` (at most [`MAX_ROBOTS`]).
    pub robots: u32,
    /// The run's horizon, ns.
    pub horizon_ns: i64,
}

/// Tuning of a [`Viewer`].
#[derive(Clone, Debug, PartialEq)]
pub struct ViewerOptions {
    /// Events the sink queue holds before it drops (default 65 536).
    pub queue_capacity: usize,
    /// How often paths, tracks, counters and the load are published (default 100 ms).
    pub publish_period: Duration,
    /// Points kept of each decimated path (default 2000).
    pub path_points: usize,
    /// Updates kept per robot for clients that join late (default 20 000).
    pub update_history: usize,
    /// Messages queued per client before its oldest data messages are dropped (default 1024,
    /// the SDK's).
    pub client_backlog: usize,
    /// The server's name, shown by Foxglove.
    pub name: String,
}

impl Default for ViewerOptions {
    fn default() -> Self {
        Self {
            queue_capacity: 65_536,
            publish_period: Duration::from_millis(100),
            path_points: 2000,
            update_history: 20_000,
            client_backlog: 1024,
            name: "stc".into(),
        }
    }
}

/// What the sink hands to the viewer's thread.
#[derive(Debug)]
pub(crate) enum Event {
    Run(Box<RunStart>),
    Pose(u32, PoseSample),
    Update(u32, Update),
    Counters(u32, RobotCounters),
    Load(ChannelLoad),
    /// A client subscribed to a channel: send it what it missed.
    Snapshot(foxglove::SinkId, String),
    /// Publish everything pending now, then answer.
    Flush(SyncSender<()>),
}

/// Shared counters of the sink and the viewer's thread.
#[derive(Debug, Default)]
pub(crate) struct Stats {
    pub(crate) events: AtomicU64,
    pub(crate) dropped: AtomicU64,
    pub(crate) rejected: AtomicU64,
    pub(crate) subscriptions: AtomicU64,
    pub(crate) clients: AtomicU64,
}

/// Feeds a [`Viewer`]. Cheap to clone, `Send + Sync`; every method returns at once.
///
/// Each method returns `true` if the event was queued, `false` if it was dropped because the
/// queue was full or the viewer is gone.
#[derive(Clone, Debug)]
pub struct ViewerSink {
    tx: SyncSender<Event>,
    stats: Arc<Stats>,
}

impl ViewerSink {
    fn send(&self, event: Event) -> bool {
        match self.tx.try_send(event) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.stats.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Starts a run: its name, rule, clock and number of robots.
    pub fn run(&self, run: RunStart) -> bool {
        self.send(Event::Run(Box::new(run)))
    }

    /// Robot `robot`'s pose and reference at one instant.
    pub fn pose(&self, robot: u32, sample: PoseSample) -> bool {
        self.send(Event::Pose(robot, sample))
    }

    /// An update of robot `robot`.
    pub fn update(&self, robot: u32, update: Update) -> bool {
        self.send(Event::Update(robot, update))
    }

    /// Robot `robot`'s counters so far.
    pub fn counters(&self, robot: u32, counters: RobotCounters) -> bool {
        self.send(Event::Counters(robot, counters))
    }

    /// The channel's load so far.
    pub fn channel_load(&self, load: ChannelLoad) -> bool {
        self.send(Event::Load(load))
    }

    /// Events dropped so far because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.stats.dropped.load(Ordering::Relaxed)
    }
}

/// Tells the viewer's thread when a client subscribes, so that it can send what was missed.
struct Listener {
    tx: SyncSender<Event>,
    stats: Arc<Stats>,
}

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        self.stats.subscriptions.fetch_add(1, Ordering::Relaxed);
        if let Some(sink) = client.sink_id() {
            // Never wait in the SDK's poll loop: a full queue loses this client's catch-up only.
            let _ = self
                .tx
                .try_send(Event::Snapshot(sink, channel.topic().to_string()));
        }
    }

    fn on_unsubscribe(&self, _client: Client, _channel: ChannelView) {
        let _ = self
            .stats
            .subscriptions
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1));
    }

    fn on_client_connect(&self) {
        self.stats.clients.fetch_add(1, Ordering::Relaxed);
    }

    fn on_client_disconnect(&self) {
        let _ = self
            .stats
            .clients
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1));
    }
}

/// The running viewer: the server on its address, the page, and the thread that publishes.
///
/// Dropping it stops the server and the thread.
pub struct Viewer {
    addr: SocketAddr,
    sink: ViewerSink,
    stats: Arc<Stats>,
    server: Option<WebSocketServerHandle>,
    feed: Option<JoinHandle<()>>,
    runtime: Option<tokio::runtime::Runtime>,
    _context: Arc<Context>,
}

impl std::fmt::Debug for Viewer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viewer")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

impl Viewer {
    /// Binds `addr` (port 0 picks a free one) and starts serving, with the default options.
    pub fn bind(addr: SocketAddr) -> Result<Viewer, ViewerError> {
        Self::bind_with(addr, ViewerOptions::default())
    }

    /// Binds `addr` and starts serving.
    ///
    /// The address is bound first, so that a port in use or an address of no interface is
    /// [`ViewerError::Bind`] before any thread or runtime starts.
    pub fn bind_with(addr: SocketAddr, options: ViewerOptions) -> Result<Viewer, ViewerError> {
        let listener =
            std::net::TcpListener::bind(addr).map_err(|source| ViewerError::Bind { addr, source })?;
        Self::from_listener(listener, options)
    }

    /// Serves on a socket already bound and listening (e.g. bound by a launcher before it
    /// started anything, and handed to this process), with `options`.
    pub fn from_listener(
        listener: std::net::TcpListener,
        options: ViewerOptions,
    ) -> Result<Viewer, ViewerError> {
        let unknown = SocketAddr::from(([0, 0, 0, 0], 0));
        let local = listener.local_addr().map_err(|source| ViewerError::Bind {
            addr: unknown,
            source,
        })?;
        let addr = local;
        listener
            .set_nonblocking(true)
            .map_err(|source| ViewerError::Bind { addr, source })?;

        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("stc-viewer-io")
            .enable_all()
            .build()
            .map_err(|e| ViewerError::Start(format!("tokio runtime: {e}")))?;

        let (tx, rx) = sync_channel(options.queue_capacity.max(1));
        let stats = Arc::new(Stats::default());
        let context = Context::new();

        // The SDK's server listens on a loopback port of its own; the front door on `addr`
        // serves the page and hands every WebSocket upgrade to it, bytes untouched.
        let server = context
            .websocket_server()
            .name(options.name.clone())
            .bind("127.0.0.1", 0)
            .message_backlog_size(options.client_backlog.max(1))
            .listener(Arc::new(Listener {
                tx: tx.clone(),
                stats: stats.clone(),
            }))
            .tokio_runtime(runtime.handle());
        let server = runtime
            .block_on(server.start())
            .map_err(|e| ViewerError::Start(format!("Foxglove WebSocket server: {e}")))?;
        let ws_addr = SocketAddr::from(([127, 0, 0, 1], server.port()));

        {
            let _guard = runtime.enter();
            let listener = tokio::net::TcpListener::from_std(listener)
                .map_err(|source| ViewerError::Bind { addr, source })?;
            runtime.spawn(front::serve(listener, ws_addr));
        }

        let feed = feed::Feed::new(context.clone(), options, stats.clone());
        let feed = std::thread::Builder::new()
            .name("stc-viewer-feed".into())
            .spawn(move || feed.run(rx))
            .map_err(|e| ViewerError::Start(format!("feed thread: {e}")))?;

        tracing::info!(%local, "viewer: Foxglove WebSocket and page on http://{local}/");
        Ok(Viewer {
            addr: local,
            sink: ViewerSink {
                tx,
                stats: stats.clone(),
            },
            stats,
            server: Some(server),
            feed: Some(feed),
            runtime: Some(runtime),
            _context: context,
        })
    }

    /// The address served (with the port the system chose for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// A sink feeding this viewer.
    pub fn sink(&self) -> ViewerSink {
        self.sink.clone()
    }

    /// Clients connected now.
    pub fn client_count(&self) -> u64 {
        self.stats.clients.load(Ordering::Relaxed)
    }

    /// The viewer's accounting so far (as on `/viewer/stats`).
    pub fn stats(&self) -> messages::ViewerStatsMessage {
        messages::ViewerStatsMessage {
            events: self.stats.events.load(Ordering::Relaxed),
            dropped: self.stats.dropped.load(Ordering::Relaxed),
            rejected: self.stats.rejected.load(Ordering::Relaxed),
            clients: self.stats.clients.load(Ordering::Relaxed),
        }
    }

    /// Channel subscriptions held by clients now.
    pub fn subscription_count(&self) -> u64 {
        self.stats.subscriptions.load(Ordering::Relaxed)
    }

    /// Publishes everything queued so far (counters, paths, load) now, waiting for the viewer's
    /// thread (at most 5 s). For the end of a run; not for the feeder's hot path.
    pub fn flush(&self) {
        let (done_tx, done_rx) = sync_channel(1);
        // Waits for room: the flush must not be dropped.
        if self.sink.tx.send(Event::Flush(done_tx)).is_ok() {
            let _ = done_rx.recv_timeout(Duration::from_secs(5));
        }
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        // The feed thread ends when every sender is gone; the sink clones held elsewhere keep
        // it alive until they are dropped too, so it is detached rather than joined.
        drop(self.feed.take());
        if let Some(server) = self.server.take() {
            drop(server.stop());
        }
        if let Some(runtime) = self.runtime.take() {
            runtime.shutdown_timeout(Duration::from_secs(1));
        }
    }
}

pub(crate) type EventReceiver = Receiver<Event>;
