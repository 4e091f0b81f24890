//! Unit conversions of the noise terms. The module works in SI units (the signal's unit u is
//! rad/s for gyroscopes, m/s² for accelerometers); data sheets use the units below.

use std::f64::consts::PI;

/// Standard gravity g₀, m/s² (the g of µg).
pub const STANDARD_GRAVITY: f64 = 9.80665;

const DEG_PER_RAD: f64 = 180.0 / PI;

/// Angle random walk: rad/s/√Hz (= rad/√s) → °/√h.
pub fn arw_to_deg_per_rt_h(rad_s_per_rt_hz: f64) -> f64 {
    rad_s_per_rt_hz * DEG_PER_RAD * 60.0
}

/// Angle random walk: °/√h → rad/s/√Hz.
pub fn arw_from_deg_per_rt_h(deg_per_rt_h: f64) -> f64 {
    deg_per_rt_h / (DEG_PER_RAD * 60.0)
}

/// Rate: rad/s → °/h (gyroscope bias instability).
pub fn rad_s_to_deg_per_h(rad_s: f64) -> f64 {
    rad_s * DEG_PER_RAD * 3600.0
}

/// Rate: °/h → rad/s.
pub fn deg_per_h_to_rad_s(deg_per_h: f64) -> f64 {
    deg_per_h / (DEG_PER_RAD * 3600.0)
}

/// Rate: rad/s → °/s.
pub fn rad_s_to_deg_s(rad_s: f64) -> f64 {
    rad_s * DEG_PER_RAD
}

/// Gyroscope rate random walk: rad/s/√s → °/h/√h.
pub fn rrw_to_deg_per_h_rt_h(rad_s_per_rt_s: f64) -> f64 {
    rad_s_per_rt_s * DEG_PER_RAD * 3600.0 * 60.0
}

/// Velocity random walk: m/s²/√Hz → µg/√Hz.
pub fn vrw_to_ug_per_rt_hz(m_s2_per_rt_hz: f64) -> f64 {
    m_s2_per_rt_hz / STANDARD_GRAVITY * 1e6
}

/// Velocity random walk: m/s²/√Hz (= m/s/√s) → m/s/√h.
pub fn vrw_to_m_s_per_rt_h(m_s2_per_rt_hz: f64) -> f64 {
    m_s2_per_rt_hz * 60.0
}

/// Acceleration: m/s² → µg (accelerometer bias instability).
pub fn m_s2_to_ug(m_s2: f64) -> f64 {
    m_s2 / STANDARD_GRAVITY * 1e6
}

/// Acceleration: µg → m/s².
pub fn ug_to_m_s2(ug: f64) -> f64 {
    ug * 1e-6 * STANDARD_GRAVITY
}

/// Accelerometer rate random walk: m/s²/√s → µg/√s.
pub fn acc_rrw_to_ug_per_rt_s(m_s2_per_rt_s: f64) -> f64 {
    m_s2_per_rt_s / STANDARD_GRAVITY * 1e6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_trip_and_match_known_values() {
        // 0.03 °/s/√Hz = 1.8 °/√h
        let n = 0.03f64.to_radians();
        assert!((arw_to_deg_per_rt_h(n) - 1.8).abs() < 1e-12);
        assert!((arw_from_deg_per_rt_h(1.8) - n).abs() < 1e-15);
        assert!((rad_s_to_deg_per_h(deg_per_h_to_rad_s(18.0)) - 18.0).abs() < 1e-12);
        assert!((vrw_to_ug_per_rt_hz(80e-6 * STANDARD_GRAVITY) - 80.0).abs() < 1e-9);
        assert!((m_s2_to_ug(ug_to_m_s2(40.0)) - 40.0).abs() < 1e-9);
        assert!((rad_s_to_deg_s(PI) - 180.0).abs() < 1e-12);
    }
}
