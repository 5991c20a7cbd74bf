//! Property tests of the monitor's validation: whatever arrives on its topics, in whatever
//! order, [`MonitorLogic`] never panics, never records an invalid controller output,
//! prediction, ground truth, measurement or command (each is counted in `rejected()`), and a
//! refused message changes nothing but the count (and, for measurements and commands, the
//! channel accounting: they still used the channel). A valid run's messages, in any
//! interleaving of the topics, give the in-process simulator's report bit for bit.

use ipc_types::messages::{
    Command, ControlOutput, GroundTruthHeader, Header, Measurement, PoseSampleWire, PredictionMsg,
};
use ipc_types::Refusal;
use proptest::prelude::*;

use super::{
    mask, mutate_control, mutate_measurement, non_finite, preset_run, wild_code, wild_f64, wild_index,
    wild_time, Mask, HORIZON, PRESETS,
};
use stc_core::{Nanos, Phase, RunReport, RunSpec, Velocity};
use stc_tasks::monitor::{MonitorLogic, PublisherCounts};

const TRIGGERS: [&str; 3] = ["lyapunov", "periodic:0.5", "error:0.25"];

/// One message into the monitor.
#[derive(Clone, Debug)]
enum Msg {
    Plan,
    Measurement(Measurement),
    Command(Command),
    Control(ControlOutput),
    Prediction(PredictionMsg),
    Truth(GroundTruthHeader, Vec<PoseSampleWire>),
}

/// The topics, in the order of [`Run::topics`].
const TOPICS: usize = 6;

/// The messages of one valid run, per topic, and the in-process report of that run.
struct Run {
    spec: RunSpec,
    topics: [Vec<Msg>; TOPICS],
    report: RunReport,
}

/// The messages the services would send in the run the in-process simulator makes.
fn valid_run(spec: RunSpec) -> Run {
    let (report, trace) = stc_core::simulate_traced(&spec).unwrap();
    let horizon = spec.trigger.horizon;
    let mut topics: [Vec<Msg>; TOPICS] = Default::default();
    topics[0].push(Msg::Plan);
    let mut samples = trace.samples.iter().peekable();
    for (k, u) in trace.updates.iter().enumerate() {
        let r = u.record;
        let k = k as u64;
        let header = |t| Header { t_ns: t, seq: k + 1 };
        topics[1].push(Msg::Measurement(Measurement {
            header: header(r.t),
            sample_time_ns: r.t,
            x: u.measured.x,
            y: u.measured.y,
            theta: u.measured.theta,
            update_index: k,
            ..Default::default()
        }));
        topics[2].push(Msg::Command(Command {
            header: header(r.t),
            update_index: k,
            v: r.u.v,
            w: r.u.w,
            t_k_ns: r.t,
            t_next_ns: r.next,
            apply_from_ns: r.t,
            ..Default::default()
        }));
        topics[3].push(Msg::Control(ControlOutput {
            header: header(r.t),
            update_index: k,
            v: r.u.v,
            w: r.u.w,
            lyapunov: r.lyapunov,
            lyapunov_rate: r.lyapunov_rate,
            phase: r.phase.code(),
            stopped: (r.phase == Phase::Approaching && r.u == Velocity::ZERO) as u8,
            has_switch: r.switch_time.is_some() as u8,
            switch_time_ns: r.switch_time.unwrap_or(0),
            reference_epoch_ns: r.switch_time.unwrap_or(0),
        }));
        topics[4].push(Msg::Prediction(PredictionMsg {
            header: header(r.t),
            update_index: k,
            t_k_ns: r.t,
            t_next_ns: r.next,
            reason: r.reason.code(),
            plan_version: 1,
        }));
        let mut interval = Vec::new();
        while let Some(s) = samples.next_if(|s| s.t < r.next) {
            interval.push(PoseSampleWire {
                t_ns: s.t,
                x: s.pose.x,
                y: s.pose.y,
                theta: s.pose.theta,
            });
        }
        topics[5].push(Msg::Truth(
            GroundTruthHeader {
                header: header(r.t),
                interval_index: k,
                updates_before: k + 1,
                interval_start_ns: r.t,
                interval_end_ns: r.next,
                is_final: (r.next >= horizon) as u8,
            },
            interval,
        ));
    }
    Run { spec, topics, report }
}

/// A message for a failure report (ground truth without its hundreds of samples).
fn brief(msg: &Msg) -> String {
    match msg {
        Msg::Truth(h, s) => format!(
            "Truth({h:?}, {} samples, first {:?}, last {:?})",
            s.len(),
            s.first(),
            s.last()
        ),
        other => format!("{other:?}"),
    }
}

