//! The Xbus codec of `mti-driver`, compiled in directly (it has no dependency on the rest of
//! the driver crate), for the fuzz targets.

#[path = "../../driver/src/xbus/mod.rs"]
pub mod xbus;
