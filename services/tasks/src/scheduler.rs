//! The self-triggered scheduler: on each measurement (uplink) it wakes the controller, takes
//! its control, predicts the next update instant with the core's rule, and sends the command
//! `{v, w, t_k, t_{k+1}}` to the robot (downlink). [`SchedulerLogic`] is the pure step
//! function of one robot, [`SchedulerTask`] the service (one per run, a logic per robot).
//!
//! Why this file is long: the scheduler's logic for the direct link, the emulated channel and
//! the shared medium is one state machine.

use ipc_types::contract::{
    check_instants, check_no_link, plan_from_wire, LinkEvent, LinkReceiver, Refusal, Sequence,
};
use ipc_types::messages::{
    Command, ControlOutput, Header, LinkDelay, LinkInfo, Measurement, PredictionMsg, ServiceId, Wake,
};
use ipc_types::TopicId;
use stc_core::channel::{CentreEnd, CentreNext};
use stc_core::{next_on_grid, Nanos, PhaseContext, Plan, Pose, Predictor, RunSpec};
use stc_runtime::{ClockMode, Context, DelayBound, Input, Msg, Outbox, Task, TaskError};

const MEASUREMENT: &str = "measurement";
const CONTROL: &str = "control output";

/// The remote centre's end of an emulated channel (`[channel]` scenarios).
#[derive(Debug, Clone)]
struct ChannelSide {
    centre: CentreEnd,
    uplink: LinkReceiver,
    /// The second copy of the last command, when the channel duplicated it.
    duplicate: Option<Command>,
}

/// A measurement being served: what the law is computed for.
#[derive(Debug, Clone, Copy)]
struct Served {
    m: Measurement,
    /// The instant and state the law is computed for: the sample's without a channel, the
    /// delay-compensated ones with one.
    t_decide: Nanos,
    state: Pose,
}

/// The scheduler's state: the plan, and the update in progress.
///
/// Every message is validated before it touches the state: a refused message (an `Err`, or a
/// stale plan) changes nothing but the [`rejected`](Self::rejected) count, so the next valid
/// message is handled exactly as if the refused one had never come.
#[derive(Debug, Clone)]
pub struct SchedulerLogic {
    spec: RunSpec,
    plan: Option<(u64, Plan)>,
    /// A measurement that arrived before the plan, served once the plan is known.
    waiting: Option<Served>,
    /// The measurement whose control is awaited.
    serving: Option<Served>,
    channel: Option<ChannelSide>,
    /// The centre's model of the robot (the servo's velocity on the P3-DX model).
    predictor: Predictor,
    next_measurement: Sequence,
    /// The `t_next` of the last command sent: the earliest instant of the next measurement.
    earliest_sample: Nanos,
    /// True once a command reached the horizon.
    over: bool,
    rejected: u64,
    /// The controller's state after the last accepted output (phase, has_switch, switch
    /// time), handed to the controller with every wake-up.
    context: (u8, u8, Nanos),
    /// A restarted scheduler that has not taken up the loop yet (see
    /// [`rejoining`](Self::rejoining)).
    resuming: bool,
    /// On the shared medium: the number of the next delivery expected.
    medium: Option<Sequence>,
    /// On the wall clock over a direct link: a rule with a fixed period keeps the run's grid
    /// ([`next_on_grid`]) instead of counting its period from each (late) sample.
    on_grid: bool,
    /// On the wall clock over a direct link: the delay compensation's bound, if compensated
    /// (`stc run --compensate-delay`).
    compensation: Option<Compensation>,
}

/// The bound the wall clock's delay compensation uses.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Compensation {
    /// Configured.
    Fixed(Nanos),
    /// Measured by the centre's link bridge: the latest bound it published (none yet: no
    /// compensation).
    Measured(Option<Nanos>),
}

impl Compensation {
    fn bound(self) -> Option<Nanos> {
        match self {
            Compensation::Fixed(b) => Some(b),
            Compensation::Measured(b) => b,
        }
    }
}

