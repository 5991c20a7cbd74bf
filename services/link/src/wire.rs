//! The wire format of everything that crosses hosts (docs/WIRE.md is its language-neutral
//! description; this module is the reference implementation).
//!
//! Every Zenoh payload is one *frame*: a fixed 32-byte header followed by the payload of one
//! message kind. All integers and floats are little-endian; floats are IEEE 754 binary64 and
//! travel bit for bit. Messages of the system (`ipc-types`) are encoded field by field, so a
//! value computed on one host arrives bit for bit on the other, and the encoding does not
//! depend on the in-memory layout of the structs.
//!
//! [`encode`] refuses what a peer would refuse (a non-finite float, an unknown code, a list
//! too long); [`decode`] never panics, whatever the bytes, and refuses a malformed frame with a
//! typed [`WireError`]. Both run the same validation ([`validate`]).
//!
//! Why this file is long: the envelope, the validation and the encoder and decoder of every
//! cross-host frame next to each other (the fixed layouts declared once each, `wire_layout!`),
//! so that the byte layout of docs/WIRE.md is checked in one place.

use ipc_types::messages::{
    Command, GroundTruthHeader, Header, LinkInfo, Measurement, PoseSampleWire, RunCommand, RunControl,
    ServiceId, ServiceState, Status, StatusEvent, COUNT_SLOTS,
};

/// The first four bytes of every frame: ASCII `STCW`.
pub const MAGIC: [u8; 4] = *b"STCW";

/// The wire version this implementation speaks. A frame of another version is refused
/// ([`WireError::WireVersion`]); the first eight header bytes keep their meaning in every
/// version, so a peer can always tell which version the other side speaks.
pub const WIRE_VERSION: u16 = 1;

/// Size of the frame header (bytes).
pub const HEADER_LEN: usize = 32;

/// The largest payload accepted (bytes): 128 MiB, about four million ground-truth samples.
pub const MAX_PAYLOAD_LEN: usize = 1 << 27;

/// The largest robot list of a handshake message.
pub const MAX_ROBOTS: usize = 1024;

/// [`Envelope::robot`] of a frame that concerns no single robot (run control to the fleet).
pub const NO_ROBOT: u32 = u32::MAX;

/// Payload size of each fixed-size kind (bytes).
pub mod size {
    /// [`super::Kind::Hello`] without its robot list (+4 bytes per robot).
    pub const HELLO_FIXED: usize = 48;
    /// [`super::Kind::Welcome`] without its robot list (+4 bytes per robot).
    pub const WELCOME_FIXED: usize = 96;
    /// [`super::Kind::Measurement`].
    pub const MEASUREMENT: usize = 104;
    /// [`super::Kind::Command`].
    pub const COMMAND: usize = 96;
    /// [`super::Kind::GroundTruth`] without its samples (+[`POSE_SAMPLE`] per sample).
    pub const GROUND_TRUTH_FIXED: usize = 56;
    /// One ground-truth sample.
    pub const POSE_SAMPLE: usize = 32;
    /// [`super::Kind::RunControl`].
    pub const RUN_CONTROL: usize = 32;
    /// [`super::Kind::Status`].
    pub const STATUS: usize = 312;
    /// [`super::Kind::ClockPing`].
    pub const CLOCK_PING: usize = 8;
    /// [`super::Kind::ClockPong`].
    pub const CLOCK_PONG: usize = 32;
    /// [`super::Kind::Receipt`].
    pub const RECEIPT: usize = 24;
}

// The wire sizes equal the in-memory sizes of the ipc-types structs today; if a struct gains,
// loses or resizes a field, the build fails here (and its `wire_layout!` below stops
// compiling), so the wire format cannot drift silently.
const _: () = {
    use core::mem::size_of;
    assert!(size_of::<Header>() == 16);
    assert!(size_of::<LinkInfo>() == 32);
    assert!(size_of::<Measurement>() == size::MEASUREMENT);
    assert!(size_of::<Command>() == size::COMMAND);
    assert!(size_of::<GroundTruthHeader>() == size::GROUND_TRUTH_FIXED);
    assert!(size_of::<PoseSampleWire>() == size::POSE_SAMPLE);
    assert!(size_of::<Status>() == size::STATUS);
    // RunControl is 28 bytes of fields plus 4 bytes of tail padding in memory.
    assert!(size_of::<RunControl>() == 32);
    assert!(COUNT_SLOTS == 16);
    assert!(StatusEvent::COUNT == 4);
};

