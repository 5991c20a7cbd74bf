//! stc-link's integration tests, in one test binary (each one links Zenoh and iceoryx2:
//! one binary instead of five keeps a fresh clone's `cargo test` short).

mod peers;
mod python_robot;
mod wake_waitset;
mod wire_doc;
mod wire_fuzz;
