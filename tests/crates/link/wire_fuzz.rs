//! Property tests of the wire format: every valid message survives encode → decode bit for
//! bit; the decoder never panics on random bytes or on mutations of valid frames, and accepts
//! only canonical encodings (whatever it accepts re-encodes to exactly the same bytes); invalid
//! values are refused by the encoder and the decoder alike.

use ipc_types::messages::{
    Command, GroundTruthHeader, Header, LinkInfo, Measurement, PoseSampleWire, RunControl, Status,
    COUNT_SLOTS,
};
use proptest::prelude::*;
use stc_link::wire::{
    self, decode, encode_to_vec, ClockKind, ClockPing, ClockPong, Envelope, Hello, Kind, Message, Receipt,
    Role, Verdict, Welcome, WireError, HEADER_LEN,
};

fn finite_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        Just(-0.0),
        Just(f64::MAX),
        Just(f64::MIN),
        Just(f64::MIN_POSITIVE),
        Just(f64::EPSILON),
        -30.0..30.0f64,
        any::<f64>().prop_filter("finite", |v| v.is_finite()),
    ]
}

fn non_finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(-f64::NAN)
    ]
}

fn header() -> impl Strategy<Value = Header> {
    (any::<i64>(), any::<u64>()).prop_map(|(t_ns, seq)| Header { t_ns, seq })
}

fn link() -> impl Strategy<Value = LinkInfo> {
    (
        any::<u64>(),
        any::<i64>(),
        any::<i64>(),
        any::<u32>(),
        0..2u8,
        0..2u8,
    )
        .prop_map(
            |(link_seq, send_ns, arrival_ns, attempt, delivered, duplicate)| LinkInfo {
                link_seq,
                send_ns,
                arrival_ns,
                attempt,
                delivered,
                duplicate,
            },
        )
}

fn robots(min: usize) -> impl Strategy<Value = Vec<u32>> {
    proptest::collection::btree_set(any::<u32>(), min..40).prop_map(|s| s.into_iter().collect())
}

fn measurement() -> impl Strategy<Value = Message> {
    (
        header(),
        any::<i64>(),
        [finite_f64(), finite_f64(), finite_f64()],
        any::<u64>(),
        [finite_f64(), finite_f64()],
        link(),
    )
        .prop_map(
            |(header, sample_time_ns, [x, y, theta], update_index, [held_v, held_w], link)| {
                Message::Measurement(Measurement {
                    header,
                    sample_time_ns,
                    x,
                    y,
                    theta,
                    update_index,
                    held_v,
                    held_w,
                    link,
                })
            },
        )
}

fn command() -> impl Strategy<Value = Message> {
    (
        header(),
        any::<u64>(),
        [finite_f64(), finite_f64()],
        [any::<i64>(), any::<i64>(), any::<i64>()],
        link(),
    )
        .prop_map(
            |(header, update_index, [v, w], [t_k_ns, t_next_ns, apply_from_ns], link)| {
                Message::Command(Command {
                    header,
                    update_index,
                    v,
                    w,
                    t_k_ns,
                    t_next_ns,
                    apply_from_ns,
                    link,
                })
            },
        )
}

