//! The plant on the wall clock: commands take effect when they arrive, measurements are taken
//! when their instant has come, and the robot keeps moving meanwhile.
//!
//! Time is injected (`now`, run time in ns), so this logic is tested without a clock; the
//! service reads the wall clock and scales it by `--speed`.

use crate::{CommandRejected, PlantStep};
use ipc_types::messages::{Command, GroundTruthHeader, Header, Measurement, PoseSampleWire};
use stc_core::plant::{Plant, PoseSample};
use stc_core::{Nanos, RunSpec, Velocity};

/// The plant's logic in real time.
#[derive(Debug, Clone)]
pub struct WallPlantLogic {
    plant: Plant,
    held: Velocity,
    horizon: Nanos,
    grid: Nanos,
    /// Update whose command is expected next.
    expected_update: u64,
    /// Sample instant of the last measurement (start of the current interval).
    interval_start: Nanos,
    /// Index of the update whose interval is running.
    interval_update: u64,
    /// The instant the next measurement is due, once a command set it.
    deadline: Option<Nanos>,
    samples: Vec<PoseSample>,
    over: bool,
    safety_timeout: Option<Nanos>,
    /// Run time of the last measurement still waiting for its command.
    awaiting_since: Option<Nanos>,
    safety_stops: u64,
}

impl WallPlantLogic {
    /// A plant at the scenario's start pose, standing still, at run time 0.
    pub fn new(spec: &RunSpec) -> Self {
        Self {
            plant: Plant::for_spec(spec),
            held: Velocity::ZERO,
            horizon: spec.trigger.horizon,
            grid: spec.metric_step,
            expected_update: 0,
            interval_start: 0,
            interval_update: 0,
            deadline: None,
            samples: Vec::new(),
            over: false,
            safety_timeout: spec
                .realism
                .and_then(|r| r.safety_timeout_s)
                .and_then(stc_core::time::from_seconds),
            awaiting_since: Some(0),
            safety_stops: 0,
        }
    }

    /// The measurement at run time 0 (update 0).
    pub fn first_measurement(&self) -> Measurement {
        self.measurement(0)
    }

    fn measurement(&self, index: u64) -> Measurement {
        crate::measurement_now(&self.plant, index)
    }

    /// When the next measurement is due (run time), if a command set it.
    pub fn deadline(&self) -> Option<Nanos> {
        self.deadline
    }

    /// True once the horizon has been reached.
    pub fn is_over(&self) -> bool {
        self.over
    }

    /// When the robot must stop if its command has still not come (run time), if it moves.
    pub fn safety_deadline(&self) -> Option<Nanos> {
        match (self.safety_timeout, self.awaiting_since) {
            (Some(timeout), Some(since)) if self.held != Velocity::ZERO && !self.over => {
                Some(since + timeout)
            }
            _ => None,
        }
    }

    /// Times the robot was stopped for hearing nothing within the safety timeout.
    pub fn safety_stops(&self) -> u64 {
        self.safety_stops
    }

    /// Stops the robot if the safety deadline has passed at `now`; true when it did.
    pub fn on_safety_deadline(&mut self, now: Nanos) -> bool {
        match self.safety_deadline() {
            Some(deadline) if now >= deadline => {
                self.advance(now);
                self.held = Velocity::ZERO;
                self.safety_stops += 1;
                true
            }
            _ => false,
        }
    }

    /// Moves the robot under the held command until `now`, collecting ground truth.
    fn advance(&mut self, now: Nanos) {
        let until = now.min(self.horizon).max(self.plant.time());
        self.plant.hold(self.held, until, self.grid, &mut self.samples);
    }

    /// A command arriving at run time `now`: the robot moves under the old command until
    /// then and under the new one from then on.
    pub fn on_command(&mut self, cmd: &Command, now: Nanos) -> Result<(), CommandRejected> {
        if self.over {
            return Err(CommandRejected::RunOver);
        }
        if !(cmd.v.is_finite() && cmd.w.is_finite()) {
            return Err(CommandRejected::NotFinite(cmd.update_index));
        }
        // The wall-clock plant has no emulated channel.
        if cmd.link != ipc_types::messages::LinkInfo::default() {
            return Err(CommandRejected::Link(ipc_types::convert::LinkError::NoChannel));
        }
        if cmd.update_index != self.expected_update {
            return Err(CommandRejected::UnexpectedUpdate {
                expected: self.expected_update,
                got: cmd.update_index,
            });
        }
        if cmd.t_k_ns != self.interval_start || cmd.t_next_ns <= cmd.t_k_ns || cmd.t_next_ns > self.horizon {
            return Err(CommandRejected::BadTimes {
                index: cmd.update_index,
                t_k: cmd.t_k_ns,
                t_next: cmd.t_next_ns,
                now: self.interval_start,
            });
        }
        self.advance(now);
        self.held = Velocity::new(cmd.v, cmd.w);
        self.awaiting_since = None;
        self.deadline = Some(cmd.t_next_ns);
        self.expected_update += 1;
        Ok(())
    }

