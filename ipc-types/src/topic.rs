//! Topics: service names, QoS, and the one function per topic that opens it.
//!
//! Each topic is a pair of iceoryx2 services with the same name: a publish-subscribe service
//! carrying the data, and an event service whose notifier the publisher triggers after every
//! send, so that a subscriber's listener can wake a `WaitSet` (a `Subscriber` itself cannot be
//! attached to one). iceoryx2 keys a service by name *and* messaging pattern, so both share
//! the name `stc/<run_id>/robot<id>/<topic>`.
//!
//! Why this file is long: every topic's name, scope and QoS with the one function that opens
//! it; the QoS of each topic is argued next to it.

use core::fmt;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::messages::{
    Command, ControlOutput, FixedMessage, GroundTruthHeader, Measurement, PlanHeader, PredictionMsg,
    RunControl, SliceHeader, Status, ViewHeader, Wake,
};

/// The iceoryx2 service variant used by every process: inter-process, single-threaded ports.
pub type Svc = ipc::Service;

/// Every topic of the system.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TopicId {
    /// [`Measurement`]: robot → remote centre (uplink).
    Measurement = 0,
    /// [`Command`]: scheduler → robot (downlink).
    Command = 1,
    /// [`Wake`]: scheduler → controller.
    Wake = 2,
    /// [`ControlOutput`]: controller → scheduler.
    ControlOutput = 3,
    /// [`PredictionMsg`]: scheduler → monitor.
    Prediction = 4,
    /// Plan (`PlanHeader` + `[PlanSegmentWire]`): trajectory generator → scheduler,
    /// controller, monitor.
    Plan = 5,
    /// Ground truth (`GroundTruthHeader` + `[PoseSampleWire]`): plant → monitor.
    GroundTruth = 6,
    /// [`Status`]: every service → launcher.
    Status = 7,
    /// [`RunControl`]: launcher → services.
    RunControl = 8,
    /// [`Measurement`] as the remote centre receives it over the shared medium: medium →
    /// scheduler (fleet runs; in other runs the scheduler reads [`TopicId::Measurement`]).
    MeasurementRx = 9,
    /// [`Command`] as the robot receives it over the shared medium, or a loss notice: medium
    /// → plant (fleet runs; in other runs the plant reads [`TopicId::Command`]).
    CommandRx = 10,
    /// [`MediumStep`]: every step of the shared medium, in global time order: medium →
    /// monitor.
    MediumLog = 11,
    /// The run as the live viewer shows it (`ViewHeader` + `[ViewItem]`): monitor → viewer,
    /// in watched runs only (`stc run --live`). The one topic that drops instead of blocking.
    View = 12,
    /// [`LinkDelay`]: the link's measured delay bound, centre bridge → scheduler, in split
    /// wall-clock runs with measured delay compensation only. Host-local.
    LinkDelay = 13,
}

impl TopicId {
    /// Number of topics.
    pub const COUNT: usize = 14;

    /// All topics, in index order.
    pub const ALL: [TopicId; TopicId::COUNT] = [
        TopicId::Measurement,
        TopicId::Command,
        TopicId::Wake,
        TopicId::ControlOutput,
        TopicId::Prediction,
        TopicId::Plan,
        TopicId::GroundTruth,
        TopicId::Status,
        TopicId::RunControl,
        TopicId::MeasurementRx,
        TopicId::CommandRx,
        TopicId::MediumLog,
        TopicId::View,
        TopicId::LinkDelay,
    ];

    /// The topic whose message type this topic carries: the received copies carry the sent
    /// messages' type (a message type names one home topic, [`FixedMessage::TOPIC`]).
    pub const fn message_topic(self) -> TopicId {
        match self {
            TopicId::MeasurementRx => TopicId::Measurement,
            TopicId::CommandRx => TopicId::Command,
            other => other,
        }
    }

    /// Index into per-topic arrays such as [`Status::published`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The topic of an index, if valid.
    pub fn from_index(index: usize) -> Option<Self> {
        Self::ALL.get(index).copied()
    }

