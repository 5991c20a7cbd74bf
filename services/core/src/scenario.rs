//! Scenario configuration (TOML, unknown keys rejected, every value validated) and the
//! presets named after the paper.
//!
//! Why this file is long: the scenario's TOML schema and its validation, section by section, so
//! that every key's rule is next to its parse; the presets follow.

use crate::kinematics::Pose;
use crate::plan::{shapes, Plan, Segment};
use crate::supervisor::{ControllerConfig, Mode};
use crate::time::{from_seconds, Nanos};
use crate::trigger::{Rule, TriggerSettings};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A scenario as written in TOML.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, shown in reports.
    pub name: String,
    /// What the scenario is for.
    #[serde(default)]
    pub description: String,
    /// Length of the run (s).
    pub horizon_s: f64,
    /// Plant integration step and period of the continuous rule (s); must divide the horizon.
    #[serde(default = "default_step")]
    pub plant_step_s: f64,
    /// Spacing of the metric grid on which RMS distance is computed (s); must divide the horizon.
    #[serde(default = "default_step")]
    pub metric_step_s: f64,
    /// How the ideal plant integrates between updates: `exact` arcs (default), or `euler` /
    /// `rk4` at the plant step (a fixed-step simulation loop). Not with a `[plant]` section.
    #[serde(default, skip_serializing_if = "crate::plant::Integrator::is_exact")]
    pub integrator: crate::plant::Integrator,
    /// The robot.
    pub robot: RobotConfig,
    /// The reference trajectory.
    pub reference: ReferenceConfig,
    /// Laws, gains and supervisor.
    pub controller: ControllerConfig,
    /// The triggering rule and its guards.
    pub trigger: TriggerConfig,
    /// Plant realism (P3-DX limits, servo lag, odometry, disturbance); ideal when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<crate::realism::PlantRealism>,
    /// An emulated wireless channel (delay, loss, duplicates); a perfect one when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<crate::channel::ChannelConfig>,
    /// The model the remote centre predicts with; the paper's unicycle when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prediction: Option<crate::prediction::PredictionConfig>,
    /// The shared IEEE 802.11g medium (DCF) of a fleet, or of one robot on it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub medium: Option<crate::medium::DcfConfig>,
    /// A fleet: robots sharing the medium, each a copy of this scenario in a cell of its own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fleet: Option<crate::fleet::FleetConfig>,
}

fn default_step() -> f64 {
    0.001
}

/// The robot's initial condition.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Start pose `(x, y, θ)` (m, m, rad).
    pub start: Pose,
}

/// Direction of travel on a circle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Counter-clockwise (positive turn rate).
    CounterClockwise,
    /// Clockwise.
    Clockwise,
}

/// One explicit segment of a `segments` reference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentConfig {
    /// Duration (s).
    pub duration_s: f64,
    /// Linear velocity (m/s).
    pub v: f64,
    /// Angular velocity (rad/s).
    pub w: f64,
}

/// The reference trajectory, by shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ReferenceConfig {
    /// A fixed target point.
    Target {
        /// The target pose (its heading is not used by the approach law).
        at: Pose,
    },
    /// A straight line.
    Line {
        /// Start pose.
        start: Pose,
        /// Speed (m/s).
        speed: f64,
        /// Duration (s).
        duration_s: f64,
    },
    /// A circle.
    Circle {
        /// Start pose (on the circle, heading tangent).
        start: Pose,
        /// Radius (m).
        radius: f64,
        /// Speed (m/s).
        speed: f64,
        /// Direction of travel.
        direction: Direction,
        /// Duration (s).
        duration_s: f64,
    },
    /// An eight: a counter-clockwise loop then a clockwise loop of circular arcs.
    Eight {
        /// Start pose (the crossing point of the eight).
        start: Pose,
        /// Radius of each loop (m).
        radius: f64,
        /// Speed (m/s).
        speed: f64,
        /// Number of eights.
        #[serde(default = "one")]
        laps: u32,
        /// Arcs per loop (each a plan segment).
        #[serde(default = "four")]
        arcs_per_loop: u32,
    },
    /// An explicit list of constant-velocity segments.
    Segments {
        /// Start pose.
        start: Pose,
        /// The segments, in order.
        segments: Vec<SegmentConfig>,
    },
}

fn one() -> u32 {
    1
}
fn four() -> u32 {
    4
}

