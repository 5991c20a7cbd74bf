//! # stc-controller — the control laws
//!
//! Sleeps until the scheduler wakes it with a measurement; then applies the approach/tracking
//! supervisor and the active law for the measured state and the reference, and publishes the
//! control with V, V̇ and the active law. [`ControllerLogic`] is the pure step function;
//! [`service`] wraps it in iceoryx2.

use ipc_types::messages::{ControlOutput, Header, Wake};
use stc_core::{Plan, Pose, RunSpec, Supervisor};

pub mod service;

/// Why a wake-up was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ControllerRejected {
    /// A NaN or infinite pose.
    #[error("wake-up {0} carries a non-finite pose")]
    NotFinite(u64),
    /// Updates must come in order.
    #[error("wake-up for update {got} while expecting {expected}")]
    OutOfOrder {
        /// Expected update.
        expected: u64,
        /// Received update.
        got: u64,
    },
}

/// The controller's state: the supervisor and the plan.
#[derive(Debug, Clone)]
pub struct ControllerLogic {
    supervisor: Supervisor,
    plan: Option<Plan>,
    waiting: Option<Wake>,
    next_update: u64,
}

impl ControllerLogic {
    /// A controller at the start of a run.
    pub fn new(spec: &RunSpec) -> Self {
        Self {
            supervisor: Supervisor::new(spec.controller),
            plan: None,
            waiting: None,
            next_update: 0,
        }
    }

    /// A new plan; returns the output for a wake-up that was waiting for it.
    pub fn on_plan(&mut self, plan: Plan) -> Option<ControlOutput> {
        self.plan = Some(plan);
        self.waiting.take().map(|w| self.compute(&w))
    }

    /// A wake-up: the control for the measured state (or `None` until a plan is known).
    pub fn on_wake(&mut self, wake: &Wake) -> Result<Option<ControlOutput>, ControllerRejected> {
        if !(wake.x.is_finite() && wake.y.is_finite() && wake.theta.is_finite()) {
            return Err(ControllerRejected::NotFinite(wake.update_index));
        }
        if wake.update_index != self.next_update || self.waiting.is_some() {
            return Err(ControllerRejected::OutOfOrder {
                expected: self.next_update,
                got: wake.update_index,
            });
        }
        self.next_update += 1;
        if self.plan.is_none() {
            self.waiting = Some(*wake);
            return Ok(None);
        }
        Ok(Some(self.compute(wake)))
    }

    fn compute(&mut self, wake: &Wake) -> ControlOutput {
        let plan = self.plan.as_ref().expect("computed only with a plan");
        let d = self
            .supervisor
            .decide(wake.sample_time_ns, Pose::new(wake.x, wake.y, wake.theta), plan);
        ControlOutput {
            header: Header::at(wake.sample_time_ns),
            update_index: wake.update_index,
            v: d.u.v,
            w: d.u.w,
            lyapunov: d.lyapunov,
            lyapunov_rate: d.lyapunov_rate,
            phase: d.phase.code(),
            stopped: d.stopped as u8,
            has_switch: d.switch_time.is_some() as u8,
            switch_time_ns: d.switch_time.unwrap_or(0),
            reference_epoch_ns: d.context.reference_epoch,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wake(index: u64, t: i64, x: f64) -> Wake {
        Wake {
            header: Header::at(t),
            update_index: index,
            sample_time_ns: t,
            x,
            y: 0.0,
            theta: 0.0,
        }
    }

    #[test]
    fn computes_the_supervised_law_and_reports_the_switch() {
        let spec = stc_core::preset("paper-experiment").unwrap().compile().unwrap();
        let mut c = ControllerLogic::new(&spec);
        assert_eq!(c.on_wake(&wake(0, 0, -20.0)), Ok(None));
        let out0 = c.on_plan(spec.plan.clone()).unwrap();
        assert_eq!((out0.update_index, out0.phase, out0.has_switch), (0, 0, 0));
        assert!(out0.lyapunov_rate < 0.0);
        let out1 = c.on_wake(&wake(1, 5_000, -0.5)).unwrap().unwrap();
        assert_eq!((out1.phase, out1.has_switch, out1.switch_time_ns), (1, 1, 5_000));
        assert_eq!(out1.reference_epoch_ns, 5_000);
    }

    #[test]
    fn rejects_bad_wake_ups() {
        let spec = stc_core::preset("paper-reach").unwrap().compile().unwrap();
        let mut c = ControllerLogic::new(&spec);
        c.on_plan(spec.plan.clone());
        assert_eq!(
            c.on_wake(&wake(0, 0, f64::INFINITY)),
            Err(ControllerRejected::NotFinite(0))
        );
        assert_eq!(
            c.on_wake(&wake(2, 0, 1.0)),
            Err(ControllerRejected::OutOfOrder { expected: 0, got: 2 })
        );
        assert!(c.on_wake(&wake(0, 0, 1.0)).unwrap().is_some());
    }
}
