//! Replay of a recording's `raw` channel: the original spacing scaled by a speed factor, or as
//! fast as the consumers take it. Device times and stamps come from the file; the publisher
//! numbers the samples and sets `publish_ns` anew, one session per pass.
//!
//! Pacing keeps the recorded spacing, not the recording's absolute timeline: a sample that
//! goes out more than [`RESCHEDULE_NS`] after its instant (the host held the driver off the
//! CPU) moves the rest of the pass on by that much, so the samples after it keep their
//! spacing instead of leaving back to back to catch up. The pass then ends that much later;
//! how often and by how much is logged (`fell_behind`, `behind_ms`).

use super::sim::sleep_until;
use super::{Source, SourceError, SourceSample};
use mti_recording::RawStream;
use mti_schemas::RawImuSample;
use mti_schemas::time::monotonic_ns;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// How late after its instant a paced sample may go out before the rest of the pass is moved
/// on, ns: above a wake-up's latency (tens of µs), below the sample period of most recordings.
pub const RESCHEDULE_NS: u64 = 1_000_000;

/// How fast to replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// The recorded spacing divided by this factor (1 = as recorded).
    Factor(f64),
    /// No pacing: as fast as the consumers take the samples (the publisher waits for them).
    Max,
}

impl std::str::FromStr for Speed {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "max" {
            return Ok(Speed::Max);
        }
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 && x <= 1e6 => Ok(Speed::Factor(x)),
            _ => Err(format!(
                "speed `{s}`: expected a factor in (0, 1e6] or `max`"
            )),
        }
    }
}

/// How often a replay goes through the recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Passes {
    /// Once, then the source ends.
    Once,
    /// Again and again, a new session each pass, until stopped.
    Loop,
}

/// Replays the raw samples of a recording. The file is decoded on a background thread while
/// the first samples are already going out; every sample is kept for the next pass of a loop.
pub struct ReplaySource {
    samples: Vec<RawImuSample>,
    stream: Option<RawStream>,
    recorded: std::collections::BTreeMap<String, String>,
    from: Option<String>,
    speed: Speed,
    passes_wanted: Passes,
    index: usize,
    pass_start_ns: u64,
    passes: u64,
    /// Times a paced sample went out over [`RESCHEDULE_NS`] late.
    fell_behind: u64,
    /// How far the passes were moved on, ns.
    behind_ns: u64,
}

impl ReplaySource {
    /// Loads the `raw` channel of `device` (or of the first device) from `path`.
    /// The file's CRCs are checked before this returns; a message that does not decode later
    /// ends the replay with an error.
    pub fn open(
        path: &Path,
        device: Option<&str>,
        speed: Speed,
        passes: Passes,
    ) -> Result<Self, SourceError> {
        let stream =
            mti_recording::stream_raw(path, device).map_err(|source| SourceError::Recording {
                path: path.display().to_string(),
                source,
            })?;
        let expected = stream.expected().unwrap_or(0);
        let mut source = Self::new(Vec::new(), speed, passes);
        source
            .samples
            .reserve(usize::try_from(expected).unwrap_or(0));
        // what the recording says of its device carries over into a recording of the replay
        source.recorded = stream
            .metadata()
            .iter()
            .filter(|(k, _)| !matches!(k.as_str(), "config" | "mti_shm_version"))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        source.from = Some(path.display().to_string());
        source.stream = Some(stream);
        if !source.load_more()? {
            return Err(SourceError::EmptyRecording(path.display().to_string()));
        }
        Ok(source)
    }

    /// Replays `samples`.
    pub fn new(samples: Vec<RawImuSample>, speed: Speed, passes: Passes) -> Self {
        Self {
            samples,
            stream: None,
            recorded: std::collections::BTreeMap::new(),
            from: None,
            speed,
            passes_wanted: passes,
            index: 0,
            pass_start_ns: 0,
            passes: 0,
            fell_behind: 0,
            behind_ns: 0,
        }
    }

    /// Samples loaded so far (all of a pass once the file is decoded).
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Samples the file says it holds, when it says (else those loaded so far).
    pub fn expected(&self) -> usize {
        self.stream
            .as_ref()
            .and_then(RawStream::expected)
            .and_then(|n| usize::try_from(n).ok())
            .unwrap_or(self.samples.len())
    }

    /// Takes the next non-empty batch of the file; false at its end.
    fn load_more(&mut self) -> Result<bool, SourceError> {
        while let Some(stream) = self.stream.as_mut() {
            match stream.next() {
                Some(Ok(batch)) if batch.is_empty() => continue,
                Some(Ok(batch)) => {
                    self.samples.extend_from_slice(&batch);
                    return Ok(true);
                }
                Some(Err(source)) => {
                    return Err(SourceError::Recording {
                        path: self.from.clone().unwrap_or_default(),
                        source,
                    });
                }
                None => self.stream = None,
            }
        }
        Ok(false)
    }

