//! Property tests of the plant's command validation, in lockstep and on the wall clock, ideal
//! and realistic: whatever commands arrive, in whatever order and at whatever instants, the
//! plant never panics, refuses invalid commands with an `Err`, and a refused command changes
//! nothing: the commands it accepts are answered exactly as by a fresh plant fed only those.
//! Then examples: holds, samples, refusals and the end of the run, in lockstep and on the wall
//! clock.

use ipc_types::messages::{Command, Header};
use ipc_types::Refusal;
use proptest::prelude::*;

use super::{
    corruption, mask, preset_run, short_run, wild_f64, wild_index, wild_time, Corruption, Mask, HORIZON,
    PRESETS,
};
use stc_core::{Nanos, RunSpec, Scenario};
use stc_runtime::ClockMode;
use stc_tasks::plant::{PlantLogic, PlantStep};

/// The paper presets (ideal plant) and the realistic P3-DX scenario, cut to a short run.
fn spec(i: usize) -> RunSpec {
    match PRESETS.get(i) {
        Some(preset) => preset_run(preset, None),
        None => {
            short_run(Scenario::from_toml(include_str!("../../../scenarios/p3dx-experiment.toml")).unwrap())
        }
    }
}

const SPECS: usize = PRESETS.len() + 1;

fn command(k: u64, t_k: Nanos, t_next: Nanos, v: f64, w: f64) -> Command {
    Command {
        header: Header::at(t_k),
        update_index: k,
        v,
        w,
        t_k_ns: t_k,
        t_next_ns: t_next,
        apply_from_ns: t_k,
        ..Default::default()
    }
}

/// A valid command schedule: consecutive updates, each interval positive, the last one
/// ending at the horizon; moderate velocities.
fn schedule() -> impl Strategy<Value = Vec<(Nanos, f64, f64)>> {
    proptest::collection::vec((1..1_500_000_000i64, -1.5..1.5f64, -3.0..3.0f64), 1..8).prop_map(|steps| {
        let mut t = 0;
        let mut out = Vec::new();
        for (dt, v, w) in steps {
            t = (t + dt).min(HORIZON);
            out.push((t, v, w));
            if t == HORIZON {
                break;
            }
        }
        if let Some(last) = out.last_mut() {
            last.0 = HORIZON;
        }
        out
    })
}

/// Arbitrary values for the fields of a command selected by `mask`.
#[derive(Clone, Debug)]
struct Mutation {
    mask: Mask,
    index: u64,
    v: f64,
    w: f64,
    t_k: Nanos,
    t_next: Nanos,
}

fn mutation() -> impl Strategy<Value = Mutation> {
    (
        mask(),
        wild_index(0..8),
        wild_f64(-3.0..3.0),
        wild_f64(-3.0..3.0),
        wild_time(Just(HORIZON)),
        wild_time(Just(HORIZON)),
    )
        .prop_map(|(mask, index, v, w, t_k, t_next)| Mutation {
            mask,
            index,
            v,
            w,
            t_k,
            t_next,
        })
}

impl Mutation {
    fn apply(&self, c: &Command) -> Command {
        let mut c = *c;
        self.mask.set(0, &mut c.update_index, self.index);
        self.mask.set(1, &mut c.v, self.v);
        self.mask.set(2, &mut c.w, self.w);
        self.mask.set(3, &mut c.t_k_ns, self.t_k);
        self.mask.set(4, &mut c.t_next_ns, self.t_next);
        c
    }
}

impl Corruption {
    fn apply(&self, c: &Command) -> Command {
        let spread = (self.n % 1_000_000_000) as i64;
        let mut c = *c;
        match self.which % 6 {
            0 => c.v = self.bad,
            1 => c.w = self.bad,
            2 => c.update_index = c.update_index.wrapping_add(1 + self.n % u64::MAX),
            3 => c.t_k_ns = c.t_k_ns.wrapping_add(1 + spread),
            4 => c.t_next_ns = c.t_k_ns - spread,
            _ => c.t_next_ns = HORIZON + 1 + spread,
        }
        c
    }
}

/// The command answering the plant's last measurement, from the schedule.
fn next_command(k: usize, t_k: Nanos, schedule: &[(Nanos, f64, f64)]) -> Option<Command> {
    schedule
        .get(k)
        .map(|&(t_next, v, w)| command(k as u64, t_k, t_next, v, w))
}

/// The `k`-th command of the schedule answering a measurement at `t_k` (past the schedule, a
/// stop until the horizon), with `mutation`'s fields if there is one.
fn fuzzed_command(
    k: usize,
    t_k: Nanos,
    schedule: &[(Nanos, f64, f64)],
    mutation: &Option<Mutation>,
) -> Command {
    let valid = next_command(k, t_k, schedule).unwrap_or(command(k as u64, t_k, HORIZON, 0.0, 0.0));
    match mutation {
        None => valid,
        Some(m) => m.apply(&valid),
    }
}

