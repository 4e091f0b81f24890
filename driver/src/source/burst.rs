//! Recognises the USB-serial converter's latency timer in the samples' arrival times: with an
//! FTDI converter at its default 16 ms, samples reach the host in bursts, several per read and
//! the reads a timer period apart. The stamps are corrected either way (the clock mapper fits
//! the sawtooth); this tells the user once that the latency could be 1 ms instead.

/// Samples per verdict.
const WINDOW: u32 = 512;
/// Two arrivals closer than this are one burst, ns.
const SAME_BURST_NS: u64 = 500_000;
/// Samples per arrival at or above which the stream is bursty.
const BURSTY_RATIO: f64 = 1.4;
/// Bursts closer than this are USB frames, not a converter timer, ns.
const MIN_PERIOD_NS: f64 = 2.0e6;

/// Counts samples and distinct arrivals over a window and names the burst period once.
#[derive(Debug, Clone, Default)]
pub struct BurstDetector {
    last_arrival: Option<u64>,
    samples: u32,
    gaps_ns: Vec<u64>,
    period_ms: Option<f64>,
}

impl BurstDetector {
    /// A detector with nothing seen.
    pub fn new() -> Self {
        Self::default()
    }

    /// The burst period measured, ms, once one was.
    pub fn period_ms(&self) -> Option<f64> {
        self.period_ms
    }

    /// Accounts one sample that arrived at `arrival_ns` (host clock) in a stream of one sample
    /// every `sample_period_ns`. Returns the burst period, ms, the first time the samples are
    /// seen to arrive in bursts, and `None` before and after.
    pub fn observe(&mut self, arrival_ns: u64, sample_period_ns: f64) -> Option<f64> {
        if self.period_ms.is_some() {
            return None;
        }
        self.samples += 1;
        match self.last_arrival {
            Some(last) if arrival_ns.saturating_sub(last) < SAME_BURST_NS => {}
            Some(last) => {
                self.gaps_ns.push(arrival_ns.saturating_sub(last));
                self.last_arrival = Some(arrival_ns);
            }
            None => self.last_arrival = Some(arrival_ns),
        }
        if self.samples < WINDOW {
            return None;
        }
        let arrivals = self.gaps_ns.len() as f64 + 1.0;
        let ratio = f64::from(self.samples) / arrivals;
        let mut gaps = std::mem::take(&mut self.gaps_ns);
        self.samples = 0;
        if gaps.is_empty() || ratio < BURSTY_RATIO {
            return None;
        }
        gaps.sort_unstable();
        // the median gap between bursts: the timer period (an empty slot doubles a gap, a
        // host stall stretches one; neither reaches the median)
        let period = gaps[gaps.len() / 2] as f64;
        if period < MIN_PERIOD_NS || period <= sample_period_ns {
            return None;
        }
        let ms = period / 1e6;
        self.period_ms = Some(ms);
        Some(ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Arrivals of `n` samples at `rate_hz` through a converter whose timer fires every
    /// `timer_ms` (0: no converter, each sample arrives 50 µs after it was taken).
    fn arrivals(n: u32, rate_hz: f64, timer_ms: f64) -> Vec<u64> {
        let period = 1e9 / rate_hz;
        (0..n)
            .map(|k| {
                let t = f64::from(k) * period + 50_000.0;
                if timer_ms > 0.0 {
                    let tick = timer_ms * 1e6;
                    ((t / tick).floor() + 1.0) * tick + 3_000_000.0
                } else {
                    t
                }
                .round() as u64
            })
            .collect()
    }

    fn verdicts(rate_hz: f64, timer_ms: f64) -> Vec<f64> {
        let mut d = BurstDetector::new();
        arrivals(3 * WINDOW, rate_hz, timer_ms)
            .into_iter()
            .filter_map(|a| d.observe(a, 1e9 / rate_hz))
            .collect()
    }

    #[test]
    fn a_16_ms_timer_is_named_once_with_its_period() {
        for rate in [100.0, 200.0, 400.0, 1000.0] {
            let v = verdicts(rate, 16.0);
            assert_eq!(v.len(), 1, "{rate} Hz: {v:?}");
            assert!((v[0] - 16.0).abs() < 0.01, "{rate} Hz: {} ms", v[0]);
        }
    }

    #[test]
    fn a_stream_without_a_converter_or_with_1_ms_frames_is_not_bursty() {
        for rate in [50.0, 100.0, 400.0, 2000.0] {
            assert!(
                verdicts(rate, 0.0).is_empty(),
                "{rate} Hz without converter"
            );
            assert!(verdicts(rate, 1.0).is_empty(), "{rate} Hz, 1 ms timer");
        }
    }
}
