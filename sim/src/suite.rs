//! The motion classes of the scenario suite (`mti eval --suite`): physically plausible
//! platforms with continuous rates, bounded angular acceleration and vibration at the
//! amplitudes and frequencies of the platform.
//!
//! Each class produces the body rate ω and the world-frame linear acceleration of the sensor;
//! the attitude is integrated from ω, so the specific force carries gravity as the body is
//! tilted. Vibration (rotors, road, heel strikes, motors) is added in the body frame and is
//! part of the truth. The device reports the mean over its output interval (the MTi's
//! strapdown integration), so a vibration line of frequency f enters the sample as its
//! interval mean, amplitude × sinc(f/f_s): at 100 Hz a 95 Hz rotor line is almost gone, at
//! 1000 Hz it is all there.

use super::profile::{EARTH_RATE, GRAVITY, LATITUDE_DEG, MAG_INCLINATION_DEG, Truth};
use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// A suite motion class (rest is `Profile::Static`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    /// Multirotor hover: slow attitude corrections, rotor vibration near 95 Hz.
    Hover,
    /// Aggressive multirotor flight: rates to ±3 rad/s at ≤ 30 rad/s², throttle-dependent
    /// rotor vibration 60–180 Hz.
    Aggressive,
    /// Pedestrian gait, handheld: step harmonics near 1.9 Hz, heel strikes, hand tremor.
    Gait,
    /// Ground vehicle: turns and speed changes, body, wheel-hop, engine and road vibration.
    Vehicle,
    /// Gimbal / pan–tilt: constant-rate sweeps with ramps (≤ 2 rad/s²), dwells.
    Gimbal,
    /// Sharp rate steps: up to ±2.5 rad/s reached within about 12 ms (200 rad/s²).
    Steps,
}

/// One sinusoid of a vibration or a smooth random motion, per axis.
#[derive(Debug, Clone, Copy)]
struct Line {
    freq_hz: f64,
    phase: f64,
    amp: [f64; 3],
}

impl Line {
    /// The interval mean over (t − dt, t] of amp·sin(2πf t + φ).
    fn mean_over(&self, t: f64, dt: f64) -> [f64; 3] {
        let w = 2.0 * PI * self.freq_hz;
        let x = PI * self.freq_hz * dt;
        let sinc = if x.abs() < 1e-9 { 1.0 } else { x.sin() / x };
        let s = (w * (t - 0.5 * dt) + self.phase).sin() * sinc;
        self.amp.map(|a| a * s)
    }

    /// Point value amp·sin(2πf t + φ).
    fn at(&self, t: f64) -> [f64; 3] {
        let s = (2.0 * PI * self.freq_hz * t + self.phase).sin();
        self.amp.map(|a| a * s)
    }
}

/// A rate that slews towards a target at bounded acceleration (continuous, ramps).
#[derive(Debug, Clone, Copy, Default)]
struct Slew {
    value: f64,
    target: f64,
}

impl Slew {
    fn step(&mut self, max_rate_of_change: f64, dt: f64) {
        let d = self.target - self.value;
        let lim = max_rate_of_change * dt;
        self.value += d.clamp(-lim, lim);
    }
}

/// The state of a suite motion being played.
pub struct SuiteMotion {
    class: Class,
    dt: f64,
    rng: ChaCha8Rng,
    att: UnitQuaternion<f64>,
    /// Smooth random motion: rate lines (body) and acceleration lines (world).
    rate_lines: Vec<Line>,
    acc_lines: Vec<Line>,
    /// Vibration lines (body), interval-averaged; `gyr_vib` on ω, `acc_vib` on f.
    gyr_vib: Vec<Line>,
    acc_vib: Vec<Line>,
    /// Slewed body rates (x, y, z) and world accelerations (forward, lateral, up).
    rate: [Slew; 3],
    lin: [Slew; 3],
    segment_end_s: f64,
    /// Vehicle speed, m/s; rotor phase, rad; rotor frequency, Hz.
    speed: f64,
    rotor_phase: f64,
    rotor_hz: f64,
    /// Time of the next heel strike, s (gait).
    next_strike_s: f64,
    last_strike_s: f64,
    strike_sign: f64,
}