/// Rule names accepted in `trigger.rule`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RuleName {
    /// Update at every plant step.
    Continuous,
    /// Periodic updates every `period_s`.
    Periodic,
    /// The Lyapunov rule (9) with `v0`.
    Lyapunov,
    /// The measurement-error rule (12) with `threshold`.
    Error,
    /// The decay-rate margin on rule (9) with `sigma` and `v0`.
    Decay,
    /// The two-sided ISS margin with `sigma`, `gamma` and `v0`.
    Iss,
    /// Rule (9) with the level tightened by `V(t_k)`, with `rho` and `v0`.
    Level,
}

/// The triggering rule and its guards, as written in TOML. Each rule reads its own parameter
/// (`period_s`, `v0` or `threshold`); the others are kept so that switching rules with
/// `--trigger` needs no edit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerConfig {
    /// Which rule.
    pub rule: RuleName,
    /// Level `V0` of the Lyapunov rule.
    #[serde(default = "default_v0")]
    pub v0: f64,
    /// Period of the periodic rule (s).
    #[serde(default = "default_period")]
    pub period_s: f64,
    /// Threshold `e_V0` of the measurement-error rule.
    #[serde(default = "default_threshold")]
    pub threshold: f64,
    /// Kept share σ of the law's decay, rules `decay` and `iss` (default 0.5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// ISS margin γ (V per second), rule `iss` (default 0.03).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
    /// Allowed overshoot ρ ≥ 1 of the level, rule `level` (default 4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho: Option<f64>,
    /// Minimum inter-update time, the Zeno guard (s); off when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_interval_s: Option<f64>,
    /// Maximum inter-update time, the heartbeat (s); off when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_interval_s: Option<f64>,
    /// Scan step of self-triggered predictions (s).
    #[serde(default = "default_step")]
    pub scan_step_s: f64,
    /// Resolution of the predicted instants (s): at most 1 µs, or the scan step itself (no
    /// refinement: the rule is checked at the scan instants only).
    #[serde(default = "default_resolution")]
    pub resolution_s: f64,
    /// A run with more updates than this stops with an error (Zeno protection).
    #[serde(default = "default_max_updates")]
    pub max_updates: u64,
}

fn default_v0() -> f64 {
    0.01
}
fn default_period() -> f64 {
    0.1
}
fn default_threshold() -> f64 {
    0.25
}
/// σ of rule `decay` when not given.
pub const DEFAULT_SIGMA: f64 = 0.5;
/// γ of rule `iss` when not given (V per second).
pub const DEFAULT_GAMMA: f64 = 0.03;
/// ρ of rule `level` when not given.
pub const DEFAULT_RHO: f64 = 4.0;

fn default_resolution() -> f64 {
    1e-6
}
fn default_max_updates() -> u64 {
    10_000_000
}

/// A scenario that failed to load.
#[derive(Debug, Error, PartialEq)]
pub enum ScenarioError {
    /// Not valid TOML, or an unknown or ill-typed key.
    #[error("scenario is not valid: {0}")]
    Parse(String),
    /// A value that breaks a rule.
    #[error("invalid value for `{key}`: {rule}")]
    Invalid {
        /// Dotted path of the offending key.
        key: String,
        /// The rule it broke, with the value found.
        rule: String,
    },
    /// No preset of that name.
    #[error("unknown preset `{0}` (known: {known})", known = PRESET_NAMES.join(", "))]
    UnknownPreset(String),
    /// A `--trigger` argument that does not parse.
    #[error(
        "invalid trigger `{0}`: expected lyapunov[:V0], decay:SIGMA[:V0], iss:SIGMA:GAMMA[:V0], level:RHO[:V0], periodic:SECONDS, error:THRESHOLD or continuous"
    )]
    Trigger(String),
}

fn invalid(key: &str, rule: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.to_string(),
        rule: rule.into(),
    }
}

/// A validated scenario in the units the core computes in.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    /// Scenario name.
    pub name: String,
    /// Robot start pose.
    pub start: Pose,
    /// The reference plan.
    pub plan: Plan,
    /// Controller parameters.
    pub controller: ControllerConfig,
    /// Trigger settings, horizon included.
    pub trigger: TriggerSettings,
    /// Metric grid spacing (ns).
    pub metric_step: Nanos,
    /// Update limit (Zeno protection).
    pub max_updates: u64,
    /// Plant realism, if any effect is on.
    pub realism: Option<crate::realism::PlantRealism>,
    /// The emulated channel, if any.
    pub channel: Option<crate::channel::ChannelConfig>,
    /// The model the remote centre predicts with.
    pub prediction: crate::prediction::MotionModel,
    /// How the ideal plant integrates.
    pub integrator: crate::plant::Integrator,
}

struct Check;

