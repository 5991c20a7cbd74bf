//! The scheduler as an iceoryx2 process.

use crate::SchedulerLogic;
use anyhow::Result;
use ipc_types::convert::plan_from_wire;
use ipc_types::messages::{
    Command, ControlOutput, Measurement, PlanHeader, PlanSegmentWire, PredictionMsg, RunCommand, ServiceId,
    ServiceState, Wake,
};
use stc_harness::stc_runtime::{Reactor, SliceSubscriber, TopicPublisher, TopicSubscriber};
use stc_harness::{ServiceArgs, ServiceContext};

/// Runs the scheduler until the launcher stops it.
pub fn run(args: ServiceArgs) -> Result<()> {
    let mut ctx = ServiceContext::start(ServiceId::Scheduler, args)?;
    let mut uplink = TopicSubscriber::<Measurement>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut outputs = TopicSubscriber::<ControlOutput>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut plans =
        SliceSubscriber::<PlanHeader, PlanSegmentWire>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut wake = TopicPublisher::<Wake>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut downlink = TopicPublisher::<Command>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut predictions = TopicPublisher::<PredictionMsg>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut reactor = Reactor::new()?;
    for a in [
        reactor.attach(&uplink),
        reactor.attach(&outputs),
        reactor.attach(&plans),
        reactor.attach(&ctx.control),
    ] {
        a?;
    }
    ctx.connect(&[&uplink, &outputs, &plans, &ctx.control])?;
    ctx.announce(ServiceState::Ready)?;

    let mut logic = if ctx.args.rejoin {
        SchedulerLogic::rejoining(ctx.spec.clone())
    } else {
        SchedulerLogic::new(ctx.spec.clone())
    };
    // A restarted scheduler continues its predecessor's numbering from the first measurement
    // it takes up (one command and one prediction per update).
    let mut renumber = ctx.args.rejoin;
    let mut measurements = Vec::new();
    let mut controls = Vec::new();
    // Plans refused on the wire (the logic counts everything else it refuses).
    let mut wire_rejected = 0u64;
    let mut announced = false;
    loop {
        if reactor.wait(None)?.is_terminate() {
            break;
        }
        let control = ctx.run_control()?;
        if control.iter().any(|c| c.run_command() == Some(RunCommand::Stop)) {
            break;
        }
        let mut new_plans = Vec::new();
        plans.drain(|h, segs| new_plans.push((*h, plan_from_wire(h, segs))))?;
        for (h, plan) in new_plans {
            match plan {
                Ok(plan) => {
                    if let Some(w) = logic.on_plan(h.version, plan) {
                        wake.publish(w)?;
                    }
                }
                Err(e) => {
                    wire_rejected += 1;
                    tracing::warn!("scheduler: rejected plan: {e}");
                }
            }
        }
        measurements.clear();
        uplink.drain(|m| measurements.push(*m))?;
        for m in &measurements {
            let r = logic.on_measurement(m);
            if r.is_ok() && renumber {
                renumber = false;
                downlink.resume_numbering(m.update_index);
                predictions.resume_numbering(m.update_index);
                tracing::info!("scheduler: rejoined the run at update {}", m.update_index);
            }
            match r {
                Ok(Some(w)) => {
                    wake.publish(w)?;
                }
                Ok(None) => {}
                Err(e) => tracing::warn!("scheduler: rejected measurement: {e}"),
            }
        }
        controls.clear();
        outputs.drain(|o| controls.push(*o))?;
        for o in &controls {
            match logic.on_control(o) {
                Ok((p, cmd)) => {
                    predictions.publish(p)?;
                    downlink.publish(cmd)?;
                    // The channel's second copy of a duplicated command: one more access.
                    if let Some(copy) = logic.take_duplicate() {
                        downlink.publish(copy)?;
                    }
                }
                Err(e) => tracing::warn!("scheduler: rejected control output: {e}"),
            }
        }
        // After the inputs are drained: an output that reached us before its controller died
        // is not asked for again.
        for c in &control {
            match (c.run_command(), c.service_id()) {
                (Some(RunCommand::Rejoined), Some(ServiceId::Controller)) => {
                    if let Some(w) = logic.in_flight() {
                        tracing::info!(
                            "scheduler: asking the restarted controller again for update {}",
                            w.update_index
                        );
                        wake.publish(w)?;
                    }
                }
                (Some(RunCommand::Finish), _) => {
                    ctx.set_rejected(logic.rejected() + wire_rejected);
                    ctx.announce(ServiceState::Done)?;
                }
                _ => {}
            }
        }
        // No measurement can follow: the last command reached the horizon or, over an
        // emulated channel, the robot will not send again before it.
        if logic.is_over() && !announced {
            announced = true;
            ctx.set_rejected(logic.rejected() + wire_rejected);
            ctx.announce(ServiceState::Done)?;
        }
    }
    let rejected = logic.rejected() + wire_rejected;
    if rejected > 0 {
        tracing::warn!("scheduler: {rejected} messages rejected");
    }
    Ok(())
}
