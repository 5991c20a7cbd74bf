//! The wire types: every message exchanged between the services.
//!
//! All types are `#[repr(C)]`, `Copy`, fixed size and self-contained (no pointers), so they can
//! live in iceoryx2 shared memory. Variable-length data (plans, ground truth) is a slice of a
//! fixed-size element with a fixed-size iceoryx2 *user header*.
//!
//! Every message, and every user header, starts with a [`Header`].
//!
//! Why this file is long: every message type is defined here once, by design (the wire struct,
//! its serde and schema derives); nothing else defines a message.

use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::topic::TopicId;

/// The common first field of every message and user header.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.Header.v1")]
pub struct Header {
    /// Run time (ns since the start of the run) at which the message was produced.
    pub t_ns: i64,
    /// The publisher's sequence number: 1 for its first message, then +1 per message.
    /// Set by the runtime's publishers; a gap proves a loss.
    pub seq: u64,
}

impl Header {
    /// A header at run time `t_ns`; `seq` is left 0 for the publisher to fill in.
    pub const fn at(t_ns: i64) -> Self {
        Self { t_ns, seq: 0 }
    }
}

/// A message with a fixed-size payload, sent on exactly one topic.
pub trait FixedMessage: Copy + core::fmt::Debug + ZeroCopySend + 'static {
    /// The topic on which this message travels.
    const TOPIC: TopicId;
    /// The common header.
    fn header(&self) -> &Header;
    /// The common header, mutable (the publisher sets `seq`).
    fn header_mut(&mut self) -> &mut Header;
    /// True if every floating-point field is finite (no NaN, no ±inf).
    fn is_finite(&self) -> bool {
        true
    }
}

/// The user header of a slice message: names the slice's element type and its topic.
pub trait SliceHeader: Copy + Default + core::fmt::Debug + ZeroCopySend + 'static {
    /// The element type of the slice that follows this header.
    type Element: Copy + core::fmt::Debug + ZeroCopySend + 'static;
    /// The topic on which this message travels.
    const TOPIC: TopicId;
    /// The common header.
    fn header(&self) -> &Header;
    /// The common header, mutable (the publisher sets `seq`).
    fn header_mut(&mut self) -> &mut Header;
    /// True if every floating-point field of the header is finite.
    fn is_finite(&self) -> bool {
        true
    }
    /// True if every floating-point field of one element is finite.
    fn element_is_finite(element: &Self::Element) -> bool;
}

fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

macro_rules! fixed_message {
    ($ty:ty, $topic:expr, |$s:ident| $finite:expr) => {
        impl FixedMessage for $ty {
            const TOPIC: TopicId = $topic;
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
            fn is_finite(&self) -> bool {
                let $s = self;
                $finite
            }
        }
        impl $ty {
            /// True if every floating-point field is finite (no NaN, no ±inf).
            pub fn is_finite(&self) -> bool {
                <Self as FixedMessage>::is_finite(self)
            }
        }
    };
}

/// What the emulated wireless channel did to one transmission, carried by every
/// [`Measurement`] and [`Command`].
///
/// The channel is emulated on the sending side: the sender draws the transmission's fate from
/// its seeded stream and publishes it anyway, marked, so that the monitor accounts for every
/// access (a lost message used airtime too) and the receiver knows, in lockstep, that nothing
/// arrived. A receiver never acts on a lost copy or on the second copy of a duplicate.
/// Without a `[channel]` section every field is 0 (`link_seq == 0`: not on an emulated link).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.LinkInfo.v1")]
pub struct LinkInfo {
    /// The direction's transmission number: 1 for the first, +1 per transmission; the second
    /// copy of a duplicated transmission repeats it. A gap or a step back is impossible.
    pub link_seq: u64,
    /// Run time (ns) at which the transmission was sent.
    pub send_ns: i64,
    /// Run time (ns) at which it arrives, [`LinkInfo::NEVER`] when lost.
    pub arrival_ns: i64,
    /// Measurements: 0 when sent at a commanded instant, `n` for the `n`-th consecutive
    /// resend after a retransmit timeout. Commands: always 0.
    pub attempt: u32,
    /// 1 if the transmission arrives, 0 if the channel lost it.
    #[schemars(range(max = 1))]
    pub delivered: u8,
    /// 1 for the second copy of a transmission the channel delivered twice, else 0.
    #[schemars(range(max = 1))]
    pub duplicate: u8,
}

