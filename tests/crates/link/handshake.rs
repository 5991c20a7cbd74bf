//! Hello/welcome: the scenario hash, two hosts joining, mismatches, duplicates, other wire
//! versions.

use stc_link::handshake::{
    hex, new_incarnation, scenario_hash, CentreHandshake, CentreRun, HandshakeError, HelloOutcome,
    RobotHandshake,
};
use stc_link::wire::{encode_to_vec, ClockKind, Envelope, Message, Verdict, Welcome, HEADER_LEN};

fn run() -> CentreRun {
    CentreRun {
        scenario_hash: scenario_hash("name = \"x\"\n"),
        clock: ClockKind::Sim,
        horizon_ns: 80_000_000_000,
        metric_step_ns: 1_000_000,
        robots: [(0, (1.0, 2.0, 0.5)), (1, (-1.0, 0.0, 3.0))]
            .into_iter()
            .collect(),
        incarnation: 77,
    }
}

fn hello_bytes(h: &RobotHandshake) -> Vec<u8> {
    encode_to_vec(&Envelope::default(), &Message::Hello(h.hello().clone())).unwrap()
}

fn welcome_bytes(env: &Envelope, w: &Welcome) -> Vec<u8> {
    encode_to_vec(env, &Message::Welcome(w.clone())).unwrap()
}

#[test]
fn scenario_hash_is_sha3_256() {
    // SHA3-256 of the empty string (FIPS 202 test vector).
    assert_eq!(
        hex(&scenario_hash("")),
        "a7ffc6f8bf1ed76651c14756a061d662f580ff4de43b49fa82d80a4b80f8434a"
    );
    assert_ne!(scenario_hash("a"), scenario_hash("b"));
    assert_ne!(new_incarnation(), 0);
}

#[test]
fn two_hosts_join_and_repeats_are_answered_again() {
    let mut centre = CentreHandshake::new(run());
    let mut a = RobotHandshake::new(run().scenario_hash, ClockKind::Sim, vec![1], 5);
    let mut b = RobotHandshake::new(run().scenario_hash, ClockKind::Sim, vec![0], 6);
    let (answers, outcome) = centre.on_hello(&hello_bytes(&a)).unwrap();
    assert_eq!(outcome, HelloOutcome::Joined(vec![1]));
    assert!(!centre.is_complete());
    assert_eq!(centre.missing(), vec![0]);
    // The welcome reaches both hosts; only a takes it.
    let bytes = welcome_bytes(&answers[0].0, &answers[0].1);
    assert_eq!(b.on_welcome(&bytes), Ok(None));
    let joined = a.on_welcome(&bytes).unwrap().unwrap();
    assert_eq!(joined.start, (-1.0, 0.0, 3.0));
    assert_eq!(joined.horizon_ns, 80_000_000_000);
    assert!(a.is_complete());
    // A retransmitted hello is answered the same way, nothing new joins.
    let (again, outcome) = centre.on_hello(&hello_bytes(&a)).unwrap();
    assert_eq!(outcome, HelloOutcome::Repeated);
    assert_eq!(again, answers);
    let (answers, outcome) = centre.on_hello(&hello_bytes(&b)).unwrap();
    assert_eq!(outcome, HelloOutcome::Joined(vec![0]));
    assert!(centre.is_complete());
    assert!(b
        .on_welcome(&welcome_bytes(&answers[0].0, &answers[0].1))
        .unwrap()
        .is_some());
}

#[test]
fn mismatches_are_refused_on_both_sides() {
    let mut centre = CentreHandshake::new(run());
    let mut other = RobotHandshake::new(scenario_hash("name = \"y\"\n"), ClockKind::Sim, vec![0], 5);
    let (answers, outcome) = centre.on_hello(&hello_bytes(&other)).unwrap();
    assert!(matches!(
        outcome,
        HelloOutcome::Refused(HandshakeError::ScenarioMismatch { .. })
    ));
    let err = other
        .on_welcome(&welcome_bytes(&answers[0].0, &answers[0].1))
        .unwrap_err();
    assert!(matches!(err, HandshakeError::ScenarioMismatch { .. }));
    assert!(err.is_input_error());

    let mut wall = RobotHandshake::new(run().scenario_hash, ClockKind::Wall, vec![0], 6);
    let (answers, outcome) = centre.on_hello(&hello_bytes(&wall)).unwrap();
    assert!(matches!(
        outcome,
        HelloOutcome::Refused(HandshakeError::ClockMismatch { .. })
    ));
    assert!(matches!(
        wall.on_welcome(&welcome_bytes(&answers[0].0, &answers[0].1)),
        Err(HandshakeError::ClockMismatch { .. })
    ));

    let mut stranger = RobotHandshake::new(run().scenario_hash, ClockKind::Sim, vec![9], 7);
    let (answers, outcome) = centre.on_hello(&hello_bytes(&stranger)).unwrap();
    assert_eq!(
        outcome,
        HelloOutcome::Refused(HandshakeError::BadRobot {
            robot: 9,
            verdict: Verdict::UnknownRobot
        })
    );
    assert_eq!(
        stranger.on_welcome(&welcome_bytes(&answers[0].0, &answers[0].1)),
        Err(HandshakeError::Refused {
            robot: 9,
            verdict: Verdict::UnknownRobot
        })
    );
    assert!(!centre.is_complete());
}

#[test]
fn a_robot_claimed_by_another_host_is_a_duplicate() {
    let mut centre = CentreHandshake::new(run());
    let first = RobotHandshake::new(run().scenario_hash, ClockKind::Sim, vec![0, 1], 5);
    let second = RobotHandshake::new(run().scenario_hash, ClockKind::Sim, vec![1], 6);
    assert_eq!(
        centre.on_hello(&hello_bytes(&first)).unwrap().1,
        HelloOutcome::Joined(vec![0, 1])
    );
    assert_eq!(
        centre.on_hello(&hello_bytes(&second)).unwrap().1,
        HelloOutcome::Refused(HandshakeError::BadRobot {
            robot: 1,
            verdict: Verdict::DuplicateRobot
        })
    );
}

#[test]
fn a_hello_of_another_wire_version_is_answered_and_reported() {
    let mut centre = CentreHandshake::new(run());
    let robot = RobotHandshake::new(run().scenario_hash, ClockKind::Sim, vec![0], 5);
    let mut bytes = hello_bytes(&robot);
    bytes[4..6].copy_from_slice(&2u16.to_le_bytes());
    let (answers, outcome) = centre.on_hello(&bytes).unwrap();
    assert_eq!(
        outcome,
        HelloOutcome::Refused(HandshakeError::WireVersion { theirs: 2 })
    );
    assert_eq!(answers[0].1.verdict, Verdict::WireVersionMismatch);
    // Garbage gets no answer at all.
    assert!(centre.on_hello(&[0u8; HEADER_LEN]).is_none());
    // A robot reading a welcome of another version fails with the version.
    let mut r = RobotHandshake::new(run().scenario_hash, ClockKind::Sim, vec![0], 5);
    let mut w = welcome_bytes(&answers[0].0, &answers[0].1);
    w[4..6].copy_from_slice(&3u16.to_le_bytes());
    assert_eq!(r.on_welcome(&w), Err(HandshakeError::WireVersion { theirs: 3 }));
}
