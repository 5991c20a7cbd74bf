//! The in-process fleet simulator.

use stc_core::fleet::*;
use stc_core::scenario::preset;

fn fleet(preset_name: &str, trigger: &str, n: u32) -> FleetSpec {
    let s = preset(preset_name).unwrap().with_trigger(trigger).unwrap();
    FleetSpec::from_scenario(&s.replicate(Replication::new(n, 1)).unwrap()).unwrap()
}

#[test]
fn a_lone_robot_on_the_medium_behaves_like_the_ideal_link_within_the_access_delay() {
    // Lyapunov, paper-reach: the same few updates as without a channel, the medium adding
    // well under a millisecond to each exchange.
    let spec = fleet("paper-reach", "lyapunov", 1);
    let report = simulate_fleet(&spec).unwrap();
    let run = &report.runs[0];
    assert!((3..=6).contains(&run.updates), "{} updates", run.updates);
    let l = &report.links[0];
    assert_eq!(l.uplink_accesses, run.updates);
    assert_eq!(l.downlink_accesses, run.updates);
    assert_eq!((l.collisions, l.uplink_drops, l.downlink_drops), (0, 0, 0));
    assert!(l.uplink_delay_p99_s.unwrap() < 1e-3, "{l:?}");
    assert_eq!(report.channel.accesses, 2 * run.updates);
    assert!(report.channel.utilisation > 0.0 && report.channel.utilisation < 1e-3);
}

#[test]
fn a_fleet_run_repeats_bit_for_bit_and_robots_interact_only_through_the_medium() {
    let spec = fleet("paper-track", "periodic:0.01", 8);
    let a = simulate_fleet(&spec).unwrap();
    let b = simulate_fleet(&spec).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.runs.len(), 8);
    // Eight robots at 100 Hz: 16 accesses per 10 ms contend; some collide, none is lost.
    assert!(a.channel.collisions > 0, "{:?}", a.channel);
    assert_eq!(a.channel.drops, 0);
    let total: u64 = a
        .links
        .iter()
        .map(|l| l.uplink_accesses + l.downlink_accesses)
        .sum();
    assert_eq!(total, a.channel.accesses);
    // Each robot tracks about as well as it does alone.
    for i in 0..8 {
        let alone = simulate_fleet(&spec.alone(i)).unwrap();
        let (d, d0) = (a.runs[i].d_rms_m, alone.runs[0].d_rms_m);
        assert!((d - d0).abs() <= 0.1 * d0, "robot {i}: {d} vs {d0} alone");
    }
}