impl LinkInfo {
    /// The arrival instant of a lost transmission.
    pub const NEVER: i64 = i64::MAX;

    /// True on an emulated channel.
    pub fn on_channel(&self) -> bool {
        self.link_seq != 0
    }
}

/// Uplink, robot → remote centre: the pose sampled at an update instant.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.Measurement.v2")]
pub struct Measurement {
    /// Common header.
    pub header: Header,
    /// Run time (ns) at which the pose was sampled.
    pub sample_time_ns: i64,
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Heading (rad).
    pub theta: f64,
    /// Index of the update this sample belongs to (0 = the initial sample). On an emulated
    /// channel: the update it starts if it gets through in time; a resend after a lost
    /// measurement repeats the index, one after a lost command takes the next.
    pub update_index: u64,
    /// On an emulated channel: the linear velocity the robot holds (m/s), for the
    /// controller's delay compensation; 0 otherwise.
    pub held_v: f64,
    /// On an emulated channel: the angular velocity the robot holds (rad/s); 0 otherwise.
    pub held_w: f64,
    /// What the channel did to this transmission.
    pub link: LinkInfo,
}
fixed_message!(Measurement, TopicId::Measurement, |m| all_finite(&[
    m.x, m.y, m.theta, m.held_v, m.held_w
]));

/// Downlink, scheduler → robot: the control to apply until the next update, and when to
/// sample next.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.Command.v2")]
pub struct Command {
    /// Common header.
    pub header: Header,
    /// Index of the update this command answers.
    pub update_index: u64,
    /// Linear velocity (m/s).
    pub v: f64,
    /// Angular velocity (rad/s).
    pub w: f64,
    /// Run time (ns) of the update instant `t_k` this command was computed for (the sample
    /// instant of its measurement).
    pub t_k_ns: i64,
    /// Run time (ns) at which the robot must sample and send its next measurement.
    pub t_next_ns: i64,
    /// Run time (ns) from which the robot applies `v`, `w`.
    pub apply_from_ns: i64,
    /// What the channel did to this transmission.
    pub link: LinkInfo,
}
fixed_message!(Command, TopicId::Command, |m| all_finite(&[m.v, m.w]));

/// Scheduler → controller: compute the control for this sampled pose.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.Wake.v2")]
pub struct Wake {
    /// Common header.
    pub header: Header,
    /// Index of the update.
    pub update_index: u64,
    /// Run time (ns) at which the pose was sampled.
    pub sample_time_ns: i64,
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Heading (rad).
    pub theta: f64,
    /// The controller's supervisor state after the previous update, as the scheduler last
    /// accepted it (its output's `phase`), or [`Wake::CONTEXT_UNKNOWN`]. A running controller
    /// keeps its own state; a restarted one (`--rejoin`) resumes from this.
    pub prev_phase: u8,
    /// 1 if the approach → tracking switch had happened by the previous update.
    #[schemars(range(max = 1))]
    pub prev_has_switch: u8,
    /// Run time (ns) of that switch, valid when `prev_has_switch == 1`.
    pub prev_switch_time_ns: i64,
}

impl Wake {
    /// [`Wake::prev_phase`] when the scheduler does not know the controller's state (a
    /// restarted scheduler before the controller's first output reached it).
    pub const CONTEXT_UNKNOWN: u8 = 0xFF;
}
fixed_message!(Wake, TopicId::Wake, |m| all_finite(&[m.x, m.y, m.theta]));

