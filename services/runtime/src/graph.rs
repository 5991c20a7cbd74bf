//! The process graph of a run, as data.
//!
//! [`SERVICES`] declares every kind of service once: what it subscribes to (and whether a
//! message wakes it), what it publishes, where it runs, whether it may be restarted and why
//! not, and which services end the control loop and the run. [`Graph::for_run`] instantiates
//! it for a run (one plant per robot); the launcher spawns and supervises the processes from
//! it, and the runner of each process opens exactly the ports its declaration lists. Every
//! process also subscribes to the run control and publishes its status: that is the
//! runner's lifecycle, not part of a declaration.
//!
//! Why this file is long: the declaration of every service (`SERVICES`, with why each may or may
//! not be restarted) is most of it.

use ipc_types::{ServiceId, TopicId};

/// Which host a service runs on when the robot and the remote centre are separate machines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Host {
    /// The remote centre (a PC).
    Centre,
    /// The robot's own computer.
    Robot,
}

/// Which runs a subscription is part of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum When {
    /// Every run.
    Always,
    /// Runs over the shared medium (a fleet): the link goes through the medium service.
    Medium,
    /// Runs without it: the robot and the centre exchange directly.
    NoMedium,
    /// Runs split over two hosts (`stc run --role`).
    Split,
}

/// One subscription of a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Input {
    /// The topic.
    pub topic: TopicId,
    /// A message wakes the service. A passive subscription is only drained when something
    /// else wakes it (its publishers' notifications then cost an atomic operation instead of
    /// a system call); its buffer must hold what arrives between two wake-ups.
    pub wakes: bool,
    /// Which runs it is part of.
    pub when: When,
}

impl Input {
    /// True if the subscription is part of a run of `shape`.
    pub fn in_run(&self, shape: &RunShape) -> bool {
        match self.when {
            When::Always => true,
            When::Medium => shape.medium,
            When::NoMedium => !shape.medium,
            When::Split => shape.host.is_some(),
        }
    }
}

const fn wakes(topic: TopicId) -> Input {
    Input {
        topic,
        wakes: true,
        when: When::Always,
    }
}

const fn passive(topic: TopicId) -> Input {
    Input {
        topic,
        wakes: false,
        when: When::Always,
    }
}

const fn only(when: When, input: Input) -> Input {
    Input { when, ..input }
}

/// Whether a service that dies mid-run may be restarted (`stc run --restart on-failure`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restart {
    /// Restarted: it re-joins the running loop from what its peers hand it.
    OnFailure,
    /// Never restarted, for this reason.
    Never(&'static str),
    /// Restarted, except over an emulated channel or the shared medium, for this reason.
    UnlessChannel(&'static str),
}

/// What a service's end means to the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ends {
    /// Nothing by itself.
    Nothing,
    /// The control loop is over once every process of this kind is done (then every service
    /// is asked for its final counts).
    Loop,
    /// The run is over once every process of this kind is done (its record is written; the
    /// viewer: the record's end is shown).
    Run,
}

/// Which runs have a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    /// Every run.
    Always,
    /// Runs over the shared medium (fleets).
    Medium,
    /// Runs watched live (`--live`). Such a service is an observer: the run's record does not
    /// depend on it (the monitor neither counts on its status nor lists it in the summary),
    /// and once the run has started its death does not end the run.
    Live,
    /// Runs split over two hosts (`stc run --role`), on the host of its declaration only: the
    /// link bridge. It is no part of the record either (a split run's summary is the
    /// single-host one), but its death is the peer's loss and ends the run.
    Split,
}

/// The declaration of one kind of service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSpec {
    /// Which service.
    pub service: ServiceId,
    /// One process per robot (else one for the whole run, serving every robot).
    pub per_robot: bool,
    /// Where it runs.
    pub host: Host,
    /// What it subscribes to, drained in this order after every wake-up.
    pub inputs: &'static [Input],
    /// What it publishes.
    pub outputs: &'static [TopicId],
    /// Whether it may be restarted.
    pub restart: Restart,
    /// What its end means.
    pub ends: Ends,
    /// In sim mode it runs at the lowest priority: it works while the loop waits.
    pub background: bool,
    /// Which runs have it.
    pub presence: Presence,
}

use TopicId::*;

