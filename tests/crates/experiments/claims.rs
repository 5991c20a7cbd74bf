//! The paper's claims that hold in our runs stay true. The ones that do not hold are listed
//! in EXPERIMENTS.md (and printed by `stc montecarlo`).

use stc_experiments::claims::{claims, Claim};
use stc_experiments::{build_table, in_process, MonteCarloConfig, TableId, TableResult};

fn build(t: TableId, runs: u64) -> TableResult {
    let cfg = MonteCarloConfig {
        runs,
        seed: 1,
        jobs: None,
        start_radius: None,
    };
    build_table(t, &cfg, &in_process, &|| {}).unwrap()
}

fn assert_hold(found: &[Claim], ids: &[&str]) {
    for id in ids {
        let c = found
            .iter()
            .find(|c| c.id == *id)
            .unwrap_or_else(|| panic!("no claim {id}"));
        assert!(c.holds, "{id} no longer holds: {} — ours: {}", c.text, c.detail);
    }
}

#[test]
fn table_1_claims_that_hold() {
    let c = claims(&build(TableId::Reach, 20));
    assert_hold(
        &c,
        &[
            "T1-fewest-updates",
            "T1-lyapunov-fewer-than-periodic",
            "T1-error-fewer-than-periodic",
            "T1-error-better-rms-than-periodic",
            "T1-periodic-order",
        ],
    );
}

#[test]
fn table_2_claims_that_hold() {
    let c = claims(&build(TableId::Track, 20));
    assert_hold(
        &c,
        &[
            "T2-lowest-rms",
            "T2-stc-fewer-than-periodic-100ms",
            "T2-periodic-1s-worst-periodic",
        ],
    );
}

#[test]
fn table_3_claims_that_hold() {
    let c = claims(&build(TableId::Experiment, 1));
    assert_hold(
        &c,
        &[
            "T3-fewer-than-periodic",
            "T3-periodic-switch-order",
            "T3-error-threshold-order",
        ],
    );
}

fn run(preset: &str, trigger: &str) -> stc_core::RunReport {
    let spec = stc_core::preset(preset)
        .unwrap()
        .with_trigger(trigger)
        .unwrap()
        .compile()
        .unwrap();
    stc_core::simulate(&spec).unwrap()
}

#[test]
fn single_run_claims_of_figures_4_and_6() {
    // Fig. 4: from (-10, 0, pi) the self-triggered run reaches the target in four updates with
    // a lower RMS distance than continuous updating.
    let (stc, cont) = (run("paper-reach", "lyapunov"), run("paper-reach", "continuous"));
    assert_eq!(stc.updates, 4);
    assert!(stc.d_rms_m < cont.d_rms_m);
    // Fig. 6: tracking from (0.1, 3, -pi/2), the self-triggered run does better than continuous
    // updating, with far fewer updates than periodic 1 s.
    let (stc, cont, p1) = (
        run("paper-track", "lyapunov"),
        run("paper-track", "continuous"),
        run("paper-track", "periodic:1"),
    );
    assert!(stc.d_rms_m < cont.d_rms_m, "{} vs {}", stc.d_rms_m, cont.d_rms_m);
    assert!(stc.updates < p1.updates);
}
