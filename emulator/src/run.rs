//! The emulator's I/O loop ([`run`]): the device model ([`crate::mti10`]) on a pseudo-terminal
//! ([`crate::pty`]) behind the line model ([`crate::link`]), with the simulator's samples, the
//! line faults ([`crate::faults`]), unplugs, the sent-frames log and the [`EmulatorStats`] it
//! ends with. What it does and why: `docs/emulator.md`.

use crate::EmulatorConfig;
use crate::faults::{FrameFaults, Injector};
use crate::link::{Burst, LinkModel};
use crate::mti10::{Action, Mti10, State};
use crate::pty::{Link, Pty};
use crate::sent::SentFrame;
use mti_schemas::time::monotonic_ns;
use mti_sim::{SimConfig, Simulator};
use mti_xbus::{DataType, FrameDecoder, Message, MtData2, OutputSetting, PacketValue};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use thiserror::Error;

/// What can stop the emulator.
#[derive(Debug, Error)]
pub enum EmulatorError {
    /// The pseudo-terminal could not be opened or linked.
    #[error("pseudo-terminal at {link}: {source}")]
    Pty {
        /// The link path.
        link: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The sent-frames log could not be written.
    #[error("writing the sent-frames log {path}: {source}")]
    Log {
        /// The log path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A message could not be encoded.
    #[error("encoding: {0}")]
    Encode(#[from] mti_xbus::MessageError),
}

/// What the emulator did: its final log line, and the typed summary file (`--summary FILE`,
/// [`crate::write_summary`]) that tests and `mti-dev soak` read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmulatorStats {
    /// MTData2 frames produced.
    pub frames: u64,
    /// Of those, corrupted.
    pub corrupted: u64,
    /// Of those, not sent.
    pub dropped: u64,
    /// Of those, lost to an unplug (see `docs/emulator.md`).
    pub unplugged: u64,
    /// Of those, with one byte deleted.
    pub byte_dropped: u64,
    /// Of those, with bytes the pty did not take.
    pub line_dropped: u64,
    /// False frame starts written.
    pub false_preambles: u64,
    /// Random bytes written, bytes.
    pub garbage_bytes: u64,
    /// Frames written in two parts.
    pub split: u64,
    /// Times the cable was pulled.
    pub unplugs: u64,
    /// Times the cable was put back (a new pty linked at the same path).
    pub replugs: u64,
    /// Times the device rebooted on a Reset command from the host.
    pub resets: u64,
    /// Fault contents drawn again (see [`crate::faults`]).
    pub redraws: u64,
    /// Writes for which no draw met the rules of [`crate::faults`] (should be 0).
    pub unsettled: u64,
    /// Damaged frames sent intact instead (see [`crate::faults`]).
    pub withdrawn: u64,
    /// Bytes the pty did not take (its queue was full).
    pub overflow_bytes: u64,
    /// Bytes not delivered because the host's port ran at another speed.
    pub mismatched_bytes: u64,
    /// Bytes the host had not read when the pty was closed at an unplug.
    pub unread_at_unplug: u64,
    /// How late the emulator's waits for its due instants ended ([`crate::waker`]).
    pub lateness: crate::waker::Lateness,
}

/// What becomes of the pending frames the host has not read when they are settled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Settle {
    /// The cable was pulled: they are lost (`unplugged`).
    Unplug,
    /// The emulator stops: they are `unread`.
    Unread,
}

/// Gap between the two parts of a split write, ns.
pub const SPLIT_GAP_NS: u64 = 200_000;
/// How long an unplug waits at most for the host to read what reached its tty, ns.
pub const DRAIN_TIMEOUT_NS: u64 = 500_000_000;
/// An unplug closes the pty once the host's queue has been empty and nothing was written for
/// this long, ns.
const DRAIN_QUIET_NS: u64 = 20_000_000;

/// Whether the cable is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Plug {
    /// Connected.
    In,
    /// Pulled at `since` (ns): nothing is written, the host reads what it has; the pty closes
    /// when it has (or at `since` + [`DRAIN_TIMEOUT_NS`]).
    Draining { since: u64 },
    /// Out; a new pty at `replug_at` (ns).
    Out { replug_at: u64 },
}

