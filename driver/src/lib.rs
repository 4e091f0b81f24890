//! The driver side of mti-shm: device control over the Xbus codec (`mti-xbus`, re-exported as
//! [`xbus`]), the simulated MTi-10 (`mti-sim`,
//! re-exported as [`sim`]), the sample sources, the raw publisher and the driver's counters
//! ([`stats::StatsReporter`]).

pub mod cmd;
pub mod config;
pub mod device;
pub mod publisher;
pub mod run;
pub mod source;
pub mod stats;

/// The Xbus codec, the crate `mti-xbus` (here so that `mti_driver::xbus::…` paths stay).
pub use mti_xbus as xbus;

/// The simulated MTi-10, the crate `mti-sim` (here so that `mti_driver::sim::…` paths stay).
pub use mti_sim as sim;
