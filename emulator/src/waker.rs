//! Waiting for the emulator's next due instant on time ([`Waker`]): the wait sleeps until a
//! margin before the instant and spins the rest, so the emulator's own wake-up latency does
//! not reach the host as transport delay. The margin tracks the 90th percentile of how late
//! the sleeps have been woken, within [`MIN_MARGIN_NS`]..=[`MAX_MARGIN_NS`]; lateness beyond
//! it (a preempted emulator) is left, and counted ([`Lateness`]). Why, and what it costs:
//! `docs/emulator.md` and RELIABILITY.md.

use mti_schemas::time::monotonic_ns;

/// The least margin, ns.
pub const MIN_MARGIN_NS: u64 = 10_000;
/// The most margin, ns: bounds the CPU one wake-up can spin away.
pub const MAX_MARGIN_NS: u64 = 60_000;
/// Spare margin above the sleep overshoot, ns.
const SPARE_NS: u64 = 5_000;
/// The margin's step per wake-up, ns: down one step when the overshoot (plus
/// [`SPARE_NS`]) was within it, up nine when it was not, so it settles where one in ten is not
/// (the 90th percentile).
const STEP_NS: u64 = 1_000;
/// Histogram buckets of lateness: 1 µs each below [`FINE_US`], then 100 µs each up to 200 ms;
/// the last one holds everything later.
const BUCKETS: usize = FINE_US + 1981;
/// Below this lateness the buckets are 1 µs wide, µs.
const FINE_US: usize = 2000;

/// The bucket of a lateness in µs.
fn bucket_of(us: u64) -> usize {
    let us = us as usize;
    if us < FINE_US {
        us
    } else {
        (FINE_US + (us - FINE_US) / 100).min(BUCKETS - 1)
    }
}

/// The lateness a bucket stands for (its lower end), ns.
fn bucket_ns(b: usize) -> u64 {
    if b < FINE_US {
        b as u64 * 1_000
    } else {
        (FINE_US + (b - FINE_US) * 100) as u64 * 1_000
    }
}

/// Lateness of the waits that reached their instant, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lateness {
    /// Waits that ended at their instant (not woken early by input).
    pub waits: u64,
    /// Of those, how many returned after the instant plus 1 µs.
    pub late: u64,
    /// Median lateness, ns (resolution as `p99_ns`).
    pub p50_ns: u64,
    /// 99th percentile lateness, ns (1 µs resolution below 2 ms, 100 µs up to 200 ms; beyond,
    /// the largest).
    pub p99_ns: u64,
    /// Largest lateness, ns.
    pub max_ns: u64,
}

/// Sleeps, then spins, until an instant (see the module doc).
#[derive(Debug, Clone)]
pub struct Waker {
    /// How far before the instant the sleep ends, ns.
    margin_ns: u64,
    /// Waits by lateness in µs.
    histogram: Box<[u64; BUCKETS]>,
    waits: u64,
    late: u64,
    max_ns: u64,
}

impl Default for Waker {
    fn default() -> Self {
        Self {
            margin_ns: MAX_MARGIN_NS / 2,
            histogram: Box::new([0; BUCKETS]),
            waits: 0,
            late: 0,
            max_ns: 0,
        }
    }
}

impl Waker {
    /// A waker with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// The current margin, ns.
    pub fn margin_ns(&self) -> u64 {
        self.margin_ns
    }

    /// Waits until `until_ns` (`CLOCK_MONOTONIC`), or until `fd` is readable if that comes
    /// first, but at most 50 ms.
    pub fn wait(&mut self, fd: Option<libc::c_int>, until_ns: u64) {
        let now = monotonic_ns();
        let until_ns = until_ns.min(now + 50_000_000);
        let wake = until_ns.saturating_sub(self.margin_ns);
        if wake > now {
            if poll(fd, wake - now) != Woken::Timeout {
                // input, or a signal (the stop request): the caller looks first
                return;
            }
            let overshoot = monotonic_ns().saturating_sub(wake);
            self.adapt(overshoot);
        }
        let mut t = monotonic_ns();
        while t < until_ns {
            std::hint::spin_loop();
            t = monotonic_ns();
        }
        self.count(t - until_ns);
    }

    /// The margin follows a sleep that ended `overshoot_ns` after it was due.
    fn adapt(&mut self, overshoot_ns: u64) {
        let want = overshoot_ns.saturating_add(SPARE_NS);
        self.margin_ns = if want > self.margin_ns {
            self.margin_ns + 9 * STEP_NS
        } else {
            self.margin_ns.saturating_sub(STEP_NS)
        }
        .clamp(MIN_MARGIN_NS, MAX_MARGIN_NS);
    }

