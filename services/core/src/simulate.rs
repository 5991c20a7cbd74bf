//! The reference simulator: the whole loop in one process, stepping exactly as the services
//! do — at each update compute `u_k`, predict `t_{k+1}`, advance the plant to it.

use crate::plant::{IdealPlant, PoseSample};
use crate::report::{RunRecorder, RunReport, UpdateRecord};
use crate::scenario::RunSpec;
use crate::supervisor::Supervisor;
use crate::trigger::predict_next;
use thiserror::Error;

/// Why a simulation could not complete.
#[derive(Debug, Error, PartialEq)]
pub enum SimulationError {
    /// More updates than `trigger.max_updates`: Zeno-like chatter without a minimum
    /// inter-update time.
    #[error(
        "more than {limit} updates before t = {at_s} s (Zeno-like triggering); \
         set trigger.min_interval_s or raise trigger.max_updates"
    )]
    TooManyUpdates {
        /// The limit.
        limit: u64,
        /// Run time reached (s).
        at_s: f64,
    },
}

/// Runs a compiled scenario to its horizon and reports it.
pub fn simulate(spec: &RunSpec) -> Result<RunReport, SimulationError> {
    let mut plant = IdealPlant::new(spec.start);
    let mut supervisor = Supervisor::new(spec.controller);
    let mut recorder = RunRecorder::new(&spec.name, spec.trigger.rule.label(), spec.trigger.horizon);
    let mut samples: Vec<PoseSample> = Vec::new();
    let mut t = 0;
    loop {
        if recorder.updates().len() as u64 >= spec.max_updates {
            return Err(SimulationError::TooManyUpdates {
                limit: spec.max_updates,
                at_s: crate::time::to_seconds(t),
            });
        }
        let measured = plant.pose();
        let decision = supervisor.decide(t, measured, &spec.plan);
        let prediction = predict_next(
            &spec.trigger,
            &spec.controller,
            &spec.plan,
            decision.context,
            t,
            measured,
            decision.u,
        );
        recorder.record_update(UpdateRecord {
            t,
            phase: decision.phase,
            u: decision.u,
            lyapunov: decision.lyapunov,
            lyapunov_rate: decision.lyapunov_rate,
            next: prediction.next,
            reason: prediction.reason,
            switch_time: decision.switch_time,
        });
        samples.clear();
        plant.hold(decision.u, prediction.next, spec.metric_step, &mut samples);
        recorder.record_ground_truth(&spec.plan, decision.context, &samples);
        if prediction.next >= spec.trigger.horizon {
            break;
        }
        t = prediction.next;
    }
    Ok(recorder.finish())
}
