"""Prints live roll and pitch (degrees) of an MTi-10 from its filtered topic: a complementary
filter over the filtered rate of turn and acceleration, one line every 0.1 s.

    python examples/roll_pitch.py [--device imu0] [--prefix P --root-path R] [--count N]
"""

import argparse
import math

import mti_shm

GYRO_WEIGHT = 0.98  # per sample; the accelerometer's gravity direction corrects the rest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--device", default="imu0")
    ap.add_argument("--prefix")
    ap.add_argument("--root-path")
    ap.add_argument("--count", type=int, default=0, help="stop after N samples (0: never)")
    args = ap.parse_args()

    client = mti_shm.Client(args.device, prefix=args.prefix, root_path=args.root_path)
    sub = client.subscribe_filtered()
    roll = pitch = 0.0
    last_ns = None
    last_print = None
    n = 0
    for s in sub:
        ax, ay, az = s.acc
        acc_roll = math.atan2(ay, az)
        acc_pitch = math.atan2(-ax, math.hypot(ay, az))
        if last_ns is None or s.new_session or s.stamp_ns <= last_ns:
            roll, pitch = acc_roll, acc_pitch
        else:
            dt = (s.stamp_ns - last_ns) * 1e-9
            roll = GYRO_WEIGHT * (roll + s.gyr[0] * dt) + (1 - GYRO_WEIGHT) * acc_roll
            pitch = GYRO_WEIGHT * (pitch + s.gyr[1] * dt) + (1 - GYRO_WEIGHT) * acc_pitch
        last_ns = s.stamp_ns
        if last_print is None or s.stamp_ns - last_print >= 100_000_000:
            print(f"seq {s.seq:8d}  roll {math.degrees(roll):8.3f} deg  pitch {math.degrees(pitch):8.3f} deg",
                  flush=True)
            last_print = s.stamp_ns
        n += 1
        if args.count and n >= args.count:
            break
    st = sub.stats()
    print(f"final roll {math.degrees(roll):.6f} pitch {math.degrees(pitch):.6f} "
          f"received {st.received} missed {st.missed}")


if __name__ == "__main__":
    main()
