//! The one loop of every service process: ports from the graph, the lifecycle with the
//! launcher, the clock, contract checks, deadlines, status.
//!
//! Why this file is long: the one loop every service runs, with its ports, lifecycle, contract
//! checks and deadlines: kept in one file so that the loop reads top to bottom.

use std::any::Any;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _, Result};
use ipc_types::contract::{Contract, SliceContract};
use ipc_types::{
    Command, ControlOutput, FixedMessage, GroundTruthHeader, LinkDelay, Measurement, MediumStep, Namespace,
    PlanHeader, PredictionMsg, Refusal, RunCommand, RunControl, ServiceId, ServiceState, SliceHeader, Status,
    StatusEvent, TopicId, TopicPayload, TopicUserHeader, ViewHeader, Wake,
};
use stc_core::fleet::FleetSpec;
use stc_core::{Nanos, RunSpec, Scenario};

use crate::args::{ClockMode, ServiceArgs};
use crate::graph::{Graph, Process, RunShape};
use crate::ports::{
    Attachable, Connectable, SlicePublisher, SliceSubscriber, TopicPublisher, TopicSubscriber,
};
use crate::task::{AsMsg, Input, Msg, Outbox, Rejoin, SliceAsMsg, Task, TaskError};
use crate::{AttachmentKey, Reactor, RunClock, Runtime};

/// How long a process waits at start-up for the publishers of its subscriptions.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// Deadlines a task may ask for in a row in sim mode without any input, before the runner
/// calls it a loop that does not advance (a bug).
const MAX_DEADLINES_IN_A_ROW: u64 = 1 << 40;

/// What a task is built from.
pub struct Context {
    /// The process this is.
    pub process: Process,
    /// The run's graph.
    pub graph: Graph,
    /// The command line.
    pub args: ServiceArgs,
    /// The scenario as loaded.
    pub scenario: Scenario,
    /// The scenario compiled: one run per robot (and the shared medium of a fleet).
    pub fleet: FleetSpec,
    /// The run's name space.
    pub ns: Namespace,
}

impl Context {
    /// Loads and validates the scenario and finds this process in the run's graph.
    pub fn load(service: ServiceId, args: ServiceArgs) -> Result<Self> {
        if !(args.speed.is_finite() && args.speed > 0.0) {
            bail!("--speed must be a positive number (got {})", args.speed);
        }
        let text = std::fs::read_to_string(&args.scenario)
            .with_context(|| format!("reading scenario {}", args.scenario.display()))?;
        let scenario =
            Scenario::from_toml(&text).with_context(|| format!("scenario {}", args.scenario.display()))?;
        let fleet = fleet_of(&scenario)?;
        let graph = Graph::for_run(RunShape {
            robots: fleet.len(),
            channel: fleet.robots[0].channel.is_some(),
            medium: scenario.is_fleet(),
            live: args.live,
            host: args.host,
            robot_ids: args.robot_ids,
        });
        let process = *graph
            .find(service, args.instance)
            .ok_or_else(|| anyhow!("the run has no {} {}", service.name(), args.instance))?;
        let ns = Namespace::new(args.run_id.clone(), 0)?;
        Ok(Self {
            process,
            graph,
            args,
            scenario,
            fleet,
            ns,
        })
    }

    /// The run of robot `robot`.
    pub fn spec(&self, robot: u32) -> &RunSpec {
        &self.fleet.robots[robot as usize]
    }

    /// The robots this process serves.
    pub fn robots(&self) -> std::ops::Range<u32> {
        self.process.robots()
    }

    /// The clock mode.
    pub fn clock(&self) -> ClockMode {
        self.args.clock
    }

    /// This process replaces one that died mid-run.
    pub fn rejoin(&self) -> bool {
        self.args.rejoin
    }

    /// The process's name (`plant`, `plant-3`, …).
    pub fn name(&self) -> String {
        self.process.name(&self.graph.shape)
    }
}

/// What a subscription hands on: the robot, the message and its contract check.
type Deliver<'f> = dyn FnMut(u32, Msg<'_>, Result<(), Refusal>) + 'f;