/// A frame whose fate is not known yet: its bytes are `start..end` of what was pushed to the
/// line on this connection (empty if none were).
#[derive(Debug, Clone, Copy)]
struct Pending {
    rec: SentFrame,
    start: u64,
    end: u64,
}

struct Connected {
    pty: Pty,
    _link: Link,
}

struct Emulator {
    cfg: EmulatorConfig,
    dev: Mti10,
    line: LinkModel,
    conn: Option<Connected>,
    decoder: FrameDecoder,
    rng: ChaCha8Rng,
    sim: Simulator,
    boot_ns: u64,
    stf0: u32,
    pc: u16,
    next_tick: Option<u64>,
    packet_index: u64,
    log: Option<std::io::BufWriter<std::fs::File>>,
    stats: EmulatorStats,
    speed_ok: bool,
    speed_checked_ns: u64,
    plug: Plug,
    injector: Injector,
    /// Frames written in two parts so far (their cut cycles with it).
    split_count: u64,
    /// Bytes pushed to the line on this connection.
    pushed: u64,
    /// Bytes taken from the line for the pty on this connection (written or lost).
    offered: u64,
    /// When bytes were last written to the pty, ns.
    last_write_ns: u64,
    pending: VecDeque<Pending>,
    /// This connection follows an unplug.
    replugged: bool,
    /// The host has taken the device out of measurement since this connection began.
    listening: bool,
}

impl Emulator {
    fn device_ticks(&self, host_ns: u64) -> u64 {
        let dt = host_ns.saturating_sub(self.boot_ns) as f64;
        (dt * (1.0 + self.cfg.options.drift_ppm * 1e-6) / 1e5) as u64
    }

    fn host_ns_of_tick(&self, tick: u64) -> u64 {
        self.boot_ns + (tick as f64 * 1e5 / (1.0 + self.cfg.options.drift_ppm * 1e-6)) as u64
    }

    fn period_ticks(&self) -> u64 {
        self.dev
            .packet_rate()
            .map_or(100, |r| (10_000 / u64::from(r.max(1))).max(1))
    }

    fn open_pty(&mut self) -> Result<(), EmulatorError> {
        // frames made while unplugged carry no bytes of any connection: log them now, before
        // this connection's byte counts start from 0 again
        self.settle_pending(u64::MAX, Settle::Unread)?;
        let err = |source| EmulatorError::Pty {
            link: self.cfg.options.pty.clone(),
            source,
        };
        let pty = Pty::open().map_err(err)?;
        let link = Link::create(&self.cfg.options.pty, pty.slave_path()).map_err(err)?;
        tracing::info!(link = %self.cfg.options.pty.display(), tty = %pty.slave_path().display(), "pty ready");
        self.conn = Some(Connected { pty, _link: link });
        self.decoder.clear();
        self.speed_checked_ns = 0;
        self.plug = Plug::In;
        self.injector.reset();
        self.pushed = 0;
        self.offered = 0;
        Ok(())
    }

    /// Bytes offered to the pty on this connection that the host has read (or that were
    /// lost on the way).
    fn read_upto(&self) -> u64 {
        let queued = self
            .conn
            .as_ref()
            .and_then(|c| c.pty.slave_queued())
            .unwrap_or(0);
        self.offered.saturating_sub(queued as u64)
    }

