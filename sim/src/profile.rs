//! Motion profiles: the noiseless signal an MTi-10 would measure. The world frame is ENU
//! (z up), the body frame the sensor's; the accelerometer measures specific force
//! f = Rᵀ(a − g), so at rest it reads +9.81 m/s² on z.

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.80665;
/// Earth rotation rate, rad/s.
pub const EARTH_RATE: f64 = 7.292_115e-5;
/// Latitude of the simulated site, degrees (sets the earth-rate components).
pub const LATITUDE_DEG: f64 = 52.0;
/// Inclination of the simulated earth magnetic field, degrees.
pub const MAG_INCLINATION_DEG: f64 = 66.0;
/// Rotor vibration frequency on the drone profile, Hz.
pub const VIBRATION_HZ: f64 = 23.0;
/// Rotor vibration amplitude on the accelerometer, m/s².
pub const VIBRATION_ACC: f64 = 0.02;
/// Rotor vibration amplitude on the gyroscope, rad/s.
pub const VIBRATION_GYR: f64 = 0.002;
/// Length of one cycle of the mixed profile, s (rest, manoeuvres, rest, slow cruise).
pub const MIXED_CYCLE_S: f64 = 600.0;

/// Which motion to simulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// At rest, level, gravity on z.
    #[default]
    Static,
    /// A UAV-like flight: turns, banks, climbs, rotor vibration.
    Drone,
    /// Cycles of 10 min: rest, manoeuvres, rest, slow cruise (2.5 min each).
    Mixed,
    /// Suite: multirotor hover with slow corrections and rotor vibration.
    Hover,
    /// Suite: aggressive multirotor flight with rotor vibration.
    Aggressive,
    /// Suite: pedestrian gait, handheld.
    Gait,
    /// Suite: ground vehicle (turns, speed changes, road vibration).
    Vehicle,
    /// Suite: gimbal / pan–tilt sweeps at constant rates with ramps.
    Gimbal,
    /// Suite: sharp rate steps.
    Steps,
}

impl Profile {
    /// The suite class of a suite profile (`None` for static, drone, mixed).
    fn suite_class(self) -> Option<super::suite::Class> {
        use super::suite::Class;
        Some(match self {
            Profile::Hover => Class::Hover,
            Profile::Aggressive => Class::Aggressive,
            Profile::Gait => Class::Gait,
            Profile::Vehicle => Class::Vehicle,
            Profile::Gimbal => Class::Gimbal,
            Profile::Steps => Class::Steps,
            Profile::Static | Profile::Drone | Profile::Mixed => return None,
        })
    }
}

impl std::str::FromStr for Profile {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "static" => Ok(Profile::Static),
            "drone" | "dynamic" => Ok(Profile::Drone),
            "mixed" => Ok(Profile::Mixed),
            "hover" => Ok(Profile::Hover),
            "aggressive" => Ok(Profile::Aggressive),
            "gait" => Ok(Profile::Gait),
            "vehicle" => Ok(Profile::Vehicle),
            "gimbal" => Ok(Profile::Gimbal),
            "steps" => Ok(Profile::Steps),
            other => Err(format!(
                "unknown profile `{other}`: expected static, drone, mixed, hover, aggressive, gait, vehicle, gimbal or steps"
            )),
        }
    }
}

/// The noiseless signal at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Truth {
    /// Device time, s.
    pub t_s: f64,
    /// True rate of turn in the body frame, rad/s (earth rate included).
    pub gyr: [f64; 3],
    /// True specific force in the body frame, m/s².
    pub acc: [f64; 3],
    /// True magnetic field in the body frame, a.u.
    pub mag: [f64; 3],
    /// True orientation, body to world (w, x, y, z).
    pub quat: [f64; 4],
    /// True temperature, °C.
    pub temperature: f64,
}

/// What the vehicle is asked to do during one manoeuvre segment.
#[derive(Debug, Clone, Copy, Default)]
struct Targets {
    roll: f64,
    pitch: f64,
    yaw_rate: f64,
    climb_acc: f64,
    lateral: [f64; 2],
    vibration: bool,
}

