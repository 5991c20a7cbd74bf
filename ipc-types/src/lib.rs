//! Every message type, service name and QoS setting of the system, in one place.
//!
//! The five services (trajectory generator, plant, scheduler, controller, monitor) and the
//! launcher exchange the messages of [`messages`] over iceoryx2 publish-subscribe. Each topic
//! ([`TopicId`]) is opened through one function ([`open_measurement`], [`open_command`], …),
//! so every process uses the same service name and QoS ([`TopicId::qos`]):
//!
//! * subscriber buffer large enough for a lockstep run, safe overflow **off**, and a publisher
//!   that **blocks** when a buffer is full: nothing is ever dropped silently;
//! * history 1 for [`TopicId::Plan`] and [`TopicId::Status`] (a late subscriber gets the latest
//!   one), 0 elsewhere;
//! * names `stc/<run_id>/robot<id>/<topic>` ([`Namespace`]);
//! * each publish-subscribe service paired with an event service of the same name; the
//!   publisher notifies after each send (a subscriber cannot be attached to a `WaitSet`).
//!
//! The ports themselves (sequence numbers, notification, counting, waiting) are wrapped by the
//! `stc-runtime` crate.

#![warn(missing_docs)]

pub mod contract;
pub mod convert;
pub mod messages;
pub mod topic;

pub use contract::{Contract, Refusal, SliceContract};
pub use iceoryx2;
pub use messages::*;
pub use topic::*;

/// Plan message: user header and slice element.
pub type PlanTopic = SliceTopic<PlanHeader>;
/// Ground-truth message: user header and slice element.
pub type GroundTruthTopic = SliceTopic<GroundTruthHeader>;

// Every topic has a slot in the per-topic count arrays of `Status`.
const _: () = assert!(TopicId::COUNT <= COUNT_SLOTS);
// The in-process fleet puts on the air the bytes of the messages the services send.
const _: () = assert!(stc_core::fleet::MEASUREMENT_BYTES as usize == core::mem::size_of::<Measurement>());
const _: () = assert!(stc_core::fleet::COMMAND_BYTES as usize == core::mem::size_of::<Command>());