impl Check {
    fn finite(key: &str, v: f64) -> Result<f64, ScenarioError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(invalid(key, format!("must be a finite number (got {v})")))
        }
    }
    fn positive(key: &str, v: f64) -> Result<f64, ScenarioError> {
        Self::finite(key, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(invalid(key, format!("must be > 0 (got {v})")))
        }
    }
    fn non_negative(key: &str, v: f64) -> Result<f64, ScenarioError> {
        Self::finite(key, v)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(invalid(key, format!("must be >= 0 (got {v})")))
        }
    }
    fn duration(key: &str, seconds: f64) -> Result<Nanos, ScenarioError> {
        Self::positive(key, seconds)?;
        Self::at_most(key, seconds, MAX_DURATION_S)?;
        match from_seconds(seconds) {
            Some(ns) if ns > 0 => Ok(ns),
            _ => Err(invalid(
                key,
                format!("must be a duration between 1 ns and 292 years (got {seconds} s)"),
            )),
        }
    }
    fn pose(key: &str, p: Pose) -> Result<Pose, ScenarioError> {
        Self::at_most(&format!("{key}.x"), p.x, MAX_DISTANCE_M)?;
        Self::at_most(&format!("{key}.y"), p.y, MAX_DISTANCE_M)?;
        Self::at_most(&format!("{key}.theta"), p.theta, MAX_ANGLE_RAD)?;
        Ok(p)
    }
    /// Finite and `|v| ≤ max`: magnitudes beyond the physical keep `d²` and V finite.
    fn at_most(key: &str, v: f64, max: f64) -> Result<f64, ScenarioError> {
        Self::finite(key, v)?;
        if v.abs() <= max {
            Ok(v)
        } else {
            Err(invalid(
                key,
                format!("must be at most {max:e} in magnitude (got {v})"),
            ))
        }
    }
    fn gain(key: &str, v: f64) -> Result<f64, ScenarioError> {
        Self::positive(key, v)?;
        Self::at_most(key, v, MAX_GAIN)
    }
}

/// Largest position, distance or radius a scenario may give (m).
pub const MAX_DISTANCE_M: f64 = 1e6;
/// Largest heading magnitude (rad).
pub const MAX_ANGLE_RAD: f64 = 1e3;
/// Largest gain.
pub const MAX_GAIN: f64 = 1e6;
/// Largest speed (m/s) and turn rate (rad/s) of a reference.
pub const MAX_SPEED: f64 = 1e3;
/// Largest duration of a run or of a whole reference (s).
pub const MAX_DURATION_S: f64 = 1e8;
/// Most segments a reference may have.
pub const MAX_SEGMENTS: u64 = 1_000_000;

