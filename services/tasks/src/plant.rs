//! The robot: one plant for every clock and link.
//!
//! The plant holds each command from the remote centre until the instant it says, samples its
//! pose at the commanded instant and sends it (uplink). It also publishes its true pose on the
//! metric grid (ground truth), a simulation-only topic that is not a wireless access.
//!
//! [`PlantLogic`] is the robot's physics ([`stc_core::plant::Plant`]) driven by a schedule of
//! holds — "keep command `u` until `t`" — that only the link end fills in: without a channel a
//! command applies when it arrives and holds until its `t_next`; over an emulated channel the
//! core's [`RobotEnd`] decides (apply from the command's instant, resend after the
//! retransmit timeout, hold to the horizon when nothing can apply before it). Time is injected:
//! the runner passes `now` — in sim mode the simulated instant (a command's arrival, a
//! deadline's own instant), on the wall clock the elapsed run time — so the same logic runs in
//! lockstep and in real time. The robot's motion is integrated piece by piece, one piece per
//! hold, exactly as the in-process simulator holds them; each piece is one ground-truth
//! interval.
//!
//! Why this file is long: one plant for every clock and link (direct, emulated channel, shared
//! medium), as the redesign asked.

use std::collections::VecDeque;

use ipc_types::contract::{check_instants, check_no_link, LinkEvent, LinkReceiver, Refusal, Sequence};
use ipc_types::messages::{
    Command, GroundTruthHeader, Header, LinkInfo, Measurement, PoseSampleWire, ServiceId,
};
use ipc_types::TopicId;
use stc_core::channel::{RobotEnd, RobotNext};
use stc_core::plant::{Plant, PoseSample};
use stc_core::{Nanos, RunSpec, Velocity};
use stc_runtime::{ClockMode, Context, Input, Msg, Outbox, Task, TaskError};

const COMMAND: &str = "command";

/// One thing the plant publishes, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantOutput {
    /// A measurement transmission (over an emulated channel: lost, delivered, or the second
    /// copy of a duplicate).
    Measurement(Measurement),
    /// The ground truth of one piece of constant command.
    GroundTruth(GroundTruthHeader, Vec<PoseSampleWire>),
}

/// What the plant publishes after an input.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlantStep {
    /// Measurements and ground truth, in the order they happened.
    pub outputs: Vec<PlantOutput>,
    /// The run is over (the last interval is among the outputs).
    pub done: bool,
}

impl PlantStep {
    /// The measurements of the step.
    pub fn measurements(&self) -> impl Iterator<Item = &Measurement> {
        self.outputs.iter().filter_map(|o| match o {
            PlantOutput::Measurement(m) => Some(m),
            PlantOutput::GroundTruth(..) => None,
        })
    }

    /// The ground-truth intervals of the step.
    pub fn intervals(&self) -> impl Iterator<Item = (&GroundTruthHeader, &[PoseSampleWire])> {
        self.outputs.iter().filter_map(|o| match o {
            PlantOutput::GroundTruth(h, s) => Some((h, s.as_slice())),
            PlantOutput::Measurement(_) => None,
        })
    }
}

/// What the robot does once its holds are done.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Then {
    /// Sample and send a measurement at the end of the last hold.
    Send,
    /// The run is over at the end of the last hold.
    End,
    /// Wait for the command of the measurement sent.
    Await,
}

/// The robot's end of the link: who decides what the robot holds until when.
#[derive(Debug, Clone)]
enum Link {
    /// No channel: the command of update `k` applies on arrival (at once in sim mode) and
    /// holds until its `t_next`.
    Direct {
        /// The update whose command comes next.
        expected: Sequence,
        /// The measurement awaiting its command: update index and sample instant.
        awaiting: Option<(u64, Nanos)>,
    },
    /// An emulated channel ([`RobotEnd`]), with the downlink's receiving checks.
    Emulated {
        robot: Box<RobotEnd>,
        downlink: LinkReceiver,
    },
    /// The shared medium of a fleet (`stc_core::fleet::coordinator`): the medium hands over
    /// each command when it arrives, and a notice when the exchange was lost, saying which
    /// update the next measurement starts.
    Shared {
        /// The update the next measurement starts.
        next_update: u64,
        /// The measurement awaiting its command: update index and sample instant.
        awaiting: Option<(u64, Nanos)>,
        /// What the medium hands over, numbered 1, 2, …
        received: Sequence,
        /// When the first measurement is sent.
        first_sample: Nanos,
    },
}

