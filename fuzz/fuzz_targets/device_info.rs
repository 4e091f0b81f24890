//! Arbitrary bytes as the JSON of a device-information sample (`mti/<device>/device`, written
//! by another process). The first two bytes give the claimed length. Checks: no panic; a
//! claimed length past the bytes is refused as such; a decoded map re-encodes and decodes to
//! itself.

#![no_main]

use libfuzzer_sys::fuzz_target;
use mti_driver_fuzz::device_info::{DeviceInfoError, decode, encode};

fuzz_target!(|data: &[u8]| {
    let (len, bytes) = match data {
        [a, b, rest @ ..] => (usize::from(u16::from_le_bytes([*a, *b])), rest),
        _ => return,
    };
    match decode(bytes, len) {
        Ok(map) => {
            assert!(len <= bytes.len());
            let mut out = vec![0u8; 4 * len + 16];
            let n = encode(&map, &mut out).expect("a decoded map re-encodes");
            assert_eq!(decode(&out, n).expect("re-encoded map decodes"), map);
        }
        Err(DeviceInfoError::BadLength { .. }) => assert!(len > bytes.len()),
        Err(_) => assert!(len <= bytes.len()),
    }
});