impl SchedulerLogic {
    /// A scheduler for a scenario.
    pub fn new(spec: RunSpec) -> Self {
        let initial = stc_core::Supervisor::new(spec.controller).phase().code();
        let channel = spec.channel.map(|cfg| ChannelSide {
            centre: CentreEnd::new(cfg, spec.trigger.horizon),
            uplink: LinkReceiver::new(cfg.uplink.max_delay()),
            duplicate: None,
        });
        Self {
            context: (initial, 0, 0),
            resuming: false,
            predictor: Predictor::new(&spec),
            spec,
            plan: None,
            waiting: None,
            serving: None,
            channel,
            next_measurement: Sequence::default(),
            earliest_sample: 0,
            over: false,
            rejected: 0,
            medium: None,
            on_grid: false,
            compensation: None,
        }
    }

    /// A scheduler on the wall clock over a direct link: the next instant of a periodic (or
    /// continuous) rule is the run's grid point of the next update, whenever the robot took
    /// its sample, so a late sample delays no later one ([`next_on_grid`]). In lockstep
    /// every sample is on the grid and this changes nothing.
    pub fn on_the_wall_clock(mut self) -> Self {
        self.on_grid = self.channel.is_none() && self.medium.is_none();
        self
    }

    /// A scheduler on the wall clock over a direct link that compensates the link's delay
    /// (the paper's reference [28], as an emulated `[channel]` does with its configured
    /// delay): each update's law is computed for the state predicted at `t_s + bound` under
    /// the command the robot holds, and its command applies from that instant, so the robot
    /// applies it where the law assumed it would. The bound is configured, or measured by the
    /// link bridge ([`on_link_delay`](Self::on_link_delay)). Without a channel or medium only.
    pub fn compensating_delay(mut self, bound: DelayBound) -> Self {
        if self.channel.is_none() && self.medium.is_none() {
            self.compensation = Some(match bound {
                DelayBound::Fixed(b) => Compensation::Fixed(b),
                DelayBound::Measured => Compensation::Measured(None),
            });
        }
        self
    }

    /// The link bridge's measured delay bound (refused if malformed, or if this scheduler
    /// compensates no measured delay): the bound of the next updates.
    pub fn on_link_delay(&mut self, d: &LinkDelay) -> Result<(), Refusal> {
        use ipc_types::Contract;
        let r = d.check().and(match self.compensation {
            Some(Compensation::Measured(_)) => Ok(()),
            _ => Err(Refusal::NotInThisRun {
                message: LinkDelay::NAME,
                why: "this scheduler compensates no measured delay (--compensate-delay measured)",
            }),
        });
        self.count(r)?;
        self.compensation = Some(Compensation::Measured(Some(d.bound_ns)));
        Ok(())
    }

    /// The instant and state a measurement's law is computed for on a direct link: the
    /// sample's, or with delay compensation `t_s + bound` and the pose predicted there under
    /// the command the robot holds (not past the horizon: the run's last instants are decided
    /// as sampled).
    fn decision(&self, m: &Measurement) -> (Nanos, Pose) {
        let t = m.sample_time_ns;
        match self.compensation.and_then(Compensation::bound) {
            Some(b) if b > 0 && t.saturating_add(b) < self.spec.trigger.horizon => {
                let t_decide = t + b;
                let state = self
                    .predictor
                    .advance(m.pose(), self.predictor.held(), t, t_decide);
                (t_decide, state)
            }
            _ => (t, m.pose()),
        }
    }

    /// A scheduler of a robot on the shared medium: each measurement comes as the medium
    /// delivered it (numbered 1, 2, … by the medium) and is decided at once, for its sample
    /// instant; after a lost exchange the robot sends again before the instant last
    /// commanded, and the run is over only when the robots are.
    pub fn over_medium(spec: RunSpec) -> Self {
        Self {
            medium: Some(Sequence::starting_at(1)),
            ..Self::new(spec)
        }
    }

    /// A scheduler restarted mid-run: it takes up the loop at the first measurement it gets
    /// (the one in flight, re-delivered from the uplink's history), whatever its update
    /// index, and learns the controller's state from the controller's next output.
    pub fn rejoining(spec: RunSpec) -> Self {
        Self {
            context: (Wake::CONTEXT_UNKNOWN, 0, 0),
            resuming: true,
            ..Self::new(spec)
        }
    }

