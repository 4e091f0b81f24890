//! The filter bank of one stream: turns raw samples into filtered ones, handling what the
//! algorithms should not have to know about: sessions, gaps in `seq`, the time step from
//! the device clock, and samples without inertial data.

use crate::config::FilterConfig;
use crate::filters::{self, ImuFilter, StepInput, StepOutput};
use mti_schemas::flags::{filter as flag, present};
use mti_schemas::{FilteredImuSample, RawImuSample};

/// Seconds per SampleTimeFine tick.
const TICK_S: f64 = 1e-4;

/// Counts of what the bank saw, for logs and `mti hz`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BankStats {
    /// Samples processed.
    pub samples: u64,
    /// Sessions started.
    pub sessions: u64,
    /// Samples missing from `seq` within a session.
    pub missed: u64,
    /// Samples whose `seq` did not increase (the stream re-initialised on them).
    pub out_of_order: u64,
}

/// Filters one device's stream.
pub struct FilterBank {
    config: FilterConfig,
    filter: Option<Box<dyn ImuFilter>>,
    session: Option<u64>,
    first: Option<RawImuSample>,
    last_seq: u64,
    last_ticks: u64,
    stats: BankStats,
    out: StepOutput,
}

impl FilterBank {
    /// A bank that runs `config.algorithm`.
    pub fn new(config: FilterConfig) -> Self {
        Self {
            config,
            filter: None,
            session: None,
            first: None,
            last_seq: 0,
            last_ticks: 0,
            stats: BankStats::default(),
            out: StepOutput::default(),
        }
    }

    /// What the bank saw so far.
    pub fn stats(&self) -> BankStats {
        self.stats
    }

    /// What the filter learned by the last sample, per axis (gyr x, y, z, acc x, y, z): the
    /// measurement noise σ̂ (rad/s, m/s²) and the effective smoothing time constant (s).
    pub fn learned(&self) -> ([f64; 6], [f64; 6]) {
        (self.out.noise_std, self.out.smoothing_tau_s)
    }

    /// Filters one raw sample. `publish_ns` of the result is left 0 for the publisher.
    pub fn process(&mut self, raw: &RawImuSample) -> FilteredImuSample {
        self.stats.samples += 1;
        let mut flags = 0;
        if raw.present & present::INERTIAL != present::INERTIAL {
            flags |= flag::PASSTHROUGH;
            self.out = StepOutput {
                gyr: raw.gyr,
                acc: raw.acc,
                alpha: [1.0; 6],
                r_hat: [0.0; 6],
                noise_std: [0.0; 6],
                smoothing_tau_s: [0.0; 6],
                flags: 0,
            };
            return self.output(raw, flags);
        }
        let new_session = self.session != Some(raw.session);
        let backwards = !new_session && raw.seq <= self.last_seq;
        if new_session || backwards {
            if new_session {
                self.stats.sessions += 1;
                if self.session.is_some() {
                    flags |= flag::NEW_SESSION;
                }
            } else {
                self.stats.out_of_order += 1;
            }
            self.start(raw);
            return self.output(raw, flags | flag::RESET);
        }
        let missed = raw.seq - self.last_seq - 1;
        self.stats.missed += missed;
        let steps = missed as f64 + 1.0;
        let ticks = raw.sample_time_fine.wrapping_sub(self.last_ticks);
        let dt_s = ticks as f64 * TICK_S / steps;
        self.last_seq = raw.seq;
        self.last_ticks = raw.sample_time_fine;
        let input = StepInput {
            dt_s,
            missed: missed.min(u64::from(u32::MAX)) as u32,
            gyr: raw.gyr,
            acc: raw.acc,
        };
        if self.filter.is_none() {
            // The second sample of a session: its interval gives the stream's rate, which
            // sets the default noise parameters.
            let rate = if dt_s > 0.0 { 1.0 / dt_s } else { 100.0 };
            match filters::build(&self.config, rate) {
                Ok(mut f) => {
                    if let Some(first) = self.first.take() {
                        f.init(&first.gyr, &first.acc, &mut self.out);
                    }
                    self.filter = Some(f);
                }
                Err(e) => {
                    tracing::warn!("cannot build filter at {rate} Hz: {e}; passing through");
                    self.start(raw);
                    return self.output(raw, flag::RESET | flag::PASSTHROUGH);
                }
            }
        }
        if let Some(f) = self.filter.as_mut() {
            f.step(&input, &mut self.out);
        }
        if missed > 0 {
            self.out.flags |= flag::GAP;
        }
        self.output(raw, flags)
    }

