//! The bytes of a [`super::DeviceInfo`]: the driver's metadata map (device id, product code,
//! firmware, port, rate …) as one JSON object of string values. Pure (std, `serde_json` and
//! `thiserror` only), so the fuzz target compiles it on its own.

use std::collections::BTreeMap;

/// Room for the JSON text in a [`super::DeviceInfo`], bytes.
pub const DEVICE_INFO_BYTES: usize = 4096;

/// Why device information could not be encoded or decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeviceInfoError {
    /// The encoded map does not fit the sample.
    #[error("device information of {len} bytes does not fit the {max} bytes of a sample")]
    TooLong {
        /// Encoded length, bytes.
        len: usize,
        /// Room, bytes.
        max: usize,
    },
    /// The sample's length field points past its bytes.
    #[error("device information claims {len} bytes, more than the {max} a sample holds")]
    BadLength {
        /// Claimed length, bytes.
        len: usize,
        /// Room, bytes.
        max: usize,
    },
    /// The bytes are not a JSON object of strings.
    #[error("device information is not a JSON object of strings: {0}")]
    Json(String),
}

/// Writes `map` as JSON into `out`, returning the length written.
pub fn encode(map: &BTreeMap<String, String>, out: &mut [u8]) -> Result<usize, DeviceInfoError> {
    let text = serde_json::to_vec(map).map_err(|e| DeviceInfoError::Json(e.to_string()))?;
    let Some(dst) = out.get_mut(..text.len()) else {
        return Err(DeviceInfoError::TooLong {
            len: text.len(),
            max: out.len(),
        });
    };
    dst.copy_from_slice(&text);
    Ok(text.len())
}

/// Reads the first `len` bytes of `bytes` as the JSON object [`encode`] writes. Any bytes
/// (they come from another process) give a map or an error, never a panic.
pub fn decode(bytes: &[u8], len: usize) -> Result<BTreeMap<String, String>, DeviceInfoError> {
    let Some(text) = bytes.get(..len) else {
        return Err(DeviceInfoError::BadLength {
            len,
            max: bytes.len(),
        });
    };
    serde_json::from_slice(text).map_err(|e| DeviceInfoError::Json(e.to_string()))
}
