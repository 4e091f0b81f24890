//! `mti-driver emulate`: an MTi-10 on a pseudo-terminal, at the byte level.
//!
//! The slave tty is reachable through a symlink (`--pty LINK`). The device boots with a
//! WakeUp, waits 500 ms for WakeUpAck, then measures with its stored configuration; it
//! answers the configuration messages ([`mti10`]), streams MTData2 holding exactly the
//! applied outputs in their precisions, with samples from the [`Simulator`].
//!
//! Baud rate: a pty has none, so it is emulated. Bytes leave at the configured line rate
//! (10 bits per byte, [`link`]), the bandwidth check gives Error 41, and the emulator reads
//! the speed the driver set on the slave (TCGETS2): at another speed it neither hears the
//! driver nor delivers bytes, as a real line would give only garbage. So probing and
//! SetBaudrate + Reset behave as with a device.
//!
//! Unplug (`--unplug-after S --unplug-for S`, once): the pty is closed and the symlink
//! removed, then a new pty is linked at the same path. The device stays powered meanwhile
//! (it keeps measuring, its PacketCounter keeps counting), as when the cable between the
//! host and a separately powered IMU is pulled, so the gap is exactly measurable.
//!
//! `--log-sent FILE`: one JSON object per MTData2 frame the device produced:
//! `{"pc":…, "stf":…, "t_ns":…, "corrupted":…, "dropped":…, "unplugged":…}` where `t_ns` is
//! the true sample instant (`CLOCK_MONOTONIC` ns).

pub mod link;
pub mod mti10;
pub mod pty;

use crate::sim::{NoiseConfig, Profile, SimConfig, Simulator};
use crate::xbus::{DataType, FrameDecoder, Message, MtData2, OutputSetting, PacketValue};
use link::{Burst, LinkModel};
use mti_schemas::time::monotonic_ns;
use mti10::{Action, Mti10, State};
use pty::{Link, Pty};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use thiserror::Error;

/// Everything `mti-driver emulate` takes.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// The symlink to create for the slave tty.
    pub link: PathBuf,
    /// Output rate at power-up, Hz.
    pub rate_hz: u16,
    /// Motion of the simulated samples.
    pub profile: Profile,
    /// Line rate at power-up, Bd.
    pub baud: u32,
    /// Seed of the simulator and of the fault draws.
    pub seed: u64,
    /// Device clock error, ppm (its 10 kHz clock runs this much fast).
    pub drift_ppm: f64,
    /// Error levels of the simulator.
    pub noise: NoiseConfig,
    /// Probability that an MTData2 frame gets one byte changed (0–1).
    pub corrupt_rate: f64,
    /// Probability that an MTData2 frame is not sent (0–1).
    pub drop_rate: f64,
    /// USB-serial converter latency timer, ms (0: no converter, each frame arrives when
    /// its last byte is on the line).
    pub burst_ms: f64,
    /// Bytes of a full USB packet that the converter sends at once (0: timer only).
    pub usb_packet: usize,
    /// Unplug this long after the start, s.
    pub unplug_after: Option<f64>,
    /// Stay unplugged this long, s.
    pub unplug_for: f64,
    /// Where to log the frames sent (JSON lines).
    pub log_sent: Option<PathBuf>,
    /// Ignore this many GoToConfig while measuring (to exercise the Reset fallback).
    pub ignore_goto_config: u32,
    /// PacketCounter at power-up (to test wrapping soon).
    pub counter_start: u16,
    /// SampleTimeFine at power-up, ticks; `None`: from the seed.
    pub stf_start: Option<u32>,
}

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
    Encode(#[from] crate::xbus::MessageError),
}

/// What the emulator did, for its final log line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    /// MTData2 frames produced.
    pub frames: u64,
    /// Of those, corrupted.
    pub corrupted: u64,
    /// Of those, not sent.
    pub dropped: u64,
    /// Of those, produced while unplugged.
    pub unplugged: u64,
    /// Bytes the pty did not take (its queue was full).
    pub overflow_bytes: u64,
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
}

