//! Sample sources: each produces `RawImuSample`s (without `seq`, `session` and `publish_ns`,
//! which the publisher sets) at the pace of its device.

pub mod burst;
pub mod clock;
pub mod replay;
pub mod serial;
pub mod sim;

use crate::device::DeviceError;
use mti_schemas::RawImuSample;
use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use thiserror::Error;

/// Why a source could not open or stopped with an error.
#[derive(Debug, Error)]
pub enum SourceError {
    /// The serial device failed.
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// The recording to replay could not be read.
    #[error("reading the recording {path}: {source}")]
    Recording {
        /// The recording.
        path: String,
        /// What the reader found.
        source: mti_recording::RecordingError,
    },
    /// The recording holds no raw sample.
    #[error("{0}: no raw samples to replay")]
    EmptyRecording(String),
}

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
    fn next_sample(&mut self, stop: &AtomicBool) -> Result<Option<SourceSample>, SourceError>;

    /// Adds what the source counts (frames lost, decoder counts, reconnects …) to the driver's
    /// counters (nothing by default).
    fn fill_stats(&self, _stats: &mut mti_schemas::stats::DriverStats) {}

    /// What the source knows of its device, for a recording's metadata: `device_id`,
    /// `product_code`, `firmware`, … (nothing by default).
    fn metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::new()
    }
}
