#!/usr/bin/env python3
"""Issue 6, acceptance 4: allantools.oadev on an hour of 100 Hz 6-axis data, the same taus as
`mti allan` (10 per decade, m = round(10^(i/10)) from 1 to (N-1)/2). Prints the median of 5
runs of the six axes, ms. Compare with `cargo bench -p mti-filter --bench allan`.

Needs: python3 -m pip install allantools numpy
"""
import time

import numpy as np
import allantools

FS = 100.0
N = 3600 * 100


def main():
    rng = np.random.default_rng(1)
    axes = []
    for i in range(6):
        white, rrw = (np.radians(0.03), 3e-6) if i < 3 else (80e-6 * 9.80665, 2e-5)
        y = white * np.sqrt(FS) * rng.standard_normal(N)
        y += np.cumsum(rrw / np.sqrt(FS) * rng.standard_normal(N))
        axes.append(y)
    ms, i = [], 0
    while True:
        m = int(np.round(10 ** (i / 10)))
        if m > (N - 1) // 2:
            break
        if not ms or ms[-1] != m:
            ms.append(m)
        i += 1
    taus = np.array(ms) / FS
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for y in axes:
            allantools.oadev(y, rate=FS, data_type="freq", taus=taus)
        times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    print(f"allantools {allantools.__version__}: oadev of 6 axes x {N} samples, {len(taus)} taus: "
          f"median {times[len(times) // 2]:.1f} ms (min {times[0]:.1f} ms)")


if __name__ == "__main__":
    main()
