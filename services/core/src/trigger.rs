//! Triggering rules and the self-triggered prediction of the next update instant.
//!
//! At an update `t_k` the scheduler knows the measured pose, the held input `u_k` and the
//! plan, so it can predict the motion of robot and reference exactly (arcs, Remark 3) and find
//! the first instant the rule fires: a scan at `scan_step`, then bisection to `resolution`.
//!
//! Why this file is long: every rule's condition, its self-triggered prediction and the guards
//! stay together so that the simulator, the scheduler and the experiments share one definition.

use crate::kinematics::{arc_with_heading, distance, wrap_angle, ArcPoint, ArcWalk, Pose, Velocity};
use crate::laws::{
    approach_control, approach_error_rate, approach_lyapunov, approach_lyapunov_rate, bearing, error_coords,
    tracking_error_rate, ErrorCoords, ReferencePoint,
};
use crate::plan::Plan;
use crate::realism::ServoModel;
use crate::supervisor::{
    approach_error_at_point, control_law, lyapunov_and_rate_at, lyapunov_and_rate_at_point, tracking_look,
    ControllerConfig, Mode, Phase, PhaseContext, ReferenceWalk,
};
use crate::time::{to_seconds, Nanos};
use serde::{Deserialize, Serialize};

/// A triggering rule with its parameters.
///
/// The rules of the Lyapunov family (rule (9) and the three built on it) evaluate `V` and
/// the held command's rate `V̇(ξ(t), u_k)` at the predicted state; `W(ξ) = −V̇(ξ, K(ξ))` is
/// the decay the law would give at that state (eqs. 24 and 30; with saturated commands, the
/// saturated law's).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Rule {
    /// An update at every plant step.
    Continuous,
    /// Periodic updates every `period` ns.
    Periodic {
        /// The sampling period (ns).
        period: Nanos,
    },
    /// The paper's Lyapunov rule (9): update when `V̇ ≥ 0 ∧ V ≥ V0`.
    Lyapunov {
        /// The practical-stability level `V0`.
        v0: f64,
    },
    /// The measurement-error rule (12): update when `‖g‖ > e_V0`.
    MeasurementError {
        /// The threshold `e_V0`.
        threshold: f64,
    },
    /// A decay-rate margin on rule (9), in the style of Tabuada's relative threshold
    /// (P. Tabuada, "Event-triggered real-time scheduling of stabilizing control tasks",
    /// IEEE TAC 52(9), 2007, where `|e| ≤ σ|x|` keeps `V̇ ≤ −(1 − σ)·α(|x|)`): update when
    /// `V̇ ≥ −σ·W ∧ V ≥ V0`, so that between updates the held command decays V at least at
    /// the share σ of what the law would. In general (also where the saturated law cannot
    /// decay V, `W ≤ 0`): when `V̇ − V̇_K ≥ (1 − σ)·|W|`. `σ = 0` is rule (9).
    Decay {
        /// The kept share σ of the law's decay, in `[0, 1)`.
        sigma: f64,
        /// The practical-stability level `V0`.
        v0: f64,
    },
    /// An input-to-state-stable margin in the style of Mazo, Anta and Tabuada's ISS
    /// self-triggered implementation (M. Mazo Jr., A. Anta, P. Tabuada, "An ISS
    /// self-triggered implementation of linear controllers", Automatica 46(8), 2010), whose
    /// guarantee under a disturbance `w` is `V̇ ≤ −σ·W + γ(|w|)`: update when
    /// `|V̇ − V̇_K| ≥ (1 − σ)·|W| + γ ∧ V ≥ V0`. `V̇ − V̇_K = ∇V·g` is rule (12)'s error `g`
    /// weighed by the Lyapunov gradient, so the band is two-sided like (12): it also fires
    /// when the held command decays V much faster than the law now would — a fast command
    /// held into a state where the law wants to slow down, which a robot with acceleration
    /// limits then overshoots. The absolute margin `γ` (V per second) is the part of `V̇` a
    /// bounded disturbance accounts for, which no update removes.
    Iss {
        /// The kept share σ of the law's decay, in `[0, 1)`.
        sigma: f64,
        /// The ISS margin γ (1/s in units of V).
        gamma: f64,
        /// The practical-stability level `V0`.
        v0: f64,
    },
    /// Rule (9) with a level that tightens with `V(t_k)`: update when
    /// `V ≥ V0 ∧ (V̇ ≥ 0 ∨ V ≥ ρ·V(t_k))`: besides rule (9), whenever the predicted V climbs
    /// above ρ times its value at the update — the bound `V(t) ≤ ρ·V(t_k)` of a Lyapunov
    /// sampling rule with overshoot (cf. A. Anta, P. Tabuada, "To sample or not to sample:
    /// self-triggered control for nonlinear systems", IEEE TAC 55(9), 2010). It matters on a
    /// model with lag, where V can rise while the held command's rate is still negative.
    Level {
        /// The allowed overshoot ρ ≥ 1.
        rho: f64,
        /// The practical-stability level `V0`.
        v0: f64,
    },
}

impl Rule {
    /// True for the rules that predict their next instant from the model.
    pub fn is_self_triggered(&self) -> bool {
        !matches!(self, Rule::Continuous | Rule::Periodic { .. })
    }

