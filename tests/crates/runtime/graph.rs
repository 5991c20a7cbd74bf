//! The process graph of a run: its processes, who publishes what each reads, the viewer and
//! the hosts, and which processes may be restarted.

use ipc_types::{ServiceId, TopicId};
use stc_runtime::graph::{Ends, Graph, Host, Presence, RobotIds, RunShape, SERVICES};

fn shape(robots: u32) -> RunShape {
    RunShape {
        robots,
        channel: false,
        medium: false,
        live: false,
        host: None,
        robot_ids: None,
    }
}

#[test]
fn a_run_has_one_plant_per_robot_and_one_of_everything_else() {
    let g = Graph::for_run(shape(1));
    assert_eq!(
        g.names(),
        ["trajectory", "plant", "scheduler", "controller", "monitor"]
    );
    let fleet = Graph::for_run(shape(3));
    assert_eq!(fleet.processes.len(), 7);
    assert_eq!(
        fleet
            .processes
            .iter()
            .filter(|p| p.service() == ServiceId::Plant)
            .map(|p| (p.name(&fleet.shape), p.robots))
            .collect::<Vec<_>>(),
        [
            ("plant-0".to_string(), (0, 1)),
            ("plant-1".to_string(), (1, 2)),
            ("plant-2".to_string(), (2, 3))
        ]
    );
    assert_eq!(fleet.find(ServiceId::Scheduler, 0).unwrap().robots, (0, 3));
}

#[test]
fn every_subscribed_topic_has_a_publisher_and_every_published_one_a_reader() {
    for (robots, medium) in [(1, false), (4, false), (1, true), (4, true)] {
        let g = Graph::for_run(RunShape {
            medium,
            ..shape(robots)
        });
        for p in &g.processes {
            for input in g.inputs_of(p) {
                // Status is published by every process's runner.
                if input.topic == TopicId::Status {
                    continue;
                }
                for r in p.robots() {
                    assert!(
                        g.publishers_of(input.topic, r).count() == 1,
                        "{} reads {} of robot {r}",
                        p.name(&g.shape),
                        input.topic
                    );
                }
            }
            for topic in p.spec.outputs {
                // Read in this run, or only by a service this run does not have (the
                // runner then does not open it).
                assert!(
                    g.reads(*topic)
                        || SERVICES
                            .iter()
                            .filter(|s| s.inputs.iter().any(|i| i.topic == *topic))
                            .all(|s| s.presence == Presence::Live),
                    "nobody reads {topic}"
                );
            }
        }
    }
}

#[test]
fn a_watched_run_has_the_viewer_as_an_observer() {
    let plain = Graph::for_run(shape(2));
    assert!(plain.find(ServiceId::Viewer, 0).is_none());
    assert!(!plain.reads(TopicId::View));
    let live = Graph::for_run(RunShape {
        live: true,
        ..shape(2)
    });
    let viewer = live.find(ServiceId::Viewer, 0).expect("a viewer");
    assert!(viewer.observer());
    assert_eq!(viewer.robots, (0, 2));
    assert!(live.reads(TopicId::View));
    // The monitor publishes every robot's view; the viewer reads nothing of the loop's.
    assert_eq!(live.publishers_of(TopicId::View, 1).count(), 1);
    assert!(viewer.spec.inputs.iter().all(|i| i.topic == TopicId::View));
    // The record lists the same processes with or without it.
    let names = |g: &Graph| g.recorded().map(|p| p.name(&g.shape)).collect::<Vec<_>>();
    assert_eq!(names(&plain), names(&live));
    assert_eq!(live.processes.len(), plain.processes.len() + 1);
}

#[test]
fn a_robot_host_of_some_robots_runs_their_plants_and_a_bridge_for_them() {
    let ids: RobotIds = "1-2".parse().unwrap();
    assert_eq!((ids.first, ids.last, ids.to_string()), (1, 2, "1-2".to_string()));
    assert_eq!("3".parse::<RobotIds>().unwrap().range(), (3, 4));
    for bad in ["", "x", "2-1", "-1", "1-", "1-2-3"] {
        assert!(bad.parse::<RobotIds>().is_err(), "{bad:?}");
    }
    let robot = RunShape {
        host: Some(Host::Robot),
        robot_ids: Some(ids),
        ..shape(4)
    };
    let g = Graph::for_run(robot);
    let local: Vec<String> = g.local().map(|p| p.name(&g.shape)).collect();
    assert_eq!(local, ["plant-1", "plant-2", "bridge"]);
    assert_eq!(g.find(ServiceId::Bridge, 0).unwrap().robots, (1, 3));
    // Every input of this host's processes has its publisher on this host.
    for p in g.local() {
        for input in g.inputs_of(p).filter(|i| i.topic != TopicId::Status) {
            for r in p.robots() {
                assert_eq!(
                    g.publishers_of(input.topic, r)
                        .filter(|q| q.local(&g.shape))
                        .count(),
                    1,
                    "{} reads {} of robot {r}",
                    p.name(&g.shape),
                    input.topic
                );
            }
        }
    }
    // The centre's graph is the same whichever robot hosts serve the robots.
    let centre = RunShape {
        host: Some(Host::Centre),
        ..shape(4)
    };
    let c = Graph::for_run(centre);
    assert_eq!(c.find(ServiceId::Bridge, 0).unwrap().robots, (0, 4));
    assert_eq!(c.local().filter(|p| p.service() == ServiceId::Plant).count(), 0);
}

#[test]
fn restarts_follow_the_declaration() {
    let plain = shape(1);
    let channel = RunShape {
        channel: true,
        ..plain
    };
    let g = Graph::for_run(plain);
    let p = |s| g.find(s, 0).unwrap();
    assert!(p(ServiceId::Controller).restartable(&plain).is_ok());
    assert!(p(ServiceId::Trajectory).restartable(&plain).is_ok());
    assert!(p(ServiceId::Scheduler).restartable(&plain).is_ok());
    assert!(p(ServiceId::Scheduler).restartable(&channel).is_err());
    assert!(p(ServiceId::Plant)
        .restartable(&plain)
        .unwrap_err()
        .contains("the plant is the robot"));
    assert!(p(ServiceId::Monitor).restartable(&plain).is_err());
    // One process ends the loop, one the run.
    assert_eq!(g.processes.iter().filter(|p| p.spec.ends == Ends::Run).count(), 1);
}
