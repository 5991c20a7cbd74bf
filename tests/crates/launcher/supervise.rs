//! The process supervisor: a killed process's exit says where its threads were.

use stc::supervise::{threads_of, ProcessGroup};
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn a_killed_process_reports_where_its_threads_were() {
    let mut group = ProcessGroup::new();
    // A process that ignores SIGTERM (an ignored signal stays ignored across exec) is
    // killed after the grace, and its exit says what its threads were doing.
    let mut sleeper = Command::new("sh");
    sleeper.args(["-c", "trap '' TERM; exec sleep 30"]);
    let pid = group.spawn("sleeper", sleeper).unwrap();
    // Once it is `sleep`, the shell has set the trap (a fixed wait was too short on a loaded
    // machine: the shell died of the SIGTERM itself).
    let deadline = Instant::now() + Duration::from_secs(10);
    while std::fs::read_to_string(format!("/proc/{pid}/comm")).unwrap_or_default() != "sleep\n" {
        assert!(Instant::now() < deadline, "the sleeper never became `sleep`");
        std::thread::sleep(Duration::from_millis(5));
    }
    let exits = group.stop_all(Duration::from_millis(100));
    assert_eq!(exits.len(), 1);
    let e = &exits[0];
    assert_eq!((e.service.as_str(), e.signal), ("sleeper", Some(libc::SIGKILL)));
    let threads = e
        .killed_while
        .as_deref()
        .unwrap_or_else(|| panic!("the killed process's threads: {e:?}"));
    assert!(threads.starts_with("sleep S"), "{threads}");
    assert!(
        e.describe().contains("[its threads then: sleep S"),
        "{}",
        e.describe()
    );
    assert_eq!(threads_of(u32::MAX), "gone");
    let own = threads_of(std::process::id());
    assert!(own.split("; ").all(|t| t.split(' ').count() >= 2), "{own}");
}
