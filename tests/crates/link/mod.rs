//! stc-link's tests: peers over Zenoh, the Python robot, the wake wait set, the wire format's
//! document and its fuzzing, and each module's own (clock, handshake, keys, seq, session,
//! wire).

mod clock;
mod handshake;
mod keys;
mod peers;
mod python_robot;
mod seq;
mod session;
mod wake_waitset;
mod wire;
mod wire_doc;
mod wire_fuzz;
