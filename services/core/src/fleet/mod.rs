//! A fleet: N robots, each with its own start, reference, controller and rule, sharing one
//! IEEE 802.11g channel behind one access point.
//!
//! A scenario holds a fleet in its `[fleet]` section (one entry per robot, placed in a cell of
//! its own by an offset of the whole scenario) and the shared channel in `[medium]` (the DCF
//! emulator's [`DcfConfig`]). [`FleetSpec::from_scenario`] validates it into one [`RunSpec`]
//! per robot plus the medium; [`Scenario::replicate`] makes a fleet of N robots from a
//! single-robot scenario, each start perturbed from a seed. [`coordinator`] is the one
//! mechanism that resolves the shared medium in global time order, which the in-process
//! [`simulate_fleet`] and the medium service of `stc run` both drive.

pub mod coordinator;
mod report;
mod simulate;

pub use coordinator::{Coordinator, Step};
pub use report::{
    ChannelTotals, FleetReport, LinkAccounting, RobotLinkStats, COMMAND_BYTES, MEASUREMENT_BYTES,
};
pub use simulate::simulate_fleet;

use crate::kinematics::Pose;
use crate::medium::DcfConfig;
use crate::plan::Plan;
use crate::scenario::{RunSpec, Scenario, ScenarioError};
use crate::time::{from_seconds, Nanos};
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

/// Most robots a fleet may have (`--robots N`). Larger fleets run in process
/// ([`simulate_fleet`]); `stc run` has its own, lower limit (one process per robot).
pub const MAX_FLEET_ROBOTS: u32 = 100_000;

/// One robot of a fleet: where its copy of the scenario is placed, and what differs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetRobot {
    /// The robot's id: 0, 1, … (unique; its station is `id + 1`, the access point is 0).
    pub id: u32,
    /// The offset of the robot's cell: its reference and start are the scenario's, moved by
    /// this much (m).
    #[serde(default)]
    pub offset: Offset,
    /// The robot's start pose in its cell (before the offset); the scenario's when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<Pose>,
    /// When the robot sends its first measurement (s): robots switched on within a short
    /// spread do not all transmit at the same instant.
    #[serde(default)]
    pub first_sample_s: f64,
    /// The robot's own rule, in `--trigger` syntax (`lyapunov:0.01`, `periodic:0.1`, …);
    /// the scenario's when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trigger: Option<String>,
}

/// A planar offset (m).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Offset {
    /// Along x (m).
    pub x: f64,
    /// Along y (m).
    pub y: f64,
}

/// The `[fleet]` section of a scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetConfig {
    /// The robots, one entry each.
    pub robots: Vec<FleetRobot>,
}

/// How [`Scenario::replicate`] spreads a fleet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Replication {
    /// Robots.
    pub robots: u32,
    /// Seed of the perturbations.
    pub seed: u64,
    /// Start positions are moved by up to this much, uniformly over a disc (m).
    pub start_jitter_m: f64,
    /// Start headings are turned by up to ± this much (rad).
    pub heading_jitter_rad: f64,
    /// First measurements are spread uniformly over `[0, this)` (s).
    pub start_spread_s: f64,
}

impl Replication {
    /// `robots` robots with the default perturbations: starts within 0.25 m and ±0.1 rad of
    /// the scenario's, first measurements within 100 ms.
    pub fn new(robots: u32, seed: u64) -> Self {
        Self {
            robots,
            seed,
            start_jitter_m: 0.25,
            heading_jitter_rad: 0.1,
            start_spread_s: 0.1,
        }
    }
}

/// A validated fleet: one compiled scenario per robot and the shared medium.
#[derive(Clone, Debug, PartialEq)]
pub struct FleetSpec {
    /// The scenario's name.
    pub name: String,
    /// Robot `i`'s run, indexed by id.
    pub robots: Vec<RunSpec>,
    /// Robot `i`'s first measurement instant (ns).
    pub first_samples: Vec<Nanos>,
    /// The shared medium.
    pub medium: DcfConfig,
    /// The horizon (ns), the same for every robot.
    pub horizon: Nanos,
}

fn invalid(key: impl Into<String>, rule: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.into(),
        rule: rule.into(),
    }
}

fn unit(rng: &mut impl RngCore) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

