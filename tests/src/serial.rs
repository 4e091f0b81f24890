//! The serial path under test: the device emulator (`mti-driver emulate`) on a
//! pseudo-terminal, the serial driver (`mti-driver --source serial`) on its slave, and a
//! client of `mti/imu0/raw` in the test process; the emulator's `--log-sent` record of every
//! frame it produced, and the counters the two processes log.

use crate::{Instance, Proc};
use anyhow::{Context, Result, ensure};
use mti_schemas::RawImuSample;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long the emulator may take to create its pty link, and a stopped process to exit.
const START_STOP_TIMEOUT: Duration = Duration::from_secs(5);

/// One frame the emulator produced: a line of its `--log-sent` file, with the frame's fate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sent {
    /// The frame's PacketCounter.
    pub pc: u16,
    /// The frame's SampleTimeFine, in ticks of 100 µs.
    pub stf: u32,
    /// The true sample instant, `CLOCK_MONOTONIC` ns (the stamp the driver should give).
    pub t_ns: u64,
    /// Written damaged: the checksum (or header) fails.
    pub corrupted: bool,
    /// Not written at all.
    pub dropped: bool,
    /// Written with one byte deleted.
    pub byte_dropped: bool,
    /// Produced while unplugged, in flight when the cable was pulled, or after a replug
    /// before the host set the device up again: never reached the host.
    pub unplugged: bool,
    /// Lost on the line: bytes the pty did not take, or sent while the host's port ran at
    /// another speed.
    pub line_dropped: bool,
    /// Bytes of random garbage written before the frame.
    pub garbage: u64,
    /// Bytes of a false preamble written before the frame.
    pub false_preamble: u64,
    /// The byte offset the frame's write was cut in two at (0: written whole).
    pub split: u64,
    /// Bytes a conforming decoder skips while it reads this write (and what it resolves of
    /// the ones before).
    pub skipped_bytes: u64,
    /// Bad checksums a conforming decoder counts on this write.
    pub bad_checksums: u64,
    /// Bad headers a conforming decoder counts on this write.
    pub bad_headers: u64,
    /// The emulator stopped before the host read it.
    pub unread: bool,
}

impl Sent {
    /// Reached the host intact: a conforming driver publishes it.
    pub fn clean(&self) -> bool {
        !(self.corrupted
            || self.dropped
            || self.byte_dropped
            || self.unplugged
            || self.line_dropped)
    }

    /// What a conforming decoder counts for this write: bytes skipped, bad checksums, bad
    /// headers.
    pub fn counts(&self) -> [u64; 3] {
        [self.skipped_bytes, self.bad_checksums, self.bad_headers]
    }
}

/// Reads the emulator's `--log-sent` file (one JSON object a line); a line without every
/// field, or with a number out of range, is an error naming the line.
pub fn read_sent(path: &Path) -> Result<Vec<Sent>> {
    let text = std::fs::read_to_string(path).context("reading the sent-frames log")?;
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            let v: serde_json::Value =
                serde_json::from_str(l).with_context(|| format!("log line {}: {l}", i + 1))?;
            let u = |k: &str| {
                v[k].as_u64()
                    .with_context(|| format!("log line {}: no number {k}: {l}", i + 1))
            };
            let b = |k: &str| {
                v[k].as_bool()
                    .with_context(|| format!("log line {}: no bool {k}: {l}", i + 1))
            };
            Ok(Sent {
                pc: u16::try_from(u("pc")?)?,
                stf: u32::try_from(u("stf")?)?,
                t_ns: u("t_ns")?,
                corrupted: b("corrupted")?,
                dropped: b("dropped")?,
                byte_dropped: b("byte_dropped")?,
                unplugged: b("unplugged")?,
                line_dropped: b("line_dropped")?,
                garbage: u("garbage")?,
                false_preamble: u("false_preamble")?,
                split: u("split")?,
                skipped_bytes: u("skipped_bytes")?,
                bad_checksums: u("bad_checksums")?,
                bad_headers: u("bad_headers")?,
                unread: b("unread")?,
            })
        })
        .collect()
}

/// Starts `mti-driver emulate --pty <instance dir>/tty` plus `args` in `inst`, and waits up
/// to 5 s for the pty link to appear. Returns the emulator and the link's path.
pub fn spawn_emulator(inst: &Instance, args: &[&str]) -> Result<(Proc, PathBuf)> {
    let link = inst.dir().join("tty");
    let link_s = link.display().to_string();
    let mut all = vec!["emulate", "--pty", &link_s];
    all.extend_from_slice(args);
    let emulator = inst.spawn("mti-driver", &all)?;
    let deadline = Instant::now() + START_STOP_TIMEOUT;
    while std::fs::symlink_metadata(&link).is_err() {
        ensure!(
            Instant::now() < deadline,
            "the emulator made no link: {}",
            emulator.log_text()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok((emulator, link))
}

/// Starts `mti-driver --source serial --port <link>` plus `args` in `inst`.
pub fn spawn_driver(inst: &Instance, link: &Path, args: &[&str]) -> Result<Proc> {
    let link_s = link.display().to_string();
    let mut all = vec!["--source", "serial", "--port", &link_s];
    all.extend_from_slice(args);
    inst.spawn("mti-driver", &all)
}

/// Stops a process with SIGTERM; an error unless it exits with code 0 within 5 s.
pub fn stop(p: &mut Proc) -> Result<()> {
    p.signal(libc::SIGTERM);
    let code = p.wait_exit(START_STOP_TIMEOUT)?;
    ensure!(code == Some(0), "exit {code:?}: {}", p.log_text());
    Ok(())
}

/// One emulator + driver run for [`run`].
#[derive(Debug, Clone, Copy)]
pub struct Setup<'a> {
    /// The emulator's `--seed`: the same seed gives the same faults.
    pub seed: u64,
    /// Further `mti-driver emulate` options (baud rate, output rate, faults).
    pub emulator: &'a [&'a str],
    /// Further `mti-driver --source serial` options (baud rate, rate).
    pub driver: &'a [&'a str],
    /// How long to record once the driver is started, s.
    pub secs: f64,
    /// Record every sample published: also those the client would reject as invalid
    /// (non-finite values), and those still queued when the driver stopped. Otherwise only
    /// the valid samples received within `secs`.
    pub every_published: bool,
    /// Holds the driver off the CPU (SIGSTOP, then SIGCONT) for `.1` s at `.0` s into the
    /// recording: a starved host, whose pty fills up and loses bytes on the line.
    pub stall: Option<(f64, f64)>,
}

