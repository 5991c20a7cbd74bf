//! # stc-plant — the robot
//!
//! The plant applies each velocity command from the remote centre, moves under it, and at the
//! commanded sample instant publishes its measurement (uplink). It also publishes its true
//! pose on the metric grid on a simulation-only topic (ground truth), which is not a wireless
//! access. [`PlantLogic`] is the pure step function; [`service`] wraps it in iceoryx2.

use ipc_types::messages::{Command, GroundTruthHeader, Header, Measurement, PoseSampleWire};
use stc_core::plant::{Plant, PoseSample};
use stc_core::{Nanos, RunSpec, Velocity};

pub mod channel;
pub mod service;
pub mod wall;

/// Why a command was refused (and not acted on).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CommandRejected {
    /// NaN or infinite velocity.
    #[error("command {0} carries a non-finite velocity")]
    NotFinite(u64),
    /// Not the update the plant expects.
    #[error("command for update {got} while expecting update {expected}")]
    UnexpectedUpdate {
        /// Update index expected.
        expected: u64,
        /// Update index received.
        got: u64,
    },
    /// The command's instants do not fit the plant's time.
    #[error("command {index} has t_k = {t_k} ns, t_next = {t_next} ns but the plant is at {now} ns")]
    BadTimes {
        /// Update index.
        index: u64,
        /// Command's t_k.
        t_k: Nanos,
        /// Command's t_next.
        t_next: Nanos,
        /// Plant time.
        now: Nanos,
    },
    /// A command after the end of the run.
    #[error("command after the end of the run")]
    RunOver,
    /// An impossible transmission on the emulated channel (sequence, flags, instants).
    #[error("command transmission refused: {0}")]
    Link(ipc_types::convert::LinkError),
    /// A command while the robot awaits none (its measurement was lost or came too late).
    #[error("command {0} while no command is awaited")]
    NotAwaited(u64),
}

/// What the robot measures now, as the measurement of update `index`.
pub(crate) fn measurement_now(plant: &Plant, index: u64) -> Measurement {
    let pose = plant.measured();
    Measurement {
        header: Header::at(plant.time()),
        sample_time_ns: plant.time(),
        x: pose.x,
        y: pose.y,
        theta: pose.theta,
        update_index: index,
        ..Default::default()
    }
}

/// What the plant publishes after applying one command.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantStep {
    /// Ground truth over the interval the command was held.
    pub ground_truth: GroundTruthHeader,
    /// The samples of that interval.
    pub samples: Vec<PoseSampleWire>,
    /// The measurement at the next sample instant, unless the run is over.
    pub measurement: Option<Measurement>,
}

/// The plant's logic in simulated time: hold each command to its `t_next`, sample there.
#[derive(Debug, Clone)]
pub struct PlantLogic {
    plant: Plant,
    horizon: Nanos,
    grid: Nanos,
    expected_update: u64,
    over: bool,
    scratch: Vec<PoseSample>,
}

impl PlantLogic {
    /// A plant at the scenario's start pose, at run time 0.
    pub fn new(spec: &RunSpec) -> Self {
        Self {
            plant: Plant::for_spec(spec),
            horizon: spec.trigger.horizon,
            grid: spec.metric_step,
            expected_update: 0,
            over: false,
            scratch: Vec::new(),
        }
    }

    /// True once the horizon has been reached.
    pub fn is_over(&self) -> bool {
        self.over
    }

    /// The measurement at run time 0 (update 0).
    pub fn first_measurement(&self) -> Measurement {
        self.measurement()
    }

    fn measurement(&self) -> Measurement {
        measurement_now(&self.plant, self.expected_update)
    }

