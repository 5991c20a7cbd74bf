//! # stc-scheduler — the self-triggered scheduler
//!
//! On each measurement (uplink) the scheduler wakes the controller, takes its control,
//! predicts the next update instant with the core's rule, and sends the command
//! `{v, w, t_k, t_{k+1}}` to the robot (downlink). [`SchedulerLogic`] is the pure step
//! function; [`service`] wraps it in iceoryx2.

use ipc_types::messages::{Command, ControlOutput, Header, Measurement, PredictionMsg, Wake};
use stc_core::{predict_next, Plan, RunSpec};

pub mod service;

/// Why a message was refused by the scheduler.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SchedulerRejected {
    /// A NaN or infinite value.
    #[error("{0} carries a non-finite value")]
    NotFinite(&'static str),
    /// A control output for an update that is not the one being served.
    #[error("control output for update {got}, but the update being served is {expected:?}")]
    UnexpectedControl {
        /// The update waiting for its control, if any.
        expected: Option<u64>,
        /// The update of the output received.
        got: u64,
    },
    /// A measurement while another update is still being served, or out of order.
    #[error("measurement {got} while expecting {expected}")]
    UnexpectedMeasurement {
        /// The measurement index expected.
        expected: u64,
        /// The measurement index received.
        got: u64,
    },
    /// An invalid phase code.
    #[error("control output with invalid phase code {0}")]
    BadPhase(u8),
}

/// The scheduler's state: the plan, and the update in progress.
#[derive(Debug, Clone)]
pub struct SchedulerLogic {
    spec: RunSpec,
    plan: Option<(u64, Plan)>,
    /// A measurement that arrived before the plan, served once the plan is known.
    waiting: Option<Measurement>,
    /// The measurement whose control is awaited.
    serving: Option<Measurement>,
    next_measurement: u64,
}

impl SchedulerLogic {
    /// A scheduler for a scenario.
    pub fn new(spec: RunSpec) -> Self {
        Self {
            spec,
            plan: None,
            waiting: None,
            serving: None,
            next_measurement: 0,
        }
    }

    /// A new plan version; returns the wake-up of a measurement that was waiting for it.
    pub fn on_plan(&mut self, version: u64, plan: Plan) -> Option<Wake> {
        self.plan = Some((version, plan));
        self.waiting.take().map(|m| self.serve(m))
    }

    /// The plan version in use, if any.
    pub fn plan_version(&self) -> Option<u64> {
        self.plan.as_ref().map(|p| p.0)
    }

    /// A measurement: returns the wake-up for the controller (or `None` until a plan is known).
    pub fn on_measurement(&mut self, m: &Measurement) -> Result<Option<Wake>, SchedulerRejected> {
        if !(m.x.is_finite() && m.y.is_finite() && m.theta.is_finite()) {
            return Err(SchedulerRejected::NotFinite("measurement"));
        }
        if m.update_index != self.next_measurement || self.serving.is_some() || self.waiting.is_some() {
            return Err(SchedulerRejected::UnexpectedMeasurement {
                expected: self.next_measurement,
                got: m.update_index,
            });
        }
        self.next_measurement += 1;
        if self.plan.is_none() {
            self.waiting = Some(*m);
            return Ok(None);
        }
        Ok(Some(self.serve(*m)))
    }

    fn serve(&mut self, m: Measurement) -> Wake {
        self.serving = Some(m);
        Wake {
            header: Header::at(m.sample_time_ns),
            update_index: m.update_index,
            sample_time_ns: m.sample_time_ns,
            x: m.x,
            y: m.y,
            theta: m.theta,
        }
    }

