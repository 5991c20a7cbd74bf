//! The approach/tracking supervisor, saturation and the reference walks.

use stc_core::kinematics::{Pose, Velocity};
use stc_core::laws::{ApproachGains, ReferencePoint, TrackingGains};
use stc_core::plan::{shapes, Plan};
use stc_core::supervisor::*;
use stc_core::Nanos;

/// The paper's gains and distances, in `mode`.
pub(super) fn controller(mode: Mode) -> ControllerConfig {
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
        command_limits: None,
    }
}

#[test]
fn supervisor_switches_once_inside_the_switch_distance() {
    let plan = shapes::line(Pose::new(0.0, 0.0, 0.0), 0.5, 10.0);
    let mut s = Supervisor::new(controller(Mode::Supervised));
    let far = s.decide(0, Pose::new(-5.0, 0.0, 0.0), &plan);
    assert_eq!(far.phase, Phase::Approaching);
    assert_eq!(far.switch_time, None);
    let near = s.decide(7, Pose::new(-0.9, 0.0, 0.0), &plan);
    assert_eq!(near.phase, Phase::Tracking);
    assert_eq!(near.switch_time, Some(7));
    // Far again: still tracking, switch time unchanged.
    let later = s.decide(9, Pose::new(-5.0, 0.0, 0.0), &plan);
    assert_eq!(later.phase, Phase::Tracking);
    assert_eq!(later.switch_time, Some(7));
    assert_eq!(later.context.reference_epoch, 7);
}

#[test]
fn track_mode_starts_tracking_with_reference_clock_at_zero() {
    let plan = shapes::line(Pose::new(0.0, 0.0, 0.0), 0.5, 10.0);
    let mut s = Supervisor::new(controller(Mode::Track));
    let d = s.decide(0, Pose::new(-5.0, 0.0, 0.0), &plan);
    assert_eq!(d.phase, Phase::Tracking);
    assert_eq!(d.switch_time, None);
    assert!(d.lyapunov_rate < 0.0);
}

#[test]
fn saturation_keeps_the_curvature_and_the_sign_of_the_approach_rate() {
    let limits = Velocity::new(1.2, 5.0);
    assert_eq!(
        saturate(Velocity::new(0.5, -1.0), limits),
        Velocity::new(0.5, -1.0)
    );
    let u = saturate(Velocity::new(-6.0, 3.0), limits);
    assert!((u.v + 1.2).abs() < 1e-15 && (u.w - 0.6).abs() < 1e-15, "{u:?}");
    let u = saturate(Velocity::new(1.0, 10.0), limits);
    assert!((u.w - 5.0).abs() < 1e-15 && (u.v - 0.5).abs() < 1e-15, "{u:?}");
    // A saturated approach command still decreases V, by the same factor.
    let mut c = controller(Mode::Approach);
    c.command_limits = Some(Velocity::new(0.3, 0.05));
    let plan = stc_core::plan::Plan::fixed(Pose::new(0.0, 0.0, 0.0));
    let robot = Pose::new(-30.0, 12.0, 2.0);
    let free = Supervisor::new(controller(Mode::Approach)).decide(0, robot, &plan);
    let capped = Supervisor::new(c).decide(0, robot, &plan);
    assert!(capped.u.v.abs() <= 0.3 + 1e-15 && capped.u.w.abs() <= 0.05 + 1e-15);
    let s = free.u.v / capped.u.v;
    assert!(s > 1.0 && (free.u.w / capped.u.w - s).abs() < 1e-9 * s);
    assert!(capped.lyapunov_rate < 0.0);
    assert!((free.lyapunov_rate / capped.lyapunov_rate - s).abs() < 1e-9 * s);
}

fn pieces() -> Plan {
    let segment = |ms: i64, v: f64, w: f64| stc_core::plan::Segment {
        duration: ms * 1_000_000,
        velocity: Velocity::new(v, w),
    };
    Plan::new(
        Pose::new(1.0, -1.0, 3.0),
        vec![
            segment(1_500, 0.3, 0.9),
            segment(700, 0.0, 0.0),
            segment(2_000, 0.4, -1.1),
        ],
    )
}

#[test]
fn the_exact_reference_is_the_phases_reference_bit_for_bit_in_any_order() {
    let plan = pieces();
    let ctx = PhaseContext {
        phase: Phase::Tracking,
        reference_epoch: 250_000_000,
    };
    let mut exact = ExactReference::new(&plan, ctx);
    // Forwards, backwards, across pieces, before and after the plan.
    let mut instants: Vec<Nanos> = (0..6_000).map(|i| i * 1_000_000 + 333).collect();
    instants.extend([4_000_000_000, 10, 2_000_000_007, -5, 9_999_999_999, 1_750_000_000]);
    for t in instants {
        assert_eq!(exact.at(t), ctx.reference(&plan, t), "at {t}");
    }
}

#[test]
fn the_walked_reference_stays_on_the_exact_one() {
    let plan = pieces();
    let ctx = PhaseContext {
        phase: Phase::Tracking,
        reference_epoch: 250_000_000,
    };
    let mut walk = ReferenceWalk::new(&plan, ctx);
    // Evenly spaced, with a change of spacing and a jump back.
    let mut instants: Vec<Nanos> = (0..5_000).map(|i| i * 1_000_000).collect();
    instants.extend((0..300).map(|i| 5_000_000_000 + i * 3_000_000));
    instants.extend((0..100).map(|i| 1_000_000_000 + i * 1_000_000));
    for t in instants {
        let w = walk.at(t);
        let e = ReferencePoint::of(ctx.reference(&plan, t));
        assert_eq!(w.state.velocity, e.state.velocity, "at {t}");
        let (dx, dy) = (w.state.pose.x - e.state.pose.x, w.state.pose.y - e.state.pose.y);
        assert!((dx * dx + dy * dy).sqrt() < 1e-9, "at {t}: {w:?} vs {e:?}");
        assert!((w.sin_theta - e.sin_theta).abs() < 1e-9 && (w.cos_theta - e.cos_theta).abs() < 1e-9);
        let dth = stc_core::kinematics::wrap_angle(w.state.pose.theta - e.state.pose.theta);
        assert!(dth.abs() < 1e-9, "at {t}");
    }
}

#[test]
fn phase_codes_round_trip() {
    for p in [Phase::Approaching, Phase::Tracking] {
        assert_eq!(Phase::from_code(p.code()), Some(p));
    }
    assert_eq!(Phase::from_code(7), None);
}
