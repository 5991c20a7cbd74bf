//! A thin wrapper over a Zenoh session, TCP only: open from `--listen tcp/ADDR:PORT` or
//! `--connect tcp/HOST:PORT` within a bounded time, put and subscribe wire frames with an
//! incoming queue per subscription and one wake hook for the whole link, liveliness tokens to
//! tell that the peer host disappeared, the handshake and the clock exchange.
//!
//! Zenoh runs its own threads; every callback here only stamps the arrival, copies the bytes
//! into a bounded queue and calls the wake hook (answers to handshakes and clock pings are the
//! exception: they are sent from the callback, so that their timing does not depend on the
//! consumer's event loop).
//!
//! Why this file is long: the Zenoh session wrapper (connect, subscribe, publish, liveliness,
//! handshake, clock exchange) is one type.

use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::clock::{ClockSample, LinkClock, OffsetEstimate, OffsetEstimator};
use crate::handshake::{CentreHandshake, HandshakeError, HelloOutcome, Joined, RobotHandshake};
use crate::keys::Keys;
use crate::seq::SequenceChecker;
use crate::wire::{self, ClockPong, Envelope, Message, WireError, NO_ROBOT};

/// Called (from a Zenoh thread) after anything arrives: connect it to whatever wakes the
/// consumer's event loop, e.g. an iceoryx2 notifier that a WaitSet listens to.
pub type WakeHook = Arc<dyn Fn() + Send + Sync + 'static>;

/// Frames waiting in one subscription's queue before further ones are dropped (and counted;
/// the stream's sequence numbers then show the gap).
pub const QUEUE_CAPACITY: usize = 4096;

/// Which side of the TCP connection this host is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndpointMode {
    /// Accept connections (the centre).
    Listen,
    /// Connect to a listening peer (a robot host).
    Connect,
}

/// A validated `tcp/HOST:PORT` endpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    mode: EndpointMode,
    locator: String,
}

/// Why an endpoint string was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid endpoint {given:?}: {reason} (expected tcp/HOST:PORT, e.g. tcp/127.0.0.1:7447)")]
pub struct EndpointError {
    /// What was given.
    pub given: String,
    /// What is wrong with it.
    pub reason: &'static str,
}

impl Endpoint {
    /// An endpoint to listen on: `tcp/ADDR:PORT` with an IP address (`0.0.0.0`, `[::]`, …).
    pub fn listen(s: &str) -> Result<Self, EndpointError> {
        Self::parse(EndpointMode::Listen, s)
    }

    /// An endpoint to connect to: `tcp/HOST:PORT` with an IP address or a host name.
    pub fn connect(s: &str) -> Result<Self, EndpointError> {
        Self::parse(EndpointMode::Connect, s)
    }

    fn parse(mode: EndpointMode, s: &str) -> Result<Self, EndpointError> {
        let err = |reason| EndpointError {
            given: s.to_string(),
            reason,
        };
        let Some(addr) = s.strip_prefix("tcp/") else {
            return Err(err("only TCP is supported: the endpoint must start with tcp/"));
        };
        if addr.contains(['?', '#', '/', ' ']) {
            return Err(err("no path, parameters or configuration after HOST:PORT"));
        }
        let Some((host, port)) = addr.rsplit_once(':') else {
            return Err(err("missing :PORT"));
        };
        let port: u16 = port
            .parse()
            .map_err(|_| err("PORT must be a number from 1 to 65535"))?;
        if port == 0 {
            return Err(err("PORT must be a number from 1 to 65535"));
        }
        let bare = host.strip_prefix('[').and_then(|h| h.strip_suffix(']'));
        match bare {
            Some(v6) => {
                if !matches!(v6.parse::<IpAddr>(), Ok(IpAddr::V6(_))) {
                    return Err(err("[...] must hold an IPv6 address"));
                }
            }
            None => {
                if host.is_empty() {
                    return Err(err("missing HOST"));
                }
                let is_ip = host.parse::<IpAddr>().is_ok();
                if host.contains(':') {
                    return Err(err("an IPv6 address must be in brackets: tcp/[ADDR]:PORT"));
                }
                if mode == EndpointMode::Listen && !is_ip {
                    return Err(err(
                        "a listen address must be an IP address (0.0.0.0 for every interface)",
                    ));
                }
                let hostname_ok = host
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '.'));
                if !is_ip && !hostname_ok {
                    return Err(err("HOST must be an IP address or a host name"));
                }
            }
        }
        Ok(Self {
            mode,
            locator: s.to_string(),
        })
    }

    /// Listen or connect.
    pub fn mode(&self) -> EndpointMode {
        self.mode
    }

    /// The Zenoh locator, `tcp/HOST:PORT`.
    pub fn locator(&self) -> &str {
        &self.locator
    }

    /// The listen endpoint `tcp/127.0.0.1:PORT` of a socket address (tests, benches).
    pub fn listen_on(addr: SocketAddr) -> Self {
        Self {
            mode: EndpointMode::Listen,
            locator: format!("tcp/{addr}"),
        }
    }

    /// The connect endpoint of a socket address (tests, benches).
    pub fn connect_to(addr: SocketAddr) -> Self {
        Self {
            mode: EndpointMode::Connect,
            locator: format!("tcp/{addr}"),
        }
    }
}

