//! Reading `sensor_msgs/msg/Imu` CDR (as ROS 2 tools record it: little- or big-endian plain
//! CDR with the 4-byte encapsulation header) into a raw sample, so that a rosbag2 MCAP of any
//! ROS 2 IMU driver can be analysed, filtered offline and replayed like our own `raw` channel.
//! Every length and offset comes from the file and is checked.

use mti_schemas::RawImuSample;
use mti_schemas::flags::present;
use thiserror::Error;

/// The schema name of the channels read this way.
pub const IMU_SCHEMA_NAME: &str = "sensor_msgs/msg/Imu";

/// Why a message is not a `sensor_msgs/msg/Imu` in CDR.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum ImuCdrError {
    /// The message ends before the field at `offset`.
    #[error("message of {len} bytes ends inside the field at byte {offset}")]
    Short {
        /// Offset of the field, from the start of the message.
        offset: usize,
        /// Length of the message.
        len: usize,
    },
    /// The encapsulation header names no plain CDR.
    #[error("encapsulation {0:#06x} is not plain CDR (0x0000 big- or 0x0001 little-endian)")]
    Encapsulation(u16),
}

struct Cursor<'a> {
    bytes: &'a [u8],
    /// Position in the payload after the 4-byte header (alignment counts from there).
    at: usize,
    little: bool,
}

impl Cursor<'_> {
    fn take(&mut self, n: usize, align: usize) -> Result<&[u8], ImuCdrError> {
        let start = self.at.next_multiple_of(align);
        let end = start.saturating_add(n);
        let slice = self
            .bytes
            .get(4 + start..4 + end)
            .ok_or(ImuCdrError::Short {
                offset: 4 + start,
                len: self.bytes.len(),
            })?;
        self.at = end;
        Ok(slice)
    }

    fn u32(&mut self) -> Result<u32, ImuCdrError> {
        let b: [u8; 4] = self.take(4, 4)?.try_into().unwrap_or_default();
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn f64(&mut self) -> Result<f64, ImuCdrError> {
        let b: [u8; 8] = self.take(8, 8)?.try_into().unwrap_or_default();
        Ok(if self.little {
            f64::from_le_bytes(b)
        } else {
            f64::from_be_bytes(b)
        })
    }

    fn f64s<const N: usize>(&mut self) -> Result<[f64; N], ImuCdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }
}

/// A decoded `sensor_msgs/msg/Imu`.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuMessage {
    /// `header.stamp` in ns since its epoch (negative seconds clamp to 0).
    pub stamp_ns: u64,
    /// `header.frame_id`.
    pub frame_id: String,
    /// Orientation (w, x, y, z).
    pub orientation: [f64; 4],
    /// `orientation_covariance`; element 0 is −1 when there is no orientation.
    pub orientation_covariance: [f64; 9],
    /// Rate of turn, rad/s.
    pub angular_velocity: [f64; 3],
    /// `angular_velocity_covariance`.
    pub angular_velocity_covariance: [f64; 9],
    /// Acceleration, m/s².
    pub linear_acceleration: [f64; 3],
    /// `linear_acceleration_covariance`.
    pub linear_acceleration_covariance: [f64; 9],
}

/// Decodes one CDR `sensor_msgs/msg/Imu`.
pub fn decode_imu(bytes: &[u8]) -> Result<ImuMessage, ImuCdrError> {
    let head = bytes.get(..4).ok_or(ImuCdrError::Short {
        offset: 0,
        len: bytes.len(),
    })?;
    let kind = u16::from_be_bytes([head[0], head[1]]);
    let little = match kind {
        0x0000 => false,
        0x0001 => true,
        other => return Err(ImuCdrError::Encapsulation(other)),
    };
    let mut c = Cursor {
        bytes,
        at: 0,
        little,
    };
    let sec = c.u32()? as i32;
    let nanosec = c.u32()?;
    let n = c.u32()? as usize;
    let id = c.take(n, 1)?;
    // the string's length counts its terminating NUL
    let frame_id = String::from_utf8_lossy(id.strip_suffix(&[0]).unwrap_or(id)).into_owned();
    let [x, y, z, w] = c.f64s::<4>()?;
    let orientation_covariance = c.f64s::<9>()?;
    let angular_velocity = c.f64s::<3>()?;
    let angular_velocity_covariance = c.f64s::<9>()?;
    let linear_acceleration = c.f64s::<3>()?;
    let linear_acceleration_covariance = c.f64s::<9>()?;
    let stamp_ns = (i64::from(sec).max(0) as u64) * 1_000_000_000 + u64::from(nanosec);
    Ok(ImuMessage {
        stamp_ns,
        frame_id,
        orientation: [w, x, y, z],
        orientation_covariance,
        angular_velocity,
        angular_velocity_covariance,
        linear_acceleration,
        linear_acceleration_covariance,
    })
}