impl Scenario {
    /// True if the scenario is a fleet (it has a `[fleet]` or a `[medium]` section).
    pub fn is_fleet(&self) -> bool {
        self.fleet.is_some() || self.medium.is_some()
    }

    /// The scenario as a fleet of `r.robots` robots on the shared medium: robot `i` in cell
    /// `i` of a square grid whose cells are wide enough for the scenario's path and start,
    /// its start moved within `r.start_jitter_m` and turned within `r.heading_jitter_rad`,
    /// its first measurement within `r.start_spread_s`, all drawn from ChaCha20 stream `i` of
    /// `r.seed`. The medium is the scenario's `[medium]`, or the 802.11g defaults. Refused:
    /// 0 robots or more than [`MAX_FLEET_ROBOTS`], a scenario that is a fleet already, and one
    /// over a point-to-point `[channel]`.
    pub fn replicate(&self, r: Replication) -> Result<Scenario, ScenarioError> {
        if r.robots == 0 || r.robots > MAX_FLEET_ROBOTS {
            return Err(invalid(
                "robots",
                format!("must be between 1 and {MAX_FLEET_ROBOTS} (got {})", r.robots),
            ));
        }
        if self.fleet.is_some() {
            return Err(invalid("fleet", "the scenario is a fleet already"));
        }
        if self.channel.is_some() {
            return Err(invalid(
                "channel",
                "a fleet shares one [medium]; [channel] emulates a point-to-point link",
            ));
        }
        for (key, v) in [
            ("start_jitter_m", r.start_jitter_m),
            ("heading_jitter_rad", r.heading_jitter_rad),
            ("start_spread_s", r.start_spread_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(key, format!("must be a finite number ≥ 0 (got {v})")));
            }
        }
        let spec = self.compile()?;
        let cell = cell_size(&spec);
        let columns = (r.robots as f64).sqrt().ceil() as u32;
        let robots = (0..r.robots)
            .map(|id| {
                let mut rng = ChaCha20Rng::seed_from_u64(r.seed);
                rng.set_stream(u64::from(id));
                // A uniform point of the disc: radius √u · R, angle 2πv.
                let (u, v, h, s) = (unit(&mut rng), unit(&mut rng), unit(&mut rng), unit(&mut rng));
                let rho = u.sqrt() * r.start_jitter_m;
                let phi = std::f64::consts::TAU * v;
                let start = Pose::new(
                    spec.start.x + rho * phi.cos(),
                    spec.start.y + rho * phi.sin(),
                    spec.start.theta + (2.0 * h - 1.0) * r.heading_jitter_rad,
                );
                // First samples on whole microseconds: readable, and the same in TOML.
                let first_sample_s = (s * r.start_spread_s * 1e6).floor() * 1e-6;
                FleetRobot {
                    id,
                    offset: Offset {
                        x: f64::from(id % columns) * cell,
                        y: f64::from(id / columns) * cell,
                    },
                    start: Some(start),
                    first_sample_s,
                    trigger: None,
                }
            })
            .collect();
        Ok(Scenario {
            fleet: Some(FleetConfig { robots }),
            medium: Some(self.medium.clone().unwrap_or_default()),
            ..self.clone()
        })
    }
}

/// The side of a square cell that holds the scenario's reference path and start with a
/// margin: twice their extent, at least 10 m.
fn cell_size(spec: &RunSpec) -> f64 {
    let (mut lo, mut hi) = ((spec.start.x, spec.start.y), (spec.start.x, spec.start.y));
    let mut add = |p: Pose| {
        lo = (lo.0.min(p.x), lo.1.min(p.y));
        hi = (hi.0.max(p.x), hi.1.max(p.y));
    };
    let duration = spec.plan.duration();
    let steps = 256;
    for i in 0..=steps {
        add(spec.plan.state_at(duration / steps * i).pose);
    }
    add(spec.plan.end());
    let extent = (hi.0 - lo.0).max(hi.1 - lo.1);
    (2.0 * extent).max(10.0).ceil()
}