/// The state of a profile being played.
pub struct Motion {
    profile: Profile,
    dt: f64,
    rng: ChaCha8Rng,
    roll: f64,
    pitch: f64,
    yaw: f64,
    yaw_rate: f64,
    climb_acc: f64,
    lateral: [f64; 2],
    targets: Targets,
    segment_end_s: f64,
    /// The suite's motion, for the suite profiles.
    suite: Option<super::suite::SuiteMotion>,
}

const ATTITUDE_TAU_S: f64 = 0.25;
const YAW_TAU_S: f64 = 0.3;
const FORCE_TAU_S: f64 = 0.4;

impl Motion {
    /// Starts a profile sampled at `rate_hz`.
    pub fn new(profile: Profile, rate_hz: f64, rng: ChaCha8Rng) -> Self {
        let suite = profile
            .suite_class()
            .map(|c| super::suite::SuiteMotion::new(c, rate_hz, rng.clone()));
        Self {
            suite,
            profile,
            dt: 1.0 / rate_hz,
            rng,
            roll: 0.0,
            pitch: 0.0,
            yaw: 0.3,
            yaw_rate: 0.0,
            climb_acc: 0.0,
            lateral: [0.0; 2],
            targets: Targets::default(),
            segment_end_s: 0.0,
        }
    }

    fn manoeuvre(&mut self) -> Targets {
        let deg = PI / 180.0;
        let r = &mut self.rng;
        let mut pick = |p: f64, lo: f64, hi: f64| {
            if r.random_bool(p) {
                r.random_range(lo..hi)
            } else {
                0.0
            }
        };
        Targets {
            roll: pick(0.6, -25.0 * deg, 25.0 * deg),
            pitch: pick(0.6, -20.0 * deg, 20.0 * deg),
            yaw_rate: pick(0.6, -60.0 * deg, 60.0 * deg),
            climb_acc: pick(0.5, -2.0, 2.0),
            lateral: [pick(0.5, -0.8, 0.8), pick(0.5, -0.8, 0.8)],
            vibration: true,
        }
    }

    fn cruise() -> Targets {
        let deg = PI / 180.0;
        Targets {
            roll: 3.0 * deg,
            pitch: -4.0 * deg,
            yaw_rate: 5.0 * deg,
            climb_acc: 0.0,
            lateral: [0.1, 0.0],
            vibration: true,
        }
    }

    fn update_targets(&mut self, t_s: f64) {
        match self.profile {
            Profile::Static => self.targets = Targets::default(),
            Profile::Drone => {
                if t_s >= self.segment_end_s {
                    self.targets = self.manoeuvre();
                    self.segment_end_s = t_s + self.rng.random_range(2.0..6.0);
                }
            }
            Profile::Hover
            | Profile::Aggressive
            | Profile::Gait
            | Profile::Vehicle
            | Profile::Gimbal
            | Profile::Steps => {}
            Profile::Mixed => {
                let phase = (t_s % MIXED_CYCLE_S) / MIXED_CYCLE_S;
                if phase < 0.25 || (0.5..0.75).contains(&phase) {
                    self.targets = Targets::default();
                    self.segment_end_s = t_s;
                } else if phase < 0.5 {
                    if t_s >= self.segment_end_s {
                        self.targets = self.manoeuvre();
                        self.segment_end_s = t_s + self.rng.random_range(2.0..6.0);
                    }
                } else {
                    self.targets = Self::cruise();
                }
            }
        }
    }