    /// The wake-up of the update being served, if its control is still awaited (to ask a
    /// restarted controller again).
    pub fn in_flight(&self) -> Option<Wake> {
        self.serving.map(|m| self.wake_for(&m))
    }

    /// Messages refused so far (measurements, control outputs and stale plans).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    fn count<T>(&mut self, r: Result<T, Refusal>) -> Result<T, Refusal> {
        if r.is_err() {
            self.rejected += 1;
        }
        r
    }

    /// A new plan version; returns the wake-up of a measurement that was waiting for it.
    ///
    /// A plan whose version is not newer than the one in use is refused (counted in
    /// [`rejected`](Self::rejected), returns `None`); [`accept_plan`](Self::accept_plan)
    /// says why.
    pub fn on_plan(&mut self, version: u64, plan: Plan) -> Option<Wake> {
        self.accept_plan(version, plan).unwrap_or(None)
    }

    /// [`on_plan`](Self::on_plan) with the refusal of a stale version as an error.
    pub fn accept_plan(&mut self, version: u64, plan: Plan) -> Result<Option<Wake>, Refusal> {
        // The plan in use, published again (by a restarted trajectory generator): nothing
        // changes, and nothing is wrong.
        if matches!(&self.plan, Some((current, p)) if *current == version && *p == plan) {
            return Ok(None);
        }
        let r = match self.plan {
            Some((current, _)) if version <= current => Err(Refusal::StalePlan {
                current,
                got: version,
            }),
            _ => Ok(()),
        };
        self.count(r)?;
        self.plan = Some((version, plan));
        Ok(self.waiting.take().map(|m| self.serve(m)))
    }

    /// The plan version in use, if any.
    pub fn plan_version(&self) -> Option<u64> {
        self.plan.as_ref().map(|p| p.0)
    }

    /// A measurement: returns the wake-up for the controller (or `None` until a plan is known).
    ///
    /// Refused: a non-finite pose, an update index other than the next one, a measurement
    /// while another update is being served, one sampled before the last command's `t_next`
    /// or after the horizon, and any measurement after the command that ended the run.
    pub fn on_measurement(&mut self, m: &Measurement) -> Result<Option<Wake>, Refusal> {
        if self.channel.is_some() {
            let r = self.channel_measurement(m);
            return self.count(r);
        }
        let r = match self.medium {
            Some(delivery) => self.check_delivered(&delivery, m),
            None => check_no_link(MEASUREMENT, &m.link),
        }
        .and_then(|()| self.check_measurement(m));
        self.count(r)?;
        if let Some(delivery) = &mut self.medium {
            delivery.advance();
        }
        if self.resuming {
            self.resuming = false;
            self.next_measurement.resume_at(m.update_index);
        }
        self.next_measurement.advance();
        let (t_decide, state) = self.decision(m);
        Ok(self.serve_once_planned(Served {
            m: *m,
            t_decide,
            state,
        }))
    }

    /// Serves a measurement, or keeps it until the plan is known.
    fn serve_once_planned(&mut self, served: Served) -> Option<Wake> {
        if self.plan.is_none() {
            self.waiting = Some(served);
            return None;
        }
        Some(self.serve(served))
    }

    /// A measurement transmission over the emulated channel: the second copy of a duplicate
    /// is discarded, a lost one only tells when the robot sends again (or that it will not),
    /// a delivered one is served at its decision instant unless it is too late for any
    /// command to apply before the horizon.
    fn channel_measurement(&mut self, m: &Measurement) -> Result<Option<Wake>, Refusal> {
        let event = {
            let ch = self.channel.as_ref().expect("a channel run");
            ch.uplink.check(&m.link).map_err(|error| Refusal::Link {
                message: MEASUREMENT,
                error,
            })?
        };
        if event != LinkEvent::Duplicate {
            self.check_measurement(m)?;
        }
        let horizon = self.spec.trigger.horizon;
        let ch = self.channel.as_mut().expect("a channel run");
        ch.uplink.commit(&m.link, event);
        let delay = m.link.arrival_ns.saturating_sub(m.link.send_ns);
        let next = match event {
            LinkEvent::Duplicate => return Ok(None),
            LinkEvent::Lost => {
                ch.centre
                    .on_measurement(m.sample_time_ns, false, 0, m.pose(), m.held(), &self.predictor)
            }
            LinkEvent::Delivered => {
                ch.centre
                    .on_measurement(m.sample_time_ns, true, delay, m.pose(), m.held(), &self.predictor)
            }
        };
        let cfg = self.spec.channel.expect("a channel run");
        match next {
            CentreNext::Lost { run_over } => {
                self.earliest_sample = cfg.retry_at(m.sample_time_ns, horizon);
                self.over = run_over;
                Ok(None)
            }
            CentreNext::TooLate => {
                self.over = true;
                Ok(None)
            }
            CentreNext::Decide { t_decide, state } => {
                self.next_measurement.advance();
                Ok(self.serve_once_planned(Served {
                    m: *m,
                    t_decide,
                    state,
                }))
            }
        }
    }

    /// A measurement as the shared medium delivered it: the next delivery, arrived.
    fn check_delivered(&self, delivery: &Sequence, m: &Measurement) -> Result<(), Refusal> {
        let delivered =
            m.link.delivered == 1 && m.link.duplicate == 0 && m.link.arrival_ns != LinkInfo::NEVER;
        if !delivered {
            return Err(Refusal::BadField {
                message: MEASUREMENT,
                field: "link.delivered",
                value: m.link.delivered.into(),
            });
        }
        delivery.check(MEASUREMENT, m.link.link_seq)
    }

    fn check_measurement(&self, m: &Measurement) -> Result<(), Refusal> {
        use ipc_types::Contract;
        m.check()?;
        if self.over {
            return Err(Refusal::RunOver {
                message: MEASUREMENT,
                index: m.update_index,
            });
        }
        let horizon = self.spec.trigger.horizon;
        let t = m.sample_time_ns;
        if self.resuming {
            return check_instants(MEASUREMENT, m.update_index, 0, t, None, horizon);
        }
        if self.serving.is_some() || self.waiting.is_some() {
            // Another update is still being served.
            return Err(Refusal::UnexpectedUpdate {
                message: MEASUREMENT,
                expected: self.next_measurement.next(),
                got: m.update_index,
            });
        }
        self.next_measurement.check(MEASUREMENT, m.update_index)?;
        check_instants(
            MEASUREMENT,
            m.update_index,
            self.earliest_sample,
            t,
            None,
            horizon,
        )
    }

    fn serve(&mut self, s: Served) -> Wake {
        self.serving = Some(s);
        self.wake_for(&s)
    }

    fn wake_for(&self, s: &Served) -> Wake {
        let (prev_phase, prev_has_switch, prev_switch_time_ns) = self.context;
        Wake {
            header: Header::at(s.m.sample_time_ns),
            update_index: s.m.update_index,
            sample_time_ns: s.t_decide,
            x: s.state.x,
            y: s.state.y,
            theta: s.state.theta,
            prev_phase,
            prev_has_switch,
            prev_switch_time_ns,
        }
    }

    /// The controller's output: predict the next instant and build prediction and command.
    ///
    /// Refused: a non-finite value (`v`, `w`, `V` or `V̇`), an output for another update
    /// than the one being served, an unknown phase code, flags other than 0/1, and a
    /// reference epoch that does not match the switch or lies after the update.
    pub fn on_control(&mut self, out: &ControlOutput) -> Result<(PredictionMsg, Command), Refusal> {
        let r = self.check_control(out);
        let (served, ctx) = self.count(r)?;
        let m = served.m;
        let (version, plan) = self
            .plan
            .as_ref()
            .expect("a measurement is served only with a plan");
        let t_k = m.sample_time_ns;
        let grid = self
            .on_grid
            .then(|| next_on_grid(&self.spec.trigger, 0, m.update_index, t_k))
            .flatten();
        let p = grid.unwrap_or_else(|| {
            self.predictor.predict(
                &self.spec.trigger,
                &self.spec.controller,
                plan,
                ctx,
                served.t_decide,
                served.state,
                out.velocity(),
            )
        });
        self.serving = None;
        self.context = (out.phase, out.has_switch, out.switch_time_ns);
        let prediction = PredictionMsg {
            header: Header::at(t_k),
            update_index: out.update_index,
            t_k_ns: t_k,
            t_next_ns: p.next,
            reason: p.reason.code(),
            plan_version: *version,
        };
        let mut command = Command {
            header: Header::at(t_k),
            update_index: out.update_index,
            v: out.v,
            w: out.w,
            t_k_ns: t_k,
            t_next_ns: p.next,
            apply_from_ns: t_k,
            link: LinkInfo::default(),
        };
        let horizon = self.spec.trigger.horizon;
        match (&mut self.channel, self.spec.channel) {
            (Some(ch), Some(cfg)) => {
                let arrival = m.link.arrival_ns;
                let down = ch.centre.send_command(t_k, arrival, served.t_decide, p.next);
                command.apply_from_ns = down.apply_from;
                if down.tx.delivered {
                    self.predictor.command_applied(out.velocity(), down.apply_from);
                }
                command.t_next_ns = down.t_next;
                command.header = Header::at(down.send);
                command.link = LinkInfo {
                    link_seq: down.link_seq,
                    send_ns: down.send,
                    arrival_ns: down.arrival().unwrap_or(LinkInfo::NEVER),
                    attempt: 0,
                    delivered: down.tx.delivered as u8,
                    duplicate: 0,
                };
                ch.duplicate = down.tx.duplicated.then(|| {
                    let mut copy = command;
                    copy.link.duplicate = 1;
                    copy
                });
                self.earliest_sample = if down.tx.delivered {
                    down.t_next
                } else {
                    cfg.retry_at(t_k, horizon)
                };
                self.over = down.run_over;
            }
            _ if self.medium.is_some() => {
                // A lost exchange makes the robot send again at once, possibly before the
                // instant commanded, and possibly after the command that reached the horizon.
                // (The shared medium takes the unicycle model only, which holds no state.)
                self.earliest_sample = t_k.saturating_add(1);
            }
            _ => {
                // With delay compensation the command applies from the instant its law was
                // computed for, and the robot samples next no earlier.
                let apply_from = served.t_decide;
                command.apply_from_ns = apply_from;
                command.t_next_ns = p.next.max(apply_from);
                self.predictor.command_applied(out.velocity(), apply_from);
                self.earliest_sample = command.t_next_ns;
                self.over = command.t_next_ns >= horizon;
            }
        }
        Ok((prediction, command))
    }

    /// The second copy of the command [`on_control`](Self::on_control) just returned, when
    /// the emulated channel duplicated it (publish it after the first); taken once.
    pub fn take_duplicate(&mut self) -> Option<Command> {
        self.channel.as_mut().and_then(|c| c.duplicate.take())
    }

    /// True once no measurement can follow: the last command reached the horizon, or (over
    /// an emulated channel) the robot will not send again before it.
    pub fn is_over(&self) -> bool {
        self.over
    }

    fn check_control(&self, out: &ControlOutput) -> Result<(Served, PhaseContext), Refusal> {
        let ctx = out.validate().map_err(Refusal::from)?;
        let served = match self.serving {
            Some(s) if s.m.update_index == out.update_index => s,
            Some(s) => {
                return Err(Refusal::UnexpectedUpdate {
                    message: CONTROL,
                    expected: s.m.update_index,
                    got: out.update_index,
                })
            }
            None => {
                return Err(Refusal::NotAwaited {
                    message: CONTROL,
                    index: out.update_index,
                })
            }
        };
        if ctx.reference_epoch > served.t_decide {
            return Err(Refusal::BadInstants {
                message: CONTROL,
                index: out.update_index,
                detail: format!(
                    "reference epoch {} ns after the update's instant {} ns",
                    ctx.reference_epoch, served.t_decide
                ),
            });
        }
        Ok((served, ctx))
    }

    /// True when the last command sent ends the run (its `t_next` is the horizon).
    pub fn is_last(&self, cmd: &Command) -> bool {
        cmd.t_next_ns >= self.spec.trigger.horizon
    }
}

