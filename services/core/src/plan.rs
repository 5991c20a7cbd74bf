//! References with piecewise-constant velocities (Remark 3), as a plan of segments.

use crate::kinematics::{arc, Pose, Velocity};
use crate::laws::ReferenceState;
use crate::time::{to_seconds, Nanos};

/// One segment of a plan: the reference holds `velocity` for `duration` nanoseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// How long the segment lasts (ns, > 0).
    pub duration: Nanos,
    /// The reference's constant velocities on this segment.
    pub velocity: Velocity,
}

/// A reference trajectory: a start pose and a list of constant-velocity segments.
///
/// Times are on the reference's own clock (0 = start of the path). Before 0 and after the
/// last segment the reference stands still, at its start and end pose respectively.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    start: Pose,
    segments: Vec<Segment>,
    /// Start instant and start pose of every segment, then the end instant and end pose.
    knots: Vec<(Nanos, Pose)>,
}

impl Plan {
    /// A plan from its start pose and segments (durations must be positive).
    pub fn new(start: Pose, segments: Vec<Segment>) -> Self {
        let mut knots = Vec::with_capacity(segments.len() + 1);
        let mut t = 0;
        let mut pose = start;
        knots.push((t, pose));
        for s in &segments {
            pose = arc(pose, s.velocity, to_seconds(s.duration));
            t += s.duration;
            knots.push((t, pose));
        }
        Self {
            start,
            segments,
            knots,
        }
    }

    /// A fixed target: a plan with no motion.
    pub fn fixed(target: Pose) -> Self {
        Self::new(target, Vec::new())
    }

    /// The pose the path starts from (the approach target of the supervisor).
    pub fn start(&self) -> Pose {
        self.start
    }

    /// The plan's segments.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The pose where the path ends.
    pub fn end(&self) -> Pose {
        self.knots.last().map(|k| k.1).unwrap_or(self.start)
    }

    /// Total duration of the moving part of the plan (ns).
    pub fn duration(&self) -> Nanos {
        self.knots.last().map(|k| k.0).unwrap_or(0)
    }

    /// Index of the segment active at reference time `t`, or `None` before the start or
    /// after the end (when the reference stands still).
    fn segment_index(&self, t: Nanos) -> Option<usize> {
        if t < 0 || t >= self.duration() {
            return None;
        }
        // Last knot with start ≤ t.
        let i = self.knots.partition_point(|k| k.0 <= t) - 1;
        Some(i)
    }

    /// The reference state at reference time `t`.
    pub fn state_at(&self, t: Nanos) -> ReferenceState {
        match self.segment_index(t) {
            None if t < 0 => ReferenceState {
                pose: self.start,
                velocity: Velocity::ZERO,
            },
            None => ReferenceState {
                pose: self.end(),
                velocity: Velocity::ZERO,
            },
            Some(i) => {
                let (t0, p0) = self.knots[i];
                let velocity = self.segments[i].velocity;
                ReferenceState {
                    pose: arc(p0, velocity, to_seconds(t - t0)),
                    velocity,
                }
            }
        }
    }

    /// The start of the constant-velocity piece containing `t`: its instant and reference
    /// state there. A prediction evaluates the reference as an arc from this point.
    pub fn piece_at(&self, t: Nanos) -> (Nanos, ReferenceState) {
        match self.segment_index(t) {
            None if t < 0 => (
                Nanos::MIN,
                ReferenceState {
                    pose: self.start,
                    velocity: Velocity::ZERO,
                },
            ),
            None => (
                self.duration(),
                ReferenceState {
                    pose: self.end(),
                    velocity: Velocity::ZERO,
                },
            ),
            Some(i) => {
                let (t0, p0) = self.knots[i];
                (
                    t0,
                    ReferenceState {
                        pose: p0,
                        velocity: self.segments[i].velocity,
                    },
                )
            }
        }
    }

    /// The first segment boundary strictly after reference time `t`, if any.
    pub fn next_boundary_after(&self, t: Nanos) -> Option<Nanos> {
        let i = self.knots.partition_point(|k| k.0 <= t);
        self.knots.get(i).map(|k| k.0)
    }
}

/// Builders of the reference shapes a scenario can name.
pub mod shapes {
    use super::*;
    use std::f64::consts::TAU;

    fn nanos(seconds: f64) -> Nanos {
        crate::time::from_seconds(seconds).unwrap_or(0)
    }

    /// A straight line at `speed` for `duration_s`.
    pub fn line(start: Pose, speed: f64, duration_s: f64) -> Plan {
        Plan::new(
            start,
            vec![Segment {
                duration: nanos(duration_s),
                velocity: Velocity::new(speed, 0.0),
            }],
        )
    }

    /// A circle of `radius` at `speed`, counter-clockwise when `counter_clockwise`, for
    /// `duration_s`.
    pub fn circle(start: Pose, radius: f64, speed: f64, counter_clockwise: bool, duration_s: f64) -> Plan {
        let w = if counter_clockwise {
            speed / radius
        } else {
            -speed / radius
        };
        Plan::new(
            start,
            vec![Segment {
                duration: nanos(duration_s),
                velocity: Velocity::new(speed, w),
            }],
        )
    }

    /// An eight of two tangent circles of `radius`: a counter-clockwise loop, then a clockwise
    /// one, repeated `laps` times, each loop split into `arcs_per_loop` equal circular arcs.
    pub fn eight(start: Pose, radius: f64, speed: f64, laps: u32, arcs_per_loop: u32) -> Plan {
        let w = speed / radius;
        let loop_s = TAU * radius / speed;
        let arcs = arcs_per_loop.max(1);
        let piece = nanos(loop_s / arcs as f64);
        let mut segments = Vec::new();
        for _ in 0..laps {
            for sign in [1.0, -1.0] {
                for _ in 0..arcs {
                    segments.push(Segment {
                        duration: piece,
                        velocity: Velocity::new(speed, sign * w),
                    });
                }
            }
        }
        Plan::new(start, segments)
    }
}
