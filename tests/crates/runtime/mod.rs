//! The runtime's tests (stc-runtime). Here, those that go through iceoryx2 shared memory:
//! threads of one process, each with its own node, and a unique run id per test so that
//! parallel tests never share a service. Beside them, the process graph ([`graph`]) and node
//! creation ([`node`]).
//!
//! Why this file is long: the tests through iceoryx2 shared memory share one set of helpers
//! (unique run ids, threads as processes).

use std::io::{BufRead, BufReader};
use std::process::{Command as Process, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use clap::ValueEnum;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use ipc_types::{
    Command, GroundTruthHeader, Header, Measurement, Namespace, PlanHeader, PlanSegmentWire, PoseSampleWire,
    Svc, TopicId, ViewHeader, ViewItem,
};
use stc_runtime::{Reactor, Runtime, Timer, Wake};

mod graph;
mod node;

const CONNECT: Duration = Duration::from_secs(10);
const STALL: Duration = Duration::from_secs(10);

fn unique_ns(test: &str) -> Namespace {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    Namespace::new(format!("t-{test}-{}-{nanos}", std::process::id()), 0).unwrap()
}

fn median(v: &mut [Duration]) -> Duration {
    v.sort();
    v[v.len() / 2]
}

#[test]
fn ping_pong_measurement_command_through_the_reactor() {
    const N: u64 = 500;
    let ns = unique_ns("pingpong");

    let ns_s = ns.clone();
    let scheduler = thread::spawn(move || -> Result<()> {
        let rt = Runtime::new("test-scheduler", ns_s)?;
        let mut measurements = rt.subscriber::<Measurement>()?;
        let mut commands = rt.publisher::<Command>()?;
        let mut reactor = Reactor::new()?;
        let key = reactor.attach(&measurements)?;
        assert!(rt.wait_for_subscribers(&commands, 1, CONNECT)?);
        let mut expected = 1u64;
        while expected <= N {
            match reactor.wait(Some(STALL))? {
                Wake::Ready(ready) => {
                    assert!(ready.contains(key));
                    let mut got = Vec::new();
                    measurements.drain(|m| got.push(*m))?;
                    for m in got {
                        assert_eq!(m.header.seq, expected, "measurement seq");
                        assert_eq!(m.update_index, expected);
                        assert_eq!(m.x, expected as f64);
                        let seq = commands.publish(Command {
                            header: Header::at(m.header.t_ns),
                            update_index: m.update_index,
                            v: 2.0 * m.x,
                            w: -m.x,
                            ..Default::default()
                        })?;
                        assert_eq!(seq, expected, "command seq");
                        expected += 1;
                    }
                }
                other => bail!("scheduler: unexpected {other:?}"),
            }
        }
        assert_eq!(measurements.received(), N);
        assert_eq!(measurements.seq_gaps(), 0);
        assert_eq!(rt.counters().received_on(TopicId::Measurement), N);
        assert_eq!(rt.counters().published_on(TopicId::Command), N);
        Ok(())
    });

    let robot = thread::spawn(move || -> Result<Vec<Duration>> {
        let rt = Runtime::new("test-robot", ns)?;
        let mut commands = rt.subscriber::<Command>()?;
        let mut measurements = rt.publisher::<Measurement>()?;
        let mut reactor = Reactor::new()?;
        let key = reactor.attach(&commands)?;
        assert!(rt.wait_for_subscribers(&measurements, 1, CONNECT)?);
        let mut rtts = Vec::with_capacity(N as usize);
        for i in 1..=N {
            let t0 = Instant::now();
            let seq = measurements.publish(Measurement {
                header: Header::at(i as i64 * 1000),
                sample_time_ns: i as i64 * 1000,
                x: i as f64,
                update_index: i,
                ..Default::default()
            })?;
            assert_eq!(seq, i);
            let reply = loop {
                match reactor.wait(Some(STALL))? {
                    Wake::Ready(ready) => {
                        assert!(ready.contains(key));
                        if let Some(c) = commands.try_recv()? {
                            break c;
                        }
                    }
                    other => bail!("robot: unexpected {other:?}"),
                }
            };
            rtts.push(t0.elapsed());
            assert_eq!(reply.header.seq, i);
            assert_eq!(reply.update_index, i);
            assert_eq!(reply.v, 2.0 * i as f64);
            assert!(reply.is_finite());
            assert!(commands.try_recv()?.is_none(), "exactly one reply");
        }
        assert_eq!(commands.seq_gaps(), 0);
        assert_eq!(measurements.published(), N);
        let status = rt.status(
            ipc_types::ServiceId::Plant,
            0,
            ipc_types::ServiceState::Done,
            0,
            [0; ipc_types::StatusEvent::COUNT],
        );
        assert_eq!(status.published[TopicId::Measurement.index()], N);
        assert_eq!(status.received[TopicId::Command.index()], N);
        Ok(rtts)
    });

    let mut rtts = robot.join().unwrap().unwrap();
    scheduler.join().unwrap().unwrap();
    eprintln!(
        "ping-pong: {N} round trips, median {:?}, max {:?}",
        median(&mut rtts),
        rtts.last().unwrap()
    );
}

fn pose(i: usize) -> PoseSampleWire {
    PoseSampleWire {
        t_ns: i as i64 * 1_000_000,
        x: i as f64 * 0.5,
        y: -(i as f64),
        theta: (i as f64 * 1e-3).sin(),
    }
}

#[test]
fn slice_of_100k_samples_round_trips_intact() {
    const LENS: [usize; 4] = [10, 100_000, 3, 65_537];
    let ns = unique_ns("slice");
    let ready = Arc::new(AtomicBool::new(false));
    let received = Arc::new(AtomicBool::new(false));

    let ns_p = ns.clone();
    let ready_p = Arc::clone(&ready);
    let received_p = Arc::clone(&received);
    let publisher = thread::spawn(move || -> Result<()> {
        let rt = Runtime::new("test-plant", ns_p)?;
        let mut gt = rt.slice_publisher::<GroundTruthHeader>()?;
        assert!(rt.wait_for_subscribers(&gt, 1, CONNECT)?);
        // Publish only once the subscriber has connected to this publisher (as the services
        // do before they announce Ready): before that iceoryx2 may drop samples.
        wait_flag(&ready_p);
        for (k, len) in LENS.iter().enumerate() {
            let samples: Vec<PoseSampleWire> = (0..*len).map(pose).collect();
            let header = GroundTruthHeader {
                header: Header::at(k as i64),
                interval_index: k as u64,
                updates_before: k as u64 + 1,
                interval_start_ns: 0,
                interval_end_ns: samples.last().unwrap().t_ns,
                is_final: (k + 1 == LENS.len()) as u8,
            };
            assert_eq!(gt.publish(header, &samples)?, k as u64 + 1);
        }
        // Stay alive until everything was received, as the plant does until the run's Stop:
        // a publisher that grew its data segment (the 100k slice) and went away takes the
        // segment with it, and a subscriber that had not mapped it yet loses that sample
        // (iceoryx2 #1724, "Lost a sample ... when a sender has reallocated its data segment
        // and gone out of scope"; seen here under load).
        wait_flag(&received_p);
        Ok(())
    });

    let subscriber = thread::spawn(move || -> Result<()> {
        let rt = Runtime::new("test-monitor", ns)?;
        let mut gt = rt.slice_subscriber::<GroundTruthHeader>()?;
        let mut reactor = Reactor::new()?;
        reactor.attach(&gt)?;
        assert!(rt.wait_for_publishers(&gt, 1, CONNECT)?);
        ready.store(true, Ordering::SeqCst);
        let mut k = 0usize;
        let stall_at = std::time::Instant::now() + STALL;
        while k < LENS.len() {
            // A burst of publishes can lose a wake-up in iceoryx2 0.10 (`Reactor::consume`);
            // like the monitor, drain on a short watchdog timeout as well.
            match reactor.wait(Some(Duration::from_millis(10)))? {
                Wake::Timeout if std::time::Instant::now() > stall_at => {
                    bail!("monitor: stalled at message {k}")
                }
                Wake::Ready(_) | Wake::Timeout => {
                    gt.drain(|h, samples| {
                        assert_eq!(h.header.seq, k as u64 + 1);
                        assert_eq!(h.interval_index, k as u64);
                        assert_eq!(samples.len(), LENS[k]);
                        assert_eq!(h.is_final, (k + 1 == LENS.len()) as u8);
                        for (i, s) in samples.iter().enumerate() {
                            assert_eq!(*s, pose(i), "sample {i} of message {k}");
                        }
                        k += 1;
                    })?;
                }
                other => bail!("monitor: unexpected {other:?}"),
            }
        }
        received.store(true, Ordering::SeqCst);
        assert_eq!(gt.seq_gaps(), 0);
        Ok(())
    });

    publisher.join().unwrap().unwrap();
    subscriber.join().unwrap().unwrap();
}

#[test]
fn blocking_back_pressure_loses_nothing() {
    let buffer = TopicId::Measurement.qos().subscriber_buffer;
    let total = 10 * buffer as u64;
    let ns = unique_ns("backpressure");
    let draining = Arc::new(AtomicBool::new(false));
    let connected = Arc::new(AtomicBool::new(false));

    let ns_p = ns.clone();
    let draining_p = Arc::clone(&draining);
    let connected_p = Arc::clone(&connected);
    let publisher = thread::spawn(move || -> Result<()> {
        let rt = Runtime::new("test-bp-pub", ns_p)?;
        let mut p = rt.publisher::<Measurement>()?;
        assert!(rt.wait_for_subscribers(&p, 1, CONNECT)?);
        // Back-pressure holds only once the subscriber has connected to this publisher.
        wait_flag(&connected_p);
        for i in 1..=total {
            p.publish(Measurement {
                header: Header::at(i as i64),
                update_index: i,
                ..Default::default()
            })?;
            if i == buffer as u64 + 1 {
                // The subscriber's buffer holds `buffer` samples: this one could only be
                // delivered after the subscriber started taking samples.
                assert!(
                    draining_p.load(Ordering::SeqCst),
                    "publish {i} returned before the subscriber drained: it did not block"
                );
            }
        }
        Ok(())
    });

    let subscriber = thread::spawn(move || -> Result<()> {
        let rt = Runtime::new("test-bp-sub", ns)?;
        let mut s = rt.subscriber::<Measurement>()?;
        let mut reactor = Reactor::new()?;
        reactor.attach(&s)?;
        // Back-pressure holds only once the subscriber has connected to the publisher.
        assert!(rt.wait_for_publishers(&s, 1, CONNECT)?);
        connected.store(true, Ordering::SeqCst);
        // Let the publisher fill the buffer and block.
        thread::sleep(Duration::from_millis(300));
        draining.store(true, Ordering::SeqCst);
        let mut expected = 1u64;
        while expected <= total {
            match reactor.wait(Some(STALL))? {
                Wake::Ready(_) => {
                    s.drain(|m| {
                        assert_eq!(m.header.seq, expected);
                        expected += 1;
                    })?;
                }
                other => bail!("subscriber: unexpected {other:?} at {expected}"),
            }
        }
        assert_eq!(s.received(), total);
        assert_eq!(s.seq_gaps(), 0);
        Ok(())
    });

    publisher.join().unwrap().unwrap();
    subscriber.join().unwrap().unwrap();
}

#[test]
fn the_view_never_blocks_its_publisher_and_keeps_the_newest_frames() {
    let buffer = TopicId::View.qos().subscriber_buffer;
    let total = 10 * buffer as u64;
    let ns = unique_ns("view");
    let rt_sub = Runtime::new("test-view-sub", ns.clone()).unwrap();
    let mut sub = rt_sub.slice_subscriber::<ViewHeader>().unwrap();
    assert!(rt_sub.wait_for_peers(&sub, 0, CONNECT).unwrap());
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    // The publisher, with a subscriber connected that takes nothing until it is done: on any
    // other topic it would block at publish `buffer + 1`.
    let publisher = thread::spawn(move || -> Result<()> {
        let rt = Runtime::new("test-view-pub", ns)?;
        let mut p = rt.slice_publisher::<ViewHeader>()?;
        assert!(rt.wait_for_subscribers(&p, 1, CONNECT)?);
        let items = vec![ViewItem::default(); ViewHeader::MAX_ITEMS];
        for i in 1..=total {
            let header = ViewHeader {
                header: Header::at(i as i64),
                item_count: items.len() as u32,
                ..Default::default()
            };
            p.publish(header, &items)?;
        }
        done_tx.send(()).unwrap();
        // Keep the publisher (and its data segment) until the subscriber has read.
        thread::sleep(Duration::from_secs(2));
        Ok(())
    });
    assert!(rt_sub.wait_for_publishers(&sub, 1, CONNECT).unwrap());
    done_rx
        .recv_timeout(STALL)
        .expect("the view's publisher blocked on a subscriber that does not read");
    // The subscriber finds the newest `buffer` frames; the older ones were dropped.
    let mut seqs = Vec::new();
    sub.drain(|h, items| {
        assert_eq!(items.len(), ViewHeader::MAX_ITEMS);
        seqs.push(h.header.seq);
    })
    .unwrap();
    assert_eq!(seqs.len(), buffer, "{seqs:?}");
    let newest: Vec<u64> = (total - buffer as u64 + 1..=total).collect();
    assert_eq!(seqs, newest, "the newest frames are kept, in order");
    publisher.join().unwrap().unwrap();
}

#[test]
fn deadline_wait_is_never_early_and_wakes_at_its_deadline_with_every_timer() {
    let ns = unique_ns("deadline");
    let rt = Runtime::new("test-deadline", ns).unwrap();
    let s = rt.subscriber::<Command>().unwrap();
    for timer in Timer::value_variants().iter().copied() {
        let mut reactor = Reactor::with_timer(timer).unwrap();
        reactor.attach(&s).unwrap();
        let mut late = Vec::new();
        for offset_us in [300u64, 1_500, 2_700, 5_300, 12_700, 300, 900, 4_100] {
            let deadline = Instant::now() + Duration::from_micros(offset_us);
            let wake = reactor.wait_until(deadline).unwrap();
            let now = Instant::now();
            assert_eq!(wake, Wake::Timeout, "{timer:?}");
            assert!(now >= deadline, "{timer:?}: woke {:?} early", deadline - now);
            let lateness = now - deadline;
            // Only a gross error fails here (a timer never armed, or armed for the wrong
            // instant): on a loaded machine a wake-up can be tens of ms late (35.9 ms seen at
            // load ~15). How late each timer is: `cargo bench --bench lateness`.
            assert!(
                lateness < Duration::from_millis(500),
                "{timer:?}: {lateness:?} late"
            );
            late.push(lateness);
        }
        // A deadline in the past returns at once.
        assert_eq!(reactor.wait_until(Instant::now()).unwrap(), Wake::Timeout);
        // A plain timeout, also after a deadline timer was set and not waited for.
        let t0 = Instant::now();
        assert_eq!(
            reactor.wait(Some(Duration::from_millis(3))).unwrap(),
            Wake::Timeout
        );
        assert!(t0.elapsed() >= Duration::from_millis(3));
        let max = *late.iter().max().unwrap();
        eprintln!(
            "deadline wait, {}: median lateness {:?}, max {max:?}",
            timer.name(),
            median(&mut late),
        );
    }
}

#[test]
fn deadline_wait_still_reports_messages_with_every_timer() {
    for timer in Timer::value_variants().iter().copied() {
        let ns = unique_ns(&format!("deadline-msg-{}", timer.name()));
        let rt = Runtime::new("test-deadline-msg", ns).unwrap();
        let mut s = rt.subscriber::<Command>().unwrap();
        let mut p = rt.publisher::<Command>().unwrap();
        let mut reactor = Reactor::with_timer(timer).unwrap();
        let key = reactor.attach(&s).unwrap();
        assert!(rt.wait_for_subscribers(&p, 1, CONNECT).unwrap());
        p.publish(Command::default()).unwrap();
        let wake = reactor
            .wait_until(Instant::now() + Duration::from_secs(5))
            .unwrap();
        assert!(wake.has(key), "{timer:?}: {wake:?}");
        assert_eq!(s.try_recv().unwrap().unwrap().header.seq, 1);
        // Notifications were consumed: the next wait times out.
        assert_eq!(
            reactor.wait(Some(Duration::from_millis(2))).unwrap(),
            Wake::Timeout
        );
        // A message published by another process while the wait is under way ends it long
        // before its deadline.
        let ns_p = rt.namespace().clone();
        let publisher = thread::spawn(move || -> Result<()> {
            let rt = Runtime::new("test-deadline-msg-pub", ns_p)?;
            let mut p = rt.publisher::<Command>()?;
            assert!(rt.wait_for_subscribers(&p, 1, CONNECT)?);
            thread::sleep(Duration::from_millis(50));
            p.publish(Command::default())?;
            // Keep the publisher (and its data segment) until the subscriber has read.
            thread::sleep(Duration::from_millis(500));
            Ok(())
        });
        let t0 = Instant::now();
        let deadline = t0 + Duration::from_secs(3);
        let wake = loop {
            match reactor.wait_until(deadline).unwrap() {
                // A notification of the publisher's connection, before its message.
                Wake::Ready(_) if s.try_recv().unwrap().is_none() => continue,
                wake => break wake,
            }
        };
        assert!(matches!(wake, Wake::Ready(_)), "{timer:?}: {wake:?}");
        assert!(
            t0.elapsed() < Duration::from_secs(1),
            "{timer:?}: the message was reported {:?} after the wait began",
            t0.elapsed()
        );
        publisher.join().unwrap().unwrap();
    }
}

#[test]
fn late_plan_subscriber_gets_the_latest_plan() {
    let ns = unique_ns("plan-history");
    let rt = Runtime::new("test-plan", ns).unwrap();
    let mut plans = rt.slice_publisher::<PlanHeader>().unwrap();
    for version in 1..=2u64 {
        let segments = vec![
            PlanSegmentWire {
                duration_ns: 1_000_000_000,
                v: version as f64,
                w: 0.0,
            };
            version as usize
        ];
        plans
            .publish(
                PlanHeader {
                    version,
                    segment_count: segments.len() as u32,
                    ..Default::default()
                },
                &segments,
            )
            .unwrap();
    }
    let mut late = rt.slice_subscriber::<PlanHeader>().unwrap();
    assert!(rt.wait_for_subscribers(&plans, 1, CONNECT).unwrap());
    let sample = late
        .try_recv()
        .unwrap()
        .expect("history delivers the latest plan");
    assert_eq!(sample.header().version, 2);
    assert_eq!(sample.header().header.seq, 2);
    assert_eq!(sample.elements().len(), 2);
    assert!(sample.elements().iter().all(|s| s.v == 2.0));
    drop(sample);
    assert!(late.try_recv().unwrap().is_none(), "history is 1");
}

#[test]
fn a_new_publisher_wakes_the_subscribers_reactor() {
    let ns = unique_ns("publisher-appears");
    let rt = Runtime::new("test-appears-sub", ns.clone()).unwrap();
    let mut s = rt.subscriber::<Measurement>().unwrap();
    let mut reactor = Reactor::new().unwrap();
    let key = reactor.attach(&s).unwrap();
    let t = thread::spawn(move || {
        let rt = Runtime::new("test-appears-pub", ns).unwrap();
        let p = rt.publisher::<Measurement>().unwrap();
        thread::sleep(Duration::from_millis(200));
        drop(p);
    });
    // Woken by the publisher's creation, before it sends anything.
    let wake = reactor.wait(Some(STALL)).unwrap();
    assert!(wake.has(key), "{wake:?}");
    // The drain finds nothing but connects the subscriber to the new publisher.
    assert_eq!(s.drain(|_| {}).unwrap(), 0);
    assert_eq!(
        stc_runtime::Connectable::peer_count(&s),
        1,
        "one publisher registered"
    );
    // Woken again when it goes away.
    let wake = reactor.wait(Some(STALL)).unwrap();
    assert!(wake.has(key), "{wake:?}");
    t.join().unwrap();
}

#[test]
fn wait_for_subscribers_times_out_without_peers() {
    let ns = unique_ns("no-peers");
    let rt = Runtime::new("test-no-peers", ns).unwrap();
    let p = rt.publisher::<Measurement>().unwrap();
    let t0 = Instant::now();
    assert!(!rt.wait_for_subscribers(&p, 1, Duration::from_millis(20)).unwrap());
    assert!(t0.elapsed() >= Duration::from_millis(20));
}

#[test]
fn two_namespaces_do_not_see_each_other() {
    let a = Runtime::new("test-ns-a", unique_ns("ns-a")).unwrap();
    let b = Runtime::new("test-ns-b", unique_ns("ns-b")).unwrap();
    let mut pa = a.publisher::<Measurement>().unwrap();
    let mut sb = b.subscriber::<Measurement>().unwrap();
    assert_eq!(pa.subscriber_count(), 0);
    pa.publish(Measurement::default()).unwrap();
    assert!(sb.try_recv().unwrap().is_none());
}

// ---- child processes: signals, crashes and process-wide state must not touch this test process ----

const CHILD_ENV: &str = "STC_RUNTIME_TEST_CHILD";

/// Runs the ignored test `test` (its path below this module) alone in a child process of this
/// binary, with [`CHILD_ENV`] set to the run id of `ns`.
fn spawn_child(test: &str, ns: &Namespace) -> std::process::Child {
    // libtest names a test by its module path without the crate's name.
    let (_, module) = module_path!().split_once("::").unwrap();
    Process::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            &format!("{module}::{test}"),
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &ns.run_id)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap()
}

