//! The medium's statistics: delay quantiles and utilisation.

use stc_core::medium::*;

#[test]
fn nearest_rank_quantiles() {
    let s = StationStats {
        access_delays_ns: (1..=100).rev().collect(),
        ..Default::default()
    };
    assert_eq!((s.delay_p50(), s.delay_p99()), (Some(50), Some(99)));
    assert_eq!(s.delay_quantile(1, 1), Some(100));
    assert_eq!(s.delay_quantile(0, 1), Some(1));
    let one = StationStats {
        access_delays_ns: vec![7],
        ..Default::default()
    };
    assert_eq!((one.delay_p50(), one.delay_p99()), (Some(7), Some(7)));
    assert_eq!(StationStats::default().delay_p50(), None);
}

#[test]
fn utilisation_counts_the_open_period_up_to_the_horizon() {
    let m = MediumStats {
        busy_ns: 300,
        current_busy: Some((900, 1_100)),
        ..Default::default()
    };
    assert_eq!(m.utilisation(1_000), 0.4);
    assert_eq!(m.utilisation(0), 0.0);
}
