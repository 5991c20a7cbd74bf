//! The controller: idle until the scheduler wakes it with a measurement; then it applies the
//! approach/tracking supervisor and the active law for the measured state and the reference,
//! and publishes the control with V, V̇ and the active law. [`ControllerLogic`] is the pure
//! step function of one robot, [`ControllerTask`] the service (one per run, a logic per robot).

use ipc_types::contract::{check_instants, plan_from_wire, Refusal, Sequence};
use ipc_types::messages::{ControlOutput, Header, Wake};
use stc_core::supervisor::{ControlDecision, Phase};
use stc_core::{Nanos, Plan, Pose, RunSpec, Supervisor};
use stc_runtime::{Context, Input, Msg, Outbox, Task, TaskError};

const WAKE: &str = "wake-up";

/// The output that answers `wake` with the supervisor's decision `d`. Public for the
/// scheduler's tests, which answer its wake-ups as the controller does.
pub fn control_output(wake: &Wake, d: &ControlDecision) -> ControlOutput {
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
    next_update: Sequence,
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
            next_update: Sequence::default(),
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
    /// If the waiting wake-up's output is non-finite it is dropped and refused (counted), as
    /// if it had never come (its update index is expected again); the plan is kept.
    pub fn on_plan(&mut self, plan: Plan) -> Result<Option<ControlOutput>, Refusal> {
        self.plan = Some(plan);
        let Some(w) = self.waiting.take() else {
            return Ok(None);
        };
        match self.compute(&w) {
            Ok(o) => Ok(Some(o)),
            Err(e) => {
                self.rejected += 1;
                self.next_update.resume_at(w.update_index);
                self.last_sample = self.previous_sample;
                Err(e)
            }
        }
    }

    /// A wake-up: the control for the measured state (or `None` until a plan is known).
    ///
    /// Refused: a non-finite pose, an update index other than the next one (or a second
    /// wake-up while one waits for the plan), a sample instant not after the previous one's
    /// (or before 0, or after the horizon), and a pose for which the laws give a non-finite
    /// output.
    pub fn on_wake(&mut self, wake: &Wake) -> Result<Option<ControlOutput>, Refusal> {
        let r = self.accept(wake);
        if r.is_err() {
            self.rejected += 1;
        }
        r
    }

    fn accept(&mut self, wake: &Wake) -> Result<Option<ControlOutput>, Refusal> {
        use ipc_types::Contract;
        wake.check()?;
        // The same request again (a restarted scheduler re-asking for the update in flight):
        // the same answer, bit for bit, and nothing else changes.
        if let Some((w, out)) = &self.last {
            let same = (w.update_index, w.sample_time_ns, w.x, w.y, w.theta)
                == (wake.update_index, wake.sample_time_ns, wake.x, wake.y, wake.theta);
            if same && self.waiting.is_none() && wake.update_index + 1 == self.next_update.next() {
                self.replayed += 1;
                return Ok(Some(*out));
            }
        }
        if self.resuming {
            let phase = Phase::from_code(wake.prev_phase)
                .filter(|_| wake.prev_has_switch <= 1)
                .ok_or(Refusal::UnknownContext(wake.update_index))?;
            let switch = (wake.prev_has_switch == 1).then_some(wake.prev_switch_time_ns);
            self.supervisor = Supervisor::resume(self.supervisor_config(), phase, switch);
            self.next_update.resume_at(wake.update_index);
            self.last_sample = None;
            self.resuming = false;
        }
        if self.waiting.is_some() {
            // A second wake-up while one waits for the plan.
            return Err(Refusal::UnexpectedUpdate {
                message: WAKE,
                expected: self.next_update.next(),
                got: wake.update_index,
            });
        }
        self.next_update.check(WAKE, wake.update_index)?;
        let t = wake.sample_time_ns;
        // Strictly after the previous update's instant.
        let earliest = self.last_sample.map_or(0, |last| last.saturating_add(1));
        check_instants(WAKE, wake.update_index, earliest, t, None, self.horizon)?;
        if self.plan.is_none() {
            self.waiting = Some(*wake);
            self.next_update.advance();
            self.previous_sample = self.last_sample;
            self.last_sample = Some(t);
            return Ok(None);
        }
        let out = self.compute(wake)?;
        self.next_update.advance();
        self.last_sample = Some(t);
        Ok(Some(out))
    }

    /// The output for a wake-up; the supervisor is updated only if the output is finite.
    fn compute(&mut self, wake: &Wake) -> Result<ControlOutput, Refusal> {
        let plan = self.plan.as_ref().expect("computed only with a plan");
        let mut supervisor = self.supervisor.clone();
        let d = supervisor.decide(wake.sample_time_ns, Pose::new(wake.x, wake.y, wake.theta), plan);
        let out = control_output(wake, &d);
        if !out.is_finite() {
            return Err(Refusal::NonFiniteOutput(wake.update_index));
        }
        self.supervisor = supervisor;
        self.last = Some((*wake, out));
        Ok(out)
    }

    fn supervisor_config(&self) -> stc_core::supervisor::ControllerConfig {
        self.config
    }
}

/// The controller as a service: one [`ControllerLogic`] per robot of the run.
pub struct ControllerTask {
    robots: Vec<(u32, ControllerLogic)>,
    replayed_logged: u64,
}

impl ControllerTask {
    /// The controller of a run (resuming, for a restarted process).
    pub fn new(ctx: &Context) -> Self {
        let robots = ctx
            .robots()
            .map(|r| {
                let spec = ctx.spec(r);
                let logic = if ctx.rejoin() {
                    ControllerLogic::rejoining(spec)
                } else {
                    ControllerLogic::new(spec)
                };
                (r, logic)
            })
            .collect();
        Self {
            robots,
            replayed_logged: 0,
        }
    }

    fn logic(&mut self, robot: u32) -> Result<&mut ControllerLogic, TaskError> {
        self.robots
            .iter_mut()
            .find(|(r, _)| *r == robot)
            .map(|(_, l)| l)
            .ok_or_else(|| TaskError::Fatal(anyhow::anyhow!("no robot {robot} in this run")))
    }
}

impl Task for ControllerTask {
    fn process(&mut self, _now: Nanos, input: Input<'_>, out: &mut Outbox<'_>) -> Result<(), TaskError> {
        let Input::Message { robot, msg } = input else {
            return Ok(());
        };
        let output = match msg {
            Msg::Plan(h, segments) => {
                let plan = plan_from_wire(h, segments).map_err(Refusal::from)?;
                self.logic(robot)?.on_plan(plan)?
            }
            Msg::Wake(w) => self.logic(robot)?.on_wake(w)?,
            _ => None,
        };
        if let Some(o) = output {
            out.publish(robot, o)?;
        }
        Ok(())
    }

    fn stop(&mut self) -> anyhow::Result<()> {
        let replayed: u64 = self.robots.iter().map(|(_, l)| l.replayed()).sum();
        if replayed > self.replayed_logged {
            self.replayed_logged = replayed;
            tracing::info!("controller: answered {replayed} repeated wake-ups again");
        }
        Ok(())
    }
}
