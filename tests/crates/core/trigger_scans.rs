//! The rules built on rule (9): their conditions, and their predictions against a
//! brute-force 1 ms scan of the same condition; the scan's skipping ahead against the full scan.

use super::supervisor::controller;
use super::trigger::settings;
use stc_core::kinematics::{distance, ArcPoint, Pose, Velocity};
use stc_core::laws::ReferencePoint;
use stc_core::plan::Plan;
use stc_core::supervisor::{
    control_law, lyapunov_and_rate_at, tracking_look, ControllerConfig, Mode, Phase, PhaseContext,
};
use stc_core::time::{to_seconds, Nanos, NANOS_PER_SECOND};
use stc_core::trigger::*;
use std::f64::consts::PI;

/// An approach state with its law `K(ξ)` and `W = −V̇(ξ, K)`: a held command `c·K`
/// has `V̇ = −c·W` (the approach `V̇` is linear in the input).
fn approach_state() -> (ControllerConfig, Plan, PhaseContext, Pose, Velocity, f64) {
    let cfg = controller(Mode::Approach);
    let plan = Plan::fixed(Pose::new(0.0, 0.0, 0.0));
    let ctx = PhaseContext {
        phase: Phase::Approaching,
        reference_epoch: 0,
    };
    let robot = Pose::new(-6.0, 2.0, 0.4);
    let reference = ctx.reference(&plan, 0);
    let k = control_law(&cfg, ctx.phase, robot, &reference);
    let (_, law_rate) = lyapunov_and_rate_at(&cfg, ctx.phase, robot, &reference, k);
    assert!(law_rate < 0.0);
    (cfg, plan, ctx, robot, k, -law_rate)
}

fn scaled(u: Velocity, c: f64) -> Velocity {
    Velocity::new(c * u.v, c * u.w)
}

#[test]
fn decay_fires_when_the_held_command_keeps_less_than_sigma_of_the_laws_decay() {
    let (cfg, plan, ctx, robot, k, w) = approach_state();
    let decay = Condition::Decay { sigma: 0.5, v0: 0.01 };
    let holds = |c: f64| decay.holds_plain(&cfg, &plan, ctx, 0.0, 0, robot, scaled(k, c));
    // V̇ = −0.3 W ≥ −0.5 W: too little decay left. V̇ = −0.7 W: enough. A rule written
    // with the inequality the wrong way round would swap the two.
    assert!(holds(0.3));
    assert!(!holds(0.7));
    assert!(!holds(1.0), "the law's own command never fires");
    assert!(holds(-0.2), "a command that raises V fires");
    let (_, rate) = lyapunov_and_rate_at(&cfg, ctx.phase, robot, &ctx.reference(&plan, 0), scaled(k, 0.3));
    assert!((rate + 0.3 * w).abs() < 1e-12 * w);
    // σ = 0 is rule (9).
    let zero = Condition::Decay { sigma: 0.0, v0: 0.01 };
    let nine = Condition::Lyapunov { v0: 0.01 };
    for c in [-0.5, -1e-9, 0.0, 1e-9, 0.5, 1.0, 2.0] {
        let u = scaled(k, c);
        assert_eq!(
            zero.holds_plain(&cfg, &plan, ctx, 0.0, 0, robot, u),
            nine.holds_plain(&cfg, &plan, ctx, 0.0, 0, robot, u),
            "c = {c}"
        );
    }
    // Inside D_V0 nothing fires.
    let high = Condition::Decay { sigma: 0.5, v0: 1e6 };
    assert!(!high.holds_plain(&cfg, &plan, ctx, 0.0, 0, robot, scaled(k, -1.0)));
}

