//! The handshake, as pure logic: a robot host says [`Hello`] (wire version in the header,
//! scenario hash, clock, its robot ids), the centre answers one [`Welcome`] per robot with a
//! [`Verdict`] and the run's parameters. Both sides compare the scenario hashes and the clocks;
//! a mismatch, a peer of another wire version, an unknown or doubly claimed robot id is an
//! input error (exit code 2 at the command line).
//!
//! The blocking drivers over Zenoh are [`crate::session::ZenohLink::join`] (robot host) and
//! [`crate::session::ZenohLink::serve_handshake`] (centre).

use std::collections::BTreeMap;
use std::hash::{BuildHasher, Hasher};

use sha3::{Digest, Sha3_256};

use crate::wire::{self, ClockKind, Envelope, Frame, Hello, Message, Role, Verdict, Welcome, WireError};

/// SHA3-256 of a scenario's TOML text, byte for byte. Both hosts must hash the same text:
/// the canonical TOML of the scenario (`stc_core::Scenario::to_toml`, which `stc run` writes
/// to the run folder as `scenario.toml`).
pub fn scenario_hash(toml_text: &str) -> [u8; 32] {
    Sha3_256::digest(toml_text.as_bytes()).into()
}

/// A random, non-zero number identifying this process in handshakes.
pub fn new_incarnation() -> u64 {
    // `RandomState` is seeded from the operating system's randomness once per process.
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u32(std::process::id());
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0),
    );
    h.finish().max(1)
}

/// Hex form of a hash, for messages.
pub fn hex(hash: &[u8; 32]) -> String {
    hash.iter().map(|b| format!("{b:02x}")).collect()
}

/// Why a handshake failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HandshakeError {
    /// The two hosts hold different scenarios.
    #[error("scenario mismatch: this host's scenario hashes to {ours}, the peer's to {theirs}")]
    ScenarioMismatch {
        /// Our hash (hex).
        ours: String,
        /// The peer's hash (hex).
        theirs: String,
    },
    /// The peer speaks another wire version.
    #[error(
        "the peer speaks wire version {theirs}, this host speaks version {}",
        wire::WIRE_VERSION
    )]
    WireVersion {
        /// The peer's version (0 when only the peer's verdict says so).
        theirs: u16,
    },
    /// The hosts run different clocks.
    #[error("clock mismatch: this host runs {ours:?}, the peer {theirs:?}")]
    ClockMismatch {
        /// Ours.
        ours: ClockKind,
        /// The peer's.
        theirs: ClockKind,
    },
    /// The centre refused a robot.
    #[error("the centre refused robot {robot}: {}", verdict.describe())]
    Refused {
        /// The robot.
        robot: u32,
        /// Why.
        verdict: Verdict,
    },
    /// A robot host offered a robot the run does not have, or one already claimed.
    #[error("a robot host offered robot {robot}: {}", verdict.describe())]
    BadRobot {
        /// The robot.
        robot: u32,
        /// Unknown or duplicate.
        verdict: Verdict,
    },
    /// No answer in time.
    #[error("handshake timed out after {waited_ms} ms: {missing}")]
    Timeout {
        /// How long it waited.
        waited_ms: u64,
        /// What was missing.
        missing: String,
    },
    /// The link failed under the handshake.
    #[error("link failure during the handshake: {0}")]
    Link(String),
}

impl HandshakeError {
    /// True for a mismatch of the two hosts' inputs (exit code 2), false for a timeout or a
    /// link failure (exit code 1).
    pub fn is_input_error(&self) -> bool {
        !matches!(self, HandshakeError::Timeout { .. } | HandshakeError::Link(_))
    }
}

/// What the centre knows of the run, to judge hellos.
#[derive(Debug, Clone, PartialEq)]
pub struct CentreRun {
    /// Hash of the centre's scenario text.
    pub scenario_hash: [u8; 32],
    /// The centre's clock.
    pub clock: ClockKind,
    /// The run's horizon (ns).
    pub horizon_ns: i64,
    /// The metric grid (ns).
    pub metric_step_ns: i64,
    /// Every robot of the run and its start pose `(x, y, θ)`.
    pub robots: BTreeMap<u32, (f64, f64, f64)>,
    /// The centre's incarnation.
    pub incarnation: u64,
}

/// What one hello led to.
#[derive(Debug, Clone, PartialEq)]
pub enum HelloOutcome {
    /// The robots were welcomed (first time for this host).
    Joined(Vec<u32>),
    /// A retransmission of a hello already answered; the same answers go out again.
    Repeated,
    /// The hello was refused (the error says why); the answers carry the verdict.
    Refused(HandshakeError),
}