fn message() -> impl Strategy<Value = Message> {
    let sample = (any::<i64>(), finite_f64(), finite_f64(), finite_f64())
        .prop_map(|(t_ns, x, y, theta)| PoseSampleWire { t_ns, x, y, theta });
    let ground_truth = (
        header(),
        [any::<u64>(), any::<u64>()],
        [any::<i64>(), any::<i64>()],
        0..2u8,
        proptest::collection::vec(sample, 0..50),
    )
        .prop_map(
            |(
                header,
                [interval_index, updates_before],
                [interval_start_ns, interval_end_ns],
                is_final,
                s,
            )| {
                Message::GroundTruth(
                    GroundTruthHeader {
                        header,
                        interval_index,
                        updates_before,
                        interval_start_ns,
                        interval_end_ns,
                        is_final,
                    },
                    s,
                )
            },
        );
    let run_control = (header(), 0..4u8, 0..8u8, any::<i32>(), any::<i32>(), any::<u32>()).prop_map(
        |(header, command, service, signal, exit_code, instance)| {
            Message::RunControl(RunControl {
                header,
                command,
                service,
                signal,
                exit_code,
                instance,
            })
        },
    );
    let counts = proptest::collection::vec(any::<u64>(), 2 * COUNT_SLOTS + 4);
    let status =
        (header(), 0..8u8, 0..3u8, any::<u32>(), counts).prop_map(|(header, service, state, instance, c)| {
            let mut s = Status {
                header,
                service,
                state,
                instance,
                ..Default::default()
            };
            s.published.copy_from_slice(&c[..COUNT_SLOTS]);
            s.received.copy_from_slice(&c[COUNT_SLOTS..2 * COUNT_SLOTS]);
            s.events.copy_from_slice(&c[2 * COUNT_SLOTS..]);
            Message::Status(s)
        });
    let hello = (
        prop::bool::ANY,
        prop::bool::ANY,
        any::<[u8; 32]>(),
        any::<u64>(),
        robots(1),
    )
        .prop_map(|(centre, wall, scenario_hash, incarnation, robots)| {
            Message::Hello(Hello {
                role: if centre { Role::Centre } else { Role::Robot },
                clock: if wall { ClockKind::Wall } else { ClockKind::Sim },
                scenario_hash,
                incarnation,
                robots,
            })
        });
    let welcome = (
        0..7u8,
        prop::bool::ANY,
        any::<[u8; 32]>(),
        [any::<u64>(), any::<u64>()],
        [any::<i64>(), any::<i64>()],
        [finite_f64(), finite_f64(), finite_f64()],
        robots(0),
    )
        .prop_map(
            |(v, wall, scenario_hash, [hi, ci], [horizon_ns, metric_step_ns], [sx, sy, st], robots)| {
                Message::Welcome(Welcome {
                    verdict: Verdict::from_code(v).unwrap(),
                    clock: if wall { ClockKind::Wall } else { ClockKind::Sim },
                    scenario_hash,
                    hello_incarnation: hi,
                    centre_incarnation: ci,
                    horizon_ns,
                    metric_step_ns,
                    start_x: sx,
                    start_y: sy,
                    start_theta: st,
                    robots,
                })
            },
        );
    let ping = any::<i64>().prop_map(|t1_ns| Message::ClockPing(ClockPing { t1_ns }));
    let pong = (any::<u64>(), any::<i64>(), any::<i64>(), any::<i64>()).prop_map(
        |(ping_seq, t1_ns, t2_ns, t3_ns)| {
            Message::ClockPong(ClockPong {
                ping_seq,
                t1_ns,
                t2_ns,
                t3_ns,
            })
        },
    );
    let receipt = (1..=10u8, any::<u64>(), any::<i64>()).prop_map(|(k, seq, recv_ns)| {
        Message::Receipt(Receipt {
            kind: Kind::from_code(k).unwrap(),
            seq,
            recv_ns,
        })
    });
    prop_oneof![
        measurement(),
        command(),
        ground_truth,
        run_control,
        status,
        hello,
        welcome,
        ping,
        pong,
        receipt
    ]
}

fn envelope() -> impl Strategy<Value = Envelope> {
    (any::<u32>(), any::<u64>(), any::<i64>()).prop_map(|(robot, stream_seq, sent_ns)| Envelope {
        robot,
        stream_seq,
        sent_ns,
    })
}

/// A change to a valid frame.
#[derive(Debug, Clone)]
enum Mutation {
    /// Overwrite byte `at` (modulo the length) with `value`.
    Set { at: usize, value: u8 },
    /// Flip bit `bit` of byte `at`.
    Flip { at: usize, bit: u8 },
    /// Cut the frame to `len` (modulo its length).
    Truncate { len: usize },
    /// Append bytes.
    Extend { bytes: Vec<u8> },
    /// Overwrite 8 bytes at `at` with a non-finite float.
    Float { at: usize, value: u64 },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => (any::<usize>(), any::<u8>()).prop_map(|(at, value)| Mutation::Set { at, value }),
        3 => (any::<usize>(), 0..8u8).prop_map(|(at, bit)| Mutation::Flip { at, bit }),
        1 => any::<usize>().prop_map(|len| Mutation::Truncate { len }),
        1 => proptest::collection::vec(any::<u8>(), 1..40).prop_map(|bytes| Mutation::Extend { bytes }),
        2 => (any::<usize>(), non_finite()).prop_map(|(at, v)| Mutation::Float { at, value: v.to_bits() }),
    ]
}