    /// The last path element of the topic's service name.
    pub const fn name(self) -> &'static str {
        match self {
            TopicId::Measurement => "measurement",
            TopicId::Command => "command",
            TopicId::Wake => "wake",
            TopicId::ControlOutput => "control_output",
            TopicId::Prediction => "prediction",
            TopicId::Plan => "plan",
            TopicId::GroundTruth => "ground_truth",
            TopicId::Status => "status",
            TopicId::RunControl => "run_control",
            TopicId::MeasurementRx => "measurement_rx",
            TopicId::CommandRx => "command_rx",
            TopicId::MediumLog => "medium_log",
            TopicId::View => "view",
            TopicId::LinkDelay => "link_delay",
        }
    }

    /// Whether the topic belongs to one robot or to the whole run.
    pub const fn scope(self) -> Scope {
        match self {
            TopicId::Status | TopicId::RunControl | TopicId::MediumLog => Scope::Run,
            _ => Scope::Robot,
        }
    }

    /// The full service name in a name space: `stc/<run_id>/robot<id>/<topic>` for a robot's
    /// topics, `stc/<run_id>/run/<topic>` for the run's.
    pub fn service_name(&self, ns: &Namespace) -> String {
        match self.scope() {
            Scope::Robot => format!("{}/{}", ns.prefix(), self.name()),
            Scope::Run => format!("{}/{}", ns.run_prefix(), self.name()),
        }
    }

    /// The quality-of-service settings of this topic (the only place they are defined).
    ///
    /// A robot's topics are opened by that robot's plant, the remote centre's services, the
    /// monitor, the viewer, the launcher and a test or recorder; the run's topics (status and
    /// run control) by every process of the run, up to [`MAX_PROCESSES`].
    pub const fn qos(self) -> TopicQos {
        let base = TopicQos {
            subscriber_buffer: 256,
            history: 0,
            max_publishers: 4,
            max_subscribers: 8,
            max_nodes: 16,
            max_borrowed_samples: 2,
            max_loaned_samples: 2,
            initial_max_slice_len: 0,
            safe_overflow: false,
            backpressure: BackpressureStrategy::RetryUntilDelivered,
        };
        match self {
            // A restarted scheduler gets the measurement in flight from the link's history
            // (the plant re-delivers it on `Rejoined`; nothing is re-sent over the link).
            TopicId::Measurement => TopicQos { history: 1, ..base },
            // A late subscriber must get the latest plan / the latest status of each service.
            TopicId::Plan => TopicQos {
                history: 1,
                subscriber_buffer: 64,
                initial_max_slice_len: 64,
                ..base
            },
            // Few messages per process (Ready, Done): a small buffer keeps each publisher's
            // data segment small, which matters with one publisher per process of a fleet.
            TopicId::Status => TopicQos {
                history: 1,
                subscriber_buffer: 32,
                max_publishers: MAX_PROCESSES,
                max_subscribers: 8,
                max_nodes: MAX_PROCESSES + 4,
                ..base
            },
            TopicId::RunControl => TopicQos {
                subscriber_buffer: 32,
                max_publishers: 4,
                max_subscribers: MAX_PROCESSES,
                max_nodes: MAX_PROCESSES + 4,
                ..base
            },
            // Several steps per update of every robot, read by the passive monitor: a large
            // buffer keeps the medium from waiting for it.
            TopicId::MediumLog => TopicQos {
                subscriber_buffer: 4096,
                ..base
            },
            // A restarted scheduler gets the measurement in flight from the history.
            TopicId::MeasurementRx => TopicQos { history: 1, ..base },
            // Up to ~100 000 samples (32 B each) per message: the data segment holds
            // max_subscribers * (buffer + borrowed) + history + loaned chunks of the largest
            // size seen, so keep those counts small. The blocking back-pressure still
            // guarantees that nothing is lost.
            TopicId::GroundTruth => TopicQos {
                subscriber_buffer: 8,
                max_subscribers: 3,
                initial_max_slice_len: 1024,
                ..base
            },
            // The live viewer's feed must never hold up the monitor, and through it the loop
            // (the monitor drains the loop's topics; a blocked monitor fills their buffers and
            // their blocking back-pressure stops the loop). Safe overflow is a property of the
            // topic and back-pressure one of the publisher, so the loop's own topics cannot
            // drop for a slow viewer alone: the viewer reads this topic of its own, on which
            // the newest frame overwrites the oldest one a slow subscriber has not taken, and
            // a publish never waits (with safe overflow iceoryx2 neither retries nor blocks;
            // `DiscardData` as well, should the topic ever be opened without it). The monitor
            // publishes one frame per 20 ms of wall time, or per full frame (a sim run at
            // 40 000 updates/s fills ~70 a second), so 32 frames are ½ s of slack before the
            // viewer loses any; counters are cumulative, and the last frame, the newest, is
            // never the one dropped. Data segment: 2 × (32 + 2) + 2 chunks of 37 KB.
            TopicId::View => TopicQos {
                subscriber_buffer: 32,
                max_publishers: 2,
                max_subscribers: 2,
                max_nodes: 8,
                initial_max_slice_len: ViewHeader::MAX_ITEMS,
                safe_overflow: true,
                backpressure: BackpressureStrategy::DiscardData,
                ..base
            },
            _ => base,
        }
    }
}

