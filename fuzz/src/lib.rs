//! The Xbus codec of `mti-driver` and the device-information codec of `mti-schemas`, compiled
//! in directly (neither depends on the rest of its crate), for the fuzz targets.

#[path = "../../driver/src/xbus/mod.rs"]
pub mod xbus;

#[path = "../../schemas/src/device_info/codec.rs"]
pub mod device_info;
