//! The contract between the mti-shm processes: the sample types that live in shared memory,
//! the service names, the iceoryx2 transport settings every process must agree on, and the
//! shared parts of the TOML configuration.

pub mod algorithm;
pub mod config;
pub mod device_info;
pub mod flags;
pub mod logging;
pub mod names;
pub mod recording;
pub mod sample;
pub mod time;
pub mod transport;

pub use algorithm::Algorithm;
pub use sample::{FilteredImuSample, RawImuSample};
