//! Every library crate's tests, unit tests included, through its public API, in one test binary
//! rather than one per crate (the libraries build none: `[lib] test = false`). Each binary
//! compiled its crate again and linked the whole dependency tree (Zenoh, iceoryx2, the
//! Foxglove SDK), and `cargo test` runs the binaries one after another (BENCHMARKS.md, "The
//! test suite on a fresh clone"). One crate's tests: `cargo test --test crates core::`.

mod core;
mod experiments;
mod ipc_types;
mod launcher;
mod link;
mod runtime;
mod tasks;
#[path = "../shared/threads.rs"]
mod threads;
mod trace;
mod viewer;
