//! The wire format's layout field by field (docs/WIRE.md, section 3), its one-byte codes, and
//! floats bit for bit.

use ipc_types::messages::{
    Command, GroundTruthHeader, Header, LinkInfo, Measurement, PoseSampleWire, RunControl, Status,
};
use stc_link::wire::{
    decode, encode_to_vec, ClockKind, ClockPing, ClockPong, Envelope, Hello, Kind, Message, Receipt, Role,
    Verdict, Welcome, HEADER_LEN,
};

fn at<const N: usize>(bytes: &[u8], offset: usize) -> [u8; N] {
    bytes[HEADER_LEN + offset..HEADER_LEN + offset + N]
        .try_into()
        .unwrap()
}

fn f64_at(bytes: &[u8], offset: usize) -> f64 {
    f64::from_le_bytes(at(bytes, offset))
}

fn i64_at(bytes: &[u8], offset: usize) -> i64 {
    i64::from_le_bytes(at(bytes, offset))
}

fn u64_at(bytes: &[u8], offset: usize) -> u64 {
    u64::from_le_bytes(at(bytes, offset))
}

/// The byte offsets of docs/WIRE.md, section 3, field by field.
#[test]
fn layout_matches_the_document() {
    let env = Envelope {
        robot: 0x0102_0304,
        stream_seq: 0x1122_3344_5566_7788,
        sent_ns: -2,
    };
    let link = LinkInfo {
        link_seq: 11,
        send_ns: 12,
        arrival_ns: 13,
        attempt: 14,
        delivered: 1,
        duplicate: 1,
    };
    let m = Measurement {
        header: Header { t_ns: 1, seq: 2 },
        sample_time_ns: 3,
        x: 4.5,
        y: 5.5,
        theta: 6.5,
        update_index: 7,
        held_v: 8.5,
        held_w: 9.5,
        link,
    };
    let b = encode_to_vec(&env, &Message::Measurement(m)).unwrap();
    assert_eq!(&b[0..4], b"STCW");
    assert_eq!(u16::from_le_bytes([b[4], b[5]]), 1);
    assert_eq!(b[6], 3);
    assert_eq!(b[7], 0);
    assert_eq!(u32::from_le_bytes(b[8..12].try_into().unwrap()), 104);
    assert_eq!(u32::from_le_bytes(b[12..16].try_into().unwrap()), 0x0102_0304);
    assert_eq!(
        u64::from_le_bytes(b[16..24].try_into().unwrap()),
        0x1122_3344_5566_7788
    );
    assert_eq!(i64::from_le_bytes(b[24..32].try_into().unwrap()), -2);
    assert_eq!((i64_at(&b, 0), u64_at(&b, 8), i64_at(&b, 16)), (1, 2, 3));
    assert_eq!((f64_at(&b, 24), f64_at(&b, 32), f64_at(&b, 40)), (4.5, 5.5, 6.5));
    assert_eq!((u64_at(&b, 48), f64_at(&b, 56), f64_at(&b, 64)), (7, 8.5, 9.5));
    assert_eq!((u64_at(&b, 72), i64_at(&b, 80), i64_at(&b, 88)), (11, 12, 13));
    assert_eq!(u32::from_le_bytes(at(&b, 96)), 14);
    assert_eq!(at::<4>(&b, 100), [1, 1, 0, 0]);

    let c = Command {
        header: Header { t_ns: 1, seq: 2 },
        update_index: 3,
        v: 4.5,
        w: 5.5,
        t_k_ns: 6,
        t_next_ns: 7,
        apply_from_ns: 8,
        link,
    };
    let b = encode_to_vec(&env, &Message::Command(c)).unwrap();
    assert_eq!(b.len(), HEADER_LEN + 96);
    assert_eq!((u64_at(&b, 16), f64_at(&b, 24), f64_at(&b, 32)), (3, 4.5, 5.5));
    assert_eq!((i64_at(&b, 40), i64_at(&b, 48), i64_at(&b, 56)), (6, 7, 8));
    assert_eq!(u64_at(&b, 64), 11);

    let gt = GroundTruthHeader {
        header: Header { t_ns: 1, seq: 2 },
        interval_index: 3,
        updates_before: 4,
        interval_start_ns: 5,
        interval_end_ns: 6,
        is_final: 1,
    };
    let s = PoseSampleWire {
        t_ns: 7,
        x: 8.5,
        y: 9.5,
        theta: 10.5,
    };
    let b = encode_to_vec(&env, &Message::GroundTruth(gt, vec![s, s])).unwrap();
    assert_eq!(b.len(), HEADER_LEN + 56 + 64);
    assert_eq!(
        (u64_at(&b, 16), u64_at(&b, 24), i64_at(&b, 32), i64_at(&b, 40)),
        (3, 4, 5, 6)
    );
    assert_eq!(at::<8>(&b, 48), [1, 0, 0, 0, 2, 0, 0, 0]);
    assert_eq!(
        (i64_at(&b, 88), f64_at(&b, 96), f64_at(&b, 104), f64_at(&b, 112)),
        (7, 8.5, 9.5, 10.5)
    );

    let rc = RunControl {
        header: Header { t_ns: 1, seq: 2 },
        command: 2,
        service: 3,
        signal: 9,
        exit_code: -1,
        instance: 7,
    };
    let b = encode_to_vec(&env, &Message::RunControl(rc)).unwrap();
    assert_eq!(b.len(), HEADER_LEN + 32);
    assert_eq!(u32::from_le_bytes(at(&b, 28)), 7);
    assert_eq!(at::<4>(&b, 16), [2, 3, 0, 0]);
    assert_eq!(
        (i32::from_le_bytes(at(&b, 20)), i32::from_le_bytes(at(&b, 24))),
        (9, -1)
    );

    let mut st = Status {
        header: Header { t_ns: 1, seq: 2 },
        service: 1,
        state: 1,
        instance: 3,
        ..Default::default()
    };
    st.published[0] = 5;
    st.received[1] = 6;
    st.events[1] = 7;
    let b = encode_to_vec(&env, &Message::Status(st)).unwrap();
    assert_eq!(b.len(), HEADER_LEN + 312);
    assert_eq!(at::<8>(&b, 16), [1, 1, 0, 0, 3, 0, 0, 0]);
    assert_eq!(
        (u64_at(&b, 24), u64_at(&b, 152 + 8), u64_at(&b, 280 + 8)),
        (5, 6, 7)
    );

    let w = Welcome {
        verdict: Verdict::Accepted,
        clock: ClockKind::Wall,
        scenario_hash: [9; 32],
        hello_incarnation: 3,
        centre_incarnation: 4,
        horizon_ns: 5,
        metric_step_ns: 6,
        start_x: 7.5,
        start_y: 8.5,
        start_theta: 9.5,
        robots: vec![10, 11],
    };
    let b = encode_to_vec(&env, &Message::Welcome(w)).unwrap();
    assert_eq!(b.len(), HEADER_LEN + 96 + 8);
    assert_eq!(at::<8>(&b, 0), [0, 1, 0, 0, 2, 0, 0, 0]);
    assert_eq!(at::<32>(&b, 8), [9; 32]);
    assert_eq!(
        (u64_at(&b, 40), u64_at(&b, 48), i64_at(&b, 56), i64_at(&b, 64)),
        (3, 4, 5, 6)
    );
    assert_eq!((f64_at(&b, 72), f64_at(&b, 80), f64_at(&b, 88)), (7.5, 8.5, 9.5));
    assert_eq!(at::<8>(&b, 96), [10, 0, 0, 0, 11, 0, 0, 0]);

    let h = Hello {
        role: Role::Robot,
        clock: ClockKind::Sim,
        scenario_hash: [5; 32],
        incarnation: 6,
        robots: vec![7],
    };
    let b = encode_to_vec(&env, &Message::Hello(h)).unwrap();
    assert_eq!(b.len(), HEADER_LEN + 52);
    assert_eq!(at::<8>(&b, 0), [1, 0, 0, 0, 1, 0, 0, 0]);
    assert_eq!((u64_at(&b, 40), u32::from_le_bytes(at(&b, 48))), (6, 7));

    let p = ClockPong {
        ping_seq: 1,
        t1_ns: 2,
        t2_ns: 3,
        t3_ns: 4,
    };
    let b = encode_to_vec(&env, &Message::ClockPong(p)).unwrap();
    assert_eq!(
        (u64_at(&b, 0), i64_at(&b, 8), i64_at(&b, 16), i64_at(&b, 24)),
        (1, 2, 3, 4)
    );
    let b = encode_to_vec(&env, &Message::ClockPing(ClockPing { t1_ns: 5 })).unwrap();
    assert_eq!((b.len(), i64_at(&b, 0)), (HEADER_LEN + 8, 5));
    let r = Receipt {
        kind: Kind::Command,
        seq: 8,
        recv_ns: 9,
    };
    let b = encode_to_vec(&env, &Message::Receipt(r)).unwrap();
    assert_eq!(
        (at::<8>(&b, 0), u64_at(&b, 8), i64_at(&b, 16)),
        ([4, 0, 0, 0, 0, 0, 0, 0], 8, 9)
    );
}

