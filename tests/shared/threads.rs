//! Two tests per core for a test binary that includes this module (`#[path]`: tests/stc and
//! tests/crates), unless `RUST_TEST_THREADS` (or `--test-threads`, which wins over it) says
//! otherwise. Half of their tests wait (on processes, the wall clock, a browser, a peer
//! timeout) and half are CPU-bound. Measured on 2 cores: the system tests took 98 s with one
//! test per core (the cores busy half the time) and 76-80 s with two; the crates' tests 20.2 s
//! and 16.1 s.

/// libtest reads the variable once `main` runs, so it is set before.
#[ctor::ctor(unsafe)]
fn two_tests_per_core() {
    if std::env::var_os("RUST_TEST_THREADS").is_none() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        // Sound: nothing else runs before `main`.
        std::env::set_var("RUST_TEST_THREADS", (2 * cores).to_string());
    }
}
