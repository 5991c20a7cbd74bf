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
