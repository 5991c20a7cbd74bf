//! The NTP-style offset estimate: exact and asymmetric exchanges, the min-RTT filter, the
//! window, refused samples, one-way delays, the link clock.

use proptest::prelude::*;
use stc_link::clock::{ClockSample, ClockSampleError, LinkClock, OffsetEstimator};

/// The four stamps of an exchange with true offset `theta`, delays up/down and the peer's
/// processing time, starting at local time `t1`.
fn exchange(t1: i64, theta: i64, up: i64, processing: i64, down: i64) -> ClockSample {
    let t2 = t1 + up + theta;
    let t3 = t2 + processing;
    let t4 = t3 - theta + down;
    ClockSample { t1, t2, t3, t4 }
}

#[test]
fn symmetric_delays_give_the_exact_offset() {
    let s = exchange(1_000, 5_000_000, 300, 50_000, 300);
    assert_eq!(s.round_trip(), Ok(600));
    assert_eq!(s.offset(), Ok(5_000_000));
}

#[test]
fn asymmetric_delays_err_by_half_the_difference() {
    // 900 ns up, 100 ns down: the estimate is off by (900 - 100) / 2 = 400 ns, within
    // the bound of half the round trip (500 ns).
    let s = exchange(0, -2_000_000, 900, 10_000, 100);
    assert_eq!(s.offset(), Ok(-2_000_000 + 400));
    let mut e = OffsetEstimator::new(4);
    e.add(s).unwrap();
    let est = e.estimate().unwrap();
    assert_eq!(est.uncertainty_ns, 500);
    assert!((est.offset_ns - -2_000_000).abs() <= est.uncertainty_ns);
}

#[test]
fn min_rtt_filter_picks_the_tightest_sample() {
    let theta = 123_456_789;
    let mut e = OffsetEstimator::new(8);
    // Congested exchanges, very asymmetric, then one quick symmetric one.
    e.add(exchange(0, theta, 5_000_000, 1_000, 10_000)).unwrap();
    e.add(exchange(10_000_000, theta, 20_000, 1_000, 3_000_000))
        .unwrap();
    e.add(exchange(20_000_000, theta, 40_000, 1_000, 42_000)).unwrap();
    e.add(exchange(30_000_000, theta, 2_000_000, 1_000, 2_000_000))
        .unwrap();
    let est = e.estimate().unwrap();
    assert_eq!(est.round_trip_ns, 82_000);
    assert_eq!(est.uncertainty_ns, 41_000);
    assert_eq!(est.offset_ns, theta - 1_000);
    assert_eq!(est.samples, 4);
}

#[test]
fn the_window_forgets_old_samples() {
    let theta = 7;
    let mut e = OffsetEstimator::new(2);
    e.add(exchange(0, theta, 10, 0, 10)).unwrap();
    e.add(exchange(100, theta, 1_000, 0, 3_000)).unwrap();
    assert_eq!(e.estimate().unwrap().round_trip_ns, 20);
    e.add(exchange(200, theta, 2_000, 0, 2_000)).unwrap();
    let est = e.estimate().unwrap();
    assert_eq!(est.round_trip_ns, 4_000);
    assert_eq!(est.offset_ns, theta - 1_000);
}

#[test]
fn impossible_samples_are_refused_and_counted() {
    let mut e = OffsetEstimator::new(4);
    let bad = [
        ClockSample {
            t1: 10,
            t2: 0,
            t3: 1,
            t4: 5,
        },
        ClockSample {
            t1: 0,
            t2: 10,
            t3: 5,
            t4: 20,
        },
        ClockSample {
            t1: 0,
            t2: 0,
            t3: 100,
            t4: 50,
        },
        ClockSample {
            t1: i64::MIN,
            t2: i64::MAX,
            t3: i64::MAX,
            t4: i64::MAX,
        },
    ];
    let errors: Vec<_> = bad.iter().map(|s| e.add(*s).unwrap_err()).collect();
    assert_eq!(
        errors,
        [
            ClockSampleError::ReturnBeforeSend,
            ClockSampleError::AnswerBeforeReceipt,
            ClockSampleError::NegativeRoundTrip,
            ClockSampleError::OutOfRange,
        ]
    );
    assert_eq!(e.refused(), 4);
    assert!(e.estimate().is_none());
}

#[test]
fn one_way_delays_through_the_estimate() {
    let theta = -40_000_000; // the peer's clock is 40 ms behind
    let mut e = OffsetEstimator::new(4);
    e.add(exchange(0, theta, 250, 5_000, 350)).unwrap();
    let est = e.estimate().unwrap();
    // A frame the peer sends at its time 1_000_000 that truly takes 700 ns.
    let sent_peer = 1_000_000;
    let recv_local = sent_peer - theta + 700;
    let d = est.one_way_delay(sent_peer, recv_local);
    assert!((d.delay_ns - 700).abs() <= d.uncertainty_ns, "{d:?}");
    assert_eq!(d.delay_ns, 700 - 50); // the estimate is off by (250 - 350) / 2
                                      // A frame sent locally at 2_000_000 that the peer stamps 900 ns later.
    let recv_peer = 2_000_000 + theta + 900;
    let d = est.one_way_delay_to_peer(2_000_000, recv_peer);
    assert!((d.delay_ns - 900).abs() <= d.uncertainty_ns, "{d:?}");
}

#[test]
fn the_link_clock_is_monotonic() {
    let c = LinkClock::new();
    let a = c.now_ns();
    let b = c.now_ns();
    assert!(a >= 0 && b >= a);
}

proptest! {
    /// Whatever the offset, delays and processing, the true offset lies within the
    /// stated uncertainty of the estimate, and the bound is the best sample's.
    #[test]
    fn the_true_offset_is_within_the_uncertainty(
        theta in -1_000_000_000_000i64..1_000_000_000_000,
        exchanges in proptest::collection::vec((0i64..50_000_000, 0i64..1_000_000, 0i64..50_000_000), 1..20),
    ) {
        let mut e = OffsetEstimator::new(32);
        let mut t = 1_000_000_000i64;
        let mut best = i64::MAX;
        for (up, processing, down) in exchanges {
            e.add(exchange(t, theta, up, processing, down)).unwrap();
            best = best.min(up + down);
            t += 100_000_000;
        }
        let est = e.estimate().unwrap();
        prop_assert_eq!(est.round_trip_ns, best);
        prop_assert!((est.offset_ns - theta).abs() <= est.uncertainty_ns,
            "offset {} vs true {} ± {}", est.offset_ns, theta, est.uncertainty_ns);
    }
}
