#!/usr/bin/env python3
"""Opens a rosbag2 bag with the PyPI `rosbags` package (issue 16, acceptance 3) and prints one
JSON object: per topic its type, QoS, message count (metadata and counted), and the decoded
header stamps, log times and rates of turn. Usage: check_rosbag2.py BAG_DIR."""

import json
import sys

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore


def main():
    ts = get_typestore(Stores.ROS2_JAZZY)
    out = {"topics": {}}
    with Reader(sys.argv[1]) as r:
        out["message_count"] = r.message_count
        for c in r.connections:
            out["topics"][c.topic] = {
                "type": c.msgtype,
                "count_metadata": c.msgcount,
                "qos": [
                    {"reliability": q.reliability.value, "durability": q.durability.value, "depth": q.depth}
                    for q in c.ext.offered_qos_profiles
                ],
                "stamps": [],
                "log_times": [],
                "gyr": [],
            }
        for c, t, raw in r.messages():
            m = ts.deserialize_cdr(raw, c.msgtype)
            d = out["topics"][c.topic]
            d["stamps"].append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
            d["log_times"].append(t)
            d["gyr"].append([m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z])
    print(json.dumps(out))


if __name__ == "__main__":
    main()