fn read_line_starting(lines: &mut impl Iterator<Item = std::io::Result<String>>, prefix: &str) -> String {
    for line in lines {
        let line = line.unwrap();
        // libtest prints "test <name> ... " without a newline before the child's own output.
        if let Some(pos) = line.find(prefix) {
            return line[pos + prefix.len()..].trim().to_string();
        }
    }
    panic!("child ended before printing {prefix:?}");
}

fn wait_child(child: &mut std::process::Child, timeout: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if t0.elapsed() > timeout {
            child.kill().ok();
            panic!("child did not exit within {timeout:?}");
        }
        thread::sleep(Duration::from_millis(10));
    }
}

/// Child of `sigterm_stops_a_blocked_reactor`: blocks in `Reactor::wait`.
#[test]
#[ignore = "run as a child process by sigterm_stops_a_blocked_reactor"]
fn child_blocks_in_reactor() {
    let Ok(run_id) = std::env::var(CHILD_ENV) else {
        return;
    };
    let rt = Runtime::new("test-sigterm-child", Namespace::new(run_id, 0).unwrap()).unwrap();
    let s = rt.subscriber::<Command>().unwrap();
    let mut reactor = Reactor::new().unwrap();
    reactor.attach(&s).unwrap();
    // The test harness runs this on a thread of its own; print the thread id so the parent
    // can direct the signal at the thread that sits in epoll, as in a one-thread service.
    let tid = unsafe { libc::syscall(libc::SYS_gettid) };
    println!("READY {tid}");
    // Bounded only so that a broken test cannot hang forever; the signal comes at once.
    let wake = reactor.wait(Some(Duration::from_secs(60))).unwrap();
    println!("WOKE {wake:?}");
    assert_eq!(wake, Wake::Terminate);
    // The signal is remembered.
    assert!(stc_runtime::termination_requested());
    assert_eq!(
        reactor.wait(Some(Duration::from_secs(5))).unwrap(),
        Wake::Terminate
    );
    println!("TERMINATED");
}