#[test]
fn iss_fires_on_either_side_of_the_laws_decay_beyond_its_margin() {
    let (cfg, plan, ctx, robot, k, w) = approach_state();
    let iss = |gamma: f64| Condition::Iss {
        sigma: 0.5,
        gamma,
        v0: 0.01,
    };
    let holds = |gamma: f64, c: f64| iss(gamma).holds_plain(&cfg, &plan, ctx, 0.0, 0, robot, scaled(k, c));
    // |V̇ − V̇_K| = |1 − c|·W against (1 − σ)·W = 0.5 W.
    assert!(holds(0.0, 0.3), "too weak");
    assert!(!holds(0.0, 0.7));
    assert!(!holds(0.0, 1.0));
    assert!(!holds(0.0, 1.3));
    assert!(
        holds(0.0, 1.8),
        "too strong: decays V 1.8 times as fast as the law"
    );
    // γ widens the band on both sides by an absolute rate.
    assert!(!holds(0.5 * w, 0.3));
    assert!(!holds(0.5 * w, 1.8));
    assert!(holds(0.5 * w, -0.2));
}

#[test]
fn level_fires_when_v_climbs_above_rho_times_its_value_at_the_update() {
    let (cfg, plan, ctx, robot, k, _) = approach_state();
    let reference = ctx.reference(&plan, 0);
    let (v, _) = lyapunov_and_rate_at(&cfg, ctx.phase, robot, &reference, k);
    let level = Condition::Level { rho: 2.0, v0: 0.01 };
    // The law's command decays V: only the level can fire.
    assert!(
        level.holds_plain(&cfg, &plan, ctx, 0.4 * v, 0, robot, k),
        "V > 2·V(t_k)"
    );
    assert!(
        !level.holds_plain(&cfg, &plan, ctx, 0.6 * v, 0, robot, k),
        "V < 2·V(t_k)"
    );
    // Rule (9)'s part: a command that raises V fires whatever the level.
    assert!(level.holds_plain(&cfg, &plan, ctx, 10.0 * v, 0, robot, scaled(k, -1.0)));
}

#[test]
fn the_decay_rules_take_a_stopped_reference_as_reached_within_the_v0_disc() {
    let cfg = controller(Mode::Track);
    let plan = Plan::fixed(Pose::new(0.0, 0.0, 0.0));
    let ctx = PhaseContext {
        phase: Phase::Tracking,
        reference_epoch: 0,
    };
    // 5 cm from a stopped reference, facing away: V ≈ 2 from the heading term alone.
    let robot = Pose::new(0.05, 0.0, 0.0);
    let u = Velocity::new(0.0, 0.3);
    let reference = ctx.reference(&plan, 0);
    let (v, _) = lyapunov_and_rate_at(&cfg, ctx.phase, robot, &reference, u);
    assert!(v > 1.9);
    for c in [
        Condition::Decay { sigma: 0.5, v0: 0.01 },
        Condition::Iss {
            sigma: 0.5,
            gamma: 0.0,
            v0: 0.01,
        },
        Condition::Level { rho: 1.0, v0: 0.01 },
    ] {
        // ½·0.05² = 0.00125 < V0 = 0.01: reached.
        assert!(!c.holds_plain(&cfg, &plan, ctx, 0.0, 0, robot, u), "{c:?}");
        // 0.5 m away (½·0.25 > V0): the condition applies again.
        let far = Pose::new(0.5, 0.0, 0.0);
        assert!(
            c.holds_plain(&cfg, &plan, ctx, 0.0, 0, far, Velocity::new(0.3, 0.0)),
            "{c:?}"
        );
    }
    // Rule (9) is the paper's, unchanged.
    assert!(Condition::Lyapunov { v0: 0.01 }.holds_plain(
        &cfg,
        &plan,
        ctx,
        0.0,
        0,
        robot,
        Velocity::new(0.3, 0.0)
    ));
}

