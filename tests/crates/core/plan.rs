//! Reference plans: shapes, pieces and their boundaries.

use stc_core::kinematics::{Pose, Velocity};
use stc_core::plan::*;
use stc_core::time::{to_seconds, Nanos, NANOS_PER_SECOND};
use std::f64::consts::PI;

#[test]
fn circle_returns_to_start_and_stops() {
    let start = Pose::new(0.0, 2.0, PI);
    let period = 2.0 * PI * 2.0 / 0.2;
    let plan = shapes::circle(start, 2.0, 0.2, true, period);
    let end = plan.state_at(plan.duration());
    assert!((end.pose.x - start.x).abs() < 1e-6 && (end.pose.y - start.y).abs() < 1e-6);
    assert_eq!(end.velocity, Velocity::ZERO);
    // A quarter of the way round (ccw from (0,2) heading π) it is at (−2, 0) heading −π/2.
    let q = plan.state_at((period / 4.0 * 1e9) as Nanos);
    assert!((q.pose.x + 2.0).abs() < 1e-6 && q.pose.y.abs() < 1e-6, "{q:?}");
}

#[test]
fn boundaries_and_pieces() {
    let plan = shapes::eight(Pose::new(0.0, 0.0, 0.0), 1.0, 0.5, 1, 2);
    assert_eq!(plan.segments().len(), 4);
    let b1 = plan.next_boundary_after(0).unwrap();
    assert_eq!(plan.next_boundary_after(b1 - 1), Some(b1));
    let b2 = plan.next_boundary_after(b1).unwrap();
    assert!(b2 > b1);
    assert_eq!(plan.next_boundary_after(plan.duration()), None);
    assert_eq!(plan.next_boundary_after(-5), Some(0));
    // The eight closes on itself.
    let end = plan.end();
    assert!(end.x.abs() < 1e-6 && end.y.abs() < 1e-6, "{end:?}");
    // Evaluating from the piece start equals state_at.
    let t = b1 + NANOS_PER_SECOND / 3;
    let (t0, s0) = plan.piece_at(t);
    let via_piece = stc_core::kinematics::arc(s0.pose, s0.velocity, to_seconds(t - t0));
    assert_eq!(via_piece, plan.state_at(t).pose);
}

#[test]
fn fixed_target_never_moves() {
    let plan = Plan::fixed(Pose::new(3.0, 4.0, 0.0));
    assert_eq!(
        plan.state_at(10 * NANOS_PER_SECOND).pose,
        Pose::new(3.0, 4.0, 0.0)
    );
    assert_eq!(plan.next_boundary_after(0), None);
}
