//! The contracts of the messages: the emulated link's sequences and instants, view frames,
//! held commands, controller outputs, and plans that overflow.

use ipc_types::contract::{
    plan_from_wire, ControlOutputError, LinkError, LinkEvent, LinkReceiver, PlanWireError,
};
use ipc_types::messages::{
    ControlOutput, LinkInfo, Measurement, PlanHeader, PlanSegmentWire, ViewHeader, ViewItem,
};
use ipc_types::SliceContract;
use stc_core::supervisor::Phase;
use stc_core::Velocity;

fn output() -> ControlOutput {
    ControlOutput {
        update_index: 3,
        v: 0.1,
        w: -0.2,
        lyapunov: 1.0,
        lyapunov_rate: -0.5,
        phase: 1,
        has_switch: 1,
        switch_time_ns: 7,
        reference_epoch_ns: 7,
        ..Default::default()
    }
}

fn sent(seq: u64, send: i64, arrival: Option<i64>) -> LinkInfo {
    LinkInfo {
        link_seq: seq,
        send_ns: send,
        arrival_ns: arrival.unwrap_or(LinkInfo::NEVER),
        attempt: 0,
        delivered: arrival.is_some() as u8,
        duplicate: 0,
    }
}

#[test]
fn link_sequences_and_instants_are_validated() {
    let mut r = LinkReceiver::new(7);
    assert_eq!(r.check(&LinkInfo::default()), Err(LinkError::NotOnChannel));
    // The first transmission is number 1.
    assert!(matches!(
        r.check(&sent(2, 0, Some(5))),
        Err(LinkError::UnknownSequence { expected: 1, got: 2 })
    ));
    assert_eq!(r.accept(&sent(1, 0, Some(5))), Ok(LinkEvent::Delivered));
    let dup = LinkInfo {
        duplicate: 1,
        ..sent(1, 0, Some(5))
    };
    assert_eq!(r.check(&dup), Ok(LinkEvent::Duplicate));
    // A duplicate that differs from what it copies.
    assert_eq!(
        r.check(&LinkInfo { arrival_ns: 6, ..dup }),
        Err(LinkError::BadDuplicate(1))
    );
    assert_eq!(r.accept(&dup), Ok(LinkEvent::Duplicate));
    // A third copy.
    assert_eq!(r.check(&dup), Err(LinkError::BadDuplicate(1)));
    // A gap, a step back, a duplicate of an unknown transmission.
    assert!(matches!(
        r.check(&sent(3, 10, Some(15))),
        Err(LinkError::UnknownSequence { expected: 2, got: 3 })
    ));
    assert!(matches!(
        r.check(&sent(1, 10, Some(15))),
        Err(LinkError::UnknownSequence { .. })
    ));
    assert!(matches!(
        r.check(&LinkInfo {
            duplicate: 1,
            ..sent(2, 10, Some(15))
        }),
        Err(LinkError::UnknownSequence { .. })
    ));
    // Time going backwards.
    assert!(matches!(
        r.check(&sent(2, -1, Some(0))),
        Err(LinkError::TimeBackwards { last: 0, got: -1, .. })
    ));
    // Arrivals: before the send, beyond the largest delay, a lost one that arrives.
    for bad in [
        sent(2, 10, Some(9)),
        sent(2, 10, Some(18)),
        LinkInfo {
            arrival_ns: 12,
            ..sent(2, 10, None)
        },
    ] {
        assert!(
            matches!(r.check(&bad), Err(LinkError::BadArrival { .. })),
            "{bad:?}"
        );
    }
    assert!(matches!(
        r.check(&LinkInfo {
            delivered: 2,
            ..sent(2, 10, Some(12))
        }),
        Err(LinkError::BadFlag {
            field: "delivered",
            value: 2
        })
    ));
    assert_eq!(
        r.check(&LinkInfo {
            duplicate: 1,
            ..sent(2, 10, None)
        }),
        Err(LinkError::LostDuplicate(2))
    );
    // None of the refusals changed the receiver.
    assert_eq!(r.last(), Some(&sent(1, 0, Some(5))));
    assert_eq!(r.accept(&sent(2, 10, None)), Ok(LinkEvent::Lost));
    assert_eq!(r.accept(&sent(3, 10, Some(17))), Ok(LinkEvent::Delivered));
}

