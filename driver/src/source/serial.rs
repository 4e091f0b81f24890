//! A real MTi-10 on a serial port as a sample source: MTData2 → `RawImuSample`.
//!
//! Counters: SampleTimeFine is unwrapped to 64 bits; PacketCounter too, guided by the
//! SampleTimeFine elapsed across long gaps (so an outage longer than 32768 packets still
//! counts right). Every PacketCounter step above 1 adds to `lost_frames`. A device that
//! restarted (its SampleTimeFine went back) is rebased so both counters keep increasing.
//!
//! Stamps: SampleTimeFine (device ns) mapped onto `CLOCK_MONOTONIC` by the
//! [`ClockMapper`], fed with the arrival time minus the frame's time on the wire at the line
//! rate (the device samples, then sends). `recv_ns` is when the read that completed the frame
//! returned.
//!
//! Unplug: a read error drops the port; the source reopens it with a backoff of 0.1 s
//! doubling to 1 s, repeats the handshake, and resumes in the same driver session. The gap is
//! visible to consumers as a PacketCounter jump between consecutive `seq`s, and in
//! `lost_frames` (logged at each resume and when the source stops).

use super::burst::BurstDetector;
use super::clock::{ClockMapper, Unwrapper};
use super::sim::sleep_until;
use super::{Source, SourceSample};
use crate::device::port;
use crate::device::{Connection, DeviceError, DeviceInfo, SetupRequest};
use crate::xbus::{DecoderStats, ErrorCode, Message, MtData2, mid};
use mti_schemas::RawImuSample;
use mti_schemas::flags::present;
use mti_schemas::time::monotonic_ns;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// First reconnect delay.
const BACKOFF_MIN: Duration = Duration::from_millis(100);
/// Longest reconnect delay.
const BACKOFF_MAX: Duration = Duration::from_secs(1);
/// SampleTimeFine ticks per second.
const TICKS_PER_S: f64 = 10_000.0;

/// Where and how to reach the device.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialSettings {
    /// Port path or `auto`.
    pub port: String,
    /// The handshake's request (baud rate, outputs).
    pub request: SetupRequest,
}

/// What the serial source counted over its life (all connections).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SerialStats {
    /// MTData2 frames turned into samples.
    pub samples: u64,
    /// Frames missing according to PacketCounter (steps above 1).
    pub lost_frames: u64,
    /// Frames with a repeated PacketCounter (skipped).
    pub duplicate_frames: u64,
    /// MTData2 frames with a valid checksum whose payload did not decode.
    pub bad_mtdata2: u64,
    /// Decoder counters summed over every connection.
    pub decoder: DecoderStats,
    /// Successful reconnections after the first connection.
    pub reconnects: u64,
    /// Times the device restarted (its SampleTimeFine went back).
    pub device_restarts: u64,
}

/// Unwraps PacketCounter and SampleTimeFine and counts lost frames.
#[derive(Debug, Clone, Default)]
pub struct Counters {
    stf: Unwrapper<32>,
    stf_base: u64,
    last_stf: Option<u64>,
    last_pc: Option<(u64, u16)>,
    /// Frames missing so far.
    pub lost: u64,
    /// Repeated counters so far.
    pub duplicates: u64,
    /// Restarts detected so far.
    pub restarts: u64,
}

impl Counters {
    /// The unwrapped SampleTimeFine (10 kHz ticks) of a reading, and whether the device
    /// restarted before it (the clock went back; the value is then rebased to keep counting).
    pub fn sample_time_fine(&mut self, raw: u32) -> (u64, bool) {
        let mut v = self.stf.unwrap(u64::from(raw)) + self.stf_base;
        let mut restarted = false;
        if let Some(last) = self.last_stf
            && v <= last
        {
            self.stf.reset();
            let first = self.stf.unwrap(u64::from(raw));
            self.stf_base = last + 1 - first.min(last + 1);
            v = first + self.stf_base;
            restarted = true;
            self.restarts += 1;
        }
        self.last_stf = Some(v);
        (v, restarted)
    }

