//! The bridge's own topics on zenoh: `<key_prefix>/<device>/raw`, `…/filtered` and
//! `…/device`, each sample as JSON (the field names of DESIGN.md, floats exact) with the
//! iceoryx2 type name as the encoding's schema, so that a bridge built against another
//! layout refuses the samples instead of misreading them, and any zenoh tool can read them.

use mti_schemas::device_info::{DeviceInfo, DeviceInfoError};
use mti_schemas::{FilteredImuSample, RawImuSample};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use thiserror::Error;
use zenoh::bytes::Encoding;

/// Schema (encoding suffix) of `raw` samples.
pub const RAW_SCHEMA: &str = "mti.RawImuSample.v1";
/// Schema of `filtered` samples.
pub const FILTERED_SCHEMA: &str = "mti.FilteredImuSample.v1";
/// Schema of device information.
pub const DEVICE_SCHEMA: &str = "mti.DeviceInfo.v1";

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
    /// The encoding's schema.
    const SCHEMA: &'static str;
}

impl WireType for RawImuSample {
    const CHANNEL: &'static str = "raw";
    const SCHEMA: &'static str = RAW_SCHEMA;
}

impl WireType for FilteredImuSample {
    const CHANNEL: &'static str = "filtered";
    const SCHEMA: &'static str = FILTERED_SCHEMA;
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
    const SCHEMA: &'static str = DEVICE_SCHEMA;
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
    Encoding::APPLICATION_JSON.with_schema(T::SCHEMA)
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
            expected: T::SCHEMA,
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
        assert!(e.contains("mti/imu0/raw") && e.contains(RAW_SCHEMA), "{e}");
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
