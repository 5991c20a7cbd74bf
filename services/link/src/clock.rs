//! Clocks across hosts: each host stamps frames with its own *link clock* (a monotonic clock,
//! arbitrary epoch), and the offset between two hosts' link clocks is estimated over the link
//! with an NTP-style exchange.
//!
//! One exchange gives four timestamps: `t1` (ping sent, local clock), `t2` (ping received,
//! peer clock), `t3` (pong sent, peer clock), `t4` (pong received, local clock). With
//! `peer = local + θ` and one-way delays `d↑, d↓ ≥ 0`:
//!
//! * round trip `δ = (t4 − t1) − (t3 − t2) = d↑ + d↓`,
//! * offset estimate `θ̂ = ((t2 − t1) + (t3 − t4)) / 2 = θ + (d↑ − d↓)/2`,
//!
//! so `|θ̂ − θ| ≤ δ/2` whatever the asymmetry: the sample with the smallest round trip gives
//! the tightest bound. [`OffsetEstimator`] keeps the last samples and reports the offset of
//! the one with the smallest round trip, with the uncertainty `⌈δ/2⌉`.

use std::collections::VecDeque;
use std::time::Instant;

/// A host's link clock: nanoseconds since an arbitrary epoch (here: when it was created),
/// monotonic. Two hosts' link clocks differ by an unknown offset that [`OffsetEstimator`]
/// measures.
#[derive(Debug, Clone, Copy)]
pub struct LinkClock {
    epoch: Instant,
}

impl Default for LinkClock {
    fn default() -> Self {
        Self::new()
    }
}

impl LinkClock {
    /// A clock whose epoch is now.
    pub fn new() -> Self {
        Self {
            epoch: Instant::now(),
        }
    }

    /// `other`'s reading minus this clock's at the same instant (ns): the true offset of two
    /// link clocks of one process (tests).
    pub fn offset_of(&self, other: &LinkClock) -> i64 {
        match self.epoch.checked_duration_since(other.epoch) {
            Some(d) => i64::try_from(d.as_nanos()).unwrap_or(i64::MAX),
            None => -i64::try_from(other.epoch.duration_since(self.epoch).as_nanos()).unwrap_or(i64::MAX),
        }
    }

    /// Nanoseconds since the epoch (saturating after 292 years).
    pub fn now_ns(&self) -> i64 {
        i64::try_from(self.epoch.elapsed().as_nanos()).unwrap_or(i64::MAX)
    }
}

/// The four timestamps of one exchange (ns): `t1`, `t4` in the local clock, `t2`, `t3` in
/// the peer's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockSample {
    /// Ping sent (local clock).
    pub t1: i64,
    /// Ping received (peer clock).
    pub t2: i64,
    /// Pong sent (peer clock).
    pub t3: i64,
    /// Pong received (local clock).
    pub t4: i64,
}

/// Why a clock sample was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ClockSampleError {
    /// The pong came back before the ping left (`t4 < t1`).
    #[error("pong received before the ping was sent (t4 < t1)")]
    ReturnBeforeSend,
    /// The peer answered before it received the ping (`t3 < t2`).
    #[error("peer answered before it received the ping (t3 < t2)")]
    AnswerBeforeReceipt,
    /// The peer's processing took longer than the whole round trip.
    #[error("peer processing exceeds the round trip")]
    NegativeRoundTrip,
    /// Timestamps so far apart that the arithmetic would overflow 63 bits.
    #[error("timestamps out of range")]
    OutOfRange,
}

impl ClockSample {
    /// Round trip `δ` (ns): the time on the wire, the peer's processing excluded.
    pub fn round_trip(&self) -> Result<i64, ClockSampleError> {
        let (t1, t2, t3, t4) = self.wide();
        if t4 < t1 {
            return Err(ClockSampleError::ReturnBeforeSend);
        }
        if t3 < t2 {
            return Err(ClockSampleError::AnswerBeforeReceipt);
        }
        let rtt = (t4 - t1) - (t3 - t2);
        if rtt < 0 {
            return Err(ClockSampleError::NegativeRoundTrip);
        }
        i64::try_from(rtt).map_err(|_| ClockSampleError::OutOfRange)
    }

    /// Offset estimate `θ̂` (ns, peer clock − local clock), rounded towards −∞.
    pub fn offset(&self) -> Result<i64, ClockSampleError> {
        self.round_trip()?;
        let (t1, t2, t3, t4) = self.wide();
        i64::try_from(((t2 - t1) + (t3 - t4)).div_euclid(2)).map_err(|_| ClockSampleError::OutOfRange)
    }

    fn wide(&self) -> (i128, i128, i128, i128) {
        (self.t1 as i128, self.t2 as i128, self.t3 as i128, self.t4 as i128)
    }
}

/// An offset estimate: `peer clock = local clock + offset_ns`, true within `± uncertainty_ns`
/// (provided neither one-way delay was negative, which causality guarantees).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OffsetEstimate {
    /// Offset (ns): peer clock minus local clock.
    pub offset_ns: i64,
    /// Half the round trip of the sample used, rounded up (ns).
    pub uncertainty_ns: i64,
    /// Round trip of that sample (ns).
    pub round_trip_ns: i64,
    /// Samples in the window.
    pub samples: usize,
}

