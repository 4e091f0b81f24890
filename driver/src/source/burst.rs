//! Notices a USB-serial converter that delivers samples in bursts (an FTDI chip's latency
//! timer, 16 ms by default): the arrival delay behind the device clock then spreads over most of
//! the timer's period, where a direct line spreads it over microseconds; the bursts themselves
//! arrive a timer period (or a multiple) apart, which gives the period. The driver's stamps
//! come from the device clock and do not suffer, but consumers see the bursts; the fix is the
//! converter's latency timer, which the driver cannot set.
//!
//! Principal type: [`BurstDetector`].

/// Samples per judgement.
const WINDOW: usize = 256;
/// Spread of the arrival delay, p95 − p5, above which the arrivals are bursts, ns.
const BURST_SPREAD_NS: u64 = 3_000_000;
/// Arrivals closer than this belong to one burst, ns.
const SAME_BURST_NS: u64 = 500_000;

/// Judges windows of [`WINDOW`] samples' arrival delays (host arrival minus device time).
#[derive(Debug, Clone, Default)]
pub struct BurstDetector {
    delays: Vec<i64>,
    arrivals: Vec<u64>,
    device: Vec<u64>,
    period_ms: Option<f64>,
    warned: bool,
}

impl BurstDetector {
    /// A detector that has seen nothing.
    pub fn new() -> Self {
        Self {
            delays: Vec::with_capacity(WINDOW),
            arrivals: Vec::with_capacity(WINDOW),
            device: Vec::with_capacity(WINDOW),
            ..Self::default()
        }
    }

    /// The burst period the last full window showed, ms (`None`: no bursts, or not yet
    /// judged).
    pub fn period_ms(&self) -> Option<f64> {
        self.period_ms
    }

    /// Takes one sample's host arrival (ns) and device time (ns, any origin). Returns the
    /// burst period (ms) the first time a window shows bursts, for the one warning.
    pub fn on_sample(&mut self, arrival_ns: u64, device_ns: u64) -> Option<f64> {
        self.delays.push(arrival_ns as i64 - (device_ns as i64));
        self.arrivals.push(arrival_ns);
        self.device.push(device_ns);
        if self.delays.len() < WINDOW {
            return None;
        }
        self.delays.sort_unstable();
        let at = |q: f64| {
            let i = ((self.delays.len() - 1) as f64 * q).round() as usize;
            self.delays.get(i).copied().unwrap_or(0)
        };
        let spread = at(0.95).saturating_sub(at(0.05)).max(0) as u64;
        self.delays.clear();
        // The bursts' spacing: the median gap between arrivals of different bursts.
        let mut gaps: Vec<u64> = self
            .arrivals
            .windows(2)
            .filter_map(|w| match w {
                [a, b] => Some(b.saturating_sub(*a)),
                _ => None,
            })
            .filter(|&g| g > SAME_BURST_NS)
            .collect();
        self.arrivals.clear();
        gaps.sort_unstable();
        let median_gap = gaps.get(gaps.len() / 2).copied();
        // Samples that arrive one by one at their own pace, late now and then (a loaded host),
        // are no bursts: the bursts' spacing must differ from the sample period.
        let mut steps: Vec<u64> = self
            .device
            .windows(2)
            .filter_map(|w| match w {
                [a, b] => Some(b.saturating_sub(*a)),
                _ => None,
            })
            .collect();
        self.device.clear();
        steps.sort_unstable();
        let sample_period = steps.get(steps.len() / 2).copied().unwrap_or(0).max(1);
        self.period_ms = median_gap
            .filter(|&g| {
                let ratio = g as f64 / sample_period as f64;
                spread > BURST_SPREAD_NS && (ratio - 1.0).abs() > 0.15
            })
            .map(|g| g as f64 / 1e6);
        match self.period_ms {
            Some(ms) if !self.warned => {
                self.warned = true;
                Some(ms)
            }
            _ => None,
        }
    }

    /// Forgets the window (a new connection: the device clock may have restarted).
    pub fn reset_window(&mut self) {
        self.delays.clear();
        self.arrivals.clear();
        self.device.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Arrivals of `n` samples at `rate_hz` through a converter whose timer ticks every
    /// `timer_ms` (0: straight through, with `jitter_ns` of host latency).
    fn feed(
        d: &mut BurstDetector,
        rate_hz: f64,
        timer_ms: f64,
        jitter_ns: u64,
        n: usize,
    ) -> Vec<f64> {
        let period = 1e9 / rate_hz;
        let mut warned = Vec::new();
        for k in 0..n {
            let t = k as f64 * period + 5.0e9;
            let arrival = if timer_ms > 0.0 {
                let tick = timer_ms * 1e6;
                ((t / tick).floor() + 1.0) * tick
            } else {
                t + ((k as u64 * 7919) % (jitter_ns + 1)) as f64
            };
            // A device clock 20 ppm fast, from another origin.
            let device = (t * (1.0 + 20e-6)) as u64 - 3_000_000_000;
            if let Some(ms) = d.on_sample(arrival as u64, device) {
                warned.push(ms);
            }
        }
        warned
    }

    #[test]
    fn a_16_ms_timer_is_seen_at_every_rate_and_reported_once() {
        for rate in [50.0, 100.0, 400.0, 1000.0] {
            let mut d = BurstDetector::new();
            let warned = feed(&mut d, rate, 16.0, 0, 4 * WINDOW);
            assert_eq!(warned.len(), 1, "{rate} Hz: {warned:?}");
            let ms = d.period_ms().unwrap_or(0.0);
            assert!((ms - 16.0).abs() < 1.0, "{rate} Hz: {ms} ms");
        }
    }

    #[test]
    fn samples_late_now_and_then_on_a_loaded_host_are_not_bursts() {
        // Every tenth sample 8 ms late: a wide spread, but each sample arrives on its own.
        let mut d = BurstDetector::new();
        let period = 10e6;
        for k in 0..(4 * WINDOW) as u64 {
            let t = 5e9 + k as f64 * period;
            let late = if k % 10 == 0 { 8e6 } else { 0.0 };
            assert_eq!(d.on_sample((t + late) as u64, t as u64), None);
        }
        assert_eq!(d.period_ms(), None);
    }

    #[test]
    fn a_direct_line_with_host_jitter_is_not_bursts() {
        for rate in [100.0, 1000.0] {
            let mut d = BurstDetector::new();
            let warned = feed(&mut d, rate, 0.0, 800_000, 4 * WINDOW);
            assert!(warned.is_empty(), "{rate} Hz");
            assert_eq!(d.period_ms(), None);
        }
        // A 1 ms timer is what the fix sets: below the threshold.
        let mut d = BurstDetector::new();
        assert!(feed(&mut d, 400.0, 1.0, 0, 2 * WINDOW).is_empty());
    }
}
