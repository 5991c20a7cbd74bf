//! The `stc` command end to end, in one test binary: the command lines (`cli_*`), the whole
//! system through `stc run` (`system`), fleets on the shared medium (`fleet`), and the live
//! viewer with real clients (`live_viewer`: `stc replay`; `live_run`: `stc run --live`).
//!
//! Half of these tests wait on the wall clock (a wall-clock run, a browser, a peer timeout)
//! and half are CPU-bound simulated-time runs, so the binary runs two tests per core.

mod cli_channel;
mod cli_simulate;
mod cross_host;
mod fleet;
mod live_run;
mod live_viewer;
mod system;

/// The `stc` binary under test.
pub(crate) fn stc() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_stc"))
}

/// Two tests per core unless `RUST_TEST_THREADS` (or `--test-threads`, which wins over it)
/// says otherwise: libtest reads the variable once `main` runs, so it is set before. With one
/// test per core the two cores were busy half the time (98 s on 2 cores; two per core 76-80 s,
/// 1.7 cores busy).
#[ctor::ctor(unsafe)]
fn two_tests_per_core() {
    if std::env::var_os("RUST_TEST_THREADS").is_none() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        // Sound: nothing else runs before `main`.
        std::env::set_var("RUST_TEST_THREADS", (2 * cores).to_string());
    }
}