/// How to open the link.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkConfig {
    /// Where to listen or connect.
    pub endpoint: Endpoint,
    /// A connecting side gives up after this long (retrying meanwhile); the listening side
    /// fails at once if it cannot bind.
    pub connect_timeout: Duration,
    /// The transport lease: a peer that sent nothing (not even a keep-alive, 4 per lease) for
    /// this long is taken as gone; its liveliness tokens disappear.
    pub lease: Duration,
}

impl LinkConfig {
    /// Defaults: connect within 5 s, lease 2 s.
    pub fn new(endpoint: Endpoint) -> Self {
        Self {
            endpoint,
            connect_timeout: Duration::from_secs(5),
            lease: Duration::from_secs(2),
        }
    }

    /// The Zenoh configuration: peer mode, the one TCP endpoint, no multicast or gossip
    /// scouting (nothing but the given endpoint is ever contacted), bounded connect, the lease.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, LinkError> {
        use serde_json::json;
        let ms = |d: Duration| d.as_millis().min(i64::MAX as u128) as i64;
        let endpoint = [self.endpoint.locator()];
        let none: [&str; 0] = [];
        let (listen, connect) = match self.endpoint.mode() {
            EndpointMode::Listen => (json!(endpoint), json!(none)),
            EndpointMode::Connect => (json!(none), json!(endpoint)),
        };
        let settings = [
            ("mode", json!("peer")),
            ("listen/endpoints", listen),
            ("listen/timeout_ms", json!(0)),
            ("listen/exit_on_failure", json!(true)),
            ("connect/endpoints", connect),
            ("connect/timeout_ms", json!(ms(self.connect_timeout).max(1))),
            ("connect/exit_on_failure", json!(true)),
            (
                "connect/retry",
                json!({"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}),
            ),
            ("scouting/multicast/enabled", json!(false)),
            ("scouting/gossip/enabled", json!(false)),
            (
                "transport/unicast/open_timeout",
                json!(ms(self.connect_timeout).max(1)),
            ),
            ("transport/link/tx/lease", json!(ms(self.lease).max(1))),
            ("transport/link/tx/keep_alive", json!(4)),
        ];
        let mut config = zenoh::Config::default();
        for (key, value) in settings {
            config
                .insert_json5(key, &value.to_string())
                .map_err(|e| LinkError::Zenoh {
                    operation: "configure",
                    key: key.to_string(),
                    detail: e.to_string(),
                })?;
        }
        Ok(config)
    }
}

/// A link failure.
#[derive(Debug, Clone, thiserror::Error)]
pub enum LinkError {
    /// Nothing answered at the endpoint in time.
    #[error("could not reach a peer at {endpoint} within {timeout_ms} ms: {detail}")]
    Unreachable {
        /// The endpoint.
        endpoint: String,
        /// The bound.
        timeout_ms: u64,
        /// Zenoh's error.
        detail: String,
    },
    /// The endpoint could not be listened on.
    #[error("could not listen on {endpoint}: {detail}")]
    Listen {
        /// The endpoint.
        endpoint: String,
        /// Zenoh's error.
        detail: String,
    },
    /// A Zenoh operation failed.
    #[error("zenoh: {operation} {key}: {detail}")]
    Zenoh {
        /// What was attempted.
        operation: &'static str,
        /// On which key expression.
        key: String,
        /// Zenoh's error.
        detail: String,
    },
    /// A frame could not be encoded.
    #[error("cannot encode a frame for {key}: {error}")]
    Encode {
        /// The key expression.
        key: String,
        /// Why.
        error: WireError,
    },
}

fn zenoh_err(operation: &'static str, key: &str, e: impl std::fmt::Display) -> LinkError {
    LinkError::Zenoh {
        operation,
        key: key.to_string(),
        detail: e.to_string(),
    }
}

/// One frame as it arrived.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Incoming {
    /// The payload.
    pub bytes: Vec<u8>,
    /// The receiver's link clock at the arrival (ns).
    pub recv_ns: i64,
}

