//! Typed ports: publishers that number, send, notify and count; subscribers that drain and
//! count. All are opened through `ipc-types`, so every process uses the same QoS.

use std::cell::Cell;
use std::rc::Rc;

use anyhow::{Context, Result};
use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use ipc_types::{
    FixedMessage, Namespace, SliceHeader, SliceTopic, Svc, Topic, TopicId, TopicPayload, TopicUserHeader,
    COUNT_SLOTS,
};

/// Per-topic publish and receive counts of one process, shared by all ports created from the
/// same [`Runtime`](crate::Runtime); they fill [`Status::published`](ipc_types::Status) and
/// [`Status::received`](ipc_types::Status).
#[derive(Debug, Clone, Default)]
pub struct Counters(Rc<CountersInner>);

#[derive(Debug, Default)]
struct CountersInner {
    published: [Cell<u64>; COUNT_SLOTS],
    received: [Cell<u64>; COUNT_SLOTS],
}

impl Counters {
    /// Fresh, all-zero counters.
    pub fn new() -> Self {
        Self::default()
    }

    /// Messages published per topic, indexed by [`TopicId::index`].
    pub fn published(&self) -> [u64; COUNT_SLOTS] {
        core::array::from_fn(|i| self.0.published[i].get())
    }

    /// Messages received per topic, indexed by [`TopicId::index`].
    pub fn received(&self) -> [u64; COUNT_SLOTS] {
        core::array::from_fn(|i| self.0.received[i].get())
    }

    /// Messages published on one topic.
    pub fn published_on(&self, topic: TopicId) -> u64 {
        self.0.published[topic.index()].get()
    }

    /// Messages received on one topic.
    pub fn received_on(&self, topic: TopicId) -> u64 {
        self.0.received[topic.index()].get()
    }

    /// Sets the publish count of one topic (a restarted process continuing its
    /// predecessor's count, see [`TopicPublisher::resume_numbering`]).
    pub fn set_published(&self, topic: TopicId, n: u64) {
        self.0.published[topic.index()].set(n);
    }

    fn add_published(&self, topic: TopicId) {
        let c = &self.0.published[topic.index()];
        c.set(c.get() + 1);
    }

    fn add_received(&self, topic: TopicId) {
        let c = &self.0.received[topic.index()];
        c.set(c.get() + 1);
    }
}

/// A port whose peers can be counted and connected: see
/// [`Runtime::wait_for_subscribers`](crate::Runtime::wait_for_subscribers) and
/// [`Runtime::wait_for_publishers`](crate::Runtime::wait_for_publishers).
///
/// iceoryx2 connects a port to peers that appeared after it only on request (a publisher on
/// `send`, a subscriber on `receive`, either on `update_connections`). A publisher's blocking
/// back-pressure holds only once *both* ends have connected: before the subscriber has, a full
/// buffer silently drops samples.
pub trait Connectable {
    /// The topic.
    fn topic_id(&self) -> TopicId;
    /// For a publisher: subscribers that also have their listener, i.e.
    /// `min(subscribers, listeners)`. For a subscriber: publishers.
    fn peer_count(&self) -> usize;
    /// Connects the port to peers that appeared after it (a publisher also delivers history
    /// to new subscribers if the topic keeps one).
    fn update_connections(&self) -> Result<()>;
}

/// Marks the publishing ports ([`TopicPublisher`], [`SlicePublisher`]).
pub trait PublisherPort: Connectable {}

/// Marks the subscribing ports ([`TopicSubscriber`], [`SliceSubscriber`]).
pub trait SubscriberPort: Connectable {}

/// Something a [`Reactor`](crate::Reactor) can wait on: a subscriber's listener.
pub trait Attachable {
    /// The topic.
    fn topic_id(&self) -> TopicId;
    /// The listener that the topic's publishers notify after each send.
    fn listener(&self) -> Rc<Listener<Svc>>;
}

