//! The bridge's own topics on zenoh: `<key_prefix>/<device>/raw`, `…/filtered` and
//! `…/device`, each sample as JSON (the field names of DESIGN.md, floats exact) with the
//! iceoryx2 type name as the encoding's schema, so that a bridge built against another
//! layout refuses the samples instead of misreading them, and any zenoh tool can read them.

use iceoryx2::prelude::ZeroCopySend;
use mti_schemas::device_info::{DeviceInfo, DeviceInfoError};
use mti_schemas::{FilteredImuSample, RawImuSample};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use thiserror::Error;
use zenoh::bytes::Encoding;

/// The versioned iceoryx2 type name of `T` (such as `mti.RawImuSample.v1`): the schema of
/// its samples on zenoh, so both ends agree on the layout they were built with.
fn iceoryx_type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: type_name only returns the static string the derive set for the type.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// Why a sample from zenoh was refused.
#[derive(Debug, Error)]
pub enum WireError {
    /// The publisher sent another type (or version) than this bridge knows.
    #[error("{key}: encoding `{got}`, expected application/json;{expected}")]
    Schema {
        /// The key expression.
        key: String,
        /// What the sample's encoding said.
        got: String,
        /// The schema expected.
        expected: &'static str,
    },
    /// The payload is not the expected JSON.
    #[error("{key}: payload does not decode: {source}")]
    Json {
        /// The key expression.
        key: String,
        /// serde_json's error.
        source: serde_json::Error,
    },
    /// The device information does not fit the shared-memory sample.
    #[error("{key}: device information refused: {source}")]
    DeviceInfo {
        /// The key expression.
        key: String,
        /// Why.
        source: DeviceInfoError,
    },
}

/// A type the bridge carries on its own key.
pub trait WireType: Serialize + DeserializeOwned {
    /// The last key chunk.
    const CHANNEL: &'static str;
    /// The encoding's schema: the iceoryx2 type name of the sample.
    fn schema() -> &'static str;
}

impl WireType for RawImuSample {
    const CHANNEL: &'static str = "raw";
    fn schema() -> &'static str {
        iceoryx_type_name::<Self>()
    }
}

impl WireType for FilteredImuSample {
    const CHANNEL: &'static str = "filtered";
    fn schema() -> &'static str {
        iceoryx_type_name::<Self>()
    }
}

/// The device information as it travels: the driver's session and its metadata map.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DeviceInfoWire {
    /// The driver session.
    pub session: u64,
    /// Device id, product code, firmware, rate …
    pub metadata: BTreeMap<String, String>,
}

impl WireType for DeviceInfoWire {
    const CHANNEL: &'static str = "device";
    fn schema() -> &'static str {
        iceoryx_type_name::<DeviceInfo>()
    }
}

impl DeviceInfoWire {
    /// From the shared-memory sample (its map checked).
    pub fn from_sample(info: &DeviceInfo) -> Result<Self, DeviceInfoError> {
        Ok(Self {
            session: info.session,
            metadata: info.metadata()?,
        })
    }

    /// Back into a shared-memory sample.
    pub fn to_sample(&self, key: &str) -> Result<DeviceInfo, WireError> {
        DeviceInfo::new(self.session, &self.metadata).map_err(|source| WireError::DeviceInfo {
            key: key.to_owned(),
            source,
        })
    }
}

/// The key of a device's channel: `<prefix>/<device>/<channel>`.
pub fn key(prefix: &str, device: &str, channel: &str) -> String {
    format!("{prefix}/{device}/{channel}")
}

/// The encoding of `T`'s samples.
pub fn encoding<T: WireType>() -> Encoding {
    Encoding::APPLICATION_JSON.with_schema(T::schema())
}

/// Serializes one value.
pub fn encode<T: WireType>(value: &T, out: &mut Vec<u8>) {
    out.clear();
    // plain numeric structs and string maps always serialize
    let _ = serde_json::to_writer(&mut *out, value);
}

/// Checks the encoding and decodes one value received on `key`.
pub fn decode<T: WireType>(key: &str, got: &Encoding, payload: &[u8]) -> Result<T, WireError> {
    if *got != encoding::<T>() {
        return Err(WireError::Schema {
            key: key.to_owned(),
            got: got.to_string(),
            expected: T::schema(),
        });
    }
    serde_json::from_slice(payload).map_err(|source| WireError::Json {
        key: key.to_owned(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn raw_samples_round_trip_exactly(seq in any::<u64>(), session in any::<u64>(), gyr in proptest::array::uniform3(any::<f64>().prop_filter("finite", |x| x.is_finite())), t in -50.0f64..100.0) {
            let s = RawImuSample { seq, session, gyr, temperature: t, present: 0x1f, ..Default::default() };
            let mut out = Vec::new();
            encode(&s, &mut out);
            let back: RawImuSample = decode("k", &encoding::<RawImuSample>(), &out).unwrap();
            prop_assert_eq!(back, s);
        }
    }

    #[test]
    fn another_schema_or_garbage_is_refused() {
        let s = FilteredImuSample::default();
        let mut out = Vec::new();
        encode(&s, &mut out);
        let e = decode::<RawImuSample>("mti/imu0/raw", &encoding::<FilteredImuSample>(), &out)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("mti/imu0/raw") && e.contains("mti.RawImuSample.v"),
            "{e}"
        );
        assert!(
            encoding::<FilteredImuSample>()
                .to_string()
                .contains("mti.FilteredImuSample.v")
        );
        let e = decode::<FilteredImuSample>("k", &encoding::<FilteredImuSample>(), b"{\"seq\":")
            .unwrap_err();
        assert!(matches!(e, WireError::Json { .. }));
        let back: FilteredImuSample = decode("k", &encoding::<FilteredImuSample>(), &out).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn device_information_round_trips() {
        let m = BTreeMap::from([("device_id".to_owned(), "03880D5A".to_owned())]);
        let info = DeviceInfo::new(42, &m).unwrap();
        let w = DeviceInfoWire::from_sample(&info).unwrap();
        let mut out = Vec::new();
        encode(&w, &mut out);
        let back: DeviceInfoWire = decode("k", &encoding::<DeviceInfoWire>(), &out).unwrap();
        let s = back.to_sample("k").unwrap();
        assert_eq!((s.session, s.metadata().unwrap()), (42, m));
    }
}
