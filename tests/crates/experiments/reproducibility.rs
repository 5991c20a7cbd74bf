//! The same seed gives the same table, whatever the number of threads.

use stc_experiments::montecarlo::{run_monte_carlo, MonteCarloRow};
use stc_experiments::{build_table, in_process, MonteCarloConfig, Strategy, TableId, TableResult};

fn cfg(seed: u64, jobs: usize) -> MonteCarloConfig {
    MonteCarloConfig {
        runs: 10,
        seed,
        jobs: Some(jobs),
        start_radius: None,
    }
}

fn table(t: TableId, c: &MonteCarloConfig) -> TableResult {
    build_table(t, c, &in_process, &|| {}).unwrap()
}

/// Every number of a Monte Carlo table, as bits, so that equality is exact.
fn bits(result: &TableResult) -> Vec<u64> {
    let TableResult::MonteCarlo(t) = result else {
        panic!("not a Monte Carlo table")
    };
    let row = |r: &MonteCarloRow| {
        let mut v = vec![
            r.updates.mean.to_bits(),
            r.updates.std.to_bits(),
            r.d_rms_m.mean.to_bits(),
            r.d_rms_m.std.to_bits(),
        ];
        v.extend(r.runs.iter().flat_map(|f| [f.updates, f.d_rms_m.to_bits()]));
        v
    };
    t.rows.iter().flat_map(row).collect()
}

#[test]
fn same_seed_same_table_and_jobs_do_not_change_it() {
    for t in [TableId::Reach, TableId::Track] {
        let a = table(t, &cfg(7, 2));
        let b = table(t, &cfg(7, 2));
        let serial = table(t, &cfg(7, 1));
        assert_eq!(a, b, "{t:?}: same seed twice");
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a, serial, "{t:?}: --jobs 1 vs --jobs 2");
        assert_eq!(bits(&a), bits(&serial));
        let poses = t.poses().unwrap();
        let cheap = [Strategy::periodic(1.0)];
        let run = |seed| run_monte_carlo(t, poses, &cheap, &cfg(seed, 2), &in_process, &|| {}).unwrap();
        assert_ne!(
            run(7).rows[0].runs,
            run(8).rows[0].runs,
            "{t:?}: another seed gives other poses"
        );
    }
}

#[test]
fn table_3_is_deterministic_across_thread_counts() {
    let a = table(TableId::Experiment, &cfg(1, 1));
    let b = table(TableId::Experiment, &cfg(1, 2));
    assert_eq!(a, b);
}

#[test]
fn a_run_index_keeps_its_pose_whatever_the_number_of_runs() {
    // Run i's pose depends on (seed, i) only: the first 5 runs of a 10-run table are the
    // runs of a 5-run table.
    let poses = TableId::Reach.poses().unwrap();
    let s = [Strategy::lyapunov()];
    let ten = run_monte_carlo(TableId::Reach, poses, &s, &cfg(3, 2), &in_process, &|| {}).unwrap();
    let mut c5 = cfg(3, 2);
    c5.runs = 5;
    let five = run_monte_carlo(TableId::Reach, poses, &s, &c5, &in_process, &|| {}).unwrap();
    assert_eq!(ten.rows[0].runs[..5], five.rows[0].runs[..]);
}

#[test]
fn the_progress_callback_sees_every_run() {
    let count = std::sync::atomic::AtomicU64::new(0);
    let c = cfg(1, 2);
    build_table(TableId::Track, &c, &in_process, &|| {
        count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(
        count.into_inner(),
        stc_experiments::total_runs(TableId::Track, c.runs)
    );
}

/// Table 3's error-rule rows run the three thresholds its own sweep picks (one run each, so
/// the sweep is cheap enough to test): the constant cannot drift from the preset.
#[test]
fn table_3_runs_the_thresholds_its_sweep_picks() {
    use stc_experiments::sweep::{sweep_error, SWEEP_GRID};
    use stc_experiments::tables::TABLE_3_ERROR_THRESHOLDS;
    let sweep = sweep_error(TableId::Experiment, &SWEEP_GRID, &cfg(1, 2), &in_process, &|| {}).unwrap();
    assert_eq!(sweep.picked, TABLE_3_ERROR_THRESHOLDS.to_vec());
}

/// A sweep's text and Markdown say whether the table runs its pick.
#[test]
fn a_sweep_says_whether_its_table_runs_the_pick() {
    use stc_experiments::format::{sweep_to_markdown, sweep_to_text};
    use stc_experiments::sweep::Sweep;
    let sweep = |picked: Vec<f64>| Sweep {
        table: TableId::Track,
        runs: 100,
        seed: 1,
        points: Vec::new(),
        picked,
    };
    let same = sweep(TableId::Track.error_thresholds().to_vec());
    let other = sweep(vec![0.5, 1.0, 2.0]);
    for text in [sweep_to_text(&same), sweep_to_markdown(&same)] {
        assert!(
            text.contains("Table 2 runs 0.05, 0.1, 0.25: the sweep's pick"),
            "{text}"
        );
    }
    for text in [sweep_to_text(&other), sweep_to_markdown(&other)] {
        assert!(
            text.contains("Table 2 runs 0.05, 0.1, 0.25: NOT the sweep's pick"),
            "{text}"
        );
    }
}
