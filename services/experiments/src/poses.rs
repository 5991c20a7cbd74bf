//! Random initial poses for the Monte Carlo tables, reproducible on any machine.
//!
//! The paper gives no distribution ("a random combination for initial pose conditions"), so
//! ours is documented here and in `EXPERIMENTS.md`. Every run draws its pose from its own
//! ChaCha20 stream (stream number = run index) of the table's seed, so the pose of run `i`
//! depends only on `(seed, i)`: not on the strategy, the number of runs, the thread count or
//! the order in which runs finish. Uniform numbers are built from raw 64-bit outputs with
//! plain arithmetic (no library sampling algorithm that could change between versions), and
//! directions come from rejection sampling in the unit disc, so no transcendental function
//! (whose last bit may differ between C libraries) enters a drawn pose.

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};
use stc_core::Pose;
use std::f64::consts::PI;

/// How the robot's distance from the centre is distributed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Radial {
    /// Uniform over the annulus' area: density of the radius ∝ r.
    Area,
    /// Uniform in the radius itself: every distance in `[r_min, r_max]` equally likely.
    Distance,
}

/// A distribution of initial poses: position in an annulus about `center` with uniform
/// bearing, heading uniform in `[−π, π)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseDistribution {
    /// Centre of the annulus (m).
    pub center: (f64, f64),
    /// Inner radius (m).
    pub r_min: f64,
    /// Outer radius (m).
    pub r_max: f64,
    /// How the radius is distributed.
    pub radial: Radial,
}

impl PoseDistribution {
    /// The pose of run `run` under `seed`.
    pub fn draw(&self, seed: u64, run: u64) -> Pose {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        rng.set_stream(run);
        self.sample(&mut rng)
    }

    /// A pose drawn from `rng`.
    pub fn sample(&self, rng: &mut impl RngCore) -> Pose {
        let (cx, cy) = unit_direction(rng);
        let u = unit(rng);
        let r = match self.radial {
            Radial::Area => {
                let (a, b) = (self.r_min * self.r_min, self.r_max * self.r_max);
                (a + u * (b - a)).sqrt()
            }
            Radial::Distance => self.r_min + u * (self.r_max - self.r_min),
        };
        let theta = -PI + 2.0 * PI * unit(rng);
        Pose::new(self.center.0 + r * cx, self.center.1 + r * cy, theta)
    }

    /// A one-line description, for table headers and `EXPERIMENTS.md`.
    pub fn describe(&self) -> String {
        let how = match self.radial {
            Radial::Area => "uniform over the area of",
            Radial::Distance => "uniform in distance over",
        };
        format!(
            "position {how} the annulus {} m <= r <= {} m about ({}, {}), uniform bearing; heading uniform in [-pi, pi)",
            self.r_min, self.r_max, self.center.0, self.center.1
        )
    }
}

/// A uniform number in `[0, 1)` from the top 53 bits of one 64-bit output.
fn unit(rng: &mut impl RngCore) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniformly distributed unit vector, by rejection in the unit disc (Marsaglia).
fn unit_direction(rng: &mut impl RngCore) -> (f64, f64) {
    loop {
        let a = 2.0 * unit(rng) - 1.0;
        let b = 2.0 * unit(rng) - 1.0;
        let s = a * a + b * b;
        if s > 1e-12 && s <= 1.0 {
            let n = s.sqrt();
            return (a / n, b / n);
        }
    }
}