/// Tracks the last sequence number per publisher to count gaps (lost messages).
#[derive(Debug, Default)]
struct SeqTracker {
    last: Vec<(UniquePublisherId, u64)>,
    gaps: u64,
}

impl SeqTracker {
    fn observe(&mut self, origin: UniquePublisherId, seq: u64) {
        match self.last.iter_mut().find(|(id, _)| *id == origin) {
            Some((_, last)) => {
                if seq > *last + 1 {
                    self.gaps += seq - *last - 1;
                }
                *last = seq;
            }
            None => self.last.push((origin, seq)),
        }
    }
}

/// Publishes on one topic: a payload `P` after a user header `U`. A fixed-size message `T`
/// is `TopicPublisher<T>`; a header `H` and its slice, [`SlicePublisher<H>`].
///
/// `publish` sets `header.seq` (1, 2, 3, …), loans a sample, sends it, notifies the topic's
/// event service and counts it. With the topic's QoS a full subscriber buffer makes `publish`
/// block until the subscriber has taken a sample (back-pressure).
#[derive(Debug)]
pub struct TopicPublisher<P, U = ()>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    publisher: Publisher<Svc, P, U>,
    notifier: Notifier<Svc>,
    topic: Topic<P, U>,
    seq: u64,
    counters: Counters,
}

/// Publishes slice messages: a user header `H` followed by `[H::Element]`.
pub type SlicePublisher<H> = TopicPublisher<[<H as SliceHeader>::Element], H>;

impl<T: FixedMessage> TopicPublisher<T> {
    /// Opens `T::TOPIC` in `ns` and creates the publisher and notifier.
    pub fn open(node: &Node<Svc>, ns: &Namespace, counters: Counters) -> Result<Self> {
        Self::open_as(node, ns, T::TOPIC, counters)
    }

    /// Opens `topic` (which carries `T`) in `ns` and creates the publisher and notifier.
    pub fn open_as(node: &Node<Svc>, ns: &Namespace, topic: TopicId, counters: Counters) -> Result<Self> {
        let topic = Topic::<T>::open_as(node, ns, topic)?;
        let publisher = topic.publisher()?;
        Self::with(topic, publisher, counters)
    }

    /// Numbers, sends and announces `value`; returns the sequence number it was given.
    pub fn publish(&mut self, mut value: T) -> Result<u64> {
        let seq = self.seq + 1;
        value.header_mut().seq = seq;
        let sample = self
            .publisher
            .loan_uninit()
            .with_context(|| format!("loaning a sample on {}", self.topic.service_name()))?;
        sample
            .write_payload(value)
            .send()
            .with_context(|| format!("sending on {}", self.topic.service_name()))?;
        self.sent(seq)
    }
}

impl<H: SliceHeader> SlicePublisher<H> {
    /// Opens `H::TOPIC` in `ns` and creates the publisher and notifier.
    pub fn open(node: &Node<Svc>, ns: &Namespace, counters: Counters) -> Result<Self> {
        let topic = SliceTopic::<H>::open(node, ns)?;
        let publisher = topic.publisher()?;
        Self::with(topic, publisher, counters)
    }

    /// Numbers `header`, copies `elements` into a loaned slice, sends and announces it;
    /// returns the sequence number. The data segment grows by powers of two as needed.
    pub fn publish(&mut self, mut header: H, elements: &[H::Element]) -> Result<u64> {
        let seq = self.seq + 1;
        header.header_mut().seq = seq;
        let mut sample = self
            .publisher
            .loan_slice_uninit(elements.len())
            .with_context(|| {
                format!(
                    "loaning a slice of {} on {}",
                    elements.len(),
                    self.topic.service_name()
                )
            })?;
        *sample.user_header_mut() = header;
        sample
            .write_from_slice(elements)
            .send()
            .with_context(|| format!("sending on {}", self.topic.service_name()))?;
        self.sent(seq)
    }
}

