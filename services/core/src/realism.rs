//! A plant closer to a real Pioneer P3-DX than the paper's kinematic model: velocity and
//! acceleration limits, a first-order velocity servo, wheel-odometry noise and drift, and a
//! bounded disturbance. Off in the paper presets. The scheduler predicts with the ideal
//! unicycle unless the scenario's `[prediction]` section selects this model ([`ServoModel`]).
//!
//! Figures (Adept MobileRobots P3-DX datasheet and ARIA defaults): top translational speed
//! 1.2 m/s, top rotational speed 300 °/s, ARIA's default accelerations 0.3 m/s² and 100 °/s².
//! The servo time constant (0.1 s) and the odometry figures are assumptions, documented as
//! such in EXPERIMENTS.md.

use crate::kinematics::{wrap_angle, Pose, Velocity};
use crate::plant::{first_grid_point_at_or_after, PoseSample};
use crate::time::{to_seconds, Nanos};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Velocity and acceleration limits of the robot.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Largest |v| (m/s).
    pub v_max: f64,
    /// Largest |w| (rad/s).
    pub w_max: f64,
    /// Largest |dv/dt| (m/s²).
    pub a_max: f64,
    /// Largest |dw/dt| (rad/s²).
    pub alpha_max: f64,
}

impl Limits {
    /// The P3-DX's figures: 1.2 m/s, 300 °/s, 0.3 m/s², 100 °/s².
    pub const P3DX: Limits = Limits {
        v_max: 1.2,
        w_max: 5.235987755982989,
        a_max: 0.3,
        alpha_max: 1.7453292519943295,
    };
}

/// Wheel-odometry errors: what the robot measures drifts from where it is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Odometry {
    /// Random-walk position error per square root of metre travelled (m/√m).
    pub position_sigma: f64,
    /// Random-walk heading error per square root of metre travelled (rad/√m).
    pub heading_sigma: f64,
    /// Systematic scale error of the distance travelled (e.g. 0.01 = +1 %).
    pub scale_error: f64,
    /// Systematic heading drift per metre travelled (rad/m).
    pub heading_drift: f64,
}

/// A bounded disturbance on the robot's velocities: uniform in `[-max, max]`, redrawn every
/// `period_s`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    /// Bound on the linear-velocity disturbance (m/s).
    pub v_max: f64,
    /// Bound on the angular-velocity disturbance (rad/s).
    pub w_max: f64,
    /// How long each draw holds (s).
    pub period_s: f64,
}

/// The `[plant]` section of a scenario: which effects are on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PlantRealism {
    /// Velocity and acceleration limits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<Limits>,
    /// Time constant of the first-order velocity servo (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub servo_time_constant_s: Option<f64>,
    /// Odometry errors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odometry: Option<Odometry>,
    /// Bounded disturbance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<Disturbance>,
    /// Seed of the noise and disturbance streams.
    #[serde(default)]
    pub seed: u64,
    /// Wall clock only: stop the robot when no command arrives within this time after a
    /// measurement (s). A real robot must not drive on with a stale command.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety_timeout_s: Option<f64>,
}

impl PlantRealism {
    /// The robot's motion model without noise, drift or disturbance: its limits and servo.
    pub fn servo_model(&self) -> ServoModel {
        ServoModel {
            limits: self.limits,
            time_constant_s: self.servo_time_constant_s,
        }
    }

    /// True when no effect is on (the ideal plant then applies).
    pub fn is_ideal(&self) -> bool {
        self.limits.is_none()
            && self.servo_time_constant_s.is_none()
            && self.odometry.is_none()
            && self.disturbance.is_none()
    }
}

/// The deterministic part of the P3-DX's motion: a unicycle whose velocities `(v, w)` follow
/// the command through a first-order servo (time constant τ), with velocity and acceleration
/// limits. The realistic plant integrates it (adding its disturbance to the target), and the
/// remote centre predicts with it ([`crate::prediction`]): one model, one set of parameters.
///
/// The state is `(x, y, θ, v, w)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoModel {
    /// Velocity and acceleration limits, if any.
    pub limits: Option<Limits>,
    /// Servo time constant τ (s); without one the velocity follows the target at once
    /// (rate-limited by the acceleration limits).
    pub time_constant_s: Option<f64>,
}

impl ServoModel {
    /// The velocity the servo tracks for a command: the command clipped to the velocity limits.
    #[inline]
    pub fn command_target(&self, u: Velocity) -> Velocity {
        match self.limits {
            Some(l) => Velocity::new(u.v.clamp(-l.v_max, l.v_max), u.w.clamp(-l.w_max, l.w_max)),
            None => u,
        }
    }

    /// `d/dt (x, y, θ, v, w)` under a velocity target.
    #[inline]
    fn rate(&self, s: [f64; 5], target: Velocity) -> [f64; 5] {
        let (sin, cos) = s[2].sin_cos();
        let (dv, dw) = match self.time_constant_s {
            Some(tau) => ((target.v - s[3]) / tau, (target.w - s[4]) / tau),
            None => (0.0, 0.0),
        };
        let (dv, dw) = match self.limits {
            Some(l) => (dv.clamp(-l.a_max, l.a_max), dw.clamp(-l.alpha_max, l.alpha_max)),
            None => (dv, dw),
        };
        [s[3] * cos, s[3] * sin, s[4], dv, dw]
    }

