//! Examples of the scheduler's logic: a measurement waiting for the plan, the refusals and
//! their count, the schedule on the wall clock, over an emulated channel, and with the delay
//! compensated.

use ipc_types::contract::ControlOutputError;
use ipc_types::messages::{ControlOutput, Header, LinkDelay, LinkInfo, Measurement, Wake};
use ipc_types::Refusal;
use stc_core::{Nanos, RunSpec, Supervisor, TriggerReason};
use stc_runtime::DelayBound;
use stc_tasks::controller::control_output;
use stc_tasks::scheduler::SchedulerLogic;

fn spec() -> RunSpec {
    stc_core::preset("paper-reach").unwrap().compile().unwrap()
}

fn measurement(index: u64, t: i64) -> Measurement {
    Measurement {
        header: Header::at(t),
        sample_time_ns: t,
        x: -10.0,
        y: 0.0,
        theta: std::f64::consts::PI,
        update_index: index,
        ..Default::default()
    }
}

/// The controller's answer to `wake` from a supervisor fresh at that sample.
fn output_for(spec: &RunSpec, wake: &Wake) -> ControlOutput {
    let decision = Supervisor::new(spec.controller).decide(
        wake.sample_time_ns,
        stc_core::Pose::new(wake.x, wake.y, wake.theta),
        &spec.plan,
    );
    control_output(wake, &decision)
}

#[test]
fn a_measurement_before_the_plan_waits_for_it() {
    let s = spec();
    let mut sch = SchedulerLogic::new(s.clone());
    assert_eq!(sch.on_measurement(&measurement(0, 0)), Ok(None));
    let wake = sch
        .on_plan(1, s.plan.clone())
        .expect("served once the plan arrives");
    assert_eq!(wake.update_index, 0);
    let (pred, cmd) = sch.on_control(&output_for(&s, &wake)).unwrap();
    assert_eq!(pred.plan_version, 1);
    assert_eq!((cmd.t_k_ns, cmd.t_next_ns), (0, pred.t_next_ns));
    assert_eq!(TriggerReason::from_code(pred.reason), Some(TriggerReason::Rule));
    assert!(cmd.t_next_ns > 0 && !sch.is_last(&cmd));
}

/// A whole periodic run served with every sample late by `late` ns: the number of updates
/// and the instants commanded.
fn late_periodic_run(sch: SchedulerLogic, s: &RunSpec, late: Nanos) -> (u64, Vec<Nanos>) {
    let mut sch = sch;
    sch.on_plan(1, s.plan.clone());
    let (mut k, mut due, mut commanded) = (0u64, 0, Vec::new());
    while !sch.is_over() {
        let wake = sch.on_measurement(&measurement(k, due + late)).unwrap().unwrap();
        let (_, cmd) = sch.on_control(&output_for(s, &wake)).unwrap();
        commanded.push(cmd.t_next_ns);
        due = cmd.t_next_ns;
        k += 1;
    }
    (k, commanded)
}

#[test]
fn on_the_wall_clock_late_samples_do_not_push_a_periodic_schedule_back() {
    let s = stc_core::preset("paper-track")
        .unwrap()
        .with_trigger("periodic:0.01")
        .unwrap()
        .compile()
        .unwrap();
    let (updates, commanded) =
        late_periodic_run(SchedulerLogic::new(s.clone()).on_the_wall_clock(), &s, 400_000);
    assert_eq!(updates, 8_000, "80 s at 10 ms, every sample 0.4 ms late");
    for (k, t) in commanded.iter().enumerate() {
        assert_eq!(*t, (k as Nanos + 1) * 10_000_000, "update {}", k + 1);
    }
    // Counting the period from each late sample instead drifts: fewer updates.
    let (drifting, _) = late_periodic_run(SchedulerLogic::new(s.clone()), &s, 400_000);
    assert!(drifting < 7_700, "{drifting} updates");
    // In lockstep (no lateness) both are the same schedule.
    assert_eq!(
        late_periodic_run(SchedulerLogic::new(s.clone()).on_the_wall_clock(), &s, 0),
        late_periodic_run(SchedulerLogic::new(s.clone()), &s, 0)
    );
}