    /// Applies a command: validates it, holds it until its `t_next` and samples there.
    pub fn on_command(&mut self, cmd: &Command) -> Result<PlantStep, CommandRejected> {
        if self.over {
            return Err(CommandRejected::RunOver);
        }
        if !(cmd.v.is_finite() && cmd.w.is_finite()) {
            return Err(CommandRejected::NotFinite(cmd.update_index));
        }
        if cmd.link != ipc_types::messages::LinkInfo::default() {
            return Err(CommandRejected::Link(ipc_types::convert::LinkError::NoChannel));
        }
        if cmd.update_index != self.expected_update {
            return Err(CommandRejected::UnexpectedUpdate {
                expected: self.expected_update,
                got: cmd.update_index,
            });
        }
        let now = self.plant.time();
        if cmd.t_k_ns != now || cmd.t_next_ns <= now || cmd.t_next_ns > self.horizon {
            return Err(CommandRejected::BadTimes {
                index: cmd.update_index,
                t_k: cmd.t_k_ns,
                t_next: cmd.t_next_ns,
                now,
            });
        }
        self.scratch.clear();
        self.plant.hold(
            Velocity::new(cmd.v, cmd.w),
            cmd.t_next_ns,
            self.grid,
            &mut self.scratch,
        );
        let is_final = cmd.t_next_ns >= self.horizon;
        let ground_truth = GroundTruthHeader {
            header: Header::at(now),
            interval_index: cmd.update_index,
            updates_before: cmd.update_index + 1,
            interval_start_ns: now,
            interval_end_ns: cmd.t_next_ns,
            is_final: is_final as u8,
        };
        let samples = self.scratch.iter().map(PoseSampleWire::from).collect();
        self.expected_update += 1;
        self.over = is_final;
        let measurement = (!is_final).then(|| self.measurement());
        Ok(PlantStep {
            ground_truth,
            samples,
            measurement,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> RunSpec {
        stc_core::preset("paper-reach").unwrap().compile().unwrap()
    }

    fn command(index: u64, t_k: Nanos, t_next: Nanos) -> Command {
        Command {
            header: Header::at(t_k),
            update_index: index,
            v: 1.0,
            w: 0.0,
            t_k_ns: t_k,
            t_next_ns: t_next,
            apply_from_ns: t_k,
            ..Default::default()
        }
    }

    #[test]
    fn holds_a_command_to_its_next_instant_and_samples_there() {
        let mut p = PlantLogic::new(&spec());
        let m0 = p.first_measurement();
        assert_eq!((m0.update_index, m0.sample_time_ns, m0.x), (0, 0, -10.0));
        let step = p.on_command(&command(0, 0, 2_500_000)).unwrap();
        assert_eq!(step.samples.len(), 3);
        assert_eq!(step.ground_truth.interval_end_ns, 2_500_000);
        let m1 = step.measurement.unwrap();
        assert_eq!(m1.update_index, 1);
        assert_eq!(m1.sample_time_ns, 2_500_000);
        // θ = π, v = 1 m/s: moves towards −x.
        assert!((m1.x - (-10.0 - 0.0025)).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_commands_without_acting() {
        let mut p = PlantLogic::new(&spec());
        let mut nan = command(0, 0, 1_000);
        nan.v = f64::NAN;
        assert_eq!(p.on_command(&nan), Err(CommandRejected::NotFinite(0)));
        assert!(matches!(
            p.on_command(&command(3, 0, 1_000)),
            Err(CommandRejected::UnexpectedUpdate { .. })
        ));
        assert!(matches!(
            p.on_command(&command(0, 5, 1_000)),
            Err(CommandRejected::BadTimes { .. })
        ));
        assert!(matches!(
            p.on_command(&command(0, 0, 0)),
            Err(CommandRejected::BadTimes { .. })
        ));
        // Nothing above moved the plant: a good command still applies from t = 0.
        assert!(p.on_command(&command(0, 0, 1_000)).is_ok());
    }

    #[test]
    fn the_last_interval_ends_the_run() {
        let s = spec();
        let mut p = PlantLogic::new(&s);
        let step = p.on_command(&command(0, 0, s.trigger.horizon)).unwrap();
        assert!(step.measurement.is_none());
        assert_eq!(step.ground_truth.is_final, 1);
        assert_eq!(step.samples.len() as i64, s.trigger.horizon / s.metric_step);
        assert!(p.is_over());
        assert_eq!(
            p.on_command(&command(1, s.trigger.horizon, s.trigger.horizon + 1)),
            Err(CommandRejected::RunOver)
        );
    }
}