    fn count(&mut self, late_ns: u64) {
        self.waits += 1;
        if late_ns > 1_000 {
            self.late += 1;
        }
        self.max_ns = self.max_ns.max(late_ns);
        if let Some(b) = self.histogram.get_mut(bucket_of(late_ns / 1_000)) {
            *b += 1;
        }
    }

    /// The lateness of the waits so far.
    pub fn lateness(&self) -> Lateness {
        let quantile = |q: f64| {
            let rank = ((self.waits as f64 - 1.0) * q).round().max(0.0) as u64;
            let mut seen = 0;
            for (us, &n) in self.histogram.iter().enumerate() {
                seen += n;
                if seen > rank {
                    // the last bucket holds everything later: say the largest
                    return if us + 1 == BUCKETS {
                        self.max_ns
                    } else {
                        bucket_ns(us)
                    };
                }
            }
            self.max_ns
        };
        Lateness {
            waits: self.waits,
            late: self.late,
            p50_ns: if self.waits > 0 { quantile(0.5) } else { 0 },
            p99_ns: if self.waits > 0 { quantile(0.99) } else { 0 },
            max_ns: self.max_ns,
        }
    }
}

/// Why [`poll`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Woken {
    /// The timeout passed.
    Timeout,
    /// `fd` has something (input, or a hang-up).
    Ready,
    /// A signal, or an error.
    Interrupted,
}

/// `ppoll` on `fd` (none: only the timeout) for `dt_ns`.
fn poll(fd: Option<libc::c_int>, dt_ns: u64) -> Woken {
    let ts = libc::timespec {
        tv_sec: (dt_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (dt_ns % 1_000_000_000) as libc::c_long,
    };
    let mut pfd = libc::pollfd {
        fd: fd.unwrap_or(-1),
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: ppoll reads one valid pollfd (a negative fd is ignored) and the timespec; the
    // signal mask pointer may be null.
    let n = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    match n {
        0 => Woken::Timeout,
        n if n > 0 => Woken::Ready,
        _ => Woken::Interrupted,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_margin_settles_at_the_90th_percentile_of_the_overshoot() {
        let mut w = Waker::new();
        // overshoots 0, 2, ..., 98 µs in a scrambled order, many times: the 90th percentile
        // plus the spare is 90 + 5 µs, beyond the largest margin
        for round in 0..200u64 {
            for i in 0..50u64 {
                w.adapt(((i * 17 + round) % 50) * 2_000);
            }
        }
        assert_eq!(w.margin_ns(), MAX_MARGIN_NS);
        // overshoots 0..40 µs: p90 36 µs, plus 5
        for round in 0..200u64 {
            for i in 0..40u64 {
                w.adapt(((i * 7 + round) % 40) * 1_000);
            }
        }
        let m = w.margin_ns();
        assert!((38_000..=44_000).contains(&m), "margin {m}");
        for _ in 0..1000 {
            w.adapt(0);
        }
        assert_eq!(w.margin_ns(), MIN_MARGIN_NS);
    }

    #[test]
    fn waits_end_at_their_instant_and_are_counted() {
        let mut w = Waker::new();
        for _ in 0..20 {
            let until = monotonic_ns() + 2_000_000;
            w.wait(None, until);
            assert!(monotonic_ns() >= until);
        }
        let l = w.lateness();
        assert_eq!(l.waits, 20);
        assert!(l.p50_ns <= l.p99_ns && l.p99_ns <= l.max_ns.max(l.p99_ns));
    }

    #[test]
    fn quantiles_come_from_the_histogram() {
        let mut w = Waker::new();
        for late in [0, 0, 0, 3_000, 500_000_000] {
            w.count(late);
        }
        let l = w.lateness();
        assert_eq!((l.waits, l.late), (5, 2));
        assert_eq!(l.p50_ns, 0);
        assert_eq!(l.p99_ns, 500_000_000);
        assert_eq!(l.max_ns, 500_000_000);
        let mut w = Waker::new();
        for late in [1_500, 2_450_000, 2_450_000, 2_450_000, 150_000_000] {
            w.count(late);
        }
        let l = w.lateness();
        assert_eq!(l.p50_ns, 2_400_000);
        assert_eq!(l.p99_ns, 150_000_000);
        assert_eq!(bucket_ns(bucket_of(1_999)), 1_999_000);
        assert_eq!(bucket_ns(bucket_of(2_000)), 2_000_000);
        assert_eq!(bucket_ns(bucket_of(199_999)), 199_900_000);
        assert_eq!(bucket_of(10_000_000), BUCKETS - 1);
    }
}
