//! The simulated MTi-10, with no I/O: a motion profile (the noiseless truth, [`Profile`],
//! [`Truth`]; the scenario suite's classes in [`suite`]) plus the sensor's error model
//! ([`NoiseConfig`], [`TriadNoise`]), sampled by the [`Simulator`] from a [`SimConfig`] into
//! [`SimSample`]s at a fixed rate on a device clock of 10 kHz SampleTimeFine ticks.
//!
//! Deterministic for a given seed: the profile and the noise draw from separate streams of
//! one ChaCha8 generator, so changing a noise level does not change the motion.

pub mod noise;
pub mod profile;
pub mod suite;

pub use noise::{NoiseConfig, TriadNoise};
pub use profile::{Profile, Truth};

use noise::SensorErrors;
use profile::Motion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// SampleTimeFine ticks per second.
pub const TICKS_PER_S: u64 = 10_000;

/// Measurement range of the MTi-10 gyroscope, rad/s (±450 °/s).
pub const GYR_RANGE: f64 = 450.0 * std::f64::consts::PI / 180.0;
/// Measurement range of the MTi-10 accelerometer, m/s² (±200 m/s²).
pub const ACC_RANGE: f64 = 200.0;

/// What the simulator needs to run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// Sample rate, Hz (1–2000).
    pub rate_hz: f64,
    /// Seed of every random draw.
    pub seed: u64,
    /// The motion.
    pub profile: Profile,
    /// The sensor's error levels.
    pub noise: NoiseConfig,
}

/// One simulated sample: what the device reports and what was really there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSample {
    /// Sample index from 0.
    pub index: u64,
    /// Device time since the start, s.
    pub t_s: f64,
    /// PacketCounter as the device sends it (16 bits, wraps).
    pub packet_counter: u16,
    /// SampleTimeFine as the device sends it (32 bits, wraps).
    pub sample_time_fine: u32,
    /// Measured rate of turn, rad/s.
    pub gyr: [f64; 3],
    /// Measured acceleration (specific force), m/s².
    pub acc: [f64; 3],
    /// Measured magnetic field, a.u.
    pub mag: [f64; 3],
    /// Measured temperature, °C.
    pub temperature: f64,
    /// StatusWord: self-test ok, plus clipping bits 8–13 (acc x,y,z, gyr x,y,z).
    pub status_word: u32,
    /// The noiseless signal.
    pub truth: Truth,
    /// The constant turn-on bias of this run (gyr x, y, z, acc x, y, z): calibration removes
    /// it, filtering does not, so scoring counts it as part of the truth.
    pub turn_on_bias: [f64; 6],
}

impl SimSample {
    /// The reference a filter is scored against: truth plus the turn-on bias, gyr then acc.
    pub fn scoring_truth(&self) -> ([f64; 3], [f64; 3]) {
        let b = &self.turn_on_bias;
        (
            [
                self.truth.gyr[0] + b[0],
                self.truth.gyr[1] + b[1],
                self.truth.gyr[2] + b[2],
            ],
            [
                self.truth.acc[0] + b[3],
                self.truth.acc[1] + b[4],
                self.truth.acc[2] + b[5],
            ],
        )
    }
}

/// The simulated sensor.
pub struct Simulator {
    rate_hz: f64,
    index: u64,
    stf0: u32,
    motion: Motion,
    errors: SensorErrors,
}