/// A subscription to one key expression: its frames wait in a bounded queue.
pub struct Subscription {
    key: String,
    rx: Receiver<Incoming>,
    dropped: Arc<AtomicU64>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Subscription {
    /// The key expression.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// The next frame, if one is waiting.
    pub fn try_recv(&self) -> Option<Incoming> {
        self.rx.try_recv().ok()
    }

    /// The next frame, waiting at most `timeout`.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Incoming> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// Hands every waiting frame to `f`; returns how many.
    pub fn drain(&self, mut f: impl FnMut(Incoming)) -> usize {
        let mut n = 0;
        while let Ok(i) = self.rx.try_recv() {
            f(i);
            n += 1;
        }
        n
    }

    /// Frames dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A publisher of wire frames on one key expression: numbers its frames 1, 2, 3, … and stamps
/// each with the link clock just before the put.
pub struct WirePublisher {
    key: String,
    robot: u32,
    clock: LinkClock,
    /// The last sequence number used; held across the put so that numbers go out in order.
    seq: Mutex<u64>,
    publisher: zenoh::pubsub::Publisher<'static>,
}

impl WirePublisher {
    /// The key expression.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// Frames sent so far (the last sequence number).
    pub fn sent(&self) -> u64 {
        *self.seq.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Sends `message` about this publisher's robot; returns its sequence number.
    pub fn send(&self, message: &Message) -> Result<u64, LinkError> {
        self.send_with(self.robot, |_| message.clone())
            .map(|(seq, _)| seq)
    }

    /// Sends `message` about `robot`.
    pub fn send_as(&self, robot: u32, message: &Message) -> Result<u64, LinkError> {
        self.send_with(robot, |_| message.clone()).map(|(seq, _)| seq)
    }

    /// Sends the message `make(now_ns)` built at the send instant (a clock pong carries it);
    /// returns its sequence number and stamp.
    pub fn send_with(&self, robot: u32, make: impl FnOnce(i64) -> Message) -> Result<(u64, i64), LinkError> {
        let mut seq = self.seq.lock().unwrap_or_else(|p| p.into_inner());
        let now = self.clock.now_ns();
        let envelope = Envelope {
            robot,
            stream_seq: *seq + 1,
            sent_ns: now,
        };
        let bytes = wire::encode_to_vec(&envelope, &make(now)).map_err(|error| LinkError::Encode {
            key: self.key.clone(),
            error,
        })?;
        self.publisher
            .put(bytes)
            .wait()
            .map_err(|e| zenoh_err("put", &self.key, e))?;
        *seq += 1;
        Ok((*seq, now))
    }
}

/// A change of a peer's liveliness.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PeerEvent {
    /// The token appeared (or was there when the watch began).
    Alive(String),
    /// The token disappeared: the peer closed its session, died, or its host went silent for
    /// longer than the lease.
    Gone(String),
}

/// Watches liveliness tokens matching a key expression.
pub struct PeerWatch {
    rx: Receiver<PeerEvent>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl PeerWatch {
    /// The next event, if any.
    pub fn try_recv(&self) -> Option<PeerEvent> {
        self.rx.try_recv().ok()
    }

    /// The next event, waiting at most `timeout`.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<PeerEvent> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// Waits until the watched token is alive, at most `timeout`: false if it was not seen
    /// alive by then, or was seen going first. A watch declared after the peer went sees
    /// neither its token nor its going, so a peer that must be there is checked with this once.
    pub fn wait_alive(&self, timeout: Duration) -> bool {
        first_seen_alive(&self.rx, timeout)
    }
}

/// Whether the first event within `timeout` says alive. A going is final: Zenoh hands a new
/// watch the tokens it already knew from a task of its own, so a token that goes just as the
/// watch is declared can be reported gone and then, stale, alive (seen under load: a robot
/// host that took the stale report for the centre and waited for its run forever).
// Public for tests/crates/link/session.rs.
#[doc(hidden)]
pub fn first_seen_alive(events: &Receiver<PeerEvent>, timeout: Duration) -> bool {
    matches!(events.recv_timeout(timeout), Ok(PeerEvent::Alive(_)))
}

/// An open link.
pub struct ZenohLink {
    session: zenoh::Session,
    clock: LinkClock,
    wake: Option<WakeHook>,
    endpoint: Endpoint,
}

impl std::fmt::Debug for ZenohLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohLink")
            .field("endpoint", &self.endpoint)
            .field("zid", &self.session.zid().to_string())
            .finish()
    }
}

impl ZenohLink {
    /// Opens the link. A connecting side that reaches no peer within `connect_timeout` gets
    /// [`LinkError::Unreachable`] (Zenoh's own bound, backed by a watchdog of one more second
    /// in case Zenoh itself hangs); a listening side that cannot bind gets
    /// [`LinkError::Listen`] at once.
    pub fn open(config: &LinkConfig, wake: Option<WakeHook>) -> Result<Self, LinkError> {
        let zconfig = config.zenoh_config()?;
        let endpoint = config.endpoint.clone();
        let (tx, rx) = mpsc::channel();
        std::thread::Builder::new()
            .name("stc-link-open".into())
            .spawn(move || {
                let _ = tx.send(zenoh::open(zconfig).wait().map_err(|e| e.to_string()));
            })
            .map_err(|e| zenoh_err("spawn the opening thread", "", e))?;
        let bound = config.connect_timeout + Duration::from_secs(1);
        let timeout_ms = config.connect_timeout.as_millis() as u64;
        let failed = |detail: String| match endpoint.mode() {
            EndpointMode::Connect => LinkError::Unreachable {
                endpoint: endpoint.locator().to_string(),
                timeout_ms,
                detail,
            },
            EndpointMode::Listen => LinkError::Listen {
                endpoint: endpoint.locator().to_string(),
                detail,
            },
        };
        let session = match rx.recv_timeout(bound) {
            Ok(Ok(s)) => s,
            Ok(Err(detail)) => return Err(failed(detail)),
            Err(_) => return Err(failed(format!("no answer within {} ms", bound.as_millis()))),
        };
        tracing::info!(endpoint = endpoint.locator(), zid = %session.zid(), "link open");
        Ok(Self {
            session,
            clock: LinkClock::new(),
            wake,
            endpoint,
        })
    }