impl fmt::Display for TopicId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Event ids used on every topic's event service.
///
/// Besides [`DATA`](event_ids::DATA) (sent by the publisher after each sample), iceoryx2 emits
/// the other three by itself when a publisher's notifier appears, goes away, or is found dead
/// during a dead-node cleanup. They wake a subscriber's reactor, whose drain then connects the
/// subscriber to a new publisher (iceoryx2 connects a subscriber to publishers that appeared
/// after it only on `receive` / `update_connections`; until then a publisher's blocking
/// back-pressure does not hold and a full buffer drops samples).
pub mod event_ids {
    /// A new sample was sent.
    pub const DATA: usize = 0;
    /// A publisher (its notifier) was created.
    pub const PUBLISHER_CREATED: usize = 1;
    /// A publisher (its notifier) was dropped.
    pub const PUBLISHER_DROPPED: usize = 2;
    /// A publisher's node was found dead and cleaned up.
    pub const PUBLISHER_DEAD: usize = 3;
    /// Largest event id in use.
    pub const MAX: usize = 3;
}

/// Most robots one run may have (`stc run --robots N`): sizes the run's topics.
pub const MAX_ROBOTS: usize = 64;

/// Most processes one run may have: a plant per robot, the remote centre's services, the
/// medium, the viewer and the bridge.
pub const MAX_PROCESSES: usize = MAX_ROBOTS + 8;

/// Whether a topic belongs to one robot (`stc/<run>/robot<i>/…`) or to the run (`stc/<run>/run/…`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scope {
    /// One per robot.
    Robot,
    /// One per run.
    Run,
}

/// Quality-of-service settings of one topic (see [`TopicId::qos`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicQos {
    /// Subscriber buffer (samples): the service maximum and every subscriber's size.
    pub subscriber_buffer: usize,
    /// Samples a late subscriber receives on connection.
    pub history: usize,
    /// Maximum publishers (and notifiers).
    pub max_publishers: usize,
    /// Maximum subscribers (and listeners).
    pub max_subscribers: usize,
    /// Maximum nodes that may open the service.
    pub max_nodes: usize,
    /// Samples a subscriber may hold at once.
    pub max_borrowed_samples: usize,
    /// Samples a publisher may loan at once.
    pub max_loaned_samples: usize,
    /// Slice topics: initial maximum slice length (elements); grows by powers of two.
    /// 0 for fixed-size topics.
    pub initial_max_slice_len: usize,
    /// iceoryx2's safe overflow (drop the oldest sample when full): off on every topic but
    /// [`TopicId::View`].
    pub safe_overflow: bool,
    /// What a publisher does when a subscriber's buffer is full: block until there is room
    /// (every topic but [`TopicId::View`], which never waits).
    pub backpressure: BackpressureStrategy,
}

/// Why a [`Namespace`] is invalid.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NamespaceError {
    /// The run id is empty.
    #[error("run id is empty")]
    Empty,
    /// The run id is longer than [`Namespace::MAX_RUN_ID_LEN`].
    #[error("run id is longer than {} characters", Namespace::MAX_RUN_ID_LEN)]
    TooLong,
    /// The run id contains a character other than ASCII letters, digits, `-`, `_`, `.`.
    #[error("run id {0:?} may contain only ASCII letters, digits, '-', '_' and '.'")]
    InvalidCharacter(String),
}

/// The name space of every service name: one run of one robot, so that two runs (and later a
/// fleet of robots) never collide.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Namespace {
    /// Identifies the run (ASCII letters, digits, `-`, `_`, `.`).
    pub run_id: String,
    /// Identifies the robot within the run.
    pub robot_id: u32,
}

impl Namespace {
    /// Longest accepted run id (keeps service names well under iceoryx2's 255 bytes).
    pub const MAX_RUN_ID_LEN: usize = 128;

    /// A validated name space.
    pub fn new(run_id: impl Into<String>, robot_id: u32) -> Result<Self, NamespaceError> {
        let ns = Self {
            run_id: run_id.into(),
            robot_id,
        };
        ns.validate()?;
        Ok(ns)
    }

