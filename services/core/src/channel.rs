//! The wireless link between the robot and the remote centre: delay (fixed plus jitter), loss
//! (independent, or Gilbert–Elliott bursts) and duplicates, seeded and deterministic.
//!
//! Each direction is one [`Link`] with its own random stream, and every transmission draws
//! the same four numbers in the same order (burst state, loss, jitter, duplicate), so the
//! same scenario gives the same channel history in the simulator and in the services.
//!
//! Why this file is long: the robot's and the centre's ends of the emulated link share the
//! loss/delay streams defined here.

use crate::kinematics::{Pose, Velocity};
use crate::report::ChannelStats;
use crate::time::{from_seconds, Nanos};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How a link loses messages.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Loss {
    /// Every message arrives.
    None,
    /// Each message is lost with probability `p`.
    Independent {
        /// Loss probability.
        p: f64,
    },
    /// A two-state Markov channel: losses come in bursts.
    GilbertElliott {
        /// Probability of going from the good to the bad state, per message.
        p_good_to_bad: f64,
        /// Probability of going from the bad to the good state, per message.
        p_bad_to_good: f64,
        /// Loss probability in the good state.
        loss_good: f64,
        /// Loss probability in the bad state.
        loss_bad: f64,
    },
}

/// One direction of the link.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// Fixed delay (s).
    pub delay_s: f64,
    /// Jitter: an extra delay uniform in `[0, jitter_s]` (s).
    #[serde(default)]
    pub jitter_s: f64,
    /// Loss model.
    #[serde(default = "no_loss")]
    pub loss: Loss,
    /// Probability that a delivered message is delivered twice.
    #[serde(default)]
    pub duplicate_p: f64,
}

fn no_loss() -> Loss {
    Loss::None
}

/// The `[channel]` section of a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelConfig {
    /// Robot → remote centre (measurements).
    pub uplink: LinkConfig,
    /// Remote centre → robot (commands).
    pub downlink: LinkConfig,
    /// Predict the state forward over the delay before computing the control, and apply each
    /// command from a stated instant (the paper's reference [28]).
    #[serde(default = "yes")]
    pub compensate_delay: bool,
    /// Seed of both links' streams.
    #[serde(default)]
    pub seed: u64,
}

fn yes() -> bool {
    true
}

impl LinkConfig {
    /// The largest delay this link can give (ns).
    pub fn max_delay(&self) -> Nanos {
        from_seconds(self.delay_s + self.jitter_s).unwrap_or(0)
    }
}

impl ChannelConfig {
    /// How long the robot waits for a command after sending a measurement before it sends a
    /// new one: a round trip at the largest delays, plus 1 ms of margin.
    pub fn retransmit_timeout(&self) -> Nanos {
        self.uplink.max_delay() + self.downlink.max_delay() + 1_000_000
    }
}

impl ChannelConfig {
    /// When the robot sends again after sending at `t_s` and hearing nothing: the retransmit
    /// timeout later, at most the horizon.
    pub fn retry_at(&self, t_s: Nanos, horizon: Nanos) -> Nanos {
        t_s.saturating_add(self.retransmit_timeout()).min(horizon)
    }

    /// The instant the controller computes the law for, for a measurement sampled at `t_s`
    /// that took `uplink_delay` to arrive: `t_a = arrival + d_down,max` with delay
    /// compensation, the sample instant without.
    pub fn decision_instant(&self, t_s: Nanos, uplink_delay: Nanos) -> Nanos {
        if self.compensate_delay {
            t_s.saturating_add(uplink_delay)
                .saturating_add(self.downlink.max_delay())
        } else {
            t_s
        }
    }
}

/// What the robot does after a transmission or a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RobotNext {
    /// Sample and send a measurement at this instant.
    Send(Nanos),
    /// Wait for the command of the update the last measurement started.
    AwaitCommand,
    /// The run is over (the robot has reached the horizon).
    End,
}

/// The commands the robot holds, in order, each until an instant, then what it does next.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotStep {
    holds: [(Velocity, Nanos); 2],
    len: usize,
    /// What comes after the holds.
    pub next: RobotNext,
}

