//! `stc run`: the run's process graph as separate processes over iceoryx2, supervised.
//!
//! Why this file is long: `stc run`'s input checks, the supervision loop over the graph and the
//! summary printing; the loop is one function by design, driven by the graph's declarations.

use crate::cores::CoreClaim;
use crate::input::{FleetArgs, ScenarioArgs};
use crate::supervise::{pass_fd, Exit, ProcessGroup};
use crate::CommandError;
use anyhow::{anyhow, Context, Result};
use clap::{Args, ValueEnum};
use ipc_types::contract::Contract;
use ipc_types::messages::{RunCommand, RunControl, ServiceId, ServiceState, Status};
use ipc_types::topic::Namespace;
use stc_runtime::graph::{Ends, Graph, Host, Process, RunShape};
use stc_runtime::{create_node, ClockMode, Counters, Reactor, TopicPublisher, TopicSubscriber};
pub use stc_tasks::monitor::replay::RunSummary;
use stc_tasks::monitor::{RunConduct, SystemSummary};
use std::net::{SocketAddr, TcpListener};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Arguments of `stc run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// The scenario and rule.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// A fleet of the scenario.
    #[command(flatten)]
    pub fleet: FleetArgs,
    /// Clock: lockstep simulated time, or the wall clock.
    #[arg(long, value_enum, default_value_t = ClockMode::Sim)]
    pub clock: ClockMode,
    /// Speed-up of the wall clock (e.g. 20 runs 20 times faster than real time).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// With --clock wall: how the services wait for a deadline (a plant for its next sample).
    /// `timerfd-spin` (the default) sets an absolute CLOCK_MONOTONIC timer (timerfd) beside
    /// the messages in the same wait, to 300 µs before the deadline, and spins the rest;
    /// `timerfd` without the spin; `sleep-spin` and `sleep` sleep the last 1–2 ms in
    /// clock_nanosleep (a message then waits for the deadline); `waitset` waits in iceoryx2's
    /// WaitSet, whose timeouts are whole milliseconds, and spins the last 1–2 ms. Lateness of
    /// each is in BENCHMARKS.md.
    #[arg(long, value_enum, value_name = "TIMER")]
    pub timer: Option<stc_runtime::Timer>,
    /// With --clock wall: run the control loop's services (not the monitor) under the
    /// SCHED_FIFO real-time policy, so that a build or any other normal process on the
    /// machine cannot delay an update. Needs root or CAP_SYS_NICE; where it is refused the
    /// services say so and run at the normal priority.
    #[arg(long)]
    pub realtime: bool,
    /// Output folder for trace.mcap and summary.json [default: a new folder under runs/].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Pin the five services' event loops to this CPU core while the run lasts (start-up and
    /// shut-down use every core) [default with --clock sim: of the cores this command may run
    /// on, the one the fewest other `stc run`s hold at the time; with --clock wall: no
    /// pinning]. In sim mode the services work strictly one after another, and a wake-up on
    /// the same core costs about half as much as one that crosses cores, so one core runs the
    /// loop faster than several (see BENCHMARKS.md).
    #[arg(long, value_name = "N", conflicts_with = "no_pin")]
    pub cpu: Option<usize>,
    /// Do not pin the services: let them run on any core.
    #[arg(long)]
    pub no_pin: bool,
    /// What to do when a service dies mid-run (killed by a signal, or exiting with a
    /// non-zero code): `never` ends the run; `on-failure` restarts the controller, the
    /// scheduler or the trajectory generator, which re-join the running loop where it stopped
    /// (in sim mode the run's record is then exactly that of an uninterrupted run). The plant
    /// (the robot) and the monitor (the record) are never restarted, nor the scheduler over
    /// an emulated channel: their death ends the run.
    #[arg(long, value_enum, default_value_t = RestartPolicy::Never)]
    pub restart: RestartPolicy,
    /// With `--restart on-failure`: how many times each service may be restarted in one run;
    /// one more death ends the run with an error.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub max_restarts: u32,
    /// Watch the run live: serve the Foxglove WebSocket (Foxglove's "Open connection",
    /// subprotocol foxglove.sdk.v1) and the built-in page (http://ADDR:PORT/) on this address
    /// [default: 127.0.0.1:8765]. A sixth process, the viewer, shows what the monitor sends it;
    /// it never slows the loop (a slow client loses messages instead), and the run's summary is
    /// the same as without --live. The address is bound before anything starts: a port in use
    /// exits 2.
    #[arg(
        long,
        value_name = "ADDR:PORT",
        num_args = 0..=1,
        default_missing_value = crate::replay_cli::DEFAULT_LIVE_ADDR
    )]
    pub live: Option<SocketAddr>,
    /// With --live: start the run only once a client (the page, Foxglove) has subscribed, so
    /// that it sees the run from its start (a sim run is over in a fraction of a second).
    #[arg(long, requires = "live")]
    pub wait_for_client: bool,
    /// Split the run over two hosts linked over Zenoh (TCP): `robot` runs the plant(s) and a
    /// link bridge and needs `--connect`; `centre` runs the trajectory generator, scheduler,
    /// controller, monitor (and a fleet's shared medium) and a bridge, and needs `--listen`.
    /// Both hosts are given the same scenario (compared by hash) and clock. Each host has its
    /// own iceoryx2 name space; only the wireless link crosses (docs/WIRE.md).
    #[arg(long, value_enum)]
    pub role: Option<stc_runtime::graph::Host>,
    /// With `--role robot`: the centre's endpoint, `tcp/HOST:PORT`.
    #[arg(long, value_name = "ENDPOINT", requires = "role")]
    pub connect: Option<String>,
    /// With `--role centre`: the endpoint to listen on, `tcp/ADDR:PORT`.
    #[arg(long, value_name = "ENDPOINT", requires = "role")]
    pub listen: Option<String>,
    /// With `--role`: how long to wait for the other host to connect and agree, seconds (the
    /// centre: for robot hosts covering every robot).
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0, requires = "role")]
    pub peer_timeout: f64,
    /// With `--role robot`: run only these robots' plants, `K` or `FIRST-LAST`, so that a
    /// fleet's robots can be on robot hosts of their own (one per robot: `--robot-ids K` on
    /// each, all with the same `--robots N`); the centre waits for hosts covering every robot
    /// [default: every robot].
    #[arg(long, value_name = "IDS", requires = "role")]
    pub robot_ids: Option<stc_runtime::graph::RobotIds>,
    /// With --clock wall: compensate the link's delay (the paper's reference [28]). Each
    /// update's law is computed for the state predicted at `t_s + BOUND` under the command the
    /// robot holds, and the command applies from that instant, so the robot applies it where
    /// the law assumed. `measured` (with `--role centre`): the 90th percentile of the round
    /// trips the link bridge measured over the robot's last 32 updates, plus `--delay-margin`;
    /// or a bound in seconds. In simulated time an emulated `[channel]` compensates its own configured delay
    /// (its `compensate_delay` key) and this option does not apply.
    #[arg(long, value_name = "measured|SECONDS")]
    pub compensate_delay: Option<stc_runtime::DelayBound>,
    /// With `--compensate-delay measured`: seconds added to the measured round trip (the
    /// robot's own hops between its bridge and its plant, and jitter beyond the window's)
    /// [default: 0.0005].
    #[arg(long, value_name = "SECONDS")]
    pub delay_margin: Option<f64>,
}

impl RunArgs {
    /// The margin of `--compensate-delay measured`, seconds.
    pub fn delay_margin(&self) -> f64 {
        self.delay_margin.unwrap_or(0.0005)
    }

    /// `--compensate-delay` and `--delay-margin`, checked (exit 2 if inconsistent).
    pub fn check_compensation(&self) -> Result<(), CommandError> {
        use stc_runtime::DelayBound;
        let input = |s: &str| Err(CommandError::Input(s.into()));
        match self.compensate_delay {
            None if self.delay_margin.is_some() => {
                return input("--delay-margin is the margin of --compensate-delay measured: give that too")
            }
            None => return Ok(()),
            Some(_) if self.clock == ClockMode::Sim => {
                return input(
                    "--compensate-delay applies to --clock wall only: in lockstep (--clock sim) the \
                     transport takes no simulated time (an emulated [channel] compensates its own \
                     configured delay)",
                )
            }
            Some(_) if self.role == Some(Host::Robot) => {
                return input(
                    "--compensate-delay is the centre's: the scheduler decides for the predicted state; \
                     give it to `stc run --role centre`",
                )
            }
            Some(DelayBound::Measured) if self.role != Some(Host::Centre) => {
                return input(
                    "--compensate-delay measured needs --role centre: the round trip is measured by the \
                     link bridge between two hosts; on one host give a bound in seconds",
                )
            }
            Some(DelayBound::Fixed(_)) if self.delay_margin.is_some() => {
                return input("--delay-margin applies to --compensate-delay measured only")
            }
            Some(_) => {}
        }
        let margin = self.delay_margin();
        if !(margin.is_finite() && (0.0..=1.0).contains(&margin)) {
            return Err(CommandError::Input(format!(
                "--delay-margin must be between 0 and 1 s (got {margin})"
            )));
        }
        Ok(())
    }

    /// With `--role`: the role and the link endpoint, checked (exit 2 if inconsistent).
    pub fn split(&self) -> Result<Option<(stc_runtime::graph::Host, String)>, CommandError> {
        use stc_runtime::graph::Host;
        let Some(role) = self.role else { return Ok(None) };
        let endpoint = match (role, &self.connect, &self.listen) {
            (Host::Robot, Some(c), None) => stc_link::Endpoint::connect(c).map(|_| c.clone()),
            (Host::Centre, None, Some(l)) => stc_link::Endpoint::listen(l).map(|_| l.clone()),
            (Host::Robot, _, _) => {
                return Err(CommandError::Input(
                    "--role robot needs --connect tcp/HOST:PORT (the centre's address), and no --listen".into(),
                ))
            }
            (Host::Centre, _, _) => {
                return Err(CommandError::Input(
                    "--role centre needs --listen tcp/ADDR:PORT (where the robot hosts connect), and no --connect"
                        .into(),
                ))
            }
        }
        .map_err(|e| CommandError::Input(e.to_string()))?;
        if !(self.peer_timeout.is_finite() && self.peer_timeout > 0.0) {
            return Err(CommandError::Input(format!(
                "--peer-timeout must be a positive number of seconds (got {})",
                self.peer_timeout
            )));
        }
        if self.restart != RestartPolicy::Never {
            return Err(CommandError::Input(
                "--restart on-failure is not available with --role: a restarted service would re-join \
                 over the link, which the bridge does not replay"
                    .into(),
            ));
        }
        if self.robot_ids.is_some() && role != Host::Robot {
            return Err(CommandError::Input(
                "--robot-ids chooses the robots of a robot host: give it to `stc run --role robot` \
                 (the centre serves every robot)"
                    .into(),
            ));
        }
        if self.live.is_some() && role == Host::Robot {
            return Err(CommandError::Input(
                "--live watches the record, which the centre keeps: give it to `stc run --role centre`"
                    .into(),
            ));
        }
        Ok(Some((role, endpoint)))
    }
}

/// `stc run --restart`: what the launcher does when a service dies mid-run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Default)]
pub enum RestartPolicy {
    /// End the run: every other service is stopped, exit code 1.
    #[default]
    Never,
    /// Restart a restartable service (controller, scheduler, trajectory generator), up to
    /// `--max-restarts` times.
    OnFailure,
}

impl RunArgs {
    /// Where the services' loops run (see [`RunArgs::cpu`]); an error if the requested core
    /// is not one this process may run on.
    pub fn pinning(&self) -> Result<Pinning, CommandError> {
        if self.no_pin {
            return Ok(Pinning::Unpinned);
        }
        let allowed = crate::supervise::allowed_cpus();
        match self.cpu {
            Some(cpu) if allowed.is_empty() || allowed.contains(&cpu) => Ok(Pinning::Core(cpu)),
            Some(cpu) => Err(CommandError::Input(format!(
                "--cpu {cpu}: this process may run only on cores {allowed:?}"
            ))),
            None if self.clock == ClockMode::Sim => Ok(Pinning::LeastClaimed(allowed)),
            None => Ok(Pinning::Unpinned),
        }
    }
}

/// Where a run's services run their loops while it lasts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Pinning {
    /// On every core (`--no-pin`, and `--clock wall` without `--cpu`).
    Unpinned,
    /// On the core given (`--cpu N`).
    Core(usize),
    /// On the core of these that the fewest other runs hold (`--clock sim`'s default).
    LeastClaimed(Vec<usize>),
}

impl Pinning {
    /// The core to pin to, held for as long as the claim lives.
    pub fn claim(&self) -> Option<CoreClaim> {
        match self {
            Pinning::Unpinned => None,
            Pinning::Core(cpu) => Some(CoreClaim::given(*cpu)),
            Pinning::LeastClaimed(allowed) => CoreClaim::least_claimed(allowed),
        }
    }
}

/// How long every service may take to come up.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(20);
/// How long the observers (the live viewer) may take to show the run's end once its record is
/// written; then the run ends without them.
const OBSERVER_GRACE: Duration = Duration::from_secs(5);
/// How long services get to exit after Stop before they are killed. Normally they exit in
/// milliseconds; the monitor finalises the trace then, at nice 19 in sim mode, which on a
/// loaded machine took longer than 500 ms, and once (a `--realtime` run beside the system
/// tests) longer than 3 s. A service killed after it is reported with where its threads were.
const STOP_GRACE: Duration = Duration::from_secs(10);

/// What [`prepare`] checked and made ready.
struct Prepared {
    scenario: stc_core::Scenario,
    out: PathBuf,
    /// `--live`: the viewer's address, bound and listening.
    live: Option<TcpListener>,
}

/// Validates everything the user gave before any process starts; binds the live viewer's
/// address (the viewer is handed the socket: nothing can take the port between this check and
/// the viewer's start).
fn prepare(args: &RunArgs) -> Result<Prepared, CommandError> {
    let scenario = args.scenario.load_with(&args.fleet)?;
    let fleet =
        stc_runtime::runner::fleet_of(&scenario).map_err(|e| CommandError::Input(format!("{e:#}")))?;
    if fleet.len() as usize > ipc_types::MAX_ROBOTS {
        return Err(CommandError::Input(format!(
            "--robots {}: `stc run` starts one process per robot and takes at most {} (ipc_types::MAX_ROBOTS, \
             which sizes the run's topics); `stc simulate --robots` runs larger fleets in process",
            fleet.len(),
            ipc_types::MAX_ROBOTS
        )));
    }
    if scenario.is_fleet() && args.clock == ClockMode::Wall {
        return Err(CommandError::Input(
            "the scenario is a fleet on the shared medium ([medium], --robots): the 802.11g channel \
             is emulated in simulated time only (--clock sim, the default)"
                .to_string(),
        ));
    }
    if scenario.channel.is_some() && args.clock == ClockMode::Wall {
        return Err(CommandError::Input(
            "the scenario has a [channel] section: the emulated delayed, lossy channel runs in \
             simulated time only (--clock sim, the default); --clock wall does not emulate it"
                .to_string(),
        ));
    }
    if args.clock == ClockMode::Sim {
        let given = match (args.timer, args.realtime) {
            (Some(_), _) => Some("--timer"),
            (None, true) => Some("--realtime"),
            (None, false) => None,
        };
        if let Some(flag) = given {
            return Err(CommandError::Input(format!(
                "{flag} applies to --clock wall only: in lockstep (--clock sim) no service waits for the wall clock"
            )));
        }
    }
    args.pinning()?;
    args.split()?;
    args.check_compensation()?;
    if let Some(ids) = args.robot_ids.filter(|ids| ids.last >= fleet.len()) {
        return Err(CommandError::Input(format!(
            "--robot-ids {ids}: the run's robot ids are 0 to {} ({} robot{})",
            fleet.len() - 1,
            fleet.len(),
            if fleet.len() == 1 { "" } else { "s" }
        )));
    }
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(CommandError::Input(format!(
            "--speed must be a positive number (got {})",
            args.speed
        )));
    }
    let out = match &args.out {
        Some(d) => d.clone(),
        None => PathBuf::from("runs").join(format!("{}-{}", scenario.name, run_stamp())),
    };
    for existing in ["trace.mcap", "summary.json"] {
        if out.join(existing).exists() {
            return Err(CommandError::Input(format!(
                "output folder {} already holds {existing}: choose another --out (nothing recorded is overwritten)",
                out.display()
            )));
        }
    }
    let live = match args.live {
        Some(addr) => Some(TcpListener::bind(addr).map_err(|e| {
            CommandError::Input(format!(
                "--live {addr}: cannot listen on {addr}: {e} (a port in use, or not an address of this machine)"
            ))
        })?),
        None => None,
    };
    std::fs::create_dir_all(&out)
        .map_err(|e| CommandError::Input(format!("cannot create output folder {}: {e}", out.display())))?;
    let probe = out.join(".stc-write-test");
    std::fs::write(&probe, b"")
        .map_err(|e| CommandError::Input(format!("output folder {} is not writable: {e}", out.display())))?;
    let _ = std::fs::remove_file(probe);
    Ok(Prepared { scenario, out, live })
}

fn run_stamp() -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    format!(
        "{}-{:09}-{}",
        now.as_secs(),
        now.subsec_nanos(),
        std::process::id()
    )
}

/// Runs `stc run` on a host that keeps the record (one host, or `--role centre`).
pub fn run(args: &RunArgs) -> Result<(RunSummary, PathBuf), CommandError> {
    match run_any(args)? {
        (Some(summary), out) => Ok((summary, out)),
        (None, _) => Err(CommandError::Input(
            "--role robot keeps no record: the centre writes the summary and trace".into(),
        )),
    }
}

/// Runs `stc run`: the summary, or `None` on a robot host (`--role robot`), whose record the
/// centre keeps.
pub fn run_any(args: &RunArgs) -> Result<(Option<RunSummary>, PathBuf), CommandError> {
    let Prepared { scenario, out, live } = prepare(args)?;
    let scenario_file = out.join("scenario.toml");
    std::fs::write(&scenario_file, scenario.to_toml())
        .map_err(|e| CommandError::Input(format!("cannot write {}: {e}", scenario_file.display())))?;
    let run_id = format!("r{}", run_stamp().replace('-', "_"));
    let fleet =
        stc_runtime::runner::fleet_of(&scenario).map_err(|e| CommandError::Input(format!("{e:#}")))?;
    let graph = Graph::for_run(RunShape {
        robots: fleet.len(),
        channel: scenario.channel.is_some(),
        medium: scenario.is_fleet(),
        live: live.is_some(),
        host: args.role,
        robot_ids: args.robot_ids,
    });
    // A mismatch of the two hosts found by the bridge is an input error (exit 2).
    let summary = supervise(args, &run_id, &scenario_file, &out, &graph, live).map_err(|e| match e
        .downcast::<CommandError>(
    ) {
        Ok(c) => c,
        Err(e) => CommandError::Runtime(e),
    })?;
    Ok((summary, out))
}

/// What the launcher knows of one process of the graph.
#[derive(Default)]
struct Supervised {
    ready: bool,
    done: bool,
    restarts: u32,
    /// Restarted, not connected yet: how the previous process ended, and since when.
    rejoining: Option<(Exit, Instant)>,
}

fn supervise(
    args: &RunArgs,
    run_id: &str,
    scenario_file: &Path,
    out: &Path,
    graph: &Graph,
    mut live: Option<TcpListener>,
) -> Result<Option<RunSummary>> {
    let ns = Namespace::new(run_id, 0)?;
    let node = create_node(&format!("stc-launcher-{run_id}"))?;
    let counters = Counters::new();
    let mut statuses = TopicSubscriber::<Status>::open(&node, &ns, counters.clone())?;
    let mut control = TopicPublisher::<RunControl>::open(&node, &ns, counters)?;
    let mut reactor = Reactor::new()?;
    reactor.attach(&statuses)?;

    let exe = std::env::current_exe().context("locating the stc executable")?;
    // Held until the run ends: other runs meanwhile take the other cores first.
    let core = args.pinning()?.claim();
    let cpu = core.as_ref().map(CoreClaim::cpu);
    let split = args.split()?;
    // The robot host's launcher only supervises: the centre's run control reaches its
    // services through the bridge.
    let drives = split.as_ref().is_none_or(|(role, _)| *role == Host::Centre);
    let startup_timeout = if split.is_some() {
        STARTUP_TIMEOUT + Duration::from_secs_f64(args.peer_timeout)
    } else {
        STARTUP_TIMEOUT
    };
    let names = graph.names();
    let command = |p: &Process, rejoin: bool| {
        let mut cmd = Command::new(&exe);
        cmd.arg("service")
            .arg(p.service().name())
            .arg("--run-id")
            .arg(run_id)
            .arg("--instance")
            .arg(p.instance.to_string())
            .arg("--scenario")
            .arg(scenario_file)
            .arg("--out")
            .arg(out)
            .arg("--clock")
            .arg(args.clock.name())
            .arg("--speed")
            .arg(args.speed.to_string());
        if args.clock == ClockMode::Wall {
            cmd.arg("--timer").arg(args.timer.unwrap_or_default().name());
            if args.realtime {
                cmd.arg("--realtime");
            }
            if let Some(bound) = args.compensate_delay {
                cmd.arg("--compensate-delay")
                    .arg(bound.to_string())
                    .arg("--delay-margin")
                    .arg(args.delay_margin().to_string());
            }
        }
        if rejoin {
            cmd.arg("--rejoin");
        }
        if let Some((role, endpoint)) = &split {
            cmd.arg("--host").arg(match role {
                Host::Centre => "centre",
                Host::Robot => "robot",
            });
            if let Some(ids) = args.robot_ids {
                cmd.arg("--robot-ids").arg(ids.to_string());
            }
            if p.service() == ServiceId::Bridge {
                cmd.arg("--link")
                    .arg(endpoint)
                    .arg("--peer-timeout")
                    .arg(args.peer_timeout.to_string());
            }
        }
        if graph.shape.live {
            cmd.arg("--live");
            if args.wait_for_client && p.service() == ServiceId::Viewer {
                cmd.arg("--wait-for-client");
            }
        }
        cmd
    };
    if let Some(addr) = live.as_ref().and_then(|l| l.local_addr().ok()) {
        eprintln!(
            "stc run: live viewer on http://{addr}/ (page) and ws://{addr}/ (Foxglove, subprotocol foxglove.sdk.v1)"
        );
        if args.wait_for_client {
            eprintln!("stc run: the run starts once a client has subscribed");
        }
    }
    let mut group = ProcessGroup::new();
    for (p, name) in graph.processes.iter().zip(&names) {
        if !p.local(&graph.shape) {
            continue;
        }
        let mut cmd = command(p, false);
        if p.service() == ServiceId::Viewer {
            // The viewer serves the socket bound above, and stays off the loop's core.
            let socket = live
                .take()
                .context("the live viewer's socket was handed to it already")?;
            pass_fd(&mut cmd, socket.as_raw_fd(), stc_tasks::viewer::LISTEN_FD);
            group.spawn_off_core(name, cmd)?;
            // The launcher's copy closes here: the port is the viewer's alone.
            drop(socket);
        } else {
            group.spawn(name, cmd)?;
        }
    }
    // A process of the other host is on its launcher's watch; this one hears only the
    // status the link relays (the centre: the plants').
    let mut procs: Vec<Supervised> = graph
        .processes
        .iter()
        .map(|p| {
            let elsewhere = !p.local(&graph.shape) && !graph.heard_remotely(p);
            Supervised {
                ready: elsewhere,
                done: elsewhere,
                ..Default::default()
            }
        })
        .collect();
    let mut exited: Vec<bool> = graph.processes.iter().map(|p| !p.local(&graph.shape)).collect();
    let all_done = |procs: &[Supervised], ends: Ends| {
        graph
            .processes
            .iter()
            .zip(procs)
            .filter(|(p, _)| p.spec.ends == ends)
            .all(|(_, s)| s.done)
    };
    let mut started = false;
    let mut pinned = false;
    let mut finish_sent = false;
    let mut record_written: Option<Instant> = None;
    let started_at = Instant::now();
    let observer = |name: &str| {
        names
            .iter()
            .position(|n| n == name)
            .is_some_and(|i| graph.processes[i].observer())
    };
    let failure = loop {
        if let Some(exit) = group.next_exit(Duration::ZERO) {
            let i = names.iter().position(|n| *n == exit.service);
            if !drives {
                // The robot host: its services end on the centre's Stop, relayed.
                if let Some(i) = i.filter(|_| exit.success()) {
                    exited[i] = true;
                    if exited.iter().all(|e| *e) {
                        break None;
                    }
                    continue;
                }
                let bridge = i.is_some_and(|i| graph.processes[i].service() == ServiceId::Bridge);
                break Some(if bridge && exit.code == Some(2) {
                    format!(
                        "the two hosts do not agree: service {} {}",
                        exit.service,
                        exit.describe()
                    )
                } else if bridge {
                    format!(
                        "the link to the centre failed (service bridge {}); the plant was stopped with it",
                        exit.describe()
                    )
                } else {
                    format!(
                        "service {} {} before the run ended",
                        exit.service,
                        exit.describe()
                    )
                });
            }
            if let Some(i) = i.filter(|i| graph.processes[*i].service() == ServiceId::Bridge) {
                let _ = i;
                break Some(if exit.code == Some(2) {
                    format!("the two hosts do not agree: service bridge {}", exit.describe())
                } else {
                    format!(
                        "the link to the robot host failed (service bridge {}); the run ends with what was recorded",
                        exit.describe()
                    )
                });
            }
            // An observer (the live viewer) that ends once the run has started does not end it.
            if let Some(i) = i.filter(|_| started && observer(&exit.service)) {
                eprintln!(
                    "stc run: the live viewer {}; the run goes on without it",
                    exit.describe()
                );
                procs[i].done = true;
                continue;
            }
            let loop_over = all_done(&procs, Ends::Loop);
            match restart_refusal(
                args,
                &exit,
                i.map(|i| (&graph.processes[i], &procs[i])),
                started,
                loop_over,
                &graph.shape,
            ) {
                Some(reason) => break Some(reason),
                None => {
                    let i = i.expect("a restartable process of the graph");
                    procs[i].restarts += 1;
                    // The launcher's own log (it installs no tracing subscriber): stderr.
                    eprintln!(
                        "stc run: service {} {} mid-run: restarting it (restart {} of {})",
                        exit.service,
                        exit.describe(),
                        procs[i].restarts,
                        args.max_restarts
                    );
                    group.spawn(&names[i], command(&graph.processes[i], true))?;
                    if pinned {
                        group.set_affinity(cpu);
                    }
                    procs[i].rejoining = Some((exit, Instant::now()));
                    continue;
                }
            }
        }
        // The reactor wakes on every status; the timeout bounds how late a child's exit is seen.
        let wake = reactor.wait(Some(Duration::from_millis(50)))?;
        if wake.is_terminate() {
            tracing::warn!("interrupted: stopping every service");
            stop(&mut control, &group);
            let kept = complete_summary(out, "interrupted (SIGINT or SIGTERM)");
            return Err(anyhow!(
                "interrupted; services stopped, trace{} finalised in {}",
                if kept { " and summary" } else { "" },
                out.display()
            ));
        }
        let mut rejoined = Vec::new();
        statuses.drain(|s| {
            let index = s.check().ok().and_then(|()| {
                graph
                    .processes
                    .iter()
                    .position(|p| p.service().code() == s.service && p.instance == s.instance)
            });
            let (Some(i), Some(state)) = (index, s.service_state()) else {
                return;
            };
            match state {
                ServiceState::Ready => {
                    procs[i].ready = true;
                    if let Some((exit, _)) = procs[i].rejoining.take() {
                        rejoined.push((i, exit));
                    }
                }
                ServiceState::Done => procs[i].done = true,
                ServiceState::Failed => {}
            }
        })?;
        // A restarted service is connected: its peers hand it what it is missing.
        for (i, exit) in rejoined {
            let p = &graph.processes[i];
            eprintln!("stc run: service {} re-joined the run", names[i]);
            control.publish(RunControl {
                service: p.service().code(),
                instance: p.instance,
                signal: exit.signal.unwrap_or(0),
                exit_code: exit.code.unwrap_or(-1),
                ..RunControl::command(RunCommand::Rejoined)
            })?;
            if finish_sent {
                control.publish(RunControl::command(RunCommand::Finish))?;
            }
        }
        if let Some(i) = procs.iter().position(|s| {
            s.rejoining
                .as_ref()
                .is_some_and(|(_, since)| since.elapsed() > STARTUP_TIMEOUT)
        }) {
            stop(&mut control, &group);
            return Err(anyhow!(
                "restarted service {} did not re-join the run within {STARTUP_TIMEOUT:?}; every service was stopped",
                names[i]
            ));
        }
        if !started && drives && procs.iter().all(|s| s.ready) {
            // Pinned for the run only: the services start up (and later shut down) in
            // parallel on every core, then run the lockstep loop on one.
            if cpu.is_some() {
                group.set_affinity(cpu);
                pinned = true;
            }
            started = true;
            control.publish(RunControl::command(RunCommand::Start))?;
        }
        // The loop is over: every service reports its final counts for the record.
        let loop_over = all_done(&procs, Ends::Loop);
        if loop_over && !finish_sent && drives {
            finish_sent = true;
            control.publish(RunControl::command(RunCommand::Finish))?;
        }
        // A viewer waiting for its first client (--wait-for-client) waits as long as it takes.
        let waiting_for_client = args.wait_for_client
            && graph
                .processes
                .iter()
                .zip(&procs)
                .all(|(p, s)| s.ready || p.observer());
        if !started && drives && started_at.elapsed() > startup_timeout && !waiting_for_client {
            stop(&mut control, &group);
            return Err(anyhow!("services did not all come up within {startup_timeout:?}"));
        }
        // The monitor's and the trace writer's remaining work, and the shut-down, may use
        // every core again once the loop is over.
        let recorded_over = graph
            .processes
            .iter()
            .zip(&procs)
            .filter(|(p, _)| p.spec.ends == Ends::Run && !p.observer())
            .all(|(_, s)| s.done);
        if recorded_over && record_written.is_none() {
            record_written = Some(Instant::now());
        }
        let observers_late = record_written.is_some_and(|t| t.elapsed() > OBSERVER_GRACE);
        let run_over = all_done(&procs, Ends::Run) || observers_late;
        if observers_late && !all_done(&procs, Ends::Run) {
            eprintln!(
                "stc run: the live viewer did not show the run's end within {OBSERVER_GRACE:?}; ending the run"
            );
        }
        if pinned && (loop_over || run_over) {
            group.set_affinity(None);
            pinned = false;
        }
        if run_over && drives {
            break None;
        }
    };
    if let Some(reason) = failure {
        if split.is_some() && drives {
            // The centre keeps what was recorded: the monitor finishes the trace and summary
            // on Stop.
            let _ = stop(&mut control, &group);
            let kept = complete_summary(out, &reason);
            let reason = format!(
                "{reason}; every other service was stopped{}",
                if kept {
                    format!(", the trace and summary kept in {}", out.display())
                } else {
                    format!(", the trace kept in {}", out.display())
                }
            );
            return Err(if reason.starts_with("the two hosts do not agree") {
                CommandError::Input(reason).into()
            } else {
                anyhow!(reason)
            });
        }
        group.stop_all(Duration::from_millis(300));
        complete_summary(out, &reason);
        if reason.starts_with("the two hosts do not agree") {
            return Err(CommandError::Input(format!("{reason}; every other service was stopped")).into());
        }
        return Err(anyhow!("{reason}; every other service was stopped"));
    }
    if !drives {
        let _ = stop(&mut control, &group);
        return Ok(None);
    }
    let exits = stop(&mut control, &group);
    for e in exits.iter().filter(|e| !e.success() && observer(&e.service)) {
        eprintln!("stc run: the live viewer {} while stopping", e.describe());
    }
    if let Some(bad) = exits.iter().find(|e| !e.success() && !observer(&e.service)) {
        return Err(anyhow!(
            "service {} {} while stopping",
            bad.service,
            bad.describe()
        ));
    }
    // A split run's summary gets the link's figures the centre's bridge left on its way out.
    if split.is_some() {
        stc_tasks::monitor::complete_summary(out, None).context("completing summary.json")?;
    }
    let text = std::fs::read_to_string(out.join("summary.json")).context("reading summary.json")?;
    let summary = if graph.shape.medium {
        RunSummary::Fleet(serde_json::from_str(&text).context("parsing summary.json")?)
    } else {
        RunSummary::One(serde_json::from_str(&text).context("parsing summary.json")?)
    };
    if summary.unaccounted_publishes() > 0 {
        return Err(anyhow!(
            "{} publishes on the wireless link were not accounted for by the monitor (see {})",
            summary.unaccounted_publishes(),
            out.join("summary.json").display()
        ));
    }
    Ok(Some(summary))
}

/// Completes the summary of a run that ended early with why (`cause`, unless the bridge
/// reported the peer's loss); whether the run folder holds a summary.
fn complete_summary(out: &Path, cause: &str) -> bool {
    stc_tasks::monitor::complete_summary(out, Some(cause)).unwrap_or_else(|e| {
        eprintln!("stc run: {e:#}");
        out.join("summary.json").exists()
    })
}

/// Why a process that ended (`exit`) is not restarted, as the run's error; `None` to restart
/// it under `--restart on-failure`.
fn restart_refusal(
    args: &RunArgs,
    exit: &Exit,
    process: Option<(&Process, &Supervised)>,
    started: bool,
    loop_over: bool,
    shape: &RunShape,
) -> Option<String> {
    let died = format!("service {} {}", exit.service, exit.describe());
    let ended = format!("{died} before the run ended");
    let Some((p, state)) = process else {
        return Some(ended);
    };
    if args.restart == RestartPolicy::Never || !started || exit.success() {
        return Some(ended);
    }
    if let Err(why) = p.restartable(shape) {
        return Some(format!("{ended}; not restarted: {why}"));
    }
    if loop_over {
        return Some(format!(
            "{died} after the control loop ended, before the run's record was written; not restarted"
        ));
    }
    let n = state.restarts;
    if n >= args.max_restarts {
        return Some(format!(
            "{died} after {n} restart{} (--max-restarts {}): giving up",
            if n == 1 { "" } else { "s" },
            args.max_restarts
        ));
    }
    None
}

/// Asks every service to stop, then makes sure each has exited.
fn stop(control: &mut TopicPublisher<RunControl>, group: &ProcessGroup) -> Vec<Exit> {
    let _ = control.publish(RunControl::command(RunCommand::Stop));
    let mut exits = Vec::new();
    let deadline = Instant::now() + STOP_GRACE;
    while group.running() > 0 && Instant::now() < deadline {
        if let Some(e) = group.next_exit(deadline.saturating_duration_since(Instant::now())) {
            exits.push(e);
        }
    }
    exits.extend(group.stop_all(Duration::from_millis(300)));
    exits
}

/// The summary printed by `stc run`.
pub fn format_run_summary(s: &RunSummary, out: &Path) -> String {
    match s {
        RunSummary::One(s) => format_summary(s, out),
        RunSummary::Fleet(f) => {
            let mut text = f.fleet.summary();
            text.push_str(&format!("clock           {}\n", f.clock));
            text.push_str(&format!(
                "unaccounted     {} publishes\n",
                f.unaccounted_publishes
            ));
            let rejected: u64 = f.conduct.rejected.values().sum();
            text.push_str(&format!("rejected        {rejected} messages, every process\n"));
            text.push_str(&format_restarts_and_link(&f.conduct));
            text.push_str(&format!("trace           {}\n", out.join("trace.mcap").display()));
            text
        }
    }
}

/// The summary printed by `stc run`: the report plus the channel accounting.
pub fn format_summary(s: &SystemSummary, out: &Path) -> String {
    let c = &s.channel;
    let mut text = s.report.summary();
    text.push_str(&format!("clock           {}\n", s.clock));
    text.push_str(&format!(
        "wireless        {} accesses ({} uplink + {} downlink), {} bytes, {:.3} accesses/s\n",
        c.wireless_accesses, c.uplink_publishes, c.downlink_publishes, c.wireless_bytes, c.accesses_per_s
    ));
    text.push_str(&format!(
        "channel         utilisation {:.6} % (IEEE 802.11g airtime), unaccounted publishes {}\n",
        c.channel_utilisation * 100.0,
        c.unaccounted_publishes
    ));
    if let Some(l) = &s.lateness {
        text.push_str(&format!(
            "lateness        {} against scheduled instants\n",
            percentiles(l)
        ));
    }
    let rejected: Vec<String> = s
        .conduct
        .rejected
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    text.push_str(&format!("rejected        {}\n", rejected.join("   ")));
    text.push_str(&format_restarts_and_link(&s.conduct));
    text.push_str(&format!("trace           {}\n", out.join("trace.mcap").display()));
    text
}

/// The restarts' and the link's lines of a summary, one robot or a fleet.
fn format_restarts_and_link(c: &RunConduct) -> String {
    let mut text = String::new();
    for r in &c.restarts {
        let how = match (r.signal, r.exit_code) {
            (Some(sig), _) => format!("killed by signal {sig}"),
            (None, Some(code)) => format!("exited with code {code}"),
            _ => "ended".to_string(),
        };
        text.push_str(&format!(
            "restart         {} ({how}) at t_sim {:.6} s\n",
            r.service, r.t_sim_s
        ));
    }
    if let Some(l) = &c.link {
        text.push_str(&format_link(l));
    }
    text
}

/// A per-update duration's p50 / p99 / max and how many updates.
fn percentiles(s: &stc_tasks::monitor::UpdateStats) -> String {
    format!(
        "p50 {:.6} s   p99 {:.6} s   max {:.6} s   ({} updates)",
        s.p50_s, s.p99_s, s.max_s, s.updates
    )
}

/// The link's lines of a split run's summary: each delay's p50 / p99 / max per update.
fn format_link(l: &stc_tasks::bridge::LinkSummary) -> String {
    let stats = |s: &Option<stc_tasks::monitor::UpdateStats>| {
        s.as_ref().map_or("not measured".to_string(), percentiles)
    };
    let mut text = format!("link uplink     {}\n", stats(&l.uplink_delay));
    text.push_str(&format!("link downlink   {}\n", stats(&l.downlink_delay)));
    text.push_str(&format!("link round trip {}\n", stats(&l.round_trip)));
    text.push_str(&format!(
        "link            one-way delays within ± {}, {} frames refused\n",
        l.offset_uncertainty_s
            .map_or("-".to_string(), |u| format!("{u:.6} s")),
        l.refused_frames
    ));
    text
}
