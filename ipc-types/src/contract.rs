//! The contract of every message: what a receiver accepts, checked in one place.
//!
//! Each message has a stateless check ([`Contract::check`]: finite values, valid codes and
//! flags, instants in order within the message), which the runner applies to everything it
//! receives before a task sees it, and the receivers share the stateful rules built here:
//! update sequencing ([`Sequence`]), instants against the run ([`check_instants`]), the
//! emulated link's transmissions ([`LinkReceiver`]), plans ([`plan_from_wire`]) and control
//! outputs ([`ControlOutput::validate`]). A refused message is counted and never acted on.
//!
//! Why this file is long: the contract of every message is here on purpose (one place to read
//! what any receiver accepts).

use crate::messages::{
    Command, ControlOutput, GroundTruthHeader, LinkInfo, Measurement, PlanHeader, PlanSegmentWire,
    PoseSampleWire, PredictionMsg, RunCommand, RunControl, ServiceId, ServiceState, Status, ViewHeader,
    ViewItem, ViewKind, Wake,
};
use stc_core::plan::{Plan, Segment};
use stc_core::supervisor::{Phase, PhaseContext};
use stc_core::{Nanos, Pose, TriggerReason, Velocity};

/// Why a wire plan was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanWireError {
    /// A NaN or infinite value.
    #[error("plan contains a non-finite value")]
    NotFinite,
    /// The header's count does not match the slice.
    #[error("plan header announces {announced} segments but carries {carried}")]
    CountMismatch {
        /// Segments announced in the header.
        announced: u32,
        /// Segments in the slice.
        carried: usize,
    },
    /// A segment of zero or negative duration.
    #[error("plan segment {0} has a non-positive duration")]
    BadDuration(usize),
    /// The segments' durations add up to more than an `i64` of nanoseconds (292 years).
    #[error("plan segments last longer than 2^63 ns in total (from segment {0} on)")]
    TooLong(usize),
    /// A finite start and finite velocities that still drive the path to a non-finite pose
    /// (overflow of `v · duration`).
    #[error("plan path reaches a non-finite pose")]
    PathNotFinite,
}

/// The plan a wire message describes, validated.
///
/// Never panics, whatever the message: a non-finite value, a count that does not match the
/// slice, a non-positive duration, durations summing past `i64::MAX` ns, or a path whose poses
/// overflow to infinity are refused with a [`PlanWireError`].
pub fn plan_from_wire(header: &PlanHeader, segments: &[PlanSegmentWire]) -> Result<Plan, PlanWireError> {
    if !(header.start_x.is_finite() && header.start_y.is_finite() && header.start_theta.is_finite()) {
        return Err(PlanWireError::NotFinite);
    }
    if header.segment_count as usize != segments.len() {
        return Err(PlanWireError::CountMismatch {
            announced: header.segment_count,
            carried: segments.len(),
        });
    }
    let mut out = Vec::with_capacity(segments.len());
    let mut total: i64 = 0;
    for (i, s) in segments.iter().enumerate() {
        if !s.is_finite() {
            return Err(PlanWireError::NotFinite);
        }
        if s.duration_ns <= 0 {
            return Err(PlanWireError::BadDuration(i));
        }
        // `Plan::new` adds the durations up: refuse a sum that would overflow.
        total = total
            .checked_add(s.duration_ns)
            .ok_or(PlanWireError::TooLong(i))?;
        out.push(Segment {
            duration: s.duration_ns,
            velocity: Velocity::new(s.v, s.w),
        });
    }
    let plan = Plan::new(Pose::new(header.start_x, header.start_y, header.start_theta), out);
    // Every segment's start pose (a knot of the plan) and the end pose must be finite.
    let mut t: i64 = 0;
    for s in plan.segments() {
        if !plan.piece_at(t).1.pose.is_finite() {
            return Err(PlanWireError::PathNotFinite);
        }
        t += s.duration;
    }
    if !plan.end().is_finite() {
        return Err(PlanWireError::PathNotFinite);
    }
    Ok(plan)
}

impl Measurement {
    /// The measured pose.
    pub fn pose(&self) -> Pose {
        Pose::new(self.x, self.y, self.theta)
    }
}

