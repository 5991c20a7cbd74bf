//! Property tests of the controller's wake-up validation: whatever arrives, in whatever
//! order, [`ControllerLogic`] never panics, refuses what is invalid with an `Err` (counted in
//! `rejected()`), never publishes a non-finite output, and a refused wake-up changes nothing:
//! the wake-ups it accepts are answered exactly as by a fresh controller fed only those.
//! Then examples: the law it computes, and each refusal.

use ipc_types::messages::{ControlOutput, Header, Wake};
use ipc_types::Refusal;
use proptest::prelude::*;

use super::{
    corruption, mask, preset_run, wild_f64, wild_index, wild_time, Corruption, Mask, HORIZON, PRESETS,
};
use stc_core::{Nanos, RunSpec};
use stc_tasks::controller::ControllerLogic;

/// One message into the controller.
#[derive(Clone, Debug)]
enum Input {
    Plan,
    Wake(Wake),
}

/// What the controller answered.
#[derive(Clone, Debug, PartialEq)]
enum Output {
    Plan(Result<Option<ControlOutput>, Refusal>),
    Wake(Result<Option<ControlOutput>, Refusal>),
}

fn apply(c: &mut ControllerLogic, spec: &RunSpec, input: &Input) -> Output {
    let out = match input {
        Input::Plan => Output::Plan(c.on_plan(spec.plan.clone())),
        Input::Wake(w) => Output::Wake(c.on_wake(w)),
    };
    // Whatever came in, nothing non-finite goes out.
    if let Output::Plan(Ok(Some(o))) | Output::Wake(Ok(Some(o))) = &out {
        assert!(o.is_finite() && o.validate().is_ok(), "{o:?}");
    }
    out
}

fn wake(k: u64, t: Nanos, x: f64, y: f64, theta: f64) -> Wake {
    Wake {
        header: Header::at(t),
        update_index: k,
        sample_time_ns: t,
        x,
        y,
        theta,
        ..Default::default()
    }
}

/// A valid sequence: wake-ups with consecutive indices at increasing instants within the
/// horizon, at poses near the paths; the plan first or after the first wake-up.
fn valid_run() -> impl Strategy<Value = (bool, Vec<Wake>)> {
    (
        any::<bool>(),
        0..1_000_000_000i64,
        proptest::collection::vec(
            (1..700_000_000i64, -30.0..30.0f64, -30.0..30.0f64, -10.0..10.0f64),
            1..8,
        ),
    )
        .prop_map(|(plan_late, t0, steps)| {
            let mut t = t0;
            let wakes = steps
                .into_iter()
                .enumerate()
                .map(|(k, (dt, x, y, theta))| {
                    let w = wake(k as u64, t, x, y, theta);
                    t += dt;
                    w
                })
                .collect();
            (plan_late, wakes)
        })
}

fn inputs_of(plan_late: bool, wakes: &[Wake]) -> Vec<Input> {
    let mut inputs: Vec<Input> = wakes.iter().map(|w| Input::Wake(*w)).collect();
    inputs.insert(plan_late as usize, Input::Plan);
    inputs
}

fn wild_wake() -> impl Strategy<Value = Wake> {
    (
        wild_index(0..8),
        wild_time(Just(HORIZON)),
        wild_f64(-30.0..30.0),
        wild_f64(-30.0..30.0),
        wild_f64(-30.0..30.0),
    )
        .prop_map(|(k, t, x, y, theta)| wake(k, t, x, y, theta))
}

/// One step of an arbitrary sequence.
#[derive(Clone, Debug)]
enum Step {
    /// An arbitrary wake-up.
    Wild(Wake),
    /// The next message of the valid sequence.
    Next,
    /// The next valid wake-up with the fields of `mask` replaced by `with`'s (not consuming it).
    Mutated { mask: Mask, with: Wake },
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        2 => wild_wake().prop_map(Step::Wild),
        3 => Just(Step::Next),
        3 => (mask(), wild_wake()).prop_map(|(mask, with)| Step::Mutated { mask, with }),
    ]
}

fn mutate(w: &Wake, mask: Mask, with: &Wake) -> Wake {
    let mut w = *w;
    mask.set(0, &mut w.update_index, with.update_index);
    mask.set(1, &mut w.sample_time_ns, with.sample_time_ns);
    mask.set(2, &mut w.x, with.x);
    mask.set(3, &mut w.y, with.y);
    mask.set(4, &mut w.theta, with.theta);
    w
}

/// What the controller expects next, tracked from the valid messages fed so far.
#[derive(Clone, Copy, Debug)]
struct Expecting {
    horizon: Nanos,
    plan: bool,
    next: u64,
    last: Option<Nanos>,
    waiting: bool,
}