impl RobotStep {
    fn new(holds: &[(Velocity, Nanos)], next: RobotNext) -> Self {
        let mut h = [(Velocity::ZERO, 0); 2];
        h[..holds.len()].copy_from_slice(holds);
        Self {
            holds: h,
            len: holds.len(),
            next,
        }
    }

    /// `(command, until)` pairs: hold each command from the robot's current time until the
    /// instant (a pair ending at or before the current time holds nothing).
    pub fn holds(&self) -> &[(Velocity, Nanos)] {
        &self.holds[..self.len]
    }
}

/// One transmission of a measurement by the robot end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UplinkSend {
    /// Sample (and send) instant (ns).
    pub t_s: Nanos,
    /// The update this measurement starts if it gets through in time.
    pub update_index: u64,
    /// 0 at a commanded instant, `n` for the `n`-th consecutive resend after a timeout.
    pub attempt: u32,
    /// The uplink's transmission number: 1 for the first, +1 per transmission.
    pub link_seq: u64,
    /// Its fate on the link.
    pub tx: Transmission,
    /// The command the robot holds while sending (for the controller's delay compensation).
    pub held: Velocity,
    /// What the robot does meanwhile: hold until the retry on a loss, hold to the horizon if
    /// no command can apply before it, else wait for the command.
    pub step: RobotStep,
}

impl UplinkSend {
    /// Arrival instant at the remote centre, if delivered.
    pub fn arrival(&self) -> Option<Nanos> {
        self.tx.delivered.then_some(self.t_s + self.tx.delay)
    }
}

/// The robot's end of the emulated channel: draws the uplink stream (stream 0), keeps the
/// command it holds, and decides when it samples and sends (the retransmit timeout).
///
/// The in-process simulator and the plant service both drive it, so both hold the same
/// commands until the same instants.
#[derive(Clone, Debug)]
pub struct RobotEnd {
    cfg: ChannelConfig,
    horizon: Nanos,
    uplink: Link,
    held: Velocity,
    next_update: u64,
    attempt: u32,
    link_seq: u64,
    /// The update whose command is awaited, the instant it was sampled and the retry instant.
    awaiting: Option<(u64, Nanos, Nanos)>,
    stats: ChannelStats,
}

impl RobotEnd {
    /// The robot end of a run of `horizon` ns, holding no command.
    pub fn new(cfg: ChannelConfig, horizon: Nanos) -> Self {
        Self {
            uplink: Link::new(cfg.uplink, cfg.seed, 0),
            cfg,
            horizon,
            held: Velocity::ZERO,
            next_update: 0,
            attempt: 0,
            link_seq: 0,
            awaiting: None,
            stats: ChannelStats::default(),
        }
    }

    /// The command the robot holds.
    pub fn held(&self) -> Velocity {
        self.held
    }

    /// Updates the robot has heard of (their commands delivered or lost): the ground truth
    /// from now on is measured in the context of the last of them.
    pub fn updates_heard(&self) -> u64 {
        self.next_update
    }

    /// The update whose command the robot waits for and the instant its measurement was
    /// sampled, if any.
    pub fn awaiting(&self) -> Option<(u64, Nanos)> {
        self.awaiting.map(|(k, t, _)| (k, t))
    }

    /// The uplink's share of the channel statistics.
    pub fn stats(&self) -> ChannelStats {
        self.stats
    }

