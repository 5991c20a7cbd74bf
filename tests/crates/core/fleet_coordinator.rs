//! The fleet coordinator's order of steps over the shared medium.

use stc_core::fleet::coordinator::*;
use stc_core::medium::{AccessRecord, DcfConfig};
use stc_core::Nanos;

/// Drives the coordinator with a centre that always answers with `t_next = at + period`.
fn run(first: &[Nanos], period: Nanos, horizon: Nanos, cfg: &DcfConfig) -> Vec<Step> {
    let mut c = Coordinator::new(cfg, first, horizon).unwrap();
    let mut steps = Vec::new();
    loop {
        let s = c.poll();
        steps.push(s);
        match s {
            Step::Sample { robot, .. } => c.sent(robot, 104),
            Step::Measurement { robot, at, .. } => c.answered(robot, at + period, 96),
            Step::End => break,
            _ => {}
        }
    }
    steps
}

#[test]
fn a_lone_robot_exchanges_measurement_and_command_then_samples_at_the_commanded_instant() {
    let steps = run(&[0], 10_000_000, 35_000_000, &DcfConfig::default());
    let samples: Vec<Nanos> = steps
        .iter()
        .filter_map(|s| match s {
            Step::Sample { t, .. } => Some(*t),
            _ => None,
        })
        .collect();
    let measurements: Vec<Nanos> = steps
        .iter()
        .filter_map(|s| match s {
            Step::Measurement { at, .. } => Some(*at),
            _ => None,
        })
        .collect();
    // The next sample is 10 ms after the measurement arrived (the centre's answer above).
    assert_eq!(samples[0], 0);
    for (k, w) in samples.windows(2).enumerate() {
        assert_eq!(w[1], measurements[k] + 10_000_000);
    }
    // Every exchange is one uplink and one downlink access, uncollided.
    let accesses: Vec<&AccessRecord> = steps
        .iter()
        .filter_map(|s| match s {
            Step::Access(a) => Some(a),
            _ => None,
        })
        .collect();
    assert!(accesses.iter().all(|a| !a.collided));
    assert_eq!(accesses.iter().filter(|a| a.station == 1).count(), samples.len());
    assert!(matches!(steps.last(), Some(Step::End)));
    // Each command comes after its measurement and before the next sample.
    let mut last = None;
    for s in &steps {
        if let Step::Command { at, next, .. } = s {
            assert!(last.is_none_or(|l| *at > l));
            assert!(next.is_none_or(|n| n >= *at));
            last = Some(*at);
        }
    }
}

#[test]
fn the_same_inputs_give_the_same_steps_and_drops_make_the_robot_resend() {
    let cfg = DcfConfig {
        retry_limit: Some(1),
        seed: 3,
        ..Default::default()
    };
    // Eight robots that all send at 0: with one attempt allowed, the first collision
    // drops their frames, and each resends at the drop.
    let first = [0; 8];
    let a = run(&first, 1_000_000, 20_000_000, &cfg);
    assert_eq!(a, run(&first, 1_000_000, 20_000_000, &cfg));
    let lost: Vec<&Step> = a.iter().filter(|s| matches!(s, Step::Lost { .. })).collect();
    assert!(!lost.is_empty());
    for s in &lost {
        let Step::Lost { robot, at, .. } = s else {
            unreachable!()
        };
        let resend = a.iter().skip_while(|x| *x != *s).find_map(|x| match x {
            Step::Sample {
                robot: r, t, attempt, ..
            } if r == robot => Some((*t, *attempt)),
            _ => None,
        });
        if let Some((t, attempt)) = resend {
            assert_eq!(t, *at);
            assert!(attempt >= 1);
        }
    }
}
