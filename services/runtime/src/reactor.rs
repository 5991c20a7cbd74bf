//! The event loop's wait: an iceoryx2 `WaitSet` over the listeners of several subscribers.

use std::rc::Rc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use ipc_types::{Svc, TopicId};

use crate::ports::Attachable;
use crate::timer::{self, DeadlineTimer, Timer};

/// Identifies one attachment of a [`Reactor`], as returned by [`Reactor::attach`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct AttachmentKey(u16);

impl AttachmentKey {
    /// The attachment's position (0 for the first one attached).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// The set of attachments that fired in one wake-up.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadySet([u64; Reactor::CAPACITY / 64]);

impl ReadySet {
    fn bit(key: AttachmentKey) -> (usize, u64) {
        (key.0 as usize / 64, 1u64 << (key.0 % 64))
    }

    /// True if `key` fired.
    pub fn contains(self, key: AttachmentKey) -> bool {
        let (word, bit) = Self::bit(key);
        self.0[word] & bit != 0
    }

    /// True if nothing fired.
    pub fn is_empty(self) -> bool {
        self.0.iter().all(|w| *w == 0)
    }

    /// Number of attachments that fired.
    pub fn len(self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// The attachments that fired, in attachment order.
    pub fn iter(self) -> impl Iterator<Item = AttachmentKey> {
        (0..Reactor::CAPACITY as u16)
            .map(AttachmentKey)
            .filter(move |k| self.contains(*k))
    }

    fn insert(&mut self, key: AttachmentKey) {
        let (word, bit) = Self::bit(key);
        self.0[word] |= bit;
    }
}

/// Why [`Reactor::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// These attachments have new messages: drain their subscribers.
    Ready(ReadySet),
    /// The timeout or deadline passed with no message.
    Timeout,
    /// SIGINT or SIGTERM was received (iceoryx2 catches both): leave the loop.
    Terminate,
}

impl Wake {
    /// True for [`Wake::Terminate`].
    pub fn is_terminate(&self) -> bool {
        matches!(self, Wake::Terminate)
    }

    /// True if `key` fired.
    pub fn has(&self, key: AttachmentKey) -> bool {
        match self {
            Wake::Ready(set) => set.contains(key),
            _ => false,
        }
    }
}

struct Attachment {
    id: WaitSetAttachmentId<Svc>,
    listener: Rc<Listener<Svc>>,
    topic: TopicId,
}

/// Waits, without polling, until one of several subscribers has news, a timeout passes, or a
/// termination signal arrives.
///
/// Each subscriber's *listener* (the paired event service that its publishers notify after
/// every send) is attached to one iceoryx2 `WaitSet`. On wake-up the reactor consumes the
/// listeners' notifications and reports which attachments fired; the caller then drains those
/// subscribers until empty. Because publishers notify *after* sending, every message whose
/// notification was consumed is already visible to the drain, so nothing is missed; at worst
/// a later wake-up finds an empty subscriber.
pub struct Reactor {
    // Field order matters for drop: the guards borrow the waitset, the listeners and the
    // deadline timer, so they are dropped first (see also `Drop`).
    guards: Vec<WaitSetGuard<'static, 'static, Svc>>,
    attachments: Vec<Attachment>,
    waitset: Box<WaitSet<Svc>>,
    timer: Timer,
    /// With [`Timer::Timerfd`] and [`Timer::TimerfdSpin`]: the timer attached to the WaitSet.
    deadline_timer: Option<(Box<DeadlineTimer>, WaitSetAttachmentId<Svc>)>,
    /// The instant the deadline timer is set to, until it fires or is set again.
    armed: Option<Instant>,
}

impl core::fmt::Debug for Reactor {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Reactor")
            .field(
                "attachments",
                &self.attachments.iter().map(|a| a.topic).collect::<Vec<_>>(),
            )
            .finish()
    }
}

impl Reactor {
    /// Maximum number of attachments: enough for a fleet service's subscriptions (three per
    /// robot, [`ipc_types::MAX_ROBOTS`] robots) and the run control.
    pub const CAPACITY: usize = 256;

    /// An empty reactor (stops on SIGINT/SIGTERM) that waits for deadlines with the default
    /// [`Timer`].
    pub fn new() -> Result<Self> {
        Self::with_timer(Timer::default())
    }

