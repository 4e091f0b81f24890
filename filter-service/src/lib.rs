//! The filter side of mti-shm: the MSHARKF family (see `docs/msharkf.md`), the per-stream
//! filter bank that handles gaps, sessions and time steps, and the filter service that
//! subscribes to `raw` and publishes `filtered`.

pub mod allan;
pub mod bank;
pub mod cmd;
pub mod config;
pub mod filters;
pub mod offline;
pub mod run;
pub mod service;