impl<P, U> TopicPublisher<P, U>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    fn with(topic: Topic<P, U>, publisher: Publisher<Svc, P, U>, counters: Counters) -> Result<Self> {
        let notifier = topic.notifier()?;
        Ok(Self {
            publisher,
            notifier,
            topic,
            seq: 0,
            counters,
        })
    }

    /// After the send of message `seq`: counts it and announces it.
    fn sent(&mut self, seq: u64) -> Result<u64> {
        self.seq = seq;
        self.counters.add_published(self.topic.id());
        self.notifier
            .notify()
            .with_context(|| format!("notifying on {}", self.topic.service_name()))?;
        Ok(seq)
    }

    /// Messages published so far (= the last sequence number).
    pub fn published(&self) -> u64 {
        self.seq
    }

    /// Continues the numbering of a predecessor that published `n` messages (a restarted
    /// process): the next message gets sequence number `n + 1`, and the process's count of
    /// this topic becomes `n`, so subscribers see no gap and no reordering.
    pub fn resume_numbering(&mut self, n: u64) {
        self.seq = n;
        self.counters.set_published(self.topic.id(), n);
    }

    /// Connects to subscribers that appeared since the last send (delivering the topic's
    /// history to them) and notifies every listener, so that a restarted subscriber wakes and
    /// finds it. Nothing is published.
    pub fn redeliver(&self) -> Result<()> {
        Connectable::update_connections(self)?;
        self.notifier
            .notify()
            .with_context(|| format!("notifying on {}", self.topic.service_name()))?;
        Ok(())
    }

    /// The open topic.
    pub fn topic(&self) -> &Topic<P, U> {
        &self.topic
    }

    /// Subscribers currently registered with the topic.
    pub fn subscriber_count(&self) -> usize {
        self.topic.number_of_subscribers()
    }
}

impl<P, U> Connectable for TopicPublisher<P, U>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    fn topic_id(&self) -> TopicId {
        self.topic.id()
    }
    fn peer_count(&self) -> usize {
        self.topic
            .number_of_subscribers()
            .min(self.topic.number_of_listeners())
    }
    fn update_connections(&self) -> Result<()> {
        self.publisher
            .update_connections()
            .with_context(|| format!("connecting on {}", self.topic.service_name()))?;
        self.notifier
            .update_connections()
            .with_context(|| format!("connecting on {}", self.topic.service_name()))
    }
}

impl<P, U> PublisherPort for TopicPublisher<P, U>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
}

/// Receives from one topic: a payload `P` after a user header `U`. A fixed-size message `T`
/// is `TopicSubscriber<T>`; a header `H` and its slice, [`SliceSubscriber<H>`].
#[derive(Debug)]
pub struct TopicSubscriber<P, U = ()>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    subscriber: Subscriber<Svc, P, U>,
    listener: Rc<Listener<Svc>>,
    topic: Topic<P, U>,
    received: u64,
    seq: SeqTracker,
    counters: Counters,
}

/// Receives slice messages: a user header `H` followed by `[H::Element]`.
pub type SliceSubscriber<H> = TopicSubscriber<[<H as SliceHeader>::Element], H>;

impl<T: FixedMessage> TopicSubscriber<T> {
    /// Opens `T::TOPIC` in `ns` and creates the subscriber and its listener.
    pub fn open(node: &Node<Svc>, ns: &Namespace, counters: Counters) -> Result<Self> {
        Self::open_as(node, ns, T::TOPIC, counters)
    }

    /// Opens `topic` (which carries `T`) in `ns` and creates the subscriber and its listener.
    pub fn open_as(node: &Node<Svc>, ns: &Namespace, topic: TopicId, counters: Counters) -> Result<Self> {
        Self::with(Topic::<T>::open_as(node, ns, topic)?, counters)
    }

    fn take(&mut self) -> Result<Option<Sample<Svc, T, ()>>> {
        let sample = self.subscriber.receive().with_context(|| self.receiving())?;
        if let Some(s) = &sample {
            self.count(s.origin(), s.payload().header().seq);
        }
        Ok(sample)
    }