fn apply(m: &mut MonitorLogic, run: &Run, msg: &Msg) -> Result<(), Refusal> {
    match msg {
        Msg::Plan => {
            m.on_plan(run.spec.plan.clone());
            Ok(())
        }
        Msg::Measurement(x) => m.try_on_measurement(x),
        Msg::Command(x) => m.try_on_command(x),
        Msg::Control(x) => m.try_on_control(x),
        Msg::Prediction(x) => m.try_on_prediction(x),
        Msg::Truth(h, s) => m.try_on_ground_truth(h, s),
    }
}

fn monitor(run: &Run) -> MonitorLogic {
    MonitorLogic::new(
        &run.spec.name,
        &run.spec.trigger.rule.label(),
        run.spec.trigger.horizon,
    )
}

/// Everything the monitor has recorded (not the channel accounting).
fn recorded(m: &mut MonitorLogic) -> (String, u64, bool, String) {
    let report = m.summary("sim", PublisherCounts::default()).report;
    (
        format!("{report:?} {:?} {:?}", m.lateness(), m.take_poses()),
        m.updates_recorded(),
        m.run_complete(),
        // Bit patterns, so that -0.0 and 0.0 or two NaNs are told apart.
        format!(
            "{:x?}",
            [report.d_rms_m, report.final_distance_m].map(f64::to_bits)
        ),
    )
}

/// Arbitrary field values; `mask` says which fields of a valid message they replace.
#[derive(Clone, Debug)]
struct Mutation {
    mask: Mask,
    floats: [f64; 4],
    times: [Nanos; 3],
    index: u64,
    seq: u64,
    codes: [u8; 3],
    samples: Vec<PoseSampleWire>,
}

fn wild_samples() -> impl Strategy<Value = Vec<PoseSampleWire>> {
    proptest::collection::vec(
        (
            wild_time(Just(HORIZON)),
            wild_f64(-30.0..30.0),
            wild_f64(-30.0..30.0),
            wild_f64(-30.0..30.0),
        )
            .prop_map(|(t_ns, x, y, theta)| PoseSampleWire { t_ns, x, y, theta }),
        0..4,
    )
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
        [
            wild_time(Just(HORIZON)),
            wild_time(Just(HORIZON)),
            wild_time(Just(HORIZON)),
        ],
        wild_index(0..8),
        prop_oneof![0..40u64, any::<u64>()],
        [wild_code(0..7), wild_code(0..7), wild_code(0..7)],
        wild_samples(),
    )
        .prop_map(|(mask, floats, times, index, seq, codes, samples)| Mutation {
            mask,
            floats,
            times,
            index,
            seq,
            codes,
            samples,
        })
}

impl Mutation {
    fn on(&self, bit: u16) -> bool {
        self.mask.on(bit)
    }

    fn set<T>(&self, bit: u16, field: &mut T, value: T) {
        self.mask.set(bit, field, value)
    }

    /// `msg` with the selected fields replaced.
    fn apply(&self, msg: &Msg) -> Msg {
        let [f0, f1, f2, _] = self.floats;
        let [t0, t1, t2] = self.times;
        let c0 = self.codes[0];
        let mut msg = msg.clone();
        match &mut msg {
            Msg::Plan => {}
            Msg::Measurement(m) => {
                mutate_measurement(m, self.mask, [f0, f1, f2], t0, self.index);
                self.set(5, &mut m.header.seq, self.seq);
            }
            Msg::Command(c) => {
                self.set(0, &mut c.v, f0);
                self.set(1, &mut c.w, f1);
                self.set(2, &mut c.t_k_ns, t0);
                self.set(3, &mut c.t_next_ns, t1);
                self.set(4, &mut c.update_index, self.index);
                self.set(5, &mut c.header.seq, self.seq);
            }
            Msg::Control(o) => mutate_control(o, self.mask, self.floats, self.codes, [t0, t1], self.index),
            Msg::Prediction(p) => {
                self.set(0, &mut p.reason, c0);
                self.set(1, &mut p.t_k_ns, t0);
                self.set(2, &mut p.t_next_ns, t1);
                self.set(3, &mut p.update_index, self.index);
            }
            Msg::Truth(h, s) => {
                self.set(0, &mut h.interval_index, self.index);
                self.set(1, &mut h.interval_start_ns, t0);
                self.set(2, &mut h.interval_end_ns, t1);
                self.set(3, &mut h.is_final, c0);
                if self.on(4) {
                    *s = self.samples.clone();
                }
                if self.on(5) && !s.is_empty() {
                    let i = (t2.unsigned_abs() as usize) % s.len();
                    s[i] = PoseSampleWire {
                        t_ns: if self.on(6) { t2 } else { s[i].t_ns },
                        x: f0,
                        y: f1,
                        theta: f2,
                    };
                }
            }
        }
        msg
    }
}