    /// The family of the rule: `lyapunov` for rule (9) and the rules built on V,
    /// `error` for rule (12), `periodic` for periodic and continuous updating.
    pub fn family(&self) -> &'static str {
        match self {
            Rule::Continuous | Rule::Periodic { .. } => "periodic",
            Rule::MeasurementError { .. } => "error",
            Rule::Lyapunov { .. } | Rule::Decay { .. } | Rule::Iss { .. } | Rule::Level { .. } => "lyapunov",
        }
    }

    /// The practical-stability level `V0` of a Lyapunov-family rule.
    pub fn v0(&self) -> Option<f64> {
        match *self {
            Rule::Lyapunov { v0 }
            | Rule::Decay { v0, .. }
            | Rule::Iss { v0, .. }
            | Rule::Level { v0, .. } => Some(v0),
            _ => None,
        }
    }

    /// A short label, e.g. `lyapunov(V0=0.01)` or `periodic(0.1 s)`.
    pub fn label(&self) -> String {
        match self {
            Rule::Continuous => "continuous".to_string(),
            Rule::Periodic { period } => format!("periodic({} s)", to_seconds(*period)),
            Rule::Lyapunov { v0 } => format!("lyapunov(V0={v0})"),
            Rule::MeasurementError { threshold } => format!("error(e_V0={threshold})"),
            Rule::Decay { sigma, v0 } => format!("decay(sigma={sigma}, V0={v0})"),
            Rule::Iss { sigma, gamma, v0 } => format!("iss(sigma={sigma}, gamma={gamma}, V0={v0})"),
            Rule::Level { rho, v0 } => format!("level(rho={rho}, V0={v0})"),
        }
    }

    /// The `--trigger` argument of the rule, e.g. `lyapunov:0.01` or `iss:0.8:0.01:0.01`.
    pub fn argument(&self) -> String {
        match *self {
            Rule::Continuous => "continuous".to_string(),
            Rule::Periodic { period } => format!("periodic:{}", to_seconds(period)),
            Rule::Lyapunov { v0 } => format!("lyapunov:{v0}"),
            Rule::MeasurementError { threshold } => format!("error:{threshold}"),
            Rule::Decay { sigma, v0 } => format!("decay:{sigma}:{v0}"),
            Rule::Iss { sigma, gamma, v0 } => format!("iss:{sigma}:{gamma}:{v0}"),
            Rule::Level { rho, v0 } => format!("level:{rho}:{v0}"),
        }
    }
}

/// Everything the scheduler needs to predict: the rule and its guards.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriggerSettings {
    /// The rule.
    pub rule: Rule,
    /// The plant step: the period of [`Rule::Continuous`] (ns).
    pub plant_step: Nanos,
    /// Minimum inter-update time (Zeno guard), if any (ns).
    pub min_interval: Option<Nanos>,
    /// Maximum inter-update time (heartbeat), if any (ns).
    pub max_interval: Option<Nanos>,
    /// Scan step of the prediction (ns).
    pub scan_step: Nanos,
    /// Resolution of the bisection (ns).
    pub resolution: Nanos,
    /// End of the run (ns): no update is predicted at or after it.
    pub horizon: Nanos,
}

/// Why an update happens at the predicted instant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TriggerReason {
    /// The period elapsed (periodic and continuous rules).
    Period,
    /// The rule's condition holds.
    Rule,
    /// The predicted motion enters the arrival tolerance (or the supervisor's switch distance).
    Arrival,
    /// The rule would fire sooner than the minimum inter-update time.
    ZenoGuard,
    /// The maximum inter-update time elapsed first.
    Heartbeat,
    /// Nothing fires before the end of the run.
    Horizon,
}

impl TriggerReason {
    /// All reasons, in wire-code order.
    pub const ALL: [TriggerReason; 6] = [
        TriggerReason::Period,
        TriggerReason::Rule,
        TriggerReason::Arrival,
        TriggerReason::ZenoGuard,
        TriggerReason::Heartbeat,
        TriggerReason::Horizon,
    ];

    /// A small integer for wire formats.
    pub fn code(self) -> u8 {
        Self::ALL.iter().position(|r| *r == self).unwrap_or(0) as u8
    }

    /// The reason of a wire code, if valid.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }
}

/// A predicted next update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// The next update instant (ns), or the horizon.
    pub next: Nanos,
    /// Why.
    pub reason: TriggerReason,
}

/// A robot motion predicted from one update: the robot's pose at any instant after it.
///
/// The rules evaluate V and its held-input rate `V̇(ξ(t), u_k)` (the paper's eq. 23 and its
/// tracking counterpart) at the predicted poses: on the ideal unicycle the robot moves with
/// `u_k` itself; on the P3-DX model its velocity follows `u_k` through the servo, and the
/// rate is still the held command's — how well `u_k` still steers from where the robot is
/// predicted to be. The servo's transient after an update, which no new command could
/// shorten, then does not re-trigger the rules.
pub trait Trajectory {
    /// The scan restarts (at a plan boundary): the next [`scan`](Self::scan) may start a new
    /// walk.
    fn restart(&mut self);
    /// The pose at scan instant `t`, the scan going forward by `step` within a piece.
    fn scan(&mut self, t: Nanos, step: Nanos) -> ArcPoint;
    /// The pose at any instant after the update (piece ends, bisection).
    fn at(&mut self, t: Nanos) -> ArcPoint;
    /// True when the robot does not move at all (at rest, told to stay at rest).
    fn still(&self) -> bool;
    /// The distance the robot needs to slow from the held command's speed to `v_end`
    /// (m): 0 for a robot that changes speed at once.
    fn braking_distance(&self, v_end: f64) -> f64 {
        let _ = v_end;
        0.0
    }
    /// The robot's velocity when it is the same along the whole motion (an exact arc), on
    /// which the scan may skip ahead (see [`QuietSkip`]); `None` otherwise.
    fn constant_velocity(&self) -> Option<Velocity> {
        None
    }
}

/// The paper's model: the robot holds `u` on an exact arc (Remark 3).
pub struct ArcTrajectory {
    t_k: Nanos,
    start: Pose,
    sin0: f64,
    cos0: f64,
    u: Velocity,
    walk: Option<ArcWalk>,
}

impl ArcTrajectory {
    /// The arc from `start` at `t_k` under `u`.
    pub fn new(t_k: Nanos, start: Pose, u: Velocity) -> Self {
        let (sin0, cos0) = start.theta.sin_cos();
        Self {
            t_k,
            start,
            sin0,
            cos0,
            u,
            walk: None,
        }
    }
}

