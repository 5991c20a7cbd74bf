//! Scenarios and presets: TOML, trigger arguments, the prediction section.

use stc_core::scenario::*;
use stc_core::trigger::Rule;

#[test]
fn presets_compile_and_round_trip_through_toml() {
    for name in PRESET_NAMES {
        let s = preset(name).unwrap();
        s.compile().unwrap();
        let back = Scenario::from_toml(&s.to_toml()).unwrap();
        assert_eq!(back, s, "{name}");
    }
    assert!(matches!(preset("nope"), Err(ScenarioError::UnknownPreset(_))));
}

#[test]
fn unknown_keys_are_rejected_with_their_name() {
    let mut text = preset("paper-reach").unwrap().to_toml();
    text = text.replace("[trigger]", "[trigger]\nbogus_key = 1");
    match Scenario::from_toml(&text) {
        Err(ScenarioError::Parse(msg)) => assert!(msg.contains("bogus_key"), "{msg}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn trigger_argument_parsing() {
    let s = preset("paper-reach").unwrap();
    assert_eq!(
        s.clone().with_trigger("periodic:0.1").unwrap().rule().unwrap(),
        Rule::Periodic { period: 100_000_000 }
    );
    assert_eq!(
        s.clone().with_trigger("lyapunov:0.5").unwrap().rule().unwrap(),
        Rule::Lyapunov { v0: 0.5 }
    );
    assert_eq!(
        s.clone().with_trigger("error:0.25").unwrap().rule().unwrap(),
        Rule::MeasurementError { threshold: 0.25 }
    );
    assert_eq!(
        s.clone().with_trigger("continuous").unwrap().rule().unwrap(),
        Rule::Continuous
    );
    for bad in ["periodic", "periodic:x", "sometimes", "error:", "continuous:3"] {
        assert!(
            matches!(s.clone().with_trigger(bad), Err(ScenarioError::Trigger(_))),
            "{bad}"
        );
    }
    assert!(matches!(
        s.clone().with_trigger("periodic:-1"),
        Err(ScenarioError::Invalid { .. })
    ));
    // The rules built on rule (9), with their parameters; V0 kept unless given.
    assert_eq!(
        s.clone().with_trigger("decay:0.5").unwrap().rule().unwrap(),
        Rule::Decay { sigma: 0.5, v0: 0.01 }
    );
    assert_eq!(
        s.clone()
            .with_trigger("iss:0.8:0.01:0.05")
            .unwrap()
            .rule()
            .unwrap(),
        Rule::Iss {
            sigma: 0.8,
            gamma: 0.01,
            v0: 0.05
        }
    );
    assert_eq!(
        s.clone().with_trigger("level:2:0.02").unwrap().rule().unwrap(),
        Rule::Level { rho: 2.0, v0: 0.02 }
    );
    for bad in ["decay", "iss:0.5", "level", "decay:0.5:0.1:3", "iss:a:b"] {
        assert!(
            matches!(s.clone().with_trigger(bad), Err(ScenarioError::Trigger(_))),
            "{bad}"
        );
    }
    for (bad, key) in [
        ("decay:1", "trigger.sigma"),
        ("decay:-0.1", "trigger.sigma"),
        ("iss:0.5:-1", "trigger.gamma"),
        ("level:0.5", "trigger.rho"),
        ("decay:0.5:0", "trigger.v0"),
    ] {
        match s.clone().with_trigger(bad) {
            Err(ScenarioError::Invalid { key: k, .. }) => assert_eq!(k, key, "{bad}"),
            other => panic!("{bad}: {other:?}"),
        }
    }
    // Every rule written back into a scenario (and as an argument) gives itself back.
    for arg in [
        "continuous",
        "periodic:0.25",
        "lyapunov:0.3",
        "error:0.5",
        "decay:0.2:0.05",
        "iss:0.8:0.01:0.01",
        "level:3:0.1",
    ] {
        let rule = s.clone().with_trigger(arg).unwrap().rule().unwrap();
        let mut back = s.clone();
        back.trigger.set_rule(rule);
        assert_eq!(back.rule().unwrap(), rule, "{arg}");
        assert_eq!(
            s.clone().with_trigger(&rule.argument()).unwrap().rule().unwrap(),
            rule,
            "{arg}"
        );
        let toml = back.to_toml();
        assert_eq!(Scenario::from_toml(&toml).unwrap().rule().unwrap(), rule, "{arg}");
    }
}

#[test]
fn the_prediction_section_selects_the_model_and_saturates_the_commands() {
    let base = include_str!("../../../scenarios/p3dx-experiment.toml");
    let with = |extra: &str| Scenario::from_toml(&format!("{base}\n[prediction]\n{extra}"));
    let plain = Scenario::from_toml(base).unwrap().compile().unwrap();
    assert_eq!(plain.prediction, stc_core::prediction::MotionModel::Unicycle);
    assert_eq!(plain.controller.command_limits, None);
    let p = with("model = \"p3dx\"\n").unwrap().compile().unwrap();
    match p.prediction {
        stc_core::prediction::MotionModel::P3dx(m) => {
            assert_eq!(m.limits, Some(stc_core::realism::Limits::P3DX));
            assert_eq!(m.time_constant_s, Some(0.1));
        }
        other => panic!("{other:?}"),
    }
    let l = stc_core::realism::Limits::P3DX;
    assert_eq!(
        p.controller.command_limits,
        Some(stc_core::kinematics::Velocity::new(l.v_max, l.w_max))
    );
    // The controller then never asks for more than the robot can do.
    let d = stc_core::Supervisor::new(p.controller).decide(0, p.start, &p.plan);
    assert!((d.u.v - 1.2).abs() < 1e-12 && d.u.w.abs() <= l.w_max, "{:?}", d.u);
    let unsaturated = with("model = \"p3dx\"\nsaturate_command = false\n")
        .unwrap()
        .compile()
        .unwrap();
    assert_eq!(unsaturated.controller.command_limits, None);
    // Its own figures override the plant's.
    let own = with("model = \"p3dx\"\nservo_time_constant_s = 0.2\n")
        .unwrap()
        .compile()
        .unwrap();
    assert!(
        matches!(own.prediction, stc_core::prediction::MotionModel::P3dx(m) if m.time_constant_s == Some(0.2))
    );
    // Refused: figures with the unicycle, a bad figure, nothing to model with.
    for (extra, key) in [
        (
            "model = \"unicycle\"\nservo_time_constant_s = 0.1\n",
            "prediction.model",
        ),
        (
            "model = \"p3dx\"\nservo_time_constant_s = -1.0\n",
            "prediction.servo_time_constant_s",
        ),
    ] {
        match with(extra) {
            Err(ScenarioError::Invalid { key: k, .. }) => assert_eq!(k, key, "{extra}"),
            other => panic!("{extra}: {other:?}"),
        }
    }
    let ideal = preset("paper-reach").unwrap().to_toml();
    match Scenario::from_toml(&format!("{ideal}\n[prediction]\nmodel = \"p3dx\"\n")) {
        Err(ScenarioError::Invalid { key, .. }) => assert_eq!(key, "prediction.model"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        with("model = \"p3dx\"\nbogus = 1\n"),
        Err(ScenarioError::Parse(msg)) if msg.contains("bogus")
    ));
}
