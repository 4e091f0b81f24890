#!/usr/bin/env python3
"""First steps of kf, shakf, arkf and msharkf, computed straight from docs/msharkf.md.

An independent reference for the Rust filters (filter-service/tests/filters_first_steps.rs
compares against the printed numbers, kept in first_steps.out). Plain Python 3, no third-party
packages: explicit 2x2 matrices, the inflated covariance P~ formed as written, the gain
K = P~ H' (H P~ H' + R)^-1, the Joseph form with symmetrisation, and gaps as repeated
one-step predictions.

Conventions the page leaves open, fixed as mti-filter does (docs: mti-filter's filters module):
- each predicted step lasts dt_s / (missed + 1); a non-positive dt_s means 1/f_s; per step
  phi = clamp(1 - beta*dT, 0, 1) and Q = diag(q_a, q_b) * dT * f_s (q's are per nominal sample);
- k (for d_k) counts updates of R^; R0 is update 0, so the first data update uses k = 1;
- the triad statistic sums over the axes with a finite sample; alpha is reported as 1 for an
  axis without an update; shakf uses v^2 unbounded but is clamped as msharkf is;
- x0 = "first": x = [z, 0], no update with that sample; x0 = number: x = [x0, 0], then one
  plain update (alpha = 1, R0) with the first sample; an axis whose first sample is not finite
  passes its raw value through and starts at its first finite sample;
- adapt_q (msharkf only; shakf has no Q^, as the page's family table says): covariance
  matching of Q^_aa (mti-filter's replacement for the residual form, see EVALUATION.md):
  m <- (1 - dq) m + dq v^2 and cm <- (1 - dq) cm + dq c over samples with t <= c1 (both start
  at R0); Q^_aa <- Q^_aa + q_gain (m - cm) while m > q_trigger cm, else
  Q^_aa <- q_a + (Q^_aa - q_a)(1 - dq); clamped to [q_a, q_max_factor q_a], with
  dq from b_q and its own count; means: r^ <- (1 - d) r^ + d (z - H x-) alongside R^ (same
  gate), q^ <- (1 - dq) q^ + dq (x^_k - A x^_{k-1}) with A x^_{k-1} = x- - q^.
- not modelled here (no input reaches them): values beyond `max_abs` count as non-finite, and
  the divergence reset.

Usage: python3 first_steps.py > first_steps.out
"""

import math

GAP, NONFINITE, ADAPTIVE, OUTLIER, RCLAMP = 2, 4, 8, 16, 128
RATE = 100.0
NAN, INF = float("nan"), float("inf")

BASE = {
    "gyr": dict(r0=0.01, q_a=1e-4, q_b=1e-5, beta=0.5, p0=0.01, x0="first", b=0.9, c0=1.2,
                c1=4.5, alpha_min=1e-6, r_min_factor=0.1, r_max_factor=10.0, statistic="triad",
                adapt_q=False, b_q=0.999, q_max_factor=1e4, q_trigger=1.5, q_gain=0.1,
                estimate_means=False),
    "acc": dict(r0=0.04, q_a=4e-4, q_b=2e-5, beta=0.2, p0=0.05, x0="first", b=0.8, c0=1.2,
                c1=4.5, alpha_min=1e-6, r_min_factor=0.5, r_max_factor=3.0, statistic="triad",
                adapt_q=False, b_q=0.999, q_max_factor=1e4, q_trigger=1.5, q_gain=0.1,
                estimate_means=False),
}

# (dt_s, missed, gyr, acc); the first row is the init sample.
INPUTS = [
    (0.0, 0, [0.10, -0.05, 0.02], [0.1, -0.2, NAN]),
    (0.01, 0, [0.12, -0.02, 0.05], [0.15, -0.1, 9.8]),
    (0.0105, 0, [0.05, -0.09, -0.01], [0.05, -0.25, 9.75]),
    (0.0095, 0, [0.35, 0.22, 0.30], [0.3, 0.1, 9.9]),
    (0.03, 2, [0.40, 0.25, 0.33], [0.2, -0.3, 9.85]),
    (0.01, 0, [NAN, 0.20, 0.31], [INF, -0.2, 9.8]),
    (0.01, 0, [5.0, 4.0, -3.0], [0.1, -0.2, 9.81]),
    (0.0, 0, [0.38, 0.21, 0.29], [0.12, -0.22, 9.79]),
    (0.01, 0, [0.36, 0.26, 0.27], [0.5, 0.3, 10.4]),
    (0.01, 0, [0.37, 0.24, 0.32], [0.11, -0.21, 9.8]),
    (0.01, 0, [0.30, 0.20, 0.28], [0.13, -0.19, 9.82]),
    (0.01, 0, [0.33, 0.23, 0.30], [0.1, -0.2, 9.8]),
    (-1.0, 0, [0.31, 0.22, 0.29], [0.12, -0.18, 9.81]),
]