impl ImuMessage {
    /// As a raw sample number `seq` of `session`: rate of turn, acceleration, the orientation
    /// when the message has one, `stamp_ns` from the header. A ROS 2 message carries no device
    /// clock, so `sample_time_fine` (the filter's sample interval, 10 kHz ticks) is the header
    /// stamp in 100 µs units; the packet counter is `seq`.
    pub fn to_raw(&self, seq: u64, session: u64) -> RawImuSample {
        let has_orientation = self.orientation_covariance[0] != -1.0;
        RawImuSample {
            seq,
            session,
            stamp_ns: self.stamp_ns,
            recv_ns: self.stamp_ns,
            publish_ns: self.stamp_ns,
            packet_counter: seq,
            sample_time_fine: self.stamp_ns / 100_000,
            present: present::ACC
                | present::GYR
                | present::SAMPLE_TIME_FINE
                | if has_orientation { present::QUAT } else { 0 },
            acc: self.linear_acceleration,
            gyr: self.angular_velocity,
            quat: if has_orientation {
                self.orientation
            } else {
                [0.0; 4]
            },
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ImuCovariance, imu_cdr};
    use proptest::prelude::*;

    fn finite() -> impl Strategy<Value = f64> {
        any::<f64>().prop_filter("finite", |x| x.is_finite())
    }

    proptest! {
        #[test]
        fn what_the_recorder_encodes_decodes_back(
            gyr in proptest::array::uniform3(finite()),
            acc in proptest::array::uniform3(finite()),
            wall in 0u64..2_000_000_000_000_000_000,
            frame in "[a-z_0-9]{0,20}",
            var in 0.0f64..1.0,
        ) {
            let s = RawImuSample { gyr, acc, present: present::ACC | present::GYR, ..Default::default() };
            let cov = ImuCovariance { gyr_var: var, acc_var: var * 2.0 };
            let mut out = Vec::new();
            imu_cdr(&s, wall, &frame, &cov, &mut out);
            let m = decode_imu(&out).unwrap();
            prop_assert_eq!(m.stamp_ns, wall);
            prop_assert_eq!(&m.frame_id, &frame);
            prop_assert_eq!(m.angular_velocity, gyr);
            prop_assert_eq!(m.linear_acceleration, acc);
            prop_assert_eq!(m.orientation_covariance[0], -1.0);
            prop_assert_eq!(m.angular_velocity_covariance[4], var);
            let r = m.to_raw(3, 9);
            prop_assert_eq!((r.seq, r.session, r.stamp_ns, r.gyr, r.acc), (3, 9, wall, gyr, acc));
            prop_assert_eq!(r.present & present::QUAT, 0);
        }

        #[test]
        fn any_bytes_decode_or_fail_without_panicking(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let _ = decode_imu(&bytes);
        }

        #[test]
        fn a_cut_message_is_short(cut in 0usize..300) {
            let mut out = Vec::new();
            imu_cdr(&RawImuSample::default(), 1, "imu", &ImuCovariance { gyr_var: 0.0, acc_var: 0.0 }, &mut out);
            prop_assume!(cut < out.len());
            let short = matches!(decode_imu(&out[..cut]), Err(ImuCdrError::Short { .. }));
            prop_assert!(short);
        }
    }

    #[test]
    fn big_endian_and_unknown_encapsulations() {
        let mut out = Vec::new();
        imu_cdr(
            &RawImuSample::default(),
            1,
            "x",
            &ImuCovariance {
                gyr_var: 0.0,
                acc_var: 0.0,
            },
            &mut out,
        );
        out[1] = 0x02;
        assert_eq!(decode_imu(&out), Err(ImuCdrError::Encapsulation(0x0002)));
    }
}