/// A one-way delay from a peer's send stamp and the local arrival stamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DelayEstimate {
    /// Estimated delay (ns).
    pub delay_ns: i64,
    /// It is true within `± uncertainty_ns`.
    pub uncertainty_ns: i64,
}

impl OffsetEstimate {
    /// The local-clock instant of a peer-clock instant.
    pub fn to_local(&self, peer_ns: i64) -> i64 {
        peer_ns.saturating_sub(self.offset_ns)
    }

    /// The one-way delay of a frame the peer stamped `sent_peer_ns` (its clock) and that
    /// arrived at `recv_local_ns` (the local clock).
    pub fn one_way_delay(&self, sent_peer_ns: i64, recv_local_ns: i64) -> DelayEstimate {
        DelayEstimate {
            delay_ns: recv_local_ns.saturating_sub(self.to_local(sent_peer_ns)),
            uncertainty_ns: self.uncertainty_ns,
        }
    }

    /// The one-way delay of a frame stamped `sent_local_ns` locally that the peer received at
    /// `recv_peer_ns` (its clock), as its receipt reports.
    pub fn one_way_delay_to_peer(&self, sent_local_ns: i64, recv_peer_ns: i64) -> DelayEstimate {
        DelayEstimate {
            delay_ns: self.to_local(recv_peer_ns).saturating_sub(sent_local_ns),
            uncertainty_ns: self.uncertainty_ns,
        }
    }
}

/// Keeps the last `capacity` samples and estimates the offset from the one with the smallest
/// round trip (the min-RTT filter).
#[derive(Debug, Clone)]
pub struct OffsetEstimator {
    window: VecDeque<(ClockSample, i64)>,
    capacity: usize,
    refused: u64,
}

impl Default for OffsetEstimator {
    fn default() -> Self {
        Self::new(Self::DEFAULT_WINDOW)
    }
}

impl OffsetEstimator {
    /// Default window: 16 samples (with the bridge's one exchange every 50 ms, the last 0.8 s;
    /// short enough that the drift between two hosts' clocks, a few ppm, stays far below a
    /// microsecond).
    pub const DEFAULT_WINDOW: usize = 16;