fn lines(rng: &mut ChaCha8Rng, n: usize, f: (f64, f64), amp: [f64; 3]) -> Vec<Line> {
    (0..n)
        .map(|_| {
            let scale = rng.random_range(0.5..1.0);
            Line {
                freq_hz: rng.random_range(f.0..f.1),
                phase: rng.random_range(0.0..2.0 * PI),
                amp: amp.map(|a| a * scale * rng.random_range(0.5..1.0)),
            }
        })
        .collect()
}

fn line(f: f64, phase: f64, amp: [f64; 3]) -> Line {
    Line {
        freq_hz: f,
        phase,
        amp,
    }
}

fn add(a: &mut Vector3<f64>, v: [f64; 3]) {
    a.x += v[0];
    a.y += v[1];
    a.z += v[2];
}

impl SuiteMotion {
    /// Starts a class sampled at `rate_hz`, drawing from `rng`.
    pub fn new(class: Class, rate_hz: f64, mut rng: ChaCha8Rng) -> Self {
        let r = &mut rng;
        let (mut rate_lines, mut acc_lines, mut gyr_vib, mut acc_vib) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        match class {
            Class::Hover => {
                // attitude corrections of a few degrees, 0.05–0.5 Hz
                rate_lines = lines(r, 4, (0.05, 0.5), [0.06, 0.06, 0.04]);
                acc_lines = lines(r, 3, (0.05, 0.4), [0.3, 0.3, 0.2]);
                let f = r.random_range(90.0..100.0);
                gyr_vib = vec![
                    line(f, r.random_range(0.0..6.3), [0.010, 0.010, 0.004]),
                    line(2.0 * f, r.random_range(0.0..6.3), [0.004, 0.004, 0.002]),
                ];
                acc_vib = vec![
                    line(f, r.random_range(0.0..6.3), [0.15, 0.15, 0.3]),
                    line(2.0 * f, r.random_range(0.0..6.3), [0.05, 0.05, 0.1]),
                ];
            }
            Class::Aggressive => {
                // rotor lines are frequency-modulated: built per sample
                acc_lines = lines(r, 3, (0.1, 1.0), [1.0, 1.0, 0.8]);
            }
            Class::Gait => {
                let f = r.random_range(1.75..2.05);
                let ph = r.random_range(0.0..6.3);
                // trunk/hand motion at the step frequency and its harmonics (world accel:
                // forward, lateral, vertical; body rates: roll, pitch, yaw)
                acc_lines = vec![
                    line(f, ph, [0.9, 0.0, 2.0]),
                    line(2.0 * f, ph + 0.7, [0.3, 0.0, 0.8]),
                    line(3.0 * f, ph + 1.9, [0.1, 0.0, 0.3]),
                    line(0.5 * f, ph + 0.3, [0.0, 0.6, 0.0]),
                ];
                rate_lines = vec![
                    line(0.5 * f, ph, [0.20, 0.0, 0.15]),
                    line(f, ph + 0.4, [0.05, 0.30, 0.0]),
                    line(2.0 * f, ph + 1.1, [0.02, 0.08, 0.02]),
                ];
                // hand tremor 8–11 Hz
                gyr_vib = lines(r, 2, (8.0, 11.0), [0.02, 0.02, 0.015]);
                acc_vib = lines(r, 2, (8.0, 11.0), [0.05, 0.05, 0.05]);
            }
            Class::Vehicle => {
                // body heave/pitch 1–2 Hz, wheel hop 11–14 Hz, engine 28–40 Hz, road 5–25 Hz
                gyr_vib = vec![
                    line(r.random_range(1.2..1.8), 0.3, [0.01, 0.02, 0.003]),
                    line(r.random_range(11.0..14.0), 1.1, [0.008, 0.008, 0.003]),
                    line(r.random_range(28.0..40.0), 2.0, [0.004, 0.004, 0.004]),
                ];
                gyr_vib.extend(lines(r, 4, (5.0, 25.0), [0.004, 0.004, 0.002]));
                acc_vib = vec![
                    line(r.random_range(1.0..1.5), 0.9, [0.05, 0.05, 0.3]),
                    line(r.random_range(11.0..14.0), 0.2, [0.1, 0.1, 0.4]),
                    line(r.random_range(28.0..40.0), 1.7, [0.1, 0.1, 0.15]),
                ];
                acc_vib.extend(lines(r, 4, (5.0, 25.0), [0.08, 0.08, 0.15]));
                rate_lines = Vec::new();
            }
            Class::Gimbal => {
                // motor cogging, tiny
                gyr_vib = vec![line(r.random_range(40.0..60.0), 0.0, [0.001; 3])];
                acc_vib = vec![line(r.random_range(40.0..60.0), 0.0, [0.005; 3])];
            }
            Class::Steps => {}
        }
        let speed = if class == Class::Vehicle { 10.0 } else { 0.0 };
        Self {
            class,
            dt: 1.0 / rate_hz,
            rng,
            att: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
            rate_lines,
            acc_lines,
            gyr_vib,
            acc_vib,
            rate: [Slew::default(); 3],
            lin: [Slew::default(); 3],
            segment_end_s: 0.0,
            speed,
            rotor_phase: 0.0,
            rotor_hz: 110.0,
            next_strike_s: 0.3,
            last_strike_s: -1.0,
            strike_sign: 1.0,
        }
    }

