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

The second part (`learn` cases) runs msharkf with its default learning (issue 14) over a few
hundred generated samples and prints the inputs and, at chosen steps, the outputs, alpha, R^,
Q^_aa and the bank's winner per axis; its conventions are listed where it starts.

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


# ---------------------------------------------------------------------------------------------
# msharkf's learning (docs/msharkf.md, "Learning the noise and the process noise (issue 14)"):
# noise_estimator = "difference", q_estimator = "risk", adapt_q = true, statistic =
# "normalised" (statistic_memory = 1: the per-sample t). Points the page leaves open, fixed as
# mti-filter does (each one is in the report of issue 14's line 5):
# - order within a sample: predict with the Q^ set after the previous sample; c = H P- H' +
#   R^_{k-1} and t (step 2-3, as the page's steps say); then the learner takes z and sets R^_k,
#   used in the update (step 6) and by the bank; the bank sets Q^_aa for the next prediction;
# - the learner sees every measured sample (no c1 gate); the bank only samples with t <= c1
#   (one spike would make every smoother but the raw one look bad for a whole window);
# - the differences need seven consecutive measured samples (the lag-2 form's span) before
#   either band forms a residual; the first sample of a run counts; a gap (missed > 0) or a
#   non-finite sample restarts that history and the current spectral block (the bank keeps
#   its state); while the history is short R^ keeps its value;
# - while young (the first 256 residuals) R^ from the differences is the MEAN of the two bands'
#   levels (the page says the smaller of the two: mti-filter departs here): for the first 15
#   residuals each band's plain mean, from the 16th each band's median of its squares so far
#   (the element at index n//2 of the n sorted, /0.454936), recomputed when n is a power of two
#   or 256 and held between; each band's level and tracker is clamped to [r_min, r_max];
# - while the floor has 1..4 blocks, R^ is the floor unless it exceeds twice the differences'
#   estimate, then that estimate;
# - the median tracker tracks the level sigma^2 itself: it steps by a factor 1 +- eta, up when
#   d^2/0.454936 exceeds it, eta = max(1 - b, 1e-3, min(4/(n + 1), 0.1)) with n the
#   samples the bank scored before this one, continuing from the band's young mean;
# - the spectral block holds the samples after the start sample; its mean is removed; a
#   periodic Hann window (0.5 - 0.5 cos(2 pi n/64)); bins k = 4..31 (f_s/16 up to, not
#   including, Nyquist: 28 bins), |X_k|^2 / sum w^2; each bin's mean starts at R0 with weight
#   max(1/32, 1/blocks), unclipped for the first 4 blocks, then the block's value clipped at 3x
#   the mean; means clamped to [r_min, r_max]; the lower quartile is the 8th smallest of the 28
#   (index 28/4 = 7); M = min(blocks, (2 - 1/32)*32 = 63); the bias 1 - 0.674/sqrt(M) at
#   least 0.25; the floor clamped to [r_min, r_max];
# - the learner's clamp does not raise the R_CLAMPED flag;
# - the bank: n_bank = samples scored so far, this one included (the start sample is not
#   scored: it is every smoother's first value); the growing-mean gain is 1/(n_bank + 1), so
#   the first sample counts as one; g_j = max(K_j, 1/(n_bank + 1)); the residual e_j = z - y_j
#   after the smoother's update; the short window is a mean of e_j^2 with weight
#   max(1/(risk_window_s f_s), min(2/n_bank, 1)), starting from each smoother's white-noise
#   value at R0; short_j = that mean + 2 R^ g_j with today's R^; the long window is a mean of
#   e_j^2 from 0 with weight w = 1/(risk_long_window_s f_s), and long_j = that mean +
#   pi R^ W_j + 2 (1 - pi) R^ g_j, with the prior's weight pi = (1 - w)^n_bank and W_j =
#   2/(2 - K_j) a smoother's white-noise score in units of R; admitted: short_j <= min short +
#   (risk_margin + 2/sqrt(n_bank)) R^;
#   the best long score among the admitted, a tie to the longer smoother; the longest is held
#   while 1/n_bank > 1/64, 1/n computed by the recursion 1/n <- (1/n)/(1 + 1/n) as the code
#   does (its rounding makes 1/64 a little more than 1/64: the hold lasts 64 scored samples,
#   65 with the start sample); Q^_aa = max(R^ min(g^2/(1 - g), 1e3), q_a),
#   1e3 for g = 1 (the raw member).

