//! Process supervision: start the services as child processes, learn at once when one ends,
//! and make sure none outlives the launcher.

use anyhow::{Context, Result};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How a supervised process ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Exit {
    /// The service's name.
    pub service: String,
    /// Its exit code, if it exited.
    pub code: Option<i32>,
    /// The signal that killed it, if any.
    pub signal: Option<i32>,
    /// For a process the launcher had to kill: where its threads were then (see
    /// [`threads_of`]).
    pub killed_while: Option<String>,
}

impl Exit {
    fn from_status(service: &str, status: ExitStatus) -> Self {
        Self {
            service: service.to_string(),
            code: status.code(),
            signal: status.signal(),
            killed_while: None,
        }
    }

    /// True for a clean exit (code 0).
    pub fn success(&self) -> bool {
        self.code == Some(0)
    }

    /// "exited with code 3" / "was killed by signal 9 (SIGKILL)".
    pub fn describe(&self) -> String {
        let how = match (self.code, self.signal) {
            (Some(c), _) => format!("exited with code {c}"),
            (None, Some(s)) => format!("was killed by signal {s} ({})", signal_name(s)),
            _ => "ended".to_string(),
        };
        match &self.killed_while {
            Some(threads) => format!("{how} [its threads then: {threads}]"),
            None => how,
        }
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        _ => "signal",
    }
}

/// A group of child processes, each watched by a thread blocked in `wait()`, so the launcher
/// learns of an exit as it happens.
pub struct ProcessGroup {
    pids: Vec<(String, u32)>,
    /// Per child: kept off the pinned core altogether (see [`ProcessGroup::spawn_off_core`]).
    off_core: Vec<bool>,
    alive: Arc<Mutex<Vec<bool>>>,
    exits_tx: Sender<Exit>,
    exits: Receiver<Exit>,
}

impl Default for ProcessGroup {
    fn default() -> Self {
        Self::new()
    }
}

impl ProcessGroup {
    /// An empty group.
    pub fn new() -> Self {
        let (exits_tx, exits) = channel();
        Self {
            pids: Vec::new(),
            off_core: Vec::new(),
            alive: Arc::new(Mutex::new(Vec::new())),
            exits_tx,
            exits,
        }
    }

    /// Starts `command` as the service `name`. The child is killed by the kernel if the
    /// launcher dies (PR_SET_PDEATHSIG), so nothing is left behind even after a SIGKILL.
    pub fn spawn(&mut self, name: &str, command: Command) -> Result<u32> {
        self.spawn_placed(name, command, false)
    }

    /// Like [`spawn`](Self::spawn), for a child that must stay off the pinned core: with
    /// [`set_affinity`](Self::set_affinity)`(Some(cpu))` every one of its threads goes where
    /// the other children's helper threads go (the live viewer).
    pub fn spawn_off_core(&mut self, name: &str, command: Command) -> Result<u32> {
        self.spawn_placed(name, command, true)
    }

    fn spawn_placed(&mut self, name: &str, mut command: Command, off_core: bool) -> Result<u32> {
        // SAFETY: prctl and getppid are async-signal-safe; nothing else runs in the child
        // between fork and exec.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        command.stdin(Stdio::null());
        let child: Child = command
            .spawn()
            .with_context(|| format!("starting service {name}"))?;
        let pid = child.id();
        let index = self.pids.len();
        self.pids.push((name.to_string(), pid));
        self.off_core.push(off_core);
        self.alive.lock().expect("lock").push(true);
        let tx = self.exits_tx.clone();
        let alive = Arc::clone(&self.alive);
        let service = name.to_string();
        std::thread::spawn(move || {
            // SIGINT/SIGTERM must reach the launcher's main thread, which waits in the reactor.
            block_termination_signals();
            let mut child = child;
            let exit = match child.wait() {
                Ok(status) => Exit::from_status(&service, status),
                Err(_) => Exit {
                    service: service.clone(),
                    code: None,
                    signal: None,
                    killed_while: None,
                },
            };
            // Under the lock: whoever sees this child not running finds its exit queued.
            let mut alive = alive.lock().expect("lock");
            alive[index] = false;
            let _ = tx.send(exit);
        });
        Ok(pid)
    }

    /// The services' names and process ids.
    pub fn pids(&self) -> &[(String, u32)] {
        &self.pids
    }

    /// Number of children still running.
    pub fn running(&self) -> usize {
        self.alive.lock().expect("lock").iter().filter(|a| **a).count()
    }

    /// The next exit, waiting at most `timeout`.
    pub fn next_exit(&self, timeout: Duration) -> Option<Exit> {
        match self.exits.recv_timeout(timeout) {
            Ok(e) => Some(e),
            Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => None,
        }
    }

    /// Sets the CPU affinity of every child still running. `Some(cpu)` pins each child's
    /// main thread (in the services, the one that runs the event loop) to that core and moves
    /// its other threads (the monitor's trace writer) to the other cores this process may use,
    /// if there are any (a child spawned [off the core](Self::spawn_off_core): all of its
    /// threads); `None` lets every thread run on every core this process may use.
    /// Best effort: a child or thread that has just exited is skipped.
    pub fn set_affinity(&self, cpu: Option<usize>) {
        let allowed = allowed_cpus();
        let all = cpu_set(&allowed);
        let (main, helpers) = match cpu {
            Some(cpu) => {
                let others: Vec<usize> = allowed.iter().copied().filter(|c| *c != cpu).collect();
                let main = cpu_set(&[cpu]);
                let helpers = if others.is_empty() { main } else { cpu_set(&others) };
                (main, helpers)
            }
            None => (all, all),
        };
        let alive = self.alive.lock().expect("lock");
        for (i, (_, pid)) in self.pids.iter().enumerate() {
            if !alive[i] {
                continue;
            }
            let tids: Vec<u32> = std::fs::read_dir(format!("/proc/{pid}/task"))
                .map(|dir| {
                    dir.flatten()
                        .filter_map(|e| e.file_name().to_str()?.parse().ok())
                        .collect()
                })
                .unwrap_or_else(|_| vec![*pid]);
            for tid in tids {
                let set = if tid == *pid && !self.off_core[i] {
                    &main
                } else {
                    &helpers
                };
                // SAFETY: sched_setaffinity on a thread of a child we spawned and whose waiter
                // has not reaped it yet, with a fully initialised cpu_set_t.
                unsafe {
                    libc::sched_setaffinity(tid as i32, std::mem::size_of::<libc::cpu_set_t>(), set);
                }
            }
        }
    }