impl Emulator {
    fn device_ticks(&self, host_ns: u64) -> u64 {
        let dt = host_ns.saturating_sub(self.boot_ns) as f64;
        (dt * (1.0 + self.cfg.drift_ppm * 1e-6) / 1e5) as u64
    }

    fn host_ns_of_tick(&self, tick: u64) -> u64 {
        self.boot_ns + (tick as f64 * 1e5 / (1.0 + self.cfg.drift_ppm * 1e-6)) as u64
    }

    fn period_ticks(&self) -> u64 {
        self.dev
            .packet_rate()
            .map_or(100, |r| (10_000 / u64::from(r.max(1))).max(1))
    }

    fn open_pty(&mut self) -> Result<(), EmulatorError> {
        let err = |source| EmulatorError::Pty {
            link: self.cfg.link.clone(),
            source,
        };
        let pty = Pty::open().map_err(err)?;
        let link = Link::create(&self.cfg.link, pty.slave_path()).map_err(err)?;
        tracing::info!(link = %self.cfg.link.display(), tty = %pty.slave_path().display(), "pty ready");
        self.conn = Some(Connected { pty, _link: link });
        self.decoder.clear();
        self.speed_checked_ns = 0;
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
                profile: self.cfg.profile,
                noise: self.cfg.noise,
            });
        }
        tracing::info!(rate_hz = rate, baud = self.dev.baud, "measuring");
    }

    fn apply(&mut self, actions: Vec<Action>, now: u64) -> Result<(), EmulatorError> {
        for a in actions {
            match a {
                Action::Send(m) => {
                    tracing::debug!(message = m.name(), "sending");
                    let bytes = m.to_frame()?;
                    self.line.push(now, bytes);
                }
                Action::Reboot => {
                    tracing::info!("reset");
                    self.reboot(now);
                }
                Action::StartMeasuring => self.start_measuring(now),
            }
        }
        if self.dev.state != State::Measurement {
            self.next_tick = None;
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
            if !self.speed_matches(now) {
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
        let pc = self.cfg.counter_start.wrapping_add(self.pc);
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
            utc_time: Some(crate::xbus::UtcTime {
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
                    let _ = crate::xbus::encode_packet(*x, &v, &mut payload);
                } else if x.data_type() == Some(DataType::PacketCounter) {
                    let _ = crate::xbus::encode_packet(*x, &PacketValue::U16(pc), &mut payload);
                }
            }
        }
        let frame = crate::xbus::frame_bytes(crate::xbus::mid::MT_DATA2, &payload)
            .map_err(crate::xbus::MessageError::from)?;
        Ok((frame, pc, stf))
    }

    fn produce_samples(&mut self, now: u64) -> Result<(), EmulatorError> {
        while let Some(tick) = self.next_tick {
            let t_ns = self.host_ns_of_tick(tick);
            if t_ns > now {
                break;
            }
            let (mut frame, pc, stf) = self.sample_frame(tick)?;
            self.next_tick = Some(tick + self.period_ticks());
            let dropped = self.rng.random::<f64>() < self.cfg.drop_rate;
            let corrupted = !dropped && self.rng.random::<f64>() < self.cfg.corrupt_rate;
            if corrupted {
                let i = self.rng.random_range(0..frame.len());
                let x: u8 = self.rng.random_range(1..=255);
                if let Some(b) = frame.get_mut(i) {
                    *b ^= x;
                }
            }
            let unplugged = self.conn.is_none();
            self.stats.frames += 1;
            self.stats.corrupted += u64::from(corrupted);
            self.stats.dropped += u64::from(dropped);
            self.stats.unplugged += u64::from(unplugged);
            if !dropped && !unplugged {
                self.line.push(t_ns, frame);
            }
            if let Some(log) = self.log.as_mut() {
                let line = format!(
                    "{{\"pc\":{pc},\"stf\":{stf},\"t_ns\":{t_ns},\"corrupted\":{corrupted},\"dropped\":{dropped},\"unplugged\":{unplugged}}}\n"
                );
                let r = log.write_all(line.as_bytes());
                if let (Err(source), Some(path)) = (r, self.cfg.log_sent.clone()) {
                    return Err(EmulatorError::Log { path, source });
                }
            }
        }
        Ok(())
    }

    fn deliver(&mut self, now: u64) {
        let bytes = self.line.take_due(now);
        if bytes.is_empty() || !self.speed_matches(now) {
            return;
        }
        if let Some(c) = &self.conn {
            let n = c.pty.write(&bytes).unwrap_or(0);
            self.stats.overflow_bytes += (bytes.len() - n.min(bytes.len())) as u64;
        }
    }
}

