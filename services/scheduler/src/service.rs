//! The scheduler as an iceoryx2 process.

use crate::SchedulerLogic;
use anyhow::Result;
use ipc_types::convert::plan_from_wire;
use ipc_types::messages::{
    Command, ControlOutput, Measurement, PlanHeader, PlanSegmentWire, PredictionMsg, RunCommand, ServiceId,
    ServiceState, StatusEvent, Wake,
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

    let mut logic = SchedulerLogic::new(ctx.spec.clone());
    let mut measurements = Vec::new();
    let mut controls = Vec::new();
    let mut rejected = 0u64;
    let mut announced = false;
    loop {
        if reactor.wait(None)?.is_terminate() {
            break;
        }
        if ctx.run_commands()?.contains(&RunCommand::Stop) {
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
                    rejected += 1;
                    tracing::warn!("scheduler: rejected plan: {e}");
                }
            }
        }
        measurements.clear();
        uplink.drain(|m| measurements.push(*m))?;
        for m in &measurements {
            match logic.on_measurement(m) {
                Ok(Some(w)) => {
                    wake.publish(w)?;
                }
                Ok(None) => {}
                Err(e) => {
                    rejected += 1;
                    tracing::warn!("scheduler: rejected measurement: {e}");
                }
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
                Err(e) => {
                    rejected += 1;
                    tracing::warn!("scheduler: rejected control output: {e}");
                }
            }
        }
        // No measurement can follow: the last command reached the horizon or, over an
        // emulated channel, the robot will not send again before it.
        if logic.is_over() && !announced {
            announced = true;
            ctx.events[StatusEvent::Rejected.index()] = rejected;
            ctx.announce(ServiceState::Done)?;
        }
    }
    if rejected > 0 {
        tracing::warn!("scheduler: {rejected} messages rejected");
    }
    Ok(())
}
