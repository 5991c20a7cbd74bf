//! Property tests of the scheduler's message validation: whatever arrives, in whatever order,
//! [`SchedulerLogic`] never panics, refuses what is invalid with an `Err` (counted in
//! `rejected()`), and a refused message changes nothing: the messages it accepts are handled
//! exactly as a fresh scheduler fed only those messages handles them.

use ipc_types::messages::{Command, ControlOutput, Header, Measurement, PredictionMsg, Wake};
use ipc_types::Refusal;
use proptest::prelude::*;

use super::{
    mask, mutate_control, mutate_measurement, non_finite, preset_run, wild_code, wild_f64, wild_index,
    wild_time, Mask, PRESETS,
};
use stc_core::plant::IdealPlant;
use stc_core::{Nanos, RunSpec, Velocity};
use stc_tasks::controller::ControllerLogic;
use stc_tasks::scheduler::SchedulerLogic;

const TRIGGERS: [&str; 4] = ["lyapunov", "periodic:0.5", "error:0.25", "lyapunov:0.5"];

/// One message into the scheduler.
#[derive(Clone, Debug)]
enum Input {
    Plan(u64),
    Measurement(Measurement),
    Control(ControlOutput),
}

/// What the scheduler answered.
#[derive(Clone, Debug, PartialEq)]
enum Output {
    Plan(Result<Option<Wake>, Refusal>),
    Measurement(Result<Option<Wake>, Refusal>),
    Control(Result<(PredictionMsg, Command), Refusal>),
}

impl Output {
    fn is_ok(&self) -> bool {
        match self {
            Output::Plan(r) | Output::Measurement(r) => r.is_ok(),
            Output::Control(r) => r.is_ok(),
        }
    }
}

fn apply(s: &mut SchedulerLogic, spec: &RunSpec, input: &Input) -> Output {
    match input {
        Input::Plan(v) => Output::Plan(s.accept_plan(*v, spec.plan.clone())),
        Input::Measurement(m) => Output::Measurement(s.on_measurement(m)),
        Input::Control(o) => Output::Control(s.on_control(o)),
    }
}

/// The valid messages of a whole run, as the plant and the controller would send them, with
/// the scheduler's answers: the plan (version 1) first or after the first measurement.
fn clean_run(spec: &RunSpec, plan_late: bool) -> Vec<(Input, Output)> {
    let mut s = SchedulerLogic::new(spec.clone());
    let mut plant = IdealPlant::new(spec.start);
    let mut controller = ControllerLogic::new(spec);
    controller.on_plan(spec.plan.clone()).unwrap();
    let mut out = Vec::new();
    let step = |s: &mut SchedulerLogic, input: Input, out: &mut Vec<(Input, Output)>| {
        let o = apply(s, spec, &input);
        assert!(o.is_ok(), "valid input refused: {input:?} -> {o:?}");
        out.push((input, o.clone()));
        o
    };
    if !plan_late {
        step(&mut s, Input::Plan(1), &mut out);
    }
    for k in 0.. {
        let pose = plant.pose();
        let m = Measurement {
            header: Header::at(plant.time()),
            sample_time_ns: plant.time(),
            x: pose.x,
            y: pose.y,
            theta: pose.theta,
            update_index: k,
            ..Default::default()
        };
        let mut wake = match step(&mut s, Input::Measurement(m), &mut out) {
            Output::Measurement(Ok(w)) => w,
            other => panic!("{other:?}"),
        };
        if plan_late && k == 0 {
            wake = match step(&mut s, Input::Plan(1), &mut out) {
                Output::Plan(Ok(w)) => w,
                other => panic!("{other:?}"),
            };
        }
        let wake = wake.expect("a wake-up once the plan is known");
        let o = controller
            .on_wake(&wake)
            .expect("the controller answers a valid wake-up")
            .expect("the controller has the plan");
        let cmd = match step(&mut s, Input::Control(o), &mut out) {
            Output::Control(Ok((_, cmd))) => cmd,
            other => panic!("{other:?}"),
        };
        let mut samples = Vec::new();
        plant.hold(
            Velocity::new(cmd.v, cmd.w),
            cmd.t_next_ns,
            spec.metric_step,
            &mut samples,
        );
        if s.is_last(&cmd) {
            break;
        }
    }
    assert_eq!(s.rejected(), 0);
    out
}