impl FleetSpec {
    /// Validates a fleet scenario: every robot's copy compiles (its offset, start and rule
    /// applied), ids are 0, 1, … in order and unique, first samples are in `[0, horizon)`,
    /// the medium is valid. A scenario with `[medium]` but no `[fleet]` is one robot on the
    /// shared medium.
    pub fn from_scenario(s: &Scenario) -> Result<Self, ScenarioError> {
        if s.channel.is_some() {
            return Err(invalid(
                "channel",
                "a fleet shares one [medium]; [channel] emulates a point-to-point link",
            ));
        }
        if s.prediction
            .is_some_and(|p| p.model != crate::prediction::ModelName::Unicycle)
        {
            // The centre learns neither when a command arrives over the medium nor whether
            // it does, and the P3-DX model needs both to follow the robot's servo.
            return Err(invalid(
                "prediction.model",
                "a robot on the shared [medium] is predicted with the unicycle model only",
            ));
        }
        let medium = s.medium.clone().unwrap_or_default();
        medium
            .validate()
            .map_err(|e| invalid(format!("medium.{}", e.key), e.message))?;
        let single = [FleetRobot {
            id: 0,
            offset: Offset::default(),
            start: None,
            first_sample_s: 0.0,
            trigger: None,
        }];
        let entries = s.fleet.as_ref().map_or(&single[..], |f| &f.robots[..]);
        if entries.is_empty() || entries.len() as u64 > u64::from(MAX_FLEET_ROBOTS) {
            return Err(invalid(
                "fleet.robots",
                format!("must hold 1 to {MAX_FLEET_ROBOTS} robots (got {})", entries.len()),
            ));
        }
        let base = Scenario {
            fleet: None,
            medium: None,
            ..s.clone()
        };
        let mut robots = Vec::with_capacity(entries.len());
        let mut first_samples = Vec::with_capacity(entries.len());
        for (i, e) in entries.iter().enumerate() {
            let key = |k: &str| format!("fleet.robots[{i}].{k}");
            if entries[..i].iter().any(|o| o.id == e.id) {
                return Err(invalid(key("id"), format!("duplicate robot id {}", e.id)));
            }
            if e.id as usize != i {
                return Err(invalid(
                    key("id"),
                    format!("robots are numbered 0, 1, … in order: expected {i}, got {}", e.id),
                ));
            }
            for (k, v) in [("offset.x", e.offset.x), ("offset.y", e.offset.y)] {
                if !(v.is_finite() && v.abs() <= crate::scenario::MAX_DISTANCE_M) {
                    return Err(invalid(
                        key(k),
                        format!(
                            "must be finite and within ±{} m (got {v})",
                            crate::scenario::MAX_DISTANCE_M
                        ),
                    ));
                }
            }
            let mut robot = base.clone();
            if let Some(start) = e.start {
                robot.robot.start = start;
            }
            if let Some(t) = &e.trigger {
                robot = robot
                    .with_trigger(t)
                    .map_err(|err| invalid(key("trigger"), err.to_string()))?;
            }
            let mut spec = robot.compile().map_err(|err| match err {
                ScenarioError::Invalid { key: k, rule } => invalid(key(&k), rule),
                other => other,
            })?;
            let (dx, dy) = (e.offset.x, e.offset.y);
            spec.start = Pose::new(spec.start.x + dx, spec.start.y + dy, spec.start.theta);
            let plan_start = spec.plan.start();
            spec.plan = Plan::new(
                Pose::new(plan_start.x + dx, plan_start.y + dy, plan_start.theta),
                spec.plan.segments().to_vec(),
            );
            let first = from_seconds(e.first_sample_s)
                .filter(|t| *t >= 0 && *t < spec.trigger.horizon && e.first_sample_s.is_finite())
                .ok_or_else(|| {
                    invalid(
                        key("first_sample_s"),
                        format!("must be in [0, horizon) (got {})", e.first_sample_s),
                    )
                })?;
            robots.push(spec);
            first_samples.push(first);
        }
        let horizon = robots[0].trigger.horizon;
        Ok(Self {
            name: s.name.clone(),
            robots,
            first_samples,
            medium,
            horizon,
        })
    }

    /// Robots in the fleet.
    pub fn len(&self) -> u32 {
        self.robots.len() as u32
    }

    /// True for a fleet without robots (never, once validated).
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }

    /// Robot `i` alone on the same medium: the baseline of the capacity experiment.
    pub fn alone(&self, i: usize) -> FleetSpec {
        FleetSpec {
            name: self.name.clone(),
            robots: vec![self.robots[i].clone()],
            first_samples: vec![self.first_samples[i]],
            medium: self.medium.clone(),
            horizon: self.horizon,
        }
    }
}
