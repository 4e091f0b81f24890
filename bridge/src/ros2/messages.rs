//! The CDR payloads of the ROS 2 topics (little-endian XCDR1 with the 4-byte encapsulation
//! header, as rmw_zenoh sends them). `sensor_msgs/msg/Imu` is the project's one encoder,
//! [`mti_recording::imu_cdr`] (also used by recordings); `MagneticField` and
//! `Temperature` are serialized by `cdr-encoding` from serde structs.

use mti_recording::{ImuCovariance, imu_cdr};
use mti_schemas::{FilteredImuSample, RawImuSample};
use serde::Serialize;

/// The encapsulation header of little-endian plain CDR.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// `std_msgs/Header` and `builtin_interfaces/Time` as dependencies in a `ros2msg` schema.
macro_rules! header_deps {
    () => {
        "================================================================================\n\
MSG: std_msgs/Header\n\
builtin_interfaces/Time stamp\n\
string frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\n\
int32 sec\n\
uint32 nanosec\n"
    };
}

/// `sensor_msgs/msg/MagneticField` with its dependencies, in the `ros2msg` schema encoding
/// (as rosbag2 and Foxglove take it).
pub const MAGNETIC_FIELD_MSG: &str = concat!(
    "std_msgs/Header header\n\
geometry_msgs/Vector3 magnetic_field\n\
float64[9] magnetic_field_covariance\n",
    header_deps!(),
    "================================================================================\n\
MSG: geometry_msgs/Vector3\n\
float64 x\n\
float64 y\n\
float64 z\n"
);

/// `sensor_msgs/msg/Temperature` with its dependencies, in the `ros2msg` schema encoding.
pub const TEMPERATURE_MSG: &str = concat!(
    "std_msgs/Header header\n\
float64 temperature\n\
float64 variance\n",
    header_deps!()
);

/// Variances of the messages' covariance diagonals, from the device's noise figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variances {
    /// Angular velocity and linear acceleration, (rad/s)² and (m/s²)².
    pub imu: ImuCovariance,
    /// Magnetic field per axis, T².
    pub mag_t2: f64,
    /// Temperature, °C².
    pub temperature_c2: f64,
}

#[derive(Serialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

#[derive(Serialize)]
struct Header<'a> {
    stamp: Time,
    frame_id: &'a str,
}

#[derive(Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct MagneticField<'a> {
    header: Header<'a>,
    magnetic_field: Vector3,
    magnetic_field_covariance: [f64; 9],
}

#[derive(Serialize)]
struct Temperature<'a> {
    header: Header<'a>,
    temperature: f64,
    variance: f64,
}

fn header(wall_stamp_ns: u64, frame_id: &str) -> Header<'_> {
    Header {
        stamp: Time {
            sec: (wall_stamp_ns / 1_000_000_000) as i32,
            nanosec: (wall_stamp_ns % 1_000_000_000) as u32,
        },
        frame_id,
    }
}

fn write_cdr<T: Serialize>(value: &T, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&CDR_LE);
    // serializing numbers and strings into a Vec cannot fail; alignment counts from here,
    // after the encapsulation header, as CDR wants
    let _ = cdr_encoding::to_writer::<_, byteorder::LittleEndian, _>(&mut *out, value);
}

/// `raw` as `sensor_msgs/msg/Imu`.
pub fn imu_from_raw(
    s: &RawImuSample,
    wall_stamp_ns: u64,
    frame_id: &str,
    v: &Variances,
    out: &mut Vec<u8>,
) {
    imu_cdr(s, wall_stamp_ns, frame_id, &v.imu, out);
}

/// `filtered` as `sensor_msgs/msg/Imu` (no orientation: the filter estimates none).
pub fn imu_from_filtered(
    s: &FilteredImuSample,
    wall_stamp_ns: u64,
    frame_id: &str,
    v: &Variances,
    out: &mut Vec<u8>,
) {
    let as_raw = mti_recording::rosbag2::filtered_as_raw(s);
    imu_cdr(&as_raw, wall_stamp_ns, frame_id, &v.imu, out);
}

/// The magnetometer of `raw` as `sensor_msgs/msg/MagneticField`, in tesla.
pub fn magnetic_field(
    s: &RawImuSample,
    wall_stamp_ns: u64,
    frame_id: &str,
    tesla_per_unit: f64,
    v: &Variances,
    out: &mut Vec<u8>,
) {
    let d = v.mag_t2;
    let msg = MagneticField {
        header: header(wall_stamp_ns, frame_id),
        magnetic_field: Vector3 {
            x: s.mag[0] * tesla_per_unit,
            y: s.mag[1] * tesla_per_unit,
            z: s.mag[2] * tesla_per_unit,
        },
        magnetic_field_covariance: [d, 0.0, 0.0, 0.0, d, 0.0, 0.0, 0.0, d],
    };
    write_cdr(&msg, out);
}

