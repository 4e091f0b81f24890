#!/usr/bin/env python3
"""Reads an mti-shm recording with the PyPI `mcap` and `mcap-ros2-support` readers, as a
ROS 2 or Foxglove user would: validates the CRCs, counts the messages per channel, decodes
the CDR `sensor_msgs/msg/Imu` channel and compares it with the JSON `raw` channel; lists the
metadata records and attachments.

Usage: check_mcap.py FILE.mcap [--expect-raw N]. Prints one JSON line of counts; exits 1 on
any mismatch."""
import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main() -> int:
    path = sys.argv[1]
    expect = None
    if "--expect-raw" in sys.argv:
        expect = int(sys.argv[sys.argv.index("--expect-raw") + 1])
    counts = {}
    raw = {}
    imu = {}
    metadata = {}
    attachments = []
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        factory = DecoderFactory()
        decoders = {}
        last_log_time = 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            topic = channel.topic
            counts[topic] = counts.get(topic, 0) + 1
            if message.log_time < last_log_time:
                print(f"log_time goes backwards on {topic} at sequence {message.sequence}")
                return 1
            last_log_time = message.log_time
            if topic.endswith("/raw"):
                raw[message.sequence] = json.loads(message.data)
            elif topic.endswith("/imu"):
                if channel.id not in decoders:
                    decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                imu[message.sequence] = decoders[channel.id](message.data)
        # records of the same name merge in file order (a recorder adds the device's later)
        for m in reader.iter_metadata():
            metadata.setdefault(m.name, {}).update(dict(m.metadata))
        for a in reader.iter_attachments():
            attachments.append({"name": a.name, "media_type": a.media_type, "size": len(a.data)})
        # the summary's statistics agree with what was read
        stats = summary.statistics if summary else None
        if stats is not None and stats.message_count != sum(counts.values()):
            print(f"statistics say {stats.message_count} messages, read {sum(counts.values())}")
            return 1
    bad = 0
    for seq, r in raw.items():
        m = imu.get(seq)
        if m is None:
            bad += 1
            continue
        av, la = m.angular_velocity, m.linear_acceleration
        if [av.x, av.y, av.z] != r["gyr"] or [la.x, la.y, la.z] != r["acc"]:
            bad += 1
        if m.linear_acceleration_covariance[0] <= 0.0 or m.orientation_covariance[0] != -1.0:
            bad += 1
    print(json.dumps({"counts": counts, "imu_mismatches": bad, "metadata": metadata,
                      "attachments": attachments}))
    if bad or not raw or len(raw) != len(imu):
        return 1
    if expect is not None and len(raw) != expect:
        print(f"expected {expect} raw messages, read {len(raw)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
