#!/usr/bin/env python3
"""A robot that is not ours: a simulated unicycle written from docs/WIRE.md alone.

It connects to the remote centre over Zenoh (TCP), answers the handshake, the run control and
the clock exchange, subscribes to its commands, holds each (v, w) exactly (circular arcs) and
publishes its measurements at the commanded instants, with its ground truth on the metric
grid. Simulated (lockstep) clock only: --clock wall is refused (exit code 2).

Integration: exact arcs under a held (v, w), from the pose at the start of each interval, in
binary64; S = sin(phi)/phi and C = (1 - cos(phi))/phi by their Taylor series below
|phi| = 1e-3 (truncation error < 1e-19). Tolerance against the reference plant's arcs: 1e-9 m
in position and 1e-9 rad in heading per interval (observed: rounding level, ~1e-15).

Exit codes: 0 after Stop, 2 for bad input (arguments, a refused handshake: another scenario,
clock or wire version), 1 for a link failure (unreachable centre, centre gone).
"""

import argparse
import hashlib
import json
import math
import os
import queue
import struct
import sys
import threading
import time

try:
    import zenoh
except ImportError:  # pragma: no cover - reported to the user
    print("robot.py: the Python package eclipse-zenoh is not installed (pip install eclipse-zenoh)",
          file=sys.stderr)
    sys.exit(2)

# --- wire format (docs/WIRE.md, section 3) ---------------------------------------------------

MAGIC = b"STCW"
WIRE_VERSION = 1
NO_ROBOT = 0xFFFFFFFF
HEADER = struct.Struct("<4sHBBIIQq")  # 32 bytes
assert HEADER.size == 32

HELLO, WELCOME, MEASUREMENT, COMMAND, GROUND_TRUTH = 1, 2, 3, 4, 5
RUN_CONTROL, STATUS, CLOCK_PING, CLOCK_PONG, RECEIPT = 6, 7, 8, 9, 10

START, STOP, REJOINED, FINISH = 0, 1, 2, 3
PLANT = 1
READY, DONE, FAILED = 0, 1, 2
T_MEASUREMENT, T_COMMAND, T_GROUND_TRUTH, T_RUN_CONTROL = 0, 1, 6, 8
EV_SAFETY_STOPS, EV_REJECTED = 0, 1

MSG_HEADER = "qQ"  # t_ns, seq
LINK_INFO = "QqqIBB2x"  # link_seq, send_ns, arrival_ns, attempt, delivered, duplicate
MEASUREMENT_FMT = struct.Struct("<" + MSG_HEADER + "qdddQdd" + LINK_INFO)
COMMAND_FMT = struct.Struct("<" + MSG_HEADER + "Qddqqq" + LINK_INFO)
GT_FIXED = struct.Struct("<" + MSG_HEADER + "QQqqB3xI")
POSE_SAMPLE = struct.Struct("<qddd")
RUN_CONTROL_FMT = struct.Struct("<" + MSG_HEADER + "BB2xiiI")
STATUS_FMT = struct.Struct("<" + MSG_HEADER + "BB2xI16Q16Q4Q")
HELLO_FIXED = struct.Struct("<BB2xI32sQ")
WELCOME_FIXED = struct.Struct("<BB2xI32sQQqqddd")
PING_FMT = struct.Struct("<q")
PONG_FMT = struct.Struct("<Qqqq")
RECEIPT_FMT = struct.Struct("<B7xQq")
assert (MEASUREMENT_FMT.size, COMMAND_FMT.size, GT_FIXED.size, POSE_SAMPLE.size) == (104, 96, 56, 32)
assert (RUN_CONTROL_FMT.size, STATUS_FMT.size, HELLO_FIXED.size, WELCOME_FIXED.size) == (32, 312, 48, 96)
assert (PING_FMT.size, PONG_FMT.size, RECEIPT_FMT.size) == (8, 32, 24)

