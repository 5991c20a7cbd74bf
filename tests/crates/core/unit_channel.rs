//! The channel emulator's links and its two ends, on their own.

use stc_core::channel::*;
use stc_core::kinematics::{Pose, Velocity};
use stc_core::Nanos;

fn link(loss: Loss) -> Link {
    Link::new(
        LinkConfig {
            delay_s: 0.005,
            jitter_s: 0.002,
            loss,
            duplicate_p: 0.1,
        },
        42,
        0,
    )
}

#[test]
fn delays_stay_within_fixed_plus_jitter_and_repeat() {
    let mut a = link(Loss::None);
    let mut b = link(Loss::None);
    for _ in 0..1000 {
        let t = a.transmit();
        assert_eq!(t, b.transmit());
        assert!(t.delivered && (5_000_000..=7_000_000).contains(&t.delay), "{t:?}");
    }
}

#[test]
fn the_robot_end_and_the_centre_end_agree_on_every_fate() {
    let cfg = ChannelConfig {
        uplink: LinkConfig {
            delay_s: 0.005,
            jitter_s: 0.002,
            loss: Loss::Independent { p: 0.3 },
            duplicate_p: 0.1,
        },
        downlink: LinkConfig {
            delay_s: 0.003,
            jitter_s: 0.001,
            loss: Loss::Independent { p: 0.3 },
            duplicate_p: 0.1,
        },
        compensate_delay: true,
        seed: 9,
    };
    let horizon = 5_000_000_000;
    let (mut robot, mut centre) = (RobotEnd::new(cfg, horizon), CentreEnd::new(cfg, horizon));
    let (mut t, mut sends, mut updates) = (0, 0u64, 0u64);
    let model =
        stc_core::prediction::Predictor::new(&stc_core::preset("paper-reach").unwrap().compile().unwrap());
    loop {
        let up = robot.send(t);
        sends += 1;
        assert_eq!(up.update_index, updates);
        let pose = Pose::new(1.0, 2.0, 0.5);
        let step = match centre.on_measurement(t, up.tx.delivered, up.tx.delay, pose, up.held, &model) {
            CentreNext::Decide { t_decide, .. } => {
                assert_eq!(up.step.next, RobotNext::AwaitCommand);
                let arrival = up.arrival().unwrap();
                assert_eq!(t_decide, arrival + cfg.downlink.max_delay());
                let down = centre.send_command(t, arrival, t_decide, t_decide + 100_000_000);
                assert_eq!(down.apply_from, t_decide);
                updates += 1;
                let u = Velocity::new(0.1, 0.0);
                assert!(robot.on_command(up.update_index + 1, true, u, 0, 0).is_none());
                let step = robot
                    .on_command(
                        up.update_index,
                        down.tx.delivered,
                        u,
                        down.apply_from,
                        down.t_next,
                    )
                    .unwrap();
                assert_eq!(down.run_over, step.next == RobotNext::End);
                step
            }
            CentreNext::Lost { run_over } => {
                assert_eq!(run_over, up.step.next == RobotNext::End);
                up.step
            }
            CentreNext::TooLate => {
                assert_eq!(up.step.next, RobotNext::End);
                up.step
            }
        };
        // The holds go forward in time and end where the robot samples next.
        let ends: Vec<Nanos> = step.holds().iter().map(|h| h.1).collect();
        assert!(ends.windows(2).all(|w| w[0] <= w[1]));
        match step.next {
            RobotNext::Send(next) => {
                assert!(next > t && ends.last() == Some(&next));
                t = next;
            }
            RobotNext::End => break,
            RobotNext::AwaitCommand => panic!("a command was answered"),
        }
    }
    let s = robot.stats().merged(centre.stats());
    assert_eq!(s.uplink_transmissions, sends + robot.stats().duplicates);
    assert_eq!(s.downlink_transmissions, updates + centre.stats().duplicates);
    let lost = s.uplink_lost + s.downlink_lost;
    assert!(lost > 10 && s.duplicates > 0, "{s:?}");
    assert!(
        s.retransmissions == lost || s.retransmissions + 1 == lost,
        "{s:?}"
    );
}

#[test]
fn loss_rates_match_their_models() {
    let n = 100_000;
    let mut l = link(Loss::Independent { p: 0.2 });
    let lost = (0..n).filter(|_| !l.transmit().delivered).count() as f64 / n as f64;
    assert!((lost - 0.2).abs() < 0.01, "{lost}");
    // Gilbert–Elliott: stationary bad-state share 0.05/(0.05+0.25) = 1/6, all lost there.
    let mut g = link(Loss::GilbertElliott {
        p_good_to_bad: 0.05,
        p_bad_to_good: 0.25,
        loss_good: 0.0,
        loss_bad: 1.0,
    });
    let fates: Vec<bool> = (0..n).map(|_| g.transmit().delivered).collect();
    let lost = fates.iter().filter(|d| !**d).count() as f64 / n as f64;
    assert!((lost - 1.0 / 6.0).abs() < 0.02, "{lost}");
    // Bursty: a loss is followed by another far more often than the average rate.
    let pairs = fates.windows(2).filter(|w| !w[0]).count() as f64;
    let both = fates.windows(2).filter(|w| !w[0] && !w[1]).count() as f64;
    assert!(both / pairs > 0.6, "{}", both / pairs);
}