/// Controller → scheduler: the control law's output for one update.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.ControlOutput.v1")]
pub struct ControlOutput {
    /// Common header.
    pub header: Header,
    /// Index of the update.
    pub update_index: u64,
    /// Linear velocity (m/s).
    pub v: f64,
    /// Angular velocity (rad/s).
    pub w: f64,
    /// Lyapunov function value at the sampled pose.
    pub lyapunov: f64,
    /// Time derivative of the Lyapunov function at the sampled pose.
    pub lyapunov_rate: f64,
    /// Active law: 0 approaching, 1 tracking (wire code of `stc_core::supervisor::Phase`).
    #[schemars(range(max = 1))]
    pub phase: u8,
    /// 1 if the robot has arrived and is stopped, else 0.
    #[schemars(range(max = 1))]
    pub stopped: u8,
    /// 1 if the approach → tracking switch has happened (then `switch_time_ns` is valid).
    #[schemars(range(max = 1))]
    pub has_switch: u8,
    /// Run time (ns) of the approach → tracking switch, valid when `has_switch == 1`.
    pub switch_time_ns: i64,
    /// Run time (ns) at which the reference trajectory's clock starts.
    pub reference_epoch_ns: i64,
}
fixed_message!(ControlOutput, TopicId::ControlOutput, |m| all_finite(&[
    m.v,
    m.w,
    m.lyapunov,
    m.lyapunov_rate
]));

/// Scheduler → monitor: the predicted next update instant and why.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.Prediction.v1")]
pub struct PredictionMsg {
    /// Common header.
    pub header: Header,
    /// Index of the update the prediction was made at.
    pub update_index: u64,
    /// Run time (ns) of the current update instant.
    pub t_k_ns: i64,
    /// Predicted run time (ns) of the next update instant.
    pub t_next_ns: i64,
    /// Why the next update happens (wire code of `stc_core::trigger::TriggerReason`).
    pub reason: u8,
    /// Version of the plan the prediction used.
    pub plan_version: u64,
}
fixed_message!(PredictionMsg, TopicId::Prediction, |_m| true);

/// Which kind of service a process is (its [`Status`] names it, with its instance).
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ServiceId {
    /// Trajectory generator.
    Trajectory = 0,
    /// Robot plant (simulated robot); one process per robot.
    Plant = 1,
    /// Self-triggered scheduler.
    Scheduler = 2,
    /// Controller.
    Controller = 3,
    /// Channel-load monitor.
    Monitor = 4,
    /// The shared wireless medium (fleet runs over an emulated 802.11g channel).
    Medium = 5,
    /// The live viewer (`stc run --live`).
    Viewer = 6,
    /// The bridge that carries the wireless link to another host.
    Bridge = 7,
}

impl ServiceId {
    /// All services, in wire-code order.
    pub const ALL: [ServiceId; 8] = [
        ServiceId::Trajectory,
        ServiceId::Plant,
        ServiceId::Scheduler,
        ServiceId::Controller,
        ServiceId::Monitor,
        ServiceId::Medium,
        ServiceId::Viewer,
        ServiceId::Bridge,
    ];

    /// Lower-case name, used for node names, process names and logs.
    pub const fn name(self) -> &'static str {
        match self {
            ServiceId::Trajectory => "trajectory",
            ServiceId::Plant => "plant",
            ServiceId::Scheduler => "scheduler",
            ServiceId::Controller => "controller",
            ServiceId::Monitor => "monitor",
            ServiceId::Medium => "medium",
            ServiceId::Viewer => "viewer",
            ServiceId::Bridge => "bridge",
        }
    }

    /// The service of a name, if valid.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The wire code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The service of a wire code, if valid.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }
}

/// The life-cycle state reported in a [`Status`].
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ServiceState {
    /// All ports are open; waiting for [`RunCommand::Start`].
    Ready = 0,
    /// The run finished normally.
    Done = 1,
    /// The service failed; the run is invalid.
    Failed = 2,
}