FIXED_SIZES = {MEASUREMENT: 104, COMMAND: 96, RUN_CONTROL: 32, STATUS: 312,
               CLOCK_PING: 8, CLOCK_PONG: 32, RECEIPT: 24}
# Reserved bytes (payload offsets) of each kind, which must be 0.
LINK_RESERVED = (30, 31)
RESERVED = {
    MEASUREMENT: tuple(72 + o for o in LINK_RESERVED),
    COMMAND: tuple(64 + o for o in LINK_RESERVED),
    RUN_CONTROL: (18, 19),
    WELCOME: (2, 3),
    CLOCK_PING: (),
    CLOCK_PONG: (),
}


class WireError(Exception):
    """A malformed frame (refused, counted, never acted on)."""


class VersionError(WireError):
    """A frame of another wire version."""

    def __init__(self, version):
        super().__init__(f"wire version {version}, this robot speaks {WIRE_VERSION}")
        self.version = version


def encode(kind, robot, seq, sent_ns, payload):
    return HEADER.pack(MAGIC, WIRE_VERSION, kind, 0, len(payload), robot, seq, sent_ns) + payload


def decode(data):
    """(kind, robot, stream_seq, sent_ns, payload) of a frame, or WireError."""
    data = bytes(data)
    if len(data) < HEADER.size:
        raise WireError(f"{len(data)} bytes, shorter than the header")
    magic, version, kind, reserved, length, robot, seq, sent_ns = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError("bad magic")
    if version != WIRE_VERSION:
        raise VersionError(version)
    if reserved != 0:
        raise WireError("reserved header byte not 0")
    if length != len(data) - HEADER.size:
        raise WireError("payload length mismatch")
    payload = data[HEADER.size:]
    if kind in FIXED_SIZES and len(payload) != FIXED_SIZES[kind]:
        raise WireError(f"kind {kind}: payload of {len(payload)} bytes")
    if kind not in FIXED_SIZES and kind not in (HELLO, WELCOME, GROUND_TRUTH):
        raise WireError(f"unknown kind {kind}")
    for off in RESERVED.get(kind, ()):
        if off < len(payload) and payload[off] != 0:
            raise WireError(f"kind {kind}: reserved byte {off} not 0")
    return kind, robot, seq, sent_ns, payload


def finite(*values):
    return all(math.isfinite(v) for v in values)


def decode_command(payload):
    (t_ns, seq, update_index, v, w, t_k, t_next, apply_from,
     link_seq, send_ns, arrival_ns, attempt, delivered, duplicate) = COMMAND_FMT.unpack(payload)
    if not finite(v, w):
        raise WireError("command: non-finite velocity")
    if delivered > 1 or duplicate > 1:
        raise WireError("command: bad flag")
    return dict(update_index=update_index, v=v, w=w, t_k=t_k, t_next=t_next, apply_from=apply_from,
                link=(link_seq, send_ns, arrival_ns, attempt, delivered, duplicate))


def decode_welcome(payload):
    if len(payload) < WELCOME_FIXED.size:
        raise WireError("welcome too short")
    (verdict, clock, count, scenario_hash, hello_inc, centre_inc, horizon_ns, metric_step_ns,
     sx, sy, st) = WELCOME_FIXED.unpack_from(payload)
    if count > 1024 or len(payload) != WELCOME_FIXED.size + 4 * count:
        raise WireError("welcome: robot list size")
    if verdict > 6 or clock > 1 or not finite(sx, sy, st):
        raise WireError("welcome: bad value")
    robots = list(struct.unpack_from(f"<{count}I", payload, WELCOME_FIXED.size))
    if len(set(robots)) != len(robots):
        raise WireError("welcome: repeated robot id")
    return dict(verdict=verdict, clock=clock, scenario_hash=scenario_hash, hello_incarnation=hello_inc,
                centre_incarnation=centre_inc, horizon_ns=horizon_ns, metric_step_ns=metric_step_ns,
                start=(sx, sy, st), robots=robots)