/// Why a controller output is not one the controller could have produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ControlOutputError {
    /// `v`, `w`, `V` or `V̇` is NaN or infinite.
    #[error("control output carries a non-finite value")]
    NotFinite,
    /// The phase code is not a [`Phase`].
    #[error("control output with invalid phase code {0}")]
    BadPhase(u8),
    /// A 0/1 flag with another value.
    #[error("control output flag `{field}` is {value}, expected 0 or 1")]
    BadFlag {
        /// Which flag.
        field: &'static str,
        /// The value found.
        value: u8,
    },
    /// The reference clock does not match the switch: the controller sends
    /// `reference_epoch_ns = switch_time_ns ≥ 0` after a switch and `0, 0` before it.
    #[error(
        "control output with reference epoch {epoch} ns inconsistent with its switch \
         (has_switch {has_switch}, switch time {switch_time} ns)"
    )]
    BadEpoch {
        /// `reference_epoch_ns`.
        epoch: i64,
        /// `has_switch`.
        has_switch: u8,
        /// `switch_time_ns`.
        switch_time: i64,
    },
}

impl ControlOutput {
    /// Checks that the output is one the controller can produce, and returns its phase
    /// context: every float finite, a known phase code, 0/1 flags, and a reference epoch equal
    /// to the (non-negative) switch time after a switch, 0 before it. Instants are not checked
    /// against the run's time here (the receiver knows `t_k` and the horizon).
    pub fn validate(&self) -> Result<PhaseContext, ControlOutputError> {
        if !self.is_finite() {
            return Err(ControlOutputError::NotFinite);
        }
        let phase = self.phase().ok_or(ControlOutputError::BadPhase(self.phase))?;
        for (field, value) in [("stopped", self.stopped), ("has_switch", self.has_switch)] {
            if value > 1 {
                return Err(ControlOutputError::BadFlag { field, value });
            }
        }
        let consistent = match self.has_switch {
            1 => self.switch_time_ns >= 0 && self.reference_epoch_ns == self.switch_time_ns,
            _ => self.switch_time_ns == 0 && self.reference_epoch_ns == 0,
        };
        if !consistent {
            return Err(ControlOutputError::BadEpoch {
                epoch: self.reference_epoch_ns,
                has_switch: self.has_switch,
                switch_time: self.switch_time_ns,
            });
        }
        Ok(PhaseContext {
            phase,
            reference_epoch: self.reference_epoch_ns,
        })
    }

    /// The commanded velocity.
    pub fn velocity(&self) -> Velocity {
        Velocity::new(self.v, self.w)
    }

    /// The phase, if the code is valid.
    pub fn phase(&self) -> Option<Phase> {
        Phase::from_code(self.phase)
    }

    /// The phase context the scheduler predicts in, if the phase code is valid.
    pub fn context(&self) -> Option<PhaseContext> {
        Some(PhaseContext {
            phase: self.phase()?,
            reference_epoch: self.reference_epoch_ns,
        })
    }

    /// The switch time, if the supervisor has switched.
    pub fn switch_time(&self) -> Option<i64> {
        (self.has_switch != 0).then_some(self.switch_time_ns)
    }
}

/// Why a transmission's [`LinkInfo`] is not one the emulated channel can have produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    /// `link_seq == 0`: not sent over the emulated channel, on a run that has one.
    #[error("transmission not sent over the emulated channel (link sequence 0)")]
    NotOnChannel,
    /// Channel information on a run without an emulated channel.
    #[error("channel information on a run without an emulated channel")]
    NoChannel,
    /// A 0/1 flag with another value.
    #[error("link flag `{field}` is {value}, expected 0 or 1")]
    BadFlag {
        /// Which flag.
        field: &'static str,
        /// The value found.
        value: u8,
    },
    /// A lost transmission marked as the copy of a duplicate (only delivered ones are).
    #[error("lost transmission {0} marked as a duplicate")]
    LostDuplicate(u64),
    /// An arrival before the send, later than the link's largest delay, or a lost one with an
    /// arrival instant.
    #[error(
        "transmission {seq} sent at {send} ns cannot arrive at {arrival} ns (largest delay {max_delay} ns)"
    )]
    BadArrival {
        /// Its link sequence number.
        seq: u64,
        /// `send_ns`.
        send: i64,
        /// `arrival_ns`.
        arrival: i64,
        /// The link's largest delay.
        max_delay: i64,
    },
    /// A sequence number that is neither the next one nor the last one (a duplicate).
    #[error("link sequence {got} while expecting {expected}")]
    UnknownSequence {
        /// The next number expected.
        expected: u64,
        /// The number received.
        got: u64,
    },
    /// The copy of a duplicate that differs from the transmission it copies, or a third copy.
    #[error("duplicate of transmission {0} does not match it")]
    BadDuplicate(u64),
    /// Sent before the previous transmission.
    #[error("transmission {seq} sent at {got} ns, before the previous one at {last} ns")]
    TimeBackwards {
        /// Its link sequence number.
        seq: u64,
        /// The previous transmission's send instant.
        last: i64,
        /// This one's.
        got: i64,
    },
}

