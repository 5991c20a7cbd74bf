//! Which core a sim run's loop takes: runs at the same time take the cores in turn.

use stc::cores::CoreClaim;
use std::os::unix::process::CommandExt;
use std::process::Command;
use std::time::{Duration, Instant};

fn claim(folder: &std::path::Path) -> CoreClaim {
    CoreClaim::least_claimed_in(folder, &[3, 5]).expect("a core")
}

#[test]
fn runs_at_the_same_time_take_the_cores_in_turn_and_a_dropped_claim_is_free_again() {
    let dir = tempfile::tempdir().unwrap();
    let first = claim(dir.path());
    let second = claim(dir.path());
    let third = claim(dir.path());
    assert_eq!((first.cpu(), second.cpu(), third.cpu()), (3, 5, 3));
    drop(second);
    assert_eq!(claim(dir.path()).cpu(), 5, "core 5 carries one run fewer");
}

#[test]
fn a_claim_held_by_another_process_counts_until_that_process_is_killed() {
    let dir = tempfile::tempdir().unwrap();
    let slot = dir.path().join("cpu3-slot0.lock");
    // flock(1) holds the lock as long as it runs; killed, the kernel drops it. Its own
    // process group, so that its `sleep` is killed with it.
    let mut holder = Command::new("flock")
        .arg("-x")
        .arg(&slot)
        .args(["sleep", "30"])
        .process_group(0)
        .spawn()
        .expect("flock(1) from util-linux");
    let deadline = Instant::now() + Duration::from_secs(10);
    while !slot.exists() {
        assert!(Instant::now() < deadline, "flock did not create {slot:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
    // The file exists before flock(1) holds it: wait until a claim can no longer take it.
    let taken = loop {
        let c = claim(dir.path());
        if c.cpu() == 5 {
            break c;
        }
        drop(c);
        assert!(Instant::now() < deadline, "flock(1) never held {slot:?}");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(claim(dir.path()).cpu(), 3, "core 3's second slot");
    // SAFETY: kill(2) of the process group just started, whose leader is not yet reaped.
    assert_eq!(unsafe { libc::kill(-(holder.id() as i32), libc::SIGKILL) }, 0);
    holder.wait().unwrap();
    assert_eq!(claim(dir.path()).cpu(), 3, "the killed holder's slot is free");
    drop(taken);
}

#[test]
fn without_a_usable_folder_the_run_pins_to_the_first_core_and_without_cores_not_at_all() {
    let dir = tempfile::tempdir().unwrap();
    let file_in_the_way = dir.path().join("claims");
    std::fs::write(&file_in_the_way, "").unwrap();
    let a = CoreClaim::least_claimed_in(&file_in_the_way, &[3, 5]).unwrap();
    let b = CoreClaim::least_claimed_in(&file_in_the_way, &[3, 5]).unwrap();
    assert_eq!((a.cpu(), b.cpu()), (3, 3));
    assert!(CoreClaim::least_claimed_in(dir.path(), &[]).is_none());
}
