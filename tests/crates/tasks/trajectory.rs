//! Property tests of the plan's wire format: [`plan_from_wire`] never panics on any header
//! and slice, refuses what is invalid, and what it accepts is a plan that travels back to the
//! same message; [`TrajectoryLogic::revise`] refuses plans the receivers would refuse and then
//! changes nothing. Then examples: versions, revisions and plans refused.

use ipc_types::contract::plan_from_wire;
use ipc_types::convert::plan_to_wire;
use ipc_types::messages::{Header, PlanHeader, PlanSegmentWire};
use proptest::prelude::*;

use super::{wild_f64, wild_time};
use stc_core::plan::Segment;
use stc_core::{Plan, Pose, Velocity};
use stc_tasks::trajectory::TrajectoryLogic;

/// A duration: the halves of `i64::MAX` whose sum overflows, the shortest, and any plausible.
fn wild_duration() -> impl Strategy<Value = i64> {
    wild_time(prop_oneof![
        Just(i64::MAX / 2 + 1),
        Just(1i64),
        1..100_000_000_000i64
    ])
}

fn wild_segment() -> impl Strategy<Value = PlanSegmentWire> {
    (wild_duration(), wild_f64(-5.0..5.0), wild_f64(-5.0..5.0))
        .prop_map(|(duration_ns, v, w)| PlanSegmentWire { duration_ns, v, w })
}

fn wild_header() -> impl Strategy<Value = PlanHeader> {
    (
        any::<i64>(),
        any::<u64>(),
        any::<u64>(),
        [wild_f64(-5.0..5.0), wild_f64(-5.0..5.0), wild_f64(-5.0..5.0)],
        prop_oneof![0..8u32, any::<u32>()],
    )
        .prop_map(|(t_ns, seq, version, [x, y, theta], segment_count)| PlanHeader {
            header: Header { t_ns, seq },
            version,
            start_x: x,
            start_y: y,
            start_theta: theta,
            segment_count,
        })
}

/// A segment a scenario could produce: positive duration, moderate velocities.
fn sane_segment() -> impl Strategy<Value = PlanSegmentWire> {
    (1..100_000_000_000i64, -2.0..2.0f64, -2.0..2.0f64).prop_map(|(duration_ns, v, w)| PlanSegmentWire {
        duration_ns,
        v,
        w,
    })
}

/// Segments, some of them arbitrary.
fn segments() -> impl Strategy<Value = Vec<PlanSegmentWire>> {
    proptest::collection::vec(prop_oneof![3 => sane_segment(), 1 => wild_segment()], 0..8)
}

/// A plan built directly (as a caller of `revise` could), skipping segment lists whose total
/// duration overflows: `Plan::new` itself adds them up unchecked (a core matter).
fn direct_plan(start: [f64; 3], segs: &[PlanSegmentWire]) -> Option<Plan> {
    segs.iter().try_fold(0i64, |t, s| t.checked_add(s.duration_ns))?;
    Some(Plan::new(
        Pose::new(start[0], start[1], start[2]),
        segs.iter()
            .map(|s| Segment {
                duration: s.duration_ns,
                velocity: Velocity::new(s.v, s.w),
            })
            .collect(),
    ))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Any header and slice: no panic; an accepted plan has positive durations, a finite path,
    /// and is sent again as the very message it came from.
    #[test]
    fn plan_from_wire_never_panics_and_accepts_only_sendable_plans(
        mut header in wild_header(),
        segs in segments(),
        count_matches in any::<bool>(),
    ) {
        if count_matches {
            header.segment_count = segs.len() as u32;
        }
        let Ok(plan) = plan_from_wire(&header, &segs) else { return Ok(()) };
        prop_assert_eq!(plan.segments().len(), segs.len());
        prop_assert!(plan.segments().iter().all(|s| s.duration > 0 && s.velocity.is_finite()));
        prop_assert!(plan.start().is_finite() && plan.end().is_finite());
        let mut t = 0;
        for s in plan.segments() {
            prop_assert!(plan.state_at(t).pose.is_finite());
            t += s.duration;
        }
        let (h, back) = plan_to_wire(&plan, header.version, header.header.t_ns);
        prop_assert_eq!(h, PlanHeader { header: Header::at(header.header.t_ns), ..header });
        prop_assert_eq!(&back, &segs);
        prop_assert_eq!(plan_from_wire(&h, &back), Ok(plan));
    }

    /// Plans of sane segments always cross the wire unchanged, bit for bit.
    #[test]
    fn sane_plans_round_trip_bit_for_bit(
        start in [-100.0..100.0f64, -100.0..100.0f64, -10.0..10.0f64],
        segs in proptest::collection::vec(sane_segment(), 0..20),
        version in any::<u64>(),
    ) {
        let plan = direct_plan(start, &segs).expect("sane durations do not overflow");
        let (h, wire) = plan_to_wire(&plan, version, 7);
        prop_assert_eq!(plan_from_wire(&h, &wire), Ok(plan));
    }

    /// Revisions: a plan the receivers would refuse is refused, counted, and changes nothing;
    /// an accepted one bumps the version and its message decodes to it.
    #[test]
    fn revisions_are_validated_and_refusals_change_nothing(
        plans in proptest::collection::vec(([wild_f64(-5.0..5.0), wild_f64(-5.0..5.0), wild_f64(-5.0..5.0)], segments()), 1..8),
    ) {
        let first = stc_core::preset("paper-experiment").unwrap().compile().unwrap().plan;
        let mut g = TrajectoryLogic::new(first.clone());
        let mut current = first;
        let mut refused = 0;
        for (start, segs) in &plans {
            let Some(plan) = direct_plan(*start, segs) else { continue };
            let version = g.version();
            match g.revise(plan.clone(), 42) {
                Ok(Some((h, wire))) => {
                    prop_assert_eq!((h.version, g.version()), (version + 1, version + 1));
                    prop_assert_eq!(plan_from_wire(&h, &wire), Ok(plan.clone()));
                    current = plan;
                }
                Ok(None) => prop_assert_eq!(&plan, &current),
                Err(_) => {
                    refused += 1;
                    prop_assert!(plan_from_wire(&plan_to_wire(&plan, 0, 0).0, &plan_to_wire(&plan, 0, 0).1).is_err());
                    prop_assert_eq!(g.version(), version);
                }
            }
            prop_assert_eq!(g.rejected(), refused);
            let (h, wire) = g.message(0);
            prop_assert_eq!(plan_from_wire(&h, &wire), Ok(current.clone()));
        }
    }
}

