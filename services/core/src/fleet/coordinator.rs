//! The shared medium in global time order: the one mechanism that decides, for a whole
//! fleet, when every robot sends, when every frame reaches the other end or is lost, and in
//! what order all of that happens.
//!
//! The protocol is stop-and-wait per robot, as on a single link: a robot samples and sends
//! its measurement; the remote centre answers a delivered measurement at once with a command
//! (the law for the measured state, the next instant predicted from it); the robot applies
//! the command when it arrives and samples next at the commanded instant — or at once, if
//! the command came later than that instant. A robot never has two frames in flight, so the
//! question of a newer sample replacing a queued one does not arise: lateness shows as
//! stretched intervals instead, which is what a self-triggered robot that waits for its next
//! instant would see. A frame the MAC drops (its retry limit exceeded, in either direction)
//! makes the robot sample and send again at the instant of the drop: the robot's MAC reports
//! its own failures, and for a command the access point drops this stands for a retransmit
//! timer that expires then. The access point is one station, so every command of every robot
//! queues there, in order.
//!
//! [`Coordinator::poll`] hands out one [`Step`] at a time; a [`Step::Sample`] must be answered
//! with [`Coordinator::sent`] and a [`Step::Measurement`] with [`Coordinator::answered`]
//! before the next poll. The in-process simulator answers at once; the medium service of
//! `stc run` answers when the robot's or the centre's message has come. Both call the same
//! sequence, so both runs are the same bit for bit.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use crate::medium::{AccessRecord, Dcf, DcfConfigError, Frame, Medium, MediumEvent, MediumStats, StationId};
use crate::time::Nanos;

/// What the coordinator hands out, in global time order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    /// Robot `robot` samples its pose at `t` and sends the measurement of update
    /// `update_index` (answer with [`Coordinator::sent`]). `attempt` counts the resends after
    /// a lost exchange (0 at a commanded instant).
    Sample {
        /// The robot.
        robot: u32,
        /// The sample (and send) instant.
        t: Nanos,
        /// The update the measurement starts if it gets through.
        update_index: u64,
        /// 0, or the `n`-th resend after a loss.
        attempt: u32,
    },
    /// Robot `robot`'s measurement reached the remote centre at `at`: the centre decides
    /// (answer with [`Coordinator::answered`]).
    Measurement {
        /// The robot.
        robot: u32,
        /// Arrival at the centre (the end of the ACK).
        at: Nanos,
        /// Its update.
        update_index: u64,
    },
    /// Robot `robot`'s command reached it at `at`; it applies from then and samples next at
    /// `next` (`None`: the command holds to the horizon).
    Command {
        /// The robot.
        robot: u32,
        /// Arrival at the robot.
        at: Nanos,
        /// Its update.
        update_index: u64,
        /// The robot's next sample instant, if before the horizon.
        next: Option<Nanos>,
    },
    /// Robot `robot`'s exchange of update `update_index` failed at `at`: its measurement
    /// (`command_lost == false`) or its command was dropped; it samples again at once.
    Lost {
        /// The robot.
        robot: u32,
        /// The instant of the drop.
        at: Nanos,
        /// The update of the exchange.
        update_index: u64,
        /// The command was lost (the centre had made the update), not the measurement.
        command_lost: bool,
    },
    /// A transmission attempt on the air: every attempt is one channel access.
    Access(AccessRecord),
    /// The run ends with robot `robot`'s exchange of update `update_index` still in flight:
    /// it holds its command to the horizon. `decided`: the centre had made the update (the
    /// command was on its way).
    Unanswered {
        /// The robot.
        robot: u32,
        /// The update of the exchange.
        update_index: u64,
        /// The centre had made the update.
        decided: bool,
    },
    /// Nothing more happens before the horizon.
    End,
}

/// Frames in flight are tagged `robot · 2 + direction`: each robot has at most one of each.
fn tag(robot: u32, downlink: bool) -> u64 {
    u64::from(robot) * 2 + u64::from(downlink)
}

fn robot_of(tag: u64) -> (u32, bool) {
    ((tag / 2) as u32, tag % 2 == 1)
}

