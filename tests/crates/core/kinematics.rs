//! Unicycle kinematics: angle wrapping, the exact arc and its walk, against RK4.

use proptest::prelude::*;
use stc_core::kinematics::*;
use std::f64::consts::PI;

fn rk4_path(start: Pose, u: Velocity, tau: f64, steps: usize) -> Pose {
    let h = tau / steps as f64;
    (0..steps).fold(start, |p, _| rk4_step(p, h, |_, _| u))
}

fn pose_close(a: Pose, b: Pose, tol: f64) -> bool {
    (a.x - b.x).abs() < tol && (a.y - b.y).abs() < tol && wrap_angle(a.theta - b.theta).abs() < tol
}

#[test]
fn wrap_maps_into_half_open_interval() {
    assert_eq!(wrap_angle(PI), -PI);
    assert_eq!(wrap_angle(-PI), -PI);
    assert!((wrap_angle(3.0 * PI + 0.5) - (-PI + 0.5)).abs() < 1e-12);
    assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    for k in -20..20 {
        let a = wrap_angle(k as f64 * 0.77);
        assert!((-PI..PI).contains(&a), "{a}");
    }
}

#[test]
fn straight_line_and_quarter_circle() {
    let p = arc(Pose::new(1.0, 2.0, 0.0), Velocity::new(2.0, 0.0), 1.5);
    assert!(pose_close(p, Pose::new(4.0, 2.0, 0.0), 1e-15));
    // Quarter turn of radius 1 counter-clockwise from the origin heading +x.
    let q = arc(Pose::new(0.0, 0.0, 0.0), Velocity::new(PI / 2.0, PI / 2.0), 1.0);
    assert!(pose_close(q, Pose::new(1.0, 1.0, PI / 2.0), 1e-12), "{q:?}");
}

#[test]
fn arc_is_continuous_across_zero_turn_rate() {
    let start = Pose::new(0.3, -1.2, 0.7);
    let tau = 5.0;
    let mut previous: Option<Pose> = None;
    // Sweep w through zero, including the series/closed-form junction at |wτ| = 0.1.
    for i in -400..=400 {
        let w = i as f64 * 1e-4;
        let p = arc(start, Velocity::new(0.8, w), tau);
        if let Some(q) = previous {
            // Position moves by O(v τ² Δw), about 1e-3 here; no jump of any other size.
            assert!(
                (p.x - q.x).abs() < 2e-3 && (p.y - q.y).abs() < 2e-3,
                "jump at w={w}"
            );
        }
        previous = Some(p);
    }
    // Either side of the junction the two forms agree to rounding.
    let phi = 0.1;
    let below = arc_factors(phi * (1.0 - 1e-15));
    let above = arc_factors(phi);
    assert!((below.0 - above.0).abs() < 1e-14 && (below.1 - above.1).abs() < 1e-14);
    let tiny = arc(start, Velocity::new(0.8, 1e-300), tau);
    let zero = arc(start, Velocity::new(0.8, 0.0), tau);
    assert_eq!(tiny, zero);
}

proptest! {
    #[test]
    fn arc_walk_stays_on_the_exact_arc(
        x in -50.0..50.0f64, y in -50.0..50.0f64, th in -PI..PI,
        v in -2.0..2.0f64, w in -3.0..3.0f64, first in 0.0..1.0f64,
    ) {
        let start = Pose::new(x, y, th);
        let u = Velocity::new(v, w);
        let (s0, c0) = th.sin_cos();
        let step_ns: i64 = 1_000_000;
        let first_ns = (first * 1e9) as i64;
        let tau = |k: i64| (first_ns + k * step_ns) as f64 / 1e9;
        let mut walk = ArcWalk::new(start, s0, c0, u, tau(0), step_ns as f64 / 1e9);
        for k in 0..3000 {
            if k > 0 {
                walk.advance_to(tau(k));
            }
            let p = walk.point();
            let exact = arc(start, u, tau(k));
            prop_assert!(pose_close(p.pose, exact, 1e-11), "k {k}: {:?} vs {exact:?}", p.pose);
            prop_assert!((p.sin_theta - exact.theta.sin()).abs() < 1e-12);
            prop_assert!((p.cos_theta - exact.theta.cos()).abs() < 1e-12);
        }
    }

    #[test]
    fn exact_arc_matches_rk4_at_fine_steps(
        x in -50.0..50.0f64, y in -50.0..50.0f64, th in -PI..PI,
        v in -2.0..2.0f64, w in -3.0..3.0f64, tau in 0.0..10.0f64,
    ) {
        let start = Pose::new(x, y, th);
        let u = Velocity::new(v, w);
        let exact = arc(start, u, tau);
        let numeric = rk4_path(start, u, tau, 2000);
        prop_assert!(pose_close(exact, numeric, 1e-8), "{exact:?} vs {numeric:?}");
    }
}