def decode_run_control(payload):
    t_ns, seq, command, service, signal, exit_code, instance = RUN_CONTROL_FMT.unpack(payload)
    if command > 3 or service > 7:
        raise WireError("run control: bad code")
    return command


VERDICTS = {1: "the two hosts hold different scenarios (hash mismatch)",
            2: "the centre speaks another wire version",
            3: "the run has no robot of this id",
            4: "another host already claimed this robot id",
            5: "the hosts run different clocks (sim against wall)",
            6: "wrong role"}


# --- the unicycle (docs/WIRE.md, section 7) ---------------------------------------------------

TAU = 2.0 * math.pi


def wrap(a):
    """Angle in [-pi, pi)."""
    if -math.pi <= a < math.pi:
        return a
    r = (a + math.pi) % TAU - math.pi
    return r - TAU if r >= math.pi else r


def arc(pose, v, w, tau):
    """Pose after holding (v, w) for tau seconds from pose: an exact arc."""
    x, y, th = pose
    phi = w * tau
    if abs(phi) < 1e-3:
        p2 = phi * phi
        s = 1.0 - p2 / 6.0 + p2 * p2 / 120.0
        c = phi / 2.0 - phi * p2 / 24.0 + phi * p2 * p2 / 720.0
    else:
        s = math.sin(phi) / phi
        c = (1.0 - math.cos(phi)) / phi
    d = v * tau
    ct, st = math.cos(th), math.sin(th)
    return (x + d * (ct * s - st * c), y + d * (st * s + ct * c), wrap(th + phi))


# --- the robot ---------------------------------------------------------------------------------


class Publisher:
    """One key expression, frames numbered 1, 2, ... and stamped with the link clock."""

    def __init__(self, session, key, robot):
        self.key, self.robot, self.seq = key, robot, 0
        self.lock = threading.Lock()
        self.pub = session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME, express=True)

    def send(self, kind, make_payload):
        with self.lock:
            self.seq += 1
            now = time.monotonic_ns()
            self.pub.put(encode(kind, self.robot, self.seq, now, make_payload(now)))
            return self.seq


class Stream:
    """Per-stream sequence check: act only on numbers higher than any accepted before."""

    def __init__(self):
        self.newest = 0
        self.refused = 0
        self.missing = 0

    def accept(self, seq):
        if seq > self.newest:
            self.missing += seq - self.newest - 1
            self.newest = seq
            return True
        self.refused += 1
        return False


