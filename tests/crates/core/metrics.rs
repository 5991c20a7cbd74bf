//! The distance metrics and interval statistics.

use stc_core::kinematics::Pose;
use stc_core::metrics::*;
use stc_core::plan::Plan;
use stc_core::plant::PoseSample;
use stc_core::supervisor::{Phase, PhaseContext};

#[test]
fn rms_of_known_samples() {
    let plan = Plan::fixed(Pose::new(0.0, 0.0, 0.0));
    let ctx = PhaseContext {
        phase: Phase::Approaching,
        reference_epoch: 0,
    };
    let mut m = DistanceMetrics::default();
    let samples = [3.0, 4.0].map(|x| PoseSample {
        t: 0,
        pose: Pose::new(x, 0.0, 0.0),
    });
    m.add_interval(&plan, ctx, &samples);
    assert!((m.total.rms().unwrap() - (12.5f64).sqrt()).abs() < 1e-15);
    assert_eq!(m.tracking.rms(), None);
    assert_eq!(m.approaching.samples(), 2);
    let st = IntervalStats::of([1.0, 2.0, 6.0]).unwrap();
    assert_eq!((st.min_s, st.mean_s, st.max_s), (1.0, 3.0, 6.0));
    assert_eq!(IntervalStats::of([]), None);
}