impl ServiceState {
    /// The wire code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The state of a wire code, if valid.
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(ServiceState::Ready),
            1 => Some(ServiceState::Done),
            2 => Some(ServiceState::Failed),
            _ => None,
        }
    }
}

/// Number of slots of the per-topic count arrays in [`Status`] (≥ [`TopicId::COUNT`]).
pub const COUNT_SLOTS: usize = 16;

/// Every service → launcher: life-cycle state and this service's own message counts.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.Status.v1")]
pub struct Status {
    /// Common header.
    pub header: Header,
    /// Wire code of the [`ServiceId`] that sent it.
    pub service: u8,
    /// Wire code of the [`ServiceState`].
    pub state: u8,
    /// Which process of that kind: the robot of a per-robot service (the plant), else 0.
    pub instance: u32,
    /// Messages this service published, indexed by [`TopicId::index`].
    pub published: [u64; COUNT_SLOTS],
    /// Messages this service received, indexed by [`TopicId::index`].
    pub received: [u64; COUNT_SLOTS],
    /// Events this service counted, indexed by [`StatusEvent`].
    pub events: [u64; StatusEvent::COUNT],
}
fixed_message!(Status, TopicId::Status, |_m| true);

/// Events a service counts and reports in its [`Status`].
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StatusEvent {
    /// The plant stopped the robot: nothing came from the remote centre within its safety
    /// timeout after a measurement.
    SafetyStops = 0,
    /// Messages refused as corrupt or impossible (non-finite, out of order, unknown codes).
    Rejected = 1,
}

impl StatusEvent {
    /// Number of event slots in [`Status::events`].
    pub const COUNT: usize = 4;

    /// Index into [`Status::events`].
    pub const fn index(self) -> usize {
        self as usize
    }
}

impl Status {
    /// The sending service, if the code is valid.
    pub fn service_id(&self) -> Option<ServiceId> {
        ServiceId::from_code(self.service)
    }

    /// The reported state, if the code is valid.
    pub fn service_state(&self) -> Option<ServiceState> {
        ServiceState::from_code(self.state)
    }
}

/// A command in a [`RunControl`] message.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RunCommand {
    /// Start the run (run time 0 is now).
    Start = 0,
    /// Stop the run and exit.
    Stop = 1,
    /// [`RunControl::service`] died mid-run, was restarted and is connected again: its peers
    /// hand it what it is missing (history, the request in flight). Sent by `stc run
    /// --restart on-failure`.
    Rejoined = 2,
    /// The control loop is over (the plant is done): every service reports its final counts
    /// (a `Done` status) and waits for `Stop`.
    Finish = 3,
}

impl RunCommand {
    /// The wire code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The command of a wire code, if valid.
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(RunCommand::Start),
            1 => Some(RunCommand::Stop),
            2 => Some(RunCommand::Rejoined),
            3 => Some(RunCommand::Finish),
            _ => None,
        }
    }
}

/// Launcher → services: start or stop the run.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.RunControl.v2")]
pub struct RunControl {
    /// Common header.
    pub header: Header,
    /// Wire code of the [`RunCommand`].
    pub command: u8,
    /// [`RunCommand::Rejoined`]: wire code of the [`ServiceId`] restarted (else 0).
    pub service: u8,
    /// [`RunCommand::Rejoined`]: the signal that killed the previous process, 0 if none.
    pub signal: i32,
    /// [`RunCommand::Rejoined`]: the previous process's exit code, -1 if it was killed.
    pub exit_code: i32,
    /// [`RunCommand::Rejoined`]: the instance of the service restarted (see
    /// [`Status::instance`]).
    pub instance: u32,
}
fixed_message!(RunControl, TopicId::RunControl, |_m| true);

impl RunControl {
    /// A command without a service (`Start`, `Stop`, `Finish`).
    pub const fn command(command: RunCommand) -> Self {
        Self {
            header: Header::at(0),
            command: command.code(),
            service: 0,
            signal: 0,
            exit_code: -1,
            instance: 0,
        }
    }

