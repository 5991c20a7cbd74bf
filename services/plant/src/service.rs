//! The plant as an iceoryx2 process.

use crate::PlantLogic;
use anyhow::Result;
use ipc_types::messages::{
    Command, GroundTruthHeader, Measurement, PoseSampleWire, RunCommand, ServiceId, ServiceState,
};
use stc_harness::stc_runtime::{Reactor, SlicePublisher, TopicPublisher, TopicSubscriber};
use stc_harness::{ServiceArgs, ServiceContext};

/// Runs the plant until the launcher stops it.
pub fn run(args: ServiceArgs) -> Result<()> {
    let mut ctx = ServiceContext::start(ServiceId::Plant, args)?;
    let mut commands = TopicSubscriber::<Command>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut uplink = TopicPublisher::<Measurement>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut ground_truth =
        SlicePublisher::<GroundTruthHeader, PoseSampleWire>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut reactor = Reactor::new()?;
    reactor.attach(&commands)?;
    reactor.attach(&ctx.control)?;
    ctx.announce(ServiceState::Ready)?;

    let mut logic = PlantLogic::new(&ctx.spec);
    let mut started = false;
    let mut rejected = 0u64;
    let mut inbox = Vec::new();
    loop {
        if reactor.wait(None)?.is_terminate() {
            break;
        }
        let control = ctx.run_commands()?;
        if control.contains(&RunCommand::Stop) {
            break;
        }
        if !started && control.contains(&RunCommand::Start) {
            started = true;
            uplink.publish(logic.first_measurement())?;
        }
        inbox.clear();
        commands.drain(|c| inbox.push(*c))?;
        for cmd in &inbox {
            match logic.on_command(cmd) {
                Ok(step) => {
                    ground_truth.publish(step.ground_truth, &step.samples)?;
                    match step.measurement {
                        Some(m) => {
                            uplink.publish(m)?;
                        }
                        None => ctx.announce(ServiceState::Done)?,
                    }
                }
                Err(e) => {
                    rejected += 1;
                    tracing::warn!("plant: rejected command: {e}");
                }
            }
        }
    }
    if rejected > 0 {
        tracing::warn!("plant: {rejected} commands rejected");
    }
    Ok(())
}