    /// New slew targets at segment boundaries.
    fn update_targets(&mut self, t_s: f64) {
        if t_s < self.segment_end_s {
            return;
        }
        let (roll, pitch, _) = self.att.euler_angles();
        let r = &mut self.rng;
        let (len, targets): ((f64, f64), [f64; 3]) = match self.class {
            // flips are not part of it: the roll and pitch rates steer back towards level
            Class::Aggressive => (
                (0.2, 0.8),
                [
                    (r.random_range(-3.0..3.0) - 4.0 * roll).clamp(-3.0, 3.0),
                    (r.random_range(-3.0..3.0) - 4.0 * pitch).clamp(-3.0, 3.0),
                    r.random_range(-2.0..2.0),
                ],
            ),
            Class::Vehicle => {
                let turn = if r.random_bool(0.5) {
                    r.random_range(0.15..0.5) * if r.random_bool(0.5) { 1.0 } else { -1.0 }
                } else {
                    0.0
                };
                self.lin[0].target = r.random_range(-2.0..2.0);
                ((3.0, 10.0), [0.0, 0.0, turn])
            }
            Class::Gimbal => {
                let mut pick = || {
                    if r.random_bool(0.3) {
                        0.0
                    } else {
                        r.random_range(0.1..1.0) * if r.random_bool(0.5) { 1.0 } else { -1.0 }
                    }
                };
                ((2.0, 8.0), [0.0, 0.5 * pick(), pick()])
            }
            Class::Steps => {
                let mut pick = || {
                    if r.random_bool(0.3) {
                        0.0
                    } else {
                        r.random_range(-2.5..2.5)
                    }
                };
                ((1.0, 4.0), [pick(), pick(), pick()])
            }
            Class::Gait => ((5.0, 15.0), [0.0, 0.0, r.random_range(-0.3..0.3)]),
            Class::Hover => ((5.0, 15.0), [0.0, 0.0, 0.0]),
        };
        for (s, v) in self.rate.iter_mut().zip(targets) {
            s.target = v;
        }
        self.segment_end_s = t_s + r.random_range(len.0..len.1);
    }