    /// Closes the session: the peer sees this host's liveliness tokens disappear at once.
    pub fn close(self) -> Result<(), LinkError> {
        self.session
            .close()
            .wait()
            .map_err(|e| zenoh_err("close the session", "", e))
    }

    /// The underlying Zenoh session.
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// This host's link clock (stamps every frame sent and every arrival).
    pub fn clock(&self) -> LinkClock {
        self.clock
    }

    /// The endpoint.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// Number of peers connected now.
    pub fn peer_count(&self) -> usize {
        self.session.info().peers_zid().wait().count()
    }

    fn wake(&self) -> impl Fn() + Send + Sync + 'static {
        let hook = self.wake.clone();
        move || {
            if let Some(h) = &hook {
                h()
            }
        }
    }

    /// A publisher of frames about `robot` ([`NO_ROBOT`] for none) on `key`: reliable,
    /// blocking on congestion (never dropped), express (not batched), one priority for every
    /// key so that one sender's frames keep their order across keys.
    pub fn publisher(&self, key: &str, robot: u32) -> Result<WirePublisher, LinkError> {
        let publisher = self
            .session
            .declare_publisher(key.to_string())
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .express(true)
            .wait()
            .map_err(|e| zenoh_err("declare publisher", key, e))?;
        Ok(WirePublisher {
            key: key.to_string(),
            robot,
            clock: self.clock,
            seq: Mutex::new(0),
            publisher,
        })
    }