#[test]
fn sigterm_stops_a_blocked_reactor() {
    let ns = unique_ns("sigterm");
    let mut child = spawn_child("child_blocks_in_reactor", &ns);
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let tid: i64 = read_line_starting(&mut lines, "READY").parse().unwrap();
    // Let it reach epoll_wait.
    thread::sleep(Duration::from_millis(100));
    let pid = child.id() as i64;
    let rc = unsafe { libc::syscall(libc::SYS_tgkill, pid, tid, libc::SIGTERM) };
    assert_eq!(rc, 0, "tgkill failed");
    assert_eq!(read_line_starting(&mut lines, "WOKE"), "Terminate");
    read_line_starting(&mut lines, "TERMINATED");
    let status = wait_child(&mut child, Duration::from_secs(10));
    assert!(status.success(), "{status:?}");
}

/// Child of `dead_node_is_cleaned_up_after_sigkill`: holds a publisher until killed.
#[test]
#[ignore = "run as a child process by dead_node_is_cleaned_up_after_sigkill"]
fn child_holds_a_publisher() {
    let Ok(run_id) = std::env::var(CHILD_ENV) else {
        return;
    };
    let ns = Namespace::new(run_id, 0).unwrap();
    let name = Runtime::node_name("victim", &ns);
    let rt = Runtime::new(&name, ns).unwrap();
    let mut p = rt.publisher::<Measurement>().unwrap();
    let s = rt.subscriber::<Command>().unwrap();
    let mut reactor = Reactor::new().unwrap();
    reactor.attach(&s).unwrap();
    p.publish(Measurement::default()).unwrap();
    // Only now: a node killed while it creates a service leaves residue that iceoryx2 0.10
    // cannot clean up.
    println!("READY");
    let _ = reactor.wait(Some(Duration::from_secs(30)));
}

