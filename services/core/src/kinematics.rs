//! Unicycle kinematics (the paper's eq. 1): exact arcs under a held input and an RK4 step.

use serde::{Deserialize, Serialize};

/// A planar pose: position in metres, heading in radians.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// x position (m).
    pub x: f64,
    /// y position (m).
    pub y: f64,
    /// Heading (rad), measured from the x axis, counter-clockwise.
    pub theta: f64,
}

impl Pose {
    /// A pose from its three coordinates.
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// True when all three coordinates are finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

/// A unicycle input: linear velocity `v` (m/s) and angular velocity `w` (rad/s).
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Velocity {
    /// Linear velocity (m/s).
    pub v: f64,
    /// Angular velocity (rad/s).
    pub w: f64,
}

impl Velocity {
    /// Standing still.
    pub const ZERO: Velocity = Velocity { v: 0.0, w: 0.0 };

    /// A velocity from its two components.
    pub const fn new(v: f64, w: f64) -> Self {
        Self { v, w }
    }

    /// True when both components are finite.
    pub fn is_finite(&self) -> bool {
        self.v.is_finite() && self.w.is_finite()
    }
}

/// Euclidean distance between two poses' positions.
///
/// `sqrt(dx² + dy²)` rather than `f64::hypot`: glibc's hypot guards against overflow at
/// magnitudes far beyond any distance here and costs several times more, and distances are
/// computed millions of times per run (predictions and the metric grid).
#[inline]
pub fn distance(a: Pose, b: Pose) -> f64 {
    let (dx, dy) = (a.x - b.x, a.y - b.y);
    (dx * dx + dy * dy).sqrt()
}

/// Wraps an angle to `[-π, π)`.
#[inline]
pub fn wrap_angle(angle: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if (-PI..PI).contains(&angle) {
        return angle;
    }
    let wrapped = (angle + PI).rem_euclid(TAU) - PI;
    // rem_euclid can round up to exactly TAU for tiny negative inputs.
    if wrapped >= PI {
        wrapped - TAU
    } else {
        wrapped
    }
}

/// `sin(φ)/φ` and `(1 − cos φ)/φ`, smooth through `φ = 0`.
///
/// Below `|φ| = 0.1` the Taylor series is used; its truncation error there (`φ¹⁰/11!`,
/// about 2.5e-18) is below one ulp, so the two forms agree to rounding where they meet and
/// the result is smooth in `φ` (no jump, unlike a "treat small w as zero" threshold).
#[inline]
pub fn arc_factors(phi: f64) -> (f64, f64) {
    if phi.abs() < 0.1 {
        let p2 = phi * phi;
        // sin φ / φ = 1 − φ²/3! + φ⁴/5! − φ⁶/7! + φ⁸/9!
        let s = 1.0 - p2 / 6.0 * (1.0 - p2 / 20.0 * (1.0 - p2 / 42.0 * (1.0 - p2 / 72.0)));
        // (1 − cos φ)/φ = φ/2! − φ³/4! + φ⁵/6! − φ⁷/8! + φ⁹/10!
        let c = phi / 2.0 * (1.0 - p2 / 12.0 * (1.0 - p2 / 30.0 * (1.0 - p2 / 56.0 * (1.0 - p2 / 90.0))));
        (s, c)
    } else {
        let (sin, cos) = phi.sin_cos();
        (sin / phi, (1.0 - cos) / phi)
    }
}

/// The pose reached after holding `u` for `tau` seconds from `start`: an exact circular arc
/// (a straight line when `w = 0`).
#[inline]
pub fn arc(start: Pose, u: Velocity, tau: f64) -> Pose {
    let (sin_t, cos_t) = start.theta.sin_cos();
    arc_with_heading(start, sin_t, cos_t, u, tau)
}

/// [`arc`] with `sin θ₀, cos θ₀` already computed (the prediction scans call this many times
/// from one start).
#[inline]
pub fn arc_with_heading(start: Pose, sin_t: f64, cos_t: f64, u: Velocity, tau: f64) -> Pose {
    let phi = u.w * tau;
    let (s, c) = arc_factors(phi);
    let dist = u.v * tau;
    Pose {
        x: start.x + dist * (cos_t * s - sin_t * c),
        y: start.y + dist * (sin_t * s + cos_t * c),
        theta: wrap_angle(start.theta + phi),
    }
}

/// A point of a held-input arc: the pose and the sine and cosine of its heading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArcPoint {
    /// The pose.
    pub pose: Pose,
    /// `sin θ` of the pose's heading.
    pub sin_theta: f64,
    /// `cos θ` of the pose's heading.
    pub cos_theta: f64,
}