/// What the runner does in lockstep after an input: every deadline, at once.
fn settle(p: &mut PlantLogic, mut step: PlantStep) -> PlantStep {
    while let Some(d) = p.deadline() {
        let more = p.on_deadline(d);
        step.outputs.extend(more.outputs);
        step.done |= more.done;
    }
    step
}

/// The sample instant of the last measurement of a step.
fn sampled(step: &PlantStep) -> Option<Nanos> {
    step.measurements().last().map(|m| m.sample_time_ns)
}

/// Runs the lockstep plant through a schedule, optionally trying `extra(k, valid)` commands
/// before each valid one; returns the steps.
fn run_sim(
    spec: &RunSpec,
    schedule: &[(Nanos, f64, f64)],
    mut extra: impl FnMut(usize, &Command) -> Vec<Command>,
    mut on_extra: impl FnMut(&Command, &Result<PlantStep, Refusal>),
) -> Vec<PlantStep> {
    let mut p = PlantLogic::new(spec, ClockMode::Sim);
    let mut t_k = sampled(&p.start()).expect("the first measurement");
    let mut steps = Vec::new();
    for k in 0..schedule.len() {
        let cmd = next_command(k, t_k, schedule).unwrap();
        for bad in extra(k, &cmd) {
            let r = p.on_command(&bad, bad.t_k_ns.max(0));
            on_extra(&bad, &r);
        }
        let step = p.on_command(&cmd, t_k).expect("a valid command is accepted");
        let step = settle(&mut p, step);
        t_k = sampled(&step).unwrap_or(t_k);
        steps.push(step);
    }
    assert!(p.is_over());
    let late = command(schedule.len() as u64, HORIZON, HORIZON + 1, 0.0, 0.0);
    assert!(matches!(
        p.on_command(&late, HORIZON),
        Err(Refusal::RunOver { .. })
    ));
    steps
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Lockstep: a valid schedule with corrupted commands injected before each valid one,
    /// and after the end of the run; every corruption is refused, the steps are those of the
    /// clean run, bit for bit.
    #[test]
    fn sim_plant_refuses_corruptions_and_they_change_nothing(
        s in 0..SPECS,
        schedule in schedule(),
        injections in proptest::collection::vec(proptest::collection::vec(corruption(), 0..4), 1..8),
    ) {
        let spec = spec(s);
        let clean = run_sim(&spec, &schedule, |_, _| Vec::new(), |_, _| {});
        let mut accepted = Vec::new();
        let fuzzed = run_sim(
            &spec,
            &schedule,
            |k, cmd| injections[k % injections.len()].iter().map(|c| c.apply(cmd)).collect(),
            |bad, r| {
                if r.is_ok() {
                    accepted.push(*bad);
                }
            },
        );
        prop_assert!(accepted.is_empty(), "corruptions accepted: {:?}", accepted);
        prop_assert_eq!(format!("{fuzzed:?}"), format!("{clean:?}"));
    }

    /// Lockstep: valid commands and arbitrarily altered ones in arbitrary order; no panic,
    /// and the accepted ones are answered as by a fresh plant fed only those.
    #[test]
    fn sim_plant_never_panics_and_refusals_change_nothing(
        s in 0..SPECS,
        schedule in schedule(),
        steps in proptest::collection::vec(prop_oneof![Just(None), mutation().prop_map(Some)], 0..30),
    ) {
        let spec = spec(s);
        let mut fuzzed = PlantLogic::new(&spec, ClockMode::Sim);
        let mut clean = PlantLogic::new(&spec, ClockMode::Sim);
        prop_assert_eq!(fuzzed.start(), clean.start());
        let mut k = 0;
        let mut t_k = 0;
        for step in steps {
            // The next command of the schedule for the plant's current state.
            let cmd = fuzzed_command(k, t_k, &schedule, &step);
            let r = fuzzed.on_command(&cmd, t_k);
            if let Ok(out) = r {
                let a = settle(&mut fuzzed, out);
                let b = clean.on_command(&cmd, t_k).map(|o| settle(&mut clean, o));
                prop_assert_eq!(format!("{b:?}"), format!("{:?}", Ok::<_, Refusal>(a.clone())));
                k += 1;
                t_k = sampled(&a).unwrap_or(t_k);
            }
            prop_assert_eq!(fuzzed.is_over(), clean.is_over());
        }
    }

    /// Wall clock: commands and deadline polls at arbitrary instants, valid or altered; no
    /// panic; a refused command changes nothing.
    #[test]
    fn wall_plant_never_panics_and_refusals_change_nothing(
        s in 0..SPECS,
        schedule in schedule(),
        events in proptest::collection::vec(
            (prop_oneof![Just(None), mutation().prop_map(Some)], any::<bool>(), 0..2_000_000_000i64, wild_time(Just(HORIZON))),
            0..30,
        ),
    ) {
        let spec = spec(s);
        let mut fuzzed = PlantLogic::new(&spec, ClockMode::Wall);
        let mut clean = PlantLogic::new(&spec, ClockMode::Wall);
        prop_assert_eq!(fuzzed.start(), clean.start());
        let mut k = 0;
        let mut t_k = 0;
        let mut now: Nanos = 0;
        for (mutation, poll, dt, wild_now) in events {
            // Time moving on, sometimes jumping: the wall clock never goes back.
            let at = if dt % 5 == 0 { wild_now } else { now.saturating_add(dt) };
            now = now.max(at.clamp(0, 2 * HORIZON));
            if poll {
                let a = fuzzed.on_deadline(now);
                let b = clean.on_deadline(now);
                prop_assert_eq!(format!("{a:?}"), format!("{b:?}"));
                t_k = sampled(&a).unwrap_or(t_k);
                continue;
            }
            let cmd = fuzzed_command(k, t_k, &schedule, &mutation);
            let r = fuzzed.on_command(&cmd, now);
            if let Ok(a) = r {
                let b = clean.on_command(&cmd, now);
                prop_assert_eq!(format!("{b:?}"), format!("{:?}", Ok::<_, Refusal>(a)));
                k += 1;
            }
            prop_assert_eq!((fuzzed.deadline(), fuzzed.is_over()), (clean.deadline(), clean.is_over()));
        }
    }
}