    /// The service a [`RunCommand::Rejoined`] is about, if the code is valid.
    pub fn service_id(&self) -> Option<ServiceId> {
        ServiceId::from_code(self.service)
    }

    /// The command, if the code is valid.
    pub fn run_command(&self) -> Option<RunCommand> {
        RunCommand::from_code(self.command)
    }
}

/// The link's measured delay bound, centre bridge → scheduler, in a run split over two hosts
/// on the wall clock with `stc run --compensate-delay measured`: the bound the scheduler's
/// delay compensation uses for this robot's next updates. Host-local: it never crosses the
/// link and is not recorded (the commands' `apply_from_ns` are).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.LinkDelay.v1")]
pub struct LinkDelay {
    /// Common header (the bridge's run time when it measured the last round trip).
    pub header: Header,
    /// The bound (ns of run time): the [`LinkDelay::QUANTILE_PERCENT`] nearest-rank percentile
    /// of the round trips (measurement sent → its command received, on the robot's clock) of
    /// the last [`LinkDelay::WINDOW`] updates, plus the margin.
    pub bound_ns: i64,
    /// Updates' round trips measured so far; 0 before the first: the bound is then the
    /// link's own clock exchange's (the bridges' round trips) plus the margin.
    pub round_trips: u64,
}
fixed_message!(LinkDelay, TopicId::LinkDelay, |_m| true);

impl LinkDelay {
    /// How many of the last round trips the bound is taken over.
    pub const WINDOW: usize = 32;
    /// The percentile of them the bound is: the largest of up to 9, then the window's 90th
    /// (the 4th largest of 32). Not the maximum: one stray round trip would stretch the
    /// compensation for the next 32 updates, and a command that comes after its instant only
    /// applies on arrival, as without compensation.
    pub const QUANTILE_PERCENT: u64 = 90;
}

/// One step of the shared medium of a fleet run (medium → monitor), in the global time order
/// in which the medium resolved it: every send, delivery, loss and transmission attempt, and
/// the centre's answers. The monitor accounts for the channel from this log alone, exactly
/// as the in-process simulator accounts from the same steps.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.MediumStep.v1")]
pub struct MediumStep {
    /// Common header.
    pub header: Header,
    /// What happened ([`MediumStepKind`]'s wire code).
    pub kind: u8,
    /// A `Lost` step: 1 if the command was lost, 0 if the measurement was. An `Access`: 1 if
    /// it collided. `Unanswered`: 1 if the centre had made the update.
    #[schemars(range(max = 1))]
    pub flag: u8,
    /// The robot concerned (an access by a background station: 0, see `station`).
    pub robot: u32,
    /// Sample, arrival or drop instant; an access's start (ns).
    pub t_ns: i64,
    /// A `Command`: the robot's next sample instant ([`MediumStep::NONE`] if it holds to the
    /// horizon); an `Answered`: the command's `t_next`; an `Access`: its end (ns).
    pub t2_ns: i64,
    /// The update of the exchange.
    pub update_index: u64,
    /// A `Sample`: 0, or the n-th resend after a loss; an `Access`: 1 for a frame's first
    /// attempt, 2 for its first retry, …
    pub attempt: u32,
    /// An `Access`: the station (0 the access point, robot `i` is `i + 1`, then background).
    pub station: u32,
    /// An `Access`: the frame's tag.
    pub tag: u64,
    /// An `Access`: the frame's message bytes.
    pub payload_bytes: u32,
}
fixed_message!(MediumStep, TopicId::MediumLog, |_m| true);

impl MediumStep {
    /// [`MediumStep::t2_ns`] of a command after which the robot samples no more.
    pub const NONE: i64 = i64::MAX;
}

