//! The plant over an emulated wireless channel (`[channel]` scenarios), in simulated time.
//!
//! The robot's end of the channel ([`RobotEnd`], from the core) draws each measurement's fate
//! from the uplink stream and decides what the robot holds until when — the same calls the
//! in-process simulator makes, so both move the robot identically. Every transmission is
//! published, lost ones and duplicate copies included, marked in its [`LinkInfo`]: the monitor
//! accounts for each as a channel access, the scheduler acts only on delivered ones.
//!
//! In lockstep the plant waits only for the command of a measurement that got through: after
//! a lost measurement, a lost command (published by the scheduler, marked lost) or a
//! measurement too late for any command, it holds its command to the retransmit timeout (or
//! the horizon) on its own and sends again, so a lossy or dead link never deadlocks the run.

use crate::CommandRejected;
use ipc_types::convert::{LinkEvent, LinkReceiver};
use ipc_types::messages::{Command, GroundTruthHeader, Header, LinkInfo, Measurement, PoseSampleWire};
use stc_core::channel::{ChannelConfig, RobotEnd, RobotNext, RobotStep};
use stc_core::plant::{Plant, PoseSample};
use stc_core::{Nanos, RunSpec, Velocity};

/// One thing the plant publishes, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantOutput {
    /// A measurement transmission (lost, delivered, or the second copy of a duplicate).
    Measurement(Measurement),
    /// The ground truth of one interval of constant command.
    GroundTruth(GroundTruthHeader, Vec<PoseSampleWire>),
}

/// What the plant publishes after starting or after a command.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ChannelStep {
    /// Measurements and ground truth, in the order they happened.
    pub outputs: Vec<PlantOutput>,
    /// The run is over (the last interval is among the outputs).
    pub done: bool,
}

/// The plant's logic over an emulated channel.
#[derive(Debug, Clone)]
pub struct ChannelPlantLogic {
    plant: Plant,
    robot: RobotEnd,
    horizon: Nanos,
    grid: Nanos,
    downlink: LinkReceiver,
    next_interval: u64,
    started: bool,
    over: bool,
    scratch: Vec<PoseSample>,
}

impl ChannelPlantLogic {
    /// A plant at the scenario's start pose at run time 0, over the channel `cfg`.
    pub fn new(spec: &RunSpec, cfg: ChannelConfig) -> Self {
        Self {
            plant: Plant::for_spec(spec),
            robot: RobotEnd::new(cfg, spec.trigger.horizon),
            horizon: spec.trigger.horizon,
            grid: spec.metric_step,
            downlink: LinkReceiver::new(cfg.downlink.max_delay()),
            next_interval: 0,
            started: false,
            over: false,
            scratch: Vec::new(),
        }
    }

    /// True once the horizon has been reached.
    pub fn is_over(&self) -> bool {
        self.over
    }

    /// The run starts: the first measurement at run time 0, and whatever follows until a
    /// command is awaited (or the run is over). Empty if already started.
    pub fn start(&mut self) -> ChannelStep {
        let mut step = ChannelStep::default();
        if !self.started {
            self.started = true;
            self.run(RobotNext::Send(0), &mut step);
        }
        step
    }