#[test]
fn out_of_order_and_invalid_messages_are_rejected() {
    let s = spec();
    let mut sch = SchedulerLogic::new(s.clone());
    sch.on_plan(1, s.plan.clone());
    assert!(matches!(
        sch.on_measurement(&measurement(4, 0)),
        Err(Refusal::UnexpectedUpdate { .. })
    ));
    let mut nan = measurement(0, 0);
    nan.x = f64::NAN;
    assert_eq!(sch.on_measurement(&nan), Err(Refusal::NotFinite("measurement")));
    let wake = sch.on_measurement(&measurement(0, 0)).unwrap().unwrap();
    let mut out = output_for(&s, &wake);
    out.update_index = 9;
    assert!(matches!(
        sch.on_control(&out),
        Err(Refusal::UnexpectedUpdate { .. })
    ));
    let mut bad_phase = output_for(&s, &wake);
    bad_phase.phase = 7;
    assert_eq!(
        sch.on_control(&bad_phase),
        Err(Refusal::ControlOutput(ControlOutputError::BadPhase(7)))
    );
    assert!(sch.on_control(&output_for(&s, &wake)).is_ok());
}

#[test]
fn every_rejection_is_counted_and_changes_nothing() {
    let s = spec();
    let mut sch = SchedulerLogic::new(s.clone());
    assert_eq!(sch.rejected(), 0);
    assert!(sch.accept_plan(2, s.plan.clone()).unwrap().is_none());
    // The same plan again (a restarted generator) is a repeat, not a rejection...
    assert_eq!(sch.accept_plan(2, s.plan.clone()), Ok(None));
    assert_eq!(sch.rejected(), 0);
    // ...but another plan under the same version, or an older version, is stale.
    let other = stc_core::plan::Plan::fixed(stc_core::kinematics::Pose::new(1.0, 2.0, 0.0));
    assert_eq!(
        sch.accept_plan(2, other),
        Err(Refusal::StalePlan { current: 2, got: 2 })
    );
    assert!(sch.on_plan(1, s.plan.clone()).is_none());
    assert_eq!((sch.rejected(), sch.plan_version()), (2, Some(2)));
    // Sampled before run time 0, and after the horizon.
    assert!(matches!(
        sch.on_measurement(&measurement(0, -1)),
        Err(Refusal::BadInstants { .. })
    ));
    assert!(matches!(
        sch.on_measurement(&measurement(0, s.trigger.horizon + 1)),
        Err(Refusal::BadInstants { .. })
    ));
    let wake = sch.on_measurement(&measurement(0, 0)).unwrap().unwrap();
    let good = output_for(&s, &wake);
    let mut nan_v = good;
    nan_v.lyapunov = f64::NAN;
    let mut flag = good;
    flag.has_switch = 2;
    let mut epoch = good;
    epoch.reference_epoch_ns = 5;
    let mut future = good;
    (
        future.has_switch,
        future.switch_time_ns,
        future.reference_epoch_ns,
    ) = (1, 5, 5);
    assert_eq!(
        sch.on_control(&nan_v),
        Err(Refusal::ControlOutput(ControlOutputError::NotFinite))
    );
    assert!(matches!(
        sch.on_control(&flag),
        Err(Refusal::ControlOutput(ControlOutputError::BadFlag { .. }))
    ));
    assert!(matches!(
        sch.on_control(&epoch),
        Err(Refusal::ControlOutput(ControlOutputError::BadEpoch { .. }))
    ));
    assert!(matches!(
        sch.on_control(&future),
        Err(Refusal::BadInstants { index: 0, .. })
    ));
    assert_eq!(sch.rejected(), 8);
    let (_, cmd) = sch.on_control(&good).unwrap();
    // The next measurement must not be sampled before the commanded instant.
    assert!(matches!(
        sch.on_measurement(&measurement(1, cmd.t_next_ns - 1)),
        Err(Refusal::BadInstants { .. })
    ));
    assert!(sch
        .on_measurement(&measurement(1, cmd.t_next_ns))
        .unwrap()
        .is_some());
    assert_eq!(sch.rejected(), 9);
}

fn channel_spec(up_loss: f64) -> RunSpec {
    use stc_core::channel::{ChannelConfig, LinkConfig, Loss};
    let mut s = stc_core::preset("paper-reach").unwrap();
    let link = LinkConfig {
        delay_s: 0.005,
        jitter_s: 0.002,
        loss: Loss::Independent { p: up_loss },
        duplicate_p: 0.0,
    };
    s.channel = Some(ChannelConfig {
        uplink: link,
        downlink: link,
        compensate_delay: true,
        seed: 1,
    });
    s.compile().unwrap()
}

