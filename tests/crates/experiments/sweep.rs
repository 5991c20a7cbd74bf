//! The error rule's threshold sweep: which three thresholds it picks.

use stc_experiments::montecarlo::Summary;
use stc_experiments::sweep::{pick_best_three, SweepPoint};

fn point(threshold: f64, updates: f64, rms: f64) -> SweepPoint {
    SweepPoint {
        threshold,
        updates: Summary {
            mean: updates,
            std: 0.0,
        },
        d_rms_m: Summary { mean: rms, std: 0.0 },
    }
}

#[test]
fn the_pick_keeps_performance_then_minimises_updates_times_rms() {
    let points = [
        point(0.001, 1000.0, 1.00),
        point(0.01, 100.0, 1.00),
        point(0.1, 20.0, 1.05),
        point(1.0, 10.0, 1.09),
        point(10.0, 2.0, 1.50), // cheapest but 50 % worse: excluded
    ];
    assert_eq!(pick_best_three(&points), vec![0.01, 0.1, 1.0]);
    assert_eq!(pick_best_three(&points[..2]), vec![0.001, 0.01]);
}