impl Scenario {
    /// Parses a scenario from TOML text and validates it.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let s: Scenario =
            toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string().trim().to_string()))?;
        s.compile()?;
        Ok(s)
    }

    /// The scenario as TOML, ready to edit and load back.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The trigger rule as the core uses it (validated).
    pub fn rule(&self) -> Result<Rule, ScenarioError> {
        let t = &self.trigger;
        let sigma = |t: &TriggerConfig| -> Result<f64, ScenarioError> {
            let sigma = Check::finite("trigger.sigma", t.sigma.unwrap_or(DEFAULT_SIGMA))?;
            if (0.0..1.0).contains(&sigma) {
                Ok(sigma)
            } else {
                Err(invalid(
                    "trigger.sigma",
                    format!("must be in [0, 1) (got {sigma})"),
                ))
            }
        };
        Ok(match t.rule {
            RuleName::Continuous => Rule::Continuous,
            RuleName::Periodic => Rule::Periodic {
                period: Check::duration("trigger.period_s", t.period_s)?,
            },
            RuleName::Lyapunov => Rule::Lyapunov {
                v0: Check::positive("trigger.v0", t.v0)?,
            },
            RuleName::Error => Rule::MeasurementError {
                threshold: Check::positive("trigger.threshold", t.threshold)?,
            },
            RuleName::Decay => Rule::Decay {
                sigma: sigma(t)?,
                v0: Check::positive("trigger.v0", t.v0)?,
            },
            RuleName::Iss => Rule::Iss {
                sigma: sigma(t)?,
                gamma: Check::at_most(
                    "trigger.gamma",
                    Check::non_negative("trigger.gamma", t.gamma.unwrap_or(DEFAULT_GAMMA))?,
                    MAX_GAIN,
                )?,
                v0: Check::positive("trigger.v0", t.v0)?,
            },
            RuleName::Level => {
                let rho = Check::finite("trigger.rho", t.rho.unwrap_or(DEFAULT_RHO))?;
                if !(1.0..=MAX_GAIN).contains(&rho) {
                    return Err(invalid(
                        "trigger.rho",
                        format!("must be between 1 and {MAX_GAIN:e} (got {rho})"),
                    ));
                }
                Rule::Level {
                    rho,
                    v0: Check::positive("trigger.v0", t.v0)?,
                }
            }
        })
    }

    /// Replaces the rule from a `--trigger` argument: `lyapunov[:V0]` (rule 9),
    /// `decay:SIGMA[:V0]` (rule 9 with a decay-rate margin, after Tabuada 2007),
    /// `iss:SIGMA:GAMMA[:V0]` (a two-sided decay margin with an ISS margin γ, after Mazo,
    /// Anta and Tabuada 2010), `level:RHO[:V0]` (rule 9, and V above `ρ·V(t_k)`),
    /// `periodic:SECONDS`, `error:THRESHOLD` (rule 12) or `continuous`. `V0` keeps the
    /// scenario's `trigger.v0` when not given.
    pub fn with_trigger(mut self, spec: &str) -> Result<Self, ScenarioError> {
        let bad = || ScenarioError::Trigger(spec.to_string());
        let mut parts = spec.split(':');
        let name = parts.next().unwrap_or_default();
        let args: Vec<&str> = parts.collect();
        let number = |a: &str| -> Result<f64, ScenarioError> { a.trim().parse::<f64>().map_err(|_| bad()) };
        let t = &mut self.trigger;
        match (name.trim(), args.as_slice()) {
            ("continuous", []) => t.rule = RuleName::Continuous,
            ("periodic", [p]) => {
                t.rule = RuleName::Periodic;
                t.period_s = number(p)?;
            }
            ("lyapunov", []) => t.rule = RuleName::Lyapunov,
            ("lyapunov", [v0]) => {
                t.rule = RuleName::Lyapunov;
                t.v0 = number(v0)?;
            }
            ("error", [e]) => {
                t.rule = RuleName::Error;
                t.threshold = number(e)?;
            }
            ("decay", [sigma, rest @ ..]) if rest.len() <= 1 => {
                t.rule = RuleName::Decay;
                t.sigma = Some(number(sigma)?);
                if let [v0] = rest {
                    t.v0 = number(v0)?;
                }
            }
            ("iss", [sigma, gamma, rest @ ..]) if rest.len() <= 1 => {
                t.rule = RuleName::Iss;
                t.sigma = Some(number(sigma)?);
                t.gamma = Some(number(gamma)?);
                if let [v0] = rest {
                    t.v0 = number(v0)?;
                }
            }
            ("level", [rho, rest @ ..]) if rest.len() <= 1 => {
                t.rule = RuleName::Level;
                t.rho = Some(number(rho)?);
                if let [v0] = rest {
                    t.v0 = number(v0)?;
                }
            }
            _ => return Err(bad()),
        }
        self.compile()?;
        Ok(self)
    }

    /// Validates every value and converts to the core's units.
    pub fn compile(&self) -> Result<RunSpec, ScenarioError> {
        if self.name.trim().is_empty() {
            return Err(invalid("name", "must not be empty"));
        }
        let horizon = Check::duration("horizon_s", self.horizon_s)?;
        let plant_step = Check::duration("plant_step_s", self.plant_step_s)?;
        if horizon % plant_step != 0 {
            return Err(invalid(
                "plant_step_s",
                format!(
                    "must divide horizon_s = {} s (got {} s)",
                    self.horizon_s, self.plant_step_s
                ),
            ));
        }
        let metric_step = Check::duration("metric_step_s", self.metric_step_s)?;
        if horizon % metric_step != 0 {
            return Err(invalid(
                "metric_step_s",
                format!(
                    "must divide horizon_s = {} s (got {} s)",
                    self.horizon_s, self.metric_step_s
                ),
            ));
        }
        let start = Check::pose("robot.start", self.robot.start)?;
        let plan = self.reference.plan()?;

        let c = &self.controller;
        Check::gain("controller.approach.lambda", c.approach.lambda)?;
        Check::gain("controller.approach.k_v1", c.approach.k_v1)?;
        Check::gain("controller.approach.k_w1", c.approach.k_w1)?;
        Check::gain("controller.tracking.k_v2", c.tracking.k_v2)?;
        Check::gain("controller.tracking.k_w2", c.tracking.k_w2)?;
        Check::positive("controller.switch_distance_m", c.switch_distance_m)?;
        Check::at_most(
            "controller.switch_distance_m",
            c.switch_distance_m,
            MAX_DISTANCE_M,
        )?;
        Check::non_negative("controller.arrival_tolerance_m", c.arrival_tolerance_m)?;
        Check::at_most(
            "controller.arrival_tolerance_m",
            c.arrival_tolerance_m,
            MAX_DISTANCE_M,
        )?;
        if c.mode == Mode::Supervised && c.arrival_tolerance_m >= c.switch_distance_m {
            return Err(invalid(
                "controller.arrival_tolerance_m",
                "must be smaller than controller.switch_distance_m",
            ));
        }

        let t = &self.trigger;
        let rule = self.rule()?;
        let realism = self.plant.map(|p| p.validated()).transpose()?;
        if !self.integrator.is_exact() && realism.is_some_and(|r| !r.is_ideal()) {
            return Err(invalid(
                "integrator",
                "applies to the ideal plant only (the [plant] section integrates with RK4)",
            ));
        }
        let (prediction, command_limits) = compile_prediction(self.prediction, realism)?;
        let min_interval = t
            .min_interval_s
            .map(|v| Check::duration("trigger.min_interval_s", v))
            .transpose()?;
        let max_interval = t
            .max_interval_s
            .map(|v| Check::duration("trigger.max_interval_s", v))
            .transpose()?;
        if let (Some(lo), Some(hi)) = (min_interval, max_interval) {
            if lo > hi {
                return Err(invalid(
                    "trigger.min_interval_s",
                    "must not exceed trigger.max_interval_s",
                ));
            }
        }
        let scan_step = Check::duration("trigger.scan_step_s", t.scan_step_s)?;
        let resolution = Check::duration("trigger.resolution_s", t.resolution_s)?;
        // Either the instant is refined to 1 µs, or it is not refined at all (resolution =
        // scan step: the rule checked at the scan instants only, as a fixed-step loop would).
        if resolution > 1_000 && resolution != scan_step {
            return Err(invalid(
                "trigger.resolution_s",
                format!(
                    "must be at most 1e-6 s, or equal to trigger.scan_step_s (got {} s)",
                    t.resolution_s
                ),
            ));
        }
        if resolution > scan_step {
            return Err(invalid(
                "trigger.resolution_s",
                "must not exceed trigger.scan_step_s",
            ));
        }
        if t.max_updates == 0 {
            return Err(invalid("trigger.max_updates", "must be >= 1"));
        }
        Ok(RunSpec {
            name: self.name.clone(),
            start,
            plan,
            controller: ControllerConfig { command_limits, ..*c },
            trigger: TriggerSettings {
                rule,
                plant_step,
                min_interval,
                max_interval,
                scan_step,
                resolution,
                horizon,
            },
            metric_step,
            max_updates: t.max_updates,
            realism,
            channel: self.channel.map(validate_channel).transpose()?,
            prediction,
            integrator: self.integrator,
        })
    }
}