class Robot:
    def __init__(self, args):
        self.args = args
        self.robot = args.robot_id
        run = args.run_id
        self.keys = {
            "hello": f"stc/{run}/hello",
            "welcome": f"stc/{run}/welcome",
            "control": f"stc/{run}/control",
            "uplink": f"stc/{run}/robot{self.robot}/uplink",
            "downlink": f"stc/{run}/robot{self.robot}/downlink",
            "ground_truth": f"stc/{run}/robot{self.robot}/ground_truth",
            "status": f"stc/{run}/robot{self.robot}/status",
            "receipt": f"stc/{run}/robot{self.robot}/receipt",
            "clock_in": f"stc/{run}/robot{self.robot}/clock/from_centre",
            "clock_out": f"stc/{run}/robot{self.robot}/clock/from_robot",
            "alive": f"stc/{run}/alive/robot{self.robot}",
            "alive_centre": f"stc/{run}/alive/centre",
        }
        with open(args.scenario, "rb") as f:
            self.scenario_hash = hashlib.sha3_256(f.read()).digest()
        self.clock_kind = 1 if args.clock == "wall" else 0
        self.incarnation = int.from_bytes(os.urandom(8), "little") or 1
        self.inbox = queue.Queue()
        self.streams = {}
        self.published = [0] * 16
        self.received = [0] * 16
        self.events = [0] * 4
        self.malformed = 0
        self.centre_gone = threading.Event()

    # -- session ---------------------------------------------------------------------------
    def open(self):
        conf = zenoh.Config()
        for key, value in [
            ("mode", "peer"),
            ("connect/endpoints", [self.args.connect]),
            ("listen/endpoints", []),
            ("connect/timeout_ms", int(self.args.connect_timeout * 1000)),
            ("connect/exit_on_failure", True),
            ("connect/retry", {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}),
            ("scouting/multicast/enabled", False),
            ("scouting/gossip/enabled", False),
            ("transport/link/tx/lease", 2000),
            ("transport/link/tx/keep_alive", 4),
        ]:
            conf.insert_json5(key, json.dumps(value))
        try:
            self.session = zenoh.open(conf)
        except Exception as e:  # zenoh raises ZError
            raise LinkFailure(f"could not reach the centre at {self.args.connect} within "
                              f"{self.args.connect_timeout} s: {e}") from e
        s = self.session
        self.token = s.liveliness().declare_token(self.keys["alive"])
        self.pubs = {name: Publisher(s, self.keys[name], NO_ROBOT if name == "hello" else self.robot)
                     for name in ("hello", "uplink", "ground_truth", "status", "receipt", "clock_out")}
        # Every callback runs on Zenoh's receiving thread (not indirect: a Python thread per
        # subscriber), so the inbox holds the centre's frames and its going in the order they
        # came: its Stop before its liveliness token's end.
        def direct(f):
            return zenoh.handlers.Callback(f, indirect=False)
        self.subs = [
            s.declare_subscriber(self.keys[name], direct(self._queue(name)))
            for name in ("welcome", "control", "downlink")
        ]
        self.subs.append(s.declare_subscriber(self.keys["clock_in"], direct(self._on_clock)))
        self.subs.append(s.liveliness().declare_subscriber(
            self.keys["alive_centre"], direct(self._on_centre_liveliness), history=True))

    def _queue(self, name):
        def on_sample(sample):
            self.inbox.put((name, sample.payload.to_bytes(), time.monotonic_ns()))
        return on_sample

    def _on_centre_liveliness(self, sample):
        if sample.kind == zenoh.SampleKind.DELETE:
            self.centre_gone.set()
            self.inbox.put(("centre_gone", b"", time.monotonic_ns()))

    def _on_clock(self, sample):
        """Answer a ping at once (section 6); pongs to our own pings are not used here."""
        t2 = time.monotonic_ns()
        try:
            kind, _robot, seq, _sent, payload = decode(sample.payload.to_bytes())
        except WireError:
            self.malformed += 1
            return
        stream = self.streams.setdefault("clock_in", Stream())
        if kind != CLOCK_PING or not stream.accept(seq):
            return
        (t1,) = PING_FMT.unpack(payload)
        self.pubs["clock_out"].send(CLOCK_PONG, lambda t3: PONG_FMT.pack(seq, t1, t2, t3))

    def frames(self, name_wanted=None, timeout=None):
        """Decoded, sequence-checked frames from the inbox."""
        try:
            name, data, recv_ns = self.inbox.get(timeout=timeout)
        except queue.Empty:
            return None
        if name == "centre_gone":
            return ("centre_gone", None, None, recv_ns)
        try:
            kind, robot, seq, sent_ns, payload = decode(data)
        except VersionError:
            raise
        except WireError as e:
            self.malformed += 1
            print(f"robot.py: refused a malformed frame on {name}: {e}", file=sys.stderr)
            return ("skip", None, None, recv_ns)
        stream = self.streams.setdefault(name, Stream())
        if name != "welcome" and not stream.accept(seq):
            return ("skip", None, None, recv_ns)
        return (name, kind, (robot, seq, sent_ns, payload), recv_ns)

    # -- handshake (section 5) ---------------------------------------------------------------
    def handshake(self):
        hello = HELLO_FIXED.pack(1, self.clock_kind, 1, self.scenario_hash, self.incarnation)
        hello += struct.pack("<I", self.robot)
        deadline = time.monotonic() + self.args.handshake_timeout
        while time.monotonic() < deadline:
            self.pubs["hello"].send(HELLO, lambda _now: hello)
            until = min(time.monotonic() + 0.1, deadline)
            while time.monotonic() < until:
                try:
                    got = self.frames(timeout=max(0.0, until - time.monotonic()))
                except VersionError as e:
                    raise BadInput(f"the centre speaks wire version {e.version}, "
                                   f"this robot speaks {WIRE_VERSION}")
                if got is None:
                    break
                name, kind, rest, _ = got
                if name == "centre_gone":
                    continue
                if name != "welcome" or kind != WELCOME:
                    self.inbox_later.append(got)
                    continue
                robot, _seq, _sent, payload = rest
                try:
                    w = decode_welcome(payload)
                except WireError:
                    self.malformed += 1
                    continue
                if w["hello_incarnation"] != self.incarnation or robot != self.robot:
                    continue
                if w["verdict"] != 0:
                    raise BadInput(f"the centre refused robot {self.robot}: "
                                   f"{VERDICTS.get(w['verdict'], 'unknown verdict')}")
                if w["scenario_hash"] != self.scenario_hash:
                    raise BadInput("the two hosts hold different scenarios (hash mismatch)")
                if w["clock"] != self.clock_kind:
                    raise BadInput("the hosts run different clocks (sim against wall)")
                return w
        raise LinkFailure(f"no welcome from the centre within {self.args.handshake_timeout} s")

    # -- messages ----------------------------------------------------------------------------
    def status(self, state):
        def payload(_now):
            return STATUS_FMT.pack(0, self.pubs["status"].seq, PLANT, state, self.robot,
                                   *self.published, *self.received, *self.events)
        self.pubs["status"].send(STATUS, payload)

    def measurement(self, index):
        x, y, th = self.pose
        t = self.t
        self.published[T_MEASUREMENT] += 1
        seq = self.published[T_MEASUREMENT]
        self.pubs["uplink"].send(MEASUREMENT, lambda _now: MEASUREMENT_FMT.pack(
            t, seq, t, x, y, th, index, 0.0, 0.0, 0, 0, 0, 0, 0, 0))

    def ground_truth(self, index, start_pose, u, t_k, t_next, final):
        step = self.metric_step
        r = t_k % step
        g = t_k if r == 0 else t_k - r + step
        samples = []
        while g < t_next:
            x, y, th = arc(start_pose, u[0], u[1], (g - t_k) / 1e9)
            samples.append(POSE_SAMPLE.pack(g, x, y, th))
            g += step
        self.published[T_GROUND_TRUTH] += 1
        seq = self.published[T_GROUND_TRUTH]
        fixed = GT_FIXED.pack(t_k, seq, index, index + 1, t_k, t_next, 1 if final else 0, len(samples))
        self.pubs["ground_truth"].send(GROUND_TRUTH, lambda _now: fixed + b"".join(samples))

    def receipt(self, seq, recv_ns):
        self.pubs["receipt"].send(RECEIPT, lambda _now: RECEIPT_FMT.pack(COMMAND, seq, recv_ns))

    # -- the run (section 7) -------------------------------------------------------------------
    def run(self):
        self.inbox_later = []
        self.open()
        w = self.handshake()
        self.horizon = w["horizon_ns"]
        self.metric_step = w["metric_step_ns"]
        if self.metric_step <= 0 or self.horizon <= 0:
            raise BadInput("the welcome carries a non-positive horizon or metric step")
        self.pose = (w["start"][0], w["start"][1], wrap(w["start"][2]))
        self.t = 0
        self.expected = 0
        self.over = False
        self.started = False
        print(f"robot.py: robot {self.robot} joined run {self.args.run_id} "
              f"(horizon {self.horizon / 1e9} s)", file=sys.stderr)
        self.status(READY)
        pending = list(self.inbox_later)
        while True:
            got = pending.pop(0) if pending else self.frames(timeout=0.5)
            if got is None:
                if self.centre_gone.is_set():
                    raise LinkFailure("the centre disappeared (liveliness token gone)")
                continue
            name, kind, rest, recv_ns = got
            if name == "centre_gone":
                raise LinkFailure("the centre disappeared (liveliness token gone)")
            if name == "control" and kind == RUN_CONTROL:
                try:
                    command = decode_run_control(rest[3])
                except WireError:
                    self.malformed += 1
                    continue
                self.received[T_RUN_CONTROL] += 1
                if command == START and not self.started:
                    self.started = True
                    self.measurement(0)
                elif command == FINISH:
                    self.status(DONE)
                elif command == STOP:
                    return 0
            elif name == "downlink" and kind == COMMAND:
                _robot, seq, _sent, payload = rest
                self.receipt(seq, recv_ns)
                try:
                    c = decode_command(payload)
                except WireError:
                    self.events[EV_REJECTED] += 1
                    continue
                self.on_command(c)

    def on_command(self, c):
        ok = (self.started and not self.over and c["update_index"] == self.expected
              and c["t_k"] == self.t and self.t < c["t_next"] <= self.horizon
              and c["link"] == (0, 0, 0, 0, 0, 0))
        if not ok:
            self.events[EV_REJECTED] += 1
            print(f"robot.py: refused command {c['update_index']} (t_k {c['t_k']}, "
                  f"t_next {c['t_next']}, robot at {self.t})", file=sys.stderr)
            return
        self.received[T_COMMAND] += 1
        start, t_k, t_next = self.pose, c["t_k"], c["t_next"]
        final = t_next >= self.horizon
        self.ground_truth(c["update_index"], start, (c["v"], c["w"]), t_k, t_next, final)
        self.pose = arc(start, c["v"], c["w"], (t_next - t_k) / 1e9)
        self.t = t_next
        self.expected += 1
        if final:
            self.over = True
            self.status(DONE)
        else:
            self.measurement(self.expected)