/// The centre's side: judges every hello, answers it, and knows when every robot has joined.
#[derive(Debug, Clone)]
pub struct CentreHandshake {
    run: CentreRun,
    /// Robot id → incarnation of the host that claimed it.
    claimed: BTreeMap<u32, u64>,
}

impl CentreHandshake {
    /// A handshake for `run`, no robot joined yet.
    pub fn new(run: CentreRun) -> Self {
        Self {
            run,
            claimed: BTreeMap::new(),
        }
    }

    /// The run.
    pub fn run(&self) -> &CentreRun {
        &self.run
    }

    /// True when every robot of the run has joined.
    pub fn is_complete(&self) -> bool {
        self.run.robots.keys().all(|r| self.claimed.contains_key(r))
    }

    /// Robots still missing.
    pub fn missing(&self) -> Vec<u32> {
        self.run
            .robots
            .keys()
            .copied()
            .filter(|r| !self.claimed.contains_key(r))
            .collect()
    }

    fn welcome(&self, verdict: Verdict, hello_incarnation: u64, robot: u32) -> (Envelope, Welcome) {
        let start = self.run.robots.get(&robot).copied().unwrap_or((0.0, 0.0, 0.0));
        let welcome = Welcome {
            verdict,
            clock: self.run.clock,
            scenario_hash: self.run.scenario_hash,
            hello_incarnation,
            centre_incarnation: self.run.incarnation,
            horizon_ns: self.run.horizon_ns,
            metric_step_ns: self.run.metric_step_ns,
            start_x: start.0,
            start_y: start.1,
            start_theta: start.2,
            robots: self.run.robots.keys().copied().collect(),
        };
        let envelope = Envelope {
            robot,
            ..Default::default()
        };
        (envelope, welcome)
    }

    /// Judges one hello frame (the raw bytes, which may be of another wire version) and
    /// returns the answers to send (envelope without sequence number and stamp, which the
    /// publisher fills in) and what happened. Malformed bytes that are not a hello of any
    /// version get no answer (`None`).
    pub fn on_hello(&mut self, bytes: &[u8]) -> Option<(Vec<(Envelope, Welcome)>, HelloOutcome)> {
        let frame = match wire::decode(bytes) {
            Ok(f) => f,
            Err(WireError::WireVersion { got }) => {
                let answer = self.welcome(Verdict::WireVersionMismatch, 0, wire::NO_ROBOT);
                return Some((
                    vec![answer],
                    HelloOutcome::Refused(HandshakeError::WireVersion { theirs: got }),
                ));
            }
            Err(_) => return None,
        };
        let Frame {
            message: Message::Hello(hello),
            ..
        } = frame
        else {
            return None;
        };
        Some(self.judge(&hello))
    }

    fn judge(&mut self, hello: &Hello) -> (Vec<(Envelope, Welcome)>, HelloOutcome) {
        let refuse = |this: &Self, verdict: Verdict, error: HandshakeError| {
            let answers = hello
                .robots
                .iter()
                .map(|&r| this.welcome(verdict, hello.incarnation, r))
                .collect();
            (answers, HelloOutcome::Refused(error))
        };
        if hello.role != Role::Robot {
            let robot = hello.robots.first().copied().unwrap_or(wire::NO_ROBOT);
            return refuse(
                self,
                Verdict::WrongRole,
                HandshakeError::BadRobot {
                    robot,
                    verdict: Verdict::WrongRole,
                },
            );
        }
        if hello.scenario_hash != self.run.scenario_hash {
            return refuse(
                self,
                Verdict::ScenarioMismatch,
                HandshakeError::ScenarioMismatch {
                    ours: hex(&self.run.scenario_hash),
                    theirs: hex(&hello.scenario_hash),
                },
            );
        }
        if hello.clock != self.run.clock {
            return refuse(
                self,
                Verdict::ClockMismatch,
                HandshakeError::ClockMismatch {
                    ours: self.run.clock,
                    theirs: hello.clock,
                },
            );
        }
        for &r in &hello.robots {
            let verdict = if !self.run.robots.contains_key(&r) {
                Verdict::UnknownRobot
            } else if self.claimed.get(&r).is_some_and(|&inc| inc != hello.incarnation) {
                Verdict::DuplicateRobot
            } else {
                continue;
            };
            return refuse(self, verdict, HandshakeError::BadRobot { robot: r, verdict });
        }
        let new: Vec<u32> = hello
            .robots
            .iter()
            .copied()
            .filter(|r| !self.claimed.contains_key(r))
            .collect();
        for &r in &new {
            self.claimed.insert(r, hello.incarnation);
        }
        let answers = hello
            .robots
            .iter()
            .map(|&r| self.welcome(Verdict::Accepted, hello.incarnation, r))
            .collect();
        let outcome = if new.is_empty() {
            HelloOutcome::Repeated
        } else {
            HelloOutcome::Joined(new)
        };
        (answers, outcome)
    }
}

