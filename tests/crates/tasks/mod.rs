//! Property tests of every service's logic: whatever messages arrive, in whatever order, no
//! logic panics, every invalid message is refused, and a refused message changes nothing.

mod controller;
mod monitor;
mod plant;
mod scheduler;
mod trajectory;

use proptest::prelude::*;

/// NaN or an infinity: what every contract must refuse in a float field.
fn non_finite() -> impl Strategy<Value = f64> {
    prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)]
}

/// A corruption of the next message a logic expects: which field (`which`), a non-finite
/// value for a float field (`bad`), a wrong number for an integer one (`n`).
#[derive(Clone, Debug)]
struct Corruption {
    which: u8,
    bad: f64,
    n: u64,
}

fn corruption() -> impl Strategy<Value = Corruption> {
    (any::<u8>(), non_finite(), any::<u64>()).prop_map(|(which, bad, n)| Corruption { which, bad, n })
}
