//! The Allan analysis, the crate `mti-allan` (re-exported here so that `mti_filter::allan::…`
//! paths stay), and what its noise terms feed ([`export`]): the filter's `[filter.gyr]` and
//! `[filter.acc]` parameters and a Kalibr IMU noise file.

pub use mti_allan::*;

pub mod export;

pub use export::{TriadFigures, emit_config, kalibr_yaml, triad_params_from};
