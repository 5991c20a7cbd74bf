//! The process supervisor: a killed process's exit says where its threads were.

use stc::supervise::{threads_of, ProcessGroup};
use std::process::Command;
use std::time::Duration;

#[test]
fn a_killed_process_reports_where_its_threads_were() {
    let mut group = ProcessGroup::new();
    // A process that ignores SIGTERM (an ignored signal stays ignored across exec) is
    // killed after the grace, and its exit says what its threads were doing.
    let mut sleeper = Command::new("sh");
    sleeper.args(["-c", "trap '' TERM; exec sleep 30"]);
    group.spawn("sleeper", sleeper).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let exits = group.stop_all(Duration::from_millis(100));
    assert_eq!(exits.len(), 1);
    let e = &exits[0];
    assert_eq!((e.service.as_str(), e.signal), ("sleeper", Some(libc::SIGKILL)));
    let threads = e.killed_while.as_deref().expect("the killed process's threads");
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