impl Expecting {
    fn update(&mut self, input: &Input) {
        match input {
            Input::Plan => {
                self.plan = true;
                self.waiting = false;
            }
            Input::Wake(w) => {
                self.next = w.update_index + 1;
                self.last = Some(w.sample_time_ns);
                self.waiting = !self.plan;
            }
        }
    }

    /// A wake-up the controller in this state must refuse; `template` is the next valid one.
    fn corrupt(&self, c: &Corruption, template: Option<&Wake>) -> Wake {
        let t = self.last.map_or(0, |t| t + 1);
        let base = template.copied().unwrap_or(wake(self.next, t, 1.0, 2.0, 0.5));
        let spread = (c.n % 1_000_000_000) as i64;
        match c.which % 8 {
            0 => Wake { x: c.bad, ..base },
            1 => Wake { y: c.bad, ..base },
            2 => Wake { theta: c.bad, ..base },
            3 => Wake {
                update_index: self.next.wrapping_add(1 + c.n % u64::MAX),
                ..base
            },
            4 => Wake {
                sample_time_ns: self.last.unwrap_or(-1) - spread,
                ..base
            },
            5 => Wake {
                sample_time_ns: self.horizon + 1 + spread,
                ..base
            },
            6 if self.waiting => base,
            7 if self.plan => Wake {
                x: if c.n & 1 == 0 { 1e200 } else { -1e300 },
                ..base
            },
            _ => Wake { x: f64::NAN, ..base },
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Arbitrary wake-ups in arbitrary order: no panic, no non-finite output; every `Err` is
    /// counted; what is accepted is answered exactly as by a fresh controller fed only that.
    #[test]
    fn arbitrary_wake_ups_never_panic_and_refusals_change_nothing(
        p in 0..PRESETS.len(),
        (plan_late, wakes) in valid_run(),
        steps in proptest::collection::vec(step(), 0..40),
    ) {
        let spec = preset_run(PRESETS[p], None);
        let mut valid = inputs_of(plan_late, &wakes).into_iter().peekable();
        let mut fuzzed = ControllerLogic::new(&spec);
        let mut clean = ControllerLogic::new(&spec);
        let mut refused = 0;
        for step in steps {
            let input = match step {
                Step::Wild(w) => Input::Wake(w),
                Step::Next => match valid.next() {
                    Some(input) => input,
                    None => continue,
                },
                Step::Mutated { mask, with } => match valid.peek() {
                    Some(Input::Wake(w)) => Input::Wake(mutate(w, mask, &with)),
                    Some(Input::Plan) => Input::Wake(with),
                    None => continue,
                },
            };
            let out = apply(&mut fuzzed, &spec, &input);
            match out {
                Output::Wake(Err(_)) => refused += 1,
                _ => prop_assert_eq!(&apply(&mut clean, &spec, &input), &out, "{:?}", input),
            }
            prop_assert_eq!(fuzzed.rejected(), refused + clean.rejected());
        }
    }

    /// A valid sequence with corrupted wake-ups injected before every message: each
    /// corruption is refused and the answers are those of the clean sequence.
    #[test]
    fn a_run_with_injected_corruptions_equals_the_clean_run(
        p in 0..PRESETS.len(),
        (plan_late, wakes) in valid_run(),
        injections in proptest::collection::vec(proptest::collection::vec(corruption(), 0..4), 1..8),
    ) {
        let spec = preset_run(PRESETS[p], None);
        assert!(wakes.iter().all(|w| w.sample_time_ns <= spec.trigger.horizon));
        let inputs = inputs_of(plan_late, &wakes);
        let mut clean = ControllerLogic::new(&spec);
        let expected: Vec<Output> = inputs.iter().map(|i| apply(&mut clean, &spec, i)).collect();
        prop_assert_eq!(clean.rejected(), 0);
        let mut fuzzed = ControllerLogic::new(&spec);
        let mut expecting = Expecting {
            horizon: spec.trigger.horizon,
            plan: false,
            next: 0,
            last: None,
            waiting: false,
        };
        let mut injected = 0;
        for (i, (input, expected)) in inputs.iter().zip(&expected).enumerate() {
            let template = match input {
                Input::Wake(w) => Some(w),
                Input::Plan => None,
            };
            for c in &injections[i % injections.len()] {
                let bad = expecting.corrupt(c, template);
                let out = fuzzed.on_wake(&bad);
                prop_assert!(out.is_err(), "corruption accepted: {:?} -> {:?}", bad, out);
                injected += 1;
            }
            prop_assert_eq!(&apply(&mut fuzzed, &spec, input), expected);
            expecting.update(input);
        }
        prop_assert_eq!(fuzzed.rejected(), injected);
    }
}

#[test]
fn computes_the_supervised_law_and_reports_the_switch() {
    let spec = stc_core::preset("paper-experiment").unwrap().compile().unwrap();
    let mut c = ControllerLogic::new(&spec);
    assert_eq!(c.on_wake(&wake(0, 0, -20.0, 0.0, 0.0)), Ok(None));
    let out0 = c.on_plan(spec.plan.clone()).unwrap().unwrap();
    assert_eq!((out0.update_index, out0.phase, out0.has_switch), (0, 0, 0));
    assert!(out0.lyapunov_rate < 0.0);
    let out1 = c.on_wake(&wake(1, 5_000, -0.5, 0.0, 0.0)).unwrap().unwrap();
    assert_eq!((out1.phase, out1.has_switch, out1.switch_time_ns), (1, 1, 5_000));
    assert_eq!(out1.reference_epoch_ns, 5_000);
}

#[test]
fn rejects_bad_wake_ups() {
    let spec = stc_core::preset("paper-reach").unwrap().compile().unwrap();
    let mut c = ControllerLogic::new(&spec);
    c.on_plan(spec.plan.clone()).unwrap();
    assert_eq!(
        c.on_wake(&wake(0, 0, f64::INFINITY, 0.0, 0.0)),
        Err(Refusal::NotFinite("wake-up"))
    );
    assert_eq!(
        c.on_wake(&wake(2, 0, 1.0, 0.0, 0.0)),
        Err(Refusal::UnexpectedUpdate {
            message: "wake-up",
            expected: 0,
            got: 2
        })
    );
    assert!(c.on_wake(&wake(0, 0, 1.0, 0.0, 0.0)).unwrap().is_some());
}

#[test]
fn every_rejection_is_counted_and_changes_nothing() {
    let spec = stc_core::preset("paper-experiment").unwrap().compile().unwrap();
    let mut c = ControllerLogic::new(&spec);
    let mut fresh = ControllerLogic::new(&spec);
    c.on_plan(spec.plan.clone()).unwrap();
    fresh.on_plan(spec.plan.clone()).unwrap();
    assert_eq!(c.rejected(), 0);
    assert!(matches!(
        c.on_wake(&wake(0, -1, -20.0, 0.0, 0.0)),
        Err(Refusal::BadInstants { .. })
    ));
    assert!(matches!(
        c.on_wake(&wake(0, spec.trigger.horizon + 1, -20.0, 0.0, 0.0)),
        Err(Refusal::BadInstants { .. })
    ));
    // A finite pose so far away that V overflows: nothing is published.
    assert_eq!(
        c.on_wake(&wake(0, 0, -1e200, 0.0, 0.0)),
        Err(Refusal::NonFiniteOutput(0))
    );
    assert_eq!(
        c.on_wake(&wake(0, 0, -20.0, 0.0, 0.0)),
        fresh.on_wake(&wake(0, 0, -20.0, 0.0, 0.0))
    );
    // Time going backwards, or standing still.
    assert!(matches!(
        c.on_wake(&wake(1, 0, -0.5, 0.0, 0.0)),
        Err(Refusal::BadInstants { index: 1, .. })
    ));
    assert_eq!(
        c.on_wake(&wake(1, 1_000, f64::NAN, 0.0, 0.0)),
        Err(Refusal::NotFinite("wake-up"))
    );
    assert_eq!(c.rejected(), 5);
    // Near the path's start: the supervisor switches, as it would without the refusals.
    let out = c.on_wake(&wake(1, 5_000, -0.5, 0.0, 0.0));
    assert_eq!(out, fresh.on_wake(&wake(1, 5_000, -0.5, 0.0, 0.0)));
    assert_eq!(out.unwrap().unwrap().has_switch, 1);
    assert_eq!(c.rejected(), 5);
}

#[test]
fn a_waiting_wake_up_with_a_non_finite_output_is_dropped_and_expected_again() {
    let spec = stc_core::preset("paper-reach").unwrap().compile().unwrap();
    let mut c = ControllerLogic::new(&spec);
    assert_eq!(c.on_wake(&wake(0, 0, -1e200, 0.0, 0.0)), Ok(None));
    assert_eq!(c.on_plan(spec.plan.clone()), Err(Refusal::NonFiniteOutput(0)));
    assert_eq!(c.rejected(), 1);
    let mut fresh = ControllerLogic::new(&spec);
    fresh.on_plan(spec.plan.clone()).unwrap();
    assert_eq!(
        c.on_wake(&wake(0, 0, -10.0, 0.0, 0.0)),
        fresh.on_wake(&wake(0, 0, -10.0, 0.0, 0.0))
    );
}
