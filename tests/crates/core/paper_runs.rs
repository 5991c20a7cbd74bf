//! Whole-run properties of the reference simulator on the paper's presets.

use stc_core::scenario::{preset, RuleName, Scenario};
use stc_core::{simulate, SimulationError, TriggerReason};

fn run(name: &str, trigger: &str) -> stc_core::RunReport {
    let s = preset(name).unwrap().with_trigger(trigger).unwrap();
    simulate(&s.compile().unwrap()).unwrap()
}

#[test]
fn paper_reach_lyapunov_arrives_in_a_handful_of_updates_and_beats_continuous() {
    let stc = run("paper-reach", "lyapunov");
    let continuous = run("paper-reach", "continuous");
    let tolerance = preset("paper-reach").unwrap().controller.arrival_tolerance_m;
    assert!(stc.updates >= 2 && stc.updates <= 6, "updates {}", stc.updates);
    assert!(
        stc.final_distance_m < tolerance,
        "final distance {}",
        stc.final_distance_m
    );
    assert_eq!(stc.arrival_updates, 1);
    // The paper's Fig. 4 claim: the aperiodic run reaches the target with a lower RMS distance.
    assert!(
        stc.d_rms_m < continuous.d_rms_m,
        "{} vs {}",
        stc.d_rms_m,
        continuous.d_rms_m
    );
    assert_eq!(continuous.updates, 80_000);
}

#[test]
fn periodic_100_ms_gives_exactly_800_updates_over_80_s() {
    let r = run("paper-reach", "periodic:0.1");
    assert_eq!(r.updates, 800);
    assert_eq!(r.update_times_ns[1], 100_000_000);
    assert_eq!(*r.update_times_ns.last().unwrap(), 79_900_000_000);
    let st = r.inter_update_s.unwrap();
    assert_eq!((st.min_s, st.max_s), (0.1, 0.1));
}

#[test]
fn a_run_is_reproducible_bit_for_bit() {
    for name in stc_core::PRESET_NAMES {
        for trigger in ["lyapunov", "error:0.25", "periodic:1"] {
            let a = run(name, trigger);
            let b = run(name, trigger);
            assert_eq!(a, b);
            assert_eq!(a.d_rms_m.to_bits(), b.d_rms_m.to_bits());
        }
    }
}

#[test]
fn supervised_run_switches_once_and_splits_its_figures_by_phase() {
    let r = run("paper-experiment", "lyapunov");
    let switch = r.switch_time_s.expect("switches to tracking");
    assert!(switch > 0.0 && switch < r.duration_s);
    assert_eq!(
        r.phases.approaching.updates + r.phases.tracking.updates,
        r.updates
    );
    assert!(r.phases.tracking.d_rms_m.unwrap() < 1.0);
    assert!(r.phases.approaching.d_rms_m.unwrap() > r.phases.tracking.d_rms_m.unwrap());
    // The switch itself is an update, the first of the tracking phase.
    let first_tracking = r.update_times_s[r.phases.approaching.updates as usize];
    assert_eq!(first_tracking, switch);
}

/// The tracking law's degenerate state: on the reference point, facing backwards
/// (`d = 0`, `e_θ = π`, so `V = 2`, `V̇ = 0`): the Lyapunov rule holds at once, for ever.
fn degenerate_tracking() -> Scenario {
    let mut s = preset("paper-track").unwrap();
    s.robot.start = stc_core::Pose::new(0.0, 2.0, 0.0);
    s.trigger.rule = RuleName::Lyapunov;
    s.horizon_s = 10.0;
    s
}

#[test]
fn zeno_guard_acts_on_the_degenerate_tracking_state() {
    let mut s = degenerate_tracking();
    s.trigger.min_interval_s = Some(0.05);
    let r = simulate(&s.compile().unwrap()).unwrap();
    assert!(r.zeno_guard_acts > 0, "{r:?}");
    assert!(r.updates <= 201, "updates {}", r.updates);
    assert!((r.lyapunov_at_updates[0] - 2.0).abs() < 1e-9);
}

#[test]
fn without_a_guard_the_degenerate_state_chatters_and_the_update_limit_stops_it() {
    let s = degenerate_tracking();
    // Rounding eventually lets the robot escape, but only after chattering updates.
    let r = simulate(&s.compile().unwrap()).unwrap();
    assert_eq!(r.zeno_guard_acts, 0);
    assert!(r.inter_update_s.unwrap().min_s < 0.005, "{:?}", r.inter_update_s);
    // With an update budget below that, the run is stopped with an error instead of looping.
    let mut limited = degenerate_tracking();
    limited.trigger.max_updates = 10;
    match simulate(&limited.compile().unwrap()) {
        Err(SimulationError::TooManyUpdates { limit, .. }) => assert_eq!(limit, 10),
        other => panic!("expected the update limit to stop the run, got {other:?}"),
    }
}

#[test]
fn heartbeat_bounds_the_inter_update_time() {
    let mut s = preset("paper-reach").unwrap();
    s.trigger.max_interval_s = Some(2.0);
    let r = simulate(&s.compile().unwrap()).unwrap();
    assert!(r.heartbeat_acts > 0);
    assert!(r.inter_update_s.unwrap().max_s <= 2.0 + 1e-12);
    let _ = TriggerReason::Heartbeat;
}
