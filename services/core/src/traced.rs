//! The reference simulator's stepping loop, shared by [`simulate`](crate::simulate()) and
//! [`simulate_traced`], with an optional observer that sees every update and every
//! ground-truth interval.
//!
//! [`simulate`](crate::simulate()) runs the loop with the no-op observer `()`, so the traced
//! run and the plain run step through exactly the same arithmetic and report the same
//! numbers bit for bit; the observer only reads.

use crate::kinematics::{Pose, Velocity};
use crate::laws::ReferenceState;
use crate::plant::{Plant, PoseSample};
use crate::prediction::Predictor;
use crate::report::{RunRecorder, RunReport, UpdateRecord};
use crate::scenario::RunSpec;
use crate::simulate::SimulationError;
use crate::supervisor::{lyapunov_and_rate, ControlDecision, Phase, PhaseContext, Supervisor};
use crate::time::Nanos;

/// What a run shows an observer as it steps. Both methods default to doing nothing.
pub trait StepObserver {
    /// One update: the measured pose, the controller's decision and the record as stored
    /// in the report (the predicted next instant included).
    fn on_update(
        &mut self,
        spec: &RunSpec,
        measured: Pose,
        decision: &ControlDecision,
        record: &UpdateRecord,
    ) {
        let _ = (spec, measured, decision, record);
    }

    /// The ground-truth samples of one inter-update interval on the metric grid, during which
    /// `u` was held in the phase context `ctx`.
    fn on_interval(&mut self, spec: &RunSpec, ctx: PhaseContext, u: Velocity, samples: &[PoseSample]) {
        let _ = (spec, ctx, u, samples);
    }
}

/// The no-op observer: what [`simulate`](crate::simulate()) uses.
impl StepObserver for () {}

/// Runs a compiled scenario to its horizon, showing every step to `observer`.
///
/// This is the one stepping loop of the in-process simulator: at each update compute `u_k`,
/// predict `t_{k+1}`, advance the plant to it, record the ground truth.
pub fn simulate_observed<O: StepObserver + ?Sized>(
    spec: &RunSpec,
    observer: &mut O,
) -> Result<RunReport, SimulationError> {
    if let Some(channel) = spec.channel {
        return simulate_over_channel(spec, channel, observer);
    }
    let mut plant = Plant::for_spec(spec);
    let mut supervisor = Supervisor::new(spec.controller);
    let mut predictor = Predictor::new(spec);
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
        let measured = plant.measured();
        let decision = supervisor.decide(t, measured, &spec.plan);
        let prediction = predictor.predict(
            &spec.trigger,
            &spec.controller,
            &spec.plan,
            decision.context,
            t,
            measured,
            decision.u,
        );
        // Without a channel the command applies at once, at the measurement's instant.
        predictor.command_applied(decision.u, t);
        let record = UpdateRecord::of(t, &decision, &prediction);
        observer.on_update(spec, measured, &decision, &record);
        recorder.record_update(record);
        samples.clear();
        plant.hold(decision.u, prediction.next, spec.metric_step, &mut samples);
        recorder.record_ground_truth(&spec.plan, decision.context, &samples);
        observer.on_interval(spec, decision.context, decision.u, &samples);
        if prediction.next >= spec.trigger.horizon {
            break;
        }
        t = prediction.next;
    }
    Ok(recorder.finish())
}