    /// The truth at device time `t_s`, then advances the state by one sample.
    pub fn step(&mut self, t_s: f64) -> Truth {
        if let Some(s) = self.suite.as_mut() {
            return s.step(t_s);
        }
        self.update_targets(t_s);
        let tg = self.targets;
        let roll_rate = (tg.roll - self.roll) / ATTITUDE_TAU_S;
        let pitch_rate = (tg.pitch - self.pitch) / ATTITUDE_TAU_S;
        let yaw_rate = self.yaw_rate;
        let (sr, cr) = self.roll.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        // Euler (z-y-x) rates to body rates.
        let mut gyr = Vector3::new(
            roll_rate - yaw_rate * sp,
            pitch_rate * cr + yaw_rate * cp * sr,
            -pitch_rate * sr + yaw_rate * cp * cr,
        );
        let q = UnitQuaternion::from_euler_angles(self.roll, self.pitch, self.yaw);
        let lat = LATITUDE_DEG * PI / 180.0;
        let earth = Vector3::new(0.0, EARTH_RATE * lat.cos(), EARTH_RATE * lat.sin());
        gyr += q.inverse_transform_vector(&earth);

        let moving = self.profile != Profile::Static;
        let thrust = if moving {
            (GRAVITY + self.climb_acc) / (cr * cp).max(0.2)
        } else {
            GRAVITY
        };
        let mut acc = if moving {
            Vector3::new(self.lateral[0], self.lateral[1], thrust)
        } else {
            q.inverse_transform_vector(&Vector3::new(0.0, 0.0, GRAVITY))
        };
        if tg.vibration {
            let w = 2.0 * PI * VIBRATION_HZ * t_s;
            acc +=
                Vector3::new(0.5 * (w * 1.3).sin(), 0.5 * (w * 0.9).cos(), w.sin()) * VIBRATION_ACC;
            gyr += Vector3::new(w.cos(), (w * 1.1).sin(), 0.5 * (w * 0.7).sin()) * VIBRATION_GYR;
        }
        let inc = MAG_INCLINATION_DEG * PI / 180.0;
        let mag = q.inverse_transform_vector(&Vector3::new(0.0, inc.cos(), -inc.sin()));
        let qc = q.into_inner().coords; // (x, y, z, w)
        let truth = Truth {
            t_s,
            gyr: [gyr.x, gyr.y, gyr.z],
            acc: [acc.x, acc.y, acc.z],
            mag: [mag.x, mag.y, mag.z],
            quat: [qc.w, qc.x, qc.y, qc.z],
            temperature: 25.0 + 3.0 * (1.0 - (-t_s / 900.0).exp()),
        };

        // advance
        let dt = self.dt;
        self.roll += roll_rate * dt;
        self.pitch += pitch_rate * dt;
        self.yaw = (self.yaw + yaw_rate * dt).rem_euclid(2.0 * PI);
        self.yaw_rate += (tg.yaw_rate - self.yaw_rate) * (dt / YAW_TAU_S).min(1.0);
        self.climb_acc += (tg.climb_acc - self.climb_acc) * (dt / FORCE_TAU_S).min(1.0);
        for i in 0..2 {
            self.lateral[i] += (tg.lateral[i] - self.lateral[i]) * (dt / FORCE_TAU_S).min(1.0);
        }
        truth
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn drone_moves_and_stays_upright() {
        let mut m = Motion::new(Profile::Drone, 100.0, ChaCha8Rng::seed_from_u64(5));
        let mut max_rate: f64 = 0.0;
        for k in 0..60_000 {
            let t = m.step(k as f64 / 100.0);
            max_rate = max_rate.max(t.gyr.iter().fold(0.0_f64, |a, v| a.max(v.abs())));
            assert!(t.acc[2] > 5.0, "thrust stays up: {:?}", t.acc);
            let n = t.quat.iter().map(|v| v * v).sum::<f64>();
            assert!((n - 1.0).abs() < 1e-9);
        }
        assert!(max_rate > 0.5, "manoeuvres reach {max_rate} rad/s");
    }

    #[test]
    fn static_reads_gravity_and_earth_rate() {
        let mut m = Motion::new(Profile::Static, 100.0, ChaCha8Rng::seed_from_u64(5));
        let t = m.step(1.0);
        assert!((t.acc[2] - GRAVITY).abs() < 1e-12 && t.acc[0].abs() < 1e-12);
        let rate = t.gyr.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((rate - EARTH_RATE).abs() < 1e-12);
        let mag = t.mag.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((mag - 1.0).abs() < 1e-12);
    }

    #[test]
    fn mixed_rests_in_its_first_quarter() {
        let mut m = Motion::new(Profile::Mixed, 100.0, ChaCha8Rng::seed_from_u64(2));
        for k in 0..14_000 {
            let t = m.step(k as f64 / 100.0);
            assert!(t.gyr.iter().all(|v| v.abs() < 1e-4), "at {k}: {:?}", t.gyr);
        }
    }
}