/// The paper's reach preset at its own horizon (not cut like [`short_run`]): the examples' run.
fn paper_reach() -> RunSpec {
    stc_core::preset("paper-reach").unwrap().compile().unwrap()
}

#[test]
fn holds_a_command_to_its_next_instant_and_samples_there() {
    let mut p = PlantLogic::new(&paper_reach(), ClockMode::Sim);
    let m0 = *p.start().measurements().next().unwrap();
    assert_eq!((m0.update_index, m0.sample_time_ns, m0.x), (0, 0, -10.0));
    let first = p.on_command(&command(0, 0, 2_500_000, 1.0, 0.0), 0).unwrap();
    assert!(first.outputs.is_empty(), "nothing happens before the deadline");
    assert_eq!(p.deadline(), Some(2_500_000));
    let step = settle(&mut p, first);
    let (h, samples) = step.intervals().next().unwrap();
    assert_eq!(samples.len(), 3);
    assert_eq!(
        (h.interval_index, h.updates_before, h.interval_end_ns),
        (0, 1, 2_500_000)
    );
    let m1 = step.measurements().next().unwrap();
    assert_eq!((m1.update_index, m1.sample_time_ns), (1, 2_500_000));
    // θ = π, v = 1 m/s: moves towards −x.
    assert!((m1.x - (-10.0 - 0.0025)).abs() < 1e-12);
    assert_eq!(p.deadline(), None, "awaiting the next command");
}

#[test]
fn rejects_bad_commands_without_acting() {
    let mut p = PlantLogic::new(&paper_reach(), ClockMode::Sim);
    assert!(matches!(
        p.on_command(&command(0, 0, 1_000, 1.0, 0.0), 0),
        Err(Refusal::NotAwaited { .. })
    ));
    p.start();
    assert!(matches!(
        p.on_command(&command(3, 0, 1_000, 1.0, 0.0), 0),
        Err(Refusal::UnexpectedUpdate { .. })
    ));
    assert!(matches!(
        p.on_command(&command(0, 5, 1_000, 1.0, 0.0), 0),
        Err(Refusal::BadInstants { .. })
    ));
    let past = command(0, 0, paper_reach().trigger.horizon + 1, 1.0, 0.0);
    assert!(matches!(p.on_command(&past, 0), Err(Refusal::BadInstants { .. })));
    let mut linked = command(0, 0, 1_000, 1.0, 0.0);
    linked.link.link_seq = 1;
    assert!(matches!(p.on_command(&linked, 0), Err(Refusal::Link { .. })));
    // Nothing above moved the plant: a good command still applies from t = 0.
    assert!(p.on_command(&command(0, 0, 1_000, 1.0, 0.0), 0).is_ok());
}