    /// Samples were taken at `t_s`: one transmission of the measurement.
    pub fn send(&mut self, t_s: Nanos) -> UplinkSend {
        let tx = self.uplink.transmit();
        self.link_seq += 1;
        self.stats.uplink_transmissions += 1 + tx.duplicated as u64;
        self.stats.duplicates += tx.duplicated as u64;
        self.stats.retransmissions += (self.attempt > 0) as u64;
        let attempt = self.attempt;
        let retry = self.cfg.retry_at(t_s, self.horizon);
        let step = if !tx.delivered {
            self.stats.uplink_lost += 1;
            self.timeout(retry)
        } else if self.cfg.decision_instant(t_s, tx.delay) >= self.horizon {
            // No command can apply before the horizon: hold on to the end.
            RobotStep::new(&[(self.held, self.horizon)], RobotNext::End)
        } else {
            self.awaiting = Some((self.next_update, t_s, retry));
            RobotStep::new(&[], RobotNext::AwaitCommand)
        };
        UplinkSend {
            t_s,
            update_index: self.next_update,
            attempt,
            link_seq: self.link_seq,
            tx,
            held: self.held,
            step,
        }
    }

    fn timeout(&mut self, retry: Nanos) -> RobotStep {
        self.attempt += 1;
        let next = if retry >= self.horizon {
            RobotNext::End
        } else {
            RobotNext::Send(retry)
        };
        RobotStep::new(&[(self.held, retry)], next)
    }

    /// The command of update `update` came through the channel (`delivered`) or was lost:
    /// what the robot holds until when. `None` if no such command is awaited.
    ///
    /// Delivered: the held command until `apply_from`, then `u` until `t_next`, where the
    /// robot samples next. Lost: the held command until the retransmit timeout, then a new
    /// measurement.
    pub fn on_command(
        &mut self,
        update: u64,
        delivered: bool,
        u: Velocity,
        apply_from: Nanos,
        t_next: Nanos,
    ) -> Option<RobotStep> {
        let (k, _, retry) = self.awaiting?;
        if k != update {
            return None;
        }
        self.awaiting = None;
        self.next_update += 1;
        if !delivered {
            return Some(self.timeout(retry));
        }
        self.attempt = 0;
        let old = self.held;
        self.held = u;
        let next = if t_next >= self.horizon {
            RobotNext::End
        } else {
            RobotNext::Send(t_next)
        };
        Some(RobotStep::new(&[(old, apply_from), (u, t_next)], next))
    }
}

/// What the remote centre does with a measurement transmission.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CentreNext {
    /// Lost on the uplink: nothing arrives; `run_over` when the robot's retry would come at
    /// the horizon (so no measurement follows).
    Lost {
        /// The robot will not send again.
        run_over: bool,
    },
    /// Arrived too late for any command to apply before the horizon: the run is over.
    TooLate,
    /// Compute the law at `t_decide` for the state `state` (the measured pose, predicted
    /// forward over the delay under the held command with compensation).
    Decide {
        /// The instant the law is computed for (ns).
        t_decide: Nanos,
        /// The state the law is computed for.
        state: Pose,
    },
}

/// One transmission of a command by the centre end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DownlinkSend {
    /// The downlink's transmission number: 1 for the first, +1 per transmission.
    pub link_seq: u64,
    /// Its fate on the link.
    pub tx: Transmission,
    /// Send instant: the measurement's arrival (ns).
    pub send: Nanos,
    /// The instant the command applies from: `t_decide` with compensation, its arrival
    /// (at most the horizon) without (ns).
    pub apply_from: Nanos,
    /// When the robot samples next if the command arrives: the predicted instant, not
    /// before `apply_from` (ns).
    pub t_next: Nanos,
    /// No measurement follows: the command reaches the horizon, or it is lost and the
    /// robot's retry would come at the horizon.
    pub run_over: bool,
}

impl DownlinkSend {
    /// Arrival instant at the robot, if delivered.
    pub fn arrival(&self) -> Option<Nanos> {
        self.tx.delivered.then_some(self.send + self.tx.delay)
    }
}

/// The remote centre's end of the emulated channel: draws the downlink stream (stream 1),
/// predicts the state over the delay, and times the commands.
///
/// The in-process simulator and the scheduler service both drive it.
#[derive(Clone, Debug)]
pub struct CentreEnd {
    cfg: ChannelConfig,
    horizon: Nanos,
    downlink: Link,
    link_seq: u64,
    stats: ChannelStats,
}