/// Every kind of service, in start-up order.
pub const SERVICES: &[ServiceSpec] = &[
    ServiceSpec {
        service: ServiceId::Trajectory,
        per_robot: false,
        host: Host::Centre,
        inputs: &[],
        outputs: &[Plan],
        restart: Restart::OnFailure,
        ends: Ends::Nothing,
        background: false,
        presence: Presence::Always,
    },
    ServiceSpec {
        service: ServiceId::Plant,
        per_robot: true,
        host: Host::Robot,
        inputs: &[
            only(When::NoMedium, wakes(Command)),
            only(When::Medium, wakes(CommandRx)),
        ],
        outputs: &[Measurement, GroundTruth],
        restart: Restart::Never(
            "the plant is the robot: its pose, clock and noise state cannot be restored from \
             messages, and a new plant would start a different run",
        ),
        ends: Ends::Loop,
        background: false,
        presence: Presence::Always,
    },
    ServiceSpec {
        service: ServiceId::Scheduler,
        per_robot: false,
        host: Host::Centre,
        inputs: &[
            wakes(Plan),
            // The measured delay bound of the delay compensation (`--compensate-delay
            // measured`), from the centre's bridge, which measures the link: drained before
            // the measurements, so a measurement is decided with the bound published before it.
            only(When::Split, wakes(LinkDelay)),
            only(When::NoMedium, wakes(Measurement)),
            only(When::Medium, wakes(MeasurementRx)),
            wakes(ControlOutput),
        ],
        outputs: &[Wake, Command, Prediction],
        restart: Restart::UnlessChannel(
            "over an emulated channel or the shared medium the scheduler holds the remote \
             centre's end of the link (the downlink's seeded stream, the exchange in flight), \
             which a new process cannot restore",
        ),
        ends: Ends::Nothing,
        background: false,
        presence: Presence::Always,
    },
    ServiceSpec {
        service: ServiceId::Controller,
        per_robot: false,
        host: Host::Centre,
        inputs: &[wakes(Plan), wakes(Wake)],
        outputs: &[ControlOutput],
        restart: Restart::OnFailure,
        ends: Ends::Nothing,
        background: false,
        presence: Presence::Always,
    },
    // The shared medium of a fleet: every robot's measurements and the centre's commands go
    // through it, and it resolves them in global time order (stc_core::fleet::coordinator).
    ServiceSpec {
        service: ServiceId::Medium,
        per_robot: false,
        host: Host::Centre,
        inputs: &[wakes(Measurement), wakes(Command)],
        outputs: &[MeasurementRx, CommandRx, MediumLog],
        restart: Restart::Never(
            "the medium holds the channel's state (queues, backoffs, its seeded streams) and the \
             fleet's global time, which a new process cannot restore",
        ),
        ends: Ends::Nothing,
        background: false,
        presence: Presence::Medium,
    },
    // The monitor wakes at most once per update, on the interval's ground truth (the last
    // message of an update), and drains every topic then (BENCHMARKS.md).
    ServiceSpec {
        service: ServiceId::Monitor,
        per_robot: false,
        host: Host::Centre,
        inputs: &[
            wakes(Plan),
            passive(Measurement),
            passive(ControlOutput),
            passive(Prediction),
            passive(Command),
            // Waking: the log's buffer must never hold the medium back while the plants wait.
            only(When::Medium, wakes(MediumLog)),
            wakes(GroundTruth),
            wakes(Status),
        ],
        // The view is opened only in a run watched live (where the viewer reads it).
        outputs: &[View],
        restart: Restart::Never(
            "the monitor owns the run's record: what was published while it was down would be \
             missing from the trace and the channel accounting",
        ),
        ends: Ends::Run,
        background: true,
        presence: Presence::Always,
    },
    // The live viewer (`stc run --live`) reads only the monitor's view frames, on a topic that
    // drops the oldest frame instead of blocking (ipc-types' `TopicId::qos`): subscribed to the
    // loop's own topics, a slow viewer would hold up their publishers. The run is over once
    // it has shown the last frame.
    ServiceSpec {
        service: ServiceId::Viewer,
        per_robot: false,
        host: Host::Centre,
        inputs: &[wakes(View)],
        outputs: &[],
        restart: Restart::Never(
            "the viewer serves the listening socket the launcher handed it; the run goes on \
             without it",
        ),
        ends: Ends::Run,
        background: true,
        presence: Presence::Live,
    },
    // The link bridge of a run split over two hosts (`stc run --role`), one per host. Only the
    // wireless link crosses: the uplink (the plants' measurements, which the shared medium of
    // a fleet resolves at the centre) and the downlink (commands; in a fleet the medium's
    // received copies), plus the run control and, for the record, the plants' ground truth
    // and status. The runner hands the bridge the run control it receives; the robot's bridge
    // publishes the centre's on its host, where no launcher does.
    ServiceSpec {
        service: ServiceId::Bridge,
        per_robot: false,
        host: Host::Centre,
        inputs: &[
            only(When::NoMedium, wakes(Command)),
            only(When::Medium, wakes(CommandRx)),
        ],
        outputs: &[Measurement, GroundTruth, Status, LinkDelay],
        restart: Restart::Never("the bridge holds the link to the other host"),
        ends: Ends::Nothing,
        background: false,
        presence: Presence::Split,
    },
    ServiceSpec {
        service: ServiceId::Bridge,
        per_robot: false,
        host: Host::Robot,
        inputs: &[wakes(Measurement), wakes(GroundTruth), wakes(Status)],
        outputs: &[Command, CommandRx, RunControl],
        restart: Restart::Never("the bridge holds the link to the other host"),
        ends: Ends::Nothing,
        background: false,
        presence: Presence::Split,
    },
];

