//! The message contract's tests (ipc-types): topics, their names and QoS, the message enums,
//! finiteness and layout. The contracts themselves: [`contract`].

mod contract;

use ipc_types::{
    Command, ControlOutput, GroundTruthHeader, Header, LinkInfo, Measurement, Namespace, NamespaceError,
    PlanHeader, PlanSegmentWire, PoseSampleWire, PredictionMsg, RunCommand, RunControl, ServiceId,
    ServiceState, Status, StatusEvent, TopicId, ViewHeader, Wake, COUNT_SLOTS, MAX_PROCESSES,
};

#[test]
fn topic_indices_are_dense_and_fit_the_count_arrays() {
    for (i, t) in TopicId::ALL.iter().enumerate() {
        assert_eq!(t.index(), i);
        assert_eq!(TopicId::from_index(i), Some(*t));
    }
    assert_eq!(TopicId::from_index(TopicId::COUNT), None);
}

#[test]
fn service_names_are_namespaced() {
    let ns = Namespace::new("run-42", 3).unwrap();
    assert_eq!(
        TopicId::Measurement.service_name(&ns),
        "stc/run-42/robot3/measurement"
    );
    assert_eq!(
        TopicId::GroundTruth.service_name(&ns),
        "stc/run-42/robot3/ground_truth"
    );
    assert_eq!(TopicId::Status.service_name(&ns), "stc/run-42/run/status");
    assert_eq!(
        TopicId::RunControl.service_name(&ns.for_robot(7)),
        TopicId::RunControl.service_name(&ns)
    );
    let other = Namespace::new("run-43", 3).unwrap();
    for t in TopicId::ALL {
        assert_ne!(t.service_name(&ns), t.service_name(&other));
    }
}

#[test]
fn namespace_validation() {
    assert_eq!(Namespace::new("", 0), Err(NamespaceError::Empty));
    assert!(matches!(
        Namespace::new("a/b", 0),
        Err(NamespaceError::InvalidCharacter(_))
    ));
    assert!(matches!(
        Namespace::new("x".repeat(200), 0),
        Err(NamespaceError::TooLong)
    ));
    assert!(Namespace::new("2024-01-01_run.1", u32::MAX).is_ok());
}

#[test]
fn qos_never_drops() {
    for t in TopicId::ALL {
        let q = t.qos();
        if t == TopicId::View {
            // The live viewer's own topic drops the oldest frame and never waits.
            assert!(q.safe_overflow);
            assert_eq!(
                q.backpressure,
                iceoryx2::prelude::BackpressureStrategy::DiscardData
            );
            assert_eq!(q.initial_max_slice_len, ViewHeader::MAX_ITEMS);
            continue;
        }
        assert!(!q.safe_overflow, "{t}");
        assert_eq!(
            q.backpressure,
            iceoryx2::prelude::BackpressureStrategy::RetryUntilDelivered
        );
        assert!(q.subscriber_buffer >= 8);
        assert!(q.max_nodes >= 7);
        assert!(q.max_subscribers >= 3);
        // Every process of the run opens these two.
        if matches!(t, TopicId::Status | TopicId::RunControl) {
            assert!(q.max_nodes > MAX_PROCESSES, "{t}");
        }
    }
    assert_eq!(TopicId::Plan.qos().history, 1);
    assert_eq!(TopicId::Status.qos().history, 1);
    // The measurement in flight is handed to a restarted scheduler from the history.
    assert_eq!(TopicId::Measurement.qos().history, 1);
    assert_eq!(TopicId::Command.qos().history, 0);
    assert!(TopicId::GroundTruth.qos().initial_max_slice_len > 0);
}

#[test]
fn enums_round_trip_their_codes() {
    for s in ServiceId::ALL {
        assert_eq!(ServiceId::from_code(s.code()), Some(s));
    }
    assert_eq!(ServiceId::Monitor.name(), "monitor");
    assert_eq!(ServiceId::from_code(ServiceId::ALL.len() as u8), None);
    for s in ServiceId::ALL {
        assert_eq!(ServiceId::from_name(s.name()), Some(s));
    }
    for s in [ServiceState::Ready, ServiceState::Done, ServiceState::Failed] {
        assert_eq!(ServiceState::from_code(s.code()), Some(s));
    }
    for c in [
        RunCommand::Start,
        RunCommand::Stop,
        RunCommand::Rejoined,
        RunCommand::Finish,
    ] {
        assert_eq!(RunCommand::from_code(c.code()), Some(c));
    }
}

#[test]
fn finiteness_checks() {
    let mut m = Measurement {
        x: 1.0,
        ..Default::default()
    };
    assert!(m.is_finite());
    m.theta = f64::NAN;
    assert!(!m.is_finite());
    let c = Command {
        v: f64::INFINITY,
        ..Default::default()
    };
    assert!(!c.is_finite());
    let o = ControlOutput {
        lyapunov_rate: f64::NEG_INFINITY,
        ..Default::default()
    };
    assert!(!o.is_finite());
    assert!(Wake::default().is_finite());
    let p = PlanHeader {
        start_y: f64::NAN,
        ..Default::default()
    };
    assert!(!p.is_finite());
    assert!(!PlanSegmentWire {
        w: f64::NAN,
        ..Default::default()
    }
    .is_finite());
    assert!(!PoseSampleWire {
        x: f64::NAN,
        ..Default::default()
    }
    .is_finite());
}

#[test]
fn messages_are_fixed_size_and_start_with_the_header() {
    use core::mem::{offset_of, size_of};
    assert_eq!(offset_of!(Measurement, header), 0);
    assert_eq!(offset_of!(Command, header), 0);
    assert_eq!(offset_of!(Wake, header), 0);
    assert_eq!(offset_of!(ControlOutput, header), 0);
    assert_eq!(offset_of!(PredictionMsg, header), 0);
    assert_eq!(offset_of!(Status, header), 0);
    assert_eq!(offset_of!(RunControl, header), 0);
    assert_eq!(offset_of!(PlanHeader, header), 0);
    assert_eq!(offset_of!(GroundTruthHeader, header), 0);
    assert_eq!(offset_of!(ViewHeader, header), 0);
    assert_eq!(size_of::<Header>(), 16);
    // On the wireless link: the emulated channel's metadata included.
    assert_eq!(size_of::<LinkInfo>(), 32);
    assert_eq!(size_of::<Measurement>(), 104);
    assert_eq!(size_of::<Command>(), 96);
    assert_eq!(size_of::<PoseSampleWire>(), 32);
    assert_eq!(size_of::<PlanSegmentWire>(), 24);
    assert_eq!(
        size_of::<Status>(),
        16 + 8 + 2 * 8 * COUNT_SLOTS + 8 * StatusEvent::COUNT
    );
}
