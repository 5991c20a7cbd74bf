//! The self-triggered scheduler: on each measurement (uplink) it wakes the controller, takes
//! its control, predicts the next update instant with the core's rule, and sends the command
//! `{v, w, t_k, t_{k+1}}` to the robot (downlink). [`SchedulerLogic`] is the pure step
//! function of one robot, [`SchedulerTask`] the service (one per run, a logic per robot).
//!
//! Why this file is long: the scheduler's logic for the direct link, the emulated channel and
//! the shared medium is one state machine; a third of the file is its unit tests.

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

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::contract::ControlOutputError;
    use stc_core::{Supervisor, TriggerReason};

    fn spec() -> RunSpec {
        stc_core::preset("paper-reach").unwrap().compile().unwrap()
    }

    fn measurement(index: u64, t: i64) -> Measurement {
        Measurement {
            header: Header::at(t),
            sample_time_ns: t,
            x: -10.0,
            y: 0.0,
            theta: std::f64::consts::PI,
            update_index: index,
            ..Default::default()
        }
    }

    fn output_for(spec: &RunSpec, wake: &Wake) -> ControlOutput {
        let mut sup = Supervisor::new(spec.controller);
        let d = sup.decide(
            wake.sample_time_ns,
            stc_core::Pose::new(wake.x, wake.y, wake.theta),
            &spec.plan,
        );
        ControlOutput {
            header: Header::at(wake.sample_time_ns),
            update_index: wake.update_index,
            v: d.u.v,
            w: d.u.w,
            lyapunov: d.lyapunov,
            lyapunov_rate: d.lyapunov_rate,
            phase: d.phase.code(),
            stopped: d.stopped as u8,
            has_switch: 0,
            switch_time_ns: 0,
            reference_epoch_ns: d.context.reference_epoch,
        }
    }

    #[test]
    fn a_measurement_before_the_plan_waits_for_it() {
        let s = spec();
        let mut sch = SchedulerLogic::new(s.clone());
        assert_eq!(sch.on_measurement(&measurement(0, 0)), Ok(None));
        let wake = sch
            .on_plan(1, s.plan.clone())
            .expect("served once the plan arrives");
        assert_eq!(wake.update_index, 0);
        let (pred, cmd) = sch.on_control(&output_for(&s, &wake)).unwrap();
        assert_eq!(pred.plan_version, 1);
        assert_eq!((cmd.t_k_ns, cmd.t_next_ns), (0, pred.t_next_ns));
        assert_eq!(TriggerReason::from_code(pred.reason), Some(TriggerReason::Rule));
        assert!(cmd.t_next_ns > 0 && !sch.is_last(&cmd));
    }

    /// A whole periodic run served with every sample late by `late` ns: the number of updates
    /// and the instants commanded.
    fn late_periodic_run(sch: SchedulerLogic, s: &RunSpec, late: Nanos) -> (u64, Vec<Nanos>) {
        let mut sch = sch;
        sch.on_plan(1, s.plan.clone());
        let (mut k, mut due, mut commanded) = (0u64, 0, Vec::new());
        while !sch.is_over() {
            let wake = sch.on_measurement(&measurement(k, due + late)).unwrap().unwrap();
            let (_, cmd) = sch.on_control(&output_for(s, &wake)).unwrap();
            commanded.push(cmd.t_next_ns);
            due = cmd.t_next_ns;
            k += 1;
        }
        (k, commanded)
    }

    #[test]
    fn on_the_wall_clock_late_samples_do_not_push_a_periodic_schedule_back() {
        let s = stc_core::preset("paper-track")
            .unwrap()
            .with_trigger("periodic:0.01")
            .unwrap()
            .compile()
            .unwrap();
        let (updates, commanded) =
            late_periodic_run(SchedulerLogic::new(s.clone()).on_the_wall_clock(), &s, 400_000);
        assert_eq!(updates, 8_000, "80 s at 10 ms, every sample 0.4 ms late");
        for (k, t) in commanded.iter().enumerate() {
            assert_eq!(*t, (k as Nanos + 1) * 10_000_000, "update {}", k + 1);
        }
        // Counting the period from each late sample instead drifts: fewer updates.
        let (drifting, _) = late_periodic_run(SchedulerLogic::new(s.clone()), &s, 400_000);
        assert!(drifting < 7_700, "{drifting} updates");
        // In lockstep (no lateness) both are the same schedule.
        assert_eq!(
            late_periodic_run(SchedulerLogic::new(s.clone()).on_the_wall_clock(), &s, 0),
            late_periodic_run(SchedulerLogic::new(s.clone()), &s, 0)
        );
    }

    #[test]
    fn out_of_order_and_invalid_messages_are_rejected() {
        let s = spec();
        let mut sch = SchedulerLogic::new(s.clone());
        sch.on_plan(1, s.plan.clone());
        assert!(matches!(
            sch.on_measurement(&measurement(4, 0)),
            Err(Refusal::UnexpectedUpdate { .. })
        ));
        let mut nan = measurement(0, 0);
        nan.x = f64::NAN;
        assert_eq!(sch.on_measurement(&nan), Err(Refusal::NotFinite("measurement")));
        let wake = sch.on_measurement(&measurement(0, 0)).unwrap().unwrap();
        let mut out = output_for(&s, &wake);
        out.update_index = 9;
        assert!(matches!(
            sch.on_control(&out),
            Err(Refusal::UnexpectedUpdate { .. })
        ));
        let mut bad_phase = output_for(&s, &wake);
        bad_phase.phase = 7;
        assert_eq!(
            sch.on_control(&bad_phase),
            Err(Refusal::ControlOutput(ControlOutputError::BadPhase(7)))
        );
        assert!(sch.on_control(&output_for(&s, &wake)).is_ok());
    }

    #[test]
    fn every_rejection_is_counted_and_changes_nothing() {
        let s = spec();
        let mut sch = SchedulerLogic::new(s.clone());
        assert_eq!(sch.rejected(), 0);
        assert!(sch.accept_plan(2, s.plan.clone()).unwrap().is_none());
        // The same plan again (a restarted generator) is a repeat, not a rejection...
        assert_eq!(sch.accept_plan(2, s.plan.clone()), Ok(None));
        assert_eq!(sch.rejected(), 0);
        // ...but another plan under the same version, or an older version, is stale.
        let other = stc_core::plan::Plan::fixed(stc_core::kinematics::Pose::new(1.0, 2.0, 0.0));
        assert_eq!(
            sch.accept_plan(2, other),
            Err(Refusal::StalePlan { current: 2, got: 2 })
        );
        assert!(sch.on_plan(1, s.plan.clone()).is_none());
        assert_eq!((sch.rejected(), sch.plan_version()), (2, Some(2)));
        // Sampled before run time 0, and after the horizon.
        assert!(matches!(
            sch.on_measurement(&measurement(0, -1)),
            Err(Refusal::BadInstants { .. })
        ));
        assert!(matches!(
            sch.on_measurement(&measurement(0, s.trigger.horizon + 1)),
            Err(Refusal::BadInstants { .. })
        ));
        let wake = sch.on_measurement(&measurement(0, 0)).unwrap().unwrap();
        let good = output_for(&s, &wake);
        let mut nan_v = good;
        nan_v.lyapunov = f64::NAN;
        let mut flag = good;
        flag.has_switch = 2;
        let mut epoch = good;
        epoch.reference_epoch_ns = 5;
        let mut future = good;
        (
            future.has_switch,
            future.switch_time_ns,
            future.reference_epoch_ns,
        ) = (1, 5, 5);
        assert_eq!(
            sch.on_control(&nan_v),
            Err(Refusal::ControlOutput(ControlOutputError::NotFinite))
        );
        assert!(matches!(
            sch.on_control(&flag),
            Err(Refusal::ControlOutput(ControlOutputError::BadFlag { .. }))
        ));
        assert!(matches!(
            sch.on_control(&epoch),
            Err(Refusal::ControlOutput(ControlOutputError::BadEpoch { .. }))
        ));
        assert!(matches!(
            sch.on_control(&future),
            Err(Refusal::BadInstants { index: 0, .. })
        ));
        assert_eq!(sch.rejected(), 8);
        let (_, cmd) = sch.on_control(&good).unwrap();
        // The next measurement must not be sampled before the commanded instant.
        assert!(matches!(
            sch.on_measurement(&measurement(1, cmd.t_next_ns - 1)),
            Err(Refusal::BadInstants { .. })
        ));
        assert!(sch
            .on_measurement(&measurement(1, cmd.t_next_ns))
            .unwrap()
            .is_some());
        assert_eq!(sch.rejected(), 9);
    }

    fn channel_spec(up_loss: f64) -> RunSpec {
        use stc_core::channel::{ChannelConfig, LinkConfig, Loss};
        let mut s = stc_core::preset("paper-reach").unwrap();
        let link = LinkConfig {
            delay_s: 0.005,
            jitter_s: 0.002,
            loss: Loss::Independent { p: up_loss },
            duplicate_p: 0.0,
        };
        s.channel = Some(ChannelConfig {
            uplink: link,
            downlink: link,
            compensate_delay: true,
            seed: 1,
        });
        s.compile().unwrap()
    }

    fn sent(seq: u64, t: i64, attempt: u32, arrival: Option<i64>) -> Measurement {
        Measurement {
            link: LinkInfo {
                link_seq: seq,
                send_ns: t,
                arrival_ns: arrival.unwrap_or(LinkInfo::NEVER),
                attempt,
                delivered: arrival.is_some() as u8,
                duplicate: 0,
            },
            ..measurement(0, t)
        }
    }

    #[test]
    fn over_a_channel_only_delivered_first_copies_are_served_at_their_decision_instant() {
        let s = channel_spec(0.2);
        let cfg = s.channel.unwrap();
        let mut sch = SchedulerLogic::new(s.clone());
        sch.on_plan(1, s.plan.clone());
        // Lost: nothing to serve; the robot resends at its retry instant, not before.
        assert_eq!(sch.on_measurement(&sent(1, 0, 0, None)), Ok(None));
        let retry = cfg.retry_at(0, s.trigger.horizon);
        let arrival = retry + 5_000_000;
        assert!(matches!(
            sch.on_measurement(&sent(2, retry - 1, 1, Some(arrival - 1))),
            Err(Refusal::BadInstants { .. })
        ));
        // Not on the channel, a gap in the sequence, an impossible arrival.
        for bad in [
            Measurement {
                link: LinkInfo::default(),
                ..sent(2, retry, 1, Some(arrival))
            },
            sent(3, retry, 1, Some(arrival)),
            sent(2, retry, 1, Some(retry + 8_000_000)),
        ] {
            assert!(
                matches!(sch.on_measurement(&bad), Err(Refusal::Link { .. })),
                "{bad:?}"
            );
        }
        assert_eq!(sch.rejected(), 4);
        let m = sent(2, retry, 1, Some(arrival));
        let wake = sch.on_measurement(&m).unwrap().unwrap();
        // The law is computed at t_a = arrival + d_down,max.
        assert_eq!(wake.sample_time_ns, arrival + cfg.downlink.max_delay());
        // The duplicate copy is discarded, not refused.
        let mut dup = m;
        dup.link.duplicate = 1;
        assert_eq!(sch.on_measurement(&dup), Ok(None));
        assert_eq!(sch.rejected(), 4);
        let (pred, cmd) = sch.on_control(&output_for(&s, &wake)).unwrap();
        assert_eq!((pred.t_k_ns, cmd.t_k_ns), (retry, retry));
        assert_eq!(cmd.apply_from_ns, wake.sample_time_ns);
        assert!(cmd.t_next_ns >= cmd.apply_from_ns && cmd.t_next_ns >= pred.t_next_ns);
        assert_eq!((cmd.link.link_seq, cmd.link.send_ns), (1, arrival));
        assert!(!sch.is_over());
    }

    #[test]
    fn over_a_dead_uplink_the_scheduler_knows_when_the_robot_stops_sending() {
        let s = channel_spec(1.0);
        let cfg = s.channel.unwrap();
        let mut sch = SchedulerLogic::new(s.clone());
        sch.on_plan(1, s.plan.clone());
        let (mut t, mut seq) = (0, 1);
        while !sch.is_over() {
            assert_eq!(
                sch.on_measurement(&sent(seq, t, (seq - 1) as u32, None)),
                Ok(None)
            );
            t = cfg.retry_at(t, s.trigger.horizon);
            seq += 1;
        }
        assert_eq!(t, s.trigger.horizon);
        assert_eq!(sch.rejected(), 0);
    }

    #[test]
    fn nothing_is_accepted_after_the_last_command() {
        let s = stc_core::preset("paper-reach")
            .unwrap()
            .with_trigger("periodic:80")
            .unwrap()
            .compile()
            .unwrap();
        let mut sch = SchedulerLogic::new(s.clone());
        sch.on_plan(1, s.plan.clone());
        let wake = sch.on_measurement(&measurement(0, 0)).unwrap().unwrap();
        let (_, cmd) = sch.on_control(&output_for(&s, &wake)).unwrap();
        assert!(sch.is_last(&cmd));
        assert_eq!(
            sch.on_measurement(&measurement(1, s.trigger.horizon)),
            Err(Refusal::RunOver {
                message: "measurement",
                index: 1
            })
        );
        assert_eq!(sch.rejected(), 1);
    }

    #[test]
    fn with_delay_compensation_the_law_is_computed_ahead_under_the_held_command_and_applies_there() {
        let s = spec();
        let bound: Nanos = 5_000_000;
        let mut sch = SchedulerLogic::new(s.clone())
            .on_the_wall_clock()
            .compensating_delay(DelayBound::Fixed(bound));
        sch.on_plan(1, s.plan.clone());
        // At rest, holding nothing: the pose ahead is the pose measured (its heading wrapped).
        let m0 = measurement(0, 0);
        let wake = sch.on_measurement(&m0).unwrap().unwrap();
        assert_eq!(wake.sample_time_ns, bound);
        let rest = stc_core::kinematics::arc(m0.pose(), stc_core::Velocity::ZERO, 0.005);
        assert_eq!((wake.x, wake.y), (m0.x, m0.y));
        assert_eq!(wake.theta, rest.theta);
        let out = output_for(&s, &wake);
        let (pred, cmd) = sch.on_control(&out).unwrap();
        assert_eq!((cmd.t_k_ns, cmd.apply_from_ns), (0, bound));
        assert_eq!(pred.t_k_ns, 0);
        assert!(cmd.t_next_ns >= bound && cmd.t_next_ns >= pred.t_next_ns);
        // Next: the pose `bound` ahead under the command sent, an exact arc on the unicycle.
        let m1 = Measurement {
            x: -9.5,
            y: 0.2,
            theta: 3.0,
            ..measurement(1, cmd.t_next_ns)
        };
        let wake = sch.on_measurement(&m1).unwrap().unwrap();
        assert_eq!(wake.sample_time_ns, cmd.t_next_ns + bound);
        let ahead = stc_core::kinematics::arc(m1.pose(), out.velocity(), bound as f64 * 1e-9);
        assert_eq!((wake.x, wake.y, wake.theta), (ahead.x, ahead.y, ahead.theta));
        // Without compensation, the same measurement is decided as sampled.
        let mut plain = SchedulerLogic::new(s.clone()).on_the_wall_clock();
        plain.on_plan(1, s.plan.clone());
        assert_eq!(plain.on_measurement(&m0).unwrap().unwrap().sample_time_ns, 0);
    }

    #[test]
    fn a_measured_bound_applies_from_the_next_measurement_and_is_refused_where_none_is_measured() {
        let s = spec();
        let bound = |b: i64| LinkDelay {
            header: Header::at(0),
            bound_ns: b,
            round_trips: 1,
        };
        let mut sch = SchedulerLogic::new(s.clone())
            .on_the_wall_clock()
            .compensating_delay(DelayBound::Measured);
        sch.on_plan(1, s.plan.clone());
        // Nothing measured yet: decided as sampled.
        let wake = sch.on_measurement(&measurement(0, 0)).unwrap().unwrap();
        assert_eq!(wake.sample_time_ns, 0);
        let (_, cmd) = sch.on_control(&output_for(&s, &wake)).unwrap();
        assert_eq!(cmd.apply_from_ns, 0);
        sch.on_link_delay(&bound(2_000_000)).unwrap();
        let wake = sch
            .on_measurement(&measurement(1, cmd.t_next_ns))
            .unwrap()
            .unwrap();
        assert_eq!(wake.sample_time_ns, cmd.t_next_ns + 2_000_000);
        // A malformed bound is refused and changes nothing.
        assert!(matches!(
            sch.on_link_delay(&bound(-1)),
            Err(Refusal::BadField {
                field: "bound_ns",
                ..
            })
        ));
        assert_eq!(sch.rejected(), 1);
        // A scheduler that compensates no measured delay refuses one, saying so.
        let mut fixed = SchedulerLogic::new(s.clone())
            .on_the_wall_clock()
            .compensating_delay(DelayBound::Fixed(1));
        assert!(matches!(
            fixed.on_link_delay(&bound(1)),
            Err(Refusal::NotInThisRun { .. })
        ));
        let mut none = SchedulerLogic::new(s.clone());
        assert!(matches!(
            none.on_link_delay(&bound(1)),
            Err(Refusal::NotInThisRun { .. })
        ));
    }
}