    fn raw_subscriber(
        &self,
        key: &str,
        on_frame: impl Fn(Incoming) + Send + Sync + 'static,
    ) -> Result<zenoh::pubsub::Subscriber<()>, LinkError> {
        let clock = self.clock;
        self.session
            .declare_subscriber(key.to_string())
            .callback(move |sample| {
                let recv_ns = clock.now_ns();
                on_frame(Incoming {
                    bytes: sample.payload().to_bytes().into_owned(),
                    recv_ns,
                })
            })
            .wait()
            .map_err(|e| zenoh_err("declare subscriber", key, e))
    }

    /// Subscribes to `key`: every frame is stamped on arrival, queued, and the wake hook runs.
    pub fn subscribe(&self, key: &str) -> Result<Subscription, LinkError> {
        let (tx, rx) = mpsc::sync_channel::<Incoming>(QUEUE_CAPACITY);
        let dropped = Arc::new(AtomicU64::new(0));
        let d = dropped.clone();
        let wake = self.wake();
        let subscriber = self.raw_subscriber(key, move |incoming| {
            if let Err(TrySendError::Full(_)) = tx.try_send(incoming) {
                d.fetch_add(1, Ordering::Relaxed);
            }
            wake();
        })?;
        Ok(Subscription {
            key: key.to_string(),
            rx,
            dropped,
            _subscriber: subscriber,
        })
    }

    /// Declares this host alive on `key` until the token is dropped (or the session ends).
    pub fn declare_alive(&self, key: &str) -> Result<zenoh::liveliness::LivelinessToken, LinkError> {
        self.session
            .liveliness()
            .declare_token(key.to_string())
            .wait()
            .map_err(|e| zenoh_err("declare liveliness token", key, e))
    }