impl Simulator {
    /// A simulator at the start of its run.
    pub fn new(config: &SimConfig) -> Self {
        let mut profile_rng = ChaCha8Rng::seed_from_u64(config.seed);
        profile_rng.set_stream(1);
        let mut noise_rng = ChaCha8Rng::seed_from_u64(config.seed);
        noise_rng.set_stream(2);
        let stf0 = (config.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as u32;
        Self {
            rate_hz: config.rate_hz,
            index: 0,
            stf0,
            motion: Motion::new(config.profile, config.rate_hz, profile_rng),
            errors: SensorErrors::new(&config.noise, config.rate_hz, noise_rng),
        }
    }

    /// The sample rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Produces the next sample.
    pub fn next_sample(&mut self) -> SimSample {
        let index = self.index;
        self.index += 1;
        let t_s = index as f64 / self.rate_hz;
        let truth = self.motion.step(t_s);
        let m = self.errors.measure(&truth);
        let ticks = (index as f64 * TICKS_PER_S as f64 / self.rate_hz).round() as u64;
        let mut status_word = 1; // self-test passed
        let clip = |v: f64, range: f64, bit: u32, sw: &mut u32| {
            if v.abs() > range {
                *sw |= 1 << bit;
                v.clamp(-range, range)
            } else {
                v
            }
        };
        let mut acc = [0.0; 3];
        let mut gyr = [0.0; 3];
        for i in 0..3 {
            acc[i] = clip(m.acc[i], ACC_RANGE, 8 + i as u32, &mut status_word);
            gyr[i] = clip(m.gyr[i], GYR_RANGE, 11 + i as u32, &mut status_word);
        }
        SimSample {
            index,
            t_s,
            packet_counter: index as u16,
            sample_time_fine: self.stf0.wrapping_add(ticks as u32),
            gyr,
            acc,
            mag: m.mag,
            temperature: m.temperature,
            status_word,
            truth,
            turn_on_bias: self.errors.turn_on_bias(),
        }
    }
}

impl Iterator for Simulator {
    type Item = SimSample;

    fn next(&mut self) -> Option<SimSample> {
        Some(self.next_sample())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(profile: Profile, seed: u64) -> SimConfig {
        SimConfig {
            rate_hz: 100.0,
            seed,
            profile,
            noise: NoiseConfig::default(),
        }
    }

    #[test]
    fn same_seed_same_samples_other_seed_other_samples() {
        let a: Vec<_> = Simulator::new(&config(Profile::Drone, 7))
            .take(500)
            .collect();
        let b: Vec<_> = Simulator::new(&config(Profile::Drone, 7))
            .take(500)
            .collect();
        let c: Vec<_> = Simulator::new(&config(Profile::Drone, 8))
            .take(500)
            .collect();
        assert_eq!(a, b);
        assert_ne!(a[499].gyr, c[499].gyr);
    }

    #[test]
    fn static_profile_is_at_rest_with_gravity_on_z() {
        let samples: Vec<_> = Simulator::new(&config(Profile::Static, 1))
            .take(6000)
            .collect();
        let n = samples.len() as f64;
        let mean = |f: &dyn Fn(&SimSample) -> f64| samples.iter().map(f).sum::<f64>() / n;
        assert!((mean(&|s| s.acc[2]) - 9.81).abs() < 0.2);
        assert!(mean(&|s| s.acc[0]).abs() < 0.2);
        assert!(mean(&|s| s.gyr[2]).abs() < 0.05);
        assert!((samples[100].truth.acc[2] - profile::GRAVITY).abs() < 1e-12);
        // white noise at the configured density: per-sample σ = N·√fs
        let sd = {
            let m = mean(&|s| s.gyr[0]);
            (samples.iter().map(|s| (s.gyr[0] - m).powi(2)).sum::<f64>() / n).sqrt()
        };
        let expected = NoiseConfig::default().gyr.noise_density * 10.0;
        assert!((sd / expected - 1.0).abs() < 0.1, "σ {sd} vs {expected}");
    }

    #[test]
    fn device_clock_ticks_at_10khz_and_counter_wraps() {
        let mut sim = Simulator::new(&SimConfig {
            rate_hz: 400.0,
            ..config(Profile::Static, 3)
        });
        let s: Vec<_> = (&mut sim).take(70_000).collect();
        assert_eq!(
            s[1].sample_time_fine.wrapping_sub(s[0].sample_time_fine),
            25
        );
        assert_eq!(s[65_535].packet_counter, 65_535);
        assert_eq!(s[65_536].packet_counter, 0);
    }
}
