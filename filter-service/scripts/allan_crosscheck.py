#!/usr/bin/env python3
"""Cross-check of mti_filter::allan against PyPI allantools (issue 6, acceptance 2).

Generates rate records (numpy, fixed seeds: white noise plus rate random walk plus a large
constant offset, an hour at 100 Hz, and a short odd-length one), runs the Rust example
`allan_dump` on each, and compares with allantools.oadev(data, rate, data_type="freq", taus):
the taus kept and the deviations to 1e-9 relative at every tau, and the confidence intervals
(allantools.ci.edf_greenhall + confidence_interval at the same noise exponent) to 1e-6.
Prints both timings. Exits 1 on any mismatch.

Needs: python3 -m pip install allantools numpy (scipy comes with allantools).
Run from anywhere: python3 filter-service/scripts/allan_crosscheck.py
"""
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import allantools
import allantools.ci as atci

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
TOL_ADEV = 1e-9
TOL_CI = 1e-6


def record(seed, n, fs, white, rrw, offset):
    rng = np.random.default_rng(seed)
    y = white * np.sqrt(fs) * rng.standard_normal(n)
    y += np.cumsum(rrw / np.sqrt(fs) * rng.standard_normal(n))
    return y + offset


def run_rust(y, fs, taus, workdir):
    path = os.path.join(workdir, "in.txt")
    with open(path, "w") as f:
        f.write(repr(float(fs)) + "\n")
        f.write(" ".join(repr(float(t)) for t in taus) + "\n")
        np.savetxt(f, y, fmt="%.17g")
    exe = os.environ.get("ALLAN_DUMP")
    if exe:
        cmd = [exe, path]
    else:
        cmd = ["cargo", "run", "--quiet", "-p", "mti-filter", "--example", "allan_dump", "--", path]
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    rows, extra = [], {}
    for line in out.splitlines():
        parts = line.split()
        if parts[0][0].isalpha():
            extra[parts[0]] = float(parts[1])
        else:
            rows.append([float(p) for p in parts])
    return np.array(rows), extra


def check(name, y, fs, taus, workdir):
    ok = True
    t0 = time.perf_counter()
    at_taus, at_dev, _, at_n = allantools.oadev(y, rate=fs, data_type="freq", taus=np.array(taus))
    t_py = time.perf_counter() - t0
    rows, extra = run_rust(y, fs, taus, workdir)
    r_taus, r_m, r_dev = rows[:, 0], rows[:, 1], rows[:, 2]
    r_lo, r_hi, r_edf, r_alpha = rows[:, 3], rows[:, 4], rows[:, 5], rows[:, 6]
    if len(r_taus) != len(at_taus) or np.max(np.abs(r_taus - at_taus) / at_taus) > 1e-12:
        print(f"{name}: tau lists differ:\n  rust {r_taus}\n  allantools {at_taus}")
        return False
    rel = np.abs(r_dev - at_dev) / at_dev
    worst = int(np.argmax(rel))
    print(f"{name}: {len(at_taus)} taus, max |rel diff| adev {rel[worst]:.3e} "
          f"(tau {at_taus[worst]:g} s); rust {extra['time_s'] * 1e3:.2f} ms (the whole analysis, "
          f"as built here: not a benchmark, see BENCHMARKS.md), allantools oadev {t_py * 1e3:.2f} ms")
    if rel[worst] > TOL_ADEV:
        for t, a, b, r in zip(at_taus, r_dev, at_dev, rel):
            flag = "  <--" if r > TOL_ADEV else ""
            print(f"  tau {t:10g}  rust {a:.17e}  allantools {b:.17e}  rel {r:.2e}{flag}")
        ok = False
    n_phase = len(y) + 1
    worst_ci = 0.0
    for i in range(len(at_taus)):
        alpha = int(r_alpha[i])
        if alpha == 2:
            continue  # allantools leaves some alpha=2 cases unimplemented
        edf = atci.edf_greenhall(alpha, 2, int(r_m[i]), n_phase, overlapping=True)
        lo, hi = atci.confidence_interval(at_dev[i], edf)
        for a, b in ((r_edf[i], edf), (r_lo[i], lo), (r_hi[i], hi)):
            worst_ci = max(worst_ci, abs(a - b) / abs(b))
    print(f"{name}: max |rel diff| of edf and confidence bounds {worst_ci:.3e}")
    if worst_ci > TOL_CI:
        ok = False
    return ok


def main():
    ok = True
    with tempfile.TemporaryDirectory() as workdir:
        fs = 100.0
        y = record(1, 360_000, fs, white=5.236e-4, rrw=3e-6, offset=0.01)
        m = np.unique(np.round(np.logspace(0, np.log10((len(y) - 1) // 2), 60)))
        ok &= check("1 h 100 Hz gyro-like", y, fs, m / fs, workdir)
        y = record(2, 360_000, fs, white=7.845e-4, rrw=2e-5, offset=9.81)
        ok &= check("1 h 100 Hz acc-like + g", y, fs, m / fs, workdir)
        y = record(3, 1001, 50.0, white=1.0, rrw=0.1, offset=0.0)
        taus = [0.02, 0.04, 0.05, 0.1, 0.3, 1.0, 2.5, 5.0, 9.99, 10.0, 10.02, 20.0, 40.0]
        ok &= check("1001 samples 50 Hz, odd taus", y, 50.0, taus, workdir)
    if not ok:
        print("allan cross-check: MISMATCH")
        return 1
    print("allan cross-check: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
