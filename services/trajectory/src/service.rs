//! The trajectory generator as an iceoryx2 process.

use crate::TrajectoryLogic;
use anyhow::Result;
use ipc_types::messages::{PlanHeader, PlanSegmentWire, RunCommand, ServiceId, ServiceState};
use stc_harness::stc_runtime::{Reactor, SlicePublisher};
use stc_harness::{ServiceArgs, ServiceContext};

/// Runs the generator: publishes the plan at the start, then waits for the end of the run.
pub fn run(args: ServiceArgs) -> Result<()> {
    let mut ctx = ServiceContext::start(ServiceId::Trajectory, args)?;
    let mut plans =
        SlicePublisher::<PlanHeader, PlanSegmentWire>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut reactor = Reactor::new()?;
    reactor.attach(&ctx.control)?;
    ctx.connect(&[&ctx.control])?;
    ctx.announce(ServiceState::Ready)?;

    let logic = TrajectoryLogic::new(ctx.spec.plan.clone());
    let mut started = false;
    loop {
        if reactor.wait(None)?.is_terminate() {
            break;
        }
        let control = ctx.run_commands()?;
        if control.contains(&RunCommand::Stop) {
            break;
        }
        // Published at the start; a restarted generator (`--rejoin`, told by the launcher's
        // `Rejoined`) publishes the same plan again, which its peers take as a repeat.
        let rejoined = control.contains(&RunCommand::Rejoined);
        if !started && (control.contains(&RunCommand::Start) || (ctx.args.rejoin && rejoined)) {
            started = true;
            let (header, segments) = logic.message(0);
            plans.publish(header, &segments)?;
        } else if started && rejoined {
            // A restarted peer gets the plan from the topic's history.
            plans.redeliver()?;
        }
        if control.contains(&RunCommand::Finish) {
            ctx.set_rejected(logic.rejected());
            ctx.announce(ServiceState::Done)?;
        }
    }
    ctx.set_rejected(logic.rejected());
    ctx.announce(ServiceState::Done)?;
    Ok(())
}