    /// Checks the run id.
    pub fn validate(&self) -> Result<(), NamespaceError> {
        if self.run_id.is_empty() {
            return Err(NamespaceError::Empty);
        }
        if self.run_id.len() > Self::MAX_RUN_ID_LEN {
            return Err(NamespaceError::TooLong);
        }
        if !self
            .run_id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        {
            return Err(NamespaceError::InvalidCharacter(self.run_id.clone()));
        }
        Ok(())
    }

    /// `stc/<run_id>/robot<id>`: the common prefix of this robot's service names.
    pub fn prefix(&self) -> String {
        format!("stc/{}/robot{}", self.run_id, self.robot_id)
    }

    /// `stc/<run_id>/run`: the common prefix of the run's service names.
    pub fn run_prefix(&self) -> String {
        format!("stc/{}/run", self.run_id)
    }

    /// The same run, another robot.
    pub fn for_robot(&self, robot_id: u32) -> Self {
        Self {
            run_id: self.run_id.clone(),
            robot_id,
        }
    }
}

/// A failure while opening a topic or creating one of its ports.
#[derive(Debug, Clone, thiserror::Error)]
#[error("topic {topic} ({service_name}): {operation}: {detail}")]
pub struct IpcError {
    /// The topic concerned.
    pub topic: TopicId,
    /// Its full service name.
    pub service_name: String,
    /// What was attempted.
    pub operation: &'static str,
    /// iceoryx2's error, formatted.
    pub detail: String,
}

fn ipc_error(
    topic: TopicId,
    service_name: &str,
    operation: &'static str,
    detail: impl fmt::Debug,
) -> IpcError {
    IpcError {
        topic,
        service_name: service_name.to_string(),
        operation,
        detail: format!("{detail:?}"),
    }
}

fn open_event(
    node: &Node<Svc>,
    topic: TopicId,
    name: &ServiceName,
    name_str: &str,
) -> Result<EventFactory<Svc>, IpcError> {
    let qos = topic.qos();
    node.service_builder(name)
        .event()
        .max_notifiers(qos.max_publishers)
        .max_listeners(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .event_id_max_value(event_ids::MAX)
        .notifier_created_event(EventId::new(event_ids::PUBLISHER_CREATED))
        .notifier_dropped_event(EventId::new(event_ids::PUBLISHER_DROPPED))
        .notifier_dead_event(EventId::new(event_ids::PUBLISHER_DEAD))
        .open_or_create()
        .map_err(|e| ipc_error(topic, name_str, "open event service", e))
}

fn service_name(topic: TopicId, ns: &Namespace) -> Result<(ServiceName, String), IpcError> {
    let name_str = topic.service_name(ns);
    if let Err(e) = ns.validate() {
        return Err(ipc_error(topic, &name_str, "validate name space", e));
    }
    let name =
        ServiceName::new(&name_str).map_err(|e| ipc_error(topic, &name_str, "make service name", e))?;
    Ok((name, name_str))
}

/// What iceoryx2 accepts as a topic's payload: a fixed-size message, or a slice of elements.
pub trait TopicPayload: fmt::Debug + IceoryxSend + 'static {}
impl<P: fmt::Debug + IceoryxSend + ?Sized + 'static> TopicPayload for P {}

/// What iceoryx2 accepts as a topic's user header: none (`()`), or a slice message's header.
pub trait TopicUserHeader: fmt::Debug + ZeroCopySend + 'static {}
impl<U: fmt::Debug + ZeroCopySend + 'static> TopicUserHeader for U {}

/// An open topic: its publish-subscribe service, whose messages are a payload `P` after a
/// user header `U`, and its paired event service. A fixed-size message `T` is `Topic<T>`
/// (no user header); a slice message is a [`SliceTopic`]. Ports created here carry the
/// topic's QoS; what the two layouts do differently is in their `open` and `publisher`.
#[derive(Debug)]
pub struct Topic<P, U = ()>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    id: TopicId,
    name: String,
    pubsub: PubSubFactory<Svc, P, U>,
    event: EventFactory<Svc>,
}

/// An open slice topic: the header `H` followed by `[H::Element]`.
pub type SliceTopic<H> = Topic<[<H as SliceHeader>::Element], H>;

