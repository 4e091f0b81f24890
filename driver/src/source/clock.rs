//! Device time to host time: unwraps SampleTimeFine (u32, 10 kHz) and PacketCounter (u16), and
//! maps device instants onto `CLOCK_MONOTONIC` with an estimator of offset and drift that only
//! moves forward.
//!
//! Host arrival times are the device instants plus a delay that is never negative (transport,
//! USB-serial buffering, scheduling). The estimator tracks the lower envelope of
//! `arrival − device`: within each 1 s window it keeps the smallest residual, remembers the
//! last [`MEMORY`] window minima (192 s), and rests a line on their lower convex hull. The
//! mapped stamp is `device + line(device)`, never later than the arrival and never before the
//! previous stamp.
//!
//! Why that long a memory: a USB-serial converter's latency timer (16 ms) beats against the
//! sample period. The smallest delay any sample in a window sees is then up to
//! gcd(timer, sample period) (2 ms at 100 Hz) and only sweeps down to the transport floor
//! once per beat period, `gcd / relative drift` of the two crystals (36 s at 100 Hz and
//! 55 ppm). Only those tight minima lie on the clock line (and a scheduling delay may spoil
//! one). Every lower-hull vertex between the first and the last tight minimum is itself
//! tight (the sweeps between them rise above the line), so the non-tight vertices sit at the
//! two ends of the memory. The line is therefore the chord from the last hull vertex in the
//! memory's first third to the first one in its last third: both tight when each third
//! (64 s) holds a tight minimum, which a beat period of up to 64 s guarantees, and at least
//! 64 s apart, so a few µs of noise on them tilt the chord by a fraction of a ppm. The line
//! is then lowered onto the lowest minimum from the chord's start on. Without a converter
//! every window minimum is tight and the same fit applies.
//!
//! Settling: after a start the memory fills up, and the line is right once the first and
//! the last third of the elapsed time each hold a tight minimum: at most three beat periods
//! (110 s at 100 Hz, 16 ms and 55 ppm), one more if a scheduling delay spoiled a bottom.
//! Drift changes are tracked within the memory (a warm-up of 2 ppm over 100 s: unit test).
//! A beat period longer than a third of the memory (relative drift under `gcd / 64 s`)
//! leaves the error up to `gcd`.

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
/// Window minima the fit remembers (windows of [`WINDOW_NS`], so 192 s).
pub const MEMORY: usize = 192;

/// Maps device time to host time.
#[derive(Debug, Clone)]
pub struct ClockMapper {
    /// First (device, host) pair, ns: everything else is relative to it (small f64 values).
    origin: Option<(f64, f64)>,
    /// Start of the open window, device ns since the origin.
    window_start: f64,
    /// Smallest residual of the open window: (device ns, residual ns).
    window_min: (f64, f64),
    /// Ring of the closed windows' minima, oldest overwritten first.
    minima: [(f64, f64); MEMORY],
    /// Windows closed so far.
    count: usize,
    /// Smallest residual so far (the line until two windows closed), ns.
    running_min: f64,
    /// Drift: residual ns per device ns.
    slope: f64,
    /// Residual at device time 0 (the origin), ns.
    intercept: f64,
    last_stamp: u64,
}