/// The run parameters a robot gets from its [`Welcome`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joined {
    /// The robot.
    pub robot: u32,
    /// The run's horizon (ns).
    pub horizon_ns: i64,
    /// The metric grid (ns).
    pub metric_step_ns: i64,
    /// Start pose `(x, y, θ)`.
    pub start: (f64, f64, f64),
    /// The centre's incarnation.
    pub centre_incarnation: u64,
}

/// The robot host's side: the hello to send, and the judgement of every welcome.
#[derive(Debug, Clone)]
pub struct RobotHandshake {
    hello: Hello,
    joined: BTreeMap<u32, Joined>,
}

impl RobotHandshake {
    /// A handshake for the host's robots.
    pub fn new(scenario_hash: [u8; 32], clock: ClockKind, robots: Vec<u32>, incarnation: u64) -> Self {
        Self {
            hello: Hello {
                role: Role::Robot,
                clock,
                scenario_hash,
                incarnation,
                robots,
            },
            joined: BTreeMap::new(),
        }
    }

    /// The hello to send (repeatedly, until every robot is welcomed).
    pub fn hello(&self) -> &Hello {
        &self.hello
    }

    /// True when every robot of this host was welcomed.
    pub fn is_complete(&self) -> bool {
        self.hello.robots.iter().all(|r| self.joined.contains_key(r))
    }

    /// The robots welcomed so far.
    pub fn joined(&self) -> Vec<Joined> {
        self.joined.values().copied().collect()
    }

    /// Judges one frame from the welcome key: `Ok(Some)` when it welcomes one of this host's
    /// robots, `Ok(None)` when it is for another host or malformed (ignored), an error when the
    /// centre refused, speaks another version, or holds another scenario or clock.
    pub fn on_welcome(&mut self, bytes: &[u8]) -> Result<Option<Joined>, HandshakeError> {
        let frame = match wire::decode(bytes) {
            Ok(f) => f,
            Err(WireError::WireVersion { got }) => return Err(HandshakeError::WireVersion { theirs: got }),
            Err(_) => return Ok(None),
        };
        let Frame {
            envelope,
            message: Message::Welcome(w),
        } = frame
        else {
            return Ok(None);
        };
        if w.verdict == Verdict::WireVersionMismatch && w.hello_incarnation == 0 {
            // The centre could not read a hello; ours is of this version, so it is not ours
            // unless the centre speaks another one, which decoding would have told.
            return Ok(None);
        }
        if w.hello_incarnation != self.hello.incarnation {
            return Ok(None);
        }
        let robot = envelope.robot;
        if !self.hello.robots.contains(&robot) {
            return Ok(None);
        }
        if w.verdict != Verdict::Accepted {
            return Err(match w.verdict {
                Verdict::ScenarioMismatch => HandshakeError::ScenarioMismatch {
                    ours: hex(&self.hello.scenario_hash),
                    theirs: hex(&w.scenario_hash),
                },
                Verdict::ClockMismatch => HandshakeError::ClockMismatch {
                    ours: self.hello.clock,
                    theirs: w.clock,
                },
                verdict => HandshakeError::Refused { robot, verdict },
            });
        }
        // The centre accepted; check its side ourselves as well.
        if w.scenario_hash != self.hello.scenario_hash {
            return Err(HandshakeError::ScenarioMismatch {
                ours: hex(&self.hello.scenario_hash),
                theirs: hex(&w.scenario_hash),
            });
        }
        if w.clock != self.hello.clock {
            return Err(HandshakeError::ClockMismatch {
                ours: self.hello.clock,
                theirs: w.clock,
            });
        }
        let joined = Joined {
            robot,
            horizon_ns: w.horizon_ns,
            metric_step_ns: w.metric_step_ns,
            start: (w.start_x, w.start_y, w.start_theta),
            centre_incarnation: w.centre_incarnation,
        };
        self.joined.insert(robot, joined);
        Ok(Some(joined))
    }
}
