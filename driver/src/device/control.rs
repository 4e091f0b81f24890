//! A serial connection to an MTi-10 ([`Connection`]): the port, its frame decoder, and the
//! configuration handshake run on it — the host's state machine
//! ([`Handshake`]: find the baud rate, get into the config state
//! answering the power-up WakeUp, GoToConfig with retries, Reset as the fallback, read the
//! identity, apply the output configuration, optionally change the baud rate, start the
//! measurement) fed with what the port reads.

use super::handshake::{Command, Finished, Goal, Handshake};
use super::{DeviceError, port};
use crate::xbus::{DeviceId, FirmwareRev, FrameDecoder, Message, OutputSetting};
use mti_schemas::time::monotonic_ns;
use serialport::SerialPort;
use std::io::{ErrorKind, Read, Write};

/// What the driver asks of the device.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupRequest {
    /// Baud rate (Bd) to run at: tried first, and set on the device if it answers at another
    /// rate; `None`: probe [`port::PROBE_BAUDS`] and keep the device's rate.
    pub baud: Option<u32>,
    /// The output configuration to apply.
    pub outputs: Vec<OutputSetting>,
    /// Only this device (its device id): another answering device is left measuring and
    /// refused with [`DeviceError::OtherDevice`]. `None`: whichever answers.
    pub device_id: Option<DeviceId>,
}

/// Who a device says it is.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceIdentity {
    /// The device id.
    pub device_id: DeviceId,
    /// The product code, e.g. `MTi-10-2A5G4`.
    pub product_code: String,
    /// The firmware revision.
    pub firmware: FirmwareRev,
    /// The line rate it answered at, Bd.
    pub baud: u32,
}

/// What the device said about itself and what it applied.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    /// The device id.
    pub device_id: DeviceId,
    /// The product code, e.g. `MTi-10-2A5G4`.
    pub product_code: String,
    /// The firmware revision.
    pub firmware: FirmwareRev,
    /// The line rate in use, Bd.
    pub baud: u32,
    /// The output configuration the device acknowledged.
    pub applied: Vec<OutputSetting>,
    /// The packet rate of `applied`, Hz.
    pub packet_rate_hz: u16,
}

/// An open port with its frame decoder.
pub struct Connection {
    port: Box<dyn SerialPort>,
    path: String,
    baud: u32,
    decoder: FrameDecoder,
    buf: Vec<u8>,
    last_read_ns: u64,
}

impl Connection {
    /// Opens `path` at `baud` (Bd).
    pub fn open(path: &str, baud: u32) -> Result<Self, DeviceError> {
        Ok(Self {
            port: port::open(path, baud)?,
            path: path.to_owned(),
            baud,
            decoder: FrameDecoder::new(),
            buf: vec![0; 4096],
            last_read_ns: 0,
        })
    }

    /// The port path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The line rate, Bd.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// The frame decoder holding what was read.
    pub fn decoder(&mut self) -> &mut FrameDecoder {
        &mut self.decoder
    }

    /// The decoder's counters.
    pub fn decoder_stats(&self) -> crate::xbus::DecoderStats {
        self.decoder.stats()
    }

    /// `CLOCK_MONOTONIC` ns right after the last read that returned bytes.
    pub fn last_read_ns(&self) -> u64 {
        self.last_read_ns
    }

    fn io(&self, what: &'static str, source: std::io::Error) -> DeviceError {
        DeviceError::Io {
            port: self.path.clone(),
            what,
            source,
        }
    }

    /// Sends one message.
    pub fn send(&mut self, msg: &Message) -> Result<(), DeviceError> {
        let frame = msg.to_frame()?;
        tracing::trace!(message = msg.name(), "sending");
        let r = self.port.write_all(&frame).and_then(|()| self.port.flush());
        r.map_err(|e| self.io("writing", e))
    }

    /// Reads what arrived (waiting up to [`port::READ_TIMEOUT`]) into the decoder; the number
    /// of bytes, 0 on timeout. A hang-up or I/O error means the device is gone.
    pub fn fill(&mut self) -> Result<usize, DeviceError> {
        match self.port.read(&mut self.buf) {
            Ok(0) => Err(self.io(
                "reading",
                std::io::Error::new(ErrorKind::UnexpectedEof, "end of file (hung up)"),
            )),
            Ok(n) => {
                self.last_read_ns = monotonic_ns();
                let bytes = self.buf.get(..n).unwrap_or_default();
                self.decoder.push(bytes);
                Ok(n)
            }
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::Interrupted) => Ok(0),
            Err(e) => Err(self.io("reading", e)),
        }
    }

    fn set_baud(&mut self, baud: u32) -> Result<(), DeviceError> {
        let r = self.port.set_baud_rate(baud);
        r.map_err(|source| DeviceError::Serial {
            port: self.path.clone(),
            source,
        })?;
        self.baud = baud;
        self.decoder.clear();
        let _ = self.port.clear(serialport::ClearBuffer::Input);
        Ok(())
    }

    /// Runs the host's [`Handshake`] for `goal` on this port: carries out its commands, feeds
    /// it every frame read and the time, until it is over.
    pub fn handshake(&mut self, goal: Goal) -> Result<Finished, DeviceError> {
        let mut hs = Handshake::new(goal, &self.path, self.baud);
        let mut todo = hs.start(monotonic_ns());
        loop {
            for c in todo.drain(..) {
                match c {
                    Command::Send(m) => self.send(&m)?,
                    Command::SetBaud(b) => self.set_baud(b)?,
                }
            }
            if let Some(r) = hs.take_outcome() {
                return r;
            }
            // one frame at a time: a command (a new baud rate) applies before the next frame
            if let Some(frame) = self.decoder.next_frame() {
                let msg = Message::from_frame(&frame).ok();
                todo = hs.on_frame(msg, monotonic_ns());
                continue;
            }
            todo = hs.tick(monotonic_ns());
            if todo.is_empty() && !hs.is_over() {
                self.fill()?;
            }
        }
    }

    /// The whole handshake, ending in the measurement state; logs what the device is and
    /// what it applied.
    pub fn setup(&mut self, req: &SetupRequest) -> Result<DeviceInfo, DeviceError> {
        match self.handshake(Goal::Setup(req.clone()))? {
            Finished::Setup(info) => Ok(info),
            Finished::Identify(id) => Ok(DeviceInfo {
                device_id: id.device_id,
                product_code: id.product_code,
                firmware: id.firmware,
                baud: id.baud,
                applied: Vec::new(),
                packet_rate_hz: 0,
            }),
        }
    }

    /// Asks the device who it is (answering a WakeUp, probing the baud rates with `baud`
    /// first) and leaves it measuring again; changes nothing of its configuration.
    pub fn identify(&mut self, baud: Option<u32>) -> Result<DeviceIdentity, DeviceError> {
        match self.handshake(Goal::Identify(baud))? {
            Finished::Identify(id) => Ok(id),
            Finished::Setup(info) => Ok(DeviceIdentity {
                device_id: info.device_id,
                product_code: info.product_code,
                firmware: info.firmware,
                baud: info.baud,
            }),
        }
    }
}