fn sent(seq: u64, t: i64, attempt: u32, arrival: Option<i64>) -> Measurement {
    Measurement {
        link: LinkInfo {
            link_seq: seq,
            send_ns: t,
            arrival_ns: arrival.unwrap_or(LinkInfo::NEVER),
            attempt,
            delivered: arrival.is_some() as u8,
            duplicate: 0,
        },
        ..measurement(0, t)
    }
}

#[test]
fn over_a_channel_only_delivered_first_copies_are_served_at_their_decision_instant() {
    let s = channel_spec(0.2);
    let cfg = s.channel.unwrap();
    let mut sch = SchedulerLogic::new(s.clone());
    sch.on_plan(1, s.plan.clone());
    // Lost: nothing to serve; the robot resends at its retry instant, not before.
    assert_eq!(sch.on_measurement(&sent(1, 0, 0, None)), Ok(None));
    let retry = cfg.retry_at(0, s.trigger.horizon);
    let arrival = retry + 5_000_000;
    assert!(matches!(
        sch.on_measurement(&sent(2, retry - 1, 1, Some(arrival - 1))),
        Err(Refusal::BadInstants { .. })
    ));
    // Not on the channel, a gap in the sequence, an impossible arrival.
    for bad in [
        Measurement {
            link: LinkInfo::default(),
            ..sent(2, retry, 1, Some(arrival))
        },
        sent(3, retry, 1, Some(arrival)),
        sent(2, retry, 1, Some(retry + 8_000_000)),
    ] {
        assert!(
            matches!(sch.on_measurement(&bad), Err(Refusal::Link { .. })),
            "{bad:?}"
        );
    }
    assert_eq!(sch.rejected(), 4);
    let m = sent(2, retry, 1, Some(arrival));
    let wake = sch.on_measurement(&m).unwrap().unwrap();
    // The law is computed at t_a = arrival + d_down,max.
    assert_eq!(wake.sample_time_ns, arrival + cfg.downlink.max_delay());
    // The duplicate copy is discarded, not refused.
    let mut dup = m;
    dup.link.duplicate = 1;
    assert_eq!(sch.on_measurement(&dup), Ok(None));
    assert_eq!(sch.rejected(), 4);
    let (pred, cmd) = sch.on_control(&output_for(&s, &wake)).unwrap();
    assert_eq!((pred.t_k_ns, cmd.t_k_ns), (retry, retry));
    assert_eq!(cmd.apply_from_ns, wake.sample_time_ns);
    assert!(cmd.t_next_ns >= cmd.apply_from_ns && cmd.t_next_ns >= pred.t_next_ns);
    assert_eq!((cmd.link.link_seq, cmd.link.send_ns), (1, arrival));
    assert!(!sch.is_over());
}

#[test]
fn over_a_dead_uplink_the_scheduler_knows_when_the_robot_stops_sending() {
    let s = channel_spec(1.0);
    let cfg = s.channel.unwrap();
    let mut sch = SchedulerLogic::new(s.clone());
    sch.on_plan(1, s.plan.clone());
    let (mut t, mut seq) = (0, 1);
    while !sch.is_over() {
        assert_eq!(
            sch.on_measurement(&sent(seq, t, (seq - 1) as u32, None)),
            Ok(None)
        );
        t = cfg.retry_at(t, s.trigger.horizon);
        seq += 1;
    }
    assert_eq!(t, s.trigger.horizon);
    assert_eq!(sch.rejected(), 0);
}

#[test]
fn nothing_is_accepted_after_the_last_command() {
    let s = stc_core::preset("paper-reach")
        .unwrap()
        .with_trigger("periodic:80")
        .unwrap()
        .compile()
        .unwrap();
    let mut sch = SchedulerLogic::new(s.clone());
    sch.on_plan(1, s.plan.clone());
    let wake = sch.on_measurement(&measurement(0, 0)).unwrap().unwrap();
    let (_, cmd) = sch.on_control(&output_for(&s, &wake)).unwrap();
    assert!(sch.is_last(&cmd));
    assert_eq!(
        sch.on_measurement(&measurement(1, s.trigger.horizon)),
        Err(Refusal::RunOver {
            message: "measurement",
            index: 1
        })
    );
    assert_eq!(sch.rejected(), 1);
}