/// What a [`MediumStep`] records.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MediumStepKind {
    /// The robot sampled and sent its measurement.
    Sample = 0,
    /// The measurement reached the remote centre.
    Measurement = 1,
    /// The command reached the robot.
    Command = 2,
    /// The exchange failed (a frame was dropped at its retry limit).
    Lost = 3,
    /// A transmission attempt on the air.
    Access = 4,
    /// The remote centre answered a measurement with a command.
    Answered = 5,
    /// Nothing more happens before the horizon.
    End = 6,
    /// The run ends with the robot's exchange in flight (`flag`: the centre had made the
    /// update).
    Unanswered = 7,
}

impl MediumStepKind {
    /// Every kind, in wire-code order.
    pub const ALL: [MediumStepKind; 8] = [
        MediumStepKind::Sample,
        MediumStepKind::Measurement,
        MediumStepKind::Command,
        MediumStepKind::Lost,
        MediumStepKind::Access,
        MediumStepKind::Answered,
        MediumStepKind::End,
        MediumStepKind::Unanswered,
    ];

    /// The kind of a wire code, if valid.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }
}

/// One segment of a plan: constant `v`, `w` for `duration_ns`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.PlanSegmentWire.v1")]
pub struct PlanSegmentWire {
    /// Duration of the segment (ns).
    pub duration_ns: i64,
    /// Linear velocity (m/s).
    pub v: f64,
    /// Angular velocity (rad/s).
    pub w: f64,
}

impl PlanSegmentWire {
    /// True if `v` and `w` are finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&[self.v, self.w])
    }
}

/// User header of a plan message (trajectory generator → scheduler, controller, monitor);
/// the payload is `[PlanSegmentWire]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.PlanHeader.v1")]
pub struct PlanHeader {
    /// Common header.
    pub header: Header,
    /// Plan version, incremented by the generator for each new plan.
    pub version: u64,
    /// Start pose x (m) of the reference path.
    pub start_x: f64,
    /// Start pose y (m).
    pub start_y: f64,
    /// Start heading (rad).
    pub start_theta: f64,
    /// Number of segments in the payload (equals the slice length).
    pub segment_count: u32,
}

impl SliceHeader for PlanHeader {
    type Element = PlanSegmentWire;
    const TOPIC: TopicId = TopicId::Plan;
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn is_finite(&self) -> bool {
        all_finite(&[self.start_x, self.start_y, self.start_theta])
    }
    fn element_is_finite(element: &PlanSegmentWire) -> bool {
        element.is_finite()
    }
}

impl PlanHeader {
    /// True if the start pose is finite.
    pub fn is_finite(&self) -> bool {
        <Self as SliceHeader>::is_finite(self)
    }
}

/// One ground-truth pose sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.PoseSampleWire.v1")]
pub struct PoseSampleWire {
    /// Run time (ns) of the sample.
    pub t_ns: i64,
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Heading (rad).
    pub theta: f64,
}

impl PoseSampleWire {
    /// True if `x`, `y`, `theta` are finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&[self.x, self.y, self.theta])
    }
}

/// User header of a ground-truth message (plant → monitor; simulation only, not a wireless
/// access); the payload is `[PoseSampleWire]` covering one inter-update interval.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[type_name("stc.GroundTruthHeader.v2")]
pub struct GroundTruthHeader {
    /// Common header.
    pub header: Header,
    /// The interval's number: 0 for the first, +1 per interval. Without an emulated channel
    /// interval `k` is the one held under command `k`; with one, the robot may hold a command
    /// over several intervals (until a command applies, until a retransmit timeout).
    pub interval_index: u64,
    /// Updates made before the interval began: it is measured in the phase context of update
    /// `updates_before − 1`, the supervisor's initial context when 0 (a channel that lost the
    /// first measurement). `interval_index + 1` without an emulated channel.
    pub updates_before: u64,
    /// Run time (ns) of the interval's start.
    pub interval_start_ns: i64,
    /// Run time (ns) of the interval's end.
    pub interval_end_ns: i64,
    /// 1 for the last interval of the run, else 0.
    #[schemars(range(max = 1))]
    pub is_final: u8,
}

