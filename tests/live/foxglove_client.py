#!/usr/bin/env python3
"""An independent client of the viewer's Foxglove WebSocket server (subprotocol foxglove.sdk.v1),
written against the protocol's specification with `websockets` (PyPI), `protobuf` and
`jsonschema`; none of the project's code.

    foxglove_client.py stream ADDR (--updates N --accesses M | --summary FILE) [--poses P]
                              [--robots R] [--lossy]
        checks the channels advertised, subscribes to all, decodes every message against its
        channel's schema (protobuf FileDescriptorSet or JSON Schema), and waits for the
        counters to reach N updates and M accesses; then checks that P pose messages came on
        each /robot<i>/pose (the replay waited for this client before streaming). With
        --lossy (a server that may drop for a slow client), at most P pose and N update
        messages; the cumulative counters must reach N and M all the same.

    foxglove_client.py garbage ADDR
        sends garbage of every kind and checks that each is answered (a status message) or
        dropped (the connection closed), or, for a well-formed message that asks for nothing,
        ignored with the connection still served; that a well-behaved client connected at the
        same time keeps receiving, and that a new client is served afterwards.

Prints one JSON object with what it saw; exits non-zero on any failed check.
"""

import argparse
import asyncio
import base64
import json
import socket
import struct
import sys
import time

import jsonschema
import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA = 0x01

EXPECTED = {
    "/run": ("json", "jsonschema", "stc.viewer.Run"),
    "/counters": ("json", "jsonschema", "stc.viewer.Counters"),
    "/channel/load": ("json", "jsonschema", "stc.viewer.ChannelLoad"),
    "/viewer/stats": ("json", "jsonschema", "stc.viewer.Stats"),
    "/updates": ("protobuf", "protobuf", "foxglove.SceneUpdate"),
}
PER_ROBOT = {
    "pose": ("protobuf", "protobuf", "foxglove.PoseInFrame"),
    "reference": ("protobuf", "protobuf", "foxglove.PoseInFrame"),
    "path": ("protobuf", "protobuf", "foxglove.PosesInFrame"),
    "reference_path": ("protobuf", "protobuf", "foxglove.PosesInFrame"),
    "update": ("json", "jsonschema", "stc.viewer.Update"),
    "track": ("json", "jsonschema", "stc.viewer.Track"),
}


