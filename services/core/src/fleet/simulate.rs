//! The fleet in process: every robot's plant, the remote centre's laws and predictions, and
//! the shared medium, driven by the [`Coordinator`] in global time order.

use super::coordinator::{Coordinator, Step};
use super::report::{FleetReport, LinkAccounting, COMMAND_BYTES, MEASUREMENT_BYTES};
use super::FleetSpec;
use crate::kinematics::{Pose, Velocity};
use crate::plant::{Plant, PoseSample};
use crate::prediction::Predictor;
use crate::report::{RunRecorder, UpdateRecord};
use crate::simulate::SimulationError;
use crate::supervisor::{PhaseContext, Supervisor};
use crate::time::{to_seconds, Nanos};
use crate::RunSpec;

/// One robot and its side of the remote centre.
struct Robot<'a> {
    spec: &'a RunSpec,
    plant: Plant,
    supervisor: Supervisor,
    recorder: RunRecorder,
    /// The centre's model of the robot (the unicycle: a fleet refuses any other).
    predictor: Predictor,
    /// The command the robot holds.
    held: Velocity,
    /// The context the ground truth is measured in: the last update the centre made.
    metric_ctx: PhaseContext,
    /// The measurement in flight: sample instant and measured pose.
    sampled: Option<(Nanos, Pose)>,
    /// The command the centre sent, until it arrives.
    sent: Option<Velocity>,
    samples: Vec<PoseSample>,
}

impl Robot<'_> {
    /// Holds the current command until `until`, recording the ground truth.
    fn hold(&mut self, until: Nanos) {
        self.samples.clear();
        self.plant
            .hold(self.held, until, self.spec.metric_step, &mut self.samples);
        self.recorder
            .record_ground_truth(&self.spec.plan, self.metric_ctx, &self.samples);
    }
}

/// Runs a fleet to its horizon and reports every robot's run, its exchanges and the
/// channel's totals.
pub fn simulate_fleet(spec: &FleetSpec) -> Result<FleetReport, SimulationError> {
    let mut coordinator = Coordinator::new(&spec.medium, &spec.first_samples, spec.horizon)
        .map_err(|e| SimulationError::Medium(e.to_string()))?;
    let mut robots: Vec<Robot> = spec
        .robots
        .iter()
        .map(|s| {
            let supervisor = Supervisor::new(s.controller);
            Robot {
                spec: s,
                plant: Plant::for_spec(s),
                metric_ctx: supervisor.context(),
                supervisor,
                recorder: RunRecorder::new(&s.name, s.trigger.rule.label(), s.trigger.horizon),
                predictor: Predictor::new(s),
                held: Velocity::ZERO,
                sampled: None,
                sent: None,
                samples: Vec::new(),
            }
        })
        .collect();
    let mut accounting = LinkAccounting::new(spec.len());
    loop {
        let step = coordinator.poll();
        accounting.observe(&step);
        match step {
            Step::Sample { robot, t, .. } => {
                let r = &mut robots[robot as usize];
                r.hold(t);
                r.sampled = Some((t, r.plant.measured()));
                coordinator.sent(robot, MEASUREMENT_BYTES);
            }
            Step::Measurement { robot, .. } => {
                let r = &mut robots[robot as usize];
                if r.recorder.updates().len() as u64 >= r.spec.max_updates {
                    return Err(SimulationError::TooManyUpdates {
                        limit: r.spec.max_updates,
                        at_s: to_seconds(r.plant.time()),
                    });
                }
                let (t_s, measured) = r.sampled.take().expect("a delivered measurement was sampled");
                // No delay compensation over the shared medium: the law for the state as
                // sampled, the next instant predicted from the sample instant.
                let decision = r.supervisor.decide(t_s, measured, &r.spec.plan);
                let prediction = r.predictor.predict(
                    &r.spec.trigger,
                    &r.spec.controller,
                    &r.spec.plan,
                    decision.context,
                    t_s,
                    measured,
                    decision.u,
                );
                r.recorder
                    .record_update(UpdateRecord::of(t_s, &decision, &prediction));
                r.metric_ctx = decision.context;
                r.sent = Some(decision.u);
                accounting.answered(robot, prediction.next);
                coordinator.answered(robot, prediction.next, COMMAND_BYTES);
            }
            Step::Command { robot, at, .. } => {
                let r = &mut robots[robot as usize];
                r.hold(at);
                r.held = r.sent.take().expect("a delivered command was sent");
            }
            Step::Lost { robot, at, .. } => {
                let r = &mut robots[robot as usize];
                r.hold(at);
                r.sampled = None;
                r.sent = None;
            }
            // Held to the horizon below.
            Step::Access(_) | Step::Unanswered { .. } => {}
            Step::End => break,
        }
    }
    for r in &mut robots {
        r.hold(spec.horizon);
    }
    let (links, channel) = accounting.finish(spec.horizon);
    Ok(FleetReport {
        scenario: spec.name.clone(),
        duration_s: to_seconds(spec.horizon),
        robots: spec.len(),
        runs: robots.iter().map(|r| r.recorder.finish()).collect(),
        links,
        channel,
    })
}
