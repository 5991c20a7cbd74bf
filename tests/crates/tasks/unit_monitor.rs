//! Examples of the monitor's accounting: lateness percentiles, sequence gaps, the refusals
//! and their count, and the fate of every transmission over an emulated channel.

use ipc_types::messages::{
    Command, ControlOutput, GroundTruthHeader, Measurement, PoseSampleWire, PredictionMsg,
};
use ipc_types::Refusal;
use stc_core::channel::ChannelConfig;
use stc_core::report::ChannelStats;
use stc_core::{Plan, Pose, TriggerReason};
use stc_tasks::monitor::airtime::Airtime80211g;
use stc_tasks::monitor::{LinkCounter, MonitorLogic, PublisherCounts, UpdateStats};

#[test]
fn lateness_percentiles() {
    let l = UpdateStats::of((1..=100).map(|v| v * 1_000).collect()).unwrap();
    assert_eq!(
        (l.updates, l.p50_s, l.p99_s, l.max_s),
        (100, 50e-6, 99e-6, 100e-6)
    );
    assert_eq!(UpdateStats::of(vec![]), None);
}

#[test]
fn sequence_gaps_are_unaccounted_publishes() {
    let air = Airtime80211g::default();
    let mut l = LinkCounter::default();
    for seq in [1, 2, 4, 5, 5] {
        l.observe(seq, 56, &air);
    }
    assert_eq!((l.publishes, l.gaps, l.out_of_order), (5, 1, 1));
    let mut m = MonitorLogic::new("s", "t", 1_000_000_000);
    for seq in [1, 3] {
        m.on_measurement(&Measurement {
            header: ipc_types::messages::Header { t_ns: 0, seq },
            ..Default::default()
        });
    }
    // The summary when the plant says it sent `uplink` measurements (and no command was sent).
    let claiming = |uplink| {
        m.summary(
            "sim",
            PublisherCounts {
                uplink: Some(uplink),
                downlink: Some(0),
                ..Default::default()
            },
        )
    };
    let s = claiming(4);
    // Seq 2 skipped (a gap), seq 4 never arrived (the plant says it sent 4).
    assert_eq!(s.channel.unaccounted_publishes, 2);
    assert_eq!(s.channel.uplink_publishes, 2);
    let clean = claiming(2);
    assert_eq!(clean.channel.unaccounted_publishes, 1);
}

#[test]
fn invalid_messages_are_counted_and_never_recorded() {
    use ipc_types::messages::Header;
    let horizon = 2_000;
    let mut m = MonitorLogic::new("s", "t", horizon);
    m.on_plan(Plan::fixed(Pose::new(0.0, 0.0, 0.0)));
    let control = |index| ControlOutput {
        update_index: index,
        v: 0.5,
        lyapunov: 1.0,
        ..Default::default()
    };
    let prediction = |index, t_k, t_next| PredictionMsg {
        update_index: index,
        t_k_ns: t_k,
        t_next_ns: t_next,
        reason: TriggerReason::Rule.code(),
        ..Default::default()
    };
    let truth = |index, start, end, is_final| GroundTruthHeader {
        header: Header::at(start),
        interval_index: index,
        updates_before: index + 1,
        interval_start_ns: start,
        interval_end_ns: end,
        is_final,
    };
    let sample = |t| PoseSampleWire {
        t_ns: t,
        x: 1.0,
        y: 0.0,
        theta: 0.0,
    };
    let mut nan_v = control(0);
    nan_v.lyapunov = f64::NAN;
    let mut phase = control(0);
    phase.phase = 7;
    assert_eq!(
        m.try_on_control(&nan_v),
        Err(Refusal::ControlOutput(
            ipc_types::contract::ControlOutputError::NotFinite
        ))
    );
    assert!(m.try_on_control(&phase).is_err());
    assert!(m.try_on_control(&control(1)).is_err());
    m.try_on_control(&control(0)).unwrap();
    // The same output again (asked for again after a restart): a repeat, not recorded
    // twice and not rejected.
    assert_eq!(m.try_on_control(&control(0)), Ok(()));
    assert_eq!(m.repeats(), 1);
    // A different output for an update already received.
    let mut other = control(0);
    other.v += 1.0;
    assert!(matches!(
        m.try_on_control(&other),
        Err(Refusal::UnexpectedUpdate {
            expected: 1,
            got: 0,
            ..
        })
    ));
    let mut reason = prediction(0, 0, 1_000);
    reason.reason = 99;
    assert_eq!(
        m.try_on_prediction(&reason),
        Err(Refusal::BadField {
            message: "prediction",
            field: "reason",
            value: 99
        })
    );
    assert!(m.try_on_prediction(&prediction(0, 0, 0)).is_err());
    assert!(m.try_on_prediction(&prediction(0, -5, 1_000)).is_err());
    assert!(m.try_on_prediction(&prediction(0, 0, horizon + 1)).is_err());
    m.try_on_prediction(&prediction(0, 0, 1_000)).unwrap();
    assert_eq!(m.updates_recorded(), 1);
    // Already recorded: the same again is a repeat, a different one an error.
    assert_eq!(m.try_on_prediction(&prediction(0, 0, 1_000)), Ok(()));
    assert_eq!(m.repeats(), 2);
    assert!(m.try_on_prediction(&prediction(0, 0, 2_000)).is_err());
    // Going backwards: t_k before the previous t_next.
    assert!(m.try_on_prediction(&prediction(1, 999, 2_000)).is_err());
    let mut nan_sample = sample(0);
    nan_sample.y = f64::NAN;
    assert_eq!(
        m.try_on_ground_truth(&truth(0, 0, 1_000, 0), &[nan_sample]),
        Err(Refusal::NotFinite("ground truth"))
    );
    assert!(m
        .try_on_ground_truth(&truth(0, 0, 1_000, 7), &[sample(0)])
        .is_err());
    assert!(m
        .try_on_ground_truth(&truth(0, 0, 1_000, 1), &[sample(0)])
        .is_err());
    assert!(m
        .try_on_ground_truth(&truth(0, 0, 1_000, 0), &[sample(500), sample(500)])
        .is_err());
    assert!(m
        .try_on_ground_truth(&truth(0, 0, 1_000, 0), &[sample(1_000)])
        .is_err());
    m.try_on_ground_truth(&truth(0, 0, 1_000, 0), &[sample(0), sample(500)])
        .unwrap();
    assert!(m
        .try_on_ground_truth(&truth(0, 0, 1_000, 0), &[sample(0)])
        .is_err());
    // Measurements and commands: still channel accesses, content refused.
    let mut nan_m = Measurement::default();
    nan_m.header.seq = 1;
    nan_m.x = f64::NAN;
    assert!(m.try_on_measurement(&nan_m).is_err());
    let bad_cmd = Command {
        header: Header { t_ns: 0, seq: 1 },
        update_index: u64::MAX,
        t_next_ns: 1_000,
        ..Default::default()
    };
    assert!(m.try_on_command(&bad_cmd).is_err());
    assert_eq!((m.link_counts().0.publishes, m.link_counts().1.publishes), (1, 1));
    assert_eq!(m.lateness(), None);
    assert_eq!(m.rejected(), 18);
    let r = m.summary("sim", PublisherCounts::default()).report;
    assert_eq!((r.updates, r.d_rms_m, r.lyapunov_at_updates), (1, 1.0, vec![1.0]));
}