#[test]
fn a_robot_with_acceleration_limits_gets_its_arrival_update_where_it_can_still_slow_down() {
    use stc_core::realism::{Limits, ServoModel};
    let cfg = controller(Mode::Supervised);
    let plan = Plan::fixed(Pose::new(0.0, 0.0, 0.0));
    let ctx = PhaseContext {
        phase: Phase::Approaching,
        reference_epoch: 0,
    };
    let start = Pose::new(-20.0, 0.0, 0.0);
    let u = Velocity::new(1.2, 0.0);
    let s = settings(Rule::Lyapunov { v0: 0.01 });
    let ideal = predict_along(&s, &cfg, &plan, ctx, 0, u, &mut ArcTrajectory::new(0, start, u));
    let model = ServoModel {
        limits: Some(Limits::P3DX),
        time_constant_s: Some(0.1),
    };
    let mut servo = ServoTrajectory::new(model, 0, start, u, u, 1_000_000);
    let p = predict_along(&s, &cfg, &plan, ctx, 0, u, &mut servo);
    assert_eq!(
        (ideal.reason, p.reason),
        (TriggerReason::Arrival, TriggerReason::Arrival)
    );
    // Ideal: at the switch circle, 19 m on at 1.2 m/s. Servo: where 1 m + the distance to
    // slow from 1.2 to K_v1·1 m = 0.1 m/s at 0.3 m/s² remains.
    assert!((to_seconds(ideal.next) - 19.0 / 1.2).abs() < 1e-5, "{ideal:?}");
    let braking = (1.2f64 * 1.2 - 0.1 * 0.1) / (2.0 * 0.3);
    let at = servo.at(p.next).pose;
    assert!(
        (distance(at, plan.start()) - (1.0 + braking)).abs() < 1e-5,
        "{at:?}"
    );
}

/// A plan of one constant segment, so that the scan restarts nowhere before the horizon.
fn one_arc(v_r: f64, w_r: f64) -> Plan {
    Plan::new(
        Pose::new(0.0, 0.0, 0.3),
        vec![stc_core::plan::Segment {
            duration: 100 * NANOS_PER_SECOND,
            velocity: Velocity::new(v_r, w_r),
        }],
    )
}

/// The first instant of the 1 ms grid after `t_k` where `fires` holds, by looking at
/// every grid point.
fn brute_force(t_k: Nanos, horizon: Nanos, mut fires: impl FnMut(Nanos) -> bool) -> Option<Nanos> {
    (1..)
        .map(|j| t_k + j * 1_000_000)
        .take_while(|t| *t < horizon)
        .find(|t| fires(*t))
}

fn assert_matches_brute_force(p: Prediction, t_k: Nanos, horizon: Nanos, first: Option<Nanos>) {
    match first {
        Some(t) => assert!(
            p.next > t - 1_000_000 && p.next <= t,
            "prediction {p:?}, brute force first fires at {t}"
        ),
        None => assert_eq!(p.next, horizon, "{p:?}: the brute force never fires"),
    }
    let _ = t_k;
}

