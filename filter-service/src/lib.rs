//! The filter side of mti-shm: the MSHARKF family (see `docs/msharkf.md`), the per-stream
//! filter bank that handles gaps, sessions and time steps, and the filter service that
//! subscribes to `raw` and publishes `filtered`.
//!
//! The principal types: [`filters::ImuFilter`], the trait of one stream's filter over the six
//! axes ([`filters::Kf`], [`filters::Shakf`], [`filters::Arkf`], [`filters::Msharkf`],
//! [`filters::Passthrough`], made by [`filters::build`] from a [`config::FilterConfig`], the
//! `[filter]` section); [`bank::FilterBank`], which feeds it samples across gaps and sessions;
//! [`service::FilterService`], one device's `raw` → `filtered` ports, run by [`run::serve`]
//! (with the [`run::filter_stats`] it publishes on `mti/<device>/filter_stats`);
//! [`offline::filter_recording`] for MCAP files; [`cmd`], the `mti-filter` command line; and
//! [`allan`], the Allan analysis (`mti-allan`) plus what its noise terms feed.

pub mod allan;
pub mod bank;
pub mod cmd;
pub mod config;
pub mod filters;
pub mod offline;
pub mod run;
pub mod service;
