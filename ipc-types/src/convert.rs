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
}

/// The plan a wire message describes, validated.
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
    for (i, s) in segments.iter().enumerate() {
        if !s.is_finite() {
            return Err(PlanWireError::NotFinite);
        }
        if s.duration_ns <= 0 {
            return Err(PlanWireError::BadDuration(i));
        }
        out.push(Segment {
            duration: s.duration_ns,
            velocity: Velocity::new(s.v, s.w),
        });
    }
    Ok(Plan::new(
        Pose::new(header.start_x, header.start_y, header.start_theta),
        out,
    ))
}

impl Measurement {
    /// The measured pose.
    pub fn pose(&self) -> Pose {
        Pose::new(self.x, self.y, self.theta)
    }
}

impl ControlOutput {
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