class BadInput(Exception):
    pass


class LinkFailure(Exception):
    pass


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--connect", required=True, help="the centre's endpoint, tcp/HOST:PORT")
    p.add_argument("--run-id", required=True, help="the run id (key expressions stc/<run>/...)")
    p.add_argument("--robot-id", type=int, default=0, help="this robot's id (default 0)")
    p.add_argument("--scenario", required=True, help="the scenario TOML file (hashed for the handshake)")
    p.add_argument("--clock", choices=["sim", "wall"], default="sim")
    p.add_argument("--connect-timeout", type=float, default=5.0, help="seconds (default 5)")
    p.add_argument("--handshake-timeout", type=float, default=10.0, help="seconds (default 10)")
    args = p.parse_args(argv)
    if not args.connect.startswith("tcp/") or ":" not in args.connect[4:]:
        print(f"robot.py: --connect must be tcp/HOST:PORT, got {args.connect!r}", file=sys.stderr)
        return 2
    if args.clock == "wall":
        print("robot.py: --clock wall is not implemented by this robot; use --clock sim", file=sys.stderr)
        return 2
    if not (0 <= args.robot_id < NO_ROBOT):
        print("robot.py: --robot-id must be a u32 below 4294967295", file=sys.stderr)
        return 2
    robot = None
    try:
        robot = Robot(args)
        return robot.run()
    except OSError as e:
        print(f"robot.py: {e}", file=sys.stderr)
        return 2
    except BadInput as e:
        print(f"robot.py: {e}", file=sys.stderr)
        return 2
    except LinkFailure as e:
        print(f"robot.py: {e}", file=sys.stderr)
        return 1
    finally:
        if robot is not None and hasattr(robot, "session"):
            robot.session.close()


if __name__ == "__main__":
    sys.exit(main())