    /// The controller's output: predict the next instant and build prediction and command.
    pub fn on_control(&mut self, out: &ControlOutput) -> Result<(PredictionMsg, Command), SchedulerRejected> {
        if !(out.v.is_finite() && out.w.is_finite()) {
            return Err(SchedulerRejected::NotFinite("control output"));
        }
        let m = match self.serving {
            Some(m) if m.update_index == out.update_index => m,
            other => {
                return Err(SchedulerRejected::UnexpectedControl {
                    expected: other.map(|m| m.update_index),
                    got: out.update_index,
                })
            }
        };
        let ctx = out.context().ok_or(SchedulerRejected::BadPhase(out.phase))?;
        let (version, plan) = self
            .plan
            .as_ref()
            .expect("a measurement is served only with a plan");
        let t_k = m.sample_time_ns;
        let p = predict_next(
            &self.spec.trigger,
            &self.spec.controller,
            plan,
            ctx,
            t_k,
            m.pose(),
            out.velocity(),
        );
        self.serving = None;
        let prediction = PredictionMsg {
            header: Header::at(t_k),
            update_index: out.update_index,
            t_k_ns: t_k,
            t_next_ns: p.next,
            reason: p.reason.code(),
            plan_version: *version,
        };
        let command = Command {
            header: Header::at(t_k),
            update_index: out.update_index,
            v: out.v,
            w: out.w,
            t_k_ns: t_k,
            t_next_ns: p.next,
            apply_from_ns: t_k,
        };
        Ok((prediction, command))
    }

    /// True when the last command sent ends the run (its `t_next` is the horizon).
    pub fn is_last(&self, cmd: &Command) -> bool {
        cmd.t_next_ns >= self.spec.trigger.horizon
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use stc_core::{Supervisor, TriggerReason};

    fn spec() -> RunSpec {
        stc_core::preset("paper-reach").unwrap().compile().unwrap()
    }

    fn measurement(index: u64, t: i64) -> Measurement {
        Measurement {
            header: Header::at(t),
            sample_time_ns: t,
            x: -10.0,
            y: 0.0,
            theta: std::f64::consts::PI,
            update_index: index,
        }
    }

    fn output_for(spec: &RunSpec, wake: &Wake) -> ControlOutput {
        let mut sup = Supervisor::new(spec.controller);
        let d = sup.decide(
            wake.sample_time_ns,
            stc_core::Pose::new(wake.x, wake.y, wake.theta),
            &spec.plan,
        );
        ControlOutput {
            header: Header::at(wake.sample_time_ns),
            update_index: wake.update_index,
            v: d.u.v,
            w: d.u.w,
            lyapunov: d.lyapunov,
            lyapunov_rate: d.lyapunov_rate,
            phase: d.phase.code(),
            stopped: d.stopped as u8,
            has_switch: 0,
            switch_time_ns: 0,
            reference_epoch_ns: d.context.reference_epoch,
        }
    }

    #[test]
    fn a_measurement_before_the_plan_waits_for_it() {
        let s = spec();
        let mut sch = SchedulerLogic::new(s.clone());
        assert_eq!(sch.on_measurement(&measurement(0, 0)), Ok(None));
        let wake = sch
            .on_plan(1, s.plan.clone())
            .expect("served once the plan arrives");
        assert_eq!(wake.update_index, 0);
        let (pred, cmd) = sch.on_control(&output_for(&s, &wake)).unwrap();
        assert_eq!(pred.plan_version, 1);
        assert_eq!((cmd.t_k_ns, cmd.t_next_ns), (0, pred.t_next_ns));
        assert_eq!(TriggerReason::from_code(pred.reason), Some(TriggerReason::Rule));
        assert!(cmd.t_next_ns > 0 && !sch.is_last(&cmd));
    }

    #[test]
    fn out_of_order_and_invalid_messages_are_rejected() {
        let s = spec();
        let mut sch = SchedulerLogic::new(s.clone());
        sch.on_plan(1, s.plan.clone());
        assert!(matches!(
            sch.on_measurement(&measurement(4, 0)),
            Err(SchedulerRejected::UnexpectedMeasurement { .. })
        ));
        let mut nan = measurement(0, 0);
        nan.x = f64::NAN;
        assert_eq!(
            sch.on_measurement(&nan),
            Err(SchedulerRejected::NotFinite("measurement"))
        );
        let wake = sch.on_measurement(&measurement(0, 0)).unwrap().unwrap();
        let mut out = output_for(&s, &wake);
        out.update_index = 9;
        assert!(matches!(
            sch.on_control(&out),
            Err(SchedulerRejected::UnexpectedControl { .. })
        ));
        let mut bad_phase = output_for(&s, &wake);
        bad_phase.phase = 7;
        assert_eq!(sch.on_control(&bad_phase), Err(SchedulerRejected::BadPhase(7)));
        assert!(sch.on_control(&output_for(&s, &wake)).is_ok());
    }
}
