//! The samples that live in shared memory. Both types are `#[repr(C)]`, `Copy`, free of
//! pointers and padding, and carry a versioned iceoryx2 type name: a process built against a
//! different layout fails to open the service instead of misreading it.

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// One calibrated sample as the driver read it from the device (or the simulator, or a
/// recording). Units: nanoseconds, m/s², rad/s, arbitrary magnetometer units (≈1 = earth
/// field), °C.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[type_name("mti.RawImuSample.v1")]
#[repr(C)]
pub struct RawImuSample {
    /// +1 per published sample, from 0 in each driver session.
    pub seq: u64,
    /// Random per driver start, so consumers see restarts.
    pub session: u64,
    /// The device PacketCounter, unwrapped from 16 to 64 bits.
    pub packet_counter: u64,
    /// The device SampleTimeFine (10 kHz ticks), unwrapped from 32 to 64 bits.
    pub sample_time_fine: u64,
    /// Measurement instant on the host `CLOCK_MONOTONIC`, ns, from the device clock mapped
    /// onto the host's (free of USB burst jitter).
    pub stamp_ns: u64,
    /// When the frame's last byte was parsed, `CLOCK_MONOTONIC` ns.
    pub recv_ns: u64,
    /// When the driver handed the sample to shared memory, `CLOCK_MONOTONIC` ns.
    pub publish_ns: u64,
    /// Bit set of the fields that hold data: see [`crate::flags::present`].
    pub present: u32,
    /// The device StatusWord (bit 0 self-test, 1 filter valid, 8–16 clipping flags).
    pub status_word: u32,
    /// Acceleration in the sensor frame, gravity included, m/s² (x, y, z).
    pub acc: [f64; 3],
    /// Rate of turn in the sensor frame, rad/s (x, y, z).
    pub gyr: [f64; 3],
    /// Magnetic field in the sensor frame, a.u. (x, y, z).
    pub mag: [f64; 3],
    /// Orientation quaternion (w, x, y, z); MTi-20/30 only.
    pub quat: [f64; 4],
    /// Sensor temperature, °C.
    pub temperature: f64,
}

/// One filtered sample, published by the filter service for every raw sample it processed.
/// Units as in [`RawImuSample`]; `alpha` is dimensionless, `r_hat` is in (rad/s)² for the gyro
/// axes and (m/s²)² for the accelerometer axes, `noise_std` in rad/s and m/s², `smoothing_tau_s`
/// in seconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ZeroCopySend)]
#[type_name("mti.FilteredImuSample.v2")]
#[repr(C)]
pub struct FilteredImuSample {
    /// `seq` of the raw sample this one came from.
    pub seq: u64,
    /// `session` of the raw sample this one came from.
    pub session: u64,
    /// Measurement instant of the raw sample, `CLOCK_MONOTONIC` ns.
    pub stamp_ns: u64,
    /// When the driver parsed the raw sample's frame, `CLOCK_MONOTONIC` ns.
    pub recv_ns: u64,
    /// When the driver published the raw sample, `CLOCK_MONOTONIC` ns.
    pub raw_publish_ns: u64,
    /// When the filter service published this sample, `CLOCK_MONOTONIC` ns.
    pub publish_ns: u64,
    /// The algorithm that produced `acc` and `gyr`: a code of [`crate::Algorithm`], written as
    /// its name in JSON.
    #[serde(with = "crate::algorithm::as_name")]
    pub algorithm: u32,
    /// What the filter did: see [`crate::flags::filter`].
    pub flags: u32,
    /// `present` of the raw sample.
    pub present: u32,
    /// `status_word` of the raw sample.
    pub status_word: u32,
    /// Filtered acceleration, m/s² (x, y, z).
    pub acc: [f64; 3],
    /// Filtered rate of turn, rad/s (x, y, z).
    pub gyr: [f64; 3],
    /// Magnetic field, passed through, a.u.
    pub mag: [f64; 3],
    /// Temperature, passed through, °C.
    pub temperature: f64,
    /// Adaptive factor α per axis (gyr x, y, z, acc x, y, z), in [α_min, 1]; 1 for
    /// non-adaptive algorithms.
    pub alpha: [f64; 6],
    /// Measurement-noise estimate R̂ per axis (gyr x, y, z, acc x, y, z).
    pub r_hat: [f64; 6],
    /// The measurement noise the filter learned from the data, as a standard deviation per
    /// axis (gyr x, y, z in rad/s, acc x, y, z in m/s²); 0 for `none`.
    pub noise_std: [f64; 6],
    /// Effective smoothing time constant per axis, s: ΔT·(1 − K)/K with K the gain from
    /// measurement to output of the last update, i.e. the time constant (and the lag behind
    /// a ramp) of the first-order smoother y ← y + K(z − y) with that gain; 0 when the output
    /// is the measurement.
    pub smoothing_tau_s: [f64; 6],
}

impl FilteredImuSample {
    /// The fields DESIGN.md requires of a filtered sample, as they appear in JSON.
    pub const DESIGN_FIELDS: [&'static str; 16] = [
        "seq",
        "session",
        "stamp_ns",
        "recv_ns",
        "raw_publish_ns",
        "publish_ns",
        "algorithm",
        "flags",
        "acc",
        "gyr",
        "mag",
        "temperature",
        "alpha",
        "r_hat",
        "noise_std",
        "smoothing_tau_s",
    ];
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Algorithm;

    #[test]
    fn layouts_have_no_padding() {
        // 7 × u64 + 2 × u32 + 14 × f64
        assert_eq!(std::mem::size_of::<RawImuSample>(), 7 * 8 + 2 * 4 + 14 * 8);
        // 6 × u64 + 4 × u32 + 34 × f64
        assert_eq!(
            std::mem::size_of::<FilteredImuSample>(),
            6 * 8 + 4 * 4 + 34 * 8
        );
        assert_eq!(
            std::mem::offset_of!(FilteredImuSample, noise_std),
            6 * 8 + 4 * 4 + 22 * 8
        );
        assert_eq!(
            std::mem::offset_of!(FilteredImuSample, smoothing_tau_s),
            6 * 8 + 4 * 4 + 28 * 8
        );
        assert_eq!(std::mem::align_of::<RawImuSample>(), 8);
    }

    #[test]
    fn type_names_are_versioned() {
        // SAFETY: type_name only returns the static string set by the derive.
        let (raw, filtered) =
            unsafe { (RawImuSample::type_name(), FilteredImuSample::type_name()) };
        assert_eq!(raw, "mti.RawImuSample.v1");
        assert_eq!(filtered, "mti.FilteredImuSample.v2");
    }

    #[test]
    fn json_uses_design_field_names_and_round_trips() {
        let s = FilteredImuSample {
            seq: 7,
            algorithm: Algorithm::Msharkf.code(),
            gyr: [0.1, -0.2, 0.3],
            ..Default::default()
        };
        let v = serde_json::to_value(s).unwrap();
        for key in FilteredImuSample::DESIGN_FIELDS {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        assert_eq!(v["algorithm"], "msharkf");
        let back: FilteredImuSample = serde_json::from_value(v).unwrap();
        assert_eq!(back, s);

        let r = RawImuSample {
            seq: 3,
            acc: [0.0, 0.0, 9.81],
            ..Default::default()
        };
        let text = serde_json::to_string(&r).unwrap();
        let back: RawImuSample = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
    }
}