/// The run of a scenario, one robot or a fleet: a fleet's [`FleetSpec`], or a single
/// robot's run as a fleet of one (over a direct link, or over its `[channel]`).
pub fn fleet_of(scenario: &Scenario) -> Result<FleetSpec> {
    if scenario.is_fleet() {
        return Ok(FleetSpec::from_scenario(scenario)?);
    }
    let spec = scenario.compile()?;
    Ok(FleetSpec {
        name: spec.name.clone(),
        horizon: spec.trigger.horizon,
        robots: vec![spec],
        first_samples: vec![0],
        medium: Default::default(),
    })
}

/// One subscription of a task, whatever its message type.
pub(crate) trait Subscription {
    /// Hands every pending message to `f` with its contract check, in order.
    fn drain(&mut self, f: &mut Deliver<'_>) -> Result<usize>;
    fn connectable(&self) -> &dyn Connectable;
    fn attachable(&self) -> &dyn Attachable;
}

struct FixedSub<T: FixedMessage> {
    port: TopicSubscriber<T>,
    robot: u32,
}

impl<T: FixedMessage> FixedSub<T> {
    fn open(rt: &Runtime, topic: TopicId, robot: u32) -> Result<Self> {
        let ns = rt.namespace().for_robot(robot);
        let port = TopicSubscriber::open_as(rt.node(), &ns, topic, rt.counters().clone())?;
        Ok(Self { port, robot })
    }
}

impl<T: AsMsg> Subscription for FixedSub<T> {
    fn drain(&mut self, f: &mut Deliver<'_>) -> Result<usize> {
        let robot = self.robot;
        self.port.drain(|m| f(robot, m.as_msg(), m.check()))
    }
    fn connectable(&self) -> &dyn Connectable {
        &self.port
    }
    fn attachable(&self) -> &dyn Attachable {
        &self.port
    }
}

struct SliceSub<H: SliceHeader> {
    port: SliceSubscriber<H>,
    robot: u32,
}

impl<H: SliceAsMsg> Subscription for SliceSub<H> {
    fn drain(&mut self, f: &mut Deliver<'_>) -> Result<usize> {
        let robot = self.robot;
        self.port
            .drain(|h, e| f(robot, h.as_msg(e), SliceContract::check(h, e)))
    }
    fn connectable(&self) -> &dyn Connectable {
        &self.port
    }
    fn attachable(&self) -> &dyn Attachable {
        &self.port
    }
}

/// The one place that maps a topic to its message type, for subscriptions.
fn subscribe(rt: &Runtime, topic: TopicId, robot: u32) -> Result<Box<dyn Subscription>> {
    fn fixed<T: AsMsg>(rt: &Runtime, topic: TopicId, robot: u32) -> Result<Box<dyn Subscription>> {
        Ok(Box::new(FixedSub::<T>::open(rt, topic, robot)?))
    }
    fn slice<H: SliceAsMsg>(rt: &Runtime, robot: u32) -> Result<Box<dyn Subscription>> {
        Ok(Box::new(SliceSub::<H> {
            port: rt.slice_subscriber_for::<H>(robot)?,
            robot,
        }))
    }
    match topic {
        TopicId::Measurement | TopicId::MeasurementRx => fixed::<Measurement>(rt, topic, robot),
        TopicId::Command | TopicId::CommandRx => fixed::<Command>(rt, topic, robot),
        TopicId::Wake => fixed::<Wake>(rt, topic, robot),
        TopicId::ControlOutput => fixed::<ControlOutput>(rt, topic, robot),
        TopicId::Prediction => fixed::<PredictionMsg>(rt, topic, robot),
        TopicId::Status => fixed::<Status>(rt, topic, robot),
        TopicId::MediumLog => fixed::<MediumStep>(rt, topic, robot),
        TopicId::LinkDelay => fixed::<LinkDelay>(rt, topic, robot),
        TopicId::Plan => slice::<PlanHeader>(rt, robot),
        TopicId::GroundTruth => slice::<GroundTruthHeader>(rt, robot),
        TopicId::View => slice::<ViewHeader>(rt, robot),
        TopicId::RunControl => bail!("the run control is the runner's own subscription"),
    }
}

/// One publication of a task, whatever its message type.
pub(crate) trait Publication {
    fn any_mut(&mut self) -> &mut dyn Any;
    fn redeliver(&self) -> Result<()>;
    fn resume_numbering(&mut self, n: u64);
}

impl<P, U> Publication for TopicPublisher<P, U>
where
    P: TopicPayload + ?Sized,
    U: TopicUserHeader,
{
    fn any_mut(&mut self) -> &mut dyn Any {
        self
    }
    fn redeliver(&self) -> Result<()> {
        TopicPublisher::redeliver(self)
    }
    fn resume_numbering(&mut self, n: u64) {
        TopicPublisher::resume_numbering(self, n)
    }
}

/// The one place that maps a topic to its message type, for publications.
fn publish(rt: &Runtime, topic: TopicId, robot: u32) -> Result<Box<dyn Publication>> {
    fn on<T: FixedMessage>(rt: &Runtime, topic: TopicId, robot: u32) -> Result<Box<dyn Publication>> {
        let ns = rt.namespace().for_robot(robot);
        Ok(Box::new(TopicPublisher::<T>::open_as(
            rt.node(),
            &ns,
            topic,
            rt.counters().clone(),
        )?))
    }
    Ok(match topic {
        TopicId::Measurement | TopicId::MeasurementRx => on::<Measurement>(rt, topic, robot)?,
        TopicId::Command | TopicId::CommandRx => on::<Command>(rt, topic, robot)?,
        TopicId::MediumLog => on::<MediumStep>(rt, topic, robot)?,
        TopicId::LinkDelay => on::<LinkDelay>(rt, topic, robot)?,
        TopicId::Wake => Box::new(rt.publisher_for::<Wake>(robot)?),
        TopicId::ControlOutput => Box::new(rt.publisher_for::<ControlOutput>(robot)?),
        TopicId::Prediction => Box::new(rt.publisher_for::<PredictionMsg>(robot)?),
        TopicId::Plan => Box::new(rt.slice_publisher_for::<PlanHeader>(robot)?),
        TopicId::GroundTruth => Box::new(rt.slice_publisher_for::<GroundTruthHeader>(robot)?),
        TopicId::View => Box::new(rt.slice_publisher_for::<ViewHeader>(robot)?),
        // The run's own topics, for a relay (the link bridge).
        TopicId::Status => Box::new(rt.publisher_for::<Status>(robot)?),
        TopicId::RunControl => Box::new(rt.publisher_for::<RunControl>(robot)?),
    })
}

/// A task's publications, per topic and robot.
pub struct Publishers {
    /// Indexed by `TopicId::index`, then by robot.
    by_topic: Vec<Vec<(u32, Box<dyn Publication>)>>,
    #[cfg(feature = "probes")]
    probe: Option<Probe>,
}

impl Publishers {
    pub(crate) fn erased(&mut self, topic: TopicId, robot: u32) -> Result<&mut Box<dyn Publication>> {
        self.by_topic[topic.index()]
            .iter_mut()
            .find(|(r, _)| *r == robot)
            .map(|(_, p)| p)
            .ok_or_else(|| anyhow!("this service does not publish {topic} for robot {robot}"))
    }