#[test]
fn kinds_verdicts_and_codes_round_trip() {
    for k in Kind::ALL {
        assert_eq!(Kind::from_code(k.code()), Some(k));
    }
    assert_eq!(Kind::from_code(0), None);
    assert_eq!(Kind::from_code(11), None);
    for v in Verdict::ALL {
        assert_eq!(Verdict::from_code(v.code()), Some(v));
    }
    assert_eq!(Verdict::from_code(7), None);
    assert_eq!(Role::from_code(0), None);
    assert_eq!(ClockKind::from_code(2), None);
}

#[test]
fn floats_travel_bit_for_bit() {
    let m = Measurement {
        x: -0.0,
        y: f64::MIN_POSITIVE / 4.0, // subnormal
        theta: f64::from_bits(std::f64::consts::PI.to_bits() - 1),
        ..Default::default()
    };
    let b = encode_to_vec(&Envelope::default(), &Message::Measurement(m)).unwrap();
    let Message::Measurement(back) = decode(&b).unwrap().message else {
        panic!("not a measurement")
    };
    assert_eq!(back.x.to_bits(), (-0.0f64).to_bits());
    assert_eq!(back.y.to_bits(), m.y.to_bits());
    assert_eq!(back.theta.to_bits(), m.theta.to_bits());
}