# algorithm -> (robust alpha, R^ mode: None | "every" | "gated")
MODES = {"kf": (False, None), "shakf": (False, "every"), "arkf": (True, None),
         "msharkf": (True, "gated")}

CASES = [
    ("kf", "kf", {}),
    ("shakf", "shakf", {}),
    ("arkf", "arkf", {}),
    ("msharkf", "msharkf", {}),
    ("msharkf_axis", "msharkf", dict(statistic="axis")),
    ("msharkf_opts", "msharkf", dict(adapt_q=True, estimate_means=True, b_q=0.7,
                                      q_max_factor=50.0, q_gain=0.5)),
    ("kf_x0", "kf", dict(x0=0.0)),
    ("shakf_opts", "shakf", dict(adapt_q=True, estimate_means=True, b_q=0.7)),
]


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(2)) for j in range(2)] for i in range(2)]


def transpose(a):
    return [[a[j][i] for j in range(2)] for i in range(2)]


def madd(a, b):
    return [[a[i][j] + b[i][j] for j in range(2)] for i in range(2)]


def finite(v):
    return not (math.isnan(v) or math.isinf(v))


class Axis:
    def __init__(self, p, x0):
        self.x = [x0, 0.0]
        self.P = [[p["p0"], 0.0], [0.0, p["p0"]]]
        self.R = p["r0"]
        self.k = 0          # updates of R^ so far (R0 is number 0)
        self.kq = 0
        self.Q = [p["q_a"], p["q_b"]]
        self.qm = [0.0, 0.0]
        self.rm = 0.0
        self.alpha = 1.0
        self.v2m = p["r0"]  # running means of v^2 and c for adapt_q
        self.cm = p["r0"]

    def y(self):
        return self.x[0] + self.x[1]

    def predict_once(self, p, dT):
        phi = min(max(1.0 - p["beta"] * dT, 0.0), 1.0)
        A = [[1.0, 0.0], [0.0, phi]]
        x = [self.x[0] + self.qm[0], phi * self.x[1] + self.qm[1]]
        Q = [[self.Q[0] * dT * RATE, 0.0], [0.0, self.Q[1] * dT * RATE]]
        self.x = x
        self.P = madd(matmul(matmul(A, self.P), transpose(A)), Q)

    def hph(self):
        P = self.P
        return P[0][0] + P[0][1] + P[1][0] + P[1][1]

    def update(self, alpha, R, v):
        P = self.P
        u = [P[0][0] + P[0][1], P[1][0] + P[1][1]]
        s = self.hph()
        c = 1.0 / alpha - 1.0
        Pt = [[P[i][j] + c * u[i] * u[j] / s for j in range(2)] for i in range(2)]
        g = [Pt[0][0] + Pt[0][1], Pt[1][0] + Pt[1][1]]
        den = g[0] + g[1] + R
        K = [g[0] / den, g[1] / den]
        self.x = [self.x[0] + K[0] * v, self.x[1] + K[1] * v]
        M = [[1.0 - K[0], -K[0]], [-K[1], 1.0 - K[1]]]
        J = matmul(matmul(M, Pt), transpose(M))
        J = madd(J, [[K[i] * R * K[j] for j in range(2)] for i in range(2)])
        off = 0.5 * (J[0][1] + J[1][0])
        self.P = [[J[0][0], off], [off, J[1][1]]]
        self.alpha = alpha
        return K


def alpha_of(t, p):
    if t <= p["c0"]:
        return 1.0
    if t <= p["c1"]:
        return max(p["c0"] / t * ((p["c1"] - t) / (p["c1"] - p["c0"])) ** 2, p["alpha_min"])
    return p["alpha_min"]


def start(p, z):
    if p["x0"] == "first":
        return Axis(p, z)
    ax = Axis(p, p["x0"])
    ax.update(1.0, p["r0"], z - ax.y())
    return ax


