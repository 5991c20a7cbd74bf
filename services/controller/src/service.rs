//! The controller as an iceoryx2 process: idle until woken.

use crate::ControllerLogic;
use anyhow::Result;
use ipc_types::convert::plan_from_wire;
use ipc_types::messages::{
    ControlOutput, PlanHeader, PlanSegmentWire, RunCommand, ServiceId, ServiceState, Wake,
};
use stc_harness::stc_runtime::{Reactor, SliceSubscriber, TopicPublisher, TopicSubscriber};
use stc_harness::{ServiceArgs, ServiceContext};

/// Runs the controller until the launcher stops it.
pub fn run(args: ServiceArgs) -> Result<()> {
    let mut ctx = ServiceContext::start(ServiceId::Controller, args)?;
    let mut wakes = TopicSubscriber::<Wake>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut plans =
        SliceSubscriber::<PlanHeader, PlanSegmentWire>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut outputs = TopicPublisher::<ControlOutput>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut reactor = Reactor::new()?;
    for a in [
        reactor.attach(&wakes),
        reactor.attach(&plans),
        reactor.attach(&ctx.control),
    ] {
        a?;
    }
    ctx.connect(&[&wakes, &plans, &ctx.control])?;
    ctx.announce(ServiceState::Ready)?;

    let mut logic = if ctx.args.rejoin {
        ControllerLogic::rejoining(&ctx.spec)
    } else {
        ControllerLogic::new(&ctx.spec)
    };
    let mut inbox = Vec::new();
    let mut plan_rejected = 0u64;
    loop {
        if reactor.wait(None)?.is_terminate() {
            break;
        }
        let control = ctx.run_commands()?;
        if control.contains(&RunCommand::Stop) {
            break;
        }
        if control.contains(&RunCommand::Finish) {
            ctx.set_rejected(logic.rejected() + plan_rejected);
            ctx.announce(ServiceState::Done)?;
        }
        let mut new_plans = Vec::new();
        plans.drain(|h, segs| new_plans.push(plan_from_wire(h, segs)))?;
        for plan in new_plans {
            match plan {
                Ok(plan) => {
                    if let Some(o) = logic.on_plan(plan) {
                        outputs.publish(o)?;
                    }
                }
                Err(e) => {
                    plan_rejected += 1;
                    tracing::warn!("controller: rejected plan: {e}");
                }
            }
        }
        inbox.clear();
        wakes.drain(|w| inbox.push(*w))?;
        for w in &inbox {
            match logic.on_wake(w) {
                Ok(Some(o)) => {
                    outputs.publish(o)?;
                }
                Ok(None) => {}
                Err(e) => tracing::warn!("controller: rejected wake-up: {e}"),
            }
        }
    }
    ctx.set_rejected(logic.rejected() + plan_rejected);
    ctx.announce(ServiceState::Done)?;
    if logic.replayed() > 0 {
        tracing::info!(
            "controller: answered {} repeated wake-ups again",
            logic.replayed()
        );
    }
    Ok(())
}
