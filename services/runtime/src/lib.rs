//! # stc-runtime — what every service process shares
//!
//! A service is a [`Task`]: pure step logic that is handed one [`Input`] at a time with the
//! run time, and publishes through an [`Outbox`]. The one [runner](run) owns everything else —
//! the iceoryx2 node and ports, the reactor, the clock (lockstep simulated time or the wall
//! clock), the lifecycle with the launcher (Ready, Start, Finish, Stop, Done), restarts
//! (`--rejoin` and `Rejoined`), the contract check of every message received and the count of
//! those refused, and the status. Which ports a process opens comes from the run's process
//! [graph], declared once as data and instantiated per run; the launcher spawns and
//! supervises the same graph. A service's `main` is therefore one call:
//!
//! ```text
//! stc_runtime::run(ServiceId::Controller, args, |ctx| Ok(ControllerTask::new(ctx)))
//! ```
//!
//! Underneath, the building blocks (also used by the launcher, the benchmarks and the tests):
//!
//! * [`Runtime`]: a node (configuration built in code, quiet logging, dead-node cleanup) in
//!   one run's name space, and the typed ports opened through `ipc-types`;
//! * [`TopicPublisher`] / [`TopicSubscriber`] for fixed-size messages, [`SlicePublisher`] /
//!   [`SliceSubscriber`] for header + slice messages: publishers number (`header.seq`), send,
//!   notify and count; subscribers drain and count;
//! * [`Reactor`]: waits on several subscribers at once (an iceoryx2 `WaitSet` over their
//!   listeners), with timeouts, deadlines to the microsecond ([`Timer`]) and SIGINT/SIGTERM
//!   handling;
//! * [`Runtime::wait_for_subscribers`] / [`Runtime::wait_for_publishers`]: the start-up
//!   handshake that makes sure a port is connected to its expected peers before a run starts.

#![warn(missing_docs)]

pub mod args;
pub mod graph;
mod node;
mod ports;
mod reactor;
pub mod runner;
pub mod task;
pub mod timer;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::prelude::*;
pub use ipc_types;
use ipc_types::{FixedMessage, Header, Namespace, ServiceId, ServiceState, SliceHeader, Status, Svc};

pub use args::{ClockMode, DelayBound, ServiceArgs};
pub use graph::{Graph, Process, RunShape, ServiceSpec, SERVICES};
pub use node::{
    cleanup_dead_nodes, create_node, iceoryx_config, iceoryx_level_for_filter, init_logging,
    set_iceoryx_log_level, CleanupReport, DEFAULT_ICEORYX_LOG_LEVEL, DEFAULT_LOG_FILTER, ICEORYX_ROOT,
};
pub use ports::{
    Attachable, Connectable, Counters, PublisherPort, SlicePublisher, SliceSample, SliceSubscriber,
    SubscriberPort, TopicPublisher, TopicSubscriber,
};
pub use reactor::{AttachmentKey, Reactor, ReadySet, Wake};
pub use runner::{exit_on_error, run, Context};
pub use task::{Input, Msg, Outbox, Rejoin, Task, TaskError};
pub use timer::Timer;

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
pub type PlanPublisher = SlicePublisher<ipc_types::PlanHeader>;
/// Subscriber of the plan topic.
pub type PlanSubscriber = SliceSubscriber<ipc_types::PlanHeader>;
/// Publisher of the ground-truth topic.
pub type GroundTruthPublisher = SlicePublisher<ipc_types::GroundTruthHeader>;
/// Subscriber of the ground-truth topic.
pub type GroundTruthSubscriber = SliceSubscriber<ipc_types::GroundTruthHeader>;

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
        self.publisher_for(self.ns.robot_id)
    }

    /// A subscriber of `T` on `T::TOPIC`.
    pub fn subscriber<T: FixedMessage>(&self) -> Result<TopicSubscriber<T>> {
        self.subscriber_for(self.ns.robot_id)
    }

    /// A publisher of `H` + `[H::Element]` on `H::TOPIC`.
    pub fn slice_publisher<H: SliceHeader>(&self) -> Result<SlicePublisher<H>> {
        self.slice_publisher_for(self.ns.robot_id)
    }

    /// A subscriber of `H` + `[H::Element]` on `H::TOPIC`.
    pub fn slice_subscriber<H: SliceHeader>(&self) -> Result<SliceSubscriber<H>> {
        self.slice_subscriber_for(self.ns.robot_id)
    }

    /// A publisher of `T` on `T::TOPIC` of robot `robot` (the run's, for a run topic).
    pub fn publisher_for<T: FixedMessage>(&self, robot: u32) -> Result<TopicPublisher<T>> {
        TopicPublisher::<T>::open(&self.node, &self.ns.for_robot(robot), self.counters.clone())
    }

    /// A subscriber of `T` on `T::TOPIC` of robot `robot`.
    pub fn subscriber_for<T: FixedMessage>(&self, robot: u32) -> Result<TopicSubscriber<T>> {
        TopicSubscriber::<T>::open(&self.node, &self.ns.for_robot(robot), self.counters.clone())
    }

    /// A publisher of `H` + `[H::Element]` on `H::TOPIC` of robot `robot`.
    pub fn slice_publisher_for<H: SliceHeader>(&self, robot: u32) -> Result<SlicePublisher<H>> {
        SlicePublisher::<H>::open(&self.node, &self.ns.for_robot(robot), self.counters.clone())
    }

    /// A subscriber of `H` + `[H::Element]` on `H::TOPIC` of robot `robot`.
    pub fn slice_subscriber_for<H: SliceHeader>(&self, robot: u32) -> Result<SliceSubscriber<H>> {
        SliceSubscriber::<H>::open(&self.node, &self.ns.for_robot(robot), self.counters.clone())
    }

    /// A [`Status`] of `service` (process `instance`) in `state` at run time `t_ns`, with
    /// this runtime's counts and the given events.
    pub fn status(
        &self,
        service: ServiceId,
        instance: u32,
        state: ServiceState,
        t_ns: i64,
        events: [u64; ipc_types::messages::StatusEvent::COUNT],
    ) -> Status {
        Status {
            header: Header::at(t_ns),
            service: service.code(),
            state: state.code(),
            instance,
            published: self.counters.published(),
            received: self.counters.received(),
            events,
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

    /// Waits until `port` sees at least `n` peers, then connects to them (see
    /// [`wait_for_subscribers`](Self::wait_for_subscribers)).
    pub fn wait_for_peers(
        &self,
        port: &(impl Connectable + ?Sized),
        n: usize,
        timeout: Duration,
    ) -> Result<bool> {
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

/// Sets the nice value of every thread of this process (those started by libraries included;
/// the nice value is per thread on Linux). Lowering it (higher priority) needs CAP_SYS_NICE.
pub fn set_process_nice(nice: i32) -> std::io::Result<()> {
    for entry in std::fs::read_dir("/proc/self/task")? {
        let Some(tid) = entry?
            .file_name()
            .to_str()
            .and_then(|t| t.parse::<libc::id_t>().ok())
        else {
            continue;
        };
        // SAFETY: setpriority is a plain system call; a thread that exited meanwhile is ESRCH.
        if unsafe { libc::setpriority(libc::PRIO_PROCESS, tid, nice) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() != Some(libc::ESRCH) {
                return Err(e);
            }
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
