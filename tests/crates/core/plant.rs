//! The ideal and stepped plants: sampling grid and integrators.

use stc_core::kinematics::{Pose, Velocity};
use stc_core::plant::*;
use stc_core::Nanos;

#[test]
fn stepped_plants_converge_to_the_exact_arc_euler_at_first_order() {
    let (start, u) = (Pose::new(1.0, 2.0, 0.3), Velocity::new(0.5, 0.4));
    let exact = stc_core::kinematics::arc(start, u, 3.0);
    let err = |i: Integrator, step: Nanos| {
        let mut p = Plant::Stepped(SteppedPlant::new(start, step, i));
        p.hold(u, 3_000_000_000, 1_000_000_000, &mut Vec::new());
        let pose = p.true_pose();
        ((pose.x - exact.x).powi(2) + (pose.y - exact.y).powi(2)).sqrt()
    };
    let (e1, e2) = (
        err(Integrator::Euler, 100_000_000),
        err(Integrator::Euler, 50_000_000),
    );
    assert!(e1 > 1e-3 && (e1 / e2 - 2.0).abs() < 0.1, "{e1} {e2}");
    assert!(err(Integrator::Rk4, 100_000_000) < 1e-7);
    assert!(err(Integrator::Exact, 100_000_000) < 1e-12);
}

#[test]
fn samples_cover_the_half_open_interval_on_the_grid() {
    let mut plant = IdealPlant::new(Pose::new(0.0, 0.0, 0.0));
    let mut s = Vec::new();
    plant.hold(Velocity::new(1.0, 0.0), 2_500, 1_000, &mut s);
    assert_eq!(s.iter().map(|p| p.t).collect::<Vec<_>>(), vec![0, 1_000, 2_000]);
    s.clear();
    plant.hold(Velocity::new(1.0, 0.0), 4_000, 1_000, &mut s);
    assert_eq!(s.iter().map(|p| p.t).collect::<Vec<_>>(), vec![3_000]);
    assert!((plant.pose().x - 4e-6).abs() < 1e-18);
    assert_eq!(first_grid_point_at_or_after(0, 7), 0);
    assert_eq!(first_grid_point_at_or_after(8, 7), 14);
}