    /// A command transmission from the scheduler.
    ///
    /// Refused, and not acted on: a non-finite velocity, an impossible [`LinkInfo`] (see
    /// [`LinkReceiver::check`]), a command for another update than the one awaited, instants
    /// that do not fit (`t_k` must be the awaited measurement's sample instant,
    /// `t_k ≤ apply_from ≤ t_next ≤ horizon`, `t_k < t_next`, and a delivered command cannot
    /// apply before it arrives unless that is after the horizon), anything after the run. The
    /// second copy of a duplicate is discarded (`Ok` with nothing to publish).
    pub fn on_command(&mut self, cmd: &Command) -> Result<ChannelStep, CommandRejected> {
        if !(cmd.v.is_finite() && cmd.w.is_finite()) {
            return Err(CommandRejected::NotFinite(cmd.update_index));
        }
        let event = self.downlink.check(&cmd.link).map_err(CommandRejected::Link)?;
        let mut step = ChannelStep::default();
        // The second copy of a command (possibly the last one, after the end) is discarded.
        if event == LinkEvent::Duplicate {
            self.downlink.commit(&cmd.link, event);
            return Ok(step);
        }
        if self.over {
            return Err(CommandRejected::RunOver);
        }
        let Some((expected, t_s)) = self.robot.awaiting() else {
            return Err(CommandRejected::NotAwaited(cmd.update_index));
        };
        if cmd.update_index != expected {
            return Err(CommandRejected::UnexpectedUpdate {
                expected,
                got: cmd.update_index,
            });
        }
        let bad_times = CommandRejected::BadTimes {
            index: cmd.update_index,
            t_k: cmd.t_k_ns,
            t_next: cmd.t_next_ns,
            now: self.plant.time(),
        };
        let (t_k, apply, t_next) = (cmd.t_k_ns, cmd.apply_from_ns, cmd.t_next_ns);
        let ordered = t_k == t_s && t_k <= apply && apply <= t_next && t_k < t_next && t_next <= self.horizon;
        let delivered = event == LinkEvent::Delivered;
        if !ordered || (delivered && apply < cmd.link.arrival_ns.min(self.horizon)) || cmd.link.send_ns < t_s
        {
            return Err(bad_times);
        }
        self.downlink.commit(&cmd.link, event);
        let robot_step = self
            .robot
            .on_command(expected, delivered, Velocity::new(cmd.v, cmd.w), apply, t_next)
            .expect("the awaited update was checked");
        self.apply(&robot_step, &mut step);
        self.run(robot_step.next, &mut step);
        Ok(step)
    }

    /// Holds each command of `step` until its instant, publishing each non-empty interval.
    fn apply(&mut self, step: &RobotStep, out: &mut ChannelStep) {
        for &(u, until) in step.holds() {
            let start = self.plant.time();
            if until <= start {
                continue;
            }
            self.scratch.clear();
            self.plant.hold(u, until, self.grid, &mut self.scratch);
            let is_final = until >= self.horizon;
            out.outputs.push(PlantOutput::GroundTruth(
                GroundTruthHeader {
                    header: Header::at(start),
                    interval_index: self.next_interval,
                    updates_before: self.robot.updates_heard(),
                    interval_start_ns: start,
                    interval_end_ns: until,
                    is_final: is_final as u8,
                },
                self.scratch.iter().map(PoseSampleWire::from).collect(),
            ));
            self.next_interval += 1;
        }
    }

    /// Sends measurements and holds until a command is awaited or the run is over.
    fn run(&mut self, mut next: RobotNext, out: &mut ChannelStep) {
        loop {
            match next {
                RobotNext::Send(t) => {
                    debug_assert_eq!(t, self.plant.time());
                    let pose = self.plant.measured();
                    let up = self.robot.send(t);
                    let m = Measurement {
                        header: Header::at(t),
                        sample_time_ns: t,
                        x: pose.x,
                        y: pose.y,
                        theta: pose.theta,
                        update_index: up.update_index,
                        held_v: up.held.v,
                        held_w: up.held.w,
                        link: LinkInfo {
                            link_seq: up.link_seq,
                            send_ns: t,
                            arrival_ns: up.arrival().unwrap_or(LinkInfo::NEVER),
                            attempt: up.attempt,
                            delivered: up.tx.delivered as u8,
                            duplicate: 0,
                        },
                    };
                    out.outputs.push(PlantOutput::Measurement(m));
                    if up.tx.duplicated {
                        let mut copy = m;
                        copy.link.duplicate = 1;
                        out.outputs.push(PlantOutput::Measurement(copy));
                    }
                    self.apply(&up.step, out);
                    next = up.step.next;
                }
                RobotNext::AwaitCommand => return,
                RobotNext::End => {
                    self.over = true;
                    out.done = true;
                    return;
                }
            }
        }
    }
}
