//! Children of the soak that are restarted when they die (driver and filter), on top of the
//! benchmark's isolated [`Instance`]: the same backoff as `mti up` (0.1 s, doubling per
//! quick death to 1 s, reset after 1 s of running), a count of restarts, and the log file of
//! every start.

use crate::bench::iso::Instance;
use anyhow::Result;
use std::path::PathBuf;
use std::time::{Duration, Instant};

const MIN_BACKOFF: Duration = Duration::from_millis(100);
const MAX_BACKOFF: Duration = Duration::from_secs(1);
const HEALTHY_AFTER: Duration = Duration::from_secs(1);

/// One supervised child.
pub struct Supervised {
    /// Its name in reports.
    pub name: &'static str,
    program: PathBuf,
    args: Vec<String>,
    index: Option<usize>,
    started: Instant,
    next_start: Instant,
    backoff: Duration,
    /// Times it died and was started again.
    pub restarts: u64,
    /// The log file of each start, oldest first.
    pub logs: Vec<PathBuf>,
}

impl Supervised {
    /// A child to run as `program args…` (not started yet).
    pub fn new(name: &'static str, program: PathBuf, args: Vec<String>) -> Self {
        let now = Instant::now();
        Self {
            name,
            program,
            args,
            index: None,
            started: now,
            next_start: now,
            backoff: MIN_BACKOFF,
            restarts: 0,
            logs: Vec::new(),
        }
    }

    /// Starts it in `inst`.
    pub fn start(&mut self, inst: &mut Instance) -> Result<()> {
        let args: Vec<&str> = self.args.iter().map(String::as_str).collect();
        let index = inst.spawn(&self.program, &args)?;
        let file = self
            .program
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "child".to_owned());
        self.logs
            .push(inst.dir().join(format!("{file}-{index}.log")));
        tracing::info!(child = self.name, pid = inst.proc(index).pid(), "started");
        self.index = Some(index);
        self.started = Instant::now();
        Ok(())
    }

    /// Notices a death (scheduling the restart) and restarts when the backoff has passed.
    pub fn check(&mut self, inst: &mut Instance) -> Result<()> {
        if let Some(i) = self.index {
            let p = inst.proc(i);
            let why = p.ensure_running().err();
            if p.pid() == 0 {
                self.index = None;
                if self.started.elapsed() >= HEALTHY_AFTER {
                    self.backoff = MIN_BACKOFF;
                }
                let why = why.map_or_else(|| "exited".to_owned(), |e| format!("{e:#}"));
                tracing::warn!(child = self.name, restart_in_ms = self.backoff.as_millis() as u64, %why, "died");
                self.next_start = Instant::now() + self.backoff;
                self.backoff = (self.backoff * 2).min(MAX_BACKOFF);
                self.restarts += 1;
            }
        }
        if self.index.is_none() && Instant::now() >= self.next_start {
            self.start(inst)?;
        }
        Ok(())
    }

    /// Its pid while it runs.
    pub fn pid(&self, inst: &mut Instance) -> Option<u32> {
        let i = self.index?;
        Some(inst.proc(i).pid()).filter(|&p| p != 0)
    }

    /// SIGTERM, then SIGKILL after 2 s; it is not restarted afterwards.
    pub fn stop(&mut self, inst: &mut Instance) {
        if let Some(i) = self.index.take() {
            inst.proc(i).stop();
        }
    }
}

/// The driver's serial counters, from its log lines `serial status` (every 10 s, at debug)
/// and `serial source stopped` (at exit).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct DriverCounters {
    /// Frames missing by PacketCounter.
    pub lost_frames: u64,
    /// Frames whose checksum was wrong.
    pub bad_checksums: u64,
    /// Frames whose header was impossible (only at exit).
    pub bad_headers: u64,
    /// MTData2 frames whose payload did not decode (only at exit).
    pub bad_mtdata2: u64,
    /// Bytes that were not part of a valid frame.
    pub bytes_skipped: u64,
    /// Reopened ports after an outage (`reconnected` lines).
    pub reconnects: u64,
    /// Whether the counters come from the exit line (complete) or a status line.
    pub final_line: bool,
}

impl DriverCounters {
    /// The counters of one driver log; `None` if it has no counter line yet.
    pub fn from_log(text: &str) -> Option<Self> {
        let reconnects = text
            .lines()
            .filter(|l| l.contains("mti_driver::source::serial") && l.contains(" reconnected"))
            .count() as u64;
        let line = text
            .lines()
            .rev()
            .find(|l| l.contains("serial source stopped") || l.contains("serial status"))?;
        let n = |key: &str| logged(line, key).unwrap_or(0);
        Some(Self {
            lost_frames: n("lost_frames"),
            bad_checksums: n("bad_checksums"),
            bad_headers: n("bad_headers"),
            bad_mtdata2: n("bad_mtdata2"),
            bytes_skipped: n("bytes_skipped"),
            reconnects,
            final_line: line.contains("serial source stopped"),
        })
    }

    /// Frames the driver refused: bad checksums, bad headers, undecodable payloads.
    pub fn bad_frames(&self) -> u64 {
        self.bad_checksums + self.bad_headers + self.bad_mtdata2
    }

    /// The sum over several driver runs.
    pub fn add(self, o: Self) -> Self {
        Self {
            lost_frames: self.lost_frames + o.lost_frames,
            bad_checksums: self.bad_checksums + o.bad_checksums,
            bad_headers: self.bad_headers + o.bad_headers,
            bad_mtdata2: self.bad_mtdata2 + o.bad_mtdata2,
            bytes_skipped: self.bytes_skipped + o.bytes_skipped,
            reconnects: self.reconnects + o.reconnects,
            final_line: self.final_line && o.final_line,
        }
    }
}

/// The counters summed over the logs of every start of the driver.
pub fn driver_counters(logs: &[PathBuf]) -> DriverCounters {
    logs.iter()
        .filter_map(|p| std::fs::read_to_string(p).ok())
        .filter_map(|t| DriverCounters::from_log(&t))
        .fold(
            DriverCounters {
                final_line: true,
                ..DriverCounters::default()
            },
            DriverCounters::add,
        )
}

/// The number after ` key=` in a log line.
fn logged(line: &str, key: &str) -> Option<u64> {
    let pat = format!(" {key}=");
    let rest = &line[line.find(&pat)? + pat.len()..];
    rest.trim_start_matches('"')
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_are_read_from_the_last_counter_line() {
        let log = "\
2026-12-13T17:23:28Z  INFO mti_driver::source::serial: reconnected outage_s=\"2.62\"
2026-12-13T17:23:36Z DEBUG mti_driver::source::serial: serial status samples=12836 lost_frames=5105 bad_checksums=3 bytes_skipped=40 drift_ppm=\"-18.30\"
";
        let c = DriverCounters::from_log(log);
        assert_eq!(
            c,
            Some(DriverCounters {
                lost_frames: 5105,
                bad_checksums: 3,
                bytes_skipped: 40,
                reconnects: 1,
                ..DriverCounters::default()
            })
        );
        let end = format!(
            "{log}2026-12-13T17:23:38Z  INFO mti_driver::source::serial: serial source stopped samples=16831 lost_frames=5106 duplicate_frames=0 frames=16968 bad_checksums=4 bad_headers=1 bytes_skipped=41 bad_mtdata2=2 reconnects=1 device_restarts=0\n"
        );
        let c = DriverCounters::from_log(&end).unwrap_or_default();
        assert_eq!(
            (c.lost_frames, c.bad_frames(), c.final_line),
            (5106, 7, true)
        );
        assert_eq!(DriverCounters::from_log("nothing\n"), None);
    }
}
