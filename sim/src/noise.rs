//! The sensor's error model, per axis: white noise, bias instability (a first-order
//! Gauss–Markov process), rate random walk and a constant turn-on bias.

use super::profile::Truth;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// The error levels of one triad (gyroscope or accelerometer). Units are those of the signal
/// `u` (rad/s or m/s²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TriadNoise {
    /// White-noise density N, u/√Hz (angle / velocity random walk). Per-sample σ = N·√f_s.
    pub noise_density: f64,
    /// Bias instability B, u: the Gauss–Markov bias is scaled so that the Allan deviation's
    /// flat part reads 0.664·B (IEEE Std 952), so `mti allan` recovers B.
    pub bias_instability: f64,
    /// Correlation time of the Gauss–Markov bias, s.
    pub bias_corr_time_s: f64,
    /// Rate random walk K, u/√s (u·s⁻¹/√Hz).
    pub rate_random_walk: f64,
    /// Standard deviation of the constant turn-on bias drawn at start, u.
    pub turn_on_bias: f64,
}

impl TriadNoise {
    /// MTi-10-like gyroscope: 0.03 °/s/√Hz, 18 °/h, 60 s, 3e-6 rad/s/√s, 0.2 °/s.
    pub const MTI10_GYR: TriadNoise = TriadNoise {
        noise_density: 0.03 * std::f64::consts::PI / 180.0,
        bias_instability: 18.0 / 3600.0 * std::f64::consts::PI / 180.0,
        bias_corr_time_s: 60.0,
        rate_random_walk: 3.0e-6,
        turn_on_bias: 0.2 * std::f64::consts::PI / 180.0,
    };
    /// MTi-10-like accelerometer: 80 µg/√Hz, 40 µg, 60 s, 2e-5 m/s²/√s, 2 mg.
    pub const MTI10_ACC: TriadNoise = TriadNoise {
        noise_density: 80e-6 * 9.80665,
        bias_instability: 40e-6 * 9.80665,
        bias_corr_time_s: 60.0,
        rate_random_walk: 2.0e-5,
        turn_on_bias: 2e-3 * 9.80665,
    };
    /// No error at all.
    pub const NONE: TriadNoise = TriadNoise {
        noise_density: 0.0,
        bias_instability: 0.0,
        bias_corr_time_s: 60.0,
        rate_random_walk: 0.0,
        turn_on_bias: 0.0,
    };
}

impl Default for TriadNoise {
    fn default() -> Self {
        Self::MTI10_GYR
    }
}

/// Every error level of the simulated sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Gyroscope errors (rad/s units).
    pub gyr: TriadNoise,
    /// Accelerometer errors (m/s² units).
    pub acc: TriadNoise,
    /// Magnetometer white-noise density, a.u./√Hz.
    pub mag_noise_density: f64,
    /// Temperature noise, °C per sample.
    pub temperature_noise: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            gyr: TriadNoise::MTI10_GYR,
            acc: TriadNoise::MTI10_ACC,
            mag_noise_density: 1e-3,
            temperature_noise: 0.02,
        }
    }
}

/// The largest Allan deviation of a unit-variance first-order Gauss–Markov process, over τ
/// (≈ 0.6175, reached near τ = 1.89·T). Computed from the closed form
/// AVAR(τ) = (2σ²T/τ)·[1 − T/(2τ)·(3 − 4e^(−τ/T) + e^(−2τ/T))].
pub fn gauss_markov_adev_peak() -> f64 {
    (1..4000)
        .map(|i| {
            let x = i as f64 * 0.005; // τ/T
            let avar = (2.0 / x) * (1.0 - (3.0 - 4.0 * (-x).exp() + (-2.0 * x).exp()) / (2.0 * x));
            avar.max(0.0).sqrt()
        })
        .fold(0.0, f64::max)
}

/// The running error state of one axis.
#[derive(Debug, Clone, Copy)]
struct AxisErrors {
    white_sd: f64,
    gm_phi: f64,
    gm_drive_sd: f64,
    gm: f64,
    rrw_sd: f64,
    rrw: f64,
    turn_on: f64,
}

impl AxisErrors {
    fn new(n: &TriadNoise, rate_hz: f64, gm_peak: f64, rng: &mut ChaCha8Rng) -> Self {
        let dt = 1.0 / rate_hz;
        let gm_sd = n.bias_instability * 0.664 / gm_peak;
        let gm_phi = if n.bias_corr_time_s > 0.0 {
            (-dt / n.bias_corr_time_s).exp()
        } else {
            0.0
        };
        let z: f64 = rng.sample(StandardNormal);
        let t: f64 = rng.sample(StandardNormal);
        Self {
            white_sd: n.noise_density * rate_hz.sqrt(),
            gm_phi,
            gm_drive_sd: gm_sd * (1.0 - gm_phi * gm_phi).sqrt(),
            gm: gm_sd * z,
            rrw_sd: n.rate_random_walk * dt.sqrt(),
            rrw: 0.0,
            turn_on: n.turn_on_bias * t,
        }
    }

    fn error(&mut self, rng: &mut ChaCha8Rng) -> f64 {
        let w: f64 = rng.sample(StandardNormal);
        let g: f64 = rng.sample(StandardNormal);
        let r: f64 = rng.sample(StandardNormal);
        let e = self.turn_on + self.gm + self.rrw + self.white_sd * w;
        self.gm = self.gm_phi * self.gm + self.gm_drive_sd * g;
        self.rrw += self.rrw_sd * r;
        e
    }
}

/// What the simulated sensor measures for one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Rate of turn, rad/s.
    pub gyr: [f64; 3],
    /// Specific force, m/s².
    pub acc: [f64; 3],
    /// Magnetic field, a.u.
    pub mag: [f64; 3],
    /// Temperature, °C.
    pub temperature: f64,
}

/// The error processes of all axes.
pub struct SensorErrors {
    axes: [AxisErrors; 6],
    mag_sd: f64,
    temperature_sd: f64,
    rng: ChaCha8Rng,
}

impl SensorErrors {
    /// Starts the error processes (draws the turn-on biases).
    pub fn new(config: &NoiseConfig, rate_hz: f64, mut rng: ChaCha8Rng) -> Self {
        let peak = gauss_markov_adev_peak();
        let axes = std::array::from_fn(|i| {
            let triad = if i < 3 { &config.gyr } else { &config.acc };
            AxisErrors::new(triad, rate_hz, peak, &mut rng)
        });
        Self {
            axes,
            mag_sd: config.mag_noise_density * rate_hz.sqrt(),
            temperature_sd: config.temperature_noise,
            rng,
        }
    }

    /// The turn-on bias per axis (gyr x, y, z, acc x, y, z).
    pub fn turn_on_bias(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.axes[i].turn_on)
    }

    /// Adds one sample's errors to the truth.
    pub fn measure(&mut self, truth: &Truth) -> Measured {
        let mut out = Measured {
            gyr: truth.gyr,
            acc: truth.acc,
            mag: truth.mag,
            temperature: truth.temperature,
        };
        for i in 0..3 {
            out.gyr[i] += self.axes[i].error(&mut self.rng);
            out.acc[i] += self.axes[i + 3].error(&mut self.rng);
            let m: f64 = self.rng.sample(StandardNormal);
            out.mag[i] += self.mag_sd * m;
        }
        let t: f64 = self.rng.sample(StandardNormal);
        out.temperature += self.temperature_sd * t;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_markov_peak_matches_the_known_constant() {
        let p = gauss_markov_adev_peak();
        assert!((p - 0.6175).abs() < 0.002, "{p}");
    }
}
