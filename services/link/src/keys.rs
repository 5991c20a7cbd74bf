//! Key expressions of the link. Every key expression has exactly one sender (one stream, one
//! sequence of `stream_seq`), except `hello`, which every robot host may send on.
//!
//! | key expression | sender → receiver | kinds |
//! |---|---|---|
//! | `stc/<run>/hello` | robot hosts → centre | Hello |
//! | `stc/<run>/welcome` | centre → robot hosts | Welcome |
//! | `stc/<run>/control` | centre → robot hosts | RunControl |
//! | `stc/<run>/robot<i>/uplink` | robot i → centre | Measurement |
//! | `stc/<run>/robot<i>/downlink` | centre → robot i | Command |
//! | `stc/<run>/robot<i>/ground_truth` | robot i → centre (sim) | GroundTruth |
//! | `stc/<run>/robot<i>/status` | robot i's host → centre | Status |
//! | `stc/<run>/robot<i>/receipt` | robot i → centre | Receipt |
//! | `stc/<run>/robot<i>/clock/from_centre` | centre → robot i | ClockPing, ClockPong |
//! | `stc/<run>/robot<i>/clock/from_robot` | robot i → centre | ClockPing, ClockPong |
//! | `stc/<run>/alive/centre` | liveliness token of the centre | — |
//! | `stc/<run>/alive/robot<i>` | liveliness token of robot i's host | — |

use ipc_types::{Namespace, NamespaceError};

/// The key expressions of one run.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// The keys of run `run_id` (validated as an iceoryx2 name space's run id: ASCII letters,
    /// digits, `-`, `_`, `.`, which are all plain characters in a Zenoh key expression).
    pub fn new(run_id: &str) -> Result<Self, NamespaceError> {
        Namespace::new(run_id, 0)?;
        Ok(Self {
            prefix: format!("stc/{run_id}"),
        })
    }

    /// `stc/<run>`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// `stc/<run>/hello`.
    pub fn hello(&self) -> String {
        format!("{}/hello", self.prefix)
    }

    /// `stc/<run>/welcome`.
    pub fn welcome(&self) -> String {
        format!("{}/welcome", self.prefix)
    }

    /// `stc/<run>/control`.
    pub fn control(&self) -> String {
        format!("{}/control", self.prefix)
    }

    fn robot(&self, robot: u32, tail: &str) -> String {
        format!("{}/robot{robot}/{tail}", self.prefix)
    }

    /// `stc/<run>/robot<i>/uplink`.
    pub fn uplink(&self, robot: u32) -> String {
        self.robot(robot, "uplink")
    }

    /// `stc/<run>/robot<i>/downlink`.
    pub fn downlink(&self, robot: u32) -> String {
        self.robot(robot, "downlink")
    }

    /// `stc/<run>/robot<i>/ground_truth`.
    pub fn ground_truth(&self, robot: u32) -> String {
        self.robot(robot, "ground_truth")
    }

    /// `stc/<run>/robot<i>/status`.
    pub fn status(&self, robot: u32) -> String {
        self.robot(robot, "status")
    }

    /// `stc/<run>/robot<i>/receipt`.
    pub fn receipt(&self, robot: u32) -> String {
        self.robot(robot, "receipt")
    }

    /// `stc/<run>/robot<i>/clock/from_centre`.
    pub fn clock_from_centre(&self, robot: u32) -> String {
        self.robot(robot, "clock/from_centre")
    }

    /// `stc/<run>/robot<i>/clock/from_robot`.
    pub fn clock_from_robot(&self, robot: u32) -> String {
        self.robot(robot, "clock/from_robot")
    }

    /// `stc/<run>/alive/centre`.
    pub fn alive_centre(&self) -> String {
        format!("{}/alive/centre", self.prefix)
    }

    /// `stc/<run>/alive/robot<i>`.
    pub fn alive_robot(&self, robot: u32) -> String {
        format!("{}/alive/robot{robot}", self.prefix)
    }
}