    /// The unwrapped PacketCounter of a reading. `elapsed_ticks` (SampleTimeFine since the
    /// previous frame) and `rate_hz` resolve gaps longer than half the counter range; after a
    /// restart the counter continues at +1 (the loss is unknown and not counted). `None` for
    /// a repeated counter.
    pub fn packet_counter(
        &mut self,
        raw: u16,
        elapsed_ticks: Option<u64>,
        rate_hz: f64,
        restarted: bool,
    ) -> Option<u64> {
        let v = match self.last_pc {
            None => u64::from(raw),
            Some((last, _)) if restarted => last + 1,
            Some((last, last_raw)) => {
                let mut d = u64::from(raw.wrapping_sub(last_raw));
                if let Some(dt) = elapsed_ticks
                    && rate_hz > 0.0
                {
                    let expected = dt as f64 * rate_hz / TICKS_PER_S;
                    if expected > 32_768.0 {
                        let k = ((expected - d as f64) / 65_536.0).round().max(0.0);
                        d += k as u64 * 65_536;
                    }
                }
                if d == 0 {
                    self.duplicates += 1;
                    return None;
                }
                self.lost += d - 1;
                last + d
            }
        };
        self.last_pc = Some((v, raw));
        Some(v)
    }
}

/// The serial device as a [`Source`].
pub struct SerialSource {
    settings: SerialSettings,
    /// The candidate port the connection is on.
    port_in_use: Option<String>,
    conn: Option<Connection>,
    info: Option<DeviceInfo>,
    last_baud: Option<u32>,
    pending: VecDeque<SourceSample>,
    counters: Counters,
    clock: ClockMapper,
    bursts: BurstDetector,
    scratch: MtData2,
    stats: SerialStats,
    closed: DecoderStats,
    lost_at_drop: Option<(Instant, u64)>,
    last_status: Instant,
}

fn add(a: DecoderStats, b: DecoderStats) -> DecoderStats {
    DecoderStats {
        frames: a.frames + b.frames,
        bad_checksums: a.bad_checksums + b.bad_checksums,
        bad_headers: a.bad_headers + b.bad_headers,
        bytes_skipped: a.bytes_skipped + b.bytes_skipped,
        bytes_consumed: a.bytes_consumed + b.bytes_consumed,
    }
}

/// How long the first connection looks for the device asked for among several ports.
const FIND_DEVICE_FOR: Duration = Duration::from_secs(10);

impl SerialSource {
    /// Connects to the device now: a failure here (no port, no answer, a device error) is
    /// returned; later outages are retried.
    pub fn connect(settings: SerialSettings) -> Result<Self, DeviceError> {
        let mut s = Self {
            settings,
            port_in_use: None,
            conn: None,
            info: None,
            last_baud: None,
            pending: VecDeque::new(),
            counters: Counters::default(),
            clock: ClockMapper::new(),
            bursts: BurstDetector::new(),
            scratch: MtData2::default(),
            stats: SerialStats::default(),
            closed: DecoderStats::default(),
            lost_at_drop: None,
            last_status: Instant::now(),
        };
        // Another driver may be asking one of the candidates who it is right now (the port is
        // then busy): a device that is not found among several ports is looked for again a
        // few times before giving up.
        let deadline = Instant::now() + FIND_DEVICE_FOR;
        loop {
            match s.try_connect() {
                Err(DeviceError::DeviceNotFound { .. }) if Instant::now() < deadline => {
                    // a random pause (0.5 to 1.5 × BACKOFF_MIN): two drivers that each hold
                    // the other's device would otherwise retry in lockstep for ever
                    std::thread::sleep(BACKOFF_MIN.mul_f64(rand::random_range(0.5..1.5)));
                }
                r => return r.map(|()| s),
            }
        }
    }

    /// What the device reported at the last handshake.
    pub fn info(&self) -> Option<&DeviceInfo> {
        self.info.as_ref()
    }

    /// Counters so far.
    pub fn stats(&self) -> SerialStats {
        let mut s = self.stats;
        s.decoder = add(
            self.closed,
            self.conn
                .as_ref()
                .map(|c| c.decoder_stats())
                .unwrap_or_default(),
        );
        s.lost_frames = self.counters.lost;
        s.duplicate_frames = self.counters.duplicates;
        s.device_restarts = self.counters.restarts;
        s
    }