impl Mutation {
    fn apply(&self, frame: &mut Vec<u8>) {
        let n = frame.len();
        match self {
            Mutation::Set { at, value } => frame[at % n] = *value,
            Mutation::Flip { at, bit } => frame[at % n] ^= 1 << bit,
            Mutation::Truncate { len } => frame.truncate(len % n),
            Mutation::Extend { bytes } => frame.extend_from_slice(bytes),
            Mutation::Float { at, value } => {
                if n >= 8 {
                    let at = at % (n - 7);
                    frame[at..at + 8].copy_from_slice(&value.to_le_bytes());
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Every valid message round-trips bit for bit (floats compared as bits via the bytes).
    #[test]
    fn valid_messages_round_trip(env in envelope(), msg in message()) {
        let bytes = encode_to_vec(&env, &msg).unwrap();
        prop_assert_eq!(bytes.len(), HEADER_LEN + msg.payload_len());
        let frame = decode(&bytes).unwrap();
        prop_assert_eq!(frame.envelope, env);
        prop_assert_eq!(frame.message.kind(), msg.kind());
        prop_assert_eq!(encode_to_vec(&frame.envelope, &frame.message).unwrap(), bytes);
    }

    /// Random bytes never panic the decoder, and are refused (almost surely) or canonical.
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        if let Ok(frame) = decode(&bytes) {
            prop_assert_eq!(encode_to_vec(&frame.envelope, &frame.message).unwrap(), bytes);
        }
    }

    /// Random payloads behind a valid header of every kind and length never panic either.
    #[test]
    fn random_payloads_behind_valid_headers_never_panic(
        kind in 0..12u8,
        payload in proptest::collection::vec(any::<u8>(), 0..400),
    ) {
        let mut bytes = Vec::new();
        bytes.extend_from_slice(&wire::MAGIC);
        bytes.extend_from_slice(&wire::WIRE_VERSION.to_le_bytes());
        bytes.push(kind);
        bytes.push(0);
        bytes.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&[0u8; 20]);
        bytes.extend_from_slice(&payload);
        if let Ok(frame) = decode(&bytes) {
            prop_assert_eq!(encode_to_vec(&frame.envelope, &frame.message).unwrap(), bytes);
        }
    }

    /// Mutations of valid frames: never a panic; whatever is accepted is canonical, so a
    /// mutation is either refused or yields a different, still valid frame.
    #[test]
    fn mutated_frames_are_refused_or_canonical(
        env in envelope(),
        msg in message(),
        mutations in proptest::collection::vec(mutation(), 1..4),
    ) {
        let original = encode_to_vec(&env, &msg).unwrap();
        let mut bytes = original.clone();
        for m in &mutations {
            if bytes.is_empty() {
                break;
            }
            m.apply(&mut bytes);
        }
        match decode(&bytes) {
            Ok(frame) => {
                prop_assert_eq!(encode_to_vec(&frame.envelope, &frame.message).unwrap(), bytes);
            }
            Err(e) => {
                // The error names something; a refused frame is never half-decoded.
                prop_assert!(!e.to_string().is_empty());
            }
        }
    }

    /// A non-finite float in any float field of a valid frame is refused with NotFinite.
    #[test]
    fn non_finite_floats_are_refused(
        which in 0..5usize,
        bad in non_finite(),
        // The kinds with float fields, generated directly (filtering `message()` threw away
        // four cases in five, each with its ground-truth samples: 3.8 s of this binary's 6).
        msg in prop_oneof![measurement(), command()],
    ) {
        let bytes = encode_to_vec(&Envelope::default(), &msg).unwrap();
        // Payload offsets of the float fields.
        let floats: &[usize] = match msg {
            Message::Measurement(_) => &[24, 32, 40, 56, 64],
            _ => &[24, 32],
        };
        let at = HEADER_LEN + floats[which % floats.len()];
        let mut bad_bytes = bytes.clone();
        bad_bytes[at..at + 8].copy_from_slice(&bad.to_bits().to_le_bytes());
        let decoded = decode(&bad_bytes);
        let refused = matches!(decoded, Err(WireError::NotFinite { .. }));
        prop_assert!(refused, "decoded {:?}", decoded);
        // And the encoder refuses to produce it.
        let mut m = msg.clone();
        match &mut m {
            Message::Measurement(x) => x.theta = bad,
            Message::Command(c) => c.w = bad,
            _ => unreachable!(),
        }
        let refused = matches!(encode_to_vec(&Envelope::default(), &m), Err(WireError::NotFinite { .. }));
        prop_assert!(refused, "the encoder accepted a non-finite float");
    }
}

#[test]
fn invalid_codes_lists_and_headers_are_refused_with_their_reason() {
    let env = Envelope {
        robot: 2,
        stream_seq: 9,
        sent_ns: -5,
    };
    let rc = Message::RunControl(RunControl::command(ipc_types::messages::RunCommand::Stop));
    let good = encode_to_vec(&env, &rc).unwrap();
    assert!(decode(&good).is_ok());
    let refused = |mutate: &dyn Fn(&mut Vec<u8>)| {
        let mut b = good.clone();
        mutate(&mut b);
        decode(&b).unwrap_err()
    };
    assert!(matches!(refused(&|b| b[0] = b'X'), WireError::BadMagic { .. }));
    assert_eq!(refused(&|b| b[4] = 2), WireError::WireVersion { got: 2 });
    assert_eq!(refused(&|b| b[6] = 99), WireError::UnknownKind(99));
    assert!(matches!(
        refused(&|b| b[7] = 1),
        WireError::Reserved { offset: 7, .. }
    ));
    assert!(matches!(
        refused(&|b| b[8] = 33),
        WireError::LengthMismatch {
            announced: 33,
            actual: 32
        }
    ));
    assert!(matches!(
        refused(&|b| b.truncate(10)),
        WireError::TooShort { len: 10 }
    ));
    assert!(matches!(
        refused(&|b| b[HEADER_LEN + 16] = 4),
        WireError::BadCode {
            field: "command",
            value: 4,
            ..
        }
    ));
    assert!(matches!(
        // No service has code 200 (codes 0–7 since the medium, viewer and bridge joined).
        refused(&|b| b[HEADER_LEN + 17] = 200),
        WireError::BadCode { field: "service", .. }
    ));
    assert!(matches!(
        refused(&|b| b[HEADER_LEN + 18] = 1),
        WireError::Reserved { offset, .. } if offset == HEADER_LEN + 18
    ));
    assert!(matches!(
        refused(&|b| b[8..12].copy_from_slice(&u32::MAX.to_le_bytes())),
        WireError::TooLarge { .. }
    ));

    // A hello must list at least one robot, no repeats; the encoder refuses the same.
    let hello = |robots: Vec<u32>| {
        Message::Hello(Hello {
            role: Role::Robot,
            clock: ClockKind::Sim,
            scenario_hash: [7; 32],
            incarnation: 1,
            robots,
        })
    };
    assert!(matches!(
        encode_to_vec(&env, &hello(vec![])),
        Err(WireError::ListLength { min: 1, .. })
    ));
    assert_eq!(
        encode_to_vec(&env, &hello(vec![3, 1, 3])),
        Err(WireError::RepeatedRobot {
            kind: Kind::Hello,
            id: 3
        })
    );
    let mut b = encode_to_vec(&env, &hello(vec![3, 1])).unwrap();
    b[HEADER_LEN + 48..HEADER_LEN + 52].copy_from_slice(&1u32.to_le_bytes());
    assert!(matches!(decode(&b), Err(WireError::RepeatedRobot { id: 1, .. })));
    // A robot count that does not match the bytes.
    let mut b = encode_to_vec(&env, &hello(vec![3, 1])).unwrap();
    b[HEADER_LEN + 4] = 3;
    assert!(matches!(
        decode(&b),
        Err(WireError::PayloadSize {
            kind: Kind::Hello,
            expected: 60,
            got: 56
        })
    ));
    // A ground-truth sample count that does not match the bytes, and a bad flag.
    let gt = Message::GroundTruth(GroundTruthHeader::default(), vec![PoseSampleWire::default(); 2]);
    let mut b = encode_to_vec(&env, &gt).unwrap();
    b[HEADER_LEN + 52] = 3;
    assert!(matches!(
        decode(&b),
        Err(WireError::PayloadSize {
            kind: Kind::GroundTruth,
            ..
        })
    ));
    let mut b = encode_to_vec(&env, &gt).unwrap();
    b[HEADER_LEN + 48] = 2;
    assert!(matches!(
        decode(&b),
        Err(WireError::BadCode {
            field: "is_final",
            ..
        })
    ));
    // A flag of the link info.
    let m = Message::Measurement(Measurement::default());
    let mut b = encode_to_vec(&env, &m).unwrap();
    b[HEADER_LEN + 72 + 28] = 2;
    assert!(matches!(
        decode(&b),
        Err(WireError::BadCode {
            field: "link.delivered",
            ..
        })
    ));
    let mut b = encode_to_vec(&env, &m).unwrap();
    b[HEADER_LEN + 72 + 31] = 1;
    assert!(matches!(decode(&b), Err(WireError::Reserved { .. })));
    // A receipt of an unknown kind.
    let r = Message::Receipt(Receipt {
        kind: Kind::Command,
        seq: 1,
        recv_ns: 2,
    });
    let mut b = encode_to_vec(&env, &r).unwrap();
    b[HEADER_LEN] = 0;
    assert!(matches!(
        decode(&b),
        Err(WireError::BadCode { field: "kind", .. })
    ));
}
