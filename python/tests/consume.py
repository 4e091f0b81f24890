"""A Python consumer for the integration test (tests/tests/python_consumer.rs): receives COUNT
filtered samples with recv(), then what queued meanwhile with drain() as a numpy array, and
reads the same stream through a second subscription with a queue of 8 that it leaves unread
for a while, so that it loses samples; writes what it saw and the accounting as JSON.

    python consume.py PREFIX ROOT_PATH COUNT OUT.json
"""

import json
import sys
import time

import numpy as np

import mti_shm


def main() -> None:
    prefix, root, count, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    client = mti_shm.Client("imu0", prefix=prefix, root_path=root, buffer_size=4096)
    small = mti_shm.Client("imu0", prefix=prefix, root_path=root, buffer_size=8)
    sub = client.subscribe_filtered()
    lossy = small.subscribe_filtered()
    assert sub.service_name == "mti/imu0/filtered"

    samples = []
    for _ in range(count):
        s = sub.recv(timeout=10.0)
        if s is None:
            sys.exit(f"no sample within 10 s after {len(samples)}")
        samples.append({
            "seq": s.seq, "session": s.session, "stamp_ns": s.stamp_ns,
            "publish_ns": s.publish_ns, "algorithm": s.algorithm, "flags": s.flags,
            "acc": list(s.acc), "gyr": list(s.gyr), "mag": list(s.mag),
            "temperature": s.temperature, "alpha": list(s.alpha), "r_hat": list(s.r_hat),
            "noise_std": list(s.noise_std), "smoothing_tau_s": list(s.smoothing_tau_s),
            "missed_before": s.missed_before, "new_session": s.new_session,
        })

    # the lossy subscription: its queue of 8 overflowed long ago; read what it has, then let
    # it overflow once more
    lossy_seqs, lossy_missed_before = [], []

    def read_lossy() -> None:
        while (r := lossy.try_recv()) is not None:
            lossy_seqs.append(r.seq)
            lossy_missed_before.append(r.missed_before)

    read_lossy()
    time.sleep(0.2)
    read_lossy()

    # drain(): whatever queued on the first subscription meanwhile, as one numpy array
    arr = sub.drain()
    assert isinstance(arr, np.ndarray) and arr.dtype == mti_shm.FilteredSubscription.dtype()
    assert arr.dtype.itemsize == 336 and arr["gyr"].shape == (len(arr), 3)

    st, ls = sub.stats(), lossy.stats()
    json.dump({
        "samples": samples,
        "drained": {"seq": arr["seq"].tolist(), "gyr": arr["gyr"].tolist(),
                    "acc": arr["acc"].tolist(), "alpha": arr["alpha"].tolist()},
        "stats": {k: getattr(st, k) for k in ("received", "missed", "sessions", "backwards", "invalid")},
        "lossy": {"seqs": lossy_seqs, "missed_before": lossy_missed_before,
                  "stats": {k: getattr(ls, k) for k in ("received", "missed", "sessions")}},
    }, open(out, "w"))


if __name__ == "__main__":
    main()