impl SliceHeader for GroundTruthHeader {
    type Element = PoseSampleWire;
    const TOPIC: TopicId = TopicId::GroundTruth;
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn element_is_finite(element: &PoseSampleWire) -> bool {
        element.is_finite()
    }
}

/// What a [`ViewItem`] is.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewKind {
    /// The robot's ground-truth pose and its reference at one instant.
    Pose = 0,
    /// An update: where the robot was measured at `t_k`, and the next instant predicted.
    Update = 1,
}

impl ViewKind {
    /// The wire code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The kind of a wire code, if valid.
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(ViewKind::Pose),
            1 => Some(ViewKind::Update),
            _ => None,
        }
    }
}

/// One element of a view frame: a pose sample or an update of the frame's robot.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("stc.ViewItem.v1")]
pub struct ViewItem {
    /// Run time (ns): of the sample, or the update instant `t_k`.
    pub t_ns: i64,
    /// A pose: the robot's `x`, `y`, `theta`; an update: where it was measured (`theta` too).
    pub x: f64,
    /// See `x` (m).
    pub y: f64,
    /// See `x` (rad).
    pub theta: f64,
    /// A pose: its reference's `x` (m); an update: 0.
    pub ref_x: f64,
    /// A pose: its reference's `y` (m); an update: 0.
    pub ref_y: f64,
    /// A pose: its reference's heading (rad); an update: 0.
    pub ref_theta: f64,
    /// An update: the next update instant predicted, `t_{k+1}` (ns); a pose: 0.
    pub next_t_ns: i64,
    /// [`ViewKind`] wire code.
    pub kind: u8,
}

impl ViewItem {
    /// True if every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&[self.x, self.y, self.theta, self.ref_x, self.ref_y, self.ref_theta])
    }
}

/// User header of a view frame (monitor → live viewer, `stc run --live`): one robot's running
/// counters as of the frame, computed by the monitor with the core's own metrics (so that the
/// last frame's equal the run's summary); the payload is what happened since the previous
/// frame, decimated for a browser ([`ViewItem`], at most [`ViewHeader::MAX_ITEMS`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("stc.ViewHeader.v1")]
pub struct ViewHeader {
    /// Common header; `t_ns` is the run time the counters are as of.
    pub header: Header,
    /// Updates so far.
    pub updates: u64,
    /// Wireless accesses so far (uplink plus downlink publishes).
    pub accesses: u64,
    /// Ground-truth samples the RMS distance is over.
    pub d_samples: u64,
    /// RMS distance to the reference so far (m); 0 while `d_samples == 0`.
    pub d_rms_m: f64,
    /// Fraction of the channel's time these accesses use over the horizon (802.11g airtime).
    pub channel_utilisation: f64,
    /// Accesses per second of the horizon.
    pub accesses_per_s: f64,
    /// Items the monitor could not send so far (0 unless a frame overflowed).
    pub dropped_items: u64,
    /// Number of items in the payload (equals the slice length).
    pub item_count: u32,
    /// 1 for the robot's last frame (the run's record is complete), else 0.
    pub final_frame: u8,
}

impl ViewHeader {
    /// Most items in one frame.
    pub const MAX_ITEMS: usize = 512;
}

impl SliceHeader for ViewHeader {
    type Element = ViewItem;
    const TOPIC: TopicId = TopicId::View;
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn is_finite(&self) -> bool {
        all_finite(&[self.d_rms_m, self.channel_utilisation, self.accesses_per_s])
    }
    fn element_is_finite(element: &ViewItem) -> bool {
        element.is_finite()
    }
}

/// A plan outside shared memory — its header and its segments — as the trace records it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanMessage {
    /// The header.
    pub header: PlanHeader,
    /// The segments.
    pub segments: Vec<PlanSegmentWire>,
}