impl TriggerConfig {
    /// Sets the rule and the parameters it reads, so that [`Scenario::rule`] gives `rule`
    /// back (the other rules' parameters are kept).
    pub fn set_rule(&mut self, rule: Rule) {
        match rule {
            Rule::Continuous => self.rule = RuleName::Continuous,
            Rule::Periodic { period } => {
                self.rule = RuleName::Periodic;
                self.period_s = crate::time::to_seconds(period);
            }
            Rule::Lyapunov { v0 } => {
                self.rule = RuleName::Lyapunov;
                self.v0 = v0;
            }
            Rule::MeasurementError { threshold } => {
                self.rule = RuleName::Error;
                self.threshold = threshold;
            }
            Rule::Decay { sigma, v0 } => {
                self.rule = RuleName::Decay;
                self.sigma = Some(sigma);
                self.v0 = v0;
            }
            Rule::Iss { sigma, gamma, v0 } => {
                self.rule = RuleName::Iss;
                self.sigma = Some(sigma);
                self.gamma = Some(gamma);
                self.v0 = v0;
            }
            Rule::Level { rho, v0 } => {
                self.rule = RuleName::Level;
                self.rho = Some(rho);
                self.v0 = v0;
            }
        }
    }
}

/// The `[prediction]` section compiled: the model, and the command limits the laws saturate
/// to (the P3-DX's velocity limits unless `saturate_command = false`).
fn compile_prediction(
    p: Option<crate::prediction::PredictionConfig>,
    plant: Option<crate::realism::PlantRealism>,
) -> Result<
    (
        crate::prediction::MotionModel,
        Option<crate::kinematics::Velocity>,
    ),
    ScenarioError,
