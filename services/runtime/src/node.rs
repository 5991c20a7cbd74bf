//! Node creation: configuration built in code, log levels, and dead-node cleanup.

use anyhow::{Context, Result};
use iceoryx2::node::{NodeCleanupFailure, NodeView};
use iceoryx2::prelude::*;
use ipc_types::Svc;

/// The iceoryx2 configuration every process uses, built in code so that no config file is
/// looked up (and no "No config file was loaded" warning is printed).
///
/// It is iceoryx2's default configuration (prefix `iox2_`, dead-node cleanup on node creation
/// and service open) made explicit; runs are separated by the service names' name space, not
/// by the prefix, so the launcher and the services always see each other. One change: the
/// node and service description files go under [`ICEORYX_ROOT`] on the shared-memory tmpfs
/// (where iceoryx2 keeps the shared memory itself) instead of `/tmp/iceoryx2/`, when
/// `/dev/shm` exists.
pub fn iceoryx_config() -> Config {
    let mut config = Config::default();
    config.global.node.cleanup_dead_nodes_on_creation = true;
    config.global.node.cleanup_dead_nodes_on_destruction = true;
    config.global.service.cleanup_dead_nodes_on_open = true;
    if std::path::Path::new("/dev/shm").is_dir() {
        if let Ok(root) = Path::new(ICEORYX_ROOT.as_bytes()) {
            config.global.set_root_path(&root);
        }
    }
    config
}

/// Where every process keeps iceoryx2's node and service description files (see
/// [`iceoryx_config`]). Each process of a run creates, locks, `fsync`s and removes dozens of
/// them (about 35 `fsync`s per process at start-up); on a disk file system that was half of a
/// short run's wall time (a 4-update run: 86 → 44 ms, a Lyapunov run 211 → 160 ms;
/// BENCHMARKS.md). They describe live processes only, so a tmpfs, emptied at reboot, suits them.
pub const ICEORYX_ROOT: &str = "/dev/shm/iceoryx2/";

/// iceoryx2 falls back to its *global* config (looked up in files, with a "No config file was
/// loaded" warning) when it cleans up a dead node whose details are gone. Initialise that
/// global config once, with iceoryx2's logging silenced, so that the warning never appears.
fn init_global_config_quietly() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        set_log_level(LogLevel::Fatal);
        // Make that global config ours (its root path, ICEORYX_ROOT), so that such a cleanup
        // looks where the dead node's files are. iceoryx2 takes a global config only from a
        // file: write ours to a file of this process, load it, remove it.
        let _ = setup_global_config(&iceoryx_config());
        let _ = Config::global_config();
        set_iceoryx_log_level();
    });
}

fn setup_global_config(config: &Config) -> Option<()> {
    let text = toml::to_string(config).ok()?;
    let path = std::env::temp_dir().join(format!("stc-iceoryx2-config-{}.toml", std::process::id()));
    std::fs::write(&path, text).ok()?;
    let loaded = path
        .to_str()
        .and_then(|p| FilePath::new(p.as_bytes()).ok())
        .map(|file| Config::setup_global_config_from_file(&file).is_ok());
    let _ = std::fs::remove_file(&path);
    loaded.filter(|ok| *ok).map(|_| ())
}

/// iceoryx2's default log level when `RUST_LOG` says nothing that applies to it.
pub const DEFAULT_ICEORYX_LOG_LEVEL: LogLevel = LogLevel::Warn;

/// The tracing filter used when `RUST_LOG` is unset.
/// (Zenoh, in the link bridge, logs its session life at info: warnings only.)
pub const DEFAULT_LOG_FILTER: &str = "info,zenoh=warn";

fn parse_level(s: &str) -> Option<LogLevel> {
    match s.trim().to_ascii_lowercase().as_str() {
        "trace" => Some(LogLevel::Trace),
        "debug" => Some(LogLevel::Debug),
        "info" => Some(LogLevel::Info),
        "warn" | "warning" => Some(LogLevel::Warn),
        "error" => Some(LogLevel::Error),
        "off" => Some(LogLevel::Fatal),
        _ => None,
    }
}

