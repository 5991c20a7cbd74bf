//! What the medium counts: per station and in total.

use super::StationId;
use crate::time::{to_seconds, Nanos};
use serde::{Deserialize, Serialize};

/// The counts of one station (or of all of them).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StationStats {
    /// Frames handed to the MAC (offers, or background arrivals).
    pub offered: u64,
    /// Transmission attempts on the air (channel accesses).
    pub accesses: u64,
    /// Attempts that collided.
    pub collisions: u64,
    /// Attempts after a frame's first (`accesses` − frames attempted).
    pub retries: u64,
    /// Frames dropped at the retry limit.
    pub drops: u64,
    /// Frames delivered (ACK received).
    pub deliveries: u64,
    /// Frames replaced in the queue by a newer one with the same key, never sent.
    pub replaced: u64,
    /// Channel time of this station's attempts: data PPDU to ACK end, or to ACK timeout (ns).
    pub airtime_ns: Nanos,
    /// Offer → delivery of every delivered frame (ns), in delivery order.
    pub access_delays_ns: Vec<Nanos>,
}

impl StationStats {
    /// Nearest-rank quantile of the access delays: the smallest delay with at least
    /// `num/den` of them at or below it. `None` without deliveries.
    pub fn delay_quantile(&self, num: u64, den: u64) -> Option<Nanos> {
        crate::metrics::nearest_rank(&mut self.access_delays_ns.clone(), num, den)
    }

    /// Median access delay (ns).
    pub fn delay_p50(&self) -> Option<Nanos> {
        self.delay_quantile(50, 100)
    }

    /// 99th-percentile access delay (ns).
    pub fn delay_p99(&self) -> Option<Nanos> {
        self.delay_quantile(99, 100)
    }

    /// Collided attempts per attempt (0 without attempts).
    pub fn collision_probability(&self) -> f64 {
        if self.accesses == 0 {
            0.0
        } else {
            self.collisions as f64 / self.accesses as f64
        }
    }

    fn add(&mut self, o: &StationStats) {
        self.offered += o.offered;
        self.accesses += o.accesses;
        self.collisions += o.collisions;
        self.retries += o.retries;
        self.drops += o.drops;
        self.deliveries += o.deliveries;
        self.replaced += o.replaced;
        self.airtime_ns += o.airtime_ns;
        self.access_delays_ns.extend_from_slice(&o.access_delays_ns);
    }
}

/// The medium's statistics.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MediumStats {
    /// Per station, indexed by [`StationId`] (the caller's stations, then the background).
    pub stations: Vec<StationStats>,
    /// Time the medium was busy in completed busy periods (ns): from the first PPDU's start
    /// to the ACK's end, or to the longest collider's ACK timeout. Overlapping attempts of a
    /// collision count once, so this is at most the elapsed time.
    pub busy_ns: Nanos,
    /// Busy periods (successful exchanges plus collisions).
    pub busy_periods: u64,
    /// The busy period under way, if any: (start, end).
    pub current_busy: Option<(Nanos, Nanos)>,
}

impl MediumStats {
    /// One station's counts.
    pub fn station(&self, id: StationId) -> Option<&StationStats> {
        self.stations.get(id as usize)
    }

    /// All stations summed (delays of all stations pooled).
    pub fn total(&self) -> StationStats {
        self.total_of(|_| true)
    }

    /// The stations `pick` selects, summed.
    pub fn total_of(&self, pick: impl Fn(StationId) -> bool) -> StationStats {
        let mut t = StationStats::default();
        for (i, s) in self.stations.iter().enumerate() {
            if pick(i as StationId) {
                t.add(s);
            }
        }
        t
    }

    /// Busy medium time up to `horizon` over `horizon` (0 for a horizon ≤ 0). Exact for a
    /// horizon at or after the end of the last completed busy period, which is how it is
    /// used: the horizon is the end of the run.
    pub fn utilisation(&self, horizon: Nanos) -> f64 {
        if horizon <= 0 {
            return 0.0;
        }
        let open = self
            .current_busy
            .map(|(s, e)| (e.min(horizon) - s).max(0))
            .unwrap_or(0);
        (to_seconds(self.busy_ns + open) / to_seconds(horizon)).min(1.0)
    }
}
