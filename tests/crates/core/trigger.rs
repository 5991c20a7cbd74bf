//! The triggering rules: periodic grid, guards, predictions of rule (9), the bounded
//! evaluations of the approach rules.

use super::supervisor::controller;
use stc_core::kinematics::{ArcPoint, Pose, Velocity};
use stc_core::laws::{approach_control, approach_lyapunov, approach_lyapunov_rate, error_coords};
use stc_core::plan::Plan;
use stc_core::supervisor::{Mode, Phase, PhaseContext, Supervisor};
use stc_core::time::{to_seconds, Nanos, NANOS_PER_SECOND};
use stc_core::trigger::*;
use std::f64::consts::PI;

/// The rule's settings at the paper's steps (1 ms plant and scan, 1 µs bisection), 80 s.
pub(super) fn settings(rule: Rule) -> TriggerSettings {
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
fn late_samples_keep_the_periodic_grid() {
    let s = settings(Rule::Periodic { period: 10_000_000 });
    // Every sample 0.4 ms late: the next one is still due on the grid, not 10 ms after.
    let mut k = 0u64;
    let mut t = 0;
    while t < s.horizon {
        let p = next_on_grid(&s, 0, k, t + 400_000).unwrap();
        if p.next < s.horizon {
            assert_eq!(p.reason, TriggerReason::Period);
        } else {
            assert_eq!(
                p.reason,
                TriggerReason::Horizon,
                "the last one ends at the horizon"
            );
        }
        t = p.next;
        k += 1;
        if t < s.horizon {
            assert_eq!(t, k as Nanos * 10_000_000, "update {k}");
        }
    }
    assert_eq!(k, 8_000, "80 s at 10 ms");
    // A sample later than a whole period: the next one is due at once.
    assert_eq!(next_on_grid(&s, 0, 3, 55_000_000).unwrap().next, 55_000_001);
    // The continuous rule's period is the plant step; a self-triggered rule has no grid.
    assert_eq!(
        next_on_grid(&settings(Rule::Continuous), 0, 4, 4_300_000)
            .unwrap()
            .next,
        5_000_000
    );
    assert_eq!(
        next_on_grid(&settings(Rule::Lyapunov { v0: 0.01 }), 0, 4, 0),
        None
    );
    // On the grid it is exactly the prediction of lockstep.
    let cfg = controller(Mode::Approach);
    let plan = Plan::fixed(Pose::new(0.0, 0.0, 0.0));
    let start = Pose::new(-10.0, 0.0, PI);
    let d = Supervisor::new(cfg).decide(0, start, &plan);
    let t_k = 70_000_000;
    assert_eq!(
        next_on_grid(&s, 0, 7, t_k),
        Some(predict_next(&s, &cfg, &plan, d.context, t_k, start, d.u))
    );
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
    let cond = Condition::Lyapunov { v0: 0.01 };
    let holds = |t: Nanos| {
        let pose = stc_core::kinematics::arc(start, d.u, to_seconds(t));
        cond.holds_plain(&cfg, &plan, d.context, 0.0, t, pose, d.u)
    };
    assert!(holds(p.next) || p.reason == TriggerReason::Arrival);
    let mut t = 1_000;
    while t < p.next - 1_000 {
        assert!(!holds(t), "fires earlier at {t}");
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
        let reference = stc_core::laws::ReferenceState { pose: Pose::new(0.0, 0.0, 0.0), velocity: Velocity::ZERO };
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
        let reference = stc_core::laws::ReferenceState { pose: Pose::new(0.0, 0.0, 0.0), velocity: Velocity::ZERO };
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
fn the_servo_trajectory_is_the_same_at_an_instant_whatever_was_asked_before() {
    use stc_core::realism::{Limits, ServoModel};
    let model = ServoModel {
        limits: Some(Limits::P3DX),
        time_constant_s: Some(0.1),
    };
    let start = Pose::new(1.0, -2.0, 0.3);
    let (v0, u) = (Velocity::new(0.2, -0.5), Velocity::new(1.0, 0.8));
    let mut a = ServoTrajectory::new(model, 7, start, v0, u, 1_000_000);
    let mut b = ServoTrajectory::new(model, 7, start, v0, u, 1_000_000);
    let late = a.at(7 + 2_345_678_901);
    for t in [
        7 + 10,
        7 + 999_999,
        7 + 1_000_000,
        7 + 1_500_000_123,
        7 + 2_345_678_901,
    ] {
        let _ = b.at(t);
    }
    assert_eq!(b.at(7 + 2_345_678_901), late);
    assert_eq!(a.at(7), ArcPoint::of(Pose::new(1.0, -2.0, 0.3)));
    // Backwards after forwards: recomputed from the start, the same.
    let early = ServoTrajectory::new(model, 7, start, v0, u, 1_000_000).at(7 + 500_000_000);
    assert_eq!(a.at(7 + 500_000_000), early);
}

#[test]
fn reason_codes_round_trip() {
    for r in TriggerReason::ALL {
        assert_eq!(TriggerReason::from_code(r.code()), Some(r));
    }
    assert_eq!(TriggerReason::from_code(99), None);
}