impl ArcPoint {
    /// The point of a pose, computing its heading's sine and cosine.
    #[inline]
    pub fn of(pose: Pose) -> Self {
        let (sin_theta, cos_theta) = pose.theta.sin_cos();
        Self {
            pose,
            sin_theta,
            cos_theta,
        }
    }
}

/// Walks one held-input arc at evenly spaced instants `τ₀, τ₀ + h, τ₀ + 2h, …` without a
/// `sin_cos` per point: each step adds the step's chord (a constant vector in the robot's
/// frame) rotated by the current heading, and turns the heading's sine and cosine by `w h`.
/// Every [`ArcWalk::RESYNC`] points the pose is recomputed exactly ([`arc`]), so rounding
/// cannot accumulate: the walk stays within ~1e-12 m of the exact arc. The metric grid and
/// the prediction scans evaluate arcs tens of thousands of times per run; this makes them cheap.
#[derive(Clone, Debug)]
pub struct ArcWalk {
    start: Pose,
    sin0: f64,
    cos0: f64,
    u: Velocity,
    point: ArcPoint,
    chord_along: f64,
    chord_across: f64,
    sin_step: f64,
    cos_step: f64,
    since_resync: u32,
}

impl ArcWalk {
    /// Points between two exact recomputations.
    pub const RESYNC: u32 = 256;

    /// A walk from `start` (with `sin θ₀, cos θ₀`) under `u`, at `τ₀ = first` seconds, in
    /// steps of `step` seconds.
    pub fn new(start: Pose, sin0: f64, cos0: f64, u: Velocity, first: f64, step: f64) -> Self {
        let turn = u.w * step;
        let (s, c) = arc_factors(turn);
        let (sin_step, cos_step) = turn.sin_cos();
        Self {
            start,
            sin0,
            cos0,
            u,
            point: ArcPoint::of(arc_with_heading(start, sin0, cos0, u, first)),
            chord_along: u.v * step * s,
            chord_across: u.v * step * c,
            sin_step,
            cos_step,
            since_resync: 0,
        }
    }

    /// The point at the current instant.
    #[inline]
    pub fn point(&self) -> ArcPoint {
        self.point
    }

    /// Moves on by one step, to `tau` seconds (the caller's exact instant, `τ + h`).
    #[inline]
    pub fn advance_to(&mut self, tau: f64) {
        self.since_resync += 1;
        if self.since_resync == Self::RESYNC {
            self.since_resync = 0;
            self.point = ArcPoint::of(arc_with_heading(self.start, self.sin0, self.cos0, self.u, tau));
            return;
        }
        let p = &mut self.point;
        let (s, c) = (p.sin_theta, p.cos_theta);
        p.pose.x += c * self.chord_along - s * self.chord_across;
        p.pose.y += s * self.chord_along + c * self.chord_across;
        p.pose.theta = wrap_angle(self.start.theta + self.u.w * tau);
        p.sin_theta = s * self.cos_step + c * self.sin_step;
        p.cos_theta = c * self.cos_step - s * self.sin_step;
    }
}

/// The unicycle vector field: `(ẋ, ẏ, θ̇)` at `pose` under `u`.
#[inline]
pub fn unicycle_rate(pose: Pose, u: Velocity) -> (f64, f64, f64) {
    let (s, c) = pose.theta.sin_cos();
    (u.v * c, u.v * s, u.w)
}

/// One classical Runge–Kutta step of length `h` seconds under the input `input(pose)`,
/// for plants whose motion is not an exact arc (velocity lag, disturbances).
pub fn rk4_step(pose: Pose, h: f64, mut input: impl FnMut(Pose, f64) -> Velocity) -> Pose {
    let shift = |p: Pose, k: (f64, f64, f64), f: f64| Pose {
        x: p.x + f * k.0,
        y: p.y + f * k.1,
        theta: p.theta + f * k.2,
    };
    let k1 = unicycle_rate(pose, input(pose, 0.0));
    let p2 = shift(pose, k1, h / 2.0);
    let k2 = unicycle_rate(p2, input(p2, h / 2.0));
    let p3 = shift(pose, k2, h / 2.0);
    let k3 = unicycle_rate(p3, input(p3, h / 2.0));
    let p4 = shift(pose, k3, h);
    let k4 = unicycle_rate(p4, input(p4, h));
    Pose {
        x: pose.x + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
        y: pose.y + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
        theta: wrap_angle(pose.theta + h / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2)),
    }
}
