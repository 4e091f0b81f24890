#!/usr/bin/env python3
"""An independent ROS 2-over-zenoh subscriber for the bridge's tests (issue 16, acceptance 2).

It uses only PyPI packages of other authors: `eclipse-zenoh` for the session, liveliness and
subscriptions, and `rosbags` (its own copy of the ROS 2 message definitions) to decode the CDR.
It checks what rmw_zenoh's design fixes -- data key expressions
`<domain>/<topic>/<dds type>/<RIHS01 hash>`, the 33-byte attachment (int64 sequence number,
int64 source timestamp, LEB128 length 16 and the 16-byte gid), liveliness tokens for the node
and its publishers -- and writes what it decoded as JSON for the Rust test to compare with the
samples it read from iceoryx2.

Exit status: 0 checked and written, 1 a check failed (the message says which), 3 timeout,
4 a package is missing.
"""

import argparse
import json
import sys
import threading
import time

try:
    import zenoh
    from rosbags.typesys import Stores, get_typestore
except ImportError as e:  # the Rust test skips (outside CI) on this status
    print(f"missing package: {e}", file=sys.stderr)
    sys.exit(4)

# sensor_msgs/msg/Imu's RIHS01 hash as ROS 2 publishes it (Jazzy and later)
IMU_HASH = "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b"
TYPES = {
    "sensor_msgs::msg::dds_::Imu_": "sensor_msgs/msg/Imu",
    "sensor_msgs::msg::dds_::MagneticField_": "sensor_msgs/msg/MagneticField",
    "sensor_msgs::msg::dds_::Temperature_": "sensor_msgs/msg/Temperature",
}


def fail(msg):
    print(f"check failed: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--count", type=int, required=True, help="messages per topic to collect")
    ap.add_argument("--topics", required=True, help="comma-separated fully qualified topics")
    ap.add_argument("--out", required=True)
    ap.add_argument("--timeout", type=float, default=30.0)
    args = ap.parse_args()
    topics = args.topics.split(",")

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)

    lock = threading.Lock()
    data = {t: [] for t in topics}
    tokens = set()

    def on_data(sample):
        key = str(sample.key_expr)
        att = sample.attachment.to_bytes() if sample.attachment is not None else b""
        with lock:
            for t in topics:
                if key.startswith(f"{args.domain}/{t.strip('/')}/") and len(data[t]) < args.count:
                    data[t].append((key, att, sample.payload.to_bytes()))

    def on_token(sample):
        if sample.kind == zenoh.SampleKind.PUT:
            with lock:
                tokens.add(str(sample.key_expr))

    lv = f"@ros2_lv/{args.domain}/**"
    live_sub = session.liveliness().declare_subscriber(lv, on_token, history=True)
    data_sub = session.declare_subscriber(f"{args.domain}/**", on_data)
    deadline = time.monotonic() + args.timeout
    while True:
        with lock:
            done = all(len(v) >= args.count for v in data.values())
        if done:
            break
        if time.monotonic() > deadline:
            with lock:
                got = {t: len(v) for t, v in data.items()}
            print(f"timeout: got {got}, tokens {sorted(tokens)}", file=sys.stderr)
            sys.exit(3)
        time.sleep(0.02)
    # the tokens as a late joiner's query sees them, too
    for reply in session.liveliness().get(lv):
        if reply.ok is not None:
            tokens.add(str(reply.ok.key_expr))
    data_sub.undeclare()
    live_sub.undeclare()

    store = get_typestore(Stores.ROS2_JAZZY)
    node_tokens = [t for t in tokens if t.split("/")[5:6] == ["NN"]]
    if not node_tokens:
        fail(f"no node (NN) liveliness token among {sorted(tokens)}")
    out = {"tokens": sorted(tokens), "topics": {}}
    for topic, msgs in data.items():
        key = msgs[0][0]
        parts = key.split("/")
        dds_type, type_hash = parts[-2], parts[-1]
        if "/".join(parts[:-2]) != f"{args.domain}/{topic.strip('/')}":
            fail(f"{key}: not <domain>/<topic>/<type>/<hash>")
        if dds_type not in TYPES:
            fail(f"{key}: unknown DDS type {dds_type}")
        if dds_type == "sensor_msgs::msg::dds_::Imu_" and type_hash != IMU_HASH:
            fail(f"{key}: Imu type hash {type_hash}, expected {IMU_HASH}")
        if not (type_hash.startswith("RIHS01_") and len(type_hash) == 7 + 64):
            fail(f"{key}: type hash {type_hash} is not RIHS01_ and 64 hex digits")
        mangled = topic.replace("/", "%")
        pubs = [
            t for t in tokens
            if t.split("/")[5:6] == ["MP"] and t.split("/")[9:12] == [mangled, dds_type, type_hash]
        ]
        if len(pubs) != 1:
            fail(f"{topic}: expected one MP liveliness token for it, found {pubs}")
        decoded = []
        last_seq = None
        gids = set()
        for k, att, payload in msgs:
            if k != key:
                fail(f"{topic}: key changed from {key} to {k}")
            if len(att) != 33:
                fail(f"{topic}: attachment of {len(att)} bytes, expected 33")
            seq = int.from_bytes(att[0:8], "little", signed=True)
            ts = int.from_bytes(att[8:16], "little", signed=True)
            if att[16] != 16:
                fail(f"{topic}: gid length byte {att[16]}, expected 16")
            gids.add(att[17:33].hex())
            if last_seq is not None and seq != last_seq + 1:
                fail(f"{topic}: attachment sequence {seq} after {last_seq}")
            last_seq = seq
            if abs(ts - time.time_ns()) > 600e9:
                fail(f"{topic}: source timestamp {ts} ns is not a current wall clock time")
            m = store.deserialize_cdr(payload, TYPES[dds_type])
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            d = {"seq": seq, "stamp_ns": stamp, "frame_id": m.header.frame_id}
            if dds_type == "sensor_msgs::msg::dds_::Imu_":
                d.update(
                    gyr=[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z],
                    acc=[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z],
                    orientation=[m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w],
                    orientation_covariance=list(m.orientation_covariance),
                    gyr_covariance=list(m.angular_velocity_covariance),
                    acc_covariance=list(m.linear_acceleration_covariance),
                )
            elif dds_type == "sensor_msgs::msg::dds_::MagneticField_":
                f = m.magnetic_field
                d.update(mag=[f.x, f.y, f.z], mag_covariance=list(m.magnetic_field_covariance))
            else:
                d.update(temperature=m.temperature, variance=m.variance)
            decoded.append(d)
        if len(gids) != 1:
            fail(f"{topic}: {len(gids)} different gids from one publisher")
        out["topics"][topic] = {
            "key": key,
            "type": TYPES[dds_type],
            "hash": type_hash,
            "gid": gids.pop(),
            "messages": decoded,
        }
    session.close()
    with open(args.out, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