#[test]
fn with_delay_compensation_the_law_is_computed_ahead_under_the_held_command_and_applies_there() {
    let s = spec();
    let bound: Nanos = 5_000_000;
    let mut sch = SchedulerLogic::new(s.clone())
        .on_the_wall_clock()
        .compensating_delay(DelayBound::Fixed(bound));
    sch.on_plan(1, s.plan.clone());
    // At rest, holding nothing: the pose ahead is the pose measured (its heading wrapped).
    let m0 = measurement(0, 0);
    let wake = sch.on_measurement(&m0).unwrap().unwrap();
    assert_eq!(wake.sample_time_ns, bound);
    let rest = stc_core::kinematics::arc(m0.pose(), stc_core::Velocity::ZERO, 0.005);
    assert_eq!((wake.x, wake.y), (m0.x, m0.y));
    assert_eq!(wake.theta, rest.theta);
    let out = output_for(&s, &wake);
    let (pred, cmd) = sch.on_control(&out).unwrap();
    assert_eq!((cmd.t_k_ns, cmd.apply_from_ns), (0, bound));
    assert_eq!(pred.t_k_ns, 0);
    assert!(cmd.t_next_ns >= bound && cmd.t_next_ns >= pred.t_next_ns);
    // Next: the pose `bound` ahead under the command sent, an exact arc on the unicycle.
    let m1 = Measurement {
        x: -9.5,
        y: 0.2,
        theta: 3.0,
        ..measurement(1, cmd.t_next_ns)
    };
    let wake = sch.on_measurement(&m1).unwrap().unwrap();
    assert_eq!(wake.sample_time_ns, cmd.t_next_ns + bound);
    let ahead = stc_core::kinematics::arc(m1.pose(), out.velocity(), bound as f64 * 1e-9);
    assert_eq!((wake.x, wake.y, wake.theta), (ahead.x, ahead.y, ahead.theta));
    // Without compensation, the same measurement is decided as sampled.
    let mut plain = SchedulerLogic::new(s.clone()).on_the_wall_clock();
    plain.on_plan(1, s.plan.clone());
    assert_eq!(plain.on_measurement(&m0).unwrap().unwrap().sample_time_ns, 0);
}

#[test]
fn a_measured_bound_applies_from_the_next_measurement_and_is_refused_where_none_is_measured() {
    let s = spec();
    let bound = |b: i64| LinkDelay {
        header: Header::at(0),
        bound_ns: b,
        round_trips: 1,
    };
    let mut sch = SchedulerLogic::new(s.clone())
        .on_the_wall_clock()
        .compensating_delay(DelayBound::Measured);
    sch.on_plan(1, s.plan.clone());
    // Nothing measured yet: decided as sampled.
    let wake = sch.on_measurement(&measurement(0, 0)).unwrap().unwrap();
    assert_eq!(wake.sample_time_ns, 0);
    let (_, cmd) = sch.on_control(&output_for(&s, &wake)).unwrap();
    assert_eq!(cmd.apply_from_ns, 0);
    sch.on_link_delay(&bound(2_000_000)).unwrap();
    let wake = sch
        .on_measurement(&measurement(1, cmd.t_next_ns))
        .unwrap()
        .unwrap();
    assert_eq!(wake.sample_time_ns, cmd.t_next_ns + 2_000_000);
    // A malformed bound is refused and changes nothing.
    assert!(matches!(
        sch.on_link_delay(&bound(-1)),
        Err(Refusal::BadField {
            field: "bound_ns",
            ..
        })
    ));
    assert_eq!(sch.rejected(), 1);
    // A scheduler that compensates no measured delay refuses one, saying so.
    let mut fixed = SchedulerLogic::new(s.clone())
        .on_the_wall_clock()
        .compensating_delay(DelayBound::Fixed(1));
    assert!(matches!(
        fixed.on_link_delay(&bound(1)),
        Err(Refusal::NotInThisRun { .. })
    ));
    let mut none = SchedulerLogic::new(s.clone());
    assert!(matches!(
        none.on_link_delay(&bound(1)),
        Err(Refusal::NotInThisRun { .. })
    ));
}
