//! # stc-trajectory — the trajectory generator
//!
//! Publishes the reference plan (the segment list) at the start of a run, and a new version
//! whenever it changes. [`TrajectoryLogic`] is the pure part; [`service`] wraps it in iceoryx2.

use ipc_types::convert::plan_to_wire;
use ipc_types::messages::{PlanHeader, PlanSegmentWire};
use stc_core::Plan;

pub mod service;

/// The generator's state: the current plan and its version.
#[derive(Debug, Clone)]
pub struct TrajectoryLogic {
    plan: Plan,
    version: u64,
}

impl TrajectoryLogic {
    /// A generator for a plan; its first version is 1.
    pub fn new(plan: Plan) -> Self {
        Self { plan, version: 1 }
    }

    /// The current version as a wire message.
    pub fn message(&self, t_ns: i64) -> (PlanHeader, Vec<PlanSegmentWire>) {
        plan_to_wire(&self.plan, self.version, t_ns)
    }

    /// Replaces the plan; returns the new version's message, or `None` if nothing changed.
    pub fn revise(&mut self, plan: Plan, t_ns: i64) -> Option<(PlanHeader, Vec<PlanSegmentWire>)> {
        if plan == self.plan {
            return None;
        }
        self.plan = plan;
        self.version += 1;
        Some(self.message(t_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::convert::plan_from_wire;

    #[test]
    fn the_wire_plan_rebuilds_the_same_plan_bit_for_bit() {
        let spec = stc_core::preset("paper-experiment").unwrap().compile().unwrap();
        let g = TrajectoryLogic::new(spec.plan.clone());
        let (h, segs) = g.message(0);
        assert_eq!(h.version, 1);
        assert_eq!(plan_from_wire(&h, &segs).unwrap(), spec.plan);
    }

    #[test]
    fn a_revision_bumps_the_version_only_when_the_plan_changes() {
        let spec = stc_core::preset("paper-track").unwrap().compile().unwrap();
        let mut g = TrajectoryLogic::new(spec.plan.clone());
        assert!(g.revise(spec.plan.clone(), 5).is_none());
        let other = Plan::fixed(stc_core::Pose::new(1.0, 2.0, 0.0));
        let (h, _) = g.revise(other, 5).unwrap();
        assert_eq!(h.version, 2);
    }

    #[test]
    fn invalid_wire_plans_are_refused() {
        let spec = stc_core::preset("paper-track").unwrap().compile().unwrap();
        let (mut h, mut segs) = TrajectoryLogic::new(spec.plan).message(0);
        segs[0].v = f64::NAN;
        assert!(plan_from_wire(&h, &segs).is_err());
        segs[0].v = 0.2;
        segs[0].duration_ns = 0;
        assert!(plan_from_wire(&h, &segs).is_err());
        segs[0].duration_ns = 1;
        h.segment_count = 5;
        assert!(plan_from_wire(&h, &segs).is_err());
    }
}
