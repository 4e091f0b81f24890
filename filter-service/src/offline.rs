//! `mti-filter offline` in-process ([`filter_recording`]): the filter bank over a recording's
//! `raw` channel, written with the filtered samples (and the truth, if present) to a new
//! recording — the same code path as the service, so the filtered values equal what the
//! service publishes for that stream.

use crate::bank::FilterBank;
use crate::config::FilterConfig;
use mti_recording::{ImuCovariance, Recorder, RecordingError, read, read_salvage};
use mti_schemas::RawImuSample;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// How to read the input recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reading {
    /// The whole file must be sound.
    Whole,
    /// Read what a cut file still holds (a recorder killed before it finished): every
    /// complete chunk up to the first missing or damaged one.
    Salvage,
}

/// Why a recording could not be filtered.
#[derive(Debug, Error)]
pub enum OfflineError {
    /// The input could not be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The input.
        path: PathBuf,
        /// What failed.
        source: RecordingError,
    },
    /// The input holds no raw samples.
    #[error("{0}: no raw samples")]
    Empty(PathBuf),
    /// The output could not be written.
    #[error("writing {path}: {source}")]
    Write {
        /// The output.
        path: PathBuf,
        /// What failed.
        source: RecordingError,
    },
}

/// What [`filter_recording`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Written {
    /// Raw samples.
    pub raw: u64,
    /// Filtered samples.
    pub filtered: u64,
    /// Truth records.
    pub truth: u64,
}

/// Filters the `raw` channel of `input` with `config` and writes `raw`, `filtered` (and
/// `truth`) to `output`; `device` names the stream if the recording does not.
pub fn filter_recording(
    input: &Path,
    output: &Path,
    device: &str,
    config: FilterConfig,
    reading: Reading,
) -> Result<Written, OfflineError> {
    let read_err = |source| OfflineError::Read {
        path: input.to_owned(),
        source,
    };
    let write_err = |source| OfflineError::Write {
        path: output.to_owned(),
        source,
    };
    let rec = match reading {
        Reading::Salvage => {
            let (rec, complete) = read_salvage(input, None).map_err(read_err)?;
            if !complete {
                tracing::warn!(file = %input.display(), raw = rec.raw.len(), "the file is cut: kept its complete chunks");
            }
            rec
        }
        Reading::Whole => read(input, None).map_err(read_err)?,
    };
    if rec.raw.is_empty() {
        return Err(OfflineError::Empty(input.to_owned()));
    }
    let device = rec.device.clone().unwrap_or_else(|| device.to_owned());
    let rate = rate_of(&rec.raw);
    let cov = ImuCovariance::from_density(config.gyr.noise_density, config.acc.noise_density, rate);
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("filtered_from".to_owned(), input.display().to_string());
    meta.insert("algorithm".to_owned(), config.algorithm.name().to_owned());
    let mut out = Recorder::create(output, &device, cov, &meta).map_err(write_err)?;
    let bar = indicatif::ProgressBar::new(rec.raw.len() as u64);
    let mut bank = FilterBank::new(config);
    let mut truth = rec.truth.iter().peekable();
    for (k, raw) in rec.raw.iter().enumerate() {
        out.raw(raw).map_err(write_err)?;
        out.filtered(&bank.process(raw)).map_err(write_err)?;
        while let Some(t) = truth.next_if(|t| (t.session, t.seq) == (raw.session, raw.seq)) {
            out.truth(t).map_err(write_err)?;
        }
        if k % 4096 == 0 {
            bar.set_position(k as u64);
        }
    }
    bar.finish_and_clear();
    let counts = out.finish().map_err(write_err)?;
    Ok(Written {
        raw: counts.raw,
        filtered: counts.filtered,
        truth: counts.truth,
    })
}

/// The stream rate from the device clock (SampleTimeFine, 10 kHz), Hz; 100 if unknown.
fn rate_of(raw: &[RawImuSample]) -> f64 {
    let (Some(a), Some(b)) = (raw.first(), raw.last()) else {
        return 100.0;
    };
    let ticks = b.sample_time_fine.saturating_sub(a.sample_time_fine) as f64;
    let n = (raw.len() - 1) as f64;
    if ticks > 0.0 && n > 0.0 {
        n * 1e4 / ticks
    } else {
        100.0
    }
}
