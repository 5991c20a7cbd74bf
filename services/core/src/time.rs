//! Run time in integer nanoseconds.
//!
//! Every instant in the project (update instants, plan boundaries, the metric grid, message
//! stamps) is an integer number of nanoseconds since the start of the run, so that periodic
//! schedules never drift and a run is reproducible bit for bit across processes.

/// An instant or a duration of run time, in nanoseconds.
pub type Nanos = i64;

/// Nanoseconds in one second.
pub const NANOS_PER_SECOND: Nanos = 1_000_000_000;

/// Seconds as `f64` from nanoseconds (a correctly rounded division, so that whole and
/// decimal instants print as written: 120 s is 120.0, not 120.00000000000001).
#[inline]
pub fn to_seconds(t: Nanos) -> f64 {
    t as f64 / 1e9
}

/// Nanoseconds from seconds, rounded to the nearest nanosecond.
///
/// Returns `None` for values that are not finite or do not fit an `i64`.
pub fn from_seconds(seconds: f64) -> Option<Nanos> {
    let ns = (seconds * 1e9).round();
    if ns.is_finite() && ns.abs() < 9.0e18 {
        Some(ns as Nanos)
    } else {
        None
    }
}
