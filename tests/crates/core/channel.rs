//! The simulator over an emulated wireless channel.

use stc_core::channel::{ChannelConfig, LinkConfig, Loss};
use stc_core::{preset, simulate, Scenario};

fn link(delay_s: f64, jitter_s: f64, loss: Loss) -> LinkConfig {
    LinkConfig {
        delay_s,
        jitter_s,
        loss,
        duplicate_p: 0.0,
    }
}

fn with_channel(mut s: Scenario, up: LinkConfig, down: LinkConfig, compensate: bool) -> Scenario {
    s.channel = Some(ChannelConfig {
        uplink: up,
        downlink: down,
        compensate_delay: compensate,
        seed: 5,
    });
    s
}

#[test]
fn a_perfect_channel_changes_nothing_but_the_accounting() {
    for name in stc_core::PRESET_NAMES {
        for rule in ["lyapunov", "periodic:0.1", "error:0.5"] {
            let base = preset(name).unwrap().with_trigger(rule).unwrap();
            let plain = simulate(&base.compile().unwrap()).unwrap();
            for compensate in [true, false] {
                let perfect = link(0.0, 0.0, Loss::None);
                let s = with_channel(base.clone(), perfect, perfect, compensate);
                let mut r = simulate(&s.compile().unwrap()).unwrap();
                let stats = r.channel.take().expect("channel statistics");
                assert_eq!(r, plain, "{name} {rule} compensate={compensate}");
                assert_eq!(stats.uplink_transmissions, plain.updates);
                assert_eq!(stats.downlink_transmissions, plain.updates);
                assert_eq!(stats.retransmissions + stats.uplink_lost + stats.downlink_lost, 0);
            }
        }
    }
}

#[test]
fn a_dead_link_means_no_update_and_a_robot_that_never_moves() {
    let dead = link(0.005, 0.0, Loss::Independent { p: 1.0 });
    let s = with_channel(preset("paper-reach").unwrap(), dead, dead, true);
    let r = simulate(&s.compile().unwrap()).unwrap();
    let c = r.channel.unwrap();
    assert_eq!(r.updates, 0);
    assert_eq!(c.uplink_lost, c.uplink_transmissions);
    assert_eq!(c.downlink_transmissions, 0);
    // Retransmit timeout = 5 + 5 + 1 ms: 80 s / 11 ms ≈ 7 272 tries.
    assert_eq!(c.retransmissions, 80_000 / 11);
    assert!(
        (r.final_distance_m - 10.0).abs() < 1e-9,
        "the robot moved: {}",
        r.final_distance_m
    );
}

#[test]
fn losses_are_recovered_by_retransmission_and_runs_repeat() {
    let lossy = link(
        0.005,
        0.002,
        Loss::GilbertElliott {
            p_good_to_bad: 0.05,
            p_bad_to_good: 0.3,
            loss_good: 0.01,
            loss_bad: 0.8,
        },
    );
    let s = with_channel(
        preset("paper-track")
            .unwrap()
            .with_trigger("periodic:0.1")
            .unwrap(),
        lossy,
        lossy,
        true,
    );
    let a = simulate(&s.compile().unwrap()).unwrap();
    let b = simulate(&s.compile().unwrap()).unwrap();
    assert_eq!(a, b);
    let c = a.channel.unwrap();
    assert!(c.uplink_lost + c.downlink_lost > 0);
    assert_eq!(c.retransmissions, c.uplink_lost + c.downlink_lost);
    // Still tracking: every loss cost one timeout, the run goes on.
    assert!(a.phases.tracking.d_rms_m.unwrap() < 0.5, "{a:?}");
    let mut other = s.clone();
    other.channel.as_mut().unwrap().seed = 6;
    assert_ne!(simulate(&other.compile().unwrap()).unwrap().channel, a.channel);
}

#[test]
fn delay_compensation_keeps_the_lyapunov_rule_tracking() {
    let delayed = link(0.05, 0.02, Loss::None);
    let base = preset("paper-track").unwrap();
    let compensated = simulate(
        &with_channel(base.clone(), delayed, delayed, true)
            .compile()
            .unwrap(),
    )
    .unwrap();
    let raw = simulate(&with_channel(base, delayed, delayed, false).compile().unwrap()).unwrap();
    let (c, r) = (
        compensated.phases.tracking.d_rms_m.unwrap(),
        raw.phases.tracking.d_rms_m.unwrap(),
    );
    assert!(c < r, "compensated {c} m, uncompensated {r} m");
}