#[test]
fn every_channel_transmission_is_an_access_and_its_fate_is_counted() {
    use ipc_types::messages::{Header, LinkInfo};
    use stc_core::channel::{LinkConfig, Loss};
    let link = LinkConfig {
        delay_s: 0.005,
        jitter_s: 0.0,
        loss: Loss::None,
        duplicate_p: 0.0,
    };
    let cfg = ChannelConfig {
        uplink: link,
        downlink: link,
        compensate_delay: false,
        seed: 0,
    };
    let mut m = MonitorLogic::new("s", "t", 1_000_000_000).with_channel(cfg);
    let mut seq = 0;
    let mut meas = |link_seq, t, attempt, delivered: bool, duplicate, index| {
        seq += 1;
        Measurement {
            header: Header { t_ns: t, seq },
            sample_time_ns: t,
            update_index: index,
            link: LinkInfo {
                link_seq,
                send_ns: t,
                arrival_ns: if delivered { t + 5_000_000 } else { LinkInfo::NEVER },
                attempt,
                delivered: delivered as u8,
                duplicate,
            },
            ..Default::default()
        }
    };
    m.try_on_measurement(&meas(1, 0, 0, false, 0, 0)).unwrap();
    m.try_on_measurement(&meas(2, 11_000_000, 1, true, 0, 0)).unwrap();
    m.try_on_measurement(&meas(2, 11_000_000, 1, true, 1, 0)).unwrap();
    // Refused (a gap in the link sequence; time going backwards), yet accesses.
    assert!(matches!(
        m.try_on_measurement(&meas(4, 20_000_000, 0, true, 0, 1)),
        Err(Refusal::Link { .. })
    ));
    assert!(m.try_on_measurement(&meas(3, 10_000_000, 0, true, 0, 1)).is_err());
    let cmd = Command {
        header: Header {
            t_ns: 16_000_000,
            seq: 1,
        },
        update_index: 0,
        t_k_ns: 11_000_000,
        t_next_ns: 100_000_000,
        apply_from_ns: 21_000_000,
        link: LinkInfo {
            link_seq: 1,
            send_ns: 16_000_000,
            arrival_ns: LinkInfo::NEVER,
            attempt: 0,
            delivered: 0,
            duplicate: 0,
        },
        ..Default::default()
    };
    m.try_on_command(&cmd).unwrap();
    let s = m.summary("sim", PublisherCounts::default());
    assert_eq!(
        s.report.channel,
        Some(ChannelStats {
            uplink_transmissions: 5,
            downlink_transmissions: 1,
            uplink_lost: 1,
            downlink_lost: 1,
            duplicates: 1,
            retransmissions: 1,
        })
    );
    assert_eq!(s.channel.wireless_accesses, 6);
    assert_eq!(m.rejected(), 2);
    // Channel information on a run without a channel is refused.
    let mut plain = MonitorLogic::new("s", "t", 1_000_000_000);
    assert!(matches!(
        plain.try_on_measurement(&meas(1, 0, 0, true, 0, 0)),
        Err(Refusal::Link {
            error: ipc_types::contract::LinkError::NoChannel,
            ..
        })
    ));
    assert_eq!(
        plain.summary("sim", PublisherCounts::default()).report.channel,
        None
    );
}

#[test]
fn absurd_sequence_numbers_do_not_overflow() {
    let mut m = MonitorLogic::new("s", "t", 1_000);
    for seq in [u64::MAX, u64::MAX, 3] {
        m.on_measurement(&Measurement {
            header: ipc_types::messages::Header { t_ns: 0, seq },
            ..Default::default()
        });
        m.on_command(&Command {
            header: ipc_types::messages::Header { t_ns: 0, seq },
            ..Default::default()
        });
    }
    let s = m.summary("sim", PublisherCounts::default());
    assert_eq!(s.channel.unaccounted_publishes, u64::MAX);
}