    /// An empty reactor that waits for deadlines with `timer`.
    pub fn with_timer(timer: Timer) -> Result<Self> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Svc>()
            .map_err(|e| anyhow::anyhow!("creating the WaitSet: {e:?}"))?;
        let mut reactor = Self {
            guards: Vec::new(),
            attachments: Vec::new(),
            waitset: Box::new(waitset),
            timer,
            deadline_timer: None,
            armed: None,
        };
        if timer.uses_timerfd() {
            let fd = Box::new(DeadlineTimer::new()?);
            // SAFETY: as in `attach`: the WaitSet and the timer are boxed, owned by `self`,
            // and every guard is dropped before either of them (`Drop`).
            let waitset: &'static WaitSet<Svc> = unsafe { &*(reactor.waitset.as_ref() as *const _) };
            let fd_ref: &'static DeadlineTimer = unsafe { &*(fd.as_ref() as *const _) };
            let guard = waitset
                .attach_notification(fd_ref)
                .map_err(|e| anyhow::anyhow!("attaching the deadline timer: {e:?}"))?;
            let id = WaitSetAttachmentId::from_guard(&guard);
            reactor.guards.push(guard);
            reactor.deadline_timer = Some((fd, id));
        }
        Ok(reactor)
    }

    /// How this reactor waits for deadlines.
    pub fn timer(&self) -> Timer {
        self.timer
    }

    /// Attaches a subscriber's listener; the returned key identifies it in [`Wake::Ready`].
    pub fn attach(&mut self, subscriber: &(impl Attachable + ?Sized)) -> Result<AttachmentKey> {
        if self.attachments.len() >= Self::CAPACITY {
            bail!("a Reactor holds at most {} attachments", Self::CAPACITY);
        }
        let listener = subscriber.listener();
        if self
            .attachments
            .iter()
            .any(|a| Rc::ptr_eq(&a.listener, &listener))
        {
            bail!("topic {} is already attached", subscriber.topic_id());
        }
        // SAFETY: the guard borrows the WaitSet and the Listener. Both live on the heap (Box,
        // Rc) at addresses that never change, and both are owned by `self`: the Rc clone is
        // kept in `self.attachments`, and the Box in `self.waitset`. `Drop` drops every guard
        // before either of them, and no guard is ever handed out, so the borrows never
        // outlive their referents even though their lifetimes are written as 'static.
        let waitset: &'static WaitSet<Svc> = unsafe { &*(self.waitset.as_ref() as *const _) };
        let listener_ref: &'static Listener<Svc> = unsafe { &*Rc::as_ptr(&listener) };
        let guard = waitset
            .attach_notification(listener_ref)
            .map_err(|e| anyhow::anyhow!("{e:?}"))
            .with_context(|| format!("attaching topic {}", subscriber.topic_id()))?;
        let key = AttachmentKey(self.attachments.len() as u16);
        self.attachments.push(Attachment {
            id: WaitSetAttachmentId::from_guard(&guard),
            listener,
            topic: subscriber.topic_id(),
        });
        self.guards.push(guard);
        Ok(key)
    }

    /// Number of attachments.
    pub fn len(&self) -> usize {
        self.attachments.len()
    }

    /// True if nothing is attached (waiting would then be an error).
    pub fn is_empty(&self) -> bool {
        self.attachments.is_empty()
    }

    /// The topic of an attachment.
    pub fn topic_of(&self, key: AttachmentKey) -> Option<TopicId> {
        self.attachments.get(key.index()).map(|a| a.topic)
    }

    /// Consumes the pending notifications of one attachment without waiting, as a wake-up
    /// that reported it would; returns whether there were any.
    ///
    /// iceoryx2 0.10 can lose a wake-up when several notifies reach a listener in quick
    /// succession: a listener whose notification state is reset just before a notify and whose
    /// socket is read just after it is left *notified* with an empty socket, and a notified
    /// listener is sent no further datagram, so its attachment never fires again until its
    /// notifications are consumed. A strictly alternating exchange (each message answered
    /// before the next is sent, as in the control loop) never meets this; a passive subscriber
    /// of several publishers (the monitor) does. It attaches two topics that are published
    /// together and, whenever only one of them fired, consumes the other: a lost wake-up then
    /// costs nothing, and no attachment stays silent.
    pub fn consume(&mut self, key: AttachmentKey) -> Result<bool> {
        let a = self
            .attachments
            .get(key.index())
            .with_context(|| format!("no attachment {}", key.index()))?;
        let mut any = false;
        a.listener
            .try_wait(|_| any = true)
            .map_err(|e| anyhow::anyhow!("consuming notifications of topic {}: {e:?}", a.topic))?;
        Ok(any)
    }

    /// Blocks until an attachment fires, `timeout` passes (`None`: wait forever), or a
    /// termination signal arrives. The `WaitSet` rounds timeouts up to whole milliseconds.
    pub fn wait(&mut self, timeout: Option<Duration>) -> Result<Wake> {
        let deadline = timeout.and_then(|t| Instant::now().checked_add(t));
        loop {
            let remaining = match deadline {
                None => Duration::MAX,
                Some(d) => d.saturating_duration_since(Instant::now()),
            };
            match self.wait_once(remaining)? {
                // An EINTR from an unrelated signal: wait again. A SIGINT/SIGTERM is reported
                // as TerminationRequest by the next call.
                None => continue,
                Some(Wake::Timeout) if deadline.is_none() => continue,
                Some(wake) => return Ok(wake),
            }
        }
    }

    /// Like [`wait`](Self::wait) but until an absolute instant, with sub-millisecond precision,
    /// by the reactor's [`Timer`]; messages and signals that come while it waits are reported
    /// at once (with [`Timer::Sleep`] and [`Timer::SleepSpin`], those of its last 1–2 ms when
    /// the sleep ends). Returns [`Wake::Timeout`] no earlier than `deadline`.
    pub fn wait_until(&mut self, deadline: Instant) -> Result<Wake> {
        let spin = self.timer.spin();
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Ok(Wake::Timeout);
            }
            let remaining = deadline - now;
            let wake = if remaining <= spin {
                // The last stretch: poll the WaitSet without waiting.
                let wake = self.wait_once(Duration::ZERO)?;
                std::hint::spin_loop();
                wake
            } else {
                let until = deadline - spin;
                match self.timer {
                    Timer::Waitset => self.wait_once(whole_ms(until - now))?,
                    Timer::Sleep | Timer::SleepSpin => {
                        // The WaitSet for whole milliseconds that end at least 1 ms before
                        // `until`, then an absolute sleep to it.
                        match whole_ms((until - now).saturating_sub(Duration::from_millis(1))) {
                            ms if ms.is_zero() => {
                                timer::sleep_until(until);
                                self.wait_once(Duration::ZERO)?
                            }
                            ms => self.wait_once(ms)?,
                        }
                    }
                    Timer::Timerfd | Timer::TimerfdSpin => {
                        self.arm(until)?;
                        self.wait_once(Duration::MAX)?
                    }
                }
            };
            match wake {
                None | Some(Wake::Timeout) => {}
                Some(wake) => return Ok(wake),
            }
        }
    }

    /// Sets the deadline timer to `at` (once per instant).
    fn arm(&mut self, at: Instant) -> Result<()> {
        if self.armed != Some(at) {
            let (fd, _) = self
                .deadline_timer
                .as_ref()
                .context("a timerfd timer without its timer")?;
            fd.arm(at)?;
            self.armed = Some(at);
        }
        Ok(())
    }

    /// One `WaitSet` call. `None` means interrupted by a signal that is not a termination
    /// request, or woken by the deadline timer alone.
    fn wait_once(&mut self, timeout: Duration) -> Result<Option<Wake>> {
        if self.attachments.is_empty() {
            bail!("Reactor::wait with nothing attached would never wake");
        }
        if crate::termination_requested() {
            return Ok(Some(Wake::Terminate));
        }
        let mut fired = ReadySet::default();
        let attachments = &self.attachments;
        let deadline_timer = self.deadline_timer.as_ref();
        let mut timer_fired = false;
        let mut callback_error = None;
        let result = self
            .waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if let Some(i) = attachments.iter().position(|a| a.id == id) {
                        fired.insert(AttachmentKey(i as u16));
                        // Consume the notifications so the WaitSet does not fire again for them.
                        if let Err(e) = attachments[i].listener.try_wait(|_| {}) {
                            callback_error = Some(anyhow::anyhow!(
                                "consuming notifications of topic {}: {e:?}",
                                attachments[i].topic
                            ));
                            return CallbackProgression::Stop;
                        }
                    } else if let Some((fd, _)) = deadline_timer.filter(|(_, t)| *t == id) {
                        fd.clear();
                        timer_fired = true;
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| anyhow::anyhow!("WaitSet wait failed: {e:?}"))?;
        if let Some(e) = callback_error {
            return Err(e);
        }
        if timer_fired {
            self.armed = None;
        }
        Ok(match result {
            WaitSetRunResult::TerminationRequest => {
                crate::note_termination();
                Some(Wake::Terminate)
            }
            WaitSetRunResult::Interrupt => None,
            WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled => {
                if !fired.is_empty() {
                    Some(Wake::Ready(fired))
                } else if timer_fired {
                    // Only the deadline timer: the caller looks at the time again.
                    None
                } else {
                    Some(Wake::Timeout)
                }
            }
        })
    }
}

impl Drop for Reactor {
    fn drop(&mut self) {
        // Detach before the listeners and the WaitSet go away.
        self.guards.clear();
    }
}

/// `d` rounded down to whole milliseconds (what the `WaitSet` waits without rounding up).
fn whole_ms(d: Duration) -> Duration {
    Duration::from_millis(d.as_millis() as u64)
}
