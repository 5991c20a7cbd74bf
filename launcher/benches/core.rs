//! # Microbenchmarks of the control core and of one in-process Monte Carlo table
//!
//! `cargo bench --bench core --features bench [-- FILTER]`. Kept short (a few seconds per group; the whole file
//! in about a minute on 2 cores) by the warm-up, measurement and sample settings below; see
//! BENCHMARKS.md for the figures.
//!
//! * `law`: one control law evaluation, approach (paper-reach start) and tracking
//!   (paper-track start);
//! * `lyapunov_rate`: V and its held-input rate, the same two states;
//! * `predict_next`: one trigger prediction from the start state of paper-reach and of
//!   paper-track under the Lyapunov, error and periodic rules;
//! * `simulate`: one whole `stc_core::simulate` of paper-reach under the Lyapunov rule;
//! * `table1`: the whole Table 1 in process — 100 runs × every strategy, on all cores.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use stc_core::scenario::RuleName;
use stc_core::supervisor::{control_law, lyapunov_and_rate_at};
use stc_core::{predict_next, preset, simulate, ControlDecision, RunSpec, Supervisor};
use stc_experiments::{build_table, MonteCarloConfig, TableId};

/// A preset compiled under one of its rules (each preset carries every rule's parameter).
fn spec(name: &str, rule: RuleName) -> RunSpec {
    let mut s = preset(name).expect("preset");
    s.trigger.rule = rule;
    s.compile().expect("preset compiles")
}

/// The first update of a run: the controller's decision at the start pose.
fn first_decision(spec: &RunSpec) -> ControlDecision {
    Supervisor::new(spec.controller).decide(0, spec.start, &spec.plan)
}

fn laws(c: &mut Criterion) {
    let mut law = c.benchmark_group("law");
    law.warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    let mut rate_cases = Vec::new();
    for (label, preset_name) in [("approach", "paper-reach"), ("tracking", "paper-track")] {
        let s = spec(preset_name, RuleName::Lyapunov);
        let d = first_decision(&s);
        let reference = d.context.reference(&s.plan, 0);
        law.bench_function(label, |b| {
            b.iter(|| {
                control_law(
                    black_box(&s.controller),
                    d.context.phase,
                    black_box(s.start),
                    black_box(&reference),
                )
            })
        });
        rate_cases.push((label, s, d, reference));
    }
    law.finish();

    let mut rate = c.benchmark_group("lyapunov_rate");
    rate.warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    for (label, s, d, reference) in &rate_cases {
        rate.bench_function(*label, |b| {
            b.iter(|| {
                lyapunov_and_rate_at(
                    black_box(&s.controller),
                    d.context.phase,
                    black_box(s.start),
                    black_box(reference),
                    black_box(d.u),
                )
            })
        });
    }
    rate.finish();
}

fn predictions(c: &mut Criterion) {
    let mut g = c.benchmark_group("predict_next");
    g.warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2))
        .sample_size(20);
    for preset_name in ["paper-reach", "paper-track"] {
        for (rule_label, rule) in [
            ("lyapunov", RuleName::Lyapunov),
            ("error", RuleName::Error),
            ("periodic", RuleName::Periodic),
        ] {
            let s = spec(preset_name, rule);
            let d = first_decision(&s);
            g.bench_function(format!("{preset_name}/{rule_label}"), |b| {
                b.iter(|| {
                    predict_next(
                        black_box(&s.trigger),
                        &s.controller,
                        &s.plan,
                        d.context,
                        0,
                        black_box(s.start),
                        black_box(d.u),
                    )
                })
            });
        }
    }
    g.finish();
}

fn simulations(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3))
        .sample_size(10);
    let s = spec("paper-reach", RuleName::Lyapunov);
    g.bench_function("paper-reach/lyapunov", |b| {
        b.iter(|| simulate(black_box(&s)).expect("simulates"))
    });
    g.finish();
}

fn table1(c: &mut Criterion) {
    let mut g = c.benchmark_group("table1");
    // One iteration is the whole table (seconds): the fewest samples criterion allows.
    g.warm_up_time(Duration::from_millis(100))
        .measurement_time(Duration::from_secs(5))
        .sample_size(10);
    let cfg = MonteCarloConfig {
        runs: 100,
        seed: 1,
        jobs: None,
        start_radius: None,
    };
    g.bench_function("in_process/100_runs_all_strategies", |b| {
        b.iter(|| build_table(TableId::Reach, &cfg, &stc_experiments::in_process, &|| {}).expect("table"))
    });
    g.finish();
}

criterion_group!(benches, laws, predictions, simulations, table1);
criterion_main!(benches);
