//! Conversions between wire messages and the control core's types.
//!
//! Every conversion copies `f64`s and integers unchanged, so a value computed in one process
//! arrives bit for bit in the next: the five-process run equals the in-process simulation.

use crate::messages::{
    ControlOutput, GroundTruthHeader, Header, Measurement, PlanHeader, PlanSegmentWire, PoseSampleWire,
};
use stc_core::plan::{Plan, Segment};
use stc_core::plant::PoseSample;
use stc_core::supervisor::{Phase, PhaseContext};
use stc_core::{Pose, Velocity};

/// A plan as its wire header (without sequence number) and segments.
pub fn plan_to_wire(plan: &Plan, version: u64, t_ns: i64) -> (PlanHeader, Vec<PlanSegmentWire>) {
    let start = plan.start();
    let segments: Vec<PlanSegmentWire> = plan
        .segments()
        .iter()
        .map(|s| PlanSegmentWire {
            duration_ns: s.duration,
            v: s.velocity.v,
            w: s.velocity.w,
        })
        .collect();
    let header = PlanHeader {
        header: Header::at(t_ns),
        version,
        start_x: start.x,
        start_y: start.y,
        start_theta: start.theta,
        segment_count: segments.len() as u32,
    };
    (header, segments)
}

/// Why a wire plan was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanWireError {
    /// A NaN or infinite value.
    #[error("plan contains a non-finite value")]
    NotFinite,
    /// The header's count does not match the slice.
    #[error("plan header announces {announced} segments but carries {carried}")]
    CountMismatch {
        /// Segments announced in the header.
        announced: u32,
        /// Segments in the slice.
        carried: usize,
    },
    /// A segment of zero or negative duration.
    #[error("plan segment {0} has a non-positive duration")]
    BadDuration(usize),
    /// The segments' durations add up to more than an `i64` of nanoseconds (292 years).
    #[error("plan segments last longer than 2^63 ns in total (from segment {0} on)")]
    TooLong(usize),
    /// A finite start and finite velocities that still drive the path to a non-finite pose
    /// (overflow of `v · duration`).
    #[error("plan path reaches a non-finite pose")]
    PathNotFinite,
}

/// The plan a wire message describes, validated.
///
/// Never panics, whatever the message: a non-finite value, a count that does not match the
/// slice, a non-positive duration, durations summing past `i64::MAX` ns, or a path whose poses
/// overflow to infinity are refused with a [`PlanWireError`].
pub fn plan_from_wire(header: &PlanHeader, segments: &[PlanSegmentWire]) -> Result<Plan, PlanWireError> {
    if !(header.start_x.is_finite() && header.start_y.is_finite() && header.start_theta.is_finite()) {
        return Err(PlanWireError::NotFinite);
    }
    if header.segment_count as usize != segments.len() {
        return Err(PlanWireError::CountMismatch {
            announced: header.segment_count,
            carried: segments.len(),
        });
    }
    let mut out = Vec::with_capacity(segments.len());
    let mut total: i64 = 0;
    for (i, s) in segments.iter().enumerate() {
        if !s.is_finite() {
            return Err(PlanWireError::NotFinite);
        }
        if s.duration_ns <= 0 {
            return Err(PlanWireError::BadDuration(i));
        }
        // `Plan::new` adds the durations up: refuse a sum that would overflow.
        total = total
            .checked_add(s.duration_ns)
            .ok_or(PlanWireError::TooLong(i))?;
        out.push(Segment {
            duration: s.duration_ns,
            velocity: Velocity::new(s.v, s.w),
        });
    }
    let plan = Plan::new(Pose::new(header.start_x, header.start_y, header.start_theta), out);
    // Every segment's start pose (a knot of the plan) and the end pose must be finite.
    let mut t: i64 = 0;
    for s in plan.segments() {
        if !plan.piece_at(t).1.pose.is_finite() {
            return Err(PlanWireError::PathNotFinite);
        }
        t += s.duration;
    }
    if !plan.end().is_finite() {
        return Err(PlanWireError::PathNotFinite);
    }
    Ok(plan)
}

impl Measurement {
    /// The measured pose.
    pub fn pose(&self) -> Pose {
        Pose::new(self.x, self.y, self.theta)
    }
}

/// Why a controller output is not one the controller could have produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ControlOutputError {
    /// `v`, `w`, `V` or `V̇` is NaN or infinite.
    #[error("control output carries a non-finite value")]
    NotFinite,
    /// The phase code is not a [`Phase`].
    #[error("control output with invalid phase code {0}")]
    BadPhase(u8),
    /// A 0/1 flag with another value.
    #[error("control output flag `{field}` is {value}, expected 0 or 1")]
    BadFlag {
        /// Which flag.
        field: &'static str,
        /// The value found.
        value: u8,
    },
    /// The reference clock does not match the switch: the controller sends
    /// `reference_epoch_ns = switch_time_ns ≥ 0` after a switch and `0, 0` before it.
    #[error(
        "control output with reference epoch {epoch} ns inconsistent with its switch \
         (has_switch {has_switch}, switch time {switch_time} ns)"
    )]
    BadEpoch {
        /// `reference_epoch_ns`.
        epoch: i64,
        /// `has_switch`.
        has_switch: u8,
        /// `switch_time_ns`.
        switch_time: i64,
    },
}