impl Trajectory for ArcTrajectory {
    fn restart(&mut self) {
        self.walk = None;
    }

    #[inline]
    fn scan(&mut self, t: Nanos, step: Nanos) -> ArcPoint {
        // The scan's instants are walked along the arc (no sin_cos per look).
        let tau = to_seconds(t - self.t_k);
        match self.walk.as_mut() {
            Some(w) => {
                w.advance_to(tau);
                w.point()
            }
            None => self
                .walk
                .insert(ArcWalk::new(
                    self.start,
                    self.sin0,
                    self.cos0,
                    self.u,
                    tau,
                    to_seconds(step),
                ))
                .point(),
        }
    }

    #[inline]
    fn at(&mut self, t: Nanos) -> ArcPoint {
        ArcPoint::of(arc_with_heading(
            self.start,
            self.sin0,
            self.cos0,
            self.u,
            to_seconds(t - self.t_k),
        ))
    }

    fn still(&self) -> bool {
        self.u == Velocity::ZERO
    }

    fn constant_velocity(&self) -> Option<Velocity> {
        Some(self.u)
    }
}

/// The P3-DX model ([`ServoModel`]): from the pose and the servo's velocity at `t_k`, the
/// velocity follows the command through the servo and the limits, the pose follows the
/// velocity; integrated with RK4 on the knots `t_k + j·h`, and from the knot before any
/// other instant with one shorter step. The same instant always gives the same pose,
/// whatever was asked before.
pub struct ServoTrajectory {
    model: ServoModel,
    t_k: Nanos,
    h: Nanos,
    target: Velocity,
    start: [f64; 5],
    /// The last two knots reached: `(j, state)`.
    prev: (i64, [f64; 5]),
    cur: (i64, [f64; 5]),
}

impl ServoTrajectory {
    /// The motion from `start` moving at `velocity` at `t_k`, commanded `u`, on knots `h` ns
    /// apart.
    pub fn new(
        model: ServoModel,
        t_k: Nanos,
        start: Pose,
        velocity: Velocity,
        u: Velocity,
        h: Nanos,
    ) -> Self {
        let s = [start.x, start.y, start.theta, velocity.v, velocity.w];
        Self {
            model,
            t_k,
            h: h.max(1),
            target: model.command_target(u),
            start: s,
            prev: (0, s),
            cur: (0, s),
        }
    }

    fn knot(&mut self, j: i64) -> [f64; 5] {
        if j == self.cur.0 {
            return self.cur.1;
        }
        if j == self.prev.0 {
            return self.prev.1;
        }
        if j < self.prev.0 {
            self.prev = (0, self.start);
            self.cur = (0, self.start);
        }
        let h = to_seconds(self.h);
        while self.cur.0 < j {
            self.prev = self.cur;
            self.cur = (self.cur.0 + 1, self.model.step(self.cur.1, self.target, h));
        }
        self.cur.1
    }

    /// The state `(x, y, θ, v, w)` at `t ≥ t_k` (θ not wrapped).
    pub fn state_at(&mut self, t: Nanos) -> [f64; 5] {
        let dt = (t - self.t_k).max(0);
        let j = dt / self.h;
        let r = dt - j * self.h;
        let s = self.knot(j);
        if r == 0 {
            s
        } else {
            self.model.step(s, self.target, to_seconds(r))
        }
    }
}

impl Trajectory for ServoTrajectory {
    fn restart(&mut self) {}

    #[inline]
    fn scan(&mut self, t: Nanos, _step: Nanos) -> ArcPoint {
        self.at(t)
    }

    #[inline]
    fn at(&mut self, t: Nanos) -> ArcPoint {
        let s = self.state_at(t);
        ArcPoint::of(Pose::new(s[0], s[1], wrap_angle(s[2])))
    }

    fn still(&self) -> bool {
        self.start[3] == 0.0 && self.start[4] == 0.0 && self.target == Velocity::ZERO
    }

    /// `(v_k² − v_end²)/(2 a_max)` with the acceleration limit, 0 without one.
    fn braking_distance(&self, v_end: f64) -> f64 {
        match self.model.limits {
            Some(l) => {
                let v = self.target.v.abs();
                if v > v_end {
                    (v * v - v_end * v_end) / (2.0 * l.a_max)
                } else {
                    0.0
                }
            }
            None => 0.0,
        }
    }
}

/// What a rule's condition knows besides the point and the reference there: the controller,
/// the phase, the command held and V at the update.
// Public for tests/crates/core/trigger_scans.rs.
#[doc(hidden)]
pub struct Context<'a> {
    pub cfg: &'a ControllerConfig,
    pub ctx: PhaseContext,
    pub u: Velocity,
    /// V at the update (for the rules whose level depends on it).
    pub v_k: f64,
}

/// The condition of a self-triggered rule at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Condition {
    /// Rule (9): `V̇ ≥ 0 ∧ V ≥ V0`.
    Lyapunov {
        /// `V0`.
        v0: f64,
    },
    /// Rule (12): `‖g‖ > e_V0`.
    Error {
        /// `e_V0`.
        threshold: f64,
    },
    /// [`Rule::Decay`].
    Decay {
        /// σ.
        sigma: f64,
        /// `V0`.
        v0: f64,
    },
    /// [`Rule::Iss`].
    Iss {
        /// σ.
        sigma: f64,
        /// γ.
        gamma: f64,
        /// `V0`.
        v0: f64,
    },
    /// [`Rule::Level`].
    Level {
        /// ρ.
        rho: f64,
        /// `V0`.
        v0: f64,
    },
}

impl Condition {
    /// The condition of a self-triggered rule (`None` for the periodic ones).
    pub fn of(rule: Rule) -> Option<Self> {
        match rule {
            Rule::Continuous | Rule::Periodic { .. } => None,
            Rule::Lyapunov { v0 } => Some(Condition::Lyapunov { v0 }),
            Rule::MeasurementError { threshold } => Some(Condition::Error { threshold }),
            Rule::Decay { sigma, v0 } => Some(Condition::Decay { sigma, v0 }),
            Rule::Iss { sigma, gamma, v0 } => Some(Condition::Iss { sigma, gamma, v0 }),
            Rule::Level { rho, v0 } => Some(Condition::Level { rho, v0 }),
        }
    }