/// One robot's scheduler in the service.
struct Robot {
    id: u32,
    logic: SchedulerLogic,
    /// A restarted scheduler continues its predecessor's numbering from the first measurement
    /// it takes up (one command and one prediction per update).
    renumber: bool,
}

/// The scheduler as a service: one [`SchedulerLogic`] per robot of the run.
pub struct SchedulerTask {
    robots: Vec<Robot>,
}

impl SchedulerTask {
    /// The scheduler of a run (resuming, for a restarted process).
    pub fn new(ctx: &Context) -> Self {
        let robots = ctx
            .robots()
            .map(|id| {
                let spec = ctx.spec(id).clone();
                let logic = if ctx.graph.shape.medium {
                    SchedulerLogic::over_medium(spec)
                } else if ctx.rejoin() {
                    SchedulerLogic::rejoining(spec)
                } else {
                    SchedulerLogic::new(spec)
                };
                let logic = match (ctx.clock(), ctx.args.compensate_delay) {
                    (ClockMode::Wall, Some(bound)) => logic.on_the_wall_clock().compensating_delay(bound),
                    (ClockMode::Wall, None) => logic.on_the_wall_clock(),
                    (ClockMode::Sim, _) => logic,
                };
                Robot {
                    id,
                    logic,
                    renumber: ctx.rejoin(),
                }
            })
            .collect();
        Self { robots }
    }

