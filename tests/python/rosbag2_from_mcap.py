#!/usr/bin/env python3
"""Writes the `raw` channel of an mti-shm recording as a rosbag2 bag (MCAP storage) of
`sensor_msgs/msg/Imu`, with the PyPI `rosbags` package: what a ROS 2 IMU driver's bag looks like
(issue 16, acceptance 3). Usage: rosbag2_from_mcap.py IN.mcap OUT_BAG_DIR [TOPIC].
Header stamps are the samples' `stamp_ns`; no orientation (covariance[0] = -1).
"""

import json
import sys

from mcap.reader import make_reader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore


def main():
    src, out = sys.argv[1], sys.argv[2]
    topic = sys.argv[3] if len(sys.argv) > 3 else "/imu/data_raw"
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    Imu, Header, Time = T["sensor_msgs/msg/Imu"], T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Quaternion, Vector3 = T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]
    import numpy as np

    n = 0
    with open(src, "rb") as f, Writer(out, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(topic, Imu.__msgtype__, typestore=ts)
        for _schema, channel, message in make_reader(f).iter_messages():
            if not channel.topic.endswith("/raw"):
                continue
            s = json.loads(message.data)
            stamp = int(s["stamp_ns"])
            cov = np.zeros(9, dtype=np.float64)
            none = cov.copy()
            none[0] = -1.0
            msg = Imu(
                header=Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="imu_link"),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=none,
                angular_velocity=Vector3(x=s["gyr"][0], y=s["gyr"][1], z=s["gyr"][2]),
                angular_velocity_covariance=cov,
                linear_acceleration=Vector3(x=s["acc"][0], y=s["acc"][1], z=s["acc"][2]),
                linear_acceleration_covariance=cov,
            )
            w.write(conn, stamp, ts.serialize_cdr(msg, Imu.__msgtype__))
            n += 1
    print(json.dumps({"written": n}))


if __name__ == "__main__":
    main()
