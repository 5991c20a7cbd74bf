//! The plant as an iceoryx2 process.

use crate::channel::{ChannelPlantLogic, ChannelStep, PlantOutput};
use crate::wall::WallPlantLogic;
use crate::{PlantLogic, PlantStep};
use anyhow::Result;
use ipc_types::messages::{
    Command, GroundTruthHeader, Measurement, PoseSampleWire, RunCommand, RunControl, ServiceId, ServiceState,
    StatusEvent,
};
use stc_harness::stc_runtime::{Reactor, SlicePublisher, TopicPublisher, TopicSubscriber};
use stc_harness::{ClockMode, ServiceArgs, ServiceContext};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Opt-in benchmark instrumentation: when this environment variable is `1`, the plant notes
/// the wall-clock instant of every measurement publish (just before it) and, after the run,
/// writes them to [`PUBLISH_TIMES_FILE`] in the run's output folder, one line per measurement
/// in nanoseconds since the first. Off (the default) it costs one branch per publish.
pub const PUBLISH_TIMES_ENV: &str = "STC_PLANT_PUBLISH_TIMES";
/// File written in the output folder when [`PUBLISH_TIMES_ENV`] is `1`.
pub const PUBLISH_TIMES_FILE: &str = "plant-publish-times.txt";

/// The instants of the measurement publishes, when [`PUBLISH_TIMES_ENV`] asks for them.
struct PublishTimes {
    path: PathBuf,
    instants: Vec<Instant>,
}

impl PublishTimes {
    fn from_env(out: Option<&PathBuf>) -> Option<Self> {
        let on = std::env::var(PUBLISH_TIMES_ENV).is_ok_and(|v| v == "1");
        let out = out.filter(|_| on)?;
        Some(Self {
            path: out.join(PUBLISH_TIMES_FILE),
            // Enough for the benchmarks' 80 000 updates without reallocating mid-run.
            instants: Vec::with_capacity(1 << 17),
        })
    }

    fn write(&self) -> Result<()> {
        use std::fmt::Write as _;
        let mut text = String::with_capacity(self.instants.len() * 12);
        if let Some(first) = self.instants.first() {
            for t in &self.instants {
                let _ = writeln!(text, "{}", (*t - *first).as_nanos());
            }
        }
        std::fs::write(&self.path, text)?;
        Ok(())
    }
}

/// Publishes a measurement, noting the instant if asked to.
fn publish_measurement(
    uplink: &mut TopicPublisher<Measurement>,
    times: &mut Option<PublishTimes>,
    m: Measurement,
) -> Result<()> {
    if let Some(t) = times {
        t.instants.push(Instant::now());
    }
    uplink.publish(m)?;
    Ok(())
}

/// A restarted scheduler gets the measurement it must answer from the uplink's history
/// (nothing is sent again over the link), unless the run is over (then nothing is in flight).
fn on_rejoined(control: &[RunControl], over: bool, uplink: &TopicPublisher<Measurement>) -> Result<()> {
    for c in control {
        if c.run_command() == Some(RunCommand::Rejoined)
            && c.service_id() == Some(ServiceId::Scheduler)
            && !over
        {
            tracing::info!("plant: handing the measurement in flight to the restarted scheduler");
            uplink.redeliver()?;
        }
    }
    Ok(())
}

/// Runs the plant until the launcher stops it.
pub fn run(args: ServiceArgs) -> Result<()> {
    let mut ctx = ServiceContext::start(ServiceId::Plant, args)?;
    let commands = TopicSubscriber::<Command>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let uplink = TopicPublisher::<Measurement>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let ground_truth =
        SlicePublisher::<GroundTruthHeader, PoseSampleWire>::open(&ctx.node, &ctx.ns, ctx.counters.clone())?;
    let mut reactor = Reactor::new()?;
    reactor.attach(&commands)?;
    reactor.attach(&ctx.control)?;
    ctx.connect(&[&commands, &ctx.control])?;
    ctx.announce(ServiceState::Ready)?;
    let mut times = PublishTimes::from_env(ctx.args.out.as_ref());
    if let Some(channel) = ctx.spec.channel {
        if ctx.args.clock == ClockMode::Wall {
            anyhow::bail!("the emulated channel ([channel]) runs in simulated time only (--clock sim)");
        }
        run_channel(ctx, reactor, commands, uplink, ground_truth, channel, &mut times)?;
    } else if ctx.args.clock == ClockMode::Wall {
        run_wall(ctx, reactor, commands, uplink, ground_truth, &mut times)?;
    } else {
        run_sim(ctx, reactor, commands, uplink, ground_truth, &mut times)?;
    }
    if let Some(t) = &times {
        t.write()?;
    }
    Ok(())
}

/// The simulated-clock (lockstep) loop.
fn run_sim(
    mut ctx: ServiceContext,
    mut reactor: Reactor,
    mut commands: TopicSubscriber<Command>,
    mut uplink: TopicPublisher<Measurement>,
    mut ground_truth: SlicePublisher<GroundTruthHeader, PoseSampleWire>,
    times: &mut Option<PublishTimes>,
) -> Result<()> {
    let mut logic = PlantLogic::new(&ctx.spec);
    let mut started = false;
    let mut rejected = 0u64;
    let mut inbox = Vec::new();
    loop {
        if reactor.wait(None)?.is_terminate() {
            break;
        }
        let control = ctx.run_control()?;
        let commands_in = |cmd: RunCommand| control.iter().any(|c| c.run_command() == Some(cmd));
        if commands_in(RunCommand::Stop) {
            break;
        }
        if !started && commands_in(RunCommand::Start) {
            started = true;
            publish_measurement(&mut uplink, times, logic.first_measurement())?;
        }
        inbox.clear();
        commands.drain(|c| inbox.push(*c))?;
        for cmd in &inbox {
            match logic.on_command(cmd) {
                Ok(step) => {
                    publish_step(&mut ctx, step, &mut uplink, &mut ground_truth, times)?;
                }
                Err(e) => {
                    rejected += 1;
                    ctx.set_rejected(rejected);
                    tracing::warn!("plant: rejected command: {e}");
                }
            }
        }
        on_rejoined(&control, logic.is_over(), &uplink)?;
    }
    if rejected > 0 {
        tracing::warn!("plant: {rejected} commands rejected");
    }
    Ok(())
}

