//! Children of the soak that are restarted when they die (driver and filter), on top of the
//! benchmark's isolated [`Instance`]: the same backoff as `mti up` (0.1 s, doubling per
//! quick death to 1 s, reset after 1 s of running), a count of restarts, and the log file of
//! every start (copied to `--out`; nothing reads it: the counters come from the services,
//! [`super::counters`]).

use crate::bench::iso::{Instance, SpawnError};
use std::path::PathBuf;
use std::time::{Duration, Instant};

const MIN_BACKOFF: Duration = Duration::from_millis(100);
const MAX_BACKOFF: Duration = Duration::from_secs(1);
const HEALTHY_AFTER: Duration = Duration::from_secs(1);

/// One supervised child.
pub(super) struct Supervised {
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
    pub(super) fn new(name: &'static str, program: PathBuf, args: Vec<String>) -> Self {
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
    pub(super) fn start(&mut self, inst: &mut Instance) -> Result<(), SpawnError> {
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
    pub(super) fn check(&mut self, inst: &mut Instance) -> Result<(), SpawnError> {
        if let Some(i) = self.index {
            let p = inst.proc(i);
            let why = p.ensure_running().err();
            if p.pid() == 0 {
                self.index = None;
                if self.started.elapsed() >= HEALTHY_AFTER {
                    self.backoff = MIN_BACKOFF;
                }
                let why = why.map_or_else(|| "exited".to_owned(), |e| mti_logging::one_line(&e));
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
    pub(super) fn pid(&self, inst: &mut Instance) -> Option<u32> {
        let i = self.index?;
        Some(inst.proc(i).pid()).filter(|&p| p != 0)
    }

    /// SIGTERM, then SIGKILL after 2 s; it is not restarted afterwards.
    pub(super) fn stop(&mut self, inst: &mut Instance) {
        if let Some(i) = self.index.take() {
            inst.proc(i).stop();
        }
    }
}