/// A one-byte code of the wire: the enum with its codes, every value in code order (`ALL`),
/// `code` and `from_code` (`None` for a code no value has).
macro_rules! wire_code {
    ($(#[$meta:meta])* pub enum $name:ident { $($(#[$vmeta:meta])* $variant:ident = $code:literal,)* }) => {
        $(#[$meta])*
        #[repr(u8)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $code,)*
        }

        impl $name {
            /// Every value, in code order.
            pub const ALL: [$name; [$($code),*].len()] = [$($name::$variant),*];

            /// The wire code.
            pub const fn code(self) -> u8 {
                self as u8
            }

            /// The value of a wire code, if valid.
            pub fn from_code(code: u8) -> Option<Self> {
                Self::ALL.iter().copied().find(|v| v.code() == code)
            }
        }
    };
}

wire_code! {
    /// The message kind, byte 6 of the header.
    pub enum Kind {
        /// Handshake, robot host → centre.
        Hello = 1,
        /// Handshake answer, centre → robot host.
        Welcome = 2,
        /// Uplink: a measurement, robot → centre.
        Measurement = 3,
        /// Downlink: a command, centre → robot.
        Command = 4,
        /// Ground truth of one interval (simulation only), robot → centre.
        GroundTruth = 5,
        /// Run control (Start, Stop, Rejoined, Finish), centre → robots.
        RunControl = 6,
        /// A service's status (Ready, Done, Failed) with its counts, robot host → centre.
        Status = 7,
        /// Clock exchange request.
        ClockPing = 8,
        /// Clock exchange answer.
        ClockPong = 9,
        /// Receipt of a downlink message, robot → centre (for the downlink delay).
        Receipt = 10,
    }
}

impl Kind {
    /// Lower-case name, for errors and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Kind::Hello => "hello",
            Kind::Welcome => "welcome",
            Kind::Measurement => "measurement",
            Kind::Command => "command",
            Kind::GroundTruth => "ground_truth",
            Kind::RunControl => "run_control",
            Kind::Status => "status",
            Kind::ClockPing => "clock_ping",
            Kind::ClockPong => "clock_pong",
            Kind::Receipt => "receipt",
        }
    }
}

impl core::fmt::Display for Kind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

wire_code! {
    /// The role of a host in a handshake.
    pub enum Role {
        /// A robot host (plant side).
        Robot = 1,
        /// The remote centre.
        Centre = 2,
    }
}

wire_code! {
    /// The clock a run uses, compared by the handshake.
    pub enum ClockKind {
        /// Lockstep simulated time.
        Sim = 0,
        /// The wall clock.
        Wall = 1,
    }
}

wire_code! {
    /// The centre's answer to a [`Hello`].
    pub enum Verdict {
        /// The robot is part of the run; the run parameters in the [`Welcome`] apply.
        Accepted = 0,
        /// The two hosts hold different scenarios (their hashes differ).
        ScenarioMismatch = 1,
        /// The hello came in another wire version.
        WireVersionMismatch = 2,
        /// A robot id the run does not have.
        UnknownRobot = 3,
        /// A robot id another host already claimed.
        DuplicateRobot = 4,
        /// The hosts run different clocks (sim against wall).
        ClockMismatch = 5,
        /// The hello did not come from a robot host.
        WrongRole = 6,
    }
}

impl Verdict {
    /// What the verdict means, for error messages.
    pub const fn describe(self) -> &'static str {
        match self {
            Verdict::Accepted => "accepted",
            Verdict::ScenarioMismatch => "the two hosts hold different scenarios (hash mismatch)",
            Verdict::WireVersionMismatch => "the peer speaks another wire version",
            Verdict::UnknownRobot => "the run has no robot of that id",
            Verdict::DuplicateRobot => "another host already claimed that robot id",
            Verdict::ClockMismatch => "the hosts run different clocks (sim against wall)",
            Verdict::WrongRole => "the hello did not come from a robot host",
        }
    }
}

/// Handshake request from a robot host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hello {
    /// The sender's role ([`Role::Robot`] for a valid hello).
    pub role: Role,
    /// The clock the sender runs.
    pub clock: ClockKind,
    /// SHA3-256 of the sender's scenario TOML text.
    pub scenario_hash: [u8; 32],
    /// Random, non-zero, fixed for the life of the sender's process: tells a retransmitted
    /// hello from another host's.
    pub incarnation: u64,
    /// The robot ids the sender serves (at least one, at most [`MAX_ROBOTS`], no repeats).
    pub robots: Vec<u32>,
}

