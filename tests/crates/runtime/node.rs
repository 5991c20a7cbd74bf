//! Node creation: the log level iceoryx2 gets from a filter, and its global config.

use std::time::Duration;

use iceoryx2::prelude::*;
use stc_runtime::{
    cleanup_dead_nodes, iceoryx_config, iceoryx_level_for_filter, DEFAULT_ICEORYX_LOG_LEVEL, ICEORYX_ROOT,
};

use super::{spawn_child, unique_ns, wait_child, CHILD_ENV};

#[test]
fn level_from_filter() {
    assert_eq!(iceoryx_level_for_filter(None), DEFAULT_ICEORYX_LOG_LEVEL);
    assert_eq!(
        iceoryx_level_for_filter(Some("stc=debug")),
        DEFAULT_ICEORYX_LOG_LEVEL
    );
    assert_eq!(iceoryx_level_for_filter(Some("debug")), LogLevel::Debug);
    assert_eq!(
        iceoryx_level_for_filter(Some("debug,iceoryx2=error")),
        LogLevel::Error
    );
    assert_eq!(
        iceoryx_level_for_filter(Some("iceoryx2_cal=trace")),
        LogLevel::Trace
    );
    assert_eq!(iceoryx_level_for_filter(Some("off")), LogLevel::Fatal);
}

/// Child of `the_global_config_is_ours`: iceoryx2 sets its global config once per process,
/// from whatever asks for it first (in this binary, other tests' nodes), so the check runs in a
/// process of its own.
#[test]
#[ignore = "run as a child process by the_global_config_is_ours"]
fn child_checks_its_global_config() {
    if std::env::var(CHILD_ENV).is_err() {
        return;
    }
    // Every node creation starts with this cleanup, which first makes iceoryx2's global config
    // (the one it falls back to for a dead node whose details are gone) ours.
    cleanup_dead_nodes(&iceoryx_config()).unwrap();
    assert_eq!(Config::global_config(), &iceoryx_config());
    if std::path::Path::new("/dev/shm").is_dir() {
        assert_eq!(
            iceoryx_config().global.root_path().to_string(),
            ICEORYX_ROOT.to_string()
        );
    }
}

#[test]
fn the_global_config_is_ours() {
    let ns = unique_ns("global-config");
    let mut child = spawn_child("node::child_checks_its_global_config", &ns);
    let status = wait_child(&mut child, Duration::from_secs(10));
    assert!(status.success(), "{status:?}");
}
