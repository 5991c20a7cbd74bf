//! What the remote centre predicts with: the paper's ideal unicycle, or a model of the
//! P3-DX it drives (velocity and acceleration limits, velocity servo), selected by the
//! scenario's `[prediction]` section.
//!
//! [`Predictor`] is the centre's whole model state. The scheduler service and the in-process
//! simulator each hold one and make the same calls on it: [`Predictor::advance`] for the
//! delay compensation, [`Predictor::predict`] at every update, [`Predictor::command_applied`]
//! for every command that reaches the robot. With the P3-DX model it reconstructs the
//! servo's velocity from the commands sent and when they apply (the centre knows both; the
//! robot does not report its velocity), integrating the same [`ServoModel`] as the
//! realistic plant, without its disturbance.

use crate::kinematics::{arc, wrap_angle, Pose, Velocity};
use crate::plan::Plan;
use crate::realism::{Limits, ServoModel};
use crate::scenario::RunSpec;
use crate::supervisor::{ControllerConfig, PhaseContext};
use crate::time::{to_seconds, Nanos};
use crate::trigger::{
    fixed_period_next, predict_along, predict_next, Prediction, ServoTrajectory, TriggerSettings,
};
use serde::{Deserialize, Serialize};

/// Model names accepted in `prediction.model`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ModelName {
    /// The paper's kinematic unicycle: the robot moves with the command at once.
    #[default]
    Unicycle,
    /// The P3-DX: limits and servo lag, with the `[plant]` section's figures unless given.
    P3dx,
}

/// The `[prediction]` section of a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PredictionConfig {
    /// Which model.
    pub model: ModelName,
    /// The robot's limits (`p3dx` only); the `[plant]` section's when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<Limits>,
    /// The servo's time constant (s; `p3dx` only); the `[plant]` section's when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub servo_time_constant_s: Option<f64>,
    /// Saturate the laws' commands to the limits (`p3dx` only; default true).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saturate_command: Option<bool>,
}

/// The compiled model.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum MotionModel {
    /// The paper's unicycle: exact arcs under the held command.
    #[default]
    Unicycle,
    /// The P3-DX's deterministic dynamics.
    P3dx(ServoModel),
}

impl MotionModel {
    /// A short label for reports: `unicycle` or `p3dx`.
    pub fn name(&self) -> &'static str {
        match self {
            MotionModel::Unicycle => "unicycle",
            MotionModel::P3dx(_) => "p3dx",
        }
    }
}

/// The remote centre's model of the robot and its state: the servo's velocity, known from
/// the commands sent.
#[derive(Clone, Debug, PartialEq)]
pub struct Predictor {
    model: MotionModel,
    plant_step: Nanos,
    /// The servo's reconstructed velocity at `t`.
    t: Nanos,
    velocity: Velocity,
    /// The command the robot holds since `t`.
    held: Velocity,
}

impl Predictor {
    /// The centre's model at the start of a run: the robot at rest, holding nothing.
    pub fn new(spec: &RunSpec) -> Self {
        Self {
            model: spec.prediction,
            plant_step: spec.trigger.plant_step,
            t: 0,
            velocity: Velocity::ZERO,
            held: Velocity::ZERO,
        }
    }

    /// The model.
    pub fn model(&self) -> MotionModel {
        self.model
    }

    /// The robot's velocity at `t` (at or after the last command applied): the held command
    /// on the unicycle, the servo's reconstructed velocity on the P3-DX.
    pub fn velocity_at(&self, t: Nanos) -> Velocity {
        match self.model {
            MotionModel::Unicycle => self.held,
            MotionModel::P3dx(m) => {
                let s = self.integrate(
                    m,
                    [0.0, 0.0, 0.0, self.velocity.v, self.velocity.w],
                    self.held,
                    self.t,
                    t,
                );
                Velocity::new(s[3], s[4])
            }
        }
    }

    /// The command the robot holds since the last one applied (on a direct link, the last
    /// command the centre sent).
    pub fn held(&self) -> Velocity {
        self.held
    }

    /// Where the robot measured at `measured` at `from`, holding `held`, is at `to`: the
    /// delay compensation's prediction. An exact arc on the unicycle (the measured pose as
    /// it is when `to == from`), the servo model on the P3-DX.
    pub fn advance(&self, measured: Pose, held: Velocity, from: Nanos, to: Nanos) -> Pose {
        if to == from {
            return measured;
        }
        match self.model {
            MotionModel::Unicycle => arc(measured, held, to_seconds(to - from)),
            MotionModel::P3dx(m) => {
                let v = self.velocity_at(from);
                let s = self.integrate(
                    m,
                    [measured.x, measured.y, measured.theta, v.v, v.w],
                    held,
                    from,
                    to,
                );
                Pose::new(s[0], s[1], wrap_angle(s[2]))
            }
        }
    }

    /// The next update after the update at `t` (the state `state` the law was computed for,
    /// command `u`): [`predict_next`] on the unicycle, the same search along the P3-DX's
    /// predicted motion from the servo's velocity at `t` otherwise.
    #[allow(clippy::too_many_arguments)]
    pub fn predict(
        &self,
        settings: &TriggerSettings,
        cfg: &ControllerConfig,
        plan: &Plan,
        ctx: PhaseContext,
        t: Nanos,
        state: Pose,
        u: Velocity,
    ) -> Prediction {
        // A rule with a fixed period needs no motion (the servo's, from its velocity at `t`).
        if let Some(p) = fixed_period_next(settings, t) {
            return p;
        }
        match self.model {
            MotionModel::Unicycle => predict_next(settings, cfg, plan, ctx, t, state, u),
            MotionModel::P3dx(m) => {
                let mut motion =
                    ServoTrajectory::new(m, t, state, self.velocity_at(t), u, settings.scan_step);
                predict_along(settings, cfg, plan, ctx, t, u, &mut motion)
            }
        }
    }

    /// Command `u` reaches the robot and applies from `from` (not before the last one).
    pub fn command_applied(&mut self, u: Velocity, from: Nanos) {
        if let MotionModel::P3dx(_) = self.model {
            self.velocity = self.velocity_at(from);
        }
        self.t = self.t.max(from);
        self.held = u;
    }

    /// Integrates the servo model from `s` at `from` to `to` under the command `u`, in steps
    /// that end at the plant's steps, as the plant integrates.
    fn integrate(&self, m: ServoModel, mut s: [f64; 5], u: Velocity, from: Nanos, to: Nanos) -> [f64; 5] {
        let target = m.command_target(u);
        let mut t = from;
        while t < to {
            let next = crate::plant::first_grid_point_at_or_after(t + 1, self.plant_step).min(to);
            s = m.step(s, target, to_seconds(next - t));
            t = next;
        }
        s
    }
}
