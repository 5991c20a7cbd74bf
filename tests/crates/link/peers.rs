//! Two Zenoh links in one process, over 127.0.0.1: bounded connect, frames with sequence
//! checks and the wake hook, the handshake, the clock exchange, and peer loss by liveliness.

use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ipc_types::messages::{Header, Measurement};
use stc_link::handshake::{CentreRun, RobotHandshake};
use stc_link::wire::{ClockKind, Kind, Message};
use stc_link::{
    scenario_hash, CentreHandshake, Endpoint, HandshakeError, Keys, LinkConfig, LinkError, PeerEvent,
    Refusal, SeqCheck, StreamReceiver, ZenohLink,
};

/// A port that was free a moment ago.
fn free_port() -> SocketAddr {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap()
}

fn config(endpoint: Endpoint, timeout: Duration) -> LinkConfig {
    LinkConfig {
        connect_timeout: timeout,
        lease: Duration::from_millis(1000),
        ..LinkConfig::new(endpoint)
    }
}

/// A listening centre and a connected robot.
fn pair(wake: Option<stc_link::WakeHook>) -> (ZenohLink, ZenohLink) {
    for _ in 0..5 {
        let addr = free_port();
        let Ok(centre) = ZenohLink::open(
            &config(Endpoint::listen_on(addr), Duration::from_secs(5)),
            wake.clone(),
        ) else {
            continue; // the port was taken meanwhile
        };
        let robot =
            ZenohLink::open(&config(Endpoint::connect_to(addr), Duration::from_secs(5)), None).unwrap();
        return (centre, robot);
    }
    panic!("no free port for the centre");
}

#[test]
fn an_unreachable_peer_is_an_error_within_the_bound() {
    let addr = free_port(); // nothing listens there
    let start = Instant::now();
    let err = ZenohLink::open(
        &config(Endpoint::connect_to(addr), Duration::from_millis(800)),
        None,
    )
    .unwrap_err();
    let waited = start.elapsed();
    assert!(
        matches!(err, LinkError::Unreachable { timeout_ms: 800, .. }),
        "{err}"
    );
    assert!(err.to_string().contains(&addr.to_string()), "{err}");
    // Bounded: Zenoh's own bound, backed by the watchdog (bound + 1 s); far from a hang.
    assert!(waited < Duration::from_secs(10), "waited {waited:?}");
}