/// The plant's logic (see the module documentation).
#[derive(Debug, Clone)]
pub struct PlantLogic {
    plant: Plant,
    horizon: Nanos,
    grid: Nanos,
    /// The command held now.
    held: Velocity,
    /// Commands to hold, each until an instant, in order; then `then`.
    holds: VecDeque<(Velocity, Nanos)>,
    then: Then,
    link: Link,
    /// Updates heard of (their commands delivered or lost): the ground truth from now on is
    /// measured in the context of the last of them.
    heard: u64,
    next_interval: u64,
    started: bool,
    over: bool,
    clock: ClockMode,
    /// Wall clock: stop the robot if no command follows a measurement within this long.
    safety_timeout: Option<Nanos>,
    /// When the measurement still waiting for its command was sent.
    awaiting_since: Option<Nanos>,
    safety_stops: u64,
    scratch: Vec<PoseSample>,
    /// Buffers of published steps, handed back by [`recycle`](Self::recycle): a step then
    /// allocates nothing (in lockstep, one deadline and one command per update).
    spare: Spare,
}

/// The buffers of published steps, for the next ones.
#[derive(Debug, Clone, Default)]
struct Spare {
    outputs: Vec<PlantOutput>,
    samples: Vec<Vec<PoseSampleWire>>,
}

impl PlantLogic {
    /// A plant at the scenario's start pose at run time 0, standing still, on `clock`.
    pub fn new(spec: &RunSpec, clock: ClockMode) -> Self {
        Self::with_link(spec, clock, None)
    }

    /// A robot of a fleet, on the shared medium, sending its first measurement at
    /// `first_sample` (lockstep only: the medium is emulated in simulated time).
    pub fn over_medium(spec: &RunSpec, first_sample: Nanos) -> Self {
        Self::with_link(spec, ClockMode::Sim, Some(first_sample))
    }

    fn with_link(spec: &RunSpec, clock: ClockMode, medium: Option<Nanos>) -> Self {
        let link = match (medium, spec.channel) {
            (Some(first_sample), _) => Link::Shared {
                next_update: 0,
                awaiting: None,
                received: Sequence::starting_at(1),
                first_sample,
            },
            (None, channel) => match channel {
                Some(cfg) => Link::Emulated {
                    robot: Box::new(RobotEnd::new(cfg, spec.trigger.horizon)),
                    downlink: LinkReceiver::new(cfg.downlink.max_delay()),
                },
                None => Link::Direct {
                    expected: Sequence::default(),
                    awaiting: None,
                },
            },
        };
        Self {
            plant: Plant::for_spec(spec),
            horizon: spec.trigger.horizon,
            grid: spec.metric_step,
            held: Velocity::ZERO,
            holds: VecDeque::new(),
            then: Then::Await,
            link,
            heard: 0,
            next_interval: 0,
            started: false,
            over: false,
            clock,
            safety_timeout: spec
                .realism
                .and_then(|r| r.safety_timeout_s)
                .and_then(stc_core::time::from_seconds),
            awaiting_since: None,
            safety_stops: 0,
            scratch: Vec::new(),
            spare: Spare::default(),
        }
    }

    /// True once the horizon has been reached.
    pub fn is_over(&self) -> bool {
        self.over
    }

    /// Times the robot was stopped for hearing nothing within its safety timeout.
    pub fn safety_stops(&self) -> u64 {
        self.safety_stops
    }

    /// The update whose command the robot waits for and the instant its measurement was
    /// sampled, if any.
    pub fn awaiting(&self) -> Option<(u64, Nanos)> {
        match &self.link {
            Link::Direct { awaiting, .. } | Link::Shared { awaiting, .. } => *awaiting,
            Link::Emulated { robot, .. } => robot.awaiting(),
        }
    }

