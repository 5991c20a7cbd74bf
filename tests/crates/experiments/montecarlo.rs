//! The Monte Carlo table's summary statistics and its refusals and errors.

use stc_core::{RunReport, RunSpec};
use stc_experiments::montecarlo::Summary;
use stc_experiments::{build_table, ExperimentError, MonteCarloConfig, TableId};

#[test]
fn summary_uses_the_sample_standard_deviation() {
    let s = Summary::of(&[1.0, 2.0, 3.0, 4.0]);
    assert_eq!(s.mean, 2.5);
    assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
    assert_eq!(Summary::of(&[7.0]).std, 0.0);
}

#[test]
fn zero_runs_and_zero_jobs_are_refused_before_running() {
    let never = |_: &RunSpec| -> anyhow::Result<RunReport> { panic!("must not run") };
    for cfg in [
        MonteCarloConfig {
            runs: 0,
            seed: 1,
            jobs: None,
            start_radius: None,
        },
        MonteCarloConfig {
            runs: 3,
            seed: 1,
            jobs: Some(0),
            start_radius: None,
        },
    ] {
        assert!(matches!(
            build_table(TableId::Reach, &cfg, &never, &|| {}),
            Err(ExperimentError::Config(_))
        ));
    }
}

#[test]
fn a_failing_runner_names_the_run() {
    let fail = |_: &RunSpec| -> anyhow::Result<RunReport> { anyhow::bail!("link down") };
    let cfg = MonteCarloConfig {
        runs: 2,
        seed: 1,
        jobs: Some(1),
        start_radius: None,
    };
    let e = build_table(TableId::Track, &cfg, &fail, &|| {}).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("link down") && msg.contains("run "), "{msg}");
}