impl ControlOutput {
    /// Checks that the output is one the controller can produce, and returns its phase
    /// context: every float finite, a known phase code, 0/1 flags, and a reference epoch equal
    /// to the (non-negative) switch time after a switch, 0 before it. Instants are not checked
    /// against the run's time here (the receiver knows `t_k` and the horizon).
    pub fn validate(&self) -> Result<PhaseContext, ControlOutputError> {
        if !self.is_finite() {
            return Err(ControlOutputError::NotFinite);
        }
        let phase = self.phase().ok_or(ControlOutputError::BadPhase(self.phase))?;
        for (field, value) in [("stopped", self.stopped), ("has_switch", self.has_switch)] {
            if value > 1 {
                return Err(ControlOutputError::BadFlag { field, value });
            }
        }
        let consistent = match self.has_switch {
            1 => self.switch_time_ns >= 0 && self.reference_epoch_ns == self.switch_time_ns,
            _ => self.switch_time_ns == 0 && self.reference_epoch_ns == 0,
        };
        if !consistent {
            return Err(ControlOutputError::BadEpoch {
                epoch: self.reference_epoch_ns,
                has_switch: self.has_switch,
                switch_time: self.switch_time_ns,
            });
        }
        Ok(PhaseContext {
            phase,
            reference_epoch: self.reference_epoch_ns,
        })
    }

    /// The commanded velocity.
    pub fn velocity(&self) -> Velocity {
        Velocity::new(self.v, self.w)
    }

    /// The phase, if the code is valid.
    pub fn phase(&self) -> Option<Phase> {
        Phase::from_code(self.phase)
    }

    /// The phase context the scheduler predicts in, if the phase code is valid.
    pub fn context(&self) -> Option<PhaseContext> {
        Some(PhaseContext {
            phase: self.phase()?,
            reference_epoch: self.reference_epoch_ns,
        })
    }

    /// The switch time, if the supervisor has switched.
    pub fn switch_time(&self) -> Option<i64> {
        (self.has_switch != 0).then_some(self.switch_time_ns)
    }
}

impl From<&PoseSample> for PoseSampleWire {
    fn from(s: &PoseSample) -> Self {
        PoseSampleWire {
            t_ns: s.t,
            x: s.pose.x,
            y: s.pose.y,
            theta: s.pose.theta,
        }
    }
}

impl From<&PoseSampleWire> for PoseSample {
    fn from(s: &PoseSampleWire) -> Self {
        PoseSample {
            t: s.t_ns,
            pose: Pose::new(s.x, s.y, s.theta),
        }
    }
}

impl GroundTruthHeader {
    /// True for the last ground-truth message of a run.
    pub fn final_interval(&self) -> bool {
        self.is_final != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn output() -> ControlOutput {
        ControlOutput {
            update_index: 3,
            v: 0.1,
            w: -0.2,
            lyapunov: 1.0,
            lyapunov_rate: -0.5,
            phase: 1,
            has_switch: 1,
            switch_time_ns: 7,
            reference_epoch_ns: 7,
            ..Default::default()
        }
    }

    #[test]
    fn control_outputs_are_validated() {
        let ctx = output().validate().unwrap();
        assert_eq!((ctx.phase, ctx.reference_epoch), (Phase::Tracking, 7));
        let with = |f: fn(&mut ControlOutput)| {
            let mut o = output();
            f(&mut o);
            o.validate()
        };
        assert_eq!(
            with(|o| o.lyapunov = f64::NAN),
            Err(ControlOutputError::NotFinite)
        );
        assert_eq!(with(|o| o.phase = 7), Err(ControlOutputError::BadPhase(7)));
        assert!(matches!(
            with(|o| o.stopped = 2),
            Err(ControlOutputError::BadFlag {
                field: "stopped",
                value: 2
            })
        ));
        assert!(matches!(
            with(|o| o.reference_epoch_ns = 8),
            Err(ControlOutputError::BadEpoch { .. })
        ));
        assert!(matches!(
            with(|o| (o.switch_time_ns, o.reference_epoch_ns) = (i64::MIN, i64::MIN)),
            Err(ControlOutputError::BadEpoch { .. })
        ));
        // Before a switch the reference clock starts at 0.
        assert!(with(|o| (o.has_switch, o.switch_time_ns, o.reference_epoch_ns) = (0, 0, 0)).is_ok());
        assert!(matches!(
            with(|o| (o.has_switch, o.switch_time_ns) = (0, 0)),
            Err(ControlOutputError::BadEpoch { .. })
        ));
    }

    #[test]
    fn plans_whose_durations_or_path_overflow_are_refused() {
        let header = |n| PlanHeader {
            segment_count: n,
            ..Default::default()
        };
        let seg = |duration_ns, v| PlanSegmentWire {
            duration_ns,
            v,
            w: 0.0,
        };
        assert_eq!(
            plan_from_wire(&header(2), &[seg(i64::MAX, 0.0), seg(1, 0.0)]),
            Err(PlanWireError::TooLong(1))
        );
        assert_eq!(
            plan_from_wire(&header(2), &[seg(1_000_000_000_000, 1e306), seg(1, 0.0)]),
            Err(PlanWireError::PathNotFinite)
        );
        assert!(plan_from_wire(&header(2), &[seg(i64::MAX - 1, 0.0), seg(1, 0.0)]).is_ok());
    }
}