/// What a valid transmission is, to its receiver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkEvent {
    /// A new transmission that arrived: act on it.
    Delivered,
    /// A new transmission the channel lost: nothing arrived.
    Lost,
    /// The second copy of the last transmission: discard it.
    Duplicate,
}

/// The receiving side of one direction of the emulated channel: checks each transmission's
/// [`LinkInfo`] against the previous one.
///
/// [`check`](Self::check) changes nothing; [`commit`](Self::commit) records a transmission
/// once every other check of the receiver has passed, so a refused message leaves the
/// receiver exactly as before.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkReceiver {
    max_delay: i64,
    last: Option<LinkInfo>,
    last_duplicated: bool,
}

impl LinkReceiver {
    /// A receiver for a link whose largest delay is `max_delay` ns.
    pub fn new(max_delay: i64) -> Self {
        Self {
            max_delay,
            last: None,
            last_duplicated: false,
        }
    }

    /// The last transmission recorded, if any.
    pub fn last(&self) -> Option<&LinkInfo> {
        self.last.as_ref()
    }

    /// What `link` is, or why it is impossible: flags other than 0/1, a lost duplicate, an
    /// arrival outside `[send, send + largest delay]` (or any arrival but
    /// [`LinkInfo::NEVER`] when lost), a sequence number other than the next one (or, for a
    /// duplicate, the last one), a duplicate that differs from what it copies or a second
    /// duplicate, a send instant before the previous one.
    pub fn check(&self, link: &LinkInfo) -> Result<LinkEvent, LinkError> {
        if !link.on_channel() {
            return Err(LinkError::NotOnChannel);
        }
        for (field, value) in [("delivered", link.delivered), ("duplicate", link.duplicate)] {
            if value > 1 {
                return Err(LinkError::BadFlag { field, value });
            }
        }
        if link.delivered == 0 && link.duplicate == 1 {
            return Err(LinkError::LostDuplicate(link.link_seq));
        }
        let arrival_ok = if link.delivered == 1 {
            link.arrival_ns >= link.send_ns && link.arrival_ns - link.send_ns <= self.max_delay
        } else {
            link.arrival_ns == LinkInfo::NEVER
        };
        if !arrival_ok {
            return Err(LinkError::BadArrival {
                seq: link.link_seq,
                send: link.send_ns,
                arrival: link.arrival_ns,
                max_delay: self.max_delay,
            });
        }
        let last_seq = self.last.map_or(0, |l| l.link_seq);
        if link.duplicate == 1 {
            let copy = LinkInfo {
                duplicate: 0,
                ..*link
            };
            return match self.last {
                Some(l) if l.link_seq == link.link_seq && l == copy && !self.last_duplicated => {
                    Ok(LinkEvent::Duplicate)
                }
                Some(l) if l.link_seq == link.link_seq => Err(LinkError::BadDuplicate(link.link_seq)),
                _ => Err(LinkError::UnknownSequence {
                    expected: last_seq,
                    got: link.link_seq,
                }),
            };
        }
        if link.link_seq != last_seq.saturating_add(1) {
            return Err(LinkError::UnknownSequence {
                expected: last_seq.saturating_add(1),
                got: link.link_seq,
            });
        }
        if let Some(l) = self.last {
            if link.send_ns < l.send_ns {
                return Err(LinkError::TimeBackwards {
                    seq: link.link_seq,
                    last: l.send_ns,
                    got: link.send_ns,
                });
            }
        }
        Ok(if link.delivered == 1 {
            LinkEvent::Delivered
        } else {
            LinkEvent::Lost
        })
    }

