//! The one runner that owns the iceoryx2 plumbing of every service (and of the launcher), so
//! that a service is a pure step function plus a short `main`.
//!
//! * [`Runtime`]: a node (configuration built in code, quiet logging, dead-node cleanup) in
//!   one [`Namespace`], and the typed ports opened through `ipc-types`;
//! * [`TopicPublisher`] / [`TopicSubscriber`] for fixed-size messages, [`SlicePublisher`] /
//!   [`SliceSubscriber`] for header + slice messages: publishers number (`header.seq`), send,
//!   notify and count; subscribers drain and count;
//! * [`Reactor`]: waits on several subscribers at once (an iceoryx2 `WaitSet` over their
//!   listeners), with timeouts, sub-millisecond deadlines and SIGINT/SIGTERM handling;
//! * [`Runtime::wait_for_subscribers`]: the start-up handshake that makes sure a publisher is
//!   connected to its expected peers before a run starts.
//!
//! A service loop reads:
//!
//! ```no_run
//! use stc_runtime::{Runtime, Reactor, Wake};
//! use ipc_types::{Command, Measurement, Namespace, ServiceId};
//!
//! # fn main() -> anyhow::Result<()> {
//! stc_runtime::init_logging();
//! let rt = Runtime::for_service(ServiceId::Scheduler, Namespace::new("run1", 0)?)?;
//! let mut measurements = rt.subscriber::<Measurement>()?;
//! let mut commands = rt.publisher::<Command>()?;
//! let mut reactor = Reactor::new()?;
//! let m_key = reactor.attach(&measurements)?;
//! loop {
//!     match reactor.wait(None)? {
//!         Wake::Terminate => break,
//!         Wake::Timeout => {}
//!         Wake::Ready(ready) => {
//!             if ready.contains(m_key) {
//!                 let mut out = Vec::new();
//!                 measurements.drain(|m| out.push(Command { update_index: m.update_index, ..Default::default() }))?;
//!                 for c in out { commands.publish(c)?; }
//!             }
//!         }
//!     }
//! }
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]

mod node;
mod ports;
mod reactor;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::prelude::*;
pub use ipc_types;
use ipc_types::{FixedMessage, Header, Namespace, ServiceId, ServiceState, SliceHeader, Status, Svc};

pub use node::{
    cleanup_dead_nodes, create_node, iceoryx_config, iceoryx_level_for_filter, init_logging,
    set_iceoryx_log_level, CleanupReport, DEFAULT_ICEORYX_LOG_LEVEL, DEFAULT_LOG_FILTER,
};
pub use ports::{
    Attachable, Connectable, Counters, PublisherPort, SlicePublisher, SliceSample, SliceSubscriber,
    SubscriberPort, TopicPublisher, TopicSubscriber,
};
pub use reactor::{AttachmentKey, Reactor, ReadySet, Wake};

static TERMINATION: AtomicBool = AtomicBool::new(false);

/// True once this process has seen SIGINT or SIGTERM (through a [`Reactor`] or
/// [`Runtime::wait_for_subscribers`]). iceoryx2 reports a signal only once; this flag keeps it.
pub fn termination_requested() -> bool {
    TERMINATION.load(Ordering::Relaxed)
}

pub(crate) fn note_termination() {
    TERMINATION.store(true, Ordering::Relaxed);
}

/// The error returned when a wait is cut short by SIGINT/SIGTERM.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Terminated;

impl core::fmt::Display for Terminated {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("terminated by SIGINT/SIGTERM")
    }
}

impl std::error::Error for Terminated {}

/// Publisher of the plan topic.
pub type PlanPublisher = SlicePublisher<ipc_types::PlanHeader, ipc_types::PlanSegmentWire>;
/// Subscriber of the plan topic.
pub type PlanSubscriber = SliceSubscriber<ipc_types::PlanHeader, ipc_types::PlanSegmentWire>;
/// Publisher of the ground-truth topic.
pub type GroundTruthPublisher = SlicePublisher<ipc_types::GroundTruthHeader, ipc_types::PoseSampleWire>;
/// Subscriber of the ground-truth topic.
pub type GroundTruthSubscriber = SliceSubscriber<ipc_types::GroundTruthHeader, ipc_types::PoseSampleWire>;

/// One process's iceoryx2 node in one name space, and the factory of its ports.
#[derive(Debug)]
pub struct Runtime {
    node: Node<Svc>,
    ns: Namespace,
    counters: Counters,
}

impl Runtime {
    /// Creates the node `node_name` (see [`create_node`]) for name space `ns`.
    pub fn new(node_name: &str, ns: Namespace) -> Result<Self> {
        ns.validate()?;
        Ok(Self {
            node: create_node(node_name)?,
            ns,
            counters: Counters::new(),
        })
    }

    /// Creates the node of a service, named `stc-<service>-<run_id>-r<robot>`.
    pub fn for_service(service: ServiceId, ns: Namespace) -> Result<Self> {
        let name = Self::node_name(service.name(), &ns);
        Self::new(&name, ns)
    }

    /// The node name used for a component (`service` or e.g. `launcher`) in `ns`:
    /// `stc-<component>-<run_id>-r<robot>`, truncated to iceoryx2's 128 bytes.
    pub fn node_name(component: &str, ns: &Namespace) -> String {
        let mut name = format!("stc-{component}-{}-r{}", ns.run_id, ns.robot_id);
        name.truncate(128);
        name
    }

    /// The iceoryx2 node.
    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    /// The name space of every port created here.
    pub fn namespace(&self) -> &Namespace {
        &self.ns
    }

