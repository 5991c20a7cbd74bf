//! RMS distance error on the metric grid, over the whole run and per phase.

use crate::plan::Plan;
use crate::plant::PoseSample;
use crate::supervisor::{ExactReference, Phase, PhaseContext};
use crate::time::Nanos;
use serde::{Deserialize, Serialize};

/// The nearest-rank quantile `num/den` of durations: the smallest value with at least
/// `num/den` of them at or below it (`None` if there are none, or `num/den` is not in [0, 1]).
/// Reorders `values`. The one quantile of the project's figures (lateness, the link's delays,
/// the medium's access delays, the measured delay bound).
pub fn nearest_rank(values: &mut [Nanos], num: u64, den: u64) -> Option<Nanos> {
    let n = values.len() as u64;
    if n == 0 || den == 0 || num > den {
        return None;
    }
    let rank = (num * n).div_ceil(den).max(1);
    let (_, x, _) = values.select_nth_unstable((rank - 1) as usize);
    Some(*x)
}

/// Running sums of `d²` on the metric grid.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DistanceAccumulator {
    sum_squares: f64,
    samples: u64,
}

impl DistanceAccumulator {
    /// Adds one distance sample.
    #[inline]
    pub fn add(&mut self, d: f64) {
        self.sum_squares += d * d;
        self.samples += 1;
    }

    /// The RMS of the samples so far, or `None` without samples.
    pub fn rms(&self) -> Option<f64> {
        (self.samples > 0).then(|| (self.sum_squares / self.samples as f64).sqrt())
    }

    /// Number of samples.
    pub fn samples(&self) -> u64 {
        self.samples
    }
}

/// The distance metrics of a run: total and per phase.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DistanceMetrics {
    /// Over the whole horizon.
    pub total: DistanceAccumulator,
    /// While approaching.
    pub approaching: DistanceAccumulator,
    /// While tracking.
    pub tracking: DistanceAccumulator,
    /// The distance at the latest sample (m).
    pub last: Option<f64>,
}

impl DistanceMetrics {
    /// Adds the ground-truth samples of one inter-update interval, during which the phase
    /// context `ctx` was active; `d` is measured to the reference of that phase.
    pub fn add_interval(&mut self, plan: &Plan, ctx: PhaseContext, samples: &[PoseSample]) {
        let mut reference = ExactReference::new(plan, ctx);
        for s in samples {
            let r = reference.at(s.t).pose;
            let d = crate::kinematics::distance(r, s.pose);
            self.total.add(d);
            self.last = Some(d);
            match ctx.phase {
                Phase::Approaching => self.approaching.add(d),
                Phase::Tracking => self.tracking.add(d),
            }
        }
    }
}

/// Minimum, mean and maximum of a set of durations, in seconds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IntervalStats {
    /// Shortest (s).
    pub min_s: f64,
    /// Mean (s).
    pub mean_s: f64,
    /// Longest (s).
    pub max_s: f64,
}

impl IntervalStats {
    /// The statistics of `values`, or `None` if empty.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut n = 0u64;
        let (mut min, mut max, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        for v in values {
            n += 1;
            min = min.min(v);
            max = max.max(v);
            sum += v;
        }
        (n > 0).then(|| IntervalStats {
            min_s: min,
            mean_s: sum / n as f64,
            max_s: max,
        })
    }
}
