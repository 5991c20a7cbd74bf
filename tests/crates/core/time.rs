//! Conversions between seconds and nanoseconds.

use stc_core::time::*;

#[test]
fn round_trip_of_common_durations() {
    assert_eq!(from_seconds(0.1), Some(100_000_000));
    assert_eq!(from_seconds(1e-6), Some(1_000));
    assert_eq!(from_seconds(80.0), Some(80 * NANOS_PER_SECOND));
    assert_eq!(to_seconds(1_500_000_000), 1.5);
    assert_eq!(from_seconds(f64::NAN), None);
    assert_eq!(from_seconds(1e30), None);
}
