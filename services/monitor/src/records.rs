//! Wire messages ↔ trace records: the monitor writes records, `stc report` reads them back
//! into messages and replays them through the same [`MonitorLogic`](crate::MonitorLogic).

use ipc_types::messages::{
    Command, ControlOutput, Header, LinkInfo, Measurement, PlanHeader, PlanSegmentWire, PredictionMsg,
};
use stc_core::{Phase, TriggerReason};
use stc_trace::{
    CommandRecord, ControllerRecord, LinkRecord, MeasurementRecord, PlanRecord, PoseRecord, PredictionRecord,
    SegmentRecord,
};

fn link_record(l: &LinkInfo) -> LinkRecord {
    LinkRecord {
        link_seq: l.link_seq,
        send_ns: l.send_ns,
        arrival_ns: l.arrival_ns,
        attempt: l.attempt,
        delivered: l.delivered,
        duplicate: l.duplicate,
    }
}

fn link_info(r: &LinkRecord) -> LinkInfo {
    LinkInfo {
        link_seq: r.link_seq,
        send_ns: r.send_ns,
        arrival_ns: r.arrival_ns,
        attempt: r.attempt,
        delivered: r.delivered,
        duplicate: r.duplicate,
    }
}

/// Bytes of a measurement on the wireless link (its payload).
pub const MEASUREMENT_BYTES: u32 = std::mem::size_of::<Measurement>() as u32;
/// Bytes of a command on the wireless link (its payload).
pub const COMMAND_BYTES: u32 = std::mem::size_of::<Command>() as u32;

/// The trace record of a measurement.
pub fn measurement_record(m: &Measurement) -> MeasurementRecord {
    MeasurementRecord {
        seq: m.header.seq,
        t_ns: m.header.t_ns,
        sample_time_ns: m.sample_time_ns,
        update_index: m.update_index,
        x: m.x,
        y: m.y,
        theta: m.theta,
        bytes: MEASUREMENT_BYTES,
        held_v: m.held_v,
        held_w: m.held_w,
        link: link_record(&m.link),
    }
}

/// The measurement of a trace record.
pub fn measurement_message(r: &MeasurementRecord) -> Measurement {
    Measurement {
        header: Header {
            t_ns: r.t_ns,
            seq: r.seq,
        },
        sample_time_ns: r.sample_time_ns,
        x: r.x,
        y: r.y,
        theta: r.theta,
        update_index: r.update_index,
        held_v: r.held_v,
        held_w: r.held_w,
        link: link_info(&r.link),
    }
}

/// The trace record of a command.
pub fn command_record(c: &Command) -> CommandRecord {
    CommandRecord {
        seq: c.header.seq,
        t_ns: c.header.t_ns,
        update_index: c.update_index,
        v: c.v,
        w: c.w,
        t_k_ns: c.t_k_ns,
        t_next_ns: c.t_next_ns,
        apply_from_ns: c.apply_from_ns,
        bytes: COMMAND_BYTES,
        link: link_record(&c.link),
    }
}

/// The command of a trace record.
pub fn command_message(r: &CommandRecord) -> Command {
    Command {
        header: Header {
            t_ns: r.t_ns,
            seq: r.seq,
        },
        update_index: r.update_index,
        v: r.v,
        w: r.w,
        t_k_ns: r.t_k_ns,
        t_next_ns: r.t_next_ns,
        apply_from_ns: r.apply_from_ns,
        link: link_info(&r.link),
    }
}

/// The trace record of a controller output (`None` for an invalid phase code).
pub fn controller_record(o: &ControlOutput) -> Option<ControllerRecord> {
    Some(ControllerRecord {
        seq: o.header.seq,
        t_ns: o.header.t_ns,
        update_index: o.update_index,
        v: o.v,
        w: o.w,
        lyapunov: o.lyapunov,
        lyapunov_rate: o.lyapunov_rate,
        phase: o.phase()?.name().to_string(),
        stopped: o.stopped != 0,
        switch_time_ns: o.switch_time(),
        reference_epoch_ns: o.reference_epoch_ns,
    })
}

/// The controller output of a trace record (`None` for an unknown phase name).
pub fn controller_message(r: &ControllerRecord) -> Option<ControlOutput> {
    let phase = [Phase::Approaching, Phase::Tracking]
        .into_iter()
        .find(|p| p.name() == r.phase)?;
    Some(ControlOutput {
        header: Header {
            t_ns: r.t_ns,
            seq: r.seq,
        },
        update_index: r.update_index,
        v: r.v,
        w: r.w,
        lyapunov: r.lyapunov,
        lyapunov_rate: r.lyapunov_rate,
        phase: phase.code(),
        stopped: r.stopped as u8,
        has_switch: r.switch_time_ns.is_some() as u8,
        switch_time_ns: r.switch_time_ns.unwrap_or(0),
        reference_epoch_ns: r.reference_epoch_ns,
    })
}

fn reason_name(r: TriggerReason) -> &'static str {
    match r {
        TriggerReason::Period => "period",
        TriggerReason::Rule => "rule",
        TriggerReason::Arrival => "arrival",
        TriggerReason::ZenoGuard => "zeno-guard",
        TriggerReason::Heartbeat => "heartbeat",
        TriggerReason::Horizon => "horizon",
    }
}

/// The trace record of a prediction (`None` for an invalid reason code).
pub fn prediction_record(p: &PredictionMsg) -> Option<PredictionRecord> {
    Some(PredictionRecord {
        seq: p.header.seq,
        t_ns: p.header.t_ns,
        update_index: p.update_index,
        t_k_ns: p.t_k_ns,
        t_next_ns: p.t_next_ns,
        reason: reason_name(TriggerReason::from_code(p.reason)?).to_string(),
        plan_version: p.plan_version,
    })
}

/// The prediction of a trace record (`None` for an unknown reason name).
pub fn prediction_message(r: &PredictionRecord) -> Option<PredictionMsg> {
    let reason = TriggerReason::ALL
        .into_iter()
        .find(|x| reason_name(*x) == r.reason)?;
    Some(PredictionMsg {
        header: Header {
            t_ns: r.t_ns,
            seq: r.seq,
        },
        update_index: r.update_index,
        t_k_ns: r.t_k_ns,
        t_next_ns: r.t_next_ns,
        reason: reason.code(),
        plan_version: r.plan_version,
    })
}

/// The trace record of a plan.
pub fn plan_record(h: &PlanHeader, segments: &[PlanSegmentWire]) -> PlanRecord {
    PlanRecord {
        version: h.version,
        start: PoseRecord {
            x: h.start_x,
            y: h.start_y,
            theta: h.start_theta,
        },
        segments: segments
            .iter()
            .map(|s| SegmentRecord {
                duration_ns: s.duration_ns,
                v: s.v,
                w: s.w,
            })
            .collect(),
    }
}

/// The plan message of a trace record.
pub fn plan_message(r: &PlanRecord) -> (PlanHeader, Vec<PlanSegmentWire>) {
    let segments: Vec<PlanSegmentWire> = r
        .segments
        .iter()
        .map(|s| PlanSegmentWire {
            duration_ns: s.duration_ns,
            v: s.v,
            w: s.w,
        })
        .collect();
    let header = PlanHeader {
        header: Header::at(0),
        version: r.version,
        start_x: r.start.x,
        start_y: r.start.y,
        start_theta: r.start.theta,
        segment_count: segments.len() as u32,
    };
    (header, segments)
}