class Failure(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Failure(what)


def decoder_for(channel):
    """A function bytes -> decoded message for an advertised channel, built from its schema."""
    if channel["encoding"] == "protobuf":
        check(channel["schemaEncoding"] == "protobuf", f"{channel['topic']}: schema encoding")
        fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
        pool = descriptor_pool.DescriptorPool()
        for f in fds.file:
            pool.Add(f)
        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
        return lambda data: cls.FromString(data)
    check(channel["encoding"] == "json", f"{channel['topic']}: encoding {channel['encoding']}")
    check(channel["schemaEncoding"] == "jsonschema", f"{channel['topic']}: schema encoding")
    schema = json.loads(channel["schema"])
    check(schema.get("type") == "object", f"{channel['topic']}: schema is not an object schema")
    jsonschema.Draft7Validator.check_schema(schema)
    validator = jsonschema.Draft7Validator(schema)

    def decode(data):
        msg = json.loads(data.decode("utf-8"))
        errors = list(validator.iter_errors(msg))
        check(not errors, f"{channel['topic']}: {msg} does not match its schema: {errors[:1]}")
        return msg

    return decode


async def handshake(ws, want_topics, timeout=10.0):
    """serverInfo, then advertisements until every topic in want_topics is known."""
    channels = {}
    server_info = None
    deadline = time.monotonic() + timeout
    while server_info is None or not want_topics <= set(channels):
        left = deadline - time.monotonic()
        check(left > 0, f"channels not advertised within {timeout} s: {sorted(want_topics - set(channels))}")
        raw = await asyncio.wait_for(ws.recv(), left)
        if isinstance(raw, bytes):
            continue
        msg = json.loads(raw)
        if msg["op"] == "serverInfo":
            server_info = msg
        elif msg["op"] == "advertise":
            for ch in msg["channels"]:
                channels[ch["topic"]] = ch
    check(server_info is not None, "no serverInfo")
    return server_info, channels


def check_pose(msg, topic):
    check(msg.frame_id == "world", f"{topic}: frame {msg.frame_id!r}")
    q = msg.pose.orientation
    norm = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w
    check(abs(norm - 1.0) < 1e-9, f"{topic}: quaternion norm² {norm}")


async def stream(args):
    url = f"ws://{args.addr}/"
    want = set(EXPECTED) | {f"/robot{i}/{name}" for i in range(args.robots) for name in PER_ROBOT}
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        check(ws.subprotocol == SUBPROTOCOL, f"negotiated {ws.subprotocol!r}")
        server_info, channels = await handshake(ws, want)
        for topic, ch in channels.items():
            expected = EXPECTED.get(topic)
            if expected is None and topic.startswith("/robot"):
                expected = PER_ROBOT.get(topic.split("/", 2)[2])
            check(expected is not None, f"unexpected channel {topic}")
            got = (ch["encoding"], ch["schemaEncoding"], ch["schemaName"])
            check(got == expected, f"{topic}: {got}, expected {expected}")
        subs = {}
        decoders = {}
        for sub_id, (topic, ch) in enumerate(sorted(channels.items()), start=1):
            subs[sub_id] = topic
            decoders[sub_id] = decoder_for(ch)
        await ws.send(json.dumps({
            "op": "subscribe",
            "subscriptions": [{"id": s, "channelId": channels[t]["id"]} for s, t in subs.items()],
        }))
        counts = {t: 0 for t in channels}
        last_counters = None
        done_at = None
        statuses = []
        deadline = time.monotonic() + args.timeout
        while True:
            now = time.monotonic()
            check(now < deadline, f"counters did not reach the summary within {args.timeout} s: {last_counters}")
            if done_at is not None and now - done_at > args.settle:
                break
            if args.updates is None:
                read_summary(args)
            try:
                raw = await asyncio.wait_for(ws.recv(), 0.25)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:
                # A live run's server goes away when the run is over: fine once everything came.
                if args.updates is None:
                    read_summary(args)
                total = (last_counters or {}).get("total", {})
                reached = (total.get("updates"), total.get("accesses")) == (args.updates, args.accesses)
                check(done_at is not None or reached,
                      f"the server closed before the counters reached the summary: {last_counters}")
                break
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg["op"] == "status":
                    statuses.append(msg)
                continue
            check(raw[0] == OP_MESSAGE_DATA, f"binary opcode {raw[0]}")
            sub_id, _log_time = struct.unpack_from("<IQ", raw, 1)
            topic = subs[sub_id]
            msg = decoders[sub_id](raw[13:])
            counts[topic] += 1
            if topic.endswith("/pose") or topic.endswith("/reference"):
                check_pose(msg, topic)
            elif topic == "/counters":
                last_counters = msg
                total = msg["total"]
                if args.updates is None:
                    read_summary(args)
                if done_at is None and (total["updates"], total["accesses"]) == (args.updates, args.accesses):
                    done_at = time.monotonic()
            elif topic.endswith("/update"):
                check(msg["index"] >= 1 and msg["interval_s"] >= 0, f"{topic}: {msg}")
            elif topic == "/updates":
                for e in msg.entities:
                    check(len(e.spheres) == 1 and e.frame_id == "world", f"/updates entity {e.id}")
        for i in range(args.robots):
            topic = f"/robot{i}/pose"
            if args.poses is not None:
                got_ok = counts[topic] <= args.poses if args.lossy else counts[topic] == args.poses
                check(got_ok, f"{topic}: {counts[topic]} pose messages, expected {args.poses}")
            if not args.lossy:
                check(counts[f"/robot{i}/reference"] == counts[topic], f"/robot{i}/reference: {counts}")
            check(counts[f"/robot{i}/path"] >= 1, f"/robot{i}/path never came")
        updates_seen = sum(counts[f"/robot{i}/update"] for i in range(args.robots))
        if args.lossy:
            check(1 <= updates_seen <= args.updates, f"{updates_seen} update messages, at most {args.updates} expected")
        else:
            check(updates_seen == args.updates, f"{updates_seen} update messages, expected {args.updates}")
        check(counts["/updates"] >= 1, "no /updates marker")
        check(counts["/run"] >= 1, "no /run message")
        return {
            "server": server_info.get("name"),
            "channels": sorted(channels),
            "counts": counts,
            "counters": last_counters,
            "statuses": statuses,
        }


def read_summary(args):
    """--summary: the expected updates and accesses, once the run has written its summary."""
    try:
        with open(args.summary) as f:
            summary = json.load(f)
    except (OSError, ValueError):
        return
    args.updates, args.accesses = summary["updates"], summary["wireless_accesses"]


async def outcome(ws, what, stats_id, timeout=2.0):
    """After garbage: a status message from the server, the connection closed, or (for a
    well-formed message that asks for nothing, e.g. unsubscribing what was never subscribed)
    nothing; then the connection must still be served: a subscription gets data."""
    answer = None
    deadline = time.monotonic() + timeout
    while answer is None and time.monotonic() < deadline:
        try:
            raw = await asyncio.wait_for(ws.recv(), deadline - time.monotonic())
        except asyncio.TimeoutError:
            break
        except websockets.ConnectionClosed:
            return "closed"
        if isinstance(raw, str):
            msg = json.loads(raw)
            if msg.get("op") == "status":
                answer = f"status: {msg.get('message')}"
    try:
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 99, "channelId": stats_id}]}))
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            raw = await asyncio.wait_for(ws.recv(), deadline - time.monotonic())
            if isinstance(raw, bytes) and raw[0] == OP_MESSAGE_DATA:
                return (answer or "ignored") + "; still served"
    except websockets.ConnectionClosed:
        return (answer or "") + " closed"
    except asyncio.TimeoutError:
        pass
    raise Failure(f"{what}: {answer or 'no answer'}, and the connection is neither closed nor served")