#[test]
fn view_frames_are_validated() {
    let item = |kind: u8| ViewItem {
        t_ns: 5,
        x: 1.0,
        kind,
        ..Default::default()
    };
    let items = [item(0), item(1)];
    let header = ViewHeader {
        updates: 1,
        d_samples: 3,
        d_rms_m: 0.5,
        item_count: 2,
        ..Default::default()
    };
    assert_eq!(SliceContract::check(&header, &items), Ok(()));
    let refused = |h: ViewHeader, items: &[ViewItem]| SliceContract::check(&h, items).is_err();
    assert!(refused(header, &items[..1]), "item count");
    assert!(refused(
        ViewHeader {
            final_frame: 2,
            ..header
        },
        &items
    ));
    assert!(refused(
        ViewHeader {
            d_rms_m: f64::NAN,
            ..header
        },
        &items
    ));
    assert!(refused(
        ViewHeader {
            d_rms_m: -1.0,
            ..header
        },
        &items
    ));
    assert!(
        refused(
            ViewHeader {
                d_samples: 0,
                ..header
            },
            &items
        ),
        "a distance over no sample"
    );
    assert!(refused(
        ViewHeader {
            accesses_per_s: -1.0,
            ..header
        },
        &items
    ));
    assert!(refused(header, &[item(0), item(7)]), "unknown kind");
    assert!(refused(
        header,
        &[
            item(0),
            ViewItem {
                ref_y: f64::INFINITY,
                ..item(0)
            }
        ]
    ));
    assert!(refused(header, &[item(0), ViewItem { t_ns: -1, ..item(0) }]));
    let many = vec![item(0); ViewHeader::MAX_ITEMS + 1];
    assert!(refused(
        ViewHeader {
            item_count: many.len() as u32,
            ..header
        },
        &many
    ));
}

#[test]
fn measurements_carry_a_finite_held_command() {
    let m = Measurement {
        held_v: 0.5,
        held_w: -0.1,
        ..Default::default()
    };
    assert!(m.is_finite());
    assert_eq!(m.held(), Velocity::new(0.5, -0.1));
    assert!(!Measurement {
        held_w: f64::NAN,
        ..m
    }
    .is_finite());
}

#[test]
fn control_outputs_are_validated() {
    let ctx = output().validate().unwrap();
    assert_eq!((ctx.phase, ctx.reference_epoch), (Phase::Tracking, 7));
    let with = |f: fn(&mut ControlOutput)| {
        let mut o = output();
        f(&mut o);
        o.validate()
    };
    assert_eq!(
        with(|o| o.lyapunov = f64::NAN),
        Err(ControlOutputError::NotFinite)
    );
    assert_eq!(with(|o| o.phase = 7), Err(ControlOutputError::BadPhase(7)));
    assert!(matches!(
        with(|o| o.stopped = 2),
        Err(ControlOutputError::BadFlag {
            field: "stopped",
            value: 2
        })
    ));
    assert!(matches!(
        with(|o| o.reference_epoch_ns = 8),
        Err(ControlOutputError::BadEpoch { .. })
    ));
    assert!(matches!(
        with(|o| (o.switch_time_ns, o.reference_epoch_ns) = (i64::MIN, i64::MIN)),
        Err(ControlOutputError::BadEpoch { .. })
    ));
    // Before a switch the reference clock starts at 0.
    assert!(with(|o| (o.has_switch, o.switch_time_ns, o.reference_epoch_ns) = (0, 0, 0)).is_ok());
    assert!(matches!(
        with(|o| (o.has_switch, o.switch_time_ns) = (0, 0)),
        Err(ControlOutputError::BadEpoch { .. })
    ));
}

#[test]
fn plans_whose_durations_or_path_overflow_are_refused() {
    let header = |n| PlanHeader {
        segment_count: n,
        ..Default::default()
    };
    let seg = |duration_ns, v| PlanSegmentWire {
        duration_ns,
        v,
        w: 0.0,
    };
    assert_eq!(
        plan_from_wire(&header(2), &[seg(i64::MAX, 0.0), seg(1, 0.0)]),
        Err(PlanWireError::TooLong(1))
    );
    assert_eq!(
        plan_from_wire(&header(2), &[seg(1_000_000_000_000, 1e306), seg(1, 0.0)]),
        Err(PlanWireError::PathNotFinite)
    );
    assert!(plan_from_wire(&header(2), &[seg(i64::MAX - 1, 0.0), seg(1, 0.0)]).is_ok());
}
