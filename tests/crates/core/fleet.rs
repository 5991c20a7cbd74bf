//! Fleets: replication of a scenario and validation of the `[fleet]` section.

use stc_core::fleet::*;
use stc_core::scenario::{preset, Scenario, ScenarioError};

#[test]
fn replication_places_each_robot_in_its_own_cell_and_perturbs_from_the_seed() {
    let s = preset("paper-experiment").unwrap();
    let fleet = s.replicate(Replication::new(5, 7)).unwrap();
    let spec = FleetSpec::from_scenario(&fleet).unwrap();
    assert_eq!(spec.len(), 5);
    // Robot 1 is in row 0, column 1: its offset is one cell.
    let cell = fleet.fleet.as_ref().unwrap().robots[1].offset.x;
    // The start is 20 m and 15 m from the eight: a cell twice as wide as that.
    assert!(cell >= 40.0, "{cell}");
    // 3 columns: robot 4 is in row 1, column 1.
    let p = spec.robots[4].plan.start();
    let p0 = s.compile().unwrap().plan.start();
    assert!((p.x - p0.x - cell).abs() < 1e-9 && (p.y - p0.y - cell).abs() < 1e-9);
    for (i, r) in spec.robots.iter().enumerate() {
        let o = fleet.fleet.as_ref().unwrap().robots[i].offset;
        let d = ((r.start.x - o.x - s.robot.start.x).powi(2) + (r.start.y - o.y - s.robot.start.y).powi(2))
            .sqrt();
        assert!(d <= 0.25 + 1e-9, "robot {i} moved {d} m");
        assert!((r.start.theta - s.robot.start.theta).abs() <= 0.1 + 1e-12);
        assert!((0..100_000_000).contains(&spec.first_samples[i]));
    }
    // Different robots, different perturbations; the same seed, the same fleet.
    assert_ne!(spec.robots[1].start, spec.robots[2].start);
    assert_eq!(fleet, s.replicate(Replication::new(5, 7)).unwrap());
    assert_ne!(fleet, s.replicate(Replication::new(5, 8)).unwrap());
    // The fleet survives its own TOML.
    let back = Scenario::from_toml(&fleet.to_toml()).unwrap();
    assert_eq!(FleetSpec::from_scenario(&back).unwrap(), spec);
}

#[test]
fn bad_fleets_are_refused_naming_the_key() {
    let s = preset("paper-reach").unwrap();
    fn key<T: std::fmt::Debug>(r: Result<T, ScenarioError>) -> String {
        match r {
            Err(ScenarioError::Invalid { key, .. }) => key,
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(key(s.replicate(Replication::new(0, 1))), "robots");
    assert_eq!(
        key(s.replicate(Replication::new(MAX_FLEET_ROBOTS + 1, 1))),
        "robots"
    );
    let mut fleet = s.replicate(Replication::new(3, 1)).unwrap();
    fleet.fleet.as_mut().unwrap().robots[2].id = 1;
    assert_eq!(key(FleetSpec::from_scenario(&fleet)), "fleet.robots[2].id");
    let mut fleet = s.replicate(Replication::new(3, 1)).unwrap();
    fleet.fleet.as_mut().unwrap().robots[1].trigger = Some("periodic:0".into());
    assert_eq!(key(FleetSpec::from_scenario(&fleet)), "fleet.robots[1].trigger");
    let mut fleet = s.replicate(Replication::new(3, 1)).unwrap();
    fleet.fleet.as_mut().unwrap().robots[0].first_sample_s = f64::NAN;
    assert_eq!(
        key(FleetSpec::from_scenario(&fleet)),
        "fleet.robots[0].first_sample_s"
    );
    let mut fleet = s.replicate(Replication::new(3, 1)).unwrap();
    fleet.medium.as_mut().unwrap().background = vec![stc_core::medium::BackgroundConfig {
        rate_hz: 1e6,
        payload_bytes: 1500,
    }];
    assert_eq!(key(FleetSpec::from_scenario(&fleet)), "medium.background");
    let mut channel = s.clone();
    channel.channel = Some(stc_core::channel::ChannelConfig {
        uplink: stc_core::channel::LinkConfig {
            delay_s: 0.001,
            jitter_s: 0.0,
            loss: stc_core::channel::Loss::None,
            duplicate_p: 0.0,
        },
        downlink: stc_core::channel::LinkConfig {
            delay_s: 0.001,
            jitter_s: 0.0,
            loss: stc_core::channel::Loss::None,
            duplicate_p: 0.0,
        },
        compensate_delay: false,
        seed: 0,
    });
    assert_eq!(key(channel.replicate(Replication::new(2, 1))), "channel");
    let mut p3dx = s.replicate(Replication::new(2, 1)).unwrap();
    p3dx.prediction = Some(stc_core::prediction::PredictionConfig {
        model: stc_core::prediction::ModelName::P3dx,
        ..Default::default()
    });
    assert_eq!(key(FleetSpec::from_scenario(&p3dx)), "prediction.model");
    p3dx.prediction.as_mut().unwrap().model = stc_core::prediction::ModelName::Unicycle;
    assert!(FleetSpec::from_scenario(&p3dx).is_ok());
}