/// The decoder used to panic here: two segments of 2^62 ns add up past `i64::MAX` inside
/// `Plan::new` (overflow panic in debug builds, a wrapped negative duration in release).
#[test]
fn durations_summing_past_i64_max_are_refused() {
    let seg = PlanSegmentWire {
        duration_ns: 1 << 62,
        v: 0.0,
        w: 0.0,
    };
    let header = PlanHeader {
        segment_count: 2,
        ..Default::default()
    };
    assert_eq!(
        plan_from_wire(&header, &[seg, seg]),
        Err(ipc_types::contract::PlanWireError::TooLong(1))
    );
}

/// Finite values whose path overflows to infinity are refused.
#[test]
fn a_path_overflowing_to_infinity_is_refused() {
    let seg = PlanSegmentWire {
        duration_ns: 1_000_000_000_000,
        v: 1e306,
        w: 0.0,
    };
    let header = PlanHeader {
        segment_count: 1,
        ..Default::default()
    };
    assert_eq!(
        plan_from_wire(&header, &[seg]),
        Err(ipc_types::contract::PlanWireError::PathNotFinite)
    );
}

#[test]
fn the_wire_plan_rebuilds_the_same_plan_bit_for_bit() {
    let spec = stc_core::preset("paper-experiment").unwrap().compile().unwrap();
    let g = TrajectoryLogic::new(spec.plan.clone());
    let (h, segs) = g.message(0);
    assert_eq!(h.version, 1);
    assert_eq!(plan_from_wire(&h, &segs).unwrap(), spec.plan);
}

#[test]
fn a_revision_bumps_the_version_only_when_the_plan_changes() {
    let spec = stc_core::preset("paper-track").unwrap().compile().unwrap();
    let mut g = TrajectoryLogic::new(spec.plan.clone());
    assert!(g.revise(spec.plan.clone(), 5).unwrap().is_none());
    let other = Plan::fixed(Pose::new(1.0, 2.0, 0.0));
    let (h, _) = g.revise(other, 5).unwrap().unwrap();
    assert_eq!(h.version, 2);
}

#[test]
fn an_invalid_revision_is_refused_counted_and_changes_nothing() {
    let spec = stc_core::preset("paper-track").unwrap().compile().unwrap();
    let mut g = TrajectoryLogic::new(spec.plan.clone());
    let segment = |duration, v| Segment {
        duration,
        velocity: Velocity::new(v, 0.0),
    };
    let start = Pose::new(0.0, 0.0, 0.0);
    let bad = [
        Plan::new(Pose::new(f64::NAN, 0.0, 0.0), vec![]),
        Plan::new(start, vec![segment(0, 1.0)]),
        Plan::new(start, vec![segment(1_000, f64::INFINITY)]),
        Plan::new(start, vec![segment(i64::MAX, 1e300)]),
    ];
    for (i, p) in bad.into_iter().enumerate() {
        assert!(g.revise(p, 5).is_err(), "{i}");
    }
    assert_eq!((g.rejected(), g.version()), (4, 1));
    assert_eq!(
        plan_from_wire(&g.message(0).0, &g.message(0).1).unwrap(),
        spec.plan
    );
}

#[test]
fn invalid_wire_plans_are_refused() {
    let spec = stc_core::preset("paper-track").unwrap().compile().unwrap();
    let (mut h, mut segs) = TrajectoryLogic::new(spec.plan).message(0);
    segs[0].v = f64::NAN;
    assert!(plan_from_wire(&h, &segs).is_err());
    segs[0].v = 0.2;
    segs[0].duration_ns = 0;
    assert!(plan_from_wire(&h, &segs).is_err());
    segs[0].duration_ns = 1;
    h.segment_count = 5;
    assert!(plan_from_wire(&h, &segs).is_err());
}