/// The robots one robot host serves (`stc run --role robot --robot-ids`): `K`, or the
/// contiguous range `FIRST-LAST` (both included).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RobotIds {
    /// The first robot id.
    pub first: u32,
    /// The last robot id (included).
    pub last: u32,
}

impl RobotIds {
    /// True if `robot` is one of them.
    pub fn contains(&self, robot: u32) -> bool {
        (self.first..=self.last).contains(&robot)
    }

    /// Them as a half-open range, `(first, last + 1)`.
    pub fn range(&self) -> (u32, u32) {
        (self.first, self.last.saturating_add(1))
    }
}

impl std::str::FromStr for RobotIds {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let id = |t: &str| {
            t.trim()
                .parse::<u32>()
                .map_err(|_| format!("{s:?} is not a robot id K or a range FIRST-LAST (e.g. 0, 2-3)"))
        };
        let (first, last) = match s.split_once('-') {
            Some((a, b)) => (id(a)?, id(b)?),
            None => (id(s)?, id(s)?),
        };
        if first > last {
            return Err(format!("{s:?}: the range's first robot id is after its last"));
        }
        Ok(Self { first, last })
    }
}

impl std::fmt::Display for RobotIds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.first == self.last {
            write!(f, "{}", self.first)
        } else {
            write!(f, "{}-{}", self.first, self.last)
        }
    }
}

/// What the graph of one run depends on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunShape {
    /// Robots in the run.
    pub robots: u32,
    /// The run emulates a delayed, lossy channel (`[channel]`).
    pub channel: bool,
    /// The run's link is the shared medium (a fleet, `[medium]`).
    pub medium: bool,
    /// The run is watched live.
    pub live: bool,
    /// The run is split over two hosts and this graph is the one of this host
    /// (`stc run --role`); `None` on one host.
    pub host: Option<Host>,
    /// A robot host that serves only some of the robots (`--robot-ids`, one robot host per
    /// robot of a fleet, say): them; `None`: every robot.
    pub robot_ids: Option<RobotIds>,
}

impl RunShape {
    /// The robots whose robot-side processes run on this host, as a half-open range.
    pub fn robots_here(&self) -> (u32, u32) {
        match (self.host, self.robot_ids) {
            (Some(Host::Robot), Some(ids)) => ids.range(),
            _ => (0, self.robots),
        }
    }
}

/// One process of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Process {
    /// Its declaration.
    pub spec: &'static ServiceSpec,
    /// Which process of its kind (the robot of a per-robot service), else 0.
    pub instance: u32,
    /// The robots whose topics it opens: its own, or every robot of the run.
    pub robots: (u32, u32),
}

impl Process {
    /// The service.
    pub fn service(&self) -> ServiceId {
        self.spec.service
    }

    /// The robots it serves, in order.
    pub fn robots(&self) -> std::ops::Range<u32> {
        self.robots.0..self.robots.1
    }

    /// An observer of the run (present only in runs watched live; see [`Presence::Live`]).
    pub fn observer(&self) -> bool {
        self.spec.presence == Presence::Live
    }