    /// The run starts: the first measurement at run time 0 (and, over an emulated channel,
    /// whatever the robot does until a command is awaited). Empty if already started.
    pub fn start(&mut self) -> PlantStep {
        let mut step = self.new_step();
        if !self.started {
            self.started = true;
            match self.link {
                // Switched on later: it stands still until then.
                Link::Shared { first_sample, .. } if first_sample > 0 => {
                    self.schedule(&[(Velocity::ZERO, first_sample)], Then::Send)
                }
                _ => self.send(0, &mut step),
            }
        }
        step
    }

    /// When the plant must act next without a command: the end of its next hold, or on the
    /// wall clock the safety stop while a command is overdue.
    pub fn deadline(&self) -> Option<Nanos> {
        let hold = self.holds.front().map(|(_, until)| *until);
        let safety = match (self.clock, self.safety_timeout, self.awaiting_since) {
            (ClockMode::Wall, Some(timeout), Some(since)) if self.held != Velocity::ZERO && !self.over => {
                Some(since.saturating_add(timeout))
            }
            _ => None,
        };
        match (hold, safety) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// The deadline has come (or passed, on the wall clock): the holds that end by `now` are
    /// done, and what follows them happens (a measurement, the end of the run).
    pub fn on_deadline(&mut self, now: Nanos) -> PlantStep {
        let mut step = self.new_step();
        self.advance(now, &mut step);
        step
    }

    /// A command from the scheduler, received at `now` (in sim mode its arrival).
    ///
    /// Refused, and not acted on: a command that breaks its contract
    /// ([`Contract::check`](ipc_types::Contract::check)), channel information on a run without a channel (or, over
    /// an emulated channel, an impossible transmission: [`LinkReceiver::check`]), a command
    /// while none is awaited, for another update than the one awaited, computed for another
    /// instant than the awaited measurement's, or reaching past the horizon; over an emulated
    /// channel also a delivered command that would apply before it arrives (unless that is
    /// after the horizon) or sent before its measurement; anything after the run. The second
    /// copy of a duplicate is discarded (an empty step).
    pub fn on_command(&mut self, cmd: &Command, now: Nanos) -> Result<PlantStep, Refusal> {
        use ipc_types::Contract;
        cmd.check()?;
        let mut step = self.new_step();
        let horizon = self.horizon;
        match &mut self.link {
            Link::Direct { expected, awaiting } => {
                check_no_link(COMMAND, &cmd.link)?;
                if self.over {
                    return Err(Refusal::RunOver {
                        message: COMMAND,
                        index: cmd.update_index,
                    });
                }
                let Some((k, t_s)) = *awaiting else {
                    return Err(Refusal::NotAwaited {
                        message: COMMAND,
                        index: cmd.update_index,
                    });
                };
                debug_assert_eq!(k, expected.next());
                expected.check(COMMAND, cmd.update_index)?;
                check_instants(COMMAND, k, t_s, cmd.t_k_ns, Some(cmd.t_next_ns), horizon)?;
                if cmd.t_k_ns != t_s {
                    return Err(Refusal::BadInstants {
                        message: COMMAND,
                        index: k,
                        detail: format!("t_k = {} ns, the measurement was sampled at {t_s} ns", cmd.t_k_ns),
                    });
                }
                expected.advance();
                *awaiting = None;
                self.heard += 1;
                // It applies when it arrives: at its t_k in lockstep, now on the wall clock.
                let apply = cmd.apply_from_ns.max(now).min(cmd.t_next_ns);
                let then = if cmd.t_next_ns >= horizon {
                    Then::End
                } else {
                    Then::Send
                };
                self.schedule(&[(self.held, apply), (cmd.velocity(), cmd.t_next_ns)], then);
            }
            Link::Emulated { robot, downlink } => {
                let event = downlink.check(&cmd.link).map_err(|error| Refusal::Link {
                    message: COMMAND,
                    error,
                })?;
                // The second copy of a command (possibly the last one, after the end).
                if event == LinkEvent::Duplicate {
                    downlink.commit(&cmd.link, event);
                    return Ok(step);
                }
                if self.over {
                    return Err(Refusal::RunOver {
                        message: COMMAND,
                        index: cmd.update_index,
                    });
                }
                let Some((expected, t_s)) = robot.awaiting() else {
                    return Err(Refusal::NotAwaited {
                        message: COMMAND,
                        index: cmd.update_index,
                    });
                };
                Sequence::starting_at(expected).check(COMMAND, cmd.update_index)?;
                let (t_k, apply, t_next) = (cmd.t_k_ns, cmd.apply_from_ns, cmd.t_next_ns);
                let delivered = event == LinkEvent::Delivered;
                if t_k != t_s
                    || t_next > horizon
                    || (delivered && apply < cmd.link.arrival_ns.min(horizon))
                    || cmd.link.send_ns < t_s
                {
                    return Err(Refusal::BadInstants {
                        message: COMMAND,
                        index: cmd.update_index,
                        detail: format!(
                            "t_k = {t_k}, apply_from = {apply}, t_next = {t_next}, sent at {}, arriving at {} ns \
                             for the measurement sampled at {t_s} ns",
                            cmd.link.send_ns, cmd.link.arrival_ns
                        ),
                    });
                }
                downlink.commit(&cmd.link, event);
                let next = robot
                    .on_command(expected, delivered, cmd.velocity(), apply, t_next)
                    .expect("the awaited update was checked");
                let holds: Vec<(Velocity, Nanos)> = next.holds().to_vec();
                self.schedule(&holds, then_of(next.next));
            }
            Link::Shared {
                next_update,
                awaiting,
                received,
                ..
            } => {
                if self.over {
                    return Err(Refusal::RunOver {
                        message: COMMAND,
                        index: cmd.update_index,
                    });
                }
                received.check(COMMAND, cmd.link.link_seq)?;
                let Some((k, t_s)) = *awaiting else {
                    return Err(Refusal::NotAwaited {
                        message: COMMAND,
                        index: cmd.update_index,
                    });
                };
                let bad = |detail: String| Refusal::BadInstants {
                    message: COMMAND,
                    index: cmd.update_index,
                    detail,
                };
                if cmd.t_k_ns != t_s {
                    return Err(bad(format!(
                        "t_k = {} ns, the measurement was sampled at {t_s} ns",
                        cmd.t_k_ns
                    )));
                }
                if cmd.link.delivered == 1 {
                    // The command of update k, arrived: it applies from its arrival, and the
                    // robot samples next at its instant, or at once if that has passed.
                    Sequence::starting_at(k).check(COMMAND, cmd.update_index)?;
                    let arrival = cmd.link.arrival_ns;
                    if arrival < t_s || cmd.t_next_ns > horizon {
                        return Err(bad(format!(
                            "arrives at {arrival} ns, t_next = {} ns",
                            cmd.t_next_ns
                        )));
                    }
                    received.advance();
                    *awaiting = None;
                    *next_update = k + 1;
                    self.heard += 1;
                    let then = if cmd.t_next_ns >= horizon {
                        Then::End
                    } else {
                        Then::Send
                    };
                    self.schedule(&[(self.held, arrival), (cmd.velocity(), cmd.t_next_ns)], then);
                } else {
                    // The exchange was lost: the notice says which update the next
                    // measurement starts (the next one if the centre made this one) and
                    // when it goes (its `t_next`, the instant of the loss).
                    if !(k..=k + 1).contains(&cmd.update_index) {
                        return Err(Refusal::UnexpectedUpdate {
                            message: COMMAND,
                            expected: k,
                            got: cmd.update_index,
                        });
                    }
                    received.advance();
                    *awaiting = None;
                    *next_update = cmd.update_index;
                    self.heard += cmd.update_index - k;
                    let then = if cmd.t_next_ns >= horizon {
                        Then::End
                    } else {
                        Then::Send
                    };
                    self.schedule(&[(self.held, cmd.t_next_ns)], then);
                }
            }
        }
        self.awaiting_since = None;
        // On the wall clock a command that applies on arrival takes effect now.
        self.advance_holds(now, &mut step);
        Ok(step)
    }

    /// An empty step, in the buffers of a published one if it was handed back.
    fn new_step(&mut self) -> PlantStep {
        PlantStep {
            outputs: std::mem::take(&mut self.spare.outputs),
            done: false,
        }
    }

    /// Takes back the buffers of a step that has been published, for the next steps.
    pub fn recycle(&mut self, mut step: PlantStep) {
        // An empty step (no input for the plant) has no buffer to give.
        if step.outputs.capacity() <= self.spare.outputs.capacity() {
            return;
        }
        for o in &mut step.outputs {
            // A step holds at most a few intervals: keep as many buffers.
            if let PlantOutput::GroundTruth(_, samples) = o {
                if self.spare.samples.len() < 4 {
                    self.spare.samples.push(std::mem::take(samples));
                }
            }
        }
        step.outputs.clear();
        self.spare.outputs = step.outputs;
    }

    /// Replaces what the robot does from now on.
    fn schedule(&mut self, holds: &[(Velocity, Nanos)], then: Then) {
        self.holds.clear();
        self.holds.extend(holds.iter().copied());
        self.then = then;
    }

    /// Does what is due by `now`: the safety stop, the holds that end, and what follows them.
    fn advance(&mut self, now: Nanos, step: &mut PlantStep) {
        if let (ClockMode::Wall, Some(deadline)) = (self.clock, self.deadline()) {
            let safety_due = self.holds.is_empty() && now >= deadline;
            if safety_due {
                tracing::warn!("plant: no command within the safety timeout: robot stopped");
                self.integrate(self.held, now.min(self.horizon), step);
                self.held = Velocity::ZERO;
                self.safety_stops += 1;
                return;
            }
        }
        self.advance_holds(now, step);
    }

    /// Holds every command whose hold ends by `now`; after the last one, sends or ends.
    fn advance_holds(&mut self, now: Nanos, step: &mut PlantStep) {
        while let Some(&(u, until)) = self.holds.front() {
            if until > now {
                return;
            }
            self.holds.pop_front();
            let last = self.holds.is_empty();
            if !last {
                // A change of command at its own instant.
                self.integrate(u, until, step);
                continue;
            }
            // The last hold ends where the robot samples, which on the wall clock is when it
            // gets to it; a sample due before the horizon but taken after it ends the run.
            let end = now.min(self.horizon);
            let then = if end >= self.horizon { Then::End } else { self.then };
            match then {
                Then::End => {
                    self.integrate(u, self.horizon, step);
                    self.over = true;
                    step.done = true;
                }
                Then::Send => {
                    self.integrate(u, end, step);
                    self.send(end, step);
                }
                Then::Await => self.integrate(u, end, step),
            }
        }
    }

    /// Moves the robot under `u` until `until`, publishing the piece as one interval.
    fn integrate(&mut self, u: Velocity, until: Nanos, step: &mut PlantStep) {
        self.held = u;
        let start = self.plant.time();
        if until <= start {
            return;
        }
        self.scratch.clear();
        self.plant.hold(u, until, self.grid, &mut self.scratch);
        let mut samples = self.spare.samples.pop().unwrap_or_default();
        samples.clear();
        samples.extend(self.scratch.iter().map(PoseSampleWire::from));
        let updates_before = match &self.link {
            Link::Direct { .. } | Link::Shared { .. } => self.heard,
            Link::Emulated { robot, .. } => robot.updates_heard(),
        };
        step.outputs.push(PlantOutput::GroundTruth(
            GroundTruthHeader {
                header: Header::at(start),
                interval_index: self.next_interval,
                updates_before,
                interval_start_ns: start,
                interval_end_ns: until,
                is_final: (until >= self.horizon) as u8,
            },
            samples,
        ));
        self.next_interval += 1;
    }

    /// Samples at `t` and sends the measurement.
    fn send(&mut self, t: Nanos, step: &mut PlantStep) {
        let pose = self.plant.measured();
        let mut m = Measurement {
            header: Header::at(t),
            sample_time_ns: t,
            x: pose.x,
            y: pose.y,
            theta: pose.theta,
            ..Default::default()
        };
        self.awaiting_since = Some(t);
        match &mut self.link {
            Link::Direct { expected, awaiting } => {
                m.update_index = expected.next();
                *awaiting = Some((m.update_index, t));
                self.then = Then::Await;
                step.outputs.push(PlantOutput::Measurement(m));
            }
            Link::Shared {
                next_update,
                awaiting,
                ..
            } => {
                m.update_index = *next_update;
                *awaiting = Some((m.update_index, t));
                self.then = Then::Await;
                step.outputs.push(PlantOutput::Measurement(m));
            }
            Link::Emulated { robot, .. } => {
                let up = robot.send(t);
                m.update_index = up.update_index;
                (m.held_v, m.held_w) = (up.held.v, up.held.w);
                m.link = LinkInfo {
                    link_seq: up.link_seq,
                    send_ns: t,
                    arrival_ns: up.arrival().unwrap_or(LinkInfo::NEVER),
                    attempt: up.attempt,
                    delivered: up.tx.delivered as u8,
                    duplicate: 0,
                };
                step.outputs.push(PlantOutput::Measurement(m));
                if up.tx.duplicated {
                    let mut copy = m;
                    copy.link.duplicate = 1;
                    step.outputs.push(PlantOutput::Measurement(copy));
                }
                let holds: Vec<(Velocity, Nanos)> = up.step.holds().to_vec();
                self.schedule(&holds, then_of(up.step.next));
                if up.step.next == RobotNext::End && holds.is_empty() {
                    self.over = true;
                    step.done = true;
                }
            }
        }
    }
}

fn then_of(next: RobotNext) -> Then {
    match next {
        RobotNext::Send(_) => Then::Send,
        RobotNext::End => Then::End,
        RobotNext::AwaitCommand => Then::Await,
    }
}

/// The plant as a service: one process per robot.
pub struct PlantTask {
    robot: u32,
    logic: PlantLogic,
}

impl PlantTask {
    /// The plant of this process's robot.
    pub fn new(ctx: &Context) -> Self {
        let robot = ctx.process.instance;
        let logic = if ctx.graph.shape.medium {
            PlantLogic::over_medium(ctx.spec(robot), ctx.fleet.first_samples[robot as usize])
        } else {
            PlantLogic::new(ctx.spec(robot), ctx.clock())
        };
        Self { robot, logic }
    }