    /// True for the conditions that need V at the update.
    fn needs_v_k(&self) -> bool {
        matches!(self, Condition::Level { .. })
    }

    /// The condition evaluated the plain way, for a robot at `robot` holding `u` at run time
    /// `t`, V having been `v_k` at the update: V and V̇ computed with α, the law's command
    /// recomputed. The predictions decide exactly as this does (the tests check it); it is
    /// the reference of the brute-force scans.
    #[allow(clippy::too_many_arguments)]
    pub fn holds_plain(
        &self,
        cfg: &ControllerConfig,
        plan: &Plan,
        ctx: PhaseContext,
        v_k: f64,
        t: Nanos,
        robot: Pose,
        u: Velocity,
    ) -> bool {
        let reference = ctx.reference(plan, t);
        let (v, rate) = lyapunov_and_rate_at(cfg, ctx.phase, robot, &reference, u);
        let law_rate = || {
            let k = control_law(cfg, ctx.phase, robot, &reference);
            lyapunov_and_rate_at(cfg, ctx.phase, robot, &reference, k).1
        };
        let settled = || stopped_reference_reached(ctx.phase, &reference, robot, self.v0());
        match *self {
            Condition::Lyapunov { v0 } => rate >= 0.0 && v >= v0,
            Condition::Error { threshold } => {
                let k = control_law(cfg, ctx.phase, robot, &reference);
                measurement_error_norm(cfg, ctx.phase, robot, &reference, u, k) > threshold
            }
            Condition::Decay { sigma, v0 } => {
                v >= v0 && !settled() && rate - law_rate() >= decay_margin(sigma, 0.0, law_rate())
            }
            Condition::Iss { sigma, gamma, v0 } => {
                v >= v0 && !settled() && (rate - law_rate()).abs() >= decay_margin(sigma, gamma, law_rate())
            }
            Condition::Level { rho, v0 } => v >= v0 && !settled() && (rate >= 0.0 || v >= rho * v_k),
        }
    }

    /// The level V must reach for the condition to hold (the Lyapunov family), if any.
    fn level(&self) -> Option<f64> {
        match *self {
            Condition::Error { .. } => None,
            _ => Some(self.v0()),
        }
    }

    fn v0(&self) -> f64 {
        match *self {
            Condition::Lyapunov { v0 }
            | Condition::Decay { v0, .. }
            | Condition::Iss { v0, .. }
            | Condition::Level { v0, .. } => v0,
            Condition::Error { .. } => 0.0,
        }
    }

    /// The condition at a point of the predicted motion, the reference being `reference`
    /// there (walked along the plan in a scan, exact elsewhere).
    // Public for tests/crates/core/trigger_scans.rs.
    #[doc(hidden)]
    #[inline]
    pub fn holds(&self, m: &Context, robot: ArcPoint, reference: &ReferencePoint) -> bool {
        let u = m.u;
        let state = &reference.state;
        let v_and_rate = || lyapunov_and_rate_at_point(m.cfg, m.ctx.phase, robot, reference, u);
        let law_rate = || {
            let k = control_law(m.cfg, m.ctx.phase, robot.pose, state);
            lyapunov_and_rate_at_point(m.cfg, m.ctx.phase, robot, reference, k).1
        };
        let settled = || stopped_reference_reached(m.ctx.phase, state, robot.pose, self.v0());
        match *self {
            Condition::Lyapunov { v0 } => match m.ctx.phase {
                Phase::Approaching => approach_lyapunov_rule(m.cfg, robot, state, u, v0),
                Phase::Tracking => {
                    // V first: its rate (θ̇_md) is only needed where V has reached V0.
                    let look = tracking_look(m.cfg, robot, reference);
                    look.lyapunov() >= v0 && look.rate(&m.cfg.tracking, state, u) >= 0.0
                }
            },
            Condition::Error { threshold } => match m.ctx.phase {
                // The bounded evaluation assumes the paper's unsaturated approach law.
                Phase::Approaching if m.cfg.command_limits.is_none() => {
                    approach_error_rule(m.cfg, robot, state, u, threshold)
                }
                _ => {
                    let k = control_law(m.cfg, m.ctx.phase, robot.pose, state);
                    measurement_error_norm(m.cfg, m.ctx.phase, robot.pose, state, u, k) > threshold
                }
            },
            Condition::Decay { sigma, v0 } => {
                let (v, rate) = v_and_rate();
                if v < v0 || settled() {
                    return false;
                }
                let law = law_rate();
                rate - law >= decay_margin(sigma, 0.0, law)
            }
            Condition::Iss { sigma, gamma, v0 } => {
                let (v, rate) = v_and_rate();
                if v < v0 || settled() {
                    return false;
                }
                let law = law_rate();
                (rate - law).abs() >= decay_margin(sigma, gamma, law)
            }
            Condition::Level { rho, v0 } => {
                let (v, rate) = v_and_rate();
                v >= v0 && !settled() && (rate >= 0.0 || v >= rho * m.v_k)
            }
        }
    }
}

/// The margin by which the held command's rate may differ from the law's before the decay
/// rules fire: `(1 − σ)·|V̇_K| + γ`. For `V̇_K = −W < 0` and `γ = 0`, `V̇ − V̇_K ≥ (1 − σ) W` is
/// `V̇ ≥ −σ W`.
#[inline]
fn decay_margin(sigma: f64, gamma: f64, law_rate: f64) -> f64 {
    (1.0 - sigma) * law_rate.abs() + gamma
}