/// The iceoryx2 log level that a `RUST_LOG`-style filter asks for: the level of a directive
/// whose target is a prefix of `iceoryx2…` (e.g. `iceoryx2=debug`), else the global level
/// (e.g. `debug`), else [`DEFAULT_ICEORYX_LOG_LEVEL`].
pub fn iceoryx_level_for_filter(filter: Option<&str>) -> LogLevel {
    let Some(filter) = filter else {
        return DEFAULT_ICEORYX_LOG_LEVEL;
    };
    let mut global = None;
    let mut specific = None;
    for directive in filter.split(',').map(str::trim).filter(|d| !d.is_empty()) {
        match directive.split_once('=') {
            None => {
                if let Some(level) = parse_level(directive) {
                    global = Some(level);
                }
            }
            Some((target, level)) => {
                let target = target.split('[').next().unwrap_or("").trim();
                let applies =
                    !target.is_empty() && ("iceoryx2".starts_with(target) || target.starts_with("iceoryx2"));
                if applies {
                    if let Some(level) = parse_level(level) {
                        specific = Some(level);
                    }
                }
            }
        }
    }
    specific.or(global).unwrap_or(DEFAULT_ICEORYX_LOG_LEVEL)
}

/// Sets iceoryx2's own log level from `RUST_LOG` (see [`iceoryx_level_for_filter`]);
/// `IOX2_LOG_LEVEL`, if set, overrides it. iceoryx2 filters by this level first; its messages
/// then go through the `tracing` subscriber and its filter.
pub fn set_iceoryx_log_level() {
    let rust_log = std::env::var("RUST_LOG").ok();
    set_log_level_from_env_or(iceoryx_level_for_filter(rust_log.as_deref()));
}

/// Sets iceoryx2's log level, then installs a `tracing` subscriber writing to stderr, filtered
/// by `RUST_LOG` (default [`DEFAULT_LOG_FILTER`]). Calling it again is harmless.
pub fn init_logging() {
    set_iceoryx_log_level();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG_FILTER));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// What [`cleanup_dead_nodes`] found and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Nodes whose process is alive.
    pub alive: usize,
    /// Nodes whose process died without cleaning up.
    pub dead: usize,
    /// Dead nodes whose stale resources this call removed.
    pub cleaned: usize,
    /// Dead nodes already being (or already) cleaned up by another process.
    pub skipped: usize,
    /// Dead nodes whose cleanup failed (e.g. insufficient permissions).
    pub failed: usize,
    /// Nodes whose state could not be determined (inaccessible or undefined).
    pub unknown: usize,
}

/// Lists every node under `config` (`Node::list`) and removes the stale resources of the dead
/// ones through iceoryx2 (`DeadNodeView::try_remove_stale_resources`). Files under
/// `/dev/shm` or `/tmp/iceoryx2` are never touched directly.
pub fn cleanup_dead_nodes(config: &Config) -> Result<CleanupReport> {
    init_global_config_quietly();
    let mut report = CleanupReport::default();
    Node::<Svc>::list(config, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => {
                report.dead += 1;
                let name = view
                    .details()
                    .as_ref()
                    .map(|d| d.name().as_str().to_string())
                    .unwrap_or_default();
                match view.try_remove_stale_resources() {
                    Ok(()) => {
                        report.cleaned += 1;
                        tracing::info!(node = %name, "removed the stale resources of a dead iceoryx2 node");
                    }
                    Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp)
                    | Err(NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) => report.skipped += 1,
                    Err(e) => {
                        report.failed += 1;
                        // e.g. a node killed while it was creating a service: iceoryx2 0.10
                        // cannot remove it (its directory keeps a tag of a service that never
                        // existed). Harmless; reported at debug level to keep starts quiet.
                        tracing::debug!(node = %name, error = %e, "could not clean up a dead iceoryx2 node");
                    }
                }
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => report.unknown += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow::anyhow!("listing iceoryx2 nodes failed: {e:?}"))?;
    Ok(report)
}

/// Creates a node named `name` with [`iceoryx_config`], after setting iceoryx2's log level and
/// cleaning up dead nodes' stale resources. iceoryx2 handles SIGINT/SIGTERM itself; loops
/// stop on the reactor's [`Wake::Terminate`](crate::Wake::Terminate).
pub fn create_node(name: &str) -> Result<Node<Svc>> {
    set_iceoryx_log_level();
    init_global_config_quietly();
    let config = iceoryx_config();
    let report = cleanup_dead_nodes(&config)?;
    if report.dead > 0 {
        tracing::debug!(?report, "dead-node cleanup before creating node {name}");
    }
    let node_name = NodeName::new(name).map_err(|e| anyhow::anyhow!("node name {name:?}: {e:?}"))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Svc>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))
        .with_context(|| format!("creating iceoryx2 node {name:?}"))
}