    fn try_connect(&mut self) -> Result<(), DeviceError> {
        let candidates = port::candidates(&self.settings.port)?;
        let wanted = self.settings.request.device_id;
        let mut found = Vec::new();
        let mut last = None;
        for path in &candidates {
            match self.connect_to(path) {
                Ok(()) => {
                    if wanted.is_none() && candidates.len() > 1 {
                        tracing::info!(
                            chosen = %path,
                            candidates = %candidates.join(","),
                            "several candidate ports; using the first that answers (give \
                             --device-id to choose)"
                        );
                    }
                    return Ok(());
                }
                Err(e) if candidates.len() > 1 => {
                    tracing::debug!(port = %path, error = %e, "candidate port not taken");
                    found.push(match &e {
                        DeviceError::OtherDevice { found, .. } => format!("{path}: {found}"),
                        e => format!("{path}: {e}"),
                    });
                    last = Some(e);
                }
                Err(e) => return Err(e),
            }
        }
        match (wanted, last) {
            (Some(wanted), _) => Err(DeviceError::DeviceNotFound {
                wanted,
                candidates: candidates.join(", "),
                found: found.join("; "),
            }),
            (None, Some(e)) => Err(e),
            (None, None) => Err(DeviceError::NoXsensPort),
        }
    }

    /// Opens `path` and runs the handshake; the connection is kept if it succeeds.
    fn connect_to(&mut self, path: &str) -> Result<(), DeviceError> {
        let baud = self
            .last_baud
            .or(self.settings.request.baud)
            .unwrap_or(port::PROBE_BAUDS[0]);
        let mut conn = Connection::open(path, baud)?;
        let info = conn.setup(&self.settings.request)?;
        tracing::info!(
            port = %path,
            baud = info.baud,
            rate_hz = info.packet_rate_hz,
            "measuring"
        );
        self.last_baud = Some(info.baud);
        self.port_in_use = Some(path.to_owned());
        self.info = Some(info);
        self.conn = Some(conn);
        Ok(())
    }

    fn drop_connection(&mut self, why: &DeviceError) {
        if let Some(c) = self.conn.take() {
            self.closed = add(self.closed, c.decoder_stats());
        }
        tracing::warn!(error = %why, "device lost; reopening");
        self.lost_at_drop = Some((Instant::now(), self.counters.lost));
    }

    /// Reopens with backoff until connected (true) or stopped (false). Errors that need the
    /// user (device errors) end the source.
    fn reconnect(&mut self, stop: &AtomicBool) -> Result<bool, DeviceError> {
        let mut backoff = BACKOFF_MIN;
        loop {
            if stop.load(Ordering::Relaxed) {
                return Ok(false);
            }
            match self.try_connect() {
                Ok(()) => {
                    self.stats.reconnects += 1;
                    let outage = self.lost_at_drop.map(|(t, _)| t.elapsed().as_secs_f64());
                    tracing::info!(outage_s = outage.map(|s| format!("{s:.2}")), "reconnected");
                    return Ok(true);
                }
                Err(e) if e.is_transient() => {
                    tracing::debug!(error = %e, retry_in_ms = backoff.as_millis() as u64, "reopen failed");
                    if !sleep_until(monotonic_ns() + backoff.as_nanos() as u64, stop) {
                        return Ok(false);
                    }
                    backoff = (backoff * 2).min(BACKOFF_MAX);
                }
                Err(e) => return Err(e),
            }
        }
    }

    fn status(&mut self) {
        if self.last_status.elapsed() >= Duration::from_secs(10) {
            self.last_status = Instant::now();
            let s = self.stats();
            tracing::debug!(
                samples = s.samples,
                lost_frames = s.lost_frames,
                bad_checksums = s.decoder.bad_checksums,
                bytes_skipped = s.decoder.bytes_skipped,
                drift_ppm = format!("{:.2}", self.clock.drift() * 1e6),
                "serial status"
            );
        }
    }