/// The instants of the scheduler's periodic grids (and the horizon) in the fuzzed runs.
fn grid_instant() -> impl Strategy<Value = Nanos> {
    (0..13i64).prop_map(|k| k * 500_000_000)
}

fn wild_measurement() -> impl Strategy<Value = Measurement> {
    (
        wild_time(grid_instant()),
        wild_f64(-30.0..30.0),
        wild_f64(-30.0..30.0),
        wild_f64(-30.0..30.0),
        wild_index(0..6),
    )
        .prop_map(|(t, x, y, theta, k)| Measurement {
            header: Header::at(t),
            sample_time_ns: t,
            x,
            y,
            theta,
            update_index: k,
            ..Default::default()
        })
}

fn wild_control() -> impl Strategy<Value = ControlOutput> {
    (
        wild_index(0..6),
        [
            wild_f64(-30.0..30.0),
            wild_f64(-30.0..30.0),
            wild_f64(-30.0..30.0),
            wild_f64(-30.0..30.0),
        ],
        [wild_code(0..3), wild_code(0..3), wild_code(0..3)],
        prop_oneof![
            Just((0i64, 0i64)),
            (wild_time(grid_instant()), wild_time(grid_instant()))
        ],
    )
        .prop_map(
            |(k, [v, w, lyapunov, lyapunov_rate], [phase, stopped, has_switch], (st, ep))| ControlOutput {
                header: Header::at(0),
                update_index: k,
                v,
                w,
                lyapunov,
                lyapunov_rate,
                phase,
                stopped,
                has_switch,
                switch_time_ns: st,
                reference_epoch_ns: ep,
            },
        )
}

/// Arbitrary values for some fields of a message (the bits of `mask` say which).
#[derive(Clone, Debug)]
struct Mutation {
    mask: Mask,
    floats: [f64; 4],
    times: [Nanos; 2],
    index: u64,
    codes: [u8; 3],
}

fn mutation() -> impl Strategy<Value = Mutation> {
    (
        mask(),
        [
            wild_f64(-30.0..30.0),
            wild_f64(-30.0..30.0),
            wild_f64(-30.0..30.0),
            wild_f64(-30.0..30.0),
        ],
        [wild_time(grid_instant()), wild_time(grid_instant())],
        wild_index(0..6),
        [wild_code(0..3), wild_code(0..3), wild_code(0..3)],
    )
        .prop_map(|(mask, floats, times, index, codes)| Mutation {
            mask,
            floats,
            times,
            index,
            codes,
        })
}

impl Mutation {
    /// `input` with the selected fields replaced.
    fn apply(&self, input: &Input) -> Input {
        match *input {
            Input::Plan(mut v) => {
                self.mask.set(0, &mut v, self.index);
                Input::Plan(v)
            }
            Input::Measurement(mut m) => {
                let [x, y, theta, _] = self.floats;
                mutate_measurement(&mut m, self.mask, [x, y, theta], self.times[0], self.index);
                Input::Measurement(m)
            }
            Input::Control(mut o) => {
                mutate_control(&mut o, self.mask, self.floats, self.codes, self.times, self.index);
                Input::Control(o)
            }
        }
    }
}

/// One step of an arbitrary sequence.
#[derive(Clone, Debug)]
enum Step {
    /// An arbitrary message.
    Wild(Input),
    /// The next message of a valid run (so that the sequence reaches states deep in a run).
    Next,
    /// The next message of a valid run with some fields arbitrary, not consuming it.
    Mutated(Mutation),
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        1 => prop_oneof![0..4u64, any::<u64>()].prop_map(|v| Step::Wild(Input::Plan(v))),
        2 => wild_measurement().prop_map(|m| Step::Wild(Input::Measurement(m))),
        2 => wild_control().prop_map(|o| Step::Wild(Input::Control(o))),
        4 => Just(Step::Next),
        4 => mutation().prop_map(Step::Mutated),
    ]
}