    pub(crate) fn fixed<T: FixedMessage>(
        &mut self,
        topic: TopicId,
        robot: u32,
    ) -> Result<&mut TopicPublisher<T>> {
        #[cfg(feature = "probes")]
        if let Some(p) = &mut self.probe {
            p.note(topic);
        }
        self.erased(topic, robot)?
            .any_mut()
            .downcast_mut()
            .ok_or_else(|| anyhow!("{topic} is not published as {}", std::any::type_name::<T>()))
    }

    pub(crate) fn slice<H: SliceHeader>(&mut self, robot: u32) -> Result<&mut SlicePublisher<H>> {
        self.erased(H::TOPIC, robot)?
            .any_mut()
            .downcast_mut()
            .ok_or_else(|| anyhow!("{} is not published as {}", H::TOPIC, std::any::type_name::<H>()))
    }
}

/// Benchmark probe (feature `probes`): the wall-clock instant of every publish on one topic,
/// written to `OUT/<process>-publish-times.txt` (ns since the first) when the process ends.
/// Turned on by `STC_PROBE_TOPIC=<topic name>`; not compiled into a normal build.
#[cfg(feature = "probes")]
struct Probe {
    topic: TopicId,
    path: std::path::PathBuf,
    instants: Vec<Instant>,
}

#[cfg(feature = "probes")]
impl Probe {
    /// Environment variable naming the topic to probe.
    const ENV: &'static str = "STC_PROBE_TOPIC";

