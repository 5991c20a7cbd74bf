//! The motion models the centre predicts with: the unicycle and the P3-DX servo.

use stc_core::kinematics::{arc, Pose, Velocity};
use stc_core::plant::Plant;
use stc_core::prediction::*;
use stc_core::trigger::predict_next;
use stc_core::RunSpec;

fn spec(extra: &str) -> RunSpec {
    let text = include_str!("../../../scenarios/p3dx-experiment.toml");
    stc_core::Scenario::from_toml(&format!("{text}{extra}"))
        .unwrap()
        .compile()
        .unwrap()
}

#[test]
fn the_servo_velocity_is_reconstructed_from_the_commands_exactly_as_the_plant_moves() {
    let mut s = spec("\n[prediction]\nmodel = \"p3dx\"\n");
    // The plant without its noise and disturbance: the model is then exact.
    let r = s.realism.as_mut().unwrap();
    r.odometry = None;
    r.disturbance = None;
    let mut plant = Plant::for_spec(&s);
    let mut p = Predictor::new(&s);
    let commands = [
        (0, Velocity::new(5.0, 0.0)),
        (3_200_456_789, Velocity::new(0.3, -2.0)),
        (3_900_000_000, Velocity::new(-1.0, 9.0)),
        (6_000_000_001, Velocity::ZERO),
    ];
    for (i, (t, u)) in commands.iter().enumerate() {
        p.command_applied(*u, *t);
        let until = commands.get(i + 1).map_or(8_000_000_000, |c| c.0);
        plant.hold(*u, until, 1_000_000, &mut Vec::new());
        let Plant::Realistic(real) = &plant else {
            panic!("a realistic plant")
        };
        assert_eq!(p.velocity_at(until), real.velocity(), "at {until}");
    }
    // And the pose: the same model, from the true pose and the reconstructed velocity.
    let (t0, pose0) = (plant.time(), plant.true_pose());
    let held = Velocity::new(0.8, 0.4);
    p.command_applied(held, t0);
    plant.hold(held, t0 + 500_000_000, 1_000_000, &mut Vec::new());
    let ahead = p.advance(pose0, held, t0, t0 + 500_000_000);
    let truth = plant.true_pose();
    assert_eq!((ahead.x, ahead.y), (truth.x, truth.y));
}

#[test]
fn the_unicycle_predictor_is_the_papers_model() {
    let s = stc_core::preset("paper-experiment").unwrap().compile().unwrap();
    let mut p = Predictor::new(&s);
    assert_eq!(p.model(), MotionModel::Unicycle);
    let u = Velocity::new(0.4, 0.2);
    p.command_applied(u, 1_000);
    assert_eq!(p.velocity_at(5_000_000_000), u);
    let m = Pose::new(1.0, 2.0, 0.5);
    assert_eq!(p.advance(m, u, 10, 10), m);
    assert_eq!(p.advance(m, u, 10, 7_000_010), arc(m, u, 0.007));
    let mut sup = stc_core::Supervisor::new(s.controller);
    let d = sup.decide(0, s.start, &s.plan);
    assert_eq!(
        p.predict(&s.trigger, &s.controller, &s.plan, d.context, 0, s.start, d.u),
        predict_next(&s.trigger, &s.controller, &s.plan, d.context, 0, s.start, d.u)
    );
}

#[test]
fn a_lagging_robot_is_predicted_to_lag() {
    let s = spec("\n[prediction]\nmodel = \"p3dx\"\n");
    assert!(matches!(s.prediction, MotionModel::P3dx(_)));
    let p = Predictor::new(&s);
    // At rest at t = 0 and told 1.2 m/s: after 1 s at most 0.3 m/s, 0.15 m travelled.
    let ahead = p.advance(
        Pose::new(0.0, 0.0, 0.0),
        Velocity::new(1.2, 0.0),
        0,
        1_000_000_000,
    );
    assert!((ahead.x - 0.15).abs() < 1e-9, "{ahead:?}");
    let v = p.velocity_at(0);
    assert_eq!(v, Velocity::ZERO);
}
