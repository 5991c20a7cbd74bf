//! # stc-controller — the control laws
//!
//! Sleeps until the scheduler wakes it with a measurement; then applies the approach/tracking
//! supervisor and the active law for the measured state and the reference, and publishes the
//! control with V, V̇ and the active law. [`ControllerLogic`] is the pure step function;
//! [`service`] wraps it in iceoryx2.

use ipc_types::messages::{ControlOutput, Header, Wake};
use stc_core::supervisor::Phase;
use stc_core::{Nanos, Plan, Pose, RunSpec, Supervisor};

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
    /// A sample instant before the previous update's (or before 0), or after the horizon.
    #[error("wake-up {index} sampled at {got} ns: must be after {after:?} ns and at most {horizon} ns")]
    BadSampleTime {
        /// The update.
        index: u64,
        /// Its sample instant.
        got: Nanos,
        /// The previous update's sample instant, if any.
        after: Option<Nanos>,
        /// The end of the run.
        horizon: Nanos,
    },
    /// The laws give a non-finite control or Lyapunov value for this pose (a finite pose so
    /// far away that `V` overflows); nothing is published.
    #[error("wake-up {0}: the control law gives a non-finite output")]
    NonFiniteOutput(u64),
    /// A restarted controller's first wake-up must say the supervisor state to resume from.
    #[error("wake-up {0} carries no supervisor state for a restarted controller to resume from")]
    UnknownContext(u64),
}

/// The controller's state: the supervisor and the plan.
///
/// A refused wake-up (an `Err`) changes nothing but the [`rejected`](Self::rejected) count:
/// the next valid wake-up is answered exactly as if the refused one had never come.
#[derive(Debug, Clone)]
pub struct ControllerLogic {
    config: stc_core::supervisor::ControllerConfig,
    supervisor: Supervisor,
    plan: Option<Plan>,
    waiting: Option<Wake>,
    next_update: u64,
    /// Sample instant of the last accepted wake-up.
    last_sample: Option<Nanos>,
    /// `last_sample` before the wake-up now waiting for the plan (restored if it is dropped).
    previous_sample: Option<Nanos>,
    horizon: Nanos,
    rejected: u64,
    /// A restarted controller that has not resumed yet (see [`rejoining`](Self::rejoining)).
    resuming: bool,
    /// The last wake-up answered and its answer, re-sent if the same wake-up comes again.
    last: Option<(Wake, ControlOutput)>,
    replayed: u64,
}

impl ControllerLogic {
    /// A controller at the start of a run.
    pub fn new(spec: &RunSpec) -> Self {
        Self {
            config: spec.controller,
            supervisor: Supervisor::new(spec.controller),
            plan: None,
            waiting: None,
            next_update: 0,
            last_sample: None,
            previous_sample: None,
            horizon: spec.trigger.horizon,
            rejected: 0,
            resuming: false,
            last: None,
            replayed: 0,
        }
    }

    /// A controller restarted mid-run: its first wake-up, whatever its update index, sets
    /// the update expected and the supervisor state (from the wake-up's `prev_*` fields, the
    /// state the scheduler last accepted); from then on it runs as if it had never stopped.
    pub fn rejoining(spec: &RunSpec) -> Self {
        Self {
            resuming: true,
            ..Self::new(spec)
        }
    }

    /// Wake-ups answered again with the output already sent for them (a restarted scheduler
    /// asking again for the update in flight).
    pub fn replayed(&self) -> u64 {
        self.replayed
    }

    /// Wake-ups refused so far (each an `Err` of [`on_wake`](Self::on_wake), or a waiting
    /// wake-up whose output [`on_plan`](Self::on_plan) found non-finite).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// A new plan; returns the output for a wake-up that was waiting for it.
    ///
    /// If the waiting wake-up's output is non-finite it is dropped and counted as rejected,
    /// as if it had never come (its update index is expected again).
    pub fn on_plan(&mut self, plan: Plan) -> Option<ControlOutput> {
        self.plan = Some(plan);
        let w = self.waiting.take()?;
        match self.compute(&w) {
            Ok(o) => Some(o),
            Err(_) => {
                self.rejected += 1;
                self.next_update = w.update_index;
                self.last_sample = self.previous_sample;
                None
            }
        }
    }

    /// A wake-up: the control for the measured state (or `None` until a plan is known).
    ///
    /// Refused: a non-finite pose, an update index other than the next one (or a second
    /// wake-up while one waits for the plan), a sample instant not after the previous one's
    /// (or before 0, or after the horizon), and a pose for which the laws give a non-finite
    /// output.
    pub fn on_wake(&mut self, wake: &Wake) -> Result<Option<ControlOutput>, ControllerRejected> {
        let r = self.accept(wake);
        if r.is_err() {
            self.rejected += 1;
        }
        r
    }