def raw_tcp(addr, payload, timeout=5.0):
    """Sends bytes on a fresh TCP connection and returns what comes back before it closes."""
    host, port = addr.rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=timeout) as s:
        s.sendall(payload)
        try:
            s.shutdown(socket.SHUT_WR)
        except OSError:
            pass
        chunks = []
        try:
            while True:
                b = s.recv(65536)
                if not b:
                    break
                chunks.append(b)
        except (socket.timeout, ConnectionResetError):
            pass
        return b"".join(chunks)


async def garbage(args):
    url = f"ws://{args.addr}/"
    answers = {}
    # An unbounded receive queue: this client reads only at the end, and with websockets'
    # default (16 frames) it stops reading the socket, so its close handshake waits its 10 s
    # timeout for a close frame stuck behind unread data.
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None, max_queue=None) as good:
        _, channels = await handshake(good, {"/viewer/stats"})
        stats_id = channels["/viewer/stats"]["id"]
        await good.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": stats_id}]}))

        cases = [
            ("text that is not JSON", "this is { not json"),
            ("binary junk", b"\xff\x00\x01garbage\x00" * 10),
            ("unknown op", json.dumps({"op": "launchMissiles"})),
            ("subscribe without subscriptions", json.dumps({"op": "subscribe"})),
            ("subscribe to an unknown channel",
             json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 987654321}]})),
            ("unsubscribe an unknown subscription", json.dumps({"op": "unsubscribe", "subscriptionIds": [424242]})),
            ("a megabyte of text", "x" * (1 << 20)),
            ("client publish without the capability",
             json.dumps({"op": "advertise", "channels": [{"id": 1, "topic": "/x", "encoding": "json", "schemaName": "x"}]})),
            ("service call without services", b"\x02\x01\x00\x00\x00\x01\x00\x00\x00\x04\x00\x00\x00json{}"),
        ]
        for what, payload in cases:
            async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as bad:
                await handshake(bad, set())
                await bad.send(payload)
                answers[what] = await outcome(bad, what, stats_id)

        # Below the WebSocket: a refused handshake and raw garbage.
        try:
            async with websockets.connect(url, subprotocols=["not.a.protocol"]):
                raise Failure("a handshake with an unknown subprotocol was accepted")
        except websockets.InvalidStatus as e:
            answers["unknown subprotocol"] = f"HTTP {e.response.status_code}"
        answers["raw bytes"] = repr(raw_tcp(args.addr, b"\x00\x01\x02garbage\r\n\r\n")[:40])
        answers["HTTP to an unknown path"] = raw_tcp(args.addr, b"GET /nope HTTP/1.1\r\nHost: x\r\n\r\n").split(b"\r\n", 1)[0].decode()
        check(answers["HTTP to an unknown path"].startswith("HTTP/1.1 404"), answers["HTTP to an unknown path"])
        answers["HTTP POST"] = raw_tcp(args.addr, b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n").split(b"\r\n", 1)[0].decode()
        check(answers["HTTP POST"].startswith("HTTP/1.1 405"), answers["HTTP POST"])
        page = raw_tcp(args.addr, b"GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        check(page.startswith(b"HTTP/1.1 200") and b"stc viewer" in page, f"the page: {page[:80]!r}")
        check(b"http://" not in page.split(b"\r\n\r\n", 1)[1] and b"https://" not in page.split(b"\r\n\r\n", 1)[1],
              "the page refers to another site")

        # The well-behaved client was served all along.
        got = 0
        deadline = time.monotonic() + 5
        while got < 3 and time.monotonic() < deadline:
            raw = await asyncio.wait_for(good.recv(), 5)
            if isinstance(raw, bytes) and raw[0] == OP_MESSAGE_DATA:
                got += 1
        check(got >= 3, "the well-behaved client stopped receiving")
    # And a new client is served.
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as again:
        _, channels = await handshake(again, {"/viewer/stats", "/counters"})
    check(answers["subscribe to an unknown channel"].startswith("status"), answers["subscribe to an unknown channel"])
    check(answers["text that is not JSON"].startswith("status"), answers["text that is not JSON"])
    return {"answers": answers, "channels_after": sorted(channels)}


def main():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="mode", required=True)
    s = sub.add_parser("stream")
    s.add_argument("addr")
    s.add_argument("--updates", type=int)
    s.add_argument("--accesses", type=int)
    s.add_argument("--summary", help="a live run's summary.json: the updates and accesses expected, read "
                                     "once the run has written it (instead of --updates and --accesses)")
    s.add_argument("--poses", type=int, help="pose messages expected on each /robot<i>/pose")
    s.add_argument("--robots", type=int, default=1)
    s.add_argument("--lossy", action="store_true",
                   help="the server may have dropped messages for this client (a burst): pose and update "
                        "messages at most the numbers given; the cumulative counters must still reach them")
    s.add_argument("--timeout", type=float, default=120)
    s.add_argument("--settle", type=float, default=1.0)
    g = sub.add_parser("garbage")
    g.add_argument("addr")
    args = p.parse_args()
    if args.mode == "stream" and (args.updates is None or args.accesses is None) and args.summary is None:
        p.error("stream needs --updates and --accesses, or --summary")
    try:
        result = asyncio.run(stream(args) if args.mode == "stream" else garbage(args))
    except Failure as e:
        print(f"FAILED: {e}", file=sys.stderr)
        sys.exit(1)
    print(json.dumps(result, default=str))


if __name__ == "__main__":
    main()
