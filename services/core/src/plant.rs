//! The robot as the simulator and the plant service see it: a pose that holds each command
//! exactly (arcs) between updates, sampled on the metric grid for ground truth.

use crate::kinematics::{arc_with_heading, wrap_angle, ArcWalk, Pose, Velocity};
use crate::time::{to_seconds, Nanos};
use serde::{Deserialize, Serialize};

/// One ground-truth sample of the robot's pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSample {
    /// Run time of the sample (ns).
    pub t: Nanos,
    /// The robot's true pose then.
    pub pose: Pose,
}

/// The ideal unicycle plant: the paper's model, moving on exact arcs under held commands.
#[derive(Clone, Debug)]
pub struct IdealPlant {
    t: Nanos,
    pose: Pose,
}

impl IdealPlant {
    /// A plant at `pose` at run time 0.
    pub fn new(pose: Pose) -> Self {
        Self { t: 0, pose }
    }

    /// Current run time of the plant (ns).
    pub fn time(&self) -> Nanos {
        self.t
    }

    /// Current pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Holds `u` from the plant's current time until `until`, appending the ground-truth
    /// samples on the metric grid (multiples of `grid`) in `[now, until)` to `samples`.
    ///
    /// The final pose is the exact arc from the pose at the start of the interval; the
    /// samples walk that same arc ([`ArcWalk`], within ~1e-12 m of it), so no error
    /// accumulates within or across intervals.
    pub fn hold(&mut self, u: Velocity, until: Nanos, grid: Nanos, samples: &mut Vec<PoseSample>) {
        if until <= self.t {
            return;
        }
        let start = self.pose;
        let t0 = self.t;
        let (sin0, cos0) = start.theta.sin_cos();
        let mut g = first_grid_point_at_or_after(t0, grid);
        if g < until {
            let pose = if g == t0 {
                Pose {
                    theta: wrap_angle(start.theta),
                    ..start
                }
            } else {
                arc_with_heading(start, sin0, cos0, u, to_seconds(g - t0))
            };
            samples.push(PoseSample { t: g, pose });
            g += grid;
        }
        // The walk pays off from the second sample on (its set-up costs a few sin_cos).
        if g < until {
            samples.reserve(((until - g) / grid + 1) as usize);
            let mut walk = ArcWalk::new(start, sin0, cos0, u, to_seconds(g - t0), to_seconds(grid));
            loop {
                samples.push(PoseSample {
                    t: g,
                    pose: walk.point().pose,
                });
                g += grid;
                if g >= until {
                    break;
                }
                walk.advance_to(to_seconds(g - t0));
            }
        }
        self.pose = arc_with_heading(start, sin0, cos0, u, to_seconds(until - t0));
        self.t = until;
    }
}

/// How the ideal plant moves the robot between updates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Exact arcs (the default).
    #[default]
    Exact,
    /// Forward Euler at the plant step, as a fixed-step simulation loop would integrate.
    Euler,
    /// Classical RK4 at the plant step.
    Rk4,
}

impl Integrator {
    /// True for [`Integrator::Exact`] (for serde's `skip_serializing_if`).
    pub fn is_exact(&self) -> bool {
        *self == Integrator::Exact
    }
}

/// The ideal unicycle integrated numerically at a fixed step (Euler or RK4): steps end at
/// multiples of the step, at grid points and at the end of each hold.
#[derive(Clone, Debug)]
pub struct SteppedPlant {
    t: Nanos,
    pose: Pose,
    step: Nanos,
    integrator: Integrator,
}

impl SteppedPlant {
    /// A plant at `pose` at run time 0.
    pub fn new(pose: Pose, step: Nanos, integrator: Integrator) -> Self {
        Self {
            t: 0,
            pose,
            step,
            integrator,
        }
    }

    /// Holds `u` until `until`, appending samples on the metric grid in `[now, until)`.
    pub fn hold(&mut self, u: Velocity, until: Nanos, grid: Nanos, samples: &mut Vec<PoseSample>) {
        let mut next_grid = first_grid_point_at_or_after(self.t, grid);
        while self.t < until {
            if self.t == next_grid {
                samples.push(PoseSample {
                    t: self.t,
                    pose: self.pose,
                });
                next_grid += grid;
            }
            let end = first_grid_point_at_or_after(self.t + 1, self.step)
                .min(next_grid)
                .min(until);
            let h = to_seconds(end - self.t);
            self.pose = match self.integrator {
                Integrator::Euler => {
                    let (s, c) = self.pose.theta.sin_cos();
                    Pose::new(
                        self.pose.x + h * u.v * c,
                        self.pose.y + h * u.v * s,
                        wrap_angle(self.pose.theta + h * u.w),
                    )
                }
                Integrator::Rk4 => crate::kinematics::rk4_step(self.pose, h, |_, _| u),
                Integrator::Exact => crate::kinematics::arc(self.pose, u, h),
            };
            self.t = end;
        }
    }
}

/// The robot of a run: the paper's ideal unicycle, or the realistic P3-DX model.
#[derive(Clone, Debug)]
pub enum Plant {
    /// Exact arcs under held commands.
    Ideal(IdealPlant),
    /// The ideal unicycle integrated at a fixed step ([`Integrator`]).
    Stepped(SteppedPlant),
    /// Limits, servo lag, odometry errors, disturbance ([`crate::realism`]).
    Realistic(Box<crate::realism::RealisticPlant>),
}

impl Plant {
    /// The plant a compiled scenario asks for, at its start pose, at run time 0.
    pub fn for_spec(spec: &crate::RunSpec) -> Self {
        match spec.realism {
            Some(r) if !r.is_ideal() => Plant::Realistic(Box::new(crate::realism::RealisticPlant::new(
                r,
                spec.start,
                spec.trigger.plant_step,
            ))),
            _ => match spec.integrator {
                Integrator::Exact => Plant::Ideal(IdealPlant::new(spec.start)),
                i => Plant::Stepped(SteppedPlant::new(spec.start, spec.trigger.plant_step, i)),
            },
        }
    }

    /// Run time of the plant (ns).
    pub fn time(&self) -> Nanos {
        match self {
            Plant::Ideal(p) => p.time(),
            Plant::Stepped(p) => p.t,
            Plant::Realistic(p) => p.time(),
        }
    }

    /// What the robot measures (its odometry on the realistic plant).
    pub fn measured(&self) -> Pose {
        match self {
            Plant::Ideal(p) => p.pose(),
            Plant::Stepped(p) => p.pose,
            Plant::Realistic(p) => p.measured(),
        }
    }

    /// Where the robot truly is.
    pub fn true_pose(&self) -> Pose {
        match self {
            Plant::Ideal(p) => p.pose(),
            Plant::Stepped(p) => p.pose,
            Plant::Realistic(p) => p.pose(),
        }
    }

    /// Holds `u` until `until`, appending true-pose samples on the metric grid.
    pub fn hold(&mut self, u: Velocity, until: Nanos, grid: Nanos, samples: &mut Vec<PoseSample>) {
        match self {
            Plant::Ideal(p) => p.hold(u, until, grid, samples),
            Plant::Stepped(p) => p.hold(u, until, grid, samples),
            Plant::Realistic(p) => p.hold(u, until, grid, samples),
        }
    }
}

/// The first multiple of `grid` at or after `t` (for `t ≥ 0`, `grid > 0`).
pub fn first_grid_point_at_or_after(t: Nanos, grid: Nanos) -> Nanos {
    let r = t.rem_euclid(grid);
    if r == 0 {
        t
    } else {
        t - r + grid
    }
}
