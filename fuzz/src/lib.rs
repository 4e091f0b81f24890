//! The codecs under fuzzing: the Xbus codec (the crate `mti-xbus`, a normal dependency) and
//! the device-information codec of `mti-schemas`, compiled in directly (it depends on nothing
//! else of its crate, which needs iceoryx2).

pub use mti_xbus as xbus;

#[path = "../../schemas/src/device_info/codec.rs"]
pub mod device_info;
