//! The driver's loop in the library ([`Driver`]): the source's samples numbered and published
//! on `mti/<device>/raw`, the device described on `mti/<device>/device`
//! ([`DeviceAnnouncer`]), the counters on `mti/<device>/stats`, and what was published
//! recorded if asked. `mti-driver` parses, plans and calls [`Driver::run`]; a test can run it
//! in-process.

use crate::config::DriverConfig;
use crate::publisher::RawPublisher;
use crate::source::{Source, SourceError};
use crate::stats::StatsReporter;
use iceoryx2::prelude::Node;
use mti_recording::{Counts, ImuCovariance, ImuTruth, Recorder, RecordingError};
use mti_schemas::RawImuSample;
use mti_schemas::device_info::{DeviceInfo, DeviceInfoError};
use mti_schemas::stats::DriverStats;
use mti_transport::{Delivery, DeviceInfoPublisher, Ipc, TransportError};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// How often the driver repeats its device information on `mti/<device>/device`.
pub const DEVICE_INFO_PERIOD: Duration = Duration::from_secs(1);

/// Why the driver stopped with an error.
#[derive(Debug, Error)]
pub enum RunError {
    /// A topic could not be claimed, or a sample not sent.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The source failed.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The recording could not be written.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The configuration could not be written as TOML into the recording.
    #[error("writing the configuration as TOML: {0}")]
    ConfigToml(#[from] toml::ser::Error),
}

impl From<mti_transport::SendError> for RunError {
    fn from(e: mti_transport::SendError) -> Self {
        RunError::Transport(e.into())
    }
}

/// The publishing side of one driver process: the device's three topics, claimed at
/// creation (one publisher per topic), and an optional recording.
pub struct Driver {
    publisher: RawPublisher,
    announcer: DeviceAnnouncer,
    stats: StatsReporter,
    recorder: Option<Recorder>,
    config: DriverConfig,
    device: String,
}

impl Driver {
    /// Claims `mti/<device>/raw`, `…/device` and `…/stats` on `node`: refused while another
    /// driver publishes them.
    pub fn new(
        node: &Node<Ipc>,
        device: &str,
        config: DriverConfig,
        delivery: Delivery,
    ) -> Result<Self, TransportError> {
        Ok(Self {
            publisher: RawPublisher::new(node, device, delivery)?,
            announcer: DeviceAnnouncer::new(DeviceInfoPublisher::create(node, device)?),
            stats: StatsReporter::create(node, device)?,
            recorder: None,
            config,
            device: device.to_owned(),
        })
    }

    /// The current session id.
    pub fn session(&self) -> u64 {
        self.publisher.session()
    }

    /// Records what is published (raw, imu, and the simulator's truth) to `path`, with what
    /// `source` knows of its device in the metadata.
    pub fn record_to(&mut self, path: &Path, source: &dyn Source) -> Result<(), RunError> {
        self.recorder = Some(open_recorder(
            path,
            &self.device,
            &self.config,
            source.metadata(),
        )?);
        Ok(())
    }