/// The stepping loop over an emulated channel (`[channel]` scenarios).
///
/// Per update: the robot samples at `t_s` and sends its measurement; if it is lost, the robot
/// keeps its command and samples again after the retransmit timeout. A delivered measurement
/// arrives `d_up` later. With delay compensation the controller predicts the state at
/// `t_a = arrival + d_down,max` from the measured pose under the command the robot holds,
/// computes the law there, the scheduler predicts the next sample instant from `t_a`, and the
/// command says to apply from `t_a` (it arrives before: `d_down ≤ d_down,max`). Without it the
/// law uses the stale measurement and the command applies on arrival. A lost command also
/// ends in the robot's timeout and a new measurement.
///
/// The two ends of the link are [`RobotEnd`](crate::channel::RobotEnd) (what the plant
/// service runs) and [`CentreEnd`](crate::channel::CentreEnd) (what the scheduler service
/// runs); this loop only connects them, with the law and the prediction in between.
fn simulate_over_channel<O: StepObserver + ?Sized>(
    spec: &RunSpec,
    channel: crate::channel::ChannelConfig,
    observer: &mut O,
) -> Result<RunReport, SimulationError> {
    use crate::channel::{CentreEnd, CentreNext, RobotEnd, RobotNext};
    let horizon = spec.trigger.horizon;
    let mut robot = RobotEnd::new(channel, horizon);
    let mut centre = CentreEnd::new(channel, horizon);
    let mut plant = Plant::for_spec(spec);
    let mut supervisor = Supervisor::new(spec.controller);
    let mut predictor = Predictor::new(spec);
    let mut recorder = RunRecorder::new(&spec.name, spec.trigger.rule.label(), horizon);
    let mut samples: Vec<PoseSample> = Vec::new();
    // The ground truth is measured in the context of the last update made (the supervisor's
    // initial one before the first).
    let mut metric_ctx = supervisor.context();
    let mut t_s: Nanos = 0;
    loop {
        if recorder.updates().len() as u64 >= spec.max_updates {
            return Err(SimulationError::TooManyUpdates {
                limit: spec.max_updates,
                at_s: crate::time::to_seconds(t_s),
            });
        }
        let measured = plant.measured();
        let up = robot.send(t_s);
        let step =
            match centre.on_measurement(t_s, up.tx.delivered, up.tx.delay, measured, up.held, &predictor) {
                CentreNext::Decide { t_decide, state } => {
                    let decision = supervisor.decide(t_decide, state, &spec.plan);
                    let prediction = predictor.predict(
                        &spec.trigger,
                        &spec.controller,
                        &spec.plan,
                        decision.context,
                        t_decide,
                        state,
                        decision.u,
                    );
                    let record = UpdateRecord::of(t_s, &decision, &prediction);
                    observer.on_update(spec, measured, &decision, &record);
                    recorder.record_update(record);
                    metric_ctx = decision.context;
                    let arrival = up.arrival().expect("decided on a delivered measurement");
                    let down = centre.send_command(t_s, arrival, t_decide, prediction.next);
                    if down.tx.delivered {
                        predictor.command_applied(decision.u, down.apply_from);
                    }
                    robot
                        .on_command(
                            up.update_index,
                            down.tx.delivered,
                            decision.u,
                            down.apply_from,
                            down.t_next,
                        )
                        .expect("the robot awaits the command of the update it started")
                }
                CentreNext::Lost { .. } | CentreNext::TooLate => up.step,
            };
        for &(u, until) in step.holds() {
            samples.clear();
            plant.hold(u, until, spec.metric_step, &mut samples);
            recorder.record_ground_truth(&spec.plan, metric_ctx, &samples);
            observer.on_interval(spec, metric_ctx, u, &samples);
        }
        match step.next {
            RobotNext::Send(t) => t_s = t,
            RobotNext::End => break,
            RobotNext::AwaitCommand => unreachable!("a delivered measurement is decided at once"),
        }
    }
    recorder.set_channel_stats(robot.stats().merged(centre.stats()));
    Ok(recorder.finish())
}

/// One update of a traced run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TracedUpdate {
    /// The update as the report records it: instant, phase, command, V, V̇, next instant,
    /// reason and switch time.
    pub record: UpdateRecord,
    /// The pose the controller measured at the update.
    pub measured: Pose,
    /// The reference the active law used at the update (the path's start while approaching).
    pub reference: ReferenceState,
}

/// One ground-truth sample of a traced run, on the metric grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TracedSample {
    /// Run time (ns).
    pub t: Nanos,
    /// The robot's true pose.
    pub pose: Pose,
    /// The active phase.
    pub phase: Phase,
    /// The command held at this instant.
    pub u: Velocity,
    /// The active phase's reference at this instant (the path's start while approaching).
    pub reference: ReferenceState,
    /// Distance to that reference (m), as the RMS metric counts it.
    pub distance: f64,
    /// V of the active phase at this instant, along the motion.
    pub lyapunov: f64,
    /// V̇ under the held command at this instant.
    pub lyapunov_rate: f64,
}

/// Everything a traced run saw: its updates and its ground truth.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunTrace {
    /// Every update, in order.
    pub updates: Vec<TracedUpdate>,
    /// Every ground-truth sample on the metric grid, in order.
    pub samples: Vec<TracedSample>,
}

impl StepObserver for RunTrace {
    fn on_update(
        &mut self,
        spec: &RunSpec,
        measured: Pose,
        decision: &ControlDecision,
        record: &UpdateRecord,
    ) {
        self.updates.push(TracedUpdate {
            record: *record,
            measured,
            reference: decision.context.reference(&spec.plan, record.t),
        });
    }

    fn on_interval(&mut self, spec: &RunSpec, ctx: PhaseContext, u: Velocity, samples: &[PoseSample]) {
        self.samples.reserve(samples.len());
        for s in samples {
            let reference = ctx.reference(&spec.plan, s.t);
            let (lyapunov, lyapunov_rate) =
                lyapunov_and_rate(&spec.controller, &spec.plan, ctx, s.t, s.pose, u);
            self.samples.push(TracedSample {
                t: s.t,
                pose: s.pose,
                phase: ctx.phase,
                u,
                reference,
                distance: crate::kinematics::distance(reference.pose, s.pose),
                lyapunov,
                lyapunov_rate,
            });
        }
    }
}

/// Runs a compiled scenario like [`simulate`](crate::simulate()) and also returns its trace:
/// per-update data (instant, measured pose, command, V, V̇, phase, reference) and every
/// ground-truth sample. The report is identical to the one `simulate` returns.
pub fn simulate_traced(spec: &RunSpec) -> Result<(RunReport, RunTrace), SimulationError> {
    let mut trace = RunTrace::default();
    let report = simulate_observed(spec, &mut trace)?;
    Ok((report, trace))
}