fn new_rule(kind: u8, a: f64, b: f64, v0: f64) -> Rule {
    match kind % 3 {
        0 => Rule::Decay { sigma: a, v0 },
        1 => Rule::Iss {
            sigma: a,
            gamma: b,
            v0,
        },
        _ => Rule::Level {
            rho: 1.0 + 3.0 * a,
            v0,
        },
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(96))]
    /// Tracking a moving reference on exact arcs: the prediction is the first 1 ms grid
    /// point at which the rule's plainly evaluated condition holds (to the bisection's
    /// resolution below it), for every new rule.
    #[test]
    fn new_rules_predict_the_first_instant_of_a_brute_force_scan_on_arcs(
        kind in 0u8..3, a in 0.0..0.95f64, b in 0.0..0.05f64, v0 in 0.001..0.05f64,
        x in -2.0..2.0f64, y in -2.0..2.0f64, th in -PI..PI,
        dv in -0.3..0.3f64, dw in -0.5..0.5f64, w_r in -0.3..0.3f64,
    ) {
        let cfg = controller(Mode::Track);
        let plan = one_arc(0.3, w_r);
        let ctx = PhaseContext { phase: Phase::Tracking, reference_epoch: 0 };
        let start = Pose::new(x, y, th);
        let reference = ctx.reference(&plan, 0);
        let k = control_law(&cfg, ctx.phase, start, &reference);
        let u = Velocity::new(k.v + dv, k.w + dw);
        let rule = new_rule(kind, a, b, v0);
        let mut s = settings(rule);
        s.horizon = 15 * NANOS_PER_SECOND;
        let p = predict_next(&s, &cfg, &plan, ctx, 0, start, u);
        let cond = Condition::of(rule).unwrap();
        let v_k = lyapunov_and_rate_at(&cfg, ctx.phase, start, &reference, u).0;
        let first = brute_force(0, s.horizon, |t| {
            let pose = stc_core::kinematics::arc(start, u, to_seconds(t));
            cond.holds_plain(&cfg, &plan, ctx, v_k, t, pose, u)
        });
        assert_matches_brute_force(p, 0, s.horizon, first);
    }

    /// The same along the P3-DX model's motion (servo and limits, from a velocity other
    /// than the command's), approaching a target (with its arrival update) or tracking.
    #[test]
    fn new_rules_predict_the_first_instant_of_a_brute_force_scan_on_the_p3dx_model(
        kind in 0u8..4, a in 0.0..0.95f64, b in 0.0..0.05f64, v0 in 0.001..0.05f64,
        x in -4.0..4.0f64, y in -4.0..4.0f64, th in -PI..PI,
        v_start in -0.5..1.2f64, w_start in -1.0..1.0f64, approach in proptest::bool::ANY,
    ) {
        use stc_core::realism::{Limits, ServoModel};
        let model = ServoModel { limits: Some(Limits::P3DX), time_constant_s: Some(0.1) };
        let (cfg, plan, phase) = if approach {
            (controller(Mode::Supervised), Plan::fixed(Pose::new(0.0, 0.0, 0.0)), Phase::Approaching)
        } else {
            (controller(Mode::Track), one_arc(0.4, 0.2), Phase::Tracking)
        };
        let ctx = PhaseContext { phase, reference_epoch: 0 };
        let start = Pose::new(x, y, th);
        let reference = ctx.reference(&plan, 0);
        let u = model.command_target(control_law(&cfg, ctx.phase, start, &reference));
        // kind 3: rule (9) itself on the model.
        let rule = if kind == 3 { Rule::Lyapunov { v0 } } else { new_rule(kind, a, b, v0) };
        let mut s = settings(rule);
        s.horizon = 15 * NANOS_PER_SECOND;
        let velocity = Velocity::new(v_start, w_start);
        let mut motion = ServoTrajectory::new(model, 0, start, velocity, u, s.scan_step);
        let p = predict_along(&s, &cfg, &plan, ctx, 0, u, &mut motion);
        let cond = Condition::of(rule).unwrap();
        let v_k = lyapunov_and_rate_at(&cfg, ctx.phase, start, &reference, u).0;
        // The model stepped forward by hand, 1 ms at a time, and the arrival distance
        // (with the braking distance) checked as the prediction does.
        let limit = arrival_distance(&cfg);
        let braking = {
            let (v, v_end) = (u.v.abs(), cfg.approach.k_v1 * limit);
            if v > v_end { (v * v - v_end * v_end) / 0.6 } else { 0.0 }
        };
        let d0 = distance(plan.start(), start);
        let arrival = match phase {
            Phase::Approaching if d0 >= limit + braking => Some(limit + braking),
            Phase::Approaching if d0 >= limit => Some(limit),
            _ => None,
        };
        let mut state = [start.x, start.y, start.theta, v_start, w_start];
        let first = brute_force(0, s.horizon, |t| {
            state = model.step(state, u, 1e-3);
            let pose = Pose::new(state[0], state[1], stc_core::kinematics::wrap_angle(state[2]));
            arrival.is_some_and(|r| distance(plan.start(), pose) < r)
                || cond.holds_plain(&cfg, &plan, ctx, v_k, t, pose, u)
        });
        assert_matches_brute_force(p, 0, s.horizon, first);
    }

    /// The conditions the predictions evaluate (along walked arcs, with the law's rate
    /// recomputed) decide as their plain evaluation does, on random states and commands.
    #[test]
    fn new_conditions_decide_as_their_plain_evaluation(
        kind in 0u8..3, a in 0.0..0.95f64, b in 0.0..0.05f64, v0 in 0.001..0.5f64,
        x in -10.0..10.0f64, y in -10.0..10.0f64, th in -PI..PI,
        v in -2.0..2.0f64, w in -2.0..2.0f64, v_k in 0.0..5.0f64, tracking in proptest::bool::ANY,
    ) {
        let (cfg, plan, phase) = if tracking {
            (controller(Mode::Track), one_arc(0.3, 0.1), Phase::Tracking)
        } else {
            (controller(Mode::Approach), Plan::fixed(Pose::new(0.0, 0.0, 0.0)), Phase::Approaching)
        };
        let ctx = PhaseContext { phase, reference_epoch: 0 };
        let robot = Pose::new(x, y, th);
        let u = Velocity::new(v, w);
        let cond = Condition::of(new_rule(kind, a, b, v0)).unwrap();
        let m = Context { cfg: &cfg, ctx, u, v_k };
        proptest::prop_assert_eq!(
            cond.holds(&m, ArcPoint::of(robot), &ReferencePoint::of(ctx.reference(&plan, 2 * NANOS_PER_SECOND))),
            cond.holds_plain(&cfg, &plan, ctx, v_k, 2 * NANOS_PER_SECOND, robot, u)
        );
    }
}