/// True when tracking a reference at rest (the end of a path) from within `√(2 V0)` of it:
/// there the position part of V, `½d²`, is below V0, and the heading part is that of the
/// bearing of a point a few centimetres away — undefined at `d = 0` (Remark 1) and
/// flipping by π as the robot creeps across the point. The decay rules take that disc as
/// reached, as the approach law takes its arrival tolerance.
#[inline]
fn stopped_reference_reached(
    phase: Phase,
    reference: &crate::laws::ReferenceState,
    robot: Pose,
    v0: f64,
) -> bool {
    if phase != Phase::Tracking || reference.velocity != Velocity::ZERO {
        return false;
    }
    let (dx, dy) = (reference.pose.x - robot.x, reference.pose.y - robot.y);
    0.5 * (dx * dx + dy * dy) < v0
}

/// The Lyapunov rule (9), `V̇ ≥ 0 ∧ V ≥ V0`, for the approach law at a point of the held-input
/// arc — the same decision as evaluating V and V̇ exactly, but without α's `atan2` wherever
/// bounds on α already decide it (most of a scan).
///
/// `sin α` and `cos α` are known without α (the bearing in the robot's frame), and
/// `|s| ≤ asin|s| ≤ (π/2)|s|` bounds `|α|` (`asin|s|` when `cos α ≥ 0`, else `π − asin|s|`);
/// the sign of α is that of `sin α`. So `V̇ = p + α q` and `V = ½λd² + ½α²` lie in known
/// intervals. Only when an interval straddles its threshold (by more than a rounding slack
/// far above the rounding of the exact evaluation) is α computed.
// Public for tests/crates/core/trigger.rs.
#[doc(hidden)]
#[inline]
pub fn approach_lyapunov_rule(
    cfg: &ControllerConfig,
    robot: ArcPoint,
    reference: &crate::laws::ReferenceState,
    u: Velocity,
    v0: f64,
) -> bool {
    let g = &cfg.approach;
    if let Some(AlphaBracket {
        d,
        s,
        c,
        abs_lo,
        abs_hi,
    }) = AlphaBracket::at(cfg, robot, reference)
    {
        let p = -g.lambda * d * u.v * c;
        // α q = |α| k, with k = sign(α) q.
        let k = (-u.w + u.v * (s / d)) * s.signum();
        let (t_lo, t_hi) = if k >= 0.0 {
            (abs_lo * k, abs_hi * k)
        } else {
            (abs_hi * k, abs_lo * k)
        };
        let slack = 1e-9 * (p.abs() + std::f64::consts::PI * k.abs());
        if p + t_hi < -slack {
            return false;
        }
        if p + t_lo > slack {
            let base = 0.5 * g.lambda * d * d;
            let (v_lo, v_hi) = (base + 0.5 * abs_lo * abs_lo, base + 0.5 * abs_hi * abs_hi);
            let v_slack = 1e-9 * v_hi;
            if v_lo > v0 + v_slack {
                return true;
            }
            if v_hi < v0 - v_slack {
                return false;
            }
        }
    }
    let e = approach_error_at_point(cfg, robot, reference);
    approach_lyapunov_rate(g, e, u) >= 0.0 && approach_lyapunov(g, e) >= v0
}

/// What the approach rules know of α at a point without computing it: `d`, `s = sin α`,
/// `c = cos α`, and bounds on `|α|` — `|s| ≤ asin|s| ≤ (π/2)|s|`, and `|α|` is `asin|s|`
/// when `cos α ≥ 0`, else `π − asin|s|`; α has the sign of `sin α`.
struct AlphaBracket {
    d: f64,
    s: f64,
    c: f64,
    abs_lo: f64,
    abs_hi: f64,
}

impl AlphaBracket {
    /// `None` where α is 0 by definition (inside the arrival tolerance) or `sin α = 0`: the
    /// exact evaluation is as cheap there.
    #[inline]
    fn at(cfg: &ControllerConfig, robot: ArcPoint, reference: &crate::laws::ReferenceState) -> Option<Self> {
        use std::f64::consts::{FRAC_PI_2, PI};
        let (d, along, across) = bearing(robot.pose, robot.sin_theta, robot.cos_theta, reference.pose);
        if d <= cfg.arrival_tolerance_m || across == 0.0 {
            return None;
        }
        let (s, c) = (across / d, along / d);
        let a = s.abs();
        let (abs_lo, abs_hi) = if c >= 0.0 {
            (a, FRAC_PI_2 * a)
        } else {
            (PI - FRAC_PI_2 * a, PI - a)
        };
        Some(Self {
            d,
            s,
            c,
            abs_lo,
            abs_hi,
        })
    }
}

/// The error rule (12), `‖g‖ > e_V0`, for the approach law at a point of the held-input arc:
/// the same decision as [`measurement_error_norm`], without α's `atan2` wherever bounds on α
/// decide it (see [`approach_lyapunov_rule`]). With `Δv = v_k − K_v1 d cos α`,
/// `g = (−Δv cos α, K_w1 α + r)` and `r = −w_k + K_v1 cos α sin α + Δv sin α / d`: α enters
/// only through `K_w1 α`.
// Public for tests/crates/core/trigger.rs.
#[doc(hidden)]
#[inline]
pub fn approach_error_rule(
    cfg: &ControllerConfig,
    robot: ArcPoint,
    reference: &crate::laws::ReferenceState,
    u: Velocity,
    threshold: f64,
) -> bool {
    let g = &cfg.approach;
    if let Some(AlphaBracket {
        d,
        s,
        c,
        abs_lo,
        abs_hi,
    }) = AlphaBracket::at(cfg, robot, reference)
    {
        let dv = u.v - g.k_v1 * c * d;
        let g1 = -dv * c;
        let r = -u.w + g.k_v1 * c * s + dv * (s / d);
        // K_w1 α over α's interval (α has the sign of sin α).
        let (k_lo, k_hi) = if s > 0.0 {
            (g.k_w1 * abs_lo, g.k_w1 * abs_hi)
        } else {
            (-g.k_w1 * abs_hi, -g.k_w1 * abs_lo)
        };
        let (lo, hi) = (r + k_lo.min(k_hi), r + k_lo.max(k_hi));
        let g2_min = if lo <= 0.0 && hi >= 0.0 {
            0.0
        } else {
            lo.abs().min(hi.abs())
        };
        let g2_max = lo.abs().max(hi.abs());
        let (n_lo, n_hi) = (g1 * g1 + g2_min * g2_min, g1 * g1 + g2_max * g2_max);
        let t2 = threshold * threshold;
        let slack = 1e-9 * (n_hi + t2);
        if n_lo > t2 + slack {
            return true;
        }
        if n_hi < t2 - slack {
            return false;
        }
    }
    let e = approach_error_at_point(cfg, robot, reference);
    let k = approach_control(g, e, cfg.arrival_tolerance_m);
    approach_error_norm(e, u, k) > threshold
}