    /// An estimator over the last `capacity` samples (at least 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            window: VecDeque::with_capacity(capacity),
            capacity,
            refused: 0,
        }
    }

    /// Adds one exchange; an impossible one is refused and counted.
    pub fn add(&mut self, sample: ClockSample) -> Result<(), ClockSampleError> {
        match sample.round_trip().and_then(|rtt| sample.offset().map(|_| rtt)) {
            Ok(rtt) => {
                if self.window.len() == self.capacity {
                    self.window.pop_front();
                }
                self.window.push_back((sample, rtt));
                Ok(())
            }
            Err(e) => {
                self.refused += 1;
                Err(e)
            }
        }
    }

    /// Samples refused as impossible.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// The round trips of the window's samples (ns), oldest first.
    pub fn round_trips(&self) -> Vec<i64> {
        self.window.iter().map(|(_, rtt)| *rtt).collect()
    }

    /// The estimate from the window's smallest round trip (the earliest such sample on a
    /// tie), or `None` before the first sample.
    pub fn estimate(&self) -> Option<OffsetEstimate> {
        let (best, rtt) = self
            .window
            .iter()
            .copied()
            .reduce(|a, b| if b.1 < a.1 { b } else { a })?;
        Some(OffsetEstimate {
            // `add` checked that the offset is representable.
            offset_ns: best.offset().ok()?,
            uncertainty_ns: rtt / 2 + rtt % 2,
            round_trip_ns: rtt,
            samples: self.window.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The four stamps of an exchange with true offset `theta`, delays up/down and the peer's
    /// processing time, starting at local time `t1`.
    fn exchange(t1: i64, theta: i64, up: i64, processing: i64, down: i64) -> ClockSample {
        let t2 = t1 + up + theta;
        let t3 = t2 + processing;
        let t4 = t3 - theta + down;
        ClockSample { t1, t2, t3, t4 }
    }

    #[test]
    fn symmetric_delays_give_the_exact_offset() {
        let s = exchange(1_000, 5_000_000, 300, 50_000, 300);
        assert_eq!(s.round_trip(), Ok(600));
        assert_eq!(s.offset(), Ok(5_000_000));
    }

    #[test]
    fn asymmetric_delays_err_by_half_the_difference() {
        // 900 ns up, 100 ns down: the estimate is off by (900 - 100) / 2 = 400 ns, within
        // the bound of half the round trip (500 ns).
        let s = exchange(0, -2_000_000, 900, 10_000, 100);
        assert_eq!(s.offset(), Ok(-2_000_000 + 400));
        let mut e = OffsetEstimator::new(4);
        e.add(s).unwrap();
        let est = e.estimate().unwrap();
        assert_eq!(est.uncertainty_ns, 500);
        assert!((est.offset_ns - -2_000_000).abs() <= est.uncertainty_ns);
    }

    #[test]
    fn min_rtt_filter_picks_the_tightest_sample() {
        let theta = 123_456_789;
        let mut e = OffsetEstimator::new(8);
        // Congested exchanges, very asymmetric, then one quick symmetric one.
        e.add(exchange(0, theta, 5_000_000, 1_000, 10_000)).unwrap();
        e.add(exchange(10_000_000, theta, 20_000, 1_000, 3_000_000))
            .unwrap();
        e.add(exchange(20_000_000, theta, 40_000, 1_000, 42_000)).unwrap();
        e.add(exchange(30_000_000, theta, 2_000_000, 1_000, 2_000_000))
            .unwrap();
        let est = e.estimate().unwrap();
        assert_eq!(est.round_trip_ns, 82_000);
        assert_eq!(est.uncertainty_ns, 41_000);
        assert_eq!(est.offset_ns, theta - 1_000);
        assert_eq!(est.samples, 4);
    }

    #[test]
    fn the_window_forgets_old_samples() {
        let theta = 7;
        let mut e = OffsetEstimator::new(2);
        e.add(exchange(0, theta, 10, 0, 10)).unwrap();
        e.add(exchange(100, theta, 1_000, 0, 3_000)).unwrap();
        assert_eq!(e.estimate().unwrap().round_trip_ns, 20);
        e.add(exchange(200, theta, 2_000, 0, 2_000)).unwrap();
        let est = e.estimate().unwrap();
        assert_eq!(est.round_trip_ns, 4_000);
        assert_eq!(est.offset_ns, theta - 1_000);
    }

    #[test]
    fn impossible_samples_are_refused_and_counted() {
        let mut e = OffsetEstimator::new(4);
        let bad = [
            ClockSample {
                t1: 10,
                t2: 0,
                t3: 1,
                t4: 5,
            },
            ClockSample {
                t1: 0,
                t2: 10,
                t3: 5,
                t4: 20,
            },
            ClockSample {
                t1: 0,
                t2: 0,
                t3: 100,
                t4: 50,
            },
            ClockSample {
                t1: i64::MIN,
                t2: i64::MAX,
                t3: i64::MAX,
                t4: i64::MAX,
            },
        ];
        let errors: Vec<_> = bad.iter().map(|s| e.add(*s).unwrap_err()).collect();
        assert_eq!(
            errors,
            [
                ClockSampleError::ReturnBeforeSend,
                ClockSampleError::AnswerBeforeReceipt,
                ClockSampleError::NegativeRoundTrip,
                ClockSampleError::OutOfRange,
            ]
        );
        assert_eq!(e.refused(), 4);
        assert!(e.estimate().is_none());
    }

    #[test]
    fn one_way_delays_through_the_estimate() {
        let theta = -40_000_000; // the peer's clock is 40 ms behind
        let mut e = OffsetEstimator::new(4);
        e.add(exchange(0, theta, 250, 5_000, 350)).unwrap();
        let est = e.estimate().unwrap();
        // A frame the peer sends at its time 1_000_000 that truly takes 700 ns.
        let sent_peer = 1_000_000;
        let recv_local = sent_peer - theta + 700;
        let d = est.one_way_delay(sent_peer, recv_local);
        assert!((d.delay_ns - 700).abs() <= d.uncertainty_ns, "{d:?}");
        assert_eq!(d.delay_ns, 700 - 50); // the estimate is off by (250 - 350) / 2
                                          // A frame sent locally at 2_000_000 that the peer stamps 900 ns later.
        let recv_peer = 2_000_000 + theta + 900;
        let d = est.one_way_delay_to_peer(2_000_000, recv_peer);
        assert!((d.delay_ns - 900).abs() <= d.uncertainty_ns, "{d:?}");
    }

    #[test]
    fn the_link_clock_is_monotonic() {
        let c = LinkClock::new();
        let a = c.now_ns();
        let b = c.now_ns();
        assert!(a >= 0 && b >= a);
    }

    proptest! {
        /// Whatever the offset, delays and processing, the true offset lies within the
        /// stated uncertainty of the estimate, and the bound is the best sample's.
        #[test]
        fn the_true_offset_is_within_the_uncertainty(
            theta in -1_000_000_000_000i64..1_000_000_000_000,
            exchanges in proptest::collection::vec((0i64..50_000_000, 0i64..1_000_000, 0i64..50_000_000), 1..20),
        ) {
            let mut e = OffsetEstimator::new(32);
            let mut t = 1_000_000_000i64;
            let mut best = i64::MAX;
            for (up, processing, down) in exchanges {
                e.add(exchange(t, theta, up, processing, down)).unwrap();
                best = best.min(up + down);
                t += 100_000_000;
            }
            let est = e.estimate().unwrap();
            prop_assert_eq!(est.round_trip_ns, best);
            prop_assert!((est.offset_ns - theta).abs() <= est.uncertainty_ns,
                "offset {} vs true {} ± {}", est.offset_ns, theta, est.uncertainty_ns);
        }
    }
}
