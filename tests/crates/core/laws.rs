//! The approach and tracking laws: their Lyapunov functions and held-input rates.

use proptest::prelude::*;
use stc_core::kinematics::{arc, Pose, Velocity};
use stc_core::laws::*;
use std::f64::consts::PI;

fn rel_close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-12)
}

const APPROACH: ApproachGains = ApproachGains {
    lambda: 0.01,
    k_v1: 0.1,
    k_w1: 0.1,
};
const TRACKING: TrackingGains = TrackingGains { k_v2: 0.8, k_w2: 0.1 };

#[test]
fn paper_reach_start_drives_backwards() {
    // Fig. 3: from (−10, 0, π) the target is straight behind: α = −π, v = −K_v1·d = −1 m/s.
    let e = error_coords(Pose::new(-10.0, 0.0, PI), Pose::new(0.0, 0.0, 0.0), 0.01);
    assert!((e.d - 10.0).abs() < 1e-12);
    let u = approach_control(&APPROACH, e, 0.01);
    assert!((u.v + 1.0).abs() < 1e-12, "{u:?}");
}

#[test]
fn approach_stops_inside_tolerance_and_alpha_is_zero_there() {
    let e = error_coords(Pose::new(0.005, 0.0, 1.0), Pose::new(0.0, 0.0, 0.0), 0.01);
    assert_eq!(e.alpha, 0.0);
    assert_eq!(approach_control(&APPROACH, e, 0.01), Velocity::ZERO);
    assert_eq!(approach_lyapunov_rate(&APPROACH, e, Velocity::ZERO), 0.0);
}

#[test]
fn tracking_on_a_stopped_reference_is_at_rest() {
    let reference = ReferenceState {
        pose: Pose::new(1.0, 1.0, 0.3),
        velocity: Velocity::ZERO,
    };
    let robot = Pose::new(1.0, 1.0, -2.0);
    assert_eq!(tracking_control(&TRACKING, robot, &reference), Velocity::ZERO);
    assert_eq!(tracking_lyapunov(&TRACKING, robot, &reference), 0.0);
}

#[test]
fn degenerate_tracking_state_has_v_two_and_zero_rate() {
    // d = 0, e_θ = π: the law drives backwards along the path and V stays at 2.
    let reference = ReferenceState {
        pose: Pose::new(0.0, 2.0, PI),
        velocity: Velocity::new(0.2, 0.1),
    };
    let robot = Pose::new(0.0, 2.0, 0.0);
    let u = tracking_control(&TRACKING, robot, &reference);
    let (v, rate) = tracking_lyapunov_and_rate(&TRACKING, robot, &reference, u);
    assert!((v - 2.0).abs() < 1e-12);
    assert!(rate.abs() < 1e-12);
}

fn approach_v_along(start: Pose, target: Pose, u: Velocity, tau: f64) -> f64 {
    approach_lyapunov(&APPROACH, error_coords(arc(start, u, tau), target, 0.0))
}

proptest! {
    #[test]
    fn approach_held_rate_is_derivative_of_v(
        x in -20.0..20.0f64, y in -20.0..20.0f64, th in -PI..PI,
        v in -2.0..2.0f64, w in -2.0..2.0f64,
    ) {
        let target = Pose::new(0.0, 0.0, 0.0);
        let robot = Pose::new(x, y, th);
        let e = error_coords(robot, target, 0.0);
        // Stay clear of the target and of α's wrap at ±π, where V is not differentiable.
        prop_assume!(e.d > 0.5 && e.alpha.abs() < PI - 0.05);
        let u = Velocity::new(v, w);
        let h = 1e-6;
        let fd = (approach_v_along(robot, target, u, h) - approach_v_along(robot, target, u, -h)) / (2.0 * h);
        let rate = approach_lyapunov_rate(&APPROACH, e, u);
        prop_assert!((fd - rate).abs() <= 1e-6 * (1.0 + rate.abs()), "fd {fd} rate {rate}");
    }

    #[test]
    fn approach_rate_under_the_law_is_eq_24(
        x in -200.0..200.0f64, y in -200.0..200.0f64, th in -PI..PI,
    ) {
        let e = error_coords(Pose::new(x, y, th), Pose::new(0.0, 0.0, 0.0), 0.0);
        prop_assume!(e.d > 0.01);
        let u = approach_control(&APPROACH, e, 0.0);
        let held = approach_lyapunov_rate(&APPROACH, e, u);
        let closed = approach_closed_loop_rate(&APPROACH, e);
        prop_assert!(rel_close(held, closed, 1e-9), "{held} vs {closed}");
        prop_assert!(closed <= 0.0);
    }

    #[test]
    fn tracking_held_rate_is_derivative_of_v(
        x in -5.0..5.0f64, y in -5.0..5.0f64, th in -PI..PI,
        rth in -PI..PI, vr in 0.0..1.0f64, wr in -1.0..1.0f64,
        v in -2.0..2.0f64, w in -2.0..2.0f64,
    ) {
        let robot = Pose::new(x, y, th);
        let reference = ReferenceState { pose: Pose::new(0.5, -0.3, rth), velocity: Velocity::new(vr, wr) };
        let u = Velocity::new(v, w);
        let v_at = |tau: f64| {
            let r = ReferenceState { pose: arc(reference.pose, reference.velocity, tau), velocity: reference.velocity };
            tracking_lyapunov(&TRACKING, arc(robot, u, tau), &r)
        };
        let geo = TrackingGeometry::new(&TRACKING, robot, &reference);
        prop_assume!(geo.v_md > 0.05);
        let h = 1e-6;
        let fd = (v_at(h) - v_at(-h)) / (2.0 * h);
        let (_, rate) = tracking_lyapunov_and_rate(&TRACKING, robot, &reference, u);
        prop_assert!((fd - rate).abs() <= 1e-5 * (1.0 + rate.abs()), "fd {fd} rate {rate}");
    }

    #[test]
    fn tracking_rate_under_the_law_is_eq_30(
        x in -50.0..50.0f64, y in -50.0..50.0f64, th in -PI..PI,
        rth in -PI..PI, vr in 0.0..1.0f64, wr in -1.0..1.0f64,
    ) {
        let robot = Pose::new(x, y, th);
        let reference = ReferenceState { pose: Pose::new(1.0, 2.0, rth), velocity: Velocity::new(vr, wr) };
        let geo = TrackingGeometry::new(&TRACKING, robot, &reference);
        prop_assume!(geo.v_md > 1e-3);
        let u = tracking_control(&TRACKING, robot, &reference);
        let (_, held) = tracking_lyapunov_and_rate(&TRACKING, robot, &reference, u);
        let e = error_coords(robot, reference.pose, 0.0);
        let closed = tracking_closed_loop_rate(&TRACKING, e, vr);
        // Both sides are sums of terms of size up to ~d²; compare relative to that scale.
        let scale = closed.abs().max(TRACKING.k_v2 * e.d * e.d).max(1e-12);
        prop_assert!((held - closed).abs() <= 1e-9 * scale, "{held} vs {closed}");
    }
}