#[test]
fn a_peer_that_accepts_but_never_speaks_is_an_error_within_the_bound() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    // Accept connections and hold them open without a byte of Zenoh.
    let held = std::thread::spawn(move || {
        let mut conns = Vec::new();
        listener.set_nonblocking(true).unwrap();
        let until = Instant::now() + Duration::from_secs(8);
        while Instant::now() < until {
            if let Ok((c, _)) = listener.accept() {
                conns.push(c);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    });
    let start = Instant::now();
    let err = ZenohLink::open(
        &config(Endpoint::connect_to(addr), Duration::from_millis(800)),
        None,
    )
    .unwrap_err();
    assert!(matches!(err, LinkError::Unreachable { .. }), "{err}");
    assert!(
        start.elapsed() < Duration::from_secs(10),
        "waited {:?}",
        start.elapsed()
    );
    drop(held);
}

#[test]
fn listening_on_a_busy_port_fails_at_once() {
    let busy = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = busy.local_addr().unwrap();
    let err = ZenohLink::open(&config(Endpoint::listen_on(addr), Duration::from_secs(5)), None).unwrap_err();
    assert!(matches!(err, LinkError::Listen { .. }), "{err}");
}

#[test]
fn frames_cross_in_order_wake_the_consumer_and_are_sequence_checked() {
    let wakes = Arc::new(AtomicU64::new(0));
    let w = wakes.clone();
    let (centre, robot) = pair(Some(Arc::new(move || {
        w.fetch_add(1, Ordering::Relaxed);
    })));
    let keys = Keys::new("frames-test").unwrap();
    let uplink = centre.subscribe(&keys.uplink(0)).unwrap();
    let publisher = robot.publisher(&keys.uplink(0), 0).unwrap();
    // Wait until the subscription is known on the robot's side: send until one arrives.
    let first = Measurement {
        header: Header::at(0),
        ..Default::default()
    };
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut warmup = 0;
    while uplink.recv_timeout(Duration::from_millis(50)).is_none() {
        publisher.send(&Message::Measurement(first)).unwrap();
        warmup += 1;
        assert!(Instant::now() < deadline, "no frame crossed the link");
    }
    while uplink.recv_timeout(Duration::from_millis(200)).is_some() {}
    let mut rx = StreamReceiver::new(0, &[Kind::Measurement]);
    // Accept the warm-up numbers as if seen, then check the run's.
    let n = 200u64;
    for k in 0..n {
        let m = Measurement {
            header: Header::at(k as i64),
            update_index: k,
            x: k as f64 * 0.5,
            ..Default::default()
        };
        publisher.send(&Message::Measurement(m)).unwrap();
    }
    let mut got = Vec::new();
    while got.len() < n as usize {
        let Some(incoming) = uplink.recv_timeout(Duration::from_secs(5)) else {
            panic!("only {} of {n} frames arrived", got.len());
        };
        let frame = rx.accept(&incoming.bytes).unwrap();
        assert!(incoming.recv_ns > 0);
        let Message::Measurement(m) = frame.message else {
            panic!("not a measurement")
        };
        got.push((frame.envelope.stream_seq, m.update_index, m.x));
    }
    for (i, (seq, k, x)) in got.iter().enumerate() {
        assert_eq!(*k, i as u64);
        assert_eq!(*x, i as f64 * 0.5);
        assert_eq!(
            *seq,
            warmup + 1 + i as u64,
            "frames arrive in order, numbered per stream"
        );
    }
    // The warm-up frames were "missed" by this fresh receiver: counted, not refused.
    assert_eq!(rx.stats().seq.missing, warmup);
    // Every frame wakes the consumer: the hook runs on the Zenoh thread just after the frame
    // is queued, so the last ones may still be on their way when the queue is drained.
    let woken = Instant::now() + Duration::from_secs(5);
    while wakes.load(Ordering::Relaxed) <= n && Instant::now() < woken {
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(
        wakes.load(Ordering::Relaxed) > n,
        "{} wakes",
        wakes.load(Ordering::Relaxed)
    );
    assert_eq!(uplink.dropped(), 0);
    // A replayed frame is refused and counted; a foreign robot's or kind's frame too.
    let replay = |stream_seq| {
        let env = stc_link::Envelope {
            robot: 0,
            stream_seq,
            sent_ns: 0,
        };
        stc_link::wire::encode_to_vec(&env, &Message::Measurement(first)).unwrap()
    };
    assert_eq!(
        rx.accept(&replay(warmup + n)),
        Err(Refusal::Sequence(SeqCheck::Duplicate))
    );
    assert_eq!(
        rx.accept(&replay(warmup + 5)),
        Err(Refusal::Sequence(SeqCheck::Stale))
    );
    let other = robot.publisher(&keys.uplink(0), 1).unwrap();
    other.send(&Message::Measurement(first)).unwrap();
    let bytes = uplink.recv_timeout(Duration::from_secs(5)).unwrap().bytes;
    assert_eq!(
        rx.accept(&bytes),
        Err(Refusal::WrongRobot { got: 1, expected: 0 })
    );
    assert!(matches!(rx.accept(b"garbage"), Err(Refusal::Malformed(_))));
    let s = rx.stats();
    assert_eq!(
        (s.seq.duplicate, s.seq.stale, s.wrong_robot, s.malformed),
        (1, 1, 1, 1)
    );
    assert_eq!(s.refused(), 4);
}

fn centre_run(robots: &[u32]) -> CentreRun {
    CentreRun {
        scenario_hash: scenario_hash("name = \"test\"\n"),
        clock: ClockKind::Sim,
        horizon_ns: 10_000_000_000,
        metric_step_ns: 1_000_000,
        robots: robots.iter().map(|&r| (r, (r as f64, 0.5, -1.0))).collect(),
        incarnation: 42,
    }
}

#[test]
fn the_handshake_joins_a_robot_and_refuses_a_mismatch() {
    let (centre, robot) = pair(None);
    let keys = Keys::new("handshake-test").unwrap();
    let server = centre
        .serve_handshake(&keys, CentreHandshake::new(centre_run(&[0, 1])))
        .unwrap();
    let hash = centre_run(&[]).scenario_hash;
    let joined = robot
        .join(
            &keys,
            RobotHandshake::new(hash, ClockKind::Sim, vec![1, 0], 7),
            Duration::from_secs(10),
        )
        .unwrap();
    assert_eq!(joined.len(), 2);
    assert_eq!(joined[1].start, (1.0, 0.5, -1.0));
    assert_eq!(joined[0].horizon_ns, 10_000_000_000);
    server.wait_complete(Duration::from_secs(5)).unwrap();

    // A second robot host with another scenario: both sides refuse it as an input error.
    let other = ZenohLink::open(
        &config(
            Endpoint::connect(centre.endpoint().locator()).unwrap(),
            Duration::from_secs(5),
        ),
        None,
    )
    .unwrap();
    let err = other
        .join(
            &keys,
            RobotHandshake::new(scenario_hash("name = \"other\"\n"), ClockKind::Sim, vec![0], 8),
            Duration::from_secs(10),
        )
        .unwrap_err();
    assert!(matches!(err, HandshakeError::ScenarioMismatch { .. }), "{err}");
    assert!(err.is_input_error());
    // The server answers before it reports the outcome: the event may follow the welcome.
    let mut refused = None;
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while refused.is_none() && std::time::Instant::now() < deadline {
        match server.try_event() {
            Some(stc_link::session::ServerEvent::Hello(stc_link::handshake::HelloOutcome::Refused(e))) => {
                refused = Some(e)
            }
            Some(_) => {}
            None => std::thread::sleep(Duration::from_millis(10)),
        }
    }
    assert!(
        matches!(refused, Some(HandshakeError::ScenarioMismatch { .. })),
        "{refused:?}"
    );
}

#[test]
fn a_join_without_a_centre_times_out() {
    let (_centre, robot) = pair(None);
    let keys = Keys::new("no-centre").unwrap();
    let err = robot
        .join(
            &keys,
            RobotHandshake::new([0; 32], ClockKind::Sim, vec![0], 1),
            Duration::from_millis(500),
        )
        .unwrap_err();
    assert!(matches!(err, HandshakeError::Timeout { .. }), "{err}");
    assert!(!err.is_input_error());
}

#[test]
fn the_clock_exchange_brackets_the_true_offset() {
    let (centre, robot) = pair(None);
    let keys = Keys::new("clock-test").unwrap();
    // The robot only answers; the centre pings every 20 ms.
    let _answers = robot
        .clock_exchange(0, &keys.clock_from_robot(0), &keys.clock_from_centre(0), None)
        .unwrap();
    let pinger = centre
        .clock_exchange(
            0,
            &keys.clock_from_centre(0),
            &keys.clock_from_robot(0),
            Some(Duration::from_millis(20)),
        )
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let estimate = loop {
        if let Some(e) = pinger.estimate().filter(|e| e.samples >= 8) {
            break e;
        }
        assert!(Instant::now() < deadline, "no clock estimate");
        std::thread::sleep(Duration::from_millis(20));
    };
    // Both link clocks live in this process: the true offset is known.
    let truth = centre.clock().offset_of(&robot.clock());
    assert!(
        (estimate.offset_ns - truth).abs() <= estimate.uncertainty_ns,
        "estimate {estimate:?}, true offset {truth}"
    );
    assert!(estimate.round_trip_ns > 0);
    assert_eq!(pinger.refused(), 0);
}

#[test]
fn a_peer_that_closes_its_session_is_seen_gone() {
    let (centre, robot) = pair(None);
    let keys = Keys::new("liveliness-test").unwrap();
    let _token = robot.declare_alive(&keys.alive_robot(0)).unwrap();
    let watch = centre.watch_peer(&keys.alive_robot(0)).unwrap();
    assert_eq!(
        watch.recv_timeout(Duration::from_secs(5)),
        Some(PeerEvent::Alive(keys.alive_robot(0)))
    );
    assert!(centre.peer_count() >= 1);
    robot.close().unwrap();
    assert_eq!(
        watch.recv_timeout(Duration::from_secs(5)),
        Some(PeerEvent::Gone(keys.alive_robot(0)))
    );
}

#[test]
fn a_watch_declared_after_the_peer_went_sees_nothing_and_wait_alive_says_so() {
    // Why the bridge checks each watched peer alive once after the handshake: a watch
    // declared after the token went sees neither the token nor its going.
    let (centre, robot) = pair(None);
    let keys = Keys::new("liveliness-late").unwrap();
    let token = robot.declare_alive(&keys.alive_robot(0)).unwrap();
    let early = centre.watch_peer(&keys.alive_robot(0)).unwrap();
    assert!(
        early.wait_alive(Duration::from_secs(5)),
        "a live token is seen alive"
    );
    drop(token);
    assert_eq!(
        early.recv_timeout(Duration::from_secs(5)),
        Some(PeerEvent::Gone(keys.alive_robot(0)))
    );
    let late = centre.watch_peer(&keys.alive_robot(0)).unwrap();
    let start = Instant::now();
    assert!(!late.wait_alive(Duration::from_millis(500)));
    assert!(start.elapsed() >= Duration::from_millis(500));
    assert_eq!(
        late.try_recv(),
        None,
        "nothing is ever seen of a peer already gone"
    );
}
