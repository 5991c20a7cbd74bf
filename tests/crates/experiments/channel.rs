//! The channel table: run specs, thread-independent results, the best row per cell, the
//! ablation's terms.

use stc_core::channel::Loss;
use stc_core::{Rule, Scenario};
use stc_experiments::channel::{
    best_per_cell, cells_meeting_targets, channel_strategies, channel_to_csv, channel_to_markdown, median,
    run_grid, run_spec, targets, Cell, ChannelConfig, ChannelRow, ChannelRun, ChannelStrategy, ChannelTable,
    Model, Term, CHANNEL_RULE_GRID, CHANNEL_SCENARIO, CHOSEN_ISS, LOST_PATH_M,
};

/// The rule a `--trigger` argument names in the channel scenario (as the table's rows parse it).
fn rule(arg: &str) -> Rule {
    Scenario::from_toml(CHANNEL_SCENARIO)
        .and_then(|s| s.with_trigger(arg))
        .and_then(|s| s.rule())
        .unwrap_or_else(|e| panic!("{arg}: {e}"))
}

#[test]
fn medians_of_odd_and_even_counts() {
    assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
    assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
}

#[test]
fn run_specs_carry_the_cell_the_seeds_the_model_and_the_rule() {
    let st = ChannelStrategy {
        rule: rule(CHOSEN_ISS),
        model: Model::P3dx,
    };
    let cell = Cell {
        loss: 0.05,
        compensation: false,
    };
    let spec = run_spec(cell, &st, 1, 3).unwrap();
    let ch = spec.channel.unwrap();
    assert_eq!((ch.seed, ch.compensate_delay), (4, false));
    assert_eq!(ch.uplink.loss, Loss::Independent { p: 0.05 });
    assert_eq!(ch.downlink.loss, Loss::Independent { p: 0.05 });
    assert_eq!(spec.realism.unwrap().seed, 1004);
    assert!(matches!(spec.prediction, stc_core::MotionModel::P3dx(_)));
    assert_eq!(spec.trigger.rule.argument(), CHOSEN_ISS);
    let uni = run_spec(cell, &channel_strategies()[2], 1, 3).unwrap();
    assert_eq!(uni.prediction, stc_core::MotionModel::Unicycle);
    assert_eq!(uni.trigger.rule, Rule::Lyapunov { v0: 0.01 });
    // Every row parses to the rule it names.
    for s in channel_strategies() {
        assert_ne!(s.rule, Rule::Continuous, "{}", s.label());
    }
    for a in CHANNEL_RULE_GRID {
        assert_eq!(rule(a).argument(), a);
    }
}

#[test]
fn a_small_table_is_the_same_for_any_number_of_threads_and_has_its_columns() {
    let cfg = |jobs| ChannelConfig {
        runs: 2,
        seed: 7,
        jobs: Some(jobs),
    };
    let cells = [Cell {
        loss: 0.2,
        compensation: true,
    }];
    let strategies = &channel_strategies()[..3];
    let one = run_grid(&cells, strategies, Term::None, &cfg(1), &|| {}).unwrap();
    let two = run_grid(&cells, strategies, Term::None, &cfg(2), &|| {}).unwrap();
    assert_eq!(one, two);
    let table = ChannelTable {
        runs: 2,
        seed: 7,
        rows: one,
    };
    let csv = channel_to_csv(&table);
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("loss,compensation,trigger,family,runs,updates_median,accesses_median,d_rms_tracking_median_m,lost_runs")
    );
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&row[..2], &["0.2", "yes"]);
    assert_eq!(row[3], "periodic");
    // 20 % loss: more accesses than twice the updates.
    let r = &table.rows[0];
    assert!(r.accesses_median() > 2.0 * r.updates_median(), "{r:?}");
    assert!(channel_to_markdown(&table).contains("| 20% | yes | periodic(0.1 s) |"));
}

#[test]
fn the_best_row_of_a_cell_meets_the_most_targets_before_it_saves_accesses() {
    let cell = Cell {
        loss: 0.0,
        compensation: true,
    };
    let run = |accesses: u64, d: f64| ChannelRun {
        updates: accesses / 2,
        accesses,
        retransmissions: 0,
        d_rms_tracking_m: d,
        switch_time_s: None,
        min_interval_s: None,
    };
    let strategies = channel_strategies();
    let row = |k: usize, r: ChannelRun| ChannelRow {
        cell,
        strategy: strategies[k].clone(),
        runs: vec![r; 3],
    };
    // Rows 1 (error, unicycle), 5 (decay) and 6 (iss): decay saves accesses but tracks
    // worse than the error rule; iss meets all three targets.
    let t = ChannelTable {
        runs: 3,
        seed: 1,
        rows: vec![
            row(1, run(100, 0.45)),
            row(5, run(60, 0.46)),
            row(6, run(80, 0.44)),
        ],
    };
    assert_eq!(strategies[1].family(), "error");
    let best = best_per_cell(&t);
    assert_eq!(best.len(), 1);
    assert_eq!(best[0].1.strategy, strategies[6]);
    assert_eq!(targets(best[0].1, best[0].2), [true, true, true]);
    assert_eq!(targets(&t.rows[1], &t.rows[0]), [true, false, true]);
    let met = cells_meeting_targets(&t);
    assert_eq!(met.len(), 2);
    assert_eq!((met[0].1.len(), met[1].1.len()), (0, 1));
    // One lost run costs the first target.
    let mut lost = t.clone();
    lost.rows[2].runs[0].d_rms_tracking_m = 2.0 * LOST_PATH_M;
    assert_eq!(targets(&lost.rows[2], &lost.rows[0]), [false, true, true]);
    let md = channel_to_markdown(&t);
    assert!(
        md.contains("| iss(sigma=0.8, gamma=0.03, V0=0.01) + p3dx model | 1 | 0% yes |"),
        "{md}"
    );
}

#[test]
fn switching_a_term_off_changes_only_that_term() {
    let st = &channel_strategies()[2];
    let cell = Cell {
        loss: 0.0,
        compensation: true,
    };
    let base = run_spec(cell, st, 1, 0).unwrap();
    for term in Term::ALL {
        let mut spec = base.clone();
        term.switch_off(&mut spec);
        let (a, b) = (base.realism.unwrap(), spec.realism.unwrap());
        let changed = [
            a.limits.map(|l| l.v_max) != b.limits.map(|l| l.v_max),
            a.limits.map(|l| l.a_max) != b.limits.map(|l| l.a_max),
            a.servo_time_constant_s != b.servo_time_constant_s,
            a.odometry.map(|o| o.position_sigma) != b.odometry.map(|o| o.position_sigma),
            a.odometry.map(|o| o.scale_error) != b.odometry.map(|o| o.scale_error),
            a.disturbance != b.disturbance,
        ];
        let expected = Term::ALL.iter().position(|t| *t == term).unwrap();
        for (i, c) in changed.iter().enumerate() {
            assert_eq!(*c, expected == i + 1, "{term:?} changed term {i}");
        }
    }
}
