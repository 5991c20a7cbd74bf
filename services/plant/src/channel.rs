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

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::convert::LinkError;
    use stc_core::channel::{LinkConfig, Loss};

    fn spec(up_loss: f64, down_loss: f64) -> RunSpec {
        let mut s = stc_core::preset("paper-reach").unwrap();
        let link = |p| LinkConfig {
            delay_s: 0.005,
            jitter_s: 0.002,
            loss: Loss::Independent { p },
            duplicate_p: 0.0,
        };
        s.channel = Some(ChannelConfig {
            uplink: link(up_loss),
            downlink: link(down_loss),
            compensate_delay: true,
            seed: 3,
        });
        s.compile().unwrap()
    }

    fn measurements(step: &ChannelStep) -> Vec<Measurement> {
        step.outputs
            .iter()
            .filter_map(|o| match o {
                PlantOutput::Measurement(m) => Some(*m),
                _ => None,
            })
            .collect()
    }

    fn intervals(step: &ChannelStep) -> Vec<GroundTruthHeader> {
        step.outputs
            .iter()
            .filter_map(|o| match o {
                PlantOutput::GroundTruth(h, _) => Some(*h),
                _ => None,
            })
            .collect()
    }

    /// The command answering the awaited measurement `m`, delivered 5 ms after it arrived.
    fn command_for(m: &Measurement, cfg: &ChannelConfig, t_next: Nanos) -> Command {
        let send = m.link.arrival_ns;
        Command {
            header: Header::at(send),
            update_index: m.update_index,
            v: 0.1,
            w: 0.0,
            t_k_ns: m.sample_time_ns,
            t_next_ns: t_next,
            apply_from_ns: send + cfg.downlink.max_delay(),
            link: LinkInfo {
                link_seq: 1,
                send_ns: send,
                arrival_ns: send + 5_000_000,
                attempt: 0,
                delivered: 1,
                duplicate: 0,
            },
        }
    }

    #[test]
    fn a_dead_uplink_runs_to_the_horizon_on_its_own() {
        let s = spec(1.0, 0.0);
        let mut p = ChannelPlantLogic::new(&s, s.channel.unwrap());
        let step = p.start();
        assert!(step.done && p.is_over());
        let ms = measurements(&step);
        let timeout = s.channel.unwrap().retransmit_timeout();
        // A resend every timeout, all lost, all for update 0, the attempt counting up.
        assert_eq!(ms.len() as i64, (s.trigger.horizon + timeout - 1) / timeout);
        for (i, m) in ms.iter().enumerate() {
            assert_eq!(
                (m.update_index, m.link.attempt, m.link.link_seq),
                (0, i as u32, i as u64 + 1)
            );
            assert_eq!((m.link.delivered, m.link.arrival_ns), (0, LinkInfo::NEVER));
            assert_eq!(m.sample_time_ns, i as i64 * timeout);
        }
        // The ground truth covers the run without a gap, before any update, the last final.
        let gt = intervals(&step);
        assert!(gt
            .windows(2)
            .all(|w| w[0].interval_end_ns == w[1].interval_start_ns));
        assert!(gt.iter().all(|h| h.updates_before == 0));
        assert_eq!(gt.last().unwrap().interval_end_ns, s.trigger.horizon);
        assert_eq!(gt.iter().filter(|h| h.is_final == 1).count(), 1);
        assert_eq!(p.start(), ChannelStep::default());
    }

    #[test]
    fn commands_are_validated_and_a_refusal_changes_nothing() {
        let s = spec(0.0, 0.0);
        let cfg = s.channel.unwrap();
        let mut p = ChannelPlantLogic::new(&s, cfg);
        let first = p.start();
        assert!(!first.done && intervals(&first).is_empty());
        let m = measurements(&first)[0];
        assert_eq!((m.link.delivered, m.update_index), (1, 0));
        let good = command_for(&m, &cfg, 2_000_000_000);
        let with = |f: &dyn Fn(&mut Command)| {
            let mut c = good;
            f(&mut c);
            c
        };
        assert_eq!(
            p.on_command(&with(&|c| c.v = f64::NAN)),
            Err(CommandRejected::NotFinite(0))
        );
        for (bad, what) in [
            (with(&|c| c.link.link_seq = 2), "sequence gap"),
            (with(&|c| c.link.duplicate = 1), "duplicate of nothing"),
            (
                with(&|c| c.link.arrival_ns = c.link.send_ns - 1),
                "arrives before it is sent",
            ),
            (with(&|c| c.link.delivered = 3), "bad flag"),
        ] {
            assert!(
                matches!(p.on_command(&bad), Err(CommandRejected::Link(_))),
                "{what}"
            );
        }
        assert!(matches!(
            p.on_command(&with(&|c| c.update_index = 1)),
            Err(CommandRejected::UnexpectedUpdate { .. })
        ));
        for (bad, what) in [
            (with(&|c| c.t_k_ns = 1), "t_k is not the sample instant"),
            (
                with(&|c| c.apply_from_ns = c.link.arrival_ns - 1),
                "applies before it arrives",
            ),
            (
                with(&|c| c.t_next_ns = c.apply_from_ns - 1),
                "next sample before it applies",
            ),
            (
                with(&|c| c.t_next_ns = s.trigger.horizon + 1),
                "after the horizon",
            ),
        ] {
            assert!(
                matches!(p.on_command(&bad), Err(CommandRejected::BadTimes { .. })),
                "{what}"
            );
        }
        // None of that moved the robot: the good command applies as if alone.
        let step = p.on_command(&good).unwrap();
        let gt = intervals(&step);
        assert_eq!(gt.len(), 2);
        assert_eq!(
            (gt[0].interval_start_ns, gt[0].interval_end_ns),
            (0, good.apply_from_ns)
        );
        assert_eq!(
            (gt[1].interval_start_ns, gt[1].interval_end_ns),
            (good.apply_from_ns, good.t_next_ns)
        );
        assert!(gt.iter().all(|h| h.updates_before == 1));
        let next = measurements(&step)[0];
        assert_eq!(
            (next.update_index, next.link.attempt, next.link.link_seq),
            (1, 0, 2)
        );
        assert_eq!((next.sample_time_ns, next.held_v), (good.t_next_ns, 0.1));
        // Its duplicate copy is discarded; the same transmission again is refused.
        assert_eq!(
            p.on_command(&with(&|c| c.link.duplicate = 1)),
            Ok(ChannelStep::default())
        );
        assert!(matches!(
            p.on_command(&good),
            Err(CommandRejected::Link(LinkError::UnknownSequence { .. }))
        ));
    }

    #[test]
    fn a_lost_command_makes_the_robot_resend_after_its_timeout() {
        let s = spec(0.0, 0.0);
        let cfg = s.channel.unwrap();
        let mut p = ChannelPlantLogic::new(&s, cfg);
        let m = measurements(&p.start())[0];
        let mut lost = command_for(&m, &cfg, 2_000_000_000);
        (lost.link.delivered, lost.link.arrival_ns) = (0, LinkInfo::NEVER);
        let step = p.on_command(&lost).unwrap();
        let retry = cfg.retransmit_timeout();
        let gt = intervals(&step);
        assert_eq!(gt.len(), 1);
        // Held still (no command yet) until the timeout, in the context of the lost update.
        assert_eq!((gt[0].interval_end_ns, gt[0].updates_before), (retry, 1));
        let again = measurements(&step)[0];
        assert_eq!((again.update_index, again.link.attempt), (1, 1));
        assert_eq!((again.sample_time_ns, again.held_v), (retry, 0.0));
    }
}