    /// Watches the liveliness tokens matching `key` (those alive now are reported first).
    pub fn watch_peer(&self, key: &str) -> Result<PeerWatch, LinkError> {
        let (tx, rx) = mpsc::channel();
        let wake = self.wake();
        let subscriber = self
            .session
            .liveliness()
            .declare_subscriber(key.to_string())
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_string();
                let event = match sample.kind() {
                    SampleKind::Put => PeerEvent::Alive(key),
                    SampleKind::Delete => PeerEvent::Gone(key),
                };
                let _ = tx.send(event);
                wake();
            })
            .wait()
            .map_err(|e| zenoh_err("declare liveliness subscriber", key, e))?;
        Ok(PeerWatch {
            rx,
            _subscriber: subscriber,
        })
    }

    /// Waits until a liveliness token matching `key` is alive, at most `timeout`.
    pub fn wait_alive(&self, key: &str, timeout: Duration) -> Result<bool, LinkError> {
        Ok(self.watch_peer(key)?.wait_alive(timeout))
    }

    /// The centre's side of the handshake: answers every hello on `stc/<run>/hello` from a
    /// Zenoh thread for as long as the returned server lives (so a robot whose welcome was
    /// lost is answered again), and reports the outcomes.
    pub fn serve_handshake(
        &self,
        keys: &Keys,
        handshake: CentreHandshake,
    ) -> Result<HandshakeServer, LinkError> {
        let welcome = Arc::new(self.publisher(&keys.welcome(), NO_ROBOT)?);
        let state = Arc::new(Mutex::new(handshake));
        let (tx, rx) = mpsc::channel();
        let wake = self.wake();
        let s = state.clone();
        let subscriber = self.raw_subscriber(&keys.hello(), move |incoming| {
            let answered = s
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .on_hello(&incoming.bytes);
            let Some((answers, outcome)) = answered else {
                let _ = tx.send(ServerEvent::Malformed);
                wake();
                return;
            };
            for (envelope, w) in answers {
                if let Err(e) = welcome.send_as(envelope.robot, &Message::Welcome(w)) {
                    tracing::warn!("handshake: cannot answer a hello: {e}");
                }
            }
            let _ = tx.send(ServerEvent::Hello(outcome));
            wake();
        })?;
        Ok(HandshakeServer {
            state,
            rx,
            _subscriber: subscriber,
        })
    }

    /// The robot host's side of the handshake: sends the hello every 100 ms until every robot
    /// is welcomed, the centre refuses, or `timeout` passes.
    pub fn join(
        &self,
        keys: &Keys,
        mut handshake: RobotHandshake,
        timeout: Duration,
    ) -> Result<Vec<Joined>, HandshakeError> {
        let link = |e: LinkError| HandshakeError::Link(e.to_string());
        let welcomes = self.subscribe(&keys.welcome()).map_err(link)?;
        let hello = self.publisher(&keys.hello(), NO_ROBOT).map_err(link)?;
        let start = Instant::now();
        let deadline = start + timeout;
        let retry = Duration::from_millis(100);
        loop {
            hello
                .send(&Message::Hello(handshake.hello().clone()))
                .map_err(link)?;
            let until = (Instant::now() + retry).min(deadline);
            while let Some(incoming) = welcomes.recv_timeout(until.saturating_duration_since(Instant::now()))
            {
                handshake.on_welcome(&incoming.bytes)?;
                if handshake.is_complete() {
                    return Ok(handshake.joined());
                }
            }
            if Instant::now() >= deadline {
                let joined: Vec<u32> = handshake.joined().iter().map(|j| j.robot).collect();
                return Err(HandshakeError::Timeout {
                    waited_ms: start.elapsed().as_millis() as u64,
                    missing: format!(
                        "no welcome from the centre for robots {:?} (welcomed: {joined:?})",
                        handshake.hello().robots
                    ),
                });
            }
        }
    }

    /// The clock exchange over one pair of keys: frames go out on `out_key`, come in on
    /// `in_key`. Pings that arrive are answered at once (from the Zenoh thread); with
    /// `ping_every`, a thread sends a ping at that period and the pongs feed an
    /// [`OffsetEstimator`] (peer clock − this host's).
    pub fn clock_exchange(
        &self,
        robot: u32,
        out_key: &str,
        in_key: &str,
        ping_every: Option<Duration>,
    ) -> Result<ClockExchange, LinkError> {
        let out = Arc::new(self.publisher(out_key, robot)?);
        let estimator = Arc::new(Mutex::new(OffsetEstimator::default()));
        let refused = Arc::new(AtomicU64::new(0));
        let checker = Mutex::new(SequenceChecker::new());
        let (o, e, r) = (out.clone(), estimator.clone(), refused.clone());
        let wake = self.wake();
        let subscriber = self.raw_subscriber(in_key, move |incoming| {
            let frame = match wire::decode(&incoming.bytes) {
                Ok(f)
                    if checker
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .check(f.envelope.stream_seq)
                        .is_accepted() =>
                {
                    f
                }
                _ => {
                    r.fetch_add(1, Ordering::Relaxed);
                    return;
                }
            };
            match frame.message {
                Message::ClockPing(p) => {
                    let answer = o.send_with(robot, |t3| {
                        Message::ClockPong(ClockPong {
                            ping_seq: frame.envelope.stream_seq,
                            t1_ns: p.t1_ns,
                            t2_ns: incoming.recv_ns,
                            t3_ns: t3,
                        })
                    });
                    if let Err(err) = answer {
                        tracing::warn!("clock: cannot answer a ping: {err}");
                    }
                }
                Message::ClockPong(p) => {
                    let sample = ClockSample {
                        t1: p.t1_ns,
                        t2: p.t2_ns,
                        t3: p.t3_ns,
                        t4: incoming.recv_ns,
                    };
                    if e.lock().unwrap_or_else(|p| p.into_inner()).add(sample).is_err() {
                        r.fetch_add(1, Ordering::Relaxed);
                    }
                    wake();
                }
                _ => {
                    r.fetch_add(1, Ordering::Relaxed);
                }
            }
        })?;
        let stop = Arc::new(AtomicBool::new(false));
        let pinger = match ping_every {
            Some(period) => {
                let (out, stop) = (out.clone(), stop.clone());
                let thread = std::thread::Builder::new()
                    .name("stc-link-clock".into())
                    .spawn(move || {
                        let mut next = Instant::now();
                        while !stop.load(Ordering::Relaxed) {
                            if let Err(e) =
                                out.send_with(robot, |t1| Message::ClockPing(wire::ClockPing { t1_ns: t1 }))
                            {
                                tracing::warn!("clock: cannot send a ping: {e}");
                            }
                            next += period;
                            // Sleep in short steps so that dropping the exchange is prompt.
                            while !stop.load(Ordering::Relaxed) && Instant::now() < next {
                                let left = next.saturating_duration_since(Instant::now());
                                std::thread::sleep(left.min(Duration::from_millis(20)));
                            }
                        }
                    })
                    .map_err(|e| zenoh_err("spawn the clock thread", out_key, e))?;
                Some(thread)
            }
            None => None,
        };
        Ok(ClockExchange {
            estimator,
            refused,
            stop,
            pinger,
            _subscriber: subscriber,
        })
    }
}

