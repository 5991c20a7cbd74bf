//! The wireless link between the robot and the remote centre: delay (fixed plus jitter), loss
//! (independent, or Gilbert–Elliott bursts) and duplicates, seeded and deterministic.
//!
//! Each direction is one [`Link`] with its own random stream, and every transmission draws
//! the same four numbers in the same order (burst state, loss, jitter, duplicate), so the
//! same scenario gives the same channel history in the simulator and in the services.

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

#[cfg(test)]
mod tests {
    use super::*;

    fn link(loss: Loss) -> Link {
        Link::new(
            LinkConfig {
                delay_s: 0.005,
                jitter_s: 0.002,
                loss,
                duplicate_p: 0.1,
            },
            42,
            0,
        )
    }

    #[test]
    fn delays_stay_within_fixed_plus_jitter_and_repeat() {
        let mut a = link(Loss::None);
        let mut b = link(Loss::None);
        for _ in 0..1000 {
            let t = a.transmit();
            assert_eq!(t, b.transmit());
            assert!(t.delivered && (5_000_000..=7_000_000).contains(&t.delay), "{t:?}");
        }
    }

    #[test]
    fn loss_rates_match_their_models() {
        let n = 100_000;
        let mut l = link(Loss::Independent { p: 0.2 });
        let lost = (0..n).filter(|_| !l.transmit().delivered).count() as f64 / n as f64;
        assert!((lost - 0.2).abs() < 0.01, "{lost}");
        // Gilbert–Elliott: stationary bad-state share 0.05/(0.05+0.25) = 1/6, all lost there.
        let mut g = link(Loss::GilbertElliott {
            p_good_to_bad: 0.05,
            p_bad_to_good: 0.25,
            loss_good: 0.0,
            loss_bad: 1.0,
        });
        let fates: Vec<bool> = (0..n).map(|_| g.transmit().delivered).collect();
        let lost = fates.iter().filter(|d| !**d).count() as f64 / n as f64;
        assert!((lost - 1.0 / 6.0).abs() < 0.02, "{lost}");
        // Bursty: a loss is followed by another far more often than the average rate.
        let pairs = fates.windows(2).filter(|w| !w[0]).count() as f64;
        let both = fates.windows(2).filter(|w| !w[0] && !w[1]).count() as f64;
        assert!(both / pairs > 0.6, "{}", both / pairs);
    }
}
