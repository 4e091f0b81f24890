#!/usr/bin/env python3
"""An independent Foxglove WebSocket client for `mti view`'s test (issue 16, acceptance 4).

It speaks the Foxglove WebSocket protocol as Foxglove documents it (ws-protocol's spec.md),
on the PyPI `websockets` package: it offers the protocol's subprotocols, reads `serverInfo`
and the `advertise` messages, checks that every expected topic is advertised with an encoding
and a schema, subscribes to them, and decodes the binary Message Data frames (opcode 1, uint32
subscription id, uint64 log time, payload): JSON channels with `json`, CDR channels with the
PyPI `mcap-ros2-support` decoder built from the schema text the server advertised (as the
Foxglove app does). It writes what it advertised and decoded as JSON for the Rust test to
compare with the samples it read from iceoryx2.

Exit status: 0 checked and written, 1 a check failed (the message says which), 3 timeout,
4 a package is missing.
"""

import argparse
import asyncio
import json
import struct
import sys

try:
    import websockets
    from mcap_ros2._dynamic import generate_dynamic
except ImportError as e:  # the Rust test skips (outside CI) on this status
    print(f"missing package: {e}", file=sys.stderr)
    sys.exit(4)

# the subprotocols of the Foxglove WebSocket protocol, newest SDK name first
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
OP_MESSAGE_DATA = 0x01
# what was received so far, for the timeout message
PROGRESS = {"got": {}}


def fail(msg):
    print(f"check failed: {msg}", file=sys.stderr)
    sys.exit(1)


def plain(value):
    """A decoded ROS 2 message (nested SimpleNamespace objects) as JSON-able dicts."""
    slots = getattr(type(value), "__slots__", None)
    if slots is not None and not isinstance(value, (str, bytes)):
        return {k: plain(getattr(value, k)) for k in slots}
    if hasattr(value, "__dict__"):
        return {k: plain(v) for k, v in vars(value).items() if not k.startswith("_")}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


async def connect(url):
    """Connects, retrying while the server is not listening yet."""
    while True:
        try:
            return await websockets.connect(
                url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=10
            )
        except OSError:
            await asyncio.sleep(0.1)


async def session(args, topics):
    async with await connect(args.url) as ws:
        if ws.subprotocol not in SUBPROTOCOLS:
            fail(f"negotiated subprotocol {ws.subprotocol!r}")
        server_info = None
        channels = {}  # topic -> advertised channel
        # 1. serverInfo, then advertise messages until every expected topic is known
        while server_info is None or not all(t in channels for t in topics):
            msg = await ws.recv()
            if isinstance(msg, bytes):
                continue
            m = json.loads(msg)
            if m.get("op") == "serverInfo":
                server_info = m
            elif m.get("op") == "advertise":
                for ch in m.get("channels", []):
                    channels[ch["topic"]] = ch
        for t in topics:
            ch = channels[t]
            for key in ("id", "encoding", "schemaName", "schema"):
                if key not in ch:
                    fail(f"{t}: the advertisement has no {key}: {ch}")
        # 2. subscribe to each expected topic with a subscription id of our choosing
        subs = {}
        decoders = {}
        for i, t in enumerate(topics, start=1):
            ch = channels[t]
            subs[i] = t
            if ch["encoding"] == "cdr":
                if ch.get("schemaEncoding") != "ros2msg":
                    fail(f"{t}: cdr with schema encoding {ch.get('schemaEncoding')!r}")
                decoders[t] = generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]
            elif ch["encoding"] == "json":
                if ch.get("schemaEncoding") != "jsonschema":
                    fail(f"{t}: json with schema encoding {ch.get('schemaEncoding')!r}")
                json.loads(ch["schema"])  # the schema is JSON itself
            else:
                fail(f"{t}: unexpected encoding {ch['encoding']!r}")
        await ws.send(
            json.dumps(
                {
                    "op": "subscribe",
                    "subscriptions": [
                        {"id": i, "channelId": channels[t]["id"]} for i, t in subs.items()
                    ],
                }
            )
        )
        # 3. Message Data frames until each topic has its count
        got = PROGRESS["got"] = {t: [] for t in topics}
        while any(len(got[t]) < args.want[t] for t in topics):
            msg = await ws.recv()
            if not isinstance(msg, bytes):
                continue
            if len(msg) < 13 or msg[0] != OP_MESSAGE_DATA:
                continue
            sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
            payload = msg[13:]
            t = subs.get(sub_id)
            if t is None:
                fail(f"message for subscription {sub_id}, never subscribed")
            if len(got[t]) >= args.want[t]:
                continue
            if channels[t]["encoding"] == "json":
                value = json.loads(payload)
            else:
                value = plain(decoders[t](payload))
            got[t].append({"log_time": log_time, "msg": value})
        return {
            "subprotocol": ws.subprotocol,
            "server_name": server_info.get("name"),
            "channels": {
                t: {k: channels[t].get(k) for k in ("encoding", "schemaName", "schemaEncoding", "schema")}
                for t in topics
            },
            "messages": got,
        }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", required=True)
    ap.add_argument("--count", type=int, required=True, help="messages per topic to collect")
    ap.add_argument(
        "--topics", required=True, help="comma-separated topics, each optionally TOPIC:COUNT"
    )
    ap.add_argument("--out", required=True)
    ap.add_argument("--timeout", type=float, default=30.0)
    args = ap.parse_args()
    topics, want = [], {}
    for item in args.topics.split(","):
        topic, _, n = item.partition(":")
        topics.append(topic)
        want[topic] = int(n) if n else args.count
    args.want = want
    try:
        result = asyncio.run(asyncio.wait_for(session(args, topics), args.timeout))
    except asyncio.TimeoutError:
        counts = {t: len(m) for t, m in PROGRESS["got"].items()}
        print(f"timeout after {args.timeout} s; messages so far: {counts}", file=sys.stderr)
        sys.exit(3)
    with open(args.out, "w") as f:
        json.dump(result, f)


if __name__ == "__main__":
    main()