/// The publish-subscribe service builder of a topic with payload `P` and user header `U`.
type PubSubBuilder<P, U> = iceoryx2::service::builder::publish_subscribe::Builder<P, U, Svc>;

/// A publisher builder of a topic with payload `P` and user header `U`.
type PublisherBuilder<'a, P, U> =
    iceoryx2::service::port_factory::publisher::PortFactoryPublisher<'a, Svc, P, U>;

impl<T: FixedMessage> Topic<T> {
    /// Opens (or creates) the topic `T::TOPIC` in `ns` with its QoS.
    pub fn open(node: &Node<Svc>, ns: &Namespace) -> Result<Self, IpcError> {
        Self::open_as(node, ns, T::TOPIC)
    }

    /// Opens (or creates) `topic`, which carries `T` ([`TopicId::message_topic`]), in `ns`
    /// with its QoS.
    pub fn open_as(node: &Node<Svc>, ns: &Namespace, topic: TopicId) -> Result<Self, IpcError> {
        if topic.message_topic() != T::TOPIC {
            let (_, name_str) = service_name(topic, ns)?;
            return Err(ipc_error(
                topic,
                &name_str,
                "open",
                format!("{topic} does not carry {}", T::TOPIC),
            ));
        }
        Self::open_with(node, ns, topic, PubSubBuilder::<T, ()>::open_or_create)
    }

    /// A publisher with the topic's QoS (blocking back-pressure).
    pub fn publisher(&self) -> Result<Publisher<Svc, T, ()>, IpcError> {
        self.publisher_with(|builder| builder)
    }
}

impl<H: SliceHeader> SliceTopic<H> {
    /// Opens (or creates) the topic `H::TOPIC` in `ns` with its QoS.
    pub fn open(node: &Node<Svc>, ns: &Namespace) -> Result<Self, IpcError> {
        Self::open_with(
            node,
            ns,
            H::TOPIC,
            PubSubBuilder::<[H::Element], H>::open_or_create,
        )
    }

    /// A publisher with the topic's QoS: its back-pressure (blocking, but for the view),
    /// initial slice length, power-of-two growth of the data segment.
    pub fn publisher(&self) -> Result<Publisher<Svc, [H::Element], H>, IpcError> {
        let initial_len = self.id.qos().initial_max_slice_len.max(1);
        self.publisher_with(|builder| {
            builder
                .initial_max_slice_len(initial_len)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
        })
    }
}

impl<P, U> Topic<P, U>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    /// Opens `topic` in `ns` with its QoS; `open_or_create` is iceoryx2's, which differs
    /// between a fixed-size and a slice payload.
    fn open_with(
        node: &Node<Svc>,
        ns: &Namespace,
        topic: TopicId,
        open_or_create: impl FnOnce(
            PubSubBuilder<P, U>,
        )
            -> Result<PubSubFactory<Svc, P, U>, PublishSubscribeOpenOrCreateError>,
    ) -> Result<Self, IpcError> {
        let qos = topic.qos();
        let (name, name_str) = service_name(topic, ns)?;
        let builder = node
            .service_builder(&name)
            .publish_subscribe::<P>()
            .user_header::<U>()
            .enable_safe_overflow(qos.safe_overflow)
            .subscriber_max_buffer_size(qos.subscriber_buffer)
            .subscriber_max_borrowed_samples(qos.max_borrowed_samples)
            .history_size(qos.history)
            .max_publishers(qos.max_publishers)
            .max_subscribers(qos.max_subscribers)
            .max_nodes(qos.max_nodes);
        let pubsub = open_or_create(builder)
            .map_err(|e| ipc_error(topic, &name_str, "open publish-subscribe service", e))?;
        let event = open_event(node, topic, &name, &name_str)?;
        Ok(Self {
            id: topic,
            name: name_str,
            pubsub,
            event,
        })
    }

    /// A publisher with the topic's QoS and what `layout` adds for the payload's layout.
    fn publisher_with(
        &self,
        layout: impl FnOnce(PublisherBuilder<'_, P, U>) -> PublisherBuilder<'_, P, U>,
    ) -> Result<Publisher<Svc, P, U>, IpcError> {
        let qos = self.id.qos();
        let builder = self
            .pubsub
            .publisher_builder()
            .max_loaned_samples(qos.max_loaned_samples)
            .backpressure_strategy(qos.backpressure);
        layout(builder)
            .create()
            .map_err(|e| ipc_error(self.id, &self.name, "create publisher", e))
    }

    /// The topic.
    pub fn id(&self) -> TopicId {
        self.id
    }

    /// The full service name.
    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// A subscriber with the topic's buffer size.
    pub fn subscriber(&self) -> Result<Subscriber<Svc, P, U>, IpcError> {
        self.pubsub
            .subscriber_builder()
            .buffer_size(self.id.qos().subscriber_buffer)
            .create()
            .map_err(|e| ipc_error(self.id, &self.name, "create subscriber", e))
    }

    /// The notifier the publisher triggers after every send.
    pub fn notifier(&self) -> Result<Notifier<Svc>, IpcError> {
        self.event
            .notifier_builder()
            .default_event_id(EventId::new(event_ids::DATA))
            .create()
            .map_err(|e| ipc_error(self.id, &self.name, "create notifier", e))
    }

    /// The listener that wakes a subscriber's `WaitSet`.
    pub fn listener(&self) -> Result<Listener<Svc>, IpcError> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| ipc_error(self.id, &self.name, "create listener", e))
    }

    /// Subscribers currently registered with the service.
    pub fn number_of_subscribers(&self) -> usize {
        self.pubsub.dynamic_config().number_of_subscribers()
    }

    /// Publishers currently registered with the service.
    pub fn number_of_publishers(&self) -> usize {
        self.pubsub.dynamic_config().number_of_publishers()
    }

    /// Listeners currently registered with the paired event service.
    pub fn number_of_listeners(&self) -> usize {
        self.event.dynamic_config().number_of_listeners()
    }

    /// The underlying publish-subscribe port factory.
    pub fn pubsub(&self) -> &PubSubFactory<Svc, P, U> {
        &self.pubsub
    }

    /// The underlying event port factory.
    pub fn event(&self) -> &EventFactory<Svc> {
        &self.event
    }
}