    /// Reads once and converts the frames that completed. A device error that needs the user
    /// is returned; an outage drops the connection.
    fn pump(&mut self) -> Result<(), DeviceError> {
        let Some(conn) = self.conn.as_mut() else {
            return Ok(());
        };
        match conn.fill() {
            Ok(0) => return Ok(()),
            Ok(_) => {}
            Err(e) => {
                self.drop_connection(&e);
                return Ok(());
            }
        }
        let recv_ns = conn.last_read_ns();
        let baud = f64::from(conn.baud().max(1));
        let mut woke = false;
        let mut fatal = None;
        // Frames are taken one at a time: each borrows the decoder only while it is read.
        while let Some(frame) = self.conn.as_mut().and_then(|c| c.decoder().next_frame()) {
            let wire_ns = frame.wire_len() as f64 * 10.0 * 1e9 / baud;
            match frame.mid {
                mid::MT_DATA2 => {
                    let ok = self.scratch.decode_into(frame.payload).is_ok();
                    if ok {
                        self.on_sample(recv_ns, wire_ns as u64);
                    } else {
                        self.stats.bad_mtdata2 += 1;
                    }
                }
                mid::WAKE_UP => woke = true,
                mid::ERROR => {
                    if let Ok(Message::Error { code, .. }) = Message::from_frame(&frame) {
                        if code == ErrorCode::DATA_OVERFLOW
                            || code == ErrorCode::OUTPUT_CONFIG_ERROR
                        {
                            fatal = Some(DeviceError::Device {
                                request: "the measurement",
                                code,
                                detail: String::new(),
                            });
                        } else {
                            tracing::warn!(%code, "the device reported an error while measuring");
                        }
                    }
                }
                _ => {}
            }
        }
        if let Some(e) = fatal {
            return Err(e);
        }
        if woke {
            tracing::warn!("the device restarted (WakeUp while measuring); configuring it again");
            let e = DeviceError::Io {
                port: self.settings.port.clone(),
                what: "measuring",
                source: std::io::Error::other("the device restarted"),
            };
            self.drop_connection(&e);
        }
        Ok(())
    }

    fn on_sample(&mut self, recv_ns: u64, wire_ns: u64) {
        let m = &self.scratch;
        let mut raw = RawImuSample {
            recv_ns,
            ..Default::default()
        };
        let mut restarted = false;
        let mut elapsed = None;
        if let Some(stf) = m.sample_time_fine {
            let before = self.counters.last_stf;
            let (ticks, r) = self.counters.sample_time_fine(stf);
            restarted = r;
            if r {
                self.clock.reset();
            }
            elapsed = before.map(|b| ticks.saturating_sub(b));
            raw.sample_time_fine = ticks;
            raw.present |= present::SAMPLE_TIME_FINE;
            if r {
                self.bursts.reset_window();
            }
            if let Some(ms) = self.bursts.on_sample(recv_ns, ticks * 100_000) {
                let port = self.port_in_use.as_deref().unwrap_or(&self.settings.port);
                let tty = std::path::Path::new(port)
                    .canonicalize()
                    .ok()
                    .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                    .unwrap_or_else(|| "ttyUSB0".to_owned());
                tracing::warn!(
                    port = %port,
                    burst_period_ms = format!("{ms:.1}"),
                    "samples arrive in bursts every {ms:.1} ms: a USB-serial converter's latency \
                     timer; the stamps are corrected, but consumers see the bursts. Set it to 1 \
                     ms: echo 1 | sudo tee /sys/bus/usb-serial/devices/{tty}/latency_timer (or \
                     install packaging/udev/99-mti-shm.rules, which does it at every plug-in)"
                );
            }
            raw.stamp_ns = self
                .clock
                .map(ticks * 100_000, recv_ns.saturating_sub(wire_ns));
        } else {
            raw.stamp_ns = recv_ns;
        }
        if let Some(pc) = m.packet_counter {
            let rate = self
                .info
                .as_ref()
                .map_or(0.0, |i| f64::from(i.packet_rate_hz));
            match self.counters.packet_counter(pc, elapsed, rate, restarted) {
                Some(v) => raw.packet_counter = v,
                None => return,
            }
            raw.present |= present::PACKET_COUNTER;
        }
        if let Some(a) = m.acceleration {
            raw.acc = a;
            raw.present |= present::ACC;
        }
        if let Some(g) = m.rate_of_turn {
            raw.gyr = g;
            raw.present |= present::GYR;
        }
        if let Some(b) = m.magnetic_field {
            raw.mag = b;
            raw.present |= present::MAG;
        }
        if let Some(q) = m.quaternion {
            raw.quat = q;
            raw.present |= present::QUAT;
        }
        if let Some(t) = m.temperature {
            raw.temperature = t;
            raw.present |= present::TEMPERATURE;
        }
        if let Some(w) = m.status_word.or(m.status_byte.map(u32::from)) {
            raw.status_word = w;
            raw.present |= present::STATUS_WORD;
        }
        if let Some((t, lost_before)) = self.lost_at_drop.take() {
            tracing::info!(
                gap_s = format!("{:.2}", t.elapsed().as_secs_f64()),
                frames_lost = self.counters.lost - lost_before,
                lost_frames = self.counters.lost,
                packet_counter = raw.packet_counter,
                "publishing again after the outage"
            );
        }
        self.stats.samples += 1;
        self.pending.push_back(SourceSample {
            raw,
            truth: None,
            new_session: false,
        });
    }
}