    /// Records a transmission [`check`](Self::check) accepted as `event`.
    pub fn commit(&mut self, link: &LinkInfo, event: LinkEvent) {
        match event {
            LinkEvent::Duplicate => self.last_duplicated = true,
            LinkEvent::Delivered | LinkEvent::Lost => {
                self.last = Some(*link);
                self.last_duplicated = false;
            }
        }
    }

    /// [`check`](Self::check), then [`commit`](Self::commit) if valid.
    pub fn accept(&mut self, link: &LinkInfo) -> Result<LinkEvent, LinkError> {
        let e = self.check(link)?;
        self.commit(link, e);
        Ok(e)
    }
}

impl Command {
    /// The commanded velocity.
    pub fn velocity(&self) -> Velocity {
        Velocity::new(self.v, self.w)
    }
}

impl Measurement {
    /// The command the robot holds (an emulated channel's measurements carry it).
    pub fn held(&self) -> Velocity {
        Velocity::new(self.held_v, self.held_w)
    }
}

impl GroundTruthHeader {
    /// True for the last ground-truth message of a run.
    pub fn final_interval(&self) -> bool {
        self.is_final != 0
    }
}

/// Why a receiver refuses a message. A refused message is counted and never acted on: the
/// receiver is left exactly as before.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// A NaN or infinite value.
    #[error("{0} carries a non-finite value")]
    NotFinite(&'static str),
    /// A code or flag outside its set of values.
    #[error("{message}: field `{field}` has the invalid value {value}")]
    BadField {
        /// Which message.
        message: &'static str,
        /// Which field.
        field: &'static str,
        /// The value found.
        value: i128,
    },
    /// An update index other than the next one expected.
    #[error("{message} for update {got} while expecting update {expected}")]
    UnexpectedUpdate {
        /// Which message.
        message: &'static str,
        /// The index expected.
        expected: u64,
        /// The index received.
        got: u64,
    },
    /// Instants out of order, before what was already seen, or outside the run.
    #[error("{message} for update {index} has impossible instants: {detail}")]
    BadInstants {
        /// Which message.
        message: &'static str,
        /// Its update (or interval) index.
        index: u64,
        /// What is wrong.
        detail: String,
    },
    /// A transmission the emulated channel cannot have produced, or channel information on a
    /// run without an emulated channel.
    #[error("{message} transmission refused: {error}")]
    Link {
        /// Which message.
        message: &'static str,
        /// What is wrong.
        error: LinkError,
    },
    /// A control output the controller cannot have produced.
    #[error("{0}")]
    ControlOutput(#[from] ControlOutputError),
    /// A plan that cannot be used.
    #[error("plan refused: {0}")]
    Plan(#[from] PlanWireError),
    /// A plan whose version is not newer than the one in use.
    #[error("plan version {got} is not newer than version {current} in use")]
    StalePlan {
        /// The version in use.
        current: u64,
        /// The version received.
        got: u64,
    },
    /// A message after the end of the run.
    #[error("{message} {index} after the end of the run")]
    RunOver {
        /// Which message.
        message: &'static str,
        /// Its update index.
        index: u64,
    },
    /// A message the receiver is not waiting for (a command while the robot awaits none).
    #[error("{message} {index} while none is awaited")]
    NotAwaited {
        /// Which message.
        message: &'static str,
        /// Its update index.
        index: u64,
    },
    /// A message this receiver takes only in some runs (a measured delay bound for a scheduler
    /// that compensates none).
    #[error("{message} refused: {why}")]
    NotInThisRun {
        /// Which message.
        message: &'static str,
        /// Why this run has no use for it.
        why: &'static str,
    },
    /// A restarted controller's first wake-up must say the supervisor state to resume from.
    #[error("wake-up {0} carries no supervisor state for a restarted controller to resume from")]
    UnknownContext(u64),
    /// The laws give a non-finite control or Lyapunov value for this pose (a finite pose so
    /// far away that `V` overflows); nothing is published.
    #[error("wake-up {0}: the control law gives a non-finite output")]
    NonFiniteOutput(u64),
    /// Ground truth after the final interval.
    #[error("ground truth for interval {0} after the final interval")]
    AfterFinal(u64),
}

/// The stateless part of a message's contract, which every receiver (the runner, before any
/// task sees the message) checks.
pub trait Contract {
    /// The message's name in refusals and logs.
    const NAME: &'static str;
    /// Checks what the message alone can tell: finite values, valid codes and flags,
    /// instants in order within the message.
    fn check(&self) -> Result<(), Refusal>;
    /// The simulated instant the message becomes known to its receiver: its arrival over the
    /// emulated link, else the instant it was computed for.
    fn sim_instant(&self) -> Nanos;
}

fn flag(message: &'static str, field: &'static str, value: u8) -> Result<(), Refusal> {
    if value > 1 {
        return Err(Refusal::BadField {
            message,
            field,
            value: value.into(),
        });
    }
    Ok(())
}

fn bad_instants(message: &'static str, index: u64, detail: String) -> Refusal {
    Refusal::BadInstants {
        message,
        index,
        detail,
    }
}

impl LinkInfo {
    /// What the information alone can tell: 0/1 flags, no lost duplicate, a lost transmission
    /// never arrives, a delivered one not before it is sent. Without a channel every field is
    /// 0. (The largest delay and the sequence are the receiver's: [`LinkReceiver`].)
    pub fn check_form(&self) -> Result<(), LinkError> {
        if !self.on_channel() {
            return if *self == LinkInfo::default() {
                Ok(())
            } else {
                Err(LinkError::NotOnChannel)
            };
        }
        for (field, value) in [("delivered", self.delivered), ("duplicate", self.duplicate)] {
            if value > 1 {
                return Err(LinkError::BadFlag { field, value });
            }
        }
        if self.delivered == 0 && self.duplicate == 1 {
            return Err(LinkError::LostDuplicate(self.link_seq));
        }
        let arrival_ok = if self.delivered == 1 {
            self.arrival_ns >= self.send_ns
        } else {
            self.arrival_ns == LinkInfo::NEVER
        };
        if !arrival_ok {
            return Err(LinkError::BadArrival {
                seq: self.link_seq,
                send: self.send_ns,
                arrival: self.arrival_ns,
                max_delay: i64::MAX,
            });
        }
        Ok(())
    }

    /// The arrival instant of a delivered transmission.
    pub fn arrival(&self) -> Option<Nanos> {
        (self.on_channel() && self.delivered == 1).then_some(self.arrival_ns)
    }

    /// True on a run without an emulated channel, or for a transmission the channel
    /// delivered (its first copy or a duplicate).
    pub fn delivered(&self) -> bool {
        !self.on_channel() || self.delivered == 1
    }
}

impl Contract for Measurement {
    const NAME: &'static str = "measurement";

    /// Finite pose and held command, a sample instant ≥ 0, a well-formed [`LinkInfo`] sent at
    /// the sample instant.
    fn check(&self) -> Result<(), Refusal> {
        if !self.is_finite() {
            return Err(Refusal::NotFinite(Self::NAME));
        }
        if self.sample_time_ns < 0 {
            return Err(bad_instants(
                Self::NAME,
                self.update_index,
                format!("sampled at {} ns, before the run", self.sample_time_ns),
            ));
        }
        self.link.check_form().map_err(|error| Refusal::Link {
            message: Self::NAME,
            error,
        })?;
        if self.link.on_channel() && self.link.send_ns != self.sample_time_ns {
            return Err(bad_instants(
                Self::NAME,
                self.update_index,
                format!(
                    "sent at {} ns, sampled at {} ns",
                    self.link.send_ns, self.sample_time_ns
                ),
            ));
        }
        Ok(())
    }

    fn sim_instant(&self) -> Nanos {
        self.link.arrival().unwrap_or(self.sample_time_ns)
    }
}

impl Contract for Command {
    const NAME: &'static str = "command";

    /// Finite velocities, `0 ≤ t_k ≤ apply_from ≤ t_next` with `t_k < t_next`, a well-formed
    /// [`LinkInfo`] sent no earlier than `t_k`.
    fn check(&self) -> Result<(), Refusal> {
        if !self.is_finite() {
            return Err(Refusal::NotFinite(Self::NAME));
        }
        let (t_k, apply, t_next) = (self.t_k_ns, self.apply_from_ns, self.t_next_ns);
        if !(0 <= t_k && t_k <= apply && apply <= t_next && t_k < t_next) {
            return Err(bad_instants(
                Self::NAME,
                self.update_index,
                format!("t_k = {t_k}, apply_from = {apply}, t_next = {t_next} ns are not in order"),
            ));
        }
        self.link.check_form().map_err(|error| Refusal::Link {
            message: Self::NAME,
            error,
        })?;
        if self.link.on_channel() && self.link.send_ns < t_k {
            return Err(bad_instants(
                Self::NAME,
                self.update_index,
                format!("sent at {} ns, before t_k = {t_k} ns", self.link.send_ns),
            ));
        }
        Ok(())
    }

    fn sim_instant(&self) -> Nanos {
        self.link.arrival().unwrap_or(self.t_k_ns)
    }
}

impl Contract for Wake {
    const NAME: &'static str = "wake-up";

    /// A finite pose, a sample instant ≥ 0, a known (or unknown-marked) previous phase and a
    /// 0/1 switch flag.
    fn check(&self) -> Result<(), Refusal> {
        if !self.is_finite() {
            return Err(Refusal::NotFinite(Self::NAME));
        }
        if self.sample_time_ns < 0 {
            return Err(bad_instants(
                Self::NAME,
                self.update_index,
                format!("sampled at {} ns, before the run", self.sample_time_ns),
            ));
        }
        if self.prev_phase != Wake::CONTEXT_UNKNOWN && Phase::from_code(self.prev_phase).is_none() {
            return Err(Refusal::BadField {
                message: Self::NAME,
                field: "prev_phase",
                value: self.prev_phase.into(),
            });
        }
        flag(Self::NAME, "prev_has_switch", self.prev_has_switch)
    }

    fn sim_instant(&self) -> Nanos {
        self.sample_time_ns
    }
}

impl Contract for ControlOutput {
    const NAME: &'static str = "control output";

    /// [`ControlOutput::validate`].
    fn check(&self) -> Result<(), Refusal> {
        self.validate().map(|_| ()).map_err(Refusal::from)
    }

    fn sim_instant(&self) -> Nanos {
        self.header.t_ns
    }
}

impl Contract for PredictionMsg {
    const NAME: &'static str = "prediction";

    /// A known trigger reason and `0 ≤ t_k < t_next`.
    fn check(&self) -> Result<(), Refusal> {
        if TriggerReason::from_code(self.reason).is_none() {
            return Err(Refusal::BadField {
                message: Self::NAME,
                field: "reason",
                value: self.reason.into(),
            });
        }
        if !(0 <= self.t_k_ns && self.t_k_ns < self.t_next_ns) {
            return Err(bad_instants(
                Self::NAME,
                self.update_index,
                format!("t_k = {} ns, t_next = {} ns", self.t_k_ns, self.t_next_ns),
            ));
        }
        Ok(())
    }

    fn sim_instant(&self) -> Nanos {
        self.t_k_ns
    }
}

impl Contract for Status {
    const NAME: &'static str = "status";

    /// A known service and state.
    fn check(&self) -> Result<(), Refusal> {
        if self.service_id().is_none() {
            return Err(Refusal::BadField {
                message: Self::NAME,
                field: "service",
                value: self.service.into(),
            });
        }
        if self.service_state().is_none() {
            return Err(Refusal::BadField {
                message: Self::NAME,
                field: "state",
                value: self.state.into(),
            });
        }
        Ok(())
    }

    fn sim_instant(&self) -> Nanos {
        self.header.t_ns
    }
}

impl Contract for RunControl {
    const NAME: &'static str = "run control";

    /// A known command; a `Rejoined` names a known service.
    fn check(&self) -> Result<(), Refusal> {
        let command = self.run_command().ok_or(Refusal::BadField {
            message: Self::NAME,
            field: "command",
            value: self.command.into(),
        })?;
        if command == RunCommand::Rejoined && ServiceId::from_code(self.service).is_none() {
            return Err(Refusal::BadField {
                message: Self::NAME,
                field: "service",
                value: self.service.into(),
            });
        }
        Ok(())
    }

    fn sim_instant(&self) -> Nanos {
        self.header.t_ns
    }
}

impl Contract for crate::messages::MediumStep {
    const NAME: &'static str = "medium step";

    /// A known kind, a 0/1 flag, instants ≥ 0, an access that ends after it starts, and a
    /// command's next sample not before its arrival.
    fn check(&self) -> Result<(), Refusal> {
        use crate::messages::{MediumStep, MediumStepKind};
        let kind = MediumStepKind::from_code(self.kind).ok_or(Refusal::BadField {
            message: Self::NAME,
            field: "kind",
            value: self.kind.into(),
        })?;
        flag(Self::NAME, "flag", self.flag)?;
        let bad = |detail: String| Err(bad_instants(Self::NAME, self.update_index, detail));
        if self.t_ns < 0 {
            return bad(format!("t = {} ns", self.t_ns));
        }
        match kind {
            MediumStepKind::Access if self.t2_ns <= self.t_ns => {
                bad(format!("access [{}, {}) ns", self.t_ns, self.t2_ns))
            }
            MediumStepKind::Command if self.t2_ns != MediumStep::NONE && self.t2_ns < self.t_ns => {
                bad(format!(
                    "next sample {} ns before the arrival {} ns",
                    self.t2_ns, self.t_ns
                ))
            }
            _ => Ok(()),
        }
    }

    fn sim_instant(&self) -> Nanos {
        self.t_ns
    }
}

impl Contract for crate::messages::LinkDelay {
    const NAME: &'static str = "link delay";

    /// A bound ≥ 0.
    fn check(&self) -> Result<(), Refusal> {
        if self.bound_ns < 0 {
            return Err(Refusal::BadField {
                message: Self::NAME,
                field: "bound_ns",
                value: self.bound_ns.into(),
            });
        }
        Ok(())
    }

    fn sim_instant(&self) -> Nanos {
        self.header.t_ns
    }
}

/// The stateless contract of a slice message: its header and elements together.
pub trait SliceContract: crate::messages::SliceHeader {
    /// The message's name in refusals and logs.
    const NAME: &'static str;
    /// Checks what the message alone can tell.
    fn check(&self, elements: &[Self::Element]) -> Result<(), Refusal>;
}

impl SliceContract for PlanHeader {
    const NAME: &'static str = "plan";

    /// [`plan_from_wire`] accepts it.
    fn check(&self, elements: &[PlanSegmentWire]) -> Result<(), Refusal> {
        plan_from_wire(self, elements).map(|_| ()).map_err(Refusal::from)
    }
}

impl SliceContract for GroundTruthHeader {
    const NAME: &'static str = "ground truth";

    /// Finite samples strictly increasing in time inside `[start, end)`, `0 ≤ start < end`,
    /// a 0/1 final flag.
    fn check(&self, samples: &[PoseSampleWire]) -> Result<(), Refusal> {
        if !samples.iter().all(PoseSampleWire::is_finite) {
            return Err(Refusal::NotFinite(Self::NAME));
        }
        flag(Self::NAME, "is_final", self.is_final)?;
        let (start, end) = (self.interval_start_ns, self.interval_end_ns);
        let bad = |detail: String| Err(bad_instants(Self::NAME, self.interval_index, detail));
        if !(0 <= start && start < end) {
            return bad(format!("interval [{start}, {end}) ns"));
        }
        let mut after = start.checked_sub(1);
        for s in samples {
            if after.is_some_and(|a| s.t_ns <= a) || s.t_ns < start || s.t_ns >= end {
                return bad(format!(
                    "sample at {} ns out of order or outside [{start}, {end})",
                    s.t_ns
                ));
            }
            after = Some(s.t_ns);
        }
        Ok(())
    }
}

impl ViewHeader {
    /// True for a robot's last frame.
    pub fn is_final(&self) -> bool {
        self.final_frame != 0
    }
}

impl SliceContract for ViewHeader {
    const NAME: &'static str = "view frame";

    /// Finite counters and items, no negative rate or distance (none at all without samples),
    /// a 0/1 final flag, as many items as the header says and at most
    /// [`ViewHeader::MAX_ITEMS`], known item kinds, instants not before 0.
    fn check(&self, items: &[ViewItem]) -> Result<(), Refusal> {
        let finite = crate::messages::SliceHeader::is_finite(self);
        if !finite || !items.iter().all(ViewItem::is_finite) {
            return Err(Refusal::NotFinite(Self::NAME));
        }
        flag(Self::NAME, "final_frame", self.final_frame)?;
        let bad = |field: &'static str, value: i128| {
            Err(Refusal::BadField {
                message: Self::NAME,
                field,
                value,
            })
        };
        if self.item_count as usize != items.len() || items.len() > ViewHeader::MAX_ITEMS {
            return bad("item_count", self.item_count.into());
        }
        if self.d_rms_m < 0.0 || (self.d_samples == 0 && self.d_rms_m != 0.0) {
            return bad("d_rms_m", self.d_rms_m as i128);
        }
        if self.channel_utilisation < 0.0 || self.accesses_per_s < 0.0 {
            return bad("channel_utilisation", self.channel_utilisation as i128);
        }
        if self.header.t_ns < 0 {
            return bad("header.t_ns", self.header.t_ns.into());
        }
        for item in items {
            if ViewKind::from_code(item.kind).is_none() {
                return bad("kind", item.kind.into());
            }
            if item.t_ns < 0 {
                return bad("t_ns", item.t_ns.into());
            }
        }
        Ok(())
    }
}

/// The next update index a receiver expects on one topic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sequence {
    next: u64,
}