impl CentreEnd {
    /// The centre end of a run of `horizon` ns.
    pub fn new(cfg: ChannelConfig, horizon: Nanos) -> Self {
        Self {
            downlink: Link::new(cfg.downlink, cfg.seed, 1),
            cfg,
            horizon,
            link_seq: 0,
            stats: ChannelStats::default(),
        }
    }

    /// The downlink's share of the channel statistics.
    pub fn stats(&self) -> ChannelStats {
        self.stats
    }

    /// A measurement transmission sampled at `t_s` (pose `measured`, the robot holding
    /// `held`), delivered after `delay` or lost; `model` predicts the state over the delay.
    pub fn on_measurement(
        &self,
        t_s: Nanos,
        delivered: bool,
        delay: Nanos,
        measured: Pose,
        held: Velocity,
        model: &crate::prediction::Predictor,
    ) -> CentreNext {
        if !delivered {
            return CentreNext::Lost {
                run_over: self.cfg.retry_at(t_s, self.horizon) >= self.horizon,
            };
        }
        let t_decide = self.cfg.decision_instant(t_s, delay);
        if t_decide >= self.horizon {
            return CentreNext::TooLate;
        }
        // No delay, nothing to predict (and the measured pose is used as it is, unwrapped).
        let state = model.advance(measured, held, t_s, t_decide);
        CentreNext::Decide { t_decide, state }
    }

    /// Sends the command computed at `t_decide` for the measurement sampled at `t_s` that
    /// arrived at `arrival`, whose next instant the rule predicted at `predicted_next`.
    pub fn send_command(
        &mut self,
        t_s: Nanos,
        arrival: Nanos,
        t_decide: Nanos,
        predicted_next: Nanos,
    ) -> DownlinkSend {
        let tx = self.downlink.transmit();
        self.link_seq += 1;
        self.stats.downlink_transmissions += 1 + tx.duplicated as u64;
        self.stats.duplicates += tx.duplicated as u64;
        self.stats.downlink_lost += !tx.delivered as u64;
        let apply_from = if self.cfg.compensate_delay {
            t_decide
        } else {
            arrival.saturating_add(tx.delay).min(self.horizon)
        };
        let t_next = predicted_next.max(apply_from);
        let run_over = if tx.delivered {
            t_next >= self.horizon
        } else {
            self.cfg.retry_at(t_s, self.horizon) >= self.horizon
        };
        DownlinkSend {
            link_seq: self.link_seq,
            tx,
            send: arrival,
            apply_from,
            t_next,
            run_over,
        }
    }
}

/// What happened to one transmission.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Transmission {
    /// The message arrived.
    pub delivered: bool,
    /// After this delay (ns).
    pub delay: Nanos,
    /// And arrived a second time (a duplicate the receiver must discard).
    pub duplicated: bool,
}

/// One direction of the link with its random stream.
#[derive(Clone, Debug)]
pub struct Link {
    cfg: LinkConfig,
    rng: ChaCha8Rng,
    bad: bool,
}

impl Link {
    /// A link whose stream is `(seed, stream)`; use stream 0 for the uplink, 1 for the downlink.
    pub fn new(cfg: LinkConfig, seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self { cfg, rng, bad: false }
    }

    /// The next transmission's fate.
    pub fn transmit(&mut self) -> Transmission {
        let (state, loss, jitter, dup): (f64, f64, f64, f64) = (
            self.rng.random(),
            self.rng.random(),
            self.rng.random(),
            self.rng.random(),
        );
        let lost = match self.cfg.loss {
            Loss::None => false,
            Loss::Independent { p } => loss < p,
            Loss::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => {
                self.bad = if self.bad {
                    state >= p_bad_to_good
                } else {
                    state < p_good_to_bad
                };
                loss < if self.bad { loss_bad } else { loss_good }
            }
        };
        let delay = from_seconds(self.cfg.delay_s + jitter * self.cfg.jitter_s).unwrap_or(0);
        Transmission {
            delivered: !lost,
            delay,
            duplicated: !lost && dup < self.cfg.duplicate_p,
        }
    }
}