/// A plan of several pieces (turns both ways, a stop, a straight), for the scans that
/// cross piece boundaries.
fn pieces() -> Plan {
    let segment = |seconds: i64, v: f64, w: f64| stc_core::plan::Segment {
        duration: seconds * NANOS_PER_SECOND,
        velocity: Velocity::new(v, w),
    };
    Plan::new(
        Pose::new(0.0, 0.0, 0.3),
        vec![
            segment(3, 0.3, 0.2),
            segment(2, 0.3, -0.4),
            segment(1, 0.0, 0.0),
            segment(4, 0.25, 0.0),
        ],
    )
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(192))]

    /// Skipping ahead where V provably stays below V0 predicts exactly what the full scan
    /// predicts, for the Lyapunov rule and the rules built on it, across piece boundaries.
    #[test]
    fn skipping_ahead_predicts_what_the_full_scan_predicts(
        kind in 0u8..4, a in 0.0..0.95f64, b in 0.0..0.05f64, v0 in 0.001..0.05f64,
        x in -1.0..1.0f64, y in -1.0..1.0f64, th in -PI..PI,
        dv in -0.3..0.3f64, dw in -0.5..0.5f64, t_k_ms in 0i64..9_000,
    ) {
        let cfg = controller(Mode::Track);
        let plan = pieces();
        let ctx = PhaseContext { phase: Phase::Tracking, reference_epoch: 0 };
        let t_k = t_k_ms * 1_000_000;
        let reference = ctx.reference(&plan, t_k);
        let start = Pose::new(reference.pose.x + x, reference.pose.y + y, th);
        let k = control_law(&cfg, ctx.phase, start, &reference);
        let u = Velocity::new(k.v + dv, k.w + dw);
        let rule = if kind == 3 { Rule::Lyapunov { v0 } } else { new_rule(kind, a, b, v0) };
        let mut s = settings(rule);
        s.horizon = 12 * NANOS_PER_SECOND;
        let condition = Condition::of(rule).unwrap();
        let predict = |skip: bool| {
            let mut motion = ArcTrajectory::new(t_k, start, u);
            self_triggered(&s, &cfg, &plan, ctx, t_k, u, condition, &mut motion, skip)
        };
        proptest::prop_assert_eq!(predict(true), predict(false));
    }
}

#[test]
fn a_robot_near_its_reference_is_quiet_for_a_long_time() {
    // On the reference with the law's command, V ≈ 0: the bound proves V below V0 = 0.01
    // for well over the 1 ms scan step; at V0 itself, not at all.
    let cfg = controller(Mode::Track);
    let plan = one_arc(0.3, 0.1);
    let ctx = PhaseContext {
        phase: Phase::Tracking,
        reference_epoch: 0,
    };
    let reference = ReferencePoint::of(ctx.reference(&plan, 0));
    let robot = ArcPoint::of(Pose::new(
        reference.state.pose.x + 0.01,
        reference.state.pose.y,
        0.3,
    ));
    let u = control_law(&cfg, ctx.phase, robot.pose, &reference.state);
    let quiet = QuietSkip::new(0.01, u).quiet_for(&cfg, robot, &reference, 10.0);
    assert!(quiet > 0.05, "{quiet}");
    let v = tracking_look(&cfg, robot, &reference).lyapunov();
    let at_level = QuietSkip::new(v, u).quiet_for(&cfg, robot, &reference, 10.0);
    assert_eq!(at_level, 0.0);
}