    fn from_env(ctx: &Context) -> Option<Self> {
        let name = std::env::var(Self::ENV).ok()?;
        let topic = TopicId::ALL.into_iter().find(|t| t.name() == name)?;
        let out = ctx.args.out.as_ref()?;
        Some(Self {
            topic,
            path: out.join(format!("{}-publish-times.txt", ctx.name())),
            instants: Vec::with_capacity(1 << 17),
        })
    }

    fn note(&mut self, topic: TopicId) {
        if topic == self.topic {
            self.instants.push(Instant::now());
        }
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

/// What the runner tracks of the lifecycle.
struct Lifecycle {
    rt: Runtime,
    status: TopicPublisher<Status>,
    service: ServiceId,
    instance: u32,
    rejected: u64,
    done_announced: bool,
}

impl Lifecycle {
    fn announce(&mut self, state: ServiceState, safety_stops: u64) -> Result<()> {
        let mut events = [0; StatusEvent::COUNT];
        events[StatusEvent::Rejected.index()] = self.rejected;
        events[StatusEvent::SafetyStops.index()] = safety_stops;
        let status = self.rt.status(self.service, self.instance, state, 0, events);
        self.status.publish(status)?;
        Ok(())
    }
}

/// Hands one input to the task, counting a refusal; a fatal error ends the service.
fn step<T: Task>(
    task: &mut T,
    now: Nanos,
    input: Input<'_>,
    out: &mut Outbox<'_>,
    rejected: &mut u64,
    name: &str,
) -> Result<()> {
    match task.process(now, input, out) {
        Ok(()) => Ok(()),
        Err(TaskError::Refused(r)) => {
            *rejected += 1;
            tracing::warn!("{name}: rejected: {r}");
            Ok(())
        }
        Err(TaskError::Fatal(e)) => Err(e),
    }
}

/// Hands one run-control command to the task (see [`Task::control`]).
fn step_control<T: Task>(
    task: &mut T,
    now: Nanos,
    c: &RunControl,
    out: &mut Outbox<'_>,
    rejected: &mut u64,
    name: &str,
) -> Result<()> {
    match task.control(now, c, out) {
        Ok(()) => Ok(()),
        Err(TaskError::Refused(r)) => {
            *rejected += 1;
            tracing::warn!("{name}: rejected: {r}");
            Ok(())
        }
        Err(TaskError::Fatal(e)) => Err(e),
    }
}

/// A listener of a task's own (see [`Task::wake_source`]), attached to the reactor.
struct ExternalWake(std::rc::Rc<iceoryx2::port::listener::Listener<ipc_types::Svc>>);

impl Attachable for ExternalWake {
    fn topic_id(&self) -> TopicId {
        TopicId::RunControl
    }
    fn listener(&self) -> std::rc::Rc<iceoryx2::port::listener::Listener<ipc_types::Svc>> {
        self.0.clone()
    }
}

/// Runs service `service` of the run described by `args` until the launcher stops it: loads
/// the scenario, opens the ports its declaration lists, announces `Ready`, builds the task
/// with `make` and hands it every input. Returns when stopped (or on SIGINT/SIGTERM).
pub fn run<T: Task>(
    service: ServiceId,
    args: ServiceArgs,
    make: impl FnOnce(&Context) -> Result<T>,
) -> Result<()> {
    crate::init_logging();
    let ctx = Context::load(service, args)?;
    let name = ctx.name();
    let rt = Runtime::new(&format!("stc-{name}-{}", ctx.ns.run_id), ctx.ns.clone())?;
    let status = rt.publisher::<Status>()?;
    let mut control = rt.subscriber::<RunControl>()?;
    let mut reactor = Reactor::with_timer(ctx.args.timer)?;
    let control_key = reactor.attach(&control)?;
    // Every subscription of the declaration, per robot (once for the run's topics), with the
    // attachment of each that wakes the task (none: passive).
    let mut subs: Vec<(Box<dyn Subscription>, Option<AttachmentKey>)> = Vec::new();
    for input in ctx.graph.inputs_of(&ctx.process) {
        let robots: Vec<u32> = match input.topic.scope() {
            ipc_types::Scope::Run => vec![0],
            ipc_types::Scope::Robot => ctx.robots().collect(),
        };
        for robot in robots {
            let sub = subscribe(&rt, input.topic, robot)?;
            let key = if input.wakes {
                Some(reactor.attach(sub.attachable())?)
            } else {
                None
            };
            subs.push((sub, key));
        }
    }
    let mut by_topic: Vec<Vec<(u32, Box<dyn Publication>)>> =
        (0..TopicId::COUNT).map(|_| Vec::new()).collect();
    // An output nobody in this run reads (the view, in a run not watched live) is not opened.
    // The run's own topics are read by every process's runner (and the launcher).
    let read = |t: TopicId| ctx.graph.reads(t) || matches!(t, TopicId::Status | TopicId::RunControl);
    for topic in ctx.process.spec.outputs.iter().filter(|t| read(**t)) {
        let robots: Vec<u32> = match topic.scope() {
            ipc_types::Scope::Run => vec![0],
            ipc_types::Scope::Robot => ctx.robots().collect(),
        };
        for robot in robots {
            by_topic[topic.index()].push((robot, publish(&rt, *topic, robot)?));
        }
    }
    let mut publishers = Publishers {
        by_topic,
        #[cfg(feature = "probes")]
        probe: Probe::from_env(&ctx),
    };
    // Blocking back-pressure holds only once a subscriber is connected to its publishers.
    for port in subs
        .iter()
        .map(|(s, _)| s.connectable())
        .chain([&control as &dyn Connectable])
    {
        if !rt.wait_for_peers(port, 1, CONNECT_TIMEOUT)? {
            bail!(
                "no publisher appeared on topic {} during start-up",
                port.topic_id()
            );
        }
    }
    let mut life = Lifecycle {
        rt,
        status,
        service,
        instance: ctx.process.instance,
        rejected: 0,
        done_announced: false,
    };
    // Before the task, so that a thread it starts (the monitor's trace writer) inherits the
    // wall clock's scheduling.
    if ctx.clock() == ClockMode::Wall {
        wall_clock_scheduling(&ctx, &name);
    }
    // The task is built before Ready: the launcher pins each service's threads when all are
    // Ready, and a thread the task starts (the monitor's trace writer) must exist by then to
    // be moved off the loop's core (else it inherits the main thread's pin to it).
    let mut task = make(&ctx)?;
    life.announce(ServiceState::Ready, 0)?;
    // Input from outside iceoryx2 (the link bridge's Zenoh side) wakes the loop through a
    // listener of the task's own.
    if let Some(listener) = task.wake_source() {
        reactor.attach(&ExternalWake(listener))?;
    }
    let background = ctx.process.spec.background && ctx.clock() == ClockMode::Sim;
    let mut lowered = false;
    let mut clock: Option<RunClock> = None;
    let speed = ctx.args.speed;
    let wall_now = |clock: &Option<RunClock>| -> Nanos {
        clock.map_or(0, |c| (c.origin().elapsed().as_secs_f64() * speed * 1e9) as Nanos)
    };
    let mut now: Nanos = 0;
    let mut commands: Vec<RunControl> = Vec::new();
    let mut rejoins: Vec<Rejoin> = Vec::new();
    'run: loop {
        if background && task.background() != lowered {
            lowered = !lowered;
            // Raising the priority back needs CAP_SYS_NICE (as root, in CI); without it the
            // service stays low, which only slows its last work on a loaded machine.
            if let Err(e) = crate::set_thread_nice(if lowered { 19 } else { 0 }) {
                tracing::debug!("{name}: cannot change its priority: {e}");
            }
        }
        // Wait: for input, the task's deadline on the wall clock, or its watchdog. (No timeout
        // for the loop's tasks: a wait with one costs the kernel a timer per message, 2-6 % of
        // the pinned pipeline's p50.)
        let wall_deadline = match (ctx.clock(), clock, task.deadline()) {
            (ClockMode::Wall, Some(c), Some(d)) => {
                Some(c.origin() + Duration::from_secs_f64(d.max(0) as f64 * 1e-9 / speed))
            }
            _ => None,
        };
        let wake = match (wall_deadline, task.watchdog()) {
            (Some(d), Some(w)) => reactor.wait_until(d.min(Instant::now() + w))?,
            (Some(d), None) => reactor.wait_until(d)?,
            (None, w) => reactor.wait(w)?,
        };
        if wake.is_terminate() {
            break;
        }
        let idle = wake == crate::Wake::Timeout && wall_deadline.is_none_or(|d| Instant::now() < d);
        if idle {
            // A lost wake-up of iceoryx2 (see `Reactor::consume`) is cleared here.
            for key in subs.iter().filter_map(|(_, k)| *k) {
                reactor.consume(key)?;
            }
        }
        // What to drain: a task whose wake-ups iceoryx2 can lose (one with a watchdog) all its
        // subscriptions at every wake-up, so that any wake-up collects a lost one's messages;
        // any other (the loop's strictly alternating exchanges) the passive ones and those
        // whose listener fired. An empty receive costs about as much as a message's.
        let mut drain_all = idle || task.watchdog().is_some();
        if ctx.clock() == ClockMode::Wall {
            now = wall_now(&clock);
        }
        let mut out = Outbox {
            ports: &mut publishers,
        };
        commands.clear();
        if drain_all || wake.has(control_key) {
            control.drain(|c| commands.push(*c))?;
        }
        // A run-control command (the start, a peer that re-joined, the end) breaks the loop's
        // strict alternation (a restarted peer's histories and re-deliveries): then everything
        // is looked at and pending notifications cleared, as when idle.
        if !commands.is_empty() && !drain_all {
            for key in subs.iter().filter_map(|(_, k)| *k) {
                reactor.consume(key)?;
            }
            drain_all = true;
        }
        let drains = |key: Option<AttachmentKey>| key.is_none_or(|k| drain_all || wake.has(k));
        let mut finish = false;
        rejoins.clear();
        for c in &commands {
            if let Err(r) = c.check() {
                life.rejected += 1;
                tracing::warn!("{name}: rejected {r}");
                continue;
            }
            // A relay (the link bridge) passes the run control on before acting on it.
            step_control(&mut task, now, c, &mut out, &mut life.rejected, &name)?;
            match c.run_command() {
                Some(RunCommand::Stop) => {
                    tracing::debug!("{name}: Stop received");
                    break 'run;
                }
                Some(RunCommand::Start) if clock.is_none() => {
                    clock = Some(RunClock::start());
                    step(&mut task, 0, Input::Start, &mut out, &mut life.rejected, &name)?;
                }
                Some(RunCommand::Start) => {}
                Some(RunCommand::Rejoined) => {
                    let rejoin = Rejoin {
                        service: ServiceId::from_code(c.service).expect("checked by the contract"),
                        instance: c.instance,
                        signal: (c.signal != 0).then_some(c.signal),
                        exit_code: (c.exit_code >= 0).then_some(c.exit_code),
                    };
                    // A restarted process's clock starts when it re-joins (wall clock).
                    if clock.is_none() && rejoin.service == service && rejoin.instance == life.instance {
                        clock = Some(RunClock::start());
                    }
                    rejoins.push(rejoin);
                }
                Some(RunCommand::Finish) => finish = true,
                None => {}
            }
        }
        // Every subscription, in declaration order.
        let (task_ref, rejected) = (&mut task, &mut life.rejected);
        let clock_mode = ctx.clock();
        let mut failure: Option<anyhow::Error> = None;
        for (sub, _) in subs.iter_mut().filter(|(_, key)| drains(*key)) {
            sub.drain(&mut |robot, msg, check| {
                if failure.is_some() {
                    return;
                }
                match check {
                    Err(r) => {
                        *rejected += 1;
                        tracing::warn!("{name}: rejected {}: {r}", msg.topic());
                        task_ref.refused(robot, msg, &r);
                    }
                    Ok(()) => {
                        if clock_mode == ClockMode::Sim {
                            now = now.max(sim_instant(&msg));
                        }
                        let input = Input::Message { robot, msg };
                        if let Err(e) = step(task_ref, now, input, &mut out, rejected, &name) {
                            failure = Some(e);
                        }
                    }
                }
            })?;
        }
        if let Some(e) = failure {
            return Err(e);
        }
        // After the inputs: a peer restarted gets what it is missing as of everything received.
        for r in &rejoins {
            step(
                &mut task,
                now,
                Input::Rejoined(*r),
                &mut out,
                &mut life.rejected,
                &name,
            )?;
        }
        step(
            &mut task,
            now,
            Input::Drained,
            &mut out,
            &mut life.rejected,
            &name,
        )?;
        if idle {
            step(&mut task, now, Input::Idle, &mut out, &mut life.rejected, &name)?;
        }
        // Deadlines: in sim mode time jumps to them; on the wall clock they have come.
        let mut in_a_row = 0u64;
        while let Some(d) = task.deadline() {
            match ctx.clock() {
                ClockMode::Sim => now = now.max(d),
                ClockMode::Wall => {
                    now = wall_now(&clock);
                    if clock.is_none() || now < d {
                        break;
                    }
                }
            }
            step(
                &mut task,
                now,
                Input::Deadline,
                &mut out,
                &mut life.rejected,
                &name,
            )?;
            in_a_row += 1;
            if in_a_row > MAX_DEADLINES_IN_A_ROW {
                bail!("{name}: its deadline does not advance");
            }
        }
        // On Finish every service reports its final counts, except the one that ends the run:
        // its Done says the record is written.
        let ends_run = ctx.process.spec.ends == crate::graph::Ends::Run;
        if (finish && !ends_run) || (task.is_done() && !life.done_announced) {
            life.done_announced = true;
            life.announce(ServiceState::Done, task.safety_stops())?;
        }
    }
    if lowered {
        let _ = crate::set_thread_nice(0);
    }
    let stopping = Instant::now();
    task.stop()?;
    tracing::debug!(
        "{name}: stopped in {:.1} ms",
        stopping.elapsed().as_secs_f64() * 1e3
    );
    #[cfg(feature = "probes")]
    if let Some(p) = &publishers.probe {
        p.write()?;
    }
    if life.rejected > 0 {
        tracing::warn!("{name}: {} messages rejected", life.rejected);
    }
    Ok(())
}

/// On the wall clock: a timer slack of 1 ns for this thread (a sleep of a normal thread is
/// otherwise up to 50 µs late), and with `--realtime` `SCHED_FIFO`, the background services
/// below the loop's. Set before the task is built, so that the threads it starts (the
/// monitor's trace writer, the bridge's Zenoh runtime) inherit it.
fn wall_clock_scheduling(ctx: &Context, name: &str) {
    use crate::timer::{BACKGROUND_REALTIME_PRIORITY, REALTIME_PRIORITY};
    if let Err(e) = crate::timer::precise_timer_slack() {
        tracing::debug!("{name}: cannot lower its timer slack: {e}");
    }
    if ctx.args.realtime {
        let priority = if ctx.process.spec.background {
            BACKGROUND_REALTIME_PRIORITY
        } else {
            REALTIME_PRIORITY
        };
        match crate::timer::set_realtime(priority) {
            Ok(()) => tracing::debug!("{name}: SCHED_FIFO, priority {priority}"),
            Err(e) => {
                tracing::warn!("{name}: --realtime: SCHED_FIFO refused ({e}); it runs at the normal priority")
            }
        }
    }
}

/// The simulated instant a message becomes known to its receiver.
fn sim_instant(msg: &Msg<'_>) -> Nanos {
    match msg {
        Msg::Measurement(m) => m.sim_instant(),
        Msg::Command(c) => c.sim_instant(),
        Msg::Wake(w) => w.sim_instant(),
        Msg::ControlOutput(o) => o.sim_instant(),
        Msg::Prediction(p) => p.sim_instant(),
        Msg::Status(s) => s.sim_instant(),
        Msg::MediumStep(m) => m.sim_instant(),
        Msg::LinkDelay(d) => d.sim_instant(),
        Msg::Plan(h, _) => h.header.t_ns,
        Msg::GroundTruth(h, _) => h.interval_start_ns,
        Msg::View(h, _) => h.header.t_ns,
    }
}

/// Runs a service's `main`: logs a failure and maps it to exit code 1.
pub fn exit_on_error(name: &str, result: Result<()>) -> ! {
    match result {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            tracing::error!("{name}: {e:#}");
            eprintln!("stc {name}: error: {e:#}");
            std::process::exit(1)
        }
    }
}