    /// Runs on this host: in a run split over two hosts, a process declared for the other one
    /// is there (its launcher spawns it) and only its status crosses.
    pub fn local(&self, shape: &RunShape) -> bool {
        let (first, end) = shape.robots_here();
        shape.host.is_none_or(|h| h == self.spec.host)
            && !(self.spec.per_robot
                && self.spec.host == Host::Robot
                && !(first..end).contains(&self.instance))
    }

    /// Its name in logs, status and summaries: the service's name, with the robot for a
    /// per-robot service of a fleet (`plant-3`).
    pub fn name(&self, shape: &RunShape) -> String {
        if self.spec.per_robot && shape.robots > 1 {
            format!("{}-{}", self.spec.service.name(), self.instance)
        } else {
            self.spec.service.name().to_string()
        }
    }

    /// `Ok` if it may be restarted in this run, else why not.
    pub fn restartable(&self, shape: &RunShape) -> Result<(), &'static str> {
        match self.spec.restart {
            Restart::OnFailure => Ok(()),
            Restart::Never(why) => Err(why),
            Restart::UnlessChannel(why) if shape.channel || shape.medium => Err(why),
            Restart::UnlessChannel(_) => Ok(()),
        }
    }
}

/// The processes of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Graph {
    /// What the graph was built for.
    pub shape: RunShape,
    /// Its processes, in start-up order.
    pub processes: Vec<Process>,
}

impl Graph {
    /// Instantiates [`SERVICES`] for a run.
    pub fn for_run(shape: RunShape) -> Self {
        let mut processes = Vec::new();
        for spec in SERVICES {
            let present = match spec.presence {
                Presence::Always => true,
                Presence::Medium => shape.medium,
                Presence::Live => shape.live,
                Presence::Split => shape.host == Some(spec.host),
            };
            if !present {
                continue;
            }
            if spec.per_robot {
                processes.extend((0..shape.robots).map(|r| Process {
                    spec,
                    instance: r,
                    robots: (r, r + 1),
                }));
            } else {
                // A robot host's bridge serves the robots of its host.
                let robots = match spec.host {
                    Host::Robot => shape.robots_here(),
                    Host::Centre => (0, shape.robots),
                };
                processes.push(Process {
                    spec,
                    instance: 0,
                    robots,
                });
            }
        }
        Self { shape, processes }
    }

    /// The process of a service and instance, if the run has it.
    pub fn find(&self, service: ServiceId, instance: u32) -> Option<&Process> {
        self.processes
            .iter()
            .find(|p| p.service() == service && p.instance == instance)
    }

    /// The processes that publish `topic` for `robot`.
    pub fn publishers_of(&self, topic: TopicId, robot: u32) -> impl Iterator<Item = &Process> {
        self.processes
            .iter()
            .filter(move |p| p.spec.outputs.contains(&topic) && p.robots().contains(&robot))
    }

    /// The subscriptions of a process in this run.
    pub fn inputs_of<'a>(&'a self, p: &'a Process) -> impl Iterator<Item = &'a Input> + 'a {
        p.spec.inputs.iter().filter(move |i| i.in_run(&self.shape))
    }

    /// The names of every process of the run.
    pub fn names(&self) -> Vec<String> {
        self.processes.iter().map(|p| p.name(&self.shape)).collect()
    }

    /// The processes whose status the record lists: every one but the observers and the link
    /// bridge.
    pub fn recorded(&self) -> impl Iterator<Item = &Process> {
        self.processes
            .iter()
            .filter(|p| !p.observer() && p.spec.presence != Presence::Split)
    }

    /// The processes this host spawns (every one, on one host).
    pub fn local(&self) -> impl Iterator<Item = &Process> {
        self.processes.iter().filter(|p| p.local(&self.shape))
    }

    /// A process of the other host whose status this host hears over the link: on the centre,
    /// the plants (the robot host's bridge relays their status, and nothing else's).
    pub fn heard_remotely(&self, p: &Process) -> bool {
        self.shape.host == Some(Host::Centre) && p.service() == ServiceId::Plant
    }

    /// Some process of the run subscribes to `topic`.
    pub fn reads(&self, topic: TopicId) -> bool {
        self.processes
            .iter()
            .any(|p| self.inputs_of(p).any(|i| i.topic == topic))
    }
}