/// Opens the uplink [`Measurement`] topic (robot → remote centre).
pub fn open_measurement(node: &Node<Svc>, ns: &Namespace) -> Result<Topic<Measurement>, IpcError> {
    Topic::<Measurement>::open(node, ns)
}

/// Opens the downlink [`Command`] topic (scheduler → robot).
pub fn open_command(node: &Node<Svc>, ns: &Namespace) -> Result<Topic<Command>, IpcError> {
    Topic::<Command>::open(node, ns)
}

/// Opens the [`Wake`] topic (scheduler → controller).
pub fn open_wake(node: &Node<Svc>, ns: &Namespace) -> Result<Topic<Wake>, IpcError> {
    Topic::<Wake>::open(node, ns)
}

/// Opens the [`ControlOutput`] topic (controller → scheduler).
pub fn open_control_output(node: &Node<Svc>, ns: &Namespace) -> Result<Topic<ControlOutput>, IpcError> {
    Topic::<ControlOutput>::open(node, ns)
}

/// Opens the [`PredictionMsg`] topic (scheduler → monitor).
pub fn open_prediction(node: &Node<Svc>, ns: &Namespace) -> Result<Topic<PredictionMsg>, IpcError> {
    Topic::<PredictionMsg>::open(node, ns)
}

/// Opens the plan topic (trajectory generator → scheduler, controller, monitor; history 1).
pub fn open_plan(node: &Node<Svc>, ns: &Namespace) -> Result<SliceTopic<PlanHeader>, IpcError> {
    SliceTopic::<PlanHeader>::open(node, ns)
}

/// Opens the ground-truth topic (plant → monitor; simulation only).
pub fn open_ground_truth(
    node: &Node<Svc>,
    ns: &Namespace,
) -> Result<SliceTopic<GroundTruthHeader>, IpcError> {
    SliceTopic::<GroundTruthHeader>::open(node, ns)
}

/// Opens the [`Status`] topic (every service → launcher; history 1).
pub fn open_status(node: &Node<Svc>, ns: &Namespace) -> Result<Topic<Status>, IpcError> {
    Topic::<Status>::open(node, ns)
}

/// Opens the [`RunControl`] topic (launcher → services).
pub fn open_run_control(node: &Node<Svc>, ns: &Namespace) -> Result<Topic<RunControl>, IpcError> {
    Topic::<RunControl>::open(node, ns)
}

/// Opens the view topic (monitor → live viewer; drops the oldest frame, never blocks).
pub fn open_view(node: &Node<Svc>, ns: &Namespace) -> Result<SliceTopic<ViewHeader>, IpcError> {
    SliceTopic::<ViewHeader>::open(node, ns)
}
