//! The trajectory generator: publishes each robot's reference plan (the segment list) at the
//! start of a run, and a new version whenever it changes. [`TrajectoryLogic`] is the pure
//! part, [`TrajectoryTask`] the service.

use ipc_types::contract::{plan_from_wire, PlanWireError};
use ipc_types::convert::plan_to_wire;
use ipc_types::messages::{PlanHeader, PlanSegmentWire, ServiceId};
use ipc_types::TopicId;
use stc_core::{Nanos, Plan};
use stc_runtime::{Context, Input, Outbox, Task, TaskError};

/// Why a revised plan was refused (and not published).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TrajectoryRejected {
    /// The plan would not pass the receivers' validation ([`plan_from_wire`]).
    #[error("revised plan is not valid on the wire: {0}")]
    Invalid(PlanWireError),
    /// More segments than a plan message can announce (`u32`).
    #[error("revised plan has {0} segments, more than a plan message can carry")]
    TooManySegments(usize),
}

/// The generator's state: the current plan and its version.
#[derive(Debug, Clone)]
pub struct TrajectoryLogic {
    plan: Plan,
    version: u64,
    rejected: u64,
}

impl TrajectoryLogic {
    /// A generator for a plan; its first version is 1.
    pub fn new(plan: Plan) -> Self {
        Self {
            plan,
            version: 1,
            rejected: 0,
        }
    }

    /// Revised plans refused so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// The current version.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// The current version as a wire message.
    pub fn message(&self, t_ns: i64) -> (PlanHeader, Vec<PlanSegmentWire>) {
        plan_to_wire(&self.plan, self.version, t_ns)
    }

    /// Replaces the plan; returns the new version's message, or `None` if nothing changed.
    ///
    /// A plan the receivers would refuse (non-finite values, non-positive durations, a path
    /// that overflows, too many segments) is refused here: counted in
    /// [`rejected`](Self::rejected), the current plan and version stay.
    pub fn revise(
        &mut self,
        plan: Plan,
        t_ns: i64,
    ) -> Result<Option<(PlanHeader, Vec<PlanSegmentWire>)>, TrajectoryRejected> {
        if plan == self.plan {
            return Ok(None);
        }
        if let Err(e) = Self::check(&plan) {
            self.rejected += 1;
            return Err(e);
        }
        self.plan = plan;
        self.version += 1;
        Ok(Some(self.message(t_ns)))
    }

    /// Checks that `plan` survives the wire: its message decodes to the same plan.
    fn check(plan: &Plan) -> Result<(), TrajectoryRejected> {
        let n = plan.segments().len();
        if u32::try_from(n).is_err() {
            return Err(TrajectoryRejected::TooManySegments(n));
        }
        let (h, segs) = plan_to_wire(plan, 0, 0);
        plan_from_wire(&h, &segs).map_err(TrajectoryRejected::Invalid)?;
        Ok(())
    }
}

/// The generator as a service: each robot's plan is published at the start; a restarted peer
/// gets it from the topic's history, and a restarted generator publishes it again under the
/// same version (its peers take that as a repeat).
pub struct TrajectoryTask {
    plans: Vec<(u32, TrajectoryLogic)>,
    started: bool,
    rejoin: bool,
}

impl TrajectoryTask {
    /// The generator of a run's plans.
    pub fn new(ctx: &Context) -> Self {
        Self {
            plans: ctx
                .robots()
                .map(|r| (r, TrajectoryLogic::new(ctx.spec(r).plan.clone())))
                .collect(),
            started: false,
            rejoin: ctx.rejoin(),
        }
    }

    fn publish(&mut self, out: &mut Outbox<'_>) -> anyhow::Result<()> {
        self.started = true;
        for (robot, logic) in &self.plans {
            let (header, segments) = logic.message(0);
            out.publish_slice(*robot, header, &segments)?;
        }
        Ok(())
    }
}

impl Task for TrajectoryTask {
    fn process(&mut self, _now: Nanos, input: Input<'_>, out: &mut Outbox<'_>) -> Result<(), TaskError> {
        match input {
            Input::Start if !self.started => self.publish(out)?,
            Input::Rejoined(r) if r.service == ServiceId::Trajectory && self.rejoin && !self.started => {
                self.publish(out)?
            }
            Input::Rejoined(_) if self.started => {
                for (robot, _) in &self.plans {
                    out.redeliver(TopicId::Plan, *robot)?;
                }
            }
            _ => {}
        }
        Ok(())
    }
}