    /// One step of `h` seconds from state `s` towards the velocity `target` (already within
    /// the limits, disturbance included): classical RK4; without a servo the velocity first
    /// jumps to the target (by at most the acceleration limits times `h`).
    #[inline]
    pub fn step(&self, mut s: [f64; 5], target: Velocity, h: f64) -> [f64; 5] {
        if self.time_constant_s.is_none() {
            // Without a servo the velocity follows the target at once (rate-limited if limits).
            let (v, w) = match self.limits {
                Some(l) => (
                    s[3] + (target.v - s[3]).clamp(-l.a_max * h, l.a_max * h),
                    s[4] + (target.w - s[4]).clamp(-l.alpha_max * h, l.alpha_max * h),
                ),
                None => (target.v, target.w),
            };
            s[3] = v;
            s[4] = w;
        }
        let add = |a: [f64; 5], k: [f64; 5], f: f64| std::array::from_fn::<f64, 5, _>(|i| a[i] + f * k[i]);
        let k1 = self.rate(s, target);
        let k2 = self.rate(add(s, k1, h / 2.0), target);
        let k3 = self.rate(add(s, k2, h / 2.0), target);
        let k4 = self.rate(add(s, k3, h), target);
        std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }
}

/// The realistic plant: true state `(x, y, θ, v, w)` integrated with RK4 at the plant step,
/// and an odometry estimate that is what the robot measures.
#[derive(Clone, Debug)]
pub struct RealisticPlant {
    cfg: PlantRealism,
    step: Nanos,
    t: Nanos,
    pose: Pose,
    velocity: Velocity,
    odometry: Pose,
    disturbance: Velocity,
    next_disturbance: Nanos,
    rng: ChaCha8Rng,
}

impl RealisticPlant {
    /// A plant at rest at `pose` at run time 0, integrating with step `step` ns.
    pub fn new(cfg: PlantRealism, pose: Pose, step: Nanos) -> Self {
        Self {
            cfg,
            step,
            t: 0,
            pose,
            velocity: Velocity::ZERO,
            odometry: pose,
            disturbance: Velocity::ZERO,
            next_disturbance: 0,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
        }
    }

    /// Run time of the plant (ns).
    pub fn time(&self) -> Nanos {
        self.t
    }

    /// The true pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// The robot's actual velocity.
    pub fn velocity(&self) -> Velocity {
        self.velocity
    }

    /// What the robot measures: its odometry.
    pub fn measured(&self) -> Pose {
        self.odometry
    }

    /// The velocity the servo tracks for a command: the command within the limits, plus the
    /// disturbance.
    fn target(&self, u: Velocity) -> Velocity {
        let target = self.cfg.servo_model().command_target(u);
        Velocity::new(target.v + self.disturbance.v, target.w + self.disturbance.w)
    }

    fn integrate(&mut self, u: Velocity, h_ns: Nanos) {
        let h = to_seconds(h_ns);
        let target = self.target(u);
        let s = [
            self.pose.x,
            self.pose.y,
            self.pose.theta,
            self.velocity.v,
            self.velocity.w,
        ];
        let next = self.cfg.servo_model().step(s, target, h);
        // Odometry integrates the wheel velocities it believes in, with its errors.
        let ds = (next[3] * h).abs();
        let (mut dx, mut dy, mut dth) = (next[0] - s[0], next[1] - s[1], wrap_angle(next[2] - s[2]));
        if let Some(o) = self.cfg.odometry {
            let scale = 1.0 + o.scale_error;
            let (st, ct) = (self.odometry.theta - s[2]).sin_cos();
            // The body-frame displacement, rotated into the odometry's own heading.
            let (bx, by) = (dx * ct - dy * st, dx * st + dy * ct);
            dx = bx * scale;
            dy = by * scale;
            dth += o.heading_drift * ds;
            let sqrt_ds = ds.sqrt();
            if sqrt_ds > 0.0 {
                let n = |rng: &mut ChaCha8Rng, sigma: f64| {
                    Normal::new(0.0, sigma * sqrt_ds)
                        .map(|d| d.sample(rng))
                        .unwrap_or(0.0)
                };
                dx += n(&mut self.rng, o.position_sigma);
                dy += n(&mut self.rng, o.position_sigma);
                dth += n(&mut self.rng, o.heading_sigma);
            }
        }
        self.odometry = Pose::new(
            self.odometry.x + dx,
            self.odometry.y + dy,
            wrap_angle(self.odometry.theta + dth),
        );
        self.pose = Pose::new(next[0], next[1], wrap_angle(next[2]));
        self.velocity = Velocity::new(next[3], next[4]);
        self.t += h_ns;
    }

    fn redraw_disturbance(&mut self) {
        if let Some(d) = self.cfg.disturbance {
            while self.t >= self.next_disturbance {
                let v = if d.v_max > 0.0 {
                    self.rng.random_range(-d.v_max..=d.v_max)
                } else {
                    0.0
                };
                let w = if d.w_max > 0.0 {
                    self.rng.random_range(-d.w_max..=d.w_max)
                } else {
                    0.0
                };
                self.disturbance = Velocity::new(v, w);
                self.next_disturbance += crate::time::from_seconds(d.period_s).unwrap_or(1).max(1);
            }
        }
    }

    /// Holds command `u` until `until`, appending true-pose samples on the metric grid in
    /// `[now, until)`. Steps end at multiples of the plant step, at grid points and at `until`.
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
            self.redraw_disturbance();
            let next_step = first_grid_point_at_or_after(self.t + 1, self.step);
            let mut end = next_step.min(next_grid).min(until);
            if self.cfg.disturbance.is_some() {
                end = end.min(self.next_disturbance.max(self.t + 1));
            }
            self.integrate(u, end - self.t);
        }
    }
}