/// `‖g‖ = ‖f(ξ, u_k) − f(ξ, K(ξ))‖` in the polar error state of the phase (eq. 10).
#[inline]
pub fn measurement_error_norm(
    cfg: &ControllerConfig,
    phase: Phase,
    robot: Pose,
    reference: &crate::laws::ReferenceState,
    held: Velocity,
    law: Velocity,
) -> f64 {
    match phase {
        Phase::Approaching => approach_error_norm(
            error_coords(robot, reference.pose, cfg.arrival_tolerance_m),
            held,
            law,
        ),
        Phase::Tracking => {
            let e = error_coords(robot, reference.pose, 0.0);
            let a = tracking_error_rate(e, held, reference.velocity);
            let b = tracking_error_rate(e, law, reference.velocity);
            let g = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt()
        }
    }
}

/// `‖g‖` of the approach problem at error coordinates `e` (eq. 10 with eq. 19).
#[inline]
pub fn approach_error_norm(e: ErrorCoords, held: Velocity, law: Velocity) -> f64 {
    let a = approach_error_rate(e, held);
    let b = approach_error_rate(e, law);
    let g = [a[0] - b[0], a[1] - b[1]];
    (g[0] * g[0] + g[1] * g[1]).sqrt()
}

/// The distance below which an approach ends, for the arrival update: the arrival tolerance
/// in approach mode, the switch distance under the supervisor.
pub fn arrival_distance(cfg: &ControllerConfig) -> f64 {
    match cfg.mode {
        Mode::Supervised => cfg.switch_distance_m,
        Mode::Approach | Mode::Track => cfg.arrival_tolerance_m,
    }
}

/// Predicts the next update after the update at `t_k` (measured pose `measured`, command
/// `u`, phase context `ctx`) with the paper's model, the robot holding `u` on exact arcs,
/// and applies the Zeno guard, heartbeat and horizon.
pub fn predict_next(
    settings: &TriggerSettings,
    cfg: &ControllerConfig,
    plan: &Plan,
    ctx: PhaseContext,
    t_k: Nanos,
    measured: Pose,
    u: Velocity,
) -> Prediction {
    // A rule with a fixed period needs no motion: no arc (a sin_cos) is set up for it.
    fixed_period_next(settings, t_k).unwrap_or_else(|| {
        predict_along(
            settings,
            cfg,
            plan,
            ctx,
            t_k,
            u,
            &mut ArcTrajectory::new(t_k, measured, u),
        )
    })
}

/// [`predict_next`] along any predicted motion of the robot from the update at `t_k` under
/// the command `u` (e.g. a [`ServoTrajectory`]): the rule's condition is evaluated at
/// `motion`'s poses (see [`Trajectory`]).
pub fn predict_along<T: Trajectory>(
    settings: &TriggerSettings,
    cfg: &ControllerConfig,
    plan: &Plan,
    ctx: PhaseContext,
    t_k: Nanos,
    u: Velocity,
    motion: &mut T,
) -> Prediction {
    if let Some(p) = fixed_period_next(settings, t_k) {
        return p;
    }
    let condition = Condition::of(settings.rule).expect("every rule but the periodic ones has a condition");
    let raw = self_triggered(settings, cfg, plan, ctx, t_k, u, condition, motion, true);
    apply_guards(settings, t_k, raw)
}

/// The next update after the update at `t_k` under a rule with a fixed period (periodic,
/// continuous), with the guards and the horizon; `None` for a self-triggered rule. It needs no
/// predicted motion, so the callers that build one ask this first.
pub(crate) fn fixed_period_next(settings: &TriggerSettings, t_k: Nanos) -> Option<Prediction> {
    let period = fixed_period(settings)?;
    let raw = Prediction {
        next: t_k + period,
        reason: TriggerReason::Period,
    };
    Some(apply_guards(settings, t_k, raw))
}

/// The period of a rule with a fixed one (continuous: the plant's step); `None` for a
/// self-triggered rule.
fn fixed_period(settings: &TriggerSettings) -> Option<Nanos> {
    match settings.rule {
        Rule::Periodic { period } => Some(period),
        Rule::Continuous => Some(settings.plant_step),
        Rule::Lyapunov { .. }
        | Rule::MeasurementError { .. }
        | Rule::Decay { .. }
        | Rule::Iss { .. }
        | Rule::Level { .. } => None,
    }
}

/// On the wall clock, the next instant of a rule with a fixed period (periodic, continuous)
/// on the run's grid: update `k + 1` is due at `epoch + (k + 1)·period`, however late update
/// `k` was sampled (at `t_k`), so lateness never accumulates and a run makes exactly its
/// number of updates. An instant the late sample has already passed is due at once
/// (`t_k + 1 ns`). The guards and the horizon apply as in [`predict_next`]; `None` for a
/// self-triggered rule, whose instant is predicted from the state at `t_k` itself.
///
/// In lockstep every sample is on its grid point (`t_k = epoch + k·period`), and this equals
/// [`predict_next`].
pub fn next_on_grid(settings: &TriggerSettings, epoch: Nanos, k: u64, t_k: Nanos) -> Option<Prediction> {
    let period = fixed_period(settings)?;
    let steps = Nanos::try_from(k).ok()?.checked_add(1)?;
    let on_grid = period.checked_mul(steps).and_then(|d| epoch.checked_add(d))?;
    let raw = Prediction {
        next: on_grid.max(t_k.saturating_add(1)),
        reason: TriggerReason::Period,
    };
    Some(apply_guards(settings, t_k, raw))
}

