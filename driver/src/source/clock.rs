//! Device time to host time: unwraps SampleTimeFine (u32, 10 kHz) and PacketCounter (u16), and
//! maps device instants onto `CLOCK_MONOTONIC` with an estimator of offset and drift that only
//! moves forward.
//!
//! Host arrival times are the device instants plus a delay that is never negative (transport,
//! USB-serial buffering). The estimator tracks the lower envelope of `arrival − device·(1+d)`:
//! within each window it keeps the smallest offset seen, and the drift `d` comes from the
//! change of that minimum between windows. The mapped stamp is `device·(1+d) + offset`,
//! clamped to never go backwards.

/// Unwraps a wrapping counter of `BITS` bits into a u64 that keeps counting.
#[derive(Debug, Clone, Copy, Default)]
pub struct Unwrapper<const BITS: u32> {
    last: Option<u64>,
    high: u64,
}

impl<const BITS: u32> Unwrapper<BITS> {
    const MODULUS: u64 = 1 << BITS;

    /// The unwrapped value of the next reading (readings must come in order, less than half
    /// the counter's range apart).
    pub fn unwrap(&mut self, value: u64) -> u64 {
        let value = value & (Self::MODULUS - 1);
        if let Some(last) = self.last
            && value < last
            && last - value > Self::MODULUS / 2
        {
            self.high += Self::MODULUS;
        }
        self.last = Some(value);
        self.high + value
    }

    /// Forgets the history (after a device restart).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// Length of one envelope window, ns of device time.
const WINDOW_NS: f64 = 1.0e9;
/// Windows the drift fit spans.
const WINDOWS: usize = 32;

/// Maps device time to host time.
#[derive(Debug, Clone)]
pub struct ClockMapper {
    origin: Option<(f64, f64)>,
    window_start: f64,
    window_min: (f64, f64),
    minima: [(f64, f64); WINDOWS],
    count: usize,
    running_min: f64,
    slope: f64,
    intercept: f64,
    last_stamp: u64,
}

impl Default for ClockMapper {
    fn default() -> Self {
        Self {
            origin: None,
            window_start: 0.0,
            window_min: (0.0, f64::INFINITY),
            minima: [(0.0, 0.0); WINDOWS],
            count: 0,
            running_min: f64::INFINITY,
            slope: 0.0,
            intercept: 0.0,
            last_stamp: 0,
        }
    }
}

impl ClockMapper {
    /// A mapper with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// The current drift estimate: host ns per device ns, minus 1.
    pub fn drift(&self) -> f64 {
        self.slope
    }

    /// Forgets the history (after a device restart or a long outage).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The host instant (`CLOCK_MONOTONIC` ns) of a sample stamped `device_ns` on the device
    /// that arrived at `arrival_ns`.
    pub fn map(&mut self, device_ns: u64, arrival_ns: u64) -> u64 {
        let (dev0, host0) = *self
            .origin
            .get_or_insert((device_ns as f64, arrival_ns as f64));
        let d = device_ns as f64 - dev0;
        // Arrival delay plus clock offset and drift: its lower envelope is the clock line.
        let r = arrival_ns as f64 - host0 - d;
        if r < self.window_min.1 {
            self.window_min = (d, r);
        }
        if r < self.running_min {
            self.running_min = r;
        }
        if d - self.window_start >= WINDOW_NS {
            self.minima[self.count % WINDOWS] = self.window_min;
            self.count += 1;
            self.window_start = d;
            self.window_min = (d, f64::INFINITY);
            self.fit();
        }
        let line = if self.count >= 2 {
            self.intercept + self.slope * d
        } else {
            self.running_min
        };
        let stamp = host0 + d + line;
        let stamp = if stamp.is_finite() && stamp > 0.0 {
            stamp as u64
        } else {
            arrival_ns
        };
        let stamp = stamp.min(arrival_ns).max(self.last_stamp.saturating_add(1));
        self.last_stamp = stamp;
        stamp
    }

    /// The line under every window minimum that is closest to them on average (the lower
    /// convex hull's edge that spans the points' mean time), so queueing delays, which only
    /// ever add, do not bias it.
    fn fit(&mut self) {
        let n = self.count.min(WINDOWS);
        if n < 2 {
            return;
        }
        let mut pts = [(0.0, 0.0); WINDOWS];
        pts[..n].copy_from_slice(&self.minima[..n]);
        let pts = &mut pts[..n];
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mean_x = pts.iter().map(|p| p.0).sum::<f64>() / n as f64;
        // Andrew's monotone chain, lower hull only.
        let mut hull = [(0.0, 0.0); WINDOWS];
        let mut h = 0;
        for &p in pts.iter() {
            while h >= 2 {
                let (a, b) = (hull[h - 2], hull[h - 1]);
                let cross = (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0);
                if cross <= 0.0 {
                    h -= 1;
                } else {
                    break;
                }
            }
            hull[h] = p;
            h += 1;
        }
        for w in hull[..h].windows(2) {
            let (a, b) = (w[0], w[1]);
            if a.0 <= mean_x && mean_x <= b.0 && b.0 > a.0 {
                self.slope = (b.1 - a.1) / (b.0 - a.0);
                self.intercept = a.1 - self.slope * a.0;
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_unwrap_across_wraps() {
        let mut u = Unwrapper::<16>::default();
        let mut out = Vec::new();
        for v in [65_530u64, 65_535, 3, 10, 65_000, 2] {
            out.push(u.unwrap(v));
        }
        assert_eq!(
            out,
            vec![
                65_530,
                65_535,
                65_539,
                65_546,
                65_000 + 65_536,
                2 + 2 * 65_536
            ]
        );
        let mut t = Unwrapper::<32>::default();
        assert_eq!(t.unwrap(u32::MAX as u64), u32::MAX as u64);
        assert_eq!(t.unwrap(5), (1u64 << 32) + 5);
    }

    fn worst_error(drift: f64, arrival: impl Fn(u64, f64) -> f64) -> f64 {
        let mut m = ClockMapper::new();
        let mut worst: f64 = 0.0;
        for k in 0..60_000u64 {
            let dev = k * 10_000_000;
            let true_host = 1.0e12 + dev as f64 * (1.0 + drift);
            let stamp = m.map(dev, arrival(k, true_host) as u64) as f64;
            if k > 6_000 {
                worst = worst.max((stamp - true_host).abs());
            }
        }
        worst
    }

    #[test]
    fn jittery_arrivals_map_to_the_true_instants() {
        // Device clock 50 ppm fast; each arrival 0.1 to 5 ms late, pseudo-randomly.
        let e = worst_error(50e-6, |k, t| {
            t + 100_000.0 + ((k * 2_654_435_761) % 4_900_000) as f64
        });
        assert!(e < 200_000.0, "error {e} ns");
        let e = worst_error(-30e-6, |k, t| {
            t + 100_000.0 + ((k * 2_654_435_761) % 4_900_000) as f64
        });
        assert!(e < 200_000.0, "error {e} ns");
    }

    #[test]
    fn bursty_arrivals_stay_within_the_burst_beat() {
        // 16 ms bursts against 10 ms samples: the smallest delay a sample sees sweeps 0–2 ms
        // as the phase slides, so no estimator can do better than that sweep.
        let e = worst_error(50e-6, |_, t| {
            ((t / 16.0e6).floor() + 1.0) * 16.0e6 + 200_000.0
        });
        assert!(e < 2_500_000.0, "error {e} ns");
    }
}