/// The temperature of `raw` as `sensor_msgs/msg/Temperature`, °C.
pub fn temperature(
    s: &RawImuSample,
    wall_stamp_ns: u64,
    frame_id: &str,
    v: &Variances,
    out: &mut Vec<u8>,
) {
    let msg = Temperature {
        header: header(wall_stamp_ns, frame_id),
        temperature: s.temperature,
        variance: v.temperature_c2,
    };
    write_cdr(&msg, out);
}

#[cfg(test)]
mod tests {
    use super::*;
    use mti_schemas::flags::present;
    use proptest::prelude::*;

    fn vars() -> Variances {
        Variances {
            imu: ImuCovariance {
                gyr_var: 1e-6,
                acc_var: 2e-4,
            },
            mag_t2: 3e-14,
            temperature_c2: 4e-4,
        }
    }

    fn f64_at(b: &[u8], at: usize) -> f64 {
        f64::from_le_bytes(b[at..at + 8].try_into().unwrap())
    }

    proptest! {
        #[test]
        fn temperature_layout_is_plain_cdr(t in -40.0f64..85.0, wall in 0u64..4_000_000_000_000_000_000, frame in "[a-z_]{0,12}") {
            let s = RawImuSample { temperature: t, ..Default::default() };
            let mut out = Vec::new();
            temperature(&s, wall, &frame, &vars(), &mut out);
            prop_assert_eq!(&out[..4], &CDR_LE);
            let b = &out[4..];
            prop_assert_eq!(i32::from_le_bytes(b[0..4].try_into().unwrap()), (wall / 1_000_000_000) as i32);
            prop_assert_eq!(u32::from_le_bytes(b[4..8].try_into().unwrap()), (wall % 1_000_000_000) as u32);
            let n = u32::from_le_bytes(b[8..12].try_into().unwrap()) as usize;
            prop_assert_eq!(n, frame.len() + 1);
            prop_assert_eq!(&b[12..12 + frame.len()], frame.as_bytes());
            prop_assert_eq!(b[12 + frame.len()], 0);
            let at = (12 + n).next_multiple_of(8);
            prop_assert_eq!(f64_at(b, at), t);
            prop_assert_eq!(f64_at(b, at + 8), 4e-4);
            prop_assert_eq!(b.len(), at + 16);
        }

        #[test]
        fn magnetic_field_is_in_tesla(m in proptest::array::uniform3(-2.0f64..2.0)) {
            let s = RawImuSample { mag: m, ..Default::default() };
            let mut out = Vec::new();
            magnetic_field(&s, 5, "f", 5e-5, &vars(), &mut out);
            let b = &out[4..];
            // header: 8 + 4 + "f\0" = 14 → vector at 16
            for (i, v) in m.iter().enumerate() {
                prop_assert_eq!(f64_at(b, 16 + 8 * i), v * 5e-5);
            }
            prop_assert_eq!(f64_at(b, 40), 3e-14);
            prop_assert_eq!(f64_at(b, 40 + 32), 3e-14);
            prop_assert_eq!(b.len(), 40 + 72);
        }
    }

    #[test]
    fn filtered_imu_carries_the_filtered_values_and_no_orientation() {
        let s = FilteredImuSample {
            gyr: [0.1, 0.2, 0.3],
            acc: [1.0, 2.0, 9.81],
            present: present::ACC | present::GYR | present::QUAT,
            ..Default::default()
        };
        let mut out = Vec::new();
        imu_from_filtered(&s, 0, "imu0_imu", &vars(), &mut out);
        let b = &out[4..];
        // header 8 + 4 + 9 = 21 → 24; quaternion 32, covariance 72
        assert_eq!(f64_at(b, 24 + 32), -1.0, "no orientation");
        let gyr_at = 24 + 32 + 72;
        assert_eq!(f64_at(b, gyr_at), 0.1);
        assert_eq!(f64_at(b, gyr_at + 16), 0.3);
        let acc_at = gyr_at + 24 + 72;
        assert_eq!(f64_at(b, acc_at + 16), 9.81);
        assert_eq!(f64_at(b, acc_at + 24), 2e-4);
    }
}