    /// The deadline has come (`now ≥ deadline`): sample, and close the interval's ground truth.
    pub fn on_deadline(&mut self, now: Nanos) -> Option<PlantStep> {
        let deadline = self.deadline?;
        if now < deadline {
            return None;
        }
        // An interval that reaches the horizon is the last, also when the sample due before
        // it is only taken after it (a measurement at the horizon could not be answered).
        let is_final = deadline >= self.horizon || now >= self.horizon;
        self.advance(if is_final { self.horizon } else { now });
        let ground_truth = GroundTruthHeader {
            header: Header::at(self.interval_start),
            interval_index: self.interval_update,
            updates_before: self.interval_update + 1,
            interval_start_ns: self.interval_start,
            interval_end_ns: self.plant.time(),
            is_final: is_final as u8,
        };
        let samples = self.samples.drain(..).map(|s| PoseSampleWire::from(&s)).collect();
        self.deadline = None;
        self.over = is_final;
        self.interval_start = self.plant.time();
        self.interval_update = self.expected_update;
        let measurement = (!is_final).then(|| self.measurement(self.expected_update));
        self.awaiting_since = measurement.map(|m| m.sample_time_ns);
        Some(PlantStep {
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

    fn command(index: u64, t_k: Nanos, t_next: Nanos, v: f64) -> Command {
        Command {
            header: Header::at(t_k),
            update_index: index,
            v,
            w: 0.0,
            t_k_ns: t_k,
            t_next_ns: t_next,
            apply_from_ns: t_k,
            ..Default::default()
        }
    }

    #[test]
    fn a_late_command_leaves_the_robot_under_the_old_one_until_it_arrives() {
        let mut p = WallPlantLogic::new(&spec());
        assert_eq!(p.first_measurement().sample_time_ns, 0);
        // Command 0 (v = −1 m/s, heading π: moves +x) arrives 2 ms late.
        p.on_command(&command(0, 0, 10_000_000, -1.0), 2_000_000).unwrap();
        assert_eq!(p.deadline(), Some(10_000_000));
        assert!(p.on_deadline(9_999_999).is_none());
        // Sampled 0.5 ms late: the robot moved for 10.5 − 2 = 8.5 ms.
        let step = p.on_deadline(10_500_000).unwrap();
        let m = step.measurement.unwrap();
        assert_eq!((m.update_index, m.sample_time_ns), (1, 10_500_000));
        assert!((m.x - (-10.0 + 0.0085)).abs() < 1e-12, "{}", m.x);
        assert_eq!(step.samples.len(), 11);
        assert_eq!(step.ground_truth.interval_end_ns, 10_500_000);
        // The next command must refer to the actual sample instant.
        assert!(p
            .on_command(&command(1, 10_000_000, 20_000_000, 0.0), 11_000_000)
            .is_err());
        assert!(p
            .on_command(&command(1, 10_500_000, 20_000_000, 0.0), 11_000_000)
            .is_ok());
    }

    #[test]
    fn silence_from_the_remote_centre_stops_the_robot() {
        let mut s = spec();
        s.realism = Some(stc_core::realism::PlantRealism {
            safety_timeout_s: Some(0.2),
            ..Default::default()
        });
        let mut p = WallPlantLogic::new(&s);
        p.on_command(&command(0, 0, 1_000_000_000, -1.0), 0).unwrap();
        // The robot moves until its next sample; no deadline while a command is fresh.
        assert_eq!(p.safety_deadline(), None);
        let m1 = p.on_deadline(1_000_000_000).unwrap().measurement.unwrap();
        // Measurement 1 sent: the command must come within 0.2 s.
        assert_eq!(p.safety_deadline(), Some(1_200_000_000));
        assert!(!p.on_safety_deadline(1_199_999_999));
        assert!(p.on_safety_deadline(1_250_000_000));
        assert_eq!(p.safety_stops(), 1);
        // Stopped: it stays where it was at the stop.
        let x_at_stop = -10.0 + 1.25;
        assert_eq!(p.deadline(), None);
        assert_eq!(p.safety_deadline(), None);
        // A late command still applies, and the run goes on.
        let mut late = command(1, m1.sample_time_ns, 3_000_000_000, 0.0);
        late.w = 0.0;
        p.on_command(&late, 2_000_000_000).unwrap();
        let m2 = p.on_deadline(3_000_000_000).unwrap().measurement.unwrap();
        assert!((m2.x - x_at_stop).abs() < 1e-12, "{}", m2.x);
    }

    #[test]
    fn the_last_interval_stops_at_the_horizon() {
        let s = spec();
        let mut p = WallPlantLogic::new(&s);
        p.on_command(&command(0, 0, s.trigger.horizon, 0.0), 0).unwrap();
        let step = p.on_deadline(s.trigger.horizon + 3_000_000).unwrap();
        assert!(step.measurement.is_none() && p.is_over());
        assert_eq!(step.samples.len() as i64, s.trigger.horizon / s.metric_step);
    }
}