    /// The truth at device time `t_s`, then advances the state by one sample.
    pub fn step(&mut self, t_s: f64) -> Truth {
        self.update_targets(t_s);
        let dt = self.dt;
        // angular acceleration limits of the slewed rates, rad/s²
        let max_acc = match self.class {
            Class::Aggressive => 30.0,
            Class::Vehicle => 0.3,
            Class::Gimbal => 2.0,
            Class::Steps => 200.0,
            Class::Gait | Class::Hover => 0.2,
        };
        let mut omega = Vector3::new(self.rate[0].value, self.rate[1].value, self.rate[2].value);
        for l in &self.rate_lines {
            add(&mut omega, l.at(t_s));
        }
        // world linear acceleration (forward, lateral, up) in the heading frame
        let mut lin = Vector3::new(self.lin[0].value, self.lin[1].value, self.lin[2].value);
        for l in &self.acc_lines {
            add(&mut lin, l.at(t_s));
        }
        if self.class == Class::Vehicle {
            // centripetal: v·ψ̇ to the side
            lin.y += self.speed * self.rate[2].value;
        }
        // rotate the platform's own (forward, lateral, up) into the world by the heading
        let (_, _, yaw) = self.att.euler_angles();
        let (sy, cy) = yaw.sin_cos();
        let world = Vector3::new(cy * lin.x - sy * lin.y, sy * lin.x + cy * lin.y, lin.z);
        let mut acc = self
            .att
            .inverse_transform_vector(&(world + Vector3::new(0.0, 0.0, GRAVITY)));
        let lat = LATITUDE_DEG * PI / 180.0;
        let earth = Vector3::new(0.0, EARTH_RATE * lat.cos(), EARTH_RATE * lat.sin());
        let mut gyr = omega + self.att.inverse_transform_vector(&earth);

        // vibration, interval means
        for l in &self.gyr_vib {
            add(&mut gyr, l.mean_over(t_s, dt));
        }
        for l in &self.acc_vib {
            add(&mut acc, l.mean_over(t_s, dt));
        }
        match self.class {
            Class::Aggressive => {
                // rotor speed follows the commanded agility: 60–180 Hz
                let demand = self.rate.iter().map(|s| s.target.abs()).sum::<f64>() / 8.0;
                let f_target = 60.0 + 120.0 * demand.min(1.0);
                self.rotor_hz += (f_target - self.rotor_hz) * (dt / 0.2).min(1.0);
                for (h, ga, aa) in [(1.0, 0.05, 1.0), (2.0, 0.02, 0.4)] {
                    let l = |amp: [f64; 3]| Line {
                        freq_hz: h * self.rotor_hz,
                        phase: h * self.rotor_phase,
                        amp,
                    };
                    // phase is carried in rotor_phase; evaluate at t = 0 offset
                    add(&mut gyr, l([ga, ga, 0.5 * ga]).mean_over(0.0, dt));
                    add(&mut acc, l([0.5 * aa, 0.5 * aa, aa]).mean_over(0.0, dt));
                }
                self.rotor_phase =
                    (self.rotor_phase + 2.0 * PI * self.rotor_hz * dt).rem_euclid(2.0 * PI);
            }
            Class::Gait => {
                // heel strike: a 25 Hz oscillation decaying in 30 ms, alternating feet
                if t_s >= self.next_strike_s {
                    self.last_strike_s = t_s;
                    self.strike_sign = -self.strike_sign;
                    self.next_strike_s = t_s + self.rng.random_range(0.5..0.56);
                }
                let age = t_s - self.last_strike_s;
                if (0.0..0.2).contains(&age) {
                    let e = (-age / 0.03).exp() * (2.0 * PI * 25.0 * age).sin();
                    acc += Vector3::new(0.8, 0.5 * self.strike_sign, 3.0) * e;
                    gyr += Vector3::new(0.1 * self.strike_sign, 0.08, 0.03) * e;
                }
            }
            Class::Vehicle => {}
            _ => {}
        }

        let inc = MAG_INCLINATION_DEG * PI / 180.0;
        let mag = self
            .att
            .inverse_transform_vector(&Vector3::new(0.0, inc.cos(), -inc.sin()));
        let qc = self.att.into_inner().coords;
        let truth = Truth {
            t_s,
            gyr: [gyr.x, gyr.y, gyr.z],
            acc: [acc.x, acc.y, acc.z],
            mag: [mag.x, mag.y, mag.z],
            quat: [qc.w, qc.x, qc.y, qc.z],
            temperature: 25.0 + 3.0 * (1.0 - (-t_s / 900.0).exp()),
        };

        // advance
        self.att *= UnitQuaternion::from_scaled_axis(omega * dt);
        // keep a ground vehicle, a walker and a hovering drone roughly level: the slow lines
        // are zero-mean, but their integral drifts; pull roll and pitch back gently
        if matches!(
            self.class,
            Class::Vehicle | Class::Gait | Class::Hover | Class::Aggressive
        ) {
            let (roll, pitch, yaw) = self.att.euler_angles();
            let k = (dt / 3.0).min(1.0);
            self.att = UnitQuaternion::from_euler_angles(roll * (1.0 - k), pitch * (1.0 - k), yaw);
        }
        for s in &mut self.rate {
            s.step(max_acc, dt);
        }
        for s in &mut self.lin {
            s.step(2.0, dt); // jerk ≤ 2 m/s³
        }
        if self.class == Class::Vehicle {
            self.speed = (self.speed + self.lin[0].value * dt).clamp(0.0, 25.0);
            if self.speed <= 0.0 || self.speed >= 25.0 {
                self.lin[0].target = -self.lin[0].target;
            }
        }
        truth
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn run(class: Class, rate: f64, secs: f64) -> Vec<Truth> {
        let mut m = SuiteMotion::new(class, rate, ChaCha8Rng::seed_from_u64(3));
        (0..(secs * rate) as usize)
            .map(|k| m.step(k as f64 / rate))
            .collect()
    }

    #[test]
    fn every_class_moves_with_bounded_angular_acceleration_and_stays_finite() {
        let all = [
            Class::Hover,
            Class::Aggressive,
            Class::Gait,
            Class::Vehicle,
            Class::Gimbal,
            Class::Steps,
        ];
        for class in all {
            let rate = 1000.0;
            let t = run(class, rate, 60.0);
            let mut max_rate: f64 = 0.0;
            for w in t.windows(2) {
                for i in 0..3 {
                    assert!(w[1].gyr[i].is_finite() && w[1].acc[i].is_finite());
                    max_rate = max_rate.max(w[1].gyr[i].abs());
                }
            }
            assert!(max_rate > 0.02, "{class:?} moves: {max_rate}");
            assert!(max_rate < 6.0, "{class:?} plausible: {max_rate}");
            // gravity stays mostly on z for the level-keeping platforms
            let mean_z = t.iter().map(|s| s.acc[2]).sum::<f64>() / t.len() as f64;
            if class != Class::Gimbal && class != Class::Steps {
                assert!(mean_z > 7.0, "{class:?} upright: {mean_z}");
            }
        }
    }

    #[test]
    fn rotor_vibration_is_the_interval_mean() {
        // the hover's ~95 Hz line: nearly gone at 100 Hz, present at 1000 Hz
        let hf = |rate: f64| {
            let t = run(Class::Hover, rate, 20.0);
            // second difference removes the slow motion, leaves the vibration
            let d: Vec<f64> = t
                .windows(3)
                .map(|w| w[2].acc[2] - 2.0 * w[1].acc[2] + w[0].acc[2])
                .collect();
            (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt()
        };
        let (slow, fast) = (hf(100.0), hf(1000.0));
        assert!(fast > 0.05, "1000 Hz carries the rotor line: {fast}");
        assert!(
            slow < 0.3 * fast,
            "100 Hz mostly averages it out: {slow} vs {fast}"
        );
    }
}
