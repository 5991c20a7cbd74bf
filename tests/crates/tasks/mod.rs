//! The services' tests (stc-tasks). Property tests of every service's logic: whatever
//! messages arrive, in whatever order, no logic panics, every invalid message is refused, and a
//! refused message changes nothing. Beside them, examples of each logic: after its property
//! tests (controller, plant, trajectory) or in a file of their own (`unit_monitor`,
//! `unit_scheduler`, `monitor_view`, `monitor_summary_file`).

mod controller;
mod monitor;
mod monitor_summary_file;
mod monitor_view;
mod plant;
mod scheduler;
mod trajectory;
mod unit_monitor;
mod unit_scheduler;

use ipc_types::messages::{ControlOutput, Measurement};
use proptest::prelude::*;
use stc_core::{Nanos, RunSpec, Scenario};

/// The presets the logics are fuzzed under.
const PRESETS: [&str; 3] = ["paper-reach", "paper-track", "paper-experiment"];

/// The horizon of [`short_run`]: short, so that a case costs little and the generated
/// instants reach past it.
const HORIZON: Nanos = 6_000_000_000;

/// `scenario` cut to [`HORIZON`] and compiled.
fn short_run(mut scenario: Scenario) -> RunSpec {
    scenario.horizon_s = HORIZON as f64 / 1e9;
    scenario.compile().unwrap()
}

/// A preset (under `trigger`, or its own rule) cut to [`HORIZON`].
fn preset_run(preset: &str, trigger: Option<&str>) -> RunSpec {
    let s = stc_core::preset(preset).unwrap();
    short_run(match trigger {
        Some(t) => s.with_trigger(t).unwrap(),
        None => s,
    })
}

/// NaN or an infinity: what every contract must refuse in a float field.
fn non_finite() -> impl Strategy<Value = f64> {
    prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)]
}

/// Any float, with the troublesome ones often, and often one of `sane` (the field's
/// plausible values).
fn wild_f64(sane: std::ops::Range<f64>) -> impl Strategy<Value = f64> {
    prop_oneof![
        non_finite(),
        Just(f64::MAX),
        Just(f64::MIN),
        Just(f64::MIN_POSITIVE),
        Just(0.0),
        Just(-0.0),
        Just(1e9),
        Just(1e200),
        Just(1e300),
        Just(-1e300),
        sane,
        any::<f64>(),
    ]
}

/// Any instant (or duration), with the extremes often, and often one of `run_instants` (the
/// instants that matter to the run under test) or one within [`HORIZON`] and a bit past it.
fn wild_time(run_instants: impl Strategy<Value = Nanos>) -> impl Strategy<Value = Nanos> {
    prop_oneof![
        Just(i64::MIN),
        Just(i64::MAX),
        Just(-1i64),
        Just(0i64),
        run_instants,
        0..HORIZON + 1_000_000_000,
        any::<i64>(),
    ]
}

/// Any index, often one of `expected` (those a valid run uses) or the largest.
fn wild_index(expected: std::ops::Range<u64>) -> impl Strategy<Value = u64> {
    prop_oneof![expected, Just(u64::MAX), any::<u64>()]
}

/// Any code of an enumeration, often one of `known`.
fn wild_code(known: std::ops::Range<u8>) -> impl Strategy<Value = u8> {
    prop_oneof![known, any::<u8>()]
}

/// Which fields of a valid message a mutation replaces: bit `i` for field `i`.
#[derive(Clone, Copy, Debug)]
struct Mask(u16);

impl Mask {
    fn on(self, bit: u16) -> bool {
        self.0 & (1 << bit) != 0
    }

    /// `*field = value` if `bit` is on.
    fn set<T>(self, bit: u16, field: &mut T, value: T) {
        if self.on(bit) {
            *field = value;
        }
    }
}

fn mask() -> impl Strategy<Value = Mask> {
    any::<u16>().prop_map(Mask)
}

/// `m` with the fields `mask` selects (bits 0-4: x, y, θ, sample instant, update index)
/// replaced by `pose`, `t` and `index`.
fn mutate_measurement(m: &mut Measurement, mask: Mask, pose: [f64; 3], t: Nanos, index: u64) {
    let [x, y, theta] = pose;
    mask.set(0, &mut m.x, x);
    mask.set(1, &mut m.y, y);
    mask.set(2, &mut m.theta, theta);
    mask.set(3, &mut m.sample_time_ns, t);
    mask.set(4, &mut m.update_index, index);
}

/// `o` with the fields `mask` selects (bits 0-9: v, w, V, V̇ from `floats`; phase, stopped,
/// has_switch from `codes`; switch instant and reference epoch from `times`; update index)
/// replaced.
fn mutate_control(
    o: &mut ControlOutput,
    mask: Mask,
    floats: [f64; 4],
    codes: [u8; 3],
    times: [Nanos; 2],
    index: u64,
) {
    let ([v, w, lyapunov, lyapunov_rate], [phase, stopped, has_switch]) = (floats, codes);
    mask.set(0, &mut o.v, v);
    mask.set(1, &mut o.w, w);
    mask.set(2, &mut o.lyapunov, lyapunov);
    mask.set(3, &mut o.lyapunov_rate, lyapunov_rate);
    mask.set(4, &mut o.phase, phase);
    mask.set(5, &mut o.stopped, stopped);
    mask.set(6, &mut o.has_switch, has_switch);
    mask.set(7, &mut o.switch_time_ns, times[0]);
    mask.set(8, &mut o.reference_epoch_ns, times[1]);
    mask.set(9, &mut o.update_index, index);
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