    fn accept(&mut self, wake: &Wake) -> Result<Option<ControlOutput>, ControllerRejected> {
        if !wake.is_finite() {
            return Err(ControllerRejected::NotFinite(wake.update_index));
        }
        // The same request again (a restarted scheduler re-asking for the update in flight):
        // the same answer, bit for bit, and nothing else changes.
        if let Some((w, out)) = &self.last {
            let same = (w.update_index, w.sample_time_ns, w.x, w.y, w.theta)
                == (wake.update_index, wake.sample_time_ns, wake.x, wake.y, wake.theta);
            if same && self.waiting.is_none() && wake.update_index + 1 == self.next_update {
                self.replayed += 1;
                return Ok(Some(*out));
            }
        }
        if self.resuming {
            let phase = Phase::from_code(wake.prev_phase)
                .filter(|_| wake.prev_has_switch <= 1)
                .ok_or(ControllerRejected::UnknownContext(wake.update_index))?;
            let switch = (wake.prev_has_switch == 1).then_some(wake.prev_switch_time_ns);
            self.supervisor = Supervisor::resume(self.supervisor_config(), phase, switch);
            self.next_update = wake.update_index;
            self.last_sample = None;
            self.resuming = false;
        }
        if wake.update_index != self.next_update || self.waiting.is_some() {
            return Err(ControllerRejected::OutOfOrder {
                expected: self.next_update,
                got: wake.update_index,
            });
        }
        let t = wake.sample_time_ns;
        let in_order = match self.last_sample {
            Some(last) => t > last,
            None => t >= 0,
        };
        if !in_order || t > self.horizon {
            return Err(ControllerRejected::BadSampleTime {
                index: wake.update_index,
                got: t,
                after: self.last_sample,
                horizon: self.horizon,
            });
        }
        if self.plan.is_none() {
            self.waiting = Some(*wake);
            self.next_update += 1;
            self.previous_sample = self.last_sample;
            self.last_sample = Some(t);
            return Ok(None);
        }
        let out = self.compute(wake)?;
        self.next_update += 1;
        self.last_sample = Some(t);
        Ok(Some(out))
    }

    /// The output for a wake-up; the supervisor is updated only if the output is finite.
    fn compute(&mut self, wake: &Wake) -> Result<ControlOutput, ControllerRejected> {
        let plan = self.plan.as_ref().expect("computed only with a plan");
        let mut supervisor = self.supervisor.clone();
        let d = supervisor.decide(wake.sample_time_ns, Pose::new(wake.x, wake.y, wake.theta), plan);
        let out = ControlOutput {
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
        };
        if !out.is_finite() {
            return Err(ControllerRejected::NonFiniteOutput(wake.update_index));
        }
        self.supervisor = supervisor;
        self.last = Some((*wake, out));
        Ok(out)
    }

    fn supervisor_config(&self) -> stc_core::supervisor::ControllerConfig {
        self.config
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
            ..Default::default()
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

    #[test]
    fn every_rejection_is_counted_and_changes_nothing() {
        let spec = stc_core::preset("paper-experiment").unwrap().compile().unwrap();
        let mut c = ControllerLogic::new(&spec);
        let mut fresh = ControllerLogic::new(&spec);
        c.on_plan(spec.plan.clone());
        fresh.on_plan(spec.plan.clone());
        assert_eq!(c.rejected(), 0);
        assert!(matches!(
            c.on_wake(&wake(0, -1, -20.0)),
            Err(ControllerRejected::BadSampleTime { .. })
        ));
        assert!(matches!(
            c.on_wake(&wake(0, spec.trigger.horizon + 1, -20.0)),
            Err(ControllerRejected::BadSampleTime { .. })
        ));
        // A finite pose so far away that V overflows: nothing is published.
        assert_eq!(
            c.on_wake(&wake(0, 0, -1e200)),
            Err(ControllerRejected::NonFiniteOutput(0))
        );
        assert_eq!(c.on_wake(&wake(0, 0, -20.0)), fresh.on_wake(&wake(0, 0, -20.0)));
        // Time going backwards, or standing still.
        assert!(matches!(
            c.on_wake(&wake(1, 0, -0.5)),
            Err(ControllerRejected::BadSampleTime { after: Some(0), .. })
        ));
        assert_eq!(
            c.on_wake(&wake(1, 1_000, f64::NAN)),
            Err(ControllerRejected::NotFinite(1))
        );
        assert_eq!(c.rejected(), 5);
        // Near the path's start: the supervisor switches, as it would without the refusals.
        let out = c.on_wake(&wake(1, 5_000, -0.5));
        assert_eq!(out, fresh.on_wake(&wake(1, 5_000, -0.5)));
        assert_eq!(out.unwrap().unwrap().has_switch, 1);
        assert_eq!(c.rejected(), 5);
    }

    #[test]
    fn a_waiting_wake_up_with_a_non_finite_output_is_dropped_and_expected_again() {
        let spec = stc_core::preset("paper-reach").unwrap().compile().unwrap();
        let mut c = ControllerLogic::new(&spec);
        assert_eq!(c.on_wake(&wake(0, 0, -1e200)), Ok(None));
        assert_eq!(c.on_plan(spec.plan.clone()), None);
        assert_eq!(c.rejected(), 1);
        let mut fresh = ControllerLogic::new(&spec);
        fresh.on_plan(spec.plan.clone());
        assert_eq!(c.on_wake(&wake(0, 0, -10.0)), fresh.on_wake(&wake(0, 0, -10.0)));
    }
}