    /// The publish / receive counts of all ports created here.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// A publisher of `T` on `T::TOPIC`.
    pub fn publisher<T: FixedMessage>(&self) -> Result<TopicPublisher<T>> {
        TopicPublisher::open(&self.node, &self.ns, self.counters.clone())
    }

    /// A subscriber of `T` on `T::TOPIC`.
    pub fn subscriber<T: FixedMessage>(&self) -> Result<TopicSubscriber<T>> {
        TopicSubscriber::open(&self.node, &self.ns, self.counters.clone())
    }

    /// A publisher of `H` + `[H::Element]` on `H::TOPIC`.
    pub fn slice_publisher<H: SliceHeader>(&self) -> Result<SlicePublisher<H, H::Element>> {
        SlicePublisher::open(&self.node, &self.ns, self.counters.clone())
    }

    /// A subscriber of `H` + `[H::Element]` on `H::TOPIC`.
    pub fn slice_subscriber<H: SliceHeader>(&self) -> Result<SliceSubscriber<H, H::Element>> {
        SliceSubscriber::open(&self.node, &self.ns, self.counters.clone())
    }

    /// A [`Status`] of `service` in `state` at run time `t_ns`, with this runtime's counts.
    pub fn status(&self, service: ServiceId, state: ServiceState, t_ns: i64) -> Status {
        Status {
            header: Header::at(t_ns),
            service: service.code(),
            state: state.code(),
            published: self.counters.published(),
            received: self.counters.received(),
            events: [0; ipc_types::messages::StatusEvent::COUNT],
        }
    }

    /// Interval at which the connection waits re-check.
    pub const CONNECT_POLL: Duration = Duration::from_millis(1);

    /// Waits until `publisher` has at least `n` subscribers (each with its listener), then
    /// connects to them (iceoryx2 connects a publisher to later subscribers only on send or
    /// `update_connections`, and delivers history then). Returns `Ok(false)` on timeout and
    /// `Err(Terminated)` on SIGINT/SIGTERM.
    ///
    /// iceoryx2 signals no event when a subscriber appears, so this start-up handshake
    /// re-checks the service's dynamic configuration every [`CONNECT_POLL`](Self::CONNECT_POLL);
    /// it is meant for before a run, never inside the event loop (which is event-driven).
    pub fn wait_for_subscribers(
        &self,
        publisher: &impl PublisherPort,
        n: usize,
        timeout: Duration,
    ) -> Result<bool> {
        self.wait_for_peers(publisher, n, timeout)
    }

    /// Waits until `subscriber` sees at least `n` publishers, then connects to them. Needed
    /// for lossless back-pressure: until the subscriber has connected to a publisher that
    /// appeared after it, that publisher drops samples once the buffer is full instead of
    /// blocking. (A subscriber attached to a [`Reactor`] is also woken when a publisher
    /// appears, and its next drain connects; this wait makes it certain before a run.)
    /// Returns `Ok(false)` on timeout and `Err(Terminated)` on SIGINT/SIGTERM.
    pub fn wait_for_publishers(
        &self,
        subscriber: &impl SubscriberPort,
        n: usize,
        timeout: Duration,
    ) -> Result<bool> {
        self.wait_for_peers(subscriber, n, timeout)
    }

    fn wait_for_peers(&self, port: &impl Connectable, n: usize, timeout: Duration) -> Result<bool> {
        let deadline = Instant::now() + timeout;
        loop {
            if termination_requested() {
                bail!(Terminated);
            }
            if port.peer_count() >= n {
                port.update_connections()?;
                return Ok(true);
            }
            if Instant::now() >= deadline {
                return Ok(false);
            }
            match self.node.wait(Self::CONNECT_POLL) {
                Ok(()) | Err(NodeWaitFailure::Interrupt) => {}
                Err(NodeWaitFailure::TerminationRequest) => {
                    note_termination();
                    bail!(Terminated);
                }
            }
        }
    }
}

/// Sets the nice value of the calling thread only (Linux: `setpriority` on the thread id);
/// raising it (lower priority) needs no privilege.
pub fn set_thread_nice(nice: i32) -> std::io::Result<()> {
    // SAFETY: gettid and setpriority are plain system calls on the calling thread.
    unsafe {
        let tid = libc::gettid();
        if libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, nice) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Run time: nanoseconds since an origin instant (the run's start), for wall-clock mode.
#[derive(Debug, Clone, Copy)]
pub struct RunClock {
    origin: Instant,
}

impl RunClock {
    /// A clock whose run time 0 is now.
    pub fn start() -> Self {
        Self {
            origin: Instant::now(),
        }
    }

    /// A clock whose run time 0 is `origin`.
    pub fn with_origin(origin: Instant) -> Self {
        Self { origin }
    }

    /// The instant of run time 0.
    pub fn origin(&self) -> Instant {
        self.origin
    }

    /// Run time now (ns).
    pub fn now_ns(&self) -> i64 {
        self.ns_at(Instant::now())
    }

    /// Run time (ns) of an instant (negative before the origin).
    pub fn ns_at(&self, instant: Instant) -> i64 {
        if instant >= self.origin {
            (instant - self.origin).as_nanos().min(i64::MAX as u128) as i64
        } else {
            -((self.origin - instant).as_nanos().min(i64::MAX as u128) as i64)
        }
    }

    /// The instant of run time `t_ns` (clamped to the origin for negative values).
    pub fn instant_at(&self, t_ns: i64) -> Instant {
        self.origin + Duration::from_nanos(t_ns.max(0) as u64)
    }
}