#[test]
fn the_last_interval_ends_the_run() {
    let s = paper_reach();
    let mut p = PlantLogic::new(&s, ClockMode::Sim);
    p.start();
    let first = p
        .on_command(&command(0, 0, s.trigger.horizon, 1.0, 0.0), 0)
        .unwrap();
    let step = settle(&mut p, first);
    assert!(step.done && p.is_over());
    assert_eq!(step.measurements().count(), 0);
    let (h, samples) = step.intervals().next().unwrap();
    assert_eq!(h.is_final, 1);
    assert_eq!(samples.len() as i64, s.trigger.horizon / s.metric_step);
    assert!(matches!(
        p.on_command(&command(1, s.trigger.horizon, s.trigger.horizon + 1, 0.0, 0.0), 0),
        Err(Refusal::RunOver { .. })
    ));
}

#[test]
fn on_the_wall_clock_a_late_command_leaves_the_robot_under_the_old_one_until_it_arrives() {
    let mut p = PlantLogic::new(&paper_reach(), ClockMode::Wall);
    p.start();
    // Command 0 (v = −1 m/s, heading π: moves +x) arrives 2 ms late.
    let arrival = p
        .on_command(&command(0, 0, 10_000_000, -1.0, 0.0), 2_000_000)
        .unwrap();
    // The robot stood still until then: one interval [0, 2 ms), in update 0's context.
    let (h, _) = arrival.intervals().next().unwrap();
    assert_eq!((h.interval_end_ns, h.updates_before), (2_000_000, 1));
    assert_eq!(p.deadline(), Some(10_000_000));
    assert!(p.on_deadline(9_999_999).outputs.is_empty());
    // Sampled 0.5 ms late: the robot moved for 10.5 − 2 = 8.5 ms.
    let step = p.on_deadline(10_500_000);
    let m = step.measurements().next().unwrap();
    assert_eq!((m.update_index, m.sample_time_ns), (1, 10_500_000));
    assert!((m.x - (-10.0 + 0.0085)).abs() < 1e-12, "{}", m.x);
    let (h, samples) = step.intervals().next().unwrap();
    assert_eq!((h.interval_start_ns, h.interval_end_ns), (2_000_000, 10_500_000));
    assert_eq!(samples.len(), 9);
    // The next command must refer to the actual sample instant.
    assert!(p
        .on_command(&command(1, 10_000_000, 20_000_000, 0.0, 0.0), 11_000_000)
        .is_err());
    assert!(p
        .on_command(&command(1, 10_500_000, 20_000_000, 0.0, 0.0), 11_000_000)
        .is_ok());
}

#[test]
fn on_the_wall_clock_silence_from_the_remote_centre_stops_the_robot() {
    let mut s = paper_reach();
    s.realism = Some(stc_core::realism::PlantRealism {
        safety_timeout_s: Some(0.2),
        ..Default::default()
    });
    let mut p = PlantLogic::new(&s, ClockMode::Wall);
    p.start();
    p.on_command(&command(0, 0, 1_000_000_000, -1.0, 0.0), 0).unwrap();
    // The robot moves until its next sample; no safety stop while a command is fresh.
    assert_eq!(p.deadline(), Some(1_000_000_000));
    let m1 = *p.on_deadline(1_000_000_000).measurements().next().unwrap();
    // Measurement 1 sent: the command must come within 0.2 s.
    assert_eq!(p.deadline(), Some(1_200_000_000));
    assert!(p.on_deadline(1_199_999_999).outputs.is_empty());
    let stop = p.on_deadline(1_250_000_000);
    assert_eq!(p.safety_stops(), 1);
    assert_eq!(stop.intervals().next().unwrap().0.interval_end_ns, 1_250_000_000);
    // Stopped: it stays where it was at the stop.
    let x_at_stop = -10.0 + 1.25;
    assert_eq!(p.deadline(), None);
    // A late command still applies, and the run goes on.
    p.on_command(
        &command(1, m1.sample_time_ns, 3_000_000_000, 0.0, 0.0),
        2_000_000_000,
    )
    .unwrap();
    let m2 = *p.on_deadline(3_000_000_000).measurements().next().unwrap();
    assert!((m2.x - x_at_stop).abs() < 1e-12, "{}", m2.x);
}

#[test]
fn on_the_wall_clock_a_sample_due_before_the_horizon_but_taken_after_it_ends_the_run() {
    let s = paper_reach();
    let h = s.trigger.horizon;
    let mut p = PlantLogic::new(&s, ClockMode::Wall);
    p.start();
    p.on_command(&command(0, 0, h - 1_000_000, 0.1, 0.0), 0).unwrap();
    let step = p.on_deadline(h + 5_000_000);
    assert!(step.done && p.is_over());
    assert_eq!(
        step.measurements().count(),
        0,
        "a measurement at the horizon cannot be answered"
    );
    let (last, samples) = step.intervals().last().unwrap();
    assert_eq!((last.interval_end_ns, last.is_final), (h, 1));
    assert_eq!(samples.len() as i64, h / s.metric_step);
}