/// The station of robot `robot` (the access point is 0).
pub fn station_of(robot: u32) -> StationId {
    robot + 1
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    /// Sends at this instant (not handed out yet).
    SendsAt(Nanos),
    /// Its measurement is in the MAC or the air.
    Uplink,
    /// Its command is queued at the access point or in the air; sample next at `t_next`.
    Downlink { t_next: Nanos },
    /// Holds its last command to the horizon.
    Over,
}

#[derive(Clone, Copy, Debug)]
struct Robot {
    state: State,
    /// The update the next measurement starts.
    update_index: u64,
    attempt: u32,
}

/// What the coordinator waits for before its next step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Awaiting {
    Nothing,
    /// The robot's measurement, sampled at this instant.
    Send(u32, Nanos),
    /// The centre's answer to the robot's measurement, which arrived at this instant.
    Answer(u32, Nanos),
}

/// The fleet's shared medium and every robot's place in its exchange (see the module).
#[derive(Debug)]
pub struct Coordinator {
    medium: Dcf,
    horizon: Nanos,
    robots: Vec<Robot>,
    /// Every robot in [`State::SendsAt`], by (instant, id): the next sender in O(log N).
    sends: BinaryHeap<Reverse<(Nanos, u32)>>,
    events: VecDeque<MediumEvent>,
    scratch: Vec<MediumEvent>,
    awaiting: Awaiting,
    ended: bool,
}

impl Coordinator {
    /// A fleet whose robot `i` sends first at `first_samples[i]`, over a medium `medium`
    /// (the access point and one station per robot, then its background stations), until
    /// `horizon`.
    pub fn new(
        medium: &crate::medium::DcfConfig,
        first_samples: &[Nanos],
        horizon: Nanos,
    ) -> Result<Self, DcfConfigError> {
        let stations = first_samples.len() as u32 + 1;
        let sends = first_samples
            .iter()
            .enumerate()
            .filter(|(_, &t)| t < horizon)
            .map(|(i, &t)| Reverse((t, i as u32)))
            .collect();
        Ok(Self {
            medium: Dcf::new(medium, stations)?,
            horizon,
            robots: first_samples
                .iter()
                .map(|&t| Robot {
                    state: if t < horizon {
                        State::SendsAt(t)
                    } else {
                        State::Over
                    },
                    update_index: 0,
                    attempt: 0,
                })
                .collect(),
            sends,
            events: VecDeque::new(),
            scratch: Vec::new(),
            awaiting: Awaiting::Nothing,
            ended: false,
        })
    }

    /// The medium's statistics so far.
    pub fn stats(&self) -> &MediumStats {
        self.medium.stats()
    }

    /// The run's horizon.
    pub fn horizon(&self) -> Nanos {
        self.horizon
    }

    /// The next step. Panics if the previous [`Step::Sample`] or [`Step::Measurement`] was not
    /// answered (a bug of the caller's).
    pub fn poll(&mut self) -> Step {
        assert_eq!(
            self.awaiting,
            Awaiting::Nothing,
            "the previous step was not answered"
        );
        loop {
            if let Some(ev) = self.events.pop_front() {
                if let Some(step) = self.on_event(ev) {
                    return step;
                }
                continue;
            }
            if self.ended {
                return Step::End;
            }
            // The robot that sends first (the lowest id at equal instants), and the medium's
            // next change; a frame offered at an instant contends with the medium's own
            // events of that instant, so robots go first at equal times.
            let send = self.sends.peek().map(|&Reverse((t, i))| (t, i as usize));
            debug_assert!(send.is_none_or(|(t, i)| self.robots[i].state == State::SendsAt(t)));
            let medium = self.medium.next_event().filter(|t| *t < self.horizon);
            match (send, medium) {
                (Some((t, i)), m) if m.is_none_or(|m| t <= m) => {
                    self.sends.pop();
                    let r = &mut self.robots[i];
                    r.state = State::Uplink;
                    self.awaiting = Awaiting::Send(i as u32, t);
                    return Step::Sample {
                        robot: i as u32,
                        t,
                        update_index: r.update_index,
                        attempt: r.attempt,
                    };
                }
                (_, Some(m)) => {
                    self.medium.advance(m, &mut self.scratch);
                    self.events.extend(self.scratch.drain(..));
                }
                _ => {
                    // Exchanges still in flight at the horizon are never answered.
                    let open = self.robots.iter().enumerate().find_map(|(i, r)| match r.state {
                        State::Uplink => Some((i, false)),
                        State::Downlink { .. } => Some((i, true)),
                        _ => None,
                    });
                    if let Some((i, decided)) = open {
                        let r = &mut self.robots[i];
                        r.state = State::Over;
                        return Step::Unanswered {
                            robot: i as u32,
                            update_index: r.update_index,
                            decided,
                        };
                    }
                    self.ended = true;
                    return Step::End;
                }
            }
        }
    }