/// What the handshake server saw.
#[derive(Debug, Clone, PartialEq)]
pub enum ServerEvent {
    /// A hello and what came of it.
    Hello(HelloOutcome),
    /// Bytes on the hello key that are no hello of any version (ignored).
    Malformed,
}

/// The centre's handshake, answering hellos from a Zenoh thread while it lives.
pub struct HandshakeServer {
    state: Arc<Mutex<CentreHandshake>>,
    rx: Receiver<ServerEvent>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl HandshakeServer {
    /// True when every robot of the run has joined.
    pub fn is_complete(&self) -> bool {
        self.state.lock().unwrap_or_else(|p| p.into_inner()).is_complete()
    }

    /// The next event, if any.
    pub fn try_event(&self) -> Option<ServerEvent> {
        self.rx.try_recv().ok()
    }

    /// Waits until every robot has joined; the first refused hello (another scenario, clock,
    /// wire version, an unknown or doubly claimed robot) is the error, as is the timeout.
    pub fn wait_complete(&self, timeout: Duration) -> Result<(), HandshakeError> {
        let start = Instant::now();
        let deadline = start + timeout;
        loop {
            if self.is_complete() {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left) {
                Ok(ServerEvent::Hello(HelloOutcome::Refused(e))) => return Err(e),
                Ok(_) => {}
                Err(_) => {
                    if self.is_complete() {
                        return Ok(());
                    }
                    let missing = self.state.lock().unwrap_or_else(|p| p.into_inner()).missing();
                    return Err(HandshakeError::Timeout {
                        waited_ms: start.elapsed().as_millis() as u64,
                        missing: format!("no hello from robots {missing:?}"),
                    });
                }
            }
        }
    }
}

/// One side of the clock exchange.
pub struct ClockExchange {
    estimator: Arc<Mutex<OffsetEstimator>>,
    refused: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    pinger: Option<std::thread::JoinHandle<()>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl ClockExchange {
    /// The current estimate of the peer's clock − this host's, if a pong came back.
    pub fn estimate(&self) -> Option<OffsetEstimate> {
        self.estimator
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .estimate()
    }

    /// The round trips of the last exchanges (ns), oldest first: the link's own, between the
    /// two bridges.
    pub fn round_trips(&self) -> Vec<i64> {
        self.estimator
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .round_trips()
    }

    /// Frames refused (malformed, out of sequence, impossible timestamps, wrong kind).
    pub fn refused(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }
}

impl Drop for ClockExchange {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.pinger.take() {
            let _ = t.join();
        }
    }
}