    /// The measurements first: the control loop waits for them, while the ground truth goes
    /// to the monitor, which orders what it records by time whatever the topics' interleaving.
    fn publish(&mut self, step: PlantStep, out: &mut Outbox<'_>) -> anyhow::Result<()> {
        for m in step.measurements() {
            out.publish(self.robot, *m)?;
        }
        for (h, samples) in step.intervals() {
            out.publish_slice(self.robot, *h, samples)?;
        }
        self.logic.recycle(step);
        Ok(())
    }
}

impl Task for PlantTask {
    fn process(&mut self, now: Nanos, input: Input<'_>, out: &mut Outbox<'_>) -> Result<(), TaskError> {
        let step = match input {
            Input::Start => self.logic.start(),
            Input::Message {
                msg: Msg::Command(cmd),
                ..
            } => self.logic.on_command(cmd, now)?,
            Input::Deadline => self.logic.on_deadline(now),
            // A restarted scheduler gets the measurement it must answer from the uplink's
            // history (nothing is sent again over the link), unless the run is over.
            Input::Rejoined(r) if r.service == ServiceId::Scheduler && !self.logic.is_over() => {
                tracing::info!("plant: handing the measurement in flight to the restarted scheduler");
                out.redeliver(TopicId::Measurement, self.robot)?;
                PlantStep::default()
            }
            _ => PlantStep::default(),
        };
        self.publish(step, out)?;
        Ok(())
    }

    fn deadline(&self) -> Option<Nanos> {
        self.logic.deadline()
    }

    fn is_done(&self) -> bool {
        self.logic.is_over()
    }

    fn safety_stops(&self) -> u64 {
        self.logic.safety_stops()
    }
}