impl Sequence {
    /// A sequence expecting `next`.
    pub fn starting_at(next: u64) -> Self {
        Self { next }
    }

    /// The index expected next.
    pub fn next(&self) -> u64 {
        self.next
    }

    /// `Ok` if `got` is the index expected.
    pub fn check(&self, message: &'static str, got: u64) -> Result<(), Refusal> {
        if got == self.next {
            Ok(())
        } else {
            Err(Refusal::UnexpectedUpdate {
                message,
                expected: self.next,
                got,
            })
        }
    }

    /// The expected index was accepted: expect the one after it.
    pub fn advance(&mut self) {
        self.next = self.next.saturating_add(1);
    }

    /// Expect `next` from now on (a restarted receiver taking up the loop).
    pub fn resume_at(&mut self, next: u64) {
        self.next = next;
    }
}

/// Checks an update's instants against the run: `earliest ≤ t`, and `t < t_next ≤ horizon`
/// when a next instant is given (else `t ≤ horizon`).
pub fn check_instants(
    message: &'static str,
    index: u64,
    earliest: Nanos,
    t: Nanos,
    t_next: Option<Nanos>,
    horizon: Nanos,
) -> Result<(), Refusal> {
    if t < earliest {
        return Err(bad_instants(
            message,
            index,
            format!("t = {t} ns is before {earliest} ns"),
        ));
    }
    match t_next {
        None if t > horizon => Err(bad_instants(
            message,
            index,
            format!("t = {t} ns is after the horizon {horizon} ns"),
        )),
        Some(next) if next <= t || next > horizon => Err(bad_instants(
            message,
            index,
            format!("t_next = {next} ns is not in (t = {t}, horizon = {horizon}] ns"),
        )),
        _ => Ok(()),
    }
}

/// The link information a receiver accepts: the emulated channel's transmissions on a run
/// that has one ([`LinkReceiver::check`]), nothing but zeros on a run without.
pub fn check_no_link(message: &'static str, link: &LinkInfo) -> Result<(), Refusal> {
    if *link == LinkInfo::default() {
        Ok(())
    } else {
        Err(Refusal::Link {
            message,
            error: LinkError::NoChannel,
        })
    }
}

impl ServiceState {
    /// True for `Done`.
    pub fn is_done(self) -> bool {
        self == ServiceState::Done
    }
}