> {
    use crate::prediction::{ModelName, MotionModel};
    let Some(p) = p else {
        return Ok((MotionModel::Unicycle, None));
    };
    match p.model {
        ModelName::Unicycle => {
            if p.limits.is_some() || p.servo_time_constant_s.is_some() || p.saturate_command.is_some() {
                return Err(invalid(
                    "prediction.model",
                    "limits, servo_time_constant_s and saturate_command need model = \"p3dx\"",
                ));
            }
            Ok((MotionModel::Unicycle, None))
        }
        ModelName::P3dx => {
            // Validated like the [plant] section's own values.
            let own = crate::realism::PlantRealism {
                limits: p.limits,
                servo_time_constant_s: p.servo_time_constant_s,
                ..Default::default()
            }
            .validated()
            .map_err(|e| match e {
                ScenarioError::Invalid { key, rule } => ScenarioError::Invalid {
                    key: key.replacen("plant.", "prediction.", 1),
                    rule,
                },
                other => other,
            })?;
            let limits = own.limits.or(plant.and_then(|r| r.limits));
            let tau = own
                .servo_time_constant_s
                .or(plant.and_then(|r| r.servo_time_constant_s));
            if limits.is_none() && tau.is_none() {
                return Err(invalid(
                    "prediction.model",
                    "\"p3dx\" needs limits or servo_time_constant_s, in [prediction] or in [plant]",
                ));
            }
            let saturate = p.saturate_command.unwrap_or(true);
            let command_limits = match (saturate, limits) {
                (true, Some(l)) => Some(crate::kinematics::Velocity::new(l.v_max, l.w_max)),
                (true, None) if p.saturate_command == Some(true) => {
                    return Err(invalid(
                        "prediction.saturate_command",
                        "needs the robot's limits, in [prediction] or in [plant]",
                    ))
                }
                _ => None,
            };
            Ok((
                MotionModel::P3dx(crate::realism::ServoModel {
                    limits,
                    time_constant_s: tau,
                }),
                command_limits,
            ))
        }
    }
}

fn validate_channel(
    c: crate::channel::ChannelConfig,
) -> Result<crate::channel::ChannelConfig, ScenarioError> {
    use crate::channel::Loss;
    let probability = |key: &str, p: f64| -> Result<(), ScenarioError> {
        Check::finite(key, p)?;
        if (0.0..=1.0).contains(&p) {
            Ok(())
        } else {
            Err(invalid(key, format!("must be a probability in [0, 1] (got {p})")))
        }
    };
    for (name, l) in [("uplink", c.uplink), ("downlink", c.downlink)] {
        Check::non_negative(&format!("channel.{name}.delay_s"), l.delay_s)?;
        Check::non_negative(&format!("channel.{name}.jitter_s"), l.jitter_s)?;
        if l.delay_s + l.jitter_s > 10.0 {
            return Err(invalid(
                &format!("channel.{name}.delay_s"),
                "delay plus jitter must be at most 10 s",
            ));
        }
        probability(&format!("channel.{name}.duplicate_p"), l.duplicate_p)?;
        match l.loss {
            Loss::None => {}
            Loss::Independent { p } => probability(&format!("channel.{name}.loss.p"), p)?,
            Loss::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => {
                probability(&format!("channel.{name}.loss.p_good_to_bad"), p_good_to_bad)?;
                probability(&format!("channel.{name}.loss.p_bad_to_good"), p_bad_to_good)?;
                probability(&format!("channel.{name}.loss.loss_good"), loss_good)?;
                probability(&format!("channel.{name}.loss.loss_bad"), loss_bad)?;
            }
        }
    }
    Ok(c)
}

impl crate::realism::PlantRealism {
    /// Validates every value of the `[plant]` section.
    pub fn validated(self) -> Result<Self, ScenarioError> {
        // Every rate is bounded like the reference's speeds, so that no draw or integration
        // can overflow (a disturbance of f64::MAX m/s is not a disturbance).
        let speed = |key: &str, v: f64| Check::at_most(key, Check::non_negative(key, v)?, MAX_SPEED);
        if let Some(l) = self.limits {
            for (key, v) in [
                ("plant.limits.v_max", l.v_max),
                ("plant.limits.w_max", l.w_max),
                ("plant.limits.a_max", l.a_max),
                ("plant.limits.alpha_max", l.alpha_max),
            ] {
                Check::positive(key, v)?;
                speed(key, v)?;
            }
        }
        if let Some(tau) = self.servo_time_constant_s {
            Check::positive("plant.servo_time_constant_s", tau)?;
            Check::duration("plant.servo_time_constant_s", tau)?;
        }
        if let Some(o) = self.odometry {
            let sigma = |key: &str, v: f64| Check::at_most(key, Check::non_negative(key, v)?, MAX_DISTANCE_M);
            sigma("plant.odometry.position_sigma", o.position_sigma)?;
            sigma("plant.odometry.heading_sigma", o.heading_sigma)?;
            if !(-1.0..=1.0).contains(&Check::finite("plant.odometry.scale_error", o.scale_error)?) {
                return Err(invalid(
                    "plant.odometry.scale_error",
                    format!("must be a fraction between -1 and 1 (got {})", o.scale_error),
                ));
            }
            Check::at_most("plant.odometry.heading_drift", o.heading_drift, MAX_SPEED)?;
        }
        if let Some(t) = self.safety_timeout_s {
            Check::duration("plant.safety_timeout_s", t)?;
        }
        if let Some(d) = self.disturbance {
            speed("plant.disturbance.v_max", d.v_max)?;
            speed("plant.disturbance.w_max", d.w_max)?;
            Check::duration("plant.disturbance.period_s", d.period_s)?;
        }
        Ok(self)
    }
}