    /// Logs the frames at the front whose fate is known.
    fn confirm(&mut self) -> Result<(), EmulatorError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let upto = self.read_upto();
        while let Some(p) = self.pending.front()
            && p.end <= upto
        {
            let rec = p.rec;
            self.pending.pop_front();
            self.write_record(&rec)?;
        }
        Ok(())
    }

    /// Logs every pending frame: those not read by `upto` get `unplugged` (at an unplug) or
    /// `unread` (at the end).
    fn settle_pending(&mut self, upto: u64, at: Settle) -> Result<(), EmulatorError> {
        while let Some(mut p) = self.pending.pop_front() {
            if p.end > upto {
                if at == Settle::Unplug {
                    if !p.rec.unplugged {
                        self.stats.unplugged += 1;
                    }
                    p.rec.unplugged = true;
                } else {
                    p.rec.unread = true;
                }
            }
            self.write_record(&p.rec)?;
        }
        Ok(())
    }

    fn write_record(&mut self, rec: &SentFrame) -> Result<(), EmulatorError> {
        if let Some(log) = self.log.as_mut()
            && let Err(source) = log.write_all(rec.json_line().as_bytes())
        {
            let path = self.cfg.options.log_sent.clone().unwrap_or_default();
            return Err(EmulatorError::Log { path, source });
        }
        Ok(())
    }

    /// The cable is pulled at `now`: what is in the UART and converter is lost.
    fn unplug(&mut self, now: u64) {
        tracing::info!(for_s = self.cfg.options.unplug_for, "unplugged");
        self.plug = Plug::Draining { since: now };
        self.stats.unplugs += 1;
        self.line.clear();
        let offered = self.offered;
        for p in self.pending.iter_mut().filter(|p| p.end > offered) {
            if !p.rec.unplugged {
                self.stats.unplugged += 1;
            }
            p.rec.unplugged = true;
        }
    }

    /// While unplugging: closes the pty once the host has read what reached it.
    fn drain(&mut self, now: u64) -> Result<(), EmulatorError> {
        let Plug::Draining { since } = self.plug else {
            return Ok(());
        };
        let queued = self
            .conn
            .as_ref()
            .and_then(|c| c.pty.slave_queued())
            .unwrap_or(0);
        let quiet = now.saturating_sub(self.last_write_ns.max(since)) >= DRAIN_QUIET_NS;
        if !(queued == 0 && quiet) && now < since + DRAIN_TIMEOUT_NS {
            return Ok(());
        }
        if queued > 0 {
            tracing::warn!(
                bytes = queued,
                "the host did not read what reached its tty before the unplug; lost"
            );
            self.stats.unread_at_unplug += queued as u64;
        }
        let upto = self.offered.saturating_sub(queued as u64);
        self.settle_pending(upto, Settle::Unplug)?;
        self.conn = None;
        let replug_at = (since + (self.cfg.options.unplug_for * 1e9) as u64).max(now);
        self.plug = Plug::Out { replug_at };
        tracing::debug!(waited_ms = (now - since) / 1_000_000, "pty closed");
        Ok(())
    }

    fn replug(&mut self) -> Result<(), EmulatorError> {
        self.open_pty()?;
        self.replugged = true;
        self.stats.replugs += 1;
        self.listening = self.dev.state != State::Measurement;
        tracing::info!("plugged in again");
        Ok(())
    }

    fn reboot(&mut self, now: u64) {
        self.boot_ns = now;
        self.stf0 = self.rng.random();
        self.pc = 0;
        self.next_tick = None;
    }

    fn start_measuring(&mut self, now: u64) {
        let period = self.period_ticks();
        let t = self.device_ticks(now);
        self.next_tick = Some(t.div_ceil(period) * period);
        self.packet_index = 0;
        let rate = f64::from(self.dev.packet_rate().unwrap_or(100));
        if (self.sim.rate_hz() - rate).abs() > 1e-9 {
            self.sim = Simulator::new(&SimConfig {
                rate_hz: rate,
                seed: self.cfg.seed,
                profile: self.cfg.options.profile,
                noise: self.cfg.noise,
            });
        }
        tracing::info!(rate_hz = rate, baud = self.dev.baud, "measuring");
    }

    fn apply(&mut self, actions: Vec<Action>, now: u64) -> Result<(), EmulatorError> {
        for a in actions {
            match a {
                Action::Send(m) => {
                    if self.plug != Plug::In {
                        continue; // the cable is out
                    }
                    tracing::debug!(message = m.name(), "sending");
                    let bytes = m.to_frame()?;
                    let w = self.injector.message(&bytes, &mut self.rng);
                    self.stats.garbage_bytes += w.garbage as u64;
                    self.stats.redraws += u64::from(w.redraws);
                    self.stats.unsettled += u64::from(w.unsettled);
                    self.pushed += w.bytes.len() as u64;
                    self.line.push(now, w.bytes);
                }
                Action::Reboot => {
                    tracing::info!("reset");
                    self.stats.resets += 1;
                    self.reboot(now);
                }
                Action::StartMeasuring => self.start_measuring(now),
            }
        }
        if self.dev.state != State::Measurement {
            self.next_tick = None;
            self.listening = true;
        }
        Ok(())
    }

    /// Whether the driver's port speed matches the device's line rate (checked every 20 ms).
    fn speed_matches(&mut self, now: u64) -> bool {
        if now.saturating_sub(self.speed_checked_ns) > 20_000_000 {
            self.speed_checked_ns = now;
            let want = self.dev.baud;
            self.speed_ok = self
                .conn
                .as_ref()
                .and_then(|c| c.pty.slave_baud())
                .is_none_or(|b| b == 0 || b == want);
        }
        self.speed_ok
    }

    fn read_input(&mut self, now: u64) -> Result<(), EmulatorError> {
        let mut buf = [0u8; 1024];
        loop {
            let n = match &self.conn {
                Some(c) => c.pty.read(&mut buf).unwrap_or(0),
                None => return Ok(()),
            };
            if n == 0 {
                return Ok(());
            }
            if self.plug != Plug::In || !self.speed_matches(now) {
                continue; // at another speed the bytes are noise
            }
            self.decoder.push(buf.get(..n).unwrap_or_default());
            let mut msgs = Vec::new();
            while let Some(f) = self.decoder.next_frame() {
                msgs.push(Message::from_frame(&f).ok());
            }
            for m in msgs {
                let actions = self.dev.handle(m, now);
                self.apply(actions, now)?;
            }
        }
    }

    fn sample_frame(&mut self, tick: u64) -> Result<(Vec<u8>, u16, u32), EmulatorError> {
        let s = self.sim.next_sample();
        let stf = self.stf0.wrapping_add(tick as u32);
        let pc = self.cfg.options.counter_start.wrapping_add(self.pc);
        self.pc = self.pc.wrapping_add(1);
        let m = MtData2 {
            packet_counter: Some(pc),
            sample_time_fine: Some(stf),
            sample_time_coarse: Some((tick / 10_000) as u32),
            acceleration: Some(s.acc),
            acceleration_hr: Some(s.acc),
            rate_of_turn: Some(s.gyr),
            rate_of_turn_hr: Some(s.gyr),
            magnetic_field: Some(s.mag),
            temperature: Some(s.temperature),
            status_word: Some(s.status_word),
            status_byte: Some(s.status_word as u8),
            delta_v: Some(s.acc.map(|a| a / self.sim.rate_hz())),
            delta_q: Some([1.0, 0.0, 0.0, 0.0]),
            utc_time: Some(mti_xbus::UtcTime {
                ns: 0,
                year: 2024,
                month: 1,
                day: 1,
                hour: 0,
                minute: 0,
                second: 0,
                flags: 0,
            }),
            ..MtData2::default()
        };
        let rate = u64::from(self.dev.packet_rate().unwrap_or(100).max(1));
        let index = self.packet_index;
        self.packet_index += 1;
        // An output below the packet rate goes in when its own grid ticks over.
        let due = |o: &OutputSetting| {
            o.rate == OutputSetting::EVERY_PACKET
                || index == 0
                || index * u64::from(o.rate) / rate != (index - 1) * u64::from(o.rate) / rate
        };
        let xdis: Vec<_> = self
            .dev
            .outputs
            .iter()
            .filter(|o| due(o))
            .map(|o| o.xdi)
            .collect();
        let mut payload = Vec::new();
        if let Err(e) = m.encode(&xdis, &mut payload) {
            tracing::warn!(error = %e, "an output did not encode; sending the others");
            payload.clear();
            for x in &xdis {
                if let Some(v) = x.data_type().and_then(|t| m.value_of(t)) {
                    let _ = mti_xbus::encode_packet(*x, &v, &mut payload);
                } else if x.data_type() == Some(DataType::PacketCounter) {
                    let _ = mti_xbus::encode_packet(*x, &PacketValue::U16(pc), &mut payload);
                }
            }
        }
        let frame = mti_xbus::frame_bytes(mti_xbus::mid::MT_DATA2, &payload)
            .map_err(mti_xbus::MessageError::from)?;
        Ok((frame, pc, stf))
    }

    fn produce_samples(&mut self, now: u64) -> Result<(), EmulatorError> {
        while let Some(tick) = self.next_tick {
            let t_ns = self.host_ns_of_tick(tick);
            if t_ns > now {
                break;
            }
            let (frame, pc, stf) = self.sample_frame(tick)?;
            self.next_tick = Some(tick + self.period_ticks());
            let rng = &mut self.rng;
            let dropped = rng.random::<f64>() < self.cfg.options.drop_rate;
            let corrupted = !dropped && rng.random::<f64>() < self.cfg.options.corrupt_rate;
            let byte_dropped = !dropped && chance(rng, self.cfg.options.drop_bytes_rate);
            let false_preamble = !dropped && chance(rng, self.cfg.options.false_preamble_rate);
            let garbage = if !dropped && chance(rng, self.cfg.options.garbage_rate) {
                rng.random_range(1..=self.cfg.options.garbage_max.max(1))
            } else {
                0
            };
            let cut_off = self.plug != Plug::In;
            let mut rec = SentFrame {
                pc,
                stf,
                t_ns,
                corrupted,
                dropped,
                byte_dropped,
                unplugged: cut_off || (self.replugged && !self.listening),
                ..SentFrame::default()
            };
            let start = self.pushed;
            if !dropped && !cut_off {
                let faults = FrameFaults {
                    corrupt: corrupted,
                    drop_byte: byte_dropped,
                    false_preamble,
                    garbage,
                };
                let w = self.injector.frame(&frame, faults, &mut self.rng);
                if w.corrupted != corrupted || w.byte_dropped != byte_dropped {
                    self.stats.withdrawn += 1;
                    tracing::debug!(pc, "damage withdrawn: it would hide later frames");
                }
                rec.corrupted = w.corrupted;
                rec.byte_dropped = w.byte_dropped;
                rec.garbage = w.garbage as u64;
                rec.false_preamble = w.false_preamble as u64;
                rec.skipped_bytes = w.skipped;
                rec.bad_checksums = w.bad_checksums;
                rec.bad_headers = w.bad_headers;
                self.stats.false_preambles += u64::from(w.false_preamble > 0);
                self.stats.garbage_bytes += w.garbage as u64;
                self.stats.redraws += u64::from(w.redraws);
                if w.unsettled {
                    self.stats.unsettled += 1;
                    tracing::warn!(pc, "no fault draw left the stream unambiguous");
                }
                self.pushed += w.bytes.len() as u64;
                let frame_len = w.bytes.len() - w.frame_start;
                if self.cfg.options.split_writes && frame_len >= 2 {
                    let k = 1 + (self.split_count % (frame_len as u64 - 1)) as usize;
                    self.split_count += 1;
                    self.stats.split += 1;
                    rec.split = k as u64;
                    let mut first = w.bytes;
                    let second = first.split_off(w.frame_start + k);
                    self.line.push_split(t_ns, first, second, SPLIT_GAP_NS);
                } else {
                    self.line.push(t_ns, w.bytes);
                }
            }
            self.stats.frames += 1;
            self.stats.corrupted += u64::from(rec.corrupted);
            self.stats.dropped += u64::from(dropped);
            self.stats.byte_dropped += u64::from(rec.byte_dropped);
            self.stats.unplugged += u64::from(rec.unplugged);
            self.pending.push_back(Pending {
                rec,
                start,
                end: self.pushed,
            });
        }
        Ok(())
    }

    /// Marks the frames whose bytes `a..b` (of this connection's stream) did not reach the
    /// host.
    fn lost(&mut self, a: u64, b: u64) {
        for p in self
            .pending
            .iter_mut()
            .filter(|p| p.start < b && p.end > a && p.start < p.end)
        {
            if !p.rec.line_dropped {
                self.stats.line_dropped += 1;
            }
            p.rec.line_dropped = true;
        }
    }

    fn deliver(&mut self, now: u64) {
        if self.plug != Plug::In {
            return;
        }
        loop {
            let bytes = self.line.take_due(now);
            if bytes.is_empty() {
                return;
            }
            let start = self.offered;
            let len = bytes.len() as u64;
            self.offered += len;
            let n = if self.speed_matches(now) {
                let n = self
                    .conn
                    .as_ref()
                    .map_or(0, |c| c.pty.write(&bytes).unwrap_or(0));
                self.stats.overflow_bytes += len - (n as u64).min(len);
                n as u64
            } else {
                self.stats.mismatched_bytes += len;
                0
            };
            if n < len {
                self.lost(start + n, start + len);
            }
            self.last_write_ns = now;
        }
    }
}