    /// Waits until a subscriber is registered (a lossless replay loses nothing to a consumer
    /// that is not there yet); false if `stop` was raised first.
    pub fn wait_for_subscriber(&self, stop: &AtomicBool) -> bool {
        while self.publisher.subscribers() == 0 {
            if stop.load(Ordering::Relaxed) {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        true
    }

    /// Publishes `source`'s samples until it ends, `stop` is raised or `count` samples of a
    /// session went out; sends the final counters however it ends, and returns them.
    pub fn run(
        &mut self,
        source: &mut dyn Source,
        stop: &AtomicBool,
        count: Option<u64>,
    ) -> Result<DriverStats, RunError> {
        self.announcer
            .announce(true, self.session(), &self.config, source);
        self.stats.tick(self.session(), source);
        let outcome = self.pump(source, stop, count);
        self.stats.finish(self.session(), source);
        outcome?;
        Ok(self
            .stats
            .stats(self.session(), source, mti_schemas::stats::Phase::Stopped))
    }

    /// Finishes the recording, if one was made.
    pub fn finish_recording(&mut self) -> Result<Option<Counts>, RecordingError> {
        self.recorder.take().map(Recorder::finish).transpose()
    }

    fn pump(
        &mut self,
        source: &mut dyn Source,
        stop: &AtomicBool,
        count: Option<u64>,
    ) -> Result<(), RunError> {
        let mut last_report = Instant::now();
        let mut since_report = 0u64;
        while let Some(sample) = source.next_sample(stop)? {
            if sample.new_session {
                self.stats.new_session();
                self.publisher.new_session();
                tracing::info!(
                    session = format!("{:016x}", self.publisher.session()),
                    "new pass, new session"
                );
            }
            let published = self.publisher.publish(sample.raw)?;
            self.stats.published();
            // after the sample: a new session is described at once
            self.announcer
                .announce(sample.new_session, self.session(), &self.config, source);
            self.stats.tick(self.session(), source);
            if let Some(rec) = self.recorder.as_mut() {
                record(rec, &published, sample.truth.as_ref())?;
            }
            since_report += 1;
            if count.is_some_and(|n| self.publisher.published() >= n) {
                break;
            }
            if last_report.elapsed() >= Duration::from_secs(10) {
                let rate = since_report as f64 / last_report.elapsed().as_secs_f64();
                tracing::debug!(
                    published = self.publisher.published(),
                    rate_hz = format!("{rate:.1}"),
                    "status"
                );
                last_report = Instant::now();
                since_report = 0;
            }
        }
        tracing::info!(published = self.publisher.published(), "stopped");
        Ok(())
    }
}

/// Creates a recording with what the driver knows in its metadata (the source's device id,
/// product code and firmware, the rate, the configuration) and the configuration attached as
/// `config.toml`.
pub fn open_recorder(
    path: &Path,
    device: &str,
    driver: &DriverConfig,
    source_metadata: BTreeMap<String, String>,
) -> Result<Recorder, RunError> {
    let cov = ImuCovariance::from_density(
        driver.noise.gyr.noise_density,
        driver.noise.acc.noise_density,
        driver.rate,
    );
    let mut meta = device_metadata(driver, source_metadata);
    let config = toml::to_string(driver)?;
    meta.insert("config".to_owned(), config.clone());
    let mut rec = Recorder::create(path, device, cov, &meta)?;
    rec.attach("config.toml", "application/toml", config.as_bytes())?;
    Ok(rec)
}

/// Writes one published sample, and its truth (simulator only) numbered as the sample.
pub fn record(
    rec: &mut Recorder,
    s: &RawImuSample,
    truth: Option<&ImuTruth>,
) -> Result<(), RecordingError> {
    rec.raw(s)?;
    if let Some(t) = truth {
        rec.truth(&ImuTruth {
            seq: s.seq,
            session: s.session,
            stamp_ns: s.stamp_ns,
            ..*t
        })?;
    }
    Ok(())
}

/// What the driver tells about its device, in recordings and on `mti/<device>/device`: the
/// source's own metadata (device id, product code, firmware, port …), the source kind, and
/// the rate (the device's applied rate when the source knows it, else the requested one).
pub fn device_metadata(
    driver: &DriverConfig,
    source_metadata: BTreeMap<String, String>,
) -> BTreeMap<String, String> {
    let mut meta = source_metadata;
    meta.insert(
        "source".to_owned(),
        format!("{:?}", driver.source).to_lowercase(),
    );
    meta.entry("rate_hz".to_owned())
        .or_insert_with(|| driver.rate.to_string());
    meta
}

/// Why the device information could not be sent.
#[derive(Debug, Error)]
enum AnnounceError {
    #[error(transparent)]
    Encode(#[from] DeviceInfoError),
    #[error(transparent)]
    Send(#[from] mti_transport::SendError),
}

/// Announces the device on `mti/<device>/device`: at start, at each new session, and once
/// every [`DEVICE_INFO_PERIOD`] for subscribers that came since.
pub struct DeviceAnnouncer {
    publisher: DeviceInfoPublisher,
    /// When it was last sent; `None` before the first time.
    last: Option<Instant>,
    /// A failure was logged (it is not repeated).
    warned: bool,
}

impl DeviceAnnouncer {
    /// Announces through `publisher`.
    pub fn new(publisher: DeviceInfoPublisher) -> Self {
        Self {
            publisher,
            last: None,
            warned: false,
        }
    }

    /// Sends the device information of `session` if `now` (a new session) or if it is due:
    /// [`device_metadata`] without a replayed recording's `config` (a configuration, not the
    /// device). A failure is logged once, not fatal: the samples matter more than their
    /// description.
    pub fn announce(
        &mut self,
        now: bool,
        session: u64,
        driver: &DriverConfig,
        source: &dyn Source,
    ) {
        if !now && self.last.is_some_and(|t| t.elapsed() < DEVICE_INFO_PERIOD) {
            return;
        }
        self.last = Some(Instant::now());
        let mut meta = device_metadata(driver, source.metadata());
        meta.remove("config");
        let sent = DeviceInfo::new(session, &meta)
            .map_err(AnnounceError::from)
            .and_then(|d| self.publisher.publish(&d).map_err(AnnounceError::from));
        if let Err(e) = sent
            && !self.warned
        {
            tracing::warn!(error = %e, "cannot publish the device information (not repeated)");
            self.warned = true;
        }
    }
}
