//! # stc-harness — what every service process shares
//!
//! A service's `main` is: parse [`ServiceArgs`], call [`ServiceContext::start`], open its
//! ports, [`ServiceContext::announce`] `Ready`, then loop on its reactor until the launcher's
//! `Stop` or a termination signal. This crate owns that common part, so each service is its
//! pure step logic plus a loop of a few lines.

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use iceoryx2::prelude::Node;
use ipc_types::messages::{Header, RunCommand, RunControl, ServiceId, ServiceState, Status, StatusEvent};
use ipc_types::topic::{Namespace, Svc};
use stc_core::{RunSpec, Scenario};
use stc_runtime::{create_node, Connectable, Counters, TopicPublisher, TopicSubscriber};
use std::path::PathBuf;

pub use stc_runtime;

/// Which clock a run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Default)]
pub enum ClockMode {
    /// Lockstep simulated time: no service reads the wall clock.
    #[default]
    Sim,
    /// Real time, or `--speed` times faster.
    Wall,
}

impl ClockMode {
    /// `sim` or `wall`.
    pub fn name(self) -> &'static str {
        match self {
            ClockMode::Sim => "sim",
            ClockMode::Wall => "wall",
        }
    }
}

/// The command line every service takes.
#[derive(Args, Debug, Clone)]
pub struct ServiceArgs {
    /// Run id: name-spaces every topic of the run, so runs never collide.
    #[arg(long)]
    pub run_id: String,
    /// Robot id within the run.
    #[arg(long, default_value_t = 0)]
    pub robot_id: u32,
    /// The scenario file (TOML) of the run.
    #[arg(long, value_name = "FILE")]
    pub scenario: PathBuf,
    /// The run's output folder (trace and summary are written there by the monitor).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Clock mode.
    #[arg(long, value_enum, default_value_t = ClockMode::Sim)]
    pub clock: ClockMode,
    /// Speed-up of wall-clock mode.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// This process replaces one of the run that died mid-run (`stc run --restart`): it
    /// joins the running loop instead of waiting for `Start`, and resumes its state from
    /// what its peers hand it.
    #[arg(long)]
    pub rejoin: bool,
}

/// A started service: its node, name space, scenario, counters and lifecycle ports.
pub struct ServiceContext {
    /// Which service this is.
    pub id: ServiceId,
    /// Its iceoryx2 node.
    pub node: Node<Svc>,
    /// The run's name space.
    pub ns: Namespace,
    /// The scenario as loaded.
    pub scenario: Scenario,
    /// The scenario compiled.
    pub spec: RunSpec,
    /// Per-topic publish/receive counters of this process.
    pub counters: Counters,
    /// The arguments.
    pub args: ServiceArgs,
    status: TopicPublisher<Status>,
    /// The launcher's run control (attach it to the service's reactor).
    pub control: TopicSubscriber<RunControl>,
    /// Events counted so far, reported with every status (see [`StatusEvent`]).
    pub events: [u64; StatusEvent::COUNT],
}

impl ServiceContext {
    /// Sets up logging, loads and validates the scenario, creates the node (cleaning dead
    /// nodes' resources) and opens the lifecycle ports.
    pub fn start(id: ServiceId, args: ServiceArgs) -> Result<Self> {
        stc_runtime::init_logging();
        if !(args.speed.is_finite() && args.speed > 0.0) {
            bail!("--speed must be a positive number (got {})", args.speed);
        }
        let text = std::fs::read_to_string(&args.scenario)
            .with_context(|| format!("reading scenario {}", args.scenario.display()))?;
        let scenario =
            Scenario::from_toml(&text).with_context(|| format!("scenario {}", args.scenario.display()))?;
        let spec = scenario.compile()?;
        let ns = Namespace::new(args.run_id.clone(), args.robot_id)?;
        let node = create_node(&format!("stc-{}-{}", id.name(), args.run_id))?;
        let counters = Counters::new();
        let status = TopicPublisher::<Status>::open(&node, &ns, counters.clone())?;
        let control = TopicSubscriber::<RunControl>::open(&node, &ns, counters.clone())?;
        Ok(Self {
            id,
            node,
            ns,
            scenario,
            spec,
            counters,
            args,
            status,
            control,
            events: [0; StatusEvent::COUNT],
        })
    }

    /// Waits until every one of `subscribers` sees a publisher and connects to it, so that
    /// blocking back-pressure holds from the first message (iceoryx2 connects a subscriber to
    /// a publisher created after it only on its next receive). Start-up only: iceoryx2 has no
    /// event for a new peer, so this re-checks every millisecond, for at most 10 s.
    pub fn connect(&self, subscribers: &[&dyn Connectable]) -> Result<()> {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        for port in subscribers {
            while port.peer_count() == 0 {
                if stc_runtime::termination_requested() || std::time::Instant::now() > deadline {
                    bail!(
                        "no publisher appeared on topic {} during start-up",
                        port.topic_id()
                    );
                }
                let _ = self.node.wait(std::time::Duration::from_millis(1));
            }
            port.update_connections()?;
        }
        Ok(())
    }

    /// Tells the launcher (and the monitor) this service's state and its counts so far.
    pub fn announce(&mut self, state: ServiceState) -> Result<()> {
        let status = Status {
            header: Header::at(0),
            service: self.id.code(),
            state: state.code(),
            published: self.counters.published(),
            received: self.counters.received(),
            events: self.events,
        };
        self.status.publish(status)?;
        Ok(())
    }

    /// The launcher's commands received since the last call, in order.
    pub fn run_commands(&mut self) -> Result<Vec<RunCommand>> {
        Ok(self
            .run_control()?
            .iter()
            .filter_map(RunControl::run_command)
            .collect())
    }

    /// The launcher's messages received since the last call, in order (with the service a
    /// [`RunCommand::Rejoined`] is about).
    pub fn run_control(&mut self) -> Result<Vec<RunControl>> {
        let mut out = Vec::new();
        self.control.drain(|c| out.push(*c))?;
        Ok(out)
    }

    /// Sets the count of messages this service rejected, reported with every status.
    pub fn set_rejected(&mut self, n: u64) {
        self.events[StatusEvent::Rejected.index()] = n;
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