def triad_step(axes, p, z, dt, missed, robust, rmode, flags):
    n = missed + 1
    dT = dt / n if dt > 0 else 1.0 / RATE
    meas = []
    xprev = {}
    for i in range(3):
        ax = axes[i]
        if ax is not None:
            ax.alpha = 1.0
            xprev[i] = list(ax.x)
            for _ in range(n):
                ax.predict_once(p, dT)
        if not finite(z[i]):
            flags |= NONFINITE
        elif ax is None:
            axes[i] = start(p, z[i])
        else:
            meas.append(i)
    v, s, c = {}, {}, {}
    for i in meas:
        ax = axes[i]
        v[i] = z[i] - ax.y() - ax.rm
        s[i] = ax.hph()
        c[i] = s[i] + ax.R
    t = {}
    if p["statistic"] == "triad":
        vv = sum(v[i] ** 2 for i in meas)
        cc = sum(c[i] for i in meas)
        for i in meas:
            t[i] = math.sqrt(vv / cc)
    else:
        for i in meas:
            t[i] = abs(v[i]) / math.sqrt(c[i])
    for i in meas:
        ax = axes[i]
        a = 1.0
        if robust:
            a = alpha_of(t[i], p)
            if a < 1.0:
                flags |= ADAPTIVE
            if t[i] > p["c1"]:
                flags |= OUTLIER
        feed = None
        if rmode == "every":
            feed = v[i] ** 2
        elif rmode == "gated" and t[i] <= p["c1"]:
            feed = min(v[i] ** 2, p["c1"] ** 2 * c[i])
        if feed is not None:
            ax.k += 1
            b = p["b"]
            d = (1 - b) / (1 - b ** (ax.k + 1))
            raw = (1 - d) * ax.R + d * (feed - s[i])
            lo, hi = p["r_min_factor"] * p["r0"], p["r_max_factor"] * p["r0"]
            if raw < lo or raw > hi:
                flags |= RCLAMP
            ax.R = min(max(raw, lo), hi)
            if p["estimate_means"]:
                ax.rm = (1 - d) * ax.rm + d * (z[i] - ax.y())
        xminus = list(ax.x)
        K = ax.update(a, ax.R, v[i])
        if rmode is not None and (p["adapt_q"] or p["estimate_means"]):
            ax.kq += 1
            bq = p["b_q"]
            dq = (1 - bq) / (1 - bq ** (ax.kq + 1))
            if p["adapt_q"] and rmode == "gated" and t[i] <= p["c1"]:
                ax.v2m = (1 - dq) * ax.v2m + dq * v[i] ** 2
                ax.cm = (1 - dq) * ax.cm + dq * c[i]
                if ax.v2m > p["q_trigger"] * ax.cm:
                    qa = ax.Q[0] + p["q_gain"] * (ax.v2m - ax.cm)
                else:
                    qa = p["q_a"] + (ax.Q[0] - p["q_a"]) * (1 - dq)
                ax.Q[0] = min(max(qa, p["q_a"]), p["q_max_factor"] * p["q_a"])
            if p["estimate_means"]:
                if n == 1:
                    phi = min(max(1.0 - p["beta"] * dT, 0.0), 1.0)
                    ax_prev = [xprev[i][0], phi * xprev[i][1]]
                else:
                    ax_prev = [xminus[0] - ax.qm[0], xminus[1] - ax.qm[1]]
                ax.qm = [(1 - dq) * ax.qm[j] + dq * (ax.x[j] - ax_prev[j]) for j in range(2)]
    return flags


def row(axes_all, z_all, p_all, flags):
    y, al, rh = [], [], []
    for k in range(6):
        ax, z, p = axes_all[k], z_all[k], p_all[k // 3]
        y.append(ax.y() if ax is not None else z)
        al.append(ax.alpha if ax is not None else 1.0)
        rh.append(ax.R if ax is not None else p["r0"])
    return y, al, rh, flags


def run(alg, over):
    robust, rmode = MODES[alg]
    ps = [dict(BASE["gyr"], **over), dict(BASE["acc"], **over)]
    rows = []
    dt, missed, g, a = INPUTS[0]
    axes = [[None] * 3, [None] * 3]
    flags = 0
    for tr, z in enumerate([g, a]):
        for i in range(3):
            if finite(z[i]):
                axes[tr][i] = start(ps[tr], z[i])
            else:
                flags |= NONFINITE
    rows.append(row(axes[0] + axes[1], g + a, ps, flags))
    for dt, missed, g, a in INPUTS[1:]:
        flags = GAP if missed > 0 else 0
        for tr, z in enumerate([g, a]):
            flags = triad_step(axes[tr], ps[tr], z, dt, missed, robust, rmode, flags)
        rows.append(row(axes[0] + axes[1], g + a, ps, flags))
    return rows


def main():
    print("# first steps per docs/msharkf.md; written by scripts/first_steps.py")
    print("# rate_hz", repr(RATE))
    for name, alg, over in CASES:
        print("case", name, alg, " ".join(f"{k}={v}" for k, v in over.items()))
        for k, (y, al, rh, flags) in enumerate(run(alg, over)):
            f = lambda xs: " ".join(repr(x) for x in xs)
            print(f"step {k} y {f(y)} alpha {f(al)} rhat {f(rh)} flags {flags}")


if __name__ == "__main__":
    main()
