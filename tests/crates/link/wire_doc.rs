//! docs/WIRE.md's example frame is what the encoder produces, byte for byte.

use ipc_types::messages::{Header, Measurement};
use stc_link::wire::{decode, encode_to_vec, Envelope, Message};

const MARKER: &str = "<!-- example-measurement-frame";

fn example() -> (Envelope, Message) {
    let m = Measurement {
        header: Header {
            t_ns: 1_500_000_000,
            seq: 4,
        },
        sample_time_ns: 1_500_000_000,
        x: 1.0,
        y: -2.0,
        theta: 0.5,
        update_index: 3,
        ..Default::default()
    };
    let env = Envelope {
        robot: 0,
        stream_seq: 4,
        sent_ns: 123_456_789,
    };
    (env, Message::Measurement(m))
}

/// The hex dump as the document shows it: 16 bytes a line, offset first.
fn hex_dump(bytes: &[u8]) -> String {
    bytes
        .chunks(16)
        .enumerate()
        .map(|(i, c)| {
            let hex: Vec<String> = c.iter().map(|b| format!("{b:02x}")).collect();
            format!("{:04x}  {}\n", i * 16, hex.join(" "))
        })
        .collect()
}

#[test]
fn the_documented_example_frame_is_the_encoders() {
    let (env, msg) = example();
    let bytes = encode_to_vec(&env, &msg).unwrap();
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/WIRE.md")).unwrap();
    let after = doc
        .split_once(MARKER)
        .expect("the example marker in docs/WIRE.md")
        .1;
    let block = after
        .split_once("```text\n")
        .unwrap()
        .1
        .split_once("```")
        .unwrap()
        .0;
    assert_eq!(
        block,
        hex_dump(&bytes),
        "docs/WIRE.md's example differs from the encoder; the encoder's dump is:\n{}",
        hex_dump(&bytes)
    );
    assert_eq!(decode(&bytes).unwrap().message, msg);
}