    fn robot(&mut self, id: u32) -> Result<&mut Robot, TaskError> {
        self.robots
            .iter_mut()
            .find(|r| r.id == id)
            .ok_or_else(|| TaskError::Fatal(anyhow::anyhow!("no robot {id} in this run")))
    }
}

impl Task for SchedulerTask {
    fn process(&mut self, _now: Nanos, input: Input<'_>, out: &mut Outbox<'_>) -> Result<(), TaskError> {
        match input {
            Input::Message { robot, msg } => {
                let r = self.robot(robot)?;
                match msg {
                    Msg::Plan(h, segments) => {
                        let plan = plan_from_wire(h, segments).map_err(Refusal::from)?;
                        if let Some(w) = r.logic.accept_plan(h.version, plan)? {
                            out.publish(robot, w)?;
                        }
                    }
                    Msg::Measurement(m) => {
                        let wake = r.logic.on_measurement(m)?;
                        if r.renumber {
                            r.renumber = false;
                            out.resume_numbering(TopicId::Command, robot, m.update_index)?;
                            out.resume_numbering(TopicId::Prediction, robot, m.update_index)?;
                            tracing::info!("scheduler: rejoined the run at update {}", m.update_index);
                        }
                        if let Some(w) = wake {
                            out.publish(robot, w)?;
                        }
                    }
                    Msg::LinkDelay(d) => r.logic.on_link_delay(d)?,
                    Msg::ControlOutput(o) => {
                        let (prediction, command) = r.logic.on_control(o)?;
                        // The command first: the robot waits for it; the prediction is for the
                        // monitor only.
                        out.publish(robot, command)?;
                        // The channel's second copy of a duplicated command: one more access.
                        if let Some(copy) = r.logic.take_duplicate() {
                            out.publish(robot, copy)?;
                        }
                        out.publish(robot, prediction)?;
                    }
                    _ => {}
                }
            }
            // Handed over after the inputs of the wake-up: an output that reached us before its
            // controller died is not asked for again.
            Input::Rejoined(j) if j.service == ServiceId::Controller => {
                for r in &self.robots {
                    if let Some(w) = r.logic.in_flight() {
                        tracing::info!(
                            "scheduler: asking the restarted controller again for update {} of robot {}",
                            w.update_index,
                            r.id
                        );
                        out.publish(r.id, w)?;
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// No measurement can follow for any robot: each last command reached the horizon or,
    /// over an emulated channel, its robot will not send again before it.
    fn is_done(&self) -> bool {
        self.robots.iter().all(|r| r.logic.is_over())
    }
}