    /// Takes the next message, if any (copied out of shared memory).
    pub fn try_recv(&mut self) -> Result<Option<T>> {
        Ok(self.take()?.map(|s| *s.payload()))
    }

    /// Hands every pending message to `f`, in order; returns how many there were.
    pub fn drain(&mut self, mut f: impl FnMut(&T)) -> Result<usize> {
        let mut n = 0;
        while let Some(sample) = self.take()? {
            f(sample.payload());
            n += 1;
        }
        Ok(n)
    }
}

impl<H: SliceHeader> SliceSubscriber<H> {
    /// Opens `H::TOPIC` in `ns` and creates the subscriber and its listener.
    pub fn open(node: &Node<Svc>, ns: &Namespace, counters: Counters) -> Result<Self> {
        Self::with(SliceTopic::<H>::open(node, ns)?, counters)
    }

    /// Takes the next message, if any, without copying it out of shared memory.
    pub fn try_recv(&mut self) -> Result<Option<SliceSample<H>>> {
        let sample = self.subscriber.receive().with_context(|| self.receiving())?;
        if let Some(s) = &sample {
            self.count(s.origin(), s.user_header().header().seq);
        }
        Ok(sample.map(SliceSample))
    }

    /// Hands every pending message to `f` as `(&header, &[elements])`, in order; returns how
    /// many there were.
    pub fn drain(&mut self, mut f: impl FnMut(&H, &[H::Element])) -> Result<usize> {
        let mut n = 0;
        while let Some(sample) = self.try_recv()? {
            f(sample.header(), sample.elements());
            n += 1;
        }
        Ok(n)
    }
}

impl<P, U> TopicSubscriber<P, U>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    fn with(topic: Topic<P, U>, counters: Counters) -> Result<Self> {
        let subscriber = topic.subscriber()?;
        let listener = Rc::new(topic.listener()?);
        Ok(Self {
            subscriber,
            listener,
            topic,
            received: 0,
            seq: SeqTracker::default(),
            counters,
        })
    }

    /// Counts a received message from publisher `origin` with sequence number `seq`.
    fn count(&mut self, origin: UniquePublisherId, seq: u64) {
        self.received += 1;
        self.counters.add_received(self.topic.id());
        self.seq.observe(origin, seq);
    }

    fn receiving(&self) -> String {
        format!("receiving on {}", self.topic.service_name())
    }

    /// Messages received so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Messages missing between consecutive sequence numbers of the same publisher (0 unless
    /// something was lost).
    pub fn seq_gaps(&self) -> u64 {
        self.seq.gaps
    }

    /// The open topic.
    pub fn topic(&self) -> &Topic<P, U> {
        &self.topic
    }
}

impl<P, U> Connectable for TopicSubscriber<P, U>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    fn topic_id(&self) -> TopicId {
        self.topic.id()
    }
    fn peer_count(&self) -> usize {
        self.topic.number_of_publishers()
    }
    fn update_connections(&self) -> Result<()> {
        self.subscriber
            .update_connections()
            .with_context(|| format!("connecting on {}", self.topic.service_name()))
    }
}

impl<P, U> SubscriberPort for TopicSubscriber<P, U>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
}

impl<P, U> Attachable for TopicSubscriber<P, U>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    fn topic_id(&self) -> TopicId {
        self.topic.id()
    }
    fn listener(&self) -> Rc<Listener<Svc>> {
        Rc::clone(&self.listener)
    }
}

/// A received slice message, still in shared memory; dropping it returns the sample.
#[derive(Debug)]
pub struct SliceSample<H: SliceHeader>(Sample<Svc, [H::Element], H>);

impl<H: SliceHeader> SliceSample<H> {
    /// The user header.
    pub fn header(&self) -> &H {
        self.0.user_header()
    }

    /// The elements.
    pub fn elements(&self) -> &[H::Element] {
        self.0.payload()
    }
}
