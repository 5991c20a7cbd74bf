//! The realistic plant: limits, servo, odometry and disturbance.

use stc_core::kinematics::{Pose, Velocity};
use stc_core::realism::*;

fn realism() -> PlantRealism {
    PlantRealism {
        limits: Some(Limits::P3DX),
        servo_time_constant_s: Some(0.1),
        ..Default::default()
    }
}

#[test]
fn limits_and_servo_shape_the_response() {
    let mut p = RealisticPlant::new(realism(), Pose::new(0.0, 0.0, 0.0), 1_000_000);
    let mut s = Vec::new();
    // Ask for 5 m/s: the servo accelerates at most 0.3 m/s², towards 1.2 m/s.
    p.hold(Velocity::new(5.0, 0.0), 1_000_000_000, 1_000_000, &mut s);
    assert_eq!(s.len(), 1000);
    assert!((p.velocity().v - 0.3).abs() < 1e-9, "{:?}", p.velocity());
    p.hold(Velocity::new(5.0, 0.0), 10_000_000_000, 1_000_000, &mut s);
    assert!(
        p.velocity().v <= 1.2 + 1e-12 && p.velocity().v > 1.19,
        "{:?}",
        p.velocity()
    );
    // Without odometry errors the robot measures where it is.
    assert_eq!(p.measured(), p.pose());
}

#[test]
fn ideal_settings_reproduce_the_exact_arc() {
    let cfg = PlantRealism::default();
    assert!(cfg.is_ideal());
    let mut p = RealisticPlant::new(cfg, Pose::new(1.0, 2.0, 0.3), 1_000_000);
    let u = Velocity::new(0.5, 0.2);
    p.hold(u, 3_000_000_000, 1_000_000, &mut Vec::new());
    let exact = stc_core::kinematics::arc(Pose::new(1.0, 2.0, 0.3), u, 3.0);
    assert!((p.pose().x - exact.x).abs() < 1e-9 && (p.pose().y - exact.y).abs() < 1e-9);
}

#[test]
fn odometry_drifts_and_runs_repeat_bit_for_bit() {
    let cfg = PlantRealism {
        odometry: Some(Odometry {
            position_sigma: 0.01,
            heading_sigma: 0.01,
            scale_error: 0.02,
            heading_drift: 0.01,
        }),
        disturbance: Some(Disturbance {
            v_max: 0.05,
            w_max: 0.05,
            period_s: 0.5,
        }),
        seed: 7,
        ..realism()
    };
    let run = || {
        let mut p = RealisticPlant::new(cfg, Pose::new(0.0, 0.0, 0.0), 1_000_000);
        p.hold(
            Velocity::new(1.0, 0.1),
            20_000_000_000,
            1_000_000,
            &mut Vec::new(),
        );
        (p.pose(), p.measured())
    };
    let (truth, measured) = run();
    let drift = ((truth.x - measured.x).powi(2) + (truth.y - measured.y).powi(2)).sqrt();
    assert!(drift > 0.01, "odometry should drift, got {drift}");
    assert_eq!(run(), (truth, measured));
}
