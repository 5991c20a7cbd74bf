//! Triggering rules and the self-triggered prediction of the next update instant.
//!
//! At an update `t_k` the scheduler knows the measured pose, the held input `u_k` and the
//! plan, so it can predict the motion of robot and reference exactly (arcs, Remark 3) and find
//! the first instant the rule fires: a scan at `scan_step`, then bisection to `resolution`.

use crate::kinematics::{arc_with_heading, distance, ArcPoint, ArcWalk, Pose, Velocity};
use crate::laws::{
    approach_control, approach_error_rate, approach_lyapunov, approach_lyapunov_rate, bearing, error_coords,
    tracking_error_rate, ErrorCoords,
};
use crate::plan::Plan;
use crate::supervisor::{
    approach_error_at_point, control_law, lyapunov_and_rate_at_point, ControllerConfig, Mode, Phase,
    PhaseContext,
};
use crate::time::{to_seconds, Nanos};
use serde::{Deserialize, Serialize};

/// A triggering rule with its parameter.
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
}

impl Rule {
    /// True for the rules that predict their next instant from the model.
    pub fn is_self_triggered(&self) -> bool {
        matches!(self, Rule::Lyapunov { .. } | Rule::MeasurementError { .. })
    }

    /// A short label, e.g. `lyapunov(V0=0.01)` or `periodic(0.1 s)`.
    pub fn label(&self) -> String {
        match self {
            Rule::Continuous => "continuous".to_string(),
            Rule::Periodic { period } => format!("periodic({} s)", to_seconds(*period)),
            Rule::Lyapunov { v0 } => format!("lyapunov(V0={v0})"),
            Rule::MeasurementError { threshold } => format!("error(e_V0={threshold})"),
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

/// The held-input motion from one update: robot arc and reference, evaluated at any instant.
struct Motion<'a> {
    cfg: &'a ControllerConfig,
    plan: &'a Plan,
    ctx: PhaseContext,
    t_k: Nanos,
    start: Pose,
    sin0: f64,
    cos0: f64,
    u: Velocity,
}

impl Motion<'_> {
    #[inline]
    fn robot_at(&self, t: Nanos) -> Pose {
        arc_with_heading(self.start, self.sin0, self.cos0, self.u, to_seconds(t - self.t_k))
    }
}

/// The rule's condition at one instant.
#[derive(Clone, Copy)]
enum Condition {
    Lyapunov { v0: f64 },
    Error { threshold: f64 },
}

impl Condition {
    #[inline]
    fn holds(&self, m: &Motion, t: Nanos, robot: ArcPoint) -> bool {
        let reference = m.ctx.reference(m.plan, t);
        match *self {
            Condition::Lyapunov { v0 } => match m.ctx.phase {
                Phase::Approaching => approach_lyapunov_rule(m.cfg, robot, &reference, m.u, v0),
                Phase::Tracking => {
                    let (v, rate) = lyapunov_and_rate_at_point(m.cfg, m.ctx.phase, robot, &reference, m.u);
                    rate >= 0.0 && v >= v0
                }
            },
            Condition::Error { threshold } => match m.ctx.phase {
                Phase::Approaching => approach_error_rule(m.cfg, robot, &reference, m.u, threshold),
                Phase::Tracking => {
                    let k = control_law(m.cfg, m.ctx.phase, robot.pose, &reference);
                    measurement_error_norm(m.cfg, m.ctx.phase, robot.pose, &reference, m.u, k) > threshold
                }
            },
        }
    }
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
#[inline]
fn approach_lyapunov_rule(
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
#[inline]
fn approach_error_rule(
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
fn approach_error_norm(e: ErrorCoords, held: Velocity, law: Velocity) -> f64 {
    let a = approach_error_rate(e, held);
    let b = approach_error_rate(e, law);
    let g = [a[0] - b[0], a[1] - b[1]];
    (g[0] * g[0] + g[1] * g[1]).sqrt()
}

/// The distance below which an approach ends, for the arrival update: the arrival tolerance
/// in approach mode, the switch distance under the supervisor.
fn arrival_distance(cfg: &ControllerConfig) -> f64 {
    match cfg.mode {
        Mode::Supervised => cfg.switch_distance_m,
        Mode::Approach | Mode::Track => cfg.arrival_tolerance_m,
    }
}

/// Predicts the next update after the update at `t_k` (measured pose `measured`, command
/// `u`, phase context `ctx`), and applies the Zeno guard, heartbeat and horizon.
pub fn predict_next(
    settings: &TriggerSettings,
    cfg: &ControllerConfig,
    plan: &Plan,
    ctx: PhaseContext,
    t_k: Nanos,
    measured: Pose,
    u: Velocity,
) -> Prediction {
    let raw = match settings.rule {
        Rule::Continuous => Prediction {
            next: t_k + settings.plant_step,
            reason: TriggerReason::Period,
        },
        Rule::Periodic { period } => Prediction {
            next: t_k + period,
            reason: TriggerReason::Period,
        },
        Rule::Lyapunov { v0 } => self_triggered(
            settings,
            cfg,
            plan,
            ctx,
            t_k,
            measured,
            u,
            Condition::Lyapunov { v0 },
        ),
        Rule::MeasurementError { threshold } => self_triggered(
            settings,
            cfg,
            plan,
            ctx,
            t_k,
            measured,
            u,
            Condition::Error { threshold },
        ),
    };
    apply_guards(settings, t_k, raw)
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

#[allow(clippy::too_many_arguments)]
fn self_triggered(
    settings: &TriggerSettings,
    cfg: &ControllerConfig,
    plan: &Plan,
    ctx: PhaseContext,
    t_k: Nanos,
    measured: Pose,
    u: Velocity,
    condition: Condition,
) -> Prediction {
    let (sin0, cos0) = measured.theta.sin_cos();
    let motion = Motion {
        cfg,
        plan,
        ctx,
        t_k,
        start: measured,
        sin0,
        cos0,
        u,
    };
    // The arrival update applies while approaching, only if the robot starts outside.
    let arrival = match ctx.phase {
        Phase::Approaching => {
            let target = plan.start();
            let limit = arrival_distance(cfg);
            let outside = distance(target, measured) >= limit;
            outside.then_some((target, limit))
        }
        Phase::Tracking => None,
    };
    let fires_at = |t: Nanos, robot: ArcPoint| -> Option<TriggerReason> {
        if let Some((target, limit)) = arrival {
            if distance(target, robot.pose) < limit {
                return Some(TriggerReason::Arrival);
            }
        }
        condition.holds(&motion, t, robot).then_some(TriggerReason::Rule)
    };
    let fires = |t: Nanos| fires_at(t, ArcPoint::of(motion.robot_at(t)));
    // The search never needs to look past the latest instant the guards would allow.
    let end = match settings.max_interval {
        Some(max) => settings.horizon.min(t_k + max),
        None => settings.horizon,
    };
    let robot_still = u == Velocity::ZERO;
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
        // The scan's instants lo + k·step are walked along the arc (no sin_cos per look);
        // a last, shorter step to the end of the piece and the bisection use the exact arc.
        let mut walk: Option<ArcWalk> = None;
        while lo < piece_end {
            let hi = lo + step;
            let reason = if hi <= piece_end {
                let tau = to_seconds(hi - t_k);
                let point = match walk.as_mut() {
                    Some(w) => {
                        w.advance_to(tau);
                        w.point()
                    }
                    None => walk
                        .insert(ArcWalk::new(measured, sin0, cos0, u, tau, to_seconds(step)))
                        .point(),
                };
                fires_at(hi, point)
            } else {
                fires(piece_end)
            };
            let hi = hi.min(piece_end);
            if let Some(reason) = reason {
                let t = bisect(lo, hi, settings.resolution, |t| fires(t).is_some());
                let reason = fires(t).unwrap_or(reason);
                return Prediction { next: t, reason };
            }
            lo = hi;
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

/// The first instant in `(lo, hi]` where `holds` becomes true, to within `resolution`,
/// given `holds(hi)`; returns the upper end of the final bracket.
fn bisect(mut lo: Nanos, mut hi: Nanos, resolution: Nanos, holds: impl Fn(Nanos) -> bool) -> Nanos {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::{ApproachGains, TrackingGains};
    use crate::supervisor::Supervisor;
    use crate::time::NANOS_PER_SECOND;
    use std::f64::consts::PI;

    fn controller(mode: Mode) -> ControllerConfig {
        ControllerConfig {
            mode,
            approach: ApproachGains {
                lambda: 0.01,
                k_v1: 0.1,
                k_w1: 0.1,
            },
            tracking: TrackingGains { k_v2: 0.8, k_w2: 0.1 },
            switch_distance_m: 1.0,
            arrival_tolerance_m: 0.01,
        }
    }

    fn settings(rule: Rule) -> TriggerSettings {
        TriggerSettings {
            rule,
            plant_step: 1_000_000,
            min_interval: None,
            max_interval: None,
            scan_step: 1_000_000,
            resolution: 1_000,
            horizon: 80 * NANOS_PER_SECOND,
        }
    }

    #[test]
    fn periodic_and_continuous_are_fixed_steps() {
        let cfg = controller(Mode::Approach);
        let plan = Plan::fixed(Pose::new(0.0, 0.0, 0.0));
        let mut sup = Supervisor::new(cfg);
        let start = Pose::new(-10.0, 0.0, PI);
        let d = sup.decide(0, start, &plan);
        let p = predict_next(
            &settings(Rule::Periodic { period: 100_000_000 }),
            &cfg,
            &plan,
            d.context,
            0,
            start,
            d.u,
        );
        assert_eq!(
            p,
            Prediction {
                next: 100_000_000,
                reason: TriggerReason::Period
            }
        );
        let c = predict_next(&settings(Rule::Continuous), &cfg, &plan, d.context, 0, start, d.u);
        assert_eq!(c.next, 1_000_000);
    }

    #[test]
    fn lyapunov_prediction_is_the_first_instant_the_condition_holds() {
        let cfg = controller(Mode::Approach);
        let plan = Plan::fixed(Pose::new(0.0, 0.0, 0.0));
        let mut sup = Supervisor::new(cfg);
        let start = Pose::new(-10.0, 3.0, 0.5);
        let d = sup.decide(0, start, &plan);
        let s = settings(Rule::Lyapunov { v0: 0.01 });
        let p = predict_next(&s, &cfg, &plan, d.context, 0, start, d.u);
        assert!(p.next > 0 && p.next < s.horizon, "{p:?}");
        // Brute force at 1 µs: the condition is false everywhere before, true right at it.
        let (sin0, cos0) = start.theta.sin_cos();
        let m = Motion {
            cfg: &cfg,
            plan: &plan,
            ctx: d.context,
            t_k: 0,
            start,
            sin0,
            cos0,
            u: d.u,
        };
        let cond = Condition::Lyapunov { v0: 0.01 };
        assert!(
            cond.holds(&m, p.next, ArcPoint::of(m.robot_at(p.next))) || p.reason == TriggerReason::Arrival
        );
        let mut t = 1_000;
        while t < p.next - 1_000 {
            assert!(
                !cond.holds(&m, t, ArcPoint::of(m.robot_at(t))),
                "fires earlier at {t}"
            );
            t += 1_000;
        }
    }

    #[test]
    fn guards_clamp_and_say_so() {
        let mut s = settings(Rule::Periodic {
            period: 5 * NANOS_PER_SECOND,
        });
        s.max_interval = Some(NANOS_PER_SECOND);
        let cfg = controller(Mode::Approach);
        let plan = Plan::fixed(Pose::new(0.0, 0.0, 0.0));
        let ctx = PhaseContext {
            phase: Phase::Approaching,
            reference_epoch: 0,
        };
        let p = predict_next(&s, &cfg, &plan, ctx, 0, Pose::new(1.0, 0.0, 0.0), Velocity::ZERO);
        assert_eq!(
            p,
            Prediction {
                next: NANOS_PER_SECOND,
                reason: TriggerReason::Heartbeat
            }
        );
        s.max_interval = None;
        s.rule = Rule::Periodic { period: 10 };
        s.min_interval = Some(1_000);
        let p = predict_next(&s, &cfg, &plan, ctx, 0, Pose::new(1.0, 0.0, 0.0), Velocity::ZERO);
        assert_eq!(
            p,
            Prediction {
                next: 1_000,
                reason: TriggerReason::ZenoGuard
            }
        );
        s.min_interval = None;
        s.rule = Rule::Periodic {
            period: 100 * NANOS_PER_SECOND,
        };
        let p = predict_next(&s, &cfg, &plan, ctx, 0, Pose::new(1.0, 0.0, 0.0), Velocity::ZERO);
        assert_eq!(
            p,
            Prediction {
                next: s.horizon,
                reason: TriggerReason::Horizon
            }
        );
    }

    #[test]
    fn a_settled_robot_predicts_the_horizon_without_scanning() {
        let cfg = controller(Mode::Approach);
        let plan = Plan::fixed(Pose::new(0.0, 0.0, 0.0));
        let ctx = PhaseContext {
            phase: Phase::Approaching,
            reference_epoch: 0,
        };
        let mut s = settings(Rule::Lyapunov { v0: 0.01 });
        s.horizon = 800 * NANOS_PER_SECOND;
        let p = predict_next(
            &s,
            &cfg,
            &plan,
            ctx,
            0,
            Pose::new(0.005, 0.0, 0.0),
            Velocity::ZERO,
        );
        assert_eq!(p.reason, TriggerReason::Horizon);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4000))]
        /// The bounded evaluation of the approach Lyapunov rule decides exactly as V and V̇
        /// evaluated with α do, in particular near both thresholds: `w` drawn around the
        /// value that makes V̇ = 0, `V0` around V.
        #[test]
        fn bounded_approach_rule_decides_as_the_exact_one(
            x in -20.0..20.0f64, y in -20.0..20.0f64, th in -PI..PI,
            v in -2.0..2.0f64, w in -2.0..2.0f64, rate_zero in proptest::bool::ANY,
            dw in -1e-2..1e-2f64, dv0 in -0.2..0.2f64,
        ) {
            let cfg = controller(Mode::Approach);
            let g = cfg.approach;
            let reference = crate::laws::ReferenceState { pose: Pose::new(0.0, 0.0, 0.0), velocity: Velocity::ZERO };
            let robot = ArcPoint::of(Pose::new(x, y, th));
            let e = error_coords(robot.pose, reference.pose, cfg.arrival_tolerance_m);
            let w = if rate_zero && e.alpha != 0.0 {
                // V̇ = −λ d v cos α + α (−w + v sin α / d) = 0, then nudged.
                v * e.sin_alpha / e.d - g.lambda * e.d * v * e.cos_alpha / e.alpha + dw
            } else {
                w
            };
            let u = Velocity::new(v, w);
            let v_at = approach_lyapunov(&g, e);
            let v0 = v_at * (1.0 + dv0);
            let exact = approach_lyapunov_rate(&g, e, u) >= 0.0 && v_at >= v0;
            proptest::prop_assert_eq!(approach_lyapunov_rule(&cfg, robot, &reference, u, v0), exact);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4000))]
        /// The same for the error rule: thresholds drawn around ‖g‖.
        #[test]
        fn bounded_approach_error_rule_decides_as_the_exact_one(
            x in -20.0..20.0f64, y in -20.0..20.0f64, th in -PI..PI,
            v in -2.0..2.0f64, w in -2.0..2.0f64, dthr in -0.05..0.05f64, law_like in proptest::bool::ANY,
        ) {
            let cfg = controller(Mode::Approach);
            let reference = crate::laws::ReferenceState { pose: Pose::new(0.0, 0.0, 0.0), velocity: Velocity::ZERO };
            let robot = ArcPoint::of(Pose::new(x, y, th));
            let e = error_coords(robot.pose, reference.pose, cfg.arrival_tolerance_m);
            let k = approach_control(&cfg.approach, e, cfg.arrival_tolerance_m);
            // A held input near the law's own (small ‖g‖) or anywhere.
            let u = if law_like { Velocity::new(k.v + v * 1e-2, k.w + w * 1e-2) } else { Velocity::new(v, w) };
            let norm = approach_error_norm(e, u, k);
            let threshold = norm * (1.0 + dthr);
            proptest::prop_assert_eq!(approach_error_rule(&cfg, robot, &reference, u, threshold), norm > threshold);
        }
    }

    #[test]
    fn reason_codes_round_trip() {
        for r in TriggerReason::ALL {
            assert_eq!(TriggerReason::from_code(r.code()), Some(r));
        }
        assert_eq!(TriggerReason::from_code(99), None);
    }
}
