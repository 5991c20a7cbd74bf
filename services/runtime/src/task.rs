//! What a service is: a [`Task`] — pure step logic that the [runner](crate::runner) hands its
//! inputs, one at a time, with the run time; everything else (ports, waiting, the lifecycle,
//! restarts, rejected counts, status) is the runner's.

use anyhow::Result;
use ipc_types::{
    Command, ControlOutput, FixedMessage, GroundTruthHeader, LinkDelay, Measurement, MediumStep, PlanHeader,
    PlanSegmentWire, PoseSampleWire, PredictionMsg, Refusal, RunControl, ServiceId, SliceHeader, Status,
    TopicId, ViewHeader, ViewItem, Wake,
};
use stc_core::Nanos;

/// A message from one of the task's subscriptions, borrowed from shared memory.
#[derive(Debug, Clone, Copy)]
pub enum Msg<'a> {
    /// Uplink.
    Measurement(&'a Measurement),
    /// Downlink.
    Command(&'a Command),
    /// Scheduler → controller.
    Wake(&'a Wake),
    /// Controller → scheduler.
    ControlOutput(&'a ControlOutput),
    /// Scheduler → monitor.
    Prediction(&'a PredictionMsg),
    /// A plan: header and segments.
    Plan(&'a PlanHeader, &'a [PlanSegmentWire]),
    /// Ground truth of one interval: header and samples.
    GroundTruth(&'a GroundTruthHeader, &'a [PoseSampleWire]),
    /// A service's status.
    Status(&'a Status),
    /// A step of the shared medium.
    MediumStep(&'a MediumStep),
    /// The link's measured delay bound (centre bridge → scheduler, split wall-clock runs).
    LinkDelay(&'a LinkDelay),
    /// A view frame (monitor → live viewer): header and items.
    View(&'a ViewHeader, &'a [ViewItem]),
}

impl Msg<'_> {
    /// The topic it came on.
    pub fn topic(&self) -> TopicId {
        match self {
            Msg::Measurement(_) => TopicId::Measurement,
            Msg::Command(_) => TopicId::Command,
            Msg::Wake(_) => TopicId::Wake,
            Msg::ControlOutput(_) => TopicId::ControlOutput,
            Msg::Prediction(_) => TopicId::Prediction,
            Msg::Plan(..) => TopicId::Plan,
            Msg::GroundTruth(..) => TopicId::GroundTruth,
            Msg::Status(_) => TopicId::Status,
            Msg::MediumStep(_) => TopicId::MediumLog,
            Msg::LinkDelay(_) => TopicId::LinkDelay,
            Msg::View(..) => TopicId::View,
        }
    }
}

/// A fixed-size message that can be handed to a task.
pub trait AsMsg: FixedMessage + ipc_types::Contract {
    /// The borrowed view.
    fn as_msg(&self) -> Msg<'_>;
}

macro_rules! as_msg {
    ($($ty:ty => $variant:ident),*) => {
        $(impl AsMsg for $ty {
            fn as_msg(&self) -> Msg<'_> {
                Msg::$variant(self)
            }
        })*
    };
}

as_msg!(Measurement => Measurement, Command => Command, Wake => Wake,
    ControlOutput => ControlOutput, PredictionMsg => Prediction, Status => Status, MediumStep => MediumStep,
    LinkDelay => LinkDelay);

/// A slice message that can be handed to a task.
pub trait SliceAsMsg: SliceHeader + ipc_types::SliceContract {
    /// The borrowed view.
    fn as_msg<'a>(&'a self, elements: &'a [Self::Element]) -> Msg<'a>;
}

impl SliceAsMsg for PlanHeader {
    fn as_msg<'a>(&'a self, elements: &'a [PlanSegmentWire]) -> Msg<'a> {
        Msg::Plan(self, elements)
    }
}

impl SliceAsMsg for GroundTruthHeader {
    fn as_msg<'a>(&'a self, elements: &'a [PoseSampleWire]) -> Msg<'a> {
        Msg::GroundTruth(self, elements)
    }
}

impl SliceAsMsg for ViewHeader {
    fn as_msg<'a>(&'a self, elements: &'a [ViewItem]) -> Msg<'a> {
        Msg::View(self, elements)
    }
}

/// A peer that died, was restarted and is connected again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rejoin {
    /// The service restarted.
    pub service: ServiceId,
    /// Which process of its kind.
    pub instance: u32,
    /// The signal that killed the previous process, if it was killed.
    pub signal: Option<i32>,
    /// The previous process's exit code, if it exited.
    pub exit_code: Option<i32>,
}

/// What the runner hands a task.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    /// The launcher started the run: run time 0.
    Start,
    /// A message for robot `robot`, which passed its [contract](ipc_types::Contract).
    Message {
        /// The robot whose topic it came on.
        robot: u32,
        /// The message.
        msg: Msg<'a>,
    },
    /// Every message of this wake-up has been handed over.
    Drained,
    /// The instant the task asked for ([`Task::deadline`]) has come.
    Deadline,
    /// A peer was restarted and is connected again (for a restarted process: itself, once it
    /// is connected).
    Rejoined(Rejoin),
    /// Nothing has happened for [`Task::watchdog`].
    Idle,
}

/// Why a task did not act on an input.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The input breaks a rule of the task's (a stateful part of a message's contract): it is
    /// counted as rejected, and the task is left as before.
    #[error(transparent)]
    Refused(#[from] Refusal),
    /// The task cannot go on: the service ends with this error.
    #[error(transparent)]
    Fatal(#[from] anyhow::Error),
}

/// The step logic of a service.
///
/// The runner calls [`process`](Self::process) once per input with the run time `now`: in
/// sim mode the simulated instant (a message's [`sim_instant`](ipc_types::Contract::sim_instant),
/// a deadline's own instant), on the wall clock the elapsed run time × speed. A task never
/// reads a clock, waits or opens a port.
pub trait Task {
    /// Acts on one input; publishes through `out`.
    fn process(&mut self, now: Nanos, input: Input<'_>, out: &mut Outbox<'_>) -> Result<(), TaskError>;

    /// When the task must act next without any input (run time), if it must. In sim mode the
    /// runner jumps there as soon as everything received has been handed over, so a task
    /// returns a deadline only when no input can come before it.
    fn deadline(&self) -> Option<Nanos> {
        None
    }

    /// The longest the task may stay without input: then it is handed [`Input::Idle`] (and
    /// every subscription is drained, which also clears a lost wake-up of iceoryx2). A task
    /// with a watchdog is one whose wake-ups can be lost (a passive subscriber of several
    /// publishers): all its subscriptions are drained at every wake-up. Without one, a wake-up
    /// drains only the passive subscriptions and those that fired, but everything after a
    /// run-control command (a restart breaks the loop's alternation).
    fn watchdog(&self) -> Option<std::time::Duration> {
        None
    }

    /// True once the task has done its part of the run (announced `Done`, once).
    fn is_done(&self) -> bool {
        false
    }

    /// Times the robot was stopped for hearing nothing within its safety timeout.
    fn safety_stops(&self) -> u64 {
        0
    }

    /// The task would like to run at the lowest priority now (declared `background`
    /// services in sim mode, until they finish their record).
    fn background(&self) -> bool {
        true
    }

    /// A message that broke its contract (counted by the runner): a task that accounts for
    /// every message (the monitor) sees it here, and never in [`process`](Self::process).
    fn refused(&mut self, robot: u32, msg: Msg<'_>, refusal: &Refusal) {
        let _ = (robot, msg, refusal);
    }

    /// A run-control command the runner received (checked), before the runner acts on it: a
    /// relay of the run control (the link bridge) passes it on here.
    fn control(&mut self, now: Nanos, control: &RunControl, out: &mut Outbox<'_>) -> Result<(), TaskError> {
        let _ = (now, control, out);
        Ok(())
    }

    /// A listener the runner also waits on, for a task fed from outside iceoryx2 (the link
    /// bridge's Zenoh side): once it fires, the task is handed [`Input::Drained`].
    fn wake_source(&self) -> Option<std::rc::Rc<iceoryx2::port::listener::Listener<ipc_types::Svc>>> {
        None
    }

    /// The run is over (the launcher's `Stop`, or a termination signal): last work, such as
    /// finishing a file.
    fn stop(&mut self) -> Result<()> {
        Ok(())
    }
}

/// Where a task publishes: the ports its declaration lists, per robot.
pub struct Outbox<'a> {
    pub(crate) ports: &'a mut crate::runner::Publishers,
}

impl Outbox<'_> {
    /// Publishes `msg` on its topic for `robot`; returns its sequence number.
    pub fn publish<T: FixedMessage>(&mut self, robot: u32, msg: T) -> Result<u64> {
        self.ports.fixed::<T>(T::TOPIC, robot)?.publish(msg)
    }

    /// Publishes `msg` on `topic` (which carries `T`: a received copy) for `robot`.
    pub fn publish_on<T: FixedMessage>(&mut self, topic: TopicId, robot: u32, msg: T) -> Result<u64> {
        self.ports.fixed::<T>(topic, robot)?.publish(msg)
    }

    /// Publishes a slice message on its topic for `robot`; returns its sequence number.
    pub fn publish_slice<H: SliceHeader>(
        &mut self,
        robot: u32,
        header: H,
        elements: &[H::Element],
    ) -> Result<u64> {
        self.ports.slice::<H>(robot)?.publish(header, elements)
    }

    /// Hands a restarted subscriber the topic's history (nothing is published).
    pub fn redeliver(&mut self, topic: TopicId, robot: u32) -> Result<()> {
        self.ports.erased(topic, robot)?.redeliver()
    }

    /// Continues a predecessor's numbering on a topic: its next message is number `n + 1`.
    pub fn resume_numbering(&mut self, topic: TopicId, robot: u32, n: u64) -> Result<()> {
        self.ports.erased(topic, robot)?.resume_numbering(n);
        Ok(())
    }
}