impl ReferenceConfig {
    fn radius(radius: f64) -> Result<f64, ScenarioError> {
        let r = Check::positive("reference.radius", radius)?;
        if !(1e-3..=MAX_DISTANCE_M).contains(&r) {
            return Err(invalid(
                "reference.radius",
                format!("must be between 1e-3 and 1e6 m (got {r})"),
            ));
        }
        Ok(r)
    }

    /// The plan this reference describes (validated).
    pub fn plan(&self) -> Result<Plan, ScenarioError> {
        Ok(match self {
            ReferenceConfig::Target { at } => Plan::fixed(Check::pose("reference.at", *at)?),
            ReferenceConfig::Line {
                start,
                speed,
                duration_s,
            } => {
                Check::duration("reference.duration_s", *duration_s)?;
                shapes::line(
                    Check::pose("reference.start", *start)?,
                    Check::at_most("reference.speed", *speed, MAX_SPEED)?,
                    *duration_s,
                )
            }
            ReferenceConfig::Circle {
                start,
                radius,
                speed,
                direction,
                duration_s,
            } => {
                Check::duration("reference.duration_s", *duration_s)?;
                let radius = Self::radius(*radius)?;
                let speed = Check::at_most("reference.speed", *speed, MAX_SPEED)?;
                Check::at_most("reference.speed", speed / radius, MAX_SPEED).map_err(|_| {
                    invalid(
                        "reference.speed",
                        "divided by the radius must be a turn rate of at most 1e3 rad/s",
                    )
                })?;
                shapes::circle(
                    Check::pose("reference.start", *start)?,
                    radius,
                    speed,
                    *direction == Direction::CounterClockwise,
                    *duration_s,
                )
            }
            ReferenceConfig::Eight {
                start,
                radius,
                speed,
                laps,
                arcs_per_loop,
            } => {
                if *laps == 0 {
                    return Err(invalid("reference.laps", "must be >= 1"));
                }
                if *arcs_per_loop == 0 || *arcs_per_loop > 10_000 {
                    return Err(invalid(
                        "reference.arcs_per_loop",
                        format!("must be between 1 and 10000 (got {arcs_per_loop})"),
                    ));
                }
                if 2 * u64::from(*laps) * u64::from(*arcs_per_loop) > MAX_SEGMENTS {
                    return Err(invalid(
                        "reference.laps",
                        format!("laps × 2 × arcs_per_loop must be at most {MAX_SEGMENTS} segments"),
                    ));
                }
                let radius = Self::radius(*radius)?;
                let speed = Check::positive("reference.speed", *speed)?;
                Check::at_most("reference.speed", speed, MAX_SPEED)?;
                let arc_s = std::f64::consts::TAU * radius / speed / f64::from(*arcs_per_loop);
                if arc_s < 1e-6 || arc_s * 2.0 * f64::from(*arcs_per_loop) * f64::from(*laps) > MAX_DURATION_S
                {
                    return Err(invalid(
                        "reference.speed",
                        format!("with this radius gives arcs of {arc_s} s: each must last at least 1 µs and the whole eight at most {MAX_DURATION_S:e} s"),
                    ));
                }
                shapes::eight(
                    Check::pose("reference.start", *start)?,
                    radius,
                    speed,
                    *laps,
                    *arcs_per_loop,
                )
            }
            ReferenceConfig::Segments { start, segments } => {
                if segments.len() as u64 > MAX_SEGMENTS {
                    return Err(invalid(
                        "reference.segments",
                        format!("at most {MAX_SEGMENTS} segments"),
                    ));
                }
                let mut total = 0.0;
                let mut out = Vec::with_capacity(segments.len());
                for (i, s) in segments.iter().enumerate() {
                    let duration =
                        Check::duration(&format!("reference.segments[{i}].duration_s"), s.duration_s)?;
                    let v = Check::at_most(&format!("reference.segments[{i}].v"), s.v, MAX_SPEED)?;
                    let w = Check::at_most(&format!("reference.segments[{i}].w"), s.w, MAX_SPEED)?;
                    total += s.duration_s;
                    if total > MAX_DURATION_S {
                        return Err(invalid(
                            &format!("reference.segments[{i}].duration_s"),
                            format!("makes the reference longer than {MAX_DURATION_S:e} s"),
                        ));
                    }
                    out.push(Segment {
                        duration,
                        velocity: crate::kinematics::Velocity::new(v, w),
                    });
                }
                Plan::new(Check::pose("reference.start", *start)?, out)
            }
        })
    }
}