/// A corruption of the message expected next, chosen to be invalid whatever else it holds.
#[derive(Clone, Debug)]
struct Corruption {
    which: u8,
    bad: f64,
    n: u64,
    code: u8,
}

fn corruption() -> impl Strategy<Value = Corruption> {
    (any::<u8>(), non_finite(), any::<u64>(), any::<u8>()).prop_map(|(which, bad, n, code)| Corruption {
        which,
        bad,
        n,
        code,
    })
}

/// What the scheduler expects next, tracked from the valid messages fed so far.
#[derive(Clone, Copy, Debug)]
struct Expecting {
    horizon: Nanos,
    plan: Option<u64>,
    next_measurement: u64,
    earliest: Nanos,
    /// The measurement being served or waiting for the plan.
    pending: Option<Measurement>,
    over: bool,
    last_control: ControlOutput,
}

impl Expecting {
    fn new(horizon: Nanos) -> Self {
        Self {
            horizon,
            plan: None,
            next_measurement: 0,
            earliest: 0,
            pending: None,
            over: false,
            last_control: ControlOutput::default(),
        }
    }

    fn update(&mut self, input: &Input, out: &Output) {
        match (input, out) {
            (Input::Plan(v), _) => {
                self.plan = Some(*v);
            }
            (Input::Measurement(m), _) => {
                self.next_measurement = m.update_index + 1;
                self.pending = Some(*m);
            }
            (Input::Control(o), Output::Control(Ok((p, _)))) => {
                self.pending = None;
                self.earliest = p.t_next_ns;
                self.over = p.t_next_ns >= self.horizon;
                self.last_control = *o;
            }
            _ => unreachable!("only valid messages update the expectation"),
        }
    }