#[test]
fn dead_node_is_cleaned_up_after_sigkill() {
    let ns = unique_ns("sigkill");
    let victim = Runtime::node_name("victim", &ns);
    let mut child = spawn_child("child_holds_a_publisher", &ns);
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    read_line_starting(&mut lines, "READY");
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();

    let config = stc_runtime::iceoryx_config();
    let find_victim = || {
        let mut state = None;
        Node::<Svc>::list(&config, |n| {
            let (is_dead, name) = match &n {
                NodeState::Alive(v) => (false, v.details().as_ref().map(|d| d.name().to_string())),
                NodeState::Dead(v) => (true, v.details().as_ref().map(|d| d.name().to_string())),
                _ => (false, None),
            };
            if name.as_deref() == Some(victim.as_str()) {
                state = Some(is_dead);
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        })
        .unwrap();
        state
    };
    // Dead (or already cleaned up by a node created meanwhile in a parallel test).
    assert_ne!(find_victim(), Some(false), "victim still alive");
    // `failed` may count residue of other, older crashes; the victim must be gone.
    let report = stc_runtime::cleanup_dead_nodes(&config).unwrap();
    assert_eq!(find_victim(), None, "victim's resources remain: {report:?}");

    // The victim's topic can be reopened and used.
    let rt = Runtime::new("test-after-kill", ns).unwrap();
    let mut p = rt.publisher::<Measurement>().unwrap();
    let mut s = rt.subscriber::<Measurement>().unwrap();
    assert!(rt.wait_for_subscribers(&p, 1, CONNECT).unwrap());
    p.publish(Measurement::default()).unwrap();
    assert_eq!(s.try_recv().unwrap().unwrap().header.seq, 1);
}

/// Waits (at most `CONNECT`) until another thread of the test raises `flag`.
fn wait_flag(flag: &AtomicBool) {
    let deadline = std::time::Instant::now() + CONNECT;
    while !flag.load(Ordering::SeqCst) {
        assert!(
            std::time::Instant::now() < deadline,
            "the other side never got ready"
        );
        thread::sleep(Duration::from_millis(1));
    }
}

/// Child of `set_process_nice_reaches_every_thread`: lowers the priority of its whole process,
/// a thread started before included, and prints each thread's nice value.
#[test]
#[ignore = "run as a child process by set_process_nice_reaches_every_thread"]
fn child_sets_its_process_nice() {
    if std::env::var(CHILD_ENV).is_err() {
        return;
    }
    let (started_tx, started_rx) = std::sync::mpsc::channel();
    let (stop_tx, stop_rx) = std::sync::mpsc::channel::<()>();
    let other = thread::spawn(move || {
        started_tx.send(()).unwrap();
        stop_rx.recv().ok();
    });
    started_rx.recv().unwrap();
    stc_runtime::set_process_nice(7).unwrap();
    let mut nices = Vec::new();
    for entry in std::fs::read_dir("/proc/self/task").unwrap() {
        let tid: libc::id_t = entry.unwrap().file_name().to_str().unwrap().parse().unwrap();
        // getpriority returns the nice value itself (-1 is a valid one; errno tells errors).
        nices.push(unsafe { libc::getpriority(libc::PRIO_PROCESS, tid) });
    }
    stop_tx.send(()).unwrap();
    other.join().unwrap();
    println!("NICES {nices:?}");
}

#[test]
fn set_process_nice_reaches_every_thread() {
    let ns = unique_ns("nice");
    let mut child = spawn_child("child_sets_its_process_nice", &ns);
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let nices = read_line_starting(&mut lines, "NICES");
    let status = wait_child(&mut child, Duration::from_secs(10));
    assert!(status.success(), "{status:?}");
    let nices: Vec<i32> = nices
        .trim_matches(|c| c == '[' || c == ']')
        .split(", ")
        .map(|n| n.parse().unwrap())
        .collect();
    // libtest's main thread, the test's thread and the one it started, at least.
    assert!(nices.len() >= 3, "{nices:?}");
    assert!(nices.iter().all(|&n| n == 7), "{nices:?}");
}