/// The Zeno guard, the heartbeat and the horizon, in that order of precedence.
fn apply_guards(settings: &TriggerSettings, t_k: Nanos, raw: Prediction) -> Prediction {
    let mut p = raw;
    if let Some(min) = settings.min_interval {
        if p.next < t_k + min {
            p = Prediction {
                next: t_k + min,
                reason: TriggerReason::ZenoGuard,
            };
        }
    }
    if let Some(max) = settings.max_interval {
        if p.next > t_k + max {
            p = Prediction {
                next: t_k + max,
                reason: TriggerReason::Heartbeat,
            };
        }
    }
    if p.next >= settings.horizon {
        p = Prediction {
            next: settings.horizon,
            reason: TriggerReason::Horizon,
        };
    }
    p
}

/// The prediction of a self-triggered rule's `condition` along `motion`, scanning every step
/// (`skip_ahead` false) or skipping where V provably stays below V0.
// Public for tests/crates/core/trigger_scans.rs.
#[doc(hidden)]
#[allow(clippy::too_many_arguments)]
pub fn self_triggered<T: Trajectory>(
    settings: &TriggerSettings,
    cfg: &ControllerConfig,
    plan: &Plan,
    ctx: PhaseContext,
    t_k: Nanos,
    u: Velocity,
    condition: Condition,
    motion: &mut T,
    skip_ahead: bool,
) -> Prediction {
    let start = motion.at(t_k);
    let v_k = if condition.needs_v_k() {
        let reference = ReferencePoint::of(ctx.reference(plan, t_k));
        lyapunov_and_rate_at_point(cfg, ctx.phase, start, &reference, u).0
    } else {
        0.0
    };
    let context = Context { cfg, ctx, u, v_k };
    // The arrival update applies while approaching, only if the robot starts outside. A
    // robot that cannot change speed at once gets it where it still has room to slow from
    // the held command's speed to the approach law's at the arrival distance (facing the
    // target), so that it does not reach the switch at the speed of a command sent far away.
    let arrival = match ctx.phase {
        Phase::Approaching => {
            let target = plan.start();
            let limit = arrival_distance(cfg);
            let braking = motion.braking_distance(cfg.approach.k_v1 * limit);
            let d0 = distance(target, start.pose);
            if d0 >= limit + braking {
                Some((target, limit + braking))
            } else {
                (d0 >= limit).then_some((target, limit))
            }
        }
        Phase::Tracking => None,
    };
    let fires_with = |robot: ArcPoint, reference: &ReferencePoint| -> Option<TriggerReason> {
        if let Some((target, limit)) = arrival {
            if distance(target, robot.pose) < limit {
                return Some(TriggerReason::Arrival);
            }
        }
        condition
            .holds(&context, robot, reference)
            .then_some(TriggerReason::Rule)
    };
    // Off the scan's instants (piece ends, bisection) the reference is evaluated exactly.
    let fires_at = |t: Nanos, robot: ArcPoint| fires_with(robot, &ReferencePoint::of(ctx.reference(plan, t)));
    // The search never needs to look past the latest instant the guards would allow.
    let end = match settings.max_interval {
        Some(max) => settings.horizon.min(t_k + max),
        None => settings.horizon,
    };
    let robot_still = motion.still();
    let mut reference = ReferenceWalk::new(plan, ctx);
    // While tracking, the Lyapunov family's rules cannot fire while V is below V0: the scan
    // skips what a bound on V̇ proves to stay below it.
    let mut skip = match (ctx.phase, condition.level(), motion.constant_velocity()) {
        (Phase::Tracking, Some(v0), Some(velocity)) if skip_ahead => Some(QuietSkip::new(v0, velocity)),
        _ => None,
    };
    let mut lo = t_k;
    while lo < end {
        // Scan piece by piece of the plan so that no bracket straddles a change of reference
        // velocity (Remark 3): the prediction restarts from each boundary.
        let piece_end = match ctx.phase {
            Phase::Approaching => end,
            Phase::Tracking => plan
                .next_boundary_after(lo - ctx.reference_epoch)
                .map(|b| (b + ctx.reference_epoch).min(end))
                .unwrap_or(end),
        };
        let reference_still = match ctx.phase {
            Phase::Approaching => true,
            Phase::Tracking => ctx.reference(plan, lo).velocity == Velocity::ZERO,
        };
        // Nothing moves on this piece: the condition is constant, one look decides it.
        let step = if robot_still && reference_still {
            piece_end - lo
        } else {
            settings.scan_step
        };
        // The scan's instants lo + k·step are walked along the motion and the reference; a
        // last, shorter step to the end of the piece and the bisection use the exact motion
        // and the exact reference.
        motion.restart();
        while lo < piece_end {
            let hi = lo + step;
            let (reason, look) = if hi <= piece_end {
                let robot = motion.scan(hi, step);
                let at = reference.at(hi);
                (fires_with(robot, &at), Some((robot, at)))
            } else {
                let robot = motion.at(piece_end);
                (fires_at(piece_end, robot), None)
            };
            let hi = hi.min(piece_end);
            if let Some(reason) = reason {
                let t = bisect(lo, hi, settings.resolution, |t| {
                    let robot = motion.at(t);
                    fires_at(t, robot).is_some()
                });
                let robot = motion.at(t);
                let reason = fires_at(t, robot).unwrap_or(reason);
                return Prediction { next: t, reason };
            }
            lo = hi;
            if let (Some(quiet), Some((robot, at))) = (skip.as_mut(), look) {
                let jump = quiet.jump(cfg, robot, &at, step, piece_end - hi);
                if jump > 0 {
                    lo = (hi + jump).min(piece_end);
                    motion.restart();
                }
            }
        }
    }
    Prediction {
        next: end,
        reason: if end >= settings.horizon {
            TriggerReason::Horizon
        } else {
            TriggerReason::Heartbeat
        },
    }
}

