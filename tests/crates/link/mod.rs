//! stc-link's integration tests: peers over Zenoh, the Python robot, the wake wait set, the
//! wire format's document and its fuzzing.

mod peers;
mod python_robot;
mod wake_waitset;
mod wire_doc;
mod wire_fuzz;
