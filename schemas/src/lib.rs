//! The contract between the mti-shm processes: the sample types that live in shared memory
//! ([`RawImuSample`], [`FilteredImuSample`], [`device_info::DeviceInfo`],
//! [`stats::DriverStats`], [`stats::FilterStats`]), their flags and
//! [`Algorithm`] codes, the service names, the host clocks of every stamp, and the shared
//! sections of the configuration ([`config::TransportConfig`], [`config::ClientConfig`]).
//!
//! The iceoryx2 ports are in `mti-transport`, loading the TOML file in `mti-config`, MCAP in
//! `mti-recording`, logging in `mti-logging`.

pub mod algorithm;
pub mod config;
pub mod device_info;
pub mod flags;
pub mod names;
pub mod sample;
pub mod stats;
pub mod time;

pub use algorithm::Algorithm;
pub use sample::{FilteredImuSample, RawImuSample};