/// Handshake answer from the centre to one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Welcome {
    /// The verdict; only [`Verdict::Accepted`] lets the robot take part.
    pub verdict: Verdict,
    /// The clock the centre runs.
    pub clock: ClockKind,
    /// SHA3-256 of the centre's scenario TOML text.
    pub scenario_hash: [u8; 32],
    /// The [`Hello::incarnation`] this answers.
    pub hello_incarnation: u64,
    /// The centre's own incarnation.
    pub centre_incarnation: u64,
    /// The run's horizon (ns of run time).
    pub horizon_ns: i64,
    /// The metric grid of the ground truth (ns).
    pub metric_step_ns: i64,
    /// This robot's start pose x (m), simulation.
    pub start_x: f64,
    /// Start pose y (m).
    pub start_y: f64,
    /// Start heading (rad).
    pub start_theta: f64,
    /// Every robot id of the run (at most [`MAX_ROBOTS`], no repeats).
    pub robots: Vec<u32>,
}

/// Clock exchange request: `t1`, the requester's link clock at the send (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ClockPing {
    /// Requester's link clock when it sent the ping (ns).
    pub t1_ns: i64,
}

/// Clock exchange answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ClockPong {
    /// [`Envelope::stream_seq`] of the ping answered.
    pub ping_seq: u64,
    /// The ping's `t1`, echoed.
    pub t1_ns: i64,
    /// Responder's link clock when the ping arrived (ns).
    pub t2_ns: i64,
    /// Responder's link clock when it sent this answer (ns).
    pub t3_ns: i64,
}

/// Receipt of one downlink message: when it arrived, in the receiver's link clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Receipt {
    /// The kind of the message received.
    pub kind: Kind,
    /// Its [`Envelope::stream_seq`].
    pub seq: u64,
    /// Receiver's link clock at its arrival (ns).
    pub recv_ns: i64,
}

/// One message of any kind.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// [`Kind::Hello`].
    Hello(Hello),
    /// [`Kind::Welcome`].
    Welcome(Welcome),
    /// [`Kind::Measurement`].
    Measurement(Measurement),
    /// [`Kind::Command`].
    Command(Command),
    /// [`Kind::GroundTruth`]: the interval header and its samples.
    GroundTruth(GroundTruthHeader, Vec<PoseSampleWire>),
    /// [`Kind::RunControl`].
    RunControl(RunControl),
    /// [`Kind::Status`].
    Status(Status),
    /// [`Kind::ClockPing`].
    ClockPing(ClockPing),
    /// [`Kind::ClockPong`].
    ClockPong(ClockPong),
    /// [`Kind::Receipt`].
    Receipt(Receipt),
}

impl Message {
    /// The message's kind.
    pub fn kind(&self) -> Kind {
        match self {
            Message::Hello(_) => Kind::Hello,
            Message::Welcome(_) => Kind::Welcome,
            Message::Measurement(_) => Kind::Measurement,
            Message::Command(_) => Kind::Command,
            Message::GroundTruth(..) => Kind::GroundTruth,
            Message::RunControl(_) => Kind::RunControl,
            Message::Status(_) => Kind::Status,
            Message::ClockPing(_) => Kind::ClockPing,
            Message::ClockPong(_) => Kind::ClockPong,
            Message::Receipt(_) => Kind::Receipt,
        }
    }

    /// Payload size of the encoded message (bytes).
    pub fn payload_len(&self) -> usize {
        match self {
            Message::Hello(h) => size::HELLO_FIXED + 4 * h.robots.len(),
            Message::Welcome(w) => size::WELCOME_FIXED + 4 * w.robots.len(),
            Message::Measurement(_) => size::MEASUREMENT,
            Message::Command(_) => size::COMMAND,
            Message::GroundTruth(_, s) => size::GROUND_TRUTH_FIXED + size::POSE_SAMPLE * s.len(),
            Message::RunControl(_) => size::RUN_CONTROL,
            Message::Status(_) => size::STATUS,
            Message::ClockPing(_) => size::CLOCK_PING,
            Message::ClockPong(_) => size::CLOCK_PONG,
            Message::Receipt(_) => size::RECEIPT,
        }
    }
}

/// The link-level fields of the frame header: who, which message of its stream, when sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Envelope {
    /// The robot the frame concerns ([`NO_ROBOT`] for none or all).
    pub robot: u32,
    /// The sender's sequence number on this key expression: 1 for its first frame, +1 per
    /// frame. Checked by [`crate::seq::SequenceChecker`].
    pub stream_seq: u64,
    /// The sender's link clock when it sent the frame (ns, arbitrary epoch, see
    /// [`crate::clock::LinkClock`]).
    pub sent_ns: i64,
}

/// A decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Header fields.
    pub envelope: Envelope,
    /// The message.
    pub message: Message,
}