/// What a [`run`] recorded.
#[derive(Debug, Clone)]
pub struct Run {
    /// The raw samples received, in order.
    pub samples: Vec<RawImuSample>,
    /// Every frame the emulator produced, in order (its `--log-sent`).
    pub sent: Vec<Sent>,
    /// The driver's stdout and stderr.
    pub driver_log: String,
    /// The emulator's stdout and stderr.
    pub emulator_log: String,
    /// The last device information the driver published on `mti/imu0/device`, as a map.
    pub device_info: Option<std::collections::BTreeMap<String, String>>,
}

/// In a fresh [`Instance`]: starts the emulator (`--log-sent`, `--seed`, then
/// `setup.emulator`), subscribes to the raw samples, starts the driver on its pty, records
/// for `setup.secs`, then stops the driver and the emulator (each must exit 0).
pub fn run(setup: &Setup) -> Result<Run> {
    let inst = Instance::new("")?;
    let sent = inst.dir().join("sent.jsonl");
    let (sent_s, seed_s) = (sent.display().to_string(), setup.seed.to_string());
    let mut args = vec!["--log-sent", &sent_s, "--seed", &seed_s];
    args.extend_from_slice(setup.emulator);
    let (mut emulator, link) = spawn_emulator(&inst, &args)?;
    let client = inst.client()?;
    let mut sub = client.subscribe_raw()?;
    let device = client.subscribe_device_info()?;
    let mut device_info = None;
    if setup.every_published {
        // Record what was published, even a sample with a non-finite value.
        sub.set_reject_invalid(false);
    }
    let mut drv = spawn_driver(&inst, &link, setup.driver)?;
    let mut samples = Vec::new();
    let t0 = Instant::now();
    let end = t0 + Duration::from_secs_f64(setup.secs);
    let mut stall = setup.stall;
    while Instant::now() < end {
        if let Some(s) = sub.recv_timeout(Duration::from_millis(100))? {
            samples.push(*s);
        }
        if let Some(info) = device.latest()? {
            device_info = Some(info.metadata()?);
        }
        if let Some((at, len)) = stall
            && t0.elapsed().as_secs_f64() >= at
        {
            drv.signal(libc::SIGSTOP);
            std::thread::sleep(Duration::from_secs_f64(len));
            drv.signal(libc::SIGCONT);
            stall = None;
        }
    }
    stop(&mut drv)?;
    if setup.every_published {
        while let Some(s) = sub.try_recv()? {
            samples.push(*s);
        }
    }
    stop(&mut emulator)?;
    Ok(Run {
        samples,
        sent: read_sent(&sent)?,
        driver_log: drv.log_text(),
        emulator_log: emulator.log_text(),
        device_info,
    })
}

/// The number right after `pat` in `line`, if digits follow it.
fn number_after(line: &str, pat: &str) -> Option<u64> {
    let rest = line.get(line.find(pat)? + pat.len()..)?;
    rest.split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

/// The number after `key=` in the last line of `log` that has one (a periodic or final
/// counter line).
pub fn logged(log: &str, key: &str) -> Option<u64> {
    let pat = format!("{key}=");
    log.lines().rev().find_map(|l| number_after(l, &pat))
}

/// The number after ` key=` in the last line of `log` that holds `marker`; an error if there
/// is no such line, or it has no such number.
pub fn count_in(log: &str, marker: &str, key: &str) -> Result<u64> {
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains(marker))
        .with_context(|| format!("no `{marker}` line in:\n{log}"))?;
    let pat = format!(" {key}=");
    ensure!(line.contains(&pat), "no {key} in: {line}");
    number_after(line, &pat).with_context(|| format!("{key} is not a number in: {line}"))
}

/// The number after ` key=` in the driver's final `serial source stopped` line.
pub fn final_count(log: &str, key: &str) -> Result<u64> {
    count_in(log, "serial source stopped", key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_are_read_from_the_right_line() -> Result<()> {
        let log = "stats lost_frames=3 bad_checksums=1\n\
                   serial source stopped lost_frames=7 reconnects=2\n\
                   late lost_frames=x\n";
        assert_eq!(logged(log, "lost_frames"), Some(7));
        assert_eq!(logged(log, "bad_checksums"), Some(1));
        assert_eq!(logged(log, "bad_headers"), None);
        assert_eq!(final_count(log, "reconnects")?, 2);
        assert!(final_count(log, "bad_checksums").is_err());
        assert!(count_in(log, "late", "lost_frames").is_err());
        assert!(count_in(log, "no such line", "lost_frames").is_err());
        Ok(())
    }
}