impl Default for ClockMapper {
    fn default() -> Self {
        Self {
            origin: None,
            window_start: 0.0,
            window_min: (0.0, f64::INFINITY),
            minima: [(0.0, 0.0); MEMORY],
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
    /// that arrived at `arrival_ns`. No allocation; a fit (O([`MEMORY`])) once per window.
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
            if self.window_min.1.is_finite() {
                self.minima[self.count % MEMORY] = self.window_min;
                self.count += 1;
                self.fit();
            }
            self.window_start = d;
            self.window_min = (d, f64::INFINITY);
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

    /// Rests the line on the remembered window minima (see the module doc): slope from the
    /// chord between the last lower-hull vertex in the memory's first third and the first one
    /// in its last third, intercept from the lowest minimum at that slope from the chord's
    /// start on.
    fn fit(&mut self) {
        let n = self.count.min(MEMORY);
        if n < 2 {
            return;
        }
        // The ring in time order.
        let mut pts = [(0.0, 0.0); MEMORY];
        let oldest = self.count - n;
        for (i, p) in pts[..n].iter_mut().enumerate() {
            *p = self.minima[(oldest + i) % MEMORY];
        }
        let pts = &pts[..n];
        // Andrew's monotone chain, lower hull only (the points are sorted by time).
        let mut hull = [(0.0, 0.0); MEMORY];
        let mut h = 0;
        for &p in pts {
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
        let hull = &hull[..h];
        let (x0, x1) = (pts[0].0, pts[n - 1].0);
        let span = x1 - x0;
        // The oldest and the newest point are hull vertices, so both exist (unless the span
        // is 0).
        let p = hull.iter().rev().find(|v| v.0 <= x0 + span / 3.0);
        let Some(&p) = p else {
            return;
        };
        let q = hull.iter().find(|v| v.0 >= x1 - span / 3.0 && v.0 > p.0);
        let Some(&q) = q else {
            return;
        };
        let (from, slope) = (p.0, (q.1 - p.1) / (q.0 - p.0));
        let intercept = pts
            .iter()
            .filter(|p| p.0 >= from)
            .map(|p| p.1 - slope * p.0)
            .fold(f64::INFINITY, f64::min);
        if slope.is_finite() && intercept.is_finite() {
            self.slope = slope;
            self.intercept = intercept;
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

    /// When the host reads the frame's last byte: a synthetic serial link. The device samples
    /// every `1/rate_hz` of its own clock, `device_ppm` fast; a frame is on the line
    /// [`WIRE_NS`] after its sample instant. With `timer_ms > 0` a USB-serial converter holds it
    /// until the next tick of its free-running latency timer (its clock `converter_ppm` fast,
    /// first tick at `phase_ns`). Each delivery then waits [`FLOOR_NS`] plus a pseudo-random
    /// exponential tail of mean `tail_ns` (scheduling), shared by the frames of one burst.
    #[derive(Debug, Clone, Copy)]
    struct Link {
        rate_hz: u32,
        device_ppm: f64,
        timer_ms: f64,
        converter_ppm: f64,
        phase_ns: f64,
        tail_ns: f64,
        seed: u64,
    }

    /// Host time of the first sample, ns.
    const HOST0: f64 = 1.0e12;
    /// A 76-byte frame at 921600 Bd, ns.
    const WIRE_NS: f64 = 824_652.0;
    /// The smallest host latency, ns: a bias no estimator can see from the host.
    const FLOOR_NS: f64 = 30_000.0;

    /// A uniform number in (0, 1] from `seed` and `i` (splitmix64).
    fn uniform(seed: u64, i: u64) -> f64 {
        let mut z = seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// What one run of [`Link::run`] saw.
    struct Errors {
        /// `stamp − true sample instant` after the settle time, ns.
        after: Vec<f64>,
        /// Every stamp rose, and none after the settle time was later than its arrival.
        forward: bool,
    }

    impl Link {
        fn burst(rate_hz: u32, device_ppm: f64, converter_ppm: f64, phase_ns: f64) -> Self {
            Self {
                rate_hz,
                device_ppm,
                timer_ms: 16.0,
                converter_ppm,
                phase_ns,
                tail_ns: 40_000.0,
                seed: 3,
            }
        }

        /// Feeds `secs` of samples through a fresh mapper as the serial source does (arrival
        /// minus wire time); the device's drift is `device_ppm` plus `ramp(t_s)`, ppm.
        fn run(&self, secs: f64, settle_s: f64, ramp: impl Fn(f64) -> f64) -> Errors {
            let mut m = ClockMapper::new();
            let period = 1.0e9 / f64::from(self.rate_hz);
            let tick = self.timer_ms * 1.0e6 / (1.0 + self.converter_ppm * 1e-6);
            let n = (secs * f64::from(self.rate_hz)) as u64;
            let (mut after, mut forward, mut last) = (Vec::new(), true, 0u64);
            let mut truth = HOST0;
            for k in 0..n {
                let t_s = (truth - HOST0) / 1e9;
                let done = truth + WIRE_NS;
                let (delivered, index) = if self.timer_ms > 0.0 {
                    let j = ((done - HOST0 - self.phase_ns) / tick).ceil().max(0.0);
                    (HOST0 + self.phase_ns + j * tick, j as u64)
                } else {
                    (done, k)
                };
                let latency = FLOOR_NS - self.tail_ns * uniform(self.seed, index).ln();
                let arrival = (delivered + latency - WIRE_NS) as u64;
                let stamp = m.map((k as f64 * period) as u64, arrival);
                forward &= stamp > last;
                last = stamp;
                if t_s >= settle_s {
                    // Before settling a burst's frames may all be held at its arrival, and the
                    // later ones pushed past it by the forward-only rule; not once settled.
                    forward &= stamp <= arrival;
                    after.push(stamp as f64 - truth);
                }
                truth += period / (1.0 + (self.device_ppm + ramp(t_s)) * 1e-6);
            }
            Errors { after, forward }
        }

        /// Beat period of the converter's timer against the sample period, s.
        fn beat_s(&self) -> f64 {
            let g = gcd(
                (self.timer_ms * 1e6) as u64,
                1_000_000_000 / u64::from(self.rate_hz),
            );
            g as f64 / ((self.device_ppm - self.converter_ppm).abs() * 1e-6) / 1e9
        }
    }

    fn gcd(mut a: u64, mut b: u64) -> u64 {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    }

    /// p50, p99 and max of `|e|`, µs.
    fn spread(e: &[f64]) -> (f64, f64, f64) {
        let mut v: Vec<f64> = e.iter().map(|x| x.abs() / 1e3).collect();
        v.sort_by(f64::total_cmp);
        let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        (at(0.5), at(0.99), at(1.0))
    }

    #[test]
    fn bursts_as_in_the_emulator_settle_onto_the_transport_floor() {
        // The emulator's converter: 16 ms timer 35 ppm slow, device 20 ppm fast.
        for rate in [100, 400, 1000] {
            let link = Link::burst(rate, 20.0, -35.0, 5.3e6);
            let settle = 3.0 * link.beat_s() + 10.0;
            let e = link.run(settle + 60.0, settle, |_| 0.0);
            let (p50, p99, max) = spread(&e.after);
            eprintln!("{rate} Hz, settle {settle:.0} s: p50 {p50:.1} p99 {p99:.1} max {max:.1}");
            assert!(e.forward);
            // Above the floor by the smallest tails of the bursts at the beat's bottoms.
            assert!(e.after.iter().all(|&x| x > FLOOR_NS - 5_000.0), "{rate} Hz");
            assert!(p99 < FLOOR_NS / 1e3 + 30.0, "{rate} Hz: p99 {p99} µs");
        }
    }

    #[test]
    fn before_a_beat_fits_the_memory_the_error_is_the_burst_gcd() {
        // A beat period longer than the memory: the tight minima are too rare; the error is
        // then up to gcd(16 ms, 10 ms) = 2 ms, which this test pins so a change shows.
        let link = Link::burst(100, 20.0, 5.0, 5.3e6); // 15 ppm: 133 s beat
        let e = link.run(200.0, 60.0, |_| 0.0);
        let (_, _, max) = spread(&e.after);
        assert!(e.forward);
        assert!(max > 300.0 && max < 2_100.0, "max {max} µs");
    }

    #[test]
    fn without_a_converter_every_window_is_tight() {
        let link = Link {
            timer_ms: 0.0,
            ..Link::burst(400, -30.0, 0.0, 0.0)
        };
        let e = link.run(60.0, 5.0, |_| 0.0);
        let (p50, p99, max) = spread(&e.after);
        eprintln!("no converter: p50 {p50:.1} p99 {p99:.1} max {max:.1} µs");
        assert!(e.forward);
        assert!(e.after.iter().all(|&x| x > FLOOR_NS - 1_000.0));
        assert!(max < FLOOR_NS / 1e3 + 3.0, "max {max} µs");
    }

    #[test]
    fn drift_changes_are_tracked() {
        // Warm-up: the device's clock gains 2 ppm over 100 s, from 150 s on.
        let link = Link::burst(400, 20.0, -35.0, 1.1e6);
        let ramp = |t: f64| (t - 150.0).clamp(0.0, 100.0) * 0.02;
        let e = link.run(400.0, 0.0, ramp);
        let per_s = 400;
        let window = |from: usize, to: usize| spread(&e.after[from * per_s..to * per_s]);
        let during = window(150, 250);
        let after = window(300, 400);
        eprintln!(
            "drift ramp: during p99 {:.1} max {:.1} µs, after p99 {:.1} max {:.1} µs",
            during.1, during.2, after.1, after.2
        );
        assert!(e.forward);
        assert!(after.2 < FLOOR_NS / 1e3 + 40.0, "after the ramp: {after:?}");
        assert!(
            during.2 < FLOOR_NS / 1e3 + 40.0,
            "during the ramp: {during:?}"
        );
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 32,
            failure_persistence: None,
            ..proptest::prelude::ProptestConfig::default()
        })]

        /// Any rate, phase and device drift; a converter whose clock differs from the
        /// device's by up to 100 ppm, but enough that a beat period is at most 60 s: 60 s
        /// after three beat periods the stamps are never 20 µs before the truth and their
        /// p99 is within 70 µs of the floor (the faster the beat, the fewer bursts pass near
        /// its bottoms, so the more latency tail is left on the tightest minima: up to ~60 µs
        /// seen over 300 cases at 100 Hz and 80–100 ppm).
        #[test]
        fn any_beat_within_the_memory_settles(
            rate in proptest::sample::select(vec![100u32, 200, 400, 1000]),
            device_ppm in -60.0f64..60.0,
            rel in 0.0f64..1.0,
            faster in proptest::bool::ANY,
            phase in 0.0f64..16.0e6,
            seed in 0u64..1000,
        ) {
            let g = gcd(16_000_000, 1_000_000_000 / u64::from(rate)) as f64;
            let slowest = g / 60.0e9 * 1e6;
            let rel = slowest + rel * (100.0 - slowest);
            let converter_ppm = if faster { device_ppm + rel } else { device_ppm - rel };
            let link = Link { seed, ..Link::burst(rate, device_ppm, converter_ppm, phase) };
            let settle = 3.0 * link.beat_s() + 10.0;
            let e = link.run(settle + 60.0, settle, |_| 0.0);
            let (_, p99, max) = spread(&e.after);
            proptest::prop_assert!(e.forward);
            proptest::prop_assert!(e.after.iter().all(|&x| x > -20_000.0), "before the truth");
            proptest::prop_assert!(p99 < FLOOR_NS / 1e3 + 70.0, "p99 {} max {} µs", p99, max);
        }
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
}