    /// True when the recording holds no sample.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

impl Source for ReplaySource {
    fn metadata(&self) -> std::collections::BTreeMap<String, String> {
        let mut m = self.recorded.clone();
        if let Some(from) = &self.from {
            m.insert("replayed_from".to_owned(), from.clone());
        }
        m
    }

    fn next_sample(&mut self, stop: &AtomicBool) -> Result<Option<SourceSample>, SourceError> {
        if self.index >= self.samples.len() && self.stream.is_some() {
            self.load_more()?;
        }
        if self.index >= self.samples.len() {
            if self.passes_wanted == Passes::Once || self.samples.is_empty() {
                if self.fell_behind > 0 {
                    tracing::info!(
                        fell_behind = self.fell_behind,
                        behind_ms = self.behind_ns as f64 / 1e6,
                        "replay finished later than recorded: the host held it off"
                    );
                }
                return Ok(None);
            }
            self.index = 0;
        }
        let new_session = self.index == 0 && self.passes > 0;
        if self.index == 0 {
            self.pass_start_ns = monotonic_ns();
            self.passes += 1;
        }
        let s = self.samples[self.index];
        if let Speed::Factor(x) = self.speed {
            let first = self.samples[0].stamp_ns;
            let offset = (s.stamp_ns.saturating_sub(first) as f64 / x) as u64;
            let due = self.pass_start_ns + offset;
            if !sleep_until(due, stop) {
                return Ok(None);
            }
            let late = monotonic_ns().saturating_sub(due);
            if late > RESCHEDULE_NS {
                self.pass_start_ns += late;
                self.fell_behind += 1;
                self.behind_ns += late;
                if self.fell_behind == 1 {
                    tracing::warn!(
                        late_ms = late as f64 / 1e6,
                        "the replay fell behind its schedule (the host held it off); the rest keeps the recorded spacing from here"
                    );
                }
            }
        } else if stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Ok(None);
        }
        self.index += 1;
        Ok(Some(SourceSample {
            raw: RawImuSample {
                recv_ns: monotonic_ns(),
                ..s
            },
            truth: None,
            new_session,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speeds_parse_and_passes_loop_with_a_new_session() {
        assert_eq!("max".parse::<Speed>(), Ok(Speed::Max));
        assert_eq!("2.5".parse::<Speed>(), Ok(Speed::Factor(2.5)));
        for bad in ["0", "-1", "fast", "nan", "inf"] {
            assert!(bad.parse::<Speed>().is_err(), "{bad}");
        }
        let samples: Vec<_> = (0..3u64)
            .map(|k| RawImuSample {
                seq: k,
                stamp_ns: k * 1000,
                ..Default::default()
            })
            .collect();
        let stop = AtomicBool::new(false);
        let mut r = ReplaySource::new(samples, Speed::Max, Passes::Loop);
        let got: Vec<_> = (0..7)
            .map(|_| r.next_sample(&stop).unwrap().unwrap())
            .collect();
        assert_eq!(
            got.iter().map(|s| s.raw.seq).collect::<Vec<_>>(),
            [0, 1, 2, 0, 1, 2, 0]
        );
        assert_eq!(
            got.iter().map(|s| s.new_session).collect::<Vec<_>>(),
            [false, false, false, true, false, false, true]
        );
        let mut once = ReplaySource::new(vec![RawImuSample::default()], Speed::Max, Passes::Once);
        assert!(once.next_sample(&stop).unwrap().is_some());
        assert!(once.next_sample(&stop).unwrap().is_none());
    }

    /// A host stall of 60 ms in a 100 Hz replay: the samples after it keep the recorded 10 ms
    /// spacing (they do not leave back to back to catch up), and the stall is counted.
    #[test]
    fn after_a_stall_the_replay_keeps_the_spacing() {
        let samples: Vec<_> = (0..12u64)
            .map(|k| RawImuSample {
                seq: k,
                stamp_ns: k * 10_000_000,
                ..Default::default()
            })
            .collect();
        let stop = AtomicBool::new(false);
        let mut r = ReplaySource::new(samples, Speed::Factor(1.0), Passes::Once);
        let mut out = Vec::new();
        while let Some(s) = r.next_sample(&stop).unwrap() {
            out.push(s.raw.recv_ns);
            if s.raw.seq == 4 {
                std::thread::sleep(std::time::Duration::from_millis(60));
            }
        }
        assert_eq!(out.len(), 12);
        assert!(
            r.fell_behind >= 1 && r.behind_ns >= 50_000_000,
            "{} {}",
            r.fell_behind,
            r.behind_ns
        );
        // seq 5 goes out late; 6 and after keep their spacing from it
        for w in out[5..].windows(2) {
            let gap = w[1] - w[0];
            assert!(gap >= 9_000_000, "gap {gap} ns after the stall");
        }
    }
}
