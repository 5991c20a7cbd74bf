//! Which core a sim run's lockstep loop is pinned to. Runs at the same time on one machine
//! (a sweep script, the system tests) take the cores in turn instead of all sharing the
//! first one, which left the other cores idle while every loop queued on one.
//!
//! A claim is an advisory lock (`flock`) on one file per core and slot, in a folder under the
//! temporary directory. The kernel drops the lock when its process ends, however it ends, so
//! a killed launcher leaves no stale claim. The lock only guides the choice: a run that finds
//! every slot taken, or cannot use the folder, pins to the first core as before.

use std::fs::{File, OpenOptions};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// Runs one core may carry before the choice gives up and falls back to the first core.
const SLOTS_PER_CORE: usize = 64;

/// The core a run's loop is pinned to, held until the value is dropped.
#[derive(Debug)]
pub struct CoreClaim {
    cpu: usize,
    /// The locked slot file; `None` for a core given on the command line, or the fallback.
    _lock: Option<File>,
}

impl CoreClaim {
    /// The core the user asked for (`--cpu N`): taken as given, whatever other runs hold.
    pub fn given(cpu: usize) -> Self {
        Self { cpu, _lock: None }
    }

    /// The core among `allowed` that the fewest other runs hold, the first such in `allowed`'s
    /// order; `None` if `allowed` is empty (the affinity mask could not be read: no pinning).
    pub fn least_claimed(allowed: &[usize]) -> Option<Self> {
        Self::least_claimed_in(&claims_folder(), allowed)
    }

    /// [`CoreClaim::least_claimed`] with the claims kept in `folder`.
    pub fn least_claimed_in(folder: &Path, allowed: &[usize]) -> Option<Self> {
        let first = *allowed.first()?;
        if let Err(e) = ensure_shared_folder(folder) {
            tracing::debug!("{}: {e}; pinning to core {first}", folder.display());
            return Some(Self::given(first));
        }
        // Slot 0 of every core, then slot 1 of every core, …: the first free slot is on a core
        // that carries no more runs than any other.
        for slot in 0..SLOTS_PER_CORE {
            for &cpu in allowed {
                if let Some(lock) = try_lock(&folder.join(format!("cpu{cpu}-slot{slot}.lock"))) {
                    return Some(Self {
                        cpu,
                        _lock: Some(lock),
                    });
                }
            }
        }
        Some(Self::given(first))
    }

    /// The claimed core.
    pub fn cpu(&self) -> usize {
        self.cpu
    }
}

/// Where every user's runs keep their claims.
fn claims_folder() -> PathBuf {
    std::env::temp_dir().join("stc-cores")
}

/// Creates `folder` if needed, writable by every user and sticky (like /tmp itself), so that
/// runs of different users see each other's claims.
fn ensure_shared_folder(folder: &Path) -> std::io::Result<()> {
    if !folder.is_dir() {
        std::fs::create_dir_all(folder)?;
        // Best effort: another user's launcher may have created it first.
        let _ = std::fs::set_permissions(folder, std::fs::Permissions::from_mode(0o1777));
    }
    Ok(())
}

/// An exclusive lock on `path` if no one holds one; `None` if it is held or cannot be opened.
fn try_lock(path: &Path) -> Option<File> {
    // Another user's slot file is not writable by this one; `flock` needs only an open file.
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .or_else(|_| File::open(path))
        .ok()?;
    file.try_lock().ok()?;
    Some(file)
}
