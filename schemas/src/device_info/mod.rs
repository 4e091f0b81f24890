//! What a driver tells about the device it reads, for the processes that record or display
//! it: published on `mti/<device>/device` ([`crate::names::device_info_service_name`]) once a
//! second and at every new session, the latest kept for late subscribers (see
//! `mti_transport::DeviceInfoPublisher`).

mod codec;

pub use codec::{DEVICE_INFO_BYTES, DeviceInfoError, decode, encode};

use iceoryx2::prelude::ZeroCopySend;
use std::collections::BTreeMap;

/// The device information sample: the driver's session and its metadata map (device id,
/// product code, firmware, port, rate …; the keys a recording's metadata carries) as JSON.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mti.DeviceInfo.v1")]
#[repr(C)]
pub struct DeviceInfo {
    /// The publishing driver's session id (as in its samples' `session`).
    pub session: u64,
    /// Bytes of `json` in use.
    pub len: u32,
    /// Padding, zero.
    pub reserved: u32,
    /// The metadata map as a JSON object of strings, `len` bytes.
    pub json: [u8; DEVICE_INFO_BYTES],
}

impl DeviceInfo {
    /// The sample of `session` carrying `metadata`.
    pub fn new(session: u64, metadata: &BTreeMap<String, String>) -> Result<Self, DeviceInfoError> {
        let mut json = [0u8; DEVICE_INFO_BYTES];
        let len = encode(metadata, &mut json)?;
        Ok(Self {
            session,
            // DEVICE_INFO_BYTES fits u32
            len: len as u32,
            reserved: 0,
            json,
        })
    }

    /// The metadata map, checked: the sample came from another process.
    pub fn metadata(&self) -> Result<BTreeMap<String, String>, DeviceInfoError> {
        decode(&self.json, self.len as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_map_round_trips_and_the_type_name_is_versioned() {
        let m = BTreeMap::from([
            ("device_id".to_owned(), "03880D5A".to_owned()),
            ("product_code".to_owned(), "MTi-10-2A8G4".to_owned()),
            ("firmware".to_owned(), "1.12.0".to_owned()),
        ]);
        let info = DeviceInfo::new(0xabc, &m).unwrap();
        assert_eq!(info.session, 0xabc);
        assert_eq!(info.metadata().unwrap(), m);
        // SAFETY: type_name only returns the static string set by the derive.
        let name = unsafe { <DeviceInfo as ZeroCopySend>::type_name() };
        assert_eq!(name, "mti.DeviceInfo.v1");
    }

    #[test]
    fn too_much_is_refused_and_a_bad_length_is_an_error() {
        let big = BTreeMap::from([("config".to_owned(), "x".repeat(DEVICE_INFO_BYTES))]);
        assert!(matches!(
            DeviceInfo::new(1, &big),
            Err(DeviceInfoError::TooLong { .. })
        ));
        let mut info = DeviceInfo::new(1, &BTreeMap::new()).unwrap();
        info.len = u32::MAX;
        assert!(matches!(
            info.metadata(),
            Err(DeviceInfoError::BadLength { .. })
        ));
        info.len = 3;
        info.json[..3].copy_from_slice(b"[1]");
        assert!(matches!(info.metadata(), Err(DeviceInfoError::Json(_))));
    }

    proptest! {
        #[test]
        fn any_map_that_fits_round_trips(m in proptest::collection::btree_map(".{0,20}", ".{0,60}", 0..20)) {
            let info = DeviceInfo::new(7, &m).unwrap();
            prop_assert_eq!(info.metadata().unwrap(), m);
        }

        #[test]
        fn any_bytes_decode_to_a_map_that_round_trips_or_fail(
            bytes in proptest::collection::vec(any::<u8>(), 0..300),
            len in 0usize..400,
            object in any::<bool>(),
        ) {
            // half the cases start as a JSON object, so that some of them decode
            let mut bytes = bytes;
            if object && bytes.len() >= 2 {
                bytes[0] = b'{';
                let last = bytes.len() - 1;
                bytes[last] = b'}';
            }
            match decode(&bytes, len) {
                Ok(m) => {
                    prop_assert!(len <= bytes.len());
                    let mut out = vec![0u8; 4 * len + 16];
                    let n = encode(&m, &mut out).unwrap();
                    prop_assert_eq!(decode(&out, n).unwrap(), m);
                }
                Err(DeviceInfoError::BadLength { .. }) => prop_assert!(len > bytes.len()),
                Err(e) => prop_assert!(len <= bytes.len(), "{e}"),
            }
        }
    }
}