    /// A message that the scheduler in this state must refuse.
    fn corrupt(&self, c: &Corruption) -> Input {
        let horizon = self.horizon;
        let k = self.next_measurement;
        let m = Measurement {
            header: Header::at(self.earliest),
            sample_time_ns: self.earliest,
            x: 1.0,
            y: 2.0,
            theta: 0.5,
            update_index: k,
            ..Default::default()
        };
        // The control template: answers the pending measurement, all else valid.
        let t_k = self.pending.map(|m| m.sample_time_ns).unwrap_or(0);
        let mut o = self.last_control;
        o.update_index = self.pending.map(|m| m.update_index).unwrap_or(k);
        let spread = (c.n % 1_000_000_000) as i64;
        let busy = self.pending.is_some() || self.over;
        match c.which % 12 {
            0 => {
                let mut m = m;
                match c.code % 3 {
                    0 => m.x = c.bad,
                    1 => m.y = c.bad,
                    _ => m.theta = c.bad,
                }
                Input::Measurement(m)
            }
            1 => Input::Measurement(Measurement {
                update_index: k.wrapping_add(1 + c.n % u64::MAX),
                ..m
            }),
            2 => Input::Measurement(Measurement {
                sample_time_ns: self.earliest - 1 - spread,
                ..m
            }),
            3 => Input::Measurement(Measurement {
                sample_time_ns: horizon + 1 + spread,
                ..m
            }),
            4 if busy => Input::Measurement(m),
            5 => {
                match c.code % 4 {
                    0 => o.v = c.bad,
                    1 => o.w = c.bad,
                    2 => o.lyapunov = c.bad,
                    _ => o.lyapunov_rate = c.bad,
                }
                Input::Control(o)
            }
            6 => {
                o.phase = 2 + c.code % 254;
                Input::Control(o)
            }
            7 => {
                let v = 2 + c.code % 254;
                if c.n & 1 == 0 {
                    o.stopped = v;
                } else {
                    o.has_switch = v;
                }
                Input::Control(o)
            }
            8 => {
                if o.has_switch == 0 {
                    o.reference_epoch_ns = 1 + spread;
                } else {
                    o.switch_time_ns = o.reference_epoch_ns.wrapping_add(1 + spread);
                }
                Input::Control(o)
            }
            9 => {
                o.update_index = o.update_index.wrapping_add(1 + c.n % u64::MAX);
                Input::Control(o)
            }
            10 => {
                (o.has_switch, o.switch_time_ns, o.reference_epoch_ns) =
                    (1, t_k + 1 + spread, t_k + 1 + spread);
                Input::Control(o)
            }
            // An older version (the same plan under the version in use is a repeat from a
            // restarted generator, accepted; a different plan under it is a unit test).
            11 if self.plan.is_some() => Input::Plan(self.plan.unwrap_or(0).saturating_sub(1 + c.n % 3)),
            _ => {
                // A measurement with a non-finite pose is refused in every state.
                Input::Measurement(Measurement { x: f64::NAN, ..m })
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Arbitrary messages in arbitrary order: no panic; every `Err` is counted; what is
    /// accepted is answered exactly as by a fresh scheduler fed only the accepted messages.
    #[test]
    fn arbitrary_messages_never_panic_and_refusals_change_nothing(
        p in 0..PRESETS.len(),
        t in 0..TRIGGERS.len(),
        plan_late in any::<bool>(),
        steps in proptest::collection::vec(step(), 0..60),
    ) {
        let spec = preset_run(PRESETS[p], Some(TRIGGERS[t]));
        let mut valid = clean_run(&spec, plan_late).into_iter().map(|(input, _)| input).peekable();
        let mut fuzzed = SchedulerLogic::new(spec.clone());
        let mut clean = SchedulerLogic::new(spec.clone());
        let mut refused = 0;
        for step in steps {
            let input = match step {
                Step::Wild(input) => input,
                Step::Next => match valid.next() {
                    Some(input) => input,
                    None => continue,
                },
                Step::Mutated(m) => match valid.peek() {
                    Some(input) => m.apply(input),
                    None => continue,
                },
            };
            let input = &input;
            let out = apply(&mut fuzzed, &spec, input);
            if out.is_ok() {
                prop_assert_eq!(&apply(&mut clean, &spec, input), &out, "{:?}", input);
            } else {
                refused += 1;
            }
            prop_assert_eq!(fuzzed.rejected(), refused);
        }
        prop_assert_eq!(clean.rejected(), 0);
        prop_assert_eq!(fuzzed.plan_version(), clean.plan_version());
    }

    /// A whole valid run with corrupted messages injected before every valid one: each
    /// corruption is refused, and the run's answers are those of the clean run.
    #[test]
    fn a_run_with_injected_corruptions_equals_the_clean_run(
        p in 0..PRESETS.len(),
        t in 0..TRIGGERS.len(),
        plan_late in any::<bool>(),
        injections in proptest::collection::vec(proptest::collection::vec(corruption(), 0..4), 1..16),
    ) {
        let spec = preset_run(PRESETS[p], Some(TRIGGERS[t]));
        let run = clean_run(&spec, plan_late);
        let mut fuzzed = SchedulerLogic::new(spec.clone());
        let mut expecting = Expecting::new(spec.trigger.horizon);
        let mut injected = 0;
        for (i, (input, expected)) in run.iter().enumerate() {
            for c in &injections[i % injections.len()] {
                let bad = expecting.corrupt(c);
                let out = apply(&mut fuzzed, &spec, &bad);
                prop_assert!(!out.is_ok(), "corruption accepted: {:?} -> {:?}", bad, out);
                injected += 1;
            }
            prop_assert_eq!(&apply(&mut fuzzed, &spec, input), expected);
            expecting.update(input, expected);
        }
        prop_assert_eq!(fuzzed.rejected(), injected);
        // After the last command nothing more is accepted.
        let after = expecting.corrupt(&Corruption { which: 4, bad: 0.0, n: 0, code: 0 });
        prop_assert!(!apply(&mut fuzzed, &spec, &after).is_ok());
    }
}