fn wait(fd: Option<libc::c_int>, until_ns: u64) {
    let now = monotonic_ns();
    let dt = until_ns.saturating_sub(now).min(50_000_000);
    let ts = libc::timespec {
        tv_sec: (dt / 1_000_000_000) as libc::time_t,
        tv_nsec: (dt % 1_000_000_000) as libc::c_long,
    };
    let mut pfd = libc::pollfd {
        fd: fd.unwrap_or(-1),
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: ppoll reads one valid pollfd (a negative fd is ignored) and the timespec; the
    // signal mask pointer may be null.
    unsafe {
        libc::ppoll(&mut pfd, 1, &ts, std::ptr::null());
    }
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
    let burst = (cfg.burst_ms > 0.0).then(|| Burst {
        period_ns: cfg.burst_ms * 1e6,
        phase_ns: now + rng.random_range(0..((cfg.burst_ms * 1e6) as u64).max(1)),
        packet: cfg.usb_packet,
        drift: -35e-6,
    });
    let log = match &cfg.log_sent {
        Some(p) => Some(std::io::BufWriter::new(std::fs::File::create(p).map_err(
            |source| EmulatorError::Log {
                path: p.clone(),
                source,
            },
        )?)),
        None => None,
    };
    let mut dev = Mti10::new(cfg.rate_hz, cfg.baud, now);
    dev.ignore_goto_config = cfg.ignore_goto_config;
    let sim = Simulator::new(&SimConfig {
        rate_hz: f64::from(dev.packet_rate().unwrap_or(100)),
        seed: cfg.seed,
        profile: cfg.profile,
        noise: cfg.noise,
    });
    let stf0 = cfg.stf_start.unwrap_or_else(|| rng.random());
    let mut e = Emulator {
        line: LinkModel::new(cfg.baud, burst),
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
        cfg,
    };
    e.open_pty()?;
    let start = now;
    let mut unplug_at = e.cfg.unplug_after.map(|s| start + (s * 1e9) as u64);
    let mut replug_at: Option<u64> = None;
    let mut last_flush = now;
    while !stop.load(Ordering::Relaxed) {
        let now = monotonic_ns();
        if let Some(t) = unplug_at
            && now >= t
        {
            tracing::info!(for_s = e.cfg.unplug_for, "unplugged");
            e.conn = None;
            e.line.clear();
            unplug_at = None;
            replug_at = Some(now + (e.cfg.unplug_for * 1e9) as u64);
        }
        if let Some(t) = replug_at
            && now >= t
        {
            replug_at = None;
            e.open_pty()?;
            tracing::info!("plugged in again");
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
            replug_at,
        ]
        .into_iter()
        .flatten()
        .min()
        .unwrap_or(now + 50_000_000);
        wait(e.conn.as_ref().map(|c| c.pty.master_fd()), next);
    }
    if let (Some(l), Some(path)) = (e.log.as_mut(), e.cfg.log_sent.clone()) {
        l.flush()
            .map_err(|source| EmulatorError::Log { path, source })?;
    }
    Ok(e.stats)
}
