//! The fleet capacity search: sizes tried, bisection to the last passing size, refused limits.

use stc_core::{preset, Scenario};
use stc_experiments::capacity::{capacity_to_csv, capacity_to_text, fleet_capacity, Sweep};
use stc_experiments::ExperimentError;

fn scenario(rule: &str) -> Scenario {
    preset("paper-reach").unwrap().with_trigger(rule).unwrap()
}

#[test]
fn a_light_rule_passes_every_size_tried_and_the_table_shows_each() {
    let r = fleet_capacity(
        &scenario("lyapunov"),
        "lyapunov",
        &Sweep::Search { max_robots: 8 },
        1,
        &|_| {},
    )
    .unwrap();
    let sizes: Vec<u32> = r.points.iter().map(|p| p.robots).collect();
    assert_eq!(sizes, vec![1, 2, 4, 8]);
    assert_eq!((r.capacity, r.first_failure), (8, None));
    // One robot alone is its own baseline.
    assert_eq!(r.points[0].worst_ratio, 1.0);
    assert!(r.points.iter().all(|p| p.drops == 0 && p.within));
    let csv = capacity_to_csv(&r);
    assert_eq!(csv.lines().count(), 1 + 4);
    assert!(csv.lines().nth(1).unwrap().starts_with("paper-reach,lyapunov,1,"));
    assert!(capacity_to_text(&r).contains("capacity >= 8 robots"));
}

#[test]
fn a_fleet_that_loses_frames_fails_and_the_search_bisects_to_the_last_passing_size() {
    // One attempt per frame: the first collision loses a frame for good. A lone robot never
    // collides (its measurement and its command never contend); 100 Hz robots do.
    let mut s = scenario("periodic:0.01");
    s.medium = Some(stc_core::medium::DcfConfig {
        retry_limit: Some(1),
        ..Default::default()
    });
    let r = fleet_capacity(&s, "periodic:0.01", &Sweep::Search { max_robots: 64 }, 1, &|_| {}).unwrap();
    let fail = r
        .first_failure
        .expect("collisions must drop frames below 64 robots");
    assert_eq!(fail, r.capacity + 1, "bisected to adjacent sizes: {r:?}");
    let at = |n: u32| r.points.iter().find(|p| p.robots == n).unwrap();
    assert!(at(fail).drops > 0 && !at(fail).within);
    assert!(r.capacity >= 1 && at(r.capacity).within && at(r.capacity).drops == 0);
    assert!(at(fail).collision_probability > 0.0);
    assert_eq!(at(1).collision_probability, 0.0);
}

#[test]
fn a_list_is_evaluated_as_given_and_bad_limits_are_refused() {
    let s = scenario("periodic:0.1");
    let r = fleet_capacity(&s, "periodic:0.1", &Sweep::List(vec![1, 3]), 2, &|_| {}).unwrap();
    assert_eq!(r.points.len(), 2);
    assert_eq!(r.points[1].robots, 3);
    assert!(matches!(
        fleet_capacity(&s, "x", &Sweep::Search { max_robots: 0 }, 1, &|_| {}),
        Err(ExperimentError::Config(m)) if m.contains("--max-robots")
    ));
    assert!(matches!(
        fleet_capacity(&s, "x", &Sweep::Search { max_robots: u32::MAX }, 1, &|_| {}),
        Err(ExperimentError::Scenario(_))
    ));
}