/// One step of an arbitrary sequence, on topic `topic % TOPICS`.
#[derive(Clone, Debug)]
enum Step {
    /// The next message of the valid run on the topic.
    Next(usize),
    /// That message with some fields arbitrary (it stays the next one).
    Mutated(usize, Mutation),
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        1 => (0..TOPICS).prop_map(Step::Next),
        1 => (1..TOPICS, mutation()).prop_map(|(t, m)| Step::Mutated(t, m)),
    ]
}

/// A corruption of the next message on a topic, chosen to be invalid in the current state.
#[derive(Clone, Debug)]
struct Corruption {
    topic: usize,
    which: u8,
    bad: f64,
    n: u64,
}

fn corruption() -> impl Strategy<Value = Corruption> {
    (1..TOPICS, any::<u8>(), non_finite(), any::<u64>()).prop_map(|(topic, which, bad, n)| Corruption {
        topic,
        which,
        bad,
        n,
    })
}

impl Corruption {
    /// `next` is the next valid message on the topic (the last one again once the topic is
    /// exhausted: then a duplicate), `prev` the last valid one fed, `fed` how many were fed.
    fn apply(&self, next: &Msg, prev: Option<&Msg>, fed: u64, horizon: Nanos) -> Msg {
        let spread = (self.n % 1_000_000_000) as i64;
        let other_index = fed.wrapping_add(1 + self.n % u64::MAX);
        let mut msg = next.clone();
        match &mut msg {
            Msg::Plan => unreachable!("the plan is not corrupted"),
            Msg::Measurement(m) => match self.which % 4 {
                0 => m.x = self.bad,
                1 => m.update_index = other_index,
                2 => {
                    m.sample_time_ns = match prev {
                        Some(Msg::Measurement(p)) => p.sample_time_ns - spread,
                        _ => -1 - spread,
                    }
                }
                _ => m.sample_time_ns = horizon + 1 + spread,
            },
            Msg::Command(c) => match self.which % 5 {
                0 => c.w = self.bad,
                1 => c.update_index = other_index,
                2 => c.t_next_ns = c.t_k_ns - spread,
                3 => c.t_next_ns = horizon + 1 + spread,
                _ => {
                    c.t_k_ns = match prev {
                        Some(Msg::Command(p)) => p.t_next_ns - 1 - spread,
                        _ => -1 - spread,
                    }
                }
            },
            Msg::Control(o) => match self.which % 6 {
                0 => o.lyapunov = self.bad,
                1 => o.phase = 2 + (self.n % 254) as u8,
                2 => o.has_switch = 2 + (self.n % 254) as u8,
                3 => o.reference_epoch_ns = o.switch_time_ns.wrapping_add(1 + spread),
                4 => o.update_index = other_index,
                _ => {
                    let t = horizon + 1 + spread;
                    (o.has_switch, o.switch_time_ns, o.reference_epoch_ns) = (1, t, t);
                }
            },
            Msg::Prediction(p) => match self.which % 5 {
                0 => p.reason = 6 + (self.n % 250) as u8,
                1 => p.update_index = other_index,
                2 => p.t_next_ns = p.t_k_ns - spread,
                3 => p.t_next_ns = horizon + 1 + spread,
                _ => {
                    p.t_k_ns = match prev {
                        Some(Msg::Prediction(q)) => q.t_next_ns - 1 - spread,
                        _ => -1 - spread,
                    }
                }
            },
            Msg::Truth(h, s) => match self.which % 6 {
                0 => match s.len() {
                    0 => s.push(PoseSampleWire {
                        t_ns: h.interval_start_ns,
                        x: 0.0,
                        y: self.bad,
                        theta: 0.0,
                    }),
                    n => s[self.n as usize % n].y = self.bad,
                },
                1 => h.interval_index = other_index,
                2 => h.is_final = 2 + (self.n % 254) as u8,
                3 => {
                    h.is_final = 1;
                    h.interval_end_ns = h.interval_end_ns.min(horizon - 1);
                }
                4 => s.push(PoseSampleWire {
                    t_ns: h.interval_end_ns,
                    x: 0.0,
                    y: 0.0,
                    theta: 0.0,
                }),
                _ => {
                    h.interval_start_ns = match prev {
                        Some(Msg::Truth(q, _)) => q.interval_end_ns - 1 - spread,
                        _ => -1 - spread,
                    }
                }
            },
        }
        msg
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// A valid run's messages in any interleaving of the topics give the simulator's report
    /// bit for bit; with corruptions injected, each one is refused and the result is the same.
    #[test]
    fn any_interleaving_with_injected_corruptions_gives_the_simulators_report(
        p in 0..PRESETS.len(),
        t in 0..TRIGGERS.len(),
        order in proptest::collection::vec(0..TOPICS, 0..200),
        injections in proptest::collection::vec(proptest::collection::vec(corruption(), 0..3), 1..16),
    ) {
        let run = valid_run(preset_run(PRESETS[p], Some(TRIGGERS[t])));
        let horizon = run.spec.trigger.horizon;
        let mut fuzzed = monitor(&run);
        let mut clean = monitor(&run);
        let mut fed = [0usize; TOPICS];
        let mut injected = [0u64; TOPICS];
        // The chosen order, then whatever is left, topic by topic.
        let tail = (0..TOPICS).flat_map(|topic| vec![topic; run.topics[topic].len()]);
        for (i, topic) in order.into_iter().chain(tail).enumerate() {
            let Some(msg) = run.topics[topic].get(fed[topic]) else { continue };
            for c in &injections[i % injections.len()] {
                let queue = &run.topics[c.topic];
                let n = fed[c.topic];
                let prev = n.checked_sub(1).map(|i| &queue[i]);
                let next = queue.get(n).unwrap_or(&queue[queue.len() - 1]);
                let bad = c.apply(next, prev, n as u64, horizon);
                let r = apply(&mut fuzzed, &run, &bad);
                prop_assert!(r.is_err(), "corruption accepted: {}", brief(&bad));
                injected[c.topic] += 1;
            }
            prop_assert_eq!(apply(&mut fuzzed, &run, msg), Ok(()));
            prop_assert_eq!(apply(&mut clean, &run, msg), Ok(()));
            fed[topic] += 1;
        }
        prop_assert_eq!(fuzzed.rejected(), injected.iter().sum::<u64>());
        prop_assert_eq!(clean.rejected(), 0);
        let (up, down) = fuzzed.link_counts();
        let (clean_up, clean_down) = clean.link_counts();
        prop_assert_eq!(up.publishes, clean_up.publishes + injected[1]);
        prop_assert_eq!(down.publishes, clean_down.publishes + injected[2]);
        let report = clean.summary("sim", PublisherCounts::default()).report;
        prop_assert_eq!(&report, &run.report);
        prop_assert_eq!(report.d_rms_m.to_bits(), run.report.d_rms_m.to_bits());
        prop_assert!(clean.run_complete());
        prop_assert_eq!(recorded(&mut fuzzed), recorded(&mut clean));
    }

    /// Valid messages and arbitrarily altered ones in arbitrary order: no panic; nothing
    /// non-finite reaches the report; what is accepted leaves the monitor exactly as a fresh
    /// monitor fed only the accepted messages.
    #[test]
    fn arbitrary_messages_never_panic_and_refusals_change_nothing(
        p in 0..PRESETS.len(),
        t in 0..TRIGGERS.len(),
        steps in proptest::collection::vec(step(), 0..120),
    ) {
        let run = valid_run(preset_run(PRESETS[p], Some(TRIGGERS[t])));
        let mut fuzzed = monitor(&run);
        let mut clean = monitor(&run);
        let mut fed = [0usize; TOPICS];
        let mut refused = 0;
        let mut refused_link = [0u64; 2];
        for step in steps {
            let (topic, mutation) = match step {
                Step::Next(topic) => (topic, None),
                Step::Mutated(topic, m) => (topic, Some(m)),
            };
            let Some(valid) = run.topics[topic].get(fed[topic]) else { continue };
            let msg = match &mutation {
                None => {
                    fed[topic] += 1;
                    valid.clone()
                }
                Some(m) => m.apply(valid),
            };
            match apply(&mut fuzzed, &run, &msg) {
                Ok(()) => prop_assert_eq!(apply(&mut clean, &run, &msg), Ok(()), "{}", brief(&msg)),
                Err(_) => {
                    refused += 1;
                    match msg {
                        Msg::Measurement(_) => refused_link[0] += 1,
                        Msg::Command(_) => refused_link[1] += 1,
                        _ => {}
                    }
                }
            }
            prop_assert_eq!(fuzzed.rejected(), refused);
        }
        prop_assert_eq!(clean.rejected(), 0);
        let (up, down) = fuzzed.link_counts();
        let (clean_up, clean_down) = clean.link_counts();
        prop_assert_eq!(up.publishes, clean_up.publishes + refused_link[0]);
        prop_assert_eq!(down.publishes, clean_down.publishes + refused_link[1]);
        let report = fuzzed.summary("sim", PublisherCounts::default()).report;
        // Accepted values are finite; a finite ground-truth pose astronomically far away can
        // still overflow d² to +inf, but nothing is ever NaN.
        prop_assert!(!report.d_rms_m.is_nan() && !report.final_distance_m.is_nan());
        prop_assert!(report.lyapunov_at_updates.iter().chain(&report.lyapunov_rate_at_updates).all(|v| v.is_finite()));
        prop_assert_eq!(recorded(&mut fuzzed), recorded(&mut clean));
    }
}