/// Skipping ahead in a tracking scan where V provably stays below V0, so that a
/// prediction's cost follows how close V comes to V0 rather than the interval's length.
///
/// Along an arc at `(v, w)` and a reference on one piece (`v_r, w_r` constant), with
/// `ė = v_r h_r − v h_c` and `ë = v_r w_r n_r − v w n_c`: over a window `τ ≤ τ₁`,
/// `|ė| ≤ min(|ė₀| + jτ₁, |v_r| + |v|) = s` with `j = |v_r w_r| + |v w|`, so `|e| ≤ |e₀| + sτ`;
/// `|u̇_d| ≤ |v_r w_r| + K_v2 s = a`, and with `τ₁ ≤ |u_d₀|/(2a)` `|u_d| ≥ |u_d₀|/2`, so the
/// heading error `θ_md − θ_c` moves at most `b = 2a/|u_d₀| + |w|`. With `1 − cos x ≤ x²/2`,
/// `V(τ) ≤ ½(|e₀| + sτ)² + ½(|θ_md − θ_c|₀ + bτ)²`: no instant before that reaches V0 can
/// fire. V jumps where the reference's velocity does (θ_md depends on `v_r`), so a skip
/// never passes a piece's last look. The skipped points would have been looked at and found
/// not to fire, and the scan resumes on the same grid, so the prediction is the full scan's
/// (tested against it).
// Public for tests/crates/core/trigger_scans.rs.
#[doc(hidden)]
pub struct QuietSkip {
    v0: f64,
    velocity: Velocity,
    /// Looks to make before the next attempt, and the wait after a failed one.
    countdown: u32,
    backoff: u32,
}

impl QuietSkip {
    /// The longest wait between two attempts (looks).
    const MAX_BACKOFF: u32 = 32;
    /// The longest window one bound covers (s).
    const WINDOW_S: f64 = 1.0;

    /// A skip that proves V below `v0` along an arc at `velocity`.
    pub fn new(v0: f64, velocity: Velocity) -> Self {
        Self {
            v0,
            velocity,
            countdown: 0,
            backoff: 1,
        }
    }

    /// How far (ns, a multiple of `step`) the scan may skip after the look at `robot`, `room`
    /// before the end of the piece: 0 for none.
    fn jump(
        &mut self,
        cfg: &ControllerConfig,
        robot: ArcPoint,
        reference: &ReferencePoint,
        step: Nanos,
        room: Nanos,
    ) -> Nanos {
        if self.countdown > 0 {
            self.countdown -= 1;
            return 0;
        }
        // The piece's last look (at its end) is always made.
        let most = room - step;
        let quiet = if most >= 2 * step {
            self.quiet_for(cfg, robot, reference, to_seconds(most))
        } else {
            0.0
        };
        let steps = (quiet / to_seconds(step)).floor();
        if steps >= 2.0 {
            self.backoff = 1;
            (steps as Nanos).saturating_mul(step).min(most)
        } else {
            self.countdown = self.backoff;
            self.backoff = (self.backoff * 2).min(Self::MAX_BACKOFF);
            0
        }
    }

    /// A duration (s, at most `limit`) over which V stays below V0 from this point on, or 0.
    pub fn quiet_for(
        &self,
        cfg: &ControllerConfig,
        robot: ArcPoint,
        reference: &ReferencePoint,
        limit: f64,
    ) -> f64 {
        let look = tracking_look(cfg, robot, reference);
        // Far above the rounding of V's own evaluation.
        let level = self.v0 * (1.0 - 1e-9) - 1e-12;
        let geo = look.geometry();
        let (e0, u_d0, he0) = (geo.e.norm(), geo.v_md, look.heading_error_abs());
        let c = e0 * e0 + he0 * he0 - 2.0 * level;
        if !(c < 0.0 && u_d0 > 0.0) {
            return 0.0;
        }
        let (r, u) = (reference.state.velocity, self.velocity);
        let e_rate0 = (r.v * reference.cos_theta - u.v * robot.cos_theta)
            .hypot(r.v * reference.sin_theta - u.v * robot.sin_theta);
        let window = limit.min(Self::WINDOW_S);
        let jerk = (r.v * r.w).abs() + (u.v * u.w).abs();
        let s = (e_rate0 + jerk * window).min(r.v.abs() + u.v.abs());
        let a = (r.v * r.w).abs() + cfg.tracking.k_v2 * s;
        let window = if a > 0.0 {
            window.min(0.5 * u_d0 / a)
        } else {
            window
        };
        let b = 2.0 * a / u_d0 + u.w.abs();
        // The positive root of ½[(e₀ + sτ)² + (h₀ + bτ)²] = level.
        let qa = s * s + b * b;
        let qb = 2.0 * (e0 * s + he0 * b);
        let tau = if qa > 0.0 {
            (-qb + (qb * qb - 4.0 * qa * c).sqrt()) / (2.0 * qa)
        } else {
            window
        };
        if tau.is_finite() {
            tau.clamp(0.0, window)
        } else {
            0.0
        }
    }
}

/// The first instant in `(lo, hi]` where `holds` becomes true, to within `resolution`,
/// given `holds(hi)`; returns the upper end of the final bracket.
fn bisect(mut lo: Nanos, mut hi: Nanos, resolution: Nanos, mut holds: impl FnMut(Nanos) -> bool) -> Nanos {
    while hi - lo > resolution {
        let mid = lo + (hi - lo) / 2;
        if holds(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}
