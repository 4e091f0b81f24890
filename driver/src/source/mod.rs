//! Sample sources: each produces `RawImuSample`s (without `seq`, `session` and `publish_ns`,
//! which the publisher sets) at the pace of its device.

pub mod burst;
pub mod clock;
pub mod replay;
pub mod serial;
pub mod sim;

use mti_schemas::RawImuSample;
use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;

/// A sample with what only some sources know.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceSample {
    /// The sample, ready but for `seq`, `session` and `publish_ns`.
    pub raw: RawImuSample,
    /// The noiseless truth (simulator only); `seq` and `session` are set by the publisher.
    pub truth: Option<mti_recording::ImuTruth>,
    /// This sample starts a new session (a replay that loops).
    pub new_session: bool,
}

/// Something that yields samples at its device's pace.
pub trait Source {
    /// Waits for and returns the next sample; `None` when the source is finished or `stop`
    /// was raised while waiting.
    fn next_sample(&mut self, stop: &AtomicBool) -> anyhow::Result<Option<SourceSample>>;

    /// What the source knows of its device, for a recording's metadata: `device_id`,
    /// `product_code`, `firmware`, … (nothing by default).
    fn metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::new()
    }
}
