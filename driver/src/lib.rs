//! The driver side of mti-shm: the Xbus codec of the MTi-10 series, the simulated MTi-10 and
//! its noise model, the sample sources, the raw publisher and the driver's counters
//! ([`stats::StatsReporter`]).

pub mod config;
pub mod device;
pub mod emulator;
pub mod publisher;
pub mod sim;
pub mod source;
pub mod stats;
pub mod xbus;
