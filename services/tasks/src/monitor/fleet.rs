//! The monitor's record of a fleet run: one [`MonitorLogic`] per robot (its run report, from
//! its controller outputs, predictions and ground truth), and the channel accounted from the
//! shared medium's log with the core's [`LinkAccounting`] — the same steps, in the same
//! order, that the in-process simulator accounts for.

use std::collections::BTreeMap;

use ipc_types::contract::{Contract, Refusal};
use ipc_types::convert::step_of;
use ipc_types::messages::{MediumStep, MediumStepKind};
use serde::{Deserialize, Serialize};
use stc_core::fleet::{FleetReport, FleetSpec, LinkAccounting};
use stc_core::Nanos;

use super::{every_process_reported, LinkCounter, MonitorLogic, RestartRecord, RunConduct};

/// The summary of a fleet run: what `stc simulate --robots N --json` prints, plus the run's
/// own accounting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FleetSummary {
    /// The fleet's report, as the in-process simulator produces it.
    #[serde(flatten)]
    pub fleet: FleetReport,
    /// `sim` (the shared medium is emulated in simulated time).
    pub clock: String,
    /// Publishes the monitor did not see: a plant's measurements, the scheduler's commands
    /// or the medium's log entries beyond what it saw, and every sequence number skipped. A
    /// run with any fails.
    pub unaccounted_publishes: u64,
    /// How the run went: rejections, restarts, the link, an early end.
    #[serde(flatten)]
    pub conduct: RunConduct,
}

/// What the processes of a fleet run say they published (their final statuses).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FleetClaims {
    /// Each plant's measurements, by robot.
    pub uplink: Vec<Option<u64>>,
    /// The scheduler's commands, every robot's.
    pub downlink: Option<u64>,
    /// The medium's log entries.
    pub log: Option<u64>,
    /// Messages each process rejected, by process name (the monitor's own: its count).
    pub rejected: BTreeMap<String, Option<u64>>,
}

impl FleetClaims {
    /// True once every claim is in.
    pub fn complete(&self) -> bool {
        self.uplink.iter().all(Option::is_some)
            && self.downlink.is_some()
            && self.log.is_some()
            && every_process_reported(&self.rejected)
    }
}

/// The monitor's record of a fleet run.
#[derive(Debug, Clone)]
pub struct FleetRecord {
    /// Each robot's record.
    pub robots: Vec<MonitorLogic>,
    accounting: LinkAccounting,
    log: LinkCounter,
    ended: bool,
    rejected: u64,
    scenario: String,
    horizon: Nanos,
}

impl FleetRecord {
    /// The record of a fleet.
    pub fn new(fleet: &FleetSpec) -> Self {
        Self {
            robots: fleet
                .robots
                .iter()
                .map(|s| MonitorLogic::for_spec(s).on_medium())
                .collect(),
            accounting: LinkAccounting::new(fleet.len()),
            log: LinkCounter::default(),
            ended: false,
            rejected: 0,
            scenario: fleet.name.clone(),
            horizon: fleet.horizon,
        }
    }

    /// One entry of the medium's log, in the order the medium published it.
    pub fn on_step(&mut self, m: &MediumStep) -> Result<(), Refusal> {
        self.log.observe(m.header.seq, 0, &Default::default());
        let r = self.accept(m);
        if r.is_err() {
            self.rejected += 1;
        }
        r
    }

    fn accept(&mut self, m: &MediumStep) -> Result<(), Refusal> {
        m.check()?;
        if self.ended {
            return Err(Refusal::RunOver {
                message: MediumStep::NAME,
                index: m.update_index,
            });
        }
        if m.robot as usize >= self.robots.len() && m.kind != MediumStepKind::Access as u8 {
            return Err(Refusal::BadField {
                message: MediumStep::NAME,
                field: "robot",
                value: m.robot.into(),
            });
        }
        match step_of(m) {
            Some(step) => {
                self.ended |= matches!(step, stc_core::fleet::Step::End);
                self.accounting.observe(&step);
            }
            None => self.accounting.answered(m.robot, m.t2_ns),
        }
        Ok(())
    }

    /// True once the medium's log has ended and every robot's last interval is in.
    pub fn run_complete(&self) -> bool {
        self.ended && self.robots.iter().all(MonitorLogic::run_complete)
    }

    /// Log entries refused.
    pub fn rejected(&self) -> u64 {
        self.rejected + self.robots.iter().map(MonitorLogic::rejected).sum::<u64>()
    }

    /// Log entries seen.
    pub fn log_entries(&self) -> u64 {
        self.log.publishes
    }

    /// The summary, given what the processes say they published.
    pub fn summary(&self, clock: &str, claims: &FleetClaims, restarts: Vec<RestartRecord>) -> FleetSummary {
        let mut unaccounted = self.log.unaccounted(claims.log);
        let mut downlink = LinkCounter::default();
        for (i, r) in self.robots.iter().enumerate() {
            let (up, down) = r.link_counts();
            unaccounted += up.unaccounted(claims.uplink.get(i).copied().flatten());
            downlink.publishes += down.publishes;
            downlink.out_of_order += down.out_of_order;
            downlink.gaps += down.gaps;
        }
        unaccounted += downlink.unaccounted(claims.downlink);
        let (links, channel) = self.accounting.finish(self.horizon);
        FleetSummary {
            fleet: FleetReport {
                scenario: self.scenario.clone(),
                duration_s: stc_core::time::to_seconds(self.horizon),
                robots: self.robots.len() as u32,
                runs: self.robots.iter().map(MonitorLogic::report).collect(),
                links,
                channel,
            },
            clock: clock.to_string(),
            unaccounted_publishes: unaccounted,
            conduct: RunConduct::of_whole_run(&claims.rejected, self.rejected(), restarts),
        }
    }
}