/// A draw with probability `p`; none is made when `p` is 0, so a seed gives the same draws
/// as before a fault option existed as long as it is off.
fn chance(rng: &mut ChaCha8Rng, p: f64) -> bool {
    p > 0.0 && rng.random::<f64>() < p
}

/// Runs the emulator until `stop` is raised.
pub fn run(cfg: EmulatorConfig, stop: &AtomicBool) -> Result<EmulatorStats, EmulatorError> {
    // Deliver on time: the default 50 µs timer slack would add to every arrival delay.
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument and affects only this thread.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong);
    }
    let now = monotonic_ns();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(7);
    let burst = (cfg.options.burst_ms > 0.0).then(|| Burst {
        period_ns: cfg.options.burst_ms * 1e6,
        phase_ns: now + rng.random_range(0..((cfg.options.burst_ms * 1e6) as u64).max(1)),
        packet: cfg.options.usb_packet,
        drift: -35e-6,
    });
    let log = match &cfg.options.log_sent {
        Some(p) => Some(std::io::BufWriter::new(std::fs::File::create(p).map_err(
            |source| EmulatorError::Log {
                path: p.clone(),
                source,
            },
        )?)),
        None => None,
    };
    let mut dev = Mti10::new(cfg.options.rate, cfg.options.baud, now);
    dev.ignore_goto_config = cfg.options.ignore_goto_config;
    dev.device_id = cfg.device_id;
    let sim = Simulator::new(&SimConfig {
        rate_hz: f64::from(dev.packet_rate().unwrap_or(100)),
        seed: cfg.seed,
        profile: cfg.options.profile,
        noise: cfg.noise,
    });
    let stf0 = cfg.options.stf_start.unwrap_or_else(|| rng.random());
    let mut e = Emulator {
        line: LinkModel::new(cfg.options.baud, burst),
        dev,
        conn: None,
        decoder: FrameDecoder::new(),
        rng,
        sim,
        boot_ns: now,
        stf0,
        pc: 0,
        next_tick: None,
        packet_index: 0,
        log,
        stats: EmulatorStats::default(),
        speed_ok: true,
        speed_checked_ns: 0,
        plug: Plug::In,
        injector: Injector::new(),
        split_count: 0,
        pushed: 0,
        offered: 0,
        last_write_ns: 0,
        pending: VecDeque::new(),
        replugged: false,
        listening: true,
        cfg,
    };
    e.open_pty()?;
    let start = now;
    let mut unplug_at = e.cfg.options.unplug_after.map(|s| start + (s * 1e9) as u64);
    let mut last_flush = now;
    let mut waker = crate::waker::Waker::new();
    while !stop.load(Ordering::Relaxed) {
        let now = monotonic_ns();
        if let Some(t) = unplug_at
            && now >= t
        {
            if e.plug == Plug::In {
                e.unplug(now);
            }
            unplug_at = e.cfg.options.unplug_every.map(|s| t + (s * 1e9) as u64);
        }
        e.drain(now)?;
        if let Plug::Out { replug_at } = e.plug
            && now >= replug_at
        {
            e.replug()?;
        }
        let baud_before = e.dev.baud;
        let actions = e.dev.tick(now);
        if e.dev.baud != baud_before {
            e.line.set_baud(e.dev.baud);
        }
        e.apply(actions, now)?;
        e.read_input(now)?;
        e.produce_samples(now)?;
        e.deliver(now);
        e.confirm()?;
        if now - last_flush > 100_000_000 {
            last_flush = now;
            if let Some(l) = e.log.as_mut() {
                let _ = l.flush();
            }
        }
        let next = [
            e.next_tick.map(|t| e.host_ns_of_tick(t)),
            e.line.next_due(),
            e.dev.next_timer(),
            unplug_at,
            match e.plug {
                Plug::In => (!e.pending.is_empty()).then_some(now + 10_000_000),
                Plug::Draining { .. } => Some(now + 2_000_000),
                Plug::Out { replug_at } => Some(replug_at),
            },
        ]
        .into_iter()
        .flatten()
        .min()
        .unwrap_or(now + 50_000_000);
        waker.wait(e.conn.as_ref().map(|c| c.pty.master_fd()), next);
    }
    e.stats.lateness = waker.lateness();
    let upto = e.read_upto();
    e.settle_pending(upto, Settle::Unread)?;
    if let (Some(l), Some(path)) = (e.log.as_mut(), e.cfg.options.log_sent.clone()) {
        l.flush()
            .map_err(|source| EmulatorError::Log { path, source })?;
    }
    Ok(e.stats)
}