impl Source for SerialSource {
    fn fill_stats(&self, out: &mut mti_schemas::stats::DriverStats) {
        let s = self.stats();
        out.samples = s.samples;
        out.lost_frames = s.lost_frames;
        out.duplicate_frames = s.duplicate_frames;
        out.bad_mtdata2 = s.bad_mtdata2;
        out.frames = s.decoder.frames;
        out.bad_checksums = s.decoder.bad_checksums;
        out.bad_headers = s.decoder.bad_headers;
        out.bytes_skipped = s.decoder.bytes_skipped;
        out.bytes_consumed = s.decoder.bytes_consumed;
        out.reconnects = s.reconnects;
        out.device_restarts = s.device_restarts;
    }

    fn metadata(&self) -> std::collections::BTreeMap<String, String> {
        let mut m = std::collections::BTreeMap::new();
        let port = self.port_in_use.as_ref().unwrap_or(&self.settings.port);
        m.insert("port".to_owned(), port.clone());
        if let Some(info) = &self.info {
            m.insert("device_id".to_owned(), info.device_id.to_string());
            m.insert("product_code".to_owned(), info.product_code.clone());
            m.insert("firmware".to_owned(), info.firmware.to_string());
            m.insert("baud".to_owned(), info.baud.to_string());
            m.insert("rate_hz".to_owned(), info.packet_rate_hz.to_string());
        }
        if let Some(ms) = self.bursts.period_ms() {
            m.insert("burst_period_ms".to_owned(), format!("{ms:.1}"));
        }
        m
    }

    fn next_sample(
        &mut self,
        stop: &AtomicBool,
    ) -> Result<Option<SourceSample>, super::SourceError> {
        loop {
            if let Some(s) = self.pending.pop_front() {
                return Ok(Some(s));
            }
            if stop.load(Ordering::Relaxed) {
                return Ok(None);
            }
            if self.conn.is_none() && !self.reconnect(stop)? {
                return Ok(None);
            }
            self.pump()?;
            self.status();
        }
    }
}

impl Drop for SerialSource {
    fn drop(&mut self) {
        let s = self.stats();
        tracing::info!(
            samples = s.samples,
            lost_frames = s.lost_frames,
            duplicate_frames = s.duplicate_frames,
            frames = s.decoder.frames,
            bad_checksums = s.decoder.bad_checksums,
            bad_headers = s.decoder.bad_headers,
            bytes_skipped = s.decoder.bytes_skipped,
            bad_mtdata2 = s.bad_mtdata2,
            reconnects = s.reconnects,
            device_restarts = s.device_restarts,
            "serial source stopped"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_count_losses_across_wraps_and_long_gaps() {
        let mut c = Counters::default();
        let rate = 1000.0;
        let mut out = Vec::new();
        // 65534, 65535, (0 lost), 1, then a 100 s outage = 100 000 packets at 1 kHz
        let stf0 = u32::MAX - 25;
        for (pc, stf) in [
            (65_534u16, stf0),
            (65_535, stf0.wrapping_add(10)),
            (1, stf0.wrapping_add(30)),
            ((1u32 + 100_000) as u16, stf0.wrapping_add(30 + 1_000_000)),
        ] {
            let before = c.last_stf;
            let (t, r) = c.sample_time_fine(stf);
            let e = before.map(|b| t - b);
            out.push(c.packet_counter(pc, e, rate, r).unwrap());
        }
        assert_eq!(out, vec![65_534, 65_535, 65_537, 65_537 + 100_000]);
        assert_eq!(c.lost, 1 + 99_999);
        assert_eq!(
            c.packet_counter(1 + 100_000u32 as u16, Some(0), rate, false),
            None
        );
        // a restart: time goes back, counters keep increasing
        let (t, r) = c.sample_time_fine(5);
        assert!(r && t > stf0 as u64);
        assert_eq!(c.packet_counter(0, None, rate, r), Some(65_538 + 100_000));
    }
}