/// The simulated-clock loop over an emulated channel: every measurement transmission is
/// published (lost ones and duplicate copies marked), and the plant waits only for the
/// command of a measurement that got through.
fn run_channel(
    mut ctx: ServiceContext,
    mut reactor: Reactor,
    mut commands: TopicSubscriber<Command>,
    mut uplink: TopicPublisher<Measurement>,
    mut ground_truth: SlicePublisher<GroundTruthHeader, PoseSampleWire>,
    channel: stc_core::channel::ChannelConfig,
    times: &mut Option<PublishTimes>,
) -> Result<()> {
    let mut logic = ChannelPlantLogic::new(&ctx.spec, channel);
    let mut started = false;
    let mut inbox = Vec::new();
    let mut publish = |ctx: &mut ServiceContext, step: ChannelStep| -> Result<()> {
        for o in step.outputs {
            match o {
                PlantOutput::Measurement(m) => publish_measurement(&mut uplink, times, m)?,
                PlantOutput::GroundTruth(h, samples) => {
                    ground_truth.publish(h, &samples)?;
                }
            }
        }
        if step.done {
            ctx.announce(ServiceState::Done)?;
        }
        Ok(())
    };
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
            let step = logic.start();
            publish(&mut ctx, step)?;
        }
        inbox.clear();
        commands.drain(|c| inbox.push(*c))?;
        for cmd in &inbox {
            match logic.on_command(cmd) {
                Ok(step) => publish(&mut ctx, step)?,
                Err(e) => {
                    ctx.events[StatusEvent::Rejected.index()] += 1;
                    tracing::warn!("plant: rejected command: {e}");
                }
            }
        }
    }
    Ok(())
}

/// Publishes what the plant produced at the end of an interval; true when the run is over.
fn publish_step(
    ctx: &mut ServiceContext,
    step: PlantStep,
    uplink: &mut TopicPublisher<Measurement>,
    ground_truth: &mut SlicePublisher<GroundTruthHeader, PoseSampleWire>,
    times: &mut Option<PublishTimes>,
) -> Result<bool> {
    ground_truth.publish(step.ground_truth, &step.samples)?;
    match step.measurement {
        Some(m) => {
            publish_measurement(uplink, times, m)?;
            Ok(false)
        }
        None => {
            ctx.announce(ServiceState::Done)?;
            Ok(true)
        }
    }
}

/// The wall-clock loop: wait for commands and for the next sample deadline.
fn run_wall(
    mut ctx: ServiceContext,
    mut reactor: Reactor,
    mut commands: TopicSubscriber<Command>,
    mut uplink: TopicPublisher<Measurement>,
    mut ground_truth: SlicePublisher<GroundTruthHeader, PoseSampleWire>,
    times: &mut Option<PublishTimes>,
) -> Result<()> {
    let speed = ctx.args.speed;
    let mut logic = WallPlantLogic::new(&ctx.spec);
    let mut epoch: Option<Instant> = None;
    // Run time (ns) of a wall instant, and the wall instant of a run time.
    let run_time = |epoch: Instant| (epoch.elapsed().as_secs_f64() * speed * 1e9) as i64;
    let wall_of = |epoch: Instant, t: i64| epoch + Duration::from_secs_f64(t as f64 * 1e-9 / speed);
    let mut inbox = Vec::new();
    let mut rejected = 0u64;
    loop {
        // The next thing due: a sample, or the safety stop if the command is late.
        let due = match (logic.deadline(), logic.safety_deadline()) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let wake = match (epoch, due) {
            (Some(e), Some(d)) => reactor.wait_until(wall_of(e, d))?,
            _ => reactor.wait(None)?,
        };
        if wake.is_terminate() {
            break;
        }
        let control = ctx.run_control()?;
        let commands_in = |cmd: RunCommand| control.iter().any(|c| c.run_command() == Some(cmd));
        if commands_in(RunCommand::Stop) {
            break;
        }
        if epoch.is_none() && commands_in(RunCommand::Start) {
            epoch = Some(Instant::now());
            publish_measurement(&mut uplink, times, logic.first_measurement())?;
        }
        let Some(e) = epoch else { continue };
        inbox.clear();
        commands.drain(|c| inbox.push(*c))?;
        for cmd in &inbox {
            if let Err(err) = logic.on_command(cmd, run_time(e)) {
                rejected += 1;
                ctx.set_rejected(rejected);
                tracing::warn!("plant: rejected command: {err}");
            }
        }
        on_rejoined(&control, logic.is_over(), &uplink)?;
        if logic.on_safety_deadline(run_time(e)) {
            tracing::warn!("plant: no command within the safety timeout: robot stopped");
            ctx.events[StatusEvent::SafetyStops.index()] = logic.safety_stops();
        }
        if let Some(step) = logic.on_deadline(run_time(e)) {
            publish_step(&mut ctx, step, &mut uplink, &mut ground_truth, times)?;
        }
    }
    Ok(())
}