BANK_TAU_S = [0.0] + [0.005 * 4 ** j for j in range(9)]
CHI2_1_MEDIAN = 0.454936
RAW_Q_OVER_R = 1e3
BLOCK = 64
BINS = range(BLOCK // 16, BLOCK // 2)
YOUNG = 256
PRIOR_COUNT = 8
YOUNG_BLOCKS = 4
YOUNG_MEDIAN_FIRST = 16
FLOOR_TRUST = 2.0
BLOCK_WEIGHT = 1.0 / 32.0

LEARN_BASE = {
    "gyr": dict(r0=0.01, q_a=1e-6, q_b=1e-7, beta=0.5, p0=0.01, b=0.999, c0=1.5, c1=4.5,
                alpha_min=1e-6, r_min_factor=0.01, r_max_factor=4.0, risk_window_s=5.0,
                risk_long_window_s=60.0, risk_margin=0.01),
    "acc": dict(r0=0.04, q_a=4e-6, q_b=2e-7, beta=0.2, p0=0.04, b=0.999, c0=1.5, c1=4.5,
                alpha_min=1e-6, r_min_factor=0.01, r_max_factor=4.0, risk_window_s=5.0,
                risk_long_window_s=60.0, risk_margin=0.01),
}


def clamp(x, lo, hi):
    return min(max(x, lo), hi)


class Learner:
    """One axis: R^ from the third differences and the spectral floor, the bank behind Q^_aa."""

    def __init__(self, p, z):
        self.p = p
        self.lo, self.hi = p["r_min_factor"] * p["r0"], p["r_max_factor"] * p["r0"]
        self.hist = [z]                 # newest last; the start sample counts
        self.block = []
        self.power = [p["r0"], p["r0"]]  # lag 1, lag 2
        self.n_diff = 0
        self.young_e = [[], []]          # the young residuals' squares per band
        self.psd = [p["r0"]] * len(BINS)
        self.blocks = 0
        self.floor = p["r0"]
        self.w = [0.5 - 0.5 * math.cos(2 * math.pi * n / BLOCK) for n in range(BLOCK)]
        self.w2 = sum(w * w for w in self.w)
        # the bank
        self.K = [1.0 / (1.0 + tau * RATE) for tau in BANK_TAU_S]
        self.white = [2.0 / (2.0 - K) for K in self.K]
        self.y = [z] * len(self.K)
        self.sq = [p["r0"] * (self.white[j] - 2.0 * K) for j, K in enumerate(self.K)]
        self.sq_long = [0.0] * len(self.K)
        self.inv_n = 1.0                 # 1/n_bank by the code's recursion (1 at the start)
        self.n_bank = 0
        self.best = len(self.K) - 1

    def restart(self):
        self.hist = []
        self.block = []

    def periodogram(self):
        mean = sum(self.block) / BLOCK
        x = [(self.block[n] - mean) * self.w[n] for n in range(BLOCK)]
        out = []
        for k in BINS:
            re = sum(x[n] * math.cos(2 * math.pi * k * n / BLOCK) for n in range(BLOCK))
            im = sum(x[n] * math.sin(2 * math.pi * k * n / BLOCK) for n in range(BLOCK))
            out.append((re * re + im * im) / self.w2)
        return out

    def noise(self, z):
        """R^ after z, or None while the history is too short."""
        self.block.append(z)
        if len(self.block) == BLOCK:
            pg = self.periodogram()
            self.block = []
            self.blocks += 1
            g = max(BLOCK_WEIGHT, 1.0 / self.blocks)
            young = self.blocks <= YOUNG_BLOCKS
            self.psd = [clamp(m + g * ((pk if young else min(pk, 3.0 * m)) - m), self.lo, self.hi)
                        for m, pk in zip(self.psd, pg)]
            q = sorted(self.psd)[len(BINS) // 4]
            M = min(self.blocks, (2.0 - BLOCK_WEIGHT) / BLOCK_WEIGHT)
            self.floor = clamp(q / max(1.0 - 0.674 / math.sqrt(M), 0.25), self.lo, self.hi)
        self.hist = (self.hist + [z])[-7:]
        if len(self.hist) < 7:
            return None
        h = self.hist
        e = [(h[6] - 3 * h[6 - L] + 3 * h[6 - 2 * L] - h[6 - 3 * L]) ** 2 / 20.0 for L in (1, 2)]
        self.n_diff += 1
        if self.n_diff <= YOUNG:
            n = self.n_diff
            for band, ei in zip(self.young_e, e):
                band.append(ei)
            if n < YOUNG_MEDIAN_FIRST:
                w = 1.0 / (n + PRIOR_COUNT)
                self.power = [clamp(m + w * (ei - m), self.lo, self.hi) for m, ei in zip(self.power, e)]
            elif n & (n - 1) == 0 or n == YOUNG:
                self.power = [clamp(sorted(band)[n // 2] / CHI2_1_MEDIAN, self.lo, self.hi)
                              for band in self.young_e]
            diff = 0.5 * (self.power[0] + self.power[1])
        else:
            eta = max(1.0 - self.p["b"], 1e-3, min(4.0 * self.inv_n, 0.1))
            self.power = [clamp(m * ((1.0 + eta) if ei / CHI2_1_MEDIAN > m else (1.0 - eta)),
                                self.lo, self.hi) for m, ei in zip(self.power, e)]
            diff = min(self.power)
        if self.blocks == 0:
            return min(diff, self.p["r0"])
        if self.blocks <= YOUNG_BLOCKS:
            return diff if self.floor > FLOOR_TRUST * diff else self.floor
        return min(diff, self.floor)

    def bank(self, z, R):
        """Scores the smoothers with z; returns the gain the winner applied."""
        p = self.p
        young = self.inv_n
        self.inv_n = young / (1.0 + young)
        self.n_bank += 1
        grow = self.inv_n
        ws = max(1.0 / max(p["risk_window_s"] * RATE, 1.0), min(2.0 * young, 1.0))
        wl = 1.0 / max(max(p["risk_long_window_s"], p["risk_window_s"]) * RATE, 1.0)
        prior = (1.0 - wl) ** self.n_bank
        gains, short, long = [], [], []
        for j, K in enumerate(self.K):
            g = max(K, grow)
            gains.append(g)
            self.y[j] += g * (z - self.y[j])
            e2 = (z - self.y[j]) ** 2
            self.sq[j] += ws * (e2 - self.sq[j])
            self.sq_long[j] += wl * (e2 - self.sq_long[j])
            short.append(self.sq[j] + 2.0 * R * g)
            long.append(self.sq_long[j] + prior * R * self.white[j] + 2.0 * (1.0 - prior) * R * g)
        admit = min(short) + (p["risk_margin"] + 2.0 * math.sqrt(young)) * R
        best, best_long = 0, INF
        for j in range(len(self.K)):
            if short[j] <= admit and long[j] <= best_long:
                best, best_long = j, long[j]
        if young > 1.0 / BLOCK:
            best = len(self.K) - 1
        self.best = best
        return gains[best]


def heel_strike(t):
    """A 25 Hz ring of 10 m/s^2 decaying in 30 ms, 1.9 times a second."""
    since = t % (1.0 / 1.9)
    return 10.0 * math.exp(-since / 0.03) * math.sin(2 * math.pi * 25.0 * since + 0.3)


def learn_signal(n):
    """Deterministic test input: (dt_s, missed, gyr[3], acc[3]) per sample."""
    seed = [12345]

    def gauss():
        # a fixed linear congruential generator and Box-Muller, so the inputs are printed
        # (the Rust test reads them) and never depend on a library's generator
        def u():
            seed[0] = (seed[0] * 6364136223846793005 + 1442695040888963407) % 2 ** 64
            return ((seed[0] >> 11) + 0.5) / 2 ** 53
        return math.sqrt(-2.0 * math.log(u())) * math.cos(2 * math.pi * u())

    rows = []
    for k in range(n):
        t = k / RATE
        g = [0.15 * gauss() + 0.02,                      # R = 2.25 R0, at rest
             0.05 * gauss() + (0.8 if k >= 300 else 0.0),  # a rate step at 3 s, R = 0.25 R0
             0.1 * gauss() + 0.3 * math.sin(2 * math.pi * 0.5 * t)]  # a slow turn
        a = [0.2 * gauss() + 0.5 * math.sin(2 * math.pi * 30.0 * t),  # a 30 Hz vibration line
             0.2 * gauss() - 0.1,
             0.2 * gauss() + 9.81 + heel_strike(t)]  # a walker's heel strikes
        dt, missed = 0.01, 0
        if k == 410:
            dt, missed = 0.03, 2                         # two samples lost
        if k == 200:
            a[1] = NAN
        if k == 450:
            g[0] = INF
        rows.append((0.0 if k == 0 else dt, missed, g, a))
    return rows


LEARN_N = 480
# steps printed for the comparison: the start, around the hand-overs and events, and every 10th
LEARN_AT = sorted(set(list(range(0, 12)) + list(range(58, 70)) + list(range(126, 132))
                      + list(range(190, 206)) + list(range(252, 268)) + list(range(296, 306))
                      + list(range(318, 324)) + list(range(406, 416)) + list(range(446, 454))
                      + list(range(0, 480, 10)) + [479]))
LEARN_CASES = [("msharkf_learn", "msharkf", {})]


class LearnAxis:
    def __init__(self, p, z):
        self.f = Axis(p, z)
        self.learn = Learner(p, z)
        self.R = p["r0"]


def learn_triad(axes, p, z, dt, missed, flags):
    n = missed + 1
    dT = dt / n if dt > 0 else 1.0 / RATE
    meas = []
    for i in range(3):
        ax = axes[i]
        if ax is not None:
            ax.f.alpha = 1.0
            for _ in range(n):
                ax.f.predict_once(p, dT)
        if not finite(z[i]):
            flags |= NONFINITE
            if ax is not None:
                ax.learn.restart()
        elif ax is None:
            axes[i] = LearnAxis(p, z[i])
        else:
            if missed > 0:
                ax.learn.restart()
            meas.append(i)
    v, c = {}, {}
    for i in meas:
        ax = axes[i]
        v[i] = z[i] - ax.f.y()
        c[i] = ax.f.hph() + ax.R
    t = math.sqrt(sum(v[i] ** 2 / c[i] for i in meas) / len(meas)) if meas else 0.0
    for i in meas:
        ax = axes[i]
        a = alpha_of(t, p)
        if a < 1.0:
            flags |= ADAPTIVE
        if t > p["c1"]:
            flags |= OUTLIER
        r = ax.learn.noise(z[i])
        if r is not None:
            ax.R = r
        if t <= p["c1"]:
            g = ax.learn.bank(z[i], ax.R)
            qr = RAW_Q_OVER_R if g >= 1.0 else min(g * g / (1.0 - g), RAW_Q_OVER_R)
            ax.f.Q[0] = max(ax.R * qr, p["q_a"])
        ax.f.update(a, ax.R, v[i])
    return flags


def learn_run(over):
    ps = [dict(LEARN_BASE["gyr"], **over), dict(LEARN_BASE["acc"], **over)]
    inputs = learn_signal(LEARN_N)
    axes = [[None] * 3, [None] * 3]
    rows = []
    for k, (dt, missed, g, a) in enumerate(inputs):
        flags = GAP if missed > 0 else 0
        for tr, z in enumerate([g, a]):
            if k == 0:
                for i in range(3):
                    if finite(z[i]):
                        axes[tr][i] = LearnAxis(ps[tr], z[i])
                    else:
                        flags |= NONFINITE
            else:
                flags = learn_triad(axes[tr], ps[tr], z, dt, missed, flags)
        al = axes[0] + axes[1]
        y = [ax.f.y() if ax is not None else zz for ax, zz in zip(al, g + a)]
        rows.append(dict(
            y=y, alpha=[ax.f.alpha for ax in al], rhat=[ax.R for ax in al],
            qaa=[ax.f.Q[0] for ax in al], best=[ax.learn.best for ax in al], flags=flags))
    return inputs, rows


def learn_main():
    f = lambda xs: " ".join(repr(x) for x in xs)
    for name, alg, over in LEARN_CASES:
        inputs, rows = learn_run(over)
        print("learn", name, alg, len(inputs), " ".join(f"{k}={v}" for k, v in over.items()))
        for tr, p in (("gyr", LEARN_BASE["gyr"]), ("acc", LEARN_BASE["acc"])):
            print("params", tr, " ".join(f"{k}={v!r}" for k, v in p.items()))
        for k, (dt, missed, g, a) in enumerate(inputs):
            print(f"in {k} {dt!r} {missed} {f(g)} {f(a)}")
        for k, r in enumerate(rows):
            if k not in LEARN_AT:
                continue
            print(f"at {k} y {f(r['y'])} alpha {f(r['alpha'])} rhat {f(r['rhat'])} "
                  f"qaa {f(r['qaa'])} best {f(r['best'])} flags {r['flags']}")


def main():
    print("# first steps per docs/msharkf.md; written by scripts/first_steps.py")
    print("# rate_hz", repr(RATE))
    for name, alg, over in CASES:
        print("case", name, alg, " ".join(f"{k}={v}" for k, v in over.items()))
        for k, (y, al, rh, flags) in enumerate(run(alg, over)):
            f = lambda xs: " ".join(repr(x) for x in xs)
            print(f"step {k} y {f(y)} alpha {f(al)} rhat {f(rh)} flags {flags}")
    learn_main()


if __name__ == "__main__":
    main()