    /// Robot `robot` sent the measurement of its last [`Step::Sample`]: `payload_bytes` on
    /// the air.
    pub fn sent(&mut self, robot: u32, payload_bytes: u32) {
        let Awaiting::Send(r, t) = self.awaiting else {
            panic!("no measurement awaited");
        };
        assert_eq!(r, robot, "the measurement of another robot");
        self.awaiting = Awaiting::Nothing;
        let frame = Frame {
            tag: tag(robot, false),
            payload_bytes,
            replace_key: None,
        };
        self.medium.offer(t, station_of(robot), frame);
    }

    /// The centre answered robot `robot`'s measurement of the last [`Step::Measurement`] with
    /// a command of `payload_bytes`, whose next instant is `t_next`.
    pub fn answered(&mut self, robot: u32, t_next: Nanos, payload_bytes: u32) {
        let Awaiting::Answer(r, at) = self.awaiting else {
            panic!("no answer awaited");
        };
        assert_eq!(r, robot, "the answer of another robot");
        self.awaiting = Awaiting::Nothing;
        self.robots[robot as usize].state = State::Downlink { t_next };
        let frame = Frame {
            tag: tag(robot, true),
            payload_bytes,
            replace_key: None,
        };
        self.medium.offer(at, crate::medium::ACCESS_POINT, frame);
    }

    /// Where the robot goes after a drop at `at`: a resend then, unless that is the horizon.
    fn resend(&mut self, robot: usize, at: Nanos) {
        let r = &mut self.robots[robot];
        r.attempt += 1;
        r.state = if at < self.horizon {
            self.sends.push(Reverse((at, robot as u32)));
            State::SendsAt(at)
        } else {
            State::Over
        };
    }

    fn on_event(&mut self, ev: MediumEvent) -> Option<Step> {
        let callers = self.robots.len() as u32 + 1;
        match ev {
            MediumEvent::Access(a) => Some(Step::Access(a)),
            // Background stations' frames only load the channel.
            MediumEvent::Delivered { station, .. } | MediumEvent::Dropped { station, .. }
                if station >= callers =>
            {
                None
            }
            MediumEvent::Delivered { tag, at, .. } => {
                let (robot, downlink) = robot_of(tag);
                let i = robot as usize;
                if at >= self.horizon {
                    self.robots[i].state = State::Over;
                    return None;
                }
                let update_index = self.robots[i].update_index;
                if !downlink {
                    self.awaiting = Awaiting::Answer(robot, at);
                    return Some(Step::Measurement {
                        robot,
                        at,
                        update_index,
                    });
                }
                let State::Downlink { t_next } = self.robots[i].state else {
                    unreachable!("a command is delivered only to a robot awaiting it");
                };
                let r = &mut self.robots[i];
                r.update_index += 1;
                r.attempt = 0;
                let next = (t_next < self.horizon).then(|| t_next.max(at));
                r.state = next.map_or(State::Over, State::SendsAt);
                if let Some(t) = next {
                    self.sends.push(Reverse((t, robot)));
                }
                Some(Step::Command {
                    robot,
                    at,
                    update_index,
                    next,
                })
            }
            MediumEvent::Dropped { tag, at, .. } => {
                let (robot, command_lost) = robot_of(tag);
                let i = robot as usize;
                let update_index = self.robots[i].update_index;
                if command_lost {
                    // The centre made the update; the robot never heard it.
                    self.robots[i].update_index += 1;
                }
                self.resend(i, at);
                Some(Step::Lost {
                    robot,
                    at,
                    update_index,
                    command_lost,
                })
            }
            MediumEvent::Replaced { .. } => unreachable!("frames are never replaced: stop-and-wait"),
        }
    }
}