/// Names of the built-in presets.
pub const PRESET_NAMES: [&str; 3] = ["paper-reach", "paper-track", "paper-experiment"];

/// A built-in preset by name.
pub fn preset(name: &str) -> Result<Scenario, ScenarioError> {
    use crate::laws::{ApproachGains, TrackingGains};
    use std::f64::consts::PI;
    let trigger = TriggerConfig {
        rule: RuleName::Lyapunov,
        v0: 0.01,
        period_s: 0.1,
        threshold: 0.25,
        sigma: None,
        gamma: None,
        rho: None,
        min_interval_s: None,
        max_interval_s: None,
        scan_step_s: 0.001,
        resolution_s: 1e-6,
        max_updates: default_max_updates(),
    };
    let paper_approach = ApproachGains {
        lambda: 0.01,
        k_v1: 0.1,
        k_w1: 0.1,
    };
    let paper_tracking = TrackingGains { k_v2: 0.8, k_w2: 0.1 };
    let base = |name: &str, description: &str, horizon_s, start, reference, controller| Scenario {
        name: name.to_string(),
        description: description.to_string(),
        horizon_s,
        plant_step_s: 0.001,
        metric_step_s: 0.001,
        integrator: crate::plant::Integrator::Exact,
        robot: RobotConfig { start },
        reference,
        controller,
        trigger,
        plant: None,
        channel: None,
        prediction: None,
        medium: None,
        fleet: None,
    };
    match name {
        "paper-reach" => Ok(base(
            "paper-reach",
            "Section 5.1: reach the origin from (-10, 0, pi); Fig. 3 and 4",
            80.0,
            Pose::new(-10.0, 0.0, PI),
            ReferenceConfig::Target { at: Pose::new(0.0, 0.0, 0.0) },
            ControllerConfig {
                mode: Mode::Approach,
                approach: paper_approach,
                tracking: paper_tracking,
                switch_distance_m: 1.0,
                arrival_tolerance_m: 0.01,
                command_limits: None,
            },
        )),
        "paper-track" => Ok(base(
            "paper-track",
            "Section 5.2: track a counter-clockwise circle of radius 2 m about the origin from (0, 2, pi) at 0.2 m/s; robot from (0.1, 3, -pi/2); Fig. 5 and 6",
            80.0,
            Pose::new(0.1, 3.0, -PI / 2.0),
            ReferenceConfig::Circle {
                start: Pose::new(0.0, 2.0, PI),
                radius: 2.0,
                speed: 0.2,
                direction: Direction::CounterClockwise,
                duration_s: 80.0,
            },
            ControllerConfig {
                mode: Mode::Track,
                approach: paper_approach,
                tracking: paper_tracking,
                switch_distance_m: 1.0,
                arrival_tolerance_m: 0.01,
                command_limits: None,
            },
        )),
        "paper-experiment" => Ok(base(
            "paper-experiment",
            "Section 6: start 25 m from the path facing its start, approach, switch to tracking at 1 m, then an eight of two 2 m loops at 0.4 m/s (62.8 s); 72 s; Table 3 and Fig. 9-11",
            72.0,
            // Facing the path's start, as a robot leaving LAB1 towards the corridor would.
            Pose::new(-20.0, -15.0, 15.0f64.atan2(20.0)),
            ReferenceConfig::Eight {
                start: Pose::new(0.0, 0.0, 0.0),
                radius: 2.0,
                speed: 0.4,
                laps: 1,
                arcs_per_loop: 4,
            },
            ControllerConfig {
                mode: Mode::Supervised,
                approach: ApproachGains { lambda: 0.01, k_v1: 0.2, k_w1: 0.5 },
                tracking: paper_tracking,
                switch_distance_m: 1.0,
                arrival_tolerance_m: 0.01,
                command_limits: None,
            },
        )),
        other => Err(ScenarioError::UnknownPreset(other.to_string())),
    }
}