/// Why a frame cannot be encoded or was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Fewer bytes than a header.
    #[error("frame of {len} bytes is shorter than the {HEADER_LEN}-byte header")]
    TooShort {
        /// Bytes received.
        len: usize,
    },
    /// The first four bytes are not [`MAGIC`].
    #[error("bad magic {found:02x?} (expected \"STCW\")")]
    BadMagic {
        /// What was found.
        found: [u8; 4],
    },
    /// Another wire version.
    #[error("wire version {got}, this side speaks version {WIRE_VERSION}")]
    WireVersion {
        /// The frame's version.
        got: u16,
    },
    /// An unknown kind code.
    #[error("unknown message kind {0}")]
    UnknownKind(u8),
    /// A reserved byte that is not zero.
    #[error("{kind}: reserved byte at frame offset {offset} is {value:#04x}, must be 0")]
    Reserved {
        /// The frame's kind ("header" for a header byte).
        kind: &'static str,
        /// Offset in the frame.
        offset: usize,
        /// Its value.
        value: u8,
    },
    /// The header's length does not match the bytes that follow it.
    #[error("header announces a {announced}-byte payload, {actual} bytes follow")]
    LengthMismatch {
        /// Payload length in the header.
        announced: u32,
        /// Bytes after the header.
        actual: usize,
    },
    /// A payload larger than [`MAX_PAYLOAD_LEN`].
    #[error("payload of {len} bytes exceeds the {MAX_PAYLOAD_LEN}-byte limit")]
    TooLarge {
        /// Payload length.
        len: usize,
    },
    /// The payload size is not the kind's.
    #[error("{kind}: payload of {got} bytes, expected {expected}")]
    PayloadSize {
        /// The kind.
        kind: Kind,
        /// Expected size (for a list: with the list length the payload announces).
        expected: usize,
        /// Actual size.
        got: usize,
    },
    /// A NaN or infinite float.
    #[error("{kind}: field {field} is not finite")]
    NotFinite {
        /// The kind.
        kind: Kind,
        /// The field.
        field: &'static str,
    },
    /// An invalid enumeration code or flag.
    #[error("{kind}: field {field} has invalid code {value}")]
    BadCode {
        /// The kind.
        kind: Kind,
        /// The field.
        field: &'static str,
        /// Its value.
        value: u64,
    },
    /// A list of the wrong length (robot list empty or too long, too many samples).
    #[error("{kind}: {field} has {len} entries, allowed {min}..={max}")]
    ListLength {
        /// The kind.
        kind: Kind,
        /// The list.
        field: &'static str,
        /// Its length.
        len: u64,
        /// Shortest allowed.
        min: u64,
        /// Longest allowed.
        max: u64,
    },
    /// The same robot id twice in a robot list.
    #[error("{kind}: robot id {id} listed twice")]
    RepeatedRobot {
        /// The kind.
        kind: Kind,
        /// The repeated id.
        id: u32,
    },
}

impl WireError {
    /// True when the frame is from a peer of another wire version (a handshake refuses it with
    /// [`Verdict::WireVersionMismatch`] rather than counting it as noise).
    pub fn is_version_mismatch(&self) -> bool {
        matches!(self, WireError::WireVersion { .. })
    }
}

/// The header of a frame, validated, without its payload decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameHeader {
    /// The kind.
    pub kind: Kind,
    /// Payload length (bytes).
    pub payload_len: usize,
    /// The link-level fields.
    pub envelope: Envelope,
}

// --- little-endian writer and reader -------------------------------------------------------

struct Writer<'a>(&'a mut Vec<u8>);

impl Writer<'_> {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn zeros(&mut self, n: usize) {
        let len = self.0.len();
        self.0.resize(len + n, 0);
    }
    fn u16(&mut self, v: u16) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn i64(&mut self, v: i64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_bits().to_le_bytes());
    }
    fn bytes(&mut self, v: &[u8]) {
        self.0.extend_from_slice(v);
    }
}

/// Reads a payload whose size was checked beforehand; every read is still bounds-checked, so
/// a mistake yields an error, never a panic.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Frame offset of `buf[0]` (for error messages).
    base: usize,
    kind: Kind,
}

