//! The `stc` command end to end, in one test binary: the command lines (`cli_*`), the whole
//! system through `stc run` (`system`), fleets on the shared medium (`fleet`), runs split over
//! hosts (`cross_host`), and the live viewer with real clients (`live_viewer`: `stc replay`;
//! `live_run`: `stc run --live`). The library crates' own tests are tests/crates.
//!
//! Half of these tests wait on the wall clock (a wall-clock run, a browser, a peer timeout)
//! and half are CPU-bound simulated-time runs, so the binary runs two tests per core
//! (tests/shared/threads.rs).

mod cli_channel;
mod cli_simulate;
mod cross_host;
mod fleet;
mod live_run;
mod live_viewer;
mod system;
#[path = "../shared/threads.rs"]
mod threads;

use serde_json::Value;
use std::path::Path;
use std::process::Output;

/// The `stc` binary under test.
pub(crate) fn stc() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_stc"))
}

/// `stc args…`, run to its end.
pub(crate) fn output(args: &[&str]) -> Output {
    stc().args(args).output().expect("stc runs")
}

pub(crate) fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The JSON on the stdout of an `stc … --json` that succeeded.
pub(crate) fn json(o: &Output) -> Value {
    assert!(o.status.success(), "stc failed: {}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("JSON on stdout")
}

pub(crate) fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}