    /// Sends `signal` to every child still running.
    pub fn signal_all(&self, signal: i32) {
        let alive = self.alive.lock().expect("lock");
        for (i, (_, pid)) in self.pids.iter().enumerate() {
            if alive[i] {
                // SAFETY: kill(2) on a pid we spawned and whose waiter has not reaped it yet.
                unsafe {
                    libc::kill(*pid as i32, signal);
                }
            }
        }
    }

    /// Stops every child: SIGTERM, then SIGKILL for those still running after `grace`.
    /// Returns the exits collected meanwhile.
    pub fn stop_all(&self, grace: Duration) -> Vec<Exit> {
        let mut exits = Vec::new();
        self.signal_all(libc::SIGTERM);
        let deadline = Instant::now() + grace;
        while self.running() > 0 {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            if let Some(e) = self.next_exit(left) {
                exits.push(e);
            }
        }
        // What each one still running was doing, for the error that reports its kill.
        let mut stuck: Vec<(String, String)> = Vec::new();
        if self.running() > 0 {
            stuck = {
                let alive = self.alive.lock().expect("lock");
                self.pids
                    .iter()
                    .zip(alive.iter())
                    .filter(|(_, alive)| **alive)
                    .map(|((name, pid), _)| (name.clone(), threads_of(*pid)))
                    .collect()
            };
            self.signal_all(libc::SIGKILL);
            while self.running() > 0 {
                match self.next_exit(Duration::from_secs(2)) {
                    Some(e) => exits.push(e),
                    None => break,
                }
            }
        }
        // The exits queued since the last look: a child that ended on the signal before the
        // loop above looked is not running, and its exit is queued (the waiter sets both
        // under one lock).
        while let Some(e) = self.next_exit(Duration::ZERO) {
            exits.push(e);
        }
        for e in &mut exits {
            if let Some((_, threads)) = stuck.iter().find(|(n, _)| *n == e.service) {
                e.killed_while = Some(threads.clone());
            }
        }
        exits
    }
}

impl Drop for ProcessGroup {
    fn drop(&mut self) {
        if self.running() > 0 {
            self.signal_all(libc::SIGKILL);
        }
    }
}

/// Each thread of process `pid` as `name state wchan` (from `/proc/<pid>/task/*/`: `R` running,
/// `S` sleeping, `D` in the kernel, and the kernel function it waits in), `; `-separated.
pub fn threads_of(pid: u32) -> String {
    let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return "gone".to_string();
    };
    let read = |path: std::path::PathBuf| std::fs::read_to_string(path).unwrap_or_default();
    let mut threads: Vec<String> = dir
        .flatten()
        .map(|t| {
            let stat = read(t.path().join("stat"));
            // `pid (comm) state …`: the state follows the last ')'.
            let state = stat
                .rsplit_once(") ")
                .and_then(|(_, r)| r.split(' ').next())
                .unwrap_or("?");
            let wchan = read(t.path().join("wchan"));
            format!("{} {state} {}", read(t.path().join("comm")).trim(), wchan.trim())
        })
        .collect();
    threads.sort();
    threads.join("; ")
}

/// The CPU cores this process may run on (its affinity mask), in increasing order; empty if
/// the mask cannot be read.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: sched_getaffinity fills a local, zero-initialised cpu_set_t of the size given.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&cpu| libc::CPU_ISSET(cpu, &set))
            .collect()
    }
}

fn cpu_set(cpus: &[usize]) -> libc::cpu_set_t {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes within it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus {
            libc::CPU_SET(c, &mut set);
        }
        set
    }
}

/// Makes the child started by `command` run only on core `cpu` (set between fork and exec,
/// so it holds from the child's first instruction and for every thread it starts).
pub fn pin_to_cpu(command: &mut Command, cpu: usize) {
    // SAFETY: sched_setaffinity is a plain system call (async-signal-safe); the set is built
    // on the child's stack between fork and exec.
    unsafe {
        command.pre_exec(move || {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// Hands the child started by `command` the open file `fd` as its file descriptor `target`
/// (set between fork and exec; the launcher's own descriptors are close-on-exec, so the child
/// gets this one and no other).
pub fn pass_fd(command: &mut Command, fd: std::os::fd::RawFd, target: std::os::fd::RawFd) {
    // SAFETY: dup2 and fcntl are async-signal-safe system calls on descriptors of the child.
    unsafe {
        command.pre_exec(move || {
            if fd == target {
                // dup2 onto itself keeps close-on-exec: clear it.
                let flags = libc::fcntl(fd, libc::F_GETFD);
                if flags < 0 || libc::fcntl(fd, libc::F_SETFD, flags & !libc::FD_CLOEXEC) < 0 {
                    return Err(std::io::Error::last_os_error());
                }
            } else if libc::dup2(fd, target) < 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// Blocks SIGINT and SIGTERM in the calling thread.
fn block_termination_signals() {
    // SAFETY: plain libc signal-set manipulation on a local set, for this thread only.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
    }
}