impl<'a> Reader<'a> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        let end = self.pos.checked_add(N).filter(|&e| e <= self.buf.len());
        let Some(end) = end else {
            return Err(WireError::PayloadSize {
                kind: self.kind,
                expected: self.pos + N,
                got: self.buf.len(),
            });
        };
        let mut out = [0u8; N];
        out.copy_from_slice(&self.buf[self.pos..end]);
        self.pos = end;
        Ok(out)
    }
    fn u8(&mut self) -> Result<u8, WireError> {
        Ok(self.take::<1>()?[0])
    }
    fn reserved(&mut self, n: usize) -> Result<(), WireError> {
        for _ in 0..n {
            let offset = self.base + self.pos;
            let value = self.u8()?;
            if value != 0 {
                return Err(WireError::Reserved {
                    kind: self.kind.name(),
                    offset,
                    value,
                });
            }
        }
        Ok(())
    }
    fn u32(&mut self) -> Result<u32, WireError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn i32(&mut self) -> Result<i32, WireError> {
        Ok(i32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> Result<u64, WireError> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn i64(&mut self) -> Result<i64, WireError> {
        Ok(i64::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64, WireError> {
        Ok(f64::from_bits(u64::from_le_bytes(self.take()?)))
    }
    fn hash(&mut self) -> Result<[u8; 32], WireError> {
        self.take::<32>()
    }
    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }
}

// --- fixed layouts: one declaration per message, in wire order ------------------------------

/// A value with a fixed little-endian layout on the wire.
trait Wire: Sized {
    fn put(&self, w: &mut Writer);
    fn get(r: &mut Reader) -> Result<Self, WireError>;
}

macro_rules! wire_primitive {
    ($($ty:ident),*) => {
        $(impl Wire for $ty {
            fn put(&self, w: &mut Writer) {
                w.$ty(*self);
            }
            fn get(r: &mut Reader) -> Result<Self, WireError> {
                r.$ty()
            }
        })*
    };
}

wire_primitive!(u8, u32, i32, u64, i64, f64);

impl<const N: usize> Wire for [u64; N] {
    fn put(&self, w: &mut Writer) {
        for v in self {
            w.u64(*v);
        }
    }
    fn get(r: &mut Reader) -> Result<Self, WireError> {
        let mut out = [0u64; N];
        for v in &mut out {
            *v = r.u64()?;
        }
        Ok(out)
    }
}

/// The layout of a struct: its fields in wire order, each optionally followed by `pad N`
/// reserved zero bytes (written as 0, refused unless 0). The encoder destructures the struct
/// and the decoder builds it, both exhaustively: a field added to the type and not here fails
/// to compile.
macro_rules! wire_layout {
    ($ty:ident { $($field:ident $(pad $pad:literal)?),* $(,)? }) => {
        impl Wire for $ty {
            fn put(&self, w: &mut Writer) {
                let $ty { $($field),* } = *self;
                $(
                    Wire::put(&$field, w);
                    $(w.zeros($pad);)?
                )*
            }
            fn get(r: &mut Reader) -> Result<Self, WireError> {
                $(
                    let $field = Wire::get(r)?;
                    $(r.reserved($pad)?;)?
                )*
                Ok($ty { $($field),* })
            }
        }
    };
}

wire_layout!(Header { t_ns, seq });
wire_layout!(LinkInfo { link_seq, send_ns, arrival_ns, attempt, delivered, duplicate pad 2 });
wire_layout!(Measurement {
    header,
    sample_time_ns,
    x,
    y,
    theta,
    update_index,
    held_v,
    held_w,
    link
});
wire_layout!(Command {
    header,
    update_index,
    v,
    w,
    t_k_ns,
    t_next_ns,
    apply_from_ns,
    link
});
wire_layout!(GroundTruthHeader {
    header,
    interval_index,
    updates_before,
    interval_start_ns,
    interval_end_ns,
    is_final pad 3,
});
wire_layout!(PoseSampleWire { t_ns, x, y, theta });
wire_layout!(RunControl { header, command, service pad 2, signal, exit_code, instance });
wire_layout!(Status { header, service, state pad 2, instance, published, received, events });

fn put_ground_truth(w: &mut Writer, h: &GroundTruthHeader, samples: &[PoseSampleWire]) {
    h.put(w);
    // `validate` bounds the count to MAX_PAYLOAD_LEN / 32 < u32::MAX.
    w.u32(samples.len() as u32);
    for s in samples {
        s.put(w);
    }
}

fn get_ground_truth(r: &mut Reader) -> Result<(GroundTruthHeader, Vec<PoseSampleWire>), WireError> {
    let h = GroundTruthHeader::get(r)?;
    let count = r.u32()? as usize;
    let expected = count
        .checked_mul(size::POSE_SAMPLE)
        .and_then(|b| b.checked_add(size::GROUND_TRUTH_FIXED));
    if expected != Some(r.buf.len()) {
        return Err(WireError::PayloadSize {
            kind: Kind::GroundTruth,
            expected: expected.unwrap_or(usize::MAX),
            got: r.buf.len(),
        });
    }
    let mut samples = Vec::with_capacity(count);
    for _ in 0..count {
        samples.push(PoseSampleWire::get(r)?);
    }
    Ok((h, samples))
}

fn put_robots(w: &mut Writer, robots: &[u32]) {
    for id in robots {
        w.u32(*id);
    }
}

fn get_robots(r: &mut Reader, count: u32) -> Result<Vec<u32>, WireError> {
    // The size check before this guarantees `count` entries follow; bound it anyway.
    let n = (count as usize).min(r.remaining() / 4);
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        out.push(r.u32()?);
    }
    Ok(out)
}

fn put_hello(w: &mut Writer, h: &Hello) {
    let Hello {
        role,
        clock,
        scenario_hash,
        incarnation,
        robots,
    } = h;
    w.u8(role.code());
    w.u8(clock.code());
    w.zeros(2);
    w.u32(robots.len() as u32);
    w.bytes(scenario_hash);
    w.u64(*incarnation);
    put_robots(w, robots);
}

/// A list's byte size check for Hello and Welcome (count read from the fixed part).
fn check_list_size(kind: Kind, fixed: usize, count: u32, got: usize) -> Result<(), WireError> {
    let expected = (count as usize).checked_mul(4).and_then(|b| b.checked_add(fixed));
    if expected != Some(got) {
        return Err(WireError::PayloadSize {
            kind,
            expected: expected.unwrap_or(usize::MAX),
            got,
        });
    }
    Ok(())
}

fn get_hello(r: &mut Reader) -> Result<Hello, WireError> {
    let kind = Kind::Hello;
    let role_code = r.u8()?;
    let clock_code = r.u8()?;
    r.reserved(2)?;
    let count = r.u32()?;
    check_list_size(kind, size::HELLO_FIXED, count, r.buf.len())?;
    let scenario_hash = r.hash()?;
    let incarnation = r.u64()?;
    let robots = get_robots(r, count)?;
    Ok(Hello {
        role: Role::from_code(role_code).ok_or(bad_code(kind, "role", role_code))?,
        clock: ClockKind::from_code(clock_code).ok_or(bad_code(kind, "clock", clock_code))?,
        scenario_hash,
        incarnation,
        robots,
    })
}

fn put_welcome(w: &mut Writer, m: &Welcome) {
    let Welcome {
        verdict,
        clock,
        scenario_hash,
        hello_incarnation,
        centre_incarnation,
        horizon_ns,
        metric_step_ns,
        start_x,
        start_y,
        start_theta,
        robots,
    } = m;
    w.u8(verdict.code());
    w.u8(clock.code());
    w.zeros(2);
    w.u32(robots.len() as u32);
    w.bytes(scenario_hash);
    w.u64(*hello_incarnation);
    w.u64(*centre_incarnation);
    w.i64(*horizon_ns);
    w.i64(*metric_step_ns);
    w.f64(*start_x);
    w.f64(*start_y);
    w.f64(*start_theta);
    put_robots(w, robots);
}

fn get_welcome(r: &mut Reader) -> Result<Welcome, WireError> {
    let kind = Kind::Welcome;
    let verdict_code = r.u8()?;
    let clock_code = r.u8()?;
    r.reserved(2)?;
    let count = r.u32()?;
    check_list_size(kind, size::WELCOME_FIXED, count, r.buf.len())?;
    let scenario_hash = r.hash()?;
    let hello_incarnation = r.u64()?;
    let centre_incarnation = r.u64()?;
    let horizon_ns = r.i64()?;
    let metric_step_ns = r.i64()?;
    let start_x = r.f64()?;
    let start_y = r.f64()?;
    let start_theta = r.f64()?;
    let robots = get_robots(r, count)?;
    Ok(Welcome {
        verdict: Verdict::from_code(verdict_code).ok_or(bad_code(kind, "verdict", verdict_code))?,
        clock: ClockKind::from_code(clock_code).ok_or(bad_code(kind, "clock", clock_code))?,
        scenario_hash,
        hello_incarnation,
        centre_incarnation,
        horizon_ns,
        metric_step_ns,
        start_x,
        start_y,
        start_theta,
        robots,
    })
}

fn bad_code(kind: Kind, field: &'static str, value: u8) -> WireError {
    WireError::BadCode {
        kind,
        field,
        value: value as u64,
    }
}

// --- validation, shared by encode and decode -----------------------------------------------

fn finite(kind: Kind, fields: &[(&'static str, f64)]) -> Result<(), WireError> {
    match fields.iter().find(|(_, v)| !v.is_finite()) {
        Some((field, _)) => Err(WireError::NotFinite { kind, field }),
        None => Ok(()),
    }
}

fn flag(kind: Kind, field: &'static str, value: u8) -> Result<(), WireError> {
    if value <= 1 {
        Ok(())
    } else {
        Err(bad_code(kind, field, value))
    }
}

fn check_link(kind: Kind, l: &LinkInfo) -> Result<(), WireError> {
    flag(kind, "link.delivered", l.delivered)?;
    flag(kind, "link.duplicate", l.duplicate)
}

fn check_robots(kind: Kind, robots: &[u32], min: usize) -> Result<(), WireError> {
    if robots.len() < min || robots.len() > MAX_ROBOTS {
        return Err(WireError::ListLength {
            kind,
            field: "robots",
            len: robots.len() as u64,
            min: min as u64,
            max: MAX_ROBOTS as u64,
        });
    }
    let mut seen = robots.to_vec();
    seen.sort_unstable();
    if let Some(pair) = seen.windows(2).find(|p| p[0] == p[1]) {
        return Err(WireError::RepeatedRobot { kind, id: pair[0] });
    }
    Ok(())
}

/// Checks what the encoder would send and the decoder accepts: finite floats, valid codes and
/// flags, list lengths, no repeated robot ids, the payload size limit.
pub fn validate(message: &Message) -> Result<(), WireError> {
    let kind = message.kind();
    let len = message.payload_len();
    if len > MAX_PAYLOAD_LEN {
        return Err(WireError::TooLarge { len });
    }
    match message {
        Message::Hello(h) => check_robots(kind, &h.robots, 1),
        Message::Welcome(w) => {
            finite(
                kind,
                &[
                    ("start_x", w.start_x),
                    ("start_y", w.start_y),
                    ("start_theta", w.start_theta),
                ],
            )?;
            check_robots(kind, &w.robots, 0)
        }
        Message::Measurement(m) => {
            finite(
                kind,
                &[
                    ("x", m.x),
                    ("y", m.y),
                    ("theta", m.theta),
                    ("held_v", m.held_v),
                    ("held_w", m.held_w),
                ],
            )?;
            check_link(kind, &m.link)
        }
        Message::Command(c) => {
            finite(kind, &[("v", c.v), ("w", c.w)])?;
            check_link(kind, &c.link)
        }
        Message::GroundTruth(h, samples) => {
            flag(kind, "is_final", h.is_final)?;
            for s in samples {
                finite(
                    kind,
                    &[("sample.x", s.x), ("sample.y", s.y), ("sample.theta", s.theta)],
                )?;
            }
            Ok(())
        }
        Message::RunControl(c) => {
            if RunCommand::from_code(c.command).is_none() {
                return Err(bad_code(kind, "command", c.command));
            }
            // `service` names a service only for Rejoined; it is 0 otherwise.
            if ServiceId::from_code(c.service).is_none() {
                return Err(bad_code(kind, "service", c.service));
            }
            Ok(())
        }
        Message::Status(s) => {
            if ServiceId::from_code(s.service).is_none() {
                return Err(bad_code(kind, "service", s.service));
            }
            if ServiceState::from_code(s.state).is_none() {
                return Err(bad_code(kind, "state", s.state));
            }
            Ok(())
        }
        Message::ClockPing(_) | Message::ClockPong(_) | Message::Receipt(_) => Ok(()),
    }
}

/// Encodes one frame, appending it to `out` (which is left unchanged on error).
pub fn encode(envelope: &Envelope, message: &Message, out: &mut Vec<u8>) -> Result<(), WireError> {
    validate(message)?;
    let payload_len = message.payload_len();
    out.reserve(HEADER_LEN + payload_len);
    let mut w = Writer(out);
    w.bytes(&MAGIC);
    w.u16(WIRE_VERSION);
    w.u8(message.kind().code());
    w.u8(0);
    // `validate` bounds payload_len to MAX_PAYLOAD_LEN < u32::MAX.
    w.u32(payload_len as u32);
    let Envelope {
        robot,
        stream_seq,
        sent_ns,
    } = *envelope;
    w.u32(robot);
    w.u64(stream_seq);
    w.i64(sent_ns);
    match message {
        Message::Hello(h) => put_hello(&mut w, h),
        Message::Welcome(m) => put_welcome(&mut w, m),
        Message::Measurement(m) => m.put(&mut w),
        Message::Command(c) => c.put(&mut w),
        Message::GroundTruth(h, s) => put_ground_truth(&mut w, h, s),
        Message::RunControl(c) => c.put(&mut w),
        Message::Status(s) => s.put(&mut w),
        Message::ClockPing(p) => w.i64(p.t1_ns),
        Message::ClockPong(p) => {
            let ClockPong {
                ping_seq,
                t1_ns,
                t2_ns,
                t3_ns,
            } = *p;
            w.u64(ping_seq);
            w.i64(t1_ns);
            w.i64(t2_ns);
            w.i64(t3_ns);
        }
        Message::Receipt(r) => {
            let Receipt { kind, seq, recv_ns } = *r;
            w.u8(kind.code());
            w.zeros(7);
            w.u64(seq);
            w.i64(recv_ns);
        }
    }
    Ok(())
}

/// Encodes one frame into a new buffer.
pub fn encode_to_vec(envelope: &Envelope, message: &Message) -> Result<Vec<u8>, WireError> {
    let mut out = Vec::new();
    encode(envelope, message, &mut out)?;
    Ok(out)
}

/// Reads and checks the header of a frame: magic, version, kind, reserved byte, and that the
/// announced payload length is exactly what follows (and within [`MAX_PAYLOAD_LEN`]).
pub fn decode_header(bytes: &[u8]) -> Result<FrameHeader, WireError> {
    if bytes.len() < HEADER_LEN {
        return Err(WireError::TooShort { len: bytes.len() });
    }
    let mut found = [0u8; 4];
    found.copy_from_slice(&bytes[0..4]);
    if found != MAGIC {
        return Err(WireError::BadMagic { found });
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version != WIRE_VERSION {
        return Err(WireError::WireVersion { got: version });
    }
    let kind = Kind::from_code(bytes[6]).ok_or(WireError::UnknownKind(bytes[6]))?;
    if bytes[7] != 0 {
        return Err(WireError::Reserved {
            kind: "header",
            offset: 7,
            value: bytes[7],
        });
    }
    let announced = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    let actual = bytes.len() - HEADER_LEN;
    if announced as usize > MAX_PAYLOAD_LEN {
        return Err(WireError::TooLarge {
            len: announced as usize,
        });
    }
    if announced as usize != actual {
        return Err(WireError::LengthMismatch { announced, actual });
    }
    let mut r = Reader {
        buf: &bytes[12..HEADER_LEN],
        pos: 0,
        base: 12,
        kind,
    };
    let envelope = Envelope {
        robot: r.u32()?,
        stream_seq: r.u64()?,
        sent_ns: r.i64()?,
    };
    Ok(FrameHeader {
        kind,
        payload_len: actual,
        envelope,
    })
}

fn fixed_size(kind: Kind, got: usize) -> Result<(), WireError> {
    let expected = match kind {
        Kind::Measurement => size::MEASUREMENT,
        Kind::Command => size::COMMAND,
        Kind::RunControl => size::RUN_CONTROL,
        Kind::Status => size::STATUS,
        Kind::ClockPing => size::CLOCK_PING,
        Kind::ClockPong => size::CLOCK_PONG,
        Kind::Receipt => size::RECEIPT,
        Kind::Hello => size::HELLO_FIXED,
        Kind::Welcome => size::WELCOME_FIXED,
        Kind::GroundTruth => size::GROUND_TRUTH_FIXED,
    };
    let variable = matches!(kind, Kind::Hello | Kind::Welcome | Kind::GroundTruth);
    if (variable && got < expected) || (!variable && got != expected) {
        return Err(WireError::PayloadSize { kind, expected, got });
    }
    Ok(())
}

/// Decodes and validates one frame. Never panics; anything malformed is a [`WireError`].
pub fn decode(bytes: &[u8]) -> Result<Frame, WireError> {
    let header = decode_header(bytes)?;
    let kind = header.kind;
    let payload = &bytes[HEADER_LEN..];
    fixed_size(kind, payload.len())?;
    let mut r = Reader {
        buf: payload,
        pos: 0,
        base: HEADER_LEN,
        kind,
    };
    let message = match kind {
        Kind::Hello => Message::Hello(get_hello(&mut r)?),
        Kind::Welcome => Message::Welcome(get_welcome(&mut r)?),
        Kind::Measurement => Message::Measurement(Measurement::get(&mut r)?),
        Kind::Command => Message::Command(Command::get(&mut r)?),
        Kind::GroundTruth => {
            let (h, s) = get_ground_truth(&mut r)?;
            Message::GroundTruth(h, s)
        }
        Kind::RunControl => Message::RunControl(RunControl::get(&mut r)?),
        Kind::Status => Message::Status(Status::get(&mut r)?),
        Kind::ClockPing => Message::ClockPing(ClockPing { t1_ns: r.i64()? }),
        Kind::ClockPong => Message::ClockPong(ClockPong {
            ping_seq: r.u64()?,
            t1_ns: r.i64()?,
            t2_ns: r.i64()?,
            t3_ns: r.i64()?,
        }),
        Kind::Receipt => {
            let code = r.u8()?;
            r.reserved(7)?;
            let acked = Kind::from_code(code).ok_or(bad_code(kind, "kind", code))?;
            Message::Receipt(Receipt {
                kind: acked,
                seq: r.u64()?,
                recv_ns: r.i64()?,
            })
        }
    };
    if r.remaining() != 0 {
        return Err(WireError::PayloadSize {
            kind,
            expected: r.pos,
            got: payload.len(),
        });
    }
    validate(&message)?;
    Ok(Frame {
        envelope: header.envelope,
        message,
    })
}