    /// Starts a stream at `raw`: the output is the measurement itself (the state starts at
    /// the first measurement); the filter is built at the next sample.
    fn start(&mut self, raw: &RawImuSample) {
        self.session = Some(raw.session);
        self.last_seq = raw.seq;
        self.last_ticks = raw.sample_time_fine;
        self.filter = None;
        self.first = Some(*raw);
        let finite = |v: &[f64; 3]| v.map(|x| if x.is_finite() { x } else { 0.0 });
        self.out = StepOutput {
            gyr: finite(&raw.gyr),
            acc: finite(&raw.acc),
            alpha: [1.0; 6],
            r_hat: [0.0; 6],
            noise_std: [0.0; 6],
            smoothing_tau_s: [0.0; 6],
            flags: if raw.gyr.iter().chain(&raw.acc).all(|v| v.is_finite()) {
                0
            } else {
                flag::NONFINITE_INPUT
            },
        };
    }

    fn output(&self, raw: &RawImuSample, flags: u32) -> FilteredImuSample {
        FilteredImuSample {
            seq: raw.seq,
            session: raw.session,
            stamp_ns: raw.stamp_ns,
            recv_ns: raw.recv_ns,
            raw_publish_ns: raw.publish_ns,
            publish_ns: 0,
            algorithm: self.config.algorithm.code(),
            flags: flags | self.out.flags,
            present: raw.present,
            status_word: raw.status_word,
            acc: self.out.acc,
            gyr: self.out.gyr,
            mag: raw.mag,
            temperature: raw.temperature,
            alpha: self.out.alpha,
            r_hat: self.out.r_hat,
            noise_std: self.out.noise_std,
            smoothing_tau_s: self.out.smoothing_tau_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mti_schemas::Algorithm;

    fn raw(session: u64, seq: u64, gyr: f64) -> RawImuSample {
        RawImuSample {
            seq,
            session,
            sample_time_fine: 1_000 + seq * 100,
            present: present::INERTIAL,
            gyr: [gyr; 3],
            acc: [0.0, 0.0, 9.81],
            ..Default::default()
        }
    }

    #[test]
    fn sessions_gaps_and_reordering_are_flagged() {
        let mut bank = FilterBank::new(FilterConfig {
            algorithm: Algorithm::None,
            ..Default::default()
        });
        let a = bank.process(&raw(1, 0, 0.1));
        assert_eq!(a.flags & flag::RESET, flag::RESET);
        assert_eq!(a.flags & flag::NEW_SESSION, 0);
        assert_eq!(a.gyr, [0.1; 3]);
        let b = bank.process(&raw(1, 1, 0.2));
        assert_eq!(b.flags, 0);
        assert_eq!(b.gyr, [0.2; 3]);
        let c = bank.process(&raw(1, 5, 0.3));
        assert_eq!(c.flags & flag::GAP, flag::GAP);
        let d = bank.process(&raw(2, 0, 0.4));
        assert_eq!(
            d.flags & (flag::RESET | flag::NEW_SESSION),
            flag::RESET | flag::NEW_SESSION
        );
        let e = bank.process(&raw(2, 0, 0.4));
        assert_eq!(e.flags & flag::RESET, flag::RESET);
        assert_eq!(
            bank.stats(),
            BankStats {
                samples: 5,
                sessions: 2,
                missed: 3,
                out_of_order: 1
            }
        );
        assert_eq!(e.algorithm, Algorithm::None.code());
    }

    #[test]
    fn filtered_samples_carry_what_the_filter_learned() {
        let mut bank = FilterBank::new(FilterConfig::default());
        let mut last = bank.process(&raw(1, 0, 0.0));
        assert_eq!(
            last.smoothing_tau_s, [0.0; 6],
            "first sample is the measurement"
        );
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for seq in 1..200u64 {
            // a constant rate plus white noise of 5e-3 rad/s
            let noise = 5e-3 * rng.sample::<f64, _>(rand_distr::StandardNormal);
            last = bank.process(&raw(1, seq, 0.1 + noise));
        }
        for k in 0..6 {
            assert!(last.noise_std[k] > 0.0, "σ̂[{k}] = {}", last.noise_std[k]);
            // 100 Hz: a smoother at rest holds many samples.
            assert!(
                last.smoothing_tau_s[k] > 0.01,
                "τ[{k}] = {}",
                last.smoothing_tau_s[k]
            );
        }
    }

    #[test]
    fn samples_without_inertial_data_pass_through() {
        let mut bank = FilterBank::new(FilterConfig::default());
        let mut r = raw(1, 0, 0.5);
        r.present = present::MAG;
        let out = bank.process(&r);
        assert_eq!(out.flags & flag::PASSTHROUGH, flag::PASSTHROUGH);
        assert_eq!(out.gyr, [0.5; 3]);
    }
}
