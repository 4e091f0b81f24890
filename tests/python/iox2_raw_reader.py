"""Reads mti/<device>/raw with nothing but the PyPI `iceoryx2` 0.10.0 package and the contract
in docs/consumers.md: the sample layout as a ctypes structure, the type name, the service
name, the event ids, open-don't-create, and the loss accounting from `seq` and `session`.
Prints one JSON object per sample and a summary line, for tests/tests/iceoryx2_python_contract.rs.

    python iox2_raw_reader.py PREFIX ROOT_PATH COUNT [DEVICE]
"""

import ctypes
import json
import sys
import time

import iceoryx2 as iox2


class RawImuSample(ctypes.Structure):
    """docs/consumers.md, "mti.RawImuSample.v1": 176 bytes, alignment 8, no padding."""

    _fields_ = [
        ("seq", ctypes.c_uint64),               # 0
        ("session", ctypes.c_uint64),           # 8
        ("packet_counter", ctypes.c_uint64),    # 16
        ("sample_time_fine", ctypes.c_uint64),  # 24
        ("stamp_ns", ctypes.c_uint64),          # 32
        ("recv_ns", ctypes.c_uint64),           # 40
        ("publish_ns", ctypes.c_uint64),        # 48
        ("present", ctypes.c_uint32),           # 56
        ("status_word", ctypes.c_uint32),       # 60
        ("acc", ctypes.c_double * 3),           # 64
        ("gyr", ctypes.c_double * 3),           # 88
        ("mag", ctypes.c_double * 3),           # 112
        ("quat", ctypes.c_double * 4),          # 136
        ("temperature", ctypes.c_double),       # 168
    ]

    @staticmethod
    def type_name() -> str:
        return "mti.RawImuSample.v1"


EVENT_SAMPLE, EVENT_PUBLISHER_UP, EVENT_PUBLISHER_DOWN, EVENT_PUBLISHER_DEAD = 0, 1, 2, 3


def main() -> None:
    prefix, root, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
    device = sys.argv[4] if len(sys.argv) > 4 else "imu0"
    assert ctypes.sizeof(RawImuSample) == 176 and ctypes.alignment(RawImuSample) == 8
    assert RawImuSample.temperature.offset == 168

    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(prefix)
    config.global_cfg.root_path = iox2.Path.new(root)
    node = (iox2.NodeBuilder.new().config(config)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc))
    name = iox2.ServiceName.new(f"mti/{device}/raw")

    # open, never create: the driver creates the services with the project's settings
    deadline = time.monotonic() + 20
    while True:
        try:
            service = node.service_builder(name).publish_subscribe(RawImuSample).open()
            events = node.service_builder(name).event().open()
            break
        except Exception as e:  # the driver is not up yet
            if time.monotonic() > deadline:
                sys.exit(f"cannot open {name.to_string()}: {e!r}")
            time.sleep(0.05)
    subscriber = service.subscriber_builder().buffer_size(4096).create()
    listener = events.listener_builder().create()

    session, last_seq = None, None
    received = missed = 0
    ids = set()
    while received < count:
        sample = subscriber.receive()
        if sample is None:
            for activation in listener.timed_wait(iox2.Duration.from_secs(5)):
                ids.add(int(activation.id.as_value))
            if not subscriber.has_samples() and time.monotonic() > deadline + 60:
                sys.exit("no samples")
            continue
        s = sample.payload().contents
        if s.session != session:
            gap = 0 if session is None else s.seq  # a new session: its samples before this one
            session = s.session
        else:
            if s.seq <= last_seq:
                continue  # backwards: a duplicate
            gap = s.seq - last_seq - 1
        last_seq = s.seq
        missed += gap
        received += 1
        print(json.dumps({
            "seq": s.seq, "session": s.session, "packet_counter": s.packet_counter,
            "sample_time_fine": s.sample_time_fine, "stamp_ns": s.stamp_ns,
            "recv_ns": s.recv_ns, "publish_ns": s.publish_ns, "present": s.present,
            "status_word": s.status_word, "acc": list(s.acc), "gyr": list(s.gyr),
            "mag": list(s.mag), "quat": list(s.quat), "temperature": s.temperature,
            "missed_before": gap,
        }))
        sample.delete()
    print(json.dumps({"summary": {"received": received, "missed": missed,
                                  "event_ids": sorted(ids)}}))


if __name__ == "__main__":
    main()
